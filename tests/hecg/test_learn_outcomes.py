"""Learning from outcomes on real sessions of the realistic world: the value table, the
refit weights, the figures, and the default parameters left as they were."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hecg.core.emc import ErrorReport
from hecg.core.graph import CORR, FB, Edge, Node
from hecg.core.params import PolicyParams
from hecg.core.policy import Context, ProgressValue, TableValue, TransitionPolicy
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.learning.outcomes import cases, learn_outcomes, value_table

TRAIN = ("3_1", "6_1", "7_1", "11_1", "12_2", "15_2")
HELD = ("16_2", "21_2", "27_2", "31_1")
GRID = {"alpha": [2.0], "beta": [1.0, 2.0], "gamma": [1.0], "prior_strength": [5.0]}


def record(folder: Path, tasks, seeds) -> list[Path]:
    return [Path(run_episode(EpisodeConfig(t, "full", s, world="realistic"),
                             session_dir=folder).session) for t in tasks for s in seeds]


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    root = tmp_path_factory.mktemp("outcomes")
    train = record(root / "train", TRAIN, (1, 2, 3))
    held = record(root / "held", HELD, (6, 7))
    params, report = learn_outcomes(train, held, {"grid": GRID})
    return train, held, params, report


def test_cases_from_the_logs(learned):
    train, _, _, _ = learned
    found = cases(train)
    assert found and all(c.handler and c.type != "None" for c in found)
    assert {c.world for c in found} == {"realistic"}
    assert any(c.success for c in found) and any(not c.success for c in found)
    assert all(c.robot_time is not None and c.robot_time >= 0 for c in found)
    assert all(0 <= c.bucket <= 2 and 0.0 <= c.q0 <= 1.0 for c in found)


def test_report_keys_and_figures(learned):
    train, held, params, report = learned
    for key in ("cases", "table_size", "table", "weights", "train", "estimator", "grid",
                "kept_tsr", "heldout", "improved", "evidence", "chosen", "cross_validated",
                "folds"):
        assert key in report
    assert report["folds"] == 3 and report["tasks"] == len(TRAIN)
    assert report["table_size"] == len(params.value_table)
    assert sum(r["n"] for r in report["candidate_table"]) == report["cases"]
    assert report["weights"] == {"alpha": params.alpha, "beta": params.beta,
                                 "gamma": params.gamma, "temperature": params.temperature}
    assert report["weights"]["beta"] in (1.0, 2.0)
    f = report["train"]["recorded_policy"]
    assert f["episodes"] == len(train)
    assert set(f) >= {"tsr", "goal_sr", "recovery_steps", "robot_time"}
    # 1 prior strength x 2 kinds of keys x 2 weight settings, each cross-validated
    assert len(report["grid"]) == 4
    assert all(t["cv"]["episodes"] == len(train) for t in report["grid"])
    effect = report["cross_validated"]["effect"]
    assert effect["n_pairs"] == len(train) and len(effect["ci_recovery_steps"]) == 2
    # the file holds learned parameters only when the cross-validated effect improves
    if report["improved"]:
        assert params.value_table and effect["delta_recovery_steps"] < 0
        assert effect["delta_tsr"] >= 0
    else:
        assert params == PolicyParams() and report["table"] == []
    assert report["heldout"]["paired"]["n_pairs"] == len(held)
    json.dumps(report)


def test_learned_policy_file_round_trip(learned, tmp_path):
    train, _, params, report = learned
    for keys in ("type", "pooled"):
        table, _ = value_table(cases(train), 5.0, keys)
        params = params.replace(value_table=table)
        path = tmp_path / "learned.json"
        path.write_text(json.dumps(params.dump()))
        back = PolicyParams.load(path)
        assert back == params
        assert isinstance(TransitionPolicy(params=back).value, TableValue)


def test_old_policy_file_still_loads(tmp_path):
    """A file written before the cross-validation (a typed table, no pooled rows) loads."""
    path = tmp_path / "old.json"
    old = PolicyParams(alpha=4.0).dump()
    old["params"]["value_table"] = [["Timeout", "wait_retry", 0, 0.5]]
    path.write_text(json.dumps(old))
    back = PolicyParams.load(path)
    assert back.alpha == 4.0 and back.value_table == (("Timeout", "wait_retry", 0, 0.5),)


def test_default_params_unchanged():
    p = PolicyParams()
    assert p.value_table == () and "value_table" not in p.to_json()
    assert PolicyParams.from_json(p.to_json()) == p and p.default
    assert type(TransitionPolicy().value) is ProgressValue
    base = run_episode(EpisodeConfig("6_1", "full", 2, world="realistic"), record=False)
    # a table with no row the episode meets scores exactly as the defaults
    other = run_episode(EpisodeConfig("6_1", "full", 2, world="realistic", policy=PolicyParams(
        value_table=(("NoSuchType", "retry", 0, 0.0),))), record=False)
    assert (other.executed, other.recovery_steps, other.goal) == \
        (base.executed, base.recovery_steps, base.goal)


def test_table_value_looks_the_edge_up():
    rep = ErrorReport("Timeout", level="L1", handler="wait_retry")
    retry, human = Edge("n0", "n0", CORR, "retry"), Edge("n0", "fb.human", FB, "human")
    params = PolicyParams(value_table=(("Timeout", "retry", 0, 0.25),
                                       ("Timeout", "retry", 1, 0.1)))
    value = TableValue(params)
    first, third = (Context(Node("n0"), 1.0, rep, 0.0, {}, n) for n in (1, 3))
    assert value.q(retry, first) == 0.25 and value.q(retry, third) == 0.1
    assert value.q(human, first) == ProgressValue().q(human, first)
    pooled = TableValue(PolicyParams(value_table=(("*", "retry", 0, 0.3),
                                                  ("Timeout", "retry", 0, 0.25))))
    assert pooled.q(retry, first) == 0.25
    other = Context(Node("n0"), 1.0, ErrorReport("SensorFailure", level="L1",
                                                 handler="reinit_sensors"), 0.0, {}, 1)
    assert pooled.q(retry, other) == 0.3


def test_value_table_shrinks_toward_todays_value(learned):
    train, _, _, _ = learned
    found = cases(train)
    _, weak = value_table(found, k=0.001)
    _, strong = value_table(found, k=1000.0)
    for w, s in zip(weak, strong, strict=True):
        assert w["q"] == pytest.approx(w["successes"] / w["n"], abs=1e-3)
        assert s["q"] == pytest.approx(s["prior"], abs=0.01)


@pytest.mark.parametrize("value_table", [[["Timeout", "retry", -1, 0.5]], [["Timeout", 0.5]],
                                         "Timeout"])
def test_bad_value_table_is_one_line(value_table):
    with pytest.raises(ConfigError, match="value_table") as err:
        PolicyParams.from_json({"value_table": value_table})
    assert "\n" not in str(err.value)


def test_no_help_gives_the_defaults(learned):
    """A table held at today's values (an overwhelming prior) and today's weights cannot
    change a choice: the cross-validated effect is nil and the defaults come out."""
    train, _, _, _ = learned
    params, report = learn_outcomes(train, [], {
        "grid": {"alpha": [2.0], "beta": [1.0], "gamma": [1.0]}, "prior_strength": 1e9})
    assert report["improved"] is False and params == PolicyParams()
    effect = report["cross_validated"]["effect"]
    assert effect["delta_recovery_steps"] == 0 and effect["delta_tsr"] == 0
    assert "not fewer recovery steps" in report["evidence"]


def test_cli_one_task_writes_the_defaults(learned, tmp_path):
    from tests.hecg.cli_helpers import hecg

    train, held, _, _ = learned
    one = train[:2]          # the first training task's first two seeds
    out = tmp_path / "p.json"
    proc = hecg("learn", *one, "--heldout", held[0], "--from", "outcomes", "--out", out,
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert PolicyParams.load(out) == PolicyParams()
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("not improved")]
    assert len(lines) == 1 and "fewer than two training tasks" in lines[0]


def test_bad_options_and_damaged_input(learned, tmp_path):
    train, _, _, _ = learned
    with pytest.raises(ConfigError, match="unknown option"):
        learn_outcomes(train, [], {"no_such": 1})
    with pytest.raises(ConfigError, match="grid"):
        learn_outcomes(train, [], {"grid": {"alpha": "many"}})
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(b'{"type": "header"}\n{broken\n' + train[0].read_bytes())
    with pytest.raises(ConfigError) as err:
        learn_outcomes([bad], [], {})
    assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="at least one training session"):
        learn_outcomes([], [], {})
