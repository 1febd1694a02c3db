"""Pilot tests of the replay jumps: the next / previous failure, escalation, override, EMC
mismatch and annotated step, each on a session that has it."""

from __future__ import annotations

import shutil

from hecg.episodes.episode import EpisodeConfig
from hecg.records.annotations import Annotation, append_annotation
from hecg.records.session import read_session
from hecg.research.replay import step_events
from tests.workbench.tui_helpers import (
    ESCALATING,
    EXAMPLE,
    SIZE,
    press,
    recorded,
    replay_app,
    run,
    widget_text,
)
from workbench.driver import LiveDriver
from workbench.jumps import JUMP_KINDS, JUMP_LABELS, jump_targets


def _walk(path, kind: str, key: str) -> None:
    """Choose ``kind`` by its number key, then ] to each later target and [ back."""
    want = jump_targets(read_session(path), kind)
    assert len(want) >= 1, f"the session has a {kind}"

    async def go():
        app = replay_app(path)
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            await press(pilot, key)               # the first one after step 0
            seen = [scr.driver.position]
            for _ in range(len(want) + 1):
                await press(pilot, "]")
                seen.append(scr.driver.position)
            first = [k for k in want if k > 0]
            assert seen[:len(first)] == first
            assert seen[-1] == want[-1]           # no further one: the position is kept
            back = []
            for _ in range(len(want) - 1):
                await press(pilot, "[")
                back.append(scr.driver.position)
            assert back == want[-2::-1]
            assert scr.mark == kind
            assert JUMP_LABELS[kind] in widget_text(scr.query_one("#status"))

    run(go())


def test_failure_jumps(tmp_path):
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    assert jump_targets(read_session(path), "failure") == [4, 12, 15, 16]
    _walk(path, "failure", "1")


def test_escalation_jumps(tmp_path):
    _walk(recorded(tmp_path, **ESCALATING), "escalation", "2")


def test_override_jumps(tmp_path):
    d = LiveDriver.start(EpisodeConfig("27_2", seed=3, fault_rate=0.3), tmp_path)
    d.step()
    d.step()
    d.override(d.override_choices()[-1][0])
    d.run()
    d.close()
    _walk(d.session_path, "override", "3")


def test_emc_mismatch_jumps(tmp_path):
    # the realistic world swaps fault signatures: the EMC calls some faults by another type
    # (an edited log would not do: replay checks the logged EMC report)
    from hecg.envs.faults import FAULT_TO_ERROR_TYPE
    from hecg.vocab import StepKind

    for seed in range(3, 13):       # a session with two mismatches or more, to go ] and [
        path = recorded(tmp_path / str(seed), task_id="27_2", seed=seed, fault_rate=0.3,
                        world="realistic")
        evs = step_events(read_session(path))
        want = [ev.index for ev in evs if ev.kind == StepKind.ACTION and ev.injected
                and ev.injected in FAULT_TO_ERROR_TYPE
                and FAULT_TO_ERROR_TYPE[ev.injected].value != ev.report.type]
        if len(want) >= 2:
            break
    assert len(want) >= 2
    assert jump_targets(read_session(path), "emc_mismatch") == want
    _walk(path, "emc_mismatch", "4")


def test_annotated_jumps(tmp_path):
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    s = read_session(path)
    evs = step_events(s)
    for k in (3, 9, 14):
        append_annotation(path, Annotation(s.session_id, evs[k].index, evs[k].node,
                                           "emc_correct", author="t"))
    _walk(path, "annotated", "5")


def test_t_cycles_the_kind_and_a_missing_one_is_said():
    async def go():
        app = replay_app(EXAMPLE)
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            seen = [scr.mark]
            for _ in JUMP_KINDS:
                await press(pilot, "t")
                seen.append(scr.mark)
            assert seen == [*JUMP_KINDS, JUMP_KINDS[0]]
            await press(pilot, "2", "[")      # the example never escalates
            assert scr.driver.position == 0
            assert any("no escalation" in str(n.message) for n in app._notifications)

    run(go())
