"""The built-in environment family: EAI's VirtualHome tasks, and how their episodes are set up.

The family makes an episode's environment (:class:`~hecg.envs.virtualhome.VirtualHomeEnv`
under seeded :class:`~hecg.envs.faults.FaultInjector` faults) and its plan graph, from one of
three plan sources:

- ``gold``: the dataset's program (the oracle replans over it);
- ``recorded`` (``--plans PATH``): an LLM's recorded answer (:mod:`hecg.planners.recorded`);
  the flat variant reads it as strictly as the answer stands, the others repair what they
  can (L1);
- ``llm``: a language model writes the plan (:func:`hecg.episodes.llm_setup.llm_plan`).

An answer that cannot be read at all becomes a single node that reports a
ScriptParsingError when executed (then L3).

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig
>>> cfg = EpisodeConfig("11_1", seed=1)
>>> env = FAMILY.make(cfg)
>>> graph, planner = FAMILY.build_plan(cfg, env)
>>> graph.root, len(planner.program), FAMILY.task_name("11_1")
('n0', 5, 'Turn on light')
"""

from __future__ import annotations

from typing import Any

from hecg.core.build import from_actions
from hecg.core.environment import Action
from hecg.core.graph import FB, HUMAN_NODE, PARSE_ERROR, REPLAN_NODE, Node, PlanGraph, check
from hecg.vocab import Handler


class VirtualHomeFamily:
    """EAI's VirtualHome tasks of scene 1 (see the module notes)."""

    name = "virtualhome"

    def task_ids(self) -> list[str]:
        from hecg.envs.virtualhome import task_ids

        return task_ids()

    def task_name(self, task_id: str) -> str:
        from hecg.envs.virtualhome import task_name

        return task_name(task_id)

    def make(self, cfg):
        """The environment of an episode: the task's scene under the configured faults."""
        from hecg.envs.faults import FaultInjector
        from hecg.envs.virtualhome import VirtualHomeEnv

        base = VirtualHomeEnv(cfg.task_id)
        world = cfg.world
        if world.ideal:
            return FaultInjector(base, rates=dict(cfg.faults) or None,
                                 fault_rate=cfg.fault_rate, hardware_rate=cfg.hardware_rate,
                                 seed=cfg.seed)
        from hecg.envs.realistic import RealisticInjector
        from hecg.envs.world_env import WorldEnv

        faults = RealisticInjector(base, world, rates=dict(cfg.faults) or None,
                                   fault_rate=cfg.fault_rate, hardware_rate=cfg.hardware_rate,
                                   seed=cfg.seed)
        return WorldEnv(faults, world, world.budget_s(self.reference(cfg)), cfg.seed)

    def build_plan(self, cfg, env) -> tuple[PlanGraph, Any]:
        """``(plan graph, planner)`` of the episode's plan source (see the module notes);
        in a world whose replans may undo what was done, the planner is wrapped in
        :class:`~hecg.envs.realistic.UndoingReplanner`."""
        graph, planner = self._build_plan(cfg, env)
        rate = cfg.world.consequences.replan_undo
        if rate > 0:
            from hecg.envs.realistic import UndoingReplanner

            planner = UndoingReplanner(planner, rate, cfg.seed, cfg.task_id)
        return graph, planner

    def _build_plan(self, cfg, env) -> tuple[PlanGraph, Any]:
        task = f"{cfg.task_id} {env.task_name}"
        if cfg.planner == "llm":
            from hecg.episodes.llm_setup import llm_plan

            graph, planner = llm_plan(cfg, env, task)
            if graph is not None:
                return graph, planner
            reading = planner.reading
            why = "; ".join(reading.problems) if reading is not None else None
            return unreadable_plan(task, env, why), planner
        if cfg.plans == "gold":
            from hecg.planners.oracle import OraclePlanner

            planner = OraclePlanner(self.reference(cfg))
            return gold_graph(cfg.task_id, task, env, planner.plan()), planner
        from hecg.planners.recorded import RecordedAnswerPlanner, load_recorded_plan

        plan = load_recorded_plan(cfg.plans, cfg.prompts, cfg.task_id, env,
                                  strict=cfg.variant == "flat")
        planner = RecordedAnswerPlanner(plan)
        if plan.parse_error is not None or not plan.actions:
            return unreadable_plan(task, env, plan.parse_error), planner
        return from_actions(plan.actions, env, task=task), planner

    def reference(self, cfg, planner=None) -> list[Action]:
        """The dataset's gold program of the task: what the metrics compare a run with,
        whatever planned it (a recorded or LLM plan never sees it)."""
        from hecg.envs.virtualhome import gold_program

        return gold_program(cfg.task_id)


_GOLD_GRAPHS: dict[tuple[str, str], tuple[tuple[Action, ...], PlanGraph]] = {}
_GOLD_GRAPHS_MAX = 1024


def gold_graph(task_id: str, task: str, env, program: list[Action]) -> PlanGraph:
    """The validated plan graph of a task's gold program, derived edges included.

    The graph depends only on the program and the task's initial scene, so in a
    :attr:`~hecg.envs.virtualhome.VirtualHomeEnv.pristine` environment it is built and
    validated once per task and each episode gets a :meth:`~hecg.core.graph.PlanGraph.clone`
    (the same graph, node and edge order included); elsewhere it is built afresh.

    >>> from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
    >>> env = VirtualHomeEnv("11_1")
    >>> a = gold_graph("11_1", "11_1 Turn on light", env, gold_program("11_1"))
    >>> b = gold_graph("11_1", "11_1 Turn on light", env, gold_program("11_1"))
    >>> a is not b and a.to_json() == b.to_json()
    True
    """
    key = (task_id, task)
    fresh = getattr(env, "pristine", False) is True
    held = _GOLD_GRAPHS.get(key) if fresh else None
    if held is not None and held[0] == tuple(program):
        return held[1].clone()
    graph = check(from_actions(program, env, task=task), env.action_vocabulary())
    if not fresh:
        return graph
    if len(_GOLD_GRAPHS) >= _GOLD_GRAPHS_MAX:
        _GOLD_GRAPHS.clear()
    for node in graph.nodes():      # sorted out-edges and the plan's size, once per task
        graph.out_edges(node.id)
    graph.plan_size()
    _GOLD_GRAPHS[key] = (tuple(program), graph)     # the template, never handed out
    return graph.clone()


def unreadable_plan(task: str, env, why: str | None) -> PlanGraph:
    """The plan graph of an answer that holds no usable plan: one node that fails with a
    ScriptParsingError when executed, with fallbacks to replanning and to a human."""
    graph = PlanGraph(task)
    graph.add_node(Node("n0", Action(PARSE_ERROR), subtask="read the plan", terminal=True,
                        parse_error=why or "the answer holds no action"))
    from_actions([], env, graph=graph)
    graph.add_edge("n0", REPLAN_NODE, FB, Handler.REPLAN)
    graph.add_edge("n0", HUMAN_NODE, FB, Handler.HUMAN)
    return graph


FAMILY = VirtualHomeFamily()

__all__ = ["VirtualHomeFamily", "FAMILY", "unreadable_plan", "gold_graph"]
