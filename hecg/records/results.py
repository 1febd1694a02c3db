"""The results file of a sweep: append-only JSONL, one row per finished episode.

The first line is a header (format, version, the experience snapshot's digest); every other
line is the row of one episode, keyed by :func:`episode_key` (or, last, a note that the
sweep was merged into its experience file). Rows are appended as episodes
finish, each flushed to the operating system at once (a killed sweep loses no finished
episode) and fsync'd at least every ``sync_s`` seconds and at the end (a power cut loses at
most that much). ``--resume`` reads the rows back and skips their episodes; a torn last line
(a write cut short) is dropped and overwritten.

>>> import tempfile, os
>>> from hecg.episodes.episode import EpisodeConfig
>>> path = os.path.join(tempfile.mkdtemp(), "r.jsonl")
>>> key = episode_key(EpisodeConfig("27_2", "full", 3, 0.3))
>>> key.startswith("27_2/full/s3/f0.3/t1/")
True
>>> with ResultsWriter(path, {"sweep": "doc"}) as w:
...     w.write({"key": key, "state": "DONE", "wall_s": 0.01})
>>> r = read_results(path)
>>> list(r.rows) == [key], r.torn
(True, False)
>>> sorted(comparable(r.rows[key]))
['key', 'state']
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError
from hecg.io import safeio
from hecg.io.records import check, type_name
from hecg.vocab import LEVELS, EdgeKind

FORMAT = "hecg-bench-results"
VERSION = 1

#: the fields of a row (``EpisodeResult.to_json()``, the threshold scale and the key) and
#: their kinds (:mod:`hecg.io.records`); what ``--resume`` hands to the summaries and tables
ROW_FIELDS = {
    "key": "str", "task_id": "str", "variant": "str", "seed": "int", "fault_rate": "num",
    "threshold_scale": "num", "goal": "dict", "state": "str", "steps": "int",
    "executed": "list[str]", "succeeded": "list[str]", "gold": "list[str]", "failures": "int",
    "errors_by_type": "dict[int]", "errors_by_category": "dict[int]",
    "corrections": "dict[int]", "replans": "int", "escalations": "int",
    "recovery_steps": "int", "llm_calls": "int", "llm_tokens": "int", "llm_s": "num",
    "llm_cached": "int", "phi_missing": "int",
    "emc_pairs": "list[list[str]]", "wall_s": "num", "unrecoverable": "bool",
    "exec_success": "bool", "session": "str?", "transitions": "dict[int]",
    "plan_source": "str", "end_reason": "str", "emc_confidence": "list[num]",
    "emc_posterior": "list[num]", "world": "str",
    "robot_time": "num", "retries": "dict[list[int]]", "emc_undetected": "int"}
ROW_REQUIRED = ("key", "task_id", "variant", "seed", "fault_rate", "goal", "state")
GOAL_FIELDS = {"node_total": "int", "node_met": "int", "edge_total": "int", "edge_met": "int",
               "action_total": "int", "action_met": "int", "unmet": "list[str]",
               "ratio": "num", "success": "bool"}
HEADER_FIELDS = {"sessions": "str?", "experience": "dict?", "episodes": "int?"}

# fields that say how an episode was run, not what happened in it
RUN_FIELDS = ("session", "llm_cached")


def episode_key(cfg) -> str:
    """A stable key of an episode: what decides it, readable first, then a digest of the rest.

    The experience file's *path* is left out (workers read a snapshot copy of it); the
    header of the results file pins its content instead.
    """
    d = cfg.to_json() if hasattr(cfg, "to_json") else dict(cfg)
    d.pop("experience", None)
    d.pop("llm_cache", None)     # where answers are kept, not what decides them
    digest = hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return (f"{d['task_id']}/{d['variant']}/s{d['seed']}/f{float(d['fault_rate']):g}"
            f"/t{float(d.get('threshold_scale', 1.0)):g}/{digest}")


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """A row without its timings (``*_s`` fields) and session path: what an episode did.

    Two runs of the same episode give equal ``comparable`` rows, whichever runner ran them.
    """
    return {k: v for k, v in row.items() if not k.endswith("_s") and k not in RUN_FIELDS}


@dataclass
class Results:
    """What a results file holds: its header, its rows by key, and whether it was torn."""

    path: Path
    header: dict[str, Any]
    rows: dict[str, dict[str, Any]] = field(default_factory=dict)
    torn: bool = False
    good_size: int = 0   # bytes up to the end of the last whole line
    merges: set[str] = field(default_factory=set)   # sweeps merged into the experience
    lines: dict[str, int] = field(default_factory=dict)   # the line of each row, by key

    def episode_row(self, key: str) -> dict[str, Any]:
        """The row of ``key`` once it holds every field of a finished episode (what a
        resumed sweep hands to the summaries and tables).

        Raises
        ------
        ConfigError
            A field missing, naming the file and the line.
        """
        where = f"results file {self.path}: line {self.lines.get(key, '?')}"
        return check_row(self.rows[key], where, required=ROW_REQUIRED)


def read_results(path: str | os.PathLike[str]) -> Results:
    """Read a results file; a torn last line is reported, any other damage is an error.

    Raises
    ------
    ConfigError
        The file cannot be read, is not a results file, or has a damaged whole line (the
        message names the line).
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"results file {path} is a folder")
    data = safeio.read_bytes(path, kind="results", error=ConfigError,
                             what=f"results file {path}")
    lines = data.split(b"\n")
    tail = lines.pop()          # after the last newline: b"" when the file ends cleanly
    out = Results(path, {}, good_size=len(data) - len(tail), torn=bool(tail))
    for n, raw in enumerate(lines, 1):
        try:
            rec = safeio.loads(raw, error=ConfigError, what=f"results file {path}: line {n}")
        except ConfigError as exc:
            if n == 1:
                raise ConfigError(f"{path} is not a hecg results file (format {FORMAT!r})") \
                    from None
            raise ConfigError(f"results file {path} is damaged at line {n} "
                              f"({str(exc).rsplit(': ', 1)[-1]})") from None
        if not isinstance(rec, dict):
            if n == 1:
                raise ConfigError(f"{path} is not a hecg results file (format {FORMAT!r})")
            raise ConfigError(f"results file {path} is damaged at line {n}")
        if n == 1:
            out.header = _header(path, rec)
            continue
        if rec.get("type") == "merge":
            check(rec, {"sweep": "str"}, where=f"results file {path}: line {n}",
                  error=ConfigError, required=("sweep",), what="merge note")
            out.merges.add(rec["sweep"])
            continue
        key = rec.get("key")
        if not isinstance(key, str):
            raise ConfigError(f"results file {path}: line {n} has no episode key")
        out.rows[key] = check_row(rec, f"results file {path}: line {n}")
        out.lines[key] = n
    # no whole line at all (a sweep killed while writing its header): nothing recorded yet
    return out


