"""Bootstrap intervals over tasks, paired tests against ``full``, the EMC's calibration error,
and the bench summaries that carry them."""

from __future__ import annotations

import math
import random

import pytest

from hecg.records.episode_result import EpisodeResult
from hecg.research.bench import aggregate, bench
from hecg.research.metrics import summarize
from hecg.research.stats import (
    ci95,
    correct_table,
    expected_calibration_error,
    floor_power,
    holm,
    match_pairs,
    mde_floor,
    mde_mean,
    mde_proportion,
    paired,
    sign_flip_test,
    sign_test,
    signed_rank_test,
    task_means,
    task_sums,
)


def row(task="t", seed=0, ok=True, ratio=None, steps=0, variant="full", rate=0.15, scale=1.0,
        escalations=0, **kw) -> dict:
    goal = {"ratio": float(ok) if ratio is None else ratio, "success": ok}
    return {"task_id": task, "variant": variant, "seed": seed, "fault_rate": rate,
            "threshold_scale": scale, "goal": goal, "state": "DONE" if ok else "FAILED",
            "recovery_steps": steps, "escalations": escalations, "plan_source": "gold", **kw}


# -- bootstrap intervals ------------------------------------------------------------------------
def test_tasks_are_averaged_over_seeds_first():
    assert task_means({"a": [1, 0, 1, 0], "b": [1]}) == [0.5, 1.0]
    # one task with many seeds is still one task: no interval
    assert ci95({"a": [0.0, 1.0] * 50}) == [0.5, 0.5]


def test_degenerate_inputs_give_a_point():
    assert ci95({"a": [0.3]}) == [0.3, 0.3]
    assert ci95({t: [0.7, 0.7] for t in "abcdef"}) == [0.7, 0.7]
    assert all(math.isnan(x) for x in ci95({}))
    assert all(math.isnan(x) for x in ci95({"a": []}))


def test_interval_holds_the_mean_and_narrows_with_more_tasks():
    rng = random.Random(3)

    def tasks(n):
        return {i: [float(rng.random() < 0.6) for _ in range(3)] for i in range(n)}

    few, many = tasks(10), tasks(200)
    widths = []
    for data in (few, many):
        m = sum(task_means(data)) / len(data)
        lo, hi = ci95(data)
        assert lo < m < hi and 0.0 <= lo and hi <= 1.0
        widths.append(hi - lo)
    assert widths[1] < widths[0] / 2     # ~ 1 / sqrt(20) as wide


def test_interval_is_seeded_and_roughly_right():
    data = {i: [float(i % 4 == 0)] for i in range(40)}     # 10 of 40 tasks succeed
    assert ci95(data, seed=1) == ci95(data, seed=1)
    lo, hi = ci95(data)
    # the normal approximation: 0.25 +- 1.96 * sqrt(0.25 * 0.75 / 40) = [0.116, 0.384]
    assert 0.08 < lo < 0.16 and 0.34 < hi < 0.42


def test_interval_of_another_statistic():
    import numpy as np

    data = {i: [float(i)] for i in range(21)}
    lo, hi = ci95(data, statistic=np.median)
    assert lo <= 10.0 <= hi


# -- paired tests -------------------------------------------------------------------------------
def test_mcnemar_with_ten_discordant_pairs_all_one_way():
    assert sign_test([-1] * 10 + [0] * 30) == 2 / 1024
    full = [row(task=f"t{s}", seed=s, ok=True) for s in range(40)]
    flat = [row(task=f"t{s}", seed=s, ok=s >= 10, variant="flat") for s in range(40)]
    p = paired(full, flat)
    assert p["n_pairs"] == 40 and p["n_tasks"] == 40
    assert p["delta_goal_sr"] == -0.25 and p["p_goal_sr"] == 2 / 1024
    assert p["delta_tsr"] == -0.25 and p["p_tsr"] == 2 / 1024
    assert p["p_goal_sr_episodes"] == 2 / 1024
    # the normal formula with 10 of 40 tasks at -1: 2.8016 * s / sqrt(40)
    sd = math.sqrt(10 * 0.75 ** 2 + 30 * 0.25 ** 2) / math.sqrt(39)
    assert p["mde_goal_sr"] == pytest.approx(2.8016 * sd / math.sqrt(40), rel=1e-4)


