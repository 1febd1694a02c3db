import json
import math

import pytest

from hecg.core.environment import GoalReport
from hecg.error_types import ErrorType, EvalCategory
from hecg.research.metrics import (
    EpisodeResult,
    aa,
    cv,
    efficiency,
    emc_confusion,
    emc_macro_accuracy,
    episode_goal_compliance,
    er,
    error_ratios,
    exec_sr,
    goal_compliance,
    goal_sr,
    lcs_length,
    summarize,
    tsr,
    tsr_c,
    tsr_r,
)


def goal(node=(0, 0), edge=(0, 0), action=(0, 0), unmet=()):
    """GoalReport json from (total, met) per kind."""
    return GoalReport(node[0], node[1], edge[0], edge[1], action[0], action[1],
                      list(unmet)).to_json()


def ep(seed=0, g=None, state="DONE", **kw):
    return EpisodeResult("vh_1", "hecg", seed, 0.1, g if g is not None else goal((1, 1)),
                         state, **kw)


WIN = goal((2, 2), (1, 1))           # ratio 1.0, success
HALF = goal((2, 1), (2, 1))          # ratio 0.5
NONE_MET = goal((1, 0), (1, 0))      # ratio 0.0


# -- EpisodeResult -----------------------------------------------------------------------------


def test_episode_result_json_round_trip():
    r = ep(g=HALF, state="FAILED", steps=7, executed=["[WALK] <kitchen> (1)"],
           succeeded=["[WALK] <kitchen> (1)"], gold=["[WALK] <kitchen> (1)", "[OPEN] <f> (2)"],
           failures=1, errors_by_type={"Timeout": 1}, errors_by_category={"execution": 1},
           corrections={"L1": 1}, replans=0, escalations=0, recovery_steps=2, llm_calls=3,
           emc_pairs=[("Timeout", "Timeout")], wall_s=1.5, unrecoverable=False,
           exec_success=False, session="sessions/x.jsonl")
    d = r.to_json()
    assert d["emc_pairs"] == [["Timeout", "Timeout"]]
    back = EpisodeResult.from_json(json.loads(json.dumps(d)))
    assert back == r


def test_episode_result_from_json_defaults_and_errors():
    d = {"task_id": "t", "variant": "v", "seed": 1, "fault_rate": 0.0, "goal": {},
         "state": "RUNNING", "future_field": 1}
    r = EpisodeResult.from_json(d)
    assert r.executed == [] and r.corrections == {} and r.session is None
    with pytest.raises(ValueError, match="goal"):
        EpisodeResult.from_json({"task_id": "t", "variant": "v", "seed": 1,
                                 "fault_rate": 0.0, "state": "DONE"})


def test_goal_properties():
    assert ep(g=HALF).goal_ratio == 0.5 and not ep(g=HALF).goal_success
    assert ep(g=WIN).goal_success
    bare = ep(g={"node_total": 4, "node_met": 1})  # no ratio / success keys
    assert bare.goal_ratio == 0.25 and not bare.goal_success
    assert ep(g={}).goal_ratio == 1.0 and ep(g={}).goal_success


# -- task success ------------------------------------------------------------------------------


def test_tsr():
    rs = [ep(g=WIN), ep(g=HALF), ep(g=NONE_MET), ep(g=goal((4, 1)))]
    assert tsr(rs) == pytest.approx((1 + 0.5 + 0 + 0.25) / 4)


def test_tsr_r_only_failed_episodes():
    rs = [ep(g=WIN, failures=0), ep(g=WIN, failures=3), ep(g=HALF, failures=1),
          ep(g=NONE_MET, failures=0)]
    assert tsr_r(rs) == pytest.approx(0.75)


def test_tsr_r_no_failures_is_zero():
    assert tsr_r([ep(g=WIN), ep(g=HALF)]) == 0.0
    assert tsr_r([]) == 0.0


def test_tsr_c():
    rs = [
        ep(g=WIN, failures=1, corrections={"L1": 2}),                   # counts
        ep(g=WIN, failures=1, corrections={"L2": 1}),                   # counts
        ep(g=WIN, failures=2, corrections={"L1": 1, "L3": 1}, replans=1),  # needed a replan
        ep(g=WIN, failures=1, corrections={"L4": 1}, escalations=1),    # needed a human
        ep(g=HALF, failures=1, corrections={"L1": 1}),                  # not a success
        ep(g=WIN, failures=0),                                           # no failure
    ]
    assert tsr_c(rs) == pytest.approx(2 / 4)


