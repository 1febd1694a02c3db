"""Property tests of the readers added since the first hardening pass (issue 31): world
profiles, operator files, policy files, a session header's ``policy`` / ``world`` /
``config`` blocks, and the rows of an experience store. Each is made from a valid one
mutated at random (the values of :mod:`tests.hecg.test_fuzz_readers`, plus special
files, huge integers, lone surrogates and NUL bytes in paths); whatever it holds, the
reader and what consumes it either work or raise one of the project's errors.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import tomllib
from functools import cache
from types import SimpleNamespace
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from hecg.exceptions import HECGError
from tests.hecg.test_fuzz_readers import EXAMPLE, FUZZ, REPO, damage_bytes, folder, mutate

DATA = REPO / "hecg" / "data"
#: what a path in a file may name besides a plain file
PATHS = ["/dev/zero", "/dev/null", "/etc/passwd", "\ud800.tsv", "a\x00b.tsv", "", "realistic",
         "x" * 5000, str(DATA / "error_matrix.tsv")]
paths_st = st.sampled_from(PATHS)


def toml_text(value: Any) -> str:
    """``value`` (a table of tables) as TOML text, for what TOML can hold; JSON otherwise
    (not TOML: the reader must refuse it in one line)."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int | float):
            return repr(v) if v == v and abs(v) != float("inf") else "nan"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {scalar(x)}" for k, x in v.items()) + "}"
        raise TypeError
    try:
        out = []
        for section, table in value.items():
            out.append(f"[{json.dumps(section)}]")
            for k, v in table.items():
                out.append(f"{json.dumps(k)} = {scalar(v)}")
        return "\n".join(out) + "\n"
    except (TypeError, AttributeError, ValueError):
        return json.dumps(value, ensure_ascii=False)


def with_paths(value: Any, data) -> Any:
    """``value`` with, at one drawn place that holds a string, a drawn special path."""
    if isinstance(value, dict) and value and data.draw(st.booleans()):
        k = data.draw(st.sampled_from(sorted(value, key=str)))
        if isinstance(value[k], dict):
            value[k] = with_paths(value[k], data)
        else:
            value[k] = data.draw(paths_st)
    return value


# -- world profiles and operator files --------------------------------------------------------
@cache
def world_data() -> dict:
    return tomllib.loads((DATA / "worlds" / "realistic.toml").read_text())


@cache
def operator_data() -> dict:
    return tomllib.loads((DATA / "operators" / "careful.toml").read_text())


@FUZZ
@given(st.data(), st.sampled_from(["world", "operator"]))
def test_mutated_world_and_operator_files(data, kind):
    from hecg.core.operator import load_rules
    from hecg.envs.world import load_world

    base = world_data() if kind == "world" else operator_data()
    value = with_paths(mutate(base, data), data)
    tmp = folder()
    try:
        path = tmp / f"{kind}.toml"
        path.write_bytes(damage_bytes(toml_text(value).encode("utf-8", "surrogatepass"), data))
        try:
            if kind == "world":
                w = load_world(path)
                w.budget_s([SimpleNamespace(name=n) for n in ("WALK", "GRAB", "OPEN")] * 50)
            else:
                load_rules(path)
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


# -- policy files -----------------------------------------------------------------------------
POLICY = {"alpha": 1.5, "beta": 1.0, "temperature": 0.5, "handler_cost": {"retry": 0.2},
          "value_table": [["Timeout", "wait_retry", 0, 0.6]], "max_replans": 3,
          "signatures": None, "likelihoods": "realistic"}


@FUZZ
@given(st.data())
def test_mutated_policy_files(data):
    from hecg.core.emc import ErrorMatrix
    from hecg.core.params import PolicyParams
    from tests.hecg.test_fuzz_readers import dumps

    value = with_paths(mutate(POLICY, data), data)
    if data.draw(st.booleans()):
        value = {"format": "hecg-policy", "version": 1, "params": value}
    tmp = folder()
    try:
        path = tmp / "p.json"
        path.write_bytes(damage_bytes(dumps(value), data))
        try:
            ErrorMatrix.for_params(PolicyParams.load(path))
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


