"""Sweeps: the results file, the local runners, ``--resume``, the experience snapshot and
``--learn``, and the bench's one-line errors for the sweep options."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from hecg.cli.main import main
from hecg.episodes.episode import EpisodeConfig
from hecg.exceptions import ConfigError
from hecg.records.results import ResultsWriter, comparable, episode_key, read_results
from hecg.research.bench import episode_configs
from hecg.research.pool import LocalPool, RayRunner, chunks, job
from hecg.research.sweep import run_sweep, session_path

TASKS = ["27_2", "3_1", "11_1"]


def sweep_configs(**kw):
    return episode_configs(TASKS, ["flat", "no_value", "full"], [0, 1, 2], [0.2, 0.5], **kw)


def by_key(rows):
    return {r["key"]: comparable(r) for r in rows}


@pytest.fixture(scope="module")
def serial_rows():
    """The reference: every episode in this process, one after another."""
    return run_sweep(sweep_configs(), LocalPool(1))


# -- keys and the results file --------------------------------------------------------------
def test_episode_key_is_stable_and_tells_episodes_apart():
    a = EpisodeConfig("27_2", "full", 3, 0.3)
    assert episode_key(a) == episode_key(EpisodeConfig("27_2", "full", 3, 0.3))
    others = [EpisodeConfig("27_2", "full", 4, 0.3), EpisodeConfig("27_2", "flat", 3, 0.3),
              EpisodeConfig("27_2", "full", 3, 0.2), EpisodeConfig("3_1", "full", 3, 0.3),
              EpisodeConfig("27_2", "full", 3, 0.3, threshold_scale=2.0),
              EpisodeConfig("27_2", "full", 3, 0.3, faults={"collision": 0.5})]
    keys = {episode_key(c) for c in [a, *others]}
    assert len(keys) == len(others) + 1
    # the experience path is not part of the key (workers read a snapshot copy)
    assert episode_key(EpisodeConfig("27_2", "full", 3, 0.3, retrieval="ccgr",
                                     experience="a.json")) == \
        episode_key(EpisodeConfig("27_2", "full", 3, 0.3, retrieval="ccgr", experience="b.json"))


def test_results_file_round_trip_and_torn_last_line(tmp_path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path, {"episodes": 2}, sync_s=0) as w:
        w.write({"key": "a", "x": 1})
        w.write({"key": "b", "x": 2})
    whole = path.read_bytes()
    with open(path, "ab") as f:
        f.write(b'{"key": "c", "x"')          # a write cut short
    r = read_results(path)
    assert r.header["episodes"] == 2 and set(r.rows) == {"a", "b"}
    assert r.torn and r.good_size == len(whole)
    with ResultsWriter(path, resume_at=r.good_size) as w:
        w.write({"key": "c", "x": 3})
    r2 = read_results(path)
    assert not r2.torn and [v["x"] for v in r2.rows.values()] == [1, 2, 3]
    assert path.read_bytes().startswith(whole)


def test_results_file_damage_is_one_clear_error(tmp_path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path, {}) as w:
        w.write({"key": "a"})
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "{oops", lines[1]]) + "\n")
    with pytest.raises(ConfigError, match="damaged at line 2"):
        read_results(path)
    other = tmp_path / "other.jsonl"
    other.write_text('{"format": "something-else"}\n')
    with pytest.raises(ConfigError, match="not a hecg results file"):
        read_results(other)
    with pytest.raises(ConfigError, match="exists; pass --resume"):
        ResultsWriter(path, {})


def test_chunks_hold_one_task_each_and_end_one_by_one():
    jobs = [job(c) for c in episode_configs(["27_2", "3_1", "11_1", "7_1"], ["flat", "full"],
                                            list(range(12)), [0.2])]      # 24 per task
    parts = chunks(jobs, 2)
    assert [j for p in parts for j in p] == jobs                          # config order
    assert all(len({j["config"]["task_id"] for j in p}) == 1 for p in parts)
    assert max(map(len, parts)) == 16
    assert [len(p) for p in parts[-16:]] == [1] * 16                       # the tail
    assert [len(p) for p in chunks(jobs, 2, size=10)] == [10] * 9 + [6]
    assert chunks(jobs[:3], 2) == [[j] for j in jobs[:3]]


def test_duplicate_episode_is_refused():
    cfgs = episode_configs(["27_2"], ["full"], [1, 1], [0.3])
    with pytest.raises(ConfigError, match="twice"):
        run_sweep(cfgs)


# -- same rows whichever runs them ----------------------------------------------------------
def test_pool_of_two_gives_the_serial_rows(serial_rows, tmp_path):
    seen = []
    rows = run_sweep(sweep_configs(), LocalPool(2), results=tmp_path / "r.jsonl",
                     on_result=seen.append)
    assert len(rows) == len(serial_rows) == 54
    assert [r["key"] for r in rows] == [r["key"] for r in serial_rows]   # config order
    assert by_key(rows) == by_key(serial_rows)
    assert len(seen) == 54
    # a sweep that actually exercises the correction machinery
    assert any(r["failures"] for r in rows) and any(r["goal"]["success"] for r in rows)
    on_disk = read_results(tmp_path / "r.jsonl")
    assert by_key(on_disk.rows.values()) == by_key(serial_rows)


# -- resume ---------------------------------------------------------------------------------
def test_resume_skips_what_is_there_and_ends_equal(serial_rows, tmp_path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path, {"experience": {"source": None, "sha256": None}}) as w:
        for row in serial_rows[:20]:
            w.write(row)
    with open(path, "a") as f:
        f.write(json.dumps(serial_rows[20])[:40])      # torn
    ran = []

    class Counting(LocalPool):
        def run(self, jobs):
            ran.extend(j["key"] for j in jobs)
            return super().run(jobs)

    notes: list[str] = []
    rows = run_sweep(sweep_configs(), Counting(2), results=path, resume=True, notes=notes)
    assert len(ran) == len(serial_rows) - 20
    assert not set(ran) & {r["key"] for r in serial_rows[:20]}
    assert by_key(rows) == by_key(serial_rows)
    assert any("torn" in n for n in notes) and any("20 of 54" in n for n in notes)
    r = read_results(path)
    assert not r.torn and by_key(r.rows.values()) == by_key(serial_rows)
    # resuming a finished sweep runs nothing
    ran.clear()
    assert by_key(run_sweep(sweep_configs(), Counting(2), results=path, resume=True)) == \
        by_key(serial_rows)
    assert ran == []


# -- the experience snapshot and --learn ----------------------------------------------------
@pytest.fixture(scope="module")
def experience(tmp_path_factory) -> Path:
    """An experience file learnt from a small sweep with faults."""
    root = tmp_path_factory.mktemp("xp")
    path = root / "experience.json"
    cfgs = episode_configs(["27_2", "3_1"], ["full"], [0, 1, 2], [0.5], experience=str(path))
    run_sweep(cfgs, LocalPool(1), session_dir=root / "sessions", learn=True)
    return path


def test_learn_merges_in_sweep_order_whatever_the_runner(experience, tmp_path):
    from hecg.ccgr import ExperienceGraph

    assert len(ExperienceGraph.load(experience).episodes) == 6
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for path, runner in ((a, LocalPool(1)), (b, LocalPool(2))):
        cfgs = episode_configs(["27_2", "3_1"], ["full"], [0, 1, 2], [0.5],
                               experience=str(path))
        run_sweep(cfgs, runner, session_dir=tmp_path / path.stem, learn=True,
                  results=tmp_path / f"{path.stem}.jsonl")
    assert graph_of(a) == graph_of(b) == graph_of(experience)
    assert len(json.loads(a.read_text())["merged"]) == 6     # each episode, once
    # merged once per results file: a resumed, finished sweep does not merge again
    merged = a.read_bytes()
    notes: list[str] = []
    cfgs = episode_configs(["27_2", "3_1"], ["full"], [0, 1, 2], [0.5], experience=str(a))
    run_sweep(cfgs, LocalPool(1), session_dir=tmp_path / "a", learn=True,
              results=tmp_path / "a.jsonl", resume=True, notes=notes)
    assert a.read_bytes() == merged
    assert any("merged into" in n and "already" in n for n in notes)


def graph_of(path: Path) -> dict:
    """An experience file's graph, without its record of what was merged from where."""
    data = json.loads(path.read_text())
    data.pop("merged", None)
    return data


