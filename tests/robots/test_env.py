"""The tabletop environment: physics decides, errors are measured, seeds decide everything."""

from __future__ import annotations

import numpy as np
import pytest

from hecg.core.emc import ErrorMatrix
from hecg.core.environment import BLOCKED, Action, Environment
from hecg.core.executor import Executor, measure
from hecg.core.graph import validate
from hecg.core.human import AutoHuman, run_answered
from hecg.core.policy import TransitionPolicy
from hecg.exceptions import ConfigError, UnknownTaskError
from robots.env import TabletopEnv
from robots.plan import tabletop_plan

MUG = ("mug", 10)
EMC = ErrorMatrix.default()


def run(task: str, variant: str = "full", seed: int = 0, **kw):
    env = TabletopEnv(task, seed=seed, **kw)
    graph = tabletop_plan(env)
    ex = Executor(graph, env, TransitionPolicy(variant), hash_states=True)
    list(run_answered(ex, AutoHuman()))
    return env, ex


def classify(env: TabletopEnv, action: Action):
    obs = env.execute(action)
    e, unmet, ok = measure(obs, env.expected_outcome(action), env)
    return obs, e, EMC.classify(obs, e, unmet, 0, ok)


def trace(ex: Executor):
    return [(ev.kind, ev.node, ev.action, round(ev.e, 6), ev.chosen, ev.state_hash)
            for ev in ex.events]


def test_it_is_an_environment_and_every_task_has_a_valid_graph():
    for task in ("occluded_mug", "noisy_mug", "pick_place", "multi_object"):
        env = TabletopEnv(task, seed=0)
        try:
            assert isinstance(env, Environment)
            assert validate(tabletop_plan(env), env.action_vocabulary()) == []
        finally:
            env.close()


def test_bad_task_and_disturbance_are_one_clear_error():
    with pytest.raises(UnknownTaskError, match="occluded_mug"):
        TabletopEnv("occluded_mugg")
    with pytest.raises(ConfigError, match="no disturbance 'timeout'"):
        TabletopEnv("pick_place", faults={"timeout": 0.5})


def test_a_seeded_grasp_episode_is_deterministic():
    env_a, a = run("occluded_mug", seed=0)
    env_b, b = run("occluded_mug", seed=0)
    try:
        assert trace(a) == trace(b)
        assert env_a.state_hash() == env_b.state_hash()
        assert any(ev.failed for ev in a.events)      # this one had something to recover
    finally:
        env_a.close()
        env_b.close()


def test_success_is_what_the_physics_says():
    env, ex = run("pick_place", seed=1)
    try:
        assert ex.state == "DONE" and env.goal_report().success
        s = env.scene
        mug, target = s.pose("mug")[0], s.pose("target0")[0]
        assert np.linalg.norm(mug[:2] - target[:2]) < 0.025 and abs(s.lift_of("mug")) < 0.01
        # knock the mug off the target: the goal report follows the physics
        s.c.resetBasePositionAndOrientation(s.bodies["mug"].uid, (0.6, 0.2, 0.045), (0, 0, 0, 1))
        assert not env.goal_report().success
    finally:
        env.close()


def test_lift_success_means_lifted_and_held():
    env, ex = run("noisy_mug", seed=1)
    try:
        assert env.goal_report().success
        assert env.scene.lift_of("mug") > 0.08 and env.scene.finger_contacts("mug") == 2
    finally:
        env.close()


def test_pose_noise_gives_a_positioning_error_that_l1_offsets_can_fix():
    for seed in range(20):      # the first seed whose direct grasp misses
        env = TabletopEnv("noisy_mug", seed=seed)
        env.execute(Action("MOVE_TO", (MUG,)))
        obs, e, rep = classify(env, Action("GRASP", (MUG,)))
        if rep.is_error:
            break
        env.close()
    else:
        pytest.fail("1.5 cm pose noise never made the direct grasp miss in 20 seeds")
    try:
        assert obs.injected == "positioning_error"
        assert (rep.type, rep.level, rep.handler) == ("PositioningError", "L1", "reposition")
        assert 0.1 < e <= 1.0                   # measured: past eps, within eps_max
    finally:
        env.close()


