"""The LLM planner, Phi and L3 replanning, with answers served over Ollama's wire format."""

from __future__ import annotations

import json

import pytest

from hecg.core.environment import Action
from hecg.core.executor import Executor, ReplanRequest
from hecg.core.graph import OPT
from hecg.core.policy import TransitionPolicy
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.episodes.episode import EpisodeConfig, make_env, run_episode, start_episode
from hecg.llm.ollama_backend import OllamaBackend
from hecg.llm.phi import LLMPhi, RecordedPhi
from hecg.planners.llm import LLMPlanner, plan_schema, repeats, task_prompt
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.hecg.llm_answers import Recorded, plan_json
from tests.hecg.ollama_server import OllamaTestServer

pytestmark = pytest.mark.usefixtures("fresh_backends")


def _planner(srv, task="27_2", **kw):
    env = VirtualHomeEnv(task)
    b = OllamaBackend("m", host=srv.host, timeout=5, backoff=0.01)
    return LLMPlanner(b, env, f"{task} {env.task_name}", task_prompt(task), **kw), env


def test_prompt_and_schema_carry_the_task():
    schema = plan_schema(["WALK", "GRAB"], ["cup", "sink"])
    step = schema["properties"]["steps"]["items"]["properties"]
    assert schema["properties"]["steps"]["minItems"] == 1
    assert step["objects"]["items"]["enum"] == ["cup", "sink"]
    assert task_prompt("27_2").ids_of("washing_machine") == [1001]


def test_plan_becomes_a_graph_with_the_models_alternatives():
    gold = gold_program("11_1")
    # the model offers another light for the SWITCHON step (index of the last step)
    answer = plan_json(gold, {len(gold) - 1: ["table_lamp"]})
    with OllamaTestServer(["m"], Recorded("11_1", plans=[answer])) as srv:
        planner, env = _planner(srv, "11_1")
        g = planner.graph()
    assert [n.action for n in g.main_path()][: len(gold)] == gold
    last = f"n{len(gold) - 1}"
    opts = [e for e in g.out_edges(last) if e.kind == OPT and ".llmalt" in e.target]
    assert opts and opts[0].substitute[0][0] == gold[-1].args[0][1]
    assert g.node(opts[0].target).action.args[0][0] == "tablelamp"   # grounded
    user = planner.initial_calls[0].prompt[1]["content"]
    assert "floor_lamp" in user and "Goal states" in user


def test_unparseable_answer_is_asked_again_with_the_parse_error():
    good = Recorded("27_2").plan
    with OllamaTestServer(["m"], Recorded("27_2", plans=["Sure! Here is", good])) as srv:
        planner, _ = _planner(srv)
        reading = planner.generate()
    assert reading.usable and len(planner.initial_calls) == 2
    assert planner.readings[0]["error_type"] == "ScriptParsingError"
    assert "could not be read" in planner.initial_calls[1].prompt[-1]["content"]


def test_names_are_repaired_first_and_asked_again_only_when_repair_fails():
    fixable = json.dumps({"steps": [{"action": "TURN_ON", "objects": ["washing machine"]}]})
    hopeless = json.dumps({"steps": [{"action": "TELEPORT", "objects": ["moon"]}]})
    with OllamaTestServer(["m"], Recorded("27_2", plans=[fixable])) as srv:
        planner, _ = _planner(srv)
        r = planner.generate()
    assert r.usable and len(planner.initial_calls) == 1
    assert r.error_type == "ActionNameMismatch" and r.actions[0].name == "SWITCHON"
    with OllamaTestServer(["m"], Recorded("27_2", plans=[hopeless] * 3)) as srv:
        planner, _ = _planner(srv, max_reasks=2)
        r = planner.generate()
    assert not r.usable and len(planner.initial_calls) == 3        # bounded
    assert all(x["error_type"] == "ActionNameMismatch" for x in planner.readings)


