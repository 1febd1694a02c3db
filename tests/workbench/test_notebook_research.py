"""The notebook widgets' research panels: the error timeline, the plan graph drawn with its
node statuses, and the ReplayWidget's jumps, driven by clicks and checked against the log."""

from __future__ import annotations

import html
import json
import math
import shutil
from pathlib import Path

import pytest

from hecg.io.jsonvalues import decode_float
from hecg.records.session import read_session
from hecg.research.graph_draw import STATUS_COLOUR, node_status
from hecg.research.timeline import inf_row, timeline_points
from workbench.notebook import ReplayWidget, Stepper

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
ESCALATING = {"seed": 1, "hardware_rate": 0.15}   # one L4 escalation at n11 (widget tests)


@pytest.fixture
def example(tmp_path) -> Path:
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    return path


def _same_as_logged(values, logged):
    """The timeline's plotted e / eps / eps_max are the log's, step by step."""
    assert values["step"] == [float(ev["index"]) for ev in logged]
    top = inf_row(timeline_points(logged))
    for i, ev in enumerate(logged):
        if ev["kind"] != "action":
            assert all(math.isnan(values[c][i]) for c in ("e", "eps", "eps_max"))
            continue
        e = decode_float(ev["e"])
        assert values["e"][i] == (top if math.isinf(e) else e)
        assert values["eps"][i] == decode_float(ev["eps"])
        assert values["eps_max"][i] == decode_float(ev["eps_max"])


def _statuses_in_page(view) -> dict[str, str]:
    page = view.research.graph_status.value
    start = page.index('data-statuses="') + len('data-statuses="')
    return json.loads(html.unescape(page[start:page.index('"', start)]))


def test_replay_timeline_and_graph_follow_the_slider(example):
    rp = ReplayWidget(example)
    s = read_session(example)
    logged = [r["event"] for r in s.steps]
    images, graphs = set(), set()
    for k in (0, 3, 4, 5, 12, len(logged) - 1):
        rp.slider.value = k
        _same_as_logged(rp.research.values, logged[: k + 1])
        assert rp.research.shown_step == k
        # the drawing's statuses are the log's (hecg graph --session --step), in the page too
        want = node_status(s, k)
        assert rp.research.statuses == want == _statuses_in_page(rp)
        assert rp.research.colours == {n: STATUS_COLOUR[st] for n, st in want.items()}
        images.add(bytes(rp.research.timeline.value))
        graphs.add(bytes(rp.research.graph.value))
        assert bytes(rp.research.graph.value).startswith(b"\x89PNG")
    assert len(images) == len(graphs) == 6           # every step drew anew
    rp.slider.value = 2
    assert rp.research.statuses["n4"] == "pending"
    rp.slider.value = 3                              # n4 is next
    assert rp.research.statuses["n4"] == "current" and rp.research.statuses["n3"] == "ok"
    rp.slider.value = 4                              # n4 failed, retried: current again
    assert rp.research.statuses["n4"] == "current"
    rp.slider.value = 5
    assert rp.research.statuses["n4"] == "recovered"
    assert [e.key for e in rp.research.drawing.edges if e.chosen] == [logged[5]["chosen"]]


def test_stepper_timeline_and_graph_follow_the_steps(tmp_path):
    st = Stepper.for_task("27_2", session_dir=tmp_path, **ESCALATING)
    assert st.research.statuses[st.executor.graph.root] == "current"
    seen = []
    while st.executor.state == "RUNNING":
        st.step_button.click()
        logged = [r["event"] for r in read_session(st.session_path).steps]
        _same_as_logged(st.research.values, logged)
        seen.append(dict(st.research.statuses))
        assert _statuses_in_page(st) == seen[-1]
    assert st.executor.state == "AWAITING_HUMAN"
    assert "awaiting" in seen[-1].values()          # waiting for a human, in its colour
    assert STATUS_COLOUR["awaiting"] in st.research.colours.values()
    assert len({json.dumps(x, sort_keys=True) for x in seen}) > len(seen) // 2
    st.form.kind.value = "retry"
    st.form.answer_button.click()
    st.run(background=False)
    assert st.executor.state == "DONE"
    assert "awaiting" not in st.research.statuses.values()
    assert "current" not in st.research.statuses.values()
    _same_as_logged(st.research.values, [r["event"] for r in read_session(st.session_path).steps])


