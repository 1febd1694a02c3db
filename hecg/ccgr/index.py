"""The case index, separate from the model: inverted lists from keys (action name, object
class, EMC type, task-name token, preceding action, the transition pattern, the preceding
outcome, the attempt count) to cases, grown incrementally as episodes are added."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence

import numpy as np

from hecg.ccgr.model import Case, attempt_bucket


class _Postings:
    """A growing int64 array of case ids."""

    __slots__ = ("buf", "n")

    def __init__(self):
        self.buf = np.empty(8, dtype=np.int64)
        self.n = 0

    def append(self, cid: int) -> None:
        if self.n == len(self.buf):
            self.buf = np.concatenate([self.buf, np.empty(len(self.buf), dtype=np.int64)])
        self.buf[self.n] = cid
        self.n += 1

    def view(self) -> np.ndarray:
        return self.buf[: self.n]


def case_keys(c: Case) -> Iterable[tuple]:
    """The index keys of a case (the same keys a query is scored on)."""
    for t in c.task_tokens:
        yield ("t", t)
    for o in c.objects:
        yield ("o", o)
    yield ("a", c.action)
    yield ("e", c.error)
    yield ("p", c.prev_action)
    yield ("x", c.prev_action, c.action, c.error)
    yield ("pe", c.prev_error)
    yield ("n", attempt_bucket(c.attempt))


class CaseIndex:
    """Inverted lists from keys to case ids, and case ids per recovery handler.

    Examples
    --------
    >>> idx = CaseIndex()
    >>> idx.size, idx.postings(("e", "Timeout"))
    (0, None)
    """

    def __init__(self):
        self.lists: dict[tuple, _Postings] = defaultdict(_Postings)
        self.groups: dict[tuple[str, str], _Postings] = defaultdict(_Postings)
        self.size = 0

    def add(self, c: Case) -> None:
        if c.cid != self.size:
            raise ValueError(f"cases must be indexed in order: got {c.cid}, expected {self.size}")
        for key in case_keys(c):
            self.lists[key].append(c.cid)
        if c.group is not None:
            self.groups[c.group].append(c.cid)
        self.size += 1

    def sync(self, cases: Sequence[Case]) -> None:
        """Index the cases added to the graph since the last call."""
        for c in cases[self.size:]:
            self.add(c)

    def postings(self, key: tuple) -> np.ndarray | None:
        p = self.lists.get(key)
        return None if p is None else p.view()
