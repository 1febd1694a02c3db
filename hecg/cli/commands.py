"""What each ``hecg`` sub-command does (argument parsing is in :mod:`hecg.cli.main`)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from hecg.cli.console import console
from hecg.cli.formatting import level_counts, step_report
from hecg.core.events import StepEvent
from hecg.exceptions import ConfigError, HECGError
from hecg.io.termtext import line, pad, visible
from hecg.vocab import AnswerKind

if TYPE_CHECKING:
    from hecg.core.events import HumanAnswer

# the terminal's width on a terminal; never wrapped in a file or a pipe (hecg.cli.console)
out = console()
err = console(stderr=True)


# -- printing steps -------------------------------------------------------------------------
def print_step(ev: StepEvent, console: Console = out) -> None:
    """One line per step, then the edge probabilities of a decision
    (:func:`hecg.cli.formatting.step_report`: the numbers as every front end shows them).

    The names in it come from plan graphs, sessions and the answers of models: each is
    shown as it is (never read as markup, control characters made visible).
    """
    for parts in step_report(ev):
        console.print(line(*parts))


def print_result(res, console: Console = out) -> None:
    g = res.goal
    console.print(line(
        (res.task_id, "bold"),
        f" {res.variant} seed {res.seed}: state {res.state}, goals "
        f"{g['node_met'] + g['edge_met'] + g['action_met']}/"
        f"{g['node_total'] + g['edge_total'] + g['action_total']}"
        f" ({'success' if g['success'] else 'not reached'}), {res.steps} steps, "
        f"{res.failures} failures, corrections {level_counts(res.corrections)}, "
        f"{res.escalations} escalations"))
    if g.get("unmet"):
        console.print(line("  unmet: " + "; ".join(map(str, g["unmet"]))))
    if res.world != "ideal":
        console.print(line(f"  world {res.world}: ended by {res.end_reason}, "
                           f"{res.robot_time:.0f} robot s"))
    if res.llm_calls or res.phi_missing:
        extra = f", {res.phi_missing} without a recorded Phi" if res.phi_missing else ""
        console.print(line(f"  LLM calls: {res.llm_calls} ({res.llm_cached} answered by the "
                           f"cache, {res.llm_calls - res.llm_cached} by the model){extra}"))
    if res.session:
        console.print(line(f"  session: {res.session}"))


# -- L4 on a terminal -----------------------------------------------------------------------
def read_answer(text: str, esc, edges) -> HumanAnswer:
    """The answer typed at the L4 prompt, or a :class:`ConfigError` saying why it is none.

    ``edges`` are the outgoing edges of the failed node (what ``alternative`` may take).

    Examples
    --------
    >>> from types import SimpleNamespace as N
    >>> esc = N(node="n4", options=["retry", "alternative", "abort"])
    >>> edges = [N(key="n4->n5:main", kind="main", handler=None, target="n5")]
    >>> read_answer("alternative n4->n5:main", esc, edges).edge
    'n4->n5:main'
    >>> read_answer("alternative foo", esc, edges)
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: 'foo' is not an outgoing edge of 'n4'; the edge keys: n4->n5:main
    >>> read_answer("skip", esc, edges)
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: 'skip' is not possible here; answer one of: retry, alternative, abort
    """
    from hecg.core.events import HumanAnswer

    kind, _, rest = text.strip().partition(" ")
    rest = rest.strip()
    if kind not in esc.options:
        raise ConfigError(f"{kind!r} is not possible here; answer one of: "
                          f"{', '.join(map(str, esc.options))}")
    if kind == AnswerKind.ALTERNATIVE:
        keys = [e.key for e in edges]
        if not keys:
            raise ConfigError(f"{esc.node!r} has no outgoing edge to take")
        if rest not in keys:
            said = f"{rest!r} is not an outgoing edge of {esc.node!r}" if rest else \
                "'alternative' needs the key of the edge to take"
            raise ConfigError(f"{said}; the edge keys: {', '.join(keys)}")
        return HumanAnswer(AnswerKind.ALTERNATIVE, edge=rest)
    if kind == AnswerKind.REPLAN:
        return HumanAnswer(AnswerKind.REPLAN, hint=rest or None)
    return HumanAnswer(kind)


def terminal_human(esc, edges=(), read=None) -> HumanAnswer:
    """Ask the L4 question on the terminal until the answer is one that can be carried out.

    The prompt lists the possible answers and the keys of the failed node's outgoing edges;
    a bad answer (an unknown word, an edge that is not there) says why and asks again.
    End of input aborts.
    """
    from hecg.core.events import HumanAnswer

    read = read or sys.stdin.readline
    err.print(line(("L4 escalation", "magenta"), f" at {esc.node} ({esc.action}): {esc.reason}"))
    for h in esc.history[-5:]:
        err.print(line(f"  step {h.get('step')}: {h.get('action')} -> {h.get('type')} "
                       f"{h.get('message')}"))
    if AnswerKind.ALTERNATIVE in esc.options:
        for e in edges:
            err.print(line(f"  edge {e.key}: {e.kind}/{e.handler or '-'} -> {e.target}"))
    forms = {AnswerKind.ALTERNATIVE: "alternative EDGE_KEY", AnswerKind.REPLAN: "replan [HINT]"}
    prompt = f"answer ({' | '.join(forms.get(o, str(o)) for o in esc.options)}): "
    while True:
        err.print(line(prompt), end="")
        answer = read()
        if not answer:
            return HumanAnswer(AnswerKind.ABORT)
        try:
            return read_answer(answer, esc, edges)
        except ConfigError as exc:
            err.print(line(f"  {exc}; asked again"))


# -- commands -------------------------------------------------------------------------------
def _who_answers(name: str, host: str | None) -> str:
    """Which model the automatic ``--llm`` chose, and why.

    >>> _who_answers("embedded:gemma3", "127.0.0.1:9")
    'embedded:gemma3 answers (no Ollama server with a model at 127.0.0.1:9)'
    """
    from hecg.llm.ollama_backend import resolve_host

    where = resolve_host(host)
    if name.startswith("ollama:"):
        return f"{name} answers (the Ollama server at {where})"
    return f"{name} answers (no Ollama server with a model at {where})"


def _note_experience(args) -> None:
    """Refuse a missing ``--experience`` file under retrieval; say once when there is none."""
    from hecg.ccgr.retrieval import check_experience

    note = check_experience(args.retrieval, args.experience, learn=bool(args.learn))
    if note:
        err.print(line(note), soft_wrap=True)


def cmd_run(args) -> int:
    from hecg.core.executor import Executor
    from hecg.core.graph import PlanGraph, check, made_for
    from hecg.core.human import AutoHuman, run_answered
    from hecg.episodes.episode import (
        EpisodeConfig,
        SessionRecorder,
        make_env,
        make_policy,
        session_header,
        start_episode,
    )
    from hecg.episodes.llm_setup import llm_options
    from hecg.episodes.registry import check_task
    from hecg.records.session import SessionWriter, new_session_path

    llm = llm_options(args, resolve=True)     # an automatic choice pinned, and said
    if args.llm is None and llm["llm"] not in (None, "none"):
        out.print(line(f"llm: {_who_answers(llm['llm'], args.ollama_host)}"), soft_wrap=True)
    cfg = EpisodeConfig(args.task, args.variant, args.seed, args.fault_rate, args.faults,
                        args.hardware_rate, args.plans, args.threshold_scale,
                        prompts=args.prompts, retrieval=args.retrieval,
                        experience=args.experience, **llm, env=args.env,
                        policy=args.policy, world=args.world, operator=args.operator,
                        method_params=dict(getattr(args, "method_params", None) or {}))
    if args.learn and not args.experience:
        raise ConfigError("--learn needs --experience PATH (the file to add the episode to)")
    if args.learn and os.path.exists(args.experience) \
            and not os.stat(args.experience).st_mode & 0o222:
        raise ConfigError(f"--experience {args.experience} is read-only; --learn cannot add "
                          f"to it")
    check_task(args.env, args.task)
    _note_experience(args)
    ep = None

    def ask(esc):   # the failed node's edges in the graph the executor runs now
        edges = ep.executor.graph.out_edges(esc.node) if esc.node else []
        return terminal_human(esc, edges)

    human = ask if sys.stdin.isatty() and args.operator is None else AutoHuman()
    ep = start_episode(cfg, args.sessions, record=args.graph is None and not args.no_session,
                       human=human)
    if args.graph is not None:
        graph = PlanGraph.read(args.graph)
        task = made_for(graph)
        if task is not None and task != cfg.task_id:
            raise ConfigError(f"plan graph {args.graph} was made for task {task}, not "
                              f"{cfg.task_id} (run it with --task {task})")
        env = make_env(cfg)
        graph = check(graph, env.action_vocabulary())
        observers = []
        writer = None
        if not args.no_session:
            writer = SessionWriter(new_session_path(args.sessions, cfg.task_id, cfg.variant,
                                                    cfg.seed), session_header(cfg, graph, env))
            observers.append(SessionRecorder(writer))
        ep.executor = Executor(graph, env, make_policy(cfg), planner=ep.executor.planner,
                               observers=observers)
        ep.writer = writer
    ex = ep.executor
    try:
        for ev in run_answered(ex, human, ep.operator):   # escalate, then the answer
            if not args.quiet:
                print_step(ev)
    except BaseException:
        if ep.writer is not None and not ep.writer.closed:
            ep.writer.close({"status": "aborted"})
        raise
    res = ep.close()
    print_result(res)
    if args.learn:
        from hecg.ccgr.store import updating

        path = Path(args.experience)
        with updating(path) as xg:     # a store's transaction, or a JSON file's lock
            xg.add_executor(ex)
            cases = xg.n_cases
        out.print(line(f"  experience: {path} ({cases} failure cases)"))
    return 0 if res.goal["success"] else 1


def cmd_replay(args) -> int:
    from hecg.records.session import read_session
    from hecg.research.replay import SessionReplayer, step_events

    s = read_session(args.session)
    if not args.check:
        for ev in step_events(s):   # every record checked before the first is printed
            print_step(ev)
        status = s.footer.get("status") if s.footer else "no footer (interrupted)"
        out.print(line(f"{len(s.steps)} steps; {status}"
                       + ("; torn last line dropped" if s.torn else "")))
        return 0
    r = SessionReplayer.from_session(s)
    n = 0
    for ev in r.events(check=True):
        n += 1
        if not args.quiet:
            print_step(ev)
    out.print(line(("replay check passed", "green"), f": {n} steps, every decision and state hash matches"
                   + ("; torn last line dropped" if s.torn else "")))
    return 0


def cmd_bench(args) -> int:
    from hecg.core.params import PolicyParams
    from hecg.episodes.llm_setup import llm_options
    from hecg.episodes.registry import check_tasks, get_env
    from hecg.research.bench import bench, parse_variants, read_task_file, sweep_session_dir
    from hecg.research.pool import make_runner
    from hecg.research.sweep import check_options

    if args.workers < 1:
        raise ConfigError("--workers must be at least 1")
    if args.limit is not None and args.limit < 1:
        raise ConfigError("--limit must be at least 1")
    tasks = check_tasks(args.env, read_task_file(args.tasks) if args.tasks
                        else get_env(args.env).task_ids())
    tasks = tasks[: args.limit] if args.limit else tasks
    variants = parse_variants(args.variants)
    method_params = dict(getattr(args, "method_params", None) or {})
    if method_params:
        from hecg.methods.registry import factory

        declared = {k for v in variants for k in (getattr(factory(v), "OPTIONS", None) or {})}
        unknown = sorted(set(method_params) - declared)
        if unknown:
            raise ConfigError(f"--method-param {unknown[0]}: no method of --variants "
                              f"({', '.join(variants)}) has that parameter")
    rates = args.fault_rates or [args.fault_rate if args.fault_rate is not None else 0.0]
    policy = PolicyParams.load(args.policy) if args.policy else None   # read once
    from hecg.envs.world import resolve_world

    world = resolve_world(args.world)                                     # read once

    ratings = None
    if getattr(args, "ratings", None) is not None:
        from hecg.research.rating.report import load_report

        ratings = load_report(args.ratings)                                # read once
    check_options(args.results, args.resume, args.learn, args.experience, not args.no_sessions)
    _note_experience(args)
    session_dir = sweep_session_dir(args.sessions, args.no_sessions, args.results, args.resume)
    if session_dir is not None and session_dir.exists() and not session_dir.is_dir():
        raise ConfigError(f"--sessions {session_dir} is a file, not a folder")
    n = len(tasks) * len(variants) * len(args.seeds) * len(rates) * len(args.threshold_scale)
    _refuse_recorded("--json", args.json, [args.results, args.experience])
    plots = getattr(args, "plots", None)
    if plots is not None:
        if plots.exists() and not plots.is_dir():
            raise ConfigError(f"--plots {plots} is a file, not a folder")
        from hecg.io.safeio import missing_folder_problem

        why = missing_folder_problem(plots)
        if why is not None:
            raise ConfigError(f"--plots {plots}: {why}")
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            raise ConfigError("--plots needs matplotlib (pip install 'hecg-workbench[notebook]')")
    llm = llm_options(args, resolve=True)   # a bad model, cache or --phi fails here
    runner = make_runner(args.workers, args.ray)
    if args.ray is not None:
        runner.connect()   # a missing ray or a silent head fails here, in one line
        out.print(line(f"ray: {runner.cluster()}"))    # which cluster runs the episodes
    notes: list[str] = []
    try:
        with Progress(TextColumn("bench"), BarColumn(), MofNCompleteColumn(),
                      TimeRemainingColumn(), console=err, transient=False) as prog:
            bar = prog.add_task("episodes", total=n)
            result = bench(tasks, variants, args.seeds, rates, args.threshold_scale,
                           args.faults, args.hardware_rate, args.workers, session_dir,
                           on_result=lambda _: prog.advance(bar), plans=args.plans,
                           prompts=args.prompts, retrieval=args.retrieval,
                           experience=args.experience, runner=runner, results=args.results,
                           resume=args.resume, learn=args.learn, notes=notes,
                           llm=llm, env=args.env, policy=policy,
                           world=world, operator=args.operator, method_params=method_params)
    finally:
        runner.close()
    for note in notes:
        out.print(line(note))
    from hecg.research.bench_tables import print_bench

    print_bench(result, out, tasks=len(tasks), seeds=len(args.seeds),
                scales=len(args.threshold_scale))
    from hecg.research.bench import llm_line

    said = llm_line(result.get("llm") or {})
    if said:
        out.print(line(said))
    raised = [r for r in result["episodes"] if r.get("method_error")]
    if raised:
        first = raised[0]
        out.print(line(f"method errors: {len(raised)} episode(s) ended FAILED because their "
                       f"method raised; first {first['variant']} {first['task_id']} seed "
                       f"{first['seed']}: {first['method_error']}"))
    if getattr(args, "tables", True):
        from hecg.research.report import paper_tables, print_reports

        print_reports(paper_tables(result["episodes"], ratings=ratings), out)
    if args.json is not None:   # a temporary file renamed into place; never over a session
        from hecg.io.safeio import atomic_write

        atomic_write(args.json, json.dumps(result, indent=1, default=str), error=ConfigError)
        out.print(line(f"results: {args.json}"))
    if plots is not None:
        from hecg.research.plots import write_plots

        skipped: list[str] = []
        try:
            written = write_plots(result, plots, on_skip=skipped.append)
        except OSError as exc:
            raise ConfigError(f"cannot write the plots into {plots}: {exc.strerror}") from None
        for path in written:
            out.print(line(f"plot: {path}"))
        for note in skipped:
            out.print(line(f"plot skipped: {note}"))
    if session_dir:
        out.print(line(f"sessions: {session_dir}"))
    return 0


def cmd_bench_ccgr(args) -> int:
    from hecg.research.ccgr_bench import run_parsed

    return run_parsed(args)


def cmd_tasks(args) -> int:
    from hecg.episodes.registry import get_env

    family = get_env(args.env)
    q = args.search.strip().lower()
    found = [(tid, family.task_name(tid)) for tid in family.task_ids()]
    found = [(tid, name) for tid, name in found if q in tid.lower() or q in name.lower()]
    if not found:
        raise ConfigError(f"no {args.env} task matches {args.search.strip()!r}: search by a "
                          "task id or a word of its name (`hecg tasks` lists them all)")
    width = max(10, *(len(visible(tid)) for tid, _ in found))   # the longest id sets it
    for tid, name in found:
        out.print(line(f"{pad(tid, width)} {name}"))
    return 0


def cmd_emc(args) -> int:
    from hecg.core.emc import ErrorMatrix

    sys.stdout.write(ErrorMatrix.default().render())
    return 0


#: the format of ``hecg graph --out FILE`` named by the file's suffix
GRAPH_SUFFIXES = {".json": "json", ".dot": "dot", ".gv": "dot", ".mmd": "mermaid",
                  ".mermaid": "mermaid", ".svg": "svg", ".png": "png"}


def graph_format(fmt: str | None, out: Path | None) -> str:
    """The format ``hecg graph`` writes: ``fmt`` (``--format``), else the one the suffix of
    ``out`` names, else ``json``.

    Raises
    ------
    ConfigError
        ``fmt`` and the suffix of ``out`` name different formats.

    Examples
    --------
    >>> graph_format(None, Path("plan2.png")), graph_format(None, None)
    ('png', 'json')
    >>> graph_format("dot", Path("plan.gv")), graph_format(None, Path("plan.txt"))
    ('dot', 'json')
    """
    named = GRAPH_SUFFIXES.get(out.suffix.lower()) if out is not None else None
    if fmt is None:
        return named or "json"
    if named is not None and named != fmt:
        raise ConfigError(f"--format {fmt} does not match --out {out} (a {named} file name); "
                          f"leave --format out or give a matching name")
    return fmt


def cmd_graph(args) -> int:
    from hecg.core.graph import to_dot, to_mermaid
    from hecg.episodes.episode import EpisodeConfig, build_plan, make_env
    from hecg.episodes.registry import check_task

    args.format = graph_format(getattr(args, "format", None), getattr(args, "out", None))

    # a session's graph, or a picture: hecg.cli.research_commands
    if getattr(args, "session", None) is not None or getattr(args, "format", "") in (
            "svg", "png") or getattr(args, "task", None) is None \
            or getattr(args, "step", None) is not None:
        from hecg.cli.research_commands import graph_command

        return graph_command(args)
    _refuse_recorded("--out", args.out)
    cfg = EpisodeConfig(args.task, env=args.env)
    check_task(args.env, args.task)
    graph, _ = build_plan(cfg, make_env(cfg))
    text = {"json": graph.dumps, "dot": lambda: to_dot(graph),
            "mermaid": lambda: to_mermaid(graph)}[args.format]()
    if args.out:   # a temporary file renamed into place; never over a session
        from hecg.io.safeio import atomic_write

        atomic_write(args.out, text, error=ConfigError)
    else:
        text = visible(text, multiline=True)   # names in DOT / Mermaid labels
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return 0


def cmd_validate(args) -> int:
    from hecg.core.graph import PlanGraph, validate
    from hecg.envs.virtualhome import action_vocabulary

    problems = validate(PlanGraph.read(args.graph), action_vocabulary())
    if problems:
        what = visible(f"{args.graph}: invalid plan graph: {'; '.join(problems)}")
        sys.stderr.write(f"hecg: error: {what}\n")
        return 1
    out.print(line(f"{args.graph}: valid"))
    return 0


def cmd_export(args) -> int:
    from hecg.records.export import export_annotations, export_mcap

    if args.export_what == "results":
        from hecg.cli.research_commands import export_results

        return export_results(args)
    if args.export_what == "phi":
        from hecg.llm.phi_record import phi_records, write_phi_file
        from hecg.records.export import check_out

        target = check_out(args.out, args.sessions)
        records, counts = phi_records(args.sessions)
        n = write_phi_file(target, records)
        extra = ""
        if counts["without_context"]:
            extra += (f"; {counts['without_context']} Phi exchange(s) without a decision "
                      f"context (recorded by an earlier hecg) left out")
        if counts["conflicts"]:
            extra += (f"; {counts['conflicts']} context(s) met again with other ratings "
                      f"(the first kept)")
        out.print(line(f"{args.out}: {n} decision context(s) from {counts['exchanges']} Phi "
                       f"exchange(s) in {counts['sessions']} session(s){extra}"))
        return 0
    if args.export_what == "annotations":
        n = export_annotations(args.sessions, args.format, args.out)
        out.print(line(f"{args.out}: {n} annotated steps from {len(args.sessions)} session(s)"))
    else:
        n = export_mcap(args.session, args.out)
        out.print(line(f"{args.out}: {n} MCAP messages"))
    return 0


def cmd_diff(args) -> int:
    from hecg.cli.research_commands import diff_command

    return diff_command(args)


def cmd_plot(args) -> int:
    from hecg.cli.research_commands import plot_command

    return plot_command(args)


def cmd_sessions(args) -> int:
    from hecg.cli.research_commands import sessions_command

    return sessions_command(args)


def _refuse_recorded(option: str, path: Path | None, inputs=()) -> None:
    """An output option that may not be written fails before any work is done
    (:func:`hecg.io.safeio.output_path`)."""
    from hecg.io.safeio import output_path

    if path is not None:
        output_path(option, path, inputs=inputs, error=ConfigError)



__all__ = ["cmd_run", "cmd_replay", "cmd_bench", "HECGError"]
