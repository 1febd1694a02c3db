"""Recorded LLM plans (EAI action sequencing): reading answers, grounding names, replanning.

Every test reads the real dataset files (``/work/shared/data/eai-action-sequencing`` or
``$HECG_EAI_DATA``); they are skipped when the dataset is not there.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from hecg.core.environment import UNKNOWN_ACTION, Action
from hecg.envs.virtualhome import VirtualHomeEnv
from hecg.episodes.episode import EpisodeConfig, run_episode, start_episode
from hecg.exceptions import ConfigError, PlanError
from hecg.planners.eai_format import load_outputs, load_prompts, parse_answer
from hecg.planners.grounder import UNKNOWN_ID
from hecg.planners.recorded import RecordedAnswerPlanner, RecordedPlan, load_recorded_plan

DATA = Path(os.environ.get("HECG_EAI_DATA", "/work/shared/data/eai-action-sequencing"))
PROMPTS = DATA / "helm_prompts.json"

pytestmark = pytest.mark.skipif(not PROMPTS.is_file(), reason="EAI recorded-plans dataset absent")


def outputs(model: str) -> Path:
    return DATA / "outputs" / f"{model}_outputs.json"


def answer(model: str, task: str) -> str:
    return load_outputs(outputs(model))[task]


GPT35 = "gpt-3.5-turbo-0125"
GPT4 = "gpt-4-turbo-2024-04-09"
GEMINI = "gemini-1.0-pro"
COHERE = "cohere-command-r"
SONNET = "claude-3-sonnet-2024022"


# Reading answers
###############################################################################


def test_markdown_fence_is_set_aside_in_both_readings():
    raw = answer(GEMINI, "478_1")
    assert raw.startswith("```json")
    for strict in (True, False):
        a = parse_answer(raw, strict=strict)
        assert a.error is None
        assert a.steps == [("WALK", ["toilet"]), ("SIT", [])]
        assert "markdown fence" in a.repairs


def test_repeated_keys_are_kept_in_order():
    raw = answer(GEMINI, "417_1")
    a = parse_answer(raw, strict=False)
    names = [n for n, _ in a.steps]
    assert names == ["WALK", "OPEN", "PUTIN", "PUTIN", "PUTIN", "PUTIN", "PUTIN", "CLOSE",
                     "SWITCHON", "PLUGIN"]
    assert [args[0] for n, args in a.steps if n == "PUTIN"] == [
        "clothes_pants", "clothes_shirt", "clothes_shirt", "clothes_pants", "soap"]
    # a plain dict would keep one PUTIN only
    assert len(json.loads(raw.replace("'", '"'))) < len(a.steps)


def test_zero_argument_actions_are_kept_where_eai_drops_them():
    from virtualhome_eval.simulation.evolving_graph.eval_utils import load_json_preserving_order

    raw = answer(GPT4, "158_1")
    assert '"STANDUP": []' in raw
    eai = load_json_preserving_order(raw)
    assert [next(iter(d)) for d in eai] == ["WALK", "TURNTO"]      # STANDUP is gone
    ours = parse_answer(raw, strict=True)
    assert ours.steps == [("STANDUP", []), ("WALK", ["bathroom"]), ("TURNTO", ["toilet"])]
    env = VirtualHomeEnv("158_1")
    plan = load_recorded_plan(outputs(GPT4), None, "158_1", env, strict=True)
    assert plan.actions[0] == Action("STANDUP")


@pytest.mark.parametrize("model,task,repair", [
    (COHERE, "27_2", "trailing comma"),
    (COHERE, "11_1", "single-quoted strings"),
    (COHERE, "953_1", "invalid escapes"),
    (GEMINI, "624_2", "truncated tail (kept 1 complete item)"),
])
def test_broken_json_is_an_error_strictly_and_repaired_leniently(model, task, repair):
    raw = answer(model, task)
    strict = parse_answer(raw, strict=True)
    assert strict.error is not None and strict.steps == []
    lenient = parse_answer(raw, strict=False)
    assert lenient.error is None and lenient.steps
    assert repair in lenient.repairs


def test_lenient_reading_keeps_the_complete_pairs_of_a_truncated_answer():
    a = parse_answer(answer(COHERE, "27_2")[:-40], strict=False)
    assert a.error is None
    assert a.steps[0] == ("WALK", ["bathroom"])
    assert any(r.startswith("truncated tail") for r in a.repairs)
    full = parse_answer(answer(COHERE, "27_2"), strict=False).steps
    assert a.steps == full[: len(a.steps)] and len(a.steps) < len(full)


def test_a_value_holding_several_argument_lists_is_one_step_per_list():
    raw = answer("cohere-command-r-plus", "223_2")
    assert parse_answer(raw, strict=True).error is not None
    a = parse_answer(raw, strict=False)
    puts = [args for n, args in a.steps if n == "PUTIN"]
    assert puts[:2] == [["plate", "dishwasher"], ["plate", "dishwasher"]]
    assert "several argument lists under one action (one step each)" in a.repairs


def test_unreadable_answers_give_an_error_and_never_raise():
    assert parse_answer(answer(GEMINI, "415_1"), strict=False).error == \
        "no JSON object in the answer"
    for text in ["", "   ", "{", "[1, 2]", '{"WALK": 3}', "{" * 5000, None]:
        for strict in (True, False):
            a = parse_answer(text, strict=strict)
            assert a.error is not None and a.steps == []


# Files
###############################################################################


def test_load_prompts_and_outputs():
    prompts = load_prompts(PROMPTS)
    assert len(prompts) == 342
    assert prompts["27_2"].objects[3] == (
        "basket_for_clothes", 1000, ("CAN_OPEN", "CONTAINERS", "MOVABLE", "GRABBABLE"))
    assert prompts["417_1"].ids_of("clothes_pants") == [1001, 1002]
    answers = load_outputs(outputs(GPT35))
    assert len(answers) == 342 and answers["11_1"] == "{}"


def test_missing_and_malformed_files_are_one_line_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_outputs(tmp_path / "nope_outputs.json")
    bad = tmp_path / "bad_outputs.json"
    bad.write_text("{not json")
    with pytest.raises(PlanError, match="not JSON"):
        load_outputs(bad)
    bad.write_text(json.dumps([{"identifier": "1_1"}]))
    with pytest.raises(PlanError, match="lacks identifier or llm_output"):
        load_outputs(bad)
    prompts = tmp_path / "prompts.json"
    prompts.write_text("{}")
    with pytest.raises(PlanError, match="list of"):
        load_prompts(prompts)
    for err in (ConfigError, PlanError):
        assert "\n" not in str(err("x"))


def test_a_task_without_a_recorded_answer(tmp_path):
    path = tmp_path / "m_outputs.json"
    path.write_text(json.dumps([{"identifier": "27_2", "llm_output": "{}"}]))
    plan = load_recorded_plan(path, None, "11_1", VirtualHomeEnv("11_1"), strict=True)
    assert plan.parse_error.startswith("no recorded answer for task 11_1")
    assert plan.model == "m" and plan.actions == []


# Grounding
###############################################################################


def test_grounding_uses_the_prompts_id_not_another_instance_of_the_scene():
    env = VirtualHomeEnv("160_1")
    prompt = load_prompts(PROMPTS)["160_1"]
    scene_lights = sorted(o.id for o in env.objects() if o.class_name == "light")
    assert len(scene_lights) > 2 and scene_lights[0] not in prompt.ids_of("light")
    plan = load_recorded_plan(outputs(GPT4), PROMPTS, "160_1", env, strict=True)
    lights = [i for a in plan.actions for c, i in a.args if c == "light"]
    assert lights and set(lights) <= set(prompt.ids_of("light"))
    # the dataset layout finds the prompts on its own
    again = load_recorded_plan(outputs(GPT4), None, "160_1", env, strict=True)
    assert again.actions == plan.actions


def test_several_instances_of_a_class_are_told_apart():
    env = VirtualHomeEnv("417_1")
    plan = load_recorded_plan(outputs(GEMINI), PROMPTS, "417_1", env, strict=False)
    puts = [a.args[0] for a in plan.actions if a.name == "PUTIN"]
    assert puts[:4] == [("clothes_pants", 1001), ("clothes_shirt", 1003),
                        ("clothes_shirt", 1004), ("clothes_pants", 1002)]
    # two lights switched on one after the other: one each, the one in the room walked to
    env = VirtualHomeEnv("160_1")
    plan = load_recorded_plan(outputs(GPT4), PROMPTS, "160_1", env, strict=True)
    assert [a.script() for a in plan.actions] == [
        "[WALK] <home_office> (319)", "[SWITCHON] <light> (1002)",
        "[WALK] <dining_room> (201)", "[SWITCHON] <light> (411)"]


def test_strict_keeps_unknown_names_for_the_environment_to_refuse():
    env = VirtualHomeEnv("27_2")
    path = outputs(GEMINI)
    raw = '{"WALK": ["washing machine"], "FLY": ["soap"], "SWITCHON": []}'
    from hecg.planners.recorded import plan_from_answer

    prompt = load_prompts(PROMPTS)["27_2"]
    strict = plan_from_answer(raw, env, strict=True, prompt=prompt)
    assert strict.actions == [Action("WALK", (("washing machine", UNKNOWN_ID),)),
                              Action("FLY", (("soap", 1002),)), Action("SWITCHON")]
    assert all(env.execute(a).status == UNKNOWN_ACTION for a in strict.actions)
    lenient = plan_from_answer(raw, env, strict=False, prompt=prompt)
    assert lenient.actions[0] == Action("WALK", (("washing_machine", 1001),))
    assert lenient.actions[2] == Action("SWITCHON", (("washing_machine", 1001),))
    assert any("'washing machine' -> washing_machine" in n for n in lenient.notes)
    assert path.is_file()


def test_lenient_reading_repairs_relation_names_and_argument_counts():
    env = VirtualHomeEnv("311_1")
    strict = load_recorded_plan(outputs("llama-3-8b-chat"), PROMPTS, "311_1", env, strict=True)
    assert [a.name for a in strict.actions] == ["WALK", "NEAR", "SWITCHON"]
    lenient = load_recorded_plan(outputs("llama-3-8b-chat"), PROMPTS, "311_1", env,
                                 strict=False)
    assert [a.name for a in lenient.actions] == ["WALK", "WALK", "SWITCHON"]
    assert "action NEAR -> WALK" in lenient.notes


# Episodes
###############################################################################


def test_an_unreadable_answer_is_a_parsing_error_step_not_a_crash():
    cfg = EpisodeConfig("415_1", "full", plans=str(outputs(GEMINI)), prompts=str(PROMPTS))
    ep = start_episode(cfg, record=False)
    ev = ep.executor.step()
    assert ev.report.type == "ScriptParsingError"
    res = run_episode(cfg, record=False)
    assert res.errors_by_type.get("ScriptParsingError", 0) >= 1
    assert not res.goal["success"] and res.plan_source == GEMINI


def test_flat_reads_strictly_and_hecg_repairs():
    kw = dict(plans=str(outputs(COHERE)), prompts=str(PROMPTS))
    flat = run_episode(EpisodeConfig("11_1", "flat", **kw), record=False)
    assert flat.errors_by_type == {"ScriptParsingError": 1} and not flat.goal["success"]
    full = run_episode(EpisodeConfig("11_1", "full", **kw), record=False)
    assert full.goal["success"] and full.exec_success


class _Request:
    """A replan request over a plan graph, as the executor builds it."""

    def __init__(self, env, actions, failed, history, rejected):
        from hecg.core.build import from_actions

        self.env = env
        self.graph = from_actions(actions, env)
        self.failed_node = failed
        self.history = history
        self.rejected = sorted(rejected)

    def remaining(self):
        from hecg.core.executor import ReplanRequest

        return ReplanRequest.remaining(self)


def test_replanner_puts_the_missing_steps_first_and_leaves_rejected_actions_out():
    env = VirtualHomeEnv("27_2")
    m = ("washing_machine", 1001)
    plan = [Action("SWITCHON", (m,)), Action("OPEN", (m,)), Action("CLOSE", (m,))]
    planner = RecordedAnswerPlanner(RecordedPlan(plan, model="m"))
    obs = env.execute(plan[0])
    history = [{"node": "n0", "action": plan[0].script(), "type": "x", "message": obs.message,
                "source": "missing_precondition"}]
    new, calls = planner.replan(_Request(env, plan, "n0", history, {plan[1].script()}))
    assert calls == []
    assert [a.script() for a in new] == [   # the machine is in another room: that room first
        "[WALK] <dining_room> (201)", "[WALK] <washing_machine> (1001)",
        "[SWITCHON] <washing_machine> (1001)",
        "[CLOSE] <washing_machine> (1001)"]
    # nothing to fix and a failure of the plan's own: the step is left out, not repeated
    bad = [Action("GRAB", (m,)), Action("CLOSE", (m,))]
    env.execute(Action("WALK", (m,)))
    obs = env.execute(bad[0])
    history = [{"node": "n0", "action": bad[0].script(), "message": obs.message,
                "type": "ActionExecutionError.unrecoverable", "source": "affordance"}]
    new, _ = planner.replan(_Request(env, bad, "n0", history, set()))
    assert new == [bad[1]]
    new, _ = planner.replan(_Request(env, bad, "n0", history, {bad[1].script()}))
    assert new == []


def test_replanner_never_reads_gold_programs_nor_returns_rejected_actions(monkeypatch):
    import hecg.envs.virtualhome as vh
    import hecg.envs.virtualhome_data as vh_data

    plans = []
    real = RecordedAnswerPlanner.replan

    def spy(self, request):
        out = real(self, request)
        plans.append((out[0], set(request.rejected)))
        return out

    def no_gold(task_id):
        raise AssertionError("the gold program was read")

    monkeypatch.setattr(RecordedAnswerPlanner, "replan", spy)
    kw = dict(plans=str(outputs(SONNET)), prompts=str(PROMPTS))
    for task, seed in [("27_2", 1), ("417_1", 2), ("160_1", 3), ("11_1", 4)]:
        cfg = EpisodeConfig(task, "full", seed, fault_rate=0.4, **kw)
        ep = start_episode(cfg, record=False)
        monkeypatch.setattr(vh, "gold_program", no_gold)
        monkeypatch.setattr(vh_data, "gold_program", no_gold)
        ep.run()                   # escalations answered by the episode's human
        monkeypatch.undo()
        monkeypatch.setattr(RecordedAnswerPlanner, "replan", spy)
    assert plans, "no episode replanned"
    for actions, rejected in plans:
        assert not {a.script() for a in actions} & rejected


def test_replanner_opens_the_closed_container_an_object_is_in():
    env = VirtualHomeEnv("171_2")
    cup = ("cup", 1000)
    plan = [Action("WALK", (cup,)), Action("GRAB", (cup,)), Action("DRINK", (cup,))]
    env.execute(plan[0])
    obs = env.execute(plan[1])
    assert "is inside other closed thing" in obs.message
    history = [{"node": "n1", "action": plan[1].script(), "message": obs.message,
                "type": "ActionExecutionError.recoverable", "source": "missing_precondition"}]
    rejected = {"[OPEN] <cup> (1000)"}        # the simulator's own hint: open the cup itself
    new, _ = RecordedAnswerPlanner(RecordedPlan(plan)).replan(
        _Request(env, plan, "n1", history, rejected))
    assert [a.script() for a in new] == [     # the agent stands at the cupboard already
        "[OPEN] <cupboard> (229)", "[GRAB] <cup> (1000)", "[DRINK] <cup> (1000)"]
    for a in new:
        assert env.execute(a).status == "ok", a.script()


def test_lenient_argument_count_repairs():
    from hecg.planners.recorded import plan_from_answer

    prompt = load_prompts(PROMPTS)["171_2"]
    raw = '{"WALK": ["cup"], "PUTON": ["cup", "sink"], "DRINK": [], "STANDUP": ["cup"]}'
    plan = plan_from_answer(raw, VirtualHomeEnv("171_2"), strict=False, prompt=prompt)
    assert [a.script() for a in plan.actions] == [
        "[WALK] <cup> (1000)", "[PUTBACK] <cup> (1000) <sink> (231)", "[DRINK] <cup> (1000)",
        "[STANDUP]"]
    strict = plan_from_answer(raw, VirtualHomeEnv("171_2"), strict=True, prompt=prompt)
    assert [len(a.args) for a in strict.actions] == [1, 2, 0, 1]


def test_benchmark_runs_on_a_few_tasks(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    md, out = tmp_path / "t.md", tmp_path / "t.json"
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "recorded_plans.py"),
                           "--models", GPT35, "--limit", "3", "--workers", "1", "--md", str(md),
                           "--json", str(out), "--data", str(DATA)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(out.read_text())
    assert len(data["episodes"]) == 6 and data["summary"][0]["model"] == GPT35
    assert "| gpt-3.5-turbo-0125 |" in md.read_text()


def test_benchmark_writes_in_the_working_folder_and_reads_the_readme_names(tmp_path):
    """Run from another folder with no output options: the tables land there, nothing in the
    checkout changes, and the README's short model name picks its outputs file."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]

    def status() -> str:
        return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"],
                              cwd=root, capture_output=True, text=True, check=True).stdout

    before = status()
    committed = (root / "benchmarks" / "recorded_plans.md").read_bytes()
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "recorded_plans.py"),
                           "--models", "gpt-4-turbo", "--limit", "1", "--workers", "1",
                           "--data", str(DATA)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert status() == before
    assert (root / "benchmarks" / "recorded_plans.md").read_bytes() == committed
    assert "| gpt-4-turbo-2024-04-09 |" in (tmp_path / "recorded_plans.md").read_text()
    assert len(json.loads((tmp_path / "recorded_plans.json").read_text())["episodes"]) == 2
    bad = subprocess.run([sys.executable, str(root / "benchmarks" / "recorded_plans.py"),
                          "--models", "cohere", "--data", str(DATA)],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "could be cohere-command-r, cohere-command-r-plus" in bad.stderr
