"""VirtualHomeEnv on the real evolving-graph simulator."""

from __future__ import annotations

import statistics
import time
from dataclasses import replace

import pytest
from virtualhome_eval.simulation.evolving_graph import eval_utils
from virtualhome_eval.simulation.evolving_graph import utils as vh_utils

from hecg.core.environment import (
    OK,
    REFUSED,
    UNKNOWN_ACTION,
    Action,
    Condition,
    Environment,
    SceneObject,
)
from hecg.envs.virtualhome import (
    CHARACTER_ID,
    DATASET_ROOT,
    HOLDS,
    VirtualHomeEnv,
    action_vocabulary,
    gold_program,
    load_task,
    task_ids,
)
from hecg.exceptions import HECGError, UnknownTaskError

# a spread of tasks: doors and rooms, grabbing and putting, sitting, lying and sleeping,
# switching, opening, pouring, plugging in
SAMPLE = ["11_1", "27_2", "6_1", "26_1", "158_1", "688_1", "7_1", "181_1", "339_1", "21_2"]


def walk(name: str, i: int) -> Action:
    return Action("WALK", ((name, i),))


def one(name: str, cls: str, i: int) -> Action:
    return Action(name, ((cls, i),))


def strip_time(obs):
    return replace(obs, elapsed_s=0.0)


def full_conditions(state, ids):
    """Every condition of a simulator state that involves ``ids``, from ``to_dict()``."""
    d = state.to_dict()
    out = set()
    for e in d["edges"]:
        if e["from_id"] in ids or e["to_id"] in ids:
            out.add((e["relation_type"], e["from_id"], e["to_id"]))
    for n in d["nodes"]:
        if n["id"] in ids:
            out.update((s, n["id"], None) for s in n["states"])
    return out


def edge_key(e):
    return e["from_id"], e["relation_type"], e["to_id"]


def as_tuples(conds):
    return {(c["relation"], c["from_id"], c.get("to_id")) for c in conds}


# dataset access -------------------------------------------------------------


def test_task_ids_are_the_342_tasks_in_a_stable_order():
    ids = task_ids()
    assert len(ids) == 342 == len(set(ids))
    assert ids == task_ids()
    assert ids[0] == "3_1" and ids.index("7_1") < ids.index("11_1") < ids.index("1027_2")


def test_unknown_task_is_a_one_line_error_with_suggestions():
    with pytest.raises(UnknownTaskError) as info:
        VirtualHomeEnv("11_9")
    message = str(info.value)
    assert "\n" not in message and "11_9" in message and "11_1" in message
    assert isinstance(info.value, HECGError)
    with pytest.raises(UnknownTaskError):
        gold_program("nope")


def test_gold_program_keeps_zero_argument_actions():
    program = gold_program("339_1")
    names = [a.name for a in program]
    assert "WAKEUP" in names and "STANDUP" in names
    assert all(a.args == () for a in program if a.name in ("WAKEUP", "STANDUP"))
    assert program[0].script().startswith("[")
    assert all(all(isinstance(i, int) for i in a.object_ids) for a in program)


def test_vocabulary_covers_eai_actions_and_every_gold_program():
    vocab = action_vocabulary()
    assert {k: n for k, (_, n) in eval_utils.valid_actions.items()}.items() <= vocab.items()
    for tid in task_ids():
        for a in gold_program(tid):
            assert vocab.get(a.name) == len(a.args), (tid, a.script())


# executing ------------------------------------------------------------------


def test_protocol_and_first_steps():
    env = VirtualHomeEnv("11_1")
    assert isinstance(env, Environment)
    assert env.task_name == "Turn on light"
    obs = env.execute(walk("bedroom", 67))
    assert obs.status == OK and obs.executed and obs.message == ""
    assert obs.perceived == (67,)
    assert {"relation": "INSIDE", "from_id": 65, "to_id": 67} in obs.diff["added"]
    assert {"relation": "INSIDE", "from_id": 65, "to_id": 201} in obs.diff["removed"]
    assert env.executed == [walk("bedroom", 67)]


