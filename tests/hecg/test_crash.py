"""``kill -9`` in the middle of ``hecg run`` and ``hecg bench``: nothing recorded is lost.

After the kill every session file written so far must load, hold its completed steps
numbered 0, 1, 2... and replay with ``--check`` (the whole episode when it has a footer, the
steps that are there when it has none).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from hecg.core.events import StepEvent
from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg, hecg_command
from tests.hecg.cli_helpers import hecg_env as _env

PASSED = re.compile(r"replay check passed: (\d+) steps")








def step_lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b'"type":"step"}\n')
    except OSError:
        return 0


def kill_when(args: list[str], cwd: Path, ready, deadline_s: float = 60) -> int:
    """Start ``hecg ARGS`` in its own process group; SIGKILL the group once ``ready()``."""
    proc = subprocess.Popen([*hecg_command(), *args], cwd=cwd, env=_env(),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        t0 = time.monotonic()
        while not ready():
            if proc.poll() is not None:
                pytest.fail(f"hecg {' '.join(args)} ended (exit {proc.returncode}) before the kill")
            if time.monotonic() - t0 > deadline_s:
                pytest.fail("the kill condition never came")
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def check_survivor(path: Path, cwd: Path) -> int:
    """Every completed step of a killed session is there, readable, and replays."""
    s = read_session(path)
    assert s.header["type"] == "header" and s.header.get("plan_graph")
    assert [r.get("index") for r in s.steps] == list(range(len(s.steps))), path
    for rec in s.steps:
        assert rec["state_hash"]
        ev = StepEvent.from_json(rec["event"])
        assert ev.index == rec["index"]
    if s.footer is not None:
        assert s.footer["steps"] == len(s.steps)
    else:
        # what is on disk ends exactly at a step (or a torn piece of the next line)
        data = path.read_bytes()
        assert s.torn == (not data.endswith(b"\n"))
    proc = hecg("replay", path, "--check", "-q", cwd=cwd)
    assert proc.returncode == 0, f"{path}: {proc.stderr}"
    assert "Traceback" not in proc.stderr
    m = PASSED.search(proc.stdout)
    assert m and int(m.group(1)) == len(s.steps), proc.stdout
    return len(s.steps)


@pytest.mark.parametrize("after", [3, 40])
def test_kill_run(tmp_path, after):
    folder = tmp_path / "sessions"

    def ready() -> bool:
        return any(step_lines(p) >= after for p in folder.glob("*.jsonl"))

    rc = kill_when(["run", "--task", "826_1", "--fault-rate", "0.5", "--seed", "1"],
                   tmp_path, ready)
    assert rc == -signal.SIGKILL
    (path,) = folder.glob("*.jsonl")  # the default sessions/ folder, under the cwd
    before = path.read_bytes()
    s = read_session(path)
    assert s.footer is None, "the run ended before the kill"
    assert len(s.steps) >= after
    assert check_survivor(path, tmp_path) == len(s.steps)
    proc = hecg("replay", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"{len(s.steps)} steps; no footer" in proc.stdout
    assert path.read_bytes() == before


def test_kill_run_with_timeouts(tmp_path):
    """A run with many replans, killed as soon as it has 3 steps after its first replan."""
    folder = tmp_path / "sessions"

    def ready() -> bool:
        for p in folder.glob("*.jsonl"):
            data = p.read_bytes()
            i = data.find(b'"kind":"replan"', data.find(b"\n") + 1)  # past the header
            if i >= 0 and data[i:].count(b'"type":"step"}\n') >= 4:
                return True
        return False

    rc = kill_when(["run", "--task", "826_1", "--faults", "timeout=0.5", "--seed", "2", "-q",
                    "--sessions", "sessions"], tmp_path, ready)
    assert rc == -signal.SIGKILL
    (path,) = folder.glob("*.jsonl")
    s = read_session(path)
    assert any(r["event"]["kind"] == "replan" for r in s.steps)
    check_survivor(path, tmp_path)


@pytest.mark.parametrize("workers", [1, 2])
def test_kill_bench(tmp_path, workers):
    folder = tmp_path / "sessions" / "bench"

    def ready() -> bool:
        return len(list(folder.glob("*.jsonl"))) >= 5

    rc = kill_when(["bench", "--limit", "40", "--variants", "flat,full", "--seeds", "1-3",
                    "--fault-rate", "0.3", "--workers", str(workers), "--sessions",
                    "sessions/bench", "--json", "b.json"], tmp_path, ready)
    assert rc == -signal.SIGKILL
    assert not (tmp_path / "b.json").exists()
    files = sorted(folder.glob("*.jsonl"))
    assert len(files) >= 5
    complete = 0
    for path in files:
        before = path.read_bytes()
        check_survivor(path, tmp_path)
        complete += read_session(path).complete
        assert path.read_bytes() == before
    assert complete >= 1
