"""The error matrix's belief: likelihood tables, the policy's expectation over the belief,
its logging, and the realistic world's table."""

import json
import math
from dataclasses import replace

import pytest

from hecg.core.emc import ErrorMatrix, ErrorReport, read_likelihoods
from hecg.core.environment import BLOCKED, FAULT, REFUSED, TIMEOUT, Action, Condition, Observation
from hecg.core.graph import CORR, FB, MAIN, Edge, Node
from hecg.core.params import PolicyParams
from hecg.core.policy import Context, TransitionPolicy, expected
from hecg.episodes.episode import EpisodeConfig, run_episode, start_episode
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError
from hecg.records.session import read_session
from hecg.research.replay import SessionReplayer
from hecg.vocab import LEVELS

GRAB = Action("GRAB", (("cup", 7),))
WALK = Action("WALK", (("cup", 7),))
HEADER = "status\tsensors\tperceived\tsim_error\tunmet\ttype\tsource\tseverity\tp\n"
TABLE = HEADER + (
    "# a comment line\n"
    "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t3\n"
    "timeout\t*\t*\t*\t*\tCollisionDetected\tblocked_path\tmedium\t1\n"
    "blocked\t*\t*\t*\t*\tTimeout\tlatency\tlow\t0.5\n"
    "blocked\t*\t*\t*\t*\tCollisionDetected\tblocked_path\tmedium\t0.5\n"
    "ok\tok\tmatch\t*\tclose\tPositioningError\tactuation_slip\tmedium\t0.2\n"
    "ok\tok\tmatch\t*\tclose\tActionExecutionError.unrecoverable\tunseen_object\thigh\t0.6\n"
    "ok\t*\t*\t*\tclose\tSensorFailure\tsensor_dropout\tlow\t1\n")

# observations and what the packaged tables alone make of them (the first round's classes)
OBSERVATIONS = [
    (Observation(GRAB, status=TIMEOUT), None, True, 0),
    (Observation(WALK, status=BLOCKED), None, True, 0),
    (Observation(GRAB, status=FAULT), None, True, 0),
    (Observation(GRAB, diff=None), None, False, 0),
    (Observation(GRAB, perceived=(8,)), [], True, 0),
    (Observation(WALK), [Condition("CLOSE", 65, 7)], True, 0),
    (Observation(WALK), [Condition("CLOSE", 65, 7)], True, 3),
    (Observation(GRAB), [Condition("HOLDS", 65, 7)], True, 1),
    (Observation(GRAB, status=REFUSED, sim_error="affordance"), None, True, 0),
    (Observation(GRAB, status=REFUSED, sim_error="missing_step"), None, True, 0),
    (Observation(GRAB), [], True, 0),
]
OLD_KEYS = ["type", "source", "severity", "category", "level", "handler", "eval_category",
            "runtime_class", "e", "failures_at_node", "features"]


def _emc(text: str = TABLE) -> ErrorMatrix:
    base = ErrorMatrix.default()
    return ErrorMatrix(base.signatures, base.matrix, likelihoods=read_likelihoods(text))


# -- the table ------------------------------------------------------------------------------
def test_a_table_from_text_gives_the_normalised_belief_of_the_first_matching_pattern():
    r = _emc().classify(Observation(WALK, status=TIMEOUT), 1.0)
    assert r.belief == {"Timeout": 0.75, "CollisionDetected": 0.25}
    assert (r.type, r.source, r.level, r.handler) == ("Timeout", "latency", "L1", "wait_retry")
    assert [(p, h.type, h.level, h.handler) for p, h in r.hypotheses] == [
        (0.75, "Timeout", "L1", "wait_retry"), (0.25, "CollisionDetected", "L2", "reroute")]
    # the top type is the most likely, not the first row of the pattern
    r = _emc().classify(Observation(WALK), 1.0, [Condition("CLOSE", 65, 7)])
    assert r.type == "ActionExecutionError.unrecoverable" and r.handler == "alternative"
    assert r.belief == {"ActionExecutionError.unrecoverable": 0.75, "PositioningError": 0.25}
    # the first pattern in file order wins over a later one that matches too
    assert "SensorFailure" not in r.belief


