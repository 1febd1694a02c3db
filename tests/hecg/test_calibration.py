"""The belief's calibration map: the shipped file, what a report states with it, what it
leaves alone (the type, the posterior, the decisions), bad files, the ECE over stated
confidences, the fitting, and the reliability diagram."""

import json
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from hecg.core.calibration import Calibration, calibration_for, packaged_calibration
from hecg.core.emc import ErrorMatrix, ErrorReport, _likelihood_rows
from hecg.core.params import PolicyParams
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.learning.belief_fit import METHODS, JudgedStep, cross_validate, fit, isotonic_blocks
from hecg.research.decision_check import first_difference
from hecg.research.stats import emc_ece, episode_confidences, expected_calibration_error

REPO = Path(__file__).resolve().parents[2]
GRID = [i / 200 for i in range(201)]
FEATURES = [  # observations of the realistic world whose belief has two types or more
    {"status": s, "sensors": se, "perceived": pe, "sim_error": "-", "unmet": u}
    for s in ("ok", "timeout", "blocked", "fault") for se in ("ok", "down")
    for pe in ("match", "mismatch") for u in ("none", "close", "other")]


def _realistic_without_map() -> ErrorMatrix:
    base = ErrorMatrix.default()
    return ErrorMatrix(base.signatures, base.matrix, likelihoods=_likelihood_rows("realistic",
                                                                                   None))


def test_the_shipped_map_loads_says_what_it_was_fitted_on_and_is_monotone():
    cal = packaged_calibration("realistic")
    assert cal is not None and cal.by in ("none", "repeat")
    head = cal.header
    assert head["world"] == "realistic" and head["seeds"] == "1-10"
    assert head["tasks"].startswith("every other task of the VirtualHome task list")
    assert head["method"] and head["commit"] and "--write" in head["command"]
    for key in cal.maps:
        values = [cal.apply(p, 0 if key in ("*", "first") else 1) for p in GRID]
        assert all(0.0 <= v <= 1.0 for v in values)
        assert all(b >= a for a, b in zip(values, values[1:], strict=False))
    assert calibration_for("realistic") == cal
    assert ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic").calibration == cal


def test_the_map_keeps_the_type_the_posterior_and_the_hypotheses():
    emc = ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic")
    plain = _realistic_without_map()
    assert emc.calibration is not None and plain.calibration is None
    seen = 0
    for feats in FEATURES:
        for k in (0, 1, 3):
            a = emc.classify_features(dict(feats), failures_at_node=k)
            b = plain.classify_features(dict(feats), failures_at_node=k)
            assert (a.type, a.source, a.severity, a.level, a.handler) == \
                (b.type, b.source, b.severity, b.level, b.handler)
            assert a.belief == b.belief
            assert [(p, h.type, h.handler) for p, h in a.hypotheses] == \
                [(p, h.type, h.handler) for p, h in b.hypotheses]
            assert b.confidence == b.belief[b.type]
            assert a.confidence == emc.calibration.apply(a.belief[a.type], k)
            stated = a.stated_belief()
            assert stated[a.type] == pytest.approx(a.confidence, abs=1e-4)
            if sum(p for t, p in a.belief.items() if t != a.type) > 0:
                assert sum(stated.values()) == pytest.approx(1.0, abs=1e-3)
            else:       # the rest of a one-type belief goes to no type
                assert sum(stated.values()) == pytest.approx(a.confidence, abs=1e-4)
            seen += len(a.belief) > 1
    assert seen > 10


def test_the_confidence_is_logged_but_is_no_decision():
    logged = {"e": 1.0, "report": {"type": "Timeout", "confidence": 0.3}, "chosen": "a"}
    assert first_difference(logged, {**logged, "report": {"type": "Timeout",
                                                          "confidence": 0.9}}) is None
    assert first_difference(logged, {**logged, "report": {"type": "SensorFailure"}})[0] == \
        "report.type"
    r = ErrorReport("Timeout", belief={"Timeout": 0.7, "None": 0.3}, confidence=0.6)
    assert ErrorReport.from_json(json.loads(json.dumps(r.to_json()))) == r
    assert "confidence" not in ErrorReport("Timeout").to_json()
    for bad in ("x", 1.5, True):
        with pytest.raises(ValueError, match="confidence must be a number in"):
            ErrorReport.from_json({**r.to_json(), "confidence": bad})


@pytest.mark.parametrize("text, why", [
    ("{", "invalid JSON"),
    ("[]", "must be a JSON object"),
    ('{"by": "type", "maps": {}}', "by must be one of"),
    ('{"by": "none", "maps": {"first": {"kind": "identity"}}}', "maps must have the keys"),
    ('{"by": "none", "maps": {"*": {"kind": "spline"}}}', "kind must be one of"),
    ('{"by": "none", "maps": {"*": {"kind": "step", "x": [0.5, 0.4], "y": [0.1, 0.2]}}}',
     "x must be numbers in [0, 1], increasing"),
    ('{"by": "none", "maps": {"*": {"kind": "linear", "x": [0.4, 0.5], "y": [0.3, 0.2]}}}',
     "non-decreasing"),
    ('{"by": "none", "maps": {"*": {"kind": "platt", "a": -1, "b": 0}}}', "a > 0"),
])
def test_a_damaged_map_is_one_config_error(tmp_path, text, why):
    path = tmp_path / "mine.calibration.json"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        Calibration.read(path)
    msg = str(err.value)
    assert why in msg and str(path) in msg and "\n" not in msg


