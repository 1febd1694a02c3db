"""The old place of :mod:`workbench.driver` (the headless driver of both front ends)."""

from workbench.driver import *  # noqa: F403
from workbench.driver import __all__  # noqa: F401
