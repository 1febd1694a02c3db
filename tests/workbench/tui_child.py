"""A workbench run in its own process, driven by Pilot, for the SIGKILL test.

``python tui_child.py SESSION_DIR`` opens a live session (27_2 with faults, a slowed
environment so that the run is still going when the test kills it), presses ``r`` and
prints ``STEP <index>`` once each step is on disk. It never exits on its own.
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig
from workbench.driver import LiveDriver
from workbench.tui.app import HecgApp


class Slow:
    def __init__(self, env):
        self._env = env

    def execute(self, action):
        time.sleep(0.15)
        return self._env.execute(action)

    def __getattr__(self, name):
        return getattr(self._env, name)


class Announce:
    """Runs after the session recorder: the step it announces is fsynced already."""

    def on_step(self, ev, executor):
        print(f"STEP {ev.index}", flush=True)


async def main(folder: Path) -> None:
    d = LiveDriver.start(EpisodeConfig("27_2", seed=1, fault_rate=0.3), folder)
    d.ex.env = Slow(d.ex.env)
    d.ex.observers.append(Announce())
    print(f"SESSION {d.session_path}", flush=True)
    app = HecgApp(driver=d)
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.press("r")
        while True:
            await pilot.pause(0.1)


if __name__ == "__main__":
    asyncio.run(main(Path(sys.argv[1])))
