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
    return [sys.executable, "-c", "import sys; from hecg.cli import main; sys.exit(main())"]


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
