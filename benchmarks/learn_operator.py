"""Learning the shipped operators' choices: held-out agreement before and after ``hecg learn``.

Every shipped operator (``hecg/data/operators/*.toml``: ``careful``, ``frugal``, ``wary``)
runs every dev task (``benchmarks/dev_tasks.txt``) of variant ``full`` at a fault rate of
0.3. The tasks that the stable hash of ``hecg learn``'s split holds out are run with seeds
3-4, the others with seeds 0-2; ``hecg learn TRAIN --heldout HELD`` then fits the policy to
the training decisions (the prior's scale chosen by cross-validation over the training
tasks) and reports its agreement with the operator's choices on held-out tasks *and* seeds,
against the default parameters', with the ceiling under the softmax (the share of held-out
decisions some setting of the weights reproduces). An operator is *expressible* when its
held-out ceiling is 1 (every decision reproducible); the script exits non-zero unless every
expressible operator's learned agreement is at least 95 % and above the defaults'.

Run: ``python benchmarks/learn_operator.py [--operators careful frugal] [--workers 2]
[--keep DIR] [--json OUT]``.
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


def _one(job: tuple[str, int, str, str]) -> None:
    task, seed, folder, operator = job
    run_episode(EpisodeConfig(task, "full", seed=seed, fault_rate=0.3, operator=operator),
                session_dir=folder)


def learn_one(operator: str, root: Path, workers: int) -> dict:
    """Record the operator's sessions, learn from them, and return the report's figures."""
    train, held = root / operator / "train", root / operator / "held"
    jobs = [(t, s, str(held if heldout_task(t) else train), operator)
            for t in dev_tasks() for s in (HELD_SEEDS if heldout_task(t) else TRAIN_SEEDS)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_one, jobs))
    run_s = time.perf_counter() - t0
    report = root / operator / "report.json"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", "import sys; from hecg.cli.main import main; "
                           "sys.exit(main())", "learn", str(train), "--heldout", str(held),
                           "--out", str(root / operator / "learned.json"), "--json",
                           str(report)], capture_output=True, text=True)
    learn_s = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{operator}: hecg learn failed: {proc.stderr.strip()}")
    rep = json.loads(report.read_text())
    ceil = rep["ceiling"]["heldout"]
    expressible = ceil["unreproducible"] == 0
    ok = rep["agreement_after"] >= 0.95 and rep["agreement_after"] > rep["agreement_before"]
    return {"operator": operator, "episodes": len(jobs), "run_s": round(run_s, 1),
            "learn_s": round(learn_s, 1), "stdout": proc.stdout.rstrip(),
            "train": rep["train"], "heldout": rep["heldout"],
            "before": rep["agreement_before"], "after": rep["agreement_after"],
            "prior": rep["prior"], "ceiling": ceil["ceiling"],
            "unreproducible": ceil["unreproducible"], "examples": ceil["examples"][:5],
            "expressible": expressible, "pass": ok if expressible else None,
            "by_type": rep["heldout_breakdown"]["by_type"],
            "by_handler": rep["heldout_breakdown"]["by_handler"], "params": rep["params"]}


def main(argv: list[str] | None = None) -> int:
    from hecg.core.operator import packaged_operators

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--operators", nargs="+", default=packaged_operators())
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the sessions in this folder")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)

    root = args.keep or Path(tempfile.mkdtemp(prefix="learn-operator-"))
    rows = []
    for op in args.operators:
        r = learn_one(op, root, args.workers)
        rows.append(r)
        print(f"== {op}: {r['episodes']} episodes ({r['run_s']} s); hecg learn in "
              f"{r['learn_s']} s")
        print(r["stdout"])
    print("\n| operator | decisions train / held out | prior (by) | held-out agreement, "
          "defaults | learned | ceiling under the softmax | expressible | >= 95 % |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        verdict = {True: "pass", False: "FAIL", None: "- (ceiling reported)"}[r["pass"]]
        print(f"| {r['operator']} | {r['train']} / {r['heldout']} | {r['prior']['prior']:g} "
              f"({r['prior']['by']}) | {r['before']:.1%} | {r['after']:.1%} | "
              f"{r['ceiling']:.1%} ({r['unreproducible']} decisions) | "
              f"{'yes' if r['expressible'] else 'no'} | {verdict} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 1 if any(r["pass"] is False for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
