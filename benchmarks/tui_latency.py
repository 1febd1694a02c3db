"""Startup time and key-to-repaint latency of ``hecg-tui``, against a bare Textual app.

Both apps run headless at 120x40 in the same process, interleaved:

- *startup*: from constructing the app to its first frame painted (for hecg-tui the live
  screen with every panel filled; the episode itself is set up before the clock starts,
  and timed apart as *episode setup*);
- *key to repaint*: from the terminal driver handing the app the key ``s`` (one executor step, no LLM: gold plan with faults)
  to the screen having refreshed with the new frame; the bare app's key bumps a counter in
  a Static. The executor's own time per step is printed beside it.

Figures are medians (and 90th percentiles) over every step of ``--episodes`` episodes; the
process's CPU time per key to repaint is printed beside the wall time, with the load average,
because on a shared machine the wall time also holds the wait for a free core. The wait
for a repaint sleeps on an event the repaint sets (:func:`paint_signal`), so that the
benchmark's own waiting costs no CPU on either side.
Acceptance: a step's repaint under 50 ms median; startup and CPU per key to repaint at most
2.5 times the bare app's (the last line).

The live screen carries every panel, the error timeline included; ``--drawn`` steps with
the plan graph drawn as a graph (key ``d``) instead of listed.

Run: ``python benchmarks/tui_latency.py [--episodes 8] [--task 27_2] [--fault-rate 0.3]
[--drawn]``.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import time

from common import run  # beside this script
from textual import events
from textual.app import App
from textual.binding import Binding
from textual.widgets import Footer, Static

from hecg.episodes.episode import EpisodeConfig
from workbench.driver import LiveDriver
from workbench.tui.app import HecgApp
from workbench.tui.screens.live import LiveScreen

SIZE = (120, 40)


class Bare(App):
    """The baseline: one Static and a key that changes it."""

    BINDINGS = [Binding("s", "bump", "bump")]

    def __init__(self):
        super().__init__()
        self.painted = 0

    def compose(self):
        yield Static("0", id="n")
        yield Footer()

    def action_bump(self) -> None:
        self.painted += 1
        self.query_one("#n", Static).update(str(self.painted))


async def _refreshed(node) -> None:
    done = asyncio.Event()
    node.call_after_refresh(done.set)
    await done.wait()


def send_key(app, key: str) -> None:
    """Hand a key to the app as its terminal driver does (no test waits around it)."""
    ev = events.Key(key, key)
    ev.set_sender(app)
    app._driver.send_message(ev)


CPU: dict[str, list[float]] = {"bare": [], "tui": []}


def paint_signal(obj, method: str) -> asyncio.Event:
    """An event set each time ``obj.method`` has run (the app's repaint of a step).

    The wait for the repaint sleeps on it: a loop polling a counter would burn a core in the
    benchmark itself while the step runs in its worker thread, and hold the interpreter's
    lock against that thread, which the CPU figure would then count as the app's.
    """
    painted = asyncio.Event()
    inner = getattr(obj, method)

    def signalled(*args, **kwargs):
        out = inner(*args, **kwargs)
        painted.set()
        return out

    setattr(obj, method, signalled)
    return painted


async def key_to_repaint(pilot, painted: asyncio.Event, side: str = "tui") -> float:
    """Wall time from the key to the repainted screen; the process's CPU time for it is
    kept in :data:`CPU` (on a loaded machine the wall time also holds waiting for a core)."""
    painted.clear()
    c0, t0 = time.process_time(), time.perf_counter()
    send_key(pilot.app, "s")
    await painted.wait()
    await _refreshed(pilot.app.screen)
    t1 = time.perf_counter()
    CPU[side].append(time.process_time() - c0)
    return t1 - t0


async def bare_run(steps: int) -> tuple[float, list[float]]:
    t0 = time.perf_counter()
    app = Bare()
    lat = []
    async with app.run_test(size=SIZE) as pilot:
        await _refreshed(app.screen)
        startup = time.perf_counter() - t0
        painted = paint_signal(app, "action_bump")
        for _ in range(steps):
            lat.append(await key_to_repaint(pilot, painted, "bare"))
    return startup, lat


async def tui_run(task: str, seed: int, fault_rate: float, drawn: bool = False):
    t_setup = time.perf_counter()
    driver = LiveDriver.start(EpisodeConfig(task, seed=seed, fault_rate=fault_rate), record=False)
    setup = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    app = HecgApp(driver=driver)
    lat, exec_s = [], []
    async with app.run_test(size=SIZE) as pilot:
        while not isinstance(app.screen, LiveScreen) or app.screen.painted == 0:
            await asyncio.sleep(0)
        await _refreshed(app.screen)
        startup = time.perf_counter() - t0
        screen = app.screen
        if drawn:           # the plan graph drawn as a graph (key d) for every step
            await pilot.press("d")
            await _refreshed(screen)
        painted = paint_signal(screen, "paint")
        while not driver.done and driver.state != "AWAITING_HUMAN":
            lat.append(await key_to_repaint(pilot, painted))
            exec_s.append(driver.ex.events[-1].wall_s)
    return setup, startup, lat, exec_s


def ms(xs: list[float]) -> str:
    xs = sorted(xs)
    p90 = xs[min(len(xs) - 1, int(0.9 * len(xs)))]
    return f"median {1000 * statistics.median(xs):7.2f} ms   p90 {1000 * p90:7.2f} ms   (n={len(xs)})"


async def main(args) -> None:
    load0 = os.getloadavg()[0]
    setups, t_start, t_lat, t_exec, b_start, b_lat = [], [], [], [], [], []
    for i in range(args.episodes):
        setup, startup, lat, ex = await tui_run(args.task, i + 1, args.fault_rate, args.drawn)
        bs, bl = await bare_run(max(1, len(lat)))
        setups.append(setup)
        t_start.append(startup)
        b_start.append(bs)
        t_lat += lat
        t_exec += ex
        b_lat += bl
    print(f"hecg-tui latency, task {args.task}, fault rate {args.fault_rate}, seeds "
          f"1-{args.episodes} (an episode each), terminal {SIZE[0]}x{SIZE[1]} (headless)"
          + (", plan graph drawn (d)" if args.drawn else ""))
    print(f"  episode setup (before the app)  {ms(setups)}")
    print(f"  startup   bare Textual app      {ms(b_start)}")
    print(f"  startup   hecg-tui              {ms(t_start)}")
    print(f"  key to repaint  bare            {ms(b_lat)}")
    print(f"  key to repaint  hecg-tui step   {ms(t_lat)}")
    print(f"  executor step alone             {ms(t_exec)}")
    print(f"  CPU per key to repaint  bare    {ms(CPU['bare'])}")
    print(f"  CPU per key to repaint  hecg-tui {ms(CPU['tui'])}")
    print(f"  load average (1 min) before / after: {load0:.2f} / {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} CPUs")
    r = statistics.median(t_lat) / statistics.median(b_lat)
    print(f"  ratio hecg-tui / bare (median key to repaint): {r:.2f}")
    verdict = "PASS" if statistics.median(t_lat) < 0.050 else "FAIL"
    print(f"  acceptance (< 50 ms median key to repaint): {verdict}")
    rs = statistics.median(t_start) / statistics.median(b_start)
    rc = statistics.median(CPU["tui"]) / statistics.median(CPU["bare"])
    print(f"  ratio hecg-tui / bare, medians: startup {rs:.2f}, CPU per key to repaint {rc:.2f} "
          f"(goal: at most 2.5 each): {'PASS' if max(rs, rc) <= 2.5 else 'FAIL'}")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="27_2")
    p.add_argument("--fault-rate", type=float, default=0.3)
    p.add_argument("--episodes", type=int, default=8, help="episodes (and startups) per app")
    p.add_argument("--drawn", action="store_true", help="step with the plan graph drawn as a "
                   "graph (key d) instead of listed")
    args = p.parse_args()
    run(lambda: asyncio.run(main(args)))