def test_workers_read_the_snapshot_taken_at_sweep_start(experience, tmp_path):
    xp = tmp_path / "xp.json"
    xp.write_bytes(experience.read_bytes())
    cfgs = episode_configs(TASKS, ["full"], [0, 1], [0.5], retrieval="ccgr",
                           experience=str(xp))
    reference = by_key(run_sweep(cfgs, LocalPool(1)))
    empty = episode_configs(TASKS, ["full"], [0, 1], [0.5], retrieval="ccgr",
                            experience=str(tmp_path / "absent.json"))
    assert by_key(run_sweep(empty)) != reference     # the experience changes episodes

    class ChangesTheFile(LocalPool):
        """Overwrites the experience file with an empty one once the sweep has started."""

        def run(self, jobs):
            assert all(j["config"]["experience"] != str(xp) for j in jobs)   # the copy
            xp.write_text(json.dumps({"format": "hecg-experience", "version": 1,
                                      "episodes": [], "nodes": [], "edges": []}))
            return super().run(jobs)

    path = tmp_path / "r.jsonl"
    rows = run_sweep(cfgs, ChangesTheFile(2), results=path)
    assert by_key(rows) == reference
    snap = path.with_name(path.name + ".experience.json")
    assert snap.read_bytes() == experience.read_bytes()
    assert read_results(path).header["experience"]["sha256"]
    # resuming uses the sweep's own snapshot, not the changed file
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:3]))
    assert by_key(run_sweep(cfgs, LocalPool(1), results=path, resume=True)) == reference
    # ... and refuses when that snapshot is gone and the file changed
    path.write_text("".join(lines[:3]))
    snap.unlink()
    with pytest.raises(ConfigError, match="snapshot"):
        run_sweep(cfgs, LocalPool(1), results=path, resume=True)


