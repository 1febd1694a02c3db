"""The workbench shows what was learned: with policy parameters that are not the defaults,
the edge table (TUI and notebook) shows each edge's p under them and under the defaults."""

from __future__ import annotations

import json
import math

import pytest

from hecg.core.params import PolicyParams
from hecg.core.policy import probabilities
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.records.session import read_session
from tests.workbench.tui_helpers import FAILING, SIZE, press, replay_app, run, widget_text
from tests.workbench.widget_html import table_rows
from workbench import panels
from workbench.driver import LiveDriver, ReplayDriver
from workbench.notebook import Stepper
from workbench.tui.app import main, make_app
from workbench.tui.widgets.edge_table import COLUMNS, COMPARED

LEARNED = {"beta": 5.0}
#: 27_2 seed 1, fault rate 0.3: step 3 fails at n3 (corr and fb edges scored)
ARGS = ["--task", "27_2", "--seed", "1", "--fault-rate", "0.3", "--no-session"]


@pytest.fixture
def policy_file(tmp_path):
    f = tmp_path / "learned.json"
    f.write_text(json.dumps(LEARNED))
    return f


def _decisions(events):
    return [ev for ev in events if ev.scores]


@pytest.mark.parametrize("policy", [None, LEARNED, {"temperature": 0.5, "gamma": 2.0}])
@pytest.mark.parametrize("variant", ["full", "no_cost"])
def test_probabilities_under_the_episode_params_are_the_logged_p(policy, variant):
    cfg = EpisodeConfig(variant=variant, policy=policy, **FAILING)
    d = LiveDriver.start(cfg, record=False)
    d.run()
    decisions = _decisions(d.ex.events)
    assert any(sum(s.admissible for s in ev.scores) > 1 for ev in decisions)
    for ev in decisions:
        p = probabilities(ev.scores, cfg.policy.for_variant(variant))
        for s in ev.scores:
            assert math.isclose(p[s.key], s.p, abs_tol=1e-12), (ev.index, s.key)


def test_a_driver_compares_only_when_the_variant_params_differ():
    def defaults(**kw):
        return LiveDriver.start(EpisodeConfig("27_2", **kw), record=False).defaults

    assert defaults() is None
    assert defaults(policy={}) is None
    assert defaults(policy=LEARNED) == PolicyParams()
    # no_cost sets beta to 0: 5.0 or 1.0, the policy is the same
    assert defaults(policy=LEARNED, variant="no_cost") is None
    assert defaults(policy={"alpha": 3.0}, variant="no_cost") == PolicyParams(beta=0.0)
    # the fixed priority's p is no softmax: nothing to compare
    assert defaults(policy=LEARNED, variant="no_transition") is None


def _failed_step(app):
    return next(ev for ev in app.driver.ex.events if ev.failed and ev.scores)


def test_live_tui_with_a_policy_file_shows_both_p_columns(policy_file):
    app = make_app([*ARGS, "--policy", str(policy_file)])
    assert app.driver.ex.policy.params.beta == 5.0

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            table = app.screen.query_one("#edges")
            ev = _failed_step(app)
            assert ev.index == 3
            assert table.headers == COMPARED
            text = widget_text(table)
            assert "p (policy)" in text and "p (defaults)" in text
            p, q = COMPARED.index("p (policy)"), COMPARED.index("p (defaults)")
            k = COMPARED.index("kind/handler")
            rows = {r[k].split()[-1]: r for r in table.rows}       # "corr/retry" -> row
            under_defaults = probabilities(ev.scores, PolicyParams())
            for s in ev.scores:
                r = rows[f"{s.kind}/{s.handler or '-'}"]
                assert r[p] == panels.num(s.p)
                assert r[q] == panels.num(under_defaults[s.key])
            # beta 5 makes the costly edges less likely than the defaults do
            retry, replan = rows["corr/retry"], rows["fb/replan"]
            assert float(retry[p]) > float(retry[q])
            assert float(replan[p]) < float(replan[q])
            assert retry[0] == "*"
            # a guarded edge is 0 under both
            main_row = next(r for r in table.rows if r[-1].startswith("guarded: "))
            assert main_row[p] == main_row[q] == "0.000"

    run(go())


def test_live_tui_with_the_defaults_shows_one_p_column():
    app = make_app(ARGS)
    assert app.driver.defaults is None

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            table = app.screen.query_one("#edges")
            assert table.headers == COLUMNS
            assert all(len(r) == len(COLUMNS) for r in table.rows)
            text = widget_text(table)
            assert "p (defaults)" not in text and "p (policy)" not in text

    run(go())


def test_a_policy_that_the_variant_makes_the_default_shows_one_p_column(policy_file):
    app = make_app([*ARGS, "--policy", str(policy_file), "--variant", "no_cost"])

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "s", "s", "s")
            assert app.screen.query_one("#edges").headers == COLUMNS

    run(go())


def test_hecg_tui_refuses_a_bad_policy_file_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"beta": -1.0}))
    assert main([*ARGS, "--policy", str(bad)]) != 0
    err = capsys.readouterr().err
    assert err.startswith("hecg-tui: error: ") and err.count("\n") == 1
    assert "Traceback" not in err


def test_notebook_stepper_with_a_policy_shows_both_p_columns():
    st = Stepper.for_task("27_2", record=False, seed=1, fault_rate=0.3, policy=LEARNED)
    for _ in range(4):
        st.step_button.click()
    ev = st.executor.events[-1]
    assert ev.failed and ev.scores
    rows = table_rows(st.panels.edges.value, "edges")
    assert rows and all({"p (policy)", "p (defaults)"} <= set(r) and "p" not in r
                        for r in rows)
    under_defaults = probabilities(ev.scores, PolicyParams())
    shown = {r["handler"]: r for r in rows}
    for s in ev.scores:
        r = shown[s.handler or "-"]
        assert r["p (policy)"] == panels.num(s.p)
        assert r["p (defaults)"] == panels.num(under_defaults[s.key])
    assert shown["retry"]["p (policy)"] != shown["retry"]["p (defaults)"]
    # the same numbers as the TUI's rows (one frame for both)
    assert [r.p_default for r in st.driver.frame().edges] == [
        r["p (defaults)"] for r in rows]


def test_notebook_stepper_with_the_defaults_shows_one_p_column():
    st = Stepper.for_task("27_2", record=False, seed=1, fault_rate=0.3)
    for _ in range(4):
        st.step_button.click()
    rows = table_rows(st.panels.edges.value, "edges")
    assert rows and all("p" in r and "p (defaults)" not in r for r in rows)


def test_a_replayed_session_with_a_learned_policy_compares(tmp_path):
    path = run_episode(EpisodeConfig(policy=LEARNED, **FAILING), session_dir=tmp_path).session
    assert read_session(path).header["policy"]["beta"] == 5.0
    d = ReplayDriver(path)
    assert d.defaults == PolicyParams()
    decided = [f for f in d.frames if f.edges]
    assert decided and all(r.p_default is not None for f in decided for r in f.edges)
    failed = next(f for f in d.frames if f.event.failed and f.event.scores)
    assert any(r.p != r.p_default for r in failed.edges)
    app = replay_app(path)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, *["right"] * failed.index)
            table = app.screen.query_one("#edges")
            assert table.headers == COMPARED
            assert "p (defaults)" in widget_text(table)

    run(go())


def test_a_replayed_session_with_the_defaults_does_not_compare(tmp_path):
    path = run_episode(EpisodeConfig(**FAILING), session_dir=tmp_path).session
    d = ReplayDriver(path)
    assert d.defaults is None
    assert all(r.p_default is None for f in d.frames for r in f.edges)
