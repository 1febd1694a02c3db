"""The old name of :mod:`hecg.pool` (where a sweep's episodes run)."""

from hecg.pool import *  # noqa: F403
from hecg.pool import _SNAPSHOTS, __all__, _local_snapshot  # noqa: F401
