"""hecg rate report: semantic consistency per method, agreement from the libraries, damage."""

from __future__ import annotations

import json
import math

import pytest

from hecg.exceptions import CampaignError
from hecg.research.rating.agreement import agreement, pairwise
from hecg.research.rating.campaign import new_campaign
from hecg.research.rating.ratings_file import Rating, append_rating, read_ratings
from hecg.research.rating.report import load_report, permutation_p, report
from hecg.research.rating.scripted import load_rules, parse_rules, rate_campaign
from hecg.research.report import policy_ablation
from tests.hecg.rating_helpers import CAUTIOUS, METHODS, record_sessions, run_cli


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    new_campaign([record_sessions(d / "sessions")], per_method=6, seed=5, out=d / "c")
    return d / "c"


def _copy(campaign, tmp_path):
    import shutil

    shutil.copytree(campaign, tmp_path / "c")
    return tmp_path / "c"


# -- agreement: the libraries' figures against a hand computation -----------------------------
def test_alpha_and_kappa_equal_a_hand_computed_example():
    # two raters, four items; they differ on item 3 only
    r = {"a": {"1": "sensible", "2": "not_sensible", "3": "sensible", "4": "sensible"},
         "b": {"1": "sensible", "2": "not_sensible", "3": "not_sensible", "4": "sensible"}}
    # Krippendorff (nominal): the coincidences are o(s,s) = 4, o(n,n) = 2, o(s,n) = o(n,s) = 1;
    # n = 8 values, n_s = 5, n_n = 3. D_o = 2/8, D_e = 2 * 5 * 3 / (8 * 7) = 30/56,
    # alpha = 1 - D_o / D_e = 1 - (1/4) / (15/28) = 1 - 7/15 = 8/15.
    # Fleiss: P_i = 1, 1, 0, 1 -> P = 3/4; p_s = 5/8, p_n = 3/8 -> P_e = 34/64;
    # kappa = (3/4 - 34/64) / (1 - 34/64) = (14/64) / (30/64) = 7/15.
    g = agreement(r)
    assert g["alpha"] == pytest.approx(8 / 15, abs=1e-12)
    assert g["kappa"] == pytest.approx(7 / 15, abs=1e-12)
    assert g["items_alpha"] == g["items_kappa"] == 4


def test_agreement_with_a_missing_verdict_and_three_categories():
    # three raters; c did not rate item 2 (alpha reads it, kappa leaves it out)
    r = {"a": {"1": "sensible", "2": "sensible", "3": "cannot_tell"},
         "b": {"1": "sensible", "2": "not_sensible", "3": "cannot_tell"},
         "c": {"1": "sensible", "3": "not_sensible"}}
    g = agreement(r)
    assert g["items_alpha"] == 3 and g["items_kappa"] == 2
    # kappa by hand over items 1 and 3: counts (s, n, c) = (3,0,0) and (0,1,2);
    # P_1 = 1, P_3 = (1 + 4 - 3) / 6 = 1/3 -> P = 2/3; p = (3/6, 1/6, 2/6) -> P_e = 14/36;
    # kappa = (2/3 - 14/36) / (1 - 14/36) = (10/36) / (22/36) = 5/11
    assert g["kappa"] == pytest.approx(5 / 11, abs=1e-12)
    # alpha by hand: coincidences (pairable values 8: items 1 (3), 2 (2), 3 (3))
    # item 1: o(s,s) += 3*2/2 = 3; item 2: o(s,n) = o(n,s) += 1; item 3: values c,c,n:
    # o(c,c) += 2/2 = 1, o(c,n) = o(n,c) += 2/2 = 1. n = 8: n_s = 4, n_n = 2, n_c = 2.
    # D_o = (2 + 2) / 8 = 1/2; D_e = (8*8 - 16 - 4 - 4) / (8 * 7) = 40/56;
    # alpha = 1 - (1/2) / (40/56) = 1 - 28/40 = 3/10
    assert g["alpha"] == pytest.approx(3 / 10, abs=1e-12)
    assert [p["raters"] for p in pairwise(r)] == [["a", "b"], ["a", "c"], ["b", "c"]]


def test_agreement_is_not_defined_without_variance():
    g = agreement({"a": {"1": "sensible"}, "b": {"1": "sensible"}})
    assert g["alpha"] is None and g["kappa"] is None and g["notes"]


