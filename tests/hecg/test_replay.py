"""Replay of recorded sessions: ``hecg replay [--check]`` and the API of :mod:`hecg.research.replay`.

Sessions are recorded by the real ``hecg run`` with faults (replanning and escalations
included); damaged copies of them must give one error line and stay byte for byte as they
were.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from hecg.core.human import AutoHuman, run_answered
from hecg.exceptions import ConfigError, ReplayMismatchError, SessionCorruptError, SessionError
from hecg.records.session import read_session
from hecg.research.replay import SessionReplayer, check_session, fork
from tests.hecg.cli_helpers import hecg, one_error_line

TASK = "27_2"

# name -> hecg run options; the seed is part of the name
RECORDINGS = {
    "faults-s1": ["--fault-rate", "0.3", "--seed", "1"],
    "faults-s2": ["--fault-rate", "0.3", "--seed", "2"],
    "faults-s3": ["--fault-rate", "0.5", "--seed", "3"],
    "timeout-s1": ["--faults", "timeout=0.6", "--seed", "1"],
    "timeout-s2": ["--faults", "timeout=0.6", "--seed", "2"],
    "hardware-s1": ["--hardware-rate", "0.2", "--seed", "1"],
    "hardware-s2": ["--hardware-rate", "0.2", "--seed", "2"],
}


def kinds(path: Path) -> set[str]:
    return {rec["event"]["kind"] for rec in read_session(path).steps}


PASSED = re.compile(r"replay check passed: (\d+) steps")


# -- recordings -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("recorded")
    out: dict[str, Path] = {}
    for name, opts in RECORDINGS.items():
        folder = root / name
        proc = hecg("run", "--task", TASK, *opts, "-q", "--sessions", folder, cwd=root)
        assert proc.returncode in (0, 1), proc.stderr  # 1: goal not reached
        (path,) = folder.glob("*.jsonl")
        out[name] = path
    return out


@pytest.fixture
def session_copy(tmp_path, recorded):
    """A fresh copy of a recording in tmp_path."""

    def make(name: str) -> Path:
        dst = tmp_path / f"{name}.jsonl"
        shutil.copyfile(recorded[name], dst)
        return dst

    return make


def test_recordings_cover_replans_and_escalations(recorded):
    for name, path in recorded.items():
        s = read_session(path)
        assert s.complete and not s.torn, name
        assert [r["index"] for r in s.steps] == list(range(len(s.steps)))
        assert any(r["event"].get("injected") or r["event"]["kind"] != "action"
                   for r in s.steps), f"{name}: no fault at all"
    assert "replan" in kinds(recorded["timeout-s1"]) | kinds(recorded["timeout-s2"])
    assert "escalate" in kinds(recorded["hardware-s1"]) | kinds(recorded["hardware-s2"])


# -- hecg replay --check passes -------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(RECORDINGS))
def test_check_passes(tmp_path, recorded, name):
    path = recorded[name]
    data = path.read_bytes()
    proc = hecg("replay", path, "--check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    m = PASSED.search(proc.stdout)
    assert m and int(m.group(1)) == len(read_session(path).steps), proc.stdout
    assert path.read_bytes() == data


@pytest.mark.parametrize("name", ["timeout-s1", "hardware-s1"])
def test_plain_replay_prints_every_step(tmp_path, recorded, name):
    path = recorded[name]
    data = path.read_bytes()
    s = read_session(path)
    proc = hecg("replay", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"{len(s.steps)} steps; {s.footer['status']}" in proc.stdout
    for i in (0, len(s.steps) - 1):
        assert f"#{i} " in proc.stdout
    assert path.read_bytes() == data


# -- tampered, corrupted, truncated, missing, empty -----------------------------------------
def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().split(b"\n")[:-1]


def _write_lines(path: Path, lines: list[bytes], tail: bytes = b"\n") -> bytes:
    data = b"\n".join(lines) + tail
    path.write_bytes(data)
    return data


def _middle_step(path: Path, kind: str | None = None) -> int:
    s = read_session(path)
    picks = [r["index"] for r in s.steps if kind is None or r["event"]["kind"] == kind]
    assert picks, f"no {kind} step"
    return picks[len(picks) // 2] if kind is None else picks[0] + 1


@pytest.mark.parametrize("name,after", [("faults-s1", None), ("timeout-s1", "replan"),
                                        ("hardware-s1", "escalate")])
def test_tampered_state_hash(tmp_path, session_copy, name, after):
    path = session_copy(name)
    k = _middle_step(path, after)
    lines = _lines(path)
    rec = json.loads(lines[k + 1])  # line 1 is the header
    assert rec["index"] == k and rec["state_hash"]
    rec["state_hash"] = ("0" if rec["state_hash"][0] != "0" else "1") + rec["state_hash"][1:]
    lines[k + 1] = json.dumps(rec, sort_keys=True, separators=(",", ":")).encode()
    data = _write_lines(path, lines)

    proc = hecg("replay", path, "--check", cwd=tmp_path)
    line = one_error_line(proc)
    assert re.search(rf"\bstep {k}\b", line), line
    proc = hecg("replay", path, "--check", "-q", cwd=tmp_path)
    assert re.search(rf"\bstep {k}\b", one_error_line(proc))
    assert path.read_bytes() == data

    with pytest.raises(ReplayMismatchError) as info:
        check_session(path)
    assert info.value.step == k
    assert path.read_bytes() == data


def test_reordered_steps_fail_check(tmp_path, session_copy):
    path = session_copy("faults-s2")
    lines = _lines(path)
    lines[3], lines[4] = lines[4], lines[3]  # steps 2 and 3
    data = _write_lines(path, lines)
    line = one_error_line(hecg("replay", path, "--check", cwd=tmp_path))
    assert "step 2" in line or "step 3" in line, line
    assert path.read_bytes() == data


DAMAGE = {
    "garbage-middle": (lambda ls: ls[:4] + [b"this is not json {"] + ls[4:], "line 5"),
    "array-middle": (lambda ls: ls[:4] + [b"[1, 2]"] + ls[4:], "line 5"),
    "binary-middle": (lambda ls: ls[:4] + [b"\xff\xfe\x00"] + ls[4:], "line 5"),
    "second-header": (lambda ls: ls[:3] + [ls[0]] + ls[3:], "line 4"),
    "after-footer": (lambda ls: ls + [ls[2]], "after the footer"),
    "no-header": (lambda ls: ls[1:], "line 1"),
    "torn-header": (lambda ls: [ls[0][: len(ls[0]) // 2]], "line 1"),
    "step-without-event": (lambda ls: ls[:4] + [b'{"type":"step","index":3}'] + ls[4:],
                           "step 3"),
    "event-not-object": (lambda ls: ls[:4] + [b'{"type":"step","index":3,"event":"x"}']
                         + ls[4:], "step 3"),
}


@pytest.mark.parametrize("check", [False, True], ids=["replay", "check"])
@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_damaged_session(tmp_path, session_copy, damage, check):
    path = session_copy("faults-s1")
    edit, needle = DAMAGE[damage]
    lines = edit(_lines(path))
    data = _write_lines(path, lines, b"" if damage == "torn-header" else b"\n")
    proc = hecg("replay", path, *(["--check"] if check else []), cwd=tmp_path)
    line = one_error_line(proc)
    assert needle in line, line
    assert path.read_bytes() == data


@pytest.mark.parametrize("answer", [{"kind": "dance"}, "retry", ["retry"]])
@pytest.mark.parametrize("where", ["human", "escalate"])
def test_escalation_with_unreadable_answer(tmp_path, session_copy, answer, where):
    """The answer of a ``human`` record, or one inside an ``escalate`` record (version 1)."""
    path = session_copy("hardware-s1")
    lines = _lines(path)
    k = next(r["index"] for r in read_session(path).steps if r["event"]["kind"] == where)
    rec = json.loads(lines[k + 1])
    rec["event"]["answer"] = answer
    lines[k + 1] = json.dumps(rec).encode()
    data = _write_lines(path, lines)
    one_error_line(hecg("replay", path, "--check", cwd=tmp_path))
    one_error_line(hecg("replay", path, cwd=tmp_path))
    assert path.read_bytes() == data


@pytest.mark.parametrize("check", [False, True], ids=["replay", "check"])
def test_missing_and_empty_session(tmp_path, check):
    opts = ["--check"] if check else []
    line = one_error_line(hecg("replay", "absent.jsonl", *opts, cwd=tmp_path))
    assert "absent.jsonl" in line
    assert not (tmp_path / "absent.jsonl").exists()
    (tmp_path / "empty.jsonl").write_bytes(b"")
    line = one_error_line(hecg("replay", "empty.jsonl", *opts, cwd=tmp_path))
    assert "empty" in line
    assert (tmp_path / "empty.jsonl").read_bytes() == b""
    one_error_line(hecg("replay", ".", *opts, cwd=tmp_path))


@pytest.mark.parametrize("cut", ["mid-step", "mid-footer", "after-header"])
def test_truncated_session(tmp_path, session_copy, cut):
    path = session_copy("timeout-s1")
    full = path.read_bytes()
    lines = _lines(path)
    n_steps = len(read_session(path).steps)
    if cut == "mid-step":
        keep = 1 + n_steps // 2  # header and the first steps
    elif cut == "mid-footer":
        keep = len(lines) - 1
    else:
        keep = 1
    head = b"".join(ln + b"\n" for ln in lines[:keep])
    torn = lines[keep][: len(lines[keep]) // 2]
    data = head + torn
    assert data != full and not data.endswith(b"\n")
    path.write_bytes(data)
    complete = keep - 1

    s = read_session(path)
    assert s.torn and s.footer is None and len(s.steps) == complete

    proc = hecg("replay", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"{complete} steps; no footer" in proc.stdout
    assert "torn" in proc.stdout
    proc = hecg("replay", path, "--check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = PASSED.search(proc.stdout)
    assert m and int(m.group(1)) == complete, proc.stdout
    assert "torn" in proc.stdout
    assert path.read_bytes() == data


# -- the Python API -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["faults-s1", "timeout-s2", "hardware-s2"])
def test_check_session_and_replayer(recorded, name):
    path = recorded[name]
    data = path.read_bytes()
    s = read_session(path)
    assert check_session(path) == len(s.steps)

    r = SessionReplayer.open(path)
    events = list(r.events(check=True))
    assert [ev.index for ev in events] == [rec["index"] for rec in s.steps]
    assert [ev.state_hash for ev in events] == [rec["state_hash"] for rec in s.steps]
    assert [ev.kind for ev in events] == [rec["event"]["kind"] for rec in s.steps]
    assert r.executor.done
    assert r.executor.state == s.footer["status"]

    k = len(s.steps) // 3
    r2 = SessionReplayer.from_session(s)
    part = list(r2.events(check=True, upto=k))
    assert len(part) == k and not r2.executor.done
    assert [ev.state_hash for ev in part] == [ev.state_hash for ev in events[:k]]
    assert path.read_bytes() == data


def test_replayer_unchecked_does_not_raise_on_tampered_hash(session_copy):
    path = session_copy("faults-s2")
    lines = _lines(path)
    rec = json.loads(lines[3])
    rec["state_hash"] = "f" * len(rec["state_hash"])
    lines[3] = json.dumps(rec).encode()
    _write_lines(path, lines)
    n = len(read_session(path).steps)
    assert len(list(SessionReplayer.open(path).events(check=False))) == n
    with pytest.raises(ReplayMismatchError) as info:
        list(SessionReplayer.open(path).events(check=True))
    assert info.value.step == 2


def test_check_session_errors(tmp_path):
    with pytest.raises(SessionError):
        check_session(tmp_path / "absent.jsonl")
    (tmp_path / "bad.jsonl").write_text('{"type":"header"}\nnot json\n{}\n')
    with pytest.raises(SessionCorruptError):
        check_session(tmp_path / "bad.jsonl")


def _run_fork(path: Path, k: int, folder: Path) -> Path:
    ex, writer = fork(path, k, folder)
    assert writer.steps_written == k
    assert len(ex.events) == k
    list(run_answered(ex, AutoHuman()))      # escalations wait for resume: answer them
    writer.close({"status": ex.state})
    return writer.path


@pytest.mark.parametrize("name,where", [("faults-s1", "middle"), ("timeout-s1", "after-replan"),
                                        ("hardware-s1", "after-escalate"),
                                        ("timeout-s2", "start"), ("faults-s2", "end")])
def test_fork(tmp_path, recorded, name, where):
    path = recorded[name]
    data = path.read_bytes()
    parent = read_session(path)
    n = len(parent.steps)
    if where.startswith("after-"):
        k = _middle_step(path, where.removeprefix("after-"))
    else:
        k = {"middle": n // 2, "start": 0, "end": n}[where]
    child_path = _run_fork(path, k, tmp_path / "forks")
    assert child_path.parent == tmp_path / "forks"
    assert path.read_bytes() == data

    child = read_session(child_path)
    assert child.complete and not child.torn
    assert child.session_id and child.session_id != parent.session_id
    assert child.header["parent"] == {"session_id": parent.session_id, "path": str(path),
                                      "step": k}
    assert child.header["config"] == parent.header["config"]
    assert child.steps[:k] == parent.steps[:k]
    assert [r["index"] for r in child.steps] == list(range(len(child.steps)))
    assert check_session(child_path) == len(child.steps)

    proc = hecg("replay", child_path, "--check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    m = PASSED.search(proc.stdout)
    assert m and int(m.group(1)) == len(child.steps)
    assert path.read_bytes() == data


def test_fork_next_to_parent(tmp_path, recorded):
    src = tmp_path / "s" / "parent.jsonl"
    src.parent.mkdir()
    shutil.copyfile(recorded["timeout-s2"], src)
    data = src.read_bytes()
    child = _run_fork(src, 5, None)
    assert child.parent == src.parent and child != src
    assert read_session(child).header["parent"]["step"] == 5
    assert src.read_bytes() == data
    # a fork of a fork links to its own parent
    grandchild = _run_fork(child, 7, None)
    g = read_session(grandchild)
    assert g.header["parent"]["session_id"] == read_session(child).session_id
    assert g.steps[:7] == read_session(child).steps[:7]
    assert g.steps[:5] == read_session(src).steps[:5]
    assert check_session(grandchild) == len(g.steps)
    assert src.read_bytes() == data


@pytest.mark.parametrize("step", [-1, "too-many"])
def test_fork_out_of_range(tmp_path, recorded, step):
    path = recorded["faults-s1"]
    data = path.read_bytes()
    k = len(read_session(path).steps) + 1 if step == "too-many" else step
    with pytest.raises(ConfigError):
        fork(path, k, tmp_path / "forks")
    assert not (tmp_path / "forks").exists() or not any((tmp_path / "forks").iterdir())
    assert path.read_bytes() == data


def test_replay_serves_the_logged_retrievals(tmp_path):
    """A session recorded with CCGR replays from its log alone, whatever the experience file
    holds afterwards."""
    from hecg.ccgr import ExperienceGraph
    from hecg.episodes.episode import EpisodeConfig, run_episode, start_episode
    from hecg.research.replay import check_session

    xp = tmp_path / "xp.json"
    xg = ExperienceGraph()
    for seed in (2, 3):
        ep = start_episode(EpisodeConfig("27_2", "full", seed, faults={"timeout": 0.4}),
                           record=False)
        ep.run()
        xg.add_executor(ep.executor)
    xg.save(xp)
    cfg = EpisodeConfig("27_2", "full", 4, faults={"timeout": 0.4}, retrieval="ccgr",
                        experience=str(xp))
    res = run_episode(cfg, session_dir=tmp_path / "s")
    xp.unlink()  # the experience is gone: replay must not need it
    assert check_session(res.session) == len(read_session(res.session).steps)


def test_example_session_replays():
    from pathlib import Path

    from hecg.research.replay import check_session

    path = Path(__file__).resolve().parents[2] / "sessions/examples/27_2-full-s3-faults0.3.jsonl"
    assert check_session(path) == 18


# -- version 1: sessions recorded before an answer was always its own record ----------------
V1 = Path(__file__).resolve().parent / "data" / "sessions-v1"
V1_SESSIONS = ["v1-batch-folded", "v1-answered-mixed", "v1-answered-budget"]


@pytest.mark.parametrize("name", V1_SESSIONS)
def test_version_1_sessions_replay_as_they_were_logged(tmp_path, name):
    """A batch run's answer inside its escalate record (folded), a person's answers as
    their own records counted against the step budget (the last one runs into it)."""
    path = V1 / f"{name}.jsonl"
    data = path.read_bytes()
    s = read_session(path)
    assert s.header["version"] == 1
    proc = hecg("replay", path, "--check", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert int(PASSED.search(proc.stdout).group(1)) == len(s.steps)
    replayed = list(SessionReplayer.open(path).events(check=True))
    keys = ("index", "kind", "node", "answer", "next_node", "state", "chosen_by", "note")
    assert [{k: ev.to_json()[k] for k in keys} for ev in replayed] == \
        [{k: r["event"][k] for k in keys} for r in s.steps]
    assert path.read_bytes() == data


def test_version_1_shapes_are_what_the_fixtures_hold():
    folded = [r["event"] for r in read_session(V1 / "v1-batch-folded.jsonl").steps]
    assert any(e["kind"] == "escalate" and e["answer"] for e in folded)
    assert not any(e["kind"] == "human" for e in folded)
    budget = [r["event"] for r in read_session(V1 / "v1-answered-budget.jsonl").steps]
    assert budget[-1]["kind"] == "budget" and any(e["kind"] == "human" for e in budget)


@pytest.mark.parametrize("name,where", [("v1-batch-folded", "after-escalate"),
                                        ("v1-answered-budget", "middle")])
def test_fork_of_a_version_1_session(tmp_path, name, where):
    path = tmp_path / f"{name}.jsonl"
    shutil.copyfile(V1 / f"{name}.jsonl", path)
    n = len(read_session(path).steps)
    k = _middle_step(path, "escalate") if where == "after-escalate" else n // 2
    child_path = _run_fork(path, k, tmp_path / "forks")
    child = read_session(child_path)
    assert child.header["version"] == 2 and child.header["parent"]["step"] == k
    assert child.header["answers_in_budget"] == k     # the copied steps keep version 1's rule
    assert child.steps[:k] == read_session(path).steps[:k]
    assert check_session(child_path) == len(child.steps)
    # the steps after the fork are written the new way: every answer its own record
    later = [r["event"] for r in child.steps[k:]]
    assert not any(e["kind"] == "escalate" and e["answer"] for e in later)


# -- the logged decision fields -------------------------------------------------------------
EXAMPLE = Path(__file__).resolve().parents[2] / "sessions/examples/27_2-full-s3-faults0.3.jsonl"


def _edit_step_12(ev: dict, what: str) -> None:
    """Edit the example's step 12 (a Timeout at n11, e 1.0, retried)."""
    if what in ("e", "e-and-type"):
        ev["e"] = 0.0
    if what in ("type", "e-and-type"):
        ev["report"]["type"] = "SensorFailure"
    if what == "p":
        next(s for s in ev["scores"] if s["key"] == ev["chosen"])["p"] = 0.25
    if what == "chosen":
        ev["chosen"] = next(s["key"] for s in ev["scores"] if s["key"] != ev["chosen"])


