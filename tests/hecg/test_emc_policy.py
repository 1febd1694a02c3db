import math

import pytest

from hecg.core.emc import ErrorMatrix
from hecg.core.environment import BLOCKED, FAULT, REFUSED, TIMEOUT, Action, Condition, Observation
from hecg.core.graph import CORR, FB, MAIN, OPT, Edge, Node
from hecg.core.policy import Context, TransitionPolicy, guard, softmax
from hecg.exceptions import ConfigError

GRAB = Action("GRAB", (("cup", 7),))
WALK = Action("WALK", (("cup", 7),))
EMC = ErrorMatrix.default()


@pytest.mark.parametrize("obs, unmet, sensors, expected", [
    (Observation(GRAB, status=TIMEOUT), None, True, ("Timeout", "L1", "wait_retry")),
    (Observation(WALK, status=BLOCKED), None, True, ("CollisionDetected", "L2", "reroute")),
    (Observation(GRAB, status=FAULT), None, True, ("HardwareFault", "L4", "human")),
    (Observation(GRAB, diff=None), None, False, ("SensorFailure", "L1", "reinit_sensors")),
    (Observation(GRAB, perceived=(8,)), [], True, ("PerceptionMismatch", "L1", "recalibrate")),
    (Observation(WALK), [Condition("CLOSE", 65, 7)], True, ("PositioningError", "L1", "reposition")),
    (Observation(GRAB), [Condition("HOLDS", 65, 7)], True,
     ("ActionExecutionError.recoverable", "L1", "retry")),
    (Observation(GRAB, status=REFUSED, sim_error="affordance"), None, True,
     ("ActionExecutionError.unrecoverable", "L3", "replan")),
    (Observation(GRAB, status=REFUSED, sim_error="missing_step"), None, True,
     ("ActionExecutionError.recoverable", "L1", "repair_precondition")),
    (Observation(GRAB), [], True, ("None", "-", "-")),
])
def test_signatures_classify_from_observations(obs, unmet, sensors, expected):
    r = EMC.classify(obs, 1.0, unmet, 0, sensors)
    assert (r.type, r.level, r.handler) == expected


def test_classification_never_reads_the_injected_label():
    a = Observation(GRAB, status=TIMEOUT, injected="timeout")
    b = Observation(GRAB, status=TIMEOUT, injected="hardware_fault")
    assert EMC.classify(a, 1.0).to_json() == EMC.classify(b, 1.0).to_json()


def test_repeated_failures_escalate_the_level():
    obs = Observation(GRAB, status=TIMEOUT)
    assert EMC.classify(obs, 1.0, failures_at_node=0).level == "L1"
    assert EMC.classify(obs, 1.0, failures_at_node=2).severity == "repeated"
    assert EMC.classify(obs, 1.0, failures_at_node=2).level == "L3"
    assert EMC.classify(obs, 1.0, failures_at_node=5).level == "L4"


def test_matrix_is_data_that_can_be_replaced(tmp_path):
    text = (tmp_path / "m.tsv")
    rows = EMC.render()
    assert "Timeout" in rows and "wait_retry" in rows
    base = (ErrorMatrix.default().matrix)
    header = "\t".join(base[0].keys())
    lines = [header] + ["\t".join(r.values()) for r in base]
    lines = [ln.replace("Timeout\tlatency\tlow\tcontrol\tL1\twait_retry",
                        "Timeout\tlatency\tlow\tcontrol\tL2\treroute") for ln in lines]
    text.write_text("\n".join(lines))
    emc = ErrorMatrix.from_files(matrix=text)
    assert emc.classify(Observation(GRAB, status=TIMEOUT), 1.0).level == "L2"
    bad = tmp_path / "bad.tsv"
    bad.write_text("type\tsource\n")
    with pytest.raises(ConfigError):
        ErrorMatrix.from_files(matrix=bad)


def test_guards_follow_the_thresholds():
    assert guard(MAIN, 0.05, 0.1, 1.0)[0] and not guard(MAIN, 0.5, 0.1, 1.0)[0]
    assert guard(CORR, 0.5, 0.1, 1.0)[0] and not guard(CORR, 1.5, 0.1, 1.0)[0]
    assert guard(FB, 1.5, 0.1, 1.0)[0] and not guard(FB, 0.05, 0.1, 1.0)[0]


def test_softmax_sums_to_one_and_ignores_inadmissible():
    p = softmax([1.0, 2.0, float("-inf")])
    assert math.isclose(sum(p), 1.0) and p[2] == 0.0


