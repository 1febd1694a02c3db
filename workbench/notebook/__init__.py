"""Jupyter widgets of the workbench, views over :mod:`workbench.driver` (the TUI's driver):
:class:`Stepper` (step an executor, answer L4 escalations, override edges) and
:class:`ReplayWidget` (a slider over a recorded session, with annotations and export)."""

from workbench.notebook.replay_widget import ReplayWidget
from workbench.notebook.stepper import Stepper

__all__ = ["ReplayWidget", "Stepper"]
