"""The experience store (hecg.ccgr.store): an SQLite file that grows by appending.

What it must do: answer queries exactly as the in-memory graph does on the same experience
(same cases in the same order, same results), export the JSON file the graph would save,
keep every episode of learners writing at once, add nothing from a failed block, and refuse
damaged input in one line; runs, sweeps and their workers use it by its suffix.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import random
import sqlite3
import subprocess
from pathlib import Path

import pytest

from hecg.ccgr import CCGR, ExperienceGraph, FlatRetriever, brute_force_retrieve
from hecg.ccgr.share import export_json, import_json, main
from hecg.ccgr.store import ExperienceStore, is_store, open_experience, updating
from hecg.exceptions import ConfigError
from hecg.research.bench import episode_configs
from hecg.research.ccgr_bench import _one_real, build, perturb
from hecg.research.ccgr_bench import run as bench_run
from hecg.research.pool import LocalPool, local_snapshot
from hecg.research.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "sessions" / "examples" / "experience.json"

#: one episode's events: a timeout at GRAB, retried, then done
EVENTS = [
    {"kind": "action", "node": "n0", "action": "[WALK] <kitchen> (11)", "e": 0.0, "eps": 0.1,
     "report": {"type": "None"}},
    {"kind": "action", "node": "n1", "action": "[GRAB] <cup> (7)", "e": 1.0, "eps": 0.1,
     "report": {"type": "Timeout", "level": "L1", "handler": "retry"},
     "chosen": "n1>n1:corr/retry", "handler": "retry", "correction": "L1"},
    {"kind": "action", "node": "n1", "action": "[GRAB] <cup> (7)", "e": 0.0, "eps": 0.1,
     "report": {"type": "None"}},
]


def contexts_of(xg: ExperienceGraph, n: int, seed: int = 0) -> list[dict]:
    """Failure contexts made from the graph's own cases (with their preceding step)."""
    rng = random.Random(seed)
    out = []
    for c in rng.sample(xg.cases, min(n, len(xg.cases))):
        objs = sorted(c.objects)
        out.append({"task": xg.episodes[c.episode]["task"],
                    "action": f"[{c.action}] " + " ".join(f"<{o}> (1)" for o in objs),
                    "objects": objs[: rng.randrange(len(objs) + 1)], "error": c.error,
                    "prev_action": c.prev_action, "prev_error": c.prev_error})
    return out


@pytest.fixture(scope="module")
def big(tmp_path_factory):
    """A graph of a few thousand cases (12 real episodes and their perturbed copies), the
    real failure contexts, and the same graph imported into a store."""
    xg, contexts, _ = build(60_000, real=12)
    path = tmp_path_factory.mktemp("store") / "xp.sqlite"
    assert import_json_graph(xg, path) == len(xg.episodes)
    return xg, contexts, path


def import_json_graph(xg: ExperienceGraph, path: Path) -> int:
    with updating(path) as xs:
        return xs.add_graph(xg)


# -- the same answers as the in-memory graph ------------------------------------------------
def test_a_store_answers_exactly_as_the_graph_on_thousands_of_cases(big):
    xg, contexts, path = big
    xs = open_experience(path)
    assert isinstance(xs, ExperienceStore) and xs.readonly
    assert len(xg.cases) > 3000
    assert xs.cases == xg.cases                                 # same cases, same order
    assert xs.episodes == xg.episodes and xs.episode_cases == xg.episode_cases
    assert (xs.n_nodes, xs.n_edges, xs.n_cases) == (xg.n_nodes, xg.n_edges, len(xg.cases))
    mem, disk = CCGR(xg), CCGR(xs)
    queries = contexts + contexts_of(xg, 300)
    for ctx in queries:
        want = mem.retrieve(ctx, 3)
        got = disk.retrieve(ctx, 3)
        assert json.dumps(got) == json.dumps(want)              # same scores, same key order
        assert brute_force_retrieve(xs, ctx, 3) == want
    assert any(r for r in (mem.retrieve(c, 3) for c in queries))
    for c in xg.cases[::97]:
        assert xs.case_subgraph(c) == xg.case_subgraph(c)
    xs.close()


