"""Setting the workbench up for Pilot tests: real episodes, real sessions, the real app."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from workbench.driver import LiveDriver, ReplayDriver
from workbench.tui.app import HecgApp

REPO = Path(__file__).resolve().parents[2]
EXPERIENCE = REPO / "sessions" / "examples" / "experience.json"
EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
SIZE = (120, 40)

#: an episode whose step 3 fails (SensorFailure at n3)
FAILING = dict(task_id="27_2", seed=1, fault_rate=0.3)
#: an episode that escalates to a human (hardware fault at n3, step 4)
ESCALATING = dict(task_id="27_2", seed=0, hardware_rate=0.2)


def live_app(tmp_path: Path | None, **cfg) -> HecgApp:
    d = LiveDriver.start(EpisodeConfig(**cfg), tmp_path, record=tmp_path is not None)
    return HecgApp(driver=d, screenshot_dir=tmp_path or ".")


def recorded(tmp_path: Path, **cfg) -> Path:
    return Path(run_episode(EpisodeConfig(**cfg), session_dir=tmp_path).session)


def replay_app(path: Path, fork_dir: Path | None = None) -> HecgApp:
    return HecgApp(replay=ReplayDriver(path), fork_dir=fork_dir)


async def settle(pilot) -> None:
    """Wait until every worker is done and the screen has repainted."""
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


async def press(pilot, *keys: str) -> None:
    for k in keys:
        await pilot.press(k)
        await settle(pilot)


async def wait_for(pilot, cond, timeout: float = 20.0) -> None:
    t = time.monotonic()
    while not cond():
        if time.monotonic() - t > timeout:
            raise AssertionError("condition not reached")
        await pilot.pause(0.02)


def widget_text(widget) -> str:
    """The text a widget shows on screen now (its visible lines)."""
    from textual.geometry import Region

    w, h = widget.size
    return "\n".join(line.text for line in widget.render_lines(Region(0, 0, w, h)))


def run(coro) -> None:
    asyncio.run(coro)
