"""``Stepper``: step an executor from a notebook, one decision per click.

A view over :class:`workbench.driver.LiveDriver`, the driver of the TUI's live screen:
*step*, *run* (to a breakpoint, the end, an escalation, or *pause*), the L4 answer and the
override call the driver, and every panel shows the driver's :class:`~workbench.driver.Frame`.
No cell blocks waiting for input: *run* steps in a worker thread, and an escalation is
answered in the widget's form.

Examples
--------
>>> st = Stepper.for_task("27_2", seed=1, record=False)
>>> st.step_button.click()
>>> st.executor.events[0].node, st.executor.state
('n0', 'RUNNING')
>>> st.run(background=False)
>>> st.executor.state
'DONE'
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import ipywidgets as w

from hecg.core.events import AWAITING_HUMAN, RUNNING, HumanAnswer
from hecg.core.executor import Executor
from hecg.episodes.episode import Episode, EpisodeConfig, start_episode
from hecg.exceptions import HECGError
from hecg.research.timeline import timeline_points
from workbench import panels
from workbench.driver import Frame, LiveDriver
from workbench.notebook import views
from workbench.notebook.escalation_form import EscalationForm
from workbench.notebook.panel_view import PanelView
from workbench.notebook.research_view import ResearchView, live_drawing
from workbench.notebook.widget_base import WidgetView


class Stepper(WidgetView):
    """An ipywidgets UI over a :class:`~workbench.driver.LiveDriver`.

    Parameters
    ----------
    executor : the executor to drive (escalations wait for the form).
    episode : the :class:`~hecg.episodes.episode.Episode` the executor belongs to; when given, it
        is closed (session footer, :attr:`result`) as soon as the episode ends.
    delay : seconds between two steps of *run* (to watch it move).
    driver : a live driver to show instead (a fork's, say); ``executor`` and ``episode``
        are then left out.
    research : show the error timeline and the plan graph drawn (redrawn after each step,
        and once *run* stops).

    Attributes
    ----------
    driver : the :class:`~workbench.driver.LiveDriver` (its ``breakpoints`` stop *run*).
    research : the :class:`~workbench.notebook.research_view.ResearchView` (``None``
        without ``research``).
    widget : the ``VBox`` to display.
    """

    def __init__(self, executor: Executor | None = None, episode: Episode | None = None,
                 delay: float = 0.0, driver: LiveDriver | None = None, research: bool = True):
        if driver is None:
            driver = LiveDriver(episode) if episode is not None else LiveDriver(executor=executor)
        self.driver = driver
        self.delay = delay
        self._runner: threading.Thread | None = None
        self._running = False
        self._draw = threading.Lock()

        self.step_button = w.Button(description="step", icon="step-forward",
                                    tooltip="one decision of the executor")
        self.run_button = w.Button(description="run", icon="play",
                                   tooltip="step until a breakpoint, the end, an escalation, "
                                           "or pause")
        self.pause_button = w.Button(description="pause", icon="pause", disabled=True)
        self.override_edge = w.Dropdown(description="edge", options=[],
                                        layout=w.Layout(width="360px"))
        self.override_button = w.Button(description="override", icon="random",
                                        tooltip="take the selected outgoing edge instead")
        self.status = w.HTML()
        self.message = w.HTML()
        self.panels = PanelView()
        self.form = EscalationForm(self._answer)
        self.research = ResearchView() if research else None

        self.step_button.on_click(lambda _b: self.step())
        self.run_button.on_click(lambda _b: self.run())
        self.pause_button.on_click(lambda _b: self.pause())
        self.override_button.on_click(lambda _b: self.override(self.override_edge.value))

        controls = w.HBox([self.step_button, self.run_button, self.pause_button,
                           self.override_edge, self.override_button])
        self.widget = w.VBox([self.status, controls, self.message, self.form.widget,
                              self.panels.widget,
                              *([self.research.widget] if self.research else [])])
        self.refresh()

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def for_task(cls, task_id: str, session_dir: str | Path | None = None, record: bool = True,
                 delay: float = 0.0, world: Any = None, **options: Any) -> Stepper:
        """A stepper over a fresh episode of ``task_id``, recorded like ``hecg run`` does.

        ``options`` are :class:`~hecg.episodes.episode.EpisodeConfig` fields (``seed``,
        ``fault_rate``, ``faults``, ``hardware_rate``, ``variant``, ``retrieval``,
        ``experience``, ``policy``...). ``world`` is the world profile of ``hecg run
        --world``: ``"ideal"`` (the default), ``"realistic"``, a profile file's path or a
        :class:`~hecg.envs.world.WorldProfile`; a bad one raises a one-line
        :class:`~hecg.exceptions.ConfigError` here. Escalations wait for the widget's form.

        >>> Stepper.for_task("27_2", record=False, world="realistic").driver.world
        'realistic'
        """
        cfg = EpisodeConfig(task_id, world=world, **options)
        ep = start_episode(cfg, session_dir, record=record, auto_human=False)
        return cls(episode=ep, delay=delay)

    @property
    def executor(self) -> Executor:
        return self.driver.ex

    @property
    def episode(self) -> Episode | None:
        return self.driver.episode

    @property
    def result(self):
        """The :class:`~hecg.records.episode_result.EpisodeResult` once the episode ended (with an
        episode)."""
        return self.driver.result

    @property
    def session_path(self) -> Path | None:
        """The session file the episode records into (``None`` when not recorded)."""
        return self.driver.session_path

    @property
    def running(self) -> bool:
        """Whether *run* is stepping."""
        return self._running

    # -- actions ----------------------------------------------------------------------------
    def step(self) -> Frame | None:
        """One decision (the *step* button)."""
        return self._call(self.driver.step)

    def run(self, background: bool = True) -> None:
        """Step until a breakpoint, the episode's end, an escalation, or :meth:`pause`
        (*run*).

        With ``background`` the steps run in a worker thread (the kernel stays free for the
        *pause* click); :meth:`wait` joins it.
        """
        if self._running:
            return
        self._running = True
        self.refresh()
        if not background:
            self._run()
            return
        self._runner = threading.Thread(target=self._run, name="hecg-stepper", daemon=True)
        self._runner.start()

    def pause(self) -> None:
        """Stop *run* after the step in progress (the *pause* button)."""
        self.driver.pause.set()

    def wait(self, timeout: float | None = 60.0) -> None:
        """Wait for a background *run* to stop."""
        if self._runner is not None:
            self._runner.join(timeout)

    def override(self, edge_key: str | None) -> Frame | None:
        """Take ``edge_key`` out of the node decided last (the *override* button)."""
        if not edge_key:
            self._say("choose an edge to override with")
            return None
        return self._call(self.driver.override, edge_key)

    def _answer(self, answer: HumanAnswer) -> Frame | None:
        return self._call(self.driver.resume, answer)

    def _run(self) -> None:
        def between(frame: Frame) -> None:
            self._show(frame)
            if self.delay:
                time.sleep(self.delay)

        try:
            self._call(self.driver.run, between, refresh=False)
        finally:
            self._running = False
            self.refresh()

    def _call(self, fn: Callable[..., Frame], *args: Any, refresh: bool = True) -> Frame | None:
        """Call the driver; an error is shown as one line, never raised into the UI."""
        try:
            frame = fn(*args)
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            frame = None
        else:
            self._say("")
        if refresh:
            self.refresh()
        return frame

    # -- drawing ----------------------------------------------------------------------------
    def refresh(self) -> None:
        """Redraw every panel from the driver's frame."""
        self._show(self.driver.frame())

    def _show(self, frame: Frame) -> None:
        with self._draw:
            self._draw_frame(frame)

    def _draw_frame(self, frame: Frame) -> None:
        ex, d = self.executor, self.driver
        self.panels.show(frame, picture=not self._running)
        if self.research is not None and not self._running:
            self._draw_research()
        where = f"at {frame.current}" if frame.current and not ex.done else ""
        rows = [("task", ex.graph.task or ""), *([("world", d.world)] if d.world else []),
                ("state", frame.state), ("steps", str(len(frame.log))), ("node", where or "-")]
        if self.result is not None:
            g = panels.goal_progress(self.result.goal)
            rows.append(("result", f"{g.text}; {self.result.failures} failures, "
                                   f"{self.result.escalations} escalation(s)"))
        if self.session_path is not None:
            rows.append(("session", str(self.session_path)))
        self.status.value = views.fields_html(rows, name="status")
        running = self.running
        choices = d.override_choices() if not ex.done else []
        self.override_edge.options = [(label, key) for key, label in choices]
        self.override_button.disabled = running or not choices
        self.step_button.disabled = running or ex.state != RUNNING
        self.run_button.disabled = running or ex.state != RUNNING
        self.pause_button.disabled = not running
        esc = d.escalation()
        if esc is not None and ex.state == AWAITING_HUMAN:
            self.form.open(esc, [k for k, _ in panels.override_choices(ex.graph, esc.node)],
                           frame.event)
        else:
            self.form.close()

    def _draw_research(self) -> None:
        """The timeline of the steps so far and the plan graph as it stands (read under the
        driver's lock: a step may be on its way from another thread)."""
        with self.driver.lock:
            ex = self.executor
            events = list(ex.events)
            graph = ex.graph.copy()
        title = graph.task or ""
        self.research.update(lambda: (timeline_points(events),
                                      live_drawing(graph, events, title),
                                      events[-1].index if events else None, title))
