"""An Ollama server through the official ``ollama`` client.

Structured answers use ``format=<json schema>``. Transient failures (HTTP 5xx, a stream
cut short) are retried with exponential backoff; what is left after the retries, and what
retrying cannot fix, becomes one clear :class:`~hecg.exceptions.LLMError`:

================================  ==========================================================
failure                           error
================================  ==========================================================
no server at the address          :class:`LLMUnavailableError` (says ``ollama serve``)
model not pulled (HTTP 404)       :class:`LLMModelMissingError` (says ``ollama pull MODEL``)
no answer within the timeout      :class:`LLMTimeoutError`
HTTP 5xx, cut stream              :class:`LLMError` with the status and the server's words
an answer too large               :class:`LLMError` (over :data:`MAX_RESPONSE_BYTES`)
an answer the client cannot read  :class:`LLMError` (not JSON, wrong fields, wrong types)
================================  ==========================================================

The timeout is one deadline per call: every attempt, every read and every wait between
attempts share it, so a call returns (or fails) within ``timeout`` seconds, however the
server drips its answer. The host comes from ``host``, else ``OLLAMA_HOST``, else
``127.0.0.1:11434``.

Examples
--------
>>> OllamaBackend("qwen2.5:0.5b", host="127.0.0.1:9").name
'ollama:qwen2.5:0.5b'
>>> resolve_host(None, {"OLLAMA_HOST": "10.0.0.2:8000"})
'10.0.0.2:8000'
"""

from __future__ import annotations

import functools
import json
import os
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any, TypeVar

from hecg.exceptions import LLMError, LLMModelMissingError, LLMTimeoutError, LLMUnavailableError
from hecg.io.safeio import LIMITS
from hecg.llm.base import ChatResult, Message

DEFAULT_HOST = "127.0.0.1:11434"
DEFAULT_TIMEOUT_S = 60.0
#: the most bytes one response body may hold (a streamed answer's chunks together); a
#: 512-token answer takes a few kB, streamed a few hundred kB
MAX_RESPONSE_BYTES = 16 * 2**20
#: the most characters of answer text one call returns
MAX_ANSWER_CHARS = LIMITS["answer"]

T = TypeVar("T")
_call = threading.local()     # .deadline: when the call this thread makes must be over


def resolve_host(host: str | None, environ: Mapping[str, str] | None = None) -> str:
    """``host``, else ``$OLLAMA_HOST``, else the default ``127.0.0.1:11434``."""
    environ = os.environ if environ is None else environ
    return host or environ.get("OLLAMA_HOST") or DEFAULT_HOST


def _client(host: str, timeout: float):
    try:
        import ollama
    except ImportError:
        raise LLMUnavailableError("the ollama client is not installed: pip install "
                                  "'hecg-workbench[llm]'") from None
    return ollama.Client(host=host, timeout=timeout, headers={"Accept-Encoding": "identity"},
                         event_hooks={"request": [_on_request], "response": [_on_response]})


# -- limits the httpx client enforces on every request ------------------------------------------
class _Late(Exception):
    """The call's deadline passed."""


class _TooLarge(Exception):
    """A response body past :data:`MAX_RESPONSE_BYTES`."""


class _Unreadable(Exception):
    """A response this client cannot read (e.g. a compression it did not ask for)."""


class _CutShort(Exception):
    pass


def _on_request(request) -> None:
    """Give the request what is left of the call's deadline as its timeout (each read,
    connect and write then waits at most that long)."""
    import httpx

    deadline = getattr(_call, "deadline", None)
    if deadline is None:
        return
    left = deadline - time.monotonic()
    if left <= 0:
        raise _Late()
    request.extensions["timeout"] = httpx.Timeout(left).as_dict()


def _on_response(response) -> None:
    """Refuse a body announced too large or compressed; count and time the rest."""
    encoding = response.headers.get("content-encoding", "identity").strip().lower()
    if encoding not in ("", "identity"):
        raise _Unreadable(f"a {_short(encoding, 20)}-encoded answer (asked for none)")
    length = response.headers.get("content-length", "").strip()
    if length.isdigit() and int(length) > MAX_RESPONSE_BYTES:
        raise _TooLarge(f"{int(length):,} bytes announced")
    response.stream = _bounded_stream()(response.stream, getattr(_call, "deadline", None))


