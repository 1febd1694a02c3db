"""The tabletop as an hecg environment family (registered under the ``hecg.envs`` entry point).

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig
>>> cfg = EpisodeConfig("occluded_mug", seed=2, env="tabletop")
>>> env = FAMILY.make(cfg)
>>> graph, planner = FAMILY.build_plan(cfg, env)
>>> graph.root, [a.name for a in planner.program]
('move_mug', ['MOVE_TO', 'GRASP', 'LIFT'])
>>> FAMILY.reference(cfg, planner) == planner.program
True
>>> env.close()

Under a world profile that is not ideal the TabletopEnv is wrapped in a
:class:`hecg.envs.world_env.WorldEnv`: the profile's budget (over the task's nominal program),
durations and consequences (the mug is fragile in ``realistic``); the tabletop keeps its own
disturbances (``--fault-rate`` / ``--faults``), not the profile's fault rates.

>>> env = FAMILY.make(EpisodeConfig("occluded_mug", seed=2, env="tabletop", world="realistic"))
>>> type(env).__name__, env.time_left(), env.task_name
('WorldEnv', 78.0, 'pick up the occluded mug')
>>> env.close()
"""

from __future__ import annotations

from hecg.envs.world_env import WorldEnv
from hecg.exceptions import ConfigError
from robots.env import DISTURBANCES, TabletopEnv
from robots.plan import TabletopPlanner, tabletop_plan
from robots.tasks import TASKS, get_task


class TabletopFamily:
    """The tabletop tasks (:mod:`robots.tasks`) as an :class:`hecg.episodes.registry.EnvFamily`."""

    name = "tabletop"

    def task_ids(self) -> list[str]:
        return list(TASKS)

    def task_name(self, task_id: str) -> str:
        return get_task(task_id).name

    def make(self, cfg) -> TabletopEnv | WorldEnv:
        """The environment of an episode; ``fault_rate`` is spread over the disturbances.

        Under a world profile that is not ideal, the TabletopEnv in a :class:`WorldEnv`
        (its budget from the task's nominal program); ``close()``, ``plan_actions()`` and
        the workbench's keys pass through to the TabletopEnv.
        """
        if cfg.plans != "gold":
            raise ConfigError("the tabletop tasks bring their own plan graphs: drop --plans")
        if cfg.hardware_rate:
            raise ConfigError("the tabletop has no hardware faults: drop --hardware-rate")
        faults = dict(cfg.faults) or ({k: cfg.fault_rate / len(DISTURBANCES)
                                       for k in DISTURBANCES} if cfg.fault_rate else {})
        env = TabletopEnv(cfg.task_id, seed=cfg.seed, faults=faults)
        if cfg.world.ideal:
            return env
        return WorldEnv(env, cfg.world, cfg.world.budget_s(env.plan_actions()), cfg.seed)

    def build_plan(self, cfg, env):
        graph = tabletop_plan(env)
        return graph, TabletopPlanner(env.plan_actions())

    def reference(self, cfg, planner) -> list:
        """The task's nominal program (what the metrics compare a run with)."""
        return list(planner.program)


FAMILY = TabletopFamily()
