"""``hecg`` on bad input: one clear error line, a non-zero exit, nothing on disk lost.

Every test runs the real ``hecg`` command in a subprocess, in a folder that already holds
a ``sessions/`` folder with earlier sessions; that folder must come out byte for byte the
same.
"""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest

from tests.hecg.cli_helpers import hecg, one_error_line

TASK = "27_2"


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# -- fixtures -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A sessions folder holding two recorded sessions."""
    root = tmp_path_factory.mktemp("earlier")
    for seed in ("1", "2"):
        proc = hecg("run", "--task", TASK, "--fault-rate", "0.3", "--seed", seed, "-q",
                    cwd=root)
        assert proc.returncode == 0, proc.stderr
    files = sorted((root / "sessions").glob("*.jsonl"))
    assert len(files) == 2
    return root / "sessions"


@pytest.fixture(scope="module")
def plan_graph(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("graph")
    proc = hecg("graph", "--task", TASK, cwd=root)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.fixture
def work(tmp_path, earlier) -> Path:
    """tmp_path with a copy of the earlier sessions in its default ``sessions/`` folder."""
    shutil.copytree(earlier, tmp_path / "sessions")
    return tmp_path


def check_failure(proc, work: Path, before: dict[str, bytes], *needles: str) -> str:
    line = one_error_line(proc)
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    assert snapshot(work / "sessions") == before, "the sessions folder changed"
    return line


def test_sessions_fixture_is_not_empty(earlier):
    before = snapshot(earlier)
    assert len(before) == 2 and all(before.values())


# -- plan graph files -----------------------------------------------------------------------
def _dangling(g: dict) -> dict:
    g["edges"].append({"source": "n0", "target": "ghost", "kind": "main"})
    return g


def _unknown_action(g: dict) -> dict:
    next(n for n in g["nodes"] if n["id"] == "n1")["action"]["name"] = "FLY"
    return g


def _both(g: dict) -> dict:
    return _unknown_action(_dangling(g))


def _unknown_edge_kind(g: dict) -> dict:
    g["edges"].append({"source": "n0", "target": "n1", "kind": "sideways"})
    return g


def _negative_eps(g: dict) -> dict:
    next(n for n in g["nodes"] if n["id"] == "n1")["eps"] = -1
    return g


def _eps_over_max(g: dict) -> dict:
    node = next(n for n in g["nodes"] if n["id"] == "n2")
    node["eps"], node["eps_max"] = 0.5, 0.2
    return g


BAD_GRAPH_TEXT = {
    "not-json": ("{nodes: [", "not valid JSON"),
    "empty-file": ("", "not valid JSON"),
    "json-list": ("[1, 2, 3]", "not a plan graph"),
    "json-string": ('"plan"', "not a plan graph"),
    "json-other-object": ('{"nodes": [], "edges": []}', "not a plan graph"),
    "bad-node": ('{"format": "hecg-plan-graph", "nodes": [{"id": "a", "eps": "x"}]}',
                 "bad node"),
}

INVALID_GRAPHS = {
    "dangling-edge": (_dangling, ["ghost"]),
    "unknown-action": (_unknown_action, ["FLY"]),
    "dangling-and-unknown": (_both, ["ghost", "FLY"]),
    "unknown-edge-kind": (_unknown_edge_kind, ["sideways"]),
    "negative-eps": (_negative_eps, ["node 'n1': eps -1 must be at least 0"]),
    "eps-over-eps-max": (_eps_over_max, ["node 'n2': eps_max 0.2 must be at least eps (0.5)"]),
}


def _graph_commands(path: str) -> list[list[str]]:
    return [["run", "--task", TASK, "--graph", path], ["validate", path]]


@pytest.mark.parametrize("which", ["run", "validate"])
@pytest.mark.parametrize("name", sorted(BAD_GRAPH_TEXT))
def test_malformed_graph_file(work, name, which):
    text, needle = BAD_GRAPH_TEXT[name]
    (work / "bad.json").write_text(text)
    before = snapshot(work / "sessions")
    cmd = _graph_commands("bad.json")[which == "validate"]
    check_failure(hecg(*cmd, cwd=work), work, before, needle)
    assert (work / "bad.json").read_text() == text


@pytest.mark.parametrize("which", ["run", "validate"])
def test_graph_file_not_utf8(work, which):
    (work / "bad.json").write_bytes(b"\xff\xfe\x00{")
    before = snapshot(work / "sessions")
    cmd = _graph_commands("bad.json")[which == "validate"]
    check_failure(hecg(*cmd, cwd=work), work, before, "bad.json")


@pytest.mark.parametrize("which", ["run", "validate"])
def test_graph_file_missing(work, which):
    before = snapshot(work / "sessions")
    cmd = _graph_commands("nowhere.json")[which == "validate"]
    check_failure(hecg(*cmd, cwd=work), work, before, "nowhere.json")


@pytest.mark.parametrize("which", ["run", "validate"])
@pytest.mark.parametrize("name", sorted(INVALID_GRAPHS))
def test_invalid_graph_lists_problems(work, plan_graph, name, which):
    make, needles = INVALID_GRAPHS[name]
    (work / "bad.json").write_text(json.dumps(make(copy.deepcopy(plan_graph))))
    before = snapshot(work / "sessions")
    cmd = _graph_commands("bad.json")[which == "validate"]
    line = check_failure(hecg(*cmd, cwd=work), work, before, "invalid plan graph", *needles)
    if len(needles) > 1:
        assert ";" in line  # every problem, on the one line


@pytest.mark.parametrize("text", [
    '{"format": "hecg-plan-graph", "nodes": 5}',
    '{"format": "hecg-plan-graph", "version": "one"}',
])
def test_graph_with_wrong_field_types(work, text):
    (work / "bad.json").write_text(text)
    before = snapshot(work / "sessions")
    check_failure(hecg("validate", "bad.json", cwd=work), work, before)


def test_valid_graph_passes(work, plan_graph):
    (work / "good.json").write_text(json.dumps(plan_graph))
    proc = hecg("validate", "good.json", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert "valid" in proc.stdout
    proc = hecg("run", "--task", TASK, "--graph", "good.json", "-q", "--sessions", "new",
                cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert len(list((work / "new").glob("*.jsonl"))) == 1


def test_a_graph_made_for_another_task_is_refused(work, plan_graph):
    (work / "g.json").write_text(json.dumps(plan_graph))
    before = snapshot(work / "sessions")
    check_failure(hecg("run", "--task", "11_1", "--graph", "g.json", "-q", cwd=work), work,
                  before, "g.json was made for task 27_2, not 11_1")


# -- unknown task ids -----------------------------------------------------------------------
def test_unknown_task_run(work):
    before = snapshot(work / "sessions")
    proc = hecg("run", "--task", "99999_9", cwd=work)
    check_failure(proc, work, before, "99999_9")


def test_unknown_task_graph(work):
    before = snapshot(work / "sessions")
    proc = hecg("graph", "--task", "nope", "--out", "g.json", cwd=work)
    check_failure(proc, work, before, "nope")
    assert not (work / "g.json").exists()


def test_unknown_task_bench(work):
    (work / "tasks.txt").write_text(f"# some tasks\n{TASK}\n99999_9\n\nnope  # typo\n")
    before = snapshot(work / "sessions")
    proc = hecg("bench", "--tasks", "tasks.txt", "--sessions", "sessions/bench", "--json",
                "b.json", cwd=work)
    check_failure(proc, work, before, "99999_9", "nope")
    assert not (work / "b.json").exists()


def test_bench_task_file_problems(work):
    before = snapshot(work / "sessions")
    check_failure(hecg("bench", "--tasks", "absent.txt", cwd=work), work, before, "absent.txt")
    (work / "empty.txt").write_text("# nothing\n\n")
    check_failure(hecg("bench", "--tasks", "empty.txt", cwd=work), work, before, "empty.txt")


# -- bad options ----------------------------------------------------------------------------
BAD_OPTIONS = {
    "fault-rate-2": (["run", "--task", TASK, "--fault-rate", "2"], "--fault-rate"),
    "fault-rate-abc": (["run", "--task", TASK, "--fault-rate", "abc"], "--fault-rate"),
    "bench-fault-rate-2": (["bench", "--limit", "1", "--fault-rate", "2"], "--fault-rate"),
    "fault-rates-sweep": (["bench", "--limit", "1", "--fault-rates", "0.1,1.5"],
                          "--fault-rates"),
    "hardware-rate": (["run", "--task", TASK, "--hardware-rate", "-0.1"], "--hardware-rate"),
    "seeds-5-1": (["bench", "--limit", "1", "--seeds", "5-1"], "--seeds"),
    "seeds-empty": (["bench", "--limit", "1", "--seeds", ","], "--seeds"),
    "seeds-text": (["bench", "--limit", "1", "--seeds", "one"], "--seeds"),
    "variants-nope": (["bench", "--limit", "1", "--variants", "nope"], "nope"),
    "variants-mixed": (["bench", "--limit", "1", "--variants", "full,nope"], "nope"),
    "variant-run": (["run", "--task", TASK, "--variant", "nope"], "--variant"),
    "faults-bogus": (["run", "--task", TASK, "--faults", "bogus=0.1"], "bogus"),
    "faults-not-number": (["run", "--task", TASK, "--faults", "grasp_slip=x"], "grasp_slip"),
    "faults-no-rate": (["run", "--task", TASK, "--faults", "timeout"], "timeout"),
    "faults-too-high": (["run", "--task", TASK, "--faults", "timeout=2"], "timeout"),
    "bench-faults-bogus": (["bench", "--limit", "1", "--faults", "bogus=0.1"], "bogus"),
    "unknown-flag": (["run", "--task", TASK, "--frobnicate"], "--frobnicate"),
    "unknown-command": (["frobnicate"], "frobnicate"),
    "no-command": ([], "hecg: error"),
    "missing-task": (["run"], "--task"),
    "missing-task-graph": (["graph"], "--task"),
    "seed-text": (["run", "--task", TASK, "--seed", "x"], "--seed"),
    "threshold-scale-0": (["run", "--task", TASK, "--threshold-scale", "0"], "threshold"),
    "bench-threshold-scale": (["bench", "--limit", "1", "--threshold-scale", "-1"],
                              "--threshold-scale"),
    "workers-0": (["bench", "--limit", "1", "--workers", "0"], "--workers"),
    "workers-negative": (["bench", "--limit", "1", "--workers", "-3"], "--workers"),
    "limit-0": (["bench", "--limit", "0", "--no-sessions"], "--limit"),
    "limit-negative": (["bench", "--limit", "-2", "--no-sessions"], "--limit"),
    # (a missing folder is created only inside the working folder)
    "json-folder-missing": (["bench", "--limit", "1", "--json", "/nonexist-hecg/no/such/b.json"],
                            "--json"),
    "json-is-folder": (["bench", "--limit", "1", "--variants", "full", "--json", "sessions"],
                       "--json"),
    "graph-out-unwritable": (["graph", "--task", TASK, "--out", "/nonexist-hecg/no/such/g.json"],
                             "no/such/g.json"),
    "replay-no-file": (["replay"], "session"),
}


@pytest.mark.parametrize("name", sorted(BAD_OPTIONS))
def test_bad_option(work, name):
    args, needle = BAD_OPTIONS[name]
    if args and args[0] in ("run", "bench") and "--no-sessions" not in args:
        args = [*args, "--sessions", "sessions"]
    before = snapshot(work / "sessions")
    proc = hecg(*args, cwd=work, timeout=60)
    check_failure(proc, work, before, needle)
    assert proc.stdout.strip() == ""
    assert sorted(p.name for p in work.iterdir()) == ["sessions"]


def test_bad_option_with_default_sessions_folder(work):
    """Without --sessions the default folder is ``sessions/`` under the working directory."""
    before = snapshot(work / "sessions")
    for args in (["run", "--task", TASK, "--fault-rate", "2"],
                 ["run", "--task", "99999_9"],
                 ["bench", "--limit", "1", "--variants", "nope"]):
        check_failure(hecg(*args, cwd=work), work, before)
    assert sorted(p.name for p in work.iterdir()) == ["sessions"]


@pytest.mark.parametrize("cmd", ["run", "bench"])
def test_sessions_option_is_a_file(work, cmd):
    (work / "afile").write_text("keep me\n")
    before = snapshot(work / "sessions")
    args = (["run", "--task", TASK, "-q"] if cmd == "run"
            else ["bench", "--limit", "1", "--variants", "full"])
    check_failure(hecg(*args, "--sessions", "afile", cwd=work), work, before, "afile")
    assert (work / "afile").read_text() == "keep me\n"


def test_good_command_adds_a_session_and_keeps_the_rest(work):
    """The counterpart of the failures above: a good run only adds its own file."""
    before = snapshot(work / "sessions")
    proc = hecg("run", "--task", TASK, "--fault-rate", "0.2", "--seed", "3", "-q", cwd=work)
    assert proc.returncode == 0, proc.stderr
    after = snapshot(work / "sessions")
    new = set(after) - set(before)
    assert len(new) == 1
    assert {k: after[k] for k in before} == before


def test_tasks_lists_ids(work):
    proc = hecg("tasks", TASK, cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == TASK


def test_help_and_version(work):
    proc = hecg("--version", cwd=work)
    assert proc.returncode == 0 and proc.stdout.startswith("hecg ")
    proc = hecg("run", "--help", cwd=work)
    assert proc.returncode == 0 and "--fault-rate" in proc.stdout