def test_a_damaged_map_beside_a_table_is_one_error_line_of_the_command(tmp_path):
    table = tmp_path / "mine.tsv"
    shutil.copy(resources.files("hecg") / "data" / "likelihoods" / "realistic.tsv", table)
    (tmp_path / "mine.calibration.json").write_text('{"by": "none", "maps": {"*": 1}}')
    (tmp_path / "policy.json").write_text(json.dumps({"likelihoods": str(table)}))
    code = "import sys; from hecg.cli.main import main; sys.exit(main())"
    proc = subprocess.run([sys.executable, "-c", code, "run", "--task", "27_2", "--seed", "1",
                           "--world", "realistic", "--policy", str(tmp_path / "policy.json"),
                           "--no-session", "--quiet"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert proc.returncode != 0
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hecg: error: calibration map "), proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_table_of_ones_own_reads_the_map_beside_it(tmp_path):
    table = tmp_path / "mine.tsv"
    shutil.copy(resources.files("hecg") / "data" / "likelihoods" / "realistic.tsv", table)
    assert ErrorMatrix.from_files(likelihoods=table).calibration is None
    mine = {"by": "none", "maps": {"*": {"kind": "step", "x": [1.0], "y": [0.5]}}}
    (tmp_path / "mine.calibration.json").write_text(json.dumps(mine))
    emc = ErrorMatrix.from_files(likelihoods=str(table))
    assert emc.calibration == Calibration.from_json(mine)
    r = emc.classify_features({"status": "timeout", "sensors": "ok", "perceived": "match",
                               "sim_error": "-", "unmet": "none"})
    assert r.confidence == 0.5 and r.belief[r.type] != 0.5


def test_the_ece_of_an_episode_is_over_the_stated_confidences():
    cal = packaged_calibration("realistic")
    found = None
    for seed in range(1, 30):
        r = run_episode(EpisodeConfig("27_2", "full", seed, world="realistic",
                                      fault_rate=0.4), record=False)
        if r.emc_pairs and any(c != p for c, p in zip(r.emc_confidence, r.emc_posterior,
                                                       strict=True)):
            found = r
            break
    assert found is not None
    r = found
    assert len(r.emc_posterior) == len(r.emc_confidence) == len(r.emc_pairs)
    assert r.emc_confidence == [cal.apply(p, 0) if cal.by == "none" else c
                                for p, c in zip(r.emc_posterior, r.emc_confidence, strict=True)]
    assert emc_ece([r]) == expected_calibration_error(r.emc_pairs, r.emc_confidence)
    assert emc_ece([r], field="emc_posterior") == \
        expected_calibration_error(r.emc_pairs, episode_confidences(r, "emc_posterior"))
    assert emc_ece([r]) != emc_ece([r], field="emc_posterior")


def test_isotonic_blocks_are_monotone_and_at_least_the_smallest_block():
    ps = [i / 50 for i in range(50)] * 2
    ys = [float((i * 7) % 3 == 0) for i in range(100)]
    for block in (1, 10, 30):
        blocks = isotonic_blocks(ps, ys, block)
        assert all(b[2] >= a[2] for a, b in zip(blocks, blocks[1:], strict=False))
        assert all(b[3] >= block for b in blocks) and sum(b[3] for b in blocks) == 100


def test_cross_validation_scores_every_candidate_and_a_fit_recovers_the_truth():
    # the belief says 0.9 where it is right 60 % of the time, 0.3 where it is right 10 %
    steps = [JudgedStep(f"t{i // 20}", "Timeout", "Timeout" if i % 5 < 3 else "None", 0.9, 0)
             for i in range(200)]
    steps += [JudgedStep(f"t{i // 20}", "Timeout", "Timeout" if i % 10 == 0 else "None", 0.3,
                         0) for i in range(200)]
    scores = cross_validate(steps, k=5, repeats=1)
    assert [(s["kind"], s["min_block"], s["by"]) for s in scores] == list(METHODS)
    best = min(scores, key=lambda s: s["ece"])
    assert best["kind"] != "identity" and best["ece"] < scores[0]["ece"] - 0.2
    cal = fit(steps, "step", 10, "none")
    assert (cal.apply(0.3), cal.apply(0.9)) == (pytest.approx(0.1), pytest.approx(0.6))


def test_the_reliability_diagram_is_drawn(tmp_path):
    pytest.importorskip("matplotlib")
    from PIL import Image

    from hecg.research.plots import belief_reliability, write_plots

    rows = []
    for seed in (1, 2):
        r = run_episode(EpisodeConfig("27_2", "full", seed, world="realistic",
                                      fault_rate=0.4), record=False)
        rows.append(json.loads(json.dumps(r.to_json())))
    data = belief_reliability(rows)
    assert data is not None and set(data["series"]) == {"posterior", "stated"}
    n = sum(len(e["emc_pairs"]) for e in rows)
    assert data["steps"] == n and sum(b[4] for b in data["series"]["stated"]["table"]) == n
    written = write_plots(rows, tmp_path)
    path = tmp_path / "belief_reliability.png"
    assert path in written
    with Image.open(path) as im:
        assert im.size == (1200, 900)
        assert len(set(im.convert("RGB").getdata())) > 20
    # rows written before the posterior was kept: the stated confidence alone
    old = [{k: v for k, v in e.items() if k != "emc_posterior"} for e in rows]
    assert set(belief_reliability(old)["series"]) == {"stated"}
    assert belief_reliability([{"emc_pairs": []}]) is None
