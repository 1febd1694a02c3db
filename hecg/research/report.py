"""Paper-shaped tables (section 4 of the HECG paper) over the bench's episodes.

Every table is a plain function of the bench output's ``episodes`` (a list of
``EpisodeResult.to_json()`` dicts, each with its ``threshold_scale``) returning a
:class:`Report`: the rows as plain dicts of unrounded numbers, the columns to show, a title
and a caption. :func:`rich_table` turns a report into a rich :class:`~rich.table.Table`;
:func:`print_reports` prints a list of them, one line of note for each table with nothing
to show.

Conventions shared by the tables:

* Task names come from :func:`hecg.envs.virtualhome.task_name` (the task id itself when the
  id is not a VirtualHome task), kept in the order in which they first appear.
* The *model* of a row is the episode's ``plan_source``: ``gold`` or the model whose
  recorded plans ran.
* Every table except the threshold-sensitivity one reads the episodes run at the nominal
  thresholds (threshold scale 1) when the bench ran that scale, else every episode; every
  table except the transition distribution pools the fault rates.

Examples
--------
>>> ok = {"ratio": 1.0, "success": True}
>>> eps = [{"task_id": "27_2", "variant": "flat", "seed": s, "fault_rate": 0.1, "goal": ok,
...         "state": "DONE", "steps": 4, "executed": ["a"], "gold": ["a"]} for s in (1, 2)]
>>> rep = original_performance(eps)
>>> rep.rows[0]["success_rate"], rep.rows[0]["steps"]
(1.0, 4.0)
>>> threshold_sensitivity(eps).note
'needs at least two threshold scales (1 ran)'
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.table import Table

from hecg.core.policy import VARIANTS
from hecg.io.termtext import text
from hecg.research.metrics import (
    EpisodeResult,
    aa,
    efficiency,
    er,
    goal_sr,
    mean,
    tsr,
    tsr_c,
    tsr_r,
)
from hecg.vocab import LEVELS, EdgeKind

TRANSITION_KINDS = tuple(EdgeKind)
CORRECTION_VARIANTS = ("flat", "no_transition", "full")
POLICY_VARIANTS = ("full", "no_value", "no_cost", "no_risk", "no_llm")
ALL_TASKS = "all tasks"


@dataclass
class Column:
    """One column of a :class:`Report`.

    Attributes
    ----------
    key : str
        The row dict's key.
    header : str
        The column heading.
    fmt : str
        Format spec for numbers (``".3f"``, ``".1f"``, ``"d"``); text is shown as is.
    """

    key: str
    header: str
    fmt: str = ".3f"

    def render(self, value: Any) -> str:
        """The cell text of ``value``: ``-`` for ``None``, ``nan`` for a NaN."""
        if value is None:
            return "-"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return str(value)
        if isinstance(value, float) and math.isnan(value):
            return "nan"
        if self.fmt == "d":
            return str(int(value))
        return format(value, self.fmt)


@dataclass
class Report:
    """A table: rows of numbers with the columns to show them under.

    Attributes
    ----------
    key : str
        Short name (``"table2"``, ``"correction_levels"``, ...).
    title : str
        What the table shows.
    columns : list of Column
        The columns, in order.
    rows : list of dict
        One dict per row, keyed by the columns' keys (and possibly more), unrounded.
    caption : str
        Which episodes the numbers come from.
    group : str or None
        A column key: a section line separates rows where its value changes.
    note : str or None
        Why the table has nothing to show (its rows are then empty).
    """

    key: str
    title: str
    columns: list[Column]
    rows: list[dict[str, Any]] = field(default_factory=list)
    caption: str = ""
    group: str | None = None
    note: str | None = None

    @property
    def skipped(self) -> bool:
        """Whether the table has nothing to show."""
        return self.note is not None


# ---------------------------------------------------------------------------------------------
# episode selection


def _scale(ep: dict[str, Any]) -> float:
    return float(ep.get("threshold_scale", 1.0))


def nominal_episodes(episodes: Sequence[dict[str, Any]]) -> tuple[list[dict[str, Any]], str]:
    """The episodes run at threshold scale 1 when there are any, else every episode.

    Returns
    -------
    episodes : list of dict
    description : str
        ``"threshold scale 1"`` or ``"every threshold scale"``.

    Examples
    --------
    >>> eps = [{"threshold_scale": 0.5}, {"threshold_scale": 1.0}]
    >>> nominal_episodes(eps)
    ([{'threshold_scale': 1.0}], 'threshold scale 1')
    >>> nominal_episodes(eps[:1])[1]
    'every threshold scale'
    """
    eps = list(episodes)
    nominal = [e for e in eps if _scale(e) == 1.0]
    if nominal:
        return nominal, "threshold scale 1"
    return eps, "every threshold scale"


def regime_names(rates: Iterable[float]) -> dict[float, str]:
    """Error regime name of each fault rate: low / moderate / high for three rates.

    Other counts of rates are named by the rate itself.

    Examples
    --------
    >>> regime_names([0.3, 0.05, 0.15])
    {0.05: 'low', 0.15: 'moderate', 0.3: 'high'}
    >>> regime_names([0.2, 0.1])
    {0.1: 'fault rate 0.1', 0.2: 'fault rate 0.2'}
    """
    rates = sorted({float(r) for r in rates})
    if len(rates) == 3:
        return dict(zip(rates, ("low", "moderate", "high"), strict=True))
    return {r: f"fault rate {r:g}" for r in rates}


def _rates_text(episodes: Sequence[dict[str, Any]]) -> str:
    rates = sorted({float(e["fault_rate"]) for e in episodes})
    word = "fault rate" if len(rates) == 1 else "fault rates"
    return f"{word} {', '.join(f'{r:g}' for r in rates)}"


_NAMES: dict[str, str] = {}


def task_label(task_id: str) -> str:
    """The task's VirtualHome name, or the id itself for an id VirtualHome does not know.

    Examples
    --------
    >>> task_label("11_1")
    'Turn on light'
    """
    if task_id not in _NAMES:
        from hecg.envs.virtualhome import task_name
        from hecg.exceptions import HECGError

        try:
            _NAMES[task_id] = task_name(task_id)
        except HECGError:
            _NAMES[task_id] = str(task_id)
    return _NAMES[task_id]


def _results(episodes: Iterable[dict[str, Any]]) -> list[EpisodeResult]:
    return [EpisodeResult.from_json(e) for e in episodes]


def _by_task_and_model(episodes: Sequence[dict[str, Any]]
                       ) -> list[tuple[str, str, list[dict[str, Any]]]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for e in episodes:
        key = (task_label(e["task_id"]), str(e.get("plan_source", "gold")))
        groups.setdefault(key, []).append(e)
    models = list(dict.fromkeys(m for _, m in groups))
    out = [(t, m, eps) for (t, m), eps in groups.items()]
    if len({t for t, _ in groups}) < 2:
        return out
    for m in models:
        eps = [e for (_, mm), es in groups.items() if mm == m for e in es]
        out.append((ALL_TASKS, m, eps))
    return out


def _of_variants(episodes: Sequence[dict[str, Any]], variants: Iterable[str]
                 ) -> dict[str, list[dict[str, Any]]]:
    wanted = list(variants)
    found: dict[str, list[dict[str, Any]]] = {v: [] for v in wanted}
    for e in episodes:
        if e["variant"] in found:
            found[e["variant"]].append(e)
    return {v: found[v] for v in wanted if found[v]}


def _too_few_variants(name: str, title: str, cols: list[Column], variants: Sequence[str],
                      per: dict[str, list[dict[str, Any]]]) -> Report | None:
    """The skipped report of an ablation that ran fewer than two of its ``variants``."""
    if len(per) >= 2:
        return None
    return Report(name, title, cols,
                  note=f"needs at least two of {', '.join(variants)} ({len(per)} ran)")


# ---------------------------------------------------------------------------------------------
# the tables


def _per_task_and_model(episodes: Sequence[dict[str, Any]], variant: str, name: str,
                        title: str, cols: list[Column], metrics) -> Report:
    """One row per task and model of ``variant``'s nominal episodes: ``task, model, tasks,
    episodes`` and what ``metrics(results)`` returns; skipped without that variant."""
    eps, scale = nominal_episodes(episodes)
    chosen = [e for e in eps if e["variant"] == variant]
    if not chosen:
        return Report(name, title, cols, note=f"needs the {variant} variant")
    rows = []
    for task, model, group in _by_task_and_model(chosen):
        rs = _results(group)
        rows.append({"task": task, "model": model, "tasks": len({r.task_id for r in rs}),
                     "episodes": len(rs), **metrics(rs)})
    return Report(name, title, cols, rows, f"{_rates_text(chosen)} pooled, {scale}")


def original_performance(episodes: Sequence[dict[str, Any]]) -> Report:
    """Paper Table 2: the original plan's performance per task and model (``flat`` variant).

    Rows ``task, model, tasks, episodes, success_rate, action_accuracy, steps``: the goal
    success rate of the ``flat`` episodes (the plan executed as generated, stopping at the
    first failure), their mean action accuracy (:func:`hecg.research.metrics.aa`) and their mean
    number of executor steps. With two task names or more, one more row per model (task
    ``"all tasks"``) pools every task.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.

    Returns
    -------
    Report
        Skipped when the bench ran no ``flat`` episode.
    """
    cols = [Column("task", "task"), Column("model", "model"), Column("tasks", "task ids", "d"),
            Column("episodes", "episodes", "d"),
            Column("success_rate", "original success rate"),
            Column("action_accuracy", "avg. action accuracy"),
            Column("steps", "avg. total steps", ".2f")]
    title = "Original plan performance (paper Table 2, flat variant)"
    return _per_task_and_model(
        episodes, "flat", "table2", title, cols,
        lambda rs: {"success_rate": goal_sr(rs), "action_accuracy": aa(rs),
                    "steps": mean(r.steps for r in rs)})


def task_success(episodes: Sequence[dict[str, Any]]) -> Report:
    """Paper Table 3: TSR, TSR_R, TSR_C and ER of the ``full`` variant per task and model.

    The metrics are :func:`hecg.research.metrics.tsr`, :func:`~hecg.research.metrics.tsr_r`,
    :func:`~hecg.research.metrics.tsr_c` and :func:`~hecg.research.metrics.er` of each group of episodes; one
    more row per model pools every task when there are two task names or more.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.

    Returns
    -------
    Report
        Rows ``task, model, tasks, episodes, failed, tsr, tsr_r, tsr_c, er``; skipped when the
        bench ran no ``full`` episode.
    """
    cols = [Column("task", "task"), Column("model", "model"), Column("tasks", "task ids", "d"),
            Column("episodes", "episodes", "d"), Column("failed", "with failures", "d"),
            Column("tsr", "TSR"), Column("tsr_r", "TSR_R"), Column("tsr_c", "TSR_C"),
            Column("er", "ER")]
    title = "Task success (paper Table 3, full variant)"
    return _per_task_and_model(
        episodes, "full", "table3", title, cols,
        lambda rs: {"failed": sum(r.had_failure for r in rs), "tsr": tsr(rs),
                    "tsr_r": tsr_r(rs), "tsr_c": tsr_c(rs), "er": er(rs)})


def correction_ablation(episodes: Sequence[dict[str, Any]]) -> Report:
    """Ablation of the hierarchical correction: ``flat``, ``no_transition`` and ``full``.

    Per variant, the mean number of corrections at each level per episode (L1 local
    correction, L2 option switch, L3 replanning, L4 human) and the TSR.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.

    Returns
    -------
    Report
        Rows ``variant, episodes, L1, L2, L3, L4, tsr``; skipped unless at least two of the
        three variants ran.
    """
    cols = [Column("variant", "variant"), Column("episodes", "episodes", "d"),
            *[Column(lvl, f"{lvl} / episode", ".2f") for lvl in LEVELS], Column("tsr", "TSR")]
    title = "Correction level ablation"
    eps, scale = nominal_episodes(episodes)
    per = _of_variants(eps, CORRECTION_VARIANTS)
    skipped = _too_few_variants("correction_levels", title, cols, CORRECTION_VARIANTS, per)
    if skipped is not None:
        return skipped
    rows = []
    for v, group in per.items():
        rs = _results(group)
        row: dict[str, Any] = {"variant": v, "episodes": len(rs)}
        for lvl in LEVELS:
            row[lvl] = mean(int(r.corrections.get(lvl, 0)) for r in rs)
        row["tsr"] = tsr(rs)
        rows.append(row)
    return Report("correction_levels", title, cols, rows,
                  f"{_rates_text(eps)} pooled, {scale}, every task")


def policy_ablation(episodes: Sequence[dict[str, Any]], by_task: bool = False,
                    ratings: dict[str, Any] | None = None) -> Report:
    """Paper Tables 4 and 5: the transition policy without one of its terms.

    ``full`` against ``no_value`` (alpha = 0), ``no_cost`` (beta = 0), ``no_risk``
    (gamma = 0) and ``no_llm`` (lambda = 0): TSR, mean recovery steps per episode and
    efficiency (:func:`hecg.research.metrics.efficiency`, standing in for the paper's human-judged
    semantic consistency).

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.
    by_task : bool
        One block of rows per task name (as the paper does) instead of every task pooled.
    ratings : dict, optional
        A rating campaign's report (``hecg rate report --json``,
        :func:`hecg.research.rating.report.report`): adds the paper's semantic consistency
        column, each variant's share of items judged sensible (on the rows pooling every
        task; a campaign pools its tasks), its header saying when the raters are scripted.

    Returns
    -------
    Report
        Rows ``task, variant, episodes, tsr, recovery_steps, efficiency`` (and
        ``semantic_consistency`` with ``ratings``; ``task`` is ``"all tasks"`` and not shown
        unless ``by_task``); skipped unless at least two of the five variants ran.
    """
    cols = [*([Column("task", "task")] if by_task else []), Column("variant", "variant"),
            Column("episodes", "episodes", "d"), Column("tsr", "TSR"),
            Column("recovery_steps", "recovery steps", ".2f"),
            Column("efficiency", "efficiency")]
    consistency = _consistency(ratings)
    if ratings is not None:
        cols.append(Column("semantic_consistency", consistency_header(ratings)))
    title = "Policy component ablation (paper Tables 4-5)"
    eps, scale = nominal_episodes(episodes)
    per = _of_variants(eps, POLICY_VARIANTS)
    skipped = _too_few_variants("policy_components", title, cols, POLICY_VARIANTS, per)
    if skipped is not None:
        return skipped
    blocks: list[tuple[str, dict[str, list[dict[str, Any]]]]] = []
    if by_task:
        names = list(dict.fromkeys(task_label(e["task_id"]) for g in per.values() for e in g))
        for name in names:
            blocks.append((name, {v: [e for e in g if task_label(e["task_id"]) == name]
                                  for v, g in per.items()}))
    else:
        blocks.append((ALL_TASKS, per))
    rows = []
    for name, groups in blocks:
        for v, group in groups.items():
            if not group:
                continue
            rs = _results(group)
            rows.append({"task": name, "variant": v, "episodes": len(rs), "tsr": tsr(rs),
                         "recovery_steps": mean(r.recovery_steps for r in rs),
                         "efficiency": efficiency(rs),
                         "semantic_consistency": consistency.get(v) if name == ALL_TASKS
                         else None})
    caption = f"{_rates_text(eps)} pooled, {scale}"
    if ratings is not None:
        caption += (f"; semantic consistency: {ratings.get('items', '?')} rated items, "
                    f"{ratings.get('label', 'raters')}")
    return Report("policy_components", title, cols, rows, caption,
                  group="task" if by_task else None)


def _consistency(ratings: dict[str, Any] | None) -> dict[str, float]:
    methods = (ratings or {}).get("methods") or {}
    return {m: row["consistency"] for m, row in methods.items()
            if isinstance(row, dict) and isinstance(row.get("consistency"), int | float)}


def consistency_header(ratings: dict[str, Any]) -> str:
    """The semantic consistency column's header: it says when scripted raters gave it.

    >>> consistency_header({"all_scripted": True, "scripted": True})
    'semantic consistency (scripted)'
    """
    if ratings.get("all_scripted"):
        return "semantic consistency (scripted)"
    if ratings.get("scripted"):
        return "semantic consistency (human + scripted)"
    return "semantic consistency"


def transition_shares(episodes: Iterable[dict[str, Any]]) -> tuple[int, dict[str, float]]:
    """Chosen edge kinds over the episodes' decisions: their number and each kind's share.

    Returns
    -------
    decisions : int
        Transitions counted (every kind together).
    shares : dict
        ``main, opt, corr, fb`` -> percent of ``decisions`` (0.0 each with no decision).

    Examples
    --------
    >>> transition_shares([{"transitions": {"main": 3}}, {"transitions": {"main": 5, "fb": 2}}])
    (10, {'main': 80.0, 'opt': 0.0, 'corr': 0.0, 'fb': 20.0})
    """
    counts = dict.fromkeys(TRANSITION_KINDS, 0)
    for e in episodes:
        for k, n in (e.get("transitions") or {}).items():
            counts[k] = counts.get(k, 0) + int(n)
    total = sum(counts.values())
    return total, {k: 100.0 * counts[k] / total if total else 0.0 for k in TRANSITION_KINDS}


def transition_distribution(episodes: Sequence[dict[str, Any]]) -> Report:
    """Paper Table 6: the transition type distribution under low, moderate and high error.

    The error regimes are the bench's fault rates (see :func:`regime_names`); per regime
    and variant, the share in percent of each chosen edge kind (main, option, correction,
    fallback) over every decision of the episodes.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.

    Returns
    -------
    Report
        Rows ``regime, fault_rate, variant, decisions, main, opt, corr, fb``; skipped unless
        the bench ran at least two fault rates.
    """
    cols = [Column("regime", "error regime"), Column("fault_rate", "fault rate", "g"),
            Column("variant", "variant"), Column("decisions", "decisions", "d"),
            Column(EdgeKind.MAIN, "main (%)", ".1f"), Column(EdgeKind.OPT, "option (%)", ".1f"),
            Column(EdgeKind.CORR, "correction (%)", ".1f"),
            Column(EdgeKind.FB, "fallback (%)", ".1f")]
    title = "Transition types by error regime (paper Table 6)"
    eps, scale = nominal_episodes(episodes)
    names = regime_names(float(e["fault_rate"]) for e in eps)
    if len(names) < 2:
        return Report("table6", title, cols,
                      note=f"needs at least two fault rates ({len(names)} ran)")
    rows = []
    for rate, regime in names.items():
        at_rate = [e for e in eps if float(e["fault_rate"]) == rate]
        for v, group in _of_variants(at_rate, VARIANTS).items():
            n, shares = transition_shares(group)
            rows.append({"regime": regime, "fault_rate": rate, "variant": v, "decisions": n,
                         **shares})
    return Report("table6", title, cols, rows, f"{scale}, every task", group="regime")


def threshold_sensitivity(episodes: Sequence[dict[str, Any]]) -> Report:
    """Threshold sensitivity: TSR of each variant at each threshold scale.

    The scale multiplies every node's ``eps`` and ``eps_max``. Fault rates and tasks are
    pooled.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.

    Returns
    -------
    Report
        One row per variant: ``variant`` and, per scale ``s``, ``tsr@s`` (``s`` as ``%g``;
        ``None`` where the variant did not run at that scale); the scales sorted are under
        ``"scales"`` of each row. Skipped unless the bench ran at least two scales.
    """
    scales = sorted({_scale(e) for e in episodes})
    cols = [Column("variant", "variant"),
            *[Column(f"tsr@{s:g}", f"TSR @ {s:g}") for s in scales]]
    title = "Threshold sensitivity: TSR by threshold scale"
    if len(scales) < 2:
        return Report("threshold_sensitivity", title, cols,
                      note=f"needs at least two threshold scales ({len(scales)} ran)")
    rows = []
    for v, group in _of_variants(episodes, VARIANTS).items():
        row: dict[str, Any] = {"variant": v, "scales": scales}
        for s in scales:
            at = [e for e in group if _scale(e) == s]
            row[f"tsr@{s:g}"] = tsr(_results(at)) if at else None
        rows.append(row)
    return Report("threshold_sensitivity", title, cols, rows,
                  f"{_rates_text(episodes)} pooled, every task")


TABLES: tuple[Callable[[Sequence[dict[str, Any]]], Report], ...] = (
    original_performance, task_success, correction_ablation, policy_ablation,
    transition_distribution, threshold_sensitivity)


def paper_tables(episodes: Sequence[dict[str, Any]],
                 ratings: dict[str, Any] | None = None) -> list[Report]:
    """Every table of this module, in the paper's order (skipped ones included).

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.
    ratings : dict, optional
        A rating campaign's report: the policy ablation shows its semantic consistency.

    Returns
    -------
    list of Report
    """
    return [policy_ablation(episodes, ratings=ratings) if make is policy_ablation
            else make(episodes) for make in TABLES]


# ---------------------------------------------------------------------------------------------
# rendering


def rich_table(report: Report) -> Table:
    """A rich table of a report: text columns left, numbers right, sections per group.

    A line separates the rows where the report's ``group`` column changes, and the rows
    that pool every task from the rest.

    Parameters
    ----------
    report : Report
        A report that is not skipped (a skipped one gives a table with no rows).

    Returns
    -------
    rich.table.Table
    """
    t = Table(title=report.title, caption=report.caption or None)
    numeric = {c.key: any(isinstance(r.get(c.key), int | float) for r in report.rows)
               for c in report.columns}
    for c in report.columns:
        t.add_column(c.header, justify="right" if numeric[c.key] else "left")
    for i, row in enumerate(report.rows):
        last = i + 1 == len(report.rows)
        nxt = {} if last else report.rows[i + 1]
        end = not last and (
            (report.group is not None and nxt.get(report.group) != row.get(report.group))
            or (nxt.get("task") == ALL_TASKS and row.get("task") != ALL_TASKS))
        # task names and model names come from the results: shown as they are
        t.add_row(*[text(c.render(row.get(c.key))) for c in report.columns], end_section=end)
    return t


def print_reports(reports: Iterable[Report], console: Console) -> None:
    """Print each report as a table, or one line saying why it is skipped.

    Parameters
    ----------
    reports : iterable of Report
    console : rich.console.Console
    """
    for rep in reports:
        if rep.skipped:
            console.print(f"{rep.title}: skipped, {rep.note}")
        else:
            console.print(rich_table(rep))
