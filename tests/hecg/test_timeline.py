"""`hecg plot`: the error timeline of a real session, its values against the log."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.io.jsonvalues import decode_float
from hecg.records.session import SessionWriter, read_session
from hecg.research.timeline import (
    error_timeline,
    inf_row,
    plotted_values,
    sparkline,
    timeline_figure,
    write_timeline,
)
from tests.hecg.cli_helpers import hecg, one_error_line


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """An episode with failures, a replan and L4 escalations (an infinite error included)."""
    d = tmp_path_factory.mktemp("sessions")
    res = run_episode(EpisodeConfig("11_1", "full", 0, 0.5, hardware_rate=0.05), session_dir=d)
    return res.session


def logged(path) -> list[dict]:
    with open(path) as f:
        return [r["event"] for r in map(json.loads, f) if r["type"] == "step"]


def test_the_timeline_holds_the_logged_numbers(session):
    evs = logged(session)
    pts = error_timeline(read_session(session))
    assert len(pts) == len(evs)
    kinds = {ev["kind"] for ev in evs}
    assert {"action", "replan", "escalate", "human"} <= kinds
    assert any(math.isinf(p.e) for p in pts)
    for p, ev in zip(pts, evs, strict=True):
        assert (p.step, p.kind, p.node) == (ev["index"], ev["kind"], ev["node"])
        assert p.e == decode_float(ev["e"]) or (math.isnan(p.e) and ev["e"] == "nan")
        assert (p.eps, p.eps_max) == (decode_float(ev["eps"]), decode_float(ev["eps_max"]))
        assert p.emc_type == ev["report"]["type"] and p.correction == ev["correction"]
        assert p.chosen == ev["chosen"]
        assert p.measured == (ev["kind"] == "action")
        assert p.failed == (ev["kind"] == "action" and p.e > p.eps)


def test_the_figure_draws_those_numbers(session):
    pts = error_timeline(read_session(session))
    fig = timeline_figure(pts, "t")
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines() if ln.get_gid()}
    measured = [p for p in pts if p.measured]
    for name in ("eps", "eps_max"):
        ys = np.asarray(lines[name].get_ydata(), float)
        got = [y for y in ys if not math.isnan(y)]
        assert got == [getattr(p, name) for p in measured]
    top = inf_row(pts)
    drawn = {}
    for coll in ax.collections:
        if (coll.get_gid() or "").startswith("e:"):
            for x, y in coll.get_offsets():
                drawn[int(x)] = float(y)
    assert drawn == {p.step: (top if math.isinf(p.e) else p.e) for p in measured}
    assert plotted_values(pts)["e"] == [
        (top if math.isinf(p.e) else p.e) if p.measured else pytest.approx(math.nan,
                                                                           nan_ok=True)
        for p in pts]
    assert len(sparkline(pts)) == len(pts)


def test_cli_writes_png_and_svg(session, tmp_path):
    from PIL import Image

    png, svg = tmp_path / "t.png", tmp_path / "t.svg"
    for out in (png, svg):
        p = hecg("plot", session, "--out", out, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        assert str(out) in p.stdout
    img = Image.open(png)
    assert img.format == "PNG"
    w, h = img.size
    assert w >= 800 and h >= 500
    px = np.asarray(img.convert("RGB"))
    assert px.std() > 10                           # not blank
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 20
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert len(list(root.iter("{http://www.w3.org/2000/svg}path"))) > 20


def test_text_from_the_session_is_never_math_nor_control(tmp_path):
    path = tmp_path / "hostile.jsonl"
    with SessionWriter(path, {"task_id": "$\\frac{1}{0", "variant": "full", "seed": 0}) as w:
        for i in range(3):
            ev = {"index": i, "kind": "action", "node": f"$x^{i}\x1b[31m", "e": 1.0,
                  "eps": 0.1, "eps_max": 1.0, "correction": "L1", "handler": "$\\oops$",
                  "report": {"type": "$Bad_{type}\x07", "level": "L1"},
                  "chosen": f"n{i}>n{i}:corr/$retry"}
            w.write_step({"index": i, "event": ev})
    out = tmp_path / "h.svg"
    write_timeline(read_session(path), out)
    text = out.read_text()
    assert "\x1b" not in text and "\x07" not in text
    write_timeline(read_session(path), tmp_path / "h.png")


def test_bad_inputs_are_one_line(session, tmp_path):
    junk = tmp_path / "junk.jsonl"
    junk.write_text("nope\n")
    for args in (("plot", session, "--out", tmp_path / "t.jpg"),
                 ("plot", tmp_path / "missing.jsonl", "--out", tmp_path / "t.png"),
                 ("plot", junk, "--out", tmp_path / "t.png"),
                 ("plot", session, "--out", session),
                 # a missing folder outside the working folder is not created
                 ("plot", session, "--out", tmp_path.parent / f"{tmp_path.name}-no" / "t.png")):
        p = hecg(*args, cwd=tmp_path)
        assert p.returncode == 2
        one_error_line(p)


def test_live_events_give_the_logged_timeline(tmp_path):
    from hecg.core.human import run_answered
    from hecg.episodes.episode import start_episode
    from hecg.research.timeline import timeline_points

    ep = start_episode(EpisodeConfig("27_2", "full", 1, 0.3), session_dir=tmp_path)
    for _ in run_answered(ep.executor, ep.human):
        pass
    res = ep.close()
    assert timeline_points(ep.executor.events) == error_timeline(read_session(res.session))
