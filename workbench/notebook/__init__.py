"""Jupyter widgets of the workbench, views over :mod:`workbench.driver` (the TUI's driver):
:class:`Stepper` (step an executor, answer L4 escalations, override edges) and
:class:`ReplayWidget` (a slider over a recorded session, with annotations and export) and
:class:`RatingWidget` (a rating campaign's items, one at a time, blinded)."""

from workbench.notebook.rating_widget import RatingWidget
from workbench.notebook.replay_widget import ReplayWidget
from workbench.notebook.stepper import Stepper

__all__ = ["RatingWidget", "ReplayWidget", "Stepper"]
