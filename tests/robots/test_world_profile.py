"""The tabletop under a world profile: robot time, the budget, a mug broken by a re-grasp,
and the tabletop's hooks seen through the WorldEnv."""

from __future__ import annotations

import pytest

pytest.importorskip("pybullet")

from hecg.core.emc import ErrorMatrix  # noqa: E402
from hecg.core.environment import BROKEN, Clocked, MeasuresError, OffersWorkbenchActions  # noqa: E402
from hecg.envs.world import WorldProfile, resolve_world  # noqa: E402
from hecg.envs.world_env import WorldEnv  # noqa: E402
from hecg.episodes.episode import EpisodeConfig, run_episode  # noqa: E402
from hecg.vocab import Status  # noqa: E402
from robots.env import TabletopEnv  # noqa: E402
from robots.family import FAMILY  # noqa: E402

REALISTIC = resolve_world("realistic")


def profile(name: str, **sections) -> WorldProfile:
    return WorldProfile.from_json({"world": {"name": name}, **sections}, where=name)


def cfg(task: str = "occluded_mug", seed: int = 2, world="realistic") -> EpisodeConfig:
    return EpisodeConfig(task, seed=seed, env="tabletop", world=world)


def test_the_ideal_world_is_the_bare_tabletop():
    env = FAMILY.make(cfg(world="ideal"))
    try:
        assert type(env) is TabletopEnv and not isinstance(env, Clocked)
    finally:
        env.close()
    res = run_episode(cfg(world="ideal"), record=False)
    assert (res.world, res.robot_time) == ("ideal", 0.0)


def test_a_realistic_world_wraps_the_tabletop_and_keeps_its_hooks():
    env = FAMILY.make(cfg())
    try:
        assert isinstance(env, WorldEnv) and isinstance(env.env, TabletopEnv)
        assert isinstance(env, Clocked) and isinstance(env, MeasuresError)
        assert isinstance(env, OffersWorkbenchActions)
        assert [k for k, _, _ in env.workbench_actions()] == ["v", "e"]
        assert "mug" in REALISTIC.consequences.fragile
        assert env.time_left() == REALISTIC.budget_s(env.plan_actions()) == 60.0 + 2.0 * 9.0
        assert env.state_hash() == env.env.state_hash()
        snap = env.snapshot()
        first = env.execute(env.plan_actions()[0])
        assert env.clock_s() == REALISTIC.duration("MOVE_TO") == 3.0
        moved = env.state_hash()
        env.restore(snap)
        assert env.clock_s() == 0.0 and env.state_hash() != moved
        assert env.execute(env.plan_actions()[0]).status == first.status
        assert env.state_hash() == moved
    finally:
        env.close()
    # close() reached the TabletopEnv: its physics client is gone
    with pytest.raises(Exception):   # noqa: B017 (pybullet raises its own error)
        env.env.scene.save()


def test_a_realistic_episode_counts_robot_time():
    res = run_episode(cfg(), record=False)
    assert res.world == "realistic" and res.robot_time > 0
    assert res.robot_time >= sum(REALISTIC.duration(a.split("]")[0][1:]) for a in res.executed)
    assert res.end_reason == "goals_met" and res.goal["success"]


def test_a_tiny_budget_ends_the_episode():
    tight = profile("tight", budget={"fixed_s": 5.0, "slack": 0.1},
                    durations={"MOVE_TO": 3.0, "GRASP": 4.0, "LIFT": 2.0})
    res = run_episode(cfg(world=tight), record=False)
    assert res.end_reason == "budget" and res.state == Status.FAILED
    assert res.world == "tight" and res.robot_time == 7.0 and res.steps == 2
    assert not res.goal["success"]


def test_a_regrasp_breaks_the_fragile_mug():
    # seed 0: the occluded mug's first grasp misses, the plan grasps it again
    breaking = profile("breaking", consequences={"fragile": ["mug"], "regrasp_break": 1.0})
    res = run_episode(cfg(seed=0, world=breaking), record=False)
    assert res.end_reason == "irreversible" and res.state == Status.FAILED
    assert not res.goal["success"] and res.goal["broken"] == ["<mug> (10)"]
    grasps = [a for a in res.executed if a.startswith("[GRASP]")]
    assert len(grasps) == 2 and res.executed[-1] == grasps[-1]
    # the same episode in a world where the mug does not break re-grasps and succeeds
    sturdy = profile("sturdy", consequences={"fragile": ["cube"], "regrasp_break": 1.0})
    res = run_episode(cfg(seed=0, world=sturdy), record=False)
    assert res.end_reason == "goals_met"
    assert len([a for a in res.executed if a.startswith("[GRASP]")]) == 2


def test_the_broken_observation_is_classified_critical():
    breaking = profile("breaking", consequences={"fragile": ["mug"], "regrasp_break": 1.0})
    env = FAMILY.make(cfg(seed=0, world=breaking))
    try:
        move, grasp, _ = env.plan_actions()
        env.execute(move)
        assert env.execute(grasp).status != BROKEN
        obs = env.execute(grasp)
        assert obs.status == BROKEN and env.irreversible == obs.message
        assert obs.message == "<mug> (10) broke: dropped while grasped again"
        assert not env.goal_report().success
        report = ErrorMatrix.default().classify(obs, e=1.0)
        assert (report.type, report.source, report.severity, report.level, report.handler) \
            == ("ActionExecutionError.unrecoverable", "consequence", "critical", "L4", "human")
    finally:
        env.close()
