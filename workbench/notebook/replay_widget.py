"""``ReplayWidget``: a slider over the steps of a recorded session, with the Stepper's
panels, the annotation form, export buttons and *fork here*.

A view over :class:`workbench.driver.ReplayDriver`, the driver of the TUI's replay screen:
the session is re-executed from its log there (:class:`hecg.research.replay.SessionReplayer`, every
world-state hash checked) so that the goal progress and the object names of each step are
those of the replayed world, and the slider shows that step's frame (the numbers the log
recorded). Annotations are appended beside the session (:mod:`hecg.records.annotations`); the
export buttons call the code behind ``hecg export annotations`` and ``hecg export mcap``
(:mod:`hecg.records.export`); *fork here* continues live in a :class:`Stepper` over the driver's
fork.

Examples
--------
>>> import shutil, tempfile, pathlib
>>> src = pathlib.Path("sessions/examples/27_2-full-s3-faults0.3.jsonl")
>>> path = pathlib.Path(tempfile.mkdtemp()) / src.name
>>> _ = shutil.copy(src, path)
>>> rp = ReplayWidget(path)
>>> rp.slider.value = 4
>>> rp.event.node, rp.event.chosen
('n4', 'n4>n4:corr/retry')
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import ipywidgets as w

from hecg.core.events import StepEvent
from hecg.error_types import ErrorType
from hecg.exceptions import HECGError
from hecg.records import annotations as ann
from hecg.records import export
from hecg.records.session import Session
from hecg.research.graph_draw import GraphDrawing, session_drawing
from hecg.research.timeline import TimelinePoint, error_timeline, session_title
from workbench.driver import ReplayDriver
from workbench.jumps import JUMP_KINDS, JUMP_LABELS, jump_targets, next_step
from workbench.notebook import views
from workbench.notebook.panel_view import PanelView
from workbench.notebook.research_view import ResearchView
from workbench.notebook.stepper import Stepper
from workbench.notebook.widget_base import WidgetView
from workbench.panels import fork_note

EXPORT_FORMATS = ("csv", "jsonl", "parquet")


class ReplayWidget(WidgetView):
    """An ipywidgets UI over a recorded session (a :class:`~workbench.driver.ReplayDriver`).

    Parameters
    ----------
    session : the session file (or a :class:`~hecg.records.session.Session` read from one).
    check : re-execute the session and verify its world-state hashes (the goal progress
        and object names need it; without it only the logged numbers are shown).
    author : the author written into annotations (default: ``$USER``).
    fork_dir : where :meth:`fork` writes the new session (default: beside this one).
    research : show the error timeline up to the step shown and the plan graph drawn after
        it, and the jumps to the next / previous failure, escalation, override, EMC
        mismatch and annotated step (:mod:`workbench.jumps`).

    Attributes
    ----------
    driver : the :class:`~workbench.driver.ReplayDriver`.
    events : the logged StepEvents, in order.
    goals : per step, the goal progress of the replayed world after it (``None`` without
        ``check`` or past a replay mismatch).
    research : the :class:`~workbench.notebook.research_view.ResearchView` (``None``
        without ``research``).
    widget : the ``VBox`` to display.
    """

    def __init__(self, session: str | os.PathLike[str] | Session, check: bool = True,
                 author: str | None = None, fork_dir: str | os.PathLike[str] | None = None,
                 research: bool = True):
        try:
            self.driver = ReplayDriver(session, check=check)
        except HECGError as exc:    # the log cannot be re-executed: show what it recorded
            self.driver = ReplayDriver(session, check=False)
            self.driver.problem = f"{type(exc).__name__}: {exc}"
        self.session = self.driver.session
        self.path = self.driver.path
        self.author = author
        self.fork_dir = fork_dir
        self.forked: Stepper | None = None
        self.events = self.driver.events
        self.goals: list[Any] = [f.goal for f in self.driver.frames]

        n = len(self.events)
        self.slider = w.IntSlider(description="step", min=0, max=max(n - 1, 0), value=0,
                                  disabled=n == 0, continuous_update=False)
        self.prev_button = w.Button(description="", icon="step-backward", tooltip="previous",
                                    layout=w.Layout(width="40px"))
        self.next_button = w.Button(description="", icon="step-forward", tooltip="next",
                                    layout=w.Layout(width="40px"))
        self.header = w.HTML(self._header_html())
        self.panels = PanelView()
        self.message = w.HTML()
        self.research = ResearchView() if research else None
        self._points: list[TimelinePoint] | None = None
        self._drawings: dict[int, GraphDrawing | None] = {}
        self._build_jumps()
        self._build_annotation_form()
        self._build_export()
        self.slider.observe(lambda _c: self.refresh(), names="value")
        self.prev_button.on_click(lambda _b: self._move(-1))
        self.next_button.on_click(lambda _b: self._move(+1))
        self.fork_button = w.Button(description="fork here", icon="code-fork",
                                    tooltip="continue live from this step as a new session")
        self.fork_button.on_click(lambda _b: self.fork())
        self.fork_box = w.VBox()
        nav = w.HBox([self.prev_button, self.slider, self.next_button, self.fork_button])
        extra = [self.jump_box, self.research.widget] if self.research else [self.jump_box]
        self.widget = w.VBox([self.header, nav, self.panels.widget, *extra,
                              self.annotation_box, self.export_box, self.message,
                              self.fork_box])
        self.refresh()

    @property
    def replay_error(self) -> str | None:
        """Why the re-execution stopped early (or could not start), if it did."""
        return self.driver.problem

    # -- what is shown ----------------------------------------------------------------------
    @property
    def step(self) -> int:
        return self.slider.value

    @property
    def event(self) -> StepEvent | None:
        """The step the slider is on."""
        return self.events[self.step] if self.events else None

    def _move(self, d: int) -> None:
        self.slider.value = min(max(self.slider.min, self.slider.value + d), self.slider.max)

    def _header_html(self) -> str:
        h, f = self.session.header, self.session.footer
        status = f.get("status", "-") if f else "no footer (interrupted)"
        pairs = [("session", self.path.name), ("task", f"{h.get('task_id')} "
                                                       f"{h.get('task_name', '')}".strip()),
                 ("variant", str(h.get("variant"))),
                 *([("world", self.driver.world)] if self.driver.world else []),
                 ("seed", str(h.get("seed"))),
                 ("steps", str(len(self.events))), ("status", str(status)),
                 ("replay", self.replay_error or ("checked" if self.goals and
                                                  self.goals[-1] is not None else "-"))]
        return views.fields_html(pairs, name="session")

    def refresh(self) -> None:
        k = self.step
        self.panels.show(self.driver.go(k) if self.events else self.driver.frame())
        self.prev_button.disabled = k <= 0
        self.next_button.disabled = k >= len(self.events) - 1
        self.annotations.value = self._annotations_html()
        self._show_jumps()
        if self.research is not None:
            self._draw_research(k)

    def _draw_research(self, k: int) -> None:
        self.research.update(lambda: self._picture(k))

    def _picture(self, k: int):
        """What the research panels show at step ``k`` (the timeline up to it, the plan
        graph after it; each drawing made once)."""
        if self._points is None:
            try:
                self._points = error_timeline(self.session)
            except HECGError as exc:
                self._points = []
                self._say(f"{type(exc).__name__}: {exc}")
        if k not in self._drawings:
            try:
                self._drawings[k] = session_drawing(self.session, k if self.events else -1)
            except HECGError:       # no readable plan graph: the timeline still shows
                self._drawings[k] = None
        shown = self._points[: k + 1] if self.events else []
        return shown, self._drawings[k], k if self.events else None, session_title(self.session)

    # -- jumps ------------------------------------------------------------------------------
    def _build_jumps(self) -> None:
        self.jump_kind = w.Dropdown(description="jump to", options=self._jump_options(),
                                    layout=w.Layout(width="300px"))
        self.jump_prev = w.Button(description="previous", icon="backward",
                                  tooltip="the previous step of this kind")
        self.jump_next = w.Button(description="next", icon="forward",
                                  tooltip="the next step of this kind")
        self.jump_prev.on_click(lambda _b: self.jump(self.jump_kind.value, -1))
        self.jump_next.on_click(lambda _b: self.jump(self.jump_kind.value, +1))
        self.jump_kind.observe(lambda _c: self._show_jumps(), names="value")
        self.jump_box = w.HBox([self.jump_kind, self.jump_prev, self.jump_next])

    def _jump_options(self) -> list[tuple[str, str]]:
        """``(label with the count of such steps, kind)`` of every jump kind."""
        return [(f"{JUMP_LABELS[k]} ({len(jump_targets(self.driver, k))})", k)
                for k in JUMP_KINDS]

    def _show_jumps(self) -> None:
        kind, k = self.jump_kind.value, self.step
        self.jump_prev.disabled = next_step(self.driver, k, kind, -1) is None
        self.jump_next.disabled = next_step(self.driver, k, kind, +1) is None

    def jump(self, kind: str, direction: int = +1) -> int | None:
        """Show the next (``direction`` > 0) or previous step of ``kind`` (one of
        :data:`workbench.jumps.JUMP_KINDS`); its index, or ``None`` (said in the message
        line) when there is none that way."""
        target = next_step(self.driver, self.step, kind, direction)
        if target is None:
            way = "after" if direction > 0 else "before"
            self._say(f"no {JUMP_LABELS[kind]} {way} step {self.step}")
            return None
        self._say("")
        self.slider.value = target
        return target

    # -- annotations ------------------------------------------------------------------------
    def _build_annotation_form(self) -> None:
        self.label = w.Dropdown(description="label", options=list(ann.LABELS),
                                value=ann.EMC_LABELS[0])
        self.right_class = w.Dropdown(description="right class",
                                      options=[t.value for t in ErrorType])
        self.comment = w.Textarea(description="comment", placeholder="free text",
                                  layout=w.Layout(width="480px", height="48px"))
        self.annotate_button = w.Button(description="annotate step", icon="pencil")
        self.annotations = w.HTML()
        self.annotate_button.on_click(lambda _b: self.annotate())
        self.label.observe(lambda _c: self._show_right_class(), names="value")
        self._show_right_class()
        self.annotation_box = w.VBox([w.HTML(views.title_html("annotate this step")),
                                      w.HBox([self.label, self.right_class]), self.comment,
                                      self.annotate_button, self.annotations])

    def _show_right_class(self) -> None:
        self.right_class.layout.display = "flex" if self.label.value == "emc_wrong" else "none"

    def annotate(self) -> ann.Annotation | None:
        """Append the form's annotation of the step shown (the *annotate step* button)."""
        ev = self.event
        if ev is None:
            return None
        label = self.label.value
        try:
            written = self.driver.annotate(label, self.right_class.value
                                           if label == "emc_wrong" else None,
                                           self.comment.value.strip(), author=self.author)
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            return None
        self.comment.value = ""
        self._say(f"annotated step {ev.index} ({label}) in {Path(written).name}")
        kind = self.jump_kind.value
        self.jump_kind.options = self._jump_options()
        self.jump_kind.value = kind
        self._show_jumps()
        self.annotations.value = self._annotations_html()
        return self.step_annotations()[-1]

    def step_annotations(self) -> list[ann.Annotation]:
        """The annotations of the step shown, in the order written."""
        ev = self.event
        if ev is None:
            return []
        try:
            return [a for a in self.driver.annotations()
                    if a.step == ev.index and a.node == ev.node]
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            return []

    def _annotations_html(self) -> str:
        rows = [[a.label, a.right_class or "-", a.comment or "-", a.author, a.created]
                for a in self.step_annotations()]
        if not rows:
            return views.lines_html([], "annotations", "no annotation of this step yet")
        return views.table_html(["label", "right class", "comment", "author", "created"], rows,
                                name="annotations")

    # -- export -----------------------------------------------------------------------------
    def _build_export(self) -> None:
        self.export_format = w.Dropdown(description="format", options=list(EXPORT_FORMATS))
        self.export_out = w.Text(description="to", value=str(self._default_out("csv")),
                                 layout=w.Layout(width="480px"))
        self.export_button = w.Button(description="export annotations", icon="download")
        self.mcap_out = w.Text(description="to", value=str(self.path.with_suffix(".mcap")),
                               layout=w.Layout(width="480px"))
        self.mcap_button = w.Button(description="export MCAP", icon="download")
        self.export_format.observe(
            lambda c: setattr(self.export_out, "value", str(self._default_out(c["new"]))),
            names="value")
        self.export_button.on_click(lambda _b: self.export_annotations())
        self.mcap_button.on_click(lambda _b: self.export_mcap())
        self.export_box = w.VBox([w.HTML(views.title_html("export")),
                                  w.HBox([self.export_format, self.export_out,
                                          self.export_button]),
                                  w.HBox([self.mcap_out, self.mcap_button])])

    def _default_out(self, fmt: str) -> Path:
        """``<stem>.annotations-export.<fmt>`` beside the session (as the TUI names it):
        never the annotation file itself."""
        stem = self.path.name.removesuffix(".jsonl")
        return self.path.with_name(f"{stem}.annotations-export.{fmt}")

    def export_annotations(self) -> int | None:
        """``hecg export annotations SESSION --format F --out PATH`` (the button)."""
        if self._refuse(self.export_out.value):
            return None
        try:
            n = export.export_annotations([self.path], self.export_format.value,
                                          self.export_out.value)
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            return None
        self._say(f"exported {n} annotated step(s) to {self.export_out.value}")
        return n

    def export_mcap(self) -> int | None:
        """``hecg export mcap SESSION --out PATH`` (the button)."""
        if self._refuse(self.mcap_out.value):
            return None
        try:
            n = export.export_mcap(self.path, self.mcap_out.value)
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            return None
        self._say(f"exported {n} messages to {self.mcap_out.value}")
        return n

    def _refuse(self, out: str) -> bool:
        """An export never replaces the session or its annotation file (says so, once)."""
        target = Path(out).expanduser().resolve()
        for kept in (self.path, ann.annotations_path(self.path)):
            if target == kept.resolve():
                self._say(f"{out} is {kept.name}, which is kept as recorded; export to "
                          f"another file")
                return True
        return False

    # -- fork -------------------------------------------------------------------------------
    def fork(self) -> Stepper | None:
        """Continue live from the step shown as a new session (the *fork here* button).

        The steps up to the one shown are kept (the new session links to its parent); a
        :class:`~workbench.notebook.Stepper` over the driver's fork appears below, with
        escalations left to its form. Returns it (also in :attr:`forked`).
        """
        if not self.events:
            return None
        try:
            live = self.driver.fork(self.fork_dir)
        except HECGError as exc:
            self._say(f"{type(exc).__name__}: {exc}")
            return None
        self.forked = Stepper(driver=live)
        kept = self.step + 1        # the header's parent step: the first step of its own
        self.fork_box.children = [
            w.HTML(views.title_html(fork_note(kept, live.session_path.name))),
            self.forked.widget]
        self._say(fork_note(kept, live.session_path))
        return self.forked
