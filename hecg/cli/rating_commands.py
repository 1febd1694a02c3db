"""``hecg rate``: rating campaigns (:mod:`hecg.research.rating`).

``hecg rate new SESSIONS... --per-method N --seed S --out CAMPAIGN`` samples the decision
points of recorded sessions (only read) into a new campaign folder; ``hecg rate run
CAMPAIGN --rater script:FILE.toml`` rates it by stated rules (a person rates it in
``hecg-tui rate CAMPAIGN --rater NAME`` or in the notebook's widget); ``hecg rate report
CAMPAIGN [--json OUT]`` prints each method's semantic consistency and the agreement between
raters. Every error is one line and a non-zero exit; a damaged line of a ratings file is one
error line naming the file and the line, and the report is made of every other rating (exit
status 1 then).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hecg.exceptions import CampaignError
from hecg.io.termtext import visible


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``rate`` (``new``, ``run``, ``report``) to the ``hecg`` subcommands ``sub``."""
    p = sub.add_parser("rate", help="rating campaigns: blinded judgments of the chosen "
                                    "transitions, semantic consistency per method")
    s = p.add_subparsers(dest="rate_command", required=True, metavar="{new,run,report}")
    n = s.add_parser("new", help="sample decision points of sessions into a new campaign")
    n.add_argument("sessions", type=Path, nargs="+", metavar="SESSIONS",
                   help="session files or folders of them (only read)")
    n.add_argument("--per-method", type=int, required=True, metavar="N",
                   help="items to sample from each method (variant, or the header's method)")
    n.add_argument("--seed", type=int, default=0, metavar="S", help="sampling and shuffling seed")
    n.add_argument("--out", type=Path, required=True, metavar="CAMPAIGN",
                   help="the campaign folder to create (must not exist, or be empty)")
    n.set_defaults(handler=cmd_new)
    r = s.add_parser("run", help="rate a campaign by stated rules (a scripted rater)")
    r.add_argument("campaign", type=Path, metavar="CAMPAIGN")
    r.add_argument("--rater", required=True, metavar="script:FILE.toml",
                   help="the rules file (script:common_sense is the shipped one)")
    r.set_defaults(handler=cmd_run)
    o = s.add_parser("report", help="semantic consistency per method and agreement between "
                                    "raters")
    o.add_argument("campaign", type=Path, metavar="CAMPAIGN")
    o.add_argument("--json", type=Path, default=None, metavar="OUT",
                   help="write the report here as JSON (what `hecg bench --ratings` reads)")
    o.set_defaults(handler=cmd_report)
    return p


def _console():
    from rich.console import Console

    return Console(highlight=False, emoji=False, width=None if sys.stdout.isatty() else 160)


def cmd_new(args) -> int:
    from hecg.research.rating.campaign import new_campaign

    c = new_campaign(args.sessions, args.per_method, args.seed, args.out)
    for note in c.notes:
        print(visible(f"note: {note}"))
    counts: dict[str, int] = {}
    for m in c.key.values():
        counts[m] = counts.get(m, 0) + 1
    print(visible(f"campaign {c.folder}: {len(c.items)} items ("
                  + ", ".join(f"{m} {k}" for m, k in sorted(counts.items()))
                  + f"); the key is in {c.folder / 'key'} (not for raters)"))
    return 0


def cmd_run(args) -> int:
    from hecg.research.rating.scripted import PREFIX, rate_campaign

    if not args.rater.startswith(PREFIX):
        raise CampaignError(f"--rater {args.rater}: `hecg rate run` takes a scripted rater "
                            f"({PREFIX}FILE.toml); a person rates in `hecg-tui rate`")
    rater, n = rate_campaign(args.campaign, args.rater)
    print(visible(f"{rater} (scripted): {n} item(s) rated into "
                  f"{args.campaign / 'ratings' / (rater + '.jsonl')}"))
    return 0


def cmd_report(args) -> int:
    from hecg.io.safeio import atomic_write
    from hecg.research.rating.report import report, tables

    if args.json is not None and args.json.is_dir():
        raise CampaignError(f"--json {args.json} is a folder; give a file name")
    rep = report(args.campaign)
    out = _console()
    for t in tables(rep):
        out.print(t)
    if args.json is not None:
        atomic_write(args.json, json.dumps(rep, indent=1), error=CampaignError)
        print(visible(f"report: {args.json}"))
    for problem in rep["problems"]:
        sys.stderr.write(f"hecg: error: {visible(problem)}\n")
    return 1 if rep["problems"] else 0


__all__ = ["add_parser"]
