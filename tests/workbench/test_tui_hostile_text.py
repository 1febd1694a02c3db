"""The workbench shows hostile names as they are: every panel, dialog, toast and palette entry.

Node ids and object names with Rich markup, an OSC 8 hyperlink, an OSC 0 title, a C1 CSI
and ``\\[bold red]X`` (see :mod:`tests.hecg.hostile`) reach the real app through a recorded
session (replay) and a hostile plan graph (live). What the screen shows is read from
Textual's own composition of it (the lines it would send to the terminal): the text is
there literally, no control character is, and a name has one style all along (markup in it
was not read).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from textual.content import Content
from textual.geometry import Region
from textual.widgets import OptionList, Tree

from hecg.core.executor import Executor
from hecg.core.graph import PlanGraph
from hecg.episodes.episode import EpisodeConfig, make_policy, start_episode
from hecg.io.termtext import visible
from tests.hecg.cli_helpers import hecg
from tests.hecg.hostile import (
    HOSTILE,
    OBJECT,
    TASK,
    assert_no_control,
    base_graph,
    flat,
    hostile_graph,
    rewrite_session,
)
from tests.workbench.tui_helpers import ESCALATING, SIZE, press, replay_app, run, settle
from workbench.driver import LiveDriver
from workbench.tui.app import HecgApp
from workbench.tui.screens.choice import ChoiceScreen, PromptScreen
from workbench.tui.screens.escalation import EscalationScreen
from workbench.tui.text import content_markup

#: what the logged retrieval holds (the retrieval tree's labels)
RETRIEVED = [{"score": 0.9, "semantic": 0.5, "structural": 0.4, "reason": "\\[bold red]X",
              "task": OBJECT, "recovery": {"kind": "corr", "handler": "[/x]",
                                           "success_rate": 1.0, "n": 2},
              "nodes": [{"id": HOSTILE[2], "type": "action", "action": HOSTILE[3]}],
              "edges": [{"source": HOSTILE[4], "type": "causes", "target": "[/x]"}]}]
TASK_NAME = "\x1b]0;title\x07[bold red]Wash[/]"
#: the hostile names short enough for the plan graph panel, and the long one as shown
FITS = [h for h in HOSTILE if len(visible(h)) < 30]
LINK = visible(HOSTILE[2])


@pytest.fixture(scope="module")
def hostile_graph_json() -> dict:
    return hostile_graph(base_graph())


@pytest.fixture(scope="module")
def session(hostile_graph_json, tmp_path_factory) -> Path:
    """A recorded run of the hostile graph, its retrievals and task name made hostile too."""
    root = tmp_path_factory.mktemp("hostile-tui")
    (root / "g.json").write_text(json.dumps(hostile_graph_json))
    proc = hecg("run", "--task", TASK, "--graph", "g.json", "--fault-rate", "0.3", "--seed",
                "1", "--sessions", "s", "-q", cwd=root)
    assert proc.returncode == 0, proc.stderr
    (src,) = (root / "s").glob("*.jsonl")

    def edit(n, ev):
        if ev["kind"] == "action" and ev["e"] > ev["eps"]:
            ev["retrieved"] = RETRIEVED

    return rewrite_session(src, root / "hostile.jsonl", header={"task_name": TASK_NAME},
                           edit=edit)


# -- what the screen shows ------------------------------------------------------------------
def screen_lines(app) -> list[list[tuple[str, str]]]:
    """Each line of the screen as Textual composes it: ``(text, style)`` per segment."""
    strips = app.screen._compositor.render_strips()
    return [[(seg.text, str(seg.style or "")) for seg in strip] for strip in strips]


def widget_lines(widget) -> list[list[tuple[str, str]]]:
    w, h = widget.size
    return [[(seg.text, str(seg.style or "")) for seg in strip]
            for strip in widget.render_lines(Region(0, 0, w, h))]


def plain(lines) -> str:
    return "\n".join("".join(t for t, _ in ln) for ln in lines)


def styles_under(lines, needle: str) -> list[set[str]]:
    """For each line showing ``needle``: the styles of its characters there."""
    found = []
    for ln in lines:
        chars = [(c, style) for t, style in ln for c in t]
        row = "".join(c for c, _ in chars)
        at = row.find(needle)
        if at >= 0:
            found.append({style for _, style in chars[at:at + len(needle)]})
    return found


def check_shown(lines, *names: str, one_style: bool = True) -> None:
    """Every name shown literally (its controls as escapes), no control character on the
    screen, and (``one_style``) each name drawn in a single style."""
    text = plain(lines)
    assert_no_control(text)
    for name in names:
        shown = visible(name)
        assert shown in text, f"{shown!r} not on screen:\n{text}"
        if one_style:
            for styles in styles_under(lines, shown):
                assert len(styles) == 1, f"{shown!r} drawn in several styles: {styles}"


# -- replay ---------------------------------------------------------------------------------
def test_replay_panels_show_hostile_names_as_they_are(session):
    app = replay_app(session)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            d = app.screen.driver
            assert d.problem is None
            # the plan graph panel (40 columns wide: the hyperlink's id is cut at its end)
            graph = widget_lines(app.screen.query_one("#graph"))
            check_shown(graph, *FITS, LINK[:24], f"WALK {OBJECT}")
            assert LINK[:24] == "\\x1b]8;;http://x\\x07link"
            # the header: the task name from the session header
            check_shown(screen_lines(app), *FITS, TASK_NAME)
            await press(pilot, "right", "right", "right")          # the failing step 3
            edges = widget_lines(app.screen.query_one("#edges"))
            check_shown(edges, HOSTILE[3])
            log = widget_lines(app.screen.query_one("#log"))
            check_shown(log, *HOSTILE[:4], f"<{OBJECT}> (201)")
            check_shown(widget_lines(app.screen.query_one("#emc")))
            check_shown(widget_lines(app.screen.query_one("#diff")))
            check_shown(widget_lines(app.screen.query_one("#goal")))
            check_shown(screen_lines(app), HOSTILE[3])

    run(go())


def _tree_nodes(node):
    for child in node.children:
        yield child
        yield from _tree_nodes(child)


def test_retrieval_tree_labels_are_not_markup(session):
    app = replay_app(session)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "right", "right", "right")
            tree = app.screen.query_one("#retrieval", Tree)
            tree.root.expand_all()
            await settle(pilot)
            labels = {n.label.plain: n.label for n in _tree_nodes(tree.root)}
            reason = labels["reason: \\[bold red]X"]
            assert reason.spans == [] and not reason.style   # not bold red, not anything
            title = next(t for p, t in labels.items() if p.startswith("#1 score"))
            assert title.plain.endswith(f"corr/[/x] worked 1.000 of n=2  {OBJECT}")
            assert [(title.plain[s.start:s.end], str(s.style)) for s in title.spans] == [
                (OBJECT, "dim")]
            assert visible(HOSTILE[2]) + f" (action, {visible(HOSTILE[3])})" in labels
            assert f"{visible(HOSTILE[4])} -causes-> [/x]" in labels
            shown = widget_lines(tree)
            check_shown(shown, "reason: \\[bold red]X", "corr/[/x] work", LINK[:24],
                        f"{visible(HOSTILE[4])} -causes-> [/x]")   # the panel is 33 wide
            # drawn: "X" in the style of "reason", neither bold nor red
            (styles,) = styles_under(shown, "reason: \\[bold red]X")
            assert not any("bold" in s or "red" in s for s in styles)

    run(go())


def test_annotate_dialog_and_notifications_show_hostile_text(session):
    app = replay_app(session)

    async def go():
        async with app.run_test(size=SIZE, notifications=True) as pilot:
            await press(pilot, "right", "a")                        # step 1: node HOSTILE[1]
            assert isinstance(app.screen, ChoiceScreen)
            check_shown(screen_lines(app), f"({'action'} at {HOSTILE[1]})")
            await press(pilot, "escape")
            app.notify(f"error at {HOSTILE[2]} {HOSTILE[0]}", severity="error",
                       title=HOSTILE[3])
            await settle(pilot)
            check_shown(screen_lines(app), f"error at {HOSTILE[2]} {HOSTILE[0]}", HOSTILE[3])

    run(go())


def test_replay_mismatch_is_told_with_the_names_as_they_are(session, tmp_path):
    def edit(n, ev):
        if n == 2:
            ev["node"] = "\x1b]0;evil\x07[/x]"

    crafted = rewrite_session(session, tmp_path / "mismatch.jsonl", edit=edit)
    app = replay_app(crafted)

    async def go():
        async with app.run_test(size=SIZE, notifications=True) as pilot:
            await settle(pilot)
            d = app.screen.driver
            assert d.problem and "step 2" in d.problem
            shown = screen_lines(app)
            check_shown(shown, "\x1b]0;evil\x07[/x]", one_style=False)   # status and toast
            assert flat(visible(d.problem))[:60] in flat(plain(shown))

    run(go())


# -- live -----------------------------------------------------------------------------------
def hostile_live_driver(graph_json: dict, **cfg) -> LiveDriver:
    """A live episode over the hostile graph (as ``hecg run --graph`` sets it up)."""
    config = EpisodeConfig(**cfg)
    ep = start_episode(config, record=False, human=None, auto_human=False)
    env = ep.executor.env
    ep.executor = Executor(PlanGraph.from_json(graph_json), env, make_policy(config),
                           planner=ep.executor.planner)
    return LiveDriver(ep)


def test_live_breakpoint_and_escalation_show_hostile_names(hostile_graph_json):
    d = hostile_live_driver(hostile_graph_json, **ESCALATING)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE, notifications=True) as pilot:
            check_shown(screen_lines(app), *FITS, LINK[:24])        # the plan graph panel
            await press(pilot, "s", "s", "b")                       # now at HOSTILE[2]
            assert isinstance(app.screen, PromptScreen)
            check_shown(screen_lines(app), f"node {LINK[:30]}")     # the input, filled in
            await press(pilot, "enter")
            assert d.breakpoints.nodes == {LINK}
            assert d.breakpoints.hit(d.ex.events[-1], HOSTILE[2])  # the node as it is named
            check_shown(screen_lines(app), f"breakpoint on node {LINK}", one_style=False)
            await press(pilot, "r")                                 # run to the escalation
            assert isinstance(app.screen, EscalationScreen)
            check_shown(screen_lines(app), f"node {HOSTILE[3]}:", "L4 escalation",
                        one_style=False)
            sections = "\n".join(plain(widget_lines(w)) for w in app.screen.query(".esc-section"))
            assert_no_control(sections)
            assert f"{visible(HOSTILE[3])} [FIND]" in sections          # the failure history
            await press(pilot, "a")
            ol = app.screen.query_one("#esc-alternatives", OptionList)
            labels = [str(ol.get_option_at_index(i).prompt) for i in range(ol.option_count)]
            assert any(visible(HOSTILE[3]) in p for p in labels)
            check_shown(screen_lines(app), HOSTILE[3])
            await press(pilot, "escape", "x")                        # abort
            assert d.state == "FAILED"

    run(go())


def test_live_override_dialog_lists_hostile_targets(hostile_graph_json):
    d = hostile_live_driver(hostile_graph_json, task_id=TASK, seed=1, fault_rate=0.3)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await press(pilot, "s", "o")                            # after step 0 at "[/x]"
            assert isinstance(app.screen, ChoiceScreen)
            lines = screen_lines(app)
            check_shown(lines, f"out of {HOSTILE[0]}", f"-> {HOSTILE[1]}")
            await press(pilot, "escape")

    run(go())


def test_command_palette_titles_are_shown_as_they_are(hostile_graph_json):
    d = hostile_live_driver(hostile_graph_json, task_id=TASK, seed=1)
    desc = "[bold red]3D[/] \x1b]0;t\x07 [$accent]x"

    class WithView:
        def __init__(self, env):
            self._env = env

        def workbench_actions(self):
            return [("z", desc, lambda app: None)]

        def __getattr__(self, name):
            return getattr(self._env, name)

    d.ex.env = WithView(d.ex.env)
    app = HecgApp(driver=d)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause()
            shown = {Content.from_markup(c.title).plain for c in app.get_system_commands(app.screen)}
            assert visible(desc.capitalize()) in shown
            assert "Step" in shown
            check_shown(screen_lines(app), visible(desc)[:14])      # the footer (cut)

    run(go())


def test_tui_error_line_has_no_control(tmp_path, capsys):
    from workbench.tui.app import main

    assert main(["replay", str(tmp_path / "gone\x1b]0;t\x07[/x].jsonl")]) != 0
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("hecg-tui: error:")
    assert_no_control(err)
    assert "gone\\x1b]0;t\\x07[/x].jsonl" in err


# -- Textual markup -------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.text(st.characters(exclude_categories=()), max_size=30))
def test_content_markup_is_exact(s):
    content = Content.from_markup(content_markup(s))
    assert content.plain == visible(s) and not content.spans