def test_shipped_snapshot_replaces_a_path_the_worker_lacks(experience, tmp_path):
    import hashlib

    from hecg.research.pool import run_chunk

    cfgs = episode_configs(TASKS, ["full"], [0, 1], [0.5], retrieval="ccgr",
                           experience=str(experience))
    reference = by_key(run_sweep(cfgs, LocalPool(1)))
    elsewhere = [job(c) for c in episode_configs(TASKS, ["full"], [0, 1], [0.5],
                                                 retrieval="ccgr",
                                                 experience="/no/such/machine/xp.json")]
    content = experience.read_bytes()
    rows = run_chunk(elsewhere, (hashlib.sha256(content).hexdigest(), content))
    assert by_key(rows) == reference


def test_session_files_are_named_by_episode_and_never_overwritten(tmp_path):
    key = episode_key(EpisodeConfig("27_2", "full", 3, 0.3))
    first = session_path(tmp_path, key)
    assert first.name.startswith("27_2-full-s3-") and first.suffix == ".jsonl"
    first.write_text("left by a killed run\n")
    assert session_path(tmp_path, key).name == first.stem + "-2.jsonl"
    rows = run_sweep([EpisodeConfig("27_2", "full", 3, 0.3)], session_dir=tmp_path)
    assert rows[0]["session"].endswith("-2.jsonl")
    assert first.read_text() == "left by a killed run\n"