def test_ties_go_to_the_first_row_and_unmatched_observations_keep_the_signature():
    r = _emc().classify(Observation(WALK, status=BLOCKED), 1.0)
    assert r.type == "Timeout" and r.belief == {"Timeout": 0.5, "CollisionDetected": 0.5}
    r = _emc().classify(Observation(GRAB, status=FAULT), 1.0)
    plain = ErrorMatrix.default().classify(Observation(GRAB, status=FAULT), 1.0)
    assert r.belief == {"HardwareFault": 1.0} and len(r.hypotheses) == 1
    assert r.confidence == 1.0      # no calibration map: the posterior, stated as it is
    assert replace(r, belief={}, confidence=None) == plain


def test_a_table_from_a_file_and_by_params(tmp_path):
    path = tmp_path / "mine.tsv"
    path.write_text(TABLE)
    emc = ErrorMatrix.for_params(PolicyParams(likelihoods=str(path)))
    assert emc.classify(Observation(WALK, status=TIMEOUT), 1.0).belief["Timeout"] == 0.75
    assert ErrorMatrix.for_params(PolicyParams(likelihoods=str(path))) is emc   # read once
    # the parameters' table wins over the world's
    assert ErrorMatrix.for_params(PolicyParams(likelihoods=str(path)),
                                  likelihoods="realistic") is emc


@pytest.mark.parametrize("text, message", [
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\tlots\n", "row 2: p must be a number"),
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t-1\n", "row 2: p must be a number"),
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\tnan\n", "row 2: p must be a number"),
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t0\n", "p sum to 0"),
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t1\n"
     "timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t1\n", "row 3: type 'Timeout' twice"),
    ("status\ttype\tp\ntimeout\tTimeout\t1\n", "needs the columns"),
    (HEADER + "timeout\t*\t*\t*\t*\tTimeout\tno_such_source\tmedium\t1\n",
     "no row for (Timeout, no_such_source, medium)"),
])
def test_a_bad_table_is_a_one_line_error_naming_the_file(tmp_path, text, message):
    path = tmp_path / "bad.tsv"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        ErrorMatrix.for_params(PolicyParams(likelihoods=str(path)))
    assert message in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_a_missing_table_or_unknown_name_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read likelihood table .*nothing.tsv"):
        ErrorMatrix.for_params(PolicyParams(likelihoods=str(tmp_path / "nothing.tsv")))
    with pytest.raises(ConfigError, match="unknown likelihood table 'realistc'"):
        ErrorMatrix.for_params(PolicyParams(), likelihoods="realistc")
    with pytest.raises(ConfigError, match="likelihoods"):
        PolicyParams.from_json({"likelihoods": 3})
    assert PolicyParams.from_json({"likelihoods": "realistic"}).likelihoods == "realistic"


# -- without a table: as before ---------------------------------------------------------------
@pytest.mark.parametrize("obs, unmet, sensors, failures", OBSERVATIONS)
def test_without_a_table_classify_is_unchanged(obs, unmet, sensors, failures):
    emc = ErrorMatrix.for_params(PolicyParams())
    assert emc is ErrorMatrix.default() and emc.likelihoods is None
    r = emc.classify(obs, 1.0, unmet, failures, sensors)
    assert r.belief == {} and r.hypotheses == []
    assert list(r.to_json()) == OLD_KEYS
    # a table with no pattern for it keeps the class, only adds the one-type belief (and
    # the confidence it states: the posterior's, without a calibration map)
    t = _emc(HEADER + "parse_error\t*\t*\t*\t*\tScriptParsingError\tllm_output\thigh\t1\n")
    with_table = t.classify(obs, 1.0, unmet, failures, sensors)
    assert with_table.belief == {r.type: 1.0} and with_table.confidence == 1.0
    assert {k: v for k, v in with_table.to_json().items()
            if k not in ("belief", "confidence")} == r.to_json()


