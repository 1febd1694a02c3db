"""The plan graph drawn: node statuses from real sessions, layouts, `hecg graph --format png|svg`."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from hecg.core.build import from_actions
from hecg.core.environment import Action
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.io.jsonvalues import decode_float
from hecg.records.session import read_session
from hecg.research.graph_draw import (
    STATUS_COLOUR,
    draw_graph,
    graph_at,
    graph_drawing,
    layered_layout,
    node_status,
    session_drawing,
)
from tests.hecg.cli_helpers import hecg, one_error_line

EXAMPLE = "sessions/examples/27_2-full-s3-faults0.3.jsonl"


@pytest.fixture(scope="module")
def replanned(tmp_path_factory):
    """An episode with failures, corrections, two replans and two L4 escalations."""
    d = tmp_path_factory.mktemp("sessions")
    return run_episode(EpisodeConfig("11_1", "full", 0, 0.5, hardware_rate=0.05),
                       session_dir=d).session


def logged(path) -> list[dict]:
    with open(path) as f:
        return [r["event"] for r in map(json.loads, f) if r["type"] == "step"]


def expected(evs: list[dict], k: int) -> dict[str, str]:
    """What the log says of each action node it reached by step k (the current node
    aside): failed at its last try or not, and whether it ever failed before."""
    tries: dict[str, list[bool]] = {}
    for ev in evs[: k + 1]:
        if ev["kind"] == "action":
            tries.setdefault(ev["node"], []).append(
                decode_float(ev["e"]) > decode_float(ev["eps"]))
    out = {}
    for node, failed in tries.items():
        if failed[-1]:
            out[node] = "retried" if sum(failed) > 1 and failed[-2] else "failed"
        else:
            out[node] = "recovered" if any(failed) else "ok"
    return out


@pytest.mark.parametrize("which", ["example", "replanned"])
def test_statuses_match_the_log_at_every_step(which, replanned):
    path = EXAMPLE if which == "example" else replanned
    s, evs = read_session(path), logged(path)
    for k in range(len(evs)):
        st = node_status(s, k)
        graph = graph_at(s, k)
        assert set(st) == {n.id for n in graph.nodes()}
        ev = evs[k]
        if ev["state"] == "AWAITING_HUMAN":
            assert st[ev["node"]] == "awaiting"
        elif ev["state"] == "RUNNING" and ev.get("next_node"):
            assert st[ev["next_node"]] == "current"
        want = expected(evs, k)
        for node, status in want.items():
            if node != ev.get("next_node"):
                assert st[node] == status, (k, node)
        reached = set(want) | {ev.get("next_node"), ev["node"]}
        assert all(v == "pending" for n, v in st.items() if n not in reached
                   and not n.startswith("fb.")), k
    assert node_status(s, -1)[graph_at(s, -1).root] == "current"


def test_the_graph_grows_with_each_replan(replanned):
    s, evs = read_session(replanned), logged(replanned)
    first = next(i for i, ev in enumerate(evs) if ev["kind"] == "replan" and ev["new_nodes"])
    before, after = graph_at(s, first - 1), graph_at(s, first)
    new = evs[first]["new_nodes"]
    assert not any(before.has_node(n) for n in new)
    assert all(after.has_node(n) for n in new)
    assert [after.node(n).action.script() for n in new] == evs[first]["new_plan"]
    logonly = graph_at(s, first, replay=False)          # without re-executing: from the log
    assert all(logonly.has_node(n) for n in new)
    assert [logonly.node(n).action.script() for n in new] == evs[first]["new_plan"]


def test_layout_places_every_node_apart():
    g = from_actions([Action("WALK", (("kitchen", 205),)), Action("GRAB", (("cup", 7),)),
                      Action("PUTBACK", (("cup", 7), ("table", 9)))])
    pos = layered_layout(g)
    assert set(pos) == {n.id for n in g.nodes()}
    assert len(set(pos.values())) == len(pos)
    assert [pos[n.id][1] for n in g.main_path()] == [0.0, -1.0, -2.0]
    assert pos["n1.refind"][1] == pos["n1"][1] and pos["n1.refind"][0] > pos["n1"][0]


def test_drawing_data_marks_the_chosen_edge_and_colours(replanned):
    s, evs = read_session(replanned), logged(replanned)
    k = next(i for i, ev in enumerate(evs) if ev.get("chosen"))
    d = session_drawing(s, k)
    assert [e.key for e in d.edges if e.chosen] == [evs[k]["chosen"]]
    for n in d.nodes:
        assert n.colour == STATUS_COLOUR[n.status]
    kinds = {e.kind for e in d.edges}
    assert kinds == {"main", "opt", "corr", "fb"}


def non_blank_png(path):
    from PIL import Image

    img = Image.open(path)
    assert img.format == "PNG"
    px = np.asarray(img.convert("RGB"))
    assert img.size[0] > 400 and img.size[1] > 300
    assert px.std() > 10 and len(np.unique(px.reshape(-1, 3), axis=0)) > 20
    return px


def test_cli_draws_a_task_and_a_session(replanned, tmp_path):
    png, svg = tmp_path / "task.png", tmp_path / "task.svg"
    for out, fmt in ((png, "png"), (svg, "svg")):
        p = hecg("graph", "--task", "27_2", "--format", fmt, "--out", out, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
    non_blank_png(png)
    assert ET.parse(svg).getroot().tag.endswith("svg")
    early, late = tmp_path / "s0.png", tmp_path / "end.png"
    p = hecg("graph", "--session", replanned, "--step", 0, "--format", "png", "--out", early,
             cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    p = hecg("graph", "--session", replanned, "--format", "png", "--out", late, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "recovered" in p.stdout
    a, b = non_blank_png(early), non_blank_png(late)
    assert a.shape != b.shape or (a != b).any()      # the replans and statuses show
    p = hecg("graph", "--session", replanned, "--format", "json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    ids = {n["id"] for n in json.loads(p.stdout)["nodes"]}
    assert any(i.startswith("r1.") for i in ids)


def test_hostile_names_are_drawn_as_text(tmp_path):
    g = from_actions([Action("WALK", (("$\\frac{1}{0\x1b]0;x\x07", 205),))])
    d = graph_drawing(g, title="$\\oops")
    assert all("\x1b" not in n.label for n in d.nodes)
    fig = draw_graph(d)
    fig.savefig(tmp_path / "h.svg")
    assert "\x1b" not in (tmp_path / "h.svg").read_text()


def test_bad_inputs_are_one_line(replanned, tmp_path):
    for args in (("graph", "--session", replanned, "--step", 999, "--format", "png", "--out",
                  tmp_path / "x.png"),
                 ("graph", "--task", "27_2", "--format", "png"),
                 ("graph", "--task", "27_2", "--session", replanned),
                 ("graph", "--format", "json"),
                 ("graph", "--task", "27_2", "--step", 3),
                 ("graph", "--task", "nope", "--format", "svg", "--out", tmp_path / "x.svg"),
                 ("graph", "--session", tmp_path / "missing.jsonl", "--format", "png",
                  "--out", tmp_path / "x.png"),
                 ("graph", "--session", replanned, "--format", "png", "--out", replanned)):
        p = hecg(*args, cwd=tmp_path)
        assert p.returncode == 2, args
        one_error_line(p)
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "x.svg").exists()


def test_live_events_give_the_logged_statuses(tmp_path):
    from hecg.episodes.episode import start_episode
    from hecg.research.graph_draw import statuses_of

    ep = start_episode(EpisodeConfig("11_1", "full", 0, 0.5, hardware_rate=0.05),
                       session_dir=tmp_path)
    ex, s = ep.executor, None
    while not ex.done:          # after every step, live and logged statuses agree
        esc = ex.pending_escalation()
        ev = ex.step() if esc is None else ex.resume(ep.human(esc))
        s = read_session(ep.writer.path)
        logged = {k: v for k, v in node_status(s, ev.index).items() if v != "pending"}
        assert statuses_of(ex.events) == logged, ev.index
    ep.close()
