"""The panels one step is shown in, shared by the :class:`Stepper` and the :class:`ReplayWidget`.

Step line, edge table, EMC panel, world-state diff, goal progress, retrieval (table and
networkx picture) and the event log, each an ipywidgets ``HTML`` (or ``Image``) whose value
is rebuilt from a :class:`~workbench.driver.Frame` (the rows the TUI shows) by
:meth:`PanelView.show`.
"""

from __future__ import annotations

from typing import Any

import ipywidgets as w

from workbench.driver import Frame
from workbench.notebook import views
from workbench.notebook.retrieval_plot import retrieval_png

LOG_LINES = 14


class PanelView:
    """The step panels, as one ``VBox`` (:attr:`widget`)."""

    def __init__(self):
        self.step = w.HTML(views.step_html(None))
        self.edges = w.HTML(views.edge_table_html(None))
        self.emc = w.HTML(views.emc_html(None))
        self.diff = w.HTML(views.lines_html([], "diff", "no change yet"))
        self.goal = w.HTML(views.goal_html(None))
        self.retrieval = w.HTML(views.retrieval_html(None))
        self.retrieval_image = w.Image(format="png", value=b"",
                                       layout=w.Layout(max_width="100%", display="none"))
        self.log = w.HTML(views.lines_html([], "log", "no steps yet"))
        self._retrieved_shown: Any = None
        emc = w.VBox([w.HTML(views.title_html("error matrix (EMC)")), self.emc],
                     layout=w.Layout(margin="0 24px 0 0"))
        world = w.VBox([w.HTML(views.title_html("goals")), self.goal,
                        w.HTML(views.title_html("world-state change")), self.diff])
        self.widget = w.VBox([
            self.step, w.HTML(views.title_html("edges of the decided node")), self.edges,
            w.HBox([emc, world]),
            w.Accordion([w.VBox([self.retrieval, self.retrieval_image]), self.log],
                        titles=("retrieval", "event log"), selected_index=0),
        ])

    def show(self, frame: Frame, picture: bool = True) -> None:
        """Show ``frame`` (the state after its step).

        ``picture=False`` leaves the retrieval picture as it is (it is drawn at the next
        call with ``picture=True``): *run* draws it once it stops, not at every step.

        As in the TUI (the same frame): the edge table is the last decision's (the last
        step that scored edges), the retrieval panel the last retrieval's, the EMC panel and
        the world-state change the step's own.
        """
        self.step.value = (views.lines_html(frame.log[-1:], "step") if frame.log else
                           views.step_html(None))
        self.edges.value = views.edge_rows_html(frame.edges)
        self.emc.value = views.emc_fields_html(frame.emc)
        self.diff.value = views.lines_html(frame.diff, "diff", "no change")
        self.goal.value = views.goal_progress_html(frame.goal)
        self.retrieval.value = views.retrieval_items_html(frame.retrieved)
        retrieved: list[Any] = list(frame.subgraphs)
        if picture and retrieved != self._retrieved_shown:
            self.retrieval_image.value = retrieval_png(retrieved) if retrieved else b""
            self.retrieval_image.layout.display = "block" if retrieved else "none"
            self._retrieved_shown = retrieved
        self.log.value = views.lines_html(frame.log[-LOG_LINES:], "log")
