"""Pilot tests of the live flows: step, run, breakpoints, override, every L4 answer, keys
while a call is in flight, the task picker."""

from __future__ import annotations

import time

import pytest
from textual.widgets import OptionList

from hecg.episodes.episode import EpisodeConfig
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.workbench.tui_helpers import (
    ESCALATING,
    EXPERIENCE,
    FAILING,
    SIZE,
    live_app,
    press,
    run,
    settle,
    wait_for,
    widget_text,
)
from workbench import panels
from workbench.driver import LiveDriver
from workbench.tui.app import HecgApp
from workbench.tui.screens.choice import ChoiceScreen, PromptScreen
from workbench.tui.screens.escalation import EscalationScreen
from workbench.tui.screens.live import LiveScreen
from workbench.tui.widgets.edge_table import cells
from workbench.tui.widgets.footer import StepFooter
from workbench.tui.widgets.retrieval_panel import NOTHING, NoRetrievalPanel, RetrievalPanel


def _text(app, selector: str) -> str:
    return widget_text(app.screen.query_one(selector))


def test_step_shows_the_executor_decision_in_every_panel(tmp_path):
    app = live_app(tmp_path, retrieval="ccgr", experience=str(EXPERIENCE), **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            ex = app.driver.ex
            assert len(ex.events) == 4
            ev = ex.events[-1]
            assert ev.failed and ev.retrieved
            shown = app.screen.query_one("#edges").rows
            assert shown == [cells(r) for r in panels.edge_rows(ev)]
            assert "kind/handler" in widget_text(app.screen.query_one("#edges"))
            emc = _text(app, "#emc")
            assert ev.report.type in emc and panels.num(ev.e) in emc
            log = app.screen.query_one("#log")
            assert [t.plain.split()[0] for t in log.window(log.size.height)] == [
                "#0", "#1", "#2", "#3"]
            assert "#3   action   n3" in widget_text(log)
            tree = app.screen.query_one("#retrieval")
            assert len(tree.root.children) == len(ev.retrieved)
            # expand the best subgraph: its nodes and edges are there
            first = tree.root.children[0]
            first.expand()
            await pilot.pause()
            labels = [str(c.label) for c in first.children]
            assert any(lbl.startswith("nodes (") for lbl in labels)
            goal = _text(app, "#goal")
            assert "goals " in goal
            assert "n3" in _text(app, "#graph")

    run(go())
    s = read_session(next(tmp_path.glob("*.jsonl")))
    assert len(s.steps) == 4 and s.footer["status"] == "interrupted"
    assert check_session(s.path) == 4


def test_retrieval_panel_is_one_line_until_the_first_retrieval(tmp_path):
    app = live_app(tmp_path, retrieval="ccgr", experience=str(EXPERIENCE), **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            scr = app.screen
            assert not scr.query("#retrieval") and scr.focused is None
            assert NOTHING[:30] in widget_text(scr.query_one("#retrieval-none", NoRetrievalPanel))
            ex = app.driver.ex
            while not (ex.events and ex.events[-1].retrieved):
                await press(pilot, "s")
            await settle(pilot)
            tree = scr.query_one("#retrieval", RetrievalPanel)
            assert not scr.query("#retrieval-none")
            assert len(tree.root.children) == len(ex.events[-1].retrieved)
            assert scr.focused is tree           # as the first focusable widget would be

    run(go())


def test_run_to_the_end_writes_the_footer(tmp_path):
    app = live_app(tmp_path, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "r")
            assert app.driver.done
            assert "episode over" in _text(app, "#status")

    run(go())
    s = read_session(next(tmp_path.glob("*.jsonl")))
    assert s.complete and s.footer["status"] == "DONE"
    assert check_session(s.path) == len(s.steps)


@pytest.mark.parametrize("answer", ["retry", "skip", "alternative", "replan", "abort"])
def test_run_to_escalation_and_answer(tmp_path, answer):
    app = live_app(tmp_path, **ESCALATING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "r")
            assert isinstance(app.screen, EscalationScreen)
            hist = "\n".join(widget_text(w) for w in app.screen.query(".esc-section"))
            assert "hardware fault" in hist
            assert "HardwareFault" in hist and "failure history" in hist
            if answer == "alternative":
                await press(pilot, "a")
                ol = app.screen.query_one("#esc-alternatives", OptionList)
                assert ol.display and ol.option_count > 0
                want = ol.get_option_at_index(0).id
                await press(pilot, "enter")
            elif answer == "replan":
                await press(pilot, "p")
                await pilot.press(*"open the door first")
                await press(pilot, "enter")
            else:
                await press(pilot, {"retry": "r", "skip": "s", "abort": "x"}[answer])
            assert isinstance(app.screen, LiveScreen)
            ev = app.driver.ex.events[-1]
            assert ev.kind == "human" and ev.answer.kind == answer and ev.answer.by == "human"
            if answer == "alternative":
                assert ev.answer.edge == want
            if answer == "replan":
                assert ev.answer.hint == "open the door first"
                await press(pilot, "s")          # the replanner runs with the hint
                assert app.driver.ex.events[-1].kind == "replan"
                graph = app.screen.query_one("#graph")
                marked = [t.plain for t in graph.window(200) if t.plain[2:4] == "R "]
                assert marked and all(" r1." in t for t in marked)   # replanned nodes
            if answer == "abort":
                assert app.driver.state == "FAILED"

    run(go())
    path = next(tmp_path.glob("*.jsonl"))
    s = read_session(path)
    human = [r["event"] for r in s.steps if r["event"]["kind"] == "human"]
    assert [h["answer"]["kind"] for h in human] == [answer]
    assert check_session(path) == len(s.steps)


def test_override_takes_another_edge_and_is_recorded(tmp_path):
    app = live_app(tmp_path, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            policy_choice = app.driver.ex.events[-1].chosen
            await press(pilot, "o")
            assert isinstance(app.screen, ChoiceScreen)
            ol = app.screen.query_one(OptionList)
            keys = [ol.get_option_at_index(i).id for i in range(ol.option_count)]
            target = next(k for k in keys if k != policy_choice and "fb.replan" in k)
            await press(pilot, *["down"] * keys.index(target), "enter")
            ev = app.driver.ex.events[-1]
            assert (ev.kind, ev.chosen, ev.chosen_by) == ("override", target, "human")
            assert app.driver.ex.current == "fb.replan"

    run(go())
    path = next(tmp_path.glob("*.jsonl"))
    s = read_session(path)
    assert s.steps[-1]["event"]["kind"] == "override"
    assert check_session(path) == len(s.steps)


def test_breakpoints_on_a_node_an_error_type_and_a_level(tmp_path):
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "b")
            assert isinstance(app.screen, PromptScreen)
            await pilot.press("ctrl+u", *"node n2")
            await press(pilot, "enter", "r")
            assert app.driver.ex.current == "n2" and len(app.driver.ex.events) == 2
            assert "breakpoint: node n2" in _text(app, "#status")
            await press(pilot, "b", "ctrl+u")
            await pilot.press(*"error SensorFailure")
            await press(pilot, "enter", "r")
            last = app.driver.ex.events[-1]
            assert last.report.type == "SensorFailure" and last.index == 3
            await press(pilot, "b", "ctrl+u")
            await pilot.press(*"level L2")
            await press(pilot, "enter", "b", "ctrl+u")
            await pilot.press(*"bogus x")
            await press(pilot, "enter")
            assert app.driver.breakpoints.describe() == ["node n2", "error SensorFailure",
                                                         "level L2"]

    run(go())


class SlowEnv:
    """The real environment, answering each action only after ``delay`` seconds."""

    def __init__(self, env, delay: float):
        self._env, self.delay = env, delay

    def execute(self, action):
        time.sleep(self.delay)
        return self._env.execute(action)

    def __getattr__(self, name):
        return getattr(self._env, name)


def test_keys_answer_while_a_step_is_in_flight(tmp_path):
    d = LiveDriver.start(EpisodeConfig(**FAILING), tmp_path)
    d.ex.env = SlowEnv(d.ex.env, delay=4.0)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("s")
            await wait_for(pilot, lambda: d.in_flight)
            await pilot.press("s")                        # refused: one step at a time
            await wait_for(pilot, lambda: "call in flight" in _text(app, "#status"))
            await pilot.press("b")                        # a dialog opens meanwhile
            await pilot.pause()
            assert isinstance(app.screen, PromptScreen) and d.in_flight
            await pilot.press("escape")
            await pilot.pause()
            assert isinstance(app.screen, LiveScreen) and d.in_flight
            await settle(pilot)
            assert len(d.ex.events) == 1
            assert "call in flight" not in _text(app, "#status")

    run(go())


def test_task_picker_searches_and_starts(tmp_path):
    started = []

    def start(task_id):
        started.append(task_id)
        return LiveDriver.start(EpisodeConfig(task_id),
                                record=False)

    app = HecgApp(start=start)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            ol = app.screen.query_one("#task-list", OptionList)
            assert ol.option_count == 342
            await pilot.press(*"wash clothes")
            await pilot.pause()
            n = ol.option_count
            assert 0 < n < 342
            assert all("wash clothes" in str(ol.get_option_at_index(i).prompt).lower()
                       for i in range(n))
            await press(pilot, "enter")
            assert isinstance(app.screen, LiveScreen)
            await press(pilot, "s")
            assert len(app.driver.ex.events) == 1

    run(go())
    assert len(started) == 1


def test_screenshot_and_help(tmp_path):
    app = live_app(tmp_path, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "w")
            await press(pilot, "question_mark")
            assert app.screen.query("HelpPanel")
            await press(pilot, "question_mark")
            assert not app.screen.query("HelpPanel")

    run(go())
    svgs = list(tmp_path.glob("*.svg"))
    assert len(svgs) == 1 and "decided" in svgs[0].read_text() and "EMC" in svgs[0].read_text()


def test_pause_stops_a_run_after_the_step_in_flight(tmp_path):
    d = LiveDriver.start(EpisodeConfig(**FAILING), tmp_path)
    d.ex.env = SlowEnv(d.ex.env, delay=0.3)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.press("r")
            await wait_for(pilot, lambda: len(d.ex.events) >= 2)
            await pilot.press("p")
            await settle(pilot)
            n = len(d.ex.events)
            assert not d.done and n < 10
            assert "paused" in _text(app, "#status")
            await pilot.pause(0.8)
            assert len(d.ex.events) == n                 # nothing runs after the pause
            await press(pilot, "s")
            assert len(d.ex.events) == n + 1

    run(go())


def test_every_key_is_in_the_command_palette(tmp_path):
    app = live_app(None, **FAILING)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            titles = {c.title for c in app.get_system_commands(app.screen)}
            for t in ("Step", "Run to break", "Pause", "Breakpoints", "Override", "Svg", "Help"):
                assert t in titles
            await pilot.press("ctrl+p")
            await pilot.pause()
            await pilot.press(*"Run to break")
            await pilot.pause(0.5)
            await press(pilot, "enter")
            await settle(pilot)
            assert app.driver.done                       # the palette ran the run

    run(go())


class WithView:
    """The real environment plus one environment-specific action (as a 3D view would be)."""

    def __init__(self, env):
        self._env, self.opened = env, []

    def workbench_actions(self):
        return [("v", "3D view", lambda app: self.opened.append(app.driver.task))]

    def __getattr__(self, name):
        return getattr(self._env, name)


def test_environment_actions_get_a_key_in_the_footer(tmp_path):
    d = LiveDriver.start(EpisodeConfig(**FAILING), record=False)
    env = d.ex.env = WithView(d.ex.env)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            keys = {k.description for k in app.screen.query_one(StepFooter).keys}
            assert "3D view" in keys
            await press(pilot, "v")
            assert env.opened == [d.task]

    run(go())