# -- a session header's policy, world and config blocks ----------------------------------------
@FUZZ
@given(st.data(), st.sampled_from(["policy", "world", "config"]))
def test_mutated_session_header_blocks(data, block):
    from hecg.learning.outcomes import session_configs
    from hecg.records.session import read_session
    from hecg.research.replay import SessionReplayer, session_config
    from tests.hecg.test_fuzz_readers import dumps

    lines = EXAMPLE.read_bytes().split(b"\n")[:-1]
    header = json.loads(lines[0])
    start = {"policy": POLICY, "world": {"emc": {"likelihoods": "realistic"},
                                          "durations": {"default": 1.0}},
             "config": header["config"]}[block]
    header[block] = with_paths(mutate(start, data), data)
    if data.draw(st.booleans()):
        header["tables"] = data.draw(st.one_of(
            st.dictionaries(paths_st, st.text(max_size=20), max_size=2),
            st.sampled_from([None, [], "x", {"a": 1}])))
    lines[0] = dumps(header)
    tmp = folder()
    try:
        path = tmp / "s.jsonl"
        path.write_bytes(b"\n".join(lines) + b"\n")
        try:
            s = read_session(path)
            session_config(s)
            session_configs([path])
            SessionReplayer.open(path)
        except HECGError:
            pass
    finally:
        shutil.rmtree(tmp)


# -- experience store rows --------------------------------------------------------------------
STORE_VALUES = st.one_of(st.none(), st.integers(-2**63, 2**63 - 1), st.floats(),
                         st.text(max_size=20), st.binary(max_size=12),
                         st.sampled_from(["null", "[]", "{}", '{"step": "x"}', "[" * 5000,
                                          "²", "nan", '{"a": ' + "1" * 5000 + "}"]))


@cache
def store_bytes() -> bytes:
    from hecg.ccgr.share import import_json

    tmp = folder()
    try:
        import_json(REPO / "sessions" / "examples" / "experience.json", tmp / "x.sqlite")
        con = sqlite3.connect(tmp / "x.sqlite")
        con.execute("PRAGMA journal_mode = DELETE")
        con.close()
        return (tmp / "x.sqlite").read_bytes()
    finally:
        shutil.rmtree(tmp)


@FUZZ
@given(st.data())
def test_mutated_store_rows(data):
    from hecg.ccgr.store import open_experience

    table, columns = data.draw(st.sampled_from([
        ("meta", ["value"]), ("episodes", ["task", "success", "steps", "node_lo", "node_hi"]),
        ("nodes", ["id", "attrs"]), ("edges", ["u", "v", "kind"]),
        ("cases", ["outcome", "action", "objects", "error", "attempt", "handler", "worked"]),
        ("merged", ["name"])]))
    column = data.draw(st.sampled_from(columns))
    value = data.draw(STORE_VALUES)
    tmp = folder()
    try:
        path = tmp / "x.sqlite"
        path.write_bytes(store_bytes())
        con = sqlite3.connect(path)
        rowid = data.draw(st.integers(1, 3))
        try:
            with con:
                con.execute(f"UPDATE {table} SET {column} = ? WHERE rowid = ?", (value, rowid))
        except sqlite3.IntegrityError:          # (a NOT NULL column: SQLite keeps it)
            pass
        con.close()
        try:
            xp = open_experience(path)
            xp.to_graph()
            for case in xp.cases[:5]:
                xp.case_subgraph(case)
            xp.close()
        except (HECGError, sqlite3.DatabaseError):   # the command line says it in one line
            pass
    finally:
        shutil.rmtree(tmp)


@pytest.mark.parametrize("value", [10**400, -(10**400)])
def test_a_header_value_too_large_for_a_float(tmp_path, value):
    from hecg.records.session import read_session
    from hecg.research.replay import session_config

    lines = EXAMPLE.read_bytes().split(b"\n")[:-1]
    header = json.loads(lines[0])
    header["config"]["fault_rate"] = value
    lines[0] = json.dumps(header).encode()
    (tmp_path / "s.jsonl").write_bytes(b"\n".join(lines) + b"\n")
    with pytest.raises(HECGError):
        session_config(read_session(tmp_path / "s.jsonl"))
