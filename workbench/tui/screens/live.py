"""The live screen: step the executor, run to a breakpoint, answer L4, override."""

from __future__ import annotations

import time
from collections.abc import Callable

from rich.text import Text
from textual import work
from textual.binding import Binding

from hecg.core.environment import OffersWorkbenchActions
from hecg.core.events import AWAITING_HUMAN, HumanAnswer
from hecg.exceptions import HECGError
from workbench.driver import Frame, LiveDriver
from workbench.tui.screens.base import APP_KEYS, StepScreen, shown
from workbench.tui.screens.choice import ChoiceScreen, PromptScreen
from workbench.tui.screens.escalation import EscalationScreen
from workbench.tui.text import line, text, visible
from workbench.tui.widgets.panel import LinePanel
from workbench.tui.widgets.step_view import StepView


def env_actions(driver: LiveDriver) -> list[tuple[str, str, object]]:
    """Environment-specific actions: ``(key, description, callback(app))``.

    An environment offers them as :class:`~hecg.core.environment.OffersWorkbenchActions` (a 3D view
    of a tabletop scene); the live screen binds each key and lists it in the footer and the
    command palette. A callback runs in a worker thread, under the driver's lock
    (:meth:`~workbench.driver.LiveDriver.env_action`): it may use the environment's
    simulator as the steps do, and ``app.notify`` (thread-safe), but nothing else of the UI.
    """
    env = driver.ex.env
    if not isinstance(env, OffersWorkbenchActions):
        return []
    try:
        return list(env.workbench_actions())
    except (AttributeError, TypeError):
        return []