def test_tsr_c_replans_counted_even_without_level_entry():
    rs = [ep(g=WIN, failures=1, corrections={"L1": 1}, replans=1)]
    assert tsr_c(rs) == 0.0


def test_tsr_c_needs_a_correction():
    assert tsr_c([ep(g=WIN, failures=1, corrections={})]) == 0.0


def test_tsr_c_empty_subset_is_zero():
    assert tsr_c([ep(g=WIN), ep(g=HALF, failures=1)]) == 0.0


def test_er():
    rs = [ep(unrecoverable=True), ep(), ep(), ep(unrecoverable=True), ep()]
    assert er(rs) == pytest.approx(0.4)
    assert er([ep()]) == 0.0


def test_goal_sr_and_exec_sr():
    rs = [ep(g=WIN, exec_success=True), ep(g=HALF, exec_success=True), ep(g=WIN)]
    assert goal_sr(rs) == pytest.approx(2 / 3)
    assert exec_sr(rs) == pytest.approx(2 / 3)


def test_cv():
    # seed 0: 2/2 success, seed 1: 1/2, seed 2: 0/2 -> rates 1, .5, 0
    rs = [ep(0, WIN), ep(0, WIN), ep(1, WIN), ep(1, HALF), ep(2, HALF), ep(2, NONE_MET)]
    mu = 0.5
    sigma = math.sqrt(((1 - mu) ** 2 + 0 + (0 - mu) ** 2) / 3)
    assert cv(rs) == pytest.approx(sigma / mu)


def test_cv_edge_cases():
    assert cv([ep(0, HALF), ep(1, HALF)]) == 0.0       # mean 0
    assert cv([ep(0, WIN), ep(0, HALF)]) == 0.0         # one seed
    assert cv([ep(0, WIN), ep(1, WIN), ep(2, WIN)]) == 0.0


# -- actions -----------------------------------------------------------------------------------


def test_lcs_length():
    assert lcs_length([], ["a"]) == 0
    assert lcs_length(["a", "b"], ["a", "b"]) == 2
    assert lcs_length(["b", "a"], ["a", "b"]) == 1
    assert lcs_length(list("ABCBDAB"), list("BDCABA")) == 4


def test_aa():
    r1 = ep(executed=["a", "b", "c", "d"], gold=["a", "c", "d"])  # 3/4
    r2 = ep(executed=["x", "y"], gold=["a", "b"])                 # 0/2
    r3 = ep(executed=["a", "b"], gold=["a", "b", "c"])            # 2/2
    assert aa([r1, r2, r3]) == pytest.approx((0.75 + 0 + 1) / 3)


def test_aa_nothing_executed():
    assert aa([ep(executed=[], gold=[])]) == 1.0
    assert aa([ep(executed=[], gold=["a"])]) == 0.0


def test_aa_order_matters():
    assert aa([ep(executed=["b", "a"], gold=["a", "b"])]) == 0.5


def test_efficiency():
    r1 = ep(executed=["a"] * 5, gold=["a"] * 4)   # 0.8
    r2 = ep(executed=["a"] * 2, gold=["a"] * 4)   # capped at 1
    r3 = ep(executed=[], gold=["a"] * 3)          # 3/max(0,1)=3 -> capped 1
    r4 = ep(executed=["a"], gold=[])              # 0
    assert efficiency([r1, r2, r3, r4]) == pytest.approx((0.8 + 1 + 1 + 0) / 4)
    assert efficiency([ep(executed=[], gold=[])]) == 1.0


# -- goal compliance ---------------------------------------------------------------------------


def test_episode_goal_compliance_hand_computed():
    # recall: node 1/2, edge 2/2, action 1/4 -> mean 0.5833..
    g = goal((2, 1), (2, 2), (4, 1))
    r = ep(g=g, succeeded=["a", "b", "x", "c", "y"], gold=["a", "b", "c"])
    gc = episode_goal_compliance(r)
    recall = (0.5 + 1.0 + 0.25) / 3
    precision = 3 / 5
    f1 = 2 * precision * recall / (precision + recall)
    assert gc["weighted_soft_recall"] == pytest.approx(recall)
    assert gc["soft_precision"] == pytest.approx(precision)
    assert gc["soft_f1"] == pytest.approx(f1)
    assert gc["size_penalty"] == pytest.approx(3 / 5)
    assert gc["final_score"] == pytest.approx(f1 * 3 / 5)


