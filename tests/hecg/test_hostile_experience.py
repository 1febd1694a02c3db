"""The experience file under concurrent learners, kills, failing disks and hostile content.

- ``--learn`` from several processes at once keeps every episode (one lock around
  load -> add -> save);
- a sweep killed between saving the experience and noting the merge in its results file
  merges once when resumed (the merge is recorded inside the experience file);
- a failed save leaves the old file byte-identical and no temporary file;
- a damaged or hostile file is one ``ConfigError`` line, and a file that loads can be
  retrieved from without an exception (property-based);
- the experience snapshot a Ray worker writes is private and checked on reuse.
"""

from __future__ import annotations

import copy
import errno
import hashlib
import json
import multiprocessing as mp
import os
import subprocess
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecg.ccgr import CCGR, ExperienceGraph, FlatRetriever
from hecg.cli.main import main
from hecg.exceptions import ConfigError
from hecg.records.results import comparable, read_results
from hecg.research.bench import episode_configs
from hecg.research.pool import LocalPool, job, run_chunk
from hecg.research.sweep import run_sweep
from tests.hecg.cli_helpers import REPO, hecg_command, hecg_env

EXAMPLE = REPO / "sessions" / "examples" / "experience.json"

#: one episode's events (as a session records them): a timeout at GRAB, retried, then done
EVENTS = [
    {"kind": "action", "node": "n0", "action": "[WALK] <kitchen> (11)", "e": 0.0, "eps": 0.1,
     "report": {"type": "None"}},
    {"kind": "action", "node": "n1", "action": "[GRAB] <cup> (7)", "e": 1.0, "eps": 0.1,
     "report": {"type": "Timeout", "level": "L1", "handler": "retry"},
     "chosen": "n1>n1:corr/retry", "handler": "retry", "correction": "L1"},
    {"kind": "action", "node": "n1", "action": "[GRAB] <cup> (7)", "e": 0.0, "eps": 0.1,
     "report": {"type": "None"}},
]
CONTEXT = {"task": "drink coffee", "action": "[GRAB] <cup> (7)", "objects": ["cup"],
           "error": "Timeout"}


