"""Recorded LLM plans (EAI action sequencing): flat execution against HECG's corrections.

For every model of the dataset (``outputs/<model>_outputs.json``) and every task (342), the
model's recorded answer runs twice, with no faults and no LLM calls:

- ``flat``: read strictly (valid JSON, exact prompt names), executed until the first failure,
  which is what EAI scores;
- ``full``: HECG, read leniently (repairs noted), with its corrections (L1 local repair,
  L2 options, L3 replanning over the recorded plan without the gold program).

It prints, per model, exec SR (the plan ran to its end) and goal SR (every node, edge and
action goal met, by :func:`hecg.envs.goals.check_goals`) of both, the lift in goal points,
the published EAI figures where known, and the same flat figures on the tasks EAI scores
(those whose dataset final graph passes EAI's own gold test). ``--eai`` also runs EAI's
scorer itself on the same answers (its reader, its name-to-id map, its execution loop), to
show where its figures come from. Then it breaks the remaining failures down by the EMC type
of their last failed step.

Writes ``recorded_plans.md`` (markdown) and ``recorded_plans.json`` in the working folder,
or where ``--md`` and ``--json`` say (the committed tables are remade with
``--md benchmarks/recorded_plans.md``); it never writes into the checkout on its own.

Run: ``python benchmarks/recorded_plans.py [--models a,b] [--limit N] [--workers 2] [--eai]``
(``--from-json recorded_plans.json`` renders an earlier run again). A model is named by its
outputs file (``gpt-4-turbo-2024-04-09``) or by the start of that name when only one model
has it (``gpt-4-turbo``, as the README's table shows it).
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import multiprocessing as mp
import os
import sys
import time
from collections import Counter
from pathlib import Path

from common import run  # beside this script

from hecg.envs.virtualhome import CHARACTER_ID, load_task, task_ids
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.planners.eai_format import load_outputs, model_name, parse_answer

DATA = Path(os.environ.get("HECG_EAI_DATA", "/work/shared/data/eai-action-sequencing"))

PUBLISHED = {  # EAI's published VirtualHome action-sequencing figures: exec SR, goal SR (%)
    "gpt-3.5-turbo-0125": (31.8, 14.7),
    "llama-3-8b-chat": (25.9, 21.6),
}
VARIANTS = ("flat", "full")


# One episode (in a worker)
###############################################################################


def run_one(job: tuple[str, str, str, str]) -> dict:
    """One episode of a model's recorded answer; its outcome and its last failure."""
    outputs, prompts, task, variant = job
    last: dict = {}

    def on_step(ev, _executor) -> None:
        if ev.kind == "action" and ev.failed:
            obs = ev.observation or {}
            last.update(type=ev.report.type, sim_error=obs.get("sim_error"),
                        status=obs.get("status"), action=ev.action,
                        message=(obs.get("message") or "")[:160])

    cfg = EpisodeConfig(task, variant, seed=0, plans=outputs, prompts=prompts)
    r = run_episode(cfg, record=False, on_step=on_step)
    return {"model": model_name(outputs), "task": task, "variant": variant,
            "exec": bool(r.exec_success), "goal": bool(r.goal["success"]),
            "goal_ratio": r.goal["ratio"], "state": r.state, "steps": r.steps,
            "errors_by_type": r.errors_by_type, "corrections": r.corrections,
            "replans": r.replans, "last_failure": last or None}


def eai_gold_test(task: str) -> bool:
    """EAI's gold test: the dataset's final graph meets the goals under EAI's scorer."""
    from virtualhome_eval.simulation.evolving_graph import eval_utils

    t = load_task(task)
    return bool(eval_utils.scene_evaluate_wID(t.final_graph, list(t.node_goals),
                                              list(t.edge_goals), CHARACTER_ID)[3])


# EAI's own scorer on the same answers (for comparison only)
###############################################################################