def _header(path: Path, rec: dict[str, Any]) -> dict[str, Any]:
    if rec.get("format") != FORMAT:
        raise ConfigError(f"{path} is not a hecg results file (format {FORMAT!r})")
    version = rec.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version > VERSION:
        shown = version if isinstance(version, int) and abs(version) < 10**6 \
            else type_name(version)
        raise ConfigError(f"results file {path} has version {shown}; "
                          f"this hecg reads version {VERSION}")
    where = f"results file {path}: line 1"
    check(rec, HEADER_FIELDS, where=where, error=ConfigError, what="header")
    if rec.get("experience") is not None:
        check(rec["experience"], {"source": "str?", "sha256": "str?"}, where=where,
              error=ConfigError, what="experience", prefix="experience.")
    return rec


def check_row(row: Any, where: str, required: tuple[str, ...] = ("key",)) -> dict[str, Any]:
    """``row`` once its fields are of the kinds a finished episode's row has (and the
    ``required`` ones are there).

    Raises
    ------
    ConfigError
        Naming ``where`` (the file and line) and the field.
    """
    check(row, ROW_FIELDS, where=where, error=ConfigError, required=required, what="row")
    if "goal" in row:
        check(row["goal"], GOAL_FIELDS, where=where, error=ConfigError, what="goal",
              prefix="goal.")
    if not all(len(p) == 2 for p in row.get("emc_pairs", [])):
        raise ConfigError(f"{where}: field 'emc_pairs' must hold [injected, predicted] pairs")
    return row


