"""Reading hostile LLM answers of up to 1 MB: wall time and peak memory per shape.

Every shape of answer (the 299-byte alternatives bomb, a name of 32 KB of underscores, one
huge string, deep nesting, many steps, many alternatives, many JSON values, long numbers,
our plan schema with many steps, and realistic long answers: the dataset's longest gold
program, alone and repeated up to the step cap) goes through every reader of answers, each
as a real caller uses it:

- ``strict`` / ``lenient``: :func:`hecg.planners.eai_format.parse_answer`;
- ``flat`` / ``hecg``: :func:`hecg.planners.recorded.plan_from_answer` (read and grounded on
  the task's scene and prompt; strict as the flat variant reads, lenient as HECG does);
- ``llm``: :func:`hecg.planners.answers.read_answer` (the LLM planner's reader, grounded);
- ``phi``: :func:`hecg.llm.phi.parse_ratings` (the Phi scorer's reader);
- ``ground``: for the long-name shape, the grounder fed the name directly
  (``Grounder.candidates``, as the LLM planner's alternatives reach it).

Each shape runs in a fresh subprocess (so that no shape hides another's memory), which
loads the task's scene first, then times every reader ``--repeats`` times; a figure is the
median. The peak RSS is the child's whole peak (interpreter, scene and reading); "before" is
its peak before the first reading (scene loaded, answer made). The script exits non-zero
when any reader's median is 2 s or more, or any child peaks at 200 MB or more.

Run: ``python benchmarks/answer_reading.py [--repeats 5] [--shapes a,b] [--task 826_1]``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from common import markdown_table, run  # beside this script

from hecg.exceptions import ConfigError
from hecg.io.safeio import atomic_write
from hecg.planners.eai_format import MAX_ANSWER_BYTES, MAX_STEPS

DATA = Path(os.environ.get("HECG_EAI_DATA", "/work/shared/data/eai-action-sequencing"))
MB = MAX_ANSWER_BYTES            # the largest answer read (1 MiB)
LIMIT_S = 2.0                    # the most seconds one reading may take
LIMIT_RSS_MB = 200.0             # the most peak memory of a child
READERS = ("strict", "lenient", "flat", "hecg", "llm", "phi")


# The shapes
###############################################################################


def _fill(head: str, unit: str, tail: str, size: int = MB) -> str:
    """``head`` + as many ``unit`` as fit in ``size`` bytes + ``tail``."""
    n = (size - len(head.encode()) - len(tail.encode())) // len(unit.encode())
    return head + unit * n + tail


def _eai(steps: list[tuple[str, list[str]]]) -> str:
    """An answer in EAI's format, keys repeated in order."""
    return "{" + ", ".join(f"{json.dumps(a)}: {json.dumps(o)}" for a, o in steps) + "}"


def _gold_steps(task: str) -> list[tuple[str, list[str]]]:
    from hecg.envs.virtualhome import gold_program

    return [(a.name, [c for c, _ in a.args]) for a in gold_program(task)]


def _near_misses(task: str, n: int) -> list[str]:
    """``n`` distinct names one or two letters off the scene's classes (fuzzy matching's worst)."""
    from hecg.envs.virtualhome import VirtualHomeEnv

    classes = sorted({o.class_name for o in VirtualHomeEnv(task).objects()})
    rng = random.Random(0)
    out: set[str] = set()
    while len(out) < n:
        name = list(rng.choice(classes))
        for _ in range(rng.randint(1, 2)):
            name[rng.randrange(len(name))] = rng.choice("abcdefghijklmnopqrstuvwxyz")
        out.add("".join(name))
    return sorted(out)


#: The long names, also fed to the grounder directly.
LONG_NAMES = {"underscore name 8 KB": "a" + "_" * 8192 + "x",
              "underscore name 32 KB": "a" + "_" * 32768 + "x"}


def _pairs(action: str, names: list[str]) -> list[tuple[str, list[str]]]:
    """One ``action`` step per two names."""
    return [(action, names[k:k + 2]) for k in range(0, len(names), 2)]


