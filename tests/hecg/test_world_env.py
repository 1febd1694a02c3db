"""WorldEnv on the real VirtualHome simulator: the robot-time clock and budget, a fragile
object broken by a re-grasp, snapshots and determinism, and the hooks seen through it."""

from __future__ import annotations

import pytest

from hecg.core.environment import BROKEN, OK, TIMEOUT, Clocked, Environment, Perturbable
from hecg.core.executor import Executor
from hecg.core.human import AutoHuman, run_answered
from hecg.envs.faults import FaultInjector
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.envs.world import IDEAL, WorldProfile
from hecg.envs.world_env import WorldEnv, WorldGoalReport
from hecg.episodes.episode import EpisodeConfig, build_plan, episode_result, make_policy
from hecg.exceptions import ConfigError
from hecg.vocab import Status

TASK = "27_2"
PROGRAM = gold_program(TASK)
GRAB_SOAP = next(a for a in PROGRAM if a.name == "GRAB")
SOAP = GRAB_SOAP.args[0]


def profile(**sections) -> WorldProfile:
    return WorldProfile.from_json({"world": {"name": "tiny"}, **sections}, where="test profile")


def fragile_soap(p: float) -> WorldProfile:
    return profile(consequences={"fragile": ["Soap"], "regrasp_break": p},
                   budget={"replan_s": 7.0, "human_s": 11.0, "timeout_s": 3.0},
                   durations={"default": 2.0, "GRAB": 4.0})


def wrapped(world: WorldProfile, budget: float | None = None, seed: int = 0,
            **rates) -> WorldEnv:
    return WorldEnv(FaultInjector(VirtualHomeEnv(TASK), rates=rates or None, seed=seed),
                    world, budget, seed)


def episode(world: WorldProfile, budget: float | None = None, seed: int = 0, **rates):
    """An executor episode over the wrapped environment, to its end (L4 answered)."""
    cfg = EpisodeConfig(TASK, "full", seed, world=world)
    env = wrapped(world, budget, seed, **rates)
    graph, planner = build_plan(cfg, env)
    ex = Executor(graph, env, make_policy(cfg), planner=planner)
    list(run_answered(ex, AutoHuman()))
    return ex, episode_result(cfg, ex, list(planner.program), 0.0, None)


def up_to_grab(env: WorldEnv) -> None:
    for a in PROGRAM[: PROGRAM.index(GRAB_SOAP)]:
        assert env.execute(a).status == OK


# -- the protocols ---------------------------------------------------------------------------
def test_the_hooks_are_seen_through_the_wrapper():
    env = wrapped(fragile_soap(0.0))
    assert isinstance(env, Clocked) and isinstance(env, Environment)
    assert isinstance(env, Perturbable) and env.character_id == env.env.character_id
    assert not isinstance(FaultInjector(VirtualHomeEnv(TASK)), Clocked)
    assert (env.task_id, env.task_name) == (TASK, env.env.task_name)
    assert env.state_hash() == FaultInjector(VirtualHomeEnv(TASK)).state_hash()
    assert env.irreversible is None and env.time_left() is None


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ConfigError, match="WorldProfile"):
        WorldEnv(VirtualHomeEnv(TASK), {"budget": {}}, None)
    with pytest.raises(ConfigError, match="at least 0"):
        WorldEnv(VirtualHomeEnv(TASK), IDEAL, -1.0)
    with pytest.raises(ConfigError, match="nothing to charge for 'lunch'"):
        WorldEnv(VirtualHomeEnv(TASK), IDEAL, None).charge("lunch")


# -- the clock -------------------------------------------------------------------------------
def test_every_action_costs_its_duration_and_a_timeout_its_deadline():
    env = wrapped(fragile_soap(0.0), budget=100.0)
    up_to_grab(env)
    n = PROGRAM.index(GRAB_SOAP)
    assert env.clock_s() == 2.0 * n
    assert env.execute(GRAB_SOAP).status == OK
    assert env.clock_s() == 2.0 * n + 4.0
    env.charge("replan")
    env.charge("human")
    assert env.clock_s() == 2.0 * n + 4.0 + 7.0 + 11.0
    assert env.time_left() == 100.0 - env.clock_s()
    timing_out = wrapped(fragile_soap(0.0), timeout=1.0)
    assert timing_out.execute(PROGRAM[0]).status == TIMEOUT
    assert timing_out.clock_s() == 2.0 + 3.0
    timing_out.reset()
    assert timing_out.clock_s() == 0.0


def test_the_budget_ends_an_executor_episode():
    world = profile(budget={"slack": 0.5}, durations={"default": 5.0})
    budget = world.budget_s(PROGRAM)
    assert budget == 0.5 * 5.0 * len(PROGRAM)
    ex, res = episode(world, budget)
    assert res.end_reason == "budget" and res.state == Status.FAILED
    assert res.world == "tiny"
    assert res.robot_time == 5.0 * 7 >= budget and res.steps == 7
    assert not res.goal["success"]
    assert "time budget spent" in ex.events[-1].note
    # with the whole budget (twice the nominal duration) the same episode reaches its goals
    roomy = profile(budget={"slack": 2.0}, durations={"default": 5.0})
    _, res = episode(roomy, roomy.budget_s(PROGRAM))
    assert res.end_reason == "goals_met" and res.robot_time == 5.0 * len(PROGRAM)


