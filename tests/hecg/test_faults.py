"""Fault injection on the real simulator: signatures, determinism, snapshots, parsing."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import pytest

from hecg.core.environment import BLOCKED, FAULT, OK, TIMEOUT, Action, Condition, Environment
from hecg.envs.faults import (
    COLLISION,
    FAULT_KINDS,
    FAULT_TO_ERROR_TYPE,
    GRASP_SLIP,
    HARDWARE_FAULT,
    PERCEPTION_MISMATCH,
    POSITIONING_ERROR,
    RECOVERABLE_KINDS,
    SENSOR_DROPOUT,
    STATE_REVERTED,
    TIMEOUT_FAULT,
    FaultInjector,
    parse_faults,
)
from hecg.envs.virtualhome import HOLDS, VirtualHomeEnv, gold_program
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError

LAMP = ("floor_lamp", 1000)
WALK_LAMP = Action("WALK", (LAMP,))
SWITCHON_LAMP = Action("SWITCHON", (LAMP,))


def injector(task_id="11_1", **kw) -> FaultInjector:
    return FaultInjector(VirtualHomeEnv(task_id), **kw)


def strip_time(obs):
    return replace(obs, elapsed_s=0.0)


def up_to_first_grab(task_id="27_2"):
    program = gold_program(task_id)
    grab = next(a for a in program if a.name == "GRAB")
    return program[: program.index(grab)], grab


def added(obs):
    return {(c["relation"], c["from_id"], c.get("to_id")) for c in obs.diff["added"]}


def test_every_kind_has_a_ground_truth_type():
    from hecg.envs.realistic import FALSE_ALARM, LASTING_KINDS

    assert set(FAULT_TO_ERROR_TYPE) == {*FAULT_KINDS, *LASTING_KINDS, FALSE_ALARM}
    assert all(isinstance(t, ErrorType) for t in FAULT_TO_ERROR_TYPE.values())
    assert HARDWARE_FAULT not in RECOVERABLE_KINDS
    assert isinstance(injector(), Environment)


def test_clean_run_is_the_bare_environment():
    env, bare = injector(fault_rate=0.0), VirtualHomeEnv("11_1")
    for a in gold_program("11_1"):
        obs = env.execute(a)
        assert obs.injected is None and env.last_injected is None
        assert strip_time(obs) == strip_time(bare.execute(a))
    assert env.state_hash() == bare.state_hash() and env.goal_report().success


def test_grasp_slip_executes_then_loses_the_hold():
    before, grab = up_to_first_grab()
    env = injector("27_2", rates={GRASP_SLIP: 1.0})
    for a in before:
        assert env.execute(a).injected is None  # only GRAB can slip
    x = grab.object_ids[0]
    obs = env.execute(grab)
    assert obs.status == OK and obs.injected == GRASP_SLIP == env.last_injected
    assert not {r for r, f, t in added(obs) if t == x} & {"HOLDS_RH", "HOLDS_LH"}
    assert ("CLOSE", 65, x) in added(obs) or env.holds(Condition("CLOSE", 65, x))
    assert not env.holds(Condition(HOLDS, 65, x))
    assert not all(env.holds(c) for c in env.expected_outcome(grab))
    env.rates = {}
    assert env.execute(grab).status == OK and env.holds(Condition(HOLDS, 65, x))


def test_perception_mismatch_acts_on_another_instance():
    env = injector(rates={PERCEPTION_MISMATCH: 1.0})
    obs = env.execute(Action("WALK", (("chair", 103),)))
    assert obs.status == OK and obs.injected == PERCEPTION_MISMATCH
    assert obs.action == Action("WALK", (("chair", 103),)) and obs.perceived == (106,)
    assert env.holds(Condition("CLOSE", 65, 106)) and not env.holds(Condition("CLOSE", 65, 103))
    # no other floor lamp in the scene: the kind does not apply
    obs = env.execute(WALK_LAMP)
    assert obs.injected is None and obs.perceived == (1000,)
    assert PERCEPTION_MISMATCH not in env.applicable(WALK_LAMP)


def test_sensor_dropout_blinds_until_reinit():
    env = injector(rates={SENSOR_DROPOUT: 1.0})
    obs = env.execute(WALK_LAMP)
    assert obs.status == OK and obs.diff is None and obs.injected == SENSOR_DROPOUT
    assert env.env.holds(Condition("CLOSE", 65, 1000))  # it did execute
    assert env.holds(Condition("CLOSE", 65, 1000)) is None
    env.rates = {}
    obs = env.execute(SWITCHON_LAMP)
    assert obs.status == OK and obs.diff is None and obs.injected == SENSOR_DROPOUT
    env.reinit_sensors()
    assert env.holds(Condition("ON", 1000)) is True
    obs = env.execute(Action("SWITCHOFF", (LAMP,)))
    assert obs.diff is not None and obs.injected is None


def test_timeout_does_not_execute():
    env = injector(rates={TIMEOUT_FAULT: 1.0})
    start = env.state_hash()
    obs = env.execute(WALK_LAMP)
    assert obs.status == TIMEOUT and not obs.executed and obs.injected == TIMEOUT_FAULT
    assert "no completion within 5.0 s" in obs.message
    assert env.state_hash() == start and env.executed == []


def test_positioning_error_stops_short():
    env = injector(rates={POSITIONING_ERROR: 1.0})
    obs = env.execute(WALK_LAMP)
    assert obs.status == OK and obs.injected == POSITIONING_ERROR
    assert ("CLOSE", 65, 1000) not in added(obs)
    assert not env.holds(Condition("CLOSE", 65, 1000))
    assert ("INSIDE", 65, 67) in added(obs)  # it did get to the room
    assert POSITIONING_ERROR not in env.applicable(Action("WALK", (("bedroom", 67),)))


def test_collision_blocks_walks_only():
    env = injector(rates={COLLISION: 1.0})
    start = env.state_hash()
    obs = env.execute(WALK_LAMP)
    assert obs.status == BLOCKED and obs.message.startswith("path blocked: collision")
    assert obs.injected == COLLISION and env.state_hash() == start
    assert env.execute(Action("FIND", (LAMP,))).injected is None


def test_state_reverted_flips_back():
    env = injector()
    env.execute(WALK_LAMP)
    env.rates = {STATE_REVERTED: 1.0}
    obs = env.execute(SWITCHON_LAMP)
    assert obs.status == OK and obs.injected == STATE_REVERTED
    assert obs.diff == {"added": [], "removed": []}
    assert env.holds(Condition("OFF", 1000)) and not env.holds(Condition("ON", 1000))


def test_hardware_fault_persists_until_human_reset():
    env = injector(hardware_rate=1.0)
    start = env.state_hash()
    for _ in range(3):
        obs = env.execute(WALK_LAMP)
        assert obs.status == FAULT and obs.message.startswith("hardware fault:")
        assert obs.injected == HARDWARE_FAULT
    env.hardware_rate = 0.0
    assert env.execute(WALK_LAMP).status == FAULT  # still stopped
    assert env.state_hash() == start
    env.human_reset()
    assert env.execute(WALK_LAMP).status == OK


def test_fault_rate_spreads_over_applicable_recoverable_kinds():
    seen = Counter()
    for task_id in ["27_2", "11_1", "688_1"]:
        env = injector(task_id, fault_rate=1.0, seed=1)
        for a in gold_program(task_id):
            kinds = env.applicable(a)
            obs = env.execute(a)
            if obs.injected is None:  # drawn a slip, stop-short or revert, but refused
                assert obs.status != OK
                continue
            assert obs.injected in kinds and obs.injected in RECOVERABLE_KINDS
            if obs.injected != SENSOR_DROPOUT:
                seen[obs.injected] += 1
            env.reinit_sensors()
    assert len(seen) >= 5


def _episode(seed, task_id="27_2", **kw):
    env = injector(task_id, seed=seed, fault_rate=0.4, **kw)
    out = [strip_time(env.execute(a)) for a in gold_program(task_id)]
    return out, env.state_hash()


def test_same_seed_same_episode_other_seed_other_episode():
    first, h1 = _episode(7)
    again, h2 = _episode(7)
    assert first == again and h1 == h2
    assert any(o.injected for o in first)
    assert _episode(8)[0] != first


def test_reset_reseeds():
    env = injector("27_2", seed=3, fault_rate=0.5)
    first = [strip_time(env.execute(a)) for a in gold_program("27_2")]
    env.reset()
    assert [strip_time(env.execute(a)) for a in gold_program("27_2")] == first


def test_snapshot_restore_continues_identically():
    env = injector("27_2", seed=5, fault_rate=0.5, hardware_rate=0.02)
    program = gold_program("27_2")
    half = len(program) // 2
    for a in program[:half]:
        env.execute(a)
    snap = env.snapshot()
    rest = [strip_time(env.execute(a)) for a in program[half:]]
    end = env.state_hash()
    for _ in range(2):
        env.restore(snap)
        assert [strip_time(env.execute(a)) for a in program[half:]] == rest
        assert env.state_hash() == end


def test_parse_faults():
    assert parse_faults("grasp_slip=0.1,timeout=0.05") == {"grasp_slip": 0.1, "timeout": 0.05}
    assert parse_faults(" collision = 1 ,") == {"collision": 1.0}
    assert parse_faults("") == {}
    for spec, text in [("grasp_slp=0.1", "did you mean grasp_slip"),
                       ("timeout=fast", "not a number"),
                       ("timeout=1.5", "[0, 1]"),
                       ("timeout", "kind=rate")]:
        with pytest.raises(ConfigError) as info:
            parse_faults(spec)
        assert text in str(info.value) and "\n" not in str(info.value)


def test_bad_constructor_rates():
    with pytest.raises(ConfigError):
        injector(rates={"meteor": 0.1})
    with pytest.raises(ConfigError):
        injector(fault_rate=2.0)


def test_docstring_examples():
    import doctest

    import hecg.envs.faults as module

    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
