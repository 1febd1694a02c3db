"""The one driver of both front ends (:mod:`workbench.driver`): headless, and what the TUI's
screens and the notebook widgets are views over."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hecg.core.events import AWAITING_HUMAN, HumanAnswer
from hecg.episodes.episode import EpisodeConfig, start_episode
from hecg.exceptions import ConfigError
from workbench.driver import LiveDriver, ReplayDriver

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
TOOLKITS = ("textual", "ipywidgets", "rich.live", "IPython")


def test_the_driver_imports_no_ui_toolkit():
    code = ("import sys, workbench.driver, workbench.panels; "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {TOOLKITS[:2]!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"
    for module in ("driver.py", "panels.py"):
        tree = ast.parse((ROOT / "workbench" / module).read_text())
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if m.split(".")[0] in TOOLKITS], module


def test_the_tui_and_the_notebook_drive_the_same_driver():
    from workbench.notebook import replay_widget, stepper
    from workbench.tui import app
    from workbench.tui.screens import live, replay

    assert stepper.LiveDriver is live.LiveDriver is app.LiveDriver is LiveDriver
    assert replay_widget.ReplayDriver is replay.ReplayDriver is app.ReplayDriver is ReplayDriver
    assert not (ROOT / "workbench" / "tui" / "driver.py").exists()   # one place, not two


@pytest.mark.parametrize("module", ["notebook/stepper.py", "notebook/replay_widget.py",
                                    "notebook/panel_view.py", "tui/screens/live.py",
                                    "tui/screens/replay.py"])
def test_views_hold_no_run_loop_replay_or_fork_of_their_own(module):
    tree = ast.parse((ROOT / "workbench" / module).read_text())
    for node in ast.walk(tree):      # the code only: no docstring
        if hasattr(node, "body") and isinstance(node.body, list):
            node.body = [b for b in node.body if not (isinstance(b, ast.Expr) and isinstance(
                b.value, ast.Constant) and isinstance(b.value.value, str))] or [ast.Pass()]
    src = ast.unparse(tree)
    assert not re.search(r"\bex(ecutor)?\.(step|run|resume|override)\(", src), \
        f"{module} drives the executor itself"
    for call in ("replay_one", "hecg.research.replay import", "SessionReplayer", "_last_decided",
                 "make_frame(", "ex.human"):
        assert call not in src, f"{module} calls {call!r} itself"


def test_live_driver_run_is_one_executor_run(tmp_path):
    d = LiveDriver.start(EpisodeConfig("27_2", seed=0, hardware_rate=0.2), tmp_path)
    d.breakpoints.toggle("node n2")
    frames = []
    f = d.run(frames.append)
    assert f.note == d.ex.stop_reason == "breakpoint: node n2 reached"
    assert [fr.index for fr in frames] == [0] and f.index == 1 and f.current == "n2"
    d.pause.set()                     # a run clears the pause flag it starts with
    f = d.run()
    assert f.state == AWAITING_HUMAN and f.note == "L4 escalation: waiting for an answer"
    assert d.last_decided() == d.ex.last_decided
    answers = 0
    while f.state == AWAITING_HUMAN:
        f = d.resume(HumanAnswer("retry"))
        answers += 1
        assert f.event.kind == "human" and f.escalation is None
        f = d.run()
    assert d.done and f.note == "episode over: DONE"
    assert d.result is not None and d.result.escalations == answers >= 1 and d.closed


def test_live_driver_over_a_bare_executor():
    ex = start_episode(EpisodeConfig("27_2"), record=False, auto_human=False).executor
    d = LiveDriver(executor=ex)
    assert d.session_path is None and d.task.startswith("27_2")
    d.run()
    assert d.done and d.result is None and d.closed
    with pytest.raises(ConfigError):
        LiveDriver()


def test_replay_driver_unchecked_shows_the_logged_steps(tmp_path):
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    checked, logged = ReplayDriver(path), ReplayDriver(path, check=False)
    assert len(checked.frames) == len(logged.frames) == len(checked) == 18
    for a, b in zip(checked.frames, logged.frames, strict=True):
        assert (a.edges, a.emc, a.retrieved, a.log) == (b.edges, b.emc, b.retrieved, b.log)
        assert b.goal is None and a.goal is not None
    assert checked.problem is None and logged.problem is None
    from hecg.records.session import read_session

    assert len(ReplayDriver(read_session(path)).frames) == 18     # a Session read already


def test_the_stepper_shows_the_drivers_frame(tmp_path):
    pytest.importorskip("ipywidgets")
    from workbench.notebook import Stepper
    from workbench.notebook.panel_view import PanelView

    st = Stepper.for_task("27_2", session_dir=tmp_path, seed=1, fault_rate=0.3)
    for _ in range(5):
        st.step_button.click()
    ref = PanelView()
    ref.show(st.driver.frame())
    for name in ("step", "edges", "emc", "diff", "goal", "retrieval", "log"):
        assert getattr(st.panels, name).value == getattr(ref, name).value, name
