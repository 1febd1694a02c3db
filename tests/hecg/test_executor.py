import dataclasses
import threading

import pytest

from hecg.core.breakpoints import Breakpoints
from hecg.core.events import AWAITING_HUMAN, DONE, FAILED, RUNNING, HumanAnswer
from hecg.core.executor import Executor
from hecg.core.executor_state import ExecutorState, Snapshot
from hecg.core.human import AutoHuman, run_answered
from hecg.episodes.episode import (
    EpisodeConfig,
    build_plan,
    make_env,
    make_policy,
    run_episode,
    start_episode,
)
from hecg.exceptions import ExecutorStateError

TASK = "27_2"


def _executor(variant="full", seed=1, **faults):
    cfg = EpisodeConfig(TASK, variant, seed, faults=faults)
    env = make_env(cfg)
    graph, planner = build_plan(cfg, env)
    return Executor(graph, env, make_policy(cfg), planner=planner)


def test_clean_run_walks_the_main_path_and_reaches_the_goal():
    ex = _executor()
    events = ex.run()
    assert ex.state == DONE
    assert [ev.node for ev in events] == [n.id for n in ex.graph.main_path()]
    assert all(not ev.failed for ev in events)
    assert ex.goal_report().success


def test_step_api_one_decision_at_a_time():
    ex = _executor()
    ev = ex.step()
    assert ev.index == 0 and ev.kind == "action" and ex.state == RUNNING
    assert ev.scores and sum(s.p for s in ev.scores) == pytest.approx(1.0)
    assert ev.chosen == "n0>n1:main" and ex.current == "n1"


def test_flat_stops_at_first_failure_full_recovers():
    flat = _executor("flat", timeout=0.5)
    flat.run()
    assert flat.state == FAILED
    assert flat.events[-1].failed and flat.events[-1].chosen is None
    full = _executor("full", timeout=0.5)
    full.run()
    assert full.state == DONE and full.goal_report().success
    assert any(ev.failed and ev.correction == "L1" for ev in full.events)


def test_hardware_fault_escalates_and_waits_for_a_human():
    ex = _executor(hardware_fault=0.3)
    while ex.state == RUNNING:
        ex.step()
    assert ex.state == AWAITING_HUMAN
    esc = ex.pending_escalation()
    assert esc.report.type == "HardwareFault" and "retry" in esc.options
    with pytest.raises(ExecutorStateError):
        ex.step()
    ev = ex.resume(HumanAnswer("retry"))
    assert ev.kind == "human" and ex.state == RUNNING and ex.current == esc.node


@pytest.mark.parametrize("answer", ["skip", "abort", "replan"])
def test_every_answer_is_applied(answer):
    ex = _executor(hardware_fault=0.3)
    while ex.state == RUNNING:
        ex.step()
    esc = ex.pending_escalation()
    ex.resume(HumanAnswer(answer, hint="try again" if answer == "replan" else None))
    if answer == "abort":
        assert ex.state == FAILED
    elif answer == "skip":
        assert ex.current == ex.graph.main_successor(esc.node)
    else:
        assert ex.current == "fb.replan"


def test_repeated_failures_replan_and_the_new_plan_is_spliced():
    ex = _executor(timeout=0.75, seed=3)
    ex.run()
    replans = [ev for ev in ex.events if ev.kind == "replan" and ev.new_nodes]
    assert replans, "expected at least one L3 replan under heavy timeouts"
    assert all(ex.graph.node(n).origin == "replan" for n in replans[0].new_nodes)
    assert not set(replans[0].new_plan) & ex.rejected


def test_override_takes_another_edge_and_is_recorded():
    ex = _executor()
    ex.step()
    ev = ex.override("n0>n0:corr/retry")
    assert ev.kind == "override" and ev.chosen_by == "human" and ex.current == "n0"
    with pytest.raises(ExecutorStateError):
        ex.override("n0>nowhere:main")


def test_same_seed_same_episode_bit_for_bit():
    a = run_episode(EpisodeConfig(TASK, "full", 7, 0.3), record=False)
    b = run_episode(EpisodeConfig(TASK, "full", 7, 0.3), record=False)
    c = run_episode(EpisodeConfig(TASK, "full", 8, 0.3), record=False)
    strip = lambda r: {k: v for k, v in r.to_json().items() if k != "wall_s"}  # noqa: E731
    assert strip(a) == strip(b)
    assert strip(a) != strip(c)


def test_snapshot_restore_continues_identically():
    ex = _executor(timeout=0.3)
    for _ in range(4):
        ex.step()
    snap = ex.snapshot()
    first = [(ev.node, ev.e, ev.chosen) for ev in ex.run()]
    ex.restore(snap)
    assert len(ex.events) == 4
    second = [(ev.node, ev.e, ev.chosen) for ev in ex.run()]
    assert first == second
    ex.restore(snap)                     # a snapshot can be restored more than once
    assert [(ev.node, ev.e, ev.chosen) for ev in ex.run()] == first


