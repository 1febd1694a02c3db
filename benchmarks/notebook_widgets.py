"""What the notebook Stepper adds to a step: drawing every panel after each decision.

For each episode (task 27_2, faults, CCGR retrieval over the example experience, seeds
``--seeds``) the same episode is stepped to its end twice, interleaved, ``--repeats`` times:
with the bare executor (``Executor.step``) and through the widget (``Stepper.step``: the
step, then the edge table, EMC, goals, world-state change, event log and, when something new
was retrieved, the networkx picture redrawn), and with *run* (panels drawn after every
step, the picture once the run stops). Escalations are answered *retry* on every side.
Printed: the median time per step of each, the ratios to the bare executor (median over
episodes of the per-episode median ratio), and the median time to draw the retrieval
picture.

Run: ``python benchmarks/notebook_widgets.py [--seeds 1-5] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from common import run  # beside this script

from hecg.cli import seed_list
from hecg.episodes import EpisodeConfig, start_episode
from hecg.events import HumanAnswer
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


def widget(seed: int, run: bool = False) -> tuple[float, int, list]:
    """The episode driven from the Stepper: its step button, or its run (``run=True``)."""
    ep = start_episode(config(seed), record=False, auto_human=False)
    st = Stepper(ep.executor, episode=ep)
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
    bare(1), widget(1)                     # scene cache and imports warm
    per_bare, per_widget, per_run, ratios, run_ratios, pictures = [], [], [], [], [], []
    for s in args.seeds:
        b_runs, w_runs, r_runs = [], [], []
        for _ in range(args.repeats):
            tb, nb = bare(s)
            tw, nw, retrieved = widget(s)
            tr, nr, _ = widget(s, run=True)
            assert nb == nw == nr, "the widget took other decisions than the executor"
            b_runs.append(tb / nb)
            w_runs.append(tw / nw)
            r_runs.append(tr / nr)
        per_bare.append(statistics.median(b_runs))
        per_widget.append(statistics.median(w_runs))
        per_run.append(statistics.median(r_runs))
        ratios.append(statistics.median(w / b for w, b in zip(w_runs, b_runs, strict=True)))
        run_ratios.append(statistics.median(r / b for r, b in zip(r_runs, b_runs, strict=True)))
        for r in retrieved[:3]:
            t0 = time.perf_counter()
            retrieval_png(r)
            pictures.append(time.perf_counter() - t0)
    print(f"episodes: {len(ratios)} seeds x {args.repeats} repeats, task 27_2, faults 0.3, "
          f"hardware 0.05, CCGR retrieval")
    print(f"bare executor : {1e3 * statistics.median(per_bare):7.2f} ms per step (median)")
    print(f"Stepper widget: {1e3 * statistics.median(per_widget):7.2f} ms per step (median)")
    print(f"Stepper run   : {1e3 * statistics.median(per_run):7.2f} ms per step (median)")
    print(f"ratio step-click / bare: {statistics.median(ratios):.2f}, run / bare: "
          f"{statistics.median(run_ratios):.2f} (medians over episodes)")
    if pictures:
        print(f"retrieval picture: {1e3 * statistics.median(pictures):.1f} ms to draw "
              f"(median of {len(pictures)})")


if __name__ == "__main__":
    run(main)
