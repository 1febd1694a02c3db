"""Sweeps on a real local Ray head (2 CPUs, bound to 127.0.0.1): the same rows as the local
pool, episode by episode, the experience snapshot read by Ray's workers, and ``hecg bench
--ray`` connecting to the running head."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from hecg.records.results import comparable, read_results
from hecg.research.bench import episode_configs
from hecg.research.pool import LocalPool, RayRunner
from hecg.research.sweep import run_sweep
from tests.hecg.cli_helpers import hecg

pytestmark = pytest.mark.slow

TASKS = ["27_2", "3_1", "11_1"]


def by_key(rows):
    return {r["key"]: comparable(r) for r in rows}


@pytest.fixture(scope="module")
def ray_head():
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")   # node IP 127.0.0.1, not the LAN's
        ray = pytest.importorskip("ray")
        ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
                 object_store_memory=100 * 2**20, log_to_driver=False)
        try:
            yield ray
        finally:
            ray.shutdown()


def test_head_listens_on_loopback_only(ray_head):
    import psutil

    assert ray_head.get_runtime_context().gcs_address.startswith("127.0.0.1:")
    assert ray_head.cluster_resources()["CPU"] == 2
    procs = psutil.Process().children(recursive=True)
    names = {p.name() for p in procs}
    assert {"gcs_server", "raylet"} <= names, names
    listening = [(p.name(), c.laddr) for p in procs for c in p.net_connections("inet")
                 if c.status == psutil.CONN_LISTEN]
    assert listening
    assert all(addr.ip in ("127.0.0.1", "::ffff:127.0.0.1") for _, addr in listening), listening


def test_ray_gives_the_local_pool_rows(ray_head, tmp_path):
    cfgs = episode_configs(TASKS, ["flat", "no_value", "full"], [0, 1, 2], [0.2, 0.5])
    local = run_sweep(cfgs, LocalPool(1))
    seen = []
    rows = run_sweep(cfgs, RayRunner(), results=tmp_path / "ray.jsonl", on_result=seen.append)
    assert len(rows) == len(local) == 54 == len(seen)
    assert [r["key"] for r in rows] == [r["key"] for r in local]
    assert by_key(rows) == by_key(local)
    assert by_key(read_results(tmp_path / "ray.jsonl").rows.values()) == by_key(local)
    assert any(r["failures"] for r in rows)


def test_ray_workers_read_the_experience_snapshot(ray_head, tmp_path):
    xp = tmp_path / "experience.json"
    learn = episode_configs(["27_2", "3_1"], ["full"], [0, 1, 2], [0.5], experience=str(xp))
    run_sweep(learn, RayRunner(), session_dir=tmp_path / "sessions", learn=True)
    cfgs = episode_configs(TASKS, ["full"], [0, 1], [0.5], retrieval="ccgr",
                           experience=str(xp))
    local = by_key(run_sweep(cfgs, LocalPool(2)))
    empty = episode_configs(TASKS, ["full"], [0, 1], [0.5], retrieval="ccgr",
                            experience=str(tmp_path / "absent.json"))
    assert by_key(run_sweep(empty, LocalPool(1))) != local      # the experience matters
    before = set(_snapshot_files())
    assert by_key(run_sweep(cfgs, RayRunner(), results=tmp_path / "r.jsonl")) == local
    # Ray's workers read the snapshot's bytes from the object store, not the path: each
    # writes them to a private folder of its own (alive until the head shuts down)
    content = (tmp_path / "r.jsonl.experience.json").read_bytes()
    assert content == xp.read_bytes()
    shipped = [f for f in set(_snapshot_files()) - before if f.read_bytes() == content]
    assert shipped and all((f.parent.stat().st_mode & 0o777) == 0o700 for f in shipped)


def _snapshot_files() -> list[Path]:
    """The experience snapshots the workers of this machine wrote (``hecg.research.pool``)."""
    return list(Path(tempfile.gettempdir()).glob("hecg-experience-*/experience*"))


def test_bench_connects_to_the_running_head(ray_head, tmp_path):
    (tmp_path / "t.txt").write_text("27_2\n3_1\n")
    args = ["bench", "--tasks", "t.txt", "--variants", "flat,full", "--seeds", "0-3",
            "--fault-rate", "0.4", "--no-sessions", "--no-tables"]
    address = ray_head.get_runtime_context().gcs_address
    for name, ray in (("address", address), ("auto", "auto")):
        proc = hecg(*args, "--ray", ray, "--results", f"{name}.jsonl", cwd=tmp_path,
                    timeout=180)
        assert proc.returncode == 0, proc.stderr
        how = "as given" if name == "address" else "found on this machine"
        assert f"ray: the Ray cluster at {address} ({how}), 2 CPUs" in proc.stdout
    want = by_key(run_sweep(episode_configs(["27_2", "3_1"], ["flat", "full"], [0, 1, 2, 3],
                                            [0.4]), LocalPool(2)))
    assert len(want) == 16
    for name in ("address", "auto"):
        assert by_key(read_results(tmp_path / f"{name}.jsonl").rows.values()) == want
    assert ray_head.cluster_resources()["CPU"] == 2     # the head is left running


def test_ray_workers_fill_and_serve_one_answer_cache(ray_head, tmp_path, server):
    """The answer cache across Ray's workers: every answer kept, each served for its own
    key, so a second sweep asks the model nothing and gives the same rows."""
    from hecg.llm.cache import AnswerCache
    from hecg.llm.select import clear_cache
    from hecg.research.bench import bench

    clear_cache()
    llm = {"llm": "ollama:m", "ollama_host": server.host,
           "llm_cache": str(tmp_path / "answers.sqlite")}
    cold = bench(["27_2", "3_1"], ["full"], [0, 1, 2], [0.4], runner=RayRunner(), llm=llm)
    chats = len(server.chat_requests())
    assert cold["llm"]["by_model"] > 0
    import json

    asked = {json.dumps([b["messages"], b.get("format"), b.get("options")], sort_keys=True)
             for b in server.chat_requests()}
    assert len(AnswerCache(tmp_path / "answers.sqlite")) == len(asked)   # every answer kept
    warm = bench(["27_2", "3_1"], ["full"], [0, 1, 2], [0.4], runner=RayRunner(), llm=llm)
    assert warm["llm"]["by_model"] == 0 and len(server.chat_requests()) == chats
    assert by_key(warm["episodes"]) == by_key(cold["episodes"])
    clear_cache()
