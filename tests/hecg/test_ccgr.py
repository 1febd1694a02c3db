import json
from collections import Counter

import pytest

from hecg.ccgr import (
    CAUSES,
    CCGR,
    ENABLES,
    FLR,
    NEXT,
    ExperienceGraph,
    ExperienceRisk,
    ExperienceValue,
    FlatRetriever,
    brute_force_retrieve,
    make_retriever,
)
from hecg.core.emc import ErrorReport
from hecg.core.executor import Executor
from hecg.core.graph import CORR, FB, OPT, Edge
from hecg.core.policy import Context, FailureRisk, ProgressValue, TransitionPolicy
from hecg.episodes.episode import EpisodeConfig, build_plan, make_env, run_episode, start_episode
from hecg.exceptions import ConfigError
from hecg.research.ccgr_bench import ContextRecorder
from hecg.research.ccgr_bench import main as bench_main
from hecg.research.ccgr_bench import run as bench_run

TIMEOUTS = EpisodeConfig("27_2", "full", 1, faults={"timeout": 0.4})
COLLISIONS = EpisodeConfig("6_1", "full", 1, faults={"collision": 0.5})
RESULT_KEYS = {"score", "semantic", "structural", "reason", "nodes", "edges", "recovery",
               "failure_modes", "candidate_actions"}


def _run(cfg, recorder=False):
    ep = start_episode(cfg, record=False)
    rec = None
    if recorder:
        rec = ContextRecorder()
        ep.executor.retriever = rec
        ep.executor.observers.append(rec)
    ep.run()
    return ep.executor, (rec.contexts if rec else None)


@pytest.fixture(scope="module")
def timeouts():
    return _run(TIMEOUTS, recorder=True)


@pytest.fixture(scope="module")
def mixed():
    """Experience from a few tasks with several fault kinds, and their failure contexts."""
    xg, contexts = ExperienceGraph(), []
    for cfg in [TIMEOUTS, COLLISIONS, EpisodeConfig("7_1", "full", 2, fault_rate=0.4),
                EpisodeConfig("27_2", "full", 3, faults={"positioning_error": 0.5}),
                EpisodeConfig("6_1", "full", 4, fault_rate=0.4)]:
        ex, ctx = _run(cfg, recorder=True)
        xg.add_executor(ex)
        contexts += ctx
    return xg, contexts


def test_add_episode_builds_typed_nodes_and_edges_from_executor_events(timeouts):
    ex, _ = timeouts
    xg = ExperienceGraph()
    assert xg.add_executor(ex) == 0
    actions = [ev for ev in ex.events if ev.kind == "action"]
    failures = [ev for ev in actions if ev.failed]
    assert failures and all(ev.report.type == "Timeout" for ev in failures)
    types = xg.node_types()
    assert types == Counter(task=1, state=len(actions), action=len(actions),
                            outcome=len(actions), recovery=len(failures))
    g = xg.g
    assert {d["type"] for _, _, d in g.edges(data=True)} == {CAUSES, ENABLES, FLR, NEXT}
    assert len(xg.cases) == len(failures)
    for ev in failures:
        o, r = f"ep0/o{ev.index}", f"ep0/r{ev.index}"
        assert g.nodes[o]["success"] is False and g.nodes[o]["error"] == "Timeout"
        assert g.has_edge(f"ep0/a{ev.index}", o, key=CAUSES)
        assert g.has_edge(f"ep0/s{ev.index}", f"ep0/a{ev.index}", key=ENABLES)
        assert g.has_edge(o, r, key=FLR)
        assert g.nodes[r]["kind"] == "corr" and g.nodes[r]["handler"] == ev.handler == "retry"
        after = [v for _, v, k in g.out_edges(r, keys=True) if k == FLR]
        assert after == [f"ep0/o{ev.index + 1}"]     # the retry's outcome
        st = g.nodes[f"ep0/s{ev.index}"]
        assert st["prev_action"] == ex.events[ev.index - 1].action.split("]")[0][1:]
    # a retry that timed out again did not work; the one after it did, in one step
    first, second = xg.cases[0], xg.cases[1]
    assert (first.worked, first.after_error) == (False, "Timeout")
    assert (second.worked, second.steps, second.prev_error) == (True, 1, "Timeout")
    assert second.attempt == 1
    ok = [ev for ev in actions if not ev.failed]
    assert g.has_edge(f"ep0/o{ok[0].index}", f"ep0/a{ok[1].index}", key=ENABLES)
    assert g.has_edge("ep0", f"ep0/s{actions[0].index}", key=NEXT)


