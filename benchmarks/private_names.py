"""What each private name of a dependency still used buys, against the public way.

- networkx: :func:`hecg.core.graph._copy_nx` fills a ``MultiDiGraph``'s ``_node``, ``_succ``
  and ``_pred`` dicts directly, against ``MultiDiGraph.copy()`` with each node copied (the
  public way), on a plan graph of the gold program of ``--task``;
- virtualhome_eval: :meth:`hecg.envs.virtualhome.VirtualHomeEnv.snapshot` / ``restore`` copy
  the simulator state's delta (``_new_nodes``, ``_new_edges_from``, ...), against the
  public ``EnvironmentState.to_dict()`` made into a new graph and state.

Figures are medians over ``--repeats`` rounds, each timing both ways back to back; the ratio
is public / private. Run: ``python benchmarks/private_names.py [--task 27_2] [--repeats 7]``.
The Textual figures (the panels' own row repaint) come from ``benchmarks/tui_latency.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

from common import run  # beside this script

from hecg.core.graph import _copy_nx
from hecg.episodes.episode import EpisodeConfig
from hecg.episodes.virtualhome_family import FAMILY


def _timed(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="27_2")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    cfg = EpisodeConfig(args.task, seed=1)
    env = FAMILY.make(cfg)
    graph, _ = FAMILY.build_plan(cfg, env)
    g = graph.g

    def public_copy():
        h = g.copy()
        for _, d in h.nodes(data=True):
            d["node"] = replace(d["node"], o_hat=list(d["node"].o_hat))
        return h

    from virtualhome_eval.simulation.evolving_graph.environment import (
        EnvironmentGraph,
        EnvironmentState,
    )

    from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
    from hecg.envs.virtualhome_data import name_equivalence

    base = VirtualHomeEnv(args.task)
    for a in gold_program(args.task)[:3]:
        base.execute(a)
    equivalence = name_equivalence()

    def public_snapshot():
        d = base._state.to_dict()
        EnvironmentState(EnvironmentGraph(d), equivalence, instance_selection=True)

    def private_snapshot():
        base.restore(base.snapshot())

    rows = []
    for name, private, public, n in (("networkx graph copy", lambda: _copy_nx(g), public_copy,
                                      2000),
                                     ("virtualhome snapshot + restore", private_snapshot,
                                      public_snapshot, 50)):
        ps, qs = [], []
        for _ in range(args.repeats):
            ps.append(_timed(private, n))
            qs.append(_timed(public, n))
        p, q = statistics.median(ps), statistics.median(qs)
        rows.append((name, p, q))
    print(f"private names against the public way, task {args.task}, "
          f"median of {args.repeats} rounds")
    for name, p, q in rows:
        print(f"  {name:32s} private {p * 1e6:9.1f} us   public {q * 1e6:9.1f} us   "
              f"public / private {q / p:5.1f}x")


if __name__ == "__main__":
    run(main)
