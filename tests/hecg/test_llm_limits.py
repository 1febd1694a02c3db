"""``--llm-timeout`` is one deadline per call, answers are capped, and whatever a server
sends back is an answer or one ``LLMError``, never another exception.

The official ``ollama`` client talks to the project's wire-format test server, set to
misbehave: stall, drip its answer a byte at a time, answer tens of megabytes, compressed,
or malformed.
"""

from __future__ import annotations

import gzip
import json
import threading
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecg.cli.main import main
from hecg.exceptions import LLMError, LLMTimeoutError
from hecg.llm import embedded
from hecg.llm.ollama_backend import MAX_RESPONSE_BYTES, OllamaBackend, probe
from tests.hecg.ollama_server import OllamaTestServer

MSG = [{"role": "user", "content": "plan the task please"}]
TIMEOUT = 1.0
SLACK = 0.75        # thread start, the last read returning, a loaded machine


pytestmark = pytest.mark.usefixtures("fresh_backends")


def backend(srv, **kw) -> OllamaBackend:
    kw.setdefault("timeout", TIMEOUT)
    kw.setdefault("backoff", 0.01)
    return OllamaBackend("m", host=srv.host, **kw)


def chat_body(content: str) -> bytes:
    """A whole, well-formed answer of Ollama's ``/api/chat``."""
    return json.dumps({"model": "m", "created_at": "2025-01-01T00:00:00Z",
                       "message": {"role": "assistant", "content": content}, "done": True,
                       "done_reason": "stop", "prompt_eval_count": 3,
                       "eval_count": 1}).encode()


def timed(call) -> tuple[BaseException | None, float]:
    t0 = time.monotonic()
    try:
        call()
    except BaseException as exc:  # noqa: BLE001 - returned to the test
        return exc, time.monotonic() - t0
    return None, time.monotonic() - t0


# -- one deadline per call ------------------------------------------------------------------
@pytest.mark.parametrize("stream", [False, True])
def test_a_stalled_server_times_out_once_for_the_whole_call(server, stream):
    server.slow = 6.0                               # per attempt: 3 attempts were 3 s
    err, took = timed(lambda: backend(server, retries=2, stream=stream).chat(MSG))
    assert isinstance(err, LLMTimeoutError) and "within 1 s" in str(err), err
    assert took < TIMEOUT + SLACK


@pytest.mark.parametrize("stream", [False, True])
def test_an_answer_dripped_byte_by_byte_times_out_at_the_deadline(server, stream):
    server.body, server.drip = chat_body("x" * 100), 0.02     # ~4 s, each read < 1 s
    err, took = timed(lambda: backend(server, stream=stream).chat(MSG))
    assert isinstance(err, LLMTimeoutError), err
    assert took < TIMEOUT + SLACK


def test_retries_share_the_deadline(server):
    server.status = 503                                        # transient: retried
    err, took = timed(lambda: backend(server, retries=50, backoff=0.2).chat(MSG))
    assert isinstance(err, LLMError) and "HTTP 503" in str(err), err
    assert took < TIMEOUT + SLACK
    assert 2 <= len(server.chat_requests()) < 10


def test_an_answer_within_the_deadline_is_unchanged(server):
    server.body, server.drip = chat_body("ok"), 0.001
    r = backend(server).chat(MSG)
    assert r.text == "ok" and r.tokens_in == 3


def test_embedded_waits_for_the_model_within_its_deadline():
    held, release = threading.Event(), threading.Event()

    def other_call():                              # another generation holds the model
        with embedded.MODEL_LOCK:
            held.set()
            release.wait(10)

    t = threading.Thread(target=other_call, daemon=True)
    t.start()
    held.wait(5)
    try:
        b = embedded.EmbeddedBackend(timeout=0.5)
        err, took = timed(lambda: b.chat([{"role": "user", "content": "unique 41"}], None,
                                         max_tokens=4))
    finally:
        release.set()
        t.join(5)
    assert isinstance(err, LLMTimeoutError) and "within 0.5 s" in str(err), err
    assert took < 0.5 + SLACK