# -- the declared state ---------------------------------------------------------------------
def test_everything_a_run_changes_is_one_executor_state():
    ex = _executor(timeout=0.5)
    config = dict(vars(ex))
    ex.run()
    # only the state object changed: every other attribute is configuration
    assert {k: v for k, v in vars(ex).items() if k != "memory"} == \
        {k: v for k, v in config.items() if k != "memory"}
    assert isinstance(ex.memory, ExecutorState)
    m = ex.memory
    assert (ex.state, ex.current, ex.events, ex.graph) == (m.status, m.current, m.events, m.graph)
    assert ex.node_failures is m.node_failures and ex.failure_history is m.failure_history
    assert m.decisions == len(ex.events)           # no human answered: every step counts
    assert not hasattr(Executor, "_last_report")   # no state outside the dataclass
    assert all(f.name in ExecutorState.__doc__ for f in dataclasses.fields(ExecutorState))


def test_snapshot_is_the_env_snapshot_and_a_copy_of_the_state():
    ex = _executor(timeout=0.5)
    for _ in range(5):
        ex.step()
    snap = ex.snapshot()
    assert isinstance(snap, Snapshot) and isinstance(snap.state, ExecutorState)
    assert snap.state is not ex.memory and snap.state.events is not ex.events
    assert snap.state.graph is not ex.graph and snap.state.current == ex.current
    assert [e.to_json() for e in snap.state.events] == [e.to_json() for e in ex.events]
    assert snap.env == ex.env.snapshot()
    ex.step()
    assert len(snap.state.events) == 5 and len(ex.events) == 6     # the copy did not move


def test_last_decided_is_the_node_scored_last():
    ex = _executor()
    assert ex.last_decided is None
    ex.step()
    assert ex.last_decided == "n0"
    ex.override("n0>n0:corr/retry")
    assert ex.last_decided == "n0"
    ex.step()
    assert ex.last_decided == "n0" and ex.current == "n1"


# -- one path for human answers ---------------------------------------------------------------
def test_the_executor_asks_no_one():
    assert "human" not in Executor.__init__.__code__.co_varnames
    ex = _executor(hardware_fault=0.3)
    ex.run()
    assert ex.state == AWAITING_HUMAN and ex.events[-1].kind == "escalate"
    assert ex.events[-1].answer is None and ex.stop_reason.startswith("L4 escalation")


def test_a_batch_run_answers_through_resume_and_logs_escalate_then_human(tmp_path):
    from hecg.records.session import read_session

    res = run_episode(EpisodeConfig(TASK, seed=1, hardware_rate=0.15), session_dir=tmp_path)
    assert res.escalations >= 1 and res.goal["success"]
    events = [r["event"] for r in read_session(res.session).steps]
    kinds = [e["kind"] for e in events]
    assert kinds.count("escalate") == kinds.count("human") == res.escalations
    for i, k in enumerate(kinds):
        if k == "escalate":
            assert events[i]["answer"] is None and events[i]["state"] == AWAITING_HUMAN
            human = events[i + 1]
            assert human["kind"] == "human" and human["answer"]["by"] == "auto"
            assert human["chosen_by"] == "auto" and human["state"] == RUNNING
    # every logged event is a step, a human's answer too (docs/steps.md)
    assert res.steps == len(events)


def test_run_answered_without_a_human_stops_at_the_escalation():
    ex = _executor(hardware_fault=0.3)
    kinds = [ev.kind for ev in run_answered(ex, None)]
    assert kinds[-1] == "escalate" and ex.state == AWAITING_HUMAN
    kinds = [ev.kind for ev in run_answered(ex, AutoHuman())]
    assert kinds[0] == "human" and ex.done


def test_human_answers_do_not_spend_the_step_budget():
    ex = _executor(hardware_fault=1.0)
    ex.max_steps = 12
    list(run_answered(ex, lambda esc: HumanAnswer("retry", by="auto")))
    assert ex.state == FAILED and ex.events[-1].kind == "budget"
    humans = sum(ev.kind == "human" for ev in ex.events)
    assert humans > 0 and len(ex.events) == 12 + humans + 1


# -- run(until, stop) -------------------------------------------------------------------------
def test_run_stops_at_a_node_breakpoint_and_goes_on_past_it():
    ex = _executor()
    out = ex.run(until={"n3"})
    assert ex.current == "n3" and [ev.node for ev in out] == ["n0", "n1", "n2"]
    assert ex.stop_reason == "breakpoint: node n3 reached"
    out = ex.run(until={"n3", "n5"})          # n3 is where it is: the run goes on
    assert [ev.node for ev in out] == ["n3", "n4"] and ex.current == "n5"


def test_run_stops_on_a_predicate_and_on_breakpoints_of_a_level():
    ex = _executor(timeout=0.5)
    out = ex.run(until=lambda ev, _ex: ev.failed)
    assert out[-1].failed and not any(ev.failed for ev in out[:-1])
    assert ex.stop_reason == f"breakpoint at {out[-1].node}"
    bp = Breakpoints()
    bp.toggle("level L1")
    ex.run(until=bp)
    assert ex.events[-1].correction == "L1" and ex.stop_reason.startswith("breakpoint: level L1")