def test_mcnemar_counts_only_discordant_pairs():
    # 3 pairs better, 1 worse, 6 equal: binomial(1; 4, 0.5) two-sided = 2 * 5/16
    full = [row(task=f"t{s}", seed=s, ok=s in (0, 4, 5, 6, 7)) for s in range(10)]
    other = [row(task=f"t{s}", seed=s, ok=s in (1, 2, 3, 4, 5, 6, 7), variant="no_risk")
             for s in range(10)]
    p = paired(full, other)
    assert p["p_goal_sr"] == pytest.approx(10 / 16)
    assert p["delta_goal_sr"] == pytest.approx(0.2)


def test_no_discordant_pairs_give_p_one():
    full = [row(task=f"t{s}", seed=s, ok=s % 2 == 0, steps=2) for s in range(6)]
    same = [{**r, "variant": "no_cost"} for r in full]
    p = paired(full, same)
    assert p["n_pairs"] == 6
    assert p["p_goal_sr"] == p["p_tsr"] == p["p_recovery_steps"] == 1.0
    assert p["delta_goal_sr"] == p["delta_tsr"] == p["delta_recovery_steps"] == 0.0
    # six pairs: all six must disagree one way, with probability 0.8: r ** 6 = 0.8
    assert p["mde_goal_sr"] == pytest.approx(0.8 ** (1 / 6))
    assert p["mde_recovery_steps"] == 0.0


def test_sign_flip_test_on_recovery_steps():
    # every difference positive, 8 pairs: the exact two-sided p is 2 / 2**8
    full = [row(task=f"t{s}", seed=s, steps=1) for s in range(8)]
    other = [row(task=f"t{s}", seed=s, steps=1 + s + 1, variant="no_value") for s in range(8)]
    p = paired(full, other)
    assert p["delta_recovery_steps"] == 4.5
    assert p["p_recovery_steps"] == pytest.approx(2 / 256)
    assert signed_rank_test([0, 0, 0]) == 1.0
    # by hand: T = 6 (the rank of -6); 14 of the 64 sign patterns have T <= 6
    assert signed_rank_test([1, 2, 3, 4, 5, -6]) == pytest.approx(2 * 14 / 64)


def test_tsr_pairs_the_goal_ratios():
    full = [row(task=f"t{s}", seed=s, ok=False, ratio=0.5) for s in range(7)]
    other = [row(task=f"t{s}", seed=s, ok=False, ratio=0.25, variant="flat") for s in range(7)]
    p = paired(full, other)
    assert p["delta_tsr"] == -0.25 and p["p_tsr"] == 2 / 128
    assert p["delta_goal_sr"] == 0.0 and p["p_goal_sr"] == 1.0


def test_autonomous_success_needs_no_escalation():
    full = [row(task=f"t{s}", seed=s) for s in range(6)]
    other = [row(task=f"t{s}", seed=s, escalations=1, variant="no_llm") for s in range(6)]
    p = paired(full, other)
    assert p["delta_goal_sr"] == 0.0 and p["delta_autonomous_goal_sr"] == -1.0
    assert p["p_autonomous_goal_sr"] == 2 / 64


def test_pairs_match_on_task_seed_rate_scale_and_plan_source():
    full = [row(seed=1), row(seed=2), row(seed=1, scale=0.5), row(seed=1, task="u")]
    other = [row(seed=1, variant="flat"), row(seed=1, scale=0.5, variant="flat"),
             row(seed=3, variant="flat"), row(seed=1, rate=0.3, variant="flat"),
             row(seed=1, variant="flat", plan_source="some-model")]
    pairs = match_pairs(full, other)
    assert [(f["seed"], f["threshold_scale"]) for f, _ in pairs] == [(1, 1.0), (1, 0.5)]
    empty = paired(full, [row(seed=9, variant="flat")])
    assert empty["n_pairs"] == 0 and empty["delta_tsr"] is None and empty["p_goal_sr"] is None


