"""The headless rows every workbench view renders, from real executor steps."""

from __future__ import annotations

import pytest

from hecg.episodes.episode import EpisodeConfig, start_episode
from workbench import panels


@pytest.fixture(scope="module")
def episode():
    ep = start_episode(EpisodeConfig("27_2", seed=1, fault_rate=0.3), record=False)
    events = []
    while not ep.executor.done:
        events.append(ep.executor.step())
    return ep, events


def test_edge_rows_match_the_policy_scores(episode):
    _, events = episode
    ev = next(e for e in events if e.failed and e.scores)
    rows = panels.edge_rows(ev)
    assert len(rows) == len(ev.scores)
    chosen = [r for r in rows if r.chosen]
    assert [r.key for r in chosen] == [ev.chosen]
    for r in rows:
        s = next(s for s in ev.scores if s.key == r.key)
        assert r.p == f"{s.p:.3f}" and r.Q == f"{s.Q:.3f}"
        assert r.admissible == s.admissible
    # admissible edges come first, by probability
    adm = [r for r in rows if r.admissible]
    assert rows[: len(adm)] == adm
    assert [float(r.p) for r in adm] == sorted((float(r.p) for r in adm), reverse=True)
    guarded = [r for r in rows if not r.admissible]
    assert all(r.cells()[-1].startswith("guarded: ") for r in guarded)
    assert guarded and all(r.logit == "-inf" for r in guarded)


def test_rows_are_the_same_from_the_event_and_its_json(episode):
    _, events = episode
    for ev in events:
        js = ev.to_json()
        assert panels.edge_rows(js) == panels.edge_rows(ev)
        assert panels.emc_panel({"event": js}) == panels.emc_panel(ev)
        assert panels.step_line(js) == panels.step_line(ev)
        assert panels.world_diff(js) == panels.world_diff(ev)


def test_emc_panel_and_verdict(episode):
    _, events = episode
    ev = next(e for e in events if e.failed)
    f = panels.emc_panel(ev)
    assert f.type == ev.report.type and f.level == ev.report.level
    assert f.verdict in ("eps < e <= eps_max", "e > eps_max")
    ok = next(e for e in events if e.kind == "action" and not e.failed)
    assert panels.emc_panel(ok).verdict == "e <= eps"


def test_world_diff_names_objects(episode):
    ep, events = episode
    ev = events[0]
    lines = panels.world_diff(ev, panels.object_names(ep.executor.env).get)
    assert lines[0].startswith("+ INSIDE(") and "dining_room.201" in lines[0]


def test_goal_progress_and_node_rows(episode):
    ep, events = episode
    g = panels.goal_progress(ep.executor.goal_report())
    assert g.total > 0 and 0 <= g.met <= g.total
    rows = panels.node_rows(ep.executor.graph, events, None)
    ids = [r.id for r in rows]
    assert ids[0] == ep.executor.graph.root and len(set(ids)) == len(ids)
    statuses = {r.id: r.status for r in rows}
    assert "recovered" in statuses.values()
    assert statuses[ids[0]] == "ok"


def test_retrieval_items_and_number_format():
    ev = {"index": 2, "kind": "action", "node": "n2", "e": "inf", "eps": 0.1, "eps_max": 1.0,
          "retrieved": [{"score": 0.81234, "semantic": 0.5, "structural": 1, "reason": "same error",
                         "task": "t", "nodes": [{"id": "ep0/a3", "type": "action"}],
                         "edges": [{"source": "ep0/a3", "target": "ep0/f3", "type": "causes"}],
                         "recovery": {"kind": "corr", "handler": "retry", "success_rate": 0.5,
                                      "n": 4}}]}
    (item,) = panels.retrieval_items(ev)
    assert item.score == "0.812" and item.nodes == ["ep0/a3 (action)"]
    assert item.edges == ["ep0/a3 -causes-> ep0/f3"]
    assert "corr/retry" in item.title
    assert panels.emc_panel(ev).e == "inf"
    assert panels.emc_panel(ev).verdict == "e > eps_max"


SESSIONS = ["sessions/examples/27_2-full-s3-faults0.3.jsonl",
            "tests/hecg/data/sessions-v1/v1-answered-budget.jsonl",
            "tests/hecg/data/sessions-v1/v1-answered-mixed.jsonl",
            "tests/hecg/data/sessions-v1/v1-batch-folded.jsonl"]


@pytest.mark.parametrize("path", SESSIONS)
def test_node_statuses_are_the_drawings(path):
    """The plan graph panel's statuses are hecg.research.graph_draw's, after every step: equal on
    every node the drawing does not mark as the current or awaited one (the panel marks the
    driver's current node itself) and the replan and human nodes (not listed with one)."""
    from hecg.core.graph import HUMAN_NODE, REPLAN_NODE
    from hecg.records.session import read_session
    from hecg.research.graph_draw import statuses_of
    from hecg.research.replay import step_events

    s = read_session(path)
    events = step_events(s)
    logged = [ev.to_json() for ev in events]
    skipped = 0
    for k in range(len(events) + 1):
        mine, drawn = panels.node_statuses(events[:k]), statuses_of(logged[:k])
        for node, st in drawn.items():
            if node in (REPLAN_NODE, HUMAN_NODE):
                assert node not in mine
            elif st not in ("current", "awaiting"):
                assert mine[node] == st, (k, node)
        assert set(mine) <= set(drawn)
        skipped += list(mine.values()).count("skipped")
    if path.endswith("mixed.jsonl"):     # a skip stays on the node skipped, later on too
        assert panels.node_statuses(events)["n0"] == "skipped"
        assert skipped > 0
