import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

import hecg
from hecg.core.environment import Action
from hecg.error_types import ErrorType
from hecg.exceptions import ConfigError, SessionCorruptError, SessionError
from hecg.records.session import (
    FORMAT,
    VERSION,
    Session,
    SessionWriter,
    append_only_copy,
    decode_float,
    new_session_path,
    read_session,
    to_jsonable,
)

REPO = Path(__file__).resolve().parents[2]


def _write(path, n_steps=3, footer=True, **header):
    w = SessionWriter(path, {"task_id": "t1", "variant": "hecg", "seed": 0, **header})
    for i in range(n_steps):
        w.write_step({"step": i, "action": f"[WALK] <kitchen> ({i})"})
    if footer:
        w.close({"status": "done"})
    return w


# -- writing and reading ------------------------------------------------------------------------


def test_round_trip(tmp_path):
    path = tmp_path / "a" / "b" / "s.jsonl"  # parent folders are created
    with SessionWriter(path, {"task_id": "t1", "seed": 4}) as w:
        assert w.path == path
        assert w.write_step({"step": 0, "error": 0.5}) == 0
        w.write("plan", {"nodes": 3})
        assert w.write_step({"step": 1, "error": 1.0}) == 1
        assert w.steps_written == 2
        w.close({"status": "done"})
    s = read_session(path)
    assert isinstance(s, Session)
    assert s.header["type"] == "header"
    assert s.header["format"] == FORMAT and s.header["version"] == VERSION
    assert s.header["hecg_version"] == hecg.__version__
    assert s.session_id == w.session_id and len(w.session_id) == 32
    assert datetime.fromisoformat(s.header["created"]).tzinfo is not None
    assert s.header["task_id"] == "t1" and s.header["seed"] == 4
    assert [st["step"] for st in s.steps] == [0, 1]
    assert all(st["type"] == "step" for st in s.steps)
    assert [r["type"] for r in s.records] == ["step", "plan", "step", "footer"]
    assert s.footer["status"] == "done" and s.footer["steps"] == 2
    assert s.complete and not s.torn


def test_lines_are_canonical_json(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=1)
    raw = path.read_text(encoding="utf-8")
    assert raw.endswith("\n")
    for line in raw.splitlines():
        obj = json.loads(line)
        assert line == json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def test_caller_cannot_override_reserved_header_keys(tmp_path):
    path = tmp_path / "s.jsonl"
    w = SessionWriter(path, {"format": "other", "version": 99, "session_id": "x", "type": "y"})
    w.close()
    s = read_session(path)
    assert s.header["format"] == FORMAT and s.header["version"] == VERSION
    assert s.session_id == w.session_id != "x"


def test_refuses_to_overwrite(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path)
    before = path.read_bytes()
    with pytest.raises(SessionError, match="exists"):
        SessionWriter(path, {})
    assert path.read_bytes() == before


def test_context_manager_aborted_footer(tmp_path):
    path = tmp_path / "s.jsonl"
    with pytest.raises(RuntimeError):
        with SessionWriter(path, {}) as w:
            w.write_step({"step": 0})
            raise RuntimeError("boom")
    s = read_session(path)
    assert s.footer["status"] == "aborted"
    assert "boom" in s.footer["error"]
    assert len(s.steps) == 1


def test_context_manager_keeps_explicit_footer(tmp_path):
    path = tmp_path / "s.jsonl"
    with SessionWriter(path, {}) as w:
        w.close({"status": "done"})
        w.close({"status": "again"})  # no-op
    s = read_session(path)
    assert [r["type"] for r in s.records] == ["footer"]
    assert s.footer["status"] == "done"


def test_context_manager_closes_normally(tmp_path):
    path = tmp_path / "s.jsonl"
    with SessionWriter(path, {}) as w:
        w.write_step({"step": 0})
    assert w.closed
    assert read_session(path).complete


def test_write_after_close_and_bad_kinds(tmp_path):
    w = SessionWriter(tmp_path / "s.jsonl", {})
    with pytest.raises(ValueError):
        w.write("footer", {})
    with pytest.raises(ValueError):
        w.write("header", {})
    with pytest.raises(ValueError):
        w.write_step({"type": "plan"})
    w.write("step", {"step": 0})
    assert w.steps_written == 1
    w.close()
    with pytest.raises(SessionError, match="closed"):
        w.write_step({"step": 1})


@dataclass
class Plain:
    a: int
    b: tuple


