"""Property tests of the readers of files from strangers (issue 12): sessions, plan graphs,
results and annotations, made from valid records mutated at random (fields of random
kinds, random JSON values, deep nesting, integers of thousands of digits, lone
surrogates, random bytes, cut lines). Whatever the file holds, a reader and what consumes
its records either work or raise one of the project's errors, in bounded time.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecg.core.graph import PlanGraph, validate
from hecg.exceptions import HECGError
from hecg.records.annotations import Annotation, annotations_path, read_annotation_file
from hecg.records.results import ResultsWriter, read_results
from hecg.records.session import encode_line, read_session

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"

#: examples per property (``HECG_FUZZ_EXAMPLES=5000`` explores more, with a random seed)
EXAMPLES = int(os.environ.get("HECG_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=3000, derandomize="HECG_FUZZ_EXAMPLES" not in
                os.environ, suppress_health_check=[HealthCheck.too_slow,
                                                   HealthCheck.data_too_large])

#: JSON text no ``json.dumps`` writes: it goes into the file as it is
RAW = {
    "@deep@": "[" * 50_000 + "]" * 50_000,
    "@open@": "{\"a\":" * 3000 + "1" + "}" * 3000,
    "@bigint@": "9" * 5000,
    "@negbig@": "-" + "1" * 4400,
    "@bigfloat@": "1" + "0" * 400 + ".5e99999",
    "@nan@": "NaN",
    "@inf@": "-Infinity",
}

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-2**70, max_value=2**70),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=20), st.sampled_from(["inf", "-inf", "nan", "\ud800", "[bold]x[/]",
                                           "\x1b]0;t\x07", "", "n0", "action", "replan",
                                           "main", "fb", "DONE", "27_2"]),
    st.sampled_from(sorted(RAW)))
json_values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


def dumps(value: Any) -> bytes:
    """One JSON line; the :data:`RAW` tokens become their raw text."""
    try:
        line = encode_line(value) if isinstance(value, dict) else json.dumps(value).encode()
    except (TypeError, ValueError):
        line = json.dumps(value, ensure_ascii=True).encode()
    for token, raw in RAW.items():
        line = line.replace(json.dumps(token).encode(), raw.encode())
    return line


def paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """Every place in a JSON value (keys and list positions), the value itself first."""
    out = [prefix]
    if isinstance(value, dict):
        for k, v in value.items():
            out += paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:4]):
            out += paths(v, (*prefix, i))
    return out


def mutate(value: Any, data) -> Any:
    """A copy of ``value`` with one place replaced, removed, or left, drawn from ``data``."""
    value = json.loads(json.dumps(value))
    where = data.draw(st.sampled_from(paths(value)[:400]))
    how = data.draw(st.sampled_from(["replace", "replace", "delete", "keep"]))
    if how == "keep":
        return value
    if not where:
        return data.draw(json_values) if how == "replace" else {}
    parent = value
    for k in where[:-1]:
        parent = parent[k]
    if how == "delete":
        del parent[where[-1]]
    else:
        parent[where[-1]] = data.draw(json_values)
    return value


def damage_bytes(data_bytes: bytes, data) -> bytes:
    """Random bytes put in, cut out or the file cut short."""
    how = data.draw(st.sampled_from(["none", "none", "insert", "cut", "truncate"]))
    if how == "none" or not data_bytes:
        return data_bytes
    i = data.draw(st.integers(0, len(data_bytes)))
    if how == "insert":
        return data_bytes[:i] + data.draw(st.binary(min_size=1, max_size=8)) + data_bytes[i:]
    if how == "cut":
        return data_bytes[:i] + data_bytes[i + data.draw(st.integers(1, 40)):]
    return data_bytes[:i]


def folder() -> Path:
    return Path(tempfile.mkdtemp(prefix="hecg-fuzz-"))


# -- sessions -------------------------------------------------------------------------------------
def consume_session(path: Path) -> None:
    """Everything that reads a session: replay's checks, the steps printed, the exports."""
    from rich.console import Console

    from hecg.cli.commands import print_step
    from hecg.records.export import annotation_rows
    from hecg.research.replay import session_config, session_graph, step_events

    s = read_session(path)
    console = Console(file=io.StringIO(), width=120)
    for ev in step_events(s):
        print_step(ev, console)
    session_config(s)
    validate(session_graph(s))
    annotation_rows([path])


@FUZZ
@given(st.data())
def test_mutated_session_lines(data):
    lines = EXAMPLE.read_bytes().split(b"\n")[:-1]
    k = data.draw(st.integers(0, len(lines) - 1))
    lines[k] = dumps(mutate(json.loads(lines[k]), data))
    tmp = folder()
    try:
        path = tmp / "s.jsonl"
        path.write_bytes(damage_bytes(b"\n".join(lines) + b"\n", data))
        try:
            consume_session(path)
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


