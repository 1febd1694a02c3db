"""The simulated operator (``--operator``): its rules, its choices in real episodes, the
log, replay, bench, and its errors."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from hecg.core.emc import ErrorReport
from hecg.core.events import Escalation
from hecg.core.operator import Operator, holds_goal, load_rules, packaged_operators
from hecg.episodes.episode import EpisodeConfig, run_episode, start_episode
from hecg.exceptions import ConfigError
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.hecg.cli_helpers import hecg, one_error_line

# episodes where the careful operator overrides the policy and answers an escalation
REALISTIC = dict(task_id="27_2", seed=21, world="realistic", operator="careful")
IDEAL = dict(task_id="27_2", seed=2, fault_rate=0.3, hardware_rate=0.15, operator="careful")


def steps(path) -> list[dict]:
    return [s["event"] for s in read_session(path).steps]


@pytest.mark.parametrize("kw", [REALISTIC, IDEAL], ids=["realistic", "ideal-faults"])
def test_operator_overrides_and_answers_in_the_log(tmp_path, kw):
    res = run_episode(EpisodeConfig(**kw), session_path=tmp_path / "s.jsonl")
    evs = steps(res.session)
    overrides = [e for e in evs if e["kind"] == "override"]
    answers = [e for e in evs if e["kind"] == "human"]
    assert overrides and answers
    for ov in overrides:
        assert ov["chosen_by"] == "human"
        assert ov["note"].startswith("override by operator:careful")
        before = evs[ov["index"] - 1]       # the failed action step it overrides
        assert before["kind"] == "action" and before["e"] > before["eps"]
        admissible = {s["key"] for s in before["scores"] if s["admissible"]}
        assert ov["chosen"] in admissible and ov["chosen"] != before["chosen"]
    assert {a["answer"]["by"] for a in answers} == {"operator:careful"}
    assert {a["chosen_by"] for a in answers} == {"operator:careful"}
    assert read_session(res.session).header["config"]["operator"] == "careful"
    # replay needs no operator: overrides and answers come from the log
    assert check_session(res.session) == len(evs)


def test_operator_episode_is_deterministic(tmp_path):
    a = run_episode(EpisodeConfig(**REALISTIC), session_path=tmp_path / "a.jsonl")
    b = run_episode(EpisodeConfig(**REALISTIC), session_path=tmp_path / "b.jsonl")
    keep = ("kind", "node", "action", "e", "chosen", "chosen_by", "answer", "note",
            "state_hash", "scores")
    strip = [[{k: e[k] for k in keep} for e in steps(p)] for p in (a.session, b.session)]
    assert strip[0] == strip[1]
    assert a.executed == b.executed and a.end_reason == b.end_reason


def test_operator_changes_the_episode_and_counts_its_decisions():
    ep = start_episode(EpisodeConfig(**REALISTIC), record=False)
    evs = ep.run()
    op = ep.operator
    base = start_episode(EpisodeConfig("27_2", seed=21, world="realistic"), record=False)
    base_evs = base.run()
    assert [e.kind for e in evs] != [e.kind for e in base_evs]
    assert op.overrode == sum(e.kind == "override" for e in evs) > 0
    decided = sum(1 for e in evs if e.failed and e.chosen)
    assert 0 < op.agreed + op.overrode <= decided
    assert op.answered == sum(e.kind == "human" for e in evs)


def test_no_operator_keeps_the_config_json_and_keys():
    cfg = EpisodeConfig("27_2", seed=1)
    assert "operator" not in cfg.to_json()
    assert EpisodeConfig("27_2", seed=1, operator="careful").to_json()["operator"] == "careful"
    from hecg.records.results import episode_key

    assert episode_key(cfg) != episode_key(EpisodeConfig("27_2", seed=1, operator="careful"))


def test_careful_rules_after_a_failure():
    op = Operator.load("careful")
    assert "careful" in packaged_operators()
    # escalations: a hardware stop is always retried; others once per node, then skipped
    esc = Escalation("n3", None, ErrorReport(type="Timeout"), "", [], ["retry", "skip", "replan"])
    hw = Escalation("n4", None, ErrorReport(type="HardwareFault"), "", [],
                    ["retry", "skip", "replan"])
    assert [op.answer(esc).kind for _ in range(3)] == ["retry", "skip", "skip"]
    assert [op.answer(hw).kind for _ in range(3)] == ["retry"] * 3
    assert op.answer(esc).by == "operator:careful"
    # every fresh operator starts with nothing answered (the rules are shared)
    assert Operator.load("careful").answer(esc).kind == "retry"
    assert Operator.load("careful").rules is op.rules


def test_a_goal_node_is_replanned_not_skipped():
    ep = start_episode(EpisodeConfig("27_2", seed=1), record=False)
    ex = ep.executor
    goal_nodes = [n.id for n in ex.graph.nodes() if n.action is not None and holds_goal(ex, n.id)]
    other = [n.id for n in ex.graph.nodes() if n.action is not None and n.id not in goal_nodes]
    assert goal_nodes and other
    op = Operator.load("careful")
    for node, want in [(goal_nodes[0], "replan"), (other[0], "skip")]:
        esc = Escalation(node, None, ErrorReport(type="Timeout"), "", [], ["retry", "skip",
                                                                          "replan"])
        assert op.answer(esc, ex).kind == "retry"
        assert op.answer(esc, ex).kind == want


def test_fragile_grasp_asks_a_human(tmp_path):
    """A rule on fragile objects: a grasp of one that failed twice goes to the human."""
    f = tmp_path / "fragile.toml"
    f.write_text('[operator]\nfragile = ["clothes_jacket"]\n'
                 '[[prefer]]\nwhen_action = "GRAB"\nwhen_fragile = true\n'
                 'when_failures_at_least = 1\nprefer = ["human"]\n')
    kw = dict(task_id="27_2", world="realistic", operator=str(f))
    hits = 0
    for seed in range(6):
        ep = start_episode(EpisodeConfig(seed=seed, **kw), record=False)
        evs = ep.run()
        for i, ev in enumerate(evs):
            if ev.failed and ev.action.startswith("[GRAB] <clothes_jacket>") and \
                    ev.state == "RUNNING" and ev.chosen and not ev.chosen.endswith("fb/human"):
                assert evs[i + 1].kind == "override"
                assert evs[i + 1].chosen.endswith("fb/human")
                hits += 1
    assert hits > 0


def test_bench_with_operator(tmp_path):
    (tmp_path / "tasks.txt").write_text("27_2\n21_2\n")
    proc = hecg("bench", "--tasks", tmp_path / "tasks.txt", "--variants", "full", "--seeds",
                "0-1", "--world", "realistic", "--operator", "careful", "--sessions",
                tmp_path / "s", "--json", tmp_path / "out.json", cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["config"]["operator"] == "careful" and out["config"]["episodes"] == 4
    sessions = sorted((tmp_path / "s").glob("*.jsonl"))
    assert len(sessions) == 4
    assert all(read_session(p).header["config"]["operator"] == "careful" for p in sessions)
    answered = [e for p in sessions for e in steps(p) if e["kind"] in ("human", "override")]
    assert answered and all(e["chosen_by"] in ("human", "operator:careful") for e in answered)


def test_run_with_operator_and_replay_check(tmp_path):
    proc = hecg("run", "--task", "27_2", "--seed", "21", "--world", "realistic", "--operator",
                "careful", "--sessions", tmp_path, "-q", cwd=tmp_path)
    assert "Traceback" not in proc.stderr
    (session,) = tmp_path.glob("*.jsonl")
    evs = steps(session)
    assert any(e["kind"] == "override" for e in evs)
    # a replan the executor refused (it repeats rejected actions) replays from the log too
    assert any(e["kind"] == "replan" and not e["new_nodes"]
               and e["note"].startswith("new plan repeats rejected actions") for e in evs)
    check = hecg("replay", "--check", "-q", session, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    # replay needs no operator file: a session of an operator file that is gone replays
    f = tmp_path / "mine.toml"
    f.write_text((Path(load_rules("careful").source)).read_text())
    run = hecg("run", "--task", "27_2", "--seed", "21", "--world", "realistic", "--operator", f,
               "--sessions", tmp_path / "own", "-q", cwd=tmp_path)
    assert "Traceback" not in run.stderr
    (own,) = (tmp_path / "own").glob("*.jsonl")
    assert {e["answer"]["by"] for e in steps(own) if e["kind"] == "human"} == {"operator:mine"}
    f.unlink()
    assert hecg("replay", "--check", "-q", own, cwd=tmp_path).returncode == 0


BAD = [
    ("nope", None, "unknown operator 'nope'"),
    ("missing.toml", None, "missing.toml: no such file"),
    ("bad.toml", "[[prefer]\n", "not valid TOML"),
    ("bad.toml", "[operater]\n", "key 'operater': unknown key (did you mean 'operator'?)"),
    ("bad.toml", "[[prefer]]\nprefer = ['retry']\nwhen_typ = '*'\n",
     "key 'prefer[1].when_typ': unknown key (did you mean 'when_type'?)"),
    ("bad.toml", "[[prefer]]\nprefer = ['retray']\n", "key 'prefer[1].prefer': unknown handler"),
    ("bad.toml", "[[prefer]]\nwhen_type = 'Timeot'\nprefer = ['retry']\n",
     "unknown error type 'Timeot' (did you mean 'Timeout'?)"),
    ("bad.toml", "[[prefer]]\nprefer = ['retry']\nwhen_failures_at_least = -1\n",
     "key 'prefer[1].when_failures_at_least': must be a whole number"),
    ("bad.toml", "[[prefer]]\nprefer = ['retry']\nwhen_fragile = 'yes'\n",
     "key 'prefer[1].when_fragile': must be true or false"),
    ("bad.toml", "[[prefer]]\nwhen_type = '*'\n", "key 'prefer[1].prefer': is required"),
    ("bad.toml", "[escalation]\ndefault = 'alternative'\n",
     "key 'escalation.default': unknown answer 'alternative'"),
    ("bad.toml", "[escalation]\nTimeot = 'retry'\n",
     "key 'escalation.Timeot': unknown key (did you mean 'Timeout'?)"),
    ("bad.toml", "prefer = 3\n", "key 'prefer': must be an array of tables"),
]


@pytest.mark.parametrize("name,text,msg", BAD, ids=[m for _, _, m in BAD])
def test_bad_operator_is_one_line(tmp_path, name, text, msg):
    if text is not None:
        (tmp_path / name).write_text(text)
    spec = name if name == "nope" else str(tmp_path / name)
    with pytest.raises(ConfigError) as err:
        EpisodeConfig("27_2", operator=spec)
    assert msg in str(err.value) and "\n" not in str(err.value)
    if name != "nope":
        assert str(tmp_path / name) in str(err.value)


@pytest.mark.parametrize("name,text,msg", BAD[:4], ids=[m for _, _, m in BAD[:4]])
def test_bad_operator_on_the_command_line(tmp_path, name, text, msg):
    if text is not None:
        (tmp_path / name).write_text(text)
    proc = hecg("run", "--task", "27_2", "--operator", name, "--no-session", cwd=tmp_path)
    assert proc.returncode == 2
    assert msg in one_error_line(proc)


def test_rules_are_read_again_when_the_file_changes(tmp_path):
    f = tmp_path / "op.toml"
    f.write_text("[escalation]\ndefault = 'retry'\n")
    first = load_rules(f)
    assert load_rules(f) is first
    f.write_text("[escalation]\ndefault = 'abort'\n")
    t = time.time() + 5
    os.utime(f, (t, t))
    assert load_rules(f).default == "abort"
