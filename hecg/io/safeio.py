"""Reading and writing files that nobody trusts, in bounded time and memory.

Every file the workbench opens may come from someone else: sessions, plan graphs,
experience, results, annotations, recorded LLM answers. This module is the one place that
turns what the standard library raises on hostile input (deep nesting, integers of
thousands of digits, invalid UTF-8, lone surrogates, files too large to hold) into the
project's own errors, and the one place that writes files so that a failure or a kill
never leaves a half-written file, another file replaced, or a temporary file behind.

Examples
--------
>>> from hecg.exceptions import PlanError
>>> loads('{"a": [1, 2]}', error=PlanError, what="plan.json")
{'a': [1, 2]}
>>> loads("[" * 100_000, error=PlanError, what="plan.json")
Traceback (most recent call last):
...
hecg.exceptions.PlanError: plan.json: invalid JSON (nested too deeply)
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import tempfile
from collections.abc import Iterator
from itertools import accumulate
from pathlib import Path
from typing import Any

from hecg.exceptions import HECGError

#: The most bytes one file of each kind may hold; past it the file is refused unread.
LIMITS: dict[str, int] = {
    "session": 512 * 2**20,
    "graph": 16 * 2**20,
    "experience": 2 * 2**30,
    "results": 1 * 2**30,
    "annotations": 256 * 2**20,
    "answers": 256 * 2**20,   # a file of recorded answers (EAI's outputs)
    "answer": 1 * 2**20,      # one answer of a language model
    "profile": 1 * 2**20,
    "policy": 16 * 2**20,
    "tasks": 16 * 2**20,      # a list of task ids (bench --tasks)
    "campaign": 1 * 2**20,    # a rating campaign's description, a ratings report
    "campaign items": 256 * 2**20,
    "campaign key": 64 * 2**20,
    "ratings": 256 * 2**20,   # one rater's ratings file
    "rater rules": 1 * 2**20,
}

#: JSON nesting deeper than this is refused before the parser recurses into it.
MAX_DEPTH = 200


def _depth_ok(text: str | bytes, limit: int = MAX_DEPTH) -> bool:
    """Whether brackets nest at most ``limit`` deep (strings are skipped), in linear time.

    >>> _depth_ok("[" * 3 + "]" * 3, limit=3), _depth_ok("[" * 4 + "]" * 4, limit=3)
    (True, False)
    >>> _depth_ok('["[[[[", {"a": "]]"}]', limit=2)
    True
    """
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    # only run the scan when the text has enough brackets to matter
    if text.count("[") + text.count("{") <= limit:
        return True
    bare = _STRING.sub("", text)          # strings (escapes and all) hold no structure
    if '"' in bare:                        # an unterminated string: the parser will say so;
        bare = bare[:bare.index('"')]      # only the brackets before it count
    brackets = _NOT_BRACKET.sub("", bare)
    if brackets.count("[") + brackets.count("{") <= limit:
        return True
    return max(accumulate(1 if c in "[{" else -1 for c in brackets)) <= limit


_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_BRACKET = re.compile(r"[^\[\]{}]+")


def loads(text: str | bytes, *, error: type[HECGError] = HECGError, what: str = "input",
          limit: int | None = None) -> Any:
    """Parse JSON text; every way it can fail is an ``error`` naming ``what``.

    Parameters
    ----------
    text : the JSON text (``bytes`` must be UTF-8).
    error : the project error to raise (``PlanError``, ``SessionCorruptError``, ...).
    what : how the message names the input (a path, ``"line 3"``, ...).
    limit : the most characters (or bytes) accepted; ``None`` for no limit.

    Examples
    --------
    >>> loads('1' * 5000, what="x")
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: x: invalid JSON (a number with more than 4300 digits)
    """
    if limit is not None and len(text) > limit:
        raise error(f"{what}: too large ({len(text):,} bytes, at most {limit:,})")
    if not _depth_ok(text):
        raise error(f"{what}: invalid JSON (nested too deeply)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{what}: invalid JSON ({e.msg}, line {e.lineno} column {e.colno})") from None
    except UnicodeDecodeError:
        raise error(f"{what}: invalid JSON (not UTF-8)") from None
    except RecursionError:
        raise error(f"{what}: invalid JSON (nested too deeply)") from None
    except ValueError as e:  # int_max_str_digits, and the like
        msg = str(e)
        if "digits" in msg:
            reason = "a number with more than 4300 digits"
        else:
            reason = msg.splitlines()[0] if msg else "unreadable"
        raise error(f"{what}: invalid JSON ({reason})") from None


def read_bytes(path: str | os.PathLike[str], *, kind: str, error: type[HECGError] = HECGError,
               what: str | None = None) -> bytes:
    """The bytes of ``path``, refused with ``error`` when missing, unreadable or over the limit."""
    path = Path(path)
    name = what or str(path)
    limit = LIMITS[kind]
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > limit:
                raise error(f"{name}: too large for a {kind} file "
                            f"({size:,} bytes, at most {limit:,})")
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise error(f"{name}: no such file") from None
    except IsADirectoryError:
        raise error(f"{name}: is a folder, not a file") from None
    except OSError as e:
        raise error(f"{name}: cannot read ({e.strerror or e})") from None
    if len(data) > limit:
        raise error(f"{name}: too large for a {kind} file (over {limit:,} bytes)")
    return data


def read_text(path: str | os.PathLike[str], *, kind: str, error: type[HECGError] = HECGError,
              what: str | None = None) -> str:
    """The UTF-8 text of ``path`` (see :func:`read_bytes`); invalid UTF-8 is an ``error``."""
    data = read_bytes(path, kind=kind, error=error, what=what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{what or path}: not UTF-8 text (byte {e.start})") from None


def load(path: str | os.PathLike[str], *, kind: str, error: type[HECGError] = HECGError,
         what: str | None = None) -> Any:
    """Read and parse the JSON file ``path`` of the given kind (a key of :data:`LIMITS`)."""
    data = read_bytes(path, kind=kind, error=error, what=what)
    return loads(data, error=error, what=what or str(path))


# ---------------------------------------------------------------------------------------------
# writing

# (an annotation line says "hecg-annotation"; the prefix also matches "hecg-annotations")
_RECORDED_FORMATS = (b'"format":"hecg-session"', b'"format": "hecg-session"',
                     b'"format":"hecg-annotation', b'"format": "hecg-annotation')


def is_recorded_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a session or annotation file (its first line says so)."""
    try:
        with open(path, "rb") as f:
            first = f.readline(65536)
    except OSError:
        return False
    return any(tag in first for tag in _RECORDED_FORMATS)


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Flush a folder's entries to disk (a no-op where the platform cannot)."""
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