def test_goal_compliance_weights_kinds_equally():
    # 1 node goal met, 9 edge goals unmet: unweighted would be 0.1, weighted is 0.5
    r = ep(g=goal((1, 1), (9, 0)), succeeded=["a"], gold=["a"])
    assert episode_goal_compliance(r)["weighted_soft_recall"] == 0.5


def test_goal_compliance_edge_cases():
    nothing = episode_goal_compliance(ep(g=goal((1, 0)), succeeded=[], gold=["a"]))
    assert nothing == {"weighted_soft_recall": 0.0, "soft_precision": 0.0, "soft_f1": 0.0,
                       "size_penalty": 1.0, "final_score": 0.0}
    empty = episode_goal_compliance(ep(g={}, succeeded=[], gold=[]))
    assert empty["final_score"] == 1.0
    short = episode_goal_compliance(ep(g=WIN, succeeded=["a"], gold=["a", "b"]))
    assert short["size_penalty"] == 1.0 and short["soft_precision"] == 1.0


def test_goal_compliance_averages_per_episode():
    r1 = ep(g=WIN, succeeded=["a"], gold=["a"])                  # all 1
    r2 = ep(g=NONE_MET, succeeded=["x", "y"], gold=["a"])        # recall 0, precision 0
    gc = goal_compliance([r1, r2])
    assert gc == {"weighted_soft_recall": 0.5, "soft_precision": 0.5, "soft_f1": 0.5,
                  "size_penalty": 0.75, "final_score": 0.5}


# -- errors ------------------------------------------------------------------------------------


def test_error_ratios():
    r1 = ep(errors_by_category={"grounding": 2, "execution": 1},
            errors_by_type={ErrorType.TIMEOUT: 1, "PerceptionMismatch": 2})
    r2 = ep(errors_by_category={EvalCategory.EXECUTION: 1}, errors_by_type={"Timeout": 1})
    out = error_ratios([r1, r2])
    assert out["by_category"] == {"grounding": 0.5, "precondition": 0.0, "affordance": 0.0,
                                  "execution": 0.5}
    assert out["by_type"] == {"PerceptionMismatch": 0.5, "Timeout": 0.5}
    assert out["n_by_category"] == 4 and out["n_by_type"] == 4


def test_error_ratios_no_errors():
    out = error_ratios([ep()])
    assert set(out["by_category"].values()) == {0.0}
    assert out["by_type"] == {} and out["n_by_type"] == 0
    assert error_ratios([])["n_by_category"] == 0


def test_emc_confusion():
    pairs = [("Timeout", "Timeout"), ("Timeout", "SensorFailure"),
             (ErrorType.SENSOR_FAILURE, ErrorType.SENSOR_FAILURE), ("HardwareFault", "Timeout"),
             ("Timeout", "Timeout")]
    out = emc_confusion(pairs)
    # ErrorType declaration order: SensorFailure, Timeout, HardwareFault
    assert out["labels"] == ["SensorFailure", "Timeout", "HardwareFault"]
    assert out["matrix"] == [[1, 0, 0],
                             [1, 2, 0],
                             [0, 1, 0]]


def test_emc_confusion_unknown_and_empty_labels():
    out = emc_confusion([("Custom", "Timeout"), ("Timeout", "Other")])
    assert out["labels"] == ["Timeout", "Custom", "Other"]
    assert out["matrix"] == [[0, 0, 1], [1, 0, 0], [0, 0, 0]]
    assert emc_confusion([]) == {"labels": [], "matrix": []}


def test_emc_macro_accuracy():
    pairs = [("Timeout", "Timeout"), ("Timeout", "Timeout"), ("Timeout", "Timeout"),
             ("Timeout", "SensorFailure"),                # Timeout recall 3/4
             ("HardwareFault", "Timeout")]                # HardwareFault recall 0/1
    assert emc_macro_accuracy(pairs) == pytest.approx((0.75 + 0) / 2)
    # prediction-only labels are not classes
    assert emc_macro_accuracy([("Timeout", "Timeout"), ("Timeout", "X")]) == 0.5
    assert emc_macro_accuracy([]) is None


