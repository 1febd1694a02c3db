"""What an answer from the LLM answer cache costs, against the model's own time.

    python benchmarks/llm_cache_speed.py [--rows 2000] [--sessions DIR]

Fills a fresh cache with ``--rows`` answers of a Phi call's size, then times ``get`` of
rows it holds and of rows it does not (the median of five passes over every row), and
``put``. With ``--sessions``, prints beside it the median latency of the Phi calls the
model answered in those sessions (the cost a cache hit saves).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hecg.llm.base import ChatResult  # noqa: E402
from hecg.llm.cache import AnswerCache, request_text  # noqa: E402


def _req(i: int) -> str:
    text = ("Task: 6_1 Relax on sofa\nThe robot did: [WALK] <television> (410)\nIt failed: "
            f"PerceptionMismatch (wrong_instance), {i} time(s) at this step.\nOptions:\n"
            + "\n".join(f"option{k}: use another object: [WALK] <tv> ({k})" for k in range(5)))
    return request_text({"backend": "embedded", "model": "gemma3", "digest": "0" * 64},
                        "chat", {"messages": [{"role": "user", "content": text}],
                                 "max_tokens": 96, "temperature": 0.0, "schema": None})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=2000)
    ap.add_argument("--sessions", type=Path, default=None)
    args = ap.parse_args(argv)
    cache = AnswerCache(Path(tempfile.mkdtemp()) / "answers.sqlite")
    reqs = [_req(i) for i in range(args.rows)]
    t0 = time.perf_counter()
    for r in reqs:
        cache.put(r, ChatResult('{"option1": 7, "option2": 3}', "embedded:gemma3", 30.0, 120,
                                20, "stop"))
    put_ms = (time.perf_counter() - t0) / args.rows * 1e3
    hits, misses = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        for r in reqs:
            cache.get(r)
        hits.append((time.perf_counter() - t0) / args.rows * 1e3)
        t0 = time.perf_counter()
        for r in reqs:
            cache.get(r + " ")
        misses.append((time.perf_counter() - t0) / args.rows * 1e3)
    print(f"rows {args.rows}: put {put_ms:.3f} ms, get (hit) {statistics.median(hits):.3f} ms, "
          f"get (miss) {statistics.median(misses):.3f} ms (median of 5 passes)")
    if args.sessions is not None:
        from benchmarks.phi_worth import decisions

        _, calls = decisions(args.sessions, None)
        lat = [float(c["latency_s"]) for c in calls if c.get("source", "model") == "model"]
        if lat:
            med = statistics.median(lat)
            print(f"Phi calls the model answered in {args.sessions}: {len(lat)}, median "
                  f"{med:.1f} s: a hit is {med * 1e3 / statistics.median(hits):,.0f} times "
                  f"cheaper")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