def test_report_json_round_trip_and_bad_beliefs():
    r = _emc().classify(Observation(WALK, status=TIMEOUT), 1.0)
    d = json.loads(json.dumps(r.to_json()))
    assert "hypotheses" not in d and d["belief"] == {"Timeout": 0.75, "CollisionDetected": 0.25}
    back = ErrorReport.from_json(d)
    assert back == r and back.belief == r.belief and back.hypotheses == []
    assert ErrorReport.from_json({**d, "hypotheses": [[1, {}]]}).hypotheses == []
    assert "belief" not in ErrorReport("Timeout").to_json()
    with pytest.raises(ValueError, match="belief"):
        ErrorReport.from_json({**d, "belief": {"Timeout": "much"}})
    with pytest.raises(ValueError, match="belief"):
        ErrorReport.from_json({**d, "belief": [0.5]})


# -- the policy -----------------------------------------------------------------------------
NODE = Node("n1", action=WALK, o_hat=[Condition("CLOSE", 65, 7)], eps=0.1, eps_max=1.0)
EDGES = [Edge("n1", "n2", MAIN), Edge("n1", "n1", CORR, "wait_retry"),
         Edge("n1", "n1", CORR, "reroute"), Edge("n1", "replan", FB, "replan")]


def _ctx(report: ErrorReport, node_failures: int = 1) -> Context:
    return Context(NODE, 1.0, report, 0.5, {}, node_failures)


def _scores(report: ErrorReport, variant: str = "full"):
    d = TransitionPolicy(variant).decide(_ctx(report), EDGES)
    return [(s.key, s.Q, s.R, s.logit, s.p) for s in d.scores], d.chosen


def test_a_split_belief_gives_the_expected_q_and_a_one_type_belief_the_top_class_q():
    split = _emc().classify(Observation(WALK, status=TIMEOUT), 1.0)
    top_only = replace(split, belief={}, hypotheses=[])
    (with_belief, _), (without, _) = _scores(split), _scores(top_only)
    assert with_belief != without
    q = {k: q for k, q, *_ in with_belief}
    q_top = {k: q for k, q, *_ in without}
    assert q_top["n1>n1:corr/wait_retry"] == 1.0 and q_top["n1>n1:corr/reroute"] == 0.3
    assert math.isclose(q["n1>n1:corr/reroute"], 0.75 * 0.3 + 0.25 * 1.0)
    assert math.isclose(q["n1>n1:corr/wait_retry"], 0.75 * 1.0 + 0.25 * 0.3)
    # a one-type belief: the same numbers bit for bit
    one = _emc().classify(Observation(GRAB, status=FAULT), 1.0)
    assert len(one.hypotheses) == 1
    assert _scores(one) == _scores(replace(one, belief={}, hypotheses=[]))


def test_expected_risk_and_the_fixed_priority_variant():
    a = ErrorReport("HardwareFault", severity="critical", level="L4", handler="human")
    b = ErrorReport("Timeout", severity="low", level="L1", handler="wait_retry")
    split = replace(a, hypotheses=[(0.4, a), (0.6, b)])
    policy = TransitionPolicy()
    assert math.isclose(expected(policy.risk.r, EDGES[1], _ctx(split)),
                        0.4 * policy.risk.r(EDGES[1], _ctx(a)))
    assert _scores(split) != _scores(a)
    # the fixed-priority variant keeps to the most likely type
    assert _scores(split, "no_transition") == _scores(a, "no_transition")


# -- episodes and sessions ------------------------------------------------------------------
def test_an_ideal_episode_logs_no_belief(tmp_path):
    ep = start_episode(EpisodeConfig("27_2", seed=1), record=False)
    assert ep.executor.emc is ErrorMatrix.default()
    path = tmp_path / "ideal.jsonl"
    res = run_episode(EpisodeConfig("27_2", seed=1, fault_rate=0.3), session_path=path)
    assert res.failures > 0
    assert '"belief"' not in path.read_text()


