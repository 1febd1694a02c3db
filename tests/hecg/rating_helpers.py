"""Recorded sessions and campaigns for the rating tests: real episodes in a realistic world."""

from __future__ import annotations

import re
from pathlib import Path

from hecg.core.policy import VARIANTS
from hecg.episodes.episode import EpisodeConfig, run_episode

REPO = Path(__file__).resolve().parents[2]
CAUTIOUS = REPO / "sessions" / "examples" / "raters" / "cautious.toml"
EXAMPLE_CAMPAIGN = REPO / "sessions" / "examples" / "campaign"
METHODS = ("full", "no_value", "no_risk")

#: what would tell a rater the method: its name, a probability, a logit, a score
LEAK = re.compile(r"\b(" + "|".join(VARIANTS) + r"|method|variant|probab\w*|logit\w*|"
                  r"scores?|phi|p\s*=)\b|\b[QCR]\s*=|\b0\.\d+\b|\b1\.0+\b", re.IGNORECASE)


def leaks(text: str) -> list[str]:
    """Every match of :data:`LEAK` in ``text`` (none: nothing tells the method apart)."""
    return [m.group(0) for m in LEAK.finditer(text)]


def record_sessions(folder: Path, tasks=("27_2", "11_1"), seeds=(1, 2),
                    methods=METHODS) -> Path:
    """Sessions of every task, seed and method (realistic world, faults 0.3, hardware 0.05)."""
    for t in tasks:
        for s in seeds:
            for v in methods:
                run_episode(EpisodeConfig(t, seed=s, variant=v, fault_rate=0.3,
                                          hardware_rate=0.05, world="realistic"),
                            session_dir=folder)
    return folder


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``hecg ARGV`` in this process: exit status, stdout, stderr."""
    import contextlib
    import io

    from hecg.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()
