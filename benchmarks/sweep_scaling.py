"""Sweep throughput: episodes per second on 1 and 2 local workers and on Ray with 2 CPUs.

The same sweep (gold plans with faults, rows streamed to a results file as ``hecg bench
--results`` does, no session files) runs through each runner ``--repeats`` times,
interleaved (1 worker, 2 workers, Ray, 1 worker, ...) so that load from elsewhere on the
machine falls on all of them alike. A figure is the median over repeats; the ratios are
against the median of 1 local worker, measured in the same run. The Ray head (a local one,
``num_cpus=2``, bound to 127.0.0.1) is started once before the timings; its start-up time is
printed apart. Every runner's rows are checked to be the 1-worker rows, episode by episode.
One untimed warm-up pass over a quarter of the sweep comes first. Every timed run starts
with this process's scene and dataset caches empty, as a fresh ``hecg bench`` does, so the
pool's workers load the scenes they need themselves; Ray's workers stay up between sweeps
and keep theirs, as on a cluster.

A control runs in every repeat too: a pure-Python loop on 1 process and on a fork pool of
2, the scaling the machine gives perfectly parallel work at that moment; the sweep's ratio
is printed against it.

CPU seconds per episode (this process and its pool workers) are printed beside the rates:
on a machine busy with other work the wall-clock ratio shows the contention, while the CPU
ratio shows what the pool itself costs (forking, messages, writing rows).

Run: ``python benchmarks/sweep_scaling.py [--limit N] [--seeds 0-4] [--repeats 5] [--no-ray]``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import tempfile
import time
from pathlib import Path

from common import run  # beside this script

from hecg.cli.main import seed_list
from hecg.envs import virtualhome, virtualhome_data
from hecg.records.results import comparable
from hecg.research.bench import check_tasks, episode_configs, parse_variants, read_task_file
from hecg.research.pool import LocalPool, RayRunner
from hecg.research.sweep import run_sweep

HERE = Path(__file__).resolve().parent


def cold() -> None:
    """Forget the scenes and dataset files this process has cached, as a fresh ``hecg
    bench`` starts (forked pool workers would otherwise inherit them warm)."""
    for module in (virtualhome, virtualhome_data):
        for v in vars(module).values():
            if callable(getattr(v, "cache_clear", None)):
                v.cache_clear()


def timed(configs, runner, folder: Path, name: str) -> tuple[float, float, list[dict]]:
    """Wall seconds, CPU seconds of this process and its (pool) children, and the rows."""
    results = folder / f"{name}-{time.monotonic_ns()}.jsonl"
    cold()
    c0, t0 = os.times(), time.perf_counter()
    rows = run_sweep(configs, runner, results=results)
    wall, c1 = time.perf_counter() - t0, os.times()
    cpu = sum(getattr(c1, f) - getattr(c0, f)
              for f in ("user", "system", "children_user", "children_system"))
    results.unlink()
    return wall, cpu, rows


def _spin(n: int) -> int:
    s = 0
    for i in range(n):
        s += i * i % 7
    return s


def control(processes: int, pieces: int = 24, size: int = 1_000_000) -> float:
    """Wall seconds of a pure-Python loop cut into ``pieces``, on this process or a fork
    pool: what the machine gives to perfectly parallel work at the moment."""
    t0 = time.perf_counter()
    if processes == 1:
        for _ in range(pieces):
            _spin(size)
    else:
        with multiprocessing.get_context("fork").Pool(processes) as pool:
            list(pool.imap_unordered(_spin, [size] * pieces))
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", type=Path, default=HERE / "dev_tasks.txt")
    ap.add_argument("--limit", type=int, default=None, help="use only the first N tasks")
    ap.add_argument("--variants", default="flat,no_value,full")
    ap.add_argument("--seeds", type=seed_list, default=seed_list("0-3"))
    ap.add_argument("--fault-rate", type=float, default=0.3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-ray", action="store_true", help="time the local pool only")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)

    tasks = check_tasks(read_task_file(args.tasks))[: args.limit]
    configs = episode_configs(tasks, parse_variants(args.variants), args.seeds,
                              [args.fault_rate])
    n = len(configs)
    runners: dict[str, object] = {"local, 1 worker": LocalPool(1),
                                  "local, 2 workers": LocalPool(2)}
    ray_start = None
    if not args.no_ray:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        ray_runner = RayRunner("auto", num_cpus=2)
        t0 = time.perf_counter()
        ray = ray_runner.connect()
        ray_start = time.perf_counter() - t0
        if ray.cluster_resources().get("CPU") != 2:
            print(f"note: the Ray cluster found has {ray.cluster_resources().get('CPU')} CPUs")
        runners["ray, 2 CPUs"] = ray_runner
    print(f"sweep: {len(tasks)} tasks x {args.variants} x {len(args.seeds)} seeds, fault rate "
          f"{args.fault_rate}: {n} episodes; {args.repeats} repeats; "
          f"load average {os.getloadavg()[0]:.1f} at start")
    if ray_start is not None:
        print(f"Ray head start-up (not in the figures): {ray_start:.1f} s")
    walls: dict[str, list[float]] = {k: [] for k in runners}
    cpus: dict[str, list[float]] = {k: [] for k in runners}
    controls: list[float] = []
    reference = None
    with tempfile.TemporaryDirectory(prefix="sweep-scaling-") as tmp:
        # warm-up, untimed: this process's scene caches (which forked workers inherit) and
        # Ray's worker processes (which stay up between sweeps)
        for runner in runners.values():
            timed(configs[: max(len(configs) // 4, 1)], runner, Path(tmp), "warm")
        for rep in range(args.repeats):
            for name, runner in runners.items():
                wall, cpu, rows = timed(configs, runner, Path(tmp), name.split(",")[0])
                walls[name].append(wall)
                cpus[name].append(cpu)
                got = [comparable(r) for r in rows]
                if reference is None:
                    reference = got
                elif got != reference:
                    print(f"ERROR: {name} gave other rows than 1 worker (repeat {rep + 1})")
                    return 1
                print(f"  repeat {rep + 1}: {name:<17} {wall:6.2f} s  {n / wall:7.1f} ep/s",
                      flush=True)
            one_proc, two_procs = control(1), control(2)
            controls.append(one_proc / two_procs)
            print(f"  repeat {rep + 1}: control loop, 2 processes vs 1: {controls[-1]:.2f}x",
                  flush=True)
    for runner in runners.values():
        runner.close()
    base = statistics.median(n / w for w in walls["local, 1 worker"])
    print(f"\n{'runner':<18} {'episodes/s':>11} {'(min..max)':>17} {'vs 1 worker':>12} "
          f"{'CPU ms/episode':>15}")
    figures = {}
    for name, ws in walls.items():
        rates = [n / w for w in ws]
        med = statistics.median(rates)
        # Ray's workers are not children of this process: their CPU time is not seen here
        cpu_ms = None if name.startswith("ray") else 1000 * statistics.median(cpus[name]) / n
        figures[name] = {"episodes_per_s": med, "min": min(rates), "max": max(rates),
                         "ratio": med / base, "walls_s": ws, "cpu_ms_per_episode": cpu_ms}
        print(f"{name:<18} {med:11.1f} {f'({min(rates):.1f}..{max(rates):.1f})':>17} "
              f"{med / base:11.2f}x {'-' if cpu_ms is None else f'{cpu_ms:.1f}':>15}")
    ratio = figures["local, 2 workers"]["ratio"]
    one, two = (figures[k]["cpu_ms_per_episode"] for k in ("local, 1 worker", "local, 2 workers"))
    ceiling = statistics.median(controls)
    print(f"\nscaling, 2 workers vs 1: {ratio:.2f}x (target >= 1.7x); every runner gave the "
          f"same {n} rows; load average {os.getloadavg()[0]:.1f} at the end")
    print(f"control: a pure-Python loop on a pool of 2 processes vs 1, in the same repeats: "
          f"{ceiling:.2f}x (what the machine allowed); the sweep reached {ratio / ceiling:.0%} "
          "of it")
    print(f"CPU per episode, 2 workers vs 1: {two / one:.2f}x (what the pool adds: forking, "
          f"messages, each worker loading the dataset files; stretched by load from elsewhere)")
    if args.json is not None:
        args.json.write_text(json.dumps({"episodes": n, "repeats": args.repeats,
                                         "control_ratio": ceiling,
                                         "ray_start_s": ray_start, "runners": figures},
                                        indent=1))
    return 0


if __name__ == "__main__":
    run(main)