def eai_verdict(job: tuple[str, str]) -> dict:
    """EAI's scorer on one recorded answer, as it scored these answers.

    Its reader (single quotes replaced, then the regex that keeps ``"KEY": [non-empty]``
    pairs only), its class-name -> id map over the task's relevant objects (one id per name),
    its checks (hallucination, argument count) and its execution loop (an additional step
    does not stop it; a plan equal to the gold program is executable without goal scoring).
    """
    from virtualhome_eval.simulation.evolving_graph import eval_utils as E
    from virtualhome_eval.simulation.evolving_graph import utils as U
    from virtualhome_eval.simulation.evolving_graph.checker import TemporalOrderChecker

    from hecg.envs.virtualhome import DATASET_ROOT

    outputs, task = job
    raw = load_outputs(outputs).get(task, "")
    t = load_task(task)
    nodes, edges = list(t.node_goals), list(t.edge_goals)
    actions_goals = list(set(t.action_goals))
    planner, _, gold, _, _ = E.construct_planner(
        U.load_name_equivalence(), U.load_properties_data(), U.load_object_placing(),
        scenegraph_id=1, script_id=task, dataset_root=DATASET_ROOT)
    name_to_id = {}
    for key, oid in planner.get_symbolic_goal_nl(nodes, edges, action_goals=actions_goals)[5] \
            .items():
        name_to_id[key.rsplit("_", 1)[0]] = oid
    text = raw[7:] if raw.startswith("```json") else raw
    text = text.strip().replace("\n", "").replace("'", '"')
    try:
        acts = E.load_json_preserving_order(text)
    except Exception:  # EAI counts any failure of its reader as a parsing error
        acts = None
    if not acts:
        return {"task": task, "verdict": "parse", "exec": False, "goal": False}
    if not E.check_no_hallucination_in_action(acts) or any(
            o not in name_to_id for d in acts for objs in d.values() for o in objs):
        return {"task": task, "verdict": "hallucination", "exec": False, "goal": False}
    script = []
    for d in acts:
        for name, objs in d.items():
            objs = [o for o in objs if o != ""]
            if len(objs) != E.valid_actions.get(name.upper(), ("", -1))[1]:
                return {"task": task, "verdict": "arguments", "exec": False, "goal": False}
            script.append(" ".join([f"[{name}]"] + [f"<{o}> ({name_to_id[o]})" for o in objs]))
    if script == gold:
        return {"task": task, "verdict": "gold", "exec": True, "goal": False}
    planner.reset()
    executable, history = True, []
    states = [copy.deepcopy(planner.env_state.to_dict())]
    for line in script:
        ok, info = planner.my_execute_primitive_action_eval(line)
        if not ok:
            code = TemporalOrderChecker(info, copy.deepcopy(states)).run_checker() \
                .get_error_type()
            if code != 4:
                executable = False
                break
        else:
            history.append(line)
            states.append(copy.deepcopy(planner.env_state.to_dict()))
    goal = bool(E.scene_evaluate_wID(planner.env_state.to_dict(), nodes, edges, CHARACTER_ID,
                                     action_seq=history, action_goals=actions_goals)[3])
    return {"task": task, "verdict": "executed" if executable else "runtime",
            "exec": executable, "goal": goal}


def _eai_job(job):
    outputs, task = job
    d = eai_verdict(job)
    d["model"] = model_name(outputs)
    return d


# Tables
###############################################################################


def _empty_argument_keys(raw: str) -> bool:
    """Whether an answer holds a ``"KEY": []`` pair (EAI's reader drops those steps)."""
    import re

    return re.search(r"[\"']\w+[\"']\s*:\s*\[\s*\]", raw) is not None


