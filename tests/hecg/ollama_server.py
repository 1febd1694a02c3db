"""A test-only HTTP server speaking Ollama's REST wire format (for the endpoints we use).

An Ollama server cannot be installed here, so the tests start this one on 127.0.0.1 on a
free port and point the official ``ollama`` client at it. It serves:

- ``POST /api/chat``: ``{"model", "created_at", "message": {"role", "content"}, "done",
  "done_reason", "total_duration", "load_duration", "prompt_eval_count",
  "prompt_eval_duration", "eval_count", "eval_duration"}``; with ``"stream": true`` (the
  API's default) as NDJSON chunks, the last one ``done: true`` with the statistics;
- ``GET /api/tags``: ``{"models": [{"name", "model", "modified_at", "size", "digest",
  "details"}]}``;
- ``POST /api/show``: ``{"modelfile", "parameters", "template", "details", "model_info",
  "capabilities"}``;
- ``POST /api/embed``: ``{"model", "embeddings", "total_duration", "load_duration",
  "prompt_eval_count"}``;
- an unknown model: HTTP 404 ``{"error": "model 'x' not found"}``, as the real server.

Answers come from ``answer(messages, format) -> str``: recorded answers, or the embedded
model. Misbehaviour switches: ``missing`` (404 for every model), ``status`` (an HTTP error
code for chat, e.g. 500), ``slow`` (seconds to wait before answering), ``cut`` (stop a
stream after this many chunks and close the connection; a whole answer is cut in half),
``fail_first`` (answer the first N chat requests with ``status``, then normally),
``ok_first`` (answer the first N chat requests normally, then misbehave); and for hostile
servers ``body`` (answer every chat with these bytes, HTTP 200, whatever they are),
``chunked`` (send ``body`` chunked, without a Content-Length), ``drip`` (seconds between
the bytes of ``body``), ``encoding`` (a Content-Encoding header for ``body``).
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

Answer = Callable[[list[dict[str, Any]], Any], str]


def _now() -> str:
    return datetime.now(UTC).isoformat().replace("+00:00", "Z")


class OllamaTestServer:
    """Start with ``with OllamaTestServer(models=["m"], answer=...) as srv: srv.host``."""

    def __init__(self, models: list[str] | None = None, answer: Answer | None = None):
        self.models = list(models or ["test-model"])
        self.answer = answer or (lambda messages, fmt: '{"steps": []}')
        self.missing = False
        self.status: int | None = None
        self.fail_first = 0
        self.ok_first = 0
        self.slow = 0.0
        self.cut: int | None = None
        self.body: bytes | None = None
        self.chunked = False
        self.drip = 0.0
        self.encoding: str | None = None
        self.requests: list[tuple[str, dict[str, Any]]] = []
        self._lock = threading.Lock()
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), self._handler())
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    # -- lifecycle --------------------------------------------------------------------------
    @property
    def host(self) -> str:
        return f"127.0.0.1:{self._httpd.server_address[1]}"

    def __enter__(self) -> OllamaTestServer:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()

    def chat_requests(self) -> list[dict[str, Any]]:
        return [body for path, body in self.requests if path == "/api/chat"]

    # -- wire format ------------------------------------------------------------------------
    def _known(self, model: str) -> bool:
        return not self.missing and (model in self.models or
                                     f"{model}:latest" in self.models)

    def _details(self) -> dict[str, Any]:
        return {"parent_model": "", "format": "gguf", "family": "llama", "families": ["llama"],
                "parameter_size": "135M", "quantization_level": "Q4_1"}

    def _handler(self):
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # quiet
                pass

            def handle(self):
                try:
                    super().handle()
                except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout)
                    pass

            def _body(self) -> dict[str, Any]:
                n = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(n) if n else b""
                try:
                    return json.loads(raw or b"{}")
                except json.JSONDecodeError:
                    return {}

            def _json(self, status: int, obj: Any) -> None:
                data = json.dumps(obj).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json; charset=utf-8")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def _not_found(self, model: str) -> None:
                self._json(404, {"error": f"model '{model}' not found"})

            def do_GET(self):
                with server._lock:
                    server.requests.append((self.path, {}))
                if self.path == "/api/tags":
                    models = [] if server.missing else server.models
                    self._json(200, {"models": [{
                        "name": m, "model": m, "modified_at": _now(), "size": 91_000_000,
                        "digest": hashlib.sha256(m.encode()).hexdigest(),
                        "details": server._details()} for m in models]})
                elif self.path == "/api/version":
                    self._json(200, {"version": "0.6.0"})
                else:
                    self._json(404, {"error": "404 page not found"})

            def do_POST(self):
                body = self._body()
                with server._lock:
                    server.requests.append((self.path, body))
                model = str(body.get("model", ""))
                if self.path == "/api/show":
                    if not server._known(model):
                        return self._not_found(model)
                    return self._json(200, {
                        "modelfile": f"FROM {model}\n", "parameters": "temperature 0",
                        "template": "{{ .Prompt }}", "details": server._details(),
                        "model_info": {"general.architecture": "llama"},
                        "capabilities": ["completion"], "modified_at": _now()})
                if self.path == "/api/embed":
                    if not server._known(model):
                        return self._not_found(model)
                    texts = body.get("input", "")
                    texts = [texts] if isinstance(texts, str) else list(texts)
                    vecs = [[b / 255 for b in hashlib.sha256(t.encode()).digest()[:8]]
                            for t in texts]
                    return self._json(200, {"model": model, "embeddings": vecs,
                                            "total_duration": 1000, "load_duration": 10,
                                            "prompt_eval_count": sum(len(t.split())
                                                                     for t in texts)})
                if self.path == "/api/chat":
                    return self._chat(body, model)
                self._json(404, {"error": "404 page not found"})

            def _chat(self, body: dict[str, Any], model: str) -> None:
                if not server._known(model):
                    return self._not_found(model)
                if server.body is not None:
                    return self._raw(server.body)
                with server._lock:
                    n = len(server.chat_requests())
                if n <= server.ok_first:
                    return self._answer(body, model, normal=True)
                failing = server.status is not None and (
                    server.fail_first == 0 or n <= server.fail_first)
                if failing:
                    return self._json(server.status, {"error": "llama runner process has "
                                                               "terminated: exit status 2"})
                self._answer(body, model, normal=False)

            def _answer(self, body: dict[str, Any], model: str, normal: bool) -> None:
                if server.slow and not normal:
                    time.sleep(server.slow)
                cut = None if normal else server.cut
                t0 = time.perf_counter_ns()
                messages = body.get("messages") or []
                text = server.answer(messages, body.get("format"))
                n_in = sum(len(str(m.get("content", "")).split()) for m in messages)
                n_out = max(1, len(text.split()))
                stats = {"done_reason": "stop", "total_duration": time.perf_counter_ns() - t0,
                         "load_duration": 1000, "prompt_eval_count": n_in,
                         "prompt_eval_duration": 1000, "eval_count": n_out,
                         "eval_duration": 1000}
                if body.get("stream", True) is False and cut is not None:
                    data = json.dumps({"model": model, "message": {"role": "assistant",
                                                                   "content": text}}).encode()
                    self.send_response(200)
                    self.send_header("Content-Type", "application/json; charset=utf-8")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data[: len(data) // 2])   # then hang up
                    self.close_connection = True
                    return None
                if body.get("stream", True) is False:
                    return self._json(200, {"model": model, "created_at": _now(),
                                            "message": {"role": "assistant", "content": text},
                                            "done": True, **stats})
                self._stream(model, text, stats, cut)

            def _raw(self, data: bytes) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "application/json; charset=utf-8")
                if server.encoding:
                    self.send_header("Content-Encoding", server.encoding)
                if server.chunked:
                    self.send_header("Transfer-Encoding", "chunked")
                else:
                    self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                step = 1 if server.drip else 1 << 16
                for i in range(0, len(data), step):
                    piece = data[i:i + step]
                    if server.chunked:
                        piece = f"{len(piece):x}\r\n".encode() + piece + b"\r\n"
                    self.wfile.write(piece)
                    self.wfile.flush()
                    if server.drip:
                        time.sleep(server.drip)
                if server.chunked:
                    self.wfile.write(b"0\r\n\r\n")

            def _stream(self, model: str, text: str, stats: dict[str, Any],
                        cut: int | None) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "application/x-ndjson")
                self.send_header("Transfer-Encoding", "chunked")
                self.end_headers()
                pieces = [text[i:i + 8] for i in range(0, len(text), 8)] or [""]
                chunks = [{"model": model, "created_at": _now(),
                           "message": {"role": "assistant", "content": p}, "done": False}
                          for p in pieces]
                chunks.append({"model": model, "created_at": _now(),
                               "message": {"role": "assistant", "content": ""}, "done": True,
                               **stats})
                for n, c in enumerate(chunks):
                    if cut is not None and n >= cut:
                        # close mid-stream: half a line, then no terminating chunk
                        part = json.dumps(c).encode()[:10]
                        self.wfile.write(f"{len(part):x}\r\n".encode() + part + b"\r\n")
                        self.wfile.flush()
                        self.close_connection = True
                        return
                    line = json.dumps(c).encode() + b"\n"
                    self.wfile.write(f"{len(line):x}\r\n".encode() + line + b"\r\n")
                    self.wfile.flush()
                self.wfile.write(b"0\r\n\r\n")

        return Handler
