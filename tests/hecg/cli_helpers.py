"""Running the real ``hecg`` command in a subprocess, for the CLI, replay and crash tests."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def hecg_command() -> list[str]:
    """The installed ``hecg`` script beside this Python, else on PATH, else ``python -c``."""
    exe = Path(sys.executable).with_name("hecg")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("hecg")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from hecg.cli.main import main; sys.exit(main())"]


def hecg_env() -> dict[str, str]:
    """The environment with this checkout first on PYTHONPATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def hecg(*args, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``hecg ARGS`` in ``cwd`` with no stdin; capture its output."""
    return subprocess.run([*hecg_command(), *map(str, args)], cwd=cwd, env=hecg_env(),
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    """The single error line of a failed command (asserting there is exactly one)."""
    assert proc.returncode != 0, f"expected a failure, got exit 0:\n{proc.stdout}"
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one error line, got {len(lines)}:\n{proc.stderr}"
    assert lines[0].startswith("hecg: error:"), lines[0]
    return lines[0]
