"""The live screen's 3D keys and the executor's steps never touch PyBullet or meshcat at once.

``v`` (3D view) and ``e`` (3D export) read PyBullet and write meshcat's ZMQ socket; a run
steps the same PyBullet client (and mirrors it into the same socket) in a worker thread.
Neither library is thread-safe. Here ``v`` and ``e`` are pressed while a run is stepping the
tabletop, under the real Textual Pilot, with every PyBullet call, every step and both keys'
actions watched by a detector of concurrent entry.
"""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from hecg.records.session import read_session
from hecg.research.replay import SessionReplayer
from robots.env import TabletopEnv
from tests.workbench.tui_helpers import wait_for
from workbench.tui.app import make_app

STEP_S = 0.25      # each step is held this long, so that the keys land during the run


class Detector:
    """Records every entry into a watched call while another thread is inside one."""

    def __init__(self):
        self._guard = threading.Lock()
        self._inside: dict[int, int] = {}
        self.overlaps: list[tuple[str, str]] = []
        self.entered: list[tuple[str, bool]] = []     # (what, whether a run was in flight)

    def watch(self, what: str, fn, busy=lambda: False, hold: float = 0.0):
        def watched(*args, **kwargs):
            me = threading.current_thread()
            with self._guard:
                others = [t for t, n in self._inside.items() if n and t != me.ident]
                if others:
                    self.overlaps.append((what, me.name))
                self._inside[me.ident] = self._inside.get(me.ident, 0) + 1
                self.entered.append((what, busy()))
            try:
                if hold:
                    time.sleep(hold)
                return fn(*args, **kwargs)
            finally:
                with self._guard:
                    self._inside[me.ident] -= 1

        return watched


class WatchedClient:
    """A PyBullet client whose every call goes through the detector."""

    def __init__(self, client, detector: Detector):
        self._client, self._detector = client, detector

    def __getattr__(self, name):
        attr = getattr(self._client, name)
        return self._detector.watch(f"pybullet.{name}", attr) if callable(attr) else attr


@pytest.mark.slow      # a real tabletop run with a live 3D view, then its replay: ~6 s
def test_3d_keys_during_a_run_are_serialised_with_the_steps(tmp_path, monkeypatch):
    det = Detector()
    app = make_app(["--env", "tabletop", "--task", "multi_object", "--seed", "1",
                    "--sessions", str(tmp_path), "--screenshots", str(tmp_path)])
    env = app.driver.ex.env
    env.scene.c = WatchedClient(env.scene.c, det)

    def running() -> bool:
        return getattr(app.screen, "busy_since", None) is not None

    env.execute = det.watch("step", env.execute, running, hold=STEP_S)
    monkeypatch.setattr(TabletopEnv, "_open_view",
                        det.watch("3D view", TabletopEnv._open_view, running))
    monkeypatch.setattr(TabletopEnv, "_export_view",
                        det.watch("3D export", TabletopEnv._export_view, running))
    ticks: list[float] = []

    async def go():
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            app.set_interval(0.05, lambda: ticks.append(time.monotonic()))
            await pilot.press("r")
            await wait_for(pilot, lambda: len(app.driver.ex.events) >= 1)
            await pilot.press("v")
            await wait_for(pilot, lambda: env.view is not None)
            await pilot.press("e")
            await wait_for(pilot, lambda: any(w == "3D export" for w, _ in det.entered))
            await app.workers.wait_for_complete()
            await pilot.pause()
            assert app.driver.done

    try:
        asyncio.run(go())
        assert env.view is not None and env.view.frames    # it mirrored the steps after v
    finally:
        env.close()
    assert not det.overlaps, f"concurrent access: {det.overlaps[:5]}"
    keys = {w: busy for w, busy in det.entered if w in ("3D view", "3D export")}
    assert keys == {"3D view": True, "3D export": True}     # both while the run went on
    gaps = [b - a for a, b in zip(ticks, ticks[1:], strict=False)]
    assert ticks and max(gaps) < 1.0, f"the UI stalled {max(gaps):.2f} s"
    assert (tmp_path / "multi_object-s1-3d.html").is_file()
    (session,) = tmp_path.glob("*.jsonl")
    s = read_session(session)
    assert s.footer is not None and len(s.steps) == len(app.driver.ex.events)
    assert sum(1 for _ in SessionReplayer.open(session).events(check=True)) == len(s.steps)
