"""Whether two ``hecg bench --json`` files hold the same episodes, field by field.

Episodes are matched by their key (task, variant, seed, fault rate, threshold scale); every
field of a row is compared except the timings (``wall_s``, ``llm_s``) and the session path.
A field one file has and the other lacks counts as a difference unless its value is empty
(``None``): rows written before a field existed compare equal to rows whose field is empty.

    python benchmarks/same_episodes.py BEFORE.json AFTER.json [--ignore FIELD,FIELD]

``--ignore`` leaves more fields out, for a change that is meant to change them and no other
(the belief's calibration: ``--ignore emc_confidence,emc_posterior``). Prints the number of episodes compared and each difference (at most 20); exit status 1 when
any differs.
"""

from __future__ import annotations

import argparse
import json
import sys

IGNORED = {"wall_s", "llm_s", "session"}


def rows(path: str) -> dict[str, dict]:
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    return {r["key"]: r for r in data["episodes"]}


def differences(a: dict[str, dict], b: dict[str, dict],
                ignored: frozenset[str] = frozenset()) -> list[str]:
    out = []
    for key in sorted(set(a) | set(b)):
        if key not in a or key not in b:
            out.append(f"{key}: only in {'the first' if key in a else 'the second'}")
            continue
        ra, rb = a[key], b[key]
        for f in sorted((set(ra) | set(rb)) - IGNORED - ignored):
            va, vb = ra.get(f), rb.get(f)
            if va != vb:
                out.append(f"{key}: {f}: {va!r} != {vb!r}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--ignore", default="", metavar="FIELD,FIELD",
                    help="fields also left out of the comparison")
    args = ap.parse_args(argv)
    a, b = rows(args.before), rows(args.after)
    ignored = frozenset(f for f in args.ignore.split(",") if f)
    diff = differences(a, b, ignored)
    left_out = f" (not compared: {', '.join(sorted(ignored))})" if ignored else ""
    print(f"episodes: {len(a)} and {len(b)}; differences: {len(diff)}{left_out}")
    for d in diff[:20]:
        print("  " + d)
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
