"""Check an LLM bench run: flat against HECG full, LLM calls per completed task, and that no
replan repeated a marked failed action.

    hecg bench --planner llm --llm embedded --tasks benchmarks/dev_tasks.txt --limit 10 \\
        --seeds 0-2 --fault-rate 0.15 --variants flat,no_transition,full --workers 1 \\
        --sessions results/llm-sessions --json results/llm_bench.json
    python benchmarks/llm_bench_check.py results/llm_bench.json

The repeat check reads every session file from its log alone: before each replan step it
rebuilds the failure history (failed action steps, their error type and source) and the
rejected actions (unrecoverable failures) and tests the new plan with
:func:`hecg.planners.llm.repeats`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from common import markdown_table, run  # beside this script

from hecg.planners.llm import repeats
from hecg.records.session import read_session
from hecg.research.bench import aggregate


def session_repeats(path: str) -> tuple[int, list[str]]:
    """(replans, offending actions) of one session."""
    s = read_session(path)
    history: list[dict] = []
    rejected: set[str] = set()
    n, bad = 0, []
    for rec in s.steps:
        ev = rec["event"]
        e, eps = float(ev.get("e", 0.0)), float(ev.get("eps", 0.0))
        if ev.get("kind") == "action" and e > eps:
            rep = ev.get("report") or {}
            history.append({"action": ev.get("action"), "type": rep.get("type"),
                            "source": rep.get("source")})
            if rep.get("type") == "ActionExecutionError.unrecoverable":
                rejected.add(ev.get("action"))
        if ev.get("kind") == "replan" and ev.get("new_plan"):
            n += 1
            bad += repeats(ev["new_plan"], history, sorted(rejected))
    return n, bad


def from_sessions(folder: Path) -> dict:
    """The bench's summary rebuilt from the result each finished session's footer holds
    (a sweep stopped early still has them)."""
    rows = []
    for path in sorted(folder.glob("*.jsonl")):
        s = read_session(path)
        res = (s.footer or {}).get("result")
        if res:
            res["session"] = str(path)
            rows.append(res)
    return {**aggregate(rows), "episodes": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path,
                    help="the JSON of `hecg bench --json`, or the bench's session folder")
    args = ap.parse_args(argv)
    data = from_sessions(args.results) if args.results.is_dir() else \
        json.loads(args.results.read_text())
    v = data["variants"]
    cols = ["n_episodes", "completed", "tsr", "goal_sr", "llm_calls", "llm_calls_per_completed",
            "llm_tokens_per_completed", "llm_s_per_completed", "s_per_completed", "replans"]
    print(markdown_table("variant", v, cols))
    if "flat" in v and "full" in v and v["flat"].get("llm_calls_per_completed"):
        ratio = v["full"]["llm_calls_per_completed"] / v["flat"]["llm_calls_per_completed"]
        print(f"\nfull / flat LLM calls per completed task: {ratio:.2f} (must be < 2)")
    replans, offending, missing = 0, [], 0
    for row in data["episodes"]:
        if not row.get("session") or not Path(row["session"]).is_file():
            missing += 1
            continue
        n, bad = session_repeats(row["session"])
        replans += n
        offending += [(row["session"], b) for b in bad]
    print(f"replans: {replans}; repeating a marked failed action: {len(offending)}"
          + (f"; episodes without a session file: {missing}" if missing else ""))
    for path, act in offending[:10]:
        print(f"  {path}: {act}")
    return 1 if offending else 0


if __name__ == "__main__":
    run(main)
