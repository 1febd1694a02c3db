"""``--world`` in the front ends: ``hecg-tui --world``, ``Stepper.for_task(world=...)``, the
world's name beside the task (only when it is not ``ideal``), replay and diff of a session
recorded in another world, and a bad profile as one line before the app starts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hecg.envs.world import IDEAL, resolve_world
from hecg.episodes.episode import EpisodeConfig
from hecg.records.session import read_session
from tests.workbench.tui_helpers import (
    SIZE,
    live_app,
    recorded,
    replay_app,
    run,
    settle,
    widget_text,
)
from tests.workbench.widget_html import fields
from workbench.driver import LiveDriver, ReplayDriver, world_label
from workbench.notebook import Stepper
from workbench.tui.app import build_parser, config_from_args, diff_app, main, make_app

REPO = Path(__file__).resolve().parents[2]
TUI = Path(sys.executable).with_name("hecg-tui")     # the script beside this Python

CUSTOM = """[world]
name = "sticky"

[lasting]
stuck = 0.5
"""


def test_the_parser_threads_world_into_the_episode_config(tmp_path):
    args = build_parser().parse_args(["--task", "27_2", "--world", "realistic"])
    cfg = config_from_args(args, "27_2")
    assert cfg.world == resolve_world("realistic") and cfg.world.name == "realistic"
    assert config_from_args(build_parser().parse_args([]), "27_2").world is IDEAL
    f = tmp_path / "sticky.toml"
    f.write_text(CUSTOM)
    cfg = config_from_args(build_parser().parse_args(["--world", str(f)]), "27_2")
    assert cfg.world.name == "sticky" and cfg.world.lasting.stuck == 0.5


def test_make_app_runs_the_live_episode_in_the_world_given(tmp_path):
    app = make_app(["--task", "27_2", "--world", "realistic", "--sessions", str(tmp_path)])
    assert app.driver.episode.cfg.world.name == "realistic"
    assert app.driver.world == "realistic"
    header = read_session(app.driver.session_path).header
    assert header["world"]["world"]["name"] == "realistic"
    app.driver.close("interrupted")


def test_picker_start_uses_the_world(tmp_path):
    app = make_app(["--world", "realistic", "--no-session"])
    assert app.driver is None and app.start is not None
    d = app.start("27_2")
    assert d.world == "realistic" and d.episode.cfg.world == resolve_world("realistic")
    d.close("interrupted")


def test_live_sub_title_names_the_world_only_when_not_ideal(tmp_path):
    for world, shown in (("realistic", True), ("ideal", False)):
        app = live_app(None, task_id="27_2", world=world)

        async def go(app=app, shown=shown):
            async with app.run_test(size=SIZE) as pilot:
                await settle(pilot)
                title = app.screen.sub_title
                assert title.startswith("27_2 ")
                assert ("world realistic" in title) is shown
                assert "world" not in title or shown

        run(go())


def test_replay_and_diff_show_the_recorded_world(tmp_path):
    # seed 7: under the realistic world's faults, L1 retries and an L4 escalation
    real = recorded(tmp_path, task_id="27_2", seed=7, world="realistic")
    ideal = recorded(tmp_path, task_id="27_2", seed=7)
    assert ReplayDriver(real).world == "realistic" and ReplayDriver(ideal).world is None
    assert ReplayDriver(real).problem is None      # re-executed to the end, every hash matching
    app = replay_app(real)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            assert app.screen.sub_title.endswith("|  world realistic")
            await pilot.press("right")
            await settle(pilot)

    run(go())
    app = replay_app(ideal)

    async def go_ideal():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            assert "world" not in app.screen.sub_title

    run(go_ideal())
    app = diff_app(real, ideal)

    async def go_diff():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            a = widget_text(app.screen.query_one("#title-a"))
            b = widget_text(app.screen.query_one("#title-b"))
            assert "world realistic" in a and "world" not in b

    run(go_diff())


def test_replay_from_the_command_line_shows_the_world(tmp_path):
    real = recorded(tmp_path, task_id="27_2", seed=7, world="realistic")
    app = make_app(["replay", str(real)])
    assert app.replay.world == "realistic" and app.replay.problem is None

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            assert app.screen.sub_title.endswith(f"replay {real.name}  |  27_2 Wash clothes"
                                                 f"  |  world realistic")

    run(go())


@pytest.mark.parametrize("world, expected", [
    ({"lasting": {"stuck": 7}}, "world: key 'lasting.stuck' must be a probability in [0, 1], "
                                "got 7"),
    ("sideways", "world: must be a table of sections"),
])
def test_a_corrupt_world_in_a_session_header_is_one_line(tmp_path, capsys, world, expected):
    import json

    real = recorded(tmp_path, task_id="27_2", seed=7, world="realistic")
    lines = real.read_text().splitlines()
    header = json.loads(lines[0])
    header["world"] = world if isinstance(world, str) else {**header["world"], **world}
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join([json.dumps(header), *lines[1:]]) + "\n")
    assert main(["replay", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err == f"hecg-tui: error: {bad}: line 1: {expected}\n"


def test_the_notebook_replay_widget_shows_the_recorded_world(tmp_path):
    from workbench.notebook import ReplayWidget

    real = recorded(tmp_path, task_id="27_2", seed=7, world="realistic")
    ideal = recorded(tmp_path, task_id="27_2", seed=7)
    shown = fields(ReplayWidget(real).header.value, "session")
    assert shown["world"] == "realistic" and shown["replay"] == "checked"
    assert "world" not in fields(ReplayWidget(ideal).header.value, "session")


def test_the_header_on_screen_names_the_world(tmp_path):
    app = live_app(None, task_id="27_2", world="realistic")

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            svg = app.export_screenshot().replace("&#160;", " ")
            assert "world realistic" in svg

    run(go())


def test_a_hostile_world_name_is_shown_as_plain_text():
    from hecg.envs.world import WorldProfile

    name = "[b]bold[/b] \x1b[2J\nx"
    world = WorldProfile.from_json({"world": {"name": name}, "lasting": {"stuck": 0.1}})
    app = live_app(None, task_id="27_2", world=world)

    async def go():
        async with app.run_test(size=SIZE) as pilot:
            await settle(pilot)
            assert "world [b]bold[/b] \\x1b[2J\\nx  |" in app.screen.sub_title
            svg = app.export_screenshot().replace("&#160;", " ")
            assert "world [b]bold[/b] \\x1b[2J\\nx" in svg and "\x1b" not in svg

    run(go())
    st = Stepper.for_task("27_2", record=False, world=world)
    assert fields(st.status.value, "status")["world"] == "[b]bold[/b] \\x1b[2J\\nx"


def test_stepper_for_task_takes_a_world_and_shows_it(tmp_path):
    st = Stepper.for_task("27_2", session_dir=tmp_path, world="realistic", seed=3)
    assert st.episode.cfg.world.name == "realistic"
    assert fields(st.status.value, "status")["world"] == "realistic"
    st.run(background=False)
    assert st.result is not None and st.result.world == "realistic"
    assert read_session(st.session_path).header["world"]["world"]["name"] == "realistic"
    plain = Stepper.for_task("27_2", record=False)
    assert "world" not in fields(plain.status.value, "status")
    f = tmp_path / "sticky.toml"
    f.write_text(CUSTOM)
    assert Stepper.for_task("27_2", record=False, world=f).driver.world == "sticky"
    assert Stepper.for_task("27_2", record=False,
                            world=resolve_world("realistic")).driver.world == "realistic"


def test_stepper_bad_world_is_one_config_error(tmp_path):
    from hecg.exceptions import ConfigError

    f = tmp_path / "bad.toml"
    f.write_text("[lasting]\nstukc = 0.1\n")
    with pytest.raises(ConfigError, match=r"bad.toml: unknown key 'lasting.stukc' \(did you "
                                          r"mean 'lasting.stuck'\?\)"):
        Stepper.for_task("27_2", record=False, world=str(f))
    with pytest.raises(ConfigError, match="unknown world 'nowhere'"):
        Stepper.for_task("27_2", record=False, world="nowhere")


def test_world_label():
    assert world_label(IDEAL) is None and world_label(None) is None
    assert world_label(resolve_world("realistic")) == "realistic"
    # a hostile header: not a table, a name that is not a string
    assert world_label({"world": {"name": 3}}) == "custom"
    assert world_label({"world": "x"}) == "custom"
    assert world_label(["x"]) == "custom"
    d = LiveDriver.start(EpisodeConfig("27_2"), record=False)
    assert d.world is None


@pytest.mark.parametrize("body, expected", [
    ("[lasting\n", "not valid TOML"),
    ("[lasting]\nstukc = 0.1\n", "unknown key 'lasting.stukc' (did you mean 'lasting.stuck'?)"),
    ("[faults]\ngrasp_slip = 2\n", "key 'faults.grasp_slip' must be a probability in [0, 1]"),
])
def test_bad_profile_is_one_line_before_the_app_starts(tmp_path, capsys, body, expected):
    f = tmp_path / "bad.toml"
    f.write_text(body)
    assert main(["--world", str(f), "--no-session"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hecg-tui: error: world profile ")
    assert str(f) in err and expected in err
    assert main(["--task", "27_2", "--world", str(f), "--no-session"]) == 2
    assert expected in capsys.readouterr().err


def test_bad_profile_through_the_real_command(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[budget]\nslack = \"two\"\n")
    p = subprocess.run([str(TUI), "--world", str(f), "--no-session"], capture_output=True,
                       text=True, timeout=120, stdin=subprocess.DEVNULL, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert p.stderr == (f"hecg-tui: error: world profile {f}: key 'budget.slack' must be a "
                        f"number at least 0, got 'two'\n")
    assert "Traceback" not in p.stderr and p.stdout == ""