def test_value_conversion(tmp_path):
    path = tmp_path / "s.jsonl"
    with SessionWriter(path, {"err": ErrorType.TIMEOUT}) as w:
        w.write_step({
            "np_int": np.int64(3), "np_float": np.float32(0.5), "np_bool": np.bool_(True),
            "arr": np.array([1.0, np.inf]), "tup": (1, (2, 3)), "set": {3, 1},
            "enum": ErrorType.SENSOR_FAILURE, "action": Action("WALK", (("kitchen", 11),)),
            "plain": Plain(1, (2,)), "path": Path("a/b"),
            "inf": math.inf, "ninf": -math.inf, "nan": math.nan, "np_nan": np.float64("nan"),
            "keys": {ErrorType.TIMEOUT: 1, 2: "two"},
        })
    s = read_session(path)
    st = s.steps[0]
    assert s.header["err"] == "Timeout"
    assert st["np_int"] == 3 and st["np_float"] == 0.5 and st["np_bool"] is True
    assert st["arr"] == [1.0, "inf"]
    assert st["tup"] == [1, [2, 3]] and st["set"] == [1, 3]
    assert st["enum"] == "SensorFailure"
    assert st["action"] == {"name": "WALK", "args": [["kitchen", 11]]}
    assert st["plain"] == {"a": 1, "b": [2]}
    assert st["path"] == "a/b"
    assert (st["inf"], st["ninf"], st["nan"], st["np_nan"]) == ("inf", "-inf", "nan", "nan")
    assert st["keys"] == {"Timeout": 1, "2": "two"}
    assert decode_float(st["inf"]) == math.inf
    assert decode_float(st["ninf"]) == -math.inf
    assert math.isnan(decode_float(st["nan"]))


def test_unserialisable_value_raises_before_writing(tmp_path):
    path = tmp_path / "s.jsonl"
    with pytest.raises(TypeError):
        SessionWriter(path, {"obj": object()})
    assert not path.exists()
    w = SessionWriter(path, {})
    with pytest.raises(TypeError):
        w.write_step({"obj": object()})
    with pytest.raises(TypeError):
        w.write_step({"k": {(1, 2): 3}})
    w.close()
    s = read_session(path)
    assert s.steps == [] and s.complete


def test_decode_float():
    assert decode_float(1) == 1.0 and isinstance(decode_float(1), float)
    assert decode_float(None) is None
    for bad in ("x", True, [1]):
        with pytest.raises(ValueError):
            decode_float(bad)


def test_to_jsonable_plain_values_unchanged():
    v = {"a": [1, 2.5, "s", None, True], "b": {"c": {}}}
    assert to_jsonable(v) == v


# -- damaged files -----------------------------------------------------------------------------


def test_torn_last_line_is_dropped(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=3, footer=False)
    data = path.read_bytes()
    last_start = data.rstrip(b"\n").rfind(b"\n") + 1
    path.write_bytes(data[: last_start + 7])  # cut the third step mid-line
    s = read_session(path)
    assert s.torn and not s.complete
    assert [st["step"] for st in s.steps] == [0, 1]


def test_last_line_without_newline_is_dropped_even_if_valid(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=2, footer=False)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    s = read_session(path)
    assert s.torn and [st["step"] for st in s.steps] == [0]


def test_invalid_last_line_with_newline_is_dropped(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=2, footer=False)
    with open(path, "ab") as f:
        f.write(b"\x00\x00\x00\n")
    s = read_session(path)
    assert s.torn and len(s.steps) == 2


def test_corrupt_middle_line_names_file_and_line(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=4)
    lines = path.read_bytes().split(b"\n")
    lines[2] = lines[2][:10]  # line 3 = the second step
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(SessionCorruptError) as e:
        read_session(path)
    msg = str(e.value)
    assert str(path) in msg and "line 3" in msg and "\n" not in msg


def test_non_utf8_middle_line(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=2)
    lines = path.read_bytes().split(b"\n")
    lines[1] = b'{"type":"step","x":"\xff"}'
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(SessionCorruptError, match="line 2"):
        read_session(path)


def test_record_without_type_is_corrupt(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=2)
    lines = path.read_bytes().split(b"\n")
    lines[1] = b"[1, 2]"
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(SessionCorruptError, match="line 2"):
        read_session(path)


