"""The research panels of the notebook widgets: the error timeline and the plan graph drawn.

Both are matplotlib pictures made by :mod:`hecg` (the figures ``hecg plot`` and ``hecg graph
--format png`` write): :func:`hecg.research.timeline.timeline_figure` of the steps so far (``e_i``
against each node's ``eps`` and ``eps_max``, coloured by EMC type, the step shown marked),
and :func:`hecg.research.graph_draw.draw_graph` of the plan graph with its node statuses (done,
recovered, failed, current, waiting for a human, ...) and edge kinds, the edge just taken
drawn thick. The :class:`~workbench.notebook.Stepper` and the
:class:`~workbench.notebook.ReplayWidget` redraw them as the episode steps.

What each picture shows is kept beside it as plain data (:attr:`ResearchView.values`,
:attr:`ResearchView.drawing`), and the node statuses are also written into the page
(``data-statuses`` of the status line), for tests and for a reader of the page.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable

import ipywidgets as w

from hecg.core.events import StepEvent
from hecg.core.graph import PlanGraph
from hecg.io.termtext import visible
from hecg.research.graph_draw import (
    STATUS_COLOUR,
    STATUS_LABEL,
    GraphDrawing,
    graph_drawing,
    statuses_of,
)
from hecg.research.graph_figure import GraphFigure
from hecg.research.timeline import TimelineFigure, TimelinePoint, plotted_values
from workbench.notebook import views

#: colour of the line marking the step shown on the timeline
SHOWN_COLOUR = "#3182bd"
#: resolution of the pictures in the widget (the files of ``hecg plot`` / ``graph``: 110-120)
TIMELINE_DPI, GRAPH_DPI = 100, 80

#: what a widget hands over to be drawn: ``(points, drawing, shown step, title)``
Picture = tuple[list[TimelinePoint], GraphDrawing | None, int | None, str]


class ResearchView:
    """The timeline and plan-graph pictures, as one ``VBox`` (:attr:`widget`).

    Each picture is one figure kept from step to step and updated in place
    (:class:`~hecg.research.timeline.TimelineFigure`, :class:`~hecg.research.graph_figure.GraphFigure`: the
    graph's layout and edges drawn once per graph, then only the node colours and the edge
    taken), and not drawn again where what it shows did not change. The *draw* checkbox
    (:attr:`draw`) turns them off, and on again with the step shown then. Widgets hand over
    what to draw with :meth:`update`, as a function that is only called when it is drawn.
    """

    def __init__(self):
        self.timeline = w.Image(format="png", value=b"", layout=w.Layout(max_width="100%"))
        self.graph = w.Image(format="png", value=b"", layout=w.Layout(max_width="100%"))
        self.graph_status = w.HTML(self._status_html(None))
        self.points: list[TimelinePoint] = []
        self.values: dict[str, list[float]] = plotted_values([])
        self.drawing: GraphDrawing | None = None
        self.shown_step: int | None = None
        self.draw = w.Checkbox(value=True, indent=False,
                               description="draw the error timeline and the plan graph")
        self._make: Callable[[], Picture] | None = None
        self._timeline_figure = TimelineFigure(dpi=TIMELINE_DPI)
        self._graph_figure = GraphFigure(GRAPH_DPI)
        self._timeline_shown: tuple | None = None
        self.pictures = w.VBox([w.HTML(views.title_html("error timeline: e against eps and "
                                                        "eps_max")), self.timeline,
                                w.HTML(views.title_html("plan graph")), self.graph_status,
                                self.graph])
        self.draw.observe(lambda _c: self._toggle(), names="value")
        self.widget = w.VBox([self.draw, self.pictures])
        self.widget.add_class("hecg-research")
        self.graph.add_class("hecg-graph-image")
        self.timeline.add_class("hecg-timeline-image")

    def update(self, make: Callable[[], Picture]) -> None:
        """Show what ``make()`` gives now, or (with *draw* off) once *draw* is on again."""
        self._make = make
        if self.draw.value:
            self.show(*make())

    def _toggle(self) -> None:
        self.pictures.layout.display = "flex" if self.draw.value else "none"
        if self.draw.value and self._make is not None:
            self.show(*self._make())

    def show(self, points: list[TimelinePoint], drawing: GraphDrawing | None,
             shown: int | None = None, title: str = "") -> None:
        """Draw the timeline of ``points`` (``shown``: the step to mark) and ``drawing``."""
        self.show_timeline(points, shown, title)
        self.show_graph(drawing)

    def show_timeline(self, points: list[TimelinePoint], shown: int | None = None,
                      title: str = "") -> None:
        points = list(points)
        if self._timeline_shown == (points, shown, title):
            return                                  # nothing new to draw
        self.points, self.values, self.shown_step = points, plotted_values(points), shown
        self._timeline_shown = (points, shown, title)
        self._timeline_figure.draw(points, title, shown, SHOWN_COLOUR)
        self.timeline.value = self._timeline_figure.png()

    def show_graph(self, drawing: GraphDrawing | None) -> None:
        if drawing is not None and drawing == self.drawing:
            return                                  # the same statuses, the same edge
        self.drawing = drawing
        self.graph_status.value = self._status_html(drawing)
        self.graph.value = self._graph_figure.png(drawing) if drawing else b""

    @property
    def statuses(self) -> dict[str, str]:
        """The status of every node drawn (``{}`` before a drawing)."""
        return {n.id: n.status for n in self.drawing.nodes} if self.drawing else {}

    @property
    def colours(self) -> dict[str, str]:
        """The fill colour of every node drawn."""
        return {n.id: n.colour for n in self.drawing.nodes} if self.drawing else {}

    @staticmethod
    def _status_html(drawing: GraphDrawing | None) -> str:
        """One line naming the nodes that are not pending, each in its status colour; the
        statuses of every node as JSON in ``data-statuses``."""
        if drawing is None:
            return views.lines_html([], "graph-status", "no plan graph")
        statuses = {n.id: n.status for n in drawing.nodes}
        shown = [f'<span style="background:{STATUS_COLOUR.get(n.status, "#fff")};'
                 f'padding:0 3px">{html.escape(visible(n.id))}: '
                 f'{html.escape(STATUS_LABEL.get(n.status, n.status))}</span>'
                 for n in drawing.nodes if n.status != "pending"]
        data = html.escape(json.dumps(statuses, sort_keys=True), quote=True)
        return (f'<div class="hecg-graph-status" data-name="graph-status" '
                f'data-statuses="{data}" style="font-size:12px">'
                f'{" ".join(shown) or "no node reached yet"}</div>')


def live_drawing(graph: PlanGraph, events: list[StepEvent], title: str = "") -> GraphDrawing:
    """The drawing of a live episode's plan graph after ``events`` (``executor.events``):
    every node ``pending`` until the log reaches it (the root ``current`` before the first
    step), the edge taken at the last step marked."""
    statuses = {n.id: "pending" for n in graph.nodes()}
    statuses.update(statuses_of(events))
    if not events and graph.root is not None:
        statuses[graph.root] = "current"
    return graph_drawing(graph, statuses, events[-1].chosen if events else None, title)


__all__ = ["ResearchView", "SHOWN_COLOUR", "TIMELINE_DPI", "GRAPH_DPI", "live_drawing"]
