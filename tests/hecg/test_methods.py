"""The recovery methods' seat and the four peers, each on a scripted episode."""

from __future__ import annotations

import json
import os
import subprocess
import textwrap
from pathlib import Path

import pytest

from hecg.core.build import from_actions
from hecg.core.environment import Action
from hecg.core.executor import Executor
from hecg.core.method import MethodSpec
from hecg.envs.faults import FaultInjector
from hecg.envs.virtualhome import VirtualHomeEnv, gold_program
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.methods.registry import PEERS, make_method, method_names
from hecg.planners.oracle import OraclePlanner
from hecg.research.replay import check_session
from hecg.vocab import EndReason, StepKind
from tests.hecg.cli_helpers import hecg_command

ROOT = Path(__file__).resolve().parents[2]


def _executor(task: str, actions: list[Action], method: str, rates=None, **options):
    env = VirtualHomeEnv(task)
    if rates:
        env = FaultInjector(env, rates=rates, seed=1)
    graph = from_actions(actions, env, task=task)
    return Executor(graph, env, make_method(MethodSpec(method, options=options)),
                    planner=OraclePlanner(gold_program(task)))


def _run(ex: Executor, n: int = 60):
    for _ in range(n):
        if ex.done or ex.state == "AWAITING_HUMAN":
            break
        ex.step()
    return ex.events


@pytest.mark.parametrize("k", [1, 2])
def test_retry_replan_retries_k_times_then_replans(k):
    ex = _executor("11_1", gold_program("11_1"), "retry_replan", {"timeout": 1.0}, k=k)
    events = _run(ex, k + 2)
    assert [e.kind for e in events] == [StepKind.ACTION] * (k + 1) + [StepKind.REPLAN]
    assert [e.chosen for e in events[:k]] == ["n0>n0:corr/retry"] * k
    assert events[k].chosen == "n0>fb.replan:fb/replan"
    assert "retries spent" in events[k].rule
    # a bare retry: the error matrix's local rule is not applied before it
    assert not ex.memory.pending_rule


def test_replan_always_replans_at_the_first_failure():
    ex = _executor("11_1", gold_program("11_1"), "replan_always", {"timeout": 1.0})
    events = _run(ex, 2)
    assert [e.kind for e in events] == [StepKind.ACTION, StepKind.REPLAN]
    assert events[0].failed and events[0].chosen == "n0>fb.replan:fb/replan"
    assert events[1].new_plan


def test_assert_recover_runs_the_recovery_before_the_action_and_never_replans():
    program = gold_program("11_1")     # walk bedroom, walk lamp, find lamp, touch, switch on
    actions = [program[0], program[3], program[4]]      # never walks to the lamp
    ex = _executor("11_1", actions, "assert_recover")
    events = _run(ex)
    kinds = [(e.kind, e.node) for e in events]
    assert kinds[:4] == [(StepKind.ACTION, "n0"), (StepKind.ASSERT, "n1"),
                         (StepKind.ACTION, "n1.assert1.0"), (StepKind.ACTION, "n1")]
    assert "CLOSE(65, 1000)" in events[1].note and "[WALK] <floor_lamp>" in events[1].note
    assert events[2].action == "[WALK] <floor_lamp> (1000)" and not events[2].failed
    assert not events[3].failed             # the action ran once, after its recovery
    assert ex.state == "DONE" and ex.goal_report().success
    assert not any(e.kind == StepKind.REPLAN for e in events)


def test_assert_recover_passes_over_an_action_that_still_fails():
    ex = _executor("11_1", gold_program("11_1"), "assert_recover", {"timeout": 1.0})
    events = _run(ex)
    acts = [e for e in events if e.kind == StepKind.ACTION]
    assert all(e.failed for e in acts)
    # each planned action tried once (after the recovery of its failed assertions, which
    # fail too and are passed over in their turn)
    assert [e.node for e in acts if "." not in e.node] == ["n0", "n1", "n2", "n3", "n4"]
    assert len({e.node for e in acts}) == len(acts)
    assert not any(e.kind in (StepKind.REPLAN, StepKind.ESCALATE) for e in events)
    assert ex.replans == 0 and ex.state == "FAILED"


def test_reflect_replans_from_the_explained_step():
    program = gold_program("27_2")
    walk_away = Action("WALK", (("dining_room", 201),))
    actions = program[:7] + [walk_away] + program[7:]     # leaves the washing machine first
    ex = _executor("27_2", actions, "reflect")
    events = _run(ex, 10)
    failed = next(e for e in events if e.failed)
    assert failed.action == "[OPEN] <washing_machine> (1001)"
    why = failed.explanation
    assert why["node"] == "n3" and why["action"] == "[FIND] <washing_machine> (1001)"
    assert why["contradicted"] == "CLOSE(65, 1001)" and "no longer holds" in why["text"]
    replan = events[events.index(failed) + 1]
    assert replan.kind == StepKind.REPLAN
    # the new plan starts from the explained step, not from the failed one
    assert "[FIND] <washing_machine> (1001)" in replan.new_plan
    assert replan.new_plan.index("[FIND] <washing_machine> (1001)") < replan.new_plan.index(
        "[OPEN] <washing_machine> (1001)")
    # replan_always on the same plan starts at the failed step
    other = _executor("27_2", actions, "replan_always")
    ev = _run(other, 10)
    plan = next(e for e in ev if e.kind == StepKind.REPLAN).new_plan
    assert "[FIND] <washing_machine> (1001)" not in plan


