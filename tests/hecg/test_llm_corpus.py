"""A corpus of malformed LLM answers: real broken ones recorded from public models, and
generated ones. Reading never crashes, and each answer gets its error-matrix class."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecg.envs.virtualhome import VirtualHomeEnv, action_vocabulary, gold_program
from hecg.planners.answers import NAMES, PARSE, read_answer
from hecg.planners.eai_format import load_outputs, parse_answer
from hecg.planners.llm import task_prompt

_BESIDE = Path(__file__).resolve().parents[3] / "shared" / "data" / "eai-action-sequencing"
_DATA = Path(os.environ.get("HECG_EAI_DATA") or
             (_BESIDE if _BESIDE.is_dir() else "/work/shared/data/eai-action-sequencing"))
OUTPUTS = _DATA / "outputs"
CLASSES = {PARSE, NAMES}
PER_MODEL = 12


def _real_broken() -> list[tuple[str, str, str, str]]:
    """(model, task, answer, what is broken): answers a strict reader rejects, and answers
    naming actions outside the vocabulary, a few per model, in file order."""
    vocab = action_vocabulary()
    out = []
    for path in sorted(OUTPUTS.glob("*_outputs.json")):
        unreadable, unknown = [], []
        for task, answer in load_outputs(path).items():
            parsed = parse_answer(answer, strict=True)
            if parsed.error is not None:
                unreadable.append((path.name, task, answer, "unreadable"))
            elif any(a not in vocab for a, _ in parsed.steps):
                unknown.append((path.name, task, answer, "unknown action"))
        out += unreadable[:PER_MODEL] + unknown[:PER_MODEL]
    return out


REAL = _real_broken() if OUTPUTS.is_dir() else []


@pytest.mark.skipif(not REAL, reason="the recorded EAI outputs are not beside the checkout")
def test_the_real_corpus_is_large_and_varied():
    assert len(REAL) >= 50
    assert {what for *_, what in REAL} == {"unreadable", "unknown action"}
    assert len({m for m, *_ in REAL}) >= 4


@pytest.mark.parametrize("model,task,answer,what", REAL,
                         ids=[f"{m.split('_')[0]}-{t}" for m, t, *_ in REAL])
def test_real_broken_answers_are_classified(model, task, answer, what):
    r = read_answer(answer, VirtualHomeEnv(task), task_prompt(task))
    assert r.error_type in CLASSES, (r.error_type, r.problems)
    assert r.problems
    if what == "unreadable":
        assert r.error_type == PARSE or not r.usable or any("read with" in n for n in r.notes)
    else:
        assert r.error_type == NAMES
    if not r.usable:
        assert r.feedback().startswith("Your answer ")


# -- generated answers ---------------------------------------------------------------------------

ENV = VirtualHomeEnv("27_2")
PROMPT = task_prompt("27_2")
GOOD = {"steps": [{"action": a.name, "objects": [c for c, _ in a.args], "expected": "",
                   "alternatives": []} for a in gold_program("27_2")]}
GOOD_TEXT = json.dumps(GOOD)
# names no action or object is close to (so no fuzzy repair can rescue them)
NONSENSE = st.text(alphabet="QXZJ", min_size=6, max_size=10)


@st.composite
def truncated(draw):
    n = draw(st.integers(1, len(GOOD_TEXT) - 2))
    return GOOD_TEXT[:n], "truncated"


@st.composite
def unknown_action(draw):
    d = json.loads(GOOD_TEXT)
    k = draw(st.integers(0, len(d["steps"]) - 1))
    d["steps"][k]["action"] = draw(NONSENSE)
    return json.dumps(d), "unknown action"


@st.composite
def unknown_object(draw):
    d = json.loads(GOOD_TEXT)
    k = draw(st.sampled_from([i for i, s in enumerate(d["steps"]) if s["objects"]]))
    d["steps"][k]["objects"][0] = draw(NONSENSE).lower()
    return json.dumps(d), "unknown object"


@st.composite
def not_json(draw):
    words = draw(st.lists(st.sampled_from(["Sure", "here", "is", "the", "plan", "robot",
                                           "walk", "to", "the", "machine", ":", "."]),
                          min_size=0, max_size=12))
    return " ".join(words), "no json"


@st.composite
def wrong_shape(draw):
    value = draw(st.one_of(
        st.just({"steps": []}), st.just([]), st.just({"steps": "WALK"}),
        st.integers(), st.just({"steps": [{"action": 3, "objects": ["sink"]}]}),
        st.just({"steps": [{"action": "WALK", "objects": [[["sink"]]]}]}),
        st.just({"WALK": [None, 1, {"x": 2}]}),
        st.recursive(st.none(), lambda c: st.lists(c, max_size=2), max_leaves=6)))
    return json.dumps(value), "wrong shape"


@st.composite
def noise(draw):
    return draw(st.text(max_size=200)), "noise"


ANSWERS = st.one_of(truncated(), unknown_action(), unknown_object(), not_json(),
                    wrong_shape(), noise())


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(ANSWERS)
def test_generated_malformed_answers_are_classified(case):
    text, kind = case
    r = read_answer(text, ENV, PROMPT)
    assert r.error_type in CLASSES | {None}
    if kind in ("unknown action", "unknown object"):
        assert r.error_type == NAMES and not r.usable and r.problems
    elif kind in ("no json",):
        assert r.error_type == PARSE and not r.usable
    elif kind == "truncated":
        # a cut answer is either unreadable or read by repairing its tail
        assert r.error_type in CLASSES
    if r.error_type is None:
        assert r.usable and r.actions


def test_the_good_answer_is_clean():
    r = read_answer(GOOD_TEXT, ENV, PROMPT)
    assert r.error_type is None and r.usable and r.actions == gold_program("27_2")