@pytest.mark.parametrize("what,field", [
    ("e-and-type", "logged field e "), ("e", "logged field e "),
    ("type", "logged field report.type "), ("p", "logged field scores[n11>n11:corr/retry].p "),
    ("chosen", "logged field chosen ")])
def test_check_names_the_first_edited_decision_field(tmp_path, what, field):
    path = tmp_path / EXAMPLE.name
    lines = EXAMPLE.read_bytes().splitlines()
    rec = json.loads(lines[13])
    assert rec["index"] == 12 and rec["event"]["report"]["type"] == "Timeout"
    assert rec["event"]["e"] == 1.0 and rec["event"]["chosen"] == "n11>n11:corr/retry"
    _edit_step_12(rec["event"], what)
    lines[13] = json.dumps(rec, sort_keys=True, separators=(",", ":")).encode()
    data = _write_lines(path, lines)
    line = one_error_line(hecg("replay", path, "--check", "-q", cwd=tmp_path))
    assert f"{field}mismatch at step 12" in line, line
    with pytest.raises(ReplayMismatchError) as info:
        check_session(path)
    assert info.value.step == 12
    assert path.read_bytes() == data


def test_a_number_within_the_tolerance_passes(tmp_path):
    from hecg.research.decision_check import REL_TOL

    path = tmp_path / EXAMPLE.name
    lines = EXAMPLE.read_bytes().splitlines()
    rec = json.loads(lines[13])
    chosen = next(s for s in rec["event"]["scores"] if s["key"] == rec["event"]["chosen"])
    chosen["p"] *= 1 + REL_TOL / 10
    lines[13] = json.dumps(rec, sort_keys=True, separators=(",", ":")).encode()
    _write_lines(path, lines)
    assert check_session(path) == 18
