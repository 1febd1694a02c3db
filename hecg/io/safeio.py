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
import stat
import tempfile
import tomllib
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
    "table": 16 * 2**20,      # a table of the error matrix (.tsv)
}

#: The most characters of an offending value an error message quotes.
QUOTE_LIMIT = 60

#: The largest magnitude an integer read from a file may have: every number is used as a
#: float somewhere, and a larger one cannot be one.
MAX_INT = 2**1023


class _TooLarge(ValueError):
    """An integer in a file too large for a float."""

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
        return json.loads(text, parse_int=_parse_int)
    except _TooLarge:
        raise error(f"{what}: invalid JSON (a number too large for a float)") from None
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


def _parse_int(text: str) -> int:
    value = int(text)
    if len(text) > 300 and abs(value) > MAX_INT:
        raise _TooLarge(text[:20])
    return value


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)`` cut to ``limit`` characters, for an error line that names a value.

    >>> quote("abc"), quote(list(range(100)), limit=20)
    ("'abc'", '[0, 1, 2, 3, 4, 5...')
    """
    text = repr(value) if not isinstance(value, list | dict | tuple) or len(value) < 1000 \
        else repr(value[:50] if not isinstance(value, dict) else dict(list(value.items())[:50]))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def path_text(value: Any, *, error: type[HECGError] = HECGError, what: str = "path") -> str:
    r"""``value`` as a file path read from a file, refused when the operating system cannot
    name it (not a string, empty, a NUL byte, a lone surrogate, longer than 4096).

    >>> path_text("tables/a.tsv")
    'tables/a.tsv'
    >>> path_text("a\x00b", what="policy: signatures")
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: policy: signatures: not a usable file path (a NUL byte)
    """
    if not isinstance(value, str) or not value:
        raise error(f"{what}: not a usable file path (must be a non-empty string)")
    if "\x00" in value:
        raise error(f"{what}: not a usable file path (a NUL byte)")
    if len(value) > 4096:
        raise error(f"{what}: not a usable file path (longer than 4096 characters)")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        raise error(f"{what}: not a usable file path (a lone surrogate)") from None
    return value


@contextlib.contextmanager
def open_regular(path: str | os.PathLike[str], *, error: type[HECGError] = HECGError,
                 what: str | None = None) -> Iterator[Any]:
    """``path`` opened for reading in binary, refused with ``error`` in one line when it is
    missing, a folder, or not a regular file (a FIFO, a device, a socket: reading one may
    never end or never stop).

    >>> import os, tempfile
    >>> fifo = os.path.join(tempfile.mkdtemp(), "f.jsonl"); os.mkfifo(fifo)
    >>> with open_regular(fifo, what="f.jsonl"):
    ...     pass
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: f.jsonl: not a regular file (a FIFO)
    """
    name = what or str(path)
    if isinstance(path, str):
        path_text(path, error=error, what=name)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise error(f"{name}: no such file") from None
    except IsADirectoryError:
        raise error(f"{name}: is a folder, not a file") from None
    except (ValueError, UnicodeEncodeError):
        raise error(f"{name}: not a usable file path") from None
    except OSError as e:
        raise error(f"{name}: cannot read ({e.strerror or e})") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{name}: is a folder, not a file")
        if not stat.S_ISREG(mode):
            raise error(f"{name}: not a regular file ({_file_kind(mode)})")
        os.set_blocking(fd, True)
        f = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with f:
        yield f


def _file_kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a special file"


def is_regular(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a regular file (no link followed to a FIFO or device counts).

    >>> is_regular("/dev/null"), is_regular(__file__)
    (False, True)
    """
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (OSError, ValueError):
        return False


def read_bytes(path: str | os.PathLike[str], *, kind: str, error: type[HECGError] = HECGError,
               what: str | None = None) -> bytes:
    """The bytes of ``path``, refused with ``error`` when missing, unreadable, not a regular
    file or over the limit."""
    name = what or str(path)
    limit = LIMITS[kind]
    try:
        with open_regular(path, error=error, what=name) as f:
            size = os.fstat(f.fileno()).st_size
            if size > limit:
                raise error(f"{name}: too large for a {kind} file "
                            f"({size:,} bytes, at most {limit:,})")
            # the size it has now, then what it grew by (never a buffer of the limit's size)
            parts = [f.read(size)]
            got = len(parts[0])
            while got <= limit:
                block = f.read(min(1 << 20, limit + 1 - got))
                if not block:
                    break
                parts.append(block)
                got += len(block)
            data = parts[0] if len(parts) == 1 else b"".join(parts)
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


