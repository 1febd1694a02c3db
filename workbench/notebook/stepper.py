"""``Stepper``: step an executor from a notebook, one decision per click.

Buttons call the executor's own API (:meth:`~hecg.executor.Executor.step`,
:meth:`~hecg.executor.Executor.resume`, :meth:`~hecg.executor.Executor.override`); no cell
blocks waiting for input. *run* steps in a worker thread until the episode ends, an L4
escalation waits for a human, or *pause* is pressed; the escalation is answered in the
widget's form.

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
from pathlib import Path
from typing import Any

import ipywidgets as w

from hecg.episodes import Episode, EpisodeConfig, start_episode
from hecg.events import AWAITING_HUMAN, RUNNING, StepEvent
from hecg.exceptions import HECGError
from hecg.executor import Executor
from workbench import panels
from workbench.notebook import views
from workbench.notebook.escalation_form import EscalationForm
from workbench.notebook.panel_view import PanelView


class Stepper:
    """An ipywidgets UI over an :class:`~hecg.executor.Executor`.

    Parameters
    ----------
    executor : the executor to drive (it should have no automatic L4 handler, so that
        escalations wait for the form).
    episode : the :class:`~hecg.episodes.Episode` the executor belongs to; when given, it is
        closed (session footer, :attr:`result`) as soon as the episode ends.
    delay : seconds between two steps of *run* (to watch it move).

    Attributes
    ----------
    widget : the ``VBox`` to display.
    result : the :class:`~hecg.metrics.EpisodeResult` once the episode ended (with
        ``episode``).
    """

    def __init__(self, executor: Executor, episode: Episode | None = None, delay: float = 0.0):
        self.executor = executor
        self.episode = episode
        self.delay = delay
        self.result = None
        self._lock = threading.RLock()
        self._pause = threading.Event()
        self._runner: threading.Thread | None = None
        self._running = False
        self._draw = threading.Lock()
        self._names: dict[int, str] | None = None

        self.step_button = w.Button(description="step", icon="step-forward",
                                    tooltip="one decision of the executor")
        self.run_button = w.Button(description="run", icon="play",
                                   tooltip="step until the end, an escalation, or pause")
        self.pause_button = w.Button(description="pause", icon="pause", disabled=True)
        self.override_edge = w.Dropdown(description="edge", options=[],
                                        layout=w.Layout(width="360px"))
        self.override_button = w.Button(description="override", icon="random",
                                        tooltip="take the selected outgoing edge instead")
        self.status = w.HTML()
        self.message = w.HTML()
        self.panels = PanelView()
        self.form = EscalationForm(self._answer)

        self.step_button.on_click(lambda _b: self.step())
        self.run_button.on_click(lambda _b: self.run())
        self.pause_button.on_click(lambda _b: self.pause())
        self.override_button.on_click(lambda _b: self.override(self.override_edge.value))

        controls = w.HBox([self.step_button, self.run_button, self.pause_button,
                           self.override_edge, self.override_button])
        self.widget = w.VBox([self.status, controls, self.message, self.form.widget,
                              self.panels.widget])
        self.refresh()

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def for_task(cls, task_id: str, session_dir: str | Path | None = None, record: bool = True,
                 delay: float = 0.0, **options: Any) -> Stepper:
        """A stepper over a fresh episode of ``task_id``, recorded like ``hecg run`` does.

        ``options`` are :class:`~hecg.episodes.EpisodeConfig` fields (``seed``,
        ``fault_rate``, ``faults``, ``hardware_rate``, ``variant``, ``retrieval``,
        ``experience``...). Escalations wait for the widget's form.
        """
        cfg = EpisodeConfig(task_id, **options)
        ep = start_episode(cfg, session_dir, record=record, auto_human=False)
        return cls(ep.executor, episode=ep, delay=delay)

    def _ipython_display_(self):
        from IPython.display import display

        display(self.widget)

    @property
    def session_path(self) -> Path | None:
        """The session file the episode records into (``None`` when not recorded)."""
        if self.episode is None or self.episode.writer is None:
            return None
        return self.episode.writer.path

    @property
    def running(self) -> bool:
        """Whether *run* is stepping."""
        return self._running

    # -- actions ----------------------------------------------------------------------------
    def step(self) -> StepEvent | None:
        """One decision (the *step* button)."""
        with self._lock:
            ev = self._call(self.executor.step)
        self.refresh()
        return ev

    def run(self, background: bool = True) -> None:
        """Step until the episode ends, an escalation waits, or :meth:`pause` (*run*).

        With ``background`` the steps run in a worker thread (the kernel stays free for the
        *pause* click); :meth:`wait` joins it.
        """
        if self._running:
            return
        self._pause.clear()
        self._running = True
        self.refresh()
        if not background:
            self._run_loop()
            return
        self._runner = threading.Thread(target=self._run_loop, name="hecg-stepper", daemon=True)
        self._runner.start()

    def pause(self) -> None:
        """Stop *run* after the step in progress (the *pause* button)."""
        self._pause.set()

    def wait(self, timeout: float | None = 60.0) -> None:
        """Wait for a background *run* to stop."""
        if self._runner is not None:
            self._runner.join(timeout)

    def override(self, edge_key: str | None) -> StepEvent | None:
        """Take ``edge_key`` out of the node decided last (the *override* button)."""
        if not edge_key:
            self.message.value = views.lines_html(["choose an edge to override with"], "message")
            return None
        with self._lock:
            ev = self._call(self.executor.override, edge_key)
        self.refresh()
        return ev

    def _answer(self, answer) -> StepEvent | None:
        with self._lock:
            ev = self._call(self.executor.resume, answer)
        self.refresh()
        return ev

    def _run_loop(self) -> None:
        try:
            while not self._pause.is_set() and self.executor.state == RUNNING:
                with self._lock:
                    if self._call(self.executor.step) is None:
                        break
                self.refresh()
                if self.delay:
                    time.sleep(self.delay)
        finally:
            self._running = False
            self.refresh()

    def _call(self, fn, *args) -> StepEvent | None:
        """Call the executor; an error is shown as one line, never raised into the UI."""
        try:
            ev = fn(*args)
        except HECGError as exc:
            self.message.value = views.lines_html([f"{type(exc).__name__}: {exc}"], "message")
            return None
        self.message.value = ""
        if self.executor.done and self.episode is not None and self.result is None:
            self.result = self.episode.close()
        return ev

    # -- drawing ----------------------------------------------------------------------------
    def _last_decided(self) -> str | None:
        ev = next((e for e in reversed(self.executor.events) if e.kind == "action"), None)
        return ev.node if ev is not None else None

    def refresh(self) -> None:
        """Redraw every panel from the executor."""
        with self._draw:
            self._refresh()

    def _refresh(self) -> None:
        ex = self.executor
        if self._names is None:
            self._names = panels.object_names(ex.env)
        self.panels.show(list(ex.events), ex.goal_report(), self._names.get,
                         picture=not self._running)
        task = ex.graph.task or ""
        where = f"at {ex.current}" if ex.current and not ex.done else ""
        rows = [("task", task), ("state", ex.state), ("steps", str(len(ex.events))),
                ("node", where or "-")]
        if self.result is not None:
            g = panels.goal_progress(self.result.goal)
            rows.append(("result", f"{g.text}; {self.result.failures} failures, "
                                   f"{self.result.escalations} escalation(s)"))
        if self.session_path is not None:
            rows.append(("session", str(self.session_path)))
        self.status.value = views.fields_html(rows, name="status")
        running = self.running
        choices = panels.override_choices(ex.graph, self._last_decided()) if not ex.done else []
        self.override_edge.options = [(label, key) for key, label in choices]
        self.override_button.disabled = running or not choices
        self.step_button.disabled = running or ex.state != RUNNING
        self.run_button.disabled = running or ex.state != RUNNING
        self.pause_button.disabled = not running
        esc = ex.pending_escalation()
        if esc is not None and ex.state == AWAITING_HUMAN:
            self.form.open(esc, [k for k, _ in panels.override_choices(ex.graph, esc.node)],
                           ex.events[-1] if ex.events else None)
        else:
            self.form.close()
