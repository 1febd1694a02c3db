"""The notebook widget and the TUI show the same numbers for the same session step.

Live too: the same episode stepped in the Stepper widget and in the TUI's live screen,
compared after every step up to its L4 escalation (retrieved subgraphs included).

The same recorded session is opened in the :class:`~workbench.notebook.ReplayWidget` widget and
in the Textual app's replay screen (driven by Pilot); at every step the edge table (every
edge's Q, C, R, Phi, logit, p, guard, the chosen mark), the EMC panel, the goal progress and
the world-state change read back from each must agree: every number (three decimals, as
:func:`workbench.panels.num` writes them) and every label.
"""

from __future__ import annotations

import asyncio
import io
import re
import shutil

import pytest

from tests.workbench.widget_html import fields, pre_text, table_rows

textual = pytest.importorskip("textual")

from rich.console import Console  # noqa: E402
from textual.widgets import DataTable, Static  # noqa: E402

from tests.workbench.tui_helpers import (  # noqa: E402
    EXAMPLE,
    EXPERIENCE,
    SIZE,
    live_app,
    replay_app,
    settle,
)
from workbench.notebook import ReplayWidget, Stepper  # noqa: E402


def _widget_edges(view) -> list[tuple[str, ...]]:
    return [(r[""], f"{r['kind']}/{r['handler']}", r["target"], r["Q"], r["C"], r["R"],
             r["Phi"], r["logit"], r["p"], r["guard"])
            for r in table_rows(view.edges.value, "edges")]


NUMBER = re.compile(r"-?inf|nan|-?\d+\.\d+")


def _same(widget: str, tui: str) -> bool:
    """The same numbers, in order, where the value holds numbers; else the same text."""
    if NUMBER.search(widget):
        return NUMBER.findall(widget) == NUMBER.findall(tui)
    return widget == tui


def _panels_screen(app):
    """The screen holding the step panels (under a modal such as the L4 form, if one is up)."""
    return next(sc for sc in reversed(app.screen_stack) if sc.query("#edges"))


def _tui_edges(app) -> list[tuple[str, ...]]:
    """The TUI's edge table, cell by cell (a DataTable, or a panel of aligned rows)."""
    from workbench.tui.widgets.edge_table import COLUMNS

    table = _panels_screen(app).query_one("#edges")
    if isinstance(table, DataTable):
        cols = [str(c.label) for c in table.columns.values()]
        rows = [[str(c) for c in table.get_row_at(i)] for i in range(table.row_count)]
    else:
        cols, rows = list(COLUMNS), table.rows
    out = []
    for cells in rows:
        row = dict(zip(cols, cells, strict=True))
        out.append((row["*"], row["kind/handler"], row["target"], row["Q"], row["C"], row["R"],
                    row["Phi"], row["logit"], row["p"], row["guard"]))
    return out


def _tui_text(app, selector: str) -> str:
    """A panel's text as the TUI renders it (before the panel's width crops it), unstyled."""
    w = _panels_screen(app).query_one(selector)
    if hasattr(w, "window"):            # a panel of one-line rows
        return "\n".join(t.plain for t in w.window(10_000))
    content = w.content if isinstance(w, Static) else w.render()
    console = Console(width=160, record=True, file=io.StringIO())
    console.print(content)
    return console.export_text()


def _tui_retrieval(app) -> list[str]:
    """The titles of the TUI's retrieved subgraphs ("#1 score 0.733  corr/retry ...")."""
    trees = _panels_screen(app).query("#retrieval")   # none before the first retrieval
    return [str(c.label) for tree in trees for c in tree.root.children
            if str(c.label).startswith("#")]