def test_refused_action_reports_the_simulator_and_changes_nothing():
    env = VirtualHomeEnv("11_1")
    before = env.state_hash()
    obs = env.execute(one("SWITCHON", "floor_lamp", 1000))
    assert obs.status == REFUSED and not obs.executed
    assert "is not close to" in obs.message
    assert obs.sim_error == "missing_step"
    assert obs.missing_preconditions == ["CLOSE(65, 1000)"]
    assert obs.diff == {"added": [], "removed": []}
    assert env.state_hash() == before and env.executed == []
    obs = env.execute(one("OPEN", "floor_lamp", 1000))
    assert obs.status == REFUSED and obs.sim_error == "affordance"


def test_already_satisfied_maps_to_additional_step():
    env = VirtualHomeEnv("11_1")
    for a in gold_program("11_1"):
        env.execute(a)
    obs = env.execute(one("SWITCHON", "floor_lamp", 1000))
    assert obs.status == REFUSED and obs.sim_error == "additional_step"


def test_unknown_names_ids_and_arities_are_unknown_actions():
    env = VirtualHomeEnv("11_1")
    for action, text in [
        (one("FLY", "floor_lamp", 1000), "unknown action FLY"),
        (one("SWITCH_ON", "floor_lamp", 1000), "did you mean SWITCHON"),
        (one("WALK", "unicorn", 99999), "no object with id 99999"),
        (Action("PUTBACK", (("floor_lamp", 1000),)), "takes 2 argument"),
        (Action("STANDUP", (("floor_lamp", 1000),)), "takes 0 argument"),
    ]:
        obs = env.execute(action)
        assert obs.status == UNKNOWN_ACTION and text in obs.message, (action, obs.message)
    assert env.executed == []


def test_actions_the_simulator_cannot_run_are_refused_not_raised():
    env = VirtualHomeEnv("11_1")
    obs = env.execute(one("LOOKAT_SHORT", "floor_lamp", 1000))
    assert obs.status == REFUSED and obs.message


@pytest.mark.parametrize("task_id", SAMPLE)
def test_same_states_as_eai_motion_planner(task_id):
    """Our executor path reaches exactly the states of EAI's construct_planner + eval step."""
    planner, _, gold_lines, _, _ = eval_utils.construct_planner(
        vh_utils.load_name_equivalence(), vh_utils.load_properties_data(),
        vh_utils.load_object_placing(), scenegraph_id=1, script_id=task_id,
        dataset_root=DATASET_ROOT)
    env = VirtualHomeEnv(task_id)
    program = gold_program(task_id)
    assert [a.script() for a in program] == gold_lines
    for action, line in zip(program, gold_lines, strict=True):
        ok, info = planner.my_execute_primitive_action_eval(line)
        obs = env.execute(action)
        assert (obs.status == OK) == ok, (action, obs.message)
        if not ok:
            assert obs.message == info.get_error_string()
    ours, theirs = env.sim_state.to_dict(), planner.env_state.to_dict()
    assert sorted(map(str, ours["nodes"])) == sorted(map(str, theirs["nodes"]))
    assert sorted(map(edge_key, ours["edges"])) == sorted(map(edge_key, theirs["edges"]))


@pytest.mark.parametrize("task_id", ["27_2", "158_1", "339_1"])
def test_diff_is_the_full_graph_change_restricted_to_the_action(task_id):
    env = VirtualHomeEnv(task_id)
    for action in gold_program(task_id):
        ids = {CHARACTER_ID, *action.object_ids}
        before = full_conditions(env.sim_state, ids)
        obs = env.execute(action)
        after = full_conditions(env.sim_state, ids)
        if obs.status != OK:
            continue
        assert as_tuples(obs.diff["added"]) == after - before, action
        assert as_tuples(obs.diff["removed"]) == before - after, action


def _run_gold(task_id):
    env = VirtualHomeEnv(task_id)
    broken, refused = [], []
    for action in gold_program(task_id):
        expected = env.expected_outcome(action)
        obs = env.execute(action)
        if obs.status != OK:
            refused.append((action.script(), obs.message))
            continue
        broken += [(action.script(), c.describe()) for c in expected if not env.holds(c)]
    return env, broken, refused


