"""The ``hecg`` command: run, replay, bench, and small inspection tools.

Every error a user can cause ends in one line on stderr and a non-zero exit status.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import sys
from pathlib import Path

from hecg.exceptions import ConfigError, HECGError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        from hecg.io.termtext import visible  # the arguments may hold anything

        sys.stderr.write(f"hecg: error: {visible(message)} (see {self.prog} --help)\n")
        raise SystemExit(2)


def seed_list(text: str) -> list[int]:
    """``1,2,5`` or ``1-5`` (inclusive) or a mix: ``1-3,7``."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad seed list {text!r} (use 1,2,3 or 1-5)") from None
    if not out:
        raise argparse.ArgumentTypeError("empty seed list")
    return out


def _rate(text: str) -> float:
    try:
        r = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0.0 <= r <= 1.0:
        raise argparse.ArgumentTypeError(f"a rate must be within 0..1, got {r}")
    return r


def _rates(text: str) -> list[float]:
    return [_rate(t) for t in text.split(",") if t.strip()]


def _scales(text: str) -> list[float]:
    try:
        vals = [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad threshold scale list {text!r}") from None
    if not vals or any(v <= 0 for v in vals):
        raise argparse.ArgumentTypeError("threshold scales must be positive numbers")
    return vals


def _faults(text: str) -> dict[str, float]:
    from hecg.envs.faults import parse_faults

    try:
        return parse_faults(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def method_name(text: str) -> str:
    """A recovery method's name (``--variant``), or one error line naming the methods."""
    from hecg.methods.registry import check_method

    try:
        check_method(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def method_names_arg(text: str) -> str:
    """A comma list of method names (``--variants``), each checked."""
    for name in (t.strip() for t in text.split(",")):
        if name:
            method_name(name)
    return text


class MethodParam(argparse.Action):
    """``--method-param KEY=VALUE``, repeatable: the recovery method's own parameters."""

    def __call__(self, parser, namespace, values, option_string=None):
        key, sep, value = str(values).partition("=")
        if not sep or not key.strip():
            parser.error(f"argument {option_string}: expected KEY=VALUE, got {values!r}")
        params = dict(getattr(namespace, self.dest, None) or {})
        params[key.strip()] = value.strip()
        setattr(namespace, self.dest, params)


def episode_options(p: argparse.ArgumentParser) -> None:
    """Add the options that configure an episode (``hecg run``, ``hecg bench``, ``hecg-tui``)."""
    p.add_argument("--method-param", action=MethodParam, dest="method_params", default={},
                   metavar="KEY=VALUE",
                   help="a parameter of the recovery method (--variant), e.g. k=3 for "
                        "retry_replan; repeatable (see docs/methods.md)")
    p.add_argument("--env", default="virtualhome", metavar="NAME",
                   help="environment: virtualhome (default) or a registered one, e.g. tabletop "
                        "(see `hecg tasks --env NAME`)")
    p.add_argument("--plans", default="gold", metavar="gold|PATH",
                   help="plan source: gold (the dataset's programs) or a file of recorded LLM "
                        "answers in EAI's format (<model>_outputs.json)")
    p.add_argument("--prompts", default=None, metavar="PATH",
                   help="the prompts of the recorded answers (helm_prompts.json; default: "
                        "beside the answers' folder)")
    p.add_argument("--fault-rate", type=_rate, default=0.0, metavar="R",
                   help="fault probability per step, spread over the recoverable kinds")
    p.add_argument("--faults", type=_faults, default={}, metavar="KIND=RATE,...",
                   help="fault rates kind by kind (overrides --fault-rate)")
    p.add_argument("--hardware-rate", type=_rate, default=0.0, metavar="R",
                   help="hardware fault probability per step (needs a human; default 0)")
    p.add_argument("--retrieval", choices=("none", "ccgr", "flat"), default="none",
                   help="experience retrieval at decision points (CCGR, or the flat baseline)")
    p.add_argument("--experience", default=None, metavar="PATH",
                   help="experience graph file read by retrieval (and added to by `hecg run "
                        "--learn`)")
    p.add_argument("--planner", choices=("gold", "recorded", "llm"), default=None,
                   help="who plans: gold programs, recorded answers (--plans PATH) or a "
                        "language model (default: recorded with --plans PATH, else gold)")
    p.add_argument("--llm", default=None, metavar="ollama:MODEL|embedded[:NAME]|none",
                   help="the model for --planner llm and Phi (default with --planner llm: "
                        "Ollama if a server answers, else the embedded model)")
    p.add_argument("--model", default=None, help="model name when --llm does not give one")
    p.add_argument("--ollama-host", default=None, metavar="HOST:PORT",
                   help="Ollama server (default $OLLAMA_HOST or 127.0.0.1:11434)")
    p.add_argument("--llm-timeout", type=float, default=None, metavar="S",
                   help="seconds each LLM call may take (default: Ollama 60, embedded 600)")
    p.add_argument("--llm-cache", default=None, metavar="PATH|off",
                   help="the answer cache of every model call (an SQLite file shared by "
                        "processes; default $XDG_CACHE_HOME/hecg/llm-answers.sqlite); off: "
                        "ask the model every time")
    p.add_argument("--phi", default=None, metavar="PHI.jsonl",
                   help="score decisions with the Phi ratings of this recorded-Phi file "
                        "(`hecg export phi`), no model; a context it lacks gets Phi = 0 "
                        "and is counted (phi_missing)")
    p.add_argument("--verbose", "-v", action="store_true",
                   help="show the log lines of the libraries (llama.cpp) and of hecg on "
                        "stderr")
    p.add_argument("--policy", default=None, metavar="PATH.json",
                   help="policy parameters (weights, temperature, handler costs, value and risk "
                        "constants, budgets, retrieval weights, EMC tables) from this file; "
                        "keys left out keep their defaults (see the README)")
    p.add_argument("--world", default="ideal", metavar="ideal|realistic|PATH.toml",
                   help="world profile: ideal (default: transient faults, seen where they "
                        "happen), realistic (partial observability, lasting faults, "
                        "consequences, a robot-time budget) or a profile file of one's own")
    p.add_argument("--operator", default=None, metavar="NAME|PATH.toml",
                   help="a simulated operator answers the L4 escalations and overrides the "
                        "policy by its stated rules (shipped: careful; see hecg/core/operator.py)")


def build_parser() -> argparse.ArgumentParser:
    from hecg import __version__
    from hecg.core.policy import VARIANTS as VARIANTS_DEFAULT
    from hecg.methods.registry import method_names

    p = _Parser(prog="hecg", description="Hierarchical Error-Corrective Graph execution")
    p.add_argument("--version", action="version", version=f"hecg {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("run", help="run one episode headless, printing each step")
    r.add_argument("--task", required=True, help="task id (see `hecg tasks`)")
    episode_options(r)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--variant", default="full", type=method_name, metavar="METHOD",
                   help="the recovery method: one of HECG's variants or a peer ("
                        + ", ".join(method_names()) + ")")
    r.add_argument("--threshold-scale", type=float, default=1.0)
    r.add_argument("--graph", type=Path, help="run this plan graph JSON instead of building one")
    r.add_argument("--sessions", type=Path, default=None, help="session folder (default sessions/)")
    r.add_argument("--no-session", action="store_true", help="do not record a session")
    r.add_argument("--quiet", "-q", action="store_true", help="print only the summary")
    r.add_argument("--learn", action="store_true",
                   help="add this episode to the --experience graph file afterwards")

    rp = sub.add_parser("replay", help="replay a recorded session headless")
    rp.add_argument("session", type=Path)
    rp.add_argument("--check", action="store_true",
                    help="re-execute and verify every state hash; non-zero exit on a mismatch")
    rp.add_argument("--quiet", "-q", action="store_true")

    b = sub.add_parser("bench", help="variants x tasks x seeds x fault rates")
    b.add_argument("--tasks", type=Path, help="file with one task id per line (default: all)")
    b.add_argument("--limit", type=int, default=None, help="use only the first N tasks")
    b.add_argument("--variants", default=",".join(VARIANTS_DEFAULT), type=method_names_arg,
                   help=f"comma list of recovery methods from {', '.join(method_names())} "
                        f"(default HECG's variants)")
    b.add_argument("--seeds", type=seed_list, default=[0], help="comma list or range, e.g. 1-5")
    episode_options(b)
    b.set_defaults(fault_rate=None)
    b.add_argument("--fault-rates", type=_rates, default=None, metavar="R,...",
                   help="several fault rates (a sweep)")
    b.add_argument("--threshold-scale", type=_scales, default=[1.0], metavar="S,...")
    b.add_argument("--workers", type=int, default=1, help="process pool size")
    b.add_argument("--ray", default=None, metavar="auto|HOST:PORT",
                   help="run the episodes on Ray: a cluster's head, or auto (find one on this "
                        "machine or start a local one); needs ray")
    b.add_argument("--results", type=Path, default=None, metavar="PATH",
                   help="stream one row per finished episode to this JSONL file")
    b.add_argument("--resume", action="store_true",
                   help="continue --results: skip the episodes already in it")
    b.add_argument("--learn", action="store_true",
                   help="after the sweep, merge its episodes into the --experience file")
    b.add_argument("--sessions", type=Path, default=None,
                   help="session folder (default sessions/bench-<timestamp>/)")
    b.add_argument("--no-sessions", action="store_true", help="record no sessions")
    b.add_argument("--json", type=Path, default=None, help="write the results here")
    b.add_argument("--plots", type=Path, default=None, metavar="DIR",
                   help="write the figures (PNG) into this folder; needs matplotlib")
    b.add_argument("--tables", action=argparse.BooleanOptionalAction, default=True,
                   help="print the paper-shaped tables after the summary (default: on)")
    b.add_argument("--ratings", type=Path, default=None, metavar="REPORT.json",
                   help="a rating campaign's report (hecg rate report --json): the policy "
                        "ablation table shows its semantic consistency")

    bc = sub.add_parser("bench-ccgr", help="retrieval latency of CCGR against a brute-force "
                                           "scan on a large experience graph",
                        description="Retrieval latency of CCGR against a brute-force scan on "
                                    "an experience graph built from real episodes.")
    from hecg.research.ccgr_bench import add_options as bench_ccgr_options

    bench_ccgr_options(bc)

    t = sub.add_parser("tasks", help="list task ids and names")
    t.add_argument("search", nargs="?", default="", help="filter by id or name")
    t.add_argument("--env", default="virtualhome", metavar="NAME",
                   help="environment whose tasks to list (default virtualhome)")

    sub.add_parser("emc", help="print the error signature table and the error matrix")

    g = sub.add_parser("graph", help="build and export a task's plan graph, or draw a "
                                     "session's with its node statuses")
    g.add_argument("--task", default=None, help="the task whose plan graph to build")
    g.add_argument("--session", type=Path, default=None, metavar="SESSION",
                   help="a recorded session: its plan graph, node statuses from the log")
    g.add_argument("--step", type=int, default=None, metavar="K",
                   help="with --session: the graph after step K (default: the last)")
    g.add_argument("--env", default="virtualhome", metavar="NAME",
                   help="environment of the task (default virtualhome)")
    g.add_argument("--format", choices=("json", "dot", "mermaid", "svg", "png"),
                   default=None, help="default: from the suffix of --out (.json, .dot/.gv, "
                                      ".mmd/.mermaid, .svg, .png), else json")
    g.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write here (default: standard output); a suffix that names another "
                        "format than --format is refused")

    v = sub.add_parser("validate", help="validate a plan graph JSON file")
    v.add_argument("graph", type=Path)

    x = sub.add_parser("export", help="export annotations (jsonl, csv, parquet) or a session "
                                      "(MCAP, for Foxglove)")
    xs = x.add_subparsers(dest="export_what", required=True, parser_class=_Parser)
    xa = xs.add_parser("annotations", help="one row per session, step and node annotated")
    xa.add_argument("sessions", type=Path, nargs="+", metavar="SESSION")
    xa.add_argument("--format", choices=("jsonl", "csv", "parquet"), default="jsonl")
    xa.add_argument("--out", type=Path, required=True, metavar="PATH")
    xm = xs.add_parser("mcap", help="a session and its annotations as MCAP (JSON messages)")
    xm.add_argument("session", type=Path, metavar="SESSION")
    xm.add_argument("--out", type=Path, required=True, metavar="PATH")
    xp = xs.add_parser("phi", help="the Phi ratings sessions hold, by decision context, as "
                                   "a recorded-Phi file (for --phi)")
    xp.add_argument("sessions", type=Path, nargs="+", metavar="SESSION",
                    help="session files or folders of them")
    xp.add_argument("--out", type=Path, required=True, metavar="PHI.jsonl")
    xr = xs.add_parser("results", help="a results file or bench --json file as a table, one "
                                       "row per episode (needs pandas)")
    xr.add_argument("results", type=Path, metavar="RESULTS")
    xr.add_argument("--format", choices=("csv", "parquet"), default="csv")
    xr.add_argument("--out", type=Path, required=True, metavar="PATH")

    d = sub.add_parser("diff", help="compare two sessions of one task: the first step where "
                                    "they part, and how their outcomes differ")
    d.add_argument("a", type=Path, metavar="A")
    d.add_argument("b", type=Path, metavar="B")
    d.add_argument("--json", type=Path, default=None, metavar="OUT",
                   help="write the comparison here as JSON")

    pl = sub.add_parser("plot", help="the error timeline of a session: e per step against "
                                     "eps and eps_max (PNG or SVG)")
    pl.add_argument("session", type=Path, metavar="SESSION")
    pl.add_argument("--out", type=Path, required=True, metavar="FILE.png|svg")
    pl.add_argument("--format", choices=("png", "svg"), default=None,
                    help="default: from the suffix of --out")

    ss = sub.add_parser("sessions", help="list the recorded sessions of a folder, filtered")
    ss.add_argument("folder", type=Path, nargs="?", default=Path("sessions"), metavar="DIR",
                    help="the folder (and its sub-folders; default sessions/)")
    ss.add_argument("--task", default=None, metavar="ID")
    ss.add_argument("--variant", default=None, metavar="V")
    ss.add_argument("--world", default=None, metavar="W",
                    help="a world profile or environment family")
    ss.add_argument("--outcome", default=None, metavar="success|failure|aborted|interrupted",
                    help="one outcome or a comma list")
    ss.add_argument("--json", action="store_true", help="print JSON instead of a table")

    from hecg.learning.cli import add_parser as add_learn

    add_learn(sub)
    from hecg.cli.rating_commands import add_parser as add_rate

    add_rate(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from hecg.cli import commands
    from hecg.cli.logs import setup_logging

    setup_logging(getattr(args, "verbose", False))

    try:
        handler = getattr(args, "handler", None) or \
            getattr(commands, f"cmd_{args.command.replace('-', '_')}")
        return handler(args)
    except HECGError as exc:
        from hecg.io.termtext import visible  # one line, no control character of the input

        sys.stderr.write(f"hecg: error: {visible(exc)}\n")
        return exc.exit_code
    except sqlite3.DatabaseError as exc:      # what no check of an experience store foresaw
        from hecg.io.termtext import visible

        sys.stderr.write(f"hecg: error: an experience store cannot be read: it is damaged "
                         f"({visible(str(exc).splitlines()[0][:120] if str(exc) else exc)})\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("hecg: interrupted; everything recorded so far is on disk\n")
        return 130
    except BrokenPipeError:
        return 1


__all__ = ["main", "build_parser", "episode_options", "json"]