def test_minimum_detectable_differences():
    z = 1.959964 + 0.841621
    assert mde_mean([1.0, -1.0] * 50) == pytest.approx(z * math.sqrt(100 / 99) / 10, rel=1e-5)
    assert mde_mean([1.0]) is None
    assert mde_proportion([]) is None and mde_proportion([1] * 5) is None
    assert mde_proportion([1] * 6) == 1.0     # 6 of 6 one way: p = 2 / 64
    assert mde_proportion([0] * 1000) == mde_floor(1000)
    # more pairs detect smaller differences
    assert mde_proportion([1, 0] * 200) < mde_proportion([1, 0] * 20)


# -- the findings of the statistics review, each on data whose answer is known -------------------
def test_tie_heavy_differences_are_not_diluted_by_zeros():
    # 10 of 510 pairs at +1, the rest equal: exactly the sign test's 2 / 2**10 (zsplit: 0.386)
    assert sign_flip_test([1] * 10 + [0] * 500) == 2 / 1024
    # 30 of 30 one way: 2 / 2**30 (zsplit: 0.012)
    assert sign_flip_test([1] * 30) == pytest.approx(2 / 2 ** 30)
    assert sign_flip_test([2] * 30 + [0] * 480) == pytest.approx(2 / 2 ** 30)
    assert signed_rank_test([1] * 10 + [0] * 500) < 0.01      # the cross-check, no zsplit


def test_recovery_steps_test_and_mde_agree_on_a_mean():
    # the MDE is the normal approximation of the test it goes with: a true mean shift of
    # the MDE is detected about 80 % of the time
    rng = random.Random(3)
    full = [row(task=f"t{i}", seed=1, steps=0) for i in range(60)]
    base = [rng.choice([-2, -1, 0, 0, 0, 1, 2]) for _ in range(60)]
    mde = paired(full, [row(task=f"t{i}", seed=1, steps=b, variant="no_cost")
                        for i, b in enumerate(base)])["mde_recovery_steps"]
    hits = 0
    for trial in range(200):
        r = random.Random(trial)
        d = [r.choice([-2, -1, 0, 0, 0, 1, 2]) + mde for _ in range(60)]
        hits += sign_flip_test(d, n_resamples=2000, seed=trial) < 0.05
    assert 0.65 < hits / 200 < 0.95


def test_one_statistic_for_the_tsr_estimate_and_its_p():
    # 20 pairs at +0.1, 6 at -0.8: the mean falls (-0.108) while 20 of 26 rose; the sign
    # test calls that significant (0.009) in the direction opposite to the estimate
    d = [0.1] * 20 + [-0.8] * 6
    assert math.fsum(d) / 26 == pytest.approx(-0.1077, abs=1e-4)
    assert sign_test(d) < 0.01
    full = [row(task=f"t{i}", seed=1, ok=False, ratio=0.8) for i in range(26)]
    other = [row(task=f"t{i}", seed=1, ok=False, ratio=0.8 + x, variant="no_risk")
             for i, x in enumerate(d)]
    p = paired(full, other)
    assert p["delta_tsr"] == pytest.approx(-0.1077, abs=1e-4)
    assert p["p_tsr"] == pytest.approx(sign_flip_test(d)) and p["p_tsr"] > 0.1


def test_tasks_are_the_units_of_the_paired_test():
    # 6 tasks x 10 seeds; every seed of a task moves together: 60 episode pairs but only
    # 6 independent units. Episode-level the test claims 2 / 2**60; task-level 2 / 2**6
    full = [row(task=f"t{t}", seed=s, steps=1) for t in range(6) for s in range(10)]
    other = [row(task=f"t{t}", seed=s, steps=2, variant="no_value")
             for t in range(6) for s in range(10)]
    p = paired(full, other)
    assert p["n_tasks"] == 6 and p["p_recovery_steps"] == 2 / 64
    assert p["p_recovery_steps_episodes"] < 1e-15
    assert task_sums(["a", "b", "a"], [1, 2, 3]) == [4.0, 2.0]


