"""The L4 prompt of a real ``hecg run`` on a pseudo-terminal: a bad answer is asked again,
and the prompt lists the possible answers and the failed node's edge keys."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import termios
import time

from tests.hecg.cli_helpers import hecg_command, hecg_env

#: an episode whose step 3 is a hardware fault at n3 (an L4 escalation)
ESCALATING = ["run", "--task", "27_2", "--seed", "0", "--hardware-rate", "0.2"]


def _run_on_terminal(args: list[str], answers: list[str], cwd, then: str = "retry",
                     timeout: float = 90) -> tuple[int, str]:
    """Run ``hecg ARGS`` with a pseudo-terminal as stdin, stdout and stderr; type each
    answer when the prompt shows for it, and ``then`` at every later prompt."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 50, 250, 0, 0))
    proc = subprocess.Popen([*hecg_command(), *args], stdin=slave, stdout=slave, stderr=slave,
                            cwd=cwd, env=hecg_env(), close_fds=True)
    os.close(slave)
    buf, sent, start = b"", 0, time.monotonic()
    try:
        while time.monotonic() - start < timeout:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    data = os.read(master, 65536)
                except OSError:      # the child closed the terminal
                    break
                if not data:
                    break
                buf += data
                if buf.count(b"answer (") > sent:
                    os.write(master, (answers[sent] if sent < len(answers) else then).encode()
                             + b"\n")
                    sent += 1
            elif proc.poll() is not None:
                break
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)
        os.close(master)
    return proc.returncode, buf.decode(errors="replace")


def _session_end(folder) -> dict:
    (path,) = folder.glob("*.jsonl")
    return json.loads(path.read_text().splitlines()[-1])


def test_a_mistyped_edge_is_asked_again(tmp_path):
    rc, text = _run_on_terminal([*ESCALATING, "--sessions", str(tmp_path / "s")],
                                ["alternative foo", "alternative", "retyr",
                                 "alternative n3>n4:main"], tmp_path)
    assert "Traceback" not in text
    assert "hecg: error" not in text
    # the prompt says what may be answered, and the edges an alternative may take
    assert "answer (retry | skip | alternative EDGE_KEY | replan [HINT] | abort)" in text
    assert "edge n3>n4:main: main/- -> n4" in text
    assert "'foo' is not an outgoing edge of 'n3'; the edge keys: n3>n4:main" in text
    assert "'retyr' is not possible here" in text
    assert "'alternative' needs the key of the edge to take" in text
    assert "human: alternative" in text       # the fourth answer was carried out
    assert text.count("asked again") == 3
    end = _session_end(tmp_path / "s")
    assert end.get("status") != "aborted"
    assert end["result"]["end_reason"] != "aborted"
    assert rc in (0, 1)
