"""The rating campaign of benchmarks/RESULTS.md ("Rating campaigns"), from scratch.

Records realistic-world sessions of five policy variants, samples a campaign of
``--per-method`` items from each (``hecg rate new``), rates it with the shipped
common-sense rules and the example's cautious rules (two scripted raters), prints the
report (``hecg rate report``) and the policy ablation table with its semantic consistency
column (``hecg bench --ratings``). Every figure printed is a scripted rater's.

    python benchmarks/rating_campaign.py --out /tmp/rating-campaign
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH = ["--world", "realistic", "--variants", "full,flat,no_value,no_risk,no_cost",
         "--seeds", "1-3", "--fault-rate", "0.3", "--hardware-rate", "0.03", "--limit", "30"]
RATERS = ["script:common_sense", f"script:{REPO / 'sessions/examples/raters/cautious.toml'}"]


def hecg(*args: str, quiet: bool = False) -> str:
    cmd = [sys.executable, "-c", "import sys; from hecg.cli.main import main; sys.exit(main())",
           *args]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"hecg {' '.join(args)}: exit {res.returncode}\n{res.stderr}")
    if not quiet:
        print(res.stdout, end="")
    return res.stdout


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="working folder (made anew)")
    p.add_argument("--per-method", default="70")
    p.add_argument("--seed", default="26")
    a = p.parse_args()
    shutil.rmtree(a.out, ignore_errors=True)
    a.out.mkdir(parents=True)
    hecg("bench", *BENCH, "--sessions", str(a.out / "sessions"), "--no-tables", quiet=True)
    hecg("rate", "new", str(a.out / "sessions"), "--per-method", a.per_method, "--seed",
         a.seed, "--out", str(a.out / "campaign"))
    for r in RATERS:
        hecg("rate", "run", str(a.out / "campaign"), "--rater", r)
    hecg("rate", "report", str(a.out / "campaign"), "--json", str(a.out / "report.json"))
    out = hecg("bench", *BENCH, "--no-sessions", "--ratings", str(a.out / "report.json"),
               quiet=True)
    lines = out.splitlines()
    k = next(i for i, ln in enumerate(lines) if "Policy component ablation" in ln)
    print("\n".join(lines[k:k + 11]))
    rep = json.loads((a.out / "report.json").read_text())
    print(json.dumps({"methods": rep["methods"], "agreement": rep["agreement"]}, indent=1))


if __name__ == "__main__":
    main()
