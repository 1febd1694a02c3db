"""``kill -9`` in the middle of ``hecg bench --results``, then ``--resume``: the final rows
equal those of an uninterrupted run (order aside, timings aside)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from hecg.records.results import comparable, read_results
from tests.hecg.cli_helpers import hecg, hecg_command, hecg_env

TASKS = "27_2\n3_1\n11_1\n7_1\n"
SWEEP = ["bench", "--tasks", "tasks.txt", "--variants", "flat,no_value,full", "--seeds", "0-14",
         "--fault-rates", "0.2,0.5", "--no-sessions", "--no-tables"]
N = 4 * 3 * 15 * 2


def rows_of(path: Path) -> dict[str, dict]:
    return {k: comparable(v) for k, v in read_results(path).rows.items()}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> dict[str, dict]:
    root = tmp_path_factory.mktemp("whole")
    (root / "tasks.txt").write_text(TASKS)
    whole = hecg(*SWEEP, "--workers", "2", "--results", "whole.jsonl", cwd=root, timeout=300)
    assert whole.returncode == 0, whole.stderr
    rows = rows_of(root / "whole.jsonl")
    assert len(rows) == N
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_killed_sweep_resumes_to_the_uninterrupted_rows(tmp_path, workers, uninterrupted):
    (tmp_path / "tasks.txt").write_text(TASKS)
    results = tmp_path / "killed.jsonl"
    proc = subprocess.Popen([*hecg_command(), *SWEEP, "--workers", str(workers),
                             "--results", results.name], cwd=tmp_path, env=hecg_env(),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and results.read_bytes().count(b"\n") > 40:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)     # the pool's workers too
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    partial = read_results(results)
    assert 40 <= len(partial.rows) < N
    before = results.read_bytes()[:partial.good_size]

    resumed = hecg(*SWEEP, "--workers", str(workers), "--results", results.name, "--resume",
                   cwd=tmp_path, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resumed: {len(partial.rows)} of {N} episodes" in resumed.stdout
    assert results.read_bytes().startswith(before)          # nothing recorded was lost
    assert rows_of(results) == uninterrupted
    assert results.read_bytes().count(b"\n") == N + 1        # header + one row per episode