def disagreements(rows: list[dict], eai_rows: list[dict], outputs: dict[str, Path]) -> dict:
    """Per model: tasks where EAI's scorer and our flat run disagree on exec success, why."""
    flat = {(r["model"], r["task"]): r for r in rows if r["variant"] == "flat"}
    out: dict[str, dict[str, int]] = {}
    for e in eai_rows:
        r = flat.get((e["model"], e["task"]))
        if r is None or e["exec"] == r["exec"]:
            continue
        raw = load_outputs(outputs[e["model"]]).get(e["task"], "")
        last = r.get("last_failure") or {}
        if e["exec"]:
            if _empty_argument_keys(raw):
                why = "EAI executable, ours not: EAI's reader dropped a \"KEY\": [] step"
            elif last.get("sim_error") == "additional_step":
                why = "EAI executable, ours not: refused as an additional step (EAI goes on)"
            else:
                why = "EAI executable, ours not: other (" + failure_kind(r) + ")"
        else:
            if e["verdict"] == "hallucination" and any(
                    n in ("PLUGIN", "PLUGOUT") for n, _ in parse_answer(raw, True).steps):
                why = "ours executable, EAI not: PLUGIN/PLUGOUT outside EAI's action list"
            elif _empty_argument_keys(raw):
                why = "ours executable, EAI not: EAI's reader dropped a zero-argument step"
            else:
                why = f"ours executable, EAI not: EAI verdict {e['verdict']}"
        out.setdefault(e["model"], Counter())[why] += 1
    return {m: dict(c.most_common()) for m, c in out.items()}


def pct(n: int, d: int) -> float:
    return 100.0 * n / d if d else 0.0


def summarize(rows: list[dict], scored: set[str], eai_rows: list[dict]) -> list[dict]:
    """One summary row per model."""
    out = []
    for model in dict.fromkeys(r["model"] for r in rows):
        mine = [r for r in rows if r["model"] == model]
        by = {v: [r for r in mine if r["variant"] == v] for v in VARIANTS}
        n = len(by["flat"])
        flat_scored = [r for r in by["flat"] if r["task"] in scored]
        row = {
            "model": model, "tasks": n,
            "flat_exec": pct(sum(r["exec"] for r in by["flat"]), n),
            "flat_goal": pct(sum(r["goal"] for r in by["flat"]), n),
            "hecg_exec": pct(sum(r["exec"] for r in by["full"]), len(by["full"])),
            "hecg_goal": pct(sum(r["goal"] for r in by["full"]), len(by["full"])),
            "eai_tasks": len(flat_scored),
            "flat_exec_eai_tasks": pct(sum(r["exec"] for r in flat_scored), len(flat_scored)),
            "flat_goal_eai_tasks": pct(sum(r["goal"] for r in flat_scored), len(flat_scored)),
            "published": PUBLISHED.get(model),
        }
        row["lift"] = row["hecg_goal"] - row["flat_goal"]
        eai = [r for r in eai_rows if r["model"] == model and r["task"] in scored]
        if eai:
            row["eai_scorer"] = (pct(sum(r["exec"] for r in eai), len(eai)),
                                 pct(sum(r["goal"] for r in eai), len(eai)))
            row["eai_verdicts"] = dict(Counter(r["verdict"] for r in eai))
        out.append(row)
    return out


def failure_kind(r: dict) -> str:
    """What an episode that missed a goal ended on.

    A plan that ran to its end missed for its content; otherwise the EMC type (and the
    simulator's runtime class) of its last failed step.
    """
    if r["exec"]:
        return "plan ran to its end, goals unmet"
    last = r.get("last_failure")
    if not last:
        return "stopped without a failed step"
    kind = last["type"]
    if last.get("sim_error"):
        kind += f" / {last['sim_error']}"
    elif last.get("status") not in (None, "ok", "refused"):
        kind += f" / {last['status']}"
    return kind


def breakdown(rows: list[dict], variant: str) -> dict[str, dict[str, int]]:
    """Per model: episodes that missed a goal, by what they ended on."""
    out: dict[str, dict[str, int]] = {}
    for r in rows:
        if r["variant"] != variant or r["goal"]:
            continue
        out.setdefault(r["model"], Counter())[failure_kind(r)] += 1
    return {m: dict(c.most_common()) for m, c in out.items()}


