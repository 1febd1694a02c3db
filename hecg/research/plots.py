"""PNG figures of a bench run: threshold sensitivity, transition distribution, EMC confusion,
the belief's reliability diagram.

The figures need matplotlib (a core dependency). It is imported only when a figure is
drawn, and every figure is a :class:`matplotlib.figure.Figure` drawn on the Agg canvas of
this module: pyplot is never imported, so no GUI backend is ever started and the
process-wide backend is left as it is.

The numbers plotted are those of :mod:`hecg.research.report`: the threshold sensitivity pools every
fault rate, the transition distribution and the EMC confusion read the episodes of
:func:`hecg.research.report.nominal_episodes` (threshold scale 1 when the bench ran it).

Examples
--------
>>> import tempfile
>>> from hecg.research.bench import bench
>>> out = bench(["27_2"], ["flat", "full"], seeds=[1], fault_rates=[0.1, 0.3],
...             threshold_scales=[0.5, 1.0])
>>> [p.name for p in write_plots(out, tempfile.mkdtemp())]
['threshold_sensitivity.png', 'transition_distribution.png', 'emc_confusion.png', 'belief_reliability.png']
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hecg.research.metrics import emc_confusion
from hecg.research.report import (
    TRANSITION_KINDS,
    nominal_episodes,
    regime_names,
    threshold_sensitivity,
    transition_shares,
)
from hecg.research.stats import expected_calibration_error, reliability_table
from hecg.vocab import EdgeKind

DPI = 150
THRESHOLD_SIZE = (8.0, 5.0)
"""Inches of ``threshold_sensitivity.png`` (1200 x 750 pixels at :data:`DPI`)."""
TRANSITION_SIZE = (12.0, 5.5)
"""Inches of ``transition_distribution.png`` for up to three fault rates (1800 x 825
pixels); each further rate adds :data:`TRANSITION_EXTRA_WIDTH`."""
TRANSITION_EXTRA_WIDTH = 3.5
CONFUSION_SIZE = (9.0, 7.5)
"""Inches of ``emc_confusion.png`` (1350 x 1125 pixels)."""
RELIABILITY_SIZE = (8.0, 6.0)
"""Inches of ``belief_reliability.png`` (1200 x 900 pixels)."""

KIND_LABELS = {EdgeKind.MAIN: "main", EdgeKind.OPT: "option", EdgeKind.CORR: "correction",
               EdgeKind.FB: "fallback"}
KIND_COLORS = {EdgeKind.MAIN: "#4c72b0", EdgeKind.OPT: "#55a868", EdgeKind.CORR: "#dd8452",
               EdgeKind.FB: "#c44e52"}
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
LINESTYLES = ("-", "--", "-.", ":")
RC = {"font.size": 11, "axes.titlesize": 12, "axes.labelsize": 12, "legend.fontsize": 10,
      "xtick.labelsize": 10, "ytick.labelsize": 10, "figure.titlesize": 14}


def _figure(size: tuple[float, float]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout="constrained", facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, facecolor="white")
    return path


def _episodes(result: dict[str, Any] | Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    if isinstance(result, dict):
        return list(result.get("episodes", []))
    return list(result)


def _context():
    import matplotlib

    return matplotlib.rc_context(RC)


# ---------------------------------------------------------------------------------------------


def plot_threshold_sensitivity(episodes: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """TSR against the threshold scale, one line per variant.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.
    path : Path
        The PNG to write.

    Returns
    -------
    Path or None
        ``path``, or ``None`` (nothing written) when the bench ran fewer than two scales.
    """
    rep = threshold_sensitivity(episodes)
    if rep.skipped:
        return None
    scales = rep.rows[0]["scales"]
    with _context():
        fig = _figure(THRESHOLD_SIZE)
        ax = fig.add_subplot()
        for i, row in enumerate(rep.rows):
            pts = [(s, row[f"tsr@{s:g}"]) for s in scales if row[f"tsr@{s:g}"] is not None]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], label=row["variant"],
                    marker=MARKERS[i % len(MARKERS)], linestyle=LINESTYLES[i % len(LINESTYLES)],
                    markersize=9 - 0.6 * (i % 6), linewidth=1.8, alpha=0.9)
        ax.set_xscale("log", base=2)
        ax.set_xticks(scales, [f"{s:g}" for s in scales])
        ax.minorticks_off()
        if min(scales) <= 1.0 <= max(scales):
            ax.axvline(1.0, color="0.6", linestyle=":", linewidth=1, zorder=0)
        lo = min(v for r in rep.rows for k, v in r.items() if k.startswith("tsr@") and v is not None)
        ax.set_ylim(max(0.0, lo - 0.05), 1.02)
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("threshold scale (multiplies every node's eps and eps_max)")
        ax.set_ylabel("task success rate (TSR)")
        ax.set_title(f"Threshold sensitivity by policy variant\n({rep.caption})")
        ax.legend(title="variant", loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        return _save(fig, path)


def plot_transition_distribution(episodes: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """Stacked bars of the main / option / correction / fallback share per variant.

    One panel per fault rate (named low / moderate / high error for three rates), one bar
    per variant, the shares in percent of the variant's decisions at that rate.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``.
    path : Path
        The PNG to write.

    Returns
    -------
    Path or None
        ``path``, or ``None`` when no episode recorded a transition.
    """
    from hecg.core.policy import VARIANTS

    eps, scale = nominal_episodes(episodes)
    if transition_shares(eps)[0] == 0:
        return None
    names = regime_names(float(e["fault_rate"]) for e in eps)
    variants = [v for v in VARIANTS if any(e["variant"] == v for e in eps)]
    width = TRANSITION_SIZE[0] + TRANSITION_EXTRA_WIDTH * max(0, len(names) - 3)
    with _context():
        fig = _figure((width, TRANSITION_SIZE[1]))
        axes = fig.subplots(1, len(names), sharey=True, squeeze=False)[0]
        for ax, (rate, regime) in zip(axes, names.items(), strict=True):
            at = [e for e in eps if float(e["fault_rate"]) == rate]
            shown = [v for v in variants if any(e["variant"] == v for e in at)]
            shares = {v: transition_shares(e for e in at if e["variant"] == v)[1] for v in shown}
            bottom = [0.0] * len(shown)
            x = list(range(len(shown)))
            for kind in TRANSITION_KINDS:
                vals = [shares[v][kind] for v in shown]
                ax.bar(x, vals, bottom=bottom, color=KIND_COLORS[kind], label=KIND_LABELS[kind],
                       width=0.75, edgecolor="white", linewidth=0.5)
                for xi, b, val in zip(x, bottom, vals, strict=True):
                    if val >= 6.0:
                        ax.text(xi, b + val / 2, f"{val:.0f}", ha="center", va="center",
                                fontsize=8, color="white")
                bottom = [b + val for b, val in zip(bottom, vals, strict=True)]
            ax.set_xticks(x, shown, rotation=35, ha="right")
            named = not regime.startswith("fault rate")
            ax.set_title(f"{regime} error\n(fault rate {rate:g})" if named else regime)
            ax.set_ylim(0, 100)
            ax.grid(True, axis="y", alpha=0.3)
        axes[0].set_ylabel("share of decisions (%)")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=4, frameon=False,
                   title="chosen edge")
        fig.suptitle(f"Transition type distribution by error regime ({scale})")
        return _save(fig, path)


def _tick_label(label: str) -> str:
    head, _, tail = label.partition(".")
    return f"{head}\n({tail})" if tail else head


def plot_emc_confusion(episodes: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """Heat map of the EMC confusion matrix: injected type (rows) against classified type.

    Each cell shows its count; its colour is the count's share of the row (the injected
    type's faults), so the diagonal reads as per-type recall.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes``; every variant's injected faults are counted.
    path : Path
        The PNG to write.

    Returns
    -------
    Path or None
        ``path``, or ``None`` when no fault was injected.
    """
    eps, scale = nominal_episodes(episodes)
    pairs = [tuple(p) for e in eps for p in e.get("emc_pairs", [])]
    if not pairs:
        return None
    conf = emc_confusion(pairs)
    labels, matrix = conf["labels"], conf["matrix"]
    share = [[n / max(sum(row), 1) for n in row] for row in matrix]
    with _context():
        fig = _figure(CONFUSION_SIZE)
        ax = fig.add_subplot()
        im = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0, aspect="auto")
        for i, row in enumerate(matrix):
            for j, n in enumerate(row):
                if n or i == j:
                    ax.text(j, i, f"{n}", ha="center", va="center", fontsize=11,
                            color="white" if share[i][j] > 0.55 else "black")
        ticks = [_tick_label(lab) for lab in labels]
        ax.set_xticks(range(len(labels)), ticks, rotation=35, ha="right")
        ax.set_yticks(range(len(labels)), ticks)
        ax.set_xlabel("type the error matrix classified")
        ax.set_ylabel("injected (ground-truth) type")
        ax.set_title(f"EMC confusion matrix: {len(pairs)} injected faults\n"
                     f"(every variant, {scale})")
        cbar = fig.colorbar(im, ax=ax, shrink=0.85)
        cbar.set_label("share of the injected type's faults")
        return _save(fig, path)


def _confidences(e: dict[str, Any], key: str) -> list[float] | None:
    """An episode row's confidences of one field (``None``: the row lacks them)."""
    pairs = e.get("emc_pairs", [])
    given = e.get(key)
    if not isinstance(given, list) or len(given) != len(pairs):
        return None
    return [float(c) if isinstance(c, int | float) and not isinstance(c, bool)
            and math.isfinite(c) else 1.0 for c in given]


