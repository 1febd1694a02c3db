"""hecg rate new: decision points of real sessions, sampled by method, blinded, the key apart."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import CampaignError
from hecg.records.session import read_session
from hecg.research.rating.campaign import (
    KEY,
    candidates,
    new_campaign,
    read_campaign,
    read_items,
    session_inputs,
)
from hecg.research.rating.items import decision_points
from tests.hecg.rating_helpers import METHODS, leaks, record_sessions, run_cli


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    return record_sessions(tmp_path_factory.mktemp("rating") / "sessions")


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_a_campaign_samples_each_method_and_keeps_the_key_apart(sessions, tmp_path):
    before = _hashes(sessions)
    c = new_campaign([sessions], per_method=5, seed=11, out=tmp_path / "c")
    assert _hashes(sessions) == before                      # sessions are only read
    counts = {m: list(c.key.values()).count(m) for m in METHODS}
    assert counts == {m: 5 for m in METHODS}
    # the files raters see name no method; the key, in its own folder, does
    seen = (tmp_path / "c" / "items.jsonl").read_text() + \
        (tmp_path / "c" / "campaign.json").read_text()
    assert leaks(seen) == []
    key = json.loads((tmp_path / "c" / KEY).read_text())
    assert {v["method"] for v in key["items"].values()} == set(METHODS)
    # each item is the decision point the key names: the step failed, with >= 2 options
    for item in c.items:
        where = key["items"][item.id]
        s = read_session(where["session"])
        ev = s.steps[where["step"]]["event"]
        assert s.header["variant"] == where["method"]
        assert where["kind"] == item.kind
        if item.kind == "answer":
            assert ev["kind"] == "human" and item.taken_option["handler"] == ev["answer"]["kind"]
            continue
        assert ev["kind"] == "action" and ev["action"] == item.action
        assert sum(x["admissible"] for x in ev["scores"]) == len(item.options) >= 2
        taken = item.taken_option["handler"]
        chosen = next(x for x in ev["scores"] if x["key"] == ev["chosen"])
        assert taken == (chosen["handler"] or "nominal")
    again = read_campaign(tmp_path / "c")
    assert [i.to_json() for i in again.items] == [i.to_json() for i in c.items]
    assert again.key == c.key


def test_the_campaign_depends_on_the_seed_not_on_the_order_of_inputs(sessions, tmp_path):
    files = session_inputs([sessions])
    a = new_campaign(files, per_method=4, seed=3, out=tmp_path / "a")
    b = new_campaign(list(reversed(files)), per_method=4, seed=3, out=tmp_path / "b")
    c = new_campaign(files, per_method=4, seed=4, out=tmp_path / "c")
    key = lambda camp: [(i.to_json(), camp.key[i.id]) for i in camp.items]   # noqa: E731
    assert key(a) == key(b)
    assert key(a) != key(c)


def test_every_decision_point_has_two_options_and_the_taken_one(sessions):
    found, per = candidates(session_inputs([sessions]))
    assert set(per) == set(METHODS) and found
    for c in found:
        ev = c.events[c.point.step]
        if c.point.kind == "answer":
            assert ev.kind == "human" and ev.answer is not None
            assert c.events[c.point.failed].failed
        else:
            assert ev.failed and sum(s.admissible for s in ev.scores) >= 2


def test_an_l4_answer_is_an_item_of_its_own(tmp_path):
    run_episode(EpisodeConfig("27_2", seed=0, hardware_rate=0.2), session_dir=tmp_path / "s")
    c = new_campaign([tmp_path / "s"], per_method=50, seed=0, out=tmp_path / "c")
    answers = [i for i in c.items if i.kind == "answer"]
    assert answers, "the escalating episode gives an L4 answer"
    a = answers[0]
    assert "HardwareFault" in a.error_class and "asks because" in a.observed
    assert {o["handler"] for o in a.options} >= {"retry", "abort"}
    assert leaks("\n".join(a.lines())) == []


def test_a_flat_session_has_no_decision_point(tmp_path):
    path = run_episode(EpisodeConfig("27_2", seed=1, fault_rate=0.3, variant="flat"),
                       session_dir=tmp_path).session
    s = read_session(path)
    from hecg.research.rating.campaign import _events

    assert decision_points(_events(s)) == []
    with pytest.raises(CampaignError, match="no decision point"):
        new_campaign([path], per_method=5, seed=0, out=tmp_path / "c")


def test_the_header_method_names_the_stratum(sessions, tmp_path):
    src = next(p for p in sorted(sessions.iterdir()) if "-full-" in p.name)
    lines = src.read_bytes().split(b"\n")
    head = json.loads(lines[0])
    head["method"] = {"name": "reflexion"}
    other = tmp_path / "other.jsonl"
    other.write_bytes(b"\n".join([json.dumps(head).encode(), *lines[1:]]))
    c = new_campaign([src, other], per_method=50, seed=0, out=tmp_path / "c")
    assert set(c.key.values()) == {"full", "reflexion"}


def test_bad_input_is_one_line(sessions, tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "x").write_text("x")
    for argv, want in [
            (["rate", "new", str(sessions), "--per-method", "0", "--out", str(tmp_path / "a")],
             "at least 1"),
            (["rate", "new", str(tmp_path / "none"), "--per-method", "3", "--out",
              str(tmp_path / "b")], "no such file"),
            (["rate", "new", str(sessions), "--per-method", "3", "--out",
              str(tmp_path / "taken")], "new folder")]:
        code, out, err = run_cli(argv)
        assert code == 2 and err.count("\n") == 1 and want in err, err
    bad = tmp_path / "bad"
    bad.mkdir()
    code, out, err = run_cli(["rate", "new", str(sessions), "--per-method", "3", "--out",
                              str(bad / "c")])
    assert code == 0 and "9 items" in out
    (bad / "c" / "items.jsonl").write_text('{"id": 3}\n')
    with pytest.raises(CampaignError, match=r"items.jsonl: line 1: field 'id'"):
        read_items(bad / "c")