def test_session_dicts_give_the_same_graph_as_events(timeouts):
    ex, _ = timeouts
    a, b = ExperienceGraph(), ExperienceGraph()
    a.add_episode(ex.events, ex.graph.task, True)
    b.add_episode([json.loads(json.dumps(ev.to_json(), default=str)) for ev in ex.events],
                  ex.graph.task, True)
    assert dict(a.g.nodes(data=True)) == dict(b.g.nodes(data=True))
    assert sorted(a.g.edges(keys=True)) == sorted(b.g.edges(keys=True))
    assert a.cases == b.cases


def test_add_session_reads_a_recorded_episode(tmp_path):
    res = run_episode(TIMEOUTS, session_dir=tmp_path)
    ex, _ = _run(TIMEOUTS)
    a, b = ExperienceGraph(), ExperienceGraph()
    a.add_session(res.session)
    a.add_session(res.session)
    b.add_executor(ex)
    assert a.episodes[0] == b.episodes[0] == {"id": 0, "task": "27_2 Wash clothes",
                                              "success": True, "steps": len(ex.events)}
    assert [c.outcome for c in a.cases[: len(b.cases)]] == [c.outcome for c in b.cases]
    assert len(a.cases) == 2 * len(b.cases) and a.n_nodes == 2 * b.n_nodes


def test_retrieve_ranks_the_matching_failure_above_an_unrelated_one(mixed):
    xg, _ = mixed
    ccgr = CCGR(xg)
    timeout_ctx = {"task": "27_2 Wash clothes", "node": "n3",
                   "action": "[FIND] <washing_machine> (1001)", "objects": ["washing_machine"],
                   "error": "Timeout", "prev_action": "FIND", "prev_error": "None",
                   "history": [{"step": 3, "node": "n3", "type": "Timeout",
                                "action": "[FIND] <washing_machine> (1001)"}]}
    res = ccgr.retrieve(timeout_ctx, k=3)
    assert res and set(res[0]) >= RESULT_KEYS
    top = res[0]
    case = next(n for n in top["nodes"] if n["type"] == "outcome" and n["id"] == top["case"])
    assert case["error"] == "Timeout" and top["task"] == "27_2 Wash clothes"
    assert top["recovery"]["handler"] == "retry" and top["recovery"]["n"] >= 1
    for words in ("same error Timeout", "same action FIND", "objects washing_machine",
                  "task words", "same transition FIND -> FIND -> Timeout"):
        assert words in top["reason"]
    assert [r["score"] for r in res] == sorted((r["score"] for r in res), reverse=True)
    # the collision context of another task retrieves the collision recoveries instead
    walk_ctx = {"task": "6_1 Relax on sofa", "node": "n1", "action": "[WALK] <television> (410)",
                "objects": ["television"], "error": "CollisionDetected"}
    other = ccgr.retrieve(walk_ctx, k=3)
    best = next(n for n in other[0]["nodes"] if n["id"] == other[0]["case"])
    assert best["error"] == "CollisionDetected" and "same error CollisionDetected" in \
        other[0]["reason"]
    # the unrelated case scores below the matching one for the same query
    unrelated = [r for r in brute_force_retrieve(xg, timeout_ctx, k=10)
                 if next(n for n in r["nodes"] if n["id"] == r["case"])["error"] != "Timeout"]
    assert all(r["score"] < top["score"] for r in unrelated)


def _two_cases(prev_a, handler_a, prev_b, handler_b):
    def ep(prev, handler, nid):
        return [{"kind": "action", "node": "n0", "action": f"[{prev}] <cup> (7)"},
                {"kind": "action", "node": nid, "action": "[GRAB] <cup> (7)", "e": 1.0,
                 "eps": 0.1, "report": {"type": "ActionExecutionError.recoverable"},
                 "chosen": f"{nid}>{nid}.{handler}:corr/{handler}", "handler": handler},
                {"kind": "action", "node": f"{nid}.{handler}", "action": "[WALK] <cup> (7)"},
                {"kind": "action", "node": nid, "action": "[GRAB] <cup> (7)"}]
    xg = ExperienceGraph()
    xg.add_episode(ep(prev_a, handler_a, "n1"), "drink water", True)
    xg.add_episode(ep(prev_b, handler_b, "n1"), "drink water", True)
    return xg


