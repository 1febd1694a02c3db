"""`hecg sessions`: listing and filtering a folder of recorded sessions of two variants."""

from __future__ import annotations

import json
import shutil

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.records.session import SessionWriter, read_session
from hecg.records.sessions_index import list_sessions, read_info
from tests.hecg.cli_helpers import hecg, one_error_line


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Sessions of two variants and two tasks (one in a sub-folder), an interrupted one,
    a torn one, a damaged file, an annotation file and a stray text file."""
    d = tmp_path_factory.mktemp("sessions")
    made = {}
    for task, variant, seed, where in (("27_2", "full", 1, d), ("27_2", "flat", 1, d),
                                       ("11_1", "full", 2, d / "bench-x"),
                                       ("11_1", "flat", 0, d / "bench-x")):
        res = run_episode(EpisodeConfig(task, variant, seed, 0.3), session_dir=where)
        made[(task, variant)] = res
    w = SessionWriter(d / "cut.jsonl", {"task_id": "27_2", "variant": "full", "seed": 9,
                                        "config": {"task_id": "27_2", "variant": "full",
                                                   "seed": 9}})
    for i in range(3):
        w.write_step({"index": i, "event": {"index": i, "kind": "action", "node": f"n{i}"}})
    # killed: no footer (the writer is left open, as a kill -9 leaves it)
    src = made[("27_2", "full")].session
    torn = d / "torn.jsonl"
    data = open(src, "rb").read().rstrip(b"\n")
    torn.write_bytes(data[: data.rfind(b"\n") + 1] + b'{"type": "step", "ind')
    (d / "junk.jsonl").write_text("this is not a session\n")
    (d / "empty.jsonl").write_bytes(b"")
    shutil.copy(src, d / "copy.annotations.jsonl")
    (d / "notes.txt").write_text("ignored\n")
    return d, made


def listed(p) -> dict:
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_lists_every_session_with_its_fields(folder, tmp_path):
    d, made = folder
    doc = listed(hecg("sessions", d, "--json", cwd=tmp_path))
    by_path = {s["path"]: s for s in doc["sessions"]}
    for (task, variant), res in made.items():
        s = by_path[str(res.session)]
        footer = read_session(res.session).footer
        assert (s["task_id"], s["variant"], s["seed"]) == (task, variant, res.seed)
        assert s["steps"] == footer["steps"]
        assert s["outcome"] == ("success" if res.goal["success"] else "failure")
        assert s["created"] == read_session(res.session).header["created"]
    cut = by_path[str(d / "cut.jsonl")]
    assert (cut["outcome"], cut["steps"], cut["status"]) == ("interrupted", 3, "")
    torn = by_path[str(d / "torn.jsonl")]
    assert torn["torn"] and torn["outcome"] == "interrupted"
    assert torn["steps"] == len(read_session(d / "torn.jsonl").steps)
    damaged = {x["path"] for x in doc["damaged"]}
    assert damaged == {str(d / "junk.jsonl"), str(d / "empty.jsonl")}
    assert not any("annotations" in p or p.endswith(".txt") for p in by_path)
    created = [s["created"] for s in doc["sessions"]]
    assert created == sorted(created, reverse=True)


def test_filters(folder, tmp_path):
    d, made = folder
    flat = listed(hecg("sessions", d, "--variant", "flat", "--json", cwd=tmp_path))
    assert {s["path"] for s in flat["sessions"]} == {
        str(made[("27_2", "flat")].session), str(made[("11_1", "flat")].session)}
    both = listed(hecg("sessions", d, "--variant", "full", "--task", "11_1", "--json",
                       cwd=tmp_path))
    assert [s["path"] for s in both["sessions"]] == [str(made[("11_1", "full")].session)]
    ok = listed(hecg("sessions", d, "--outcome", "success", "--json", cwd=tmp_path))
    want = {str(r.session) for r in made.values() if r.goal["success"]}
    assert {s["path"] for s in ok["sessions"]} == want
    cut = listed(hecg("sessions", d, "--outcome", "interrupted,aborted", "--json",
                      cwd=tmp_path))
    assert {s["path"] for s in cut["sessions"]} == {str(d / "cut.jsonl"), str(d / "torn.jsonl")}
    world = listed(hecg("sessions", d, "--world", "virtualhome", "--json", cwd=tmp_path))
    assert len(world["sessions"]) == 6
    assert listed(hecg("sessions", d, "--world", "tabletop", "--json",
                       cwd=tmp_path))["sessions"] == []


def test_only_the_first_and_last_lines_are_read(folder, tmp_path, monkeypatch):
    d, made = folder
    src = made[("27_2", "full")].session
    lines = open(src, "rb").read().splitlines(keepends=True)
    mid = tmp_path / "mid.jsonl"          # damage in the middle does not matter to the list
    mid.write_bytes(lines[0] + b"\x00garbage\n" * 1000 + lines[-1])
    import hecg.io.safeio
    import hecg.records.session

    def whole_file(*a, **k):
        raise AssertionError("the whole file was read")

    monkeypatch.setattr(hecg.records.session, "read_session", whole_file)
    monkeypatch.setattr(hecg.io.safeio, "read_bytes", whole_file)
    info = read_info(mid)
    footer = json.loads(lines[-1])
    assert (info.task_id, info.steps, info.status) == ("27_2", footer["steps"],
                                                       footer["status"])


def test_table_and_hostile_text(folder, tmp_path):
    d, _ = folder
    bad = tmp_path / "s"
    with SessionWriter(bad / "h.jsonl", {"task_id": "\x1b]0;pwn\x07[red]x[/]",
                                         "variant": "full", "seed": 1}):
        pass
    p = hecg("sessions", bad, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "\x1b" not in p.stdout and "\x07" not in p.stdout
    assert "[red]x[/]" in p.stdout
    p = hecg("sessions", d, cwd=tmp_path)
    assert p.returncode == 0 and "27_2" in p.stdout and "skipped" in p.stdout
    with pytest.raises(ConfigError, match="unknown variant 'nope'"):
        list_sessions(d, variant="nope")


def test_bad_inputs_are_one_line(folder, tmp_path):
    d, _ = folder
    for args in (("sessions", tmp_path / "missing"), ("sessions", d / "junk.jsonl"),
                 ("sessions", d, "--outcome", "bogus")):
        p = hecg(*args, cwd=tmp_path)
        assert p.returncode == 2, args
        one_error_line(p)
