"""Sessions: a versioned, append-only JSONL event log of one episode.

A session file holds one JSON object per line:

* line 1, the header: ``{"type": "header", "format": "hecg-session", "version": 1,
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
Values are converted before they are written (:func:`to_jsonable`):

* numpy scalars become Python numbers, numpy arrays and tuples / sets become lists
  (sets sorted);
* enums become their value (so a ``str`` enum such as ``ErrorType`` becomes its string);
* dataclasses become ``obj.to_json()`` when they have it, else ``dataclasses.asdict(obj)``;
* ``pathlib.Path`` becomes a string; dict keys become strings, as JSON writes them;
* the floats ``inf``, ``-inf`` and ``nan`` become the *strings* ``"inf"``, ``"-inf"`` and
  ``"nan"`` (strict JSON has no such numbers). Readers turn them back with
  :func:`decode_float`.

Anything else that JSON cannot hold raises ``TypeError``.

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

import dataclasses
import json
import math
import os
import re
import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

import hecg
from hecg.exceptions import ConfigError, SessionCorruptError, SessionError

FORMAT = "hecg-session"
VERSION = 1
DEFAULT_FOLDER = "sessions"

# Header keys that the writer sets itself; values given for them by a caller are replaced.
RESERVED_HEADER_KEYS = ("type", "format", "version", "hecg_version", "session_id", "created")

_FLOAT_NAMES = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _now() -> datetime:
    return datetime.now(UTC)


def _iso(t: datetime) -> str:
    return t.isoformat(timespec="milliseconds")


# ---------------------------------------------------------------------------------------------
# encoding


def _encode_float(x: float) -> float | str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _encode_key(k: Any) -> str:
    """Dict keys become strings, as JSON would write them (so that mixed keys can be sorted)."""
    if isinstance(k, Enum):
        k = k.value
    if isinstance(k, np.generic):
        k = k.item()
    if isinstance(k, str):
        return str(k)
    if k is None or isinstance(k, bool):
        return json.dumps(k)
    if isinstance(k, int):
        return str(int(k))
    if isinstance(k, float):
        return str(_encode_float(float(k)))
    raise TypeError(f"cannot write a dict key of type {type(k).__name__} to a session")


def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` into plain JSON values, following the rules of the module docstring.

    Examples
    --------
    >>> from hecg.error_types import ErrorType
    >>> to_jsonable({"t": ErrorType.TIMEOUT, "xs": (1, 2.5), "e": float("-inf")})
    {'t': 'Timeout', 'xs': [1, 2.5], 'e': '-inf'}
    """
    if obj is None or isinstance(obj, bool):
        return obj
    if isinstance(obj, Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, str):
        return str(obj)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _encode_float(float(obj))
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, dict):
        return {_encode_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, set | frozenset):
        return [to_jsonable(v) for v in sorted(obj)]
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        to_json = getattr(obj, "to_json", None)
        return to_jsonable(to_json() if callable(to_json) else dataclasses.asdict(obj))
    raise TypeError(f"cannot write a value of type {type(obj).__name__} to a session")


def decode_float(value: Any) -> float | None:
    """Read back a float written by a session: numbers and ``"inf"/"-inf"/"nan"``.

    ``None`` stays ``None``; anything else raises ``ValueError``.

    Examples
    --------
    >>> decode_float("inf"), decode_float(0.25), decode_float(3), decode_float(None)
    (inf, 0.25, 3.0, None)
    """
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f"not a float: {value!r}")
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str) and value in _FLOAT_NAMES:
        return _FLOAT_NAMES[value]
    raise ValueError(f"not a float: {value!r}")


def _dumps(record: dict[str, Any]) -> str:
    return json.dumps(to_jsonable(record), sort_keys=True, separators=(",", ":"),
                      allow_nan=False, ensure_ascii=False)