def loads_toml(text: str, *, error: type[HECGError] = HECGError, what: str = "input") -> Any:
    """Parse TOML text; every way it can fail is one ``error`` naming ``what``: a syntax
    error, an integer of thousands of digits or too large for a float, nesting too deep.

    >>> loads_toml("a = 1", what="w.toml")
    {'a': 1}
    >>> loads_toml("a = 1" + "0" * 400, what="w.toml")
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: w.toml: not valid TOML: a number too large for a float
    >>> loads_toml("a = " + "[" * 50_000, what="w.toml")
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: w.toml: not valid TOML: nested too deeply
    """
    if not _depth_ok(text):
        raise error(f"{what}: not valid TOML: nested too deeply")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{what}: not valid TOML: {str(exc)[:200]}") from None
    except RecursionError:
        raise error(f"{what}: not valid TOML: nested too deeply") from None
    except ValueError as exc:       # int_max_str_digits
        why = "a number with more than 4300 digits" if "digits" in str(exc) else "unreadable"
        raise error(f"{what}: not valid TOML: {why}") from None
    if not numbers_ok(data):
        raise error(f"{what}: not valid TOML: a number too large for a float")
    return data


def text_ok(value: Any) -> bool:
    r"""Whether every string in ``value`` (keys included, walked without recursion) is
    text UTF-8 can hold: no lone surrogate, no NUL byte (for what goes into a database, a
    file name or a table).

    >>> text_ok({"a": ["b", {"c": "d"}]}), text_ok(["\ud800"]), text_ok({"a\x00": 1})
    (True, False, False)
    """
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            if "\x00" in v:
                return False
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                return False
        elif isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, list | tuple):
            stack.extend(v)
    return True


def numbers_ok(value: Any) -> bool:
    """Whether every integer in ``value`` (lists and dicts, walked without recursion) fits
    a float.

    >>> numbers_ok({"a": [1, 2.5, {"b": 10**300}]}), numbers_ok([10**400])
    (True, False)
    """
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, int) and not isinstance(v, bool):
            if abs(v) > MAX_INT:
                return False
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list | tuple):
            stack.extend(v)
    return True


# ---------------------------------------------------------------------------------------------
# writing

#: the formats of recorded data, and how a message names each (an annotation line says
#: "hecg-annotation", a results file "hecg-bench-results", an experience file
#: "hecg-experience"); an SQLite file (an experience store) is recognised by its magic
RECORDED = {b"hecg-session": "a recorded session", b"hecg-annotation": "an annotation file",
            b"hecg-bench-results": "a results file", b"hecg-experience": "an experience file"}
_FORMAT_TAG = re.compile(rb'"format"\s*:\s*"(hecg-session|hecg-annotation|hecg-bench-results'
                         rb'|hecg-experience)')
_SQLITE = b"SQLite format 3\x00"


def recorded_kind(path: str | os.PathLike[str]) -> str | None:
    """What recorded data ``path`` holds (``"a recorded session"``, ``"an experience
    store"``, ...), recognised by its content whatever its first line's length; ``None``
    for anything else (a missing file included).

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "x.jsonl"
    >>> _ = p.write_text('{"config": {"model": "' + "m" * 70_000 + '"}, "format": "hecg-session"}')
    >>> recorded_kind(p), recorded_kind(p.parent / "none.json")
    ('a recorded session', None)
    """
    try:
        with open_regular(path) as f:
            head = f.read(len(_SQLITE))
            if head == _SQLITE:
                return "an experience store"
            # the first line, read on to its end in blocks (a header of any length), and
            # the first MiB of a file whose first line is short (an indented JSON document)
            buf, tail, line_ended = head, b"", False
            while True:
                m = _FORMAT_TAG.search(tail + buf)
                if m:
                    return RECORDED[m.group(1)]
                line_ended = line_ended or b"\n" in buf
                if (line_ended and f.tell() > 2**20) or f.tell() > LIMITS["session"]:
                    return None
                tail = (tail + buf)[-64:]
                buf = f.read(1 << 20)
                if not buf:
                    return None
    except (OSError, HECGError):
        return None


