"""Learning the careful operator's choices: held-out agreement before and after ``hecg learn``.

The shipped operator ``careful`` (``hecg/data/operators/careful.toml``) runs every dev task
(``benchmarks/dev_tasks.txt``) of variant ``full`` at a fault rate of 0.3. The tasks that the
stable hash of ``hecg learn``'s split holds out are run with seeds 3-4, the others with seeds
0-2; ``hecg learn TRAIN --heldout HELD`` then fits the policy to the training decisions and
reports its agreement with the operator's choices on held-out tasks *and* seeds, against
the default parameters'. The script exits non-zero unless the learned agreement is at
least 95 % and above the defaults'.

Run: ``python benchmarks/learn_operator.py [--workers 2] [--keep DIR] [--json OUT]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.learning.decisions import heldout_task

HERE = Path(__file__).resolve().parent
TRAIN_SEEDS, HELD_SEEDS = (0, 1, 2), (3, 4)


def dev_tasks() -> list[str]:
    text = (HERE / "dev_tasks.txt").read_text()
    return [ln.split("#")[0].strip() for ln in text.splitlines() if ln.split("#")[0].strip()]


def _one(job: tuple[str, int, str]) -> None:
    task, seed, folder = job
    run_episode(EpisodeConfig(task, "full", seed=seed, fault_rate=0.3, operator="careful"),
                session_dir=folder)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the sessions in this folder")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    root = args.keep or Path(tempfile.mkdtemp(prefix="learn-operator-"))
    train, held = root / "train", root / "held"
    jobs = [(t, s, str(held if heldout_task(t) else train))
            for t in dev_tasks() for s in (HELD_SEEDS if heldout_task(t) else TRAIN_SEEDS)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        list(pool.map(_one, jobs))
    run_s = time.perf_counter() - t0
    report = root / "report.json"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", "import sys; from hecg.cli.main import main; "
                           "sys.exit(main())", "learn", str(train), "--heldout", str(held),
                           "--out", str(root / "careful-learned.json"), "--json", str(report)],
                          capture_output=True, text=True)
    learn_s = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        return 1
    rep = json.loads(report.read_text())
    print(f"{len(jobs)} episodes ({run_s:.1f} s); hecg learn in {learn_s:.1f} s")
    print(proc.stdout.rstrip())
    ok = rep["agreement_after"] >= 0.95 and rep["agreement_after"] > rep["agreement_before"]
    print(f"held-out agreement {rep['agreement_before']:.1%} (defaults) -> "
          f"{rep['agreement_after']:.1%} (learned): {'pass' if ok else 'FAIL'} (>= 95 %)")
    if args.json:
        args.json.write_text(json.dumps({"episodes": len(jobs), **rep}, indent=2) + "\n")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