class ResultsWriter:
    """Append rows to a results file (a new one gets ``header`` as its first line).

    Parameters
    ----------
    path : the results file.
    header : fields of the header line of a new file (``format``, ``version`` and
        ``created`` are set here).
    resume_at : continue an existing file instead, from this byte on: the ``good_size``
        of :func:`read_results` (a torn tail is cut off; 0 starts the file afresh).
    sync_s : fsync at most this often (0: after every row); always at :meth:`close`.

    A write that fails (a full disk) is a :class:`ConfigError` in one line: the part of the
    row that reached the file is cut off again where possible, and every later row is
    refused, so the file stays one that ``--resume`` continues.
    """

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any] | None = None, *,
                 resume_at: int | None = None, sync_s: float = 0.5):
        self.path = Path(path)
        self.sync_s = sync_s
        self.written = 0
        self._failed: str | None = None
        self._fd = -1
        from hecg.io.safeio import missing_folder_problem

        if resume_at is None and missing_folder_problem(self.path.parent) is None:
            with contextlib.suppress(OSError):   # (the rule of every output's folder)
                self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            if resume_at is None:
                self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                self._size = 0
            else:
                self._fd = os.open(self.path, os.O_WRONLY)
                os.ftruncate(self._fd, resume_at)
                self._size = resume_at
            if not resume_at:
                first = {**(header or {}), "type": "header", "format": FORMAT,
                         "version": VERSION, "created": datetime.now(UTC).isoformat()}
                self._append((json.dumps(first, sort_keys=True) + "\n").encode())
            os.fsync(self._fd)
        except FileExistsError:
            raise ConfigError(f"results file {self.path} exists; pass --resume to "
                              "continue it, or name another file") from None
        except FileNotFoundError:
            raise ConfigError(f"folder of results file {self.path} does not exist") from None
        except IsADirectoryError:
            raise ConfigError(f"results file {self.path} is a folder") from None
        except OSError as exc:
            self._abandon()
            if resume_at is None:   # a new file that never got its header: not left behind
                self.path.unlink(missing_ok=True)
            raise ConfigError(f"cannot write results file {self.path}: "
                              f"{_strerror(exc)}") from None
        self._synced = time.monotonic()

    def _append(self, data: bytes) -> None:
        os.lseek(self._fd, self._size, os.SEEK_SET)
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]
        self._size += len(data)

    def _abandon(self) -> None:
        if self._fd >= 0:
            try:
                os.close(self._fd)
            except OSError:
                pass
            self._fd = -1

    def write(self, row: dict[str, Any]) -> None:
        """Append one row (one line, on its way to the disk; fsync'd when ``sync_s`` has
        passed)."""
        self.write_line(json.dumps(row, sort_keys=True))

    def write_line(self, line: str) -> None:
        """Append one row already encoded as a JSON line (without its newline)."""
        if self._failed is not None:
            raise ConfigError(f"results file {self.path}: closed after a failed write "
                              f"({self._failed})")
        if self._fd < 0:
            raise ConfigError(f"results file {self.path} is closed")
        good = self._size
        try:
            self._append((line + "\n").encode("utf-8", "surrogatepass"))
            now = time.monotonic()
            if now - self._synced >= self.sync_s:
                os.fsync(self._fd)
                self._synced = now
        except OSError as exc:
            self._fail(exc, good)
        self.written += 1

    def _fail(self, exc: OSError, good: int) -> None:
        try:
            os.ftruncate(self._fd, good)   # no torn row left where it can be helped
        except OSError:
            pass
        self._size = good
        self._failed = _strerror(exc)
        self._abandon()
        raise ConfigError(f"cannot write results file {self.path}: {self._failed}; the rows "
                          "before are kept (--resume continues from them)") from None

    def close(self) -> None:
        if self._fd >= 0:
            try:
                os.fsync(self._fd)
            except OSError as exc:
                self._fail(exc, self._size)
            self._abandon()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _strerror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)


# -- into analysis tools --------------------------------------------------------------------
#: the sweep-wide configuration of a ``bench --json`` file that becomes columns
BENCH_CONFIG_COLUMNS = ("plans", "prompts", "retrieval", "hardware_rate", "faults", "runner")
#: outcome columns, after the configuration ones
OUTCOME_COLUMNS = ("state", "success", "goal_ratio", "goals_met", "goals_total", "steps",
                   "failures", "replans", "escalations", "recovery_steps", "exec_success",
                   "unrecoverable", "end_reason", "robot_time", "llm_calls", "llm_tokens",
                   "llm_s", "wall_s")