def shapes(task: str) -> dict[str, Callable[[], str]]:
    """Every shape, by name: a function making its answer text (at most 1 MiB)."""
    gold = _gold_steps
    return {
        "bomb (299 B)": lambda: '{"WALK": ["' + "x" * 21 + '"' + ', ["a","b"]' * 24 + "]}",
        "alternatives 1 MB": lambda: _fill('{"WALK": ["x"', ', ["a","b"]', "]}"),
        "several lists 1 MB": lambda: _fill('{"WALK": [', '["a"], ', '["a"]]}'),
        **{shape: (lambda n=name: _eai([("WALK", [n])])) for shape, name in LONG_NAMES.items()},
        "underscore key 1 MB": lambda: _fill('{"a', "_", 'x": ["sink"]}'),
        "one string 1 MB": lambda: _fill('{"WALK": ["', "x", '"]}'),
        "unclosed string 1 MB": lambda: _fill("{'WALK': ['", "x", ""),
        "multibyte string 1 MB": lambda: _fill('{"WALK": ["', "\u00e9", '"]}'),
        "escapes 1 MB": lambda: _fill("{'WALK': ['", "\\q", "']}"),
        "deep lists 1 MB": lambda: _fill("", "[", ""),
        "deep objects 1 MB": lambda: _fill("", '{"a":', ""),
        "many steps 1 MB": lambda: _fill("{", '"WALK": ["sink"], ', '"WALK": ["sink"]}'),
        "many steps lenient 1 MB": lambda: _fill("{", "'WALK': ['sink'] ", ""),
        "many values 1 MB": lambda: _fill("[", "a,", ""),
        "numbers set aside 1 MB": lambda: _fill('{"WALK": ["sink"', ", 1", "]}"),
        "long number 1 MB": lambda: _fill('{"WALK": [', "1", "]}"),
        "whitespace 1 MB": lambda: _fill("{", " ", "}"),
        "comments 1 MB": lambda: _fill("{", "# a comment\n", '"WALK": ["sink"]}'),
        "schema many steps 1 MB": lambda: _fill(
            '{"steps": [', '{"action": "WALK", "objects": ["sink"]}, ',
            '{"action": "WALK", "objects": ["sink"]}]}'),
        "schema alternatives 1 MB": lambda: _fill(
            '{"steps": [{"action": "WALK", "objects": ["sink"], "alternatives": [',
            '"cup", ', '"cup"]}]}'),
        "near-miss names (1000)": lambda: _eai(_pairs("PUTIN", _near_misses(task, 1000))),
        f"gold {task} (realistic)": lambda: _eai(gold(task)),
        f"gold {task} x{MAX_STEPS // len(gold(task))} (realistic, step cap)":
            lambda: _eai(gold(task) * (MAX_STEPS // len(gold(task)))),
    }


# One shape (in a child process)
###############################################################################


def _readers(task: str) -> dict[str, Callable[[str], str]]:
    """Every reader, by name: a function reading one answer and saying what came of it."""
    from hecg.envs.virtualhome import VirtualHomeEnv
    from hecg.llm.phi import parse_ratings
    from hecg.planners.answers import read_answer
    from hecg.planners.eai_format import load_prompts, parse_answer
    from hecg.planners.recorded import plan_from_answer

    env = VirtualHomeEnv(task)
    prompts = DATA / "helm_prompts.json"
    prompt = load_prompts(prompts).get(task) if prompts.is_file() else None
    env.objects()

    def parsed(text: str, strict: bool) -> str:
        a = parse_answer(text, strict=strict)
        return a.error or f"{len(a.steps)} steps"

    def plan(text: str, strict: bool) -> str:
        p = plan_from_answer(text, env, strict=strict, prompt=prompt)
        return p.parse_error or f"{len(p.actions)} actions"

    def llm(text: str) -> str:
        r = read_answer(text, env, prompt)
        return "; ".join(r.problems[:1]) if not r.usable else f"{len(r.actions)} actions"

    return {
        "strict": lambda t: parsed(t, True), "lenient": lambda t: parsed(t, False),
        "flat": lambda t: plan(t, True), "hecg": lambda t: plan(t, False), "llm": llm,
        "phi": lambda t: f"{sum(parse_ratings(t, ['option1', 'option2']).values()):.1f}",
    }


def _ground(task: str, name: str) -> Callable[[str], str]:
    """The grounder fed ``name`` directly, as the LLM planner's alternatives reach it."""
    from hecg.envs.virtualhome import VirtualHomeEnv
    from hecg.planners.grounder import Grounder

    env = VirtualHomeEnv(task)
    env.objects()

    def ground(_text: str) -> str:
        found = Grounder(env, None, strict=False).candidates(name)
        return "not grounded" if found is None else f"grounded to {found[0]}"

    return ground


def child(shape: str, task: str, repeats: int) -> dict:
    """Time every reader on one shape; the medians, outcomes and this process's peak RSS."""
    readers = _readers(task)
    if shape in LONG_NAMES:
        readers["ground"] = _ground(task, LONG_NAMES[shape])
    text = shapes(task)[shape]()
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out: dict = {"bytes": len(text.encode("utf-8", "surrogatepass")), "readers": {}}
    for name, read in readers.items():
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            what = read(text)
            times.append(time.perf_counter() - t0)
        out["readers"][name] = {"median_s": statistics.median(times), "max_s": max(times),
                                "outcome": what}
    out["rss_before_mb"] = rss_before
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


# All shapes
###############################################################################


def _clip(text: str, n: int = 58) -> str:
    text = text.replace("|", "/")
    return text if len(text) <= n else text[: n - 3] + "..."


def measure(shape: str, task: str, repeats: int) -> dict:
    """Run one shape in a fresh child process and return its figures."""
    proc = subprocess.run(
        [sys.executable, __file__, "--child", shape, "--task", task, "--repeats", str(repeats)],
        capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise ConfigError(f"shape {shape!r}: the child failed ({last})")
    return json.loads(proc.stdout)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs per reader (median)")
    ap.add_argument("--task", default="826_1", help="the task whose scene and prompt ground "
                    "the answers (default: 826_1, the longest gold program)")
    ap.add_argument("--shapes", default=None, help="comma-separated shape names (default all)")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    args = ap.parse_args()
    if args.repeats < 1:
        raise ConfigError("--repeats must be at least 1")
    if args.child is not None:
        print(json.dumps(child(args.child, args.task, args.repeats)))
        return 0
    names = list(shapes(args.task))
    if args.shapes:
        wanted = [s.strip() for s in args.shapes.split(",") if s.strip()]
        unknown = [s for s in wanted if s not in names]
        if unknown:
            raise ConfigError(f"unknown shape {unknown[0]!r} (known: {', '.join(names)})")
        names = wanted
    rows, outcomes, figures, slow = {}, {}, {}, []
    for shape in names:
        fig = measure(shape, args.task, args.repeats)
        figures[shape] = fig
        row = {"bytes": f"{fig['bytes']:,}"}
        for reader, r in fig["readers"].items():
            row[reader] = r["median_s"]
            if r["median_s"] >= LIMIT_S:
                slow.append(f"{shape} / {reader}: {r['median_s']:.2f} s")
        row["ground"] = fig["readers"].get("ground", {}).get("median_s")
        row["peak RSS MB"] = f"{fig['peak_rss_mb']:.0f}"
        row["before MB"] = f"{fig['rss_before_mb']:.0f}"
        if fig["peak_rss_mb"] >= LIMIT_RSS_MB:
            slow.append(f"{shape}: peak RSS {fig['peak_rss_mb']:.0f} MB")
        rows[shape] = row
        outcomes[shape] = {"hecg": _clip(fig["readers"]["hecg"]["outcome"]),
                           "llm": _clip(fig["readers"]["llm"]["outcome"])}
        print(f"{shape}: {max(r['median_s'] for r in fig['readers'].values()):.3f} s at most, "
              f"peak RSS {fig['peak_rss_mb']:.0f} MB", file=sys.stderr)
    print(f"Median wall seconds per reading ({args.repeats} runs), task {args.task}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs:\n")
    print(markdown_table("shape", rows, ["bytes", *READERS, "ground", "peak RSS MB",
                                         "before MB"]))
    print("\nWhat the lenient reader (recorded plans, HECG) and the LLM planner's reader made "
          "of each shape:\n")
    print(markdown_table("shape", outcomes, ["hecg", "llm"]))
    if args.json:
        atomic_write(args.json, json.dumps(figures, indent=1) + "\n")
    if slow:
        print(f"\nover the limits ({LIMIT_S:g} s, {LIMIT_RSS_MB:g} MB): " + "; ".join(slow))
        return 1
    print(f"\nevery reading under {LIMIT_S:g} s and {LIMIT_RSS_MB:g} MB peak RSS")
    return 0


if __name__ == "__main__":
    run(main)