def test_export_writes_the_json_file_the_graph_saves(big, tmp_path):
    xg, _, path = big
    xg.save(tmp_path / "mem.json")
    assert export_json(path, tmp_path / "out.json") == len(xg.episodes)
    assert (tmp_path / "out.json").read_bytes() == (tmp_path / "mem.json").read_bytes()


def test_the_shipped_example_imports_and_exports_byte_for_byte(tmp_path):
    store = tmp_path / "xp.db"
    assert main(["import", str(EXAMPLE), str(store)]) == 0
    assert main(["export", str(store), str(tmp_path / "back.json")]) == 0
    assert (tmp_path / "back.json").read_bytes() == EXAMPLE.read_bytes()
    xg, xs = ExperienceGraph.load(EXAMPLE), open_experience(store)
    ctx = contexts_of(xg, 40, seed=3)
    assert [CCGR(xs).retrieve(c) for c in ctx] == [CCGR(xg).retrieve(c) for c in ctx]
    flat = FlatRetriever(xs.to_graph())
    assert [flat.retrieve(c) for c in ctx] == [FlatRetriever(xg).retrieve(c) for c in ctx]


def test_episodes_added_one_by_one_build_the_graph_added_in_memory(tmp_path):
    from hecg.envs.virtualhome import task_ids

    real = [_one_real(t, 1, 0.3)[0] for t in task_ids()[:4]]
    rng = random.Random(5)
    words = ["clean", "kitchen", "book", "lamp"]
    episodes = real + [perturb(evs, task, rng, ["cup", "table", "sink"], words, f"v{i}")[::-1]
                       + (ok,) for i, (task, evs, ok) in enumerate(real * 3)]
    xg, xs = ExperienceGraph(), ExperienceStore(tmp_path / "xp.sqlite")
    reader = CCGR(xs)                      # cases read now; its own later adds follow
    for task, events, ok in episodes:
        assert xs.add_episode(events, task, ok) == xg.add_episode(events, task, ok)
    assert xs.cases == xg.cases and len(xg.cases) > 10
    assert xs.to_graph().to_json() == ExperienceGraph.from_json(xg.to_json()).to_json()
    ctx = contexts_of(xg, 50)
    assert [reader.retrieve(c) for c in ctx] == [CCGR(xg).retrieve(c) for c in ctx]
    xs.close()


# -- learners at once -----------------------------------------------------------------------
def _learner(path: str, who: int, n: int, start) -> None:
    start.wait()
    for k in range(n):
        with updating(path) as xs:
            xs.add_episode(EVENTS, f"learner{who} episode{k}", success=True)


