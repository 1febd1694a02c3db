"""The workbench's panels, one widget per module."""

from workbench.tui.widgets.edge_table import EdgeTable
from workbench.tui.widgets.emc_panel import EmcPanel
from workbench.tui.widgets.plan_graph import PlanGraphPanel
from workbench.tui.widgets.retrieval_panel import RetrievalPanel
from workbench.tui.widgets.step_view import StepView
from workbench.tui.widgets.text_panels import DiffPanel, EventLog, GoalPanel
from workbench.tui.widgets.timeline_panel import TimelinePanel

__all__ = ["EdgeTable", "EmcPanel", "PlanGraphPanel", "RetrievalPanel", "StepView", "DiffPanel",
           "EventLog", "GoalPanel", "TimelinePanel"]