def belief_reliability(episodes: Sequence[dict[str, Any]], bins: int = 10
                       ) -> dict[str, Any] | None:
    """The numbers of ``belief_reliability.png``: the judged steps' pairs and, for what the
    reports stated (``emc_confidence``) and, where every row has it, for the posterior
    before calibration (``emc_posterior``), the reliability table and the ECE
    (:func:`hecg.research.stats.reliability_table`). ``None`` without judged steps.

    >>> row = {"emc_pairs": [["Timeout", "Timeout"], ["Timeout", "None"]],
    ...        "emc_confidence": [0.7, 0.6], "emc_posterior": [0.9, 0.8]}
    >>> out = belief_reliability([row], bins=2)
    >>> sorted(out["series"]), round(out["series"]["stated"]["ece"], 3), out["steps"]
    (['posterior', 'stated'], 0.15, 2)
    """
    eps, _ = nominal_episodes(episodes)
    eps = [e for e in eps if e.get("emc_pairs")]
    pairs = [tuple(p) for e in eps for p in e["emc_pairs"]]
    if not pairs:
        return None
    series = {}
    for name, key in (("posterior", "emc_posterior"), ("stated", "emc_confidence")):
        got = [_confidences(e, key) for e in eps]
        if key == "emc_confidence":
            got = [c if c is not None else [1.0] * len(e["emc_pairs"])
                   for c, e in zip(got, eps, strict=True)]
        if any(c is None for c in got):
            continue
        conf = [c for cs in got for c in cs]
        series[name] = {"table": reliability_table(pairs, conf, bins),
                        "ece": expected_calibration_error(pairs, conf, bins)}
    if "posterior" in series and series["posterior"]["table"] == series["stated"]["table"]:
        del series["posterior"]         # nothing calibrated: one series
    return {"steps": len(pairs), "series": series}


