"""The error matrix's likelihood table corrected from a scripted annotator's verdicts: held-out
EMC accuracy before and after.

    python benchmarks/learn_emc.py [--world realistic] [--share 1.0] [--seeds 5]
        [--annotator-seed 0] [--out T.tsv] [--json REPORT.json]

Records sessions of ``full`` on every dev task (``benchmarks/dev_tasks.txt``) x seeds 1..N
into a temporary folder; the annotator that knows the injected faults
(:func:`hecg.learning.annotator.annotate_truth`) annotates a seeded ``--share`` of the
sessions of every other task (the 1st, 3rd, ...); :func:`hecg.learning.emc_learn.learn_emc`
corrects the world's likelihood table from them and re-classifies the failed steps with an
injected fault of the other tasks' sessions, with the old table and the new one.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.learning.annotator import annotate_truth
from hecg.learning.emc_learn import learn_emc, summary

TASKS = Path(__file__).with_name("dev_tasks.txt")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="realistic")
    ap.add_argument("--share", type=float, default=1.0, help="share of sessions annotated")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--annotator-seed", type=int, default=0, help="which sessions are annotated")
    ap.add_argument("--out", type=Path, help="keep the corrected table here")
    ap.add_argument("--json", type=Path, help="write the report here")
    args = ap.parse_args()
    tasks = [ln.split()[0] for ln in TASKS.read_text().splitlines()
             if ln.strip() and not ln.startswith("#")]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        train, held = [], []
        for i, task in enumerate(tasks):
            for seed in range(1, args.seeds + 1):
                r = run_episode(EpisodeConfig(task, "full", seed, world=args.world),
                                session_dir=folder / ("train" if i % 2 == 0 else "heldout"))
                (train if i % 2 == 0 else held).append(Path(r.session))
        notes = sum(annotate_truth(p, share=args.share, seed=args.annotator_seed) for p in train)
        out = args.out or folder / "corrected.tsv"
        report = learn_emc(train, held, out)
    report["annotations"] = notes
    print(f"world {args.world}: {len(train)} training sessions ({len(tasks[0::2])} tasks x "
          f"seeds 1-{args.seeds}), {args.share:.0%} annotated ({notes} annotations); "
          f"{len(held)} held-out sessions ({len(tasks[1::2])} other tasks)")
    print(summary(report))
    print(f"held-out accuracy before {report['accuracy_before']:.4f}, after "
          f"{report['accuracy_after']:.4f} ({report['heldout_steps']} failed steps with an "
          f"injected fault, misread checks left out); {report['patterns_changed']} patterns "
          f"changed; {time.perf_counter() - t0:.1f} s")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