# ---------------------------------------------------------------------------------------------
# writing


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
    """

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any]):
        self._path = Path(path)
        self._session_id = uuid.uuid4().hex
        self._steps = 0
        self._closed = False
        first = {k: v for k, v in dict(header).items() if k not in RESERVED_HEADER_KEYS}
        first.update(type="header", format=FORMAT, version=VERSION,
                     hecg_version=hecg.__version__, session_id=self._session_id,
                     created=_iso(_now()))
        line = _dumps(first)  # fail on a bad value before the file exists
        try:
            self._path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SessionError(f"{self._path.parent}: cannot create the session folder "
                               f"({e.strerror or 'a file is in the way'})") from None
        if self._path.exists():
            raise SessionError(f"{self._path}: session file exists; refusing to overwrite it")
        # the header is on disk under a hidden name first and the file appears under its own
        # name only with it, so a kill at any moment never leaves an empty session file
        tmp = self._path.with_name(f".{self._path.name}.{self._session_id}.tmp")
        try:
            with open(tmp, "x", encoding="utf-8", newline="\n") as f:
                f.write(line + "\n")
                f.flush()
                os.fsync(f.fileno())
            try:
                os.link(tmp, self._path)   # fails if the name was taken meanwhile
            finally:
                tmp.unlink()
            self._file = open(self._path, "a", encoding="utf-8", newline="\n")
        except FileExistsError:
            raise SessionError(
                f"{self._path}: session file exists; refusing to overwrite it") from None
        except OSError as e:
            raise SessionError(f"{self._path}: cannot create session file ({e.strerror})") from None
        _fsync_dir(self._path.parent)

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
    def _write_line(self, line: str) -> None:
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def _record(self, kind: str, record: dict[str, Any]) -> None:
        if self._closed:
            raise SessionError(f"{self._path}: session is closed")
        if record.get("type", kind) != kind:
            raise ValueError(f"record type {record['type']!r} given to a {kind!r} record")
        self._write_line(_dumps({**record, "type": kind}))

    def write_step(self, record: dict[str, Any]) -> int:
        """Append ``{"type": "step", **record}``; return the step's index (0, 1, ...)."""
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
        ``footer`` sets them.
        """
        if self._closed:
            return
        try:
            self._record("footer", {"steps": self._steps, "closed": _iso(_now()), **(footer or {})})
        finally:
            self._closed = True
            self._file.close()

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


def _fsync_dir(folder: Path) -> None:
    """Make the new file's directory entry durable too (POSIX only)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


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
    """

    path: Path
    header: dict[str, Any]
    steps: list[dict[str, Any]] = field(default_factory=list)
    records: list[dict[str, Any]] = field(default_factory=list)
    footer: dict[str, Any] | None = None
    torn: bool = False

    @property
    def complete(self) -> bool:
        """Whether the writer closed the session (it has a footer)."""
        return self.footer is not None

    @property
    def session_id(self) -> str:
        return str(self.header.get("session_id", ""))


def read_session(path: str | os.PathLike[str]) -> Session:
    """Read a session file.

    Raises
    ------
    SessionError
        The file is missing or empty, or was written by a newer session format version.
    SessionCorruptError
        A damaged line before the last one, a missing or invalid header, another format, a
        record after the footer. The message names the file and the line.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SessionError(f"{path}: no such session file") from None
    except OSError as e:
        raise SessionError(f"{path}: cannot read session file ({e.strerror})") from None
    if not data:
        raise SessionError(f"{path}: empty session file")

    lines = data.split(b"\n")
    torn = False
    if lines[-1] == b"":
        lines.pop()
    else:  # no trailing newline: the writer was stopped in the middle of this line
        lines.pop()
        torn = True

    parsed: list[dict[str, Any]] = []
    for n, raw in enumerate(lines, start=1):
        try:
            rec = json.loads(raw)
        except ValueError as e:
            if n == len(lines) and not torn:
                torn = True  # damaged last line: dropped like a torn one
                break
            reason = e.msg if isinstance(e, json.JSONDecodeError) else "not UTF-8"
            raise SessionCorruptError(f"{path}: line {n}: invalid JSON ({reason})") from None
        if not isinstance(rec, dict) or not isinstance(rec.get("type"), str):
            raise SessionCorruptError(f"{path}: line {n}: not a session record (no 'type')")
        parsed.append(rec)

    if not parsed:
        raise SessionCorruptError(f"{path}: line 1: no complete header line")
    header = parsed[0]
    _check_header(path, header)

    session = Session(path=path, header=header, torn=torn)
    for n, rec in enumerate(parsed[1:], start=2):
        kind = rec["type"]
        if session.footer is not None:
            raise SessionCorruptError(f"{path}: line {n}: {kind!r} record after the footer")
        if kind == "header":
            raise SessionCorruptError(f"{path}: line {n}: second header")
        session.records.append(rec)
        if kind == "step":
            session.steps.append(rec)
        elif kind == "footer":
            session.footer = rec
    return session


def _check_header(path: Path, header: dict[str, Any]) -> None:
    if header.get("type") != "header":
        raise SessionCorruptError(f"{path}: line 1: no header (first record is {header['type']!r})")
    if header.get("format") != FORMAT:
        raise SessionCorruptError(
            f"{path}: line 1: not a hecg session (format {header.get('format')!r}, "
            f"expected {FORMAT!r})")
    version = header.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise SessionCorruptError(f"{path}: line 1: invalid session version {version!r}")
    if version > VERSION:
        raise SessionError(
            f"{path}: written by a newer hecg ({header.get('hecg_version', '?')}, session "
            f"version {version}); this hecg {hecg.__version__} reads versions up to {VERSION}")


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
