"""Our goal checker, and where it parts from EAI's scorer (shown with EAI's own functions)."""

from __future__ import annotations

import argparse
import json
import logging
import os

import pytest
from virtualhome_eval.evaluation.action_sequencing.scripts.evaluate_results import (
    evaluate_results,
)
from virtualhome_eval.simulation.evolving_graph import eval_utils

from hecg.core.environment import OK, Action
from hecg.envs.goals import (
    GraphDictView,
    check_goals,
    match_action_goals,
    split_goals,
)
from hecg.envs.virtualhome import PACKAGE_ROOT, VirtualHomeEnv, gold_program, load_task

GRAPH = {
    "nodes": [{"id": 65, "class_name": "character", "states": ["SITTING"]},
              {"id": 1, "class_name": "tv", "states": ["ON"]},
              {"id": 2, "class_name": "sofa", "states": []}],
    "edges": [{"from_id": 65, "relation_type": "ON", "to_id": 2},
              {"from_id": 65, "relation_type": "FACING", "to_id": 1}],
}


@pytest.fixture(autouse=True)
def quiet_eai():
    logging.disable(logging.CRITICAL)
    yield
    logging.disable(logging.NOTSET)


def plan_json(actions: list[Action]) -> str:
    """A plan written the way EAI's action-sequencing prompt asks an LLM to write it."""
    items = []
    for a in actions:
        flat = [x for c, i in a.args for x in (c, i)]
        items.append(f'"{a.name}": {json.dumps(flat)}')
    return "{" + ", ".join(items) + "}"


def run_gold(task_id: str) -> VirtualHomeEnv:
    env = VirtualHomeEnv(task_id)
    for a in gold_program(task_id):
        assert env.execute(a).status == OK
    return env


# our checker ------------------------------------------------------------------


def test_every_edge_goal_is_counted():
    view = GraphDictView(GRAPH)
    edges = [{"from_id": 65, "relation_type": "ON", "to_id": 2},
             {"from_id": 65, "relation_type": "FACING", "to_id": 1},
             {"from_id": 65, "relation_type": "HOLDS_RH", "to_id": 1}]
    report = check_goals(view, [], edges, [], [])
    assert (report.edge_total, report.edge_met) == (3, 2)
    assert report.unmet == ["HOLDS_RH(character.65, tv.1)"]
    assert check_goals(view, [], edges[:2], [], []).success


def test_node_goals_and_duplicates():
    view = GraphDictView(GRAPH)
    tv_on = {"id": 1, "class_name": "tv", "state": "ON"}
    report = check_goals(view, [tv_on, dict(tv_on), {"id": 2, "class_name": "sofa",
                                                     "state": "DIRTY"}], [], [], [])
    assert (report.node_total, report.node_met) == (2, 1)
    assert report.unmet == ["DIRTY(sofa.2)"]
    assert not check_goals(view, [{"id": 9, "class_name": "cup", "state": "ON"}],
                           [], [], []).success


def test_action_goals_are_an_ordered_subsequence_with_duplicates():
    assert match_action_goals(["LOOKAT|WATCH", "DRINK"], ["WATCH", "DRINK"]) == [True, True]
    assert match_action_goals(["DRINK", "LOOKAT|WATCH"], ["WATCH", "DRINK"]) == [True, False]
    assert match_action_goals(["DRINK", "DRINK"], ["DRINK", "WALK"]) == [True, False]
    assert match_action_goals(["DRINK", "DRINK"], ["DRINK", "WALK", "DRINK"]) == [True, True]
    assert match_action_goals(["SLEEP"], [Action("SLEEP")]) == [True]
    assert match_action_goals(["TOUCH|PUSH"], ["[PUSH]"]) == [True]
    assert match_action_goals([], ["WALK"]) == []
    report = check_goals(GraphDictView(GRAPH), [], [], ["DRINK", "DRINK"], ["DRINK"])
    assert (report.action_total, report.action_met, report.unmet) == (2, 1, ["action DRINK"])
    assert match_action_goals(["A", "B", "C"], ["B", "C", "A"]) == [False, True, True]


def test_split_goals_keeps_action_order_and_duplicates():
    nodes, edges, actions = split_goals({
        "goal": [{"id": 1, "class_name": "tv", "state": "ON"},
                 {"from_id": 65, "relation_type": "FACING", "to_id": 1},
                 {"from_id": 65, "relation_type": "FACING", "to_id": 1}],
        "actions": ["WATCH", "LOOKAT|WATCH", "WATCH"]})
    assert len(nodes) == 1 and len(edges) == 1
    assert actions == ["WATCH", "LOOKAT|WATCH", "WATCH"]
    with pytest.raises(ValueError):
        split_goals({"goal": [{"what": 1}]})


