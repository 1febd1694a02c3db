"""`hecg diff`: two real sessions of one task and seed under `full` and `no_transition`."""

from __future__ import annotations

import json

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.io.jsonvalues import decode_float
from hecg.records.session import read_session
from hecg.research.diff import ALIGN_FIELDS, diff_sessions, first_divergence
from tests.hecg.cli_helpers import hecg, one_error_line

TASK, RATE = "27_2", 0.3


def raw_steps(path) -> list[dict]:
    """The step records of a session file, read line by line without hecg's reader."""
    with open(path) as f:
        return [r for r in map(json.loads, f) if r["type"] == "step"]


def signature(rec: dict) -> tuple:
    ev = rec["event"]
    return (ev["kind"], ev["node"], ev.get("action"), decode_float(ev.get("e")),
            ev.get("chosen"), ev.get("next_node"), rec.get("state_hash"))


def first_differing(pa, pb) -> int | None:
    a, b = raw_steps(pa), raw_steps(pb)
    for k in range(max(len(a), len(b))):
        if k >= len(a) or k >= len(b) or signature(a[k]) != signature(b[k]):
            return k
    return None


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The first seed whose `full` and `no_transition` episodes take different ways."""
    d = tmp_path_factory.mktemp("sessions")
    for seed in range(1, 12):
        a = run_episode(EpisodeConfig(TASK, "full", seed, RATE), session_dir=d).session
        b = run_episode(EpisodeConfig(TASK, "no_transition", seed, RATE), session_dir=d).session
        if first_differing(a, b) is not None:
            return a, b, seed
    pytest.fail("no seed where full and no_transition part")


@pytest.fixture(scope="module")
def other_task(tmp_path_factory):
    d = tmp_path_factory.mktemp("other")
    return run_episode(EpisodeConfig("11_1", "full", 1, RATE), session_dir=d).session


def test_the_first_divergence_is_the_first_step_that_differs_in_the_logs(pair):
    a, b, _ = pair
    k = first_differing(a, b)
    div = first_divergence(read_session(a), read_session(b))
    assert div["step"] == k
    ra, rb = raw_steps(a), raw_steps(b)
    assert all(signature(ra[i]) == signature(rb[i]) for i in range(k))
    assert set(div["differs"]) <= set(ALIGN_FIELDS)
    for side, recs in (("a", ra), ("b", rb)):
        ev = recs[k]["event"]
        assert div[side]["node"] == ev["node"] and div[side]["chosen"] == ev.get("chosen")
        edges = div[side]["edges"]
        assert [e["key"] for e in edges] == [s["key"] for s in ev["scores"]]
        assert [e["p"] for e in edges] == [decode_float(s["p"]) for s in ev["scores"]]
        assert [e["key"] for e in edges if e["chosen"]] == \
            [s["key"] for s in ev["scores"] if s["key"] == ev.get("chosen")]


def test_the_report_names_the_variants_and_the_outcomes_that_differ(pair):
    a, b, seed = pair
    r = diff_sessions(read_session(a), read_session(b))
    assert r["config_differs"]["variant"] == ["full", "no_transition"]
    assert "seed" not in r["config_differs"] and r["a"]["seed"] == seed
    assert r["aligned_steps"] == r["first_divergence"]["step"]
    oa, ob = r["outcomes"]["a"], r["outcomes"]["b"]
    footers = [read_session(p).footer["result"] for p in (a, b)]
    for o, res in zip((oa, ob), footers, strict=True):
        assert o["corrections"] == res["corrections"]
        assert (o["steps"], o["escalations"], o["success"]) == (
            res["steps"], res["escalations"], res["goal"]["success"])
    for name in ("steps", "failures", "escalations", "success"):
        assert (name in r["outcomes"]["differs"]) == (oa[name] != ob[name])
    for lvl in ("L1", "L2", "L3", "L4"):
        assert (f"corrections.{lvl}" in r["outcomes"]["differs"]) == (
            oa["corrections"][lvl] != ob["corrections"][lvl])


def test_cli_names_the_step_and_writes_json(pair, tmp_path):
    a, b, _ = pair
    k = first_differing(a, b)
    out = tmp_path / "diff.json"
    p = hecg("diff", a, b, "--json", out, cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    assert f"first divergence at step {k}" in p.stdout
    doc = json.loads(out.read_text())
    assert doc["first_divergence"]["step"] == k
    assert doc["first_divergence"]["a"]["edges"] and doc["first_divergence"]["b"]["edges"]


def test_a_session_and_itself_never_part(pair, tmp_path):
    a, _, _ = pair
    out = tmp_path / "same.json"
    p = hecg("diff", a, a, "--json", out, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "no divergence" in p.stdout
    doc = json.loads(out.read_text())
    assert doc["first_divergence"] is None and doc["outcomes"]["differs"] == []
    assert doc["aligned_steps"] == len(raw_steps(a))


def test_sessions_of_different_tasks_cannot_be_aligned(pair, other_task, tmp_path):
    a, _, _ = pair
    p = hecg("diff", a, other_task, "--json", tmp_path / "x.json", cwd=tmp_path)
    assert p.returncode == 2
    assert "cannot be aligned" in one_error_line(p)
    assert not (tmp_path / "x.json").exists()
    with pytest.raises(ConfigError, match="cannot be aligned"):
        diff_sessions(read_session(a), read_session(other_task))


def test_a_fork_and_its_parent(pair, tmp_path):
    from hecg.core.human import AutoHuman, run_answered
    from hecg.research.replay import fork

    a, _, _ = pair
    ex, writer = fork(a, 4, tmp_path)
    for _ in run_answered(ex, AutoHuman()):
        pass
    writer.close({"status": ex.state})
    r = diff_sessions(read_session(a), read_session(writer.path))
    assert r["relation"] == "b forks a at step 4"
    assert r["aligned_steps"] >= 4


def test_bad_inputs_are_one_line(pair, tmp_path):
    a, _, _ = pair
    junk = tmp_path / "junk.jsonl"
    junk.write_text("{not json\n{}\n")
    for args in (("diff", a, junk), ("diff", a, tmp_path / "missing.jsonl"),
                 ("diff", a, a, "--json", a), ("diff", a, a, "--json", tmp_path)):
        p = hecg(*args, cwd=tmp_path)
        assert p.returncode == 2
        one_error_line(p)
