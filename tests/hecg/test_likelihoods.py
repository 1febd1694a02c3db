"""The realistic likelihood table against the world it is derived from: its weighing of
repeated failures (a mixture's ``again`` as ``E[a ** k]``, ``k`` counted over failures of the
same observation pattern) on constructed cases, and its predictions against the
frequencies of simulated episodes."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

from hecg.core.emc import ErrorMatrix, again_weight, parse_again, read_likelihoods
from hecg.exceptions import ConfigError

REPO = Path(__file__).resolve().parents[2]
HEADER = "status\tsensors\tperceived\tsim_error\tunmet\ttype\tsource\tseverity\tp\tagain\n"


def feats(status="ok", unmet="other"):
    return {"status": status, "sensors": "ok", "perceived": "match", "sim_error": "-",
            "unmet": unmet}


def test_a_mixture_fails_again_as_the_mean_of_its_powers():
    mix = parse_again("19.7:0.06,32.8:0.108,11.2:0.8")
    assert sum(w for w, _ in mix) == pytest.approx(1.0)
    row = {"again_mix": mix}
    mean = again_weight(row, 1)
    assert mean == pytest.approx((19.7 * 0.06 + 32.8 * 0.108 + 11.2 * 0.8) / 63.7)
    two = (19.7 * 0.06 ** 2 + 32.8 * 0.108 ** 2 + 11.2 * 0.8 ** 2) / 63.7
    assert again_weight(row, 2) == pytest.approx(two)
    assert again_weight(row, 2) > 2 * mean ** 2          # E[a^2] well above E[a]^2 here
    assert again_weight({"again_mix": parse_again("0.3")}, 3) == pytest.approx(0.027)


@pytest.mark.parametrize("cell", ["1.5", "0.5:1.2", "x", "0:0.5", "-1:0.5", "0.5:"])
def test_a_bad_again_cell_is_one_clear_error(cell):
    text = HEADER + f"timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t0.9\t{cell}\n"
    with pytest.raises(ConfigError, match=r"row 2: again must be a probability"):
        read_likelihoods(text, "t.tsv")


def test_a_single_again_keeps_its_old_weighing():
    text = HEADER + ("timeout\t*\t*\t*\t*\tTimeout\tlatency\tlow\t0.9\t0.02\n"
                     "timeout\t*\t*\t*\t*\tCollisionDetected\tblocked_path\tmedium\t0.1\t0.47\n")
    emc = ErrorMatrix(ErrorMatrix.default().signatures, ErrorMatrix.default().matrix,
                      likelihoods=read_likelihoods(text))
    r = emc.classify_features(feats("timeout", "none"), failures_at_node=1)
    w_t, w_c = 0.9 * 0.02, 0.1 * 0.47
    assert r.belief["CollisionDetected"] == pytest.approx(w_c / (w_t + w_c), abs=1e-4)


def realistic() -> ErrorMatrix:
    return ErrorMatrix.from_files(likelihoods="realistic")


def test_a_timeout_after_a_collision_at_the_node_is_a_timeout():
    emc = realistic()
    # one earlier failure at the node, a collision (pattern blocked): not a repeat of this one
    first = emc.classify_features(feats("timeout", "none"), failures_at_node=1, repeats=0)
    assert first.type == "Timeout" and first.belief["Timeout"] == pytest.approx(0.9)
    assert first.failures_at_node == 1                 # the severity still counts every failure
    again = emc.classify_features(feats("timeout", "none"), failures_at_node=1, repeats=1)
    assert again.type == "CollisionDetected"           # a second timeout: a lasting obstacle


def test_a_stuck_door_failing_twice_stays_recoverable():
    emc = realistic()
    r = emc.classify_features(feats(), failures_at_node=2, repeats=2)
    assert r.type == "ActionExecutionError.recoverable"
    # with E[a]^k (0.215 ** 2 = 0.046) the affordance row (again 1.0) would win
    rows = [row for row in emc.likelihoods if row["unmet"] == "other"]
    rec = next(row for row in rows if row["type"] == "ActionExecutionError.recoverable")
    unrec = next(row for row in rows if row["type"] == "ActionExecutionError.unrecoverable")
    assert rec["p"] * rec["again"] ** 2 < unrec["p"]
    assert rec["p"] * again_weight(rec, 2) > unrec["p"]


def load_check():
    spec = importlib.util.spec_from_file_location(
        "likelihood_check", REPO / "benchmarks" / "likelihood_check.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_the_table_predicts_the_simulated_frequencies():
    """51 development tasks x 4 seeds, ``full`` on gold plans in the realistic world. Each
    type's P(type | pattern) after no earlier failure at the node is within three binomial
    standard errors (at the table's p, over the pattern's failed steps) plus 0.03 of the
    share measured; for the causes whose persistence the table states from the world's
    mechanisms alone (a stale reading, an unrecoverable cause), the share of next attempts
    that fail again is within three standard errors plus 0.1 of the table's ``again``. (The
    others' next attempt is often another correction: a way round clears a blocked path
    0.7 of the time.)"""
    mod = load_check()
    tasks = [ln.split()[0] for ln in (REPO / "benchmarks" / "dev_tasks.txt").read_text()
             .splitlines() if ln.strip() and not ln.startswith("#")]
    out = mod.measure(tasks, [1, 2, 3, 4])
    checked = 0
    for pat, d in out.items():
        n = d["n"]
        if n < 20:
            continue
        for t, v in d["types"].items():
            p = v["table"]
            tol = 3 * math.sqrt(max(p * (1 - p), 0.01) / n) + 0.03
            assert abs(p - v["measured"]) <= tol, (pat, t, v, n, tol)
            checked += 1
            tries = v["next_tries"]
            if t in ("SensorFailure", "ActionExecutionError.unrecoverable") and tries >= 5:
                a = v["table_again"]
                tol = 3 * math.sqrt(max(a * (1 - a), 0.01) / tries) + 0.1
                assert abs(a - v["fails_again"]) <= tol, (pat, t, v, tol)
    assert checked >= 10


def test_a_learned_table_keeps_the_mixtures_it_does_not_learn():
    from hecg.learning.emc_learn import corrected_again, render

    rows = [dict(r) for r in realistic().likelihoods]
    back = read_likelihoods(render(rows, ["round trip"]))
    assert [again_weight(r, 2) for r in back] == pytest.approx(
        [again_weight(r, 2) for r in rows], abs=1e-6)
    corrected_again(rows, [({}, "CollisionDetected", 0, False)] * 10)
    collision = next(r for r in rows if r["type"] == "CollisionDetected")
    assert again_weight(collision, 2) == pytest.approx(collision["again"] ** 2)