def plot_belief_reliability(episodes: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """The belief's reliability diagram over the steps it judged: accuracy against the
    confidence stated, in ten bins, each bar labelled with its count, the diagonal of a
    calibrated belief; the posterior before calibration beside it when the rows hold it.

    Parameters
    ----------
    episodes : list of dict
        The bench output's ``episodes`` (threshold scale 1 when the bench ran it).
    path : Path
        The PNG to write.

    Returns
    -------
    Path or None
        ``path``, or ``None`` when the error matrix judged no step.
    """
    data = belief_reliability(episodes)
    if data is None:
        return None
    names = [n for n in ("posterior", "stated") if n in data["series"]]
    colors = {"posterior": "#c44e52", "stated": "#4c72b0"}
    titles = {"posterior": "posterior (before calibration)",
              "stated": "stated confidence" + (" (calibrated)" if len(names) > 1 else "")}
    width = 0.1 / len(names)
    with _context():
        fig = _figure(RELIABILITY_SIZE)
        ax = fig.add_subplot()
        ax.plot([0, 1], [0, 1], color="#888888", linestyle="--", linewidth=1,
                label="calibrated (accuracy = confidence)")
        for i, name in enumerate(names):
            s = data["series"][name]
            rows = [r for r in s["table"] if r[4]]
            xs = [r[0] + width * (i + 0.5) for r in rows]
            ax.bar(xs, [r[3] for r in rows], width=width * 0.9, color=colors[name],
                   alpha=0.8, label=f"{titles[name]}: ECE {s['ece']:.3f}")
            ax.plot([r[2] for r in rows], [r[3] for r in rows], marker="o",
                    color=colors[name], linewidth=1)
            for x, r in zip(xs, rows, strict=True):
                ax.text(x, r[3] + 0.01, str(r[4]), ha="center", va="bottom", fontsize=8)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.08)
        ax.set_xticks([b / 10 for b in range(11)])
        ax.set_xlabel("confidence of the reported type (bins of 0.1; dots: mean confidence)")
        ax.set_ylabel("share of reports whose type was right")
        ax.set_title(f"Belief reliability: {data['steps']} judged steps (count on each bar)")
        ax.legend(loc="upper left")
        return _save(fig, path)