def test_a_policy_table_is_logged_and_replays(tmp_path):
    path = tmp_path / "belief.jsonl"
    cfg = EpisodeConfig("27_2", seed=1, fault_rate=0.3,
                        policy=PolicyParams(likelihoods="realistic"))
    res = run_episode(cfg, session_path=path)
    assert res.failures > 0
    steps = [rec["event"] for rec in read_session(path).steps]
    beliefs = [ev["report"]["belief"] for ev in steps if ev["kind"] == "action"]
    assert beliefs and all(math.isclose(sum(b.values()), 1.0, abs_tol=1e-3) for b in beliefs)
    assert any(len(b) > 1 for b in beliefs)
    assert len(list(SessionReplayer.open(path).events(check=True))) == len(steps)


# -- the realistic world's table ----------------------------------------------------------------
REALISTIC = [
    (Observation(WALK, status=TIMEOUT), None, True,
     {"Timeout": 0.9, "CollisionDetected": 0.1}),
    (Observation(WALK, status=BLOCKED), None, True,
     {"CollisionDetected": 0.78, "Timeout": 0.22}),
    (Observation(WALK), [Condition("CLOSE", 65, 7)], True,
     {"None": 0.33, "PositioningError": 0.31, "ActionExecutionError.unrecoverable": 0.21,
      "SensorFailure": 0.15}),
    (Observation(GRAB), [Condition("HOLDS", 65, 7)], True,
     {"ActionExecutionError.recoverable": 0.42, "SensorFailure": 0.29, "None": 0.25,
      "ActionExecutionError.unrecoverable": 0.04}),
]


@pytest.mark.parametrize("obs, unmet, sensors, belief", REALISTIC)
def test_the_realistic_table_gives_a_belief_every_hypothesis_can_act_on(obs, unmet, sensors,
                                                                        belief):
    emc = ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic")
    r = emc.classify(obs, 1.0, unmet, 0, sensors)
    assert r.belief == pytest.approx(belief, abs=1e-4)
    assert math.isclose(sum(p for p, _ in r.hypotheses), 1.0)
    assert r.type == max(belief, key=belief.get)
    for _, h in r.hypotheses:
        assert h.type in {t.value for t in ErrorType}
        assert h.level in (*LEVELS, "-") and (h.handler != "-") == (h.type != "None")
    # repeated failure escalates every hypothesis as it does the class
    again = emc.classify(obs, 1.0, unmet, 5, sensors)
    assert all(h.level == "L4" for _, h in again.hypotheses if h.type != "None")


def test_the_realistic_table_leaves_hardware_faults_and_dropouts_to_the_signatures():
    emc = ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic")
    assert emc.classify(Observation(GRAB, status=FAULT), 1.0).belief == {"HardwareFault": 1.0}
    down = emc.classify(Observation(GRAB, diff=None), 1.0, None, 0, False)
    assert down.belief == {"SensorFailure": 1.0}
    ok = emc.classify(Observation(GRAB), 0.0, [], 0, True)
    assert ok.type == "None" and ok.belief["None"] > 0.9
    assert ok.belief["SensorFailure"] == pytest.approx(0.04 / 1.01, abs=1e-4)  # stale, held


def test_a_realistic_episode_gets_the_worlds_table_and_the_policys_wins(tmp_path):
    ep = start_episode(EpisodeConfig("27_2", seed=1, world="realistic"), record=False)
    assert ep.executor.emc is ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic")
    path = tmp_path / "mine.tsv"
    path.write_text(TABLE)
    ep = start_episode(EpisodeConfig("27_2", seed=1, world="realistic",
                                     policy=PolicyParams(likelihoods=str(path))), record=False)
    assert ep.executor.emc.likelihoods == read_likelihoods(TABLE)
