"""The verdict tables of HECG against its peers, from `hecg bench --json` runs.

    python benchmarks/peers_table.py gold=peers-gold.json+ccgr-gold.json \\
        gpt35=peers-gpt35.json+ccgr-gpt35.json ...

Each argument is ``NAME=RUN.json[+CCGR.json]``: a bench run of the methods on one plan
source, and optionally a run of ``full --retrieval ccgr`` on the same episodes (its rows are
shown as ``full + ccgr``). One markdown table per source: each method's TSR, goal SR,
recovery steps and robot seconds with 95 % intervals over tasks
(:func:`hecg.research.stats.ci95`), human answers and replans per episode, and the
differences against ``full`` over the same task and seed with their p-values
(:func:`hecg.research.stats.paired`: TSR, goal SR and recovery steps by a sign-flip
permutation test of the mean difference with the task as the unit; robot seconds by
:func:`hecg.research.stats.signed_rank_test`). ``*`` marks a raw p < 0.05.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hecg.methods.registry import method_names
from hecg.research.bench import summary
from hecg.research.metrics import EpisodeResult
from hecg.research.stats import ci95, match_pairs, paired, signed_rank_test

CCGR = "full + ccgr"


def _p(p) -> str:
    if p is None:
        return "-"
    return ("<0.001" if p < 0.001 else f"{p:.3f}") + ("*" if p < 0.05 else "")


def _ci(v, ci, d=3) -> str:
    lo, hi = (list(ci or []) + [None, None])[:2]
    f = f".{d}f"
    return f"{v:{f}} [{'-' if lo is None else format(lo, f)}, {'-' if hi is None else format(hi, f)}]"


def _delta(d: dict | None, key: str, digits: int = 3) -> str:
    if not d or d.get(f"delta_{key}") is None:
        return "-"
    return f"{d[f'delta_{key}']:+.{digits}f} (p {_p(d.get(f'p_{key}'))})"


def rows_of(paths: list[Path]) -> dict[str, list[dict]]:
    by: dict[str, list[dict]] = {}
    for k, path in enumerate(paths):
        for r in json.loads(path.read_text())["episodes"]:
            v = CCGR if k > 0 else r["variant"]
            by.setdefault(v, []).append(r)
    order = [*method_names(), CCGR]
    return {v: by[v] for v in order if v in by}


def table(name: str, by: dict[str, list[dict]]) -> list[str]:
    full = by["full"]
    n = len(full)
    out = [f"**{name}** ({n} episodes a method):", "",
           "| method | TSR [95 % CI] | goal SR [95 % CI] | recovery steps [95 % CI] | "
           "robot s [95 % CI] | human answers | replans | Δ TSR vs full (p) | "
           "Δ goal SR (p) | Δ recovery steps (p) | Δ robot s (p) |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for v, rs in by.items():
        res = [EpisodeResult.from_json(r) for r in rs]
        s = summary(res)
        per_task: dict[str, list[float]] = {}
        for r in res:
            per_task.setdefault(r.task_id, []).append(r.robot_time)
        robot = sum(r.robot_time for r in res) / len(res)
        vs = paired(full, rs) if v != "full" else None
        pairs = match_pairs(full, rs) if v != "full" else []
        diffs = [float(o["robot_time"]) - float(f["robot_time"]) for f, o in pairs]
        dr = "-" if not diffs else f"{sum(diffs) / len(diffs):+.1f} (p {_p(signed_rank_test(diffs))})"
        out.append(
            f"| {v} | {_ci(s['tsr'], s.get('tsr_ci95'))} | {_ci(s['goal_sr'], s.get('goal_sr_ci95'))} "
            f"| {_ci(s['recovery_steps'], s.get('recovery_steps_ci95'), 2)} "
            f"| {_ci(robot, ci95(per_task), 0)} "
            f"| {sum(r.escalations for r in res) / len(res):.2f} "
            f"| {sum(r.replans for r in res) / len(res):.2f} | {_delta(vs, 'tsr')} "
            f"| {_delta(vs, 'goal_sr')} | {_delta(vs, 'recovery_steps', 2)} | {dr} |")
    ends = []
    for v, rs in by.items():
        count: dict[str, int] = {}
        for r in rs:
            count[r.get("end_reason") or "-"] = count.get(r.get("end_reason") or "-", 0) + 1
        ends.append(f"{v}: " + ", ".join(f"{k} {c}" for k, c in
                                         sorted(count.items(), key=lambda kv: -kv[1])))
    out += ["", "How the episodes ended: " + "; ".join(ends) + ".", ""]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="NAME=RUN.json[+CCGR.json]")
    args = ap.parse_args(argv)
    for arg in args.runs:
        name, _, files = arg.partition("=")
        paths = [Path(p) for p in files.split("+") if p]
        if not name or not paths or not all(p.is_file() for p in paths):
            print(f"peers_table: error: {arg!r} is not NAME=RUN.json[+CCGR.json] of files",
                  file=sys.stderr)
            return 2
        print("\n".join(table(name, rows_of(paths))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