class LiveScreen(StepScreen):
    """Panels of the current step; keys drive :class:`~workbench.driver.LiveDriver`."""

    BINDINGS = [
        Binding("s", "step", "step"),
        Binding("r", "run", "run to break"),
        Binding("p", "pause", "pause"),
        Binding("b", "breakpoints", "breakpoints"),
        Binding("o", "override", "override"),
        *shown(APP_KEYS, "toggle_drawing", "draw"),
    ]

    def __init__(self, driver: LiveDriver):
        super().__init__()
        self.driver = driver
        self.busy_since: float | None = None
        self.last_frame: Frame | None = None
        self._env_actions = env_actions(driver)

    def on_mount(self) -> None:
        # "call in flight" from 0.1 s on (a quick step repaints once): one timer for every
        # step, paused between them
        self._ticker = self.set_interval(0.1, lambda: self._status("working"), pause=True)
        self.sub_title = self._where()
        for i, (key, desc, _) in enumerate(self._env_actions):
            self._bindings.bind(key, f"env_action({i})", visible(desc))   # footer, palette
        if self._env_actions:
            self.refresh_bindings()
        self.paint(self.driver.frame("ready: s step, r run to a breakpoint"))

    def _where(self) -> str:
        p = self.driver.session_path
        world = f"  |  world {self.driver.world}" if self.driver.world else ""
        return visible(f"{self.driver.task}{world}  |  session {p if p else '(not recorded)'}")

    # -- painting ---------------------------------------------------------------------------
    def repaint(self) -> None:
        self.driver.draw = self.query_one(StepView).drawn
        if self.busy_since is None:     # else the step in flight's frame brings it
            self.paint(self.driver.frame(self.last_frame.note if self.last_frame else ""))

    def paint(self, frame: Frame) -> None:
        self.last_frame = frame
        self.query_one(StepView).show(frame)
        self._status(frame.note)
        self.painted += 1
        if frame.state == AWAITING_HUMAN and not isinstance(self.app.screen, EscalationScreen):
            self.ask_human(frame)

    def _status(self, note: str = "") -> None:
        f = self.last_frame
        parts = [line("state ", (f.state if f else "?", "bold"))]
        if f and f.index >= 0:
            parts.append(Text(f"step {f.index}"))
        if self.busy_since is not None:
            parts.append(Text.assemble(
                (f" call in flight {time.perf_counter() - self.busy_since:.1f}s ",
                 "reverse yellow"), " (keys still answer; p pauses a run)"))
        bp = self.driver.breakpoints.describe()
        if bp:
            parts.append(text("breaks: " + ", ".join(bp)))
        if note:
            parts.append(text(note))
        self.query_one("#status", LinePanel).set_rows([Text("  |  ").join(parts)])

    def _busy(self) -> bool:
        if self.busy_since is not None:
            self.notify("a step is in flight; wait for it (p pauses a run)", severity="warning")
            return True
        if self.driver.done:
            self.notify(f"the episode is over ({self.driver.state})", severity="information")
            return True
        if self.driver.state == AWAITING_HUMAN:
            self.ask_human(self.last_frame)
            return True
        return False

    def _start(self) -> None:
        self.busy_since = time.perf_counter()
        self._ticker.reset()            # its first tick 0.1 s from now

    def _finish(self, frame: Frame | None, error: str | None = None) -> None:
        self.busy_since = None
        self._ticker.pause()
        if error:
            self.notify(error, severity="error", timeout=8)
            frame = self.driver.frame(error)
        self.paint(frame)
        if self.driver.done:
            self.notify(f"episode over: {self.driver.state}; "
                        f"{frame.goal.text if frame.goal else ''}")

    # -- actions ----------------------------------------------------------------------------
    def action_step(self) -> None:
        self._drive(self.driver.step)

    def action_run(self) -> None:
        def on_frame(frame: Frame) -> None:
            self.app.call_from_thread(self.paint, frame)

        self._drive(lambda: self.driver.run(on_frame))

    def _drive(self, call: Callable[[], Frame]) -> None:
        """Run ``call`` (a step, or a run to a breakpoint) off the UI thread, once free."""
        if not self._busy():
            self._start()
            self._drive_worker(call)

    @work(thread=True, group="executor")
    def _drive_worker(self, call: Callable[[], Frame]) -> None:
        try:
            frame, err = call(), None
        except HECGError as exc:
            frame, err = None, str(exc)
        self.app.call_from_thread(self._finish, frame, err)

    def action_pause(self) -> None:
        if self.busy_since is None:
            self.notify("nothing is running")
            return
        self.driver.pause.set()
        self._status("pausing after this step")

    def action_breakpoints(self) -> None:
        cur = self.last_frame.current if self.last_frame else None
        note = ("toggle: node ID | error TYPE | level L1..L4;  now: "
                + (", ".join(self.driver.breakpoints.describe()) or "none"))
        self.app.push_screen(PromptScreen("Breakpoint", "node n3 / error Timeout / level L3",
                                          note, visible(f"node {cur}") if cur else ""),
                             self._breakpoint)

    def _breakpoint(self, spec: str | None) -> None:
        if not spec:
            return
        try:
            self.notify(self.driver.breakpoints.toggle(spec))
        except HECGError as exc:
            self.notify(str(exc), severity="error")
        self._status()

    def action_override(self) -> None:
        if self.busy_since is not None or self.driver.done:
            self._busy()
            return
        choices = self.driver.override_choices()
        if not choices:
            self.notify("nothing decided yet: step first", severity="warning")
            return
        chosen = self.last_frame.edges
        mark = next((r.key for r in chosen if r.chosen), None)
        self.app.push_screen(ChoiceScreen(
            f"Override: take another edge out of {self.driver.last_decided()}",
            [(k, ("* " if k == mark else "  ") + label) for k, label in choices],
            "recorded as a human override"), self._override)

    def _override(self, key: str | None) -> None:
        if key is not None:
            self._paint_result(self.driver.override, key)

    def _paint_result(self, call: Callable[..., Frame], arg) -> None:
        """Paint the frame of ``call(arg)`` (an override, an answer), or say why it failed."""
        try:
            self.paint(call(arg))
        except HECGError as exc:
            self.notify(str(exc), severity="error")
            self.paint(self.driver.frame(str(exc)))

    def ask_human(self, frame: Frame | None) -> None:
        esc = self.driver.escalation()
        if esc is None or frame is None:
            return
        alts = [(e.key, f"{e.kind}/{e.handler or '-'} -> {e.target}")
                for e in self.driver.ex.graph.out_edges(esc.node)] if esc.node else []
        self.app.push_screen(EscalationScreen(frame.escalation or {"options": esc.options},
                                              alts), self._answered)

    def _answered(self, answer: HumanAnswer | None) -> None:
        if answer is not None:
            self._paint_result(self.driver.resume, answer)

    def action_env_action(self, i: int) -> None:
        """An environment's action, off the UI thread and never during a step (the keys
        keep answering while it waits for the step in flight)."""
        self._env_worker(i)

    @work(thread=True, group="env")
    def _env_worker(self, i: int) -> None:
        key, desc, callback = self._env_actions[i]
        try:
            self.driver.env_action(callback, self.app)
        except HECGError as exc:
            self.app.notify(f"{desc}: {exc}", severity="error")