@functools.cache
def _bounded_stream() -> type:
    """The class of :func:`_on_response`'s response bodies (made on first use: httpx is
    imported only when a model is)."""
    import httpx

    class BoundedStream(httpx.SyncByteStream):
        """A response body that stops at :data:`MAX_RESPONSE_BYTES` or the deadline."""

        def __init__(self, inner, deadline: float | None):
            self._inner, self._deadline = inner, deadline

        def __iter__(self) -> Iterator[bytes]:
            n = 0
            for chunk in self._inner:
                n += len(chunk)
                if n > MAX_RESPONSE_BYTES:
                    raise _TooLarge(f"over {MAX_RESPONSE_BYTES:,} bytes")
                if self._deadline is not None and time.monotonic() > self._deadline:
                    raise _Late()
                yield chunk

        def close(self) -> None:
            self._inner.close()

    return BoundedStream


def _within(call: Callable[[], T], deadline: float) -> T:
    """``call()`` in a worker thread, waited for until ``deadline`` at most.

    Past the deadline the call is abandoned (:class:`_Late`); its requests have the same
    deadline (:func:`_on_request`, :func:`_on_response`), so the thread ends soon after.
    """
    box: dict[str, Any] = {}

    def run() -> None:
        _call.deadline = deadline
        try:
            box["value"] = call()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=run, name="hecg-ollama-call", daemon=True)
    worker.start()
    worker.join(max(0.0, deadline - time.monotonic()))
    if worker.is_alive():
        raise _Late()
    if "error" in box:
        raise box["error"]
    return box["value"]


def list_models(host: str | None, timeout: float) -> list[str]:
    """The names of the models the server at ``host`` lists, within ``timeout`` seconds in
    all (raises on any failure)."""
    client = _client(resolve_host(host), timeout)
    listed = _within(client.list, time.monotonic() + timeout)
    return [m.model for m in listed.models if m.model]


def probe(host: str | None = None, timeout: float = 0.5) -> bool:
    """Whether an Ollama server answers at ``host`` within ``timeout`` seconds.

    >>> probe("127.0.0.1:9", timeout=0.2)
    False
    """
    try:
        list_models(host, timeout)
    except Exception:  # noqa: BLE001 - any failure means "no usable server"
        return False
    return True


