"""The README's pictures of the workbench views: SVG screenshots (``App.save_screenshot``)
of headless ``hecg-tui`` sessions at 120x40.

Run from the repository folder: ``.venv/bin/python docs/img/make_tui_pictures.py``.
"""

from __future__ import annotations

import asyncio
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from hecg.episodes.episode import EpisodeConfig, run_episode  # noqa: E402
from workbench.driver import LiveDriver, ReplayDriver  # noqa: E402
from workbench.tui.app import HecgApp, diff_app  # noqa: E402

OUT = REPO / "docs" / "img"
EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
SIZE = (120, 40)


async def shoot(app: HecgApp, keys: list[str], name: str) -> None:
    async with app.run_test(size=SIZE) as pilot:
        await pilot.pause()
        for k in keys:
            await pilot.press(k)
            await app.workers.wait_for_complete()
            await pilot.pause()
        app.save_screenshot(name, str(OUT))
    print(OUT / name)


def recorded(folder: Path, name: str, **cfg) -> Path:
    path = Path(run_episode(EpisodeConfig(**cfg), session_dir=folder / name).session)
    return path.rename(folder / f"{name}.jsonl")


async def main() -> None:
    tmp = Path(tempfile.mkdtemp())
    # replay: jumped to the second failure (] twice), the error timeline under it
    await shoot(HecgApp(replay=ReplayDriver(EXAMPLE)), ["1", "]"],
                "tui-replay-jumps.svg")
    # the plan graph drawn as a graph (d), after the recovered failure at n4
    await shoot(HecgApp(replay=ReplayDriver(EXAMPLE)), ["d", *["right"] * 5],
                "tui-graph-drawn.svg")
    # hecg-tui diff: full against no_transition, one task and seed, at the divergence
    cfg = dict(task_id="27_2", seed=1, fault_rate=0.3)
    a = recorded(tmp, "full", variant="full", **cfg)
    b = recorded(tmp, "no_transition", variant="no_transition", **cfg)
    await shoot(diff_app(a, b), ["x"], "tui-diff.svg")
    # hecg-tui without arguments: the recent sessions beside the task picker
    sessions = tmp / "sessions"
    sessions.mkdir()
    shutil.copy(EXAMPLE, sessions / EXAMPLE.name)
    shutil.copy(a, sessions / a.name)
    shutil.copy(b, sessions / b.name)
    start = lambda t: LiveDriver.start(EpisodeConfig(t), record=False)  # noqa: E731
    await shoot(HecgApp(start=start, sessions=sessions), ["ctrl+r"], "tui-recent-sessions.svg")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    asyncio.run(main())
