"""Sessions: a versioned, append-only JSONL event log of one episode.

A session file holds one JSON object per line:

* line 1, the header: ``{"type": "header", "format": "hecg-session", "version": 2,
  "hecg_version": ..., "session_id": ..., "created": ..., **caller's header}``;
* then any number of records, ``{"type": "step", ...}`` for executor steps and
  ``{"type": <kind>, ...}`` for anything else (a plan, a replan, an LLM call);
* last, once the episode is over, the footer ``{"type": "footer", ...}``.

Every line is written with sorted keys and compact separators, then flushed and
``fsync``-ed, so a process killed at any point (even ``kill -9``) loses at most the line it
was writing. :func:`read_session` tolerates exactly that: a torn last line is dropped and
reported as ``Session.torn``; damage anywhere else is a :class:`SessionCorruptError`.

JSON encoding
-------------
Values are converted before they are written, by the rules of :mod:`hecg.io.jsonvalues`
(numpy values, enums, dataclasses, paths; ``inf``, ``-inf`` and ``nan`` as the *strings*
``"inf"``, ``"-inf"`` and ``"nan"``, which :func:`~hecg.io.jsonvalues.decode_float` turns back).
The fields of step records and their check are in :mod:`hecg.records.step_records`.

Examples
--------
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "demo.jsonl"
>>> with SessionWriter(path, {"task_id": "t1"}) as w:
...     _ = w.write_step({"step": 0, "error": float("inf")})
>>> s = read_session(path)
>>> s.header["task_id"], len(s.steps), s.complete
('t1', 1, True)
>>> decode_float(s.steps[0]["error"])
inf
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import threading
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import hecg
from hecg.exceptions import ConfigError, SessionCorruptError, SessionError
from hecg.io import safeio
from hecg.io.jsonvalues import decode_float, encode_line, to_jsonable
from hecg.io.records import type_name

FORMAT = "hecg-session"
#: 2: an L4 answer is always its own ``human`` record and no step of the budget (version 1
#: folded a batch run's answer into its ``escalate`` record); versions 1 and 2 are read
VERSION = 2
DEFAULT_FOLDER = "sessions"

# Header keys that the writer sets itself; values given for them by a caller are replaced.
RESERVED_HEADER_KEYS = ("type", "format", "version", "hecg_version", "session_id", "created")


def _now() -> datetime:
    return datetime.now(UTC)


def _iso(t: datetime) -> str:
    return t.isoformat(timespec="milliseconds")


# ---------------------------------------------------------------------------------------------
# writing

#: errors of ``os.link`` that mean "this filesystem has no hard links" (not "the name exists")
_NO_LINKS = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK,
             errno.ENOSYS}


def _strerror(e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return "no space left on the device"
    return e.strerror or str(e)


def write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to ``fd`` (``os.write`` may write fewer), then fsync."""
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        if n <= 0:
            raise OSError(errno.EIO, "nothing written")
        view = view[n:]
    os.fsync(fd)


