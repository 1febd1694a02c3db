"""What each ``hecg`` sub-command does (argument parsing is in :mod:`hecg.cli.main`)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from hecg.cli.formatting import step_report
from hecg.core.events import StepEvent
from hecg.exceptions import ConfigError, HECGError
from hecg.io.termtext import line, pad, visible
from hecg.vocab import AnswerKind

# wide enough for the tables when the output is not a terminal (a file, a pipe); no emoji
# codes: `:thumbs_up:` in a name is shown as it is
out = Console(highlight=False, emoji=False, width=None if sys.stdout.isatty() else 160)
err = Console(stderr=True, highlight=False, emoji=False)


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
        f"{res.failures} failures, corrections {res.corrections}, "
        f"{res.escalations} escalations"))
    if g.get("unmet"):
        console.print(line("  unmet: " + "; ".join(map(str, g["unmet"]))))
    if res.world != "ideal":
        console.print(line(f"  world {res.world}: ended by {res.end_reason}, "
                           f"{res.robot_time:.0f} robot s"))
    if res.session:
        console.print(line(f"  session: {res.session}"))


# -- L4 on a terminal -----------------------------------------------------------------------
def terminal_human(esc):
    from hecg.core.events import HumanAnswer

    err.print(line(("L4 escalation", "magenta"), f" at {esc.node} ({esc.action}): {esc.reason}"))
    for h in esc.history[-5:]:
        err.print(line(f"  step {h.get('step')}: {h.get('action')} -> {h.get('type')} "
                       f"{h.get('message')}"))
    while True:
        err.print(line(f"answer [{'/'.join(map(str, esc.options))}] (alternative EDGE_KEY, "
                       "replan HINT): "), end="")
        answer = sys.stdin.readline()
        if not answer:
            return HumanAnswer(AnswerKind.ABORT)
        kind, _, rest = answer.strip().partition(" ")
        try:
            if kind == AnswerKind.ALTERNATIVE:
                return HumanAnswer(AnswerKind.ALTERNATIVE, edge=rest.strip())
            if kind == AnswerKind.REPLAN:
                return HumanAnswer(AnswerKind.REPLAN, hint=rest.strip() or None)
            return HumanAnswer(kind)
        except ConfigError as exc:
            err.print(line(str(exc)))


# -- commands -------------------------------------------------------------------------------
def cmd_run(args) -> int:
    from hecg.core.executor import Executor
    from hecg.core.graph import PlanGraph, check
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

    cfg = EpisodeConfig(args.task, args.variant, args.seed, args.fault_rate, args.faults,
                        args.hardware_rate, args.plans, args.threshold_scale,
                        prompts=args.prompts, retrieval=args.retrieval,
                        experience=args.experience, **llm_options(args), env=args.env,
                        policy=args.policy, world=args.world, operator=args.operator)
    if args.learn and not args.experience:
        raise ConfigError("--learn needs --experience PATH (the file to add the episode to)")
    if args.learn and os.path.exists(args.experience) \
            and not os.stat(args.experience).st_mode & 0o222:
        raise ConfigError(f"--experience {args.experience} is read-only; --learn cannot add "
                          f"to it")
    check_task(args.env, args.task)
    human = terminal_human if sys.stdin.isatty() and args.operator is None else AutoHuman()
    ep = start_episode(cfg, args.sessions, record=args.graph is None and not args.no_session,
                       human=human)
    if args.graph is not None:
        graph = PlanGraph.read(args.graph)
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
    out.print(line(("replay check passed", "green"), f": {n} steps, every state hash matches"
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
    rates = args.fault_rates or [args.fault_rate if args.fault_rate is not None else 0.0]
    policy = PolicyParams.load(args.policy) if args.policy else None   # read once
    from hecg.envs.world import resolve_world

    world = resolve_world(args.world)                                     # read once

    check_options(args.results, args.resume, args.learn, args.experience, not args.no_sessions)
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
    runner = make_runner(args.workers, args.ray)
    if args.ray is not None:
        runner.connect()   # a missing ray or a silent head fails here, in one line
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
                           llm=llm_options(args, resolve=True), env=args.env, policy=policy,
                           world=world, operator=args.operator)
    finally:
        runner.close()
    for note in notes:
        out.print(line(note))
    from hecg.research.bench_tables import print_bench

    print_bench(result, out, tasks=len(tasks), seeds=len(args.seeds))
    if getattr(args, "tables", True):
        from hecg.research.report import paper_tables, print_reports

        print_reports(paper_tables(result["episodes"]), out)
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
    from hecg.research.ccgr_bench import main as bench_main

    argv = ["--nodes", str(args.nodes), "--queries", str(args.queries), "--adds", str(args.adds)]
    if args.json is not None:
        argv += ["--json", str(args.json)]
    if args.store is not None:
        argv += ["--store", str(args.store)]
    return bench_main(argv)


def cmd_tasks(args) -> int:
    from hecg.episodes.registry import get_env

    family = get_env(args.env)
    q = args.search.lower()
    for tid in family.task_ids():
        name = family.task_name(tid)
        if q in tid.lower() or q in name.lower():
            out.print(line(f"{pad(tid, 10)} {name}"))
    return 0


def cmd_emc(args) -> int:
    from hecg.core.emc import ErrorMatrix

    sys.stdout.write(ErrorMatrix.default().render())
    return 0


def cmd_graph(args) -> int:
    from hecg.core.graph import to_dot, to_mermaid
    from hecg.episodes.episode import EpisodeConfig, build_plan, make_env
    from hecg.episodes.registry import check_task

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
