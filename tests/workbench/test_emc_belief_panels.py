"""The EMC panels (rows, TUI, notebook) show the error matrix's belief when it has one."""

from __future__ import annotations

import pytest

from hecg.core.calibration import packaged_calibration
from hecg.core.emc import ErrorReport
from hecg.core.events import StepEvent
from hecg.core.params import PolicyParams
from hecg.records.session import read_session
from tests.workbench.tui_helpers import FAILING, SIZE, press, recorded, replay_app, run, widget_text
from workbench import panels
from workbench.notebook import views

SPLIT = {"Timeout": 0.38, "CollisionDetected": 0.62, "SensorFailure": 0.05,
         "HardwareFault": 0.01}


def _event(belief: dict[str, float]) -> StepEvent:
    return StepEvent(0, "action", "n0", "[WALK] <kitchen> (1)", e=1.0, eps=0.1, eps_max=1.0,
                     report=ErrorReport("CollisionDetected", "blocked_path", "medium",
                                        level="L2", handler="reroute", belief=belief))


def test_the_panel_rows_name_the_three_most_likely_types():
    f = panels.emc_panel(_event(SPLIT))
    assert f.belief == "CollisionDetected 0.62 · Timeout 0.38 · SensorFailure 0.05"
    lines = f.lines()
    assert lines[:2] == [("type", "CollisionDetected"), ("belief", f.belief)]
    # without a belief: the rows of before
    plain = panels.emc_panel(_event({}))
    assert plain.belief == "" and [k for k, _ in plain.lines()] == [
        "type", "source", "severity", "level", "handler", "category", "e", "guard", "injected"]
    assert panels.emc_panel({"event": _event(SPLIT).to_json()}) == f


def test_the_panels_show_the_calibrated_confidence_of_the_report():
    ev = _event(SPLIT)
    ev.report.confidence = 0.5      # what a calibration map made of the posterior's 0.62
    f = panels.emc_panel(ev)
    assert f.belief_rows[0] == ("CollisionDetected", "0.50")
    assert "CollisionDetected 0.50" in views.emc_html(ev)
    assert panels.emc_panel(_event(SPLIT)).belief_rows[0] == ("CollisionDetected", "0.62")


def test_the_notebook_panel_shows_the_belief():
    html = views.emc_html(_event(SPLIT))
    assert "CollisionDetected 0.62 · Timeout 0.38 · SensorFailure 0.05" in html
    assert "HardwareFault" not in html
    assert "belief" not in views.emc_html(_event({}))


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    path = recorded(tmp_path_factory.mktemp("belief"), **FAILING,
                    policy=PolicyParams(likelihoods="realistic"))
    steps = [rec["event"] for rec in read_session(path).steps]
    index = next(ev["index"] for ev in steps
                 if ev["kind"] == "action" and ev["report"]["type"] != "None"
                 and len(ev["report"].get("belief", {})) > 1)
    return path, steps[index]


def test_the_tui_panel_shows_the_belief_of_a_replayed_step(session):
    path, ev = session
    report = ErrorReport.from_json(ev["report"])
    # the report states its type at the calibration map's confidence, not the posterior's
    assert ev["report"]["belief"]["ActionExecutionError.recoverable"] == 0.42
    cal = packaged_calibration("realistic")
    assert report.confidence == cal.apply(0.42, report.failures_at_node) != 0.42
    stated = report.stated_belief()
    aee, sf, none = (stated[t] for t in ("ActionExecutionError.recoverable", "SensorFailure",
                                         "None"))
    assert aee > sf > none
    want = panels.belief_text(stated)
    assert panels.emc_panel(ev).belief == want
    app = replay_app(path)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, *["right"] * ev["index"])
            text = widget_text(app.screen.query_one("#emc"))
            lines = text.splitlines()
            at = next(i for i, ln in enumerate(lines) if "belief" in ln)
            assert want.startswith(f"ActionExecutionError.recoverable {aee:.2f} · "
                                   f"SensorFailure {sf:.2f} · ")
            # one row a type, the probability first (the panel crops long names)
            assert f"belief   {aee:.2f} ActionExecutionError" in lines[at]
            assert f"         {sf:.2f} SensorFailure" in lines[at + 1]
            assert f"         {none:.2f} None" in lines[at + 2]
            assert "source" in lines[at + 3]

    run(go())


def test_hostile_type_names_in_a_belief_are_shown_as_text():
    ev = _event({"<b>bold</b>": 0.7, "Timeout · 1": 0.3})
    html = views.emc_html(ev)
    assert "<b>bold" not in html and "&lt;b&gt;bold&lt;/b&gt; 0.70" in html
    assert panels.emc_panel(ev).belief_rows == (("<b>bold</b>", "0.70"), ("Timeout · 1", "0.30"))