def test_expected_outcomes_hold_after_a_few_gold_programs():
    for task_id in SAMPLE:
        _, broken, _ = _run_gold(task_id)
        assert broken == [], task_id


@pytest.mark.slow
def test_all_gold_programs_meet_their_expected_outcomes_and_goals():
    """Every expected outcome holds right after its action succeeded, on all 342 programs;
    every gold program reaches all its goals, except 688_1 whose program grabs a held glass
    a second time (the simulator refuses it) and whose goal asks for both hands on it."""
    failed_goals = {}
    for task_id in task_ids():
        env, broken, refused = _run_gold(task_id)
        assert broken == [], task_id
        if task_id != "688_1":
            assert refused == [], task_id
        report = env.goal_report()
        if not report.success:
            failed_goals[task_id] = report.unmet
    assert failed_goals == {"688_1": ["HOLDS_LH(character.65, water_glass.1000)"]}


def test_expected_outcome_table():
    env = VirtualHomeEnv("11_1")

    def described(action):
        return [c.describe() for c in env.expected_outcome(action)]

    assert described(walk("bedroom", 67)) == ["INSIDE(65, 67)"]
    assert described(walk("floor_lamp", 1000)) == ["CLOSE(65, 1000)"]
    assert described(one("FIND", "floor_lamp", 1000)) == ["CLOSE(65, 1000)"]
    assert described(one("GRAB", "cup", 5)) == ["HOLDS(65, 5)"]
    assert described(one("OPEN", "fridge", 5)) == ["OPEN(5)"]
    assert described(one("CLOSE", "fridge", 5)) == ["CLOSED(5)"]
    assert described(one("SWITCHOFF", "tv", 5)) == ["OFF(5)"]
    assert described(Action("PUTIN", (("cup", 5), ("fridge", 6)))) == ["INSIDE(5, 6)"]
    assert described(Action("PUTBACK", (("cup", 5), ("table", 6)))) == ["ON(5, 6)"]
    assert described(one("SIT", "chair", 5)) == ["SITTING(65)", "ON(65, 5)"]
    assert described(one("TURNTO", "tv", 5)) == ["FACING(65, 5)"]
    assert described(one("PLUGIN", "toaster", 5)) == ["PLUGGED_IN(5)"]
    assert described(one("TOUCH", "tv", 5)) == described(one("LOOKAT", "tv", 5)) == []
    assert described(Action("SLEEP")) == []


def holding_after_first_grab(task_id: str) -> tuple[VirtualHomeEnv, Action, int]:
    """The task's environment once its gold program ran up to its first GRAB: the
    environment, that GRAB and the object it holds."""
    env = VirtualHomeEnv(task_id)
    program = gold_program(task_id)
    grab = next(a for a in program if a.name == "GRAB")
    for action in program[: program.index(grab) + 1]:
        env.execute(action)
    return env, grab, grab.object_ids[0]


def test_holds_resolves_the_either_hand_pseudo_relation():
    env, _, x = holding_after_first_grab("27_2")
    assert env.holds(Condition(HOLDS, CHARACTER_ID, x))
    assert not env.holds(Condition(HOLDS, CHARACTER_ID, x, negate=True))
    assert env.holds(Condition("HOLDS_RH", CHARACTER_ID, x)) != env.holds(
        Condition("HOLDS_LH", CHARACTER_ID, x))
    assert env.holds(Condition("NOT_A_RELATION", CHARACTER_ID, x)) is False
    assert env.holds(Condition("CLOSE", CHARACTER_ID, 99999)) is False


# the scene ------------------------------------------------------------------


def test_objects_relevant_first_with_rooms():
    env = VirtualHomeEnv("11_1")
    objs = env.objects()
    assert all(isinstance(o, SceneObject) for o in objs)
    assert [o.id for o in objs[:2]] == [67, 1000]
    lamp = objs[1]
    assert lamp.class_name == "floor_lamp" and lamp.room == "bedroom"
    assert "HAS_SWITCH" in lamp.properties
    assert len({o.id for o in objs}) == len(objs) > 200