def test_research_panels_can_be_left_out(example):
    rp = ReplayWidget(example, research=False)
    rp.slider.value = 4
    assert rp.research is None and rp.jump("failure") == 12


# -- jumps ----------------------------------------------------------------------------------
def _jumps(rp, kind):
    """Every step the *next* button reaches from step 0, then back with *previous*."""
    rp.slider.value = 0
    rp.jump_kind.value = kind
    fwd = []
    while not rp.jump_next.disabled:
        rp.jump_next.click()
        fwd.append(rp.step)
    back = []
    while not rp.jump_prev.disabled:
        rp.jump_prev.click()
        back.append(rp.step)
    return fwd, back


def test_jump_to_failures(example):
    rp = ReplayWidget(example)
    assert _jumps(rp, "failure") == ([4, 12, 15, 16], [15, 12, 4])
    assert dict((v, lab) for lab, v in rp.jump_kind.options)["failure"] == "failure (4)"
    rp.slider.value = 16
    assert rp.jump("failure", +1) is None and "no failure after step 16" in rp.message.value


def test_jump_to_escalations(tmp_path):
    st = Stepper.for_task("27_2", session_dir=tmp_path, seed=0, hardware_rate=0.2)
    while not st.executor.done:
        st.run(background=False)
        if st.executor.state == "AWAITING_HUMAN":
            st.form.kind.value = "retry" if "retry" in st.form.kind.options else \
                st.form.kind.options[0]
            st.form.answer_button.click()
    rp = ReplayWidget(st.session_path)
    want = [k for k, ev in enumerate(rp.events) if ev.kind == "escalate"]
    assert want
    fwd, back = _jumps(rp, "escalation")
    assert fwd == want and back == want[-2::-1]


def test_jump_to_overrides(tmp_path):
    st = Stepper.for_task("27_2", session_dir=tmp_path, seed=3, fault_rate=0.3)
    st.step_button.click()
    st.step_button.click()
    st.override_edge.value = st.override_edge.options[-1][1]
    st.override_button.click()
    st.run(background=False)
    assert st.executor.done
    rp = ReplayWidget(st.session_path)
    assert [ev.kind for ev in rp.events].count("override") == 1
    assert _jumps(rp, "override") == ([2], [])


def test_jump_to_emc_mismatches(example, tmp_path):
    out = []
    for line in example.read_text().splitlines():   # step 15's timeout called a collision
        rec = json.loads(line)
        ev = rec.get("event")
        if isinstance(ev, dict) and ev.get("index") == 15:
            ev["report"]["type"] = "CollisionDetected"
        out.append(json.dumps(rec))
    wrong = tmp_path / "wrong.jsonl"
    wrong.write_text("\n".join(out) + "\n")
    rp = ReplayWidget(wrong, check=False)
    assert _jumps(rp, "emc_mismatch") == ([15], [])
    assert _jumps(ReplayWidget(example), "emc_mismatch") == ([], [])


def test_jump_to_annotated_steps(example):
    rp = ReplayWidget(example, author="t")
    assert _jumps(rp, "annotated") == ([], [])
    for k in (6, 13):
        rp.slider.value = k
        rp.label.value = "comment"
        rp.comment.value = f"look at step {k}"
        rp.annotate_button.click()
    assert dict((v, lab) for lab, v in rp.jump_kind.options)["annotated"] == \
        "annotated step (2)"
    assert _jumps(rp, "annotated") == ([6, 13], [6])


def test_draw_checkbox_turns_the_pictures_off_and_on_at_the_step_shown(example):
    rp = ReplayWidget(example)
    rp.slider.value = 3
    before = bytes(rp.research.graph.value)
    rp.research.draw.value = False
    assert rp.research.pictures.layout.display == "none"
    rp.slider.value = 5                              # not drawn while off
    assert bytes(rp.research.graph.value) == before and rp.research.shown_step == 3
    rp.research.draw.value = True                    # drawn at once, at the step shown
    assert rp.research.shown_step == 5 and rp.research.statuses["n4"] == "recovered"
    assert bytes(rp.research.graph.value) != before
    assert rp.research.pictures.layout.display == "flex"
