"""Policy parameters: the defaults are the old constants, every session records them, replay
uses the session's own, and ``--policy FILE`` sets them (a bad file is one error line)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from hecg import ccgr
from hecg.ccgr.retrieval import experience_models, make_retriever
from hecg.ccgr.scoring import MatchWeights
from hecg.core.emc import ErrorMatrix
from hecg.core.params import HANDLER_COST, PolicyParams
from hecg.core.policy import TransitionPolicy
from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.exceptions import ConfigError
from hecg.records.session import read_session
from hecg.research.replay import session_config
from tests.hecg.cli_helpers import REPO, hecg, one_error_line

FIRST_KEYS = ["alpha", "beta", "gamma", "lambda", "temperature"]
TASK = "27_2"


# -- the defaults -----------------------------------------------------------------------------
def test_the_defaults_are_the_constants_the_code_used():
    p = PolicyParams()
    assert (p.alpha, p.beta, p.gamma, p.lam, p.temperature) == (2.0, 1.0, 1.0, 1.0, 1.0)
    assert dict(p.handler_cost) == {
        "": 0.1, "retry": 0.2, "wait_retry": 0.25, "reinit_sensors": 0.2, "recalibrate": 0.3,
        "reposition": 0.4, "refind": 0.4, "repair_precondition": 0.4, "reroute": 0.6,
        "alternative": 0.7, "repair_name": 0.2, "replan": 1.5, "human": 3.0} == HANDLER_COST
    assert p.default_cost == 0.5
    assert (p.q_main, p.q_fit, p.q_local_retry, p.q_other) == (1.0, 1.0, 0.6, 0.3)
    assert (p.q_replan_l2, p.q_replan_l3, p.q_replan_l4, p.q_replan_other) == (0.4, 1.0, 0.0, 0.3)
    assert (p.q_human_l3, p.q_human_l4, p.q_human_other) == (0.3, 1.0, 0.2)
    assert (p.risk_edge, p.risk_node, p.risk_critical) == (0.8, 0.2, 3.0)
    assert (p.repeated_after, p.persistent_after, p.priority_exhausted_after) == (3, 6, 2)
    assert (p.max_node_attempts, p.max_replans, p.steps_per_node, p.steps_extra) == (8, 3, 6, 20)
    assert p.retrieve_k == 3 and (p.signatures, p.error_matrix) == (None, None)


def test_the_ccgr_defaults_are_those_of_hecg_ccgr():
    p = PolicyParams()
    assert (p.ccgr_w_task, p.ccgr_w_obj, p.ccgr_w_act) == (ccgr.W_TASK, ccgr.W_OBJ, ccgr.W_ACT)
    assert (p.ccgr_w_err, p.ccgr_w_prev, p.ccgr_w_pattern, p.ccgr_w_prev_err,
            p.ccgr_w_attempt) == (ccgr.W_ERR, ccgr.W_PREV, ccgr.W_PATTERN, ccgr.W_PREV_ERR,
                                  ccgr.W_ATTEMPT)
    assert (p.ccgr_pool, p.ccgr_band) == (ccgr.POOL, ccgr.BAND)
    assert (p.evidence_prior, p.step_discount) == (ccgr.EVIDENCE_PRIOR, ccgr.STEP_DISCOUNT)
    value, risk = experience_models(p)
    plain_v, plain_r = ccgr.ExperienceValue(), ccgr.ExperienceRisk()
    assert (value.prior, value.discount) == (plain_v.prior, plain_v.discount)
    assert (risk.scale, risk.prior) == (plain_r.scale, plain_r.prior)


def test_the_executor_and_the_error_matrix_take_their_numbers_from_the_policy():
    ep = start_episode(EpisodeConfig(TASK), record=False)
    ex = ep.executor
    planned = sum(1 for n in ex.graph.nodes() if n.origin == "plan")
    assert (ex.max_node_attempts, ex.max_replans, ex.retrieve_k) == (8, 3, 3)
    assert ex.max_steps == 6 * planned + 20 and ex.emc is ErrorMatrix.default()
    changed = {"max_node_attempts": 2, "max_replans": 1, "steps_per_node": 1,
               "steps_extra": 4, "retrieve_k": 5, "repeated_after": 2, "persistent_after": 4}
    ex = start_episode(EpisodeConfig(TASK, policy=changed), record=False).executor
    assert (ex.max_node_attempts, ex.max_replans, ex.retrieve_k) == (2, 1, 5)
    assert ex.max_steps == planned + 4
    assert (ex.emc.repeated_after, ex.emc.persistent_after) == (2, 4)


def test_the_retrieval_parameters_reach_ccgr():
    exp = str(REPO / "sessions" / "examples" / "experience.json")
    changed = {"ccgr_w_err": 0.0, "ccgr_w_task": 3.0, "ccgr_pool": 7, "ccgr_band": 0.5}
    r, _ = make_retriever(EpisodeConfig(TASK, retrieval="ccgr", experience=exp, policy=changed))
    assert (r.pool, r.band, r.weights.err, r.weights.task) == (7, 0.5, 0.0, 3.0)
    plain, _ = make_retriever(EpisodeConfig(TASK, retrieval="ccgr", experience=exp))
    assert plain.weights == MatchWeights() and plain is not r
    ctx = {"task": "Wash clothes", "action": "[FIND] <washing_machine> (1)",
           "objects": ["washing_machine"], "error": "Timeout"}
    ours, theirs = r.retrieve(ctx, 3), plain.retrieve(ctx, 3)
    assert ours and theirs and [x["score"] for x in ours] != [x["score"] for x in theirs]


def test_each_variant_derives_its_params_from_the_base():
    base = PolicyParams(alpha=3.0, temperature=0.7, risk_edge=0.5)
    zeroed = {"no_value": "alpha", "no_cost": "beta", "no_risk": "gamma", "no_llm": "lam"}
    for variant, name in zeroed.items():
        p = TransitionPolicy(variant, base).params
        assert getattr(p, name) == 0.0
        assert p == base.replace(**{name: 0.0})
    assert TransitionPolicy("full", base).params == base
    assert TransitionPolicy("flat", base).params.temperature == 0.7


def test_the_policy_is_json_and_round_trips():
    p = PolicyParams(temperature=0.25, handler_cost={"retry": 0.3})
    d = p.to_json()
    assert list(d)[:5] == FIRST_KEYS
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    assert PolicyParams.from_json(d) == p
    assert p.cost("retry") == 0.3 and p.cost("human") == 3.0   # the rest keep their cost


def test_default_configurations_keep_their_results_keys():
    cfg = EpisodeConfig(TASK, "full", 3, 0.3)
    assert "policy" not in cfg.to_json() and cfg.policy == PolicyParams()
    assert "policy" in EpisodeConfig(TASK, policy={"alpha": 1.0}).to_json()
    assert EpisodeConfig.from_json(EpisodeConfig(TASK, policy={"alpha": 1.0}).to_json()
                                   ).policy.alpha == 1.0


# -- sessions ---------------------------------------------------------------------------------
def _policy_file(tmp_path: Path, wrapped: bool = True, **params) -> Path:
    path = tmp_path / "policy.json"
    body = PolicyParams(**params).dump() if wrapped else params
    path.write_text(json.dumps(body))
    return path


def _session(folder: Path) -> Path:
    (path,) = folder.glob("*.jsonl")
    return path


def test_every_session_header_holds_the_policy(tmp_path):
    ep = start_episode(EpisodeConfig(TASK, seed=1, fault_rate=0.3), tmp_path / "a")
    ep.run()
    ep.close()
    header = read_session(_session(tmp_path / "a")).header
    assert set(FIRST_KEYS) <= set(header["policy"])
    assert header["policy"] == PolicyParams().to_json()
    assert "policy" not in header["config"]
    proc = hecg("run", "--task", TASK, "-q", "--sessions", "b", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert read_session(_session(tmp_path / "b")).header["policy"] == PolicyParams().to_json()


def _softmax(logits: list[float], t: float) -> list[float]:
    m = max(logits)
    ex = [math.exp((x - m) / t) for x in logits]
    return [x / sum(ex) for x in ex]


@pytest.mark.parametrize("wrapped", [True, False])
def test_run_with_a_policy_file_logs_its_probabilities_and_replays(tmp_path, wrapped):
    policy = _policy_file(tmp_path, wrapped, temperature=0.5)
    proc = hecg("run", "--task", TASK, "--fault-rate", "0.3", "--seed", "1", "-q",
                "--policy", policy, "--sessions", "s", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    path = _session(tmp_path / "s")
    s = read_session(path)
    assert s.header["policy"]["temperature"] == 0.5
    assert s.header["config"]["temperature"] == 0.5
    checked = 0
    for rec in s.steps:
        shown = [x for x in rec["event"].get("scores") or [] if x["admissible"]]
        if len(shown) < 2:
            continue
        logits = [x["logit"] for x in shown]
        assert [x["p"] for x in shown] == pytest.approx(_softmax(logits, 0.5), abs=1e-9)
        if len(set(logits)) > 1:
            assert _softmax(logits, 0.5) != pytest.approx(_softmax(logits, 1.0), abs=1e-6)
        checked += 1
    assert checked >= 1, "the episode decided no edge among several"
    assert session_config(s).policy == PolicyParams(temperature=0.5)
    proc = hecg("replay", "--check", "-q", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "replay check passed" in proc.stdout


def test_replay_uses_the_sessions_own_policy_not_the_defaults(tmp_path):
    policy = _policy_file(tmp_path, temperature=0.05, risk_edge=2.0)
    proc = hecg("run", "--task", TASK, "--fault-rate", "0.3", "--seed", "2", "-q",
                "--policy", policy, "--sessions", "s", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    path = _session(tmp_path / "s")
    from hecg.research.replay import SessionReplayer

    r = SessionReplayer.open(path)
    assert r.executor.policy.params == PolicyParams(temperature=0.05, risk_edge=2.0)
    assert sum(1 for _ in r.events(check=True)) == len(read_session(path).steps)


def test_sessions_without_a_policy_replay_with_the_defaults(tmp_path):
    for example in sorted((REPO / "sessions" / "examples").glob("*.jsonl")):
        s = read_session(example)
        assert session_config(s).policy == PolicyParams(
            temperature=s.header["config"].get("temperature", 1.0))
        proc = hecg("replay", "--check", "-q", example, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr


# -- bad files --------------------------------------------------------------------------------
BAD = {
    "unknown-key": ({"temprature": 0.5}, "'temprature'"),
    "wrong-type": ({"alpha": "high"}, "'alpha'"),
    "negative-temperature": ({"temperature": -1}, "'temperature'"),
    "bool-budget": ({"max_replans": True}, "'max_replans'"),
    "bad-cost": ({"handler_cost": {"retry": -1}}, "'handler_cost'"),
    "not-an-object": ([1, 2], "JSON object"),
    "wrapper-format": ({"format": "hecg-other", "version": 1, "params": {}}, "format"),
    "wrapper-version": ({"format": "hecg-policy", "version": 9, "params": {}}, "version"),
    "wrapped-key": ({"format": "hecg-policy", "version": 1, "params": {"gama": 1}}, "'gama'"),
    "unknown-handler": ({"handler_cost": {"replann": 2.0}}, "unknown handler 'replann'"),
    "no-replans": ({"max_replans": 0}, "'max_replans' must be at least 1"),
    "no-steps-per-node": ({"steps_per_node": 0}, "'steps_per_node' must be at least 1"),
    "bool-version": ({"format": "hecg-policy", "version": True, "params": {}}, "version"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_bad_policy_file_is_one_error_line_naming_the_key(tmp_path, name):
    body, needle = BAD[name]
    (tmp_path / "p.json").write_text(json.dumps(body))
    for cmd in (["run", "--task", TASK], ["bench", "--limit", "1", "--no-sessions"]):
        proc = hecg(*cmd, "--policy", "p.json", cwd=tmp_path)
        assert proc.returncode == 2
        line = one_error_line(proc)
        assert "p.json" in line and needle in line, line
    assert not (tmp_path / "sessions").exists()


def test_unreadable_policy_files_are_one_error_line(tmp_path):
    (tmp_path / "broken.json").write_text("{\"alpha\": ")
    for name in ("broken.json", "absent.json"):
        proc = hecg("run", "--task", TASK, "--policy", name, cwd=tmp_path)
        assert proc.returncode == 2 and name in one_error_line(proc)


def test_the_api_refuses_bad_parameters_in_one_line():
    with pytest.raises(ConfigError, match="'temperature' must be at least 0"):
        PolicyParams(temperature=-0.1)
    with pytest.raises(ConfigError, match="persistent_after"):
        EpisodeConfig(TASK, policy={"repeated_after": 5, "persistent_after": 4})
    with pytest.raises(ConfigError, match="policy must be"):
        EpisodeConfig(TASK, policy=3)


# -- the front ends ---------------------------------------------------------------------------
def test_the_workbench_takes_a_policy(tmp_path):
    pytest.importorskip("textual")
    from workbench.tui.app import build_parser, config_from_args, main

    policy = _policy_file(tmp_path, temperature=0.5)
    args = build_parser().parse_args(["--task", TASK, "--policy", str(policy)])
    assert config_from_args(args, TASK).policy == PolicyParams(temperature=0.5)
    (tmp_path / "bad.json").write_text(json.dumps({"beta": None}))
    assert main(["--task", TASK, "--policy", str(tmp_path / "bad.json"), "--no-session"]) == 2


def test_the_notebook_stepper_takes_a_policy(tmp_path):
    pytest.importorskip("ipywidgets")
    from workbench.notebook.stepper import Stepper

    policy = _policy_file(tmp_path, temperature=0.5)
    for given in (policy, str(policy), PolicyParams(temperature=0.5)):
        st = Stepper.for_task(TASK, record=False, policy=given)
        assert st.executor.policy.params.temperature == 0.5
