"""The workbench's headless side: drives the executor (live) or a log (replay) into frames.

A :class:`Frame` is everything the panels show after one step, already turned into rows by
:mod:`workbench.panels`. Both front ends are views over these drivers: the Textual app
(:mod:`workbench.tui`) and the notebook widgets (:mod:`workbench.notebook`) only render
frames and pass a person's keys and clicks on; neither scores, classifies, retrieves, runs
a loop of its own or re-executes a log. Nothing here imports Textual or ipywidgets, so the
same drivers serve tests and benchmarks.

Examples
--------
>>> from hecg.episodes.episode import EpisodeConfig
>>> d = LiveDriver.start(EpisodeConfig("27_2"), record=False)
>>> f = d.step()
>>> f.event.node, f.state, f.goal.total > 0
('n0', 'RUNNING', True)
>>> d.breakpoints.toggle("node n3")
'breakpoint on node n3'
>>> d.run().note, d.ex.current
('breakpoint: node n3 reached', 'n3')
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hecg.core.breakpoints import Breakpoints
from hecg.core.events import AWAITING_HUMAN, RUNNING, HumanAnswer, StepEvent
from hecg.core.executor import Executor
from hecg.core.graph import PlanGraph
from hecg.core.params import PolicyParams
from hecg.envs.world import WorldProfile
from hecg.episodes.episode import Episode, EpisodeConfig, start_episode
from hecg.exceptions import ConfigError, HECGError
from hecg.records.annotations import Annotation, append_annotation, read_annotations
from hecg.records.session import Session, read_session
from hecg.research.graph_draw import GraphDrawing, graph_drawing, layered_layout, statuses_of
from hecg.research.replay import SessionReplayer, fork, session_graph, step_events
from hecg.research.timeline import TimelinePoint, timeline_point
from workbench import panels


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
    subgraphs: tuple[dict[str, Any], ...] = ()   # the retrieved subgraphs, to draw them
    timeline: tuple[TimelinePoint, ...] = ()     # the error of every step so far
    drawing: GraphDrawing | None = None          # the plan graph drawn (when asked for)


def timeline_of(events: list[StepEvent], known: tuple[TimelinePoint, ...] = ()
                ) -> tuple[TimelinePoint, ...]:
    """The timeline points of ``events`` (:func:`hecg.research.timeline.timeline_points`), reusing
    ``known``, those of the first events, computed before (a step adds one)."""
    if len(known) > len(events):
        known = ()
    return known + tuple(timeline_point(_timeline_fields(ev), k)
                         for k, ev in enumerate(events[len(known):], start=len(known)))


def _timeline_fields(ev: StepEvent) -> dict[str, Any]:
    """What :func:`hecg.research.timeline.timeline_point` reads of a step: its ``to_json()`` but for
    the scores, the LLM calls and the rest it does not read (a step's scores are most of
    the time a frame takes)."""
    r = ev.report
    return {"index": ev.index, "kind": ev.kind, "node": ev.node, "action": ev.action,
            "e": ev.e, "eps": ev.eps, "eps_max": ev.eps_max,
            "report": {"type": r.type, "level": r.level}, "correction": ev.correction,
            "handler": ev.handler, "chosen": ev.chosen, "injected": ev.injected,
            "answer": ev.answer.to_json() if ev.answer else None}


def make_frame(events: list[StepEvent], graph: PlanGraph, current: str | None, state: str,
               goal_report: Any, names: dict[int, str], note: str = "",
               timeline: tuple[TimelinePoint, ...] = (), draw: bool = False,
               defaults: PolicyParams | None = None) -> Frame:
    """The frame after ``events``; ``defaults``: parameters the edge table compares the
    logged p with (:func:`workbench.panels.default_comparison`; ``None``: one p column)."""
    ev = events[-1] if events else None
    decided = next((e for e in reversed(events) if e.scores), None)
    retrieved_ev = next((e for e in reversed(events) if e.retrieved), None)
    nodes = panels.node_rows(graph, events, current, awaiting=state == AWAITING_HUMAN)
    esc = None
    if ev is not None and ev.escalation is not None:
        esc = panels.escalation_lines(ev, retrieved_ev.retrieved if retrieved_ev else None)
    return Frame(
        index=ev.index if ev else -1, event=ev, state=state, current=current,
        nodes=nodes,
        edges=panels.edge_rows(decided, defaults, panels.overridden(events, decided))
        if decided else [],
        emc=panels.emc_panel(ev) if ev else None,
        retrieved=panels.retrieval_items(retrieved_ev) if retrieved_ev else [],
        diff=panels.world_diff(ev, names.get) if ev else [],
        goal=panels.goal_progress(goal_report) if goal_report is not None else None,
        log=[panels.step_line(e) for e in events], escalation=esc, note=note,
        subgraphs=tuple(retrieved_ev.retrieved) if retrieved_ev else (),
        timeline=timeline_of(events, timeline),
        drawing=drawing_of(graph, events, nodes) if draw else None)


def drawing_of(graph: PlanGraph, events: list[StepEvent], nodes: list[panels.NodeRow]
               ) -> GraphDrawing:
    """The plan graph's layered drawing with the statuses of the list view (the framework's
    replan and human nodes: :func:`hecg.research.graph_draw.statuses_of`), the edge taken marked."""
    statuses = statuses_of(events)
    statuses.update({r.id: r.status for r in nodes})
    chosen = events[-1].chosen if events else None
    return graph_drawing(graph, statuses, chosen, layout=layered_layout(graph))


def world_label(world: Any) -> str | None:
    """The world profile's name as the front ends show it beside the task: ``None`` for the
    ideal world (shown as nothing, so that screens of ideal episodes stay as they were).

    ``world`` is a :class:`~hecg.envs.world.WorldProfile` or a session header's ``world`` (the
    profile's JSON, absent for ``ideal``); a profile without a name of its own is
    ``custom``.

    >>> from hecg.envs.world import resolve_world
    >>> world_label(resolve_world("ideal")), world_label(resolve_world("realistic"))
    (None, 'realistic')
    >>> world_label(None), world_label({"world": {"name": "windy"}}), world_label({"faults": {}})
    (None, 'windy', 'custom')
    """
    if world is None:
        return None
    if isinstance(world, WorldProfile):
        return None if world.ideal else (world.name if world.name != "ideal" else "custom")
    meta = world.get("world") if isinstance(world, dict) else None
    name = meta.get("name") if isinstance(meta, dict) else None
    return name if isinstance(name, str) and name and name != "ideal" else "custom"


# -- live -----------------------------------------------------------------------------------
class _Stepping:
    """The driver's lock, held for one step and the checks before it (:attr:`in_flight`
    says a step is running); entered again for every step of a run."""

    def __init__(self, driver: LiveDriver):
        self.driver = driver

    def __enter__(self) -> None:
        self.driver.lock.acquire()
        self.driver.in_flight = True

    def __exit__(self, *exc: object) -> None:
        self.driver.in_flight = False
        self.driver.lock.release()


class LiveDriver:
    """A live episode: step, run to a breakpoint, answer L4, override. Records its session.

    Parameters
    ----------
    episode : the :class:`~hecg.episodes.episode.Episode` to drive (closed, its footer written, as
        soon as it ends: :attr:`result`).
    executor : an executor without an episode (nothing is recorded or closed then).

    Steps run in a worker thread while the UI thread answers keys. The environment (a
    simulator such as PyBullet, a meshcat view's socket) is not thread-safe, so every call
    that reaches it holds :attr:`lock`: a step, a frame (goal progress reads the world),
    an answer, an override, and an environment's own action (:meth:`env_action`). The lock
    is never held while waiting for the UI thread. Escalations wait for :meth:`resume`.
    """

    def __init__(self, episode: Episode | None = None, executor: Executor | None = None):
        if (episode is None) == (executor is None):
            raise ConfigError("a live driver drives an episode or an executor (one of them)")
        self.episode = episode
        self.ex = episode.executor if episode is not None else executor
        self.names = panels.object_names(self.ex.env)
        self.breakpoints = Breakpoints()
        self.pause = threading.Event()
        self.lock = threading.RLock()   # one caller at a time in the executor and its env
        self.in_flight = False
        self.closed = False
        self.close_problem: str | None = None   # why the footer could not be written
        self.result = None                      # the EpisodeResult once the episode ended
        self._closing = threading.Lock()
        self._stepping = _Stepping(self)
        self._timeline: tuple[TimelinePoint, ...] = ()
        self.draw = False     # frames carry the plan graph's drawing (a front end shows it)
        # the edge table's second p column: the defaults, when the policy's numbers are not
        pol = self.ex.policy
        self.defaults = panels.default_comparison(getattr(pol, "params", None),
                                                  getattr(pol, "variant", "full"))

    @classmethod
    def start(cls, cfg: EpisodeConfig, session_dir: str | Path | None = None,
              record: bool = True, session_path: str | Path | None = None) -> LiveDriver:
        """Set the episode up as ``hecg run`` does, with a human (the front end) answering L4."""
        ep = start_episode(cfg, session_dir, record=record, human=None, auto_human=False,
                           session_path=session_path)
        return cls(ep)

    @property
    def session_path(self) -> Path | None:
        w = self.episode.writer if self.episode is not None else None
        return Path(w.path) if w is not None else None

    @property
    def task(self) -> str:
        tid = self.episode.cfg.task_id if self.episode is not None else self.ex.graph.task
        return f"{tid} {self.ex.env.task_name}"

    @property
    def world(self) -> str | None:
        """The world profile's name, ``None`` for ``ideal`` (:func:`world_label`)."""
        return world_label(self.episode.cfg.world) if self.episode is not None else None

    @property
    def state(self) -> str:
        return self.ex.state

    @property
    def done(self) -> bool:
        return self.ex.done

    def frame(self, note: str = "") -> Frame:
        with self.lock:
            f = make_frame(self.ex.events, self.ex.graph, None if self.ex.done else
                           self.ex.current, self.ex.state, self.ex.goal_report(), self.names,
                           note, self._timeline, self.draw, self.defaults)
            self._timeline = f.timeline   # the next frame adds its steps' points only
            return f

    def _after(self) -> None:
        if self.ex.done:
            self.close()

    def step(self) -> Frame:
        """One executor step (blocking: run it in a worker)."""
        with self._stepping:
            self.ex.step()
        with self.lock:
            self._after()
            return self.frame()

    def run(self, on_frame: Callable[[Frame], None] | None = None,
            max_steps: int = 10_000) -> Frame:
        """Step until a breakpoint, an escalation, the end, or :attr:`pause` is set: one
        :meth:`hecg.core.executor.Executor.run`. ``on_frame`` gets the frame of each step the
        run goes on after, outside the lock (it may wait for the UI thread)."""
        self.pause.clear()
        on_step = None if on_frame is None else (lambda _ev: on_frame(self.frame()))
        self.ex.run(until=self.breakpoints, stop=self.pause, max_steps=max_steps,
                    on_step=on_step, lock=self._stepping)
        with self.lock:
            self._after()
            return self.frame(self.ex.stop_reason)

    def escalation(self):
        return self.ex.pending_escalation()

    def resume(self, answer: HumanAnswer) -> Frame:
        with self.lock:
            self.ex.resume(answer)
            self._after()
            return self.frame(f"answered {answer.kind}")

    def last_decided(self) -> str | None:
        """The node an override chooses another outgoing edge of."""
        return self.ex.last_decided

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
        if self.episode is None:
            return
        w = self.episode.writer
        try:
            if self.ex.done:
                self.result = self.episode.close()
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

    Parameters
    ----------
    session : the session file, or a :class:`~hecg.records.session.Session` read from one.
    check : re-execute the log; without it the frames show the logged events over the
        header's plan graph (no goal progress, no object names).
    """

    def __init__(self, session: str | os.PathLike[str] | Session, check: bool = True):
        self.session = session if isinstance(session, Session) else read_session(session)
        self.path = Path(self.session.path)
        self.events = step_events(self.session)   # every step record checked (one line)
        self.problem: str | None = None
        self._frames: list[Frame] = []
        # the edge table's second p column: the defaults, when the header's policy is not
        self.defaults = panels.recorded_comparison(self.session.header)
        self._replay(check)
        self.position = 0 if self.events else -1
        self.annotation_problem: str | None = None

    @property
    def task(self) -> str:
        h = self.session.header
        return f"{h.get('task_id', '?')} {h.get('task_name', '')}".strip()

    @property
    def world(self) -> str | None:
        """The recorded world profile's name, ``None`` for ``ideal`` (:func:`world_label`)."""
        return world_label(self.session.header.get("world"))

    def __len__(self) -> int:
        return len(self.events)

    def _replay(self, check: bool) -> None:
        r = SessionReplayer.from_session(self.session) if check else None
        ex = r.executor if r is not None else None
        names = panels.object_names(ex.env) if ex is not None else {}
        graph = ex.graph if ex is not None else _logged_graph(self.session)
        goal = ex.goal_report() if ex is not None else None
        state, current = (ex.state, ex.current) if ex is not None else (RUNNING, graph.root)
        self._initial = make_frame([], graph, current, state, goal, names, draw=True,
                                   defaults=self.defaults)
        for k, rec in enumerate(self.session.steps):
            if r is not None and self.problem is None:
                try:
                    r.replay_one(rec, check=True)
                    graph, goal, state = ex.graph.copy(), ex.goal_report(), ex.state
                    current = None if ex.done else ex.current
                except HECGError as exc:
                    self.problem = f"replay stops matching the log at step {k}: {exc}"
                    goal = None
            if r is None or self.problem is not None:
                state, current = self.events[k].state, self.events[k].next_node
            self._frames.append(make_frame(self.events[: k + 1], graph, current, state, goal,
                                           names, self.problem or "",
                                           self._frames[-1].timeline if self._frames else (),
                                           draw=True, defaults=self.defaults))

    @property
    def frames(self) -> list[Frame]:
        """The frame of every step, in order."""
        return list(self._frames)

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

    def jump(self, kind: str, direction: int = +1) -> Frame | None:
        """Go to the next (``direction`` > 0) or previous step of ``kind`` (one of
        :data:`workbench.jumps.JUMP_KINDS`); ``None``, the position kept, when there is none
        that way."""
        from workbench.jumps import next_step

        k = next_step(self, self.position, kind, direction)
        return None if k is None else self.go(k)

    def annotations(self) -> list[Annotation]:
        return read_annotations(self.path)

    def annotate(self, label: str, right_class: str | None = None, comment: str = "",
                 author: str | None = None) -> Path:
        """Append an annotation of the shown step beside the session (``author``: default
        ``$USER``); return the annotation file."""
        ev = self.events[self.position]
        kw = {} if author is None else {"author": author}
        ann = Annotation(self.session.session_id, ev.index, ev.node, label,
                         right_class=right_class or None, comment=comment, **kw)
        return append_annotation(self.path, ann)

    def fork(self, session_dir: str | Path | None = None) -> LiveDriver:
        """Continue live from the shown step (the steps up to it kept) as a new session;
        its escalations wait for the front end's answer."""
        ex, writer = fork(self.path, self.position + 1, session_dir)
        cfg = EpisodeConfig.from_json(self.session.header["config"])
        return LiveDriver(Episode(cfg, ex, writer, None, time.perf_counter()))

    def export(self, fmt: str, out: str | Path | None = None) -> Path:
        """Export the annotations (``jsonl|csv|parquet``) or the session (``mcap``)."""
        from hecg.records.export import export_annotations, export_mcap

        stem = self.path.name.removesuffix(".jsonl")
        if fmt == "mcap":
            out = Path(out) if out else self.path.with_name(f"{stem}.mcap")
            export_mcap(self.path, out)
        else:  # never under the annotation file's own name
            out = Path(out) if out else self.path.with_name(f"{stem}.annotations-export.{fmt}")
            export_annotations([self.path], fmt, out)
        return out


def _logged_graph(s: Session) -> PlanGraph:
    """The header's plan graph (an empty one where it cannot be read: the log still shows)."""
    try:
        return session_graph(s)
    except HECGError:
        return PlanGraph(task=str(s.header.get("task_name", "")))


__all__ = ["Breakpoints", "Frame", "make_frame", "timeline_of", "LiveDriver", "ReplayDriver"]