def test_job_is_plain_data():
    j = job(EpisodeConfig("27_2", "full", 3, 0.3), "s.jsonl")
    assert json.loads(json.dumps(j)) == j


# -- the bench's options: one line, nothing lost --------------------------------------------
def bench_error(capsys, *args) -> str:
    rc = main(["bench", "--tasks", "t.txt", "--variants", "full", "--no-tables", *args])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc != 0 and len(lines) == 1, lines
    assert lines[0].startswith("hecg: error:")
    return lines[0]


@pytest.fixture
def work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("t.txt").write_text("27_2\n")
    return tmp_path


def test_sweep_option_errors(work, capsys):
    assert "--resume needs --results" in bench_error(capsys, "--resume", "--no-sessions")
    assert "--learn needs --experience" in bench_error(capsys, "--learn")
    assert "drop --no-sessions" in bench_error(capsys, "--learn", "--experience", "x.json",
                                                "--no-sessions")
    assert "folder" in bench_error(capsys, "--results", ".", "--no-sessions")
    # (a missing folder is created only inside the working folder)
    assert "does not exist" in bench_error(capsys, "--results", "/nonexist-hecg/no/r.jsonl",
                                           "--no-sessions")
    Path("r.jsonl").write_text("precious\n")
    assert "pass --resume" in bench_error(capsys, "--results", "r.jsonl", "--no-sessions")
    assert "not a hecg results file" in bench_error(capsys, "--results", "r.jsonl", "--resume",
                                                    "--no-sessions")
    assert Path("r.jsonl").read_text() == "precious\n"
    assert not Path("sessions").exists()


def test_ray_option_errors(work, capsys, monkeypatch):
    assert "HOST:PORT" in bench_error(capsys, "--ray", "nowhere", "--no-sessions")
    assert "drop one" in bench_error(capsys, "--ray", "auto", "--workers", "2", "--no-sessions")
    assert "does not answer" in bench_error(capsys, "--ray", "127.0.0.1:1", "--no-sessions")
    import socket
    import threading

    with socket.socket() as s:      # something listening that is not a Ray head
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]

        def answer():
            conn, _ = s.accept()
            conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
            conn.close()

        t = threading.Thread(target=answer, daemon=True)
        t.start()
        line = bench_error(capsys, "--ray", f"127.0.0.1:{port}", "--no-sessions")
        t.join(5)
    assert "not as a Ray head" in line
    monkeypatch.setitem(__import__("sys").modules, "ray", None)
    monkeypatch.setattr("importlib.util.find_spec", lambda name, *a: None)
    assert "needs the ray package" in bench_error(capsys, "--ray", "auto", "--no-sessions")
    with pytest.raises(ConfigError, match="HOST:PORT"):
        RayRunner("10.0.0.1")
    assert not Path("sessions").exists() and os.listdir(work) == ["t.txt"]


def threads_seen(jobs, experience=None):
    """A pool worker's ``$HECG_LLM_THREADS`` (stands in for :func:`pool.run_chunk`)."""
    return [{"threads": os.environ.get("HECG_LLM_THREADS"), "pid": os.getpid()}]


def test_pool_workers_share_the_cores_between_them(monkeypatch):
    from hecg.research import pool

    monkeypatch.delenv("HECG_LLM_THREADS", raising=False)
    monkeypatch.setattr(pool, "run_chunk", threads_seen)
    monkeypatch.setattr(os, "cpu_count", lambda: 8)
    jobs = [{"config": {"task_id": f"t{i}"}, "key": str(i)} for i in range(6)]
    rows = list(LocalPool(workers=2, chunk=1).run(jobs))
    assert {r["threads"] for r in rows} == {"4"}          # 8 cores, 2 workers
    assert "HECG_LLM_THREADS" not in os.environ           # the parent's own is untouched
    monkeypatch.setenv("HECG_LLM_THREADS", "3")           # a user's own setting wins
    assert {r["threads"] for r in LocalPool(workers=2, chunk=1).run(jobs)} == {"3"}
