"""What the episode setup builds once per task and copies: the same graphs, independent."""

from __future__ import annotations

from hecg.core.build import from_actions
from hecg.core.environment import Action
from hecg.core.graph import CORR, MAIN, Node
from hecg.envs.faults import FAULT_KINDS, HARDWARE_FAULT, RECOVERABLE_KINDS, FaultInjector
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.episodes.virtualhome_family import gold_graph


def test_clone_is_the_same_graph_and_changes_alone():
    env = VirtualHomeEnv("27_2")
    graph = from_actions(gold_program("27_2"), env, task="27_2")
    before = graph.dumps()
    clone = graph.clone()
    assert clone.dumps() == before
    assert [e.key for e in clone.out_edges("n0")] == [e.key for e in graph.out_edges("n0")]
    clone.add_node(Node("extra", Action("WALK", (("kitchen", 205),))))
    clone.add_edge("n0", "extra", CORR, "retry")
    clone.replace_node(Node("n1", Action("WALK", (("bedroom", 67),))))
    assert graph.dumps() == before                       # the original did not change
    assert "n0>extra:corr/retry" in [e.key for e in clone.out_edges("n0")]
    assert clone.node("n1").action.args == (("bedroom", 67),)
    assert graph.clone().dumps() == before


def test_clone_copies_nodes_once_written():
    env = VirtualHomeEnv("11_1")
    graph = from_actions(gold_program("11_1"), env)
    clone = graph.clone()
    clone.add_edge("n0", "n1", MAIN, "again")
    clone.node("n0").o_hat.clear()                      # its own node, its own list
    assert graph.node("n0").o_hat


def test_gold_graph_once_per_task_equals_a_fresh_build():
    program = gold_program("27_2")
    fresh = from_actions(program, VirtualHomeEnv("27_2"), task="27_2 t").dumps()
    first = gold_graph("27_2", "27_2 t", VirtualHomeEnv("27_2"), program)
    first.add_edge("n0", "n0", MAIN, "changed")          # an episode changes its graph
    second = gold_graph("27_2", "27_2 t", VirtualHomeEnv("27_2"), program)
    assert second.dumps() == fresh


def test_gold_graph_is_built_afresh_once_the_world_changed():
    env = FaultInjector(VirtualHomeEnv("11_1"))
    program = gold_program("11_1")
    env.execute(program[0])
    assert env.pristine is False
    graph = gold_graph("11_1", "11_1 t", env, program)
    assert graph.dumps() == from_actions(program, env, task="11_1 t").dumps()


def _eager_draw(inj: FaultInjector, action: Action) -> str | None:
    """The draw as it was: the applicable kinds worked out at every step."""
    kinds = inj.applicable(action)
    chosen = None
    if inj.hardware_rate > 0 and inj.rng.random() < inj.hardware_rate:
        chosen = HARDWARE_FAULT
    for kind in FAULT_KINDS:
        rate = inj.rates.get(kind, 0.0)
        if rate > 0 and kind in kinds and inj.rng.random() < rate and chosen is None:
            chosen = kind
    if inj.fault_rate > 0:
        recoverable = [k for k in kinds if k in RECOVERABLE_KINDS]
        hit = inj.rng.random() < inj.fault_rate
        if hit and recoverable:
            pick = recoverable[inj.rng.randrange(len(recoverable))]
            chosen = chosen or pick
    return chosen


def test_fault_draws_are_those_of_the_eager_draw():
    """The applicable kinds are asked for only when a rate needs them: same faults, same
    random numbers."""
    program = gold_program("27_2") * 4
    for kw in ({"fault_rate": 0.5}, {"rates": {"timeout": 0.3, "collision": 0.2}},
               {"fault_rate": 0.3, "hardware_rate": 0.05, "rates": {"grasp_slip": 0.4}}, {}):
        lazy = FaultInjector(VirtualHomeEnv("27_2"), seed=4, **kw)
        eager = FaultInjector(VirtualHomeEnv("27_2"), seed=4, **kw)
        drawn = [lazy._draw(a) for a in program]
        assert drawn == [_eager_draw(eager, a) for a in program]
        assert lazy.rng.getstate() == eager.rng.getstate()
        assert any(drawn) == bool(kw)
