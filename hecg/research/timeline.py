"""The error timeline of a session: ``e_i`` per step against each node's ``eps`` and ``eps_max``.

The paper's control-theoretic view of an episode: every action step measures an error
``e_i``; below ``eps`` the node succeeded, between ``eps`` and ``eps_max`` a local
correction fits, above ``eps_max`` the executor falls back. :func:`error_timeline` reads
those numbers from a session log, one :class:`TimelinePoint` per step (plain data, for the
TUI panel and the notebook alike); :func:`timeline_figure` draws them with matplotlib (Agg,
no pyplot): the points coloured by EMC type, shaped by the kind of the edge taken, the
correction level written beside each failure, the replan, escalation and human steps
marked; :func:`sparkline` is the same row as characters, for a terminal.

Examples
--------
>>> from hecg.records.session import read_session
>>> pts = error_timeline(read_session("sessions/examples/27_2-full-s3-faults0.3.jsonl"))
>>> [(p.step, p.e, p.eps, p.eps_max, p.emc_type, p.correction) for p in pts[3:5]]
[(3, 0.0, 0.1, 1.0, 'None', None), (4, 1.0, 0.1, 1.0, 'SensorFailure', 'L1')]
>>> sparkline(pts)[:6]
'▁▁▁▁▇▁'
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError
from hecg.io.jsonvalues import float_or_none
from hecg.io.termtext import visible
from hecg.records.session import Session
from hecg.records.step_records import step_event
from hecg.vocab import EdgeKind, StepKind

DPI = 120
FORMATS = ("png", "svg")

#: marker of the kind of edge taken at a step (``None``: no edge chosen)
EDGE_MARKERS = {EdgeKind.MAIN: "o", EdgeKind.OPT: "s", EdgeKind.CORR: "^", EdgeKind.FB: "D",
                None: "X"}
EDGE_NAMES = {EdgeKind.MAIN: "main", EdgeKind.OPT: "option", EdgeKind.CORR: "correction",
              EdgeKind.FB: "fallback", None: "none taken"}
#: colour of the steps that measured no error, and of the thresholds
NO_ERROR_COLOUR = "#8c8c8c"
EPS_COLOUR, EPS_MAX_COLOUR = "#2ca02c", "#d62728"
_PALETTE = ("#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
            "#7f7f7f", "#393b79", "#637939", "#8c6d31", "#843c39")
_MARKS = {StepKind.REPLAN: "replan (L3)", StepKind.ESCALATE: "escalation (L4)",
          StepKind.HUMAN: "human answer", StepKind.OVERRIDE: "override"}


@dataclass(frozen=True)
class TimelinePoint:
    """One step of the timeline.

    ``measured`` is true for an action step (the others, replan, escalate, human and
    override, measure no error: their ``e``, ``eps`` and ``eps_max`` are as logged, 0).
    ``chosen_kind`` is the kind of the edge taken (``main``, ``opt``, ``corr``, ``fb``).
    """

    step: int
    kind: str
    node: str
    action: str | None
    measured: bool
    e: float
    eps: float
    eps_max: float
    failed: bool
    emc_type: str
    emc_level: str
    correction: str | None
    handler: str | None
    chosen: str | None
    chosen_kind: str | None
    injected: str | None
    answer: str | None

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("e", "eps", "eps_max"):
            if not math.isfinite(d[k]):
                d[k] = str(d[k])
        return d


def edge_kind(key: str | None) -> str | None:
    """The kind of an edge from its key (``n1>n1:corr/retry`` -> ``corr``).

    >>> edge_kind("n1>n1:corr/retry"), edge_kind("n0>n1:main"), edge_kind(None)
    ('corr', 'main', None)
    """
    if not key or ":" not in key:
        return None
    return key.rsplit(":", 1)[-1].split("/", 1)[0]


def _num(x: Any) -> float:
    v = float_or_none(x)
    return 0.0 if v is None else v      # not ``or 0.0``: a logged -0.0 stays -0.0


def timeline_point(ev: dict[str, Any], index: int) -> TimelinePoint:
    """The :class:`TimelinePoint` of one logged step event (a dict, as in the session)."""
    rep = ev.get("report") or {}
    e, eps, eps_max = _num(ev.get("e")), _num(ev.get("eps")), _num(ev.get("eps_max"))
    measured = ev.get("kind") == StepKind.ACTION
    return TimelinePoint(
        step=ev.get("index", index), kind=str(ev.get("kind")), node=str(ev.get("node")),
        action=ev.get("action"), measured=measured, e=e, eps=eps, eps_max=eps_max,
        failed=measured and e > eps, emc_type=str(rep.get("type", "None")),
        emc_level=str(rep.get("level", "-")), correction=ev.get("correction"),
        handler=ev.get("handler"), chosen=ev.get("chosen"),
        chosen_kind=edge_kind(ev.get("chosen")), injected=ev.get("injected"),
        answer=(ev.get("answer") or {}).get("kind"))


def timeline_points(events: list) -> list[TimelinePoint]:
    """The timeline of live :class:`~hecg.core.events.StepEvent` objects (``executor.events``)
    or of event dicts, for a front end stepping an episode."""
    return [timeline_point(ev.to_json() if hasattr(ev, "to_json") else ev, k)
            for k, ev in enumerate(events)]


def error_timeline(session: Session) -> list[TimelinePoint]:
    """One :class:`TimelinePoint` per step record of ``session``, in order.

    Raises
    ------
    SessionCorruptError
        A step record that cannot be read (file, line, step and field named).
    """
    return [timeline_point(step_event(session, k, required=("kind", "node")), k)
            for k in range(len(session.steps))]


_BARS = "▁▂▃▄▅▆▇█"


def sparkline(points: list[TimelinePoint], width: int | None = None) -> str:
    """The timeline as one character per step: low bars up to ``eps``, middle ones up to
    ``eps_max``, a full bar above it (an infinite error too), ``·`` for a step that measured
    nothing. With ``width``, the last ``width`` steps.

    >>> p = [TimelinePoint(i, "action", "n", None, True, e, 0.1, 1.0, e > 0.1, "None", "-",
    ...                    None, None, None, None, None, None) for i, e in enumerate(
    ...                    [0.0, 0.1, 0.5, 1.0, 2.0, float("inf")])]
    >>> sparkline(p)
    '▁▂▄▇██'
    """
    out = []
    for p in points[-width:] if width else points:
        if not p.measured:
            out.append("·")
        elif p.e <= p.eps:
            out.append(_BARS[0] if p.e <= 0.5 * p.eps else _BARS[1])
        elif p.e <= p.eps_max:
            span = max(p.eps_max - p.eps, 1e-12)
            out.append(_BARS[2 + min(4, int(4 * (p.e - p.eps) / span))])
        else:
            out.append(_BARS[7])
    return "".join(out)


def type_colours(points: list[TimelinePoint]) -> dict[str, str]:
    """A colour per EMC type met in ``points`` (``None``, no error, grey), stable by name."""
    types = sorted({p.emc_type for p in points if p.measured and p.emc_type != "None"})
    out = {"None": NO_ERROR_COLOUR}
    out.update({t: _PALETTE[i % len(_PALETTE)] for i, t in enumerate(types)})
    return out


def plotted_values(points: list[TimelinePoint]) -> dict[str, list[float]]:
    """The y values the figure draws for each series, step by step (``nan`` where a step
    draws none): ``e`` with an infinite error at :func:`inf_row`, ``eps``, ``eps_max``."""
    top = inf_row(points)
    nan = math.nan
    return {"step": [float(p.step) for p in points],
            "e": [(top if math.isinf(p.e) else p.e) if p.measured else nan for p in points],
            "eps": [p.eps if p.measured else nan for p in points],
            "eps_max": [p.eps_max if p.measured else nan for p in points]}


def inf_row(points: list[TimelinePoint]) -> float:
    """The height at which infinite errors are drawn: above every finite value."""
    finite = [v for p in points if p.measured for v in (p.e, p.eps_max)
              if math.isfinite(v)]
    return 1.25 * max([1.0, *finite])


def timeline_figure(points: list[TimelinePoint], title: str = ""):
    """A :class:`matplotlib.figure.Figure` of the timeline (on an Agg canvas).

    The artists carry ids (``gid``): ``e:<EMC type>:<edge kind>`` per point group,
    ``eps`` and ``eps_max`` for the threshold lines. Text from the session is drawn
    with control characters made visible and never read as math (``parse_math=False``).
    """
    n = len(points)
    tf = TimelineFigure(figsize=(max(7.0, min(30.0, 2.5 + 0.35 * n)), 4.8), dpi=DPI,
                        fixed=False)
    tf.draw(points, title)
    return tf.fig


def canvas_png(canvas) -> bytes:
    """What an Agg canvas holds now, as PNG bytes (nothing drawn anew)."""
    import numpy as np

    return array_png(np.asarray(canvas.buffer_rgba())[..., :3])


def array_png(rgb, compress_level: int = 3) -> bytes:
    """An ``(height, width, 3)`` array of 8-bit RGB pixels as PNG bytes."""
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(rgb, "RGB").save(out, format="png", compress_level=compress_level)
    return out.getvalue()


class TimelineFigure:
    """One timeline figure kept across the steps of an episode (a widget's picture).

    :meth:`draw` draws ``points`` on it: where they extend the points drawn before (one
    more step), only the new steps' artists are added and the lines' data extended; else
    (another title, fewer or other points, a new EMC type or a new infinite-error row) the
    axes are drawn again from scratch. :meth:`png` renders it with the Agg canvas.

    ``fixed`` (a figure redrawn every step): fixed margins (no layout pass), the step axis
    drawn to the next multiple of ten steps, and the axes, ticks and legend kept as pixels
    until one of them changes; a step then only draws the lines, points and labels.
    """

    def __init__(self, figsize: tuple[float, float] = (10.0, 3.6), dpi: int = DPI,
                 fixed: bool = True):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=figsize, dpi=dpi, facecolor="white",
                          layout=None if fixed else "constrained")
        if fixed:
            self.fig.subplots_adjust(left=0.07, right=0.7, bottom=0.14, top=0.9)
        FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot()
        self.fixed = fixed
        self.points: list[TimelinePoint] = []
        self._title: str | None = None
        self._shown = None
        self._dynamic: list[Any] = []
        self._background = None

    def draw(self, points: list[TimelinePoint], title: str = "",
             shown: int | None = None, shown_colour: str = "#3182bd") -> None:
        """Show ``points`` (``shown``: the step marked by a wide pale line)."""
        points = list(points)
        old = self.points
        if (title != self._title or len(points) < len(old) or points[:len(old)] != old
                or inf_row(points) != inf_row(old) or type_colours(points) != type_colours(old)
                or not old):
            self._start(title, points)
        self._add(points)
        if shown is None:
            if self._shown is not None:
                self._shown.set_visible(False)
        elif self._shown is None:
            self._shown = self._moving(self.ax.axvline(shown, color=shown_colour, lw=6,
                                                       alpha=0.15, zorder=0, gid="shown"))
        else:
            self._shown.set_xdata([shown, shown])
            self._shown.set_visible(True)

    def png(self) -> bytes:
        canvas = self.fig.canvas
        if not self.fixed:
            canvas.draw()
            return canvas_png(canvas)
        if self._background is None:
            canvas.draw()               # everything but the moving artists
            self._background = canvas.copy_from_bbox(self.fig.bbox)
        else:
            canvas.restore_region(self._background)
        for a in sorted(self._dynamic, key=lambda a: a.get_zorder()):
            if a.get_visible():
                self.ax.draw_artist(a)
        return canvas_png(canvas)

    def _moving(self, artist):
        """``artist``, drawn at every step over the kept pixels (``fixed``)."""
        if self.fixed:
            artist.set_animated(True)
            self._dynamic.append(artist)
        return artist

    def _start(self, title: str, points: list[TimelinePoint]) -> None:
        from matplotlib.ticker import MaxNLocator

        ax = self.ax
        ax.clear()
        self._title, self.points, self._shown = title, [], None
        self._dynamic, self._background = [], None
        self._top = top = inf_row(points)
        self._colours = type_colours(points)
        self._groups: dict[tuple[str, str | None], list[int]] = {}
        self._scatter: dict[tuple[str, str | None], Any] = {}
        self._last_label = -2
        self._eps = self._moving(ax.step([], [], where="mid", color=EPS_COLOUR, ls="--",
                                         lw=1.2, gid="eps")[0])
        self._eps_max = self._moving(ax.step([], [], where="mid", color=EPS_MAX_COLOUR,
                                             ls="--", lw=1.2, gid="eps_max")[0])
        ax.axhline(top, color="#bbbbbb", ls=":", lw=0.8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(-0.04 * top, top * 1.08)
        ticks = [t for t in ax.get_yticks() if 0 <= t < top * 0.95]
        ax.set_yticks([*ticks, top], [*(f"{t:g}" for t in ticks), "inf"])
        ax.set_ylim(-0.04 * top, top * 1.08)
        ax.set_xlabel("step")
        ax.set_ylabel("error e")
        ax.set_title(visible(title), parse_math=False)

    def _add(self, points: list[TimelinePoint]) -> None:
        """Draw the steps of ``points`` past those drawn."""
        ax, top, start = self.ax, self._top, len(self.points)
        new = points[start:]
        if not new and start:
            return
        vals = plotted_values(points)
        xs = vals["step"]
        self._eps.set_data(xs, vals["eps"])
        self._eps_max.set_data(xs, vals["eps_max"])
        grown = set()
        for i, p in enumerate(new, start):
            if p.measured:
                self._groups.setdefault((p.emc_type, p.chosen_kind), []).append(i)
                grown.add((p.emc_type, p.chosen_kind))
            if p.measured and p.failed and (p.correction or p.handler):
                label = " ".join(x for x in (p.correction, p.handler) if x)
                lift = 17 if i == self._last_label + 1 else 7   # neighbours' one above another
                self._last_label = i if lift == 7 else -2
                self._moving(ax.annotate(visible(label), (xs[i], vals["e"][i]),
                                         xytext=(0, lift), textcoords="offset points",
                                         ha="center", fontsize=8, annotation_clip=False)
                             ).set_parse_math(False)
            elif not p.measured:
                self._moving(ax.axvline(xs[i], color="#9467bd" if p.kind == StepKind.REPLAN
                                        else "#e377c2", lw=1.0, alpha=0.6, zorder=1))
                what = _MARKS.get(p.kind, p.kind)
                if p.answer:
                    what += f": {p.answer}"
                self._moving(ax.text(xs[i], top * 0.97, visible(what), rotation=90, va="top",
                                     ha="right", fontsize=7, color="#555555",
                                     parse_math=False))
        new_group = False
        for key in sorted(grown, key=lambda k: (k[0], str(k[1]))):
            pts = [(xs[i], vals["e"][i]) for i in self._groups[key]]
            if key in self._scatter:
                self._scatter[key].set_offsets(pts)
                continue
            etype, kind = key
            self._scatter[key] = self._moving(ax.scatter(
                [x for x, _ in pts], [y for _, y in pts], s=46, zorder=3,
                c=self._colours[etype], marker=EDGE_MARKERS.get(kind, "X"),
                edgecolors="black", linewidths=0.5, gid=visible(f"e:{etype}:{kind}")))
            new_group = True
        self.points = list(points)
        n = len(points)
        right = max((10 * math.ceil(n / 10) if self.fixed else n) - 0.4, 0.6)
        if ax.get_xlim() != (-0.6, right):
            ax.set_xlim(-0.6, right)
            self._background = None
        ax.set_ylim(-0.04 * top, top * 1.08)
        if new_group or not start:
            self._legend()
            self._background = None

    def _legend(self) -> None:
        from matplotlib.lines import Line2D

        groups = self._groups
        handles = [Line2D([], [], color=EPS_COLOUR, ls="--", label="eps"),
                   Line2D([], [], color=EPS_MAX_COLOUR, ls="--", label="eps_max")]
        handles += [Line2D([], [], ls="", marker="o", color=c, markeredgecolor="black",
                           label=visible("no error" if t == "None" else t))
                    for t, c in self._colours.items() if any(g[0] == t for g in groups)]
        kinds = sorted({k for _, k in groups}, key=lambda k: list(EDGE_MARKERS).index(k)
                       if k in EDGE_MARKERS else 99)
        handles += [Line2D([], [], ls="", marker=EDGE_MARKERS.get(k, "X"), color="white",
                           markeredgecolor="black", label=f"edge: {EDGE_NAMES.get(k, k)}")
                    for k in kinds]
        legend = self.ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                                fontsize=8, frameon=False)
        for t in legend.get_texts():
            t.set_parse_math(False)


def session_title(session: Session) -> str:
    """``task variant seed`` of a session's header (for the figure's title)."""
    h = session.header
    cfg = h.get("config") if isinstance(h.get("config"), dict) else {}
    parts = [cfg.get("task_id", h.get("task_id")), h.get("task_name"),
             cfg.get("variant", h.get("variant"))]
    seed = cfg.get("seed", h.get("seed"))
    text = " ".join(str(p) for p in parts if isinstance(p, str) and p)
    return text + (f" seed {seed}" if isinstance(seed, int) else "")


def figure_bytes(fig, fmt: str) -> bytes:
    """The figure as PNG or SVG bytes."""
    if fmt not in FORMATS:
        raise ConfigError(f"unknown figure format {fmt!r}; choose from {', '.join(FORMATS)}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=DPI, facecolor="white",
                metadata={"Software": "hecg"} if fmt == "png" else {"Creator": "hecg"})
    return buf.getvalue()


def figure_format(out: str | os.PathLike[str], fmt: str | None = None) -> str:
    """The format of an output file: ``fmt`` if given, else its suffix (``.png``, ``.svg``).

    Raises
    ------
    ConfigError
        Neither says PNG or SVG.
    """
    fmt = fmt or Path(out).suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"--out {out}: give a file name ending in .png or .svg")
    return fmt


def write_timeline(session: Session, out: str | os.PathLike[str],
                   fmt: str | None = None) -> Path:
    """Draw the timeline of ``session`` into ``out`` (PNG or SVG by its suffix), through a
    temporary file renamed into place (:func:`hecg.io.safeio.atomic_write`)."""
    from hecg.io.safeio import atomic_write

    fmt = figure_format(out, fmt)
    fig = timeline_figure(error_timeline(session), session_title(session))
    return atomic_write(out, figure_bytes(fig, fmt), error=ConfigError)


__all__ = ["TimelinePoint", "EDGE_MARKERS", "edge_kind", "timeline_point", "timeline_points",
           "error_timeline",
           "sparkline", "type_colours", "plotted_values", "inf_row", "timeline_figure",
           "TimelineFigure", "canvas_png", "array_png", "session_title", "figure_bytes", "figure_format", "write_timeline", "FORMATS"]
