"""The old name of :mod:`hecg.episodes` (one episode: configuration, setup, result)."""

from hecg.episodes import *  # noqa: F403
from hecg.episodes import __all__  # noqa: F401
