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


# -- one definition of a step ---------------------------------------------------------------
def test_the_run_the_session_and_the_listing_count_the_same_steps(tmp_path):
    """An escalation answered (a human record): the run's ``#k`` lines, its summary, the
    session's footer and ``hecg sessions`` all count every logged event."""
    import json

    proc = hecg("run", "--task", TASK, "--seed", "1", "--hardware-rate", "0.15",
                "--sessions", "s", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    numbered = [ln for ln in proc.stdout.splitlines() if ln.startswith("#")]
    n = int(numbered[-1].split()[0][1:]) + 1
    assert len(numbered) == n
    assert f" {n} steps, " in proc.stdout
    (path,) = (tmp_path / "s").glob("*.jsonl")
    records = [json.loads(ln) for ln in path.read_text().splitlines()]
    kinds = [r["event"]["kind"] for r in records if r.get("type") == "step"]
    assert "human" in kinds and len(kinds) == n
    assert records[-1]["steps"] == n and records[-1]["result"]["steps"] == n
    listed = hecg("sessions", "s", "--json", cwd=tmp_path)
    assert json.loads(listed.stdout)["sessions"][0]["steps"] == n


# -- hecg sessions --------------------------------------------------------------------------
def test_sessions_of_a_sweep_are_told_apart(tmp_path):
    """2 fault rates x 2 threshold scales: four rows that differ in their faults and scale
    columns (the table and --json)."""
    import json

    proc = hecg("bench", "--limit", "1", "--seeds", "0", "--variants", "full",
                "--fault-rates", "0.1,0.3", "--threshold-scale", "1,2", "--sessions", "s",
                "--no-tables", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    table = hecg("sessions", "s", cwd=tmp_path)
    assert table.returncode == 0, table.stderr
    *lines, closing = [ln for ln in table.stdout.splitlines() if ln.strip()]
    head, *rows = lines
    assert head.split()[4:6] == ["faults", "scale"]      # the settings the sweep varied
    assert "world" not in head.split() and "(world ideal)" in closing
    assert len(rows) == 4
    assert len({tuple(r.split()[5:7]) for r in rows}) == 4     # after the date and time
    listed = json.loads(hecg("sessions", "s", "--json", cwd=tmp_path).stdout)["sessions"]
    assert sorted((s["fault_rate"], s["threshold_scale"]) for s in listed) == [
        (0.1, 1.0), (0.1, 2.0), (0.3, 1.0), (0.3, 2.0)]


def test_sessions_refuses_an_unknown_variant(tmp_path):
    (tmp_path / "s").mkdir()
    err = one_error_line(hecg("sessions", "s", "--variant", "fulll", cwd=tmp_path))
    assert "unknown variant 'fulll'" in err


# -- the bench's tables ---------------------------------------------------------------------
def test_the_bench_table_says_it_pools_threshold_scales(tmp_path):
    proc = hecg("bench", "--limit", "2", "--seeds", "0", "--variants", "full", "--fault-rates",
                "0.1,0.3", "--threshold-scale", "1,2", "--no-sessions", "--no-tables",
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    text = " ".join(proc.stdout.split())
    for rate in ("0.1", "0.3"):
        assert f"fault rate {rate}, 2 tasks x 1 seeds x 2 threshold scales, pooled" in text
    assert "all episodes (2 fault rates and 2 threshold scales pooled)" in text
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("│ full")]
    assert rows and rows[0].split("│")[2].strip() == "4"      # n_episodes: 2 x 1 x 2
