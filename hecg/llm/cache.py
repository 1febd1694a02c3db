"""One answer cache for every model call: plans, replans and Phi, embedded and Ollama.

An :class:`AnswerCache` is an SQLite file in WAL mode that any number of processes read and
fill at once (the workers of a pool or of Ray on one machine, ``hecg run``, ``hecg-tui``, a
notebook). A call's key is everything that decides its answer: the backend, the model and
the digest of its weights, the backend's own options (context size, repeat penalty, seed,
the llama.cpp version), the messages, the JSON schema, the token limit and the
temperature. A row holds the answer, its token counts, what it cost (``latency_s``) and the
canonical text of its key, with a checksum over both; a row whose key text or checksum does
not match is never served.

A file that is not such a cache (another SQLite file, a text file, a truncated or damaged
one) is refused when it is opened, in one line (:class:`LLMCacheError`); the default cache
(:func:`default_path`) is then left alone and runs go on without a cache, with one warning.
A fault met while a run reads or writes the cache turns the cache off for the rest of the
process, with one warning: the model answers, nothing wrong is served.

:class:`CachedBackend` puts a cache in front of any backend; each answer it returns says
where it came from (``ChatResult.source``: ``cache`` or ``model``), and sessions record it in
every exchange.

Examples
--------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> cache = AnswerCache(folder / "answers.sqlite")
>>> req = request_text({"backend": "test"}, "chat", {"messages": [{"role": "user",
...                                                               "content": "hi"}]})
>>> cache.get(req) is None
True
>>> cache.put(req, ChatResult('{"ok": 1}', "test", 0.25, 5, 2, "stop"))
>>> hit = cache.get(req)
>>> hit.text, hit.tokens_in, hit.source
('{"ok": 1}', 5, 'cache')
>>> _ = (folder / "text.sqlite").write_text("not a cache")
>>> AnswerCache(folder / "text.sqlite")
Traceback (most recent call last):
...
hecg.llm.cache.LLMCacheError: --llm-cache ... is not an hecg answer cache (not an SQLite file); remove it or name another file
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError
from hecg.llm.base import ChatResult, Message

log = logging.getLogger("hecg.llm.cache")

FORMAT = "hecg-llm-cache"
VERSION = 1
OFF = "off"
FILE_NAME = "llm-answers.sqlite"
SQLITE_MAGIC = b"SQLite format 3\x00"
BUSY_TIMEOUT_S = 60.0      # how long a writer waits for another process's write

_SCHEMA = """
CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE answers (
    key TEXT PRIMARY KEY,       -- sha256 of request
    request TEXT NOT NULL,      -- the canonical JSON of everything that decides the answer
    answer TEXT NOT NULL,
    model TEXT NOT NULL,
    tokens_in INTEGER NOT NULL,
    tokens_out INTEGER NOT NULL,
    latency_s REAL NOT NULL,
    done_reason TEXT NOT NULL,
    created REAL NOT NULL,
    checksum TEXT NOT NULL      -- sha256 over request and the answer's fields
);
CREATE TABLE files (
    path TEXT NOT NULL, size INTEGER NOT NULL, mtime_ns INTEGER NOT NULL,
    sha256 TEXT NOT NULL, PRIMARY KEY (path, size, mtime_ns)
);
"""


class LLMCacheError(ConfigError):
    """A cache file that is not an hecg answer cache, or one that is damaged."""


def default_path(environ: dict[str, str] | None = None) -> Path:
    """The per-user cache: ``$XDG_CACHE_HOME/hecg/llm-answers.sqlite``, else
    ``~/.cache/hecg/llm-answers.sqlite``.

    >>> str(default_path({"XDG_CACHE_HOME": "/tmp/c"}))
    '/tmp/c/hecg/llm-answers.sqlite'
    """
    env = os.environ if environ is None else environ
    base = env.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hecg" / FILE_NAME


def request_text(identity: dict[str, Any], call: str, args: dict[str, Any]) -> str:
    """The canonical JSON of one call: the backend's identity, the kind of call and its
    arguments (equal calls give equal text, whatever the order of their keys)."""
    return json.dumps({"backend": identity, "call": call, "args": args}, sort_keys=True,
                      ensure_ascii=False, separators=(",", ":"), allow_nan=False)


def _checksum(request: str, answer: str, model: str, tokens_in: int, tokens_out: int,
              latency_s: float, done_reason: str) -> str:
    body = json.dumps([request, answer, model, tokens_in, tokens_out, repr(float(latency_s)),
                       done_reason], ensure_ascii=False)
    return hashlib.sha256(body.encode()).hexdigest()


class AnswerCache:
    """An answer cache on disk (see the module notes).

    Parameters
    ----------
    path : the SQLite file; made (with its folder) when it does not exist.

    Raises
    ------
    LLMCacheError
        The file is not an hecg answer cache, is damaged, or cannot be made.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        self.broken = False
        self._lock = threading.Lock()
        self._conn: sqlite3.Connection | None = None
        self._pid = -1
        self._connect()

    # -- opening ------------------------------------------------------------------------------
    def _fail(self, why: str) -> LLMCacheError:
        return LLMCacheError(f"--llm-cache {self.path} is not an hecg answer cache ({why}); "
                             f"remove it or name another file")

    def _damaged(self, why: str) -> LLMCacheError:
        return LLMCacheError(f"--llm-cache {self.path} is a damaged answer cache ({why}); "
                             f"remove it or name another file")

    def _connect(self) -> sqlite3.Connection:
        """This process's connection (a forked worker opens its own)."""
        if self._conn is not None and self._pid == os.getpid():
            return self._conn
        p = self.path
        if p.is_dir():
            raise LLMCacheError(f"--llm-cache {p} is a folder; give a file name")
        if p.exists():
            try:
                with open(p, "rb") as f:
                    head = f.read(len(SQLITE_MAGIC))
            except OSError as exc:
                raise LLMCacheError(f"cannot read --llm-cache {p}: "
                                    f"{exc.strerror or exc}") from None
            if head and head != SQLITE_MAGIC:
                raise self._fail("not an SQLite file")
        else:
            try:
                p.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise LLMCacheError(f"cannot make the folder of --llm-cache {p}: "
                                    f"{exc.strerror or exc}") from None
        try:
            conn = sqlite3.connect(str(p), timeout=BUSY_TIMEOUT_S, isolation_level=None,
                                   check_same_thread=False)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            self._check(conn)
        except sqlite3.DatabaseError as exc:
            raise self._damaged(_first_line(exc)) from None
        self._conn, self._pid = conn, os.getpid()
        return conn

    def _check(self, conn: sqlite3.Connection) -> None:
        """Make the tables of a new file, or check an existing one is a whole cache."""
        conn.execute("BEGIN IMMEDIATE")
        try:
            tables = {r[0] for r in conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not tables:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        conn.execute(statement)
                conn.executemany("INSERT INTO meta VALUES (?, ?)",
                                 [("format", FORMAT), ("version", str(VERSION))])
            elif not {"meta", "answers", "files"} <= tables:
                raise self._fail("an SQLite file of something else")
            else:
                meta = dict(conn.execute("SELECT name, value FROM meta"))
                if meta.get("format") != FORMAT:
                    raise self._fail("an SQLite file of something else")
                if meta.get("version") != str(VERSION):
                    raise self._fail(f"version {meta.get('version')}, this hecg reads "
                                     f"{VERSION}")
            found = [r[0] for r in conn.execute("PRAGMA quick_check(5)")]
            if found != ["ok"]:
                lines = [ln for f in found for ln in str(f).splitlines()
                         if ln.strip() and not ln.startswith("***")]
                raise self._damaged(lines[0] if lines else "no answer from its check")
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise

    # -- reading and writing -------------------------------------------------------------------
    def _turn_off(self, exc: Exception) -> None:
        if not self.broken:
            log.warning("the LLM answer cache %s failed (%s); the model answers from now on",
                        self.path, _first_line(exc))
        self.broken = True

    def get(self, request: str) -> ChatResult | None:
        """The answer recorded for ``request`` (``source="cache"``), or ``None``."""
        if self.broken:
            return None
        key = hashlib.sha256(request.encode()).hexdigest()
        try:
            with self._lock:
                row = self._connect().execute(
                    "SELECT request, answer, model, tokens_in, tokens_out, latency_s, "
                    "done_reason, checksum FROM answers WHERE key = ?", (key,)).fetchone()
        except (sqlite3.Error, LLMCacheError) as exc:
            self._turn_off(exc)
            return None
        if row is None:
            return None
        req, answer, model, t_in, t_out, lat, reason, check = row
        if req != request or check != _checksum(req, answer, model, t_in, t_out, lat, reason):
            self._turn_off(ValueError(f"a row of key {key[:12]} does not match its checksum"))
            return None
        return ChatResult(answer, model, float(lat), int(t_in), int(t_out), reason,
                          source="cache")

    def put(self, request: str, res: ChatResult) -> None:
        """Keep ``res`` as the answer of ``request`` (the first answer kept stays)."""
        if self.broken:
            return
        key = hashlib.sha256(request.encode()).hexdigest()
        fields = (res.text, res.model, int(res.tokens_in), int(res.tokens_out),
                  float(res.latency_s), str(res.done_reason or ""))
        try:
            with self._lock:
                self._connect().execute(
                    "INSERT OR IGNORE INTO answers VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (key, request, *fields, time.time(), _checksum(request, *fields)))
        except (sqlite3.Error, LLMCacheError) as exc:
            self._turn_off(exc)

    def file_digest(self, path: str | os.PathLike[str]) -> str:
        """The SHA-256 of a file (a model's weights), kept by path, size and mtime so that
        it is read once per change, not once per process."""
        st = os.stat(path)
        ident = (str(Path(path).resolve()), st.st_size, st.st_mtime_ns)
        if ident in _DIGESTS:
            return _DIGESTS[ident]
        if not self.broken:
            try:
                with self._lock:
                    row = self._connect().execute(
                        "SELECT sha256 FROM files WHERE path = ? AND size = ? AND mtime_ns = ?",
                        ident).fetchone()
                if row:
                    _DIGESTS[ident] = row[0]
                    return row[0]
            except (sqlite3.Error, LLMCacheError) as exc:
                self._turn_off(exc)
        sha = _DIGESTS[ident] = sha256_file(path)
        if not self.broken:
            try:
                with self._lock:
                    self._connect().execute("INSERT OR REPLACE INTO files VALUES (?, ?, ?, ?)",
                                            (*ident, sha))
            except (sqlite3.Error, LLMCacheError) as exc:
                self._turn_off(exc)
        return sha

    def __len__(self) -> int:
        with self._lock:
            return int(self._connect().execute("SELECT COUNT(*) FROM answers").fetchone()[0])


_DIGESTS: dict[tuple, str] = {}     # file digests this process knows, by path, size, mtime


def sha256_file(path: str | os.PathLike[str]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


# -- the caches of this process -------------------------------------------------------------
_OPEN: dict[str, AnswerCache | None] = {}
_OPEN_LOCK = threading.Lock()


def open_cache(spec: str | None) -> AnswerCache | None:
    """The cache ``--llm-cache`` names: ``off`` none, a path that file, unset the default
    (:func:`default_path`). Opened once per process and spec.

    A file named on purpose that is not a cache raises :class:`LLMCacheError`; the default
    one is left alone, with one warning, and no cache is used.
    """
    if spec == OFF:
        return None
    explicit = spec not in (None, "")
    path = Path(spec) if explicit else default_path()
    name = str(path.absolute())
    with _OPEN_LOCK:
        if name not in _OPEN:
            try:
                _OPEN[name] = AnswerCache(path)
            except LLMCacheError as exc:
                if explicit:
                    raise
                log.warning("%s; running without the LLM answer cache", exc)
                _OPEN[name] = None
        return _OPEN[name]


def close_caches() -> None:
    """Forget the caches opened so far (tests point ``XDG_CACHE_HOME`` elsewhere)."""
    with _OPEN_LOCK:
        for c in _OPEN.values():
            if c is not None and c._conn is not None and c._pid == os.getpid():
                c._conn.close()
        _OPEN.clear()
        _WRAPPED.clear()


def check_spec(spec: str | None) -> None:
    """Open the cache ``spec`` names now, so a bad file fails before anything runs."""
    open_cache(spec)


# -- a cache in front of a backend -----------------------------------------------------------
@dataclass
class CachedBackend:
    """``inner`` with ``cache`` in front: an answer the cache holds for the same key is
    served from it; any other is asked of ``inner`` and kept.

    A backend says what decides its answers through ``cache_identity(cache)`` (a JSON
    object, or ``None`` when it cannot say, e.g. a server that gives no model digest: then
    every call goes to it, with one warning).
    """

    inner: Any
    cache: AnswerCache

    def __post_init__(self):
        self.name = self.inner.name
        self.timeout_s = self.inner.timeout_s
        self._identity: dict[str, Any] | None = None
        self._known = False

    def __getattr__(self, name: str):
        if name == "inner":   # before __init__ (unpickling)
            raise AttributeError(name)
        return getattr(self.inner, name)

    def identity(self) -> dict[str, Any] | None:
        if not self._known:
            ident = getattr(self.inner, "cache_identity", None)
            self._identity = ident(self.cache) if callable(ident) else None
            self._known = True
            if self._identity is None:
                log.warning("%s cannot name its model's digest: its answers are not cached",
                            self.name)
        return self._identity

    def chat(self, messages: list[Message], schema: dict[str, Any] | None = None,
             max_tokens: int = 512, temperature: float = 0.0) -> ChatResult:
        ident = self.identity()
        if ident is None:
            return self.inner.chat(messages, schema, max_tokens=max_tokens,
                                   temperature=temperature)
        req = request_text(ident, "chat", {"messages": list(messages), "schema": schema,
                                           "max_tokens": int(max_tokens),
                                           "temperature": float(temperature)})
        hit = self.cache.get(req)
        if hit is not None:
            return hit
        res = self.inner.chat(messages, schema, max_tokens=max_tokens, temperature=temperature)
        self.cache.put(req, res)
        res.source = "model"
        return res

    def embed(self, texts: list[str]) -> list[list[float]]:
        ident = self.identity()
        if ident is None:
            return self.inner.embed(texts)
        req = request_text(ident, "embed", {"texts": list(texts)})
        hit = self.cache.get(req)
        if hit is not None:
            try:
                return json.loads(hit.text)
            except ValueError:
                pass
        vecs = self.inner.embed(texts)
        self.cache.put(req, ChatResult(json.dumps(vecs), self.name, 0.0))
        return vecs


_WRAPPED: dict[tuple, CachedBackend] = {}


def with_cache(backend, spec: str | None):
    """``backend`` behind the cache ``spec`` names (itself when that is ``off``, when it is
    ``None``, or when the default cache cannot be used)."""
    if backend is None:
        return None
    cache = open_cache(spec)
    if cache is None:
        return backend
    key = (id(backend), str(cache.path), os.getpid())
    if key not in _WRAPPED:
        _WRAPPED[key] = CachedBackend(backend, cache)
    return _WRAPPED[key]


__all__ = ["AnswerCache", "CachedBackend", "LLMCacheError", "default_path", "open_cache",
           "with_cache", "check_spec", "close_caches", "request_text", "OFF"]