def test_alternatives_same_class_same_room_first():
    env = VirtualHomeEnv("11_1")
    chairs = env.alternatives(103)
    assert [o.class_name for o in chairs] == ["chair"] * len(chairs)
    assert 103 not in [o.id for o in chairs]
    assert chairs[0].room == "bedroom" and chairs[-1].room != "bedroom"
    assert env.alternatives(1000) == [] and env.alternatives(99999) == []


def test_room_of():
    env = VirtualHomeEnv("11_1")
    assert env.room_of(1000).class_name == "bedroom"
    assert env.room_of(CHARACTER_ID).class_name == "dining_room"
    env.execute(walk("bedroom", 67))
    assert env.room_of(CHARACTER_ID).class_name == "bedroom"
    assert env.room_of(99999) is None


# goals, snapshots, hashes ---------------------------------------------------


def test_goal_report_uses_the_recorded_or_the_given_actions():
    env = VirtualHomeEnv("181_1")
    assert env.task.action_goals == ("SLEEP",)
    for a in gold_program("181_1"):
        assert env.execute(a).status == OK
    assert env.goal_report().success
    report = env.goal_report(executed=[])
    assert report.action_met == 0 and report.unmet == ["action SLEEP"]


def test_snapshot_restore_continues_identically():
    env = VirtualHomeEnv("27_2")
    program = gold_program("27_2")
    half = len(program) // 2
    for a in program[:half]:
        env.execute(a)
    snap = env.snapshot()
    hash_at_snap = env.state_hash()
    first = [strip_time(env.execute(a)) for a in program[half:]]
    end = (env.state_hash(), env.goal_report(), list(env.executed))
    for _ in range(2):
        env.restore(snap)
        assert env.state_hash() == hash_at_snap
        assert env.executed == program[:half]
        again = [strip_time(env.execute(a)) for a in program[half:]]
        assert again == first
        assert (env.state_hash(), env.goal_report(), list(env.executed)) == end
    with pytest.raises(ValueError):
        VirtualHomeEnv("11_1").restore(snap)


def test_state_hash_depends_on_the_state_not_the_path():
    env = VirtualHomeEnv("11_1")
    initial = env.state_hash()
    assert len(initial) == 64 and int(initial, 16) >= 0
    env.execute(walk("floor_lamp", 1000))
    env.execute(one("SWITCHON", "floor_lamp", 1000))
    on = env.state_hash()
    assert on != initial
    env.execute(one("SWITCHOFF", "floor_lamp", 1000))
    env.execute(walk("dining_room", 201))
    assert env.state_hash() == initial  # back where it started, by another path
    env.execute(walk("floor_lamp", 1000))
    env.execute(one("SWITCHON", "floor_lamp", 1000))
    assert env.state_hash() == on
    env.reset()
    assert env.state_hash() == initial
    assert VirtualHomeEnv("311_1").state_hash() != initial  # the task id is part of it


def test_state_hash_is_order_independent_and_cheap():
    a, b = VirtualHomeEnv("11_1"), VirtualHomeEnv("11_1")
    lamp_on = [walk("floor_lamp", 1000), one("SWITCHON", "floor_lamp", 1000)]
    open_dresser = [walk("dresser", 108), one("OPEN", "dresser", 108)]
    for x in [*lamp_on, *open_dresser, walk("bedroom", 67)]:
        assert a.execute(x).status == OK
    for x in [*open_dresser, *lamp_on, walk("bedroom", 67)]:
        assert b.execute(x).status == OK
    assert a.executed != b.executed
    assert a.state_hash() == b.state_hash()
    b.execute(one("CLOSE", "dresser", 108))  # refused: not close any more
    assert a.state_hash() == b.state_hash()
    times = []
    for _ in range(50):
        t = time.perf_counter()
        a.state_hash()
        times.append(time.perf_counter() - t)
    assert statistics.median(times) < 1e-3


