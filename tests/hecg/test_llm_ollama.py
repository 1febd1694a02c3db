"""The Ollama backend, with the official client, against the test server's wire format."""

from __future__ import annotations

import json

import pytest

from hecg.exceptions import LLMError, LLMModelMissingError, LLMTimeoutError, LLMUnavailableError
from hecg.llm import embedded
from hecg.llm.ollama_backend import OllamaBackend, probe, resolve_host
from hecg.llm.select import parse_spec, select_backend
from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg, one_error_line

DEAD = "127.0.0.1:9"
MSG = [{"role": "user", "content": "plan the task please"}]


pytestmark = pytest.mark.usefixtures("fresh_backends")


def backend(srv, **kw) -> OllamaBackend:
    kw.setdefault("timeout", 2.0)
    kw.setdefault("backoff", 0.01)
    return OllamaBackend("m", host=srv.host, **kw)


@pytest.mark.parametrize("stream", [False, True])
def test_chat_structured_answer_and_accounting(server, stream):
    schema = {"type": "object", "properties": {"steps": {"type": "array"}}}
    r = backend(server, stream=stream).chat(MSG, schema, max_tokens=64)
    assert json.loads(r.text)["steps"][0]["action"] == "WALK"
    assert r.model == "ollama:m" and r.done_reason == "stop"
    assert r.tokens_in == 4 and r.tokens_out >= 1 and r.latency_s > 0
    body = server.chat_requests()[-1]
    assert body["format"] == schema and body["stream"] is stream
    assert body["options"]["num_predict"] == 64 and body["options"]["temperature"] == 0.0


def test_embed_show_and_tags(server):
    b = backend(server)
    vecs = b.embed(["cup", "sink"])
    assert len(vecs) == 2 and len(vecs[0]) == 8 and vecs[0] != vecs[1]
    assert b.show()["details"]["format"] == "gguf"
    assert probe(server.host) and not probe(DEAD, timeout=0.2)


def test_failures_are_one_clear_error_each(server):
    with pytest.raises(LLMUnavailableError, match="ollama serve"):
        OllamaBackend("m", host=DEAD, timeout=1).chat(MSG)
    server.missing = True
    with pytest.raises(LLMModelMissingError, match="ollama pull m"):
        backend(server).chat(MSG)
    server.missing, server.status = False, 500
    with pytest.raises(LLMError, match="HTTP 500 after 3 attempts"):
        backend(server).chat(MSG)
    server.status, server.slow = None, 1.5
    with pytest.raises(LLMTimeoutError, match="within 0.5 s"):
        backend(server, timeout=0.5, retries=1).chat(MSG)
    server.slow, server.cut = 0.0, 2
    for stream in (False, True):
        with pytest.raises(LLMError, match="cut its answer short"):
            backend(server, stream=stream).chat(MSG)


def test_transient_errors_are_retried(server):
    server.status, server.fail_first = 503, 2
    r = backend(server, retries=2).chat(MSG)
    assert r.text and len(server.chat_requests()) == 3


def test_selection(server, monkeypatch):
    assert parse_spec("ollama:m") == ("ollama", "m")
    monkeypatch.setenv("OLLAMA_HOST", server.host)
    assert resolve_host(None) == server.host
    auto = select_backend(None)
    assert auto.name == "ollama:m:latest"          # the first model the server lists
    assert select_backend(None, model="m").name == "ollama:m"
    with pytest.raises(LLMModelMissingError):       # checked up front
        select_backend("ollama:other")
    monkeypatch.setenv("OLLAMA_HOST", DEAD)
    with pytest.raises(LLMUnavailableError):        # named: never a silent fallback
        select_backend("ollama:m")
    if embedded.available():
        assert select_backend(None).name == f"embedded:{embedded.DEFAULT_MODEL}"


# -- the command line: every failure mode is one line, nothing recorded is lost -----------------


def _run(srv_host, tmp_path, *extra):
    return hecg("run", "--task", "27_2", "--planner", "llm", "--llm", "ollama:m",
                "--ollama-host", srv_host, "--llm-timeout", "1", "--sessions",
                tmp_path / "s", "-q", *extra, cwd=tmp_path)


def test_cli_runs_on_the_test_server(server, tmp_path):
    proc = _run(server.host, tmp_path, "--fault-rate", "0.3", "--seed", "1")
    assert proc.returncode == 0, proc.stderr
    (path,) = (tmp_path / "s").glob("*.jsonl")
    s = read_session(path)
    assert s.header["llm_calls"][0]["purpose"] == "plan"
    assert s.header["llm_calls"][0]["response"].startswith('{"steps"')
    assert hecg("replay", path, "--check", "-q", cwd=tmp_path).returncode == 0


def test_an_automatic_choice_is_said_and_recorded(server, tmp_path):
    """No --llm: the model the server offers answers; the run says so and the session's
    header names it (not null)."""
    proc = hecg("run", "--task", "27_2", "--planner", "llm", "--ollama-host", server.host,
                "--llm-timeout", "30", "--sessions", tmp_path / "s", "-q", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert f"llm: ollama:m:latest answers (the Ollama server at {server.host})" in proc.stdout
    (path,) = (tmp_path / "s").glob("*.jsonl")
    assert read_session(path).header["config"]["llm"] == "ollama:m:latest"


@pytest.mark.parametrize("setup,words", [
    ("dead", "no Ollama server at 127.0.0.1:9: start it with `ollama serve`"),
    ("missing", "run `ollama pull m`"),
    ("500", "answered HTTP 500 after 2 attempts"),      # a third would pass the 1 s deadline
    ("slow", "did not answer within 1 s"),
    ("cut", "cut its answer short"),
])
def test_cli_failure_modes(server, tmp_path, setup, words):
    host = DEAD if setup == "dead" else server.host
    server.missing = setup == "missing"
    server.status = 500 if setup == "500" else None
    server.slow = 2.5 if setup == "slow" else 0.0
    server.cut = 1 if setup == "cut" else None
    proc = _run(host, tmp_path)
    assert words in one_error_line(proc)
    assert proc.returncode == 2
    assert not list((tmp_path / "s").glob("*.jsonl"))   # failed before anything was recorded


def test_cli_failure_mid_episode_keeps_the_session(server, tmp_path):
    server.ok_first, server.status = 1, 500      # the plan comes, the first Phi call fails
    proc = _run(server.host, tmp_path, "--fault-rate", "0.3", "--seed", "1")
    assert "HTTP 500" in one_error_line(proc)
    (path,) = (tmp_path / "s").glob("*.jsonl")
    s = read_session(path)
    assert s.header["llm_calls"] and s.steps     # the plan and the steps before the failure
    assert s.footer and s.footer.get("status") == "aborted"


@pytest.mark.parametrize("args,words", [
    (["--planner", "llm", "--llm", "none"], "--planner llm needs a model"),
    (["--planner", "llm", "--llm", "gpt"], "unknown --llm 'gpt'"),
    (["--planner", "llm", "--llm", "embedded:huge"], "unknown embedded model 'huge'"),
    (["--planner", "recorded"], "--planner recorded needs --plans PATH"),
    (["--planner", "llm", "--llm", "ollama"], "--llm ollama needs a model"),
    (["--planner", "llm", "--llm-timeout", "0"], "--llm-timeout must be positive"),
])
def test_cli_option_errors(tmp_path, args, words):
    proc = hecg("run", "--task", "27_2", "--ollama-host", DEAD, *args, cwd=tmp_path)
    assert words in one_error_line(proc)
