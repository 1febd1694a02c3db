"""``hecg`` says what it does: a missing input is an error line, a setting that changes
nothing is said once, and what a run reports matches what it did."""

from __future__ import annotations

from pathlib import Path

from tests.hecg.cli_helpers import hecg, one_error_line

TASK = "27_2"
REPO = Path(__file__).resolve().parents[2]
EXPERIENCE = REPO / "sessions" / "examples" / "experience.json"


# -- retrieval and its experience -----------------------------------------------------------
def test_a_missing_experience_file_is_an_error(tmp_path):
    err = one_error_line(hecg("run", "--task", TASK, "--retrieval", "ccgr",
                              "--experience", "nofile.json", "-q", cwd=tmp_path))
    assert "--experience nofile.json does not exist" in err
    assert not (tmp_path / "sessions").exists()
    err = one_error_line(hecg("bench", "--limit", "1", "--seeds", "0", "--retrieval",
                              "flat", "--experience", "nofile.json", "--no-sessions",
                              cwd=tmp_path))
    assert "--experience nofile.json does not exist" in err


def test_retrieval_without_experience_says_so_once(tmp_path):
    proc = hecg("run", "--task", TASK, "--retrieval", "ccgr", "-q", "--no-session",
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("there is no experience to retrieve from") == 1
    proc = hecg("run", "--task", TASK, "--retrieval", "ccgr", "--experience", EXPERIENCE, "-q",
                "--no-session", cwd=tmp_path)
    assert proc.returncode == 0 and "experience" not in proc.stderr, proc.stderr