PLOTS: dict[str, Callable[[Sequence[dict[str, Any]], Path], Path | None]] = {
    "threshold_sensitivity.png": plot_threshold_sensitivity,
    "transition_distribution.png": plot_transition_distribution,
    "emc_confusion.png": plot_emc_confusion,
    "belief_reliability.png": plot_belief_reliability,
}
SKIP_REASONS = {
    "threshold_sensitivity.png": "needs at least two threshold scales",
    "transition_distribution.png": "no transition was recorded",
    "emc_confusion.png": "no fault was injected",
    "belief_reliability.png": "the error matrix judged no step",
}


def write_plots(result: dict[str, Any] | Sequence[dict[str, Any]], folder: str | Path,
                on_skip: Callable[[str], None] | None = None) -> list[Path]:
    """Write the bench's figures as PNG files (150 dpi) into ``folder``.

    Parameters
    ----------
    result : dict or list of dict
        What :func:`hecg.research.bench.bench` returns (its ``episodes`` are read), or the episodes.
    folder : str or Path
        Created (with its parents) when missing.
    on_skip : callable, optional
        Called with one line (``"NAME: reason"``) for each figure not written because the
        bench has no data for it.

    Returns
    -------
    list of Path
        The files written, among ``threshold_sensitivity.png`` (needs two threshold scales
        or more), ``transition_distribution.png``, ``emc_confusion.png`` (needs injected
        faults) and ``belief_reliability.png`` (needs steps the error matrix judged).

    Raises
    ------
    OSError
        When the folder cannot be created or a file cannot be written.
    """
    eps = _episodes(result)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in PLOTS.items():
        path = draw(eps, folder / name)
        if path is not None:
            written.append(path)
        elif on_skip is not None:
            on_skip(f"{name}: {SKIP_REASONS[name]}")
    return written
