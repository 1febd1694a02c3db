"""Recorded Phi (hecg export phi, --phi) and the answer cache across a bench's workers."""

from __future__ import annotations

import hashlib
import json

import pytest

from hecg.cli.main import main
from hecg.records.results import comparable
from hecg.research.bench import bench
from tests.hecg.cli_helpers import hecg, one_error_line
from tests.hecg.llm_answers import Recorded
from tests.hecg.ollama_server import OllamaTestServer

TASKS, SEEDS = ["27_2", "3_1"], [1, 2, 3, 4]
#: what a run with the model and one with its recorded Phi may differ in: the model calls
LLM_FIELDS = ("key", "llm_calls", "llm_tokens", "llm_cached", "phi_missing")


class Varied(Recorded):
    """Gold plans, and Phi ratings that differ by option (a digest of its line)."""

    def __call__(self, messages, fmt):
        if isinstance(fmt, dict) and "option1" in fmt.get("properties", {}):
            lines = dict(ln.split(": ", 1) for ln in messages[-1]["content"].splitlines()
                         if ln.startswith("option"))
            return json.dumps({k: hashlib.sha256(lines.get(k, "").encode()).digest()[0] % 11
                               for k in fmt["properties"]})
        return super().__call__(messages, fmt)


@pytest.fixture
def varied():
    with OllamaTestServer(models=["m:latest"], answer=Varied()) as srv:
        yield srv


def _same(rows):
    return sorted(json.dumps({k: v for k, v in comparable(r).items() if k not in LLM_FIELDS},
                              sort_keys=True) for r in rows)


def _chats(srv) -> int:
    return sum(1 for path, _ in srv.requests if path == "/api/chat")


def test_bench_twice_then_from_recorded_phi(tmp_path, varied, fresh_backends):
    llm = {"llm": "ollama:m", "ollama_host": varied.host,
           "llm_cache": str(tmp_path / "answers.sqlite")}
    cold = bench(TASKS, ["full"], SEEDS, [0.4], workers=2, session_dir=tmp_path / "s",
                 llm=llm)
    # a prompt met again in another episode is answered by the cache already
    assert cold["llm"]["by_model"] > 0
    assert cold["llm"]["by_model"] + cold["llm"]["by_cache"] == cold["llm"]["calls"]
    asked = _chats(varied)
    warm = bench(TASKS, ["full"], SEEDS, [0.4], workers=2, llm=llm)
    assert warm["llm"] == {**cold["llm"], "by_cache": cold["llm"]["calls"], "by_model": 0}
    assert _chats(varied) == asked                     # no call reached the model
    assert sorted(map(json.dumps, map(comparable, warm["episodes"]))) == \
        sorted(map(json.dumps, map(comparable, cold["episodes"])))
    phis = {s["Phi"] for r in cold["episodes"] for s in _scores(r, tmp_path / "s")}
    assert len(phis) > 2                               # the ratings tell options apart

    out = tmp_path / "phi.jsonl"
    assert main(["export", "phi", str(tmp_path / "s"), "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert json.loads(lines[0])["format"] == "hecg-phi" and len(lines) > 2
    replayed = bench(TASKS, ["full"], SEEDS, [0.4], workers=2,
                     llm={"llm": "none", "phi": str(out)})
    assert replayed["llm"] == {"calls": 0, "by_cache": 0, "by_model": 0, "phi_missing": 0}
    assert _same(replayed["episodes"]) == _same(cold["episodes"])
    assert _chats(varied) == asked

    # a file that lacks a context: Phi = 0 there, and counted
    (tmp_path / "less.jsonl").write_text("\n".join(lines[:1] + lines[2:]) + "\n")
    fewer = bench(TASKS, ["full"], SEEDS, [0.4], llm={"llm": "none",
                                                      "phi": str(tmp_path / "less.jsonl")})
    assert fewer["llm"]["phi_missing"] > 0
    assert sum(v["phi_missing"] for v in fewer["variants"].values()) == \
        fewer["llm"]["phi_missing"]


def _scores(row, folder):
    for f in folder.glob("*.jsonl"):
        for ln in f.read_text().splitlines()[1:]:
            rec = json.loads(ln)
            for s in (rec.get("event") or {}).get("scores") or []:
                if s.get("admissible"):
                    yield s


def test_a_bad_phi_file_is_one_line(tmp_path):
    bad = tmp_path / "phi.jsonl"
    bad.write_text('{"format": "something"}\n')
    assert "not a recorded-Phi file" in one_error_line(
        hecg("run", "--task", "27_2", "--phi", bad, "--no-session", "-q", cwd=tmp_path))
    bad.write_text('{"format": "hecg-phi", "version": 1}\n{"context": {"options": [1]}, '
                   '"phi": [7]}\n')
    assert "line 2 is not a recorded Phi" in one_error_line(
        hecg("bench", "--limit", "1", "--phi", bad, "--no-sessions", cwd=tmp_path))
    assert "is not a file" in one_error_line(
        hecg("run", "--task", "27_2", "--phi", tmp_path / "none.jsonl", "-q", cwd=tmp_path))
