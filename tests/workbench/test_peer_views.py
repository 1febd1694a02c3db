"""A peer's episode in the workbench: hecg-tui (Pilot) and the notebook Stepper show its
decision as a rule (each edge's reason, the rule that fired), without softmax columns."""

from __future__ import annotations

import pytest

from tests.workbench.tui_helpers import SIZE, live_app, press, widget_text
from workbench import panels
from workbench.tui.widgets.edge_table import RULED, cells

#: reflect on an episode whose step 3 fails (SensorFailure at n3)
REFLECT = dict(task_id="27_2", variant="reflect", seed=1, fault_rate=0.3)


def test_hecg_tui_steps_a_peer_and_shows_its_rule(tmp_path):
    app = live_app(tmp_path, **REFLECT)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            ev = app.driver.ex.events[-1]
            assert ev.failed and ev.rule and ev.explanation
            table = app.screen.query_one("#edges")
            assert table.headers == RULED
            assert table.rows == [cells(r) for r in panels.edge_rows(ev)]
            text = widget_text(table)
            assert "reason" in text and "logit" not in text and "Phi" not in text
            assert "chosen: a failure, explained" in text
            assert f"rule: {ev.rule}" in str(table.border_title)
            emc = widget_text(app.screen.query_one("#emc"))
            assert "why      " + ev.explanation["text"][:12] in emc    # the explanation

    import asyncio

    asyncio.run(go())


def test_the_softmax_policy_keeps_its_columns():
    from hecg.episodes.episode import EpisodeConfig, start_episode

    ep = start_episode(EpisodeConfig("27_2", "full", seed=1, fault_rate=0.3), record=False)
    evs = [ep.executor.step() for _ in range(4)]
    rows = panels.edge_rows(evs[-1])
    assert rows and rows[0].softmax and "logit" in panels.edge_columns(rows)


def test_the_notebook_stepper_runs_a_peer(tmp_path):
    pytest.importorskip("ipywidgets")
    from workbench.notebook import Stepper

    st = Stepper.for_task("27_2", session_dir=tmp_path, variant="retry_replan", seed=1,
                          fault_rate=0.3, method_params={"k": 1})
    for _ in range(6):
        st.step_button.click()
    ex = st.driver.ex
    assert any(e.kind == "replan" for e in ex.events)       # one retry, then a replan
    html = st.panels.edges.value
    assert ">reason<" in html and "logit" not in html
    assert "retries spent" in html or "the next step" in html
