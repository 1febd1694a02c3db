"""Finding recorded sessions: what each file of a folder holds, from its first and last line.

A session file's first line is its header (task, variant, seed, configuration) and, once
the episode is over, its last line is the footer (status, steps, result). :func:`list_sessions`
reads only those two lines of each file, so a folder of thousands of long sessions is
listed in the time it takes to read their headers. A file that is not a session, or whose
header or footer is damaged, is reported in :attr:`SessionList.damaged` and never stops
the listing.

:func:`session_meta` is the same summary of a session already read (:class:`hecg.records.session.Session`),
for the comparison of two sessions (:mod:`hecg.research.diff`) and the front ends.

Examples
--------
>>> import tempfile, pathlib
>>> from hecg.records.session import SessionWriter
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with SessionWriter(d / "a.jsonl", {"task_id": "t1", "variant": "full", "seed": 2}) as w:
...     _ = w.write_step({"index": 0, "event": {"index": 0, "kind": "action", "node": "n0"}})
>>> _ = (d / "junk.jsonl").write_text("not json\\n")
>>> found = list_sessions(d)
>>> [(s.task_id, s.variant, s.seed, s.steps, s.outcome) for s in found.sessions]
[('t1', 'full', 2, 1, 'failure')]
>>> [p.name for p, _ in found.damaged]
['junk.jsonl']
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError, SessionCorruptError
from hecg.io import safeio
from hecg.io.records import is_kind

#: what became of an episode: goals reached, not reached, stopped by an error, or cut off
#: (a killed or quit front end: no footer, or a footer that says so)
OUTCOMES = ("success", "failure", "aborted", "interrupted")

#: the longest header or footer line read (a header holds the plan graph and the plan's
#: LLM exchanges; a plan graph file may hold 16 MiB)
MAX_LINE = 64 * 2**20
_BLOCK = 1 << 16

#: header fields read and the kind each must have to be used (others are shown as unknown)
_HEADER_KINDS = {"task_id": "str", "task_name": "str", "variant": "str", "seed": "int",
                 "created": "str", "session_id": "str", "world": "str"}
_CONFIG_KINDS = {"task_id": "str", "variant": "str", "seed": "int", "env": "str",
                 "fault_rate": "num", "world": "str", "plans": "str", "retrieval": "str",
                 "threshold_scale": "num"}


@dataclass
class SessionInfo:
    """One recorded session as the list shows it (header and footer fields only).

    ``steps`` is the footer's count, or for a session without a footer the index of its
    last step record plus one (``None`` when that cannot be told from the last line).
    ``world`` is the configuration's world profile where it names one, else its
    environment family.
    """

    path: Path
    session_id: str = ""
    task_id: str = ""
    task_name: str = ""
    env: str = "virtualhome"
    world: str = "virtualhome"
    variant: str = ""
    seed: int | None = None
    fault_rate: float | None = None
    threshold_scale: float | None = None
    created: str = ""
    closed: str = ""
    status: str = ""
    outcome: str = "interrupted"
    steps: int | None = None
    goals_met: int | None = None
    goals_total: int | None = None
    parent: str | None = None
    torn: bool = False

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["path"] = str(self.path)
        return d


@dataclass
class SessionList:
    """What :func:`list_sessions` found: the sessions kept by the filters, newest first,
    and each damaged file with the reason (one line)."""

    sessions: list[SessionInfo] = field(default_factory=list)
    damaged: list[tuple[Path, str]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"sessions": [s.to_json() for s in self.sessions],
                "damaged": [{"path": str(p), "error": why} for p, why in self.damaged]}


def _get(d: Any, name: str, kinds: dict[str, str]) -> Any:
    if isinstance(d, dict) and name in d and is_kind(d[name], kinds[name]):
        return d[name]
    return None


def session_meta(header: dict[str, Any], path: str | os.PathLike[str] = "",
                 footer: dict[str, Any] | None = None, *, torn: bool = False,
                 last_step: int | None = None) -> SessionInfo:
    """The summary of a session from its header and footer (fields of the wrong kind are
    left out, never trusted).

    Examples
    --------
    >>> m = session_meta({"task_id": "27_2", "config": {"variant": "flat", "seed": 4}},
    ...                  footer={"status": "DONE", "steps": 9,
    ...                          "result": {"goal": {"success": True}}})
    >>> m.task_id, m.variant, m.seed, m.steps, m.outcome
    ('27_2', 'flat', 4, 9, 'success')
    """
    cfg = header.get("config") if isinstance(header.get("config"), dict) else {}

    def pick(name: str, default: Any = None) -> Any:
        v = _get(cfg, name, _CONFIG_KINDS) if name in _CONFIG_KINDS else None
        if v is None and name in _HEADER_KINDS:
            v = _get(header, name, _HEADER_KINDS)
        return default if v is None else v

    env = pick("env", "virtualhome")
    info = SessionInfo(Path(path), session_id=pick("session_id", ""),
                       task_id=pick("task_id", ""), task_name=pick("task_name", ""), env=env,
                       world=pick("world", env), variant=pick("variant", ""),
                       seed=pick("seed"), created=pick("created", ""), torn=torn)
    profile = header.get("world")       # a world profile's JSON (hecg.envs.world)
    if isinstance(profile, dict) and isinstance(profile.get("world"), dict) and \
            is_kind(profile["world"].get("name"), "str"):
        info.world = profile["world"]["name"]
    fr = pick("fault_rate")
    info.fault_rate = float(fr) if fr is not None else None
    ts = pick("threshold_scale")
    info.threshold_scale = float(ts) if ts is not None else None
    parent = header.get("parent")
    if isinstance(parent, dict) and is_kind(parent.get("path"), "str"):
        info.parent = parent["path"]
    if footer is None:
        info.outcome, info.status = "interrupted", ""
        info.steps = last_step + 1 if last_step is not None else None
        return info
    info.status = footer["status"] if is_kind(footer.get("status"), "str") else ""
    info.closed = footer["closed"] if is_kind(footer.get("closed"), "str") else ""
    info.steps = footer["steps"] if is_kind(footer.get("steps"), "int") else None
    result = footer.get("result") if isinstance(footer.get("result"), dict) else {}
    goal = result.get("goal") if isinstance(result.get("goal"), dict) else {}
    if all(is_kind(goal.get(f"{k}_{w}"), "int") for k in ("node", "edge", "action")
           for w in ("met", "total")):
        info.goals_met = sum(goal[f"{k}_met"] for k in ("node", "edge", "action"))
        info.goals_total = sum(goal[f"{k}_total"] for k in ("node", "edge", "action"))
    info.outcome = outcome_of(info.status, goal.get("success") is True)
    return info


def outcome_of(status: str, success: bool) -> str:
    """The outcome (:data:`OUTCOMES`) of a footer's status and goal verdict.

    >>> outcome_of("DONE", True), outcome_of("FAILED", False), outcome_of("aborted", False)
    ('success', 'failure', 'aborted')
    """
    if success:
        return "success"
    if status in ("aborted", "interrupted"):
        return status
    return "failure"


# -- reading the first and the last line ----------------------------------------------------
def _first_line(f) -> bytes:
    raw = f.readline(MAX_LINE + 1)
    if len(raw) > MAX_LINE:
        raise SessionCorruptError(f"line 1: header longer than {MAX_LINE:,} bytes")
    if not raw.endswith(b"\n"):
        raise SessionCorruptError("line 1: no complete header line")
    return raw


def _last_line(f, size: int) -> tuple[bytes, int, bool]:
    """The last complete line (without its newline), the offset it starts at, and whether
    a torn tail (bytes after the last newline) follows it."""
    pos, buf, end = size, b"", None
    while pos > 0:
        n = min(_BLOCK, pos)
        pos -= n
        f.seek(pos)
        buf = f.read(n) + buf
        if end is None:
            j = buf.rfind(b"\n")
            if j < 0:
                if len(buf) > MAX_LINE:
                    raise SessionCorruptError(f"last line longer than {MAX_LINE:,} bytes")
                continue
            end = pos + j               # the newline that ends the last complete line
            buf = buf[:j]
        i = buf.rfind(b"\n")
        if i >= 0:
            return buf[i + 1:], pos + i + 1, end + 1 < size
        if len(buf) > MAX_LINE:
            raise SessionCorruptError(f"last line longer than {MAX_LINE:,} bytes")
    if end is None:
        raise SessionCorruptError("no complete line")
    return buf, 0, end + 1 < size


def read_info(path: str | os.PathLike[str]) -> SessionInfo:
    """The :class:`SessionInfo` of one session file, from its first and last line.

    Raises
    ------
    SessionCorruptError
        The file cannot be read, is not a session, or its header or last line is damaged
        (the message names the file).
    """
    path = Path(path)
    try:
        with safeio.open_regular(path, error=SessionCorruptError) as f:
            size = os.fstat(f.fileno()).st_size
            if size > safeio.LIMITS["session"]:
                raise SessionCorruptError(f"too large for a session file ({size:,} bytes)")
            first = _first_line(f)
            last, start, torn = _last_line(f, size)
    except OSError as exc:
        raise SessionCorruptError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except SessionCorruptError as exc:
        raise SessionCorruptError(f"{path}: {exc}") from None
    header = safeio.loads(first, error=SessionCorruptError, what=f"{path}: line 1")
    if not isinstance(header, dict) or header.get("type") != "header" \
            or header.get("format") != "hecg-session":
        raise SessionCorruptError(f"{path}: line 1: not a hecg session header")
    if start == 0:
        return session_meta(header, path, None, torn=torn)      # a header alone
    rec = safeio.loads(last, error=SessionCorruptError, what=f"{path}: last line")
    if not isinstance(rec, dict):
        raise SessionCorruptError(f"{path}: last line: not a session record")
    if rec.get("type") == "footer":
        return session_meta(header, path, rec, torn=torn)
    index = rec.get("index") if rec.get("type") == "step" else None
    return session_meta(header, path, None, torn=torn,
                        last_step=index if is_kind(index, "int") and index >= 0 else None)


def session_files(folder: str | os.PathLike[str],
                  unreadable: list[tuple[Path, str]] | None = None) -> list[Path]:
    """Every ``*.jsonl`` file under ``folder`` (its sub-folders included) but annotation
    files and hidden temporary files, sorted by name; each sub-folder that cannot be read
    is put in ``unreadable`` with the reason. A rating campaign's folder (one holding a
    ``campaign.json``: items and ratings, no session) is passed over."""
    folder = Path(folder)
    if not folder.exists():
        raise ConfigError(f"no such folder: {folder}")
    if not folder.is_dir():
        raise ConfigError(f"{folder} is a file, not a folder of sessions")
    out = []

    def skipped(exc: OSError) -> None:
        if unreadable is not None:
            unreadable.append((Path(exc.filename or folder),
                               f"cannot read the folder ({exc.strerror or exc})"))

    for root, dirs, files in os.walk(folder, onerror=skipped):
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")
                         and not os.path.isfile(os.path.join(root, d, "campaign.json")))
        for name in sorted(files):
            if name.endswith(".jsonl") and not name.endswith(".annotations.jsonl") \
                    and not name.startswith("."):
                out.append(Path(root) / name)
    return out


def _matches(info: SessionInfo, task: str | None, variant: str | None, world: str | None,
             outcomes: tuple[str, ...] | None) -> bool:
    return ((task is None or info.task_id == task)
            and (variant is None or info.variant == variant)
            and (world is None or world in (info.world, info.env))
            and (not outcomes or info.outcome in outcomes))


def list_sessions(folder: str | os.PathLike[str] = "sessions", *, task: str | None = None,
                  variant: str | None = None, world: str | None = None,
                  outcome: str | tuple[str, ...] | list[str] | None = None) -> SessionList:
    """The recorded sessions under ``folder`` that match every filter given, newest first.

    Parameters
    ----------
    task, variant : keep the sessions of this task id, of this variant.
    world : keep the sessions whose world profile or environment family is this one.
    outcome : one of :data:`OUTCOMES`, or several (kept when it is any of them).

    Raises
    ------
    ConfigError
        ``folder`` is missing or a file, or an outcome is not one of :data:`OUTCOMES`.
    """
    outcomes = (outcome,) if isinstance(outcome, str) else tuple(outcome or ())
    if variant is not None:
        from hecg.core.policy import VARIANTS

        if variant not in VARIANTS:
            raise ConfigError(f"unknown variant {variant!r}; choose from {', '.join(VARIANTS)}")
    bad = [o for o in outcomes if o not in OUTCOMES]
    if bad:
        raise ConfigError(f"unknown outcome {bad[0]!r}; choose from {', '.join(OUTCOMES)}")
    found = SessionList()
    for path in session_files(folder, found.damaged):
        try:
            info = read_info(path)
        except SessionCorruptError as exc:
            found.damaged.append((path, str(exc).removeprefix(f"{path}: ")))
            continue
        if _matches(info, task, variant, world, outcomes):
            found.sessions.append(info)
    found.sessions.sort(key=lambda s: (s.created, str(s.path)), reverse=True)
    return found


__all__ = ["OUTCOMES", "SessionInfo", "SessionList", "session_meta", "outcome_of",
           "read_info", "session_files", "list_sessions"]