def error_totals(rows: list[dict], variant: str) -> dict[str, dict[str, int]]:
    """Per model: failed steps by EMC type, over the episodes that missed a goal."""
    out: dict[str, Counter] = {}
    for r in rows:
        if r["variant"] != variant or r["goal"]:
            continue
        out.setdefault(r["model"], Counter()).update(r["errors_by_type"])
    return {m: dict(c.most_common()) for m, c in out.items()}


def answer_stats(outputs: list[Path], tasks: list[str]) -> dict[str, dict[str, int]]:
    """Per model: answers unreadable strictly, leniently, and empty."""
    out = {}
    for path in outputs:
        answers = load_outputs(path)
        strict = lenient = empty = 0
        for t in tasks:
            raw = answers.get(t, "")
            a, b = parse_answer(raw, strict=True), parse_answer(raw, strict=False)
            strict += a.error is not None
            lenient += b.error is not None
            empty += b.error is None and not b.steps
        out[model_name(path)] = {"unreadable_strict": strict, "unreadable_lenient": lenient,
                                 "empty": empty}
    return out


NOTES = """Reading the table:

- *EAI's scorer* (with `--eai`) is EAI's own code run on the same answers the way its
  published scorer read them (single quotes replaced, its regex reader, one id per class
  name); it reproduces the published figures. Our flat run differs from it on purpose where
  EAI's reader drops `"KEY": []` pairs (a zero-argument step, or an action whose object is
  missing, vanishes from the plan EAI scores), and because strict reading takes valid JSON
  only (single-quoted answers, all of mixtral's and most of gemini-1.0's, are parse errors;
  HECG's lenient reading repairs them). It also differs where the simulator refuses a step
  as unnecessary (an additional step: EAI goes on, our executor counts a failure when the
  step's expected outcome does not hold) and for PLUGIN / PLUGOUT, which our vocabulary has
  and EAI's action list lacks. See the section on tasks judged differently.
- Goal SR is ours (every node, edge and action goal); EAI's is lower for plans equal to
  the gold program (not goal-scored) and tasks with two or more edge goals (its check stops
  at the first matched one)."""


def f1(x: float) -> str:
    return f"{x:.1f}"