def files_in(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# -- concurrent learners --------------------------------------------------------------------
def _learner(path: str, who: int, n: int, start) -> None:
    start.wait()
    for k in range(n):
        with ExperienceGraph.updating(path) as xg:
            xg.add_episode(EVENTS, f"learner{who} episode{k}", success=True)


def test_four_processes_learning_at_once_keep_every_episode(tmp_path):
    path = tmp_path / "xp.json"
    ctx = mp.get_context("fork")
    start = ctx.Barrier(4)
    procs = [ctx.Process(target=_learner, args=(str(path), i, 15, start)) for i in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    xg = ExperienceGraph.load(path)
    assert sorted(e["task"] for e in xg.episodes) == sorted(
        f"learner{i} episode{k}" for i in range(4) for k in range(15))
    assert len(xg.cases) == 60
    assert files_in(tmp_path) == [".xp.json.lock", "xp.json"]      # no temporary file left


def test_four_hecg_run_learn_at_once_keep_every_episode(tmp_path):
    path = tmp_path / "xp.json"
    cmd = [*hecg_command(), "run", "--task", "27_2", "--fault-rate", "0.3", "--no-session",
           "--quiet", "--learn", "--experience", str(path)]
    procs = [subprocess.Popen([*cmd, "--seed", str(seed)], cwd=tmp_path, env=hecg_env(),
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for seed in range(4)]
    errs = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errs
    assert len(ExperienceGraph.load(path).episodes) == 4
    assert files_in(tmp_path) == [".xp.json.lock", "xp.json"]


# -- a kill between the experience save and the results file's merge note --------------------
class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs (not an Exception, so nothing catches it)."""


def test_a_sweep_killed_after_saving_the_experience_merges_once_on_resume(tmp_path,
                                                                          monkeypatch):
    xp, results = tmp_path / "xp.json", tmp_path / "r.jsonl"
    cfgs = episode_configs(["27_2"], ["full"], [0, 1, 2], [0.5], experience=str(xp))
    save = ExperienceGraph.save

    def save_then_die(self, path):
        save(self, path)
        raise Killed

    monkeypatch.setattr(ExperienceGraph, "save", save_then_die)
    with pytest.raises(Killed):
        run_sweep(cfgs, LocalPool(1), results=results, session_dir=tmp_path / "s", learn=True)
    monkeypatch.setattr(ExperienceGraph, "save", save)
    assert len(ExperienceGraph.load(xp).episodes) == 3
    assert not read_results(results).merges              # the note never got written
    saved = xp.read_bytes()

    notes: list[str] = []
    run_sweep(cfgs, LocalPool(1), results=results, session_dir=tmp_path / "s", learn=True,
              resume=True, notes=notes)
    assert xp.read_bytes() == saved                       # merged once: nothing added
    assert len(ExperienceGraph.load(xp).episodes) == 3
    assert any("0 episodes merged" in n and "3 of them there already" in n for n in notes)
    assert read_results(results).merges                   # noted now
    # the same episodes from another results file are another sweep: merged again
    run_sweep(cfgs, LocalPool(1), results=tmp_path / "r2.jsonl", session_dir=tmp_path / "s2",
              learn=True)
    assert len(ExperienceGraph.load(xp).episodes) == 6


# -- failed writes --------------------------------------------------------------------------
def test_a_failed_save_keeps_the_old_file_and_leaves_no_temporary(tmp_path, monkeypatch,
                                                                  capsys):
    path = tmp_path / "xp.json"
    path.write_bytes(EXAMPLE.read_bytes())
    before = files_in(tmp_path)

    def full_disk(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    rc = main(["run", "--task", "27_2", "--fault-rate", "0.3", "--seed", "1", "--no-session",
               "--quiet", "--learn", "--experience", str(path)])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and "no space left" in err[0], err
    assert "Traceback" not in err[0]
    assert path.read_bytes() == EXAMPLE.read_bytes()
    assert files_in(tmp_path) == sorted([*before, ".xp.json.lock"])


def test_save_never_replaces_a_session_file(tmp_path):
    session = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
    path = tmp_path / "s.jsonl"
    path.write_bytes(session.read_bytes())
    with pytest.raises(ConfigError, match="refusing to replace"):
        ExperienceGraph().save(path)
    assert path.read_bytes() == session.read_bytes() and files_in(tmp_path) == ["s.jsonl"]


# -- hostile content ------------------------------------------------------------------------
def small_graph() -> dict:
    xg = ExperienceGraph()
    xg.add_episode(EVENTS, "drink coffee", success=True)
    xg.add_episode(EVENTS[:2], "drink tea", success=False)
    return xg.to_json()


def _set(data: dict, where: tuple, value) -> dict:
    out = copy.deepcopy(data)
    *path, last = where
    target = out
    for k in path:
        target = target[k]
    target[last] = value
    return out


GOOD = small_graph()
HOSTILE = {
    "step as text": _set(GOOD, ("nodes", 1, 1, "step"), "0"),
    "objects of numbers": _set(GOOD, ("nodes", 2, 1, "objects"), [1, 2]),
    "error as object": _set(GOOD, ("nodes", 6, 1, "error"), {"x": 1}),
    "a node named for another step": _set(GOOD, ("nodes", 1, 0), "ep0/s9"),
    "an edge across episodes": _set(GOOD, ("edges", 0), ["ep0", "ep1/s0", "next"]),
    "an edge of the wrong ends": _set(GOOD, ("edges", 0), ["ep0", "ep0/a0", "causes"]),
    "a trillion steps": _set(GOOD, ("episodes", 0, "steps"), 10**12),
    "steps as a boolean": _set(GOOD, ("episodes", 0, "steps"), True),
    "merged not a list": {**GOOD, "merged": "sweep"},
    "nodes not a list": {**GOOD, "nodes": {"a": 1}},
    "version as a boolean": {**GOOD, "version": True},
    "episode without its task node": {**GOOD, "episodes": [*GOOD["episodes"],
                                                            {"id": 2, "task": "x",
                                                             "success": True, "steps": 0}]},
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_a_hostile_experience_file_is_one_line_from_hecg_run(tmp_path, capsys, name):
    path = tmp_path / "xp.json"
    path.write_text(json.dumps(HOSTILE[name]))
    before = path.read_bytes()
    rc = main(["run", "--task", "27_2", "--seed", "1", "--no-session", "--quiet",
               "--retrieval", "ccgr", "--experience", str(path)])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and str(path) in err[0], err
    assert path.read_bytes() == before


@pytest.mark.parametrize("text, words", [
    ("[" * 100_000, "nested too deeply"),
    ('{"format": "hecg-experience", "version": ' + "9" * 5000 + "}", "4300 digits"),
    (b"{\"format\": \"\x80\"}", "not UTF-8"),
])
def test_unreadable_json_is_one_line(tmp_path, text, words):
    path = tmp_path / "xp.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ConfigError, match=words) as err:
        ExperienceGraph.load(path)
    assert "\n" not in str(err.value)


def test_existing_files_still_open_and_a_graph_without_merges_saves_as_before(tmp_path):
    xg = ExperienceGraph.load(EXAMPLE)
    assert len(xg.episodes) == 40 and xg.merged == set()
    xg.save(tmp_path / "x.json")
    assert "merged" not in json.loads((tmp_path / "x.json").read_text())
    xg.merged.add("abc/27_2/full/s0")
    xg.save(tmp_path / "y.json")
    assert ExperienceGraph.load(tmp_path / "y.json").merged == {"abc/27_2/full/s0"}


# values of every JSON type, weighted towards ones that fit the graph's shape (small ints,
# node names, type names), so that damaged files which still load are common too
plausible = (st.integers(0, 4) | st.booleans()
             | st.sampled_from(["inf", "ep0", "ep1", "ep0/s0", "ep0/a1", "ep1/o1", "ep0/r1",
                                "next", "causes", "enables", "failure_leads_to_recovery",
                                "task", "state", "action", "outcome", "recovery", "GRAB",
                                "Timeout", "None", "", "cup"]))
json_values = st.recursive(
    plausible | st.none() | st.integers(-2**70, 2**70) | st.floats(allow_nan=False)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                max_size=3),
    max_leaves=6)


def _places(value, path=()):
    """Every place in a JSON value (as a key path), the value itself included."""
    yield path
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _places(v, (*path, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _places(v, (*path, i))


PLACES = [p for p in _places(GOOD) if p]


def _drop(data: dict, where: tuple) -> dict:
    out = copy.deepcopy(data)
    *path, last = where
    target = out
    for k in path:
        target = target[k]
    del target[last]
    return out


change = (st.tuples(st.just("set"), st.sampled_from(PLACES), json_values)
          | st.tuples(st.just("drop"), st.sampled_from(PLACES), st.none()))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(change, min_size=1, max_size=3))
def test_any_damage_is_a_config_error_or_a_graph_that_retrieves(changes):
    data = GOOD
    for op, where, value in changes:
        try:
            data = _set(data, where, value) if op == "set" else _drop(data, where)
        except (KeyError, IndexError, TypeError):     # an earlier change removed the place
            continue
    folder = Path(tempfile.mkdtemp())
    path = folder / "xp.json"
    path.write_text(json.dumps(data))
    try:
        xg = ExperienceGraph.load(path)
    except ConfigError as exc:
        assert "\n" not in str(exc)
        return
    for retriever in (CCGR(xg), FlatRetriever(xg)):
        retriever.retrieve(CONTEXT, k=3)
        retriever.retrieve({"task": "", "action": None, "objects": [], "error": "None"}, k=3)
    for case in xg.cases:
        xg.case_subgraph(case)
    ExperienceGraph.from_json(xg.to_json())


# -- the snapshot a worker on another machine writes ----------------------------------------
def test_the_shipped_snapshot_is_private_and_checked_on_reuse(tmp_path):
    content = EXAMPLE.read_bytes()
    sha = hashlib.sha256(content).hexdigest()
    planted = Path(tempfile.gettempdir()) / f"hecg-experience-{sha[:16]}.json"
    planted_before = planted.exists()
    if not planted_before:           # where an earlier version looked: someone else's file
        planted.write_text('{"format": "hecg-experience", "version": 1, "episodes": [], '
                           '"nodes": [], "edges": []}')
    try:
        def rows_with(experience: str) -> list[dict]:
            cfgs = episode_configs(["27_2"], ["full"], [0], [0.3], retrieval="ccgr",
                                   experience=experience)
            return [comparable(r) for r in run_sweep(cfgs, LocalPool(1))]

        jobs = [job(c) for c in episode_configs(["27_2"], ["full"], [0], [0.3],
                                                retrieval="ccgr", experience="/elsewhere/x")]
        rows = [comparable(r) for r in run_chunk(jobs, (sha, content))]
        assert rows == rows_with(str(EXAMPLE)) != rows_with(str(tmp_path / "empty.json"))
        from hecg.research.pool import local_snapshot, snapshot_of

        path = snapshot_of(sha)
        assert path is not None
        assert path != planted and path.read_bytes() == content
        assert (path.parent.stat().st_mode & 0o777) == 0o700
        path.write_text("{}")                          # changed behind the worker's back
        again = Path(local_snapshot(sha, content))
        assert again.read_bytes() == content
        with pytest.raises(ConfigError, match="does not match its digest"):
            local_snapshot(sha, content + b" ")
    finally:
        if not planted_before:
            planted.unlink()
