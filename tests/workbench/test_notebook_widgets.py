"""The notebook widgets driven the way a person drives them: clicks and slider values.

Every assertion is on the executor's state, on the session file the episode recorded, or on
what the widget shows.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from pathlib import Path

import pytest

from hecg.records.annotations import read_annotations
from hecg.records.session import read_session
from hecg.research.replay import check_session
from tests.workbench.widget_html import fields, pre_text, table_rows
from workbench import panels
from workbench.notebook import ReplayWidget, Stepper
from workbench.notebook.retrieval_plot import retrieval_png

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
# 27_2 seed 1 with hardware faults: one L4 escalation at n11, then the goals are reached
ESCALATING = {"seed": 1, "hardware_rate": 0.15}


def stepper(tmp_path, **options) -> Stepper:
    return Stepper.for_task("27_2", session_dir=tmp_path, **(options or ESCALATING))


def test_step_button_takes_one_decision_and_records_it(tmp_path):
    st = stepper(tmp_path)
    for n in (1, 2, 3):
        st.step_button.click()
        assert len(st.executor.events) == n
        assert read_session(st.session_path).steps[-1]["index"] == n - 1
    assert fields(st.status.value, "status")["steps"] == "3"
    assert st.executor.current == "n3"
    # the edge table shows the last decision's scores, chosen edge marked
    rows = table_rows(st.panels.edges.value, "edges")
    chosen = [r for r in rows if r[""] == "*"]
    assert [r["target"] for r in chosen] == ["n3"]


def test_run_escalation_form_answer_and_run_to_the_end(tmp_path):
    st = stepper(tmp_path)
    assert not st.form.is_open
    st.run_button.click()
    st.wait()
    ex = st.executor
    assert ex.state == "AWAITING_HUMAN" and st.form.is_open
    assert "hardware fault" in pre_text(st.form.why.value, "escalation")
    assert st.step_button.disabled and st.run_button.disabled
    st.form.kind.value = "retry"
    st.form.answer_button.click()
    assert ex.state == "RUNNING" and not st.form.is_open
    assert ex.events[-1].kind == "human" and ex.events[-1].answer.by == "human"
    st.run_button.click()
    st.wait()
    assert ex.state == "DONE" and ex.goal_report().success
    assert st.result is not None and st.result.escalations == 1
    assert st.step_button.disabled and st.run_button.disabled and st.pause_button.disabled
    s = read_session(st.session_path)
    assert s.complete and s.footer["status"] == "DONE"
    kinds = [r["event"]["kind"] for r in s.steps]
    assert kinds.count("escalate") == 1 and kinds.count("human") == 1
    human = next(r["event"] for r in s.steps if r["event"]["kind"] == "human")
    assert human["answer"] == {"kind": "retry", "by": "human"}
    assert "reached" in pre_text(st.panels.goal.value, "goal")
    status = fields(st.status.value, "status")
    assert status["session"] == str(st.session_path)
    assert status["result"] == "goals 5/5 (1.000) reached; 1 failures, 1 escalation(s)"


def test_a_session_answered_in_the_widget_replays_and_checks(tmp_path):
    st = stepper(tmp_path)
    st.run(background=False)
    st.form.answer_button.click()
    st.run(background=False)
    assert check_session(st.session_path) == len(st.executor.events)
    rp = ReplayWidget(st.session_path)
    assert rp.replay_error is None and rp.goals[-1].success
    rp.slider.value = next(i for i, e in enumerate(rp.events) if e.kind == "human")
    assert "answer retry" in pre_text(rp.panels.step.value, "step")


def test_retrieval_panel_lists_and_draws_the_retrieved_subgraphs(tmp_path):
    st = stepper(tmp_path, seed=1, fault_rate=0.3, retrieval="ccgr",
                 experience=str(ROOT / "sessions" / "examples" / "experience.json"))
    assert st.panels.retrieval_image.layout.display == "none"
    while not any(e.retrieved for e in st.executor.events):
        st.step_button.click()
    ev = st.executor.events[-1]
    rows = table_rows(st.panels.retrieval.value, "retrieval")
    assert [r["score"] for r in rows] == [panels.num(r["score"]) for r in ev.retrieved]
    assert st.panels.retrieval_image.value[:8] == b"\x89PNG\r\n\x1a\n"
    assert st.panels.retrieval_image.layout.display == "block"
    # run draws the picture once it stops, of the last retrieval
    st.run(background=False)
    last = next(e for e in reversed(st.executor.events) if e.retrieved)
    assert st.panels.retrieval_image.value == retrieval_png(last.retrieved)


def test_pause_stops_a_background_run(tmp_path):
    st = stepper(tmp_path, seed=2)       # no escalation before the end
    st.delay = 0.2
    st.run_button.click()
    assert st.running and not st.pause_button.disabled
    t0 = time.monotonic()
    while not st.executor.events and time.monotonic() - t0 < 30:
        time.sleep(0.01)                 # the worker took its first step
    st.pause_button.click()
    st.wait()
    n = len(st.executor.events)
    assert not st.running and st.executor.state == "RUNNING" and 0 < n < 10
    assert st.pause_button.disabled and not st.run_button.disabled
    st.step_button.click()
    assert len(st.executor.events) == n + 1


def test_override_takes_the_chosen_edge_and_is_recorded_as_human(tmp_path):
    st = stepper(tmp_path)
    st.step_button.click()
    keys = [key for _label, key in st.override_edge.options]
    assert "n0>n0:corr/retry" in keys and "n0>n1:main" in keys
    st.override_edge.value = "n0>n0:corr/retry"
    st.override_button.click()
    ex = st.executor
    assert ex.current == "n0"
    last = read_session(st.session_path).steps[-1]["event"]
    assert last["kind"] == "override" and last["chosen"] == "n0>n0:corr/retry"
    assert last["chosen_by"] == "human"
    st.step_button.click()
    assert ex.events[-1].node == "n0"


def test_skip_answer_moves_past_the_failed_node(tmp_path):
    st = stepper(tmp_path)
    st.run(background=False)
    failed = st.executor.pending_escalation().node
    st.form.kind.value = "skip"
    st.form.answer_button.click()
    assert st.executor.current == st.executor.graph.main_successor(failed)


def test_alternative_without_an_edge_is_one_line_in_the_form(tmp_path):
    st = stepper(tmp_path)
    st.run(background=False)
    st.form.kind.value = "alternative"
    assert st.form.edge.layout.display == "flex" and st.form.hint.layout.display == "none"
    st.form.edge.value = None
    st.form.answer_button.click()
    assert st.executor.state == "AWAITING_HUMAN"
    assert "needs the edge" in pre_text(st.form.error.value, "message")
    st.form.kind.value = "replan"
    st.form.hint.value = "  open the machine first "
    assert st.form.answer().hint == "open the machine first"


def test_executor_errors_are_shown_not_raised(tmp_path):
    st = stepper(tmp_path)
    st.run(background=False)
    assert st.step() is None                       # awaiting a human: step refused
    assert "resume" in pre_text(st.message.value, "message")
    assert st.executor.state == "AWAITING_HUMAN"


@pytest.fixture
def example(tmp_path) -> Path:
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    return path


def test_replayer_slider_shows_the_logged_step(example):
    rp = ReplayWidget(example, author="tester")
    logged = [r["event"] for r in read_session(example).steps]
    assert rp.replay_error is None and rp.slider.max == len(logged) - 1
    last = len(logged) - 1
    assert logged[last]["scores"] == []          # the terminal node: nothing to decide
    for k, decided in ((4, 4), (12, 12), (last, last - 1)):
        rp.slider.value = k
        rows = {r["target"] + "|" + r["handler"]: r
                for r in table_rows(rp.panels.edges.value, "edges")}
        # the edge table is the last decision's; the EMC panel the step's own
        assert len(rows) == len(logged[decided]["scores"])
        for s in logged[decided]["scores"]:
            r = rows[s["target"] + "|" + (s["handler"] or "-")]
            assert float(r["p"]) == pytest.approx(float(s["p"]), abs=5e-4)
            assert float(r["Q"]) == pytest.approx(float(s["Q"]), abs=5e-4)
            assert (r[""] == "*") == (s["key"] == logged[decided]["chosen"])
        emc = fields(rp.panels.emc.value, "emc")
        assert emc["type"] == logged[k]["report"]["type"]
        assert emc["e"].startswith(f"{float(logged[k]['e']):.3f}")
    rp.slider.value = len(logged) - 1
    assert "reached" in pre_text(rp.panels.goal.value, "goal")
    rp.prev_button.click()
    assert rp.step == len(logged) - 2


def test_replayer_annotates_beside_the_session_and_exports(example, tmp_path):
    before = hashlib.sha256(example.read_bytes()).hexdigest()
    rp = ReplayWidget(example, author="tester")
    rp.slider.value = 4
    rp.label.value = "emc_wrong"
    assert rp.right_class.layout.display == "flex"
    rp.right_class.value = "Timeout"
    rp.comment.value = "no reply from the machine"
    rp.annotate_button.click()
    rp.label.value = "transition_good"
    rp.annotate_button.click()
    anns = read_annotations(example)
    assert [(a.step, a.node, a.label, a.right_class) for a in anns] == [
        (4, "n4", "emc_wrong", "Timeout"), (4, "n4", "transition_good", None)]
    assert anns[0].comment == "no reply from the machine" and anns[0].author == "tester"
    assert len(table_rows(rp.annotations.value, "annotations")) == 2
    rp.slider.value = 5
    assert table_rows(rp.annotations.value, "annotations") == []
    assert hashlib.sha256(example.read_bytes()).hexdigest() == before

    rp.export_format.value = "jsonl"
    rp.export_out.value = str(tmp_path / "ann.jsonl")
    rp.export_button.click()
    rows = [json.loads(ln) for ln in (tmp_path / "ann.jsonl").read_text().splitlines()]
    assert [(r["step"], r["emc"], r["transition"]) for r in rows] == [(4, "wrong", "good")]
    rp.mcap_out.value = str(tmp_path / "s.mcap")
    rp.mcap_button.click()
    assert (tmp_path / "s.mcap").read_bytes()[:5] == b"\x89MCAP"
    rp.export_out.value = str(tmp_path / "missing" / "x.csv")
    rp.export_button.click()
    assert "does not exist" in pre_text(rp.message.value, "message")


def test_replayer_refuses_a_bad_annotation_in_one_line(example):
    rp = ReplayWidget(example, check=False)
    rp.label.value = "comment"
    rp.comment.value = "   "
    rp.annotate_button.click()
    assert "needs a comment" in pre_text(rp.message.value, "message")
    assert read_annotations(example) == []


def test_replayer_exports_never_replace_what_was_recorded(example):
    rp = ReplayWidget(example, check=False, author="tester")
    rp.label.value = "transition_good"
    rp.annotate_button.click()
    ann_file = example.with_name(example.name.removesuffix(".jsonl") + ".annotations.jsonl")
    kept = {p: p.read_bytes() for p in (example, ann_file)}
    rp.export_format.value = "jsonl"
    assert rp.export_out.value != str(ann_file)          # the default is another file
    rp.export_out.value = str(ann_file)
    assert rp.export_annotations() is None
    assert "kept as recorded" in pre_text(rp.message.value, "message")
    rp.mcap_out.value = str(example)
    rp.mcap_button.click()
    assert "kept as recorded" in pre_text(rp.message.value, "message")
    assert {p: p.read_bytes() for p in kept} == kept
    rp.export_format.value = "csv"
    assert rp.export_annotations() == 1


def test_fork_here_continues_live_as_a_linked_session(example, tmp_path):
    forks = tmp_path / "forks"
    forks.mkdir()
    rp = ReplayWidget(example, fork_dir=forks)
    rp.slider.value = 4
    rp.fork_button.click()
    st = rp.forked
    assert st is not None and rp.fork_box.children[-1] is st.widget
    assert len(st.executor.events) == 5 and st.executor.state == "RUNNING"
    st.run(background=False)
    assert st.executor.state == "DONE" and st.result.goal["success"]
    (child,) = forks.glob("*.jsonl")
    s = read_session(child)
    assert s.header["parent"]["step"] == 5 and s.footer["status"] == "DONE"
    assert [r["event"]["node"] for r in s.steps[:5]] == [e.node for e in rp.events[:5]]
    assert check_session(child) == len(s.steps)
