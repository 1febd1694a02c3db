"""What ``hecg diff``, ``hecg plot``, ``hecg sessions``, ``hecg graph --format svg|png``
(and ``--session``) and ``hecg export results`` do (arguments in :mod:`hecg.cli.main`; the
functions they print are in :mod:`hecg.research.diff`, :mod:`hecg.research.timeline`, :mod:`hecg.research.graph_draw`,
:mod:`hecg.records.sessions_index` and :mod:`hecg.records.results`).

Every name, id and note of a session is shown through :mod:`hecg.io.termtext`; every file is
written through :func:`hecg.io.safeio.atomic_write`.
"""

from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path
from typing import Any

from rich.table import Table

from hecg.cli.console import console
from hecg.exceptions import ConfigError
from hecg.io.jsonvalues import to_jsonable
from hecg.io.termtext import line, pad, text, visible
from hecg.vocab import StepKind

out = console()   # never wrapped in a file or a pipe (hecg.cli.console)


def _out_path(option: str, path: Path, sources: list[Path] = ()) -> Path:
    """``path`` once it can be written (:func:`hecg.io.safeio.output_path`, none of
    ``sources``)."""
    from hecg.io.safeio import output_path

    return output_path(option, path, inputs=sources, error=ConfigError)


def _n(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


# -- hecg diff ------------------------------------------------------------------------------
def _step_line(side: str, s: dict[str, Any] | None):
    if s is None:
        return line(f"  {side}: ", ("(no such step: the session ended before)", "dim"))
    what = f" {s['action']}" if s.get("action") else ""
    parts = [f"  {side}: #{s['step']} {s['kind']} {s['node']}{what}"]
    if s["kind"] == StepKind.ACTION:
        parts.append(f"  e={_n(s['e'])} (eps {_n(s['eps'])}, eps_max {_n(s['eps_max'])})")
        if s.get("emc_type") not in (None, "None"):
            parts.append(f"  {s['emc_type']} {s.get('emc_level') or ''}".rstrip())
    if s.get("answer"):
        parts.append(f"  answer {s['answer']}")
    parts.append(f"  -> {s.get('chosen') or s.get('next_node') or '-'}")
    if s.get("chosen_by"):
        parts.append(f" by {s['chosen_by']}")
    return line(*parts)


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _edge_lines(edges: list[dict[str, Any]]):
    if edges and not any(_finite(e.get("logit")) for e in edges):
        for e in edges:     # a method that chose by a rule: each edge's reason, no terms
            kind = e["kind"] + (f"/{e['handler']}" if e.get("handler") else "")
            yield line("      ", ("*" if e["chosen"] else " ", "bold"),
                       f" {pad(kind, 18)} -> {pad(e['target'], 14)} {e.get('guard') or ''}")
        return
    for e in edges:
        kind = e["kind"] + (f"/{e['handler']}" if e.get("handler") else "")
        yield line("      ", ("*" if e["chosen"] else " ", "bold"),
                   f" p={pad(_n(e['p']), 7)} {pad(kind, 18)} -> {pad(e['target'], 14)} "
                   f"Q={_n(e['Q'])} C={_n(e['C'])} R={_n(e['R'])} Phi={_n(e['Phi'])} "
                   f"logit={_n(e['logit'])}  {e.get('guard') or ''}")


def diff_command(args) -> int:
    """``hecg diff A B [--json OUT]``: exit 0 when the sessions never part, 1 when they do."""
    from hecg.io.safeio import atomic_write
    from hecg.records.session import read_session
    from hecg.research.diff import diff_sessions

    if args.json is not None:
        _out_path("--json", args.json, [args.a, args.b])
    a, b = read_session(args.a), read_session(args.b)
    report = diff_sessions(a, b)
    for name in ("a", "b"):
        s = report[name]
        out.print(line(f"{name}: {s['path']} ({s['variant'] or '-'}, seed {_n(s['seed'])}, "
                       f"{s['steps']} steps)"))
    if report["relation"]:
        out.print(line(f"  {report['relation']}"))
    for k, v in report["config_differs"].items():
        if k == "policy" and isinstance(v, dict):
            for p, (x, y) in v.items():
                out.print(line(f"  policy.{p}: {json.dumps(x)} | {json.dumps(y)}"))
        else:
            out.print(line(f"  {k}: {json.dumps(v[0])} | {json.dumps(v[1])}"))
    for note in report["notes"]:
        out.print(line(("note: ", "dim"), note))
    div = report["first_divergence"]
    if div is None:
        out.print(line(("no divergence", "green"), f": the {report['aligned_steps']} steps "
                       "are the same"))
    else:
        out.print(line((f"first divergence at step {div['step']}", "bold yellow"),
                       f" (differs: {', '.join(div['differs'])}; the {div['step']} steps "
                       "before are the same)"))
        for side in ("a", "b"):
            out.print(_step_line(side, div[side]))
            if div[side]:
                for row in _edge_lines(div[side]["edges"]):
                    out.print(row)
    oc = report["outcomes"]
    if not oc["differs"]:
        out.print(line("outcomes: the same"))
    else:
        out.print(line("outcomes differ:"))
        for name in oc["differs"]:
            if name.startswith("corrections."):
                lvl = name.split(".", 1)[1]
                x, y = oc["a"]["corrections"][lvl], oc["b"]["corrections"][lvl]
            else:
                x, y = oc["a"][name], oc["b"][name]
            out.print(line(f"  {pad(name, 16)} {pad(_n(x), 12)} | {_n(y)}"))
    if args.json is not None:
        atomic_write(args.json, json.dumps(to_jsonable(report), indent=1) + "\n",
                     error=ConfigError)
        out.print(line(f"diff: {args.json}"))
    return 0 if div is None else 1


# -- hecg plot ------------------------------------------------------------------------------
def plot_command(args) -> int:
    """``hecg plot SESSION --out FILE.png|svg``."""
    from hecg.records.session import read_session
    from hecg.research.timeline import error_timeline, figure_format, write_timeline

    fmt = figure_format(args.out, getattr(args, "format", None))
    _out_path("--out", args.out, [args.session])
    s = read_session(args.session)
    write_timeline(s, args.out, fmt)
    pts = error_timeline(s)
    fails = sum(p.failed for p in pts)
    out.print(line(f"{args.out}: error timeline of {len(pts)} steps ({fails} failures)"))
    return 0


# -- hecg sessions --------------------------------------------------------------------------
def _g(x: float | None) -> str:
    """A rate or a scale as the sessions table shows it (``-``: not recorded)."""
    return "-" if x is None else f"{x:g}"


OUTCOME_STYLE = {"success": "green", "failure": "red"}


#: the settings a sweep varies, each a column where the listed sessions differ in it (a
#: session that names no world profile ran the ideal world)
SETTINGS = (("faults", lambda s: _g(s.fault_rate)), ("scale", lambda s: _g(s.threshold_scale)),
            ("world", lambda s: "ideal" if s.world == s.env else s.world))


def shared_settings(sessions) -> dict[str, str]:
    """The settings the listed sessions have alike where they record them (no column of
    their own: the closing line names them), ``name -> value``.

    >>> from hecg.records.sessions_index import SessionInfo
    >>> shared_settings([SessionInfo("a", fault_rate=0.3), SessionInfo("b")])
    {'faults': '0.3', 'world': 'ideal'}
    """
    out = {}
    for name, value in SETTINGS:
        seen = {value(s) for s in sessions} - {"-"}
        if len(seen) == 1:
            out[name] = seen.pop()
        elif not seen:
            out[name] = "-"
    return {k: v for k, v in out.items() if v != "-"}


def sessions_table(sessions) -> Table:
    """The sessions as a table: each column as wide as its widest cell, the path last; the
    settings of a sweep (fault rate, threshold scale, world) a column each where the sessions
    differ in them (:func:`shared_settings`: the others); on a terminal narrower than the
    rows, the path folds inside its column (never past the terminal's edge); in a pipe the
    rows are never wrapped (:mod:`hecg.cli.console`)."""
    table = Table(box=None, pad_edge=False, show_edge=False, header_style="bold",
                  padding=(0, 1, 0, 0))
    varied = {n for n, v in SETTINGS if len({v(s) for s in sessions} - {"-"}) > 1}
    settings = [(n, v) for n, v in SETTINGS if n in varied]
    for name in ("created", "task", "variant", "seed", *(n for n, _ in settings), "outcome",
                 "steps"):
        table.add_column(name, no_wrap=True)
    table.add_column("path", overflow="fold", min_width=12)
    for s in sessions:
        table.add_row(text(s.created[:19].replace("T", " ")), text(s.task_id),
                      text(s.variant), text(_n(s.seed)), *(text(v(s)) for _, v in settings),
                      text(s.outcome, OUTCOME_STYLE.get(s.outcome, "yellow")),
                      text("?" if s.steps is None else s.steps), text(s.path))
    return table


def sessions_command(args) -> int:
    """``hecg sessions [DIR] [--task ID] [--variant V] [--world W] [--outcome O,...] [--json]``."""
    from hecg.records.sessions_index import list_sessions

    outcomes = [o.strip() for o in (args.outcome or "").split(",") if o.strip()]
    found = list_sessions(args.folder, task=args.task, variant=args.variant, world=args.world,
                          outcome=outcomes)
    if args.json:
        sys.stdout.write(json.dumps(to_jsonable(found.to_json()), indent=1) + "\n")
        return 0
    if found.sessions:
        out.print(sessions_table(found.sessions))
    shared = shared_settings(found.sessions) if found.sessions else {}
    out.print(line(f"{len(found.sessions)} session(s) in {args.folder}"
                   + (" (" + ", ".join(f"{k} {v}" for k, v in shared.items()) + ")"
                      if shared else "")
                   + (f"; {len(found.damaged)} damaged file(s) skipped" if found.damaged
                      else "")))
    for path, why in found.damaged:
        out.print(line(("skipped: ", "dim"), f"{path}: {why}"))
    return 0


# -- hecg graph --format svg|png, --session ---------------------------------------------------
def graph_command(args) -> int:
    """``hecg graph`` for a session's graph (``--session S [--step K]``) or as a picture."""
    from hecg.core.graph import to_dot, to_mermaid
    from hecg.io.safeio import atomic_write
    from hecg.research.graph_draw import graph_drawing, session_drawing, write_graph_image

    image = args.format in ("svg", "png")
    if args.session is not None and args.task is not None:
        raise ConfigError("give --task ID or --session SESSION, not both")
    if args.session is None and args.task is None:
        raise ConfigError("give --task ID (the plan graph of a task) or --session SESSION")
    if args.step is not None and args.session is None:
        raise ConfigError("--step needs --session SESSION")
    if args.step is not None and args.step < 0:
        raise ConfigError(f"--step {args.step}: give a step number, 0 or more (the graph "
                          "after that step)")
    if image and args.out is None:
        raise ConfigError(f"--format {args.format} needs --out FILE")
    if args.out is not None:
        _out_path("--out", args.out, [args.session] if args.session else [])
    if args.session is not None:
        from hecg.records.session import read_session
        from hecg.research.graph_draw import graph_at

        s = read_session(args.session)
        if image:
            drawing = session_drawing(s, args.step)
        else:
            graph = graph_at(s, args.step)
    else:
        from hecg.episodes.episode import EpisodeConfig, build_plan, make_env
        from hecg.episodes.registry import check_task, get_env

        cfg = EpisodeConfig(args.task, env=args.env)
        check_task(args.env, args.task)
        graph, _ = build_plan(cfg, make_env(cfg))
        if image:
            drawing = graph_drawing(graph, title=f"{args.task} "
                                    f"{get_env(args.env).task_name(args.task)}")
    if image:
        write_graph_image(drawing, args.out, args.format)
        counts: dict[str, int] = {}
        for n in drawing.nodes:
            counts[n.status] = counts.get(n.status, 0) + 1
        shown = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
        out.print(line(f"{args.out}: {len(drawing.nodes)} nodes ({shown}), "
                       f"{len(drawing.edges)} edges"))
        return 0
    text = {"json": graph.dumps, "dot": lambda: to_dot(graph),
            "mermaid": lambda: to_mermaid(graph)}[args.format]()
    if args.out:
        atomic_write(args.out, text, error=ConfigError)
    else:
        text = visible(text, multiline=True)
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


# -- hecg export results --------------------------------------------------------------------
def export_results(args) -> int:
    """``hecg export results RESULTS --format csv|parquet --out PATH``."""
    from hecg.io.safeio import atomic_write
    from hecg.records.results import to_dataframe

    _out_path("--out", args.out, [args.results])
    frame = to_dataframe(args.results)
    if args.format == "csv":
        data = frame.to_csv(index=False).encode("utf-8", "surrogateescape")
    else:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ConfigError("--format parquet needs pyarrow (pip install "
                              "'hecg-workbench[export]')") from None
        buf = io.BytesIO()
        frame.to_parquet(buf, index=False)
        data = buf.getvalue()
    atomic_write(args.out, data, error=ConfigError)
    out.print(line(f"{args.out}: {len(frame)} episodes, {len(frame.columns)} columns"))
    return 0


__all__ = ["diff_command", "plot_command", "sessions_command", "graph_command",
           "export_results"]
