"""The tables ``hecg bench`` prints of its summaries (:func:`hecg.research.bench.aggregate`): per fault
rate the success rates with their 95 % intervals over tasks, recovery, actions and the EMC,
the paired comparison against ``full`` and the end reasons; then the EMC's confusion matrix.

Each table fits a 120-column terminal.

>>> import io
>>> from rich.console import Console
>>> s = {"n_episodes": 2, "tsr": 0.75, "tsr_ci95": [0.5, 1.0], "goal_sr": 0.5,
...      "end_reasons": {"goals_met": 1, "budget": 1}}
>>> con = Console(file=io.StringIO(), width=120)
>>> print_bench({"by_fault_rate": {"0.3": {"full": s}}}, con, tasks=1, seeds=2)
>>> "0.750 [0.50, 1.00]" in con.file.getvalue()
True
"""

from __future__ import annotations

import math
from typing import Any

from rich.console import Console
from rich.table import Table

from hecg.io.termtext import text


def num(x: Any) -> str:
    """A number as the tables show it (three decimals), ``-`` for none.

    >>> num(0.8125), num(None), num(3)
    ('0.812', '-', '3')
    """
    if x is None:
        return "-"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.3f}"
    return str(x)


def with_ci(value: Any, ci: Any) -> str:
    """``value [lo, hi]``, the interval to two decimals (just the value without one).

    >>> with_ci(0.8125, [0.771, 0.85]), with_ci(0.5, None)
    ('0.812 [0.77, 0.85]', '0.500')
    """
    if not (isinstance(ci, list | tuple) and len(ci) == 2) or any(
            not isinstance(c, int | float) or math.isnan(c) for c in ci):
        return num(value)
    return f"{num(value)} [{ci[0]:.2f}, {ci[1]:.2f}]"


def p_value(p: Any) -> str:
    """A p-value: three decimals, or ``<0.001``.

    >>> p_value(0.0001), p_value(0.25), p_value(None)
    ('<0.001', '0.250', '-')
    """
    if isinstance(p, float) and 0 <= p < 0.001:
        return "<0.001"
    return num(p)


def _table(title: str, headers: list[str]) -> Table:
    t = Table(title=text(title))
    t.add_column(text(headers[0]))
    for h in headers[1:]:
        t.add_column(text(h), justify="right")
    return t


def sweep_size(tasks: int, seeds: int, scales: int = 1) -> str:
    """What one fault rate's table pools: its tasks, seeds and threshold scales.

    >>> sweep_size(3, 2), sweep_size(3, 2, 2)
    ('3 tasks x 2 seeds', '3 tasks x 2 seeds x 2 threshold scales, pooled')
    """
    out = f"{tasks} tasks x {seeds} seeds"
    return out + (f" x {scales} threshold scales, pooled" if scales > 1 else "")


def success_table(rate: str, per_variant: dict[str, dict], tasks: int, seeds: int,
                  scales: int = 1) -> Table:
    """Success rates with their 95 % bootstrap intervals over tasks."""
    t = _table(f"fault rate {rate}, {sweep_size(tasks, seeds, scales)}: "
               "value [95 % CI over tasks]",
               ["variant", "n_episodes", "tsr", "goal_sr", "autonomous_goal_sr",
                "recovery_steps", "exec_sr"])
    for v, s in per_variant.items():
        t.add_row(text(v), text(num(s.get("n_episodes"))),
                  text(with_ci(s.get("tsr"), s.get("tsr_ci95"))),
                  text(with_ci(s.get("goal_sr"), s.get("goal_sr_ci95"))),
                  text(num(s.get("autonomous_goal_sr"))),
                  text(with_ci(s.get("recovery_steps"), s.get("recovery_steps_ci95"))),
                  text(num(s.get("exec_sr"))))
    return t


DETAIL_COLS = ["tsr_r", "tsr_c", "er", "aa", "efficiency", "escalations", "replans", "robot_time",
               "emc_macro_accuracy", "emc_ece", "emc_undetected"]


def detail_table(rate: str, per_variant: dict[str, dict]) -> Table:
    """Recovery, actions, corrections and the EMC's accuracy and calibration."""
    t = _table(f"fault rate {rate}: recovery, actions and the EMC", ["variant", *DETAIL_COLS])
    for v, s in per_variant.items():
        t.add_row(text(v), *[text(num(s.get(c))) for c in DETAIL_COLS])
    return t


#: the paired metrics printed (the JSON also has ``autonomous_goal_sr``), with their headers
PAIRED = (("tsr", "tsr"), ("goal_sr", "goal_sr"), ("recovery_steps", "rec"))