def test_run_stops_on_the_pause_flag():
    ex = _executor()
    pause = threading.Event()
    seen = []

    def on_step(ev):
        seen.append(ev.index)
        if len(seen) == 2:
            pause.set()

    out = ex.run(stop=pause, on_step=on_step)
    assert len(out) == 2 and seen == [0, 1] and ex.stop_reason == "paused"
    assert ex.run(stop=pause) == [] and ex.stop_reason == "paused"   # set: no step at all
    out = ex.run(stop=lambda: len(ex.events) >= 4)                    # a function works too
    assert len(ex.events) == 4 and len(out) == 2 and ex.state == RUNNING
    out = ex.run(max_steps=1)
    assert len(out) == 1 and ex.stop_reason == "stopped after 1 steps"


def test_run_holds_the_lock_for_each_step_and_releases_it_between():
    ex = _executor()
    lock = threading.Lock()
    held = []
    ex.run(lock=lock, on_step=lambda ev: held.append(lock.locked()), max_steps=3)
    assert held == [False, False, False]  # on_step runs outside the lock
    assert not lock.locked() and ex.stop_reason == "stopped after 3 steps"
    ex.run(lock=lock)
    assert ex.state == DONE and ex.stop_reason == "episode over: DONE"


def test_session_records_every_step(tmp_path):
    from hecg.records.session import read_session

    ep = start_episode(EpisodeConfig(TASK, "full", 2, 0.3), session_dir=tmp_path)
    ep.run()
    res = ep.close()
    s = read_session(res.session)
    assert len(s.steps) == len(ep.executor.events) and s.complete
    assert all(rec["state_hash"] for rec in s.steps)
    assert s.header["plan_graph"]["format"] == "hecg-plan-graph"


def test_action_name_mismatch_is_repaired_at_l1():
    from hecg.core.build import from_actions
    from hecg.core.environment import Action

    cfg = EpisodeConfig(TASK, "full", 0)
    env = make_env(cfg)
    gold = [a for a in build_plan(cfg, env)[1].program]
    bad = [Action("WLAK", gold[0].args), Action("FIND", (("washing_machine", 999999),))]
    graph = from_actions(bad + gold[1:], env, task=TASK)
    ex = Executor(graph, env, make_policy(cfg))
    first = ex.step()
    assert first.report.type == "ActionNameMismatch" and first.chosen == "n0>n0:corr/retry"
    second = ex.step()
    assert second.action == gold[0].script() and not second.failed
    third = ex.step()   # an id not in the scene: grounded by class name
    assert third.report.type == "ActionNameMismatch"
    fourth = ex.step()
    assert fourth.action == "[FIND] <washing_machine> (1001)" and not fourth.failed


def test_missing_step_is_repaired_from_the_refused_preconditions():
    from hecg.core.build import from_actions

    cfg = EpisodeConfig(TASK, "full", 0)
    env = make_env(cfg)
    gold = build_plan(cfg, env)[1].program
    # leave out the walk / find before the first grab: the simulator refuses it
    plan = [a for a in gold if a.name not in ("WALK", "FIND")]
    ex = Executor(from_actions(plan, env, task=TASK), env, make_policy(cfg))
    ex.run()
    repairs = [ev for ev in ex.events if ev.new_nodes and ev.kind == "action"]
    assert repairs, "expected a missing-step repair"
    first = repairs[0]
    assert first.report.handler == "repair_precondition"
    assert first.chosen.endswith("corr/repair_precondition")
    assert ex.graph.node(first.new_nodes[0]).action.name in ("WALK", "OPEN", "STANDUP")
    assert ex.goal_report().success


def test_repair_actions_from_condition_text():
    from hecg.core.repair import repair_actions

    names = {1001: "washing_machine", 1002: "soap"}.get
    acts = repair_actions(["OPEN(1001)", "CLOSE(65, 1001)", "HOLDS_RH(65, 1002)"], names)
    assert [a.name for a in acts] == ["WALK", "OPEN", "GRAB"]
    assert repair_actions(["CLOSE(65, 424242)"], names) == []


def test_a_repair_of_several_steps_is_one_chain():
    cfg = EpisodeConfig(TASK, "full", 0)
    env = make_env(cfg)
    graph, planner = build_plan(cfg, env)
    ex = Executor(graph, env, make_policy(cfg), planner=planner)
    node = ex.graph.node("n0")
    ids = ex._add_repair(node, ["CLOSE(65, 1001)", "OPEN(1001)"])
    assert [ex.graph.node(i).action.name for i in ids] == ["WALK", "OPEN"]
    assert ex.graph.main_successor(ids[0]) == ids[1]
    assert ex.graph.main_successor(ids[1]) == "n0"
