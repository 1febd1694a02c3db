"""``hecg run/tasks/replay/bench --env tabletop``: the real command, in a subprocess."""

from __future__ import annotations

from tests.hecg.cli_helpers import hecg, one_error_line


def test_tasks_lists_the_tabletop_tasks(tmp_path):
    proc = hecg("tasks", "--env", "tabletop", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    ids = [ln.split()[0] for ln in proc.stdout.splitlines()]
    assert ids == ["occluded_mug", "noisy_mug", "pick_place", "multi_object"]
    assert proc.stderr == ""                        # no PyBullet banner leaks out


def test_run_records_a_session_that_replays_exactly(tmp_path):
    proc = hecg("run", "--env", "tabletop", "--task", "occluded_mug", "--seed", "0",
                "--sessions", tmp_path / "s", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "PositioningError" in proc.stdout and "(success)" in proc.stdout
    session = next((tmp_path / "s").glob("*.jsonl"))
    check = hecg("replay", "--check", "-q", session, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    assert "every decision and state hash matches" in check.stdout
    # the same session as a meshcat animation, replayed from the log
    from robots.replay3d import export_session

    frames = export_session(session, tmp_path / "run.html", meshes="collision")
    assert frames > 50 and "MeshCat.Viewer" in (tmp_path / "run.html").read_text()


def test_a_negative_seed_runs_and_replays(tmp_path):
    # `hecg run` takes any integer seed; numpy's generators take only non-negative ones
    proc = hecg("run", "--env", "tabletop", "--task", "pick_place", "--seed", "-1",
                "--sessions", tmp_path / "s", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    session = next((tmp_path / "s").glob("*.jsonl"))
    check = hecg("replay", "--check", "-q", session, cwd=tmp_path)
    assert check.returncode == 0, check.stderr


def test_graph_exports_the_tabletop_plan_graph(tmp_path):
    proc = hecg("graph", "--env", "tabletop", "--task", "occluded_mug", "--format", "dot",
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for edge in ('"grasp_mug" -> "grasp_mug.offset" [label="corr/reposition"',
                 '"grasp_mug" -> "grasp_mug.look" [label="opt/reposition"',
                 '"grasp_mug" -> "grasp_mug.clear" [label="fb/clear"'):
        assert edge in proc.stdout


def test_bad_tabletop_input_is_one_error_line(tmp_path):
    cases = [
        (["run", "--env", "tabletop", "--task", "occluded"], "did you mean occluded_mug"),
        (["run", "--env", "tabletop", "--task", "pick_place", "--faults", "timeout=0.5"],
         "no disturbance 'timeout'"),
        (["run", "--env", "tabletop", "--task", "pick_place", "--hardware-rate", "0.1"],
         "no hardware faults"),
        (["run", "--env", "tablet", "--task", "pick_place"], "did you mean tabletop"),
        (["tasks", "--env", "nowhere"], "unknown environment"),
    ]
    for args, words in cases:
        proc = hecg(*args, "--no-session", cwd=tmp_path) if args[0] == "run" else \
            hecg(*args, cwd=tmp_path)
        assert words in one_error_line(proc), args
    assert not (tmp_path / "sessions").exists()


def test_bench_runs_tabletop_episodes(tmp_path):
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("noisy_mug\n")
    proc = hecg("bench", "--env", "tabletop", "--tasks", tasks, "--variants", "flat,full",
                "--seeds", "0-1", "--no-sessions", "--no-tables", "--json", tmp_path / "r.json",
                cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    import json

    rows = json.loads((tmp_path / "r.json").read_text())["episodes"]
    assert len(rows) == 4 and {r["task_id"] for r in rows} == {"noisy_mug"}


def test_a_realistic_session_replays_and_exports_in_3d(tmp_path):
    proc = hecg("run", "--env", "tabletop", "--task", "occluded_mug", "--seed", "2",
                "--world", "realistic", "--sessions", tmp_path / "s", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert "world realistic: ended by" in proc.stdout
    session = next((tmp_path / "s").glob("*.jsonl"))
    check = hecg("replay", "--check", "-q", session, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    from robots.replay3d import export_session

    assert export_session(session, tmp_path / "run.html", meshes="collision") > 10