def test_the_permutation_test_tells_apart_and_not():
    assert permutation_p([1.0] * 40, [0.0] * 40) < 1e-3
    p = permutation_p([1, 0] * 20, [0, 1] * 20)
    assert p == pytest.approx(1.0)


# -- the report -------------------------------------------------------------------------------
def test_two_scripted_raters_give_consistency_differences_and_agreement(campaign, tmp_path):
    c = _copy(campaign, tmp_path)
    for spec in ("script:common_sense", f"script:{CAUTIOUS}"):
        code, out, err = run_cli(["rate", "run", str(c), "--rater", spec])
        assert code == 0 and "(scripted)" in out, err
    # a second run adds nothing: each rater rates each item once
    assert rate_campaign(c, "script:common_sense")[1] == 0
    code, out, err = run_cli(["rate", "report", str(c), "--json", str(tmp_path / "r.json")])
    assert code == 0, err
    rep = load_report(tmp_path / "r.json")
    assert set(rep["methods"]) == set(METHODS)
    assert rep["all_scripted"] and rep["label"] == "scripted raters"
    assert "scripted raters" in out and out.count("(scripted)") >= 4
    for m, row in rep["methods"].items():
        assert row["items"] == 6
        lo, hi = row["ci95"]
        assert 0 <= lo <= row["consistency"] <= hi <= 1
        assert row["raters"] == ["script-cautious", "script-common_sense"]
        assert row["raters_scripted"] == row["raters"]
        if m != "full":
            assert row["diff_vs_full"] == pytest.approx(
                row["consistency"] - rep["methods"]["full"]["consistency"])
            assert 0 < row["p_vs_full"] <= 1
    # the consistency is the share of the judged items rated sensible, item by item
    from hecg.research.rating.campaign import read_campaign
    from hecg.research.rating.ratings_file import latest

    camp = read_campaign(c)
    last = [latest(read_ratings(c / "ratings" / f"{r}.jsonl")[0])
            for r in ("script-cautious", "script-common_sense")]
    scores = []
    for i in camp.items:
        if camp.key[i.id] != "full":
            continue
        judged = [d[i.id].verdict for d in last if d[i.id].verdict != "cannot_tell"]
        if judged:
            scores.append(judged.count("sensible") / len(judged))
    assert rep["methods"]["full"]["consistency"] == pytest.approx(sum(scores) / len(scores))
    assert rep["methods"]["full"]["judged_items"] == len(scores)
    a = rep["agreement"]
    assert a["raters"] == ["script-cautious", "script-common_sense"] and a["items_kappa"] == 18
    assert rep["pairs"][0]["alpha"] == a["alpha"]
    assert all(r["scripted"] and r["rules"] for r in rep["raters"])


def test_the_ablation_table_shows_semantic_consistency_from_a_report(campaign, tmp_path):
    c = _copy(campaign, tmp_path)
    rate_campaign(c, "script:common_sense")
    rep = report(c)
    ok = {"ratio": 1.0, "success": True}
    eps = [{"task_id": "27_2", "variant": v, "seed": 1, "fault_rate": 0.3, "goal": ok,
            "state": "DONE", "steps": 4, "executed": ["a"], "gold": ["a"]} for v in METHODS]
    t = policy_ablation(eps, ratings=rep)
    col = t.columns[-1]
    assert col.key == "semantic_consistency" and col.header == "semantic consistency (scripted)"
    for row in t.rows:
        assert row["semantic_consistency"] == rep["methods"][row["variant"]]["consistency"]
    assert "scripted raters" in t.caption
    assert "semantic_consistency" not in [c.key for c in policy_ablation(eps).columns]