# EAI's scorer, on real tasks -------------------------------------------------------


def test_eai_never_credits_two_edge_goals_but_we_do():
    """``scene_evaluate_wID`` breaks after the first matched edge goal: task 7_1 has three
    edge goals, all true in the dataset's own final graph, and EAI calls it unsatisfied."""
    task = load_task("7_1")
    assert len(task.edge_goals) == 3
    _, edge_met, _, all_ok, *_ = eval_utils.scene_evaluate_wID(
        task.final_graph, list(task.node_goals), list(task.edge_goals), 65)
    assert (edge_met, all_ok) == (1, False)
    ours = check_goals(GraphDictView(task.final_graph), task.node_goals, task.edge_goals, [], [])
    assert (ours.edge_met, ours.success) == (3, True)
    # and so on the state the gold program reaches in the simulator
    assert run_gold("7_1").goal_report().success


def test_eai_gives_the_gold_program_no_goal_credit_but_we_do(tmp_path):
    """EAI's action-sequencing scorer skips goal scoring when the plan equals the gold
    program: the gold programs of 21_2, 60_1 and 74_1 are executable (100 %) and get 0 %
    of their goals; the same plan with one extra step gets full credit."""
    tasks = ["21_2", "60_1", "74_1"]

    def score(plans: dict[str, list[Action]], name: str) -> dict:
        folder = tmp_path / "responses" / "virtualhome" / "action_sequencing"
        folder.mkdir(parents=True, exist_ok=True)
        outputs = [{"identifier": t, "llm_output": plan_json(p)} for t, p in plans.items()]
        (folder / f"{name}_outputs.json").write_text(json.dumps(outputs))
        args = argparse.Namespace(
            dataset="virtualhome", llm_response_path=str(tmp_path / "responses"),
            resource_dir=os.path.join(PACKAGE_ROOT, "resources"),
            dataset_dir=os.path.join(PACKAGE_ROOT, "dataset"), output_dir=str(tmp_path / name))
        result = evaluate_results(args)[name][0]
        (folder / f"{name}_outputs.json").unlink()
        return result

    gold = score({t: gold_program(t) for t in tasks}, "gold")
    assert gold["trajectory_evaluation"]["execution_success_rate"] == 100.0
    assert gold["goal_evaluation"]["task_success_rate"] == 0.0
    assert gold["goal_evaluation"]["total_goal"] == 0.0

    padded = score({t: [gold_program(t)[0], *gold_program(t)] for t in tasks}, "padded")
    assert padded["goal_evaluation"]["task_success_rate"] == 100.0

    for t in tasks:
        report = run_gold(t).goal_report()
        assert report.success and report.node_total and report.edge_total and report.action_total


def test_eai_parser_drops_zero_argument_actions_but_we_count_them():
    """``load_json_preserving_order`` only matches non-empty argument lists, so ``SLEEP``
    (task 181_1's action goal) disappears from a plan; our check over the gold program,
    which the simulator runs with its ``SLEEP``, meets the goal."""
    task = load_task("181_1")
    program = gold_program("181_1")
    assert task.action_goals == ("SLEEP",) and "SLEEP" in [a.name for a in program]
    parsed = eval_utils.load_json_preserving_order(plan_json(program))
    names = [next(iter(d)) for d in parsed]
    assert "SLEEP" not in names and len(names) == len(program) - 1
    eai_lines = eval_utils.json_to_action(parsed, {f"{c}_{i}": i for a in program
                                                   for c, i in a.args})
    assert not eval_utils.check_order_with_or(list(task.action_goals), " ".join(eai_lines))
    report = run_gold("181_1").goal_report()
    assert (report.action_total, report.action_met) == (1, 1) and report.success
    # a zero-argument step the goal does not name: 26_1 stands up before drinking
    parsed = eval_utils.load_json_preserving_order(plan_json(gold_program("26_1")))
    assert "STANDUP" not in [next(iter(d)) for d in parsed]
    assert run_gold("26_1").goal_report().success


def test_docstring_examples():
    import doctest

    import hecg.envs.goals as module

    result = doctest.testmod(module)
    assert result.attempted > 0 and result.failed == 0
