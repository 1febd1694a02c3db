"""The answer cache of every model call (hecg.llm.cache): keys, processes, damaged files."""

from __future__ import annotations

import json
import multiprocessing as mp
import sqlite3

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.llm.base import ChatResult
from hecg.llm.cache import (
    AnswerCache,
    CachedBackend,
    LLMCacheError,
    default_path,
    open_cache,
    request_text,
)
from hecg.llm.ollama_backend import OllamaBackend
from hecg.records.results import comparable
from tests.hecg.cli_helpers import hecg, one_error_line

MSG = [{"role": "user", "content": "rate"}]


def _req(i: int, digest: str = "d1") -> str:
    return request_text({"backend": "t", "digest": digest}, "chat", {"messages": MSG, "i": i})


def test_default_is_under_xdg_cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_path() == tmp_path / "hecg" / "llm-answers.sqlite"
    assert open_cache(None).path == default_path()
    assert open_cache("off") is None


def test_answers_are_served_for_their_own_key_only(tmp_path):
    c = AnswerCache(tmp_path / "c.sqlite")
    c.put(_req(1), ChatResult("one", "m", 0.5, 10, 2, "stop"))
    c.put(_req(2), ChatResult("two", "m", 0.25, 11, 3, "stop"))
    assert c.get(_req(1)).text == "one" and c.get(_req(2)).text == "two"
    assert c.get(_req(1, digest="d2")) is None          # another model's weights
    assert c.get(_req(3)) is None
    hit = c.get(_req(2))
    assert (hit.tokens_in, hit.tokens_out, hit.latency_s, hit.source) == (11, 3, 0.25, "cache")
    c.put(_req(1), ChatResult("other", "m", 0.1))        # the first answer kept stays
    assert c.get(_req(1)).text == "one"
    assert len(c) == 2


def test_a_tampered_row_is_never_served(tmp_path, caplog):
    path = tmp_path / "c.sqlite"
    c = AnswerCache(path)
    c.put(_req(1), ChatResult("right", "m", 0.5))
    con = sqlite3.connect(path)
    con.execute("UPDATE answers SET answer = 'wrong'")
    con.commit()
    con.close()
    with caplog.at_level("WARNING", logger="hecg.llm.cache"):
        assert c.get(_req(1)) is None
        assert c.get(_req(1)) is None
    assert len([r for r in caplog.records if r.name == "hecg.llm.cache"]) == 1   # one warning


def _fill(path: str, worker: int, n: int) -> None:
    c = AnswerCache(path)
    for i in range(n):
        k = i if i % 4 == 0 else 1000 * worker + i       # a quarter of the keys shared
        # the answer names its key, so a row served for another key shows
        c.put(_req(k), ChatResult(f"answer to {k}", "m", 0.01))
        if c.get(_req(k)).text != f"answer to {k}":
            raise SystemExit(3)
    if c.broken:
        raise SystemExit(4)


def test_four_processes_fill_one_cache_at_once(tmp_path):
    path = str(tmp_path / "shared.sqlite")
    AnswerCache(path)                      # made here; the workers open it at once
    n = 120
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_fill, args=(path, w, n)) for w in range(1, 5)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    c = AnswerCache(path)
    shared = [i for i in range(n) if i % 4 == 0]
    own = [1000 * w + i for w in range(1, 5) for i in range(n) if i % 4]
    assert len(c) == len(shared) + len(own)                      # every answer kept
    for k in shared + own:
        assert c.get(_req(k)).text == f"answer to {k}"            # each for its own key


def _filled(path, rows: int = 300) -> None:
    c = AnswerCache(path)
    for i in range(rows):
        c.put(_req(i), ChatResult("x" * 500, "m", 0.1))
    c._conn.close()


def test_truncated_foreign_and_text_files_are_refused_in_one_line(tmp_path):
    good = tmp_path / "good.sqlite"
    _filled(good)
    cut = tmp_path / "cut.sqlite"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE answers (key TEXT, answer TEXT)")
    con.commit()
    con.close()
    text = tmp_path / "notes.txt"
    text.write_text("hello\n")
    for path, why in [(cut, "damaged answer cache"), (other, "not an hecg answer cache"),
                      (text, "not an SQLite file")]:
        with pytest.raises(LLMCacheError, match=why):
            AnswerCache(path)
    before = cut.read_bytes()
    proc = hecg("run", "--task", "27_2", "--llm", "embedded", "--llm-cache", cut,
                "--no-session", "-q", cwd=tmp_path)
    assert "damaged answer cache" in one_error_line(proc)
    assert cut.read_bytes() == before                            # left as it was


def test_a_foreign_default_cache_is_ignored_with_one_warning(tmp_path, monkeypatch, server,
                                                             fresh_backends):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    default_path().parent.mkdir(parents=True)
    default_path().write_text("someone else's file\n")
    proc = hecg("run", "--task", "27_2", "--planner", "llm", "--llm", "ollama:m",
                "--ollama-host", server.host, "--no-session", "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    warnings = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(warnings) == 1 and warnings[0].startswith("hecg: warning:"), proc.stderr
    assert "Traceback" not in proc.stderr
    assert default_path().read_text() == "someone else's file\n"


def test_cached_backend_asks_the_server_once_per_key(tmp_path, server, fresh_backends):
    be = CachedBackend(OllamaBackend("m", server.host, timeout=5), AnswerCache(tmp_path / "c"))
    schema = {"type": "object", "properties": {"option1": {"type": "integer"}}}
    first = be.chat(MSG, schema, max_tokens=40)
    chats = sum(1 for path, _ in server.requests if path == "/api/chat")
    again = be.chat(MSG, schema, max_tokens=40)
    assert (first.source, again.source) == ("model", "cache") and again.text == first.text
    assert sum(1 for path, _ in server.requests if path == "/api/chat") == chats
    other = be.chat(MSG, schema, max_tokens=41)          # other settings: another key
    hot = be.chat(MSG, schema, max_tokens=40, temperature=0.5)
    assert (other.source, hot.source) == ("model", "model")
    server.models = ["m2:latest"]                        # the model is gone: its digest too
    fresh = CachedBackend(OllamaBackend("m", server.host, timeout=5), be.cache)
    assert fresh.identity() is None


def test_episodes_record_who_answered_and_give_the_same_results(tmp_path, server,
                                                               fresh_backends):
    cfg = dict(task_id="27_2", variant="full", seed=3, fault_rate=0.4, planner="llm",
               llm="ollama:m", ollama_host=server.host, llm_cache=str(tmp_path / "c.sqlite"))
    cold = run_episode(EpisodeConfig(**cfg), tmp_path / "s1")
    chats = sum(1 for path, _ in server.requests if path == "/api/chat")
    warm = run_episode(EpisodeConfig(**cfg), tmp_path / "s2")
    assert sum(1 for path, _ in server.requests if path == "/api/chat") == chats
    assert cold.llm_calls > 0 and cold.llm_cached == 0 and warm.llm_cached == warm.llm_calls
    assert comparable(cold.to_json()) == comparable(warm.to_json())
    header = json.loads((tmp_path / "s2").glob("*.jsonl").__next__().read_text()
                        .splitlines()[0])
    assert {c["source"] for c in header["llm_calls"]} == {"cache"}