# -- empty input and summary -------------------------------------------------------------------


@pytest.mark.parametrize("fn", [tsr, er, aa, efficiency, goal_sr, exec_sr, cv, goal_compliance,
                                summarize])
def test_empty_list_raises(fn):
    with pytest.raises(ValueError, match="at least one episode"):
        fn([])


def test_summarize():
    rs = [
        ep(0, WIN, steps=4, executed=["a", "b"], succeeded=["a", "b"], gold=["a", "b"],
           exec_success=True, llm_calls=1, wall_s=1.0),
        ep(1, HALF, "FAILED", steps=8, executed=["a", "x", "b", "y"], succeeded=["a", "b"],
           gold=["a", "b"], failures=2, corrections={"L1": 1, "L3": 1}, replans=1,
           escalations=1, recovery_steps=4, llm_calls=3, wall_s=3.0, unrecoverable=True,
           errors_by_category={"grounding": 1}, errors_by_type={"Timeout": 1},
           emc_pairs=[("Timeout", "Timeout"), ("SensorFailure", "Timeout")]),
        ep(2, WIN, steps=6, executed=["a", "b"], succeeded=["a", "b"], gold=["a", "b"],
           exec_success=True, failures=1, corrections={"L2": 1}, recovery_steps=2,
           llm_calls=2, wall_s=2.0, emc_pairs=[("Timeout", "Timeout")]),
    ]
    s = summarize(rs)
    required = {"n_episodes", "tsr", "tsr_r", "tsr_c", "er", "aa", "efficiency", "goal_sr",
                "exec_sr", "cv", "recovery_steps", "llm_calls", "escalations", "replans",
                "corrections", "error_ratios", "goal_compliance", "emc_macro_accuracy",
                "emc_confusion", "wall_s_median"}
    assert required <= set(s)
    assert s["n_episodes"] == 3 and s["n_failed_episodes"] == 2
    assert s["tsr"] == pytest.approx(2.5 / 3)
    assert s["tsr_r"] == pytest.approx(0.75)
    assert s["tsr_c"] == 1.0          # only episode 2 is a recovered success; L2 only
    assert s["er"] == pytest.approx(1 / 3)
    assert s["aa"] == pytest.approx((1 + 0.5 + 1) / 3)
    assert s["efficiency"] == pytest.approx((1 + 0.5 + 1) / 3)
    assert s["goal_sr"] == pytest.approx(2 / 3) and s["exec_sr"] == pytest.approx(2 / 3)
    assert s["cv"] == pytest.approx(math.sqrt(2) / 2)  # seed rates 1, 0, 1
    assert s["recovery_steps"] == 2.0 and s["llm_calls"] == 2.0 and s["steps"] == 6.0
    assert s["escalations"] == 1 and s["replans"] == 1
    assert s["corrections"] == {"L1": 1, "L2": 1, "L3": 1, "L4": 0}
    assert s["error_ratios"]["by_category"]["grounding"] == 1.0
    assert s["emc_macro_accuracy"] == pytest.approx(0.5)
    assert s["emc_confusion"]["labels"] == ["SensorFailure", "Timeout"]
    assert s["wall_s_median"] == 2.0
    json.dumps(s)  # JSON-ready


def test_summarize_no_failures():
    s = summarize([ep(g=WIN, executed=["a"], succeeded=["a"], gold=["a"])])
    assert s["tsr_r"] == 0.0 and s["tsr_c"] == 0.0 and s["er"] == 0.0
    assert s["emc_macro_accuracy"] is None
    assert s["emc_confusion"] == {"labels": [], "matrix": []}


def test_goal_report_json_is_asdict_with_ratio_and_success():
    from dataclasses import asdict

    report = GoalReport(2, 1, 3, 3, 1, 0, unmet=["ON(1, 2)"])
    assert report.to_json() == {**asdict(report), "ratio": 4 / 6, "success": False}
    assert list(report.to_json()) == [*asdict(report), "ratio", "success"]
    assert report.to_json()["unmet"] is not report.unmet