# -- consequences ----------------------------------------------------------------------------
def test_a_first_grasp_never_breaks_a_regrasp_does():
    env = wrapped(fragile_soap(1.0), grasp_slip=1.0)      # every grab slips: grab again
    up_to_grab(env)
    before = env.state_hash()
    first = env.execute(GRAB_SOAP)
    assert first.status == OK and env.irreversible is None and env.grasps == {SOAP[1]: 1}
    again = env.execute(GRAB_SOAP)
    msg = f"<{SOAP[0]}> ({SOAP[1]}) broke: dropped while grasped again"
    assert (again.status, again.message, again.injected) == (BROKEN, msg, "grasp_slip")
    assert env.irreversible == msg and env.broken == {SOAP[1]: f"<{SOAP[0]}> ({SOAP[1]})"}
    report = env.goal_report(PROGRAM)
    assert isinstance(report, WorldGoalReport) and not report.success
    assert report.to_json()["broken"] == [f"<{SOAP[0]}> ({SOAP[1]})"]
    assert env.state_hash() != before and env.state_hash() != env.env.state_hash()


def test_a_fragile_object_grasped_twice_by_design_does_not_break():
    # the profile: "grasped again after a failed grasp". 26_1's gold program grabs the cup,
    # puts it in the sink and grabs it again by design: no failed grasp, nothing breaks, at
    # a break rate of 1
    cup = profile(consequences={"fragile": ["cup"], "regrasp_break": 1.0})
    env = WorldEnv(FaultInjector(VirtualHomeEnv("26_1")), cup, None, 0)
    program = gold_program("26_1")
    grabs = [a for a in program if a.name == "GRAB"]
    assert len(grabs) == 2 and grabs[0] == grabs[1]
    for a in program:
        assert env.execute(a).status == OK, a.script()
    assert env.irreversible is None and env.grasps == {grabs[0].args[0][1]: 2}
    assert env.goal_report(program).success
    # once a grasp failed, the next one is a re-grasp and breaks it (rate 1)
    slipping = wrapped(fragile_soap(1.0), grasp_slip=1.0)
    up_to_grab(slipping)
    assert slipping.execute(GRAB_SOAP).injected == "grasp_slip"
    assert slipping.execute(GRAB_SOAP).status == BROKEN


def test_a_sturdy_object_or_a_zero_rate_never_breaks():
    for world in (fragile_soap(0.0), profile(consequences={"regrasp_break": 1.0,
                                                           "fragile": ["cup"]})):
        env = wrapped(world, grasp_slip=1.0)
        up_to_grab(env)
        assert [env.execute(GRAB_SOAP).status for _ in range(3)] == [OK] * 3
        assert env.grasps == {SOAP[1]: 3}
        assert env.irreversible is None and not isinstance(env.goal_report(), WorldGoalReport)


def test_a_regrasp_after_a_slip_ends_the_episode_irreversible():
    ex, res = episode(fragile_soap(1.0), grasp_slip=1.0)
    assert res.end_reason == "irreversible" and res.state == Status.FAILED
    assert not res.goal["success"] and res.goal["broken"] == [f"<{SOAP[0]}> ({SOAP[1]})"]
    last = ex.events[-1]
    assert last.observation["status"] == BROKEN and last.injected == "grasp_slip"
    assert (last.report.type, last.report.source, last.report.severity) == \
        ("ActionExecutionError.unrecoverable", "consequence", "critical")
    assert last.note.endswith("irreversible: " + ex.env.irreversible)
    grabs = [a for a in res.executed if a.startswith("[GRAB]")]
    assert len(grabs) == 2
    # without the consequence the slip is recovered and the goals are met
    _, res = episode(fragile_soap(0.0), grasp_slip=1.0)
    assert res.end_reason != "irreversible" and res.robot_time > 0


# -- fork, replay, determinism ---------------------------------------------------------------
def test_snapshot_and_restore_bring_back_the_clock_the_grasps_and_what_broke():
    env = wrapped(fragile_soap(1.0), budget=60.0, grasp_slip=1.0)
    up_to_grab(env)
    env.execute(GRAB_SOAP)
    snap, before = env.snapshot(), (env.clock_s(), env.state_hash(), dict(env.grasps))
    broken = env.execute(GRAB_SOAP)
    after = (env.clock_s(), env.state_hash(), env.irreversible)
    assert broken.status == BROKEN
    env.restore(snap)
    assert (env.clock_s(), env.state_hash(), dict(env.grasps)) == before
    assert env.irreversible is None and env.broken == {}
    assert not isinstance(env.goal_report(), WorldGoalReport)
    again = env.execute(GRAB_SOAP)
    assert again.status == BROKEN and (env.clock_s(), env.state_hash(),
                                       env.irreversible) == after
    broken_snap = env.snapshot()
    env.reset()
    assert (env.clock_s(), env.grasps, env.broken, env.irreversible) == (0.0, {}, {}, None)
    env.restore(broken_snap)
    assert env.irreversible == after[2] and env.state_hash() == after[1]


def test_draws_are_order_independent_and_runs_repeat():
    world = fragile_soap(0.5)
    outcomes = []
    for extra_queries in (0, 5):
        env = wrapped(world, seed=3, grasp_slip=1.0)
        up_to_grab(env)
        for n in range(extra_queries):
            env.draw("regrasp_break", SOAP[1], n)     # looking never shifts a later draw
        outcomes.append([env.execute(GRAB_SOAP).status for _ in range(8)])
    assert outcomes[0] == outcomes[1] and outcomes[0][0] == OK
    assert outcomes[0].count(BROKEN) == 1     # once broken, it breaks no more
    seeds = {s: [wrapped(world, seed=s).draw("regrasp_break", SOAP[1], n) for n in range(4)]
             for s in range(3)}
    assert len({tuple(v) for v in seeds.values()}) == 3

    def trace(seed):
        ex, res = episode(world, 200.0, seed, grasp_slip=0.6, timeout=0.1)
        return [(ev.node, ev.observation and ev.observation["status"], ev.state_hash)
                for ev in ex.events], res.end_reason, res.robot_time

    assert trace(1) == trace(1)
    assert trace(2) == trace(2)