def test_missing_header(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text('{"type":"step","step":0}\n{"type":"step","step":1}\n')
    with pytest.raises(SessionCorruptError, match="line 1"):
        read_session(path)


def test_torn_header(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text('{"type":"hea')
    with pytest.raises(SessionCorruptError, match="header"):
        read_session(path)


def test_wrong_format(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text('{"type":"header","format":"other-log","version":1}\n')
    with pytest.raises(SessionCorruptError, match="not a hecg session"):
        read_session(path)


@pytest.mark.parametrize("version", [0, "1", None, True])
def test_invalid_version(tmp_path, version):
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps({"type": "header", "format": FORMAT, "version": version}) + "\n")
    with pytest.raises(SessionCorruptError, match="version"):
        read_session(path)


def test_newer_version_refused(tmp_path):
    path = tmp_path / "s.jsonl"
    path.write_text(json.dumps({"type": "header", "format": FORMAT, "version": VERSION + 1,
                                "hecg_version": "9.9"}) + "\n")
    with pytest.raises(SessionError, match="written by a newer hecg") as e:
        read_session(path)
    assert not isinstance(e.value, SessionCorruptError)


def test_missing_and_empty_file(tmp_path):
    with pytest.raises(SessionError, match="no such"):
        read_session(tmp_path / "nope.jsonl")
    empty = tmp_path / "empty.jsonl"
    empty.write_bytes(b"")
    with pytest.raises(SessionError, match="empty") as e:
        read_session(empty)
    assert not isinstance(e.value, SessionCorruptError)


def test_record_after_footer_and_second_header(tmp_path):
    path = tmp_path / "s.jsonl"
    _write(path, n_steps=1)
    with open(path, "a") as f:
        f.write('{"type":"step","step":1}\n{"type":"step","step":2}\n')
    with pytest.raises(SessionCorruptError, match="after the footer"):
        read_session(path)
    path2 = tmp_path / "s2.jsonl"
    _write(path2, n_steps=1, footer=False)
    header = path2.read_text().splitlines()[0]
    with open(path2, "a") as f:
        f.write(header + "\n" + '{"type":"step","step":1}\n')
    with pytest.raises(SessionCorruptError, match="line 3: second header"):
        read_session(path2)


# -- kill -9 -----------------------------------------------------------------------------------

CHILD = textwrap.dedent("""
    import sys
    from hecg.records.session import SessionWriter
    w = SessionWriter(sys.argv[1], {"task_id": "kill"})
    i = 0
    while True:
        w.write_step({"step": i, "payload": "x" * 2000})
        i += 1
""")


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def test_kill_9_loses_no_completed_step(tmp_path):
    path = tmp_path / "killed.jsonl"
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if path.exists() and path.read_bytes().count(b"\n") >= 30:
                break
            if child.poll() is not None:
                pytest.fail("writer exited early: " + child.stderr.read().decode())
            time.sleep(0.01)
        else:
            pytest.fail("writer too slow")
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        child.stderr.close()
    assert child.returncode == -signal.SIGKILL
    on_disk_lines = path.read_bytes().count(b"\n")
    s = read_session(path)
    assert not s.complete
    n = len(s.steps)
    assert n >= 29
    assert n == on_disk_lines - 1  # every completed line is a step, none lost
    assert [st["step"] for st in s.steps] == list(range(n))


# -- paths -------------------------------------------------------------------------------------


def test_new_session_path(tmp_path):
    t = datetime(2025, 3, 4, 5, 6, 7, tzinfo=UTC)
    p = new_session_path(tmp_path, "vh/27", "hecg full", 2, now=t)
    assert p == tmp_path / "20250304-050607-vh_27-hecg_full-s2.jsonl"
    assert not tmp_path.joinpath(p.name).exists()
    p.write_text("")
    p2 = new_session_path(tmp_path, "vh/27", "hecg full", 2, now=t)
    assert p2.name == "20250304-050607-vh_27-hecg_full-s2-2.jsonl"
    p2.write_text("")
    assert new_session_path(tmp_path, "vh/27", "hecg full", 2, now=t).name.endswith("-s2-3.jsonl")


def test_new_session_path_default_folder():
    p = new_session_path(None, "t", "v", 0)
    assert p.parent == Path("sessions")
    assert p.name.endswith("-t-v-s0.jsonl")


# -- fork --------------------------------------------------------------------------------------


def test_fork_copy(tmp_path):
    src_path = tmp_path / "parent.jsonl"
    with SessionWriter(src_path, {"task_id": "t1", "seed": 5}) as w:
        w.write("plan", {"nodes": 2})
        w.write_step({"step": 0})
        w.write_step({"step": 1})
        w.write("replan", {"why": "fault"})
        w.write_step({"step": 2})
        w.write_step({"step": 3})
    before = src_path.read_bytes()
    parent = read_session(src_path)
    dst = tmp_path / "forks" / "child.jsonl"
    link = {"session_id": parent.session_id, "path": str(src_path), "step": 2}
    fw = append_only_copy(parent, dst, 2, {"parent": link, "note": "fork"})
    assert fw.steps_written == 2 and not fw.closed
    assert fw.write_step({"step": 2, "new": True}) == 2
    fw.close({"status": "done"})
    assert src_path.read_bytes() == before

    child = read_session(dst)
    assert child.header["parent"] == link
    assert child.header["note"] == "fork" and child.header["task_id"] == "t1"
    assert child.session_id != parent.session_id
    assert child.header["created"] >= parent.header["created"]
    assert [r["type"] for r in child.records] == ["plan", "step", "step", "replan", "step",
                                                  "footer"]
    assert child.steps[:2] == parent.steps[:2]
    assert child.steps[2]["new"] is True


def test_fork_from_path_edges(tmp_path):
    src_path = tmp_path / "parent.jsonl"
    _write(src_path, n_steps=3)
    before = src_path.read_bytes()
    fw = append_only_copy(src_path, tmp_path / "c0.jsonl", 0, {})
    fw.close()
    assert read_session(tmp_path / "c0.jsonl").steps == []
    fw = append_only_copy(src_path, tmp_path / "c3.jsonl", 3, {})
    fw.close()
    assert len(read_session(tmp_path / "c3.jsonl").steps) == 3
    for bad in (-1, 4):
        with pytest.raises(ConfigError, match="cannot fork"):
            append_only_copy(src_path, tmp_path / f"bad{bad}.jsonl", bad, {})
    with pytest.raises(SessionError, match="exists"):
        append_only_copy(src_path, src_path, 1, {})
    assert src_path.read_bytes() == before