def _edges():
    return [Edge("n", "n", CORR, "retry"), Edge("n", "n.reposition", CORR, "reposition"),
            Edge("n", "n.alt", OPT, "alternative"), Edge("n", "fb.replan", FB, "replan"),
            Edge("n", "fb.human", FB, "human"), Edge("n", "m", MAIN)]


def _ctx(report, fails=None, node_fails=1, e=1.0):
    return Context(Node("n", GRAB), e, report, 0.5, fails or {}, node_fails)


def test_mass_shifts_to_fallback_after_repeated_failure():
    pol = TransitionPolicy("full")
    rep = EMC.classify(Observation(GRAB), 1.0, [Condition("HOLDS", 65, 7)])
    first = pol.decide(_ctx(rep), _edges())
    assert first.chosen == "n>n:corr/retry"
    assert first.score("n>m:main").admissible is False
    p_fb = []
    for k in range(6):
        fails = {"n>n:corr/retry": k, "n>n.reposition:corr/reposition": k,
                 "n>n.alt:opt/alternative": k}
        rep_k = EMC.classify(Observation(GRAB), 1.0, [Condition("HOLDS", 65, 7)], k)
        d = pol.decide(_ctx(rep_k, fails, k + 1), _edges())
        p_fb.append(sum(s.p for s in d.scores if s.kind == FB))
    # mass moves to fallback as failures accumulate; once persistent, a human is asked
    assert p_fb[:5] == sorted(p_fb[:5]) and p_fb[-1] > 0.5 > p_fb[0]
    assert d.chosen == "n>fb.human:fb/human"
    for s in first.scores:
        if s.admissible:
            assert math.isclose(s.logit, 2 * s.Q - s.C - s.R + s.Phi)


def test_above_eps_max_only_fallback_and_hardware_goes_to_human():
    pol = TransitionPolicy("full")
    rep = EMC.classify(Observation(GRAB, status=FAULT), math.inf)
    d = pol.decide(_ctx(rep, e=math.inf), _edges())
    assert {s.kind for s in d.scores if s.admissible} == {FB}
    assert d.chosen == "n>fb.human:fb/human"


def test_variants():
    rep = EMC.classify(Observation(GRAB, status=TIMEOUT), 1.0)
    assert TransitionPolicy("flat").decide(_ctx(rep), _edges()).chosen is None
    fixed = TransitionPolicy("no_transition").decide(_ctx(rep), _edges())
    assert fixed.chosen == "n>n:corr/retry" and fixed.score(fixed.chosen).p == 1.0
    assert TransitionPolicy("no_risk").weights.gamma == 0
    assert TransitionPolicy("no_value").weights.alpha == 0
    assert TransitionPolicy("no_cost").weights.beta == 0
    with pytest.raises(ConfigError):
        TransitionPolicy("nope")


def test_threshold_scale_changes_admissibility():
    rep = EMC.classify(Observation(GRAB), 0.5, [Condition("HOLDS", 65, 7)])
    tight = TransitionPolicy("full", threshold_scale=0.25).decide(_ctx(rep, e=0.5), _edges())
    assert {s.kind for s in tight.scores if s.admissible} == {FB}
    loose = TransitionPolicy("full", threshold_scale=6.0).decide(_ctx(rep, e=0.5), _edges())
    assert loose.chosen == "n>m:main"


def test_phi_enters_the_logit():
    rep = EMC.classify(Observation(GRAB, status=TIMEOUT), 1.0)
    pol = TransitionPolicy("full", phi=lambda ctx, edges: {"n>n.alt:opt/alternative": 5.0})
    d = pol.decide(_ctx(rep), _edges())
    assert d.chosen == "n>n.alt:opt/alternative" and d.score(d.chosen).Phi == 5.0
    assert TransitionPolicy("no_llm", phi=pol.phi).decide(_ctx(rep), _edges()).chosen != d.chosen


def test_sampling_follows_the_softmax_and_is_seeded():
    import random

    rep = EMC.classify(Observation(GRAB, status=TIMEOUT), 1.0)
    picks = [TransitionPolicy("full", sample=True, rng=random.Random(s)).decide(
        _ctx(rep), _edges()).chosen for s in range(300)]
    top = TransitionPolicy("full").decide(_ctx(rep), _edges())
    share = picks.count(top.chosen) / len(picks)
    assert abs(share - top.score(top.chosen).p) < 0.08
    assert len(set(picks)) > 1
    again = [TransitionPolicy("full", sample=True, rng=random.Random(s)).decide(
        _ctx(rep), _edges()).chosen for s in range(300)]
    assert picks == again
