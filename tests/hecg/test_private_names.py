"""The private names of dependencies the code still relies on (docs/private-names.md):
each one guarded, so that a release that changes it fails here first."""

from __future__ import annotations

import networkx as nx

from hecg.core.graph import _copy_nx
from hecg.episodes.episode import EpisodeConfig
from hecg.episodes.virtualhome_family import FAMILY


def test_networkx_copy_through_its_dicts_is_the_public_copy():
    cfg = EpisodeConfig("27_2", seed=1)
    graph, _ = FAMILY.build_plan(cfg, FAMILY.make(cfg))
    g = graph.g
    h = _copy_nx(g)
    public = g.copy()
    assert isinstance(h, nx.MultiDiGraph)
    assert list(h.nodes) == list(public.nodes)
    assert list(h.edges(keys=True)) == list(public.edges(keys=True))
    assert list(h.pred) == list(public.pred)
    for u, v, k in g.edges(keys=True):
        assert h.pred[v][u][k] is h.succ[u][v][k]           # one dict, as networkx keeps it
        assert h.succ[u][v][k] == g.succ[u][v][k]
    for n in g.nodes:
        assert h.nodes[n]["node"] == g.nodes[n]["node"]
        assert h.nodes[n]["node"] is not g.nodes[n]["node"]  # its own nodes
    h.add_edge("n0", "n1", key="extra")
    assert not g.has_edge("n0", "n1", key="extra")


def test_virtualhome_state_delta_fields_exist():
    from virtualhome_eval.simulation.evolving_graph.environment import EnvironmentState

    from hecg.envs.virtualhome import VirtualHomeEnv

    env = VirtualHomeEnv("27_2")
    state = env.sim_state
    for name in ("_new_nodes", "_new_edges_from", "_removed_edges_from", "_script_objects",
                 "_max_node_id", "executor_data"):
        assert hasattr(state, name), name
    assert isinstance(state, EnvironmentState)


def test_ray_local_cluster_lookup_exists():
    # in a child process: importing ray here would fix its node address before
    # tests/hecg/test_sweep_ray.py sets it to the loopback
    import subprocess
    import sys

    code = ("import inspect; from ray._private.services import "
            "get_ray_address_from_environment as f; "
            "print(len(inspect.signature(f).parameters))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "2"
