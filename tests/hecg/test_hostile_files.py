"""Files from strangers, a full disk, threads: issue 12, findings 5, 6, 8 (the session
writer) and 9 (fields of the wrong kind, a full disk, output files, no hard links).

Every test feeds the hostile input through the real command (``hecg.cli.main.main`` in this
process, so that a full disk or a filesystem without hard links can be simulated) or the
real API, and checks: at most one line on stderr, the exit status, no traceback, the files
that must not change byte for byte the same, no temporary file left behind.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from hecg.cli.main import main
from hecg.exceptions import SessionCorruptError, SessionError
from hecg.records import session as session_mod
from hecg.records.annotations import Annotation, annotations_path, append_annotation
from hecg.records.results import ResultsWriter
from hecg.records.session import SessionWriter, encode_line, read_session
from hecg.research.replay import check_session

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
TASK = "27_2"
BIG_INT = b"9" * 5000                 # more digits than int() reads
DEEP = b"[" * 100_000 + b"]" * 100_000  # deeper than the parser recurses


# -- helpers --------------------------------------------------------------------------------
def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones included) and its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def no_temporary_files(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if p.name.startswith(".") or ".tmp" in p.name]
    assert not left, f"temporary files left: {left}"


def cli(capsys, *args) -> tuple[int, str, str]:
    """``hecg ARGS`` in this process: (exit status, stdout, stderr)."""
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def one_error(rc: int, err: str, *needles: str) -> str:
    """The one error line of a failed command, holding every needle."""
    assert rc == 2, f"exit status {rc}, stderr {err!r}"
    assert "Traceback" not in err
    # (bench's progress bar goes to stderr too: it is no error line)
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("bench ━")]
    assert len(lines) == 1, f"expected one error line, got:\n{err}"
    assert lines[0].startswith("hecg: error:"), lines[0]
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    return lines[0]


def example_lines() -> list[bytes]:
    return EXAMPLE.read_bytes().split(b"\n")[:-1]


def write_lines(path: Path, lines: list[bytes], end: bytes = b"\n") -> bytes:
    data = b"\n".join(lines) + end
    path.write_bytes(data)
    return data


def with_event(line: bytes, **fields) -> bytes:
    rec = json.loads(line)
    rec["event"].update(fields)
    return encode_line(rec)


@pytest.fixture
def session_copy(tmp_path) -> Path:
    path = tmp_path / "s.jsonl"
    shutil.copyfile(EXAMPLE, path)
    return path


# -- finding 5: JSON that the standard library cannot read ------------------------------------
@pytest.mark.parametrize("damage", ["big-int", "deep"])
@pytest.mark.parametrize("check", [False, True], ids=["replay", "check"])
def test_replay_of_a_session_line_with_a_huge_number_or_deep_nesting(capsys, session_copy,
                                                                     damage, check):
    lines = example_lines()
    lines[4] = (lines[4][:-1] + b',"x":' + BIG_INT + b"}") if damage == "big-int" \
        else (lines[4][:-1] + b',"x":' + DEEP + b"}")
    data = write_lines(session_copy, lines)
    rc, out, err = cli(capsys, "replay", session_copy, *(["--check"] if check else []))
    line = one_error(rc, err, "s.jsonl", "line 5")
    assert "UTF-8" not in line
    assert ("4300 digits" in line) if damage == "big-int" else ("nested too deeply" in line)
    assert session_copy.read_bytes() == data
    no_temporary_files(session_copy.parent)


def test_a_huge_number_on_the_last_line_is_an_error_a_torn_line_is_not(capsys, session_copy):
    lines = example_lines()
    data = write_lines(session_copy, [*lines[:-1], lines[-1][:-1] + b',"x":' + BIG_INT + b"}"])
    one_error(*cli(capsys, "replay", session_copy)[::2], "line 20", "4300 digits")
    assert session_copy.read_bytes() == data
    write_lines(session_copy, [*lines[:-1], lines[-1][:-10]], end=b"")   # torn: dropped
    rc, out, err = cli(capsys, "replay", session_copy)
    assert rc == 0 and err == "" and "torn last line dropped" in out


@pytest.mark.parametrize("body", [DEEP, b'{"format": "hecg-plan-graph", "version": ' + BIG_INT
                                  + b"}"], ids=["deep", "big-int"])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_plan_graph_file_with_a_huge_number_or_deep_nesting(capsys, tmp_path, monkeypatch, body,
                                                            command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "g.json").write_bytes(body)
    args = ["validate", "g.json"] if command == "validate" else \
        ["run", "--task", TASK, "--graph", "g.json", "-q"]
    rc, out, err = cli(capsys, *args)
    one_error(rc, err, "g.json", "not valid JSON")
    assert listing(tmp_path) == {"g.json": body}


@pytest.mark.parametrize("damage", ["big-int", "deep", "header"])
def test_bench_resume_of_a_damaged_results_file(capsys, tmp_path, monkeypatch, damage):
    monkeypatch.chdir(tmp_path)
    with ResultsWriter(tmp_path / "r.jsonl", {"episodes": 1}) as w:
        w.write({"key": "a", "state": "DONE"})
    lines = (tmp_path / "r.jsonl").read_bytes().split(b"\n")[:-1]
    bad = b'{"key": "b", "steps": ' + (BIG_INT if damage == "big-int" else DEEP) + b"}"
    data = b"\n".join([DEEP] + lines[1:] if damage == "header" else [*lines, bad]) + b"\n"
    (tmp_path / "r.jsonl").write_bytes(data)
    rc, out, err = cli(capsys, "bench", "--limit", "1", "--variants", "full", "--no-sessions",
                       "--results", "r.jsonl", "--resume")
    one_error(rc, err, "r.jsonl")
    assert listing(tmp_path) == {"r.jsonl": data}


@pytest.mark.parametrize("body", [b"\xff\xfe27_2\n", b"27_2\n" + b"x" * (17 * 2**20)],
                         ids=["not-utf8", "too-large"])
def test_bench_with_an_unreadable_task_file(capsys, tmp_path, monkeypatch, body):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tasks.txt").write_bytes(body)
    one_error(*cli(capsys, "bench", "--tasks", "tasks.txt", "--variants", "full",
                   "--no-sessions")[::2], "task file tasks.txt")
    assert listing(tmp_path) == {"tasks.txt": body}


@pytest.mark.parametrize("what", ["annotations", "mcap"])
def test_export_with_a_damaged_annotation_file(capsys, session_copy, what):
    pytest.importorskip("mcap")
    ann = annotations_path(session_copy)
    ann.write_bytes(b'{"format": "hecg-annotation", "version": 1, "step": ' + BIG_INT + b"}\n"
                    + DEEP + b"\n")
    before = listing(session_copy.parent)
    rc, out, err = cli(capsys, "export", what, session_copy, "--out", session_copy.parent / "x")
    one_error(rc, err, "annotations.jsonl", "line 1", "4300 digits")
    assert listing(session_copy.parent) == before


def test_hecg_tui_replay_of_a_session_line_with_a_huge_number(capsys, session_copy):
    pytest.importorskip("textual")
    from workbench.tui.app import main as tui_main

    lines = example_lines()
    lines[2] = lines[2][:-1] + b',"x":' + BIG_INT + b"}"
    data = write_lines(session_copy, lines)
    rc = tui_main(["replay", str(session_copy)])
    out, err = capsys.readouterr()
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith("hecg-tui: error:") and "line 3" in err and "UTF-8" not in err
    assert session_copy.read_bytes() == data


# -- finding 6: lone surrogates -----------------------------------------------------------------
def test_a_lone_surrogate_is_recorded_and_reads_back_the_same(tmp_path):
    path = tmp_path / "s.jsonl"
    with SessionWriter(path, {"task_id": "t", "answer": "\ud800 [bold]x[/] é"}) as w:
        w.write_step({"index": 0, "note": "\udfff"})
        w.write("llm", {"response": "ok \ud83d"})
    s = read_session(path)
    assert s.header["answer"] == "\ud800 [bold]x[/] é"
    assert s.steps[0]["note"] == "\udfff" and s.records[1]["response"] == "ok \ud83d"
    assert s.complete and listing(tmp_path).keys() == {"s.jsonl"}
    path.read_bytes().decode("utf-8")           # the file is valid UTF-8 throughout


def test_lines_without_surrogates_are_written_as_before():
    """Normal sessions keep their bytes: non-ASCII text is written as UTF-8, not escaped."""
    assert encode_line({"a": "é"}) == '{"a":"é"}'.encode()
    for line in example_lines():
        assert encode_line(json.loads(line)) == line


def test_replay_prints_a_session_holding_a_lone_surrogate(capsys, session_copy):
    lines = example_lines()
    footer = json.loads(lines[-1])
    footer["status"] = "odd \ud800 answer"
    lines[-1] = encode_line(footer)
    data = write_lines(session_copy, lines)
    rc, out, err = cli(capsys, "replay", session_copy)
    assert rc == 0 and err == "" and "18 steps" in out
    rc, out, err = cli(capsys, "replay", session_copy, "--check", "-q")
    assert rc == 0 and err == "" and "replay check passed" in out
    assert session_copy.read_bytes() == data


def test_example_sessions_replay_unchanged(capsys):
    before = EXAMPLE.read_bytes()
    rc, out, err = cli(capsys, "replay", EXAMPLE, "--check", "-q")
    assert rc == 0 and err == "" and "18 steps, every decision and state hash matches" in out
    assert EXAMPLE.read_bytes() == before


@pytest.mark.parametrize("fail", ["bad-value", "full-disk"])
def test_a_failed_header_write_leaves_no_file(tmp_path, monkeypatch, fail):
    if fail == "bad-value":
        with pytest.raises(TypeError):
            SessionWriter(tmp_path / "s.jsonl", {"x": object()})
    else:
        monkeypatch.setattr(os, "write", _no_space)
        with pytest.raises(SessionError, match="no space left"):
            SessionWriter(tmp_path / "s.jsonl", {"x": "\ud800"})
    assert listing(tmp_path) == {}


# -- finding 8: the session writer and threads --------------------------------------------------
def test_threads_writing_while_another_closes_never_write_after_the_footer(tmp_path):
    path = tmp_path / "s.jsonl"
    w = SessionWriter(path, {"task_id": "t"})
    refused = []

    def writer(k):
        for i in range(100_000):      # until the footer is there
            try:
                w.write_step({"thread": k, "i": i, "pad": "x" * 200})
            except SessionError:
                refused.append(k)
                return

    threads = [threading.Thread(target=writer, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    while w.steps_written < 20:
        pass
    w.close({"status": "quit"})
    for t in threads:
        t.join()
    s = read_session(path)
    assert s.complete and not s.torn and s.footer["status"] == "quit"
    assert s.records[-1]["type"] == "footer" and s.footer["steps"] == len(s.steps)
    assert sorted(refused) == [0, 1, 2, 3]
    with pytest.raises(SessionError, match="closed"):
        w.write_step({"late": True})
    assert listing(tmp_path).keys() == {"s.jsonl"}


def test_closing_while_a_step_is_being_written_puts_the_footer_after_it(tmp_path, monkeypatch):
    path = tmp_path / "s.jsonl"
    w = SessionWriter(path, {"task_id": "t"})
    inside = threading.Event()
    real = session_mod.write_all

    def slow_disk(fd, data):
        if b'"type":"step"' in data and not inside.is_set():
            inside.set()
            time.sleep(0.3)          # the step's line is on its way to the disk
        return real(fd, data)

    monkeypatch.setattr(session_mod, "write_all", slow_disk)
    t = threading.Thread(target=w.write_step, args=({"index": 0},))
    t.start()
    assert inside.wait(5)
    w.close({"status": "quit"})
    t.join(5)
    s = read_session(path)
    assert [r["type"] for r in s.records] == ["step", "footer"] and s.footer["steps"] == 1


def test_quitting_the_workbench_during_a_long_step_leaves_a_readable_session(tmp_path):
    """What ``hecg-tui`` does on quit (``LiveDriver.close`` from the UI thread) while the
    worker is still inside a step: the step is not recorded, the footer is last."""
    pytest.importorskip("textual")
    from hecg.episodes.episode import EpisodeConfig
    from workbench.driver import LiveDriver

    d = LiveDriver.start(EpisodeConfig(TASK, seed=1, fault_rate=0.3), tmp_path)
    d.step()
    recorder = d.ex.observers[0]
    inside, release = threading.Event(), threading.Event()
    real = recorder.on_step

    def slow(ev, ex):            # a long step: the model still thinking
        inside.set()
        release.wait(10)
        real(ev, ex)

    recorder.on_step = slow
    result = {}

    def worker():
        try:
            d.step()
        except SessionError as exc:   # the worker's own handler (HECGError) takes it
            result["error"] = str(exc)

    t = threading.Thread(target=worker)
    t.start()
    assert inside.wait(10) and d.in_flight
    d.close("interrupted")           # the app quitting
    release.set()
    t.join(10)
    assert "closed" in result["error"]
    s = read_session(d.session_path)
    assert s.complete and not s.torn and s.footer["status"] == "interrupted"
    assert len(s.steps) == 1 and s.records[-1]["type"] == "footer"
    assert s.footer["steps"] == 1                # the steps in the file, not those run
    assert check_session(d.session_path) == 1
    no_temporary_files(tmp_path)


# -- finding 9: fields of the wrong kind ----------------------------------------------------------
def _index_list(lines):
    lines[3] = with_event(lines[3], index=[1, 2])
    return lines, "event.index"


def _kind_dict(lines):
    lines[3] = with_event(lines[3], kind={"a": 1})
    return lines, "event.kind"


def _score_p_string(lines):
    rec = json.loads(lines[4])
    rec["event"]["scores"][0]["p"] = "high"
    lines[4] = encode_line(rec)
    return lines, "event.scores[0].p"


def _retrieved_list(lines):
    lines[4] = with_event(lines[4], retrieved=[[1, 2]])
    return lines, "event.retrieved"


def _no_node(lines):
    rec = json.loads(lines[3])
    del rec["event"]["node"]
    lines[3] = encode_line(rec)
    return lines, "'event.node'"


def _config_seed(lines):
    rec = json.loads(lines[0])
    rec["config"]["seed"] = "one"
    lines[0] = encode_line(rec)
    return lines, "config.seed"


def _graph_node_rules(lines):
    rec = json.loads(lines[0])
    rec["plan_graph"]["nodes"][0]["rules"] = 5
    lines[0] = encode_line(rec)
    return lines, "rules"


WRONG_KINDS = {"index-list": (_index_list, False), "kind-object": (_kind_dict, False),
               "score-p-string": (_score_p_string, False),
               "retrieved-list": (_retrieved_list, False), "no-node": (_no_node, False),
               "config-seed": (_config_seed, True), "graph-rules": (_graph_node_rules, True)}


# plain replay prints the logged steps: it reads no config and no plan graph
@pytest.mark.parametrize("name, check", [
    (name, check) for name in sorted(WRONG_KINDS) for check in (False, True)
    if check or not WRONG_KINDS[name][1]])
def test_replay_of_a_step_or_header_field_of_the_wrong_kind(capsys, session_copy, name, check):
    edit, _ = WRONG_KINDS[name]
    lines, needle = edit(example_lines())
    data = write_lines(session_copy, lines)
    rc, out, err = cli(capsys, "replay", session_copy, *(["--check"] if check else []))
    line = one_error(rc, err, "s.jsonl", needle)
    assert "line" in line
    assert session_copy.read_bytes() == data


def test_mcap_export_of_an_infinite_wall_time(capsys, session_copy):
    pytest.importorskip("mcap")
    lines = example_lines()
    lines[5] = with_event(lines[5], wall_s="inf")
    data = write_lines(session_copy, lines)
    out = session_copy.parent / "s.mcap"
    rc, _, err = cli(capsys, "export", "mcap", session_copy, "--out", out)
    one_error(rc, err, "line 6", "wall_s")
    assert listing(session_copy.parent) == {"s.jsonl": data}


@pytest.mark.parametrize("field, value", [("comment", 5), ("node", {}), ("step", [1, 2]),
                                          ("author", None)])
@pytest.mark.parametrize("fmt", ["jsonl", "csv"])
def test_annotation_field_of_the_wrong_kind(capsys, session_copy, field, value, fmt):
    good = Annotation("sid", 1, "n1", "comment", comment="fine").to_json()
    ann = annotations_path(session_copy)
    ann.write_bytes(json.dumps(good).encode() + b"\n"
                    + json.dumps({**good, field: value}).encode() + b"\n")
    before = listing(session_copy.parent)
    rc, _, err = cli(capsys, "export", "annotations", session_copy, "--format", fmt,
                     "--out", session_copy.parent / f"x.{fmt}")
    one_error(rc, err, "annotations.jsonl: line 2", repr(field))
    assert listing(session_copy.parent) == before


@pytest.mark.parametrize("field, value", [("seed", "x"), ("goal", [1]), ("executed", "abc"),
                                          ("emc_pairs", [["a"]])])
def test_bench_resume_of_a_row_field_of_the_wrong_kind(capsys, tmp_path, monkeypatch, field,
                                                       value):
    monkeypatch.chdir(tmp_path)
    with ResultsWriter(tmp_path / "r.jsonl", {"episodes": 1}) as w:
        w.write({"key": "a", "task_id": TASK, field: value})
    data = (tmp_path / "r.jsonl").read_bytes()
    rc, _, err = cli(capsys, "bench", "--limit", "1", "--variants", "full", "--no-sessions",
                     "--results", "r.jsonl", "--resume")
    one_error(rc, err, "r.jsonl: line 2", field)
    assert listing(tmp_path) == {"r.jsonl": data}


@pytest.mark.parametrize("node", [{"id": "n0", "index": [1, 2]}, {"id": {}},
                                  {"id": "n0", "eps": "x"}, {"id": "n0", "o_hat": [5]},
                                  {"id": "n0", "action": {"name": "WALK", "args": [[1]]}}])
def test_validate_a_plan_graph_node_of_the_wrong_kind(capsys, tmp_path, monkeypatch, node):
    monkeypatch.chdir(tmp_path)
    text = json.dumps({"format": "hecg-plan-graph", "nodes": [node], "edges": []})
    (tmp_path / "g.json").write_text(text)
    one_error(*cli(capsys, "validate", "g.json")[::2], "g.json", "bad node")
    assert (tmp_path / "g.json").read_text() == text


# -- finding 9: a full disk ---------------------------------------------------------------------
def _no_space(fd, data):
    raise OSError(errno.ENOSPC, "No space left on device")


def _fill_after(monkeypatch, n_lines: int):
    """The session writer's disk: ``n_lines`` lines go through, half of the next one is
    written and then the disk is full."""
    real, calls = session_mod.write_all, [0]

    def write_all(fd, data):
        calls[0] += 1
        if calls[0] <= n_lines:
            return real(fd, data)
        if calls[0] == n_lines + 1:
            os.write(fd, bytes(data)[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(session_mod, "write_all", write_all)


def test_hecg_run_on_a_full_disk(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _fill_after(monkeypatch, 4)          # the header and three steps
    rc, out, err = cli(capsys, "run", "--task", TASK, "--fault-rate", "0.3", "--seed", "1",
                       "-q", "--sessions", "s")
    one_error(rc, err, "no space left on the device")
    monkeypatch.undo()
    (path,) = (tmp_path / "s").iterdir()
    s = read_session(path)             # readable: the cut-off line is gone
    assert len(s.steps) == 3 and not s.complete and not s.torn
    assert check_session(path) == 3
    no_temporary_files(tmp_path)


def test_bench_results_on_a_full_disk_then_resume(capsys, tmp_path, monkeypatch):
    from hecg.records.results import read_results

    monkeypatch.chdir(tmp_path)
    real, calls = ResultsWriter._append, [0]

    def append(self, data):          # the header and one row go through, then half a row
        calls[0] += 1
        if calls[0] <= 2:
            return real(self, data)
        os.write(self._fd, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ResultsWriter, "_append", append)
    args = ["bench", "--limit", "1", "--variants", "flat,full", "--seeds", "1",
            "--no-sessions", "--no-tables", "--results", "r.jsonl"]
    one_error(*cli(capsys, *args)[::2], "r.jsonl", "no space left on the device")
    monkeypatch.setattr(ResultsWriter, "_append", real)
    r = read_results(tmp_path / "r.jsonl")
    assert len(r.rows) == 1 and not r.torn
    rc, out, err = cli(capsys, *args, "--resume")
    assert rc == 0 and "error" not in err and "resumed: 1 of 2" in out
    assert len(read_results(tmp_path / "r.jsonl").rows) == 2
    no_temporary_files(tmp_path)


def test_the_workbench_worker_survives_a_full_disk(tmp_path, monkeypatch):
    pytest.importorskip("textual")
    from tests.workbench.tui_helpers import FAILING, SIZE, live_app, press, run
    from workbench.tui.screens.live import LiveScreen

    app = live_app(tmp_path, **FAILING)
    notes = []

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s")
            _fill_after(monkeypatch, 0)
            await press(pilot, "s")
            await press(pilot, "s")             # the next key still answers
            assert isinstance(app.screen, LiveScreen) and app.is_running
            notes.extend(n.message for n in app._notifications)
            monkeypatch.undo()

    run(go())
    assert sum("no space left on the device" in n for n in notes) == 2, notes
    s = read_session(next(tmp_path.glob("*.jsonl")))
    assert len(s.steps) == 1 and not s.torn
    no_temporary_files(tmp_path)


def test_annotating_on_a_full_disk_keeps_the_file_as_it_was(session_copy, monkeypatch):
    from hecg.exceptions import AnnotationError

    path = append_annotation(session_copy, Annotation("s", 0, "n0", "transition_good"))
    before = path.read_bytes()
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: real(fd, bytes(data)[:7]) and _no_space(
        fd, data))
    with pytest.raises(AnnotationError, match="no space left"):
        append_annotation(session_copy, Annotation("s", 1, "n1", "transition_bad"))
    monkeypatch.undo()
    assert path.read_bytes() == before
    append_annotation(session_copy, Annotation("s", 1, "n1", "transition_bad"))   # not torn


# -- finding 9: output files ----------------------------------------------------------------------
@pytest.mark.parametrize("target", ["session", "annotations", "other-session"])
@pytest.mark.parametrize("command", ["graph", "export-annotations", "export-mcap", "bench-json"])
def test_output_options_never_replace_a_recorded_file(capsys, tmp_path, monkeypatch, target,
                                                      command):
    if command == "export-mcap":
        pytest.importorskip("mcap")
    monkeypatch.chdir(tmp_path)
    shutil.copyfile(EXAMPLE, tmp_path / "a.jsonl")
    shutil.copyfile(EXAMPLE, tmp_path / "b.jsonl")
    append_annotation(tmp_path / "a.jsonl", Annotation("s", 0, "n0", "transition_good"))
    append_annotation(tmp_path / "b.jsonl", Annotation("s", 0, "n0", "transition_good"))
    out = {"session": "a.jsonl", "annotations": "a.annotations.jsonl",
           "other-session": "b.annotations.jsonl"}[target]
    args = {"graph": ["graph", "--task", TASK, "--out", out],
            "export-annotations": ["export", "annotations", "a.jsonl", "--out", out],
            "export-mcap": ["export", "mcap", "a.jsonl", "--out", out],
            "bench-json": ["bench", "--limit", "1", "--variants", "full", "--no-sessions",
                           "--json", out]}[command]
    before = listing(tmp_path)
    one_error(*cli(capsys, *args)[::2], out)
    assert listing(tmp_path) == before


@pytest.mark.parametrize("command", ["graph", "export-annotations"])
def test_an_output_write_that_fails_leaves_the_old_file_and_no_temporary(capsys, tmp_path,
                                                                        monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    shutil.copyfile(EXAMPLE, tmp_path / "a.jsonl")
    append_annotation(tmp_path / "a.jsonl", Annotation("s", 0, "n0", "transition_good"))
    (tmp_path / "out.txt").write_text("old output\n")
    before = listing(tmp_path)
    monkeypatch.setattr(os, "fsync", lambda fd: _no_space(fd, b""))
    args = ["graph", "--task", TASK, "--out", "out.txt"] if command == "graph" else \
        ["export", "annotations", "a.jsonl", "--format", "csv", "--out", "out.txt"]
    one_error(*cli(capsys, *args)[::2], "out.txt", "no space left on the device")
    monkeypatch.undo()
    assert listing(tmp_path) == before


def test_graph_out_is_written_whole(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "g.json").write_text("old")
    rc, out, err = cli(capsys, "graph", "--task", TASK, "--out", "g.json")
    assert rc == 0 and err == ""
    assert json.loads((tmp_path / "g.json").read_text())["format"] == "hecg-plan-graph"
    assert listing(tmp_path).keys() == {"g.json"}


# -- finding 9: filesystems without hard links ----------------------------------------------------
@pytest.mark.parametrize("code", [errno.EPERM, errno.ENOTSUP, errno.EXDEV, errno.EMLINK])
def test_sessions_are_recorded_where_there_are_no_hard_links(capsys, tmp_path, monkeypatch,
                                                             code):
    monkeypatch.chdir(tmp_path)

    def no_link(src, dst, *a, **kw):
        raise OSError(code, os.strerror(code), str(src), None, str(dst))

    monkeypatch.setattr(os, "link", no_link)
    rc, out, err = cli(capsys, "run", "--task", TASK, "--fault-rate", "0.3", "--seed", "1",
                       "-q", "--sessions", "s")
    assert rc in (0, 1) and err == ""
    monkeypatch.undo()
    (path,) = (tmp_path / "s").iterdir()
    assert read_session(path).complete and check_session(path) > 0
    no_temporary_files(tmp_path)


def test_without_hard_links_an_existing_session_is_never_overwritten(tmp_path, monkeypatch):
    monkeypatch.setattr(os, "link", lambda *a, **kw: _no_links())
    path = tmp_path / "s.jsonl"
    with SessionWriter(path, {"task_id": "t"}):
        pass
    data = path.read_bytes()
    w = SessionWriter.__new__(SessionWriter)   # the name is taken between the check and create
    w._path, w._session_id = path, "x"
    with pytest.raises(SessionError, match="exists"):
        w._create(b"{}\n")
    assert path.read_bytes() == data and listing(tmp_path).keys() == {"s.jsonl"}


def _no_links():
    raise OSError(errno.EPERM, "Operation not permitted")


def test_a_session_whose_header_is_damaged_is_named_by_line(session_copy):
    lines = example_lines()
    lines[0] = lines[0].replace(b'"version":1', b'"version":' + BIG_INT)
    data = write_lines(session_copy, lines)
    with pytest.raises(SessionCorruptError, match="line 1"):
        read_session(session_copy)
    assert session_copy.read_bytes() == data


def test_a_session_of_a_negative_seed_still_replays(capsys, tmp_path, monkeypatch):
    """The checks of a header's config refuse what no run writes, nothing a run may write."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = cli(capsys, "run", "--task", TASK, "--fault-rate", "0.3", "--seed", "-1",
                       "-q", "--sessions", "s")
    assert rc in (0, 1) and err == ""
    (path,) = (tmp_path / "s").iterdir()
    rc, out, err = cli(capsys, "replay", path, "--check", "-q")
    assert rc == 0 and err == "" and "replay check passed" in out