def test_holm_over_a_table():
    # by hand: sorted 0.01, 0.02, 0.04, 0.5 -> 4 x 0.01, 3 x 0.02, 2 x 0.04, 0.5
    assert holm({"a": 0.02, "b": 0.01, "c": 0.5, "d": 0.04}) == \
        {"a": 0.06, "b": 0.04, "c": 0.5, "d": 0.08}
    table = {"no_risk": {"p_tsr": 0.041, "p_goal_sr": 0.077, "p_recovery_steps": 0.5},
             "no_value": {"p_tsr": 0.0007, "p_goal_sr": 0.005, "p_recovery_steps": 0.0001}}
    correct_table(table)
    assert table["no_value"]["p_recovery_steps_holm"] == pytest.approx(0.0006)
    assert table["no_risk"]["p_tsr_holm"] == pytest.approx(0.123)     # no longer starred
    assert table["no_risk"]["p_tsr"] == 0.041                          # the raw p stays


def test_the_floor_of_the_detectable_difference_has_its_power():
    from scipy.stats import binom

    # the old floor, 6 / n: six discordant pairs expected, power 0.555, not 0.8
    assert floor_power(510, 6 / 510) == pytest.approx(binom.sf(5, 510, 6 / 510))
    assert floor_power(510, 6 / 510) == pytest.approx(0.555, abs=1e-3)
    r = mde_floor(510)
    assert binom.sf(5, 510, r) == pytest.approx(0.8, abs=1e-9)
    assert r == pytest.approx(0.01546, abs=1e-5) and 7.8 < r * 510 < 7.95
    assert mde_proportion([0] * 510) == r


def test_a_nan_difference_is_an_error_not_p_one():
    for test in (sign_flip_test, signed_rank_test, sign_test):
        with pytest.raises(ValueError, match="finite"):
            test([1.0, math.nan, 2.0])


def test_the_interval_is_of_the_point_estimate_with_unequal_task_counts():
    # task a: 9 episodes at 1, tasks b..e: 1 episode at 0 each. Mean over episodes 9 / 13;
    # the mean of task means (1 / 5 = 0.2) lies far below it
    data = {"a": [1.0] * 9, "b": [0.0], "c": [0.0], "d": [0.0], "e": [0.0]}
    lo, hi = ci95(data, n_resamples=1000)
    assert lo <= 9 / 13 <= hi
    assert ci95({"a": [1.0, 0.0], "b": [1.0, 1.0]}, n_resamples=200) == \
        ci95({"a": [1.0, 0.0], "b": [1.0, 1.0]}, n_resamples=200)


# -- calibration --------------------------------------------------------------------------------
def test_expected_calibration_error_by_hand():
    right, wrong = ("Timeout", "Timeout"), ("Timeout", "SensorFailure")
    # bin 0.9-1.0: 2 right of 2 at 0.95 -> |1 - 0.95| = 0.05, weight 1/2
    # bin 0.5-0.6: 1 right of 2 at 0.55 -> |0.5 - 0.55| = 0.05, weight 1/2
    ece = expected_calibration_error([right, right, right, wrong], [0.95, 0.95, 0.55, 0.55])
    assert ece == pytest.approx(0.05)
    assert expected_calibration_error([wrong], [1.0]) == 1.0
    assert expected_calibration_error([right, wrong], [0.5, 0.5], bins=1) == 0.0
    with pytest.raises(ValueError, match="confidences"):
        expected_calibration_error([right], [])


def test_summary_keys_of_the_episodes():
    ok = {"ratio": 1.0, "success": True}
    rs = [EpisodeResult("t", "v", 0, 0.3, ok, "DONE", end_reason="goals_met", robot_time=10.0,
                        emc_pairs=[("Timeout", "Timeout"), ("Timeout", "SensorFailure")],
                        emc_confidence=[0.9, 0.6]),
          EpisodeResult("t", "v", 1, 0.3, ok, "DONE", end_reason="goals_met", escalations=1,
                        robot_time=20.0, emc_pairs=[("Timeout", "Timeout")]),
          EpisodeResult("t", "v", 2, 0.3, {"ratio": 0.0, "success": False}, "FAILED",
                        end_reason="budget")]
    s = summarize(rs)
    assert s["goal_sr"] == pytest.approx(2 / 3) and s["autonomous_goal_sr"] == pytest.approx(1 / 3)
    assert s["end_reasons"] == {"goals_met": 2, "budget": 1}
    assert s["robot_time"] == 10.0
    # bins: 0.9 (right), 0.6 (wrong), 1.0 (right; no confidence given)
    assert s["emc_ece"] == pytest.approx((0.1 + 0.6 + 0.0) / 3)
    assert summarize(rs[2:])["emc_ece"] is None