def test_slip_loses_the_mug_and_is_a_recoverable_execution_error():
    env = TabletopEnv("pick_place", seed=1, faults={"grasp_slip": 1.0})
    try:
        env.execute(Action("MOVE_TO", (MUG,)))
        _, e0, r0 = classify(env, Action("GRASP", (MUG,)))
        assert not r0.is_error
        obs, e, rep = classify(env, Action("LIFT", (MUG,)))
        assert obs.injected == "grasp_slip"
        assert (rep.type, rep.source, rep.level) == ("ActionExecutionError.recoverable",
                                                      "actuation_slip", "L1")
        assert env.scene.lift_of("mug") < 0.01      # it is back on the table
    finally:
        env.close()


def test_collision_blocks_the_move_and_reroute_goes_over():
    env = TabletopEnv("pick_place", seed=1, faults={"collision": 1.0})
    try:
        obs, e, rep = classify(env, Action("MOVE_TO", (MUG,)))
        assert obs.status == BLOCKED and "obstacle" in obs.message
        assert (rep.type, rep.level, rep.handler) == ("CollisionDetected", "L2", "reroute")
        obs, e, rep = classify(env, Action("MOVE_OVER", (MUG,)))
        assert obs.status == "ok" and not rep.is_error
    finally:
        env.close()


def test_sensor_dropout_is_a_sensor_failure_until_reinitialised():
    env = TabletopEnv("pick_place", seed=1, faults={"sensor_dropout": 1.0})
    try:
        act = Action("MOVE_TO", (MUG,))
        obs, e, rep = classify(env, act)
        assert obs.diff is None and (rep.type, rep.handler) == ("SensorFailure",
                                                                "reinit_sensors")
        assert env.holds(env.expected_outcome(act)[0]) is None
        env.reinit_sensors()
        assert env.holds(env.expected_outcome(act)[0]) is True
    finally:
        env.close()


def test_occlusion_widens_the_estimate_along_the_view_and_clearing_restores_it():
    env = TabletopEnv("occluded_mug", seed=4)
    try:
        assert env._visible("mug") < 0.5
        cov = env.st.beliefs["mug"].cov()
        assert cov[0, 0] > 4 * cov[1, 1]          # the camera looks along x
        obs, e, rep = classify(env, Action("CLEAR_OBSTACLE", (MUG,)))
        assert not rep.is_error, obs.message
        assert env._visible("mug") == 1.0
        assert env.st.beliefs["mug"].spread() < 0.01
    finally:
        env.close()


def test_snapshot_and_restore_come_back_to_the_same_world():
    env = TabletopEnv("occluded_mug", seed=2)
    try:
        env.execute(Action("MOVE_TO", (MUG,)))
        snap, h0 = env.snapshot(), env.state_hash()
        first = env.execute(Action("GRASP", (MUG,))).to_json()
        after = env.state_hash()
        assert after != h0
        env.restore(snap)
        assert env.state_hash() == h0
        again = env.execute(Action("GRASP", (MUG,))).to_json()
        assert again["status"] == first["status"] and env.state_hash() == after
    finally:
        env.close()


def test_full_policy_recovers_where_flat_stops():
    env_f, flat = run("occluded_mug", "flat", seed=0)
    env_h, full = run("occluded_mug", "full", seed=0)
    try:
        assert flat.state == "FAILED" and not env_f.goal_report().success
        assert full.state == "DONE" and env_h.goal_report().success
        levels = {ev.correction for ev in full.events if ev.failed}
        assert levels & {"L1", "L2"}
    finally:
        env_f.close()
        env_h.close()
