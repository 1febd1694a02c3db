"""The workbench's headless side: drives the executor (live) or a log (replay) into frames.

A :class:`Frame` is everything the panels show after one step, already turned into rows by
:mod:`workbench.panels`. The Textual app only renders frames; it never scores, classifies
or retrieves. Nothing here imports Textual, so the same drivers serve tests and benchmarks.

Examples
--------
>>> from hecg.episodes import EpisodeConfig
>>> d = LiveDriver.start(EpisodeConfig("27_2"), record=False)
>>> f = d.step()
>>> f.event.node, f.state, f.goal.total > 0
('n0', 'RUNNING', True)
>>> bp = Breakpoints()
>>> bp.toggle("node n3")
'breakpoint on node n3'
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hecg.annotations import Annotation, append_annotation, read_annotations
from hecg.episodes import Episode, EpisodeConfig, start_episode
from hecg.error_types import ErrorType
from hecg.events import AWAITING_HUMAN, HumanAnswer, StepEvent
from hecg.exceptions import ConfigError, HECGError
from hecg.graph import PlanGraph
from hecg.session import read_session
from hecg.termtext import visible
from workbench import panels

LEVELS = ("L1", "L2", "L3", "L4")


# -- breakpoints ----------------------------------------------------------------------------
@dataclass
class Breakpoints:
    """Where *run* stops: on reaching a node, on an error type, on a correction level."""

    nodes: set[str] = field(default_factory=set)
    errors: set[str] = field(default_factory=set)
    levels: set[str] = field(default_factory=set)

    def toggle(self, spec: str) -> str:
        """Add or remove ``node ID``, ``error TYPE`` or ``level L1..L4``; say what changed."""
        kind, _, value = spec.strip().partition(" ")
        value = value.strip()
        if not value:
            raise ConfigError("a breakpoint is 'node ID', 'error TYPE' or 'level L1..L4'")
        if kind == "node":
            target = self.nodes
        elif kind == "error":
            known = {t.value for t in ErrorType}
            if value not in known:
                raise ConfigError(f"unknown error type {value!r}; one of {', '.join(sorted(known))}")
            target = self.errors
        elif kind == "level":
            value = value.upper()
            if value not in LEVELS:
                raise ConfigError(f"a correction level is one of {', '.join(LEVELS)}")
            target = self.levels
        else:
            raise ConfigError(f"unknown breakpoint kind {kind!r}; use node, error or level")
        if value in target:
            target.discard(value)
            return f"breakpoint removed: {kind} {value}"
        target.add(value)
        return f"breakpoint on {kind} {value}"

    def describe(self) -> list[str]:
        return ([f"node {n}" for n in sorted(self.nodes)] + [f"error {e}" for e in
                sorted(self.errors)] + [f"level {x}" for x in sorted(self.levels)])

    def hit(self, ev: StepEvent, next_node: str | None) -> str | None:
        """Why ``ev`` stops a run, or ``None``."""
        if ev.kind == "action" and ev.failed and ev.report.type in self.errors:
            return f"breakpoint: error {ev.report.type} at {ev.node}"
        if ev.correction in self.levels:
            return f"breakpoint: level {ev.correction} at {ev.node}"
        # a node is named as the workbench shows it (its control characters as escapes)
        if next_node is not None and (next_node in self.nodes or visible(next_node) in self.nodes):
            return f"breakpoint: node {next_node} reached"
        return None


# -- frames ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Frame:
    """What the panels show after a step (all rows made by :mod:`workbench.panels`)."""

    index: int                      # the shown step's index, -1 before the first step
    event: StepEvent | None
    state: str
    current: str | None
    nodes: list[panels.NodeRow]
    edges: list[panels.EdgeRow]
    emc: panels.EmcFields | None
    retrieved: list[panels.RetrievalItem]
    diff: list[str]
    goal: panels.GoalProgress | None
    log: list[str]
    escalation: dict[str, list[str]] | None
    note: str = ""


def make_frame(events: list[StepEvent], graph: PlanGraph, current: str | None, state: str,
               goal_report: Any, names: dict[int, str], note: str = "") -> Frame:
    ev = events[-1] if events else None
    decided = next((e for e in reversed(events) if e.scores), None)
    retrieved_ev = next((e for e in reversed(events) if e.retrieved), None)
    esc = None
    if ev is not None and ev.escalation is not None:
        esc = panels.escalation_lines(ev, retrieved_ev.retrieved if retrieved_ev else None)
    return Frame(
        index=ev.index if ev else -1, event=ev, state=state, current=current,
        nodes=panels.node_rows(graph, events, current, awaiting=state == AWAITING_HUMAN),
        edges=panels.edge_rows(decided) if decided else [],
        emc=panels.emc_panel(ev) if ev else None,
        retrieved=panels.retrieval_items(retrieved_ev) if retrieved_ev else [],
        diff=panels.world_diff(ev, names.get) if ev else [],
        goal=panels.goal_progress(goal_report) if goal_report is not None else None,
        log=[panels.step_line(e) for e in events], escalation=esc, note=note)


# -- live -----------------------------------------------------------------------------------
class LiveDriver:
    """A live episode: step, run to a breakpoint, answer L4, override. Records its session.

    Steps run in a worker thread while the UI thread answers keys. The environment (a
    simulator such as PyBullet, a meshcat view's socket) is not thread-safe, so every call
    that reaches it holds :attr:`lock`: a step, a frame (goal progress reads the world),
    an answer, an override, and an environment's own action (:meth:`env_action`). The lock
    is never held while waiting for the UI thread.
    """

    def __init__(self, episode: Episode):
        self.episode = episode
        self.ex = episode.executor
        self.names = panels.object_names(self.ex.env)
        self.breakpoints = Breakpoints()
        self.pause = threading.Event()
        self.lock = threading.RLock()   # one caller at a time in the executor and its env
        self.in_flight = False
        self.closed = False
        self.close_problem: str | None = None   # why the footer could not be written
        self._closing = threading.Lock()

    @classmethod
    def start(cls, cfg: EpisodeConfig, session_dir: str | Path | None = None,
              record: bool = True, session_path: str | Path | None = None) -> LiveDriver:
        """Set the episode up as ``hecg run`` does, with a human (the app) answering L4."""
        ep = start_episode(cfg, session_dir, record=record, human=None, auto_human=False,
                           session_path=session_path)
        return cls(ep)

    @property
    def session_path(self) -> Path | None:
        w = self.episode.writer
        return Path(w.path) if w is not None else None

    @property
    def task(self) -> str:
        return f"{self.episode.cfg.task_id} {self.ex.env.task_name}"

    @property
    def state(self) -> str:
        return self.ex.state

    @property
    def done(self) -> bool:
        return self.ex.done

    def frame(self, note: str = "") -> Frame:
        with self.lock:
            return make_frame(self.ex.events, self.ex.graph, None if self.ex.done else
                              self.ex.current, self.ex.state, self.ex.goal_report(), self.names,
                              note)

    def _after(self) -> None:
        if self.ex.done:
            self.close()

    def step(self) -> Frame:
        """One executor step (blocking: run it in a worker)."""
        with self.lock:
            self.in_flight = True
            try:
                self.ex.step()
            finally:
                self.in_flight = False
            self._after()
            return self.frame()

    def run(self, on_frame: Callable[[Frame], None] | None = None,
            max_steps: int = 10_000) -> Frame:
        """Step until a breakpoint, an escalation, the end, or :attr:`pause` is set."""
        self.pause.clear()
        note = ""
        for _ in range(max_steps):
            with self.lock:      # released between steps: an env action may run there
                if self.ex.done:
                    note = f"episode over: {self.ex.state}"
                    break
                if self.ex.state == AWAITING_HUMAN:
                    note = "L4 escalation: waiting for an answer"
                    break
                if self.pause.is_set():
                    note = "paused"
                    break
                self.in_flight = True
                try:
                    ev = self.ex.step()
                finally:
                    self.in_flight = False
                hit = self.breakpoints.hit(ev, self.ex.current)
                if self.ex.done or hit:
                    note = hit or f"episode over: {self.ex.state}"
                    break
                frame = self.frame() if on_frame is not None else None
            if frame is not None:
                on_frame(frame)          # (it may wait for the UI thread: never under the lock)
        with self.lock:
            self._after()
            return self.frame(note)

    def escalation(self):
        return self.ex.pending_escalation()

    def resume(self, answer: HumanAnswer) -> Frame:
        with self.lock:
            self.ex.resume(answer)
            self._after()
            return self.frame(f"answered {answer.kind}")

    def last_decided(self) -> str | None:
        """The node an override chooses another outgoing edge of."""
        return getattr(self.ex, "_last_decided", None)

    def override_choices(self) -> list[tuple[str, str]]:
        return panels.override_choices(self.ex.graph, self.last_decided())

    def override(self, edge_key: str) -> Frame:
        with self.lock:
            self.ex.override(edge_key)
            self._after()
            return self.frame(f"override: {edge_key}")

    def env_action(self, callback: Callable[[Any], None], app: Any) -> None:
        """Run an environment's own action (``workbench_actions()``, e.g. the 3D view) with
        the executor's steps, never during one: it drives the same simulation."""
        with self.lock:
            callback(app)

    def close(self, status: str | None = None) -> None:
        """Write the footer (the episode's result; ``status`` when it did not end).

        Safe from any thread at any time, a step in flight included (the app quitting
        during a long step): the session writer takes one record at a time and refuses
        any after the footer, so that step is not recorded and the file stays readable.
        A footer that cannot be written (a full disk) leaves the session without one; why
        is kept in :attr:`close_problem`.
        """
        with self._closing:
            if self.closed:
                return
            self.closed = True
        w = self.episode.writer
        try:
            if self.ex.done:
                self.episode.close()
            elif w is not None and not w.closed:
                w.close({"status": status or "interrupted"})   # steps: those written
        except HECGError as exc:
            self.close_problem = str(exc)


# -- replay ---------------------------------------------------------------------------------
class ReplayDriver:
    """A recorded session, shown step by step from its log alone (no LLM, no server).

    The logged events give the edge table, EMC, retrieval and the event log; the plan graph
    and goal progress after each step come from re-executing the log (as ``hecg replay
    --check`` does). Where that re-execution diverges, :attr:`problem` says so and later
    frames show the logged events over the last graph that was known.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.session = read_session(self.path)
        from hecg.replay import step_events

        self.events = step_events(self.session)   # every step record checked (one line)
        self.problem: str | None = None
        self._frames: list[Frame] = []
        self._replay()
        self.position = 0 if self.events else -1
        self.annotation_problem: str | None = None

    @property
    def task(self) -> str:
        h = self.session.header
        return f"{h.get('task_id', '?')} {h.get('task_name', '')}".strip()

    def __len__(self) -> int:
        return len(self.events)

    def _replay(self) -> None:
        from hecg.replay import Replayer

        r = Replayer.from_session(self.session)
        ex = r.executor
        names = panels.object_names(ex.env)
        self._initial = make_frame([], ex.graph, ex.current, ex.state, ex.goal_report(), names)
        graph, goal, state, current = ex.graph, ex.goal_report(), ex.state, ex.current
        for k, rec in enumerate(self.session.steps):
            if self.problem is None:
                try:
                    r.replay_one(rec, check=True)
                    graph, goal, state = ex.graph.copy(), ex.goal_report(), ex.state
                    current = None if ex.done else ex.current
                except HECGError as exc:
                    self.problem = f"replay stops matching the log at step {k}: {exc}"
                    goal = None
            if self.problem is not None:
                state, current = self.events[k].state, self.events[k].next_node
            self._frames.append(make_frame(self.events[: k + 1], graph, current, state, goal,
                                           names, self.problem or ""))

    def frame(self, position: int | None = None) -> Frame:
        p = self.position if position is None else position
        if p < 0 or not self._frames:
            return self._initial
        return self._frames[p]

    def go(self, position: int) -> Frame:
        if not self.events:
            raise ConfigError("the session holds no step")
        if not 0 <= position < len(self.events):
            raise ConfigError(f"no step {position}: the session has steps 0..{len(self) - 1}")
        self.position = position
        return self.frame()

    def forward(self) -> Frame:
        return self.go(min(self.position + 1, len(self.events) - 1))

    def back(self) -> Frame:
        return self.go(max(self.position - 1, 0))

    def annotations(self) -> list[Annotation]:
        return read_annotations(self.path)

    def annotate(self, label: str, right_class: str | None = None, comment: str = "") -> Path:
        ev = self.events[self.position]
        ann = Annotation(self.session.session_id, ev.index, ev.node, label,
                         right_class=right_class or None, comment=comment)
        return append_annotation(self.path, ann)

    def fork(self, session_dir: str | Path | None = None) -> LiveDriver:
        """Continue live from the shown step (the steps up to it kept) as a new session."""
        from hecg.replay import fork

        upto = self.position + 1
        ex, writer = fork(self.path, upto, session_dir)
        ex.human = None                        # the app answers L4
        cfg = EpisodeConfig.from_json(self.session.header["config"])
        return LiveDriver(Episode(cfg, ex, writer, None, time.perf_counter()))

    def export(self, fmt: str, out: str | Path | None = None) -> Path:
        """Export the annotations (``jsonl|csv|parquet``) or the session (``mcap``)."""
        from hecg.export import export_annotations, export_mcap

        stem = self.path.name.removesuffix(".jsonl")
        if fmt == "mcap":
            out = Path(out) if out else self.path.with_name(f"{stem}.mcap")
            export_mcap(self.path, out)
        else:  # never under the annotation file's own name
            out = Path(out) if out else self.path.with_name(f"{stem}.annotations-export.{fmt}")
            export_annotations([self.path], fmt, out)
        return out


__all__ = ["Breakpoints", "Frame", "make_frame", "LiveDriver", "ReplayDriver", "LEVELS"]