@settings(max_examples=8, deadline=10_000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutated_session_steps_replay_or_fail_in_one_error(data):
    """``--check`` re-executes the mutated log and a fork continues it: a mismatch or a
    damaged record is an error of the project, never another exception."""
    from hecg.research.replay import check_session, fork

    lines = EXAMPLE.read_bytes().split(b"\n")[:-1]
    k = data.draw(st.integers(1, len(lines) - 2))
    lines[k] = dumps(mutate(json.loads(lines[k]), data))
    tmp = folder()
    try:
        (tmp / "s.jsonl").write_bytes(b"\n".join(lines) + b"\n")
        try:
            check_session(tmp / "s.jsonl")
        except HECGError:
            pass
        try:
            _, writer = fork(tmp / "s.jsonl", data.draw(st.integers(0, 4)), tmp / "forks")
            writer.close()
            read_session(writer.path)
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


# -- plan graphs ----------------------------------------------------------------------------------
@cache
def example_graph() -> dict:
    return json.loads(EXAMPLE.read_bytes().split(b"\n")[0])["plan_graph"]


@FUZZ
@given(st.data())
def test_mutated_plan_graph_files(data):
    from hecg.core.graph import to_dot, to_mermaid
    from hecg.envs.virtualhome import action_vocabulary

    text = damage_bytes(dumps(mutate(example_graph(), data)), data)
    tmp = folder()
    try:
        (tmp / "g.json").write_bytes(text)
        try:
            g = PlanGraph.read(tmp / "g.json")
            if not validate(g, action_vocabulary()):
                to_dot(g), to_mermaid(g), g.main_path()
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


@FUZZ
@given(json_values)
def test_plan_graph_from_any_json_value(value):
    try:
        validate(PlanGraph.from_json(value))
    except HECGError:
        pass


# -- results --------------------------------------------------------------------------------------
@cache
def example_row() -> dict:
    from hecg.episodes.episode import EpisodeConfig, run_episode
    from hecg.records.results import episode_key

    cfg = EpisodeConfig("27_2", seed=1, fault_rate=0.3)
    row = run_episode(cfg, record=False).to_json()
    return {**row, "threshold_scale": 1.0, "key": episode_key(cfg)}


@FUZZ
@given(st.data())
def test_mutated_results_files(data):
    """What ``bench --resume`` does with the file: read it, take the rows it resumes, and
    build the summaries and the paper's tables from them."""
    from rich.console import Console

    from hecg.research.bench import aggregate
    from hecg.research.report import paper_tables, print_reports

    tmp = folder()
    try:
        path = tmp / "r.jsonl"
        with ResultsWriter(path, {"episodes": 1, "sessions": None}) as w:
            w.write(example_row())
        lines = path.read_bytes().split(b"\n")[:-1]
        k = data.draw(st.integers(0, len(lines) - 1))
        lines[k] = dumps(mutate(json.loads(lines[k]), data))
        path.write_bytes(damage_bytes(b"\n".join(lines) + b"\n", data))
        try:
            r = read_results(path)
            rows = [r.episode_row(key) for key in r.rows]
            if rows:
                aggregate(rows)
                print_reports(paper_tables(rows), Console(file=io.StringIO(), width=200))
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


# -- annotations ----------------------------------------------------------------------------------
@FUZZ
@given(st.data())
def test_mutated_annotation_files(data):
    from hecg.records.export import annotation_rows, export_annotations

    good = [Annotation("sid", 1, "n1", "emc_wrong", right_class="Timeout", comment="c"),
            Annotation("sid", 2, "n2", "comment", comment="late")]
    lines = [a.line().rstrip(b"\n") for a in good]
    k = data.draw(st.integers(0, len(lines) - 1))
    lines[k] = dumps(mutate(json.loads(lines[k]), data))
    tmp = folder()
    try:
        session = tmp / "s.jsonl"
        shutil.copyfile(EXAMPLE, session)
        annotations_path(session).write_bytes(damage_bytes(b"\n".join(lines) + b"\n", data))
        try:
            read_annotation_file(annotations_path(session))
            annotation_rows([session])
            export_annotations([session], "csv", tmp / "out.csv")
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


@pytest.mark.parametrize("value", [None, [], "x", 5, {"format": "hecg-annotation"}])
def test_annotation_from_json_of_a_non_record(value):
    with pytest.raises(HECGError):
        Annotation.from_json(value)