def episode_rows(path: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The episode rows of a results file (``bench --results``) or of a ``bench --json``
    file, each checked, and the file's sweep-wide configuration.

    Raises
    ------
    ConfigError
        The file is neither, or a row is damaged (the message names the file and the row).
    """
    path = Path(path)
    data = safeio.read_bytes(path, kind="results", error=ConfigError,
                             what=f"results file {path}")
    first = data.split(b"\n", 1)[0]
    if FORMAT.encode() in first:
        r = read_results(path)
        return [r.episode_row(k) for k in r.rows], {
            "sessions": r.header.get("sessions"),
            "experience": (r.header.get("experience") or {}).get("sha256")}
    neither = f"{path} is neither a results file (bench --results) nor a bench --json file"
    try:
        doc = safeio.loads(data, error=ConfigError, what=f"results file {path}")
    except ConfigError as exc:
        raise ConfigError(f"{neither}: {str(exc).rsplit(': ', 1)[-1]}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("episodes"), list):
        raise ConfigError(neither)
    cfg = doc.get("config") if isinstance(doc.get("config"), dict) else {}
    rows = [check_row(row, f"{path}: episodes[{i}]", required=ROW_REQUIRED)
            for i, row in enumerate(doc["episodes"])]
    return rows, {k: cfg.get(k) for k in BENCH_CONFIG_COLUMNS}


def flat_row(row: dict[str, Any], config: dict[str, Any] | None = None) -> dict[str, Any]:
    """One row of plain values: the episode's configuration (its key, the digest of the rest
    of its configuration, the file's sweep-wide options), its outcome, then the counts of
    ``corrections_L*``, ``transitions_*``, ``errors_<type>`` and ``category_<name>``; lists
    as their lengths (``n_executed``...) or as JSON text (``goal_unmet``, ``emc_pairs``).

    >>> flat_row({"key": "27_2/full/s3/f0.3/t1/abc", "task_id": "27_2", "seed": 3,
    ...           "goal": {"success": True, "node_met": 2, "node_total": 2},
    ...           "corrections": {"L1": 2}})["corrections_L1"]
    2
    """
    goal = row.get("goal") or {}
    key = row.get("key", "")
    out: dict[str, Any] = {"key": key, "config_digest": key.rsplit("/", 1)[-1] if key else None}
    for k in ("task_id", "variant", "seed", "fault_rate", "threshold_scale", "plan_source",
              "world"):
        out[k] = row.get(k)
    for k, v in (config or {}).items():
        out[k] = json.dumps(v, sort_keys=True) if isinstance(v, dict | list) else v
    parts = ("node", "edge", "action")
    out.update(state=row.get("state"), success=goal.get("success"),
               goal_ratio=goal.get("ratio"),
               goals_met=sum(goal.get(f"{p}_met", 0) for p in parts),
               goals_total=sum(goal.get(f"{p}_total", 0) for p in parts))
    for k in OUTCOME_COLUMNS[5:]:
        out[k] = row.get(k)
    out["session"] = row.get("session")
    for k in ("executed", "succeeded", "gold"):
        out[f"n_{k}"] = len(row.get(k, []))
    out["goal_unmet"] = json.dumps(goal.get("unmet", []))
    out["emc_pairs"] = json.dumps(row.get("emc_pairs", []))
    for lvl in LEVELS:
        out[f"corrections_{lvl}"] = (row.get("corrections") or {}).get(lvl, 0)
    for kind in EdgeKind:
        out[f"transitions_{kind}"] = (row.get("transitions") or {}).get(kind, 0)
    for name, prefix in (("errors_by_type", "errors_"), ("errors_by_category", "category_")):
        for k, v in sorted((row.get(name) or {}).items()):
            out[prefix + k] = v
    return out


def _utf8(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def to_dataframe(path: str | os.PathLike[str]):
    """A :class:`pandas.DataFrame` of a results file (``bench --results``) or a ``bench
    --json`` file: one row per episode, its configuration as columns (see :func:`flat_row`;
    a count column missing from a row is 0). Needs pandas (``pip install
    'hecg-workbench[export]'``).

    Raises
    ------
    ConfigError
        pandas is not installed, or the file cannot be read (one line).
    """
    try:
        import pandas as pd
    except ImportError:
        raise ConfigError("to_dataframe needs pandas (pip install "
                          "'hecg-workbench[export]')") from None
    rows, config = episode_rows(path)
    flat = [flat_row(r, config) for r in rows]
    for i, r in enumerate(flat):      # a table's text is UTF-8: no lone surrogate in it
        bad = next((k for k, v in r.items() if isinstance(v, str) and not _utf8(v)), None)
        if bad is not None:
            raise ConfigError(f"results file {path}: episode {i + 1}: field {bad!r} holds a "
                              f"lone surrogate, which a table cannot hold")
    columns = list(dict.fromkeys(c for r in flat for c in r))
    counts = sorted(c for c in columns if c.startswith("errors_")) + sorted(
        c for c in columns if c.startswith("category_"))
    columns = [c for c in columns if c not in counts] + counts
    frame = pd.DataFrame(flat, columns=columns)
    if counts:
        frame[counts] = frame[counts].fillna(0).astype("int64")
    return frame


__all__ = ["episode_key", "comparable", "read_results", "Results", "ResultsWriter", "FORMAT",
           "VERSION", "episode_rows", "flat_row", "to_dataframe"]