def is_recorded_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds recorded data: a session, annotations, results, experience."""
    return recorded_kind(path) is not None


def _inside(folder: Path, base: Path) -> bool:
    try:
        folder.resolve().relative_to(base.resolve())
    except ValueError:
        return False
    return True


def missing_folder_problem(folder: str | os.PathLike[str]) -> str | None:
    """Why the missing ``folder`` of an output may not be created (``None``: it may, or
    it exists). The one rule for every output option: a missing folder is created only
    inside the working folder (``--json results/r.json`` on a fresh checkout works); one
    elsewhere (``--plots /nonexist/dir``) must exist already.

    >>> missing_folder_problem("results/new"), missing_folder_problem(".")
    (None, None)
    >>> missing_folder_problem("/nonexist/dir")
    'the folder /nonexist/dir does not exist (hecg creates a missing folder only inside the working folder)'
    """
    folder = Path(folder) if str(folder) else Path(".")
    if folder.is_dir():
        return None
    above = next((p for p in folder.absolute().parents if p.exists()), None)
    if folder.exists() or (above is not None and not above.is_dir()):
        return f"{folder if folder.exists() else above} is a file, not a folder"
    if not _inside(folder.absolute(), Path.cwd()):
        return (f"the folder {folder} does not exist (hecg creates a missing folder only "
                f"inside the working folder)")
    return None


def output_path(option: str, path: str | os.PathLike[str], *,
                inputs: Any = (), error: type[HECGError] = HECGError,
                replace_kind: str | None = None) -> Path:
    """``path`` once an output option may write it, else one ``error`` line: the one guard
    of every output path.

    Refused: a name the system cannot hold, a folder, a missing folder outside the working
    folder (:func:`missing_folder_problem`), an existing file that is not a regular file,
    that is read-only, that is an input of the same command (``inputs``), or that holds
    recorded data (:func:`recorded_kind`: a session, annotations, results, experience,
    a store) but ``replace_kind`` (the one kind a command may rewrite, e.g. its own
    results file).

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> output_path("--out", d / "new.json") == d / "new.json"
    True
    >>> _ = (d / "s.jsonl").write_text('{"format":"hecg-session","type":"header"}')
    >>> output_path("--out", d / "s.jsonl")
    Traceback (most recent call last):
    ...
    hecg.exceptions.HECGError: --out ...s.jsonl is a recorded session; choose another file
    """
    text = path_text(str(path), error=error, what=f"{option} {quote(str(path))}")
    path = Path(text)
    if path.is_dir():
        raise error(f"{option} {path} is a folder; give a file name")
    why = missing_folder_problem(path.parent)
    if why is not None:
        raise error(f"cannot write {option} {path}: {why}")
    if not os.path.lexists(path):
        return path
    if path.is_symlink() and not path.exists():
        raise error(f"{option} {path} is a broken link; choose another file")
    if not is_regular(path):
        raise error(f"{option} {path} is not a regular file; choose another file")
    for src in inputs or ():
        try:
            if src is not None and os.path.samefile(path, src):
                raise error(f"{option} {path} is an input of this command; choose another "
                            f"file")
        except (OSError, ValueError):
            continue
    kind = recorded_kind(path)
    if kind is not None and kind != replace_kind:
        raise error(f"{option} {path} is {kind}; choose another file")
    if not os.stat(path).st_mode & 0o222:
        raise error(f"{option} {path} is read-only; choose another file")
    return path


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
                 error: type[HECGError] = HECGError, protect: bool = True,
                 replace_kind: str | None = None) -> Path:
    """Write ``data`` to ``path`` through a unique temporary file, fsync and rename.

    A failure (full disk, no permission) raises ``error`` in one line; the old ``path`` is
    unchanged and no temporary file is left behind. With ``protect`` (the default) recorded
    data at ``path`` (:func:`recorded_kind`; but ``replace_kind``, the one kind the caller
    rewrites) and a read-only file are never replaced.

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
    if protect:
        kind = recorded_kind(path)
        if kind is not None and kind != replace_kind:
            raise error(f"{path}: is {kind}; refusing to replace it")
        if path.exists() and not os.stat(path).st_mode & 0o222:
            raise error(f"{path}: is read-only; refusing to replace it")
    folder = path.parent if str(path.parent) else Path(".")
    try:        # (an output option's folder was checked by output_path)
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


__all__ = ["LIMITS", "MAX_DEPTH", "MAX_INT", "QUOTE_LIMIT", "loads", "load", "loads_toml",
           "numbers_ok", "text_ok", "quote", "path_text", "open_regular", "is_regular", "read_bytes",
           "read_text",
           "is_recorded_file", "recorded_kind", "output_path", "missing_folder_problem",
           "fsync_dir", "atomic_write", "locked"]