def test_a_server_dripping_its_model_list_fails_the_probe_in_time():
    import socket

    listener = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def drip():                      # headers, then one byte of the body every 0.1 s
        conn, _ = listener.accept()
        with conn:
            conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n"
                         b"Content-Length: 1000\r\n\r\n")
            while not stop.wait(0.1):
                try:
                    conn.sendall(b" ")
                except OSError:
                    return

    t = threading.Thread(target=drip, daemon=True)
    t.start()
    try:
        t0 = time.monotonic()
        answered = probe(f"127.0.0.1:{listener.getsockname()[1]}", timeout=0.5)
        took = time.monotonic() - t0
    finally:
        stop.set()
        listener.close()
    assert not answered and took < 0.5 + SLACK


def test_the_cli_gives_up_at_the_timeout_in_one_line(server, tmp_path, capsys):
    server.slow = 10.0
    t0 = time.monotonic()
    rc = main(["run", "--task", "27_2", "--planner", "llm", "--llm", "ollama:m",
               "--ollama-host", server.host, "--llm-timeout", "1", "--no-session", "-q"])
    took = time.monotonic() - t0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and "did not answer within 1 s (1 attempt" in err[0], err
    assert took < 3.0                      # (3 attempts and their backoff took 4.5 s and more)


# -- size caps ------------------------------------------------------------------------------
@pytest.mark.parametrize("chunked", [False, True])
def test_a_huge_body_is_an_llm_error_and_not_retried(server, chunked):
    server.body, server.chunked = chat_body("x" * (MAX_RESPONSE_BYTES + 2**20)), chunked
    err, took = timed(lambda: backend(server, timeout=20).chat(MSG))
    assert isinstance(err, LLMError) and "too large" in str(err), err
    assert len(server.chat_requests()) == 1 and "\n" not in str(err)


def test_an_answer_over_the_text_cap_is_an_llm_error(server):
    server.body = chat_body("x" * (2 * 2**20))
    with pytest.raises(LLMError, match="characters"):
        backend(server, timeout=20).chat(MSG)


def test_a_compressed_answer_is_refused(server):
    server.body, server.encoding = gzip.compress(chat_body("x" * 10_000)), "gzip"
    with pytest.raises(LLMError, match="gzip-encoded"):
        backend(server).chat(MSG)
    assert len(server.chat_requests()) == 1


# -- malformed answers ----------------------------------------------------------------------
MALFORMED = [b"not json at all", b"[1, 2]", b'"a string"', b"null", b'{"message": 5}',
             b'{"message": {"role": "assistant", "content": ["x"]}}',
             b'{"model": "m", "message": {"role": "assistant", "content": "x"}, '
             b'"done": "maybe", "eval_count": "many"}', b"\xff\xfe\x00", b"{" * 5000]


@pytest.mark.parametrize("stream", [False, True])
@pytest.mark.parametrize("body", MALFORMED, ids=range(len(MALFORMED)))
def test_a_malformed_body_is_an_llm_error(server, body, stream):
    server.body = body
    err, _ = timed(lambda: backend(server, stream=stream, retries=1).chat(MSG))
    assert isinstance(err, LLMError), repr(err)
    assert "\n" not in str(err) and len(str(err)) < 400


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8)
    | st.sampled_from(["assistant", "stop", "m", "2025-01-01T00:00:00Z"]),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
        st.sampled_from(["model", "message", "role", "content", "done", "done_reason",
                         "eval_count", "prompt_eval_count", "error", "x"]), inner, max_size=5),
    max_leaves=10)


def test_any_json_body_is_an_answer_or_an_llm_error():
    with OllamaTestServer(models=["m:latest"]) as srv:
        b = backend(srv, retries=0)

        @settings(max_examples=60, deadline=None,
                  suppress_health_check=[HealthCheck.too_slow])
        @given(json_values, st.booleans())
        def check(value, stream):
            srv.body = json.dumps(value).encode()
            b.stream = stream
            try:
                r = b.chat(MSG)
            except LLMError as exc:
                assert "\n" not in str(exc)
            else:
                assert isinstance(r.text, str)

        check()