def test_structural_match_prefers_the_same_transition_pattern():
    xg = _two_cases("FIND", "refind", "WALK", "reposition")
    ccgr = CCGR(xg)
    ctx = {"task": "drink water", "node": "n1", "action": "[GRAB] <cup> (7)", "objects": ["cup"],
           "error": "ActionExecutionError.recoverable"}
    after_find = ccgr.retrieve({**ctx, "prev_action": "[FIND] <cup> (7)"}, k=2)
    after_walk = ccgr.retrieve({**ctx, "prev_action": "WALK"}, k=2)
    assert [r["recovery"]["handler"] for r in after_find] == ["refind", "reposition"]
    assert [r["recovery"]["handler"] for r in after_walk] == ["reposition", "refind"]
    assert after_find[0]["structural"] > after_find[1]["structural"]
    assert after_find[0]["semantic"] == after_find[1]["semantic"] == 1.0
    assert "same transition FIND -> GRAB" in after_find[0]["reason"]
    assert after_find[0]["recovery"]["success_rate"] == 1.0


def test_the_observer_supplies_the_preceding_action():
    xg = _two_cases("FIND", "refind", "WALK", "reposition")
    ccgr = CCGR(xg)

    class Ev:
        index, kind, action, failed, report = 4, "action", "[WALK] <cup> (7)", False, None
    ccgr.on_step(Ev())
    ctx = {"task": "drink water", "node": "n1", "action": "[GRAB] <cup> (7)", "objects": ["cup"],
           "error": "ActionExecutionError.recoverable",
           "history": [{"step": 5, "node": "n1", "type": "ActionExecutionError.recoverable"}]}
    assert ccgr.retrieve(ctx, k=1)[0]["recovery"]["handler"] == "reposition"


def test_index_grows_with_the_graph(timeouts):
    ex, ctxs = timeouts
    xg = ExperienceGraph()
    ccgr = CCGR(xg)
    assert ccgr.retrieve(ctxs[0], k=3) == []
    xg.add_executor(ex)
    assert ccgr.retrieve(ctxs[0], k=3) == brute_force_retrieve(xg, ctxs[0], k=3) != []
    assert ccgr.index.size == len(xg.cases)


@pytest.mark.parametrize("pool", [100, 2])
def test_brute_force_and_ccgr_return_the_same_top_k(mixed, pool):
    xg, contexts = mixed
    assert len(contexts) >= 10
    ccgr = CCGR(xg, pool=pool)
    for ctx in contexts:
        for k in (1, 3):
            assert ccgr.retrieve(ctx, k) == brute_force_retrieve(xg, ctx, k, pool=pool)


def test_save_load_round_trip(mixed, tmp_path):
    xg, contexts = mixed
    path = tmp_path / "exp.json"
    xg.save(path)
    back = ExperienceGraph.load(path)
    assert dict(back.g.nodes(data=True)) == dict(xg.g.nodes(data=True))
    assert sorted(back.g.edges(keys=True)) == sorted(xg.g.edges(keys=True))
    assert back.episodes == xg.episodes and back.cases == xg.cases
    assert CCGR(back).retrieve(contexts[0], 3) == CCGR(xg).retrieve(contexts[0], 3)
    data = json.loads(path.read_text())
    assert data["format"] == "hecg-experience" and data["version"] == 1


@pytest.mark.parametrize("content, words", [
    (None, "no such file"),
    ("{", "invalid JSON"),
    ('{"format": "something else"}', "not a hecg experience graph"),
    ('{"format": "hecg-experience", "version": 99}', "version 99"),
    ('{"format": "hecg-experience", "version": 1, "nodes": [["x", {"type": "bogus"}]], '
     '"edges": [], "episodes": []}', "damaged"),
])
def test_load_errors_are_one_line(tmp_path, content, words):
    path = tmp_path / "exp.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError) as err:
        ExperienceGraph.load(path)
    assert words in str(err.value) and "\n" not in str(err.value) and str(path) in str(err.value)


def _ctx(retrieved, handler="reposition", failures=1):
    from hecg.core.graph import Node

    return Context(Node("n3"), 1.0, ErrorReport("Timeout", level="L1", handler=handler), 0.3,
                   {}, failures, extra={"retrieved": retrieved})


def _hit(handler, rate, n, kind=CORR, score=1.0):
    return {"score": score, "recovery": {"kind": kind, "handler": handler, "success_rate": rate,
                                         "n": n, "mean_steps": 1.0}}


