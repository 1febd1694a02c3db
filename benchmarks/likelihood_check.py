"""The belief's likelihood table against the world as it behaves: per observation pattern,
the table's P(type | pattern) after no earlier failure at the node, beside the share of
each true type among the failed steps of simulated episodes that showed that pattern, and
how often the next attempt at the same node failed again (beside the table's ``again``:
the weight it gives one earlier failure of the same pattern).

    python benchmarks/likelihood_check.py [--seeds 3] [--limit N] [--json OUT.json]

Runs ``full`` on gold plans of the development tasks (``benchmarks/dev_tasks.txt``) in the
realistic world and reads every failed action step: its observable features (the EMC
report's ``features``), its truth (the injected fault's error type, ``None`` for a false
alarm; steps no injected label explains are left out) and whether the next action step at
the same node failed too. A measurement only: it changes no table.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

from hecg.core.emc import ErrorMatrix, again_weight
from hecg.core.human import run_answered
from hecg.envs.world import resolve_world
from hecg.episodes.episode import EpisodeConfig, emc_truth, start_episode
from hecg.vocab import StepKind

TASKS = Path(__file__).with_name("dev_tasks.txt")


def pattern_of(emc: ErrorMatrix, feats: dict[str, str]) -> str | None:
    """The first pattern of the table that matches ``feats``, as text (``None``: none)."""
    for pat, _ in emc._patterns:
        if all(pat[k] in ("*", feats[k]) for k in feats if k in pat):
            return " ".join(pat[k] for k in pat)
    return None


def measure(tasks: list[str], seeds: list[int]) -> dict:
    world = resolve_world("realistic")
    emc = ErrorMatrix.for_params(EpisodeConfig(tasks[0], "full", 1).policy,
                                 likelihoods=world.emc.likelihoods or None)
    table = {" ".join(p[k] for k in p): {r["type"]: q for r, q in ranked}
             for p, ranked in emc._patterns}
    agains = {" ".join(p[k] for k in p): {r["type"]: again_weight(r, 1) for r, _ in ranked}
              for p, ranked in emc._patterns}
    seen: dict[str, Counter] = defaultdict(Counter)
    again: dict[tuple[str, str], list[int]] = defaultdict(lambda: [0, 0])
    for task in tasks:
        for seed in seeds:
            ep = start_episode(EpisodeConfig(task, "full", seed, world="realistic"),
                               record=False)
            list(run_answered(ep.executor, ep.human))
            ep.close()
            acts = [e for e in ep.executor.events if e.kind == StepKind.ACTION]
            for i, ev in enumerate(acts):
                truth = emc_truth(ev)
                if truth is None or ev.report.failures_at_node:
                    continue
                pat = pattern_of(emc, ev.report.features)
                if pat is None:
                    continue
                seen[pat][truth] += 1
                nxt = next((e for e in acts[i + 1:] if e.node == ev.node), None)
                if nxt is not None:
                    again[(pat, truth)][0] += 1
                    again[(pat, truth)][1] += nxt.failed
    out = {}
    for pat, counts in seen.items():
        n = sum(counts.values())
        out[pat] = {"n": n, "types": {
            t: {"table": round(table[pat].get(t, 0.0), 4), "measured": round(c / n, 4),
                "count": c, "table_again": agains[pat].get(t),
                "next_tries": again[(pat, t)][0],
                "fails_again": round(again[(pat, t)][1] / again[(pat, t)][0], 3)
                if again[(pat, t)][0] else None}
            for t, c in sorted(counts.items(), key=lambda kv: -kv[1])}}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--limit", type=int, help="only the first N development tasks")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    tasks = [ln.split()[0] for ln in TASKS.read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    tasks = tasks[: args.limit] if args.limit else tasks
    out = measure(tasks, list(range(1, args.seeds + 1)))
    for pat, d in sorted(out.items(), key=lambda kv: -kv[1]["n"]):
        print(f"{pat}  ({d['n']} failed steps, no earlier failure at the node)")
        for t, v in d["types"].items():
            again = "-" if v["table_again"] is None else f"{v['table_again']:.3f}"
            print(f"  {t:36s} table {v['table']:.3f}  measured {v['measured']:.3f}  "
                  f"fails again {v['fails_again']} of {v['next_tries']} (table {again})")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
