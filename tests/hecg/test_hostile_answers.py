"""Hostile LLM answers: every reader ends in bounded time and memory, never raises.

Issue 12, findings 1 and 2: an answer standing for millions of steps (the 299-byte
alternatives bomb), names of kilobytes of underscores (quadratic for a backtracking regular
expression), and answers of up to 1 MB of any shape go through every reader of answers as
its callers use it: EAI's format read strictly and leniently (:func:`parse_answer`), the
recorded plans (:func:`plan_from_answer`, :func:`load_recorded_plan`, ``hecg run --plans``),
the LLM planner's reader (:func:`read_answer`) and the Phi scorer's (:func:`parse_ratings`).
What cannot be read is a ScriptParsingError with a one-line reason. Timings are measured by
``benchmarks/answer_reading.py``; here the inputs are large enough (1 MB) that a quadratic
reader would run for hours, so a regression fails on the timeout.
"""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecg.cli.main import main
from hecg.envs.virtualhome import VirtualHomeEnv
from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.exceptions import HECGError, PlanError
from hecg.llm.phi import parse_ratings
from hecg.planners.answers import PARSE, read_answer
from hecg.planners.eai_format import (
    MAX_ANSWER_BYTES,
    MAX_ARGS,
    MAX_COMBINATIONS,
    MAX_NAME_CHARS,
    MAX_NAMES,
    MAX_STEPS,
    ParsedAnswer,
    load_outputs,
    load_prompts,
    parse_answer,
)
from hecg.planners.grounder import Grounder, id_hint
from hecg.planners.recorded import load_recorded_plan, plan_from_answer
from tests.hecg.cli_helpers import hecg

TASK = "11_1"
MB = MAX_ANSWER_BYTES
#: The answer of the issue: 299 bytes, 2**24 combinations of alternatives (5.8 GB before).
BOMB = '{"WALK": ["' + "x" * 21 + '"' + ', ["a","b"]' * 24 + "]}"
PROMPT = ("Objects in the scene:\nfloor_lamp, id: 1000, properties: ['HAS_SWITCH']\n"
          "character, id: 65, properties: []\n-----\nNode goals are:\nfloor_lamp is ON\n")
#: The longest reason a reader gives (names are capped at MAX_NAME_CHARS).
MAX_REASON = 2 * MAX_NAME_CHARS + 200


def fill(head: str, unit: str, tail: str = "", size: int = MB) -> str:
    """``head`` + as many ``unit`` as fit in ``size`` UTF-8 bytes + ``tail``."""
    n = (size - len(head.encode()) - len(tail.encode())) // len(unit.encode())
    return head + unit * n + tail


@pytest.fixture(scope="module")
def env() -> VirtualHomeEnv:
    e = VirtualHomeEnv(TASK)
    e.objects()
    return e