def paired_table(rate: str, per_variant: dict[str, dict], tests: dict[str, str]) -> Table:
    """Each variant minus ``full`` over the same episodes: difference, p-value (raw, then
    Holm-corrected over the table where the results carry it) and minimum detectable
    difference (alpha 0.05, power 0.8) per metric."""
    named = "; ".join(f"{short}: {tests[m]}" for m, short in PAIRED if m in tests)
    if len(set(tests.get(m) for m, _ in PAIRED)) == 1 and PAIRED[0][0] in tests:
        named = tests[PAIRED[0][0]]
    headers = ["variant", "pairs"]
    for _, short in PAIRED:
        headers += [short, "p/Holm", "mde"]
    t = _table(f"fault rate {rate}: paired against full, variant minus full ({named})",
               headers)
    for v, p in per_variant.items():
        cells = [num(p.get("n_pairs"))]
        for m, _ in PAIRED:
            pv = p_value(p.get(f"p_{m}"))
            if f"p_{m}_holm" in p:    # raw/Holm, without the leading zeros to fit
                pv = f"{pv}/{p_value(p.get(f'p_{m}_holm'))}".replace("0.", ".")
            cells += [num(p.get(f"delta_{m}")), pv, num(p.get(f"mde_{m}"))]
        t.add_row(text(v), *[text(c) for c in cells])
    return t


def end_reason_table(rate: str, per_variant: dict[str, dict]) -> Table | None:
    """Episodes by why they ended, per variant (``None`` when no summary says)."""
    reasons: list[str] = []
    for s in per_variant.values():
        reasons += [r for r in (s.get("end_reasons") or {}) if r not in reasons]
    if not reasons:
        return None
    t = _table(f"fault rate {rate}: end reasons (episodes)", ["variant", *reasons])
    for v, s in per_variant.items():
        counts = s.get("end_reasons") or {}
        t.add_row(text(v), *[text(num(counts.get(r, 0))) for r in reasons])
    return t


def confusion_table(variant: str, s: dict[str, Any]) -> Table | None:
    """The EMC's confusion matrix of one variant's episodes: rows the injected (true) types,
    columns the predicted ones, numbered as the rows. ``None`` without injected faults."""
    conf = s.get("emc_confusion") or {}
    labels, matrix = conf.get("labels") or [], conf.get("matrix") or []
    if not labels:
        return None
    t = Table()
    t.add_column(text("true \\ predicted"))
    for i in range(1, len(labels) + 1):
        t.add_column(text(str(i)), justify="right")
    for i, (lab, counts) in enumerate(zip(labels, matrix, strict=False), start=1):
        t.add_row(text(f"{i} {lab}"), *[text(num(c) if c else ".") for c in counts])
    return t


def print_bench(result: dict[str, Any], console: Console, tasks: int, seeds: int,
                scales: int = 1) -> None:
    """Print the bench's tables (see the module) of ``result`` (:func:`hecg.research.bench.bench`);
    each fault rate's tables pool its ``scales`` threshold scales, and say so."""
    paired = result.get("paired") or {}
    rates = result.get("by_fault_rate", {})
    for rate, per_variant in rates.items():
        console.print(success_table(rate, per_variant, tasks, seeds, scales))
        console.print(detail_table(rate, per_variant))
        if paired.get(rate):
            console.print(paired_table(rate, paired[rate], result.get("paired_tests") or {}))
        ends = end_reason_table(rate, per_variant)
        if ends is not None:
            console.print(ends)
    variants = result.get("variants") or {}
    shown = "full" if "full" in variants else next(iter(variants), None)
    if shown is not None:
        conf = confusion_table(shown, variants[shown])
        if conf is not None:
            s = variants[shown]
            pooled = [f"{len(rates)} fault rates"] if len(rates) > 1 else []
            pooled += [f"{scales} threshold scales"] if scales > 1 else []
            console.print(text(
                f"EMC confusion matrix, {shown}, all episodes"
                + (f" ({' and '.join(pooled)} pooled)" if pooled else "")
                + " (rows true, columns "
                f"predicted): macro accuracy {num(s.get('emc_macro_accuracy'))}, "
                f"ECE {num(s.get('emc_ece'))}{_posterior_note(s)} over the "
                f"{num(s.get('emc_judged'))} steps it "
                f"judged; faults undetected at their step {num(s.get('emc_undetected'))}"))
            console.print(conf)


def _posterior_note(s: dict) -> str:
    """`` (the posterior's X before calibration)`` where a calibration map changed the
    ECE of what the reports stated, else ``""``.

    >>> _posterior_note({"emc_ece": 0.04, "emc_ece_posterior": 0.07})
    " (the posterior's 0.070 before calibration)"
    >>> _posterior_note({"emc_ece": 0.04, "emc_ece_posterior": 0.04})
    ''
    """
    post = s.get("emc_ece_posterior")
    if post is None or post == s.get("emc_ece"):
        return ""
    return f" (the posterior's {num(post)} before calibration)"


__all__ = ["num", "with_ci", "p_value", "success_table", "detail_table", "paired_table",
           "end_reason_table", "confusion_table", "print_bench", "sweep_size"]
