"""workbench.jumps: the next / previous failure, escalation, override, EMC mismatch and
annotated step, on sessions that have each."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.records.annotations import Annotation, append_annotation
from hecg.records.session import read_session
from hecg.research.replay import step_events
from workbench.driver import LiveDriver, ReplayDriver
from workbench.jumps import JUMP_KINDS, emc_disagrees, jump_targets, next_step

EXAMPLE = Path("sessions/examples/27_2-full-s3-faults0.3.jsonl")


@pytest.fixture
def example(tmp_path):
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    return path


def _walk(source, kind, n, **kw):
    """Every target reached by jumping forward from before the first step, and back."""
    fwd, k = [], -1
    while (k := next_step(source, k, kind, +1, **kw)) is not None:
        fwd.append(k)
    back, k = [], n
    while (k := next_step(source, k, kind, "previous", **kw)) is not None:
        back.append(k)
    return fwd, back


def test_failures_of_the_example(example):
    s = read_session(example)
    evs = step_events(s)
    want = [k for k, ev in enumerate(evs) if ev.kind == "action" and ev.e > ev.eps]
    assert want == [4, 12, 15, 16]
    fwd, back = _walk(s, "failure", len(evs))
    assert fwd == want and back == want[::-1]
    # the same from the driver, its frames, the events and the logged dicts
    d = ReplayDriver(s)
    for src in (d, d.frames, evs, [ev.to_json() for ev in evs]):
        assert jump_targets(src, "failure") == want
    assert next_step(s, 16, "failure") is None and next_step(s, 4, "failure", -1) is None
    assert jump_targets(s, "escalation") == jump_targets(s, "override") == []


def test_escalations_of_a_session_with_hardware_faults(tmp_path):
    res = run_episode(EpisodeConfig("27_2", seed=0, hardware_rate=0.2), tmp_path)
    s = read_session(res.session)
    evs = step_events(s)
    want = [k for k, ev in enumerate(evs) if ev.kind == "escalate"]
    assert want, "the episode escalates"
    fwd, back = _walk(s, "escalation", len(evs))
    assert fwd == want and back == want[::-1]
    assert all(evs[k + 1].kind == "human" for k in want if k + 1 < len(evs))


def test_overrides_of_a_recorded_session(tmp_path):
    d = LiveDriver.start(EpisodeConfig("27_2", seed=3, fault_rate=0.3), tmp_path)
    d.step()
    d.step()
    key = d.override_choices()[-1][0]
    d.override(key)
    d.run()
    d.close()
    s = read_session(d.session_path)
    evs = step_events(s)
    want = [k for k, ev in enumerate(evs) if ev.kind == "override"]
    assert want == [2]
    assert next_step(s, 0, "override") == 2 and next_step(s, 2, "override") is None
    assert next_step(s, len(evs), "override", -1) == 2


def test_emc_mismatch_of_a_session_whose_emc_was_wrong(example, tmp_path):
    lines = example.read_text().splitlines()
    out = []
    for line in lines:       # step 15's timeout classified as a collision
        rec = json.loads(line)
        ev = rec.get("event") if isinstance(rec.get("event"), dict) else rec
        if ev.get("kind") == "action" and ev.get("index") == 15:
            assert ev["injected"] == "timeout"
            ev["report"]["type"] = "CollisionDetected"
        out.append(json.dumps(rec))
    wrong = tmp_path / "wrong.jsonl"
    wrong.write_text("\n".join(out) + "\n")
    s = read_session(wrong)
    assert jump_targets(read_session(example), "emc_mismatch") == []
    assert jump_targets(s, "emc_mismatch") == [15]
    assert next_step(s, 0, "emc_mismatch") == 15 and next_step(s, 15, "emc_mismatch") is None
    assert next_step(s, 17, "emc_mismatch", "prev") == 15
    assert emc_disagrees("timeout", "CollisionDetected")
    assert not emc_disagrees("hardware_fault", "HardwareFault")


def test_annotated_steps(example):
    s = read_session(example)
    evs = step_events(s)
    assert jump_targets(s, "annotated") == []
    for k in (3, 9):
        append_annotation(example, Annotation(s.session_id, evs[k].index, evs[k].node,
                                              "emc_correct", author="t"))
    s = read_session(example)
    fwd, back = _walk(s, "annotated", len(evs))
    assert fwd == [3, 9] and back == [9, 3]
    d = ReplayDriver(s)
    assert jump_targets(d, "annotated") == [3, 9]
    # the frames know no annotations: they are given
    assert jump_targets(d.frames, "annotated", d.annotations()) == [3, 9]
    assert jump_targets(d.frames, "annotated") == []
    # an annotation of another node at that index is no annotation of the step
    other = [Annotation(s.session_id, evs[5].index, "elsewhere", "emc_correct", author="t")]
    assert jump_targets(evs, "annotated", other) == []


def test_unknown_kind_and_direction(example):
    s = read_session(example)
    assert set(JUMP_KINDS) == {"failure", "escalation", "override", "emc_mismatch",
                               "annotated"}
    with pytest.raises(ConfigError, match="unknown jump"):
        next_step(s, 0, "surprise")
    with pytest.raises(ConfigError, match="next or previous"):
        next_step(s, 0, "failure", "sideways")
    assert next_step([], 0, "failure") is None