class OllamaBackend:
    """A model on an Ollama server.

    Parameters
    ----------
    model : the model name as the server knows it (``ollama list``).
    host : ``HOST:PORT`` or a URL; default ``$OLLAMA_HOST`` or ``127.0.0.1:11434``.
    timeout : seconds one call may take in all: its attempts, their reads, the waits
        between them (the client has no timeout by default: always set).
    retries : extra attempts after a transient failure, while the timeout leaves time.
    backoff : first wait between attempts, doubled each time.
    stream : read answers as a stream of chunks (the server's default) instead of whole.
    """

    def __init__(self, model: str, host: str | None = None, timeout: float = DEFAULT_TIMEOUT_S,
                 retries: int = 2, backoff: float = 0.5, stream: bool = False):
        if not model:
            raise LLMError("an Ollama backend needs a model name (--llm ollama:MODEL)")
        if timeout <= 0:
            raise LLMError("the LLM timeout must be positive")
        self.model = model
        self.host = resolve_host(host)
        self.timeout_s = float(timeout)
        self.retries = max(0, int(retries))
        self.backoff = backoff
        self.stream = stream
        self.name = f"ollama:{model}"
        self._client = None

    @property
    def client(self):
        if self._client is None:
            self._client = _client(self.host, self.timeout_s)
        return self._client

    # -- calls ------------------------------------------------------------------------------
    def chat(self, messages: list[Message], schema: dict[str, Any] | None = None,
             max_tokens: int = 512, temperature: float = 0.0) -> ChatResult:
        """One chat; the answer follows ``schema`` when one is given."""
        options = {"temperature": temperature, "num_predict": max_tokens, "seed": 0}
        t0 = time.perf_counter()

        def call():
            if not self.stream:
                r = self.client.chat(self.model, messages, format=schema, options=options)
                return r.message.content or "", r
            parts, last = [], None
            for chunk in self.client.chat(self.model, messages, format=schema, options=options,
                                          stream=True):
                parts.append(chunk.message.content or "")
                last = chunk
            if last is None or not last.done:
                raise _CutShort("the answer stream ended before the model was done")
            return "".join(parts), last

        text, r = self._retrying(call)
        if len(text) > MAX_ANSWER_CHARS:
            raise LLMError(f"Ollama at {self.host} answered {len(text):,} characters "
                           f"(at most {MAX_ANSWER_CHARS:,})")
        return ChatResult(text, self.name, time.perf_counter() - t0,
                          int(r.prompt_eval_count or 0), int(r.eval_count or 0),
                          str(r.done_reason or ""))

    def embed(self, texts: list[str]) -> list[list[float]]:
        r = self._retrying(lambda: self.client.embed(self.model, list(texts)))
        return [list(map(float, v)) for v in r.embeddings]

    def show(self) -> dict[str, Any]:
        """What the server says about the model (raises if it is not pulled)."""
        r = self._retrying(lambda: self.client.show(self.model))
        return r.model_dump(mode="json", by_alias=True)

    def cache_identity(self, cache=None) -> dict[str, Any] | None:
        """What decides this model's answers besides the call (the answer cache's key,
        :mod:`hecg.llm.cache`): the model and the digest the server lists for it (``None``
        when it lists none: its answers are then not cached)."""
        listed = self._retrying(self.client.list)
        names = {self.model, f"{self.model}:latest"}
        digest = next((m.digest for m in listed.models
                       if (m.model in names or getattr(m, "name", None) in names) and m.digest),
                      None)
        if not digest:
            return None
        return {"backend": "ollama", "model": self.model, "digest": str(digest), "seed": 0}

    # -- failures ---------------------------------------------------------------------------
    def _retrying(self, call: Callable[[], T]) -> T:
        """``call()`` under one deadline (``timeout_s`` from when the client is made), retried
        with backoff after a transient failure while the deadline leaves time; every failure
        becomes an :class:`LLMError`."""
        # made here, not in the call's thread, and before the deadline: building the client
        # (its SSL context) is not the server answering, and takes seconds on a busy CPU
        _ = self.client
        deadline = time.monotonic() + self.timeout_s
        wait = self.backoff
        attempt = 0
        while True:
            attempt += 1
            try:
                return _within(call, deadline)
            except Exception as exc:  # noqa: BLE001 - each kind is mapped below
                error, transient = self._failure(exc, attempt)
            if not transient or attempt > self.retries or time.monotonic() + wait >= deadline:
                raise error from None
            time.sleep(wait)
            wait *= 2

    def _failure(self, exc: Exception, attempts: int) -> tuple[LLMError, bool]:
        """The error ``exc`` becomes after ``attempts`` attempts, and whether another
        attempt may help."""
        import httpx
        import ollama
        import pydantic

        where = f"Ollama at {self.host}"
        tries = f"{attempts} attempt{'s' if attempts != 1 else ''}"
        if isinstance(exc, ConnectionError | httpx.ConnectError):
            return LLMUnavailableError(
                f"no Ollama server at {self.host}: start it with `ollama serve` (or set "
                f"--ollama-host / OLLAMA_HOST), or use --llm embedded"), False
        if isinstance(exc, ollama.ResponseError):
            if exc.status_code == 404:
                return LLMModelMissingError(f"{where} has no model {self.model!r}: run "
                                            f"`ollama pull {self.model}`"), False
            if exc.status_code < 500 and exc.status_code != -1:
                return LLMError(f"{where} refused the request (HTTP {exc.status_code}): "
                                f"{_short(exc.error)}"), False
            what = "an error" if exc.status_code == -1 else f"HTTP {exc.status_code}"
            return LLMError(f"{where} answered {what} after {tries}: "
                            f"{_short(exc.error)}"), True
        if isinstance(exc, _Late | httpx.TimeoutException):
            return LLMTimeoutError(f"{where} did not answer within {self.timeout_s:g} s "
                                   f"({tries}; raise --llm-timeout)"), True
        if isinstance(exc, _TooLarge):
            return LLMError(f"{where} sent an answer too large to read ({exc})"), False
        if isinstance(exc, httpx.RemoteProtocolError | httpx.ReadError | json.JSONDecodeError
                      | _CutShort):
            return LLMError(f"{where} cut its answer short ({tries}): "
                            f"{_short(str(exc))}"), True
        if isinstance(exc, pydantic.ValidationError | _Unreadable | httpx.DecodingError
                      | ollama.RequestError | ValueError | TypeError | AttributeError
                      | KeyError):
            return LLMError(f"{where} sent an answer this client cannot read "
                            f"({type(exc).__name__}: {_short(str(exc), 100)})"), False
        if isinstance(exc, httpx.TransportError):
            return LLMError(f"{where} could not be talked to ({type(exc).__name__}: "
                            f"{_short(str(exc), 100)})"), isinstance(exc, httpx.NetworkError)
        if isinstance(exc, httpx.HTTPError | httpx.InvalidURL):
            return LLMError(f"{where}: {type(exc).__name__}: {_short(str(exc), 100)}"), False
        raise exc


def _short(text: Any, n: int = 160) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= n else s[: n - 1] + "…"