EDGES = [Edge("n3", "n3", CORR, "retry"), Edge("n3", "n3.reroute", OPT, "reroute"),
         Edge("n3", "fb.replan", FB, "replan"), Edge("n3", "fb.human", FB, "human")]


@pytest.mark.parametrize("retrieved", [[], None, [_hit("other", 1.0, 50)]])
def test_experience_value_and_risk_equal_their_base_without_evidence(retrieved):
    ctx = _ctx(retrieved, failures=3)
    for e in EDGES:
        assert ExperienceValue().q(e, ctx) == ProgressValue().q(e, ctx)
        assert ExperienceRisk().r(e, ctx) == FailureRisk().r(e, ctx)


def test_evidence_moves_q_and_r_in_the_right_direction():
    retry = EDGES[0]
    base_q, base_r = ProgressValue().q(retry, _ctx([])), FailureRisk().r(retry, _ctx([]))
    assert base_q < 1.0
    good, bad = _ctx([_hit("retry", 1.0, 20)]), _ctx([_hit("retry", 0.0, 20)])
    assert ExperienceValue().q(retry, good) > base_q > ExperienceValue().q(retry, bad)
    assert ExperienceRisk().r(retry, bad) > ExperienceRisk().r(retry, good) == base_r
    # more evidence moves further; the other edges are untouched
    little = ExperienceValue().q(retry, _ctx([_hit("retry", 1.0, 1)]))
    assert base_q < little < ExperienceValue().q(retry, good)
    for e in EDGES[1:]:
        assert ExperienceValue().q(e, good) == ProgressValue().q(e, good)


def test_flat_retriever_returns_the_same_shape(mixed):
    xg, contexts = mixed
    flat = FlatRetriever(xg)
    res = flat.retrieve(contexts[0], k=3)
    ccgr = CCGR(xg).retrieve(contexts[0], k=3)
    assert res and len(res) <= 3
    for r in res:
        assert set(r) == set(ccgr[0])
        assert set(r["recovery"]) == set(ccgr[0]["recovery"])
        assert r["structural"] == 0.0 and 0.0 < r["score"] <= 1.0 + 1e-9
        assert r["recovery"]["n"] >= 1 and "shares the words" in r["reason"]
    assert [r["score"] for r in res] == sorted((r["score"] for r in res), reverse=True)
    json.dumps(res)


def test_executor_with_ccgr_and_experience_policy(mixed, tmp_path):
    xg, _ = mixed
    retriever, loaded = make_retriever("ccgr", None)
    assert loaded.n_nodes == 0
    xg.save(tmp_path / "x.json")
    retriever, loaded = make_retriever("ccgr", tmp_path / "x.json")
    assert loaded.n_nodes == xg.n_nodes
    env = make_env(TIMEOUTS)
    graph, planner = build_plan(TIMEOUTS, env)
    policy = TransitionPolicy("full", value=ExperienceValue(), risk=ExperienceRisk())
    ex = Executor(graph, env, policy, planner=planner, retriever=retriever,
                  observers=[retriever])
    ex.run()
    assert ex.state == "DONE" and ex.goal_report().success
    hits = [ev for ev in ex.events if ev.failed]
    assert hits and all(ev.retrieved for ev in hits)
    assert any("same transition" in r["reason"] for ev in hits for r in ev.retrieved)
    json.dumps([ev.to_json() for ev in ex.events], default=str)
    # the retry edges' Q now carries the retrieved success rates
    retry = [s for ev in hits for s in ev.scores if s.handler == "retry" and s.admissible]
    assert retry and any(s.Q != 1.0 for s in retry)
    n_before = loaded.n_nodes
    loaded.add_executor(ex)
    assert loaded.n_nodes > n_before


def test_bench_small_run_and_cli(tmp_path, capsys):
    res = bench_run(nodes=1500, queries=8, real=12)
    for key in ("nodes", "ccgr_p50_ms", "ccgr_p95_ms", "brute_p50_ms", "brute_p95_ms", "rss_mb",
                "speedup", "queries", "build_s"):
        assert key in res
    assert res["nodes"] >= 1500 and res["agree"] == 1.0 and res["perturbed_episodes"] > 0
    assert res["rss_mb"] > 0
    out = tmp_path / "b.json"
    assert bench_main(["--nodes", "400", "--queries", "3", "--real", "4", "--no-progress",
                       "--json", str(out)]) == 0
    assert json.loads(out.read_text())["queries"] == 3
    assert bench_main(["--nodes", "0", "--no-progress"]) == 2
    assert "must be at least 1" in capsys.readouterr().err