def markdown(summary: list[dict], stats: dict, fails: dict, errors: dict, meta: dict,
             disagree: dict | None = None) -> str:
    lines = ["# Recorded LLM plans: flat execution against HECG", "",
             f"Dataset: EAI VirtualHome action sequencing, {meta['tasks']} tasks per model, "
             f"seed 0, no faults, no LLM calls. `flat`: strict reading, stop at the first "
             f"failure. `HECG`: variant `full`, lenient reading, corrections L1-L3 (the "
             f"replanner reuses the recorded plan; it never reads the gold program). "
             f"Goal SR: every node, edge and action goal met (our checker). "
             f"EAI tasks: the {meta['eai_tasks']} tasks EAI scores (its gold test passes).",
             "", f"Generated by `{meta.get('command', 'python benchmarks/recorded_plans.py')}` "
             f"in {meta['wall_s']:.0f} s ({meta['workers']} workers).", ""]
    head = ["model", "flat exec SR %", "flat goal SR %", "HECG exec SR %", "HECG goal SR %",
            "lift (goal pts)", "flat exec / goal SR %, EAI tasks", "published exec / goal SR %"]
    with_eai = any("eai_scorer" in r for r in summary)
    if with_eai:
        head.append("EAI's scorer exec / goal SR %, EAI tasks")
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in summary:
        pub = r["published"]
        cells = [r["model"], f1(r["flat_exec"]), f1(r["flat_goal"]), f1(r["hecg_exec"]),
                 f1(r["hecg_goal"]), f"{r['lift']:+.1f}",
                 f"{f1(r['flat_exec_eai_tasks'])} / {f1(r['flat_goal_eai_tasks'])}",
                 f"{pub[0]} / {pub[1]}" if pub else "-"]
        if with_eai:
            e = r.get("eai_scorer")
            cells.append(f"{f1(e[0])} / {f1(e[1])}" if e else "-")
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", NOTES]
    lines += ["", "## Answers", "", "| model | unreadable (strict) | unreadable (lenient) | "
              "empty plan |", "|---|---|---|---|"]
    for m, s in stats.items():
        lines.append(f"| {m} | {s['unreadable_strict']} | {s['unreadable_lenient']} | "
                     f"{s['empty']} |")
    if with_eai:
        lines += ["", "## EAI's scorer verdicts (EAI tasks)", ""]
        for r in summary:
            if "eai_verdicts" in r:
                lines.append(f"- {r['model']}: " + ", ".join(
                    f"{k} {v}" for k, v in sorted(r["eai_verdicts"].items())))
    if disagree:
        lines += ["", "## Flat against EAI's scorer: tasks judged differently (EAI tasks)", "",
                  "EAI's reader keeps only `\"KEY\": [non-empty list]` pairs: a zero-argument "
                  "step (`\"STANDUP\": []`) and an action whose object is missing "
                  "(`\"TYPE\": []`) both vanish from the plan it scores. Our flat run keeps "
                  "both: the first runs, the second is refused for its argument count.", ""]
        for m, c in disagree.items():
            lines.append(f"- {m}: " + "; ".join(f"{k}: {v}" for k, v in c.items()))
    for variant, title in (("full", "HECG"), ("flat", "flat")):
        lines += ["", f"## Episodes that missed a goal ({title}), by their last failed step", ""]
        for m, c in fails[variant].items():
            lines.append(f"- {m} ({sum(c.values())}): " +
                         ", ".join(f"{k} {v}" for k, v in c.items()))
        lines += ["", f"Failed steps by EMC type in those episodes ({title}):", ""]
        for m, c in errors[variant].items():
            lines.append(f"- {m}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    return "\n".join(lines) + "\n"


def print_table(summary: list[dict]) -> None:
    cols = ["model", "flat exec", "flat goal", "HECG exec", "HECG goal", "lift",
            "flat@EAI exec/goal", "published", "EAI scorer"]
    rows = []
    for r in summary:
        pub, e = r["published"], r.get("eai_scorer")
        rows.append([r["model"], f1(r["flat_exec"]), f1(r["flat_goal"]), f1(r["hecg_exec"]),
                     f1(r["hecg_goal"]), f"{r['lift']:+.1f}",
                     f"{f1(r['flat_exec_eai_tasks'])}/{f1(r['flat_goal_eai_tasks'])}",
                     f"{pub[0]}/{pub[1]}" if pub else "-",
                     f"{f1(e[0])}/{f1(e[1])}" if e else "-"])
    widths = [max(len(c), *(len(x[i]) for x in rows)) for i, c in enumerate(cols)]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
    for x in rows:
        print("  ".join(v.ljust(w) for v, w in zip(x, widths, strict=True)))


# Main
###############################################################################


def pick_model(name: str, known) -> str:
    """The model ``name`` stands for: itself, or the one model whose name starts with it.

    >>> known = ["gpt-4-turbo-2024-04-09", "cohere-command-r", "cohere-command-r-plus"]
    >>> pick_model("gpt-4-turbo", known), pick_model("cohere-command-r", known)
    ('gpt-4-turbo-2024-04-09', 'cohere-command-r')
    >>> pick_model("cohere", known)
    Traceback (most recent call last):
    ...
    ValueError: model 'cohere' could be cohere-command-r, cohere-command-r-plus
    """
    if name in known:
        return name
    starts = [k for k in known if k.startswith(name)]
    if len(starts) == 1:
        return starts[0]
    if starts:
        raise ValueError(f"model {name!r} could be {', '.join(sorted(starts))}")
    raise ValueError(f"unknown model {name!r}; choose from {', '.join(known)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DATA, help="the dataset folder")
    ap.add_argument("--models", default=None, help="comma-separated model names (default all)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N tasks")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--eai", action="store_true", help="also run EAI's own scorer (slow)")
    ap.add_argument("--md", type=Path, default=Path("recorded_plans.md"),
                    help="the markdown tables (default: recorded_plans.md in the working folder)")
    ap.add_argument("--json", type=Path, default=Path("recorded_plans.json"),
                    help="the run's episodes and figures (default: recorded_plans.json in the "
                         "working folder)")
    ap.add_argument("--from-json", type=Path, default=None,
                    help="render the tables of an earlier run's JSON instead of running")
    args = ap.parse_args(argv)
    logging.disable(logging.CRITICAL)   # EAI's scorer logs every step
    if args.limit is not None and args.limit < 1:
        ap.error("--limit must be at least 1")
    prompts = args.data / "helm_prompts.json"
    outputs = sorted((args.data / "outputs").glob("*_outputs.json"))
    if not outputs or not prompts.is_file():
        ap.error(f"no outputs/*_outputs.json or helm_prompts.json under {args.data}")
    if args.models:
        wanted = [m.strip() for m in args.models.split(",") if m.strip()]
        known = {model_name(p): p for p in outputs}
        try:
            outputs = [known[pick_model(m, known)] for m in wanted]
        except ValueError as exc:
            ap.error(str(exc))
    by_model = {model_name(p): p for p in outputs}
    if args.from_json is not None:
        return render(json.loads(args.from_json.read_text()), by_model, args.md)
    tasks = task_ids()[: args.limit]
    t0 = time.perf_counter()
    jobs = [(str(o), str(prompts), t, v) for o in outputs for t in tasks for v in VARIANTS]
    eai_jobs = [(str(o), t) for o in outputs for t in tasks] if args.eai else []
    ctx = mp.get_context("fork")
    done = 0
    rows: list[dict] = []
    eai_rows: list[dict] = []
    with ctx.Pool(args.workers) as pool:
        for res in pool.imap(run_one, jobs, chunksize=8):
            rows.append(res)
            done += 1
            if done % 500 == 0:
                print(f"  {done}/{len(jobs)} episodes ({time.perf_counter() - t0:.0f} s)",
                      file=sys.stderr)
        scored = {t for t, ok in zip(tasks, pool.map(eai_gold_test, tasks, chunksize=16),
                                     strict=True) if ok}
        if eai_jobs:
            eai_rows = pool.map(_eai_job, eai_jobs, chunksize=8)
    wall = time.perf_counter() - t0
    command = " ".join(["python benchmarks/recorded_plans.py",
                        *(sys.argv[1:] if argv is None else argv)])
    meta = {"command": command, "tasks": len(tasks), "eai_tasks": len(scored),
            "workers": args.workers,
            "wall_s": wall, "data": str(args.data), "scored_tasks": sorted(scored),
            "answers": answer_stats(outputs, tasks)}
    data = {"meta": meta, "episodes": rows, "eai": eai_rows}
    render(data, by_model, args.md)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(data, indent=1))
    print(f"wrote {args.json} ({wall:.0f} s)")
    return 0


def render(data: dict, outputs: dict[str, Path], md: Path) -> int:
    """Print the tables of a run and write them as markdown."""
    meta, rows, eai_rows = data["meta"], data["episodes"], data.get("eai") or []
    scored = set(meta["scored_tasks"])
    summary = summarize(rows, scored, eai_rows)
    fails = {v: breakdown(rows, v) for v in VARIANTS}
    errors = {v: error_totals(rows, v) for v in VARIANTS}
    disagree = disagreements(rows, eai_rows, outputs) if eai_rows else None
    data.update(summary=summary, failures=fails, errors=errors, disagreements=disagree)
    print_table(summary)
    print()
    for m, c in fails["full"].items():
        print(f"{m}: HECG missed {sum(c.values())}: " +
              ", ".join(f"{k} {v}" for k, v in list(c.items())[:6]))
    md.parent.mkdir(parents=True, exist_ok=True)
    md.write_text(markdown(summary, meta["answers"], fails, errors, meta, disagree))
    print(f"\nwrote {md}")
    return 0


if __name__ == "__main__":
    run(main)