def test_perturb_reports_its_diff_and_undoes_a_grab_cleanly():
    env, grab, x = holding_after_first_grab("27_2")
    diff = env.perturb(remove=[Condition(HOLDS, CHARACTER_ID, x)])
    assert {(c["relation"], c["to_id"]) for c in diff["removed"]} & {
        ("HOLDS_RH", x), ("HOLDS_LH", x)}
    assert not env.holds(Condition(HOLDS, CHARACTER_ID, x))
    assert env.execute(grab).status == OK  # it can be grabbed again
    assert env.holds(Condition(HOLDS, CHARACTER_ID, x))


def test_load_is_cached_per_process():
    assert load_task("11_1") is load_task("11_1")


def test_docstring_examples():
    import doctest

    import hecg.envs.virtualhome as module
    import hecg.envs.virtualhome_data as data
    import hecg.envs.virtualhome_state as state

    for m in (module, data, state):
        result = doctest.testmod(m)
        assert result.attempted > 0 and result.failed == 0, m.__name__


def test_refusals_name_the_container_to_open():
    """PUTIN into a closed container and GRAB from one are missing an OPEN of the
    container, not an affordance error of the object."""
    from hecg.core.environment import Condition
    from hecg.core.repair import repair_actions

    env = VirtualHomeEnv("27_2")
    for a in gold_program("27_2")[:7]:          # ... up to GRAB soap
        assert env.execute(a).status == "ok"
    assert env.holds(Condition("CLOSED", 1001))
    env.execute(Action("WALK", (("washing_machine", 1001),)))
    obs = env.execute(Action("PUTIN", (("soap", 1002), ("washing_machine", 1001))))
    assert obs.status == "refused" and obs.sim_error == "missing_step"
    assert "OPEN(1001)" in obs.missing_preconditions
    names = {o.id: o.class_name for o in env.objects()}.get
    fix = repair_actions(obs.missing_preconditions, names)
    assert [a.name for a in fix] == ["WALK", "OPEN"]


def test_preconditions_keep_the_scene_part_and_read_the_state_at_each_call():
    """What an action needs that the scene alone decides is made once per task (and
    shared by its episodes); what the state decides (the closed containers of a grabbed
    object, whether the character sits) is read at each call."""
    env = VirtualHomeEnv("27_2")
    program = gold_program("27_2")
    jacket = program[10]        # [GRAB] <clothes_jacket> (1003), in the closed washing machine

    def asserted(e: VirtualHomeEnv, action: Action) -> list[tuple[str, str]]:
        return [(c.describe(), a.script()) for c, a in e.preconditions(action)]

    close = ("CLOSE(65, 1003)", "[WALK] <clothes_jacket> (1003)")
    assert asserted(env, jacket) == [close, ("not CLOSED(1001)",
                                             "[OPEN] <washing_machine> (1001)")]
    for a in program[:8]:                       # ... opens the washing machine
        assert env.execute(a).status == OK
    assert asserted(env, jacket) == [close]
    assert VirtualHomeEnv("27_2").preconditions(jacket)[0] is env.preconditions(jacket)[0]
    put = Action("PUTIN", (("soap", 1002), ("washing_machine", 1001)))
    assert asserted(env, put) == [("HOLDS(65, 1002)", "[GRAB] <soap> (1002)"),
                                  ("CLOSE(65, 1001)", "[WALK] <washing_machine> (1001)"),
                                  ("not CLOSED(1001)", "[OPEN] <washing_machine> (1001)")]
    assert env.preconditions(Action("GRAB", (("ghost", 999999),))) == []

    sofa = VirtualHomeEnv("3_1")
    walk = Action("WALK", (("couch", 352),))
    assert asserted(sofa, walk) == [("not LYING(65)", "[STANDUP]")]
    for a in gold_program("3_1"):               # ... sits on the couch
        sofa.execute(a)
    assert asserted(sofa, walk) == [("not SITTING(65)", "[STANDUP]")]