def test_unusable_plan_is_a_script_parsing_event_not_a_crash(tmp_path):
    with OllamaTestServer(["m"], Recorded("27_2", plans=["no"] * 3)) as srv:
        cfg = EpisodeConfig("27_2", planner="llm", llm="ollama:m", ollama_host=srv.host)
        res = run_episode(cfg, session_dir=tmp_path)
    assert res.errors_by_type.get("ScriptParsingError", 0) >= 1
    assert res.llm_calls >= 3


def test_phi_asks_once_per_decision_point_and_caches():
    with OllamaTestServer(["m"], Recorded(rating=8)) as srv:
        cfg = EpisodeConfig("27_2", seed=1, faults={"timeout": 0.5})
        env = make_env(cfg)
        from hecg.episodes.episode import build_plan

        graph, planner = build_plan(cfg, env)
        phi = LLMPhi(OllamaBackend("m", host=srv.host, timeout=5), graph.task, graph)
        ex = Executor(graph, env, TransitionPolicy("full", phi=phi), planner=planner)
        ex.run()
        n_chat = len(srv.chat_requests())
    decisions = [ev for ev in ex.events if ev.kind == "action" and
                 sum(s.admissible for s in ev.scores) >= 2]
    assert decisions and phi.calls == n_chat == len(phi.cache) <= len(decisions)
    assert all(s.Phi == 0.8 for ev in decisions for s in ev.scores if s.admissible)
    singles = [ev for ev in ex.events if ev.kind == "action" and
               sum(s.admissible for s in ev.scores) == 1]
    assert all(s.Phi == 0.0 for ev in singles for s in ev.scores)
    assert sum(len(ev.llm_calls) for ev in ex.events) == phi.calls
    assert all(c.purpose == "phi" for ev in ex.events for c in ev.llm_calls)


def test_replay_needs_no_model(tmp_path):
    with OllamaTestServer(["m"], Recorded(rating=3)) as srv:
        cfg = EpisodeConfig("27_2", "full", seed=1, fault_rate=0.3, planner="llm",
                            llm="ollama:m", ollama_host=srv.host)
        res = run_episode(cfg, session_dir=tmp_path)
    s = read_session(res.session)
    assert any(c["purpose"] == "phi" for st in s.steps for c in st["event"]["llm_calls"])
    assert check_session(res.session) == len(s.steps)      # the server is gone
    phi = RecordedPhi(s.steps)
    assert phi.queue and any(v for _, d in phi.queue for v in d.values())


def test_replan_marks_failures_and_never_repeats_them(tmp_path):
    gold = gold_program("27_2")
    bad_first = Action("SWITCHON", (("washing_machine", 1001),))
    repeat = plan_json([bad_first, *gold])
    with OllamaTestServer(["m"], Recorded("27_2", replans=[repeat, repeat])) as srv:
        planner, env = _planner(srv)
        planner.generate()
        ex = start_episode(EpisodeConfig("27_2", planner="llm", llm="ollama:m",
                                         ollama_host=srv.host), record=False).executor
        ex.failure_history = [{"step": 0, "node": "n3", "action": bad_first.script(),
                               "type": "ActionExecutionError.unrecoverable",
                               "source": "missing_precondition", "level": "L3",
                               "message": "washing_machine is closed"}]
        ex.rejected = {gold[-1].script()}
        req = ReplanRequest(ex, "n3", hint="open it first")
        plan, calls = planner.replan(req)
    scripts = [a.script() for a in plan]
    prompt = calls[0].prompt[1]["content"]
    assert "FAILED, do not repeat as is: " + bad_first.script() in prompt
    assert "REJECTED, never use: " + gold[-1].script() in prompt
    assert "A human says: open it first" in prompt
    assert [c.purpose for c in calls] == ["replan", "replan:repeat"]
    assert "repeats marked actions" in calls[1].prompt[-1]["content"]
    assert not repeats(scripts, req.history, req.rejected)
    assert scripts and scripts[0] != bad_first.script() and gold[-1].script() not in scripts