@pytest.fixture(scope="module")
def prompts(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("prompts") / "helm_prompts.json"
    path.write_text(json.dumps([{"identifier": TASK, "llm_prompt": PROMPT}]))
    return path


def outputs_file(folder: Path, answer: str, model: str = "hostile") -> Path:
    path = folder / f"{model}_outputs.json"
    path.write_text(json.dumps([{"identifier": TASK, "llm_output": answer}]))
    return path


def one_line(reason: str | None) -> str:
    assert reason, "expected a reason"
    assert "\n" not in reason and len(reason) <= MAX_REASON, reason[:300]
    return reason


def bounded(parsed: ParsedAnswer) -> None:
    """A reading within the caps: a one-line error and no step, or steps within the caps."""
    if parsed.error is not None:
        one_line(parsed.error)
        assert parsed.steps == []
        return
    assert len(parsed.steps) <= MAX_STEPS
    assert sum(len(args) for _, args in parsed.steps) <= MAX_NAMES
    for action, args in parsed.steps:
        assert isinstance(action, str) and len(action) <= MAX_NAME_CHARS
        assert len(args) <= MAX_ARGS
        assert all(isinstance(a, str) and len(a) <= MAX_NAME_CHARS for a in args)


def peak_bytes(fn, *args) -> int:
    """The peak of Python allocations while ``fn(*args)`` runs."""
    tracemalloc.start()
    try:
        fn(*args)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


# Finding 1: the alternatives bomb
###############################################################################


@pytest.mark.timeout(60)
@pytest.mark.parametrize("strict", [True, False])
def test_the_299_byte_bomb_is_refused_without_a_large_allocation(strict):
    assert len(BOMB.encode()) == 299
    a = parse_answer(BOMB, strict=strict)
    assert a.steps == []
    if strict:
        assert "not a list of object names" in one_line(a.error)
    else:
        assert one_line(a.error) == \
            f"the alternatives of WALK stand for more than {MAX_COMBINATIONS} steps"
    assert peak_bytes(parse_answer, BOMB, strict) < 2**20


def test_alternatives_within_the_cap_are_still_one_step_per_combination():
    a = parse_answer('{"WALK": ["x", ["a", "b"], ["c", "d"]]}', strict=False)
    assert a.steps == [("WALK", ["x", "a", "c"]), ("WALK", ["x", "a", "d"]),
                       ("WALK", ["x", "b", "c"]), ("WALK", ["x", "b", "d"])]
    six = '{"WALK": ["x"' + ', ["a","b"]' * 6 + "]}"      # 64 combinations: at the cap
    assert len(parse_answer(six, strict=False).steps) == MAX_COMBINATIONS


@pytest.mark.timeout(60)
def test_the_bomb_is_a_parsing_error_step_of_a_recorded_plan(tmp_path, env, prompts):
    path = outputs_file(tmp_path, BOMB)
    for strict in (True, False):
        plan = load_recorded_plan(path, prompts, TASK, env, strict=strict)
        assert plan.actions == [] and one_line(plan.parse_error)
    ep = start_episode(EpisodeConfig(TASK, "full", plans=str(path), prompts=str(prompts)),
                       record=False)
    ev = ep.executor.step()
    assert ev.report.type == "ScriptParsingError"
    assert "more than 64 steps" in ev.observation["message"]


@pytest.mark.timeout(120)
def test_hecg_run_with_the_bomb_records_a_parsing_error_and_changes_no_file(tmp_path, prompts):
    path = outputs_file(tmp_path, BOMB)
    before = path.read_bytes()
    proc = hecg("run", "--task", TASK, "--plans", path, "--prompts", prompts,
                "--sessions", tmp_path / "sessions", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr          # the goal is not reached
    assert proc.stderr == ""
    assert "ScriptParsingError" in proc.stdout
    assert path.read_bytes() == before
    sessions = list((tmp_path / "sessions").iterdir())
    assert len(sessions) == 1 and sessions[0].suffix == ".jsonl"      # no temporary file
    assert "more than 64" in sessions[0].read_text()


# Finding 2: long names and large answers
###############################################################################


@pytest.mark.timeout(60)
@pytest.mark.parametrize("size", [8 * 1024, 32 * 1024])
def test_a_name_of_kilobytes_of_underscores_is_refused(size, env, prompts):
    name = "a" + "_" * size + "x"
    answer = json.dumps({"WALK": [name]})
    for strict in (True, False):
        a = parse_answer(answer, strict=strict)
        assert a.steps == [] and f"a name of {size + 2:,} characters" in one_line(a.error)
    prompt = load_prompts(prompts)[TASK]
    for strict in (True, False):
        assert plan_from_answer(answer, env, strict=strict, prompt=prompt).parse_error
    # the LLM planner's schema, and the grounder fed the name directly (its alternatives)
    r = read_answer(json.dumps({"steps": [{"action": "WALK", "objects": [name]}]}), env)
    assert r.error_type == PARSE and not r.usable
    assert Grounder(env, prompt, strict=False).candidates(name) is None
    assert Grounder(env, prompt, strict=False).ground([("WALK", [name])])[0].args[0][1] == -1


@pytest.mark.timeout(60)
def test_the_id_hint_scan_is_linear_on_runs_of_underscores():
    # the regular expression it replaces needed hours for this
    assert id_hint("a" + "_" * MB + "x") is None
    assert id_hint("cup" + "_" * MB + "(12)") == ("cup", 12)
    assert id_hint("_" * MB + "7") is None


def test_names_with_an_id_still_ground_to_that_instance(env):
    g = Grounder(env, None, strict=False)
    assert g.candidates("floor_lamp_(1000)") == ("floor_lamp", [1000])
    assert g.candidates("floor lamp #1000") == ("floor_lamp", [1000])


SHAPES = {   # name: (answer, what the lenient reader says, or None when it reads steps)
    "one string": (fill('{"WALK": ["', "x", '"]}'), "characters (at most 256)"),
    "unclosed string": (fill("{'WALK': ['", "x"), "ends before its first complete item"),
    "multibyte string": (fill('{"WALK": ["', "\u00e9", '"]}'), "characters (at most 256)"),
    "huge key": (fill('{"a', "_", 'x": ["sink"]}'), "characters (at most 256)"),
    "deep lists": (fill("", "["), "nests too deeply"),
    "deep objects": (fill("", '{"a":'), "nests too deeply"),
    "deep tuples": (fill("{'WALK': ", "("), "nests too deeply"),
    "many steps": (fill("{", '"WALK": ["sink"], ', '"WALK": ["sink"]}'), "more than 500 steps"),
    "many steps lenient": (fill("{", "'WALK': ['sink'] "), "more than 10000 values"),
    "many names": (fill('{"WALK": ["a"', ', "b"', "]}"), "more than 64 object names"),
    "many alternatives": (fill('{"WALK": ["x"', ', ["a","b"]', "]}"), "more than 64"),
    "several lists": (fill('{"WALK": [', '["a"], ', '["a"]]}'), "more than 500 steps"),
    "one-key objects": (fill("[", '{"WALK": ["a"]}, ', "]"), "more than 10000 values"),
    "many values": (fill("[", "a,"), "more than 10000 values"),
    "extra commas": (fill("{'WALK': ['a'", ",", "]}"), None),
    "numbers": (fill('{"WALK": ["a"', ", 1", "]}"), None),
    "long number": (fill('{"WALK": [', "1", "]}"), "more than 4300 digits"),
    "escapes": (fill("{'WALK': ['", "\\q", "']}"), "characters (at most 256)"),
    "lone surrogates": (fill('{"WALK": ["', "\\ud800", '"]}'), "characters (at most 256)"),
    "comments": (fill("{", "# a comment\n", '"WALK": ["sink"]}'), None),
    "whitespace": (fill("{", " ", "}"), None),
    "too large": ("{" + " " * MB + "}", "too large"),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("shape", list(SHAPES))
def test_a_1_mb_answer_of_any_shape_is_read_or_refused_in_one_line(shape, env):
    answer, reason = SHAPES[shape]
    assert len(answer.encode("utf-8", "surrogatepass")) <= MB or shape == "too large"
    bounded(parse_answer(answer, strict=True))
    lenient = parse_answer(answer, strict=False)
    bounded(lenient)
    if reason is None:
        assert lenient.error is None
    else:
        assert reason in one_line(lenient.error)
    plan = plan_from_answer(answer, env, strict=False)
    assert plan.parse_error == lenient.error
    assert len(plan.actions) <= MAX_NAMES + MAX_STEPS
    r = read_answer(answer, env)
    assert r.error_type in (PARSE, "ActionNameMismatch", None)
    assert len(r.actions) <= MAX_NAMES + MAX_STEPS
    assert all(one_line(p) for p in r.problems[:3])
    assert set(parse_ratings(answer, ["option1"]).values()) <= {0.0}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("shape", ["many alternatives", "several lists", "many steps lenient"])
def test_1_mb_answers_allocate_a_bounded_amount(shape):
    answer, _ = SHAPES[shape]
    assert peak_bytes(parse_answer, answer, False) < 64 * 2**20


@pytest.mark.timeout(60)
def test_our_plan_schema_over_the_caps_is_a_parsing_error(env):
    step = {"action": "WALK", "objects": ["floor_lamp"]}
    many = json.dumps({"steps": [step] * (MAX_STEPS + 1)})
    alts = json.dumps({"steps": [dict(step, alternatives=["cup"] * (MAX_ARGS + 1))]})
    deep = '{"steps": [' + "[" * 100_000
    for answer, reason in ((many, "more than 500 steps"), (alts, "more than 64 objects"),
                           (deep, "nests too deeply"), ("1" * 5000, "")):
        r = read_answer(answer, env)
        assert r.error_type == PARSE and not r.usable and r.actions == []
        assert reason in one_line(r.problems[0])
    ok = read_answer(json.dumps({"steps": [step] * MAX_STEPS}), env)
    assert ok.usable and len(ok.actions) == MAX_STEPS


def test_numbers_json_cannot_convert_are_unreadable_not_a_crash():
    big = "1" * 5000
    for strict in (True, False):
        answer = '{"WALK": [' + big + "]}"
        assert "more than 4300 digits" in one_line(parse_answer(answer, strict).error)
    lenient = parse_answer("{'WALK': [" + big + "]}", strict=False)
    assert "more than 4300 digits" in one_line(lenient.error)
    assert parse_ratings('{"option1": ' + big + "}", ["option1"]) == {"option1": 0.0}
    # an integer too large for a float is refused by the JSON reader: no rating, as NaN
    assert parse_ratings('{"option1": 1' + "0" * 400 + "}", ["option1"]) == {"option1": 0.0}
    assert parse_ratings('{"option1": NaN}', ["option1"]) == {"option1": 0.0}
    assert parse_ratings("[" * 100_000, ["option1"]) == {"option1": 0.0}


# Files of answers and prompts
###############################################################################


@pytest.mark.parametrize("content,reason", [
    ("[" * 100_000, "nested too deeply"),
    ('[{"identifier": "11_1", "llm_output": ' + "1" * 5000 + "}]", "4300 digits"),
    (b'[{"identifier": "11_1", "llm_output": "\xff"}]', "not UTF-8"),
    ('[{"identifier": [1, 2], "llm_output": "{}"}]', "not a task id"),
])
def test_hostile_answer_files_are_one_line_plan_errors(tmp_path, content, reason):
    path = tmp_path / "m_outputs.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(PlanError, match=reason) as err:
        load_outputs(path)
    one_line(str(err.value))


def test_hostile_prompt_lines_are_skipped(tmp_path):
    text = ("Objects in the scene:\n"
            f"cup, id: {'9' * 5000}, properties: []\n"
            f"{'a' * 10_000}, id: 3, properties: []\n"
            f"sink, id: 9, properties: {'[' * 300}{']' * 300}\n"
            f"bowl, id: 5, properties: [{'1, ' * 100_000}]\n"
            "plate, id: 4, properties: ['GRABBABLE']\n-----")
    path = tmp_path / "helm_prompts.json"
    path.write_text(json.dumps([{"identifier": TASK, "llm_prompt": text}]))
    assert load_prompts(path)[TASK].objects == (
        ("sink", 9, ()), ("bowl", 5, ()), ("plate", 4, ("GRABBABLE",)))


def test_hecg_run_with_a_hostile_answers_file_is_one_error_line(tmp_path, capsys):
    path = tmp_path / "m_outputs.json"
    path.write_text("[" * 100_000)
    before = path.read_bytes()
    status = main(["run", "--task", TASK, "--plans", str(path), "--no-session", "-q"])
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("hecg: error: ") and "nested too deeply" in err
    assert path.read_bytes() == before and sorted(tmp_path.iterdir()) == [path]


# Every reader, on any text (property-based)
###############################################################################

TOKENS = ['{', '}', '[', ']', '(', ')', ',', ':', ' ', '\n', '"WALK"', "'sink'", '"a"', '"',
          "'", '1', '-2.5e3', '1' * 30, 'null', 'None', 'True', 'WALK', 'cup_(3)', '#c\n',
          '//c\n', '\\', '\\u00e9', '\\ud800', '\\q', '```json\n', '```', '"steps"',
          '"action"', '"objects"', '\ud800', '\u00e9', 'NaN', 'Infinity', '"option1"']
jsonish = st.lists(st.sampled_from(TOKENS), max_size=60).map("".join)
any_text = st.text(st.characters(min_codepoint=0, max_codepoint=0x10FFFF), max_size=200)
names = st.text("abc_ ()#0123456789\u00e9", max_size=12)
argument = st.recursive(names, lambda inner: st.lists(inner, max_size=4), max_leaves=12)
eai_answers = st.lists(st.tuples(st.sampled_from(["WALK", "GRAB", "PUTIN", " walk", "FLY"]),
                                 st.one_of(argument, st.none(), st.integers())),
                       max_size=8).map(
    lambda steps: "{" + ", ".join(f"{json.dumps(a)}: {json.dumps(v)}" for a, v in steps) + "}")
answers = st.one_of(jsonish, any_text, eai_answers)
FAST = settings(max_examples=150, deadline=3000,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FAST
@given(text=answers, strict=st.booleans())
def test_parse_answer_reads_any_text_within_the_caps(text, strict):
    bounded(parse_answer(text, strict=strict))


@FAST
@given(text=answers, strict=st.booleans())
def test_recorded_plans_and_the_llm_reader_read_any_text(env, text, strict):
    plan = plan_from_answer(text, env, strict=strict)
    assert plan.parse_error is None or one_line(plan.parse_error)
    assert len(plan.actions) <= MAX_NAMES + MAX_STEPS
    r = read_answer(text, env)
    assert r.error_type in (PARSE, "ActionNameMismatch", None)
    assert len(r.actions) <= MAX_NAMES + MAX_STEPS
    assert all(one_line(p) for p in r.problems[:3])


@FAST
@given(text=st.one_of(answers, st.binary(max_size=100)))
def test_parse_ratings_reads_any_text(text):
    ratings = parse_ratings(text, ["option1", "option2"])
    assert set(ratings) == {"option1", "option2"}
    assert all(0.0 <= v <= 1.0 for v in ratings.values())


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=20)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(["identifier", "llm_output",
                                                             "llm_prompt", "x"]), inner,
                                            max_size=4)),
    max_leaves=20)
records = st.lists(st.fixed_dictionaries(
    {"identifier": st.one_of(st.text(max_size=8), st.integers(), json_values),
     "llm_output": st.one_of(answers, json_values),
     "llm_prompt": st.one_of(st.just(PROMPT), any_text, jsonish.map(
         lambda t: f"Objects in the scene:\n{t}, id: 3, properties: [{t}]\n---"), json_values)}),
    max_size=4)
files = st.one_of(records.map(json.dumps), json_values.map(json.dumps), jsonish,
                  st.binary(max_size=200))


@FAST
@given(content=files)
def test_answer_and_prompt_files_load_or_raise_a_project_error(tmp_path, content):
    path = tmp_path / "m_outputs.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")
    for load in (load_outputs, load_prompts):
        try:
            loaded = load(path)
        except HECGError as exc:
            assert "\n" not in str(exc) and len(str(exc)) <= MAX_REASON + len(str(path))
            continue
        assert all(isinstance(k, str) and len(k) <= MAX_NAME_CHARS for k in loaded)
        if load is load_outputs:
            assert all(isinstance(v, str) for v in loaded.values())
