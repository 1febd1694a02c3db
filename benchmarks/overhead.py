"""Overhead of HECG over the bare simulator (no faults).

For every task: the bare simulator loads the scene and runs the gold program
(``benchmarks/bare_sim.py``); HECG full sets the same episode up (scene, plan graph with
derived edges, policy) and runs it through the executor. Both are timed in the same process,
interleaved, ``--repeats`` times; the figure is the median over tasks of the per-task median
ratio. Run: ``python benchmarks/overhead.py [--limit N] [--repeats 3] [--sessions]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bare_sim import bare_episode  # noqa: E402

from hecg.envs.virtualhome import task_ids  # noqa: E402
from hecg.runner import EpisodeConfig, start_episode  # noqa: E402


def hecg_episode(task_id: str, session_dir: str | None) -> float:
    t0 = time.perf_counter()
    ep = start_episode(EpisodeConfig(task_id, "full"), session_dir=session_dir,
                       record=session_dir is not None)
    ep.executor.run()
    ep.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sessions", action="store_true", help="also time with session recording")
    args = ap.parse_args()
    tasks = task_ids()[: args.limit]
    tmp = tempfile.mkdtemp() if args.sessions else None
    for t in tasks[:5]:  # warm the caches of both paths
        bare_episode(t)
        hecg_episode(t, None)
    ratios, ratios_rec, bare_med, hecg_med = [], [], [], []
    for t in tasks:
        b, h, r = [], [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            bare_episode(t)
            b.append(time.perf_counter() - t0)
            h.append(hecg_episode(t, None))
            if tmp:
                r.append(hecg_episode(t, tmp))
        bm, hm = statistics.median(b), statistics.median(h)
        bare_med.append(bm)
        hecg_med.append(hm)
        ratios.append(hm / bm)
        if tmp:
            ratios_rec.append(statistics.median(r) / bm)
    print(f"tasks: {len(tasks)}, repeats: {args.repeats}")
    print(f"bare simulator episode: median {statistics.median(bare_med) * 1000:.1f} ms")
    print(f"HECG full episode:      median {statistics.median(hecg_med) * 1000:.1f} ms")
    print(f"overhead ratio HECG/bare: median {statistics.median(ratios):.3f}, "
          f"p90 {sorted(ratios)[int(0.9 * (len(ratios) - 1))]:.3f}")
    if tmp:
        print(f"with session recording (fsync per step): median ratio "
              f"{statistics.median(ratios_rec):.3f}")


if __name__ == "__main__":
    main()