def _unlink(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


class SessionWriter:
    """Append records to a new session file, each one on disk before the call returns.

    Parameters
    ----------
    path : the file to create; its parent folders are created. An existing file is never
        overwritten (``SessionError``).
    header : caller fields of the header line (task, variant, seed, options...). The keys
        ``type, format, version, hecg_version, session_id, created`` are set by the writer.

    Used as a context manager, it writes a footer ``{"status": "aborted", "error": ...}``
    when the block raises, and a plain footer when it ends normally and :meth:`close` was
    not called in it.

    Notes
    -----
    The writer may be shared by threads (the workbench's worker steps while its UI thread
    closes the session on quit): records are written one at a time, and once the footer is
    written every later record is refused with ``SessionError``, so no record ever follows
    the footer.

    When a write fails (a full disk, an I/O error), the part of the line that reached the
    file is cut off again where possible, the writer refuses every later record, and the
    file stays a readable session without a footer (``SessionError`` in one line; no
    ``OSError`` leaves the writer).

    The file appears under its name only with its header in it: the header is written to a
    hidden temporary file that is then hard-linked to the name. Where the filesystem has no
    hard links the file is created under its name exclusively and the header written into
    it; nothing is left behind when that fails.
    """

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any]):
        self._path = Path(path)
        self._session_id = uuid.uuid4().hex
        self._steps = 0
        self._closed = False
        self._failed: str | None = None
        self._lock = threading.RLock()
        first = {k: v for k, v in dict(header).items() if k not in RESERVED_HEADER_KEYS}
        first.update(type="header", format=FORMAT, version=VERSION,
                     hecg_version=hecg.__version__, session_id=self._session_id,
                     created=_iso(_now()))
        line = encode_line(first) + b"\n"  # fail on a bad value before the file exists
        try:
            self._path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SessionError(f"{self._path.parent}: cannot create the session folder "
                               f"({e.strerror or 'a file is in the way'})") from None
        if self._path.exists():
            raise SessionError(f"{self._path}: session file exists; refusing to overwrite it")
        self._fd = self._create(line)
        self._size = len(line)
        safeio.fsync_dir(self._path.parent)

    def _create(self, line: bytes) -> int:
        """Create the file holding only ``line``; its descriptor, open for appending."""
        # the header is on disk under a hidden name first and the file appears under its own
        # name only with it, so a kill at any moment never leaves an empty session file
        tmp = self._path.with_name(f".{self._path.name}.{self._session_id}.tmp")
        flags = os.O_WRONLY | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(tmp, flags | os.O_CREAT | os.O_EXCL, 0o666)
        except OSError as e:
            raise SessionError(f"{self._path}: cannot create session file "
                               f"({_strerror(e)})") from None
        try:
            try:
                write_all(fd, line)
            except OSError as e:
                raise SessionError(f"{self._path}: cannot create session file "
                                   f"({_strerror(e)})") from None
            try:
                os.link(tmp, self._path)   # fails if the name was taken meanwhile
            except FileExistsError:
                raise SessionError(
                    f"{self._path}: session file exists; refusing to overwrite it") from None
            except OSError as e:
                if e.errno not in _NO_LINKS:
                    raise SessionError(f"{self._path}: cannot create session file "
                                       f"({_strerror(e)})") from None
                os.close(fd)
                fd = -1
                _unlink(tmp)
                return self._create_in_place(line)
        except BaseException:
            if fd >= 0:
                os.close(fd)
            raise
        finally:
            _unlink(tmp)
        return fd

    def _create_in_place(self, line: bytes) -> int:
        """Without hard links: create the name exclusively, write the header, fsync."""
        flags = os.O_WRONLY | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(self._path, flags | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            raise SessionError(
                f"{self._path}: session file exists; refusing to overwrite it") from None
        except OSError as e:
            raise SessionError(f"{self._path}: cannot create session file "
                               f"({_strerror(e)})") from None
        try:
            write_all(fd, line)
        except BaseException as e:
            os.close(fd)
            _unlink(self._path)   # ours: created exclusively just now
            if isinstance(e, OSError):
                raise SessionError(f"{self._path}: cannot create session file "
                                   f"({_strerror(e)})") from None
            raise
        return fd

    # -- properties ---------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        return self._path

    @property
    def session_id(self) -> str:
        return self._session_id

    @property
    def steps_written(self) -> int:
        """Step records in the file, copied ones included."""
        return self._steps

    @property
    def closed(self) -> bool:
        return self._closed

    # -- writing ------------------------------------------------------------------------------
    def _write_line(self, line: bytes) -> None:
        """Append one encoded line; on failure cut the file back and refuse later records."""
        try:
            write_all(self._fd, line + b"\n")
        except OSError as e:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)   # no torn line left where it can be helped
            self._failed = _strerror(e)
            self._close_fd()
            raise SessionError(f"{self._path}: cannot write to the session file "
                               f"({self._failed}); the records before are kept") from None
        self._size += len(line) + 1

    def _check_open(self) -> None:
        if self._failed is not None:
            raise SessionError(f"{self._path}: session is closed after a failed write "
                               f"({self._failed})")
        if self._closed:
            raise SessionError(f"{self._path}: session is closed")

    def _record(self, kind: str, record: dict[str, Any]) -> None:
        if record.get("type", kind) != kind:
            raise ValueError(f"record type {record['type']!r} given to a {kind!r} record")
        line = encode_line({**record, "type": kind})
        with self._lock:
            self._check_open()
            self._write_line(line)

    def write_step(self, record: dict[str, Any]) -> int:
        """Append ``{"type": "step", **record}``; return the step's index (0, 1, ...)."""
        with self._lock:
            self._check_open()
            self._record("step", record)
            self._steps += 1
            return self._steps - 1

    def write(self, kind: str, record: dict[str, Any]) -> None:
        """Append a record of another type, ``{"type": kind, **record}``."""
        if kind == "step":
            self.write_step(record)
            return
        if kind in ("header", "footer") or not kind:
            raise ValueError(
                f"cannot write a {kind!r} record with write(); use close() for the footer")
        self._record(kind, record)

    def close(self, footer: dict[str, Any] | None = None) -> None:
        """Append the footer and close the file; a no-op when already closed.

        The footer gets ``steps`` (steps written) and ``closed`` (ISO UTC time) unless
        ``footer`` sets them. After a failed write there is no footer (the file reads as an
        interrupted session) and this only closes the file.
        """
        with self._lock:
            if self._closed:
                return
            try:
                if self._failed is None:
                    self._record("footer", {"steps": self._steps, "closed": _iso(_now()),
                                            **(footer or {})})
            finally:
                self._closed = True
                self._close_fd()

    def _close_fd(self) -> None:
        if self._fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._closed:
            return
        if exc_type is None:
            self.close()
        else:
            self.close({"status": "aborted", "error": f"{exc_type.__name__}: {exc}"})

    def __repr__(self) -> str:
        return f"SessionWriter({str(self._path)!r}, steps={self._steps}, closed={self._closed})"