def assert_same(view, app, where: str, compared: dict[str, int]) -> None:
    """The widget's panels (``view``: a PanelView) show what the TUI shows."""
    w_edges, t_edges = _widget_edges(view), _tui_edges(app)
    assert w_edges == t_edges, f"{where}: edge tables differ"
    compared["edges"] += len(w_edges)
    emc_text = _tui_text(app, "#emc")
    for label, value in fields(view.emc.value, "emc").items():
        line = next((ln for ln in emc_text.splitlines() if ln.split(" ", 1)[0] == label), None)
        assert line is not None, f"{where}: the TUI shows no EMC {label!r}"
        shown = line.split(None, 1)[1].strip() if " " in line.strip() else ""
        assert _same(value, shown), f"{where}: EMC {label}: widget {value!r}, TUI {shown!r}"
        compared["emc"] += 1
    goal, *unmet = pre_text(view.goal.value, "goal").splitlines()
    tui_goal = _tui_text(app, "#goal")
    assert goal in tui_goal, f"{where}: goal progress differs"
    assert [u.removeprefix("unmet: ") for u in unmet] == [
        ln.strip().removeprefix("unmet ") for ln in tui_goal.splitlines()
        if ln.strip().startswith("unmet ")], f"{where}: unmet goals differ"
    tui_diff = [ln.strip() for ln in _tui_text(app, "#diff").splitlines()]
    shown_diff = pre_text(view.diff.value, "diff")
    for line in [] if shown_diff == "no change" else shown_diff.splitlines():  # (placeholder)
        assert line in tui_diff, f"{where}: world-state change {line!r} not in the TUI"
        compared["diff"] += 1
    w_retrieved = [f"{r['rank']} score {r['score']}  {r['recovery']}"
                   for r in table_rows(view.retrieval.value, "retrieval")]
    t_retrieved = _tui_retrieval(app)
    assert len(w_retrieved) == len(t_retrieved) and all(
        t.startswith(w) for w, t in zip(w_retrieved, t_retrieved, strict=True)), \
        f"{where}: retrieved subgraphs differ: {w_retrieved} vs {t_retrieved}"
    compared["retrieved"] += len(w_retrieved)


def test_replayer_widget_and_tui_replay_agree_at_every_step(tmp_path):
    path = tmp_path / EXAMPLE.name
    shutil.copy(EXAMPLE, path)
    rp = ReplayWidget(path)
    n = len(rp.events)
    compared = {"edges": 0, "emc": 0, "diff": 0, "retrieved": 0}

    async def go():
        app = replay_app(path)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            for k in range(n):
                rp.slider.value = k
                assert_same(rp.panels, app, f"step {k}", compared)
                await pilot.press("right")
                await settle(pilot)

    asyncio.run(go())
    from hecg.cli.formatting import handler_gap
    from hecg.records.session import read_session
    from hecg.research.replay import step_events

    # nine rows a step, and a tenth where the edge taken carries out another handler
    gaps = sum(handler_gap(ev) is not None and ev.kind == "action"
               for ev in step_events(read_session(path)))
    assert gaps > 0
    assert n == 18 and compared["edges"] > 3 * n and compared["emc"] == 9 * n + gaps
    assert compared["diff"] > n


def test_stepper_widget_and_tui_live_agree_step_by_step(tmp_path):
    """The same live episode (faults, CCGR retrieval) stepped in both, up to its L4."""
    cfg = dict(seed=1, fault_rate=0.3, hardware_rate=0.15, retrieval="ccgr",
               experience=str(EXPERIENCE))
    st = Stepper.for_task("27_2", session_dir=tmp_path / "widget", **cfg)
    compared = {"edges": 0, "emc": 0, "diff": 0, "retrieved": 0}

    async def go():
        app = live_app(tmp_path / "tui", task_id="27_2", **cfg)
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            k = 0
            while st.executor.state == "RUNNING" and app.driver.ex.state == "RUNNING":
                st.step_button.click()
                await pilot.press("s")
                await settle(pilot)
                assert_same(st.panels, app, f"live step {k}", compared)
                k += 1
            assert st.executor.state == app.driver.ex.state == "AWAITING_HUMAN"
            return k

    steps = asyncio.run(go())
    assert steps > 5 and compared["retrieved"] > 0 and compared["edges"] > 3 * steps
