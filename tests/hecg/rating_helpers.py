"""Recorded sessions and campaigns for the rating tests: real episodes in a realistic world."""

from __future__ import annotations

from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode

REPO = Path(__file__).resolve().parents[2]
CAUTIOUS = REPO / "sessions" / "examples" / "raters" / "cautious.toml"
EXAMPLE_CAMPAIGN = REPO / "sessions" / "examples" / "campaign"
METHODS = ("full", "no_value", "no_risk")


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