def test_a_damaged_ratings_file_is_one_line_each_and_the_rest_is_counted(campaign, tmp_path):
    c = _copy(campaign, tmp_path)
    ids = [json.loads(ln)["id"] for ln in (c / "items.jsonl").read_text().splitlines()]
    for iid in ids[:5]:
        append_rating(c / "ratings", Rating(iid, "sensible", rater="ann"))
    path = c / "ratings" / "ann.jsonl"
    lines = path.read_text().splitlines()
    wrong = json.loads(lines[1])
    wrong["verdict"] = 3                                   # a field of the wrong type
    unknown = json.loads(lines[2])
    unknown["item"] = "item-9999"                          # an item the campaign lacks
    damaged = [lines[0], json.dumps(wrong), json.dumps(unknown), lines[3], lines[4][:40]]
    path.write_text("\n".join(damaged))                    # the last one cut short
    code, out, err = run_cli(["rate", "report", str(c), "--json", str(tmp_path / "r.json")])
    errors = err.strip().splitlines()
    assert code == 1 and len(errors) == 3, err
    assert "Traceback" not in err
    for n, why in ((2, "field 'verdict' must be"), (3, "unknown item 'item-9999'"), (5, "")):
        line = next(e for e in errors if f"ann.jsonl: line {n}:" in e)
        assert line.startswith("hecg: error: ") and str(path) in line and why in line
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["raters"] == [{"name": "ann", "scripted": False, "rules": None, "ratings": 2,
                              "items": 2}]
    assert sum(m["judged_items"] for m in rep["methods"].values()) == 2
    assert len(rep["problems"]) == 3
    # nothing recorded is changed, and the next rating is appended on a line of its own
    before = path.read_bytes()
    append_rating(c / "ratings", Rating(ids[5], "not_sensible", rater="ann"))
    assert path.read_bytes().startswith(before)
    rs, problems = read_ratings(path, set(ids))
    assert [r.item for r in rs] == [ids[0], ids[3], ids[5]] and len(problems) == 3


def test_a_later_rating_of_the_same_item_supersedes(campaign, tmp_path):
    c = _copy(campaign, tmp_path)
    first = json.loads((c / "items.jsonl").read_text().splitlines()[0])["id"]
    append_rating(c / "ratings", Rating(first, "sensible", rater="ann"))
    append_rating(c / "ratings", Rating(first, "not_sensible", rater="ann"))
    rep = report(c)
    judged = [m for m in rep["methods"].values() if m["judged_items"]]
    assert len(judged) == 1 and judged[0]["consistency"] == 0.0
    assert rep["raters"][0]["ratings"] == 2 and rep["raters"][0]["items"] == 1


def test_bad_rules_files_are_one_line(tmp_path):
    for text, want in [("[[rule]]\nverdict = 'maybe'\n", "verdict must be"),
                       ("[[rule]]\nverdict = 'sensible'\nwhen_moon = 'full'\n",
                        "unknown condition 'when_moon'"),
                       ("[[rule]]\nverdict = 'sensible'\nrepeats_at_least = 'x'\n",
                        "whole number"),
                       ("[[rule]\n", "not a TOML file")]:
        with pytest.raises(CampaignError, match=want):
            parse_rules(text, tmp_path / "r.toml")
    code, out, err = run_cli(["rate", "run", str(tmp_path), "--rater", "ann"])
    assert code == 2 and "scripted rater" in err and err.count("\n") == 1


def test_the_shipped_rules_are_commented_and_every_rule_says_why():
    rules = load_rules("script:common_sense")
    assert rules.rater == "script-common_sense" and len(rules.rules) >= 10
    assert all(r.why for r in rules.rules)
    assert rules.path.read_text().count("\n#") >= 5
    assert not math.isnan(len(rules.sha256))


def test_hecg_bench_ratings_shows_the_column_and_refuses_another_file(campaign, tmp_path):
    c = _copy(campaign, tmp_path)
    rate_campaign(c, "script:common_sense")
    code, _, err = run_cli(["rate", "report", str(c), "--json", str(tmp_path / "r.json")])
    assert code == 0, err
    want = load_report(tmp_path / "r.json")["methods"]
    argv = ["bench", "--limit", "1", "--variants", "full,no_value", "--seeds", "1",
            "--fault-rate", "0.3", "--no-sessions"]
    code, out, err = run_cli([*argv, "--ratings", str(tmp_path / "r.json")])
    assert code == 0, err
    lines = out.splitlines()
    head = next(k for k, ln in enumerate(lines) if "semantic consistency (scripted)" in ln)
    for v in ("full", "no_value"):
        row = next(ln for ln in lines[head:] if ln.startswith(f"│ {v} "))
        assert row.rstrip(" │").endswith(f"{want[v]['consistency']:.3f}")
    code, out, err = run_cli([*argv, "--ratings", str(c / "campaign.json")])
    assert code == 2 and err.count("\n") == 1 and "not a ratings report" in err