def test_every_method_is_named_and_an_unknown_one_is_one_line():
    assert set(PEERS) <= set(method_names())
    with pytest.raises(ConfigError) as exc:
        EpisodeConfig("27_2", "reflekt")
    msg = str(exc.value)
    assert "\n" not in msg and "did you mean reflect?" in msg and "retry_replan" in msg
    with pytest.raises(ConfigError, match="no parameter 'q'"):
        run_episode(EpisodeConfig("27_2", "retry_replan", method_params={"q": 1}), record=False)


def test_unknown_method_on_the_command_line_is_one_error_line():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.run([*hecg_command(), "run", "--task", "27_2", "--variant",
                        "retry_replann", "--no-session"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hecg") and "error:" in lines[0]
    assert "did you mean retry_replan?" in lines[0]


@pytest.mark.parametrize("method", PEERS)
def test_peer_sessions_replay_and_record_the_method(tmp_path, method):
    res = run_episode(EpisodeConfig("27_2", method, seed=1, fault_rate=0.3,
                                    method_params={"k": 1} if method == "retry_replan" else {}),
                      session_dir=tmp_path)
    header = json.loads(Path(res.session).read_text().splitlines()[0])
    assert header["method"] == {"name": method,
                                "params": {"k": 1} if method == "retry_replan" else {}}
    assert check_session(res.session) == res.steps     # human answers are steps too


def test_the_tabletop_replans_at_l3_and_peer_sessions_replay(tmp_path):
    pytest.importorskip("pybullet")
    res = run_episode(EpisodeConfig("occluded_mug", "replan_always", seed=1, fault_rate=0.3,
                                    env="tabletop"), session_dir=tmp_path)
    assert res.replans >= 1
    assert check_session(res.session) > 0


PLUGIN = '''
from hecg.core.method import Method, is_main, is_replan
from hecg.methods.rules import decide_by, is_retry


class RetryOnce(Method):
    name = "retry_once"

    def decide(self, ctx, edges, force_fallback=False):
        eps, _ = self.thresholds(ctx.node)
        if ctx.e <= eps:
            return decide_by(edges, [(is_main, "ok")])
        first = ctx.node_failures == 1
        return decide_by(edges, [(is_retry(ctx.node.id), "retry") if first else
                                 (is_replan, "replan")])


class Boom(Method):
    name = "boom"

    def decide(self, ctx, edges, force_fallback=False):
        if ctx.e > self.thresholds(ctx.node)[0]:
            raise RuntimeError("boom at " + ctx.node.id)
        return decide_by(edges, [(is_main, "ok")])
'''


def _plugin_path(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    (site / "testmethods").mkdir(parents=True)
    (site / "testmethods" / "__init__.py").write_text(PLUGIN)
    info = site / "testmethods-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: testmethods\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(textwrap.dedent("""\
        [hecg.methods]
        retry_once = testmethods:RetryOnce
        boom = testmethods:Boom
        """))
    return site


@pytest.mark.slow
def test_an_entry_point_method_runs_in_bench_and_one_that_raises_ends_its_episode(tmp_path):
    site = _plugin_path(tmp_path)
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("27_2\n11_1\n")
    out = tmp_path / "bench.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    p = subprocess.run([*hecg_command(), "bench", "--tasks", str(tasks),
                        "--variants", "retry_once,boom,full", "--seeds", "1", "--fault-rate",
                        "0.3", "--sessions", str(tmp_path / "s"), "--json", str(out),
                        "--no-tables"], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    data = json.loads(out.read_text())
    assert set(data["variants"]) == {"retry_once", "boom", "full"}
    rows = {(r["variant"], r["task_id"]): r for r in data["episodes"]}
    assert len(rows) == 6
    raised = [r for r in data["episodes"] if r.get("method_error")]
    assert raised and all(r["variant"] == "boom" for r in raised)
    for r in raised:
        assert r["state"] == "FAILED" and r["end_reason"] == EndReason.METHOD_ERROR
        assert r["method_error"].startswith("RuntimeError: boom at ")
        steps = [json.loads(x) for x in Path(r["session"]).read_text().splitlines()[1:]]
        assert any("RuntimeError: boom at" in (s.get("event") or {}).get("note", "")
                   for s in steps)
    assert rows[("full", "27_2")]["state"] == "DONE"       # the sweep went on
    said = [ln for ln in p.stdout.splitlines() if ln.startswith("method errors:")]
    assert len(said) == 1 and f"{len(raised)} episode(s)" in said[0]
    # the plugin's own decisions are in its sessions, and they replay
    mine = rows[("retry_once", "27_2")]
    r = subprocess.run([*hecg_command(), "replay", mine["session"], "--check",
                        "-q"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
