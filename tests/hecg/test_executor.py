import pytest

from hecg.events import AWAITING_HUMAN, DONE, FAILED, RUNNING, HumanAnswer
from hecg.exceptions import ExecutorStateError
from hecg.executor import Executor
from hecg.runner import EpisodeConfig, build_plan, make_env, make_policy, run_episode, start_episode

TASK = "27_2"


def _executor(variant="full", seed=1, human=None, **faults):
    cfg = EpisodeConfig(TASK, variant, seed, faults=faults)
    env = make_env(cfg)
    graph, planner = build_plan(cfg, env)
    return Executor(graph, env, make_policy(cfg), planner=planner, human=human)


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
    second = [(ev.node, ev.e, ev.chosen) for ev in ex.run()]
    assert first == second


def test_session_records_every_step(tmp_path):
    from hecg.session import read_session

    ep = start_episode(EpisodeConfig(TASK, "full", 2, 0.3), session_dir=tmp_path)
    ep.executor.run()
    res = ep.close()
    s = read_session(res.session)
    assert len(s.steps) == len(ep.executor.events) and s.complete
    assert all(rec["state_hash"] for rec in s.steps)
    assert s.header["plan_graph"]["format"] == "hecg-plan-graph"


def test_action_name_mismatch_is_repaired_at_l1():
    from hecg.build import from_actions
    from hecg.envs.base import Action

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
    from hecg.build import from_actions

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
    from hecg.repair import repair_actions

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
