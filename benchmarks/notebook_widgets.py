"""What the notebook Stepper adds to a step: drawing every panel after each decision.

For each episode (task 27_2, faults, CCGR retrieval over the example experience, seeds
``--seeds``) the same episode is stepped to its end twice, interleaved, ``--repeats`` times:
with the bare executor (``Executor.step``) and through the widget (``Stepper.step``: the
step, then the edge table, EMC, goals, world-state change, event log and, when something new
was retrieved, the networkx picture redrawn, then the research panels: the error timeline and the plan
graph drawn), and with *run* (panels drawn after every step, the pictures once the run
stops); each widget side twice, with the research panels and without them
(``research=False``, the widgets' figure before the panels), interleaved. Escalations are
answered *retry* on every side. Printed: the median time per step of each, the ratios to
the bare executor and of the research panels on to off (medians over episodes of the
per-episode median ratio), and the median time to draw the retrieval picture.

Run: ``python benchmarks/notebook_widgets.py [--seeds 1-5] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from common import run  # beside this script

from hecg.cli.main import seed_list
from hecg.core.events import HumanAnswer
from hecg.episodes.episode import EpisodeConfig, start_episode
from workbench.notebook import Stepper
from workbench.notebook.retrieval_plot import retrieval_png

EXPERIENCE = Path(__file__).resolve().parents[1] / "sessions" / "examples" / "experience.json"


def config(seed: int) -> EpisodeConfig:
    return EpisodeConfig("27_2", seed=seed, fault_rate=0.3, hardware_rate=0.05,
                         retrieval="ccgr", experience=str(EXPERIENCE))


def bare(seed: int) -> tuple[float, int]:
    ex = start_episode(config(seed), record=False, auto_human=False).executor
    t0 = time.perf_counter()
    while not ex.done:
        if ex.state == "AWAITING_HUMAN":
            ex.resume(HumanAnswer("retry"))
        else:
            ex.step()
    return time.perf_counter() - t0, len(ex.events)


def widget(seed: int, run: bool = False, research: bool = True) -> tuple[float, int, list]:
    """The episode driven from the Stepper: its step button, or its run (``run=True``);
    ``research``: with the research panels."""
    ep = start_episode(config(seed), record=False, auto_human=False)
    st = Stepper(ep.executor, episode=ep, research=research)
    t0 = time.perf_counter()
    while not st.executor.done:
        if st.form.is_open:
            st.form.answer_button.click()
        elif run:
            st.run(background=False)
        else:
            st.step_button.click()
    dt = time.perf_counter() - t0
    retrieved = [e.retrieved for e in st.executor.events if e.retrieved]
    return dt, len(st.executor.events), retrieved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=seed_list, default=seed_list("1-5"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    bare(1), widget(1), widget(1, research=False)      # scene cache and imports warm
    sides = {"click": (False, True), "click, no research": (False, False),
             "run": (True, True), "run, no research": (True, False)}
    per: dict[str, list[float]] = {"bare": [], **{k: [] for k in sides}}
    ratios: dict[str, list[float]] = {k: [] for k in sides}
    on_off: dict[str, list[float]] = {"click": [], "run": []}
    pictures = []
    for s in args.seeds:
        runs: dict[str, list[float]] = {k: [] for k in per}
        for _ in range(args.repeats):
            tb, nb = bare(s)
            runs["bare"].append(tb / nb)
            for name, (is_run, research) in sides.items():
                t, n, got = widget(s, run=is_run, research=research)
                assert n == nb, "the widget took other decisions than the executor"
                runs[name].append(t / n)
                if name == "click":
                    retrieved = got
        for name, xs in runs.items():
            per[name].append(statistics.median(xs))
        for name in sides:
            ratios[name].append(statistics.median(
                w / b for w, b in zip(runs[name], runs["bare"], strict=True)))
        for name in on_off:
            on_off[name].append(statistics.median(
                a / b for a, b in zip(runs[name], runs[f"{name}, no research"], strict=True)))
        for r in retrieved[:3]:
            t0 = time.perf_counter()
            retrieval_png(r)
            pictures.append(time.perf_counter() - t0)
    print(f"episodes: {len(args.seeds)} seeds x {args.repeats} repeats, task 27_2, "
          f"faults 0.3, hardware 0.05, CCGR retrieval")
    print(f"{'bare executor':30s}: {1e3 * statistics.median(per['bare']):7.2f} ms per step "
          f"(median)")
    for name in sides:
        print(f"{'Stepper ' + name:30s}: {1e3 * statistics.median(per[name]):7.2f} ms per step "
              f"(median), {statistics.median(ratios[name]):6.2f} x bare")
    for name, xs in on_off.items():
        print(f"research panels on / off, {name}: {statistics.median(xs):.2f} "
              f"(median over episodes)")
    if pictures:
        print(f"retrieval picture: {1e3 * statistics.median(pictures):.1f} ms to draw "
              f"(median of {len(pictures)})")


if __name__ == "__main__":
    run(main)
