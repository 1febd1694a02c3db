"""The realistic world's VirtualHome mechanisms: lasting causes, partial observability,
consequences of replanning, and their exact replay."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hecg.core.environment import BLOCKED, OK, TIMEOUT, Action, Condition
from hecg.core.human import run_answered
from hecg.envs.faults import FAULT_TO_ERROR_TYPE, FaultInjector
from hecg.envs.realistic import (
    LASTING_KINDS,
    STUCK,
    RealisticInjector,
    UndoingReplanner,
)
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.envs.world import IDEAL, WorldProfile, resolve_world
from hecg.episodes.episode import (
    EpisodeConfig,
    make_env,
    retry_outcomes,
    run_episode,
    start_episode,
)

REALISTIC = resolve_world("realistic")


def world(**sections) -> WorldProfile:
    return WorldProfile.from_json(sections)


def walk_to(env, target_id: int) -> None:
    obj = next(o for o in env.objects() if o.id == target_id)
    room = env.room_of(target_id)
    env.env.execute(Action("WALK", ((room.class_name, room.id),)))
    env.env.execute(Action("WALK", ((obj.class_name, obj.id),)))


def openable(env) -> tuple[str, int]:
    for a in gold_program(env.task_id):
        if a.name == "OPEN":
            return a.args[0]
    raise AssertionError("no OPEN in the task")


# -- which world builds what --------------------------------------------------------------
def test_ideal_builds_the_first_round_injector():
    env = make_env(EpisodeConfig("27_2", seed=1, fault_rate=0.15))
    assert type(env) is FaultInjector
    assert EpisodeConfig("27_2").world is IDEAL


def test_realistic_builds_a_clocked_realistic_world():
    from hecg.core.environment import Clocked

    env = make_env(EpisodeConfig("27_2", seed=1, world="realistic"))
    assert isinstance(env, Clocked)
    assert isinstance(env.env, RealisticInjector)
    assert env.time_left() > 0


def test_every_label_has_a_ground_truth_type():
    for kind in (*LASTING_KINDS, "false_alarm"):
        assert kind in FAULT_TO_ERROR_TYPE


# -- lasting causes -----------------------------------------------------------------------
def test_a_stuck_door_keeps_failing_where_a_transient_one_clears():
    task = "27_2"
    stuck = world(lasting={"stuck": 1.0, "stuck_retry_frees": 0.0,
                           "stuck_approach_frees": 0.0})
    env = RealisticInjector(VirtualHomeEnv(task), stuck, seed=1)
    door = openable(env)
    walk_to(env, door[1])
    cond = Condition("OPEN", door[1])
    for _ in range(4):     # every retry fails: the cause lasts
        obs = env.execute(Action("OPEN", (door,)))
        assert obs.status == OK and obs.injected == STUCK
        assert env.holds(cond) is False
    env.human_reset()      # a person frees it
    obs = env.execute(Action("OPEN", (door,)))
    assert obs.injected is None and env.holds(cond) is True

    transient = FaultInjector(VirtualHomeEnv(task), rates={"state_reverted": 1.0}, seed=1)
    walk_to(transient, door[1])
    assert transient.execute(Action("OPEN", (door,))).injected == "state_reverted"
    transient.rates = {}
    assert transient.execute(Action("OPEN", (door,))).injected is None
    assert transient.holds(cond) is True


def test_a_different_approach_frees_a_stuck_door():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(lasting={"stuck": 1.0, "stuck_retry_frees": 0.0,
                                           "stuck_approach_frees": 1.0}), seed=1)
    door = openable(env)
    walk_to(env, door[1])
    assert env.execute(Action("OPEN", (door,))).injected == STUCK
    env.execute(Action("WALK", (door,)))          # re-approach: a different pull
    assert env.execute(Action("OPEN", (door,))).injected is None


def test_forcing_a_stuck_door_can_trip_a_hardware_fault():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(lasting={"stuck": 1.0, "stuck_retry_frees": 0.0,
                                           "stuck_approach_frees": 0.0},
                                  consequences={"force_damage": 1.0}), seed=1)
    door = openable(env)
    walk_to(env, door[1])
    assert env.execute(Action("OPEN", (door,))).injected == STUCK
    obs = env.execute(Action("OPEN", (door,)))
    assert obs.status == "fault" and "forcing" in obs.message
    assert env.hardware_down


def test_a_lasting_blocked_path_stays_until_a_reroute():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(faults={"collision": 1.0},
                                  lasting={"blocked_lasts": 1.0, "blocked_clears": 0.0,
                                           "reroute_clears": 1.0}), seed=2)
    walk = next(a for a in gold_program("27_2") if a.name == "WALK" and
                env.room_of(a.args[0][1]).id != a.args[0][1])
    assert env.execute(walk).status == BLOCKED
    env.rates = {}           # no new collisions: what follows is the lasting obstacle
    assert env.execute(walk).injected == "blocked_path"
    room = env.room_of(walk.args[0][1])
    env.execute(Action("WALK", ((room.class_name, room.id),)))     # the room's way round
    assert env.execute(walk).status == OK


# -- partial observability ----------------------------------------------------------------
def test_an_unseen_slip_passes_its_check_and_surfaces_downstream():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(faults={"grasp_slip": 1.0},
                                  observability={"detect_grasp_slip": 0.0}), seed=1)
    program = gold_program("27_2")
    k = next(i for i, a in enumerate(program) if a.name == "GRAB")
    for a in program[:k]:
        env.execute(a)
    grab = program[k]
    obs = env.execute(grab)
    assert obs.injected == "grasp_slip"
    held = [c for c in env.expected_outcome(grab) if c.relation.startswith("HOLDS")]
    assert held and all(env.holds(c) for c in held)        # the check is fooled
    env.rates = {}
    later = [a for a in program[k + 1:] if a.name.startswith("PUT")][0]
    for a in program[k + 1: program.index(later)]:
        env.execute(a)
    assert env.execute(later).status != OK                 # it shows up here


def test_a_timed_out_walk_can_look_blocked():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(faults={"timeout": 1.0},
                                  observability={"timeout_looks_blocked": 1.0}), seed=1)
    obs = env.execute(gold_program("27_2")[0])
    assert obs.status == BLOCKED and obs.injected == "timeout"
    env2 = RealisticInjector(VirtualHomeEnv("27_2"), world(faults={"timeout": 1.0}), seed=1)
    assert env2.execute(gold_program("27_2")[0]).status == TIMEOUT


def test_a_stale_sensor_reading_looks_like_an_action_that_did_not_take():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(faults={"sensor_dropout": 1.0},
                                  observability={"stale_reading": 1.0}), seed=1)
    walk = gold_program("27_2")[0]
    obs = env.execute(walk)
    assert obs.diff == {"added": [], "removed": []} and obs.injected == "sensor_dropout"
    assert not all(env.holds(c) for c in env.expected_outcome(walk))
    env.reinit_sensors()
    assert all(env.holds(c) for c in env.expected_outcome(walk))


def test_misread_checks_raise_false_alarms():
    env = RealisticInjector(VirtualHomeEnv("27_2"),
                            world(observability={"check_false_negative": 1.0}), seed=1)
    walk = gold_program("27_2")[0]
    obs = env.execute(walk)
    assert obs.injected == "false_alarm"
    assert FAULT_TO_ERROR_TYPE[obs.injected].value == "None"
    assert not any(env.holds(c) for c in env.expected_outcome(walk))


# -- consequences of replanning ------------------------------------------------------------
def test_a_wrong_replan_undoes_the_last_undoable_action():
    assert UndoingReplanner.undo(["[OPEN] <fridge> (5)", "[WALK] <kitchen> (1)"]) == \
        Action("CLOSE", (("fridge", 5),))
    assert UndoingReplanner.undo(["[WALK] <kitchen> (1)"]) is None


# -- whole episodes ------------------------------------------------------------------------
TASKS = ["27_2", "11_1", "3_1", "40_1", "60_1"]


@pytest.mark.slow
def test_mechanisms_are_live_in_realistic_episodes():
    from hecg.envs.virtualhome import task_ids

    tasks = task_ids()[:40]
    totals = {"lasting": [0, 0], "transient": [0, 0]}
    ends, flat, full = set(), 0, 0
    for t in tasks:
        for seed in (1, 2):
            for variant in ("flat", "full"):
                ep = start_episode(EpisodeConfig(t, variant, seed=seed, world="realistic"),
                                   record=False)
                events = list(run_answered(ep.executor, ep.human))
                res = ep.close()
                ends.add(res.end_reason)
                if variant == "full":
                    full += res.goal["success"]
                    for k, (n, ok) in retry_outcomes(events).items():
                        totals[k][0] += n
                        totals[k][1] += ok
                else:
                    flat += res.goal["success"]
    assert {"budget", "irreversible"} <= ends, ends
    lasting, transient = (ok / n for n, ok in (totals["lasting"], totals["transient"]))
    assert totals["lasting"][0] >= 5 and totals["transient"][0] >= 20, totals
    assert lasting < transient, totals
    assert flat < full


def test_realistic_episodes_are_deterministic_and_replay_with_check(tmp_path):
    cfg = EpisodeConfig("27_2", "full", seed=3, world="realistic", fault_rate=0.2)
    a = run_episode(cfg, session_dir=tmp_path)
    b = run_episode(cfg, record=False)
    assert a.executed == b.executed and a.end_reason == b.end_reason
    assert a.robot_time == b.robot_time > 0 and a.world == "realistic"
    done = subprocess.run([sys.executable, "-m", "hecg.cli.main", "replay", a.session, "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


def test_snapshot_and_restore_come_back_to_the_same_world():
    ep = start_episode(EpisodeConfig("27_2", "full", seed=5, world="realistic",
                                     fault_rate=0.3), record=False)
    ex = ep.executor
    ex.step()
    snap = ex.snapshot()
    first = [ex.step().to_json() for _ in range(4)]
    ex.restore(snap)
    again = [ex.step().to_json() for _ in range(4)]
    def strip(events):
        for e in events:
            e.pop("wall_s", None)
            e.get("observation", {}).pop("elapsed_s", None)     # the simulator's wall time
        return events

    assert strip(first) == strip(again)


# -- what the error matrix's figures count --------------------------------------------------
def test_a_timeout_that_looks_blocked_reads_as_a_collision_does():
    walk = gold_program("27_2")[0]
    looks = RealisticInjector(VirtualHomeEnv("27_2"),
                              world(faults={"timeout": 1.0},
                                    observability={"timeout_looks_blocked": 1.0}), seed=1)
    real = RealisticInjector(VirtualHomeEnv("27_2"), world(faults={"collision": 1.0}), seed=1)
    a, b = looks.execute(walk), real.execute(walk)
    assert (a.status, a.message) == (b.status, b.message) == \
        (BLOCKED, f"path blocked: collision on the way to <{walk.args[0][0]}> "
                  f"({walk.args[0][1]})")
    assert (a.injected, b.injected) == ("timeout", "collision")


def test_the_emc_is_scored_on_the_steps_it_judged():
    # every grasp slips and none is seen: the belief never judges those steps, so they are
    # no EMC pairs (they were, each a confident "None" against GraspSlip) but undetected
    slips = EpisodeConfig("27_2", "full", seed=1, world=world(
        faults={"grasp_slip": 1.0}, observability={"detect_grasp_slip": 0.0}))
    r = run_episode(slips, record=False)
    assert r.emc_undetected >= 1
    assert all(t != FAULT_TO_ERROR_TYPE["grasp_slip"].value or p != "None"
               for t, p in r.emc_pairs)
    # misread checks: the failed steps they cause are judged, with truth "None"
    alarms = EpisodeConfig("27_2", "full", seed=1, world=world(
        observability={"check_false_negative": 0.3}))
    r = run_episode(alarms, record=False)
    assert r.failures >= 1
    assert any(t == "None" for t, _ in r.emc_pairs)
    assert len(r.emc_pairs) == len(r.emc_confidence) <= r.failures