def test_four_processes_learning_into_a_store_at_once_keep_every_episode(tmp_path):
    path = tmp_path / "xp.sqlite"
    ctx = mp.get_context("spawn")
    start = ctx.Barrier(4)
    procs = [ctx.Process(target=_learner, args=(str(path), i, 15, start)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    xs = open_experience(path)
    assert sorted(e["task"] for e in xs.episodes) == sorted(
        f"learner{i} episode{k}" for i in range(4) for k in range(15))
    assert [c.cid for c in xs.cases] == list(range(60))
    xg = xs.to_graph()
    assert xg.n_nodes == 60 * 11 and len({n for n in xg.g}) == xg.n_nodes
    for ep, info in enumerate(xs.episodes):          # each episode's nodes are its own
        assert info["id"] == ep and xg.g.nodes[f"ep{ep}"]["task"] == info["task"]
        assert xs.cases[ep].outcome == f"ep{ep}/o1" and xs.cases[ep].episode == ep


def test_four_hecg_run_learn_into_a_store_at_once(tmp_path):
    from tests.hecg.test_hostile_experience import hecg_command, hecg_env

    path = tmp_path / "xp.sqlite"
    cmd = [*hecg_command(), "run", "--task", "27_2", "--fault-rate", "0.3", "--no-session",
           "--quiet", "--learn", "--retrieval", "ccgr", "--experience", str(path)]
    procs = [subprocess.Popen([*cmd, "--seed", str(seed)], cwd=tmp_path, env=hecg_env(),
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for seed in range(4)]
    outs = [p.communicate(timeout=180) for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, [e for _, e in outs]
    assert all("failure cases" in o for o, _ in outs)
    xs = open_experience(path)
    assert len(xs.episodes) == 4 and all(e["task"].startswith("27_2") for e in xs.episodes)


def test_a_failed_block_adds_nothing_and_a_reader_refreshes(tmp_path):
    path = tmp_path / "xp.sqlite"
    with updating(path) as xs:
        xs.add_episode(EVENTS, "one", True)
    reader = open_experience(path)
    assert reader.n_cases == 1 and len(reader.cases) == 1
    with pytest.raises(RuntimeError), updating(path) as xs:
        xs.add_episode(EVENTS, "two", True)
        xs.merged.add("sweep/1")
        raise RuntimeError("stop")
    with updating(path) as xs:
        assert xs.n_episodes == 1 and "sweep/1" not in xs.merged
        xs.add_episode(EVENTS, "three", True)
        xs.merged.add("sweep/2")
    assert len(reader.cases) == 1            # what it read stays until it refreshes
    reader.refresh()
    assert [e["task"] for e in reader.episodes] == ["one", "three"]
    assert [c.cid for c in reader.cases] == [0, 1] and list(reader.merged) == ["sweep/2"]


# -- the format by suffix; JSON files as before -----------------------------------------------
def test_json_files_still_open_and_learn_as_before(tmp_path):
    assert is_store("a.sqlite") and is_store("a.db") and not is_store(EXAMPLE)
    xg = open_experience(EXAMPLE)
    assert isinstance(xg, ExperienceGraph) and xg.to_json() == json.loads(EXAMPLE.read_text())
    path = tmp_path / "xp.json"
    path.write_bytes(EXAMPLE.read_bytes())
    with updating(path) as xg:
        n = xg.add_episode(EVENTS, "one", True)
    assert ExperienceGraph.load(path).episodes[-1] == {"id": n, "task": "one", "success": True,
                                                       "steps": 3}
    assert isinstance(open_experience(tmp_path / "absent.sqlite"), ExperienceGraph)
    (tmp_path / "new.sqlite").write_bytes(b"")    # a learner creating it this moment
    sqlite3.connect(tmp_path / "new.db").execute("PRAGMA journal_mode = WAL").connection.close()
    for blank in ("new.sqlite", "new.db"):
        xg = open_experience(tmp_path / blank)
        assert isinstance(xg, ExperienceGraph) and not xg.cases


@pytest.mark.parametrize("content, words", [
    (b"not a database at all, just some text " * 40, "cannot be opened"),
    (None, "is not a hecg experience store"),
])
def test_damaged_stores_are_one_line_errors(tmp_path, capsys, content, words):
    path = tmp_path / "xp.sqlite"
    if content is None:
        sqlite3.connect(path).execute("CREATE TABLE meta(key TEXT, value TEXT)").connection.close()
    else:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=words) as err:
        open_experience(path)
    assert "\n" not in str(err.value)
    assert main(["export", str(path), str(tmp_path / "o.json")]) == 2
    msg = capsys.readouterr().err.strip()
    assert words in msg and "\n" not in msg and "Traceback" not in msg


@pytest.mark.parametrize("damage, words", [
    ("UPDATE cases SET attempt = 'many' WHERE cid = 0", "case row"),
    ("UPDATE cases SET episode = 7 WHERE cid = 0", "case row"),
    ("UPDATE episodes SET task = x'41'", "episode row"),
    ("DROP TABLE cases", "no such table"),
])
def test_damaged_rows_are_one_line_errors(tmp_path, damage, words):
    path = tmp_path / "xp.sqlite"
    with updating(path) as xs:
        xs.add_episode(EVENTS, "one", True)
    con = sqlite3.connect(path)
    con.execute(damage)
    con.commit()
    con.close()
    with pytest.raises(ConfigError, match=words) as err:
        CCGR(open_experience(path))
    assert "\n" not in str(err.value) and "is damaged" in str(err.value)


def test_a_case_whose_nodes_are_gone_is_a_one_line_error(tmp_path):
    path = tmp_path / "xp.sqlite"
    with updating(path) as xs:
        xs.add_episode(EVENTS, "one", True)
    con = sqlite3.connect(path)
    con.execute("DELETE FROM nodes")
    con.commit()
    con.close()
    xs = open_experience(path)
    with pytest.raises(ConfigError, match="the nodes of case 0"):
        CCGR(xs).retrieve({"task": "one", "action": "[GRAB] <cup> (7)", "error": "Timeout"})


def test_the_command_refuses_bad_arguments_in_one_line(tmp_path, capsys):
    assert main(["export"]) == 2
    assert main(["import", str(EXAMPLE), str(tmp_path / "xp.json")]) == 2
    assert main(["export", str(EXAMPLE), str(tmp_path / "o.json")]) == 2
    assert main(["import", str(tmp_path / "absent.json"), str(tmp_path / "xp.db")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 4 and all(ln.startswith("hecg: error:") for ln in err)


# -- sweeps and their workers ---------------------------------------------------------------
def test_a_sweep_over_a_store_gives_the_rows_of_its_json_file(tmp_path):
    store = tmp_path / "xp.sqlite"
    import_json(EXAMPLE, store)

    def rows(experience: Path, name: str) -> list[dict]:
        cfgs = [c.__class__(**{**c.__dict__, "retrieval": "ccgr", "experience": str(experience)})
                for c in episode_configs(["27_2", "21_2"], ["full", "no_value"], [1, 2], [0.3])]
        out = run_sweep(cfgs, LocalPool(1), results=tmp_path / f"{name}.jsonl",
                        session_dir=tmp_path / name, learn=True)
        return [{k: v for k, v in r.items() if k not in ("wall_s", "session")} for r in out]

    json_copy = tmp_path / "xp.json"
    json_copy.write_bytes(EXAMPLE.read_bytes())
    assert rows(store, "s") == rows(json_copy, "j")
    assert (tmp_path / "s.jsonl.experience.sqlite").is_file()     # the workers' snapshot
    xs = open_experience(store)
    assert len(xs.episodes) == len(ExperienceGraph.load(EXAMPLE).episodes) + 8
    assert len(xs.merged) == 8
    assert xs.to_graph().to_json()["episodes"] == ExperienceGraph.load(json_copy).episodes


def test_a_worker_writes_a_shipped_store_snapshot_as_a_store(tmp_path):
    import hashlib

    store = tmp_path / "xp.sqlite"
    import_json(EXAMPLE, store)
    from hecg.ccgr.store import snapshot

    snapshot(store, tmp_path / "snap.sqlite")
    content = (tmp_path / "snap.sqlite").read_bytes()
    local = Path(local_snapshot(hashlib.sha256(content).hexdigest(), content))
    assert local.suffix == ".sqlite"
    assert open_experience(local).cases == ExperienceGraph.load(EXAMPLE).cases


def test_bench_ccgr_reports_the_store_figures(tmp_path):
    res = bench_run(nodes=1500, queries=5, real=6, store=tmp_path / "b.sqlite", adds=3)
    assert res["agree"] == 1.0 and res["load_s"] >= 0 and res["add_episode_ms"] > 0
    assert res["learn_ms"] > 0
    assert res["rss_mb"] > 0 and res["store_mb"] > 0
    xs = open_experience(tmp_path / "b.sqlite")
    assert len(xs.episodes) == res["episodes"] + 6          # the timed adds are kept
    with pytest.raises(ConfigError, match="exists already"):
        bench_run(nodes=10, queries=1, real=1, store=tmp_path / "b.sqlite")