def test_aggregate_of_rows_without_full_has_no_pairs():
    rows = [row(task=t, seed=s, variant="flat") for t in "ab" for s in (1, 2)]
    out = aggregate(rows)
    assert "paired" not in out
    assert out["variants"]["flat"]["tsr_ci95"] == [1.0, 1.0]


# -- the bench ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_bench():
    return bench(["27_2", "11_1"], ["flat", "full"], [1, 2], [0.15], workers=1)


def test_bench_carries_intervals_and_pairs(small_bench):
    out = small_bench
    for group in (out["variants"], *out["by_fault_rate"].values(),
                  *out["by_threshold_scale"].values()):
        for s in group.values():
            for m in ("tsr", "goal_sr", "recovery_steps"):
                lo, hi = s[f"{m}_ci95"]
                assert lo <= s[m] + 1e-12 and s[m] <= hi + 1e-12, (m, s[m], lo, hi)
            assert 0.0 <= s["autonomous_goal_sr"] <= s["goal_sr"]
            assert sum(s["end_reasons"].values()) == s["n_episodes"] == 4
            assert s["emc_ece"] is None or 0.0 <= s["emc_ece"] <= 1.0
    p = out["paired"]["0.15"]
    assert set(p) == {"flat"} and p["flat"]["n_pairs"] == 4
    full, flat = out["by_fault_rate"]["0.15"]["full"], out["by_fault_rate"]["0.15"]["flat"]
    assert p["flat"]["delta_tsr"] == pytest.approx(flat["tsr"] - full["tsr"])
    assert p["flat"]["delta_tsr"] < 0
    assert 0.0 < p["flat"]["p_tsr"] <= 1.0
    # two tasks can show no difference at the task level
    assert p["flat"]["mde_goal_sr"] is None and p["flat"]["mde_tsr"] is None
    assert p["flat"]["p_tsr"] == 1.0 or p["flat"]["p_tsr"] >= 0.5
    assert "p_tsr_holm" in p["flat"] and "Holm" in out["paired_correction"]
    assert out["paired_tests"]["goal_sr"].startswith("sign-flip")


def test_bench_tables_fit_a_terminal(small_bench):
    import io

    from rich.console import Console

    from hecg.research.bench_tables import print_bench

    con = Console(file=io.StringIO(), width=120, highlight=False)
    print_bench(small_bench, con, tasks=2, seeds=2)
    shown = con.file.getvalue()
    assert max(len(ln) for ln in shown.splitlines()) <= 120
    full = small_bench["by_fault_rate"]["0.15"]["full"]
    lo, hi = full["tsr_ci95"]
    assert f"{full['tsr']:.3f} [{lo:.2f}, {hi:.2f}]" in shown
    for title in ("paired against full", "end reasons", "recovery, actions and the EMC"):
        assert title in shown
    if full["emc_confusion"]["labels"]:
        assert "EMC confusion matrix, full" in shown and "ECE" in shown


def test_rows_with_odd_new_fields():
    from hecg.exceptions import ConfigError

    pairs = [["Timeout", "Timeout"], ["Timeout", "SensorFailure"]]
    odd = [row(emc_pairs=pairs, emc_confidence="abc"),
           row(seed=1, emc_pairs=pairs, emc_confidence=[0.5, None, 2.0]), row(seed=2)]
    s = aggregate(odd)["variants"]["full"]
    # read as 1.0, 1.0, 0.5 (right), 1.0: bins 0.5 -> |1 - 0.5| and 1.0 -> |1/3 - 1|
    assert s["emc_ece"] == pytest.approx(0.25 * 0.5 + 0.75 * (2 / 3))
    assert s["end_reasons"] == {"unknown": 3} and s["robot_time"] == 0.0
    with pytest.raises(ConfigError, match="robot_time"):
        aggregate([row(robot_time="soon")])
