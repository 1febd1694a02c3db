import json

import pytest

from hecg.core.build import from_actions
from hecg.core.environment import Action, Condition
from hecg.core.graph import (
    CORR,
    FB,
    MAIN,
    OPT,
    Node,
    PlanGraph,
    check,
    to_dot,
    to_mermaid,
    validate,
)
from hecg.exceptions import PlanError, PlanValidationError

WALK = Action("WALK", (("kitchen", 205),))
GRAB = Action("GRAB", (("cup", 7),))


def test_validate_reports_every_problem_at_once():
    g = PlanGraph()
    g.add_node(Node("a", WALK))
    g.add_node(Node("b", Action("FLY", (("cup", 7),))))
    g.add_node(Node("c", GRAB))
    g.add_edge("a", "b", MAIN)
    g.add_edge("a", "ghost", OPT)
    g.add_edge("b", "b", FB)
    problems = validate(g, {"WALK": 1, "GRAB": 1})
    text = "\n".join(problems)
    assert "points at missing node 'ghost'" in text
    assert "fallback edge b>b:fb loops to its own source" in text
    assert "node 'b': unknown action 'FLY'" in text
    assert "node 'b' has no main successor" in text
    assert "node 'c' has no main successor" in text
    assert len(problems) == 5
    with pytest.raises(PlanValidationError) as exc:
        check(g, {"WALK": 1, "GRAB": 1})
    assert len(exc.value.problems) == 5


def test_argument_count_is_checked():
    g = PlanGraph()
    g.add_node(Node("a", Action("GRAB"), terminal=True))
    assert validate(g, {"GRAB": 1}) == ["node 'a': GRAB takes 1 objects, got 0"]


def test_from_actions_derives_corr_opt_fb_edges():
    g = from_actions([WALK, GRAB], task="t")
    assert validate(g) == []
    kinds = {(e.source, e.kind, e.handler) for e in g.edges()}
    assert ("n0", MAIN, "") in kinds
    assert ("n1", CORR, "retry") in kinds
    assert ("n1", CORR, "reposition") in kinds and ("n1", CORR, "refind") in kinds
    assert ("n1", FB, "replan") in kinds and ("n1", FB, "human") in kinds
    # correction nodes return to the node they correct
    assert g.main_successor("n1.reposition") == "n1"
    assert [n.id for n in g.main_path()] == ["n0", "n1"]
    assert g.node("n1").terminal


def test_json_round_trip_keeps_everything():
    g = from_actions([WALK, GRAB], task="t")
    g.replace_node(Node("n1", GRAB, o_hat=[Condition("HOLDS", 65, 7)], terminal=True, eps=0.2))
    h = PlanGraph.loads(g.dumps())
    assert h.to_json() == g.to_json()
    assert h.node("n1").o_hat == [Condition("HOLDS", 65, 7)]


@pytest.mark.parametrize("text", ["{", "[]", json.dumps({"format": "other"}),
                                  json.dumps({"format": "hecg-plan-graph", "version": 99})])
def test_bad_json_is_a_plan_error(text):
    with pytest.raises(PlanError):
        PlanGraph.loads(text)


def test_exports_name_every_edge_kind():
    g = from_actions([WALK, GRAB])
    dot, mer = to_dot(g), to_mermaid(g)
    assert dot.startswith("digraph") and "style=dotted" in dot and "color=red" in dot
    assert mer.startswith("flowchart TD") and "==>|fb/replan|" in mer and "-->|main|" in mer