def _strerror(e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return "no space left on the device"
    return e.strerror or str(e)


def atomic_write(path: str | os.PathLike[str], data: str | bytes, *,
                 error: type[HECGError] = HECGError, protect: bool = True) -> Path:
    """Write ``data`` to ``path`` through a unique temporary file, fsync and rename.

    A failure (full disk, no permission) raises ``error`` in one line; the old ``path`` is
    unchanged and no temporary file is left behind. With ``protect`` (the default) a session
    or annotation file at ``path`` is never replaced.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = atomic_write(d / "out.txt", "hello")
    >>> (d / "out.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello', ['out.txt'])
    """
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogateescape")
    if path.is_dir():
        raise error(f"{path}: is a folder")
    if protect and is_recorded_file(path):
        raise error(f"{path}: is a recorded session or annotation file; refusing to replace it")
    folder = path.parent if str(path.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise error(f"{folder}: cannot create the folder ({_strerror(e)})") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise error(f"{path}: cannot write ({_strerror(e)})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if path.exists():
            with contextlib.suppress(OSError):
                os.chmod(tmp, path.stat().st_mode & 0o7777)
        else:
            with contextlib.suppress(OSError):
                umask = os.umask(0)
                os.umask(umask)
                os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise error(f"{path}: cannot write ({_strerror(e)})") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_dir(folder)
    return path


@contextlib.contextmanager
def locked(path: str | os.PathLike[str], *, error: type[HECGError] = HECGError) -> Iterator[None]:
    """Hold an exclusive lock for ``path`` (a ``.lock`` file beside it) for the block.

    Processes that take the lock of the same path run their blocks one after another, so a
    load -> change -> save of a shared file loses nothing.
    """
    path = Path(path)
    lock = path.with_name(f".{path.name}.lock")
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        raise error(f"{path}: cannot lock ({_strerror(e)})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


__all__ = ["LIMITS", "MAX_DEPTH", "loads", "load", "read_bytes", "read_text",
           "is_recorded_file", "fsync_dir", "atomic_write", "locked"]