# ---------------------------------------------------------------------------------------------
# reading


@dataclass
class Session:
    """A session as read back from its file.

    Attributes
    ----------
    header : the header line.
    steps : the step records, in order (each still has ``"type": "step"``).
    records : every record after the header, in order: steps, other kinds and the footer.
    footer : the footer, or ``None`` if the writer never closed the file (killed, crashed).
    torn : the last line was incomplete and was dropped.
    step_lines : the line number of each step record in the file (for messages).
    """

    path: Path
    header: dict[str, Any]
    steps: list[dict[str, Any]] = field(default_factory=list)
    records: list[dict[str, Any]] = field(default_factory=list)
    footer: dict[str, Any] | None = None
    torn: bool = False
    step_lines: list[int] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Whether the writer closed the session (it has a footer)."""
        return self.footer is not None

    @property
    def session_id(self) -> str:
        return str(self.header.get("session_id", ""))

    def where(self, step: int) -> str:
        """How messages name step record ``step``: ``"<file>: line <n>: step <step>"``."""
        n = self.step_lines[step] if 0 <= step < len(self.step_lines) else None
        return f"{self.path}: " + (f"line {n}: " if n else "") + f"step {step}"


def _syntax_error(raw: bytes) -> bool:
    """Whether ``raw`` fails to parse as JSON because it is cut short or garbled (what a
    torn write leaves), not because of its nesting or its numbers."""
    try:
        json.loads(raw)
    except json.JSONDecodeError:
        return True
    except (ValueError, RecursionError):
        return False
    return False


def read_session(path: str | os.PathLike[str]) -> Session:
    """Read a session file.

    Raises
    ------
    SessionError
        The file is missing, empty or too large, or was written by a newer session format
        version.
    SessionCorruptError
        A damaged line before the last one, a missing or invalid header, another format, a
        record after the footer, JSON nested too deeply or with over-long numbers. The
        message names the file and the line.
    """
    path = Path(path)
    try:
        data = safeio.read_bytes(path, kind="session", error=SessionError)
    except SessionError as exc:
        if not path.exists() and not path.is_symlink():
            raise SessionError(f"{path}: no such session file") from None
        raise exc from None
    if not data:
        raise SessionError(f"{path}: empty session file")

    lines = data.split(b"\n")
    torn = False
    if lines[-1] == b"":
        lines.pop()
    else:  # no trailing newline: the writer was stopped in the middle of this line
        lines.pop()
        torn = True

    parsed: list[tuple[int, dict[str, Any]]] = []
    for n, raw in enumerate(lines, start=1):
        try:
            rec = safeio.loads(raw, error=SessionCorruptError, what=f"{path}: line {n}")
        except SessionCorruptError:
            if n == len(lines) and not torn and _syntax_error(raw):
                torn = True  # damaged last line: dropped like a torn one
                break
            raise
        if not isinstance(rec, dict) or not isinstance(rec.get("type"), str) \
                or not rec["type"]:
            raise SessionCorruptError(f"{path}: line {n}: not a session record (no 'type')")
        parsed.append((n, rec))

    if not parsed:
        raise SessionCorruptError(f"{path}: line 1: no complete header line")
    header = parsed[0][1]
    _check_header(path, header)

    session = Session(path=path, header=header, torn=torn)
    for n, rec in parsed[1:]:
        kind = rec["type"]
        if session.footer is not None:
            raise SessionCorruptError(f"{path}: line {n}: {_short(kind)!r} record after "
                                      "the footer")
        if kind == "header":
            raise SessionCorruptError(f"{path}: line {n}: second header")
        session.records.append(rec)
        if kind == "step":
            session.steps.append(rec)
            session.step_lines.append(n)
        elif kind == "footer":
            session.footer = rec
    return session


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_header(path: Path, header: dict[str, Any]) -> None:
    if header.get("type") != "header":
        raise SessionCorruptError(
            f"{path}: line 1: no header (first record is {_short(header['type'])!r})")
    fmt = header.get("format")
    if fmt != FORMAT:
        shown = repr(_short(fmt)) if isinstance(fmt, str) else type_name(fmt)
        raise SessionCorruptError(
            f"{path}: line 1: not a hecg session (format {shown}, expected {FORMAT!r})")
    version = header.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        shown = _short(repr(version)) if isinstance(version, int | float | str) \
            else type_name(version)
        raise SessionCorruptError(f"{path}: line 1: invalid session version {shown}")
    if version > VERSION:
        by = header.get("hecg_version", "?")
        by = _short(by, 30) if isinstance(by, str) else "?"
        shown = version if version < 10**6 else "(a huge number)"
        raise SessionError(
            f"{path}: written by a newer hecg ({by}, session version {shown}); this hecg "
            f"{hecg.__version__} reads versions up to {VERSION}")


# ---------------------------------------------------------------------------------------------
# paths and forks

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _slug(text: Any) -> str:
    return _UNSAFE.sub("_", str(text)).strip("_") or "x"


def new_session_path(folder: str | os.PathLike[str] | None, task_id: str, variant: str,
                     seed: int, *, now: datetime | None = None) -> Path:
    """A fresh file name ``<folder>/<yyyymmdd-HHMMSS>-<task>-<variant>-s<seed>.jsonl`` (UTC).

    ``folder=None`` means :data:`DEFAULT_FOLDER` (relative to the working directory).
    Characters other than letters, digits, ``.``, ``_`` and ``-`` in the task and variant
    become ``_``. When the name exists, ``-2``, ``-3``... is added before ``.jsonl``.
    Nothing is created.

    Examples
    --------
    >>> from datetime import datetime, UTC
    >>> t = datetime(2025, 1, 2, 3, 4, 5, tzinfo=UTC)
    >>> new_session_path("runs", "t 7", "hecg", 3, now=t).as_posix()
    'runs/20250102-030405-t_7-hecg-s3.jsonl'
    """
    base = Path(DEFAULT_FOLDER if folder is None else folder)
    t = (now or _now()).astimezone(UTC)
    stem = f"{t:%Y%m%d-%H%M%S}-{_slug(task_id)}-{_slug(variant)}-s{int(seed)}"
    candidate = base / f"{stem}.jsonl"
    n = 2
    while candidate.exists():
        candidate = base / f"{stem}-{n}.jsonl"
        n += 1
    return candidate


def append_only_copy(src_session: Session | str | os.PathLike[str],
                     dst_path: str | os.PathLike[str], upto_step: int,
                     header_updates: dict[str, Any]) -> SessionWriter:
    """Start a new session holding the first ``upto_step`` steps of another one.

    The source file is only read. The new header is the source header updated with
    ``header_updates`` (and a new ``session_id`` and ``created``); to fork at step ``k`` the
    caller passes ``parent={"session_id": ..., "path": ..., "step": k}`` in it. Besides the
    steps, every other record written before step ``upto_step`` is copied (the footer never).

    Returns
    -------
    SessionWriter
        Open, with ``steps_written == upto_step``, ready for the steps that follow.

    Raises
    ------
    ConfigError
        ``upto_step`` is negative or larger than the number of steps of the source.
    """
    src = src_session if isinstance(src_session, Session) else read_session(src_session)
    if not 0 <= upto_step <= len(src.steps):
        raise ConfigError(
            f"cannot fork {src.path} at step {upto_step}: it has {len(src.steps)} steps")
    header = {**src.header, **header_updates}
    writer = SessionWriter(dst_path, header)
    try:
        copied = 0
        for rec in src.records:
            if rec["type"] == "footer":
                continue
            if rec["type"] == "step":
                if copied == upto_step:
                    break
                copied += 1
            writer.write(rec["type"], rec)
    except BaseException:
        writer.close({"status": "aborted", "error": "copy failed"})
        raise
    return writer


__all__ = ["FORMAT", "VERSION", "DEFAULT_FOLDER", "RESERVED_HEADER_KEYS", "Session",
           "SessionWriter", "read_session", "new_session_path", "append_only_copy",
           "decode_float", "encode_line", "to_jsonable"]
