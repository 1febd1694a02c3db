"""SIGKILL in the middle of a live session: the session replays to the last completed step."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg, hecg_env


def test_sigkill_mid_run_leaves_a_session_that_replays(tmp_path):
    child = Path(__file__).with_name("tui_child.py")
    p = subprocess.Popen([sys.executable, str(child), str(tmp_path)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=hecg_env(), cwd=tmp_path)
    seen, session = [], None
    try:
        for line in p.stdout:
            if line.startswith("SESSION "):
                session = Path(line.split(" ", 1)[1].strip())
            if line.startswith("STEP "):
                seen.append(int(line.split()[1]))
                if len(seen) == 6:
                    break
        else:
            raise AssertionError(f"the child stopped: {p.stderr.read()[-2000:]}")
        os.kill(p.pid, signal.SIGKILL)
    finally:
        p.kill()
        p.wait(timeout=30)
    assert p.returncode == -signal.SIGKILL
    session = session if session.is_absolute() else tmp_path / session
    s = read_session(session)
    assert s.footer is None                          # killed: no footer
    assert len(s.steps) >= len(seen) and [r["index"] for r in s.steps[:6]] == seen
    r = hecg("replay", session, "--check", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert f"{len(s.steps)} steps, every decision and state hash matches" in r.stdout
