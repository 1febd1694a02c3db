"""Every panel of one step, laid out once: live and replay screens both render a Frame here."""

from __future__ import annotations

from textual.containers import Grid, Horizontal
from textual.widget import Widget

from workbench.driver import Frame
from workbench.tui.widgets.edge_table import EdgeTable
from workbench.tui.widgets.emc_panel import EmcPanel
from workbench.tui.widgets.graph_view import GraphView
from workbench.tui.widgets.plan_graph import PlanGraphPanel
from workbench.tui.widgets.retrieval_panel import NoRetrievalPanel, RetrievalPanel
from workbench.tui.widgets.text_panels import DiffPanel, EventLog, GoalPanel
from workbench.tui.widgets.timeline_panel import TimelinePanel


class StepView(Widget):
    DEFAULT_CSS = "StepView { height: 1fr; }"

    def compose(self):
        with Horizontal(id="top"):
            yield PlanGraphPanel(id="graph")    # the drawn graph is mounted on first use
            with Grid(id="right"):          # the edges over the EMC and the retrieval
                yield EdgeTable(id="edges")
                yield EmcPanel(id="emc")
                yield NoRetrievalPanel(id="retrieval-none")   # the tree from the first retrieval
        with Grid(id="bottom"):             # goal over diff, timeline over log
            yield GoalPanel(id="goal")
            yield TimelinePanel(id="timeline")
            yield DiffPanel(id="diff")
            yield EventLog(id="log")

    def on_mount(self) -> None:
        self._shown: dict[str, object] = {}
        self._panels = {"nodes": self.query_one(PlanGraphPanel), "edges": self.query_one(EdgeTable),
                        "emc": self.query_one(EmcPanel), "retrieved": self.query_one(NoRetrievalPanel),
                        "diff": self.query_one(DiffPanel), "goal": self.query_one(GoalPanel),
                        "log": self.query_one(EventLog),
                        "timeline": self.query_one(TimelinePanel)}

    @property
    def drawn(self) -> bool:
        """Whether the plan graph is drawn as a graph (else listed)."""
        view = self._panels.get("drawing")
        return view is not None and view.display

    def toggle_drawing(self) -> bool:
        """Switch the top row between the list with the edge table, EMC and retrieval, and
        the plan graph drawn across it; whether it is drawn now."""
        drawn = not self.drawn
        view = self._panels.get("drawing")
        if view is None:            # the first drawing: its panel made now
            view = self._panels["drawing"] = GraphView(id="graph-drawing")
            self.query_one("#top").mount(view, after=self.query_one(PlanGraphPanel))
        view.display = drawn
        self.query_one(PlanGraphPanel).display = not drawn
        self.query_one("#right").display = not drawn
        return drawn

    def show(self, f: Frame) -> None:
        """Update the panels whose content changed (a repaint costs per changed panel)."""
        for name, panel in self._panels.items():
            value = getattr(f, name)
            if self._shown.get(name, ()) != value:
                if value and isinstance(panel, NoRetrievalPanel):
                    panel = self._retrieval_tree(panel)
                panel.show(value)
                self._shown[name] = value

    def _retrieval_tree(self, placeholder: NoRetrievalPanel) -> RetrievalPanel:
        """The retrieval tree, in the place of the one-line panel from now on; focused as
        the screen's first focusable widget is when nothing else has the focus."""
        tree = self._panels["retrieved"] = RetrievalPanel(id="retrieval")
        placeholder.parent.mount(tree, after=placeholder)
        placeholder.remove()
        if self.screen.focused is None:
            self.call_after_refresh(tree.focus)
        return tree
