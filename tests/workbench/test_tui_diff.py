"""hecg-tui diff A B: both replays side by side, stepping together, the divergence marked."""

from __future__ import annotations

import pytest

from hecg.records.session import read_session
from hecg.research.diff import diff_sessions
from hecg.research.timeline import error_timeline, sparkline
from tests.workbench.tui_helpers import EXAMPLE, SIZE, press, recorded, run
from workbench.tui.app import diff_app, main
from workbench.tui.screens.diff import DiffScreen


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("diff")
    cfg = dict(task_id="27_2", seed=1, fault_rate=0.3)   # they part at step 11
    return (recorded(d / "full", variant="full", **cfg),
            recorded(d / "nt", variant="no_transition", **cfg))


def _lines(app, name: str) -> list[str]:
    w = app.screen.query_one(name)
    return [t.plain.rstrip() for t in w.window(w.size.height)]


def test_both_sides_step_together_and_the_divergence_is_marked(pair):
    a, b = pair
    want = diff_sessions(read_session(a), read_session(b))["first_divergence"]
    assert want is not None
    k = want["step"]
    ta, tb = error_timeline(read_session(a)), error_timeline(read_session(b))

    async def go():
        app = diff_app(a, b)
        async with app.run_test(size=SIZE) as pilot:
            scr = app.screen
            assert isinstance(scr, DiffScreen) and scr.diverges == k
            await press(pilot, "right", "right")
            assert scr.position == 2
            for side, t in (("a", ta), ("b", tb)):
                assert _lines(app, f"#timeline-{side}")[0] == sparkline(t[:3])
                assert len(_lines(app, f"#log-{side}")) == 3
            await press(pilot, "x")                      # to the first divergence
            assert scr.position == k
            status = _lines(app, "#status")[0]
            assert f"first divergence: step {k}" in status and "here" in status
            for f in want["differs"]:
                assert f in status
            log_a = _lines(app, "#log-a")
            assert log_a[-1].startswith("≠ ") and not any(
                ln.startswith("≠") for ln in log_a[:-1])
            assert _lines(app, "#timeline-a")[0] == sparkline(ta[:k + 1])
            assert _lines(app, "#timeline-b")[0] == sparkline(tb[:k + 1])
            await press(pilot, "end")
            assert scr.position == max(len(ta), len(tb)) - 1

    run(go())


def test_a_session_and_itself_never_part():
    async def go():
        app = diff_app(EXAMPLE, EXAMPLE)
        async with app.run_test(size=SIZE) as pilot:
            assert app.screen.diverges is None
            await press(pilot, "x", "end")
            assert "never part" in _lines(app, "#status")[0]
            assert not any(ln.startswith("≠") for ln in _lines(app, "#log-b"))

    run(go())


def test_sessions_of_different_tasks_are_one_line_and_exit_2(tmp_path, capsys):
    other = recorded(tmp_path, task_id="11_1", seed=1)
    assert main(["diff", str(EXAMPLE), str(other)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "cannot be aligned" in err
