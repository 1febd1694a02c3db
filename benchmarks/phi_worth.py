"""What the LLM term lambda Phi is worth: ``full`` against ``no_llm`` over the same episodes,
how well Phi ranks the options, how far apart it rates them, and what a Phi decision costs.

    hecg bench --tasks benchmarks/dev_tasks.txt --seeds 1-10 --world realistic \\
        --variants no_llm,full --llm embedded --workers 2 --sessions S --results R.jsonl
    python benchmarks/phi_worth.py R.jsonl --sessions S [--complete-tasks]

Reads a results file (``--results``) or a ``bench --json`` file, and the sessions of the
run (``full``'s decisions: the Phi of every admissible edge, the edge taken, what the next
action did, and each Phi exchange's latency and who answered it). With
``--complete-tasks`` only the tasks whose every episode of both variants is in the file
count (a run stopped early).

- the paired table, as the README's realistic tables (:mod:`benchmarks.world_table`);
- ranking: the area under the ROC curve of the taken edge's Phi against whether the next
  action succeeded (0.5: Phi says nothing about it), over the decisions with two or more
  admissible edges;
- spread: per decision, the range of Phi over its options; how often every option got the
  same Phi; the ratings used;
- cost: the seconds of a Phi call the model answered (median, mean), its tokens.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def auc(pairs: list[tuple[float, bool]]) -> float | None:
    """P(Phi of a success > Phi of a failure), ties half (Mann-Whitney).

    >>> auc([(0.9, True), (0.1, False), (0.5, True), (0.5, False)])
    0.875
    """
    pos = [p for p, ok in pairs if ok]
    neg = [p for p, ok in pairs if not ok]
    if not pos or not neg:
        return None
    wins = sum((a > b) + 0.5 * (a == b) for a in pos for b in neg)
    return wins / (len(pos) * len(neg))


def decisions(session_dir: Path, tasks: set[str] | None):
    """``(Phi of each admissible option, Phi taken, next action succeeded)`` of every
    decision of the ``full`` sessions with two or more admissible edges, and the Phi
    exchanges (latency, tokens, source)."""
    from hecg.records.session import read_session
    from hecg.records.sessions_index import session_files

    out, calls = [], []
    for f in session_files(session_dir):
        s = read_session(f)
        if s.header.get("variant") != "full" or (tasks and s.header.get("task_id") not in tasks):
            continue
        events = [r.get("event") or {} for r in s.steps]
        for i, ev in enumerate(events):
            for c in ev.get("llm_calls") or []:
                if c.get("purpose") == "phi":
                    calls.append(c)
            adm = [x for x in ev.get("scores") or [] if x.get("admissible")]
            if ev.get("kind") != "action" or len(adm) < 2 or not ev.get("chosen"):
                continue
            nxt = next((e for e in events[i + 1:] if e.get("kind") == "action"), None)
            if nxt is None:
                continue
            taken = next((x for x in adm if x["key"] == ev["chosen"]), None)
            if taken is None:
                continue
            ok = not (float(nxt.get("e", 0.0)) > float(nxt.get("eps", 0.0)))
            out.append(([float(x.get("Phi", 0.0)) for x in adm], float(taken.get("Phi", 0.0)),
                        ok))
    return out, calls


#: what a run with the model and one with its recorded Phi may differ in (the model calls)
LLM_FIELDS = ("key", "llm_calls", "llm_tokens", "llm_cached", "phi_missing")


def compare(a: Path, b: Path) -> int:
    """Episodes of ``b`` against the same (task, seed, variant) of ``a``: the same row
    (:func:`hecg.records.results.comparable`), and the same but for the model calls."""
    from hecg.records.results import comparable, episode_rows

    ra = {(r["task_id"], r["seed"], r["variant"]): r for r in episode_rows(a)[0]}
    rb = {(r["task_id"], r["seed"], r["variant"]): r for r in episode_rows(b)[0]}
    both = sorted(set(ra) & set(rb))
    same = sum(comparable(ra[k]) == comparable(rb[k]) for k in both)

    def bare(r):
        return {k: v for k, v in comparable(r).items() if k not in LLM_FIELDS}

    alike = sum(bare(ra[k]) == bare(rb[k]) for k in both)
    calls = {n: sum(int(r.get("llm_calls", 0)) - int(r.get("llm_cached", 0))
                    for r in rows.values()) for n, rows in (("a", ra), ("b", rb))}
    print(f"{len(both)} episodes in both: {same} the same row, {alike} the same but for "
          f"the model calls; model calls: {calls['a']} in {a.name}, {calls['b']} in {b.name}")
    return 0 if alike == len(both) else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--sessions", type=Path, default=None,
                    help="the run's session folder (needed but with --compare)")
    ap.add_argument("--complete-tasks", action="store_true")
    ap.add_argument("--name", default="gold plans, Phi from the embedded default model")
    ap.add_argument("--json", type=Path, default=None, help="write the figures here")
    ap.add_argument("--compare", type=Path, default=None, metavar="OTHER",
                    help="another run of the same episodes (a warm cache, or --phi): say "
                         "how many episodes are the same, episode by episode")
    args = ap.parse_args(argv)
    if args.compare is not None:
        return compare(args.results, args.compare)
    if args.sessions is None:
        ap.error("--sessions is needed (the run's session folder)")

    from benchmarks.world_table import table
    from hecg.records.results import episode_rows
    from hecg.research.bench import aggregate, llm_counts

    rows, _ = episode_rows(args.results)
    if args.complete_tasks:
        per: dict[str, Counter] = {}
        for r in rows:
            per.setdefault(r["task_id"], Counter())[r["variant"]] += 1
        seeds = max((max(c.values()) for c in per.values()), default=0)
        keep = {t for t, c in per.items() if c["full"] == seeds and c["no_llm"] == seeds}
        rows = [r for r in rows if r["task_id"] in keep]
    tasks = {r["task_id"] for r in rows}
    run = aggregate(rows)
    print("\n".join(table(run, f"{args.name}, {len(tasks)} tasks")))

    by = {(r["task_id"], r["seed"], r["variant"]): r for r in rows}
    pairs = [(by[k], by[(k[0], k[1], "no_llm")]) for k in by
             if k[2] == "full" and (k[0], k[1], "no_llm") in by]
    other = sum(a["executed"] != b["executed"] for a, b in pairs)
    print(f"episodes where full took another path than no_llm: {other} of {len(pairs)}")

    ds, calls = decisions(args.sessions, tasks)
    a = auc([(taken, ok) for _, taken, ok in ds])
    ranges = [max(p) - min(p) for p, _, _ in ds]
    flat = sum(r == 0 for r in ranges)
    ratings = Counter(round(x * 10) for p, _, _ in ds for x in p)
    model = [c for c in calls if c.get("source", "model") == "model"]
    lat = [float(c.get("latency_s", 0.0)) for c in model]
    tok = [int(c.get("tokens_in", 0)) + int(c.get("tokens_out", 0)) for c in model]
    figures = {
        "tasks": len(tasks), "pairs": len(pairs), "other_path": other,
        "decisions": len(ds), "successes": sum(ok for _, _, ok in ds), "auc": a,
        "phi_range_mean": statistics.fmean(ranges) if ranges else None,
        "phi_range_median": statistics.median(ranges) if ranges else None,
        "decisions_all_equal": flat, "ratings": dict(sorted(ratings.items())),
        "phi_calls": len(calls), "phi_calls_by_model": len(model),
        "phi_s_median": statistics.median(lat) if lat else None,
        "phi_s_mean": statistics.fmean(lat) if lat else None,
        "phi_tokens_mean": statistics.fmean(tok) if tok else None,
        "llm": llm_counts(rows)}
    print(f"decisions with two or more admissible edges (full): {len(ds)}, the next action "
          f"succeeded after {figures['successes']}")
    print(f"AUC of the taken edge's Phi against that success: "
          f"{'-' if a is None else f'{a:.3f}'}")
    if ranges:
        print(f"Phi's range over a decision's options: mean {figures['phi_range_mean']:.3f}, "
              f"median {figures['phi_range_median']:.3f}; every option the same Phi in "
              f"{flat} of {len(ds)} decisions")
    print(f"ratings given (0..10: count): {figures['ratings']}")
    if lat:
        print(f"Phi calls: {len(calls)}, {len(model)} answered by the model: median "
              f"{figures['phi_s_median']:.1f} s, mean {figures['phi_s_mean']:.1f} s, "
              f"{figures['phi_tokens_mean']:.0f} tokens in and out")
    if args.json is not None:
        args.json.write_text(json.dumps({"figures": figures, "summary": {
            k: run[k] for k in ("variants", "paired")}}, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
