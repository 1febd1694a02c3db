"""``hecg learn``: policy parameters from the operator's decisions or from outcomes.

``hecg learn INPUT... --from human|outcomes|both --out PATH.json [--heldout INPUT...]
[--json REPORT]``, INPUT being session files, folders of them or results files naming
them. ``--from human`` fits the softmax's weights and temperature to every decision a
person (or the simulated operator) made (:mod:`hecg.learning.decisions`,
:mod:`hecg.learning.fit`); ``outcomes`` hands the sessions to
:func:`hecg.learning.outcomes.learn_outcomes`; ``both`` does the first, then the second
from its result. ``--emc`` learns the error matrix's likelihood table instead
(:func:`hecg.learning.emc_learn.learn_emc`). Held out are the ``--heldout`` inputs, else
the tasks a stable hash of the task id puts in the held-out 30 %.

The parameter file is ``PolicyParams.dump(provenance)`` (``--policy`` reads it), written
through :func:`hecg.io.safeio.atomic_write`; its provenance names every session read with its
sha256, the options and the counts. The inputs are only read. Every error (no input, a
folder with no session, a damaged session, no decision) is one line and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.core.params import PolicyParams
from hecg.exceptions import ConfigError
from hecg.io.termtext import visible
from hecg.learning import decisions as dec
from hecg.learning import fit as fitting

FROM = ("human", "outcomes", "both")


def add_parser(sub) -> argparse.ArgumentParser:
    """Add ``learn`` to the ``hecg`` subcommands ``sub``; its handler is :func:`learn_command`."""
    p = sub.add_parser("learn", help="fit policy parameters to the operator's decisions or to "
                                     "outcomes, from recorded sessions")
    p.add_argument("inputs", type=Path, nargs="+", metavar="INPUT",
                   help="session files, folders of them, or results files naming them")
    p.add_argument("--from", dest="source", choices=FROM, default="human",
                   help="learn from the decisions people made (human, default), from the "
                        "episodes' outcomes, or both (the first, then the second)")
    p.add_argument("--out", type=Path, required=True, metavar="PATH.json",
                   help="the parameter file to write (what --policy reads); with --emc the "
                        "likelihood table")
    p.add_argument("--heldout", type=Path, nargs="+", default=None, metavar="INPUT",
                   help="held-out sessions (default: the tasks a stable hash puts in 30 %%)")
    p.add_argument("--json", type=Path, default=None, metavar="REPORT",
                   help="write the report here as JSON")
    p.add_argument("--base", type=Path, default=None, metavar="PATH.json",
                   help="the parameters to start from and to keep where not fitted "
                        "(default: the defaults; --from human and both)")
    p.add_argument("--prior", type=float, default=None, metavar="S",
                   help="scale of the Gaussian prior toward the base on each weight "
                        "(half of it on log T; default: chosen by cross-validation over "
                        "the training tasks; --from human and both)")
    p.add_argument("--costs", action="store_true",
                   help="fit a cost offset for each handler too (--from human and both)")
    p.add_argument("--emc", action="store_true",
                   help="learn the error matrix's likelihood table from annotations instead")
    p.set_defaults(handler=learn_command)
    return p


def _module(name: str):
    try:
        return importlib.import_module(f"hecg.learning.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"hecg.learning.{name}":
            raise ConfigError(f"learning from {name.replace('_', ' ')} is not available "
                              f"(no hecg.learning.{name})") from None
        raise


def _out_path(option: str, path: Path, inputs: list[Path]) -> Path:
    from hecg.io.safeio import output_path

    return output_path(option, path, inputs=inputs, error=ConfigError)


def _split_paths(paths: list[Path]) -> tuple[list[Path], list[Path]]:
    """Session paths split by the stable hash of their task id."""
    from hecg.records.sessions_index import read_info

    train, held = [], []
    for p in paths:
        (held if dec.heldout_task(read_info(p).task_id or "") else train).append(p)
    return train, held


def learn_command(args) -> int:
    """Run ``hecg learn`` (the arguments of :func:`add_parser`)."""
    if not args.inputs:
        raise ConfigError("no input: give session files or folders of them")
    train_paths = dec.session_paths(args.inputs)
    held_paths = dec.session_paths(args.heldout) if args.heldout else []
    everything = train_paths + held_paths + list(args.inputs)
    _out_path("--out", args.out, everything)
    if args.json is not None:
        _out_path("--json", args.json, everything + [args.out])
        if args.json.resolve() == args.out.resolve():
            raise ConfigError("--json and --out name the same file")
    if args.emc:
        emc = _module("emc_learn")
        if not args.heldout:
            train_paths, held_paths = _split_paths(train_paths)
        report = emc.learn_emc(train_paths, held_paths, args.out)
        sys.stdout.write(visible(emc.summary(report)) + "\n")
        _write_report(args, report)
        return 0
    base = PolicyParams.load(args.base) if args.base else PolicyParams()
    options = {"from": args.source, "prior": args.prior, "costs": args.costs,
               "base": str(args.base) if args.base else None,
               "split": "heldout inputs" if args.heldout else
               f"by task id: {dec.HELDOUT_SHARE:.0%} of tasks held out"}
    if args.source == "outcomes":
        # the weights and the value table from the outcomes (their base: the sessions' policy)
        outcomes = _module("outcomes")
        if not args.heldout:
            train_paths, held_paths = _split_paths(train_paths)
        params, more = outcomes.learn_outcomes(train_paths, held_paths, {})
        report = {"from": "outcomes", "split": options["split"], "outcomes": more,
                  "params": _fitted(params)}
        provenance = _provenance(options, args, train_paths, held_paths, [], report)
    else:
        params, report, sources = learn_human(train_paths, held_paths, base, options)
        if args.source == "both":
            # the weights from the decisions, the value table from the outcomes
            outcomes = _module("outcomes")
            t, h = (train_paths, held_paths) if args.heldout else _split_paths(train_paths)
            learned, more = outcomes.learn_outcomes(t, h, {"refit": False})
            params = params.replace(value_table=learned.value_table)
            report = {**report, "outcomes": more}
        provenance = _provenance(options, args, train_paths, held_paths, sources, report)
    from hecg.io.safeio import atomic_write

    atomic_write(args.out, _json_text(params.dump(provenance)), error=ConfigError)
    report = {**report, "out": str(args.out)}
    _print(report, args.out)
    _write_report(args, report)
    return 0


def learn_human(train_paths: list[Path], held_paths: list[Path], base: PolicyParams,
                options: dict[str, Any]) -> tuple[PolicyParams, dict[str, Any], list]:
    """Fit ``base`` to the decisions of ``train_paths`` (held out: ``held_paths``, or with
    none of them the tasks of :func:`~hecg.learning.decisions.heldout_task`); the fitted
    parameters, the report and the :class:`~hecg.learning.decisions.SessionSource` of every
    session read (``role`` train or heldout)."""
    got = dec.harvest(train_paths)
    if held_paths:
        held_got = dec.harvest(held_paths)
        train, held = got.decisions, held_got.decisions
        sources = [(s, "train") for s in got.sessions] + \
            [(s, "heldout") for s in held_got.sessions]
        skipped = got.skipped + held_got.skipped
        by_source = {k: got.by_source()[k] + held_got.by_source()[k] for k in dec.SOURCES}
    else:
        train, held = dec.split_by_task(got.decisions)
        sources = [(s, "heldout" if dec.heldout_task(s.task_id) else "train")
                   for s in got.sessions]
        skipped, by_source = got.skipped, got.by_source()
    if not train and not held:
        raise ConfigError(f"no decisions found in {len(sources)} session(s): no override, "
                          "operator decision or L4 alternative/replan answer of variant full")
    if not train:
        raise ConfigError(f"no training decisions: all {len(held)} fall in the held-out "
                          "tasks; give more tasks or --heldout")
    tr, ho = fitting.pack(train), fitting.pack(held) if held else None
    if options["prior"] is None:
        # the scale, and without --costs whether to fit cost offsets, by cross-validation
        chosen = fitting.choose_prior(train, base, costs=True if options["costs"] else None)
        prior = chosen["prior"] if chosen["prior"] is not None else 1.0
        chosen = {**chosen, "prior": prior, "by": "cross-validation" if chosen["prior"]
                  is not None else "default (" + chosen["why"] + ")"}
        options["costs"] = bool(chosen["costs"])
    else:
        prior = options["prior"]
        chosen = {"prior": prior, "costs": bool(options["costs"]), "by": "--prior"}
    options["prior_chosen"] = prior
    result = fitting.fit(tr, base, prior=prior, costs=options["costs"])
    costs = base if options["costs"] else None
    before_h = fitting.evaluate(ho, base) if ho else _none()
    after_h = fitting.evaluate(ho, result.params, costs) if ho else _none()
    before_t = fitting.evaluate(tr, base)
    after_t = fitting.evaluate(tr, result.params, costs)
    report = {
        "from": options["from"], "split": options["split"],
        "decisions": len(train) + len(held), "train": len(train), "heldout": len(held),
        "by_source": by_source, "skipped": dict(sorted(skipped.items())),
        "sessions": len(sources),
        "agreement_before": before_h["agreement"], "agreement_after": after_h["agreement"],
        "loglik_before": before_h["loglik"], "loglik_after": after_h["loglik"],
        "train_agreement_before": before_t["agreement"],
        "train_agreement_after": after_t["agreement"],
        "train_loglik_before": before_t["loglik"], "train_loglik_after": after_t["loglik"],
        "params": _fitted(result.params, options["costs"]),
        "prior": chosen,
        "heldout_breakdown": fitting.breakdown(held, ho, result.params, costs) if ho
        else None,
        "heldout_breakdown_before": fitting.breakdown(held, ho, base) if ho else None,
        "train_breakdown": fitting.breakdown(train, tr, result.params, costs),
        "ceiling": {"train": fitting.ceiling(train, tr, result.params, costs),
                    "heldout": fitting.ceiling(held, ho, result.params, costs) if ho
                    else None},
        "fit": {"converged": result.converged, "iterations": result.iterations,
                "objective": result.nll, "message": result.message},
    }
    out_sources = []
    for s, role in sources:
        out_sources.append({**s.to_json(), "role": role})
    return result.params, report, out_sources


def _none() -> dict[str, Any]:
    return {"agreement": None, "loglik": None}


def _fitted(p: PolicyParams, costs: bool = False) -> dict[str, Any]:
    j = p.to_json()
    out = {k: j[k] for k in (*fitting.WEIGHTS, "temperature")}
    if costs:
        out["handler_cost"] = j["handler_cost"]
    return out


def _provenance(options, args, train_paths, held_paths, sources, report) -> dict[str, Any]:
    import hecg

    if not sources:   # outcomes: the sessions handed over, with their hashes
        sources = [{"path": str(p), "sha256": _sha256(p), "role": role}
                   for role, ps in (("train", train_paths), ("heldout", held_paths))
                   for p in ps]
    counts = {k: report[k] for k in ("decisions", "train", "heldout") if k in report}
    return {"learned_from": options["from"], "hecg_version": hecg.__version__,
            "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "inputs": [str(p) for p in args.inputs],
            "heldout_inputs": [str(p) for p in args.heldout or []],
            "options": options, "counts": counts, "sessions": sources}


def _sha256(path: Path) -> str:
    import hashlib

    from hecg.io import safeio

    return hashlib.sha256(safeio.read_bytes(path, kind="session")).hexdigest()


def _show(x: Any) -> str:
    if x is None:
        return "-"
    return f"{x:.1%}" if isinstance(x, float) and 0 <= x <= 1 else f"{x:.2f}"


NOTHING_HELD_OUT = ("hecg: warning: nothing is held out, so the fitted parameters are not "
                    "checked on decisions they were not fitted to; give --heldout INPUT... "
                    "or sessions of more tasks")


def _print(report: dict[str, Any], out: Path) -> None:
    lines = []
    if "agreement_before" in report:
        lines.append(f"decisions: {report['decisions']} ({report['train']} train, "
                     f"{report['heldout']} held out; {report['split']})")
        if report.get("heldout") == 0:
            sys.stderr.write(NOTHING_HELD_OUT + "\n")
            lines.append("held-out agreement and log likelihood: none (nothing held out)")
        else:
            lines += [
                f"held-out agreement: {_show(report['agreement_before'])} before, "
                f"{_show(report['agreement_after'])} after",
                "held-out log likelihood: "
                + (f"{report['loglik_before']:.2f} before, {report['loglik_after']:.2f} after"
                   if report["loglik_before"] is not None else "-")]
        pr = report.get("prior") or {}
        if pr:
            lines.append(f"prior scale {pr['prior']:g}, "
                         f"{'with' if pr.get('costs') else 'no'} cost offsets per handler "
                         f"(by {pr['by']})")
        ceil = (report.get("ceiling") or {}).get("heldout") or (report.get("ceiling")
                                                                 or {}).get("train")
        if ceil:
            lines.append(f"ceiling under the softmax: {_show(ceil['ceiling'])} "
                         f"({ceil['unreproducible']} decisions no weights reproduce)")
        bd = report.get("heldout_breakdown") or {}
        for part, name in (("by_type", "error type"), ("by_handler", "handler")):
            if bd.get(part):
                lines.append(f"held-out agreement by {name}: " + ", ".join(
                    f"{k} {_show(v['agreement'])} ({v['n']})" for k, v in bd[part].items()))
    more = report.get("outcomes")
    if isinstance(more, dict):
        lines.append(f"outcomes: {more.get('cases', '-')} recovery cases, a value table of "
                     f"{more.get('table_size', '-')} rows")
        if more.get("improved") is False:
            lines.append(not_improved_line(more))
    fitted = report.get("params", {})
    lines.append("fitted: " + ", ".join(f"{k} {v:.4g}" for k, v in fitted.items()
                                        if isinstance(v, float)))
    lines.append(f"policy: {out}")
    sys.stdout.write("".join(visible(line) + "\n" for line in lines))


def not_improved_line(more: dict[str, Any]) -> str:
    """The one line saying that learning from outcomes kept the sessions' policy.

    >>> print(not_improved_line({"evidence": "fewer than two training tasks",
    ...                          "cross_validated": None}))
    not improved: the policy file holds the sessions' own parameters (fewer than two training tasks)
    """
    cv = more.get("cross_validated") or {}
    e = cv.get("effect") or {}
    figs = ""
    if e.get("delta_recovery_steps") is not None:
        ci_r, ci_t = e.get("ci_recovery_steps") or ["-", "-"], e.get("ci_tsr") or ["-", "-"]
        figs = (f"; cross-validated recovery steps {e['delta_recovery_steps']:+.3f} "
                f"[{ci_r[0]}, {ci_r[1]}] p {e['p_recovery_steps']:.3g}, TSR "
                f"{e['delta_tsr']:+.4f} [{ci_t[0]}, {ci_t[1]}] p {e['p_tsr']:.3g}")
    return ("not improved: the policy file holds the sessions' own parameters "
            f"({more.get('evidence', '')}{figs})")


def _write_report(args, report: dict[str, Any]) -> None:
    if args.json is None:
        return
    from hecg.io.safeio import atomic_write

    atomic_write(args.json, _json_text(report), error=ConfigError)
    sys.stdout.write(visible(f"report: {args.json}") + "\n")


def _json_text(data: Any) -> str:
    import json

    from hecg.io.jsonvalues import to_jsonable

    return json.dumps(to_jsonable(data), indent=2, sort_keys=True) + "\n"


__all__ = ["add_parser", "learn_command", "learn_human", "not_improved_line", "FROM"]
