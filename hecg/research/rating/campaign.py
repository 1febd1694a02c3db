"""A rating campaign: decision points sampled across methods, and the key kept apart.

:func:`new_campaign` reads recorded sessions (only reads them), finds their decision points
(:func:`hecg.research.rating.items.decision_points`), samples up to ``per_method`` of them
from each method, shuffles them all with the seed and writes the campaign folder::

    CAMPAIGN/
      campaign.json       what the campaign is (seed, number of items; no method)
      items.jsonl         one blinded item per line, in the order raters see them
      key/key.json        item -> method, session, step (never shown to a rater)
      ratings/            one <rater>.jsonl per rater, appended

The *method* of a session is its header's ``method`` (a name, or an object with a ``name``)
when there is one, else its ``variant``. Candidates are sorted by what their session ran
(task, seed, configuration) and step before sampling (the content hash breaking ties), so the
campaign depends on the episodes and the seed, not on the order the sessions were given in
nor on when they were recorded.

Examples
--------
>>> import tempfile, pathlib
>>> from hecg.episodes.episode import EpisodeConfig, run_episode
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> for v in ("full", "no_risk"):
...     _ = run_episode(EpisodeConfig("27_2", seed=1, fault_rate=0.3, variant=v),
...                     session_dir=d / "s")
>>> c = new_campaign([d / "s"], per_method=2, seed=7, out=d / "c")
>>> len(c.items), sorted(set(c.key.values()))
(4, ['full', 'no_risk'])
>>> [i.id for i in read_items(d / "c")] == [i.id for i in c.items]
True
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import tempfile
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.core.events import StepEvent
from hecg.core.graph import PlanGraph
from hecg.exceptions import CampaignError, HECGError, PlanError, SessionCorruptError
from hecg.io import safeio
from hecg.io.records import short
from hecg.records.session import FORMAT as SESSION_FORMAT
from hecg.records.session import read_session
from hecg.records.sessions_index import session_files
from hecg.research.rating.items import Item, Point, decision_points, make_item

FORMAT = "hecg-campaign"
KEY_FORMAT = "hecg-campaign-key"
VERSION = 1
ITEMS = "items.jsonl"
META = "campaign.json"
KEY = Path("key") / "key.json"
RATINGS = "ratings"


@dataclass
class Campaign:
    """A campaign as written or read: its folder, items (in order) and key (id -> method)."""

    folder: Path
    items: list[Item]
    key: dict[str, str] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def by_id(self) -> dict[str, Item]:
        return {i.id: i for i in self.items}


def session_method(header: dict[str, Any]) -> str:
    """The method a session ran: its header's ``method`` name, else its ``variant``.

    >>> session_method({"variant": "full"}), session_method({"variant": "x", "method": "bt"})
    ('full', 'bt')
    >>> session_method({"variant": "x", "method": {"name": "reflexion"}})
    'reflexion'
    """
    m = header.get("method")
    if isinstance(m, dict):
        m = m.get("name")
    if isinstance(m, str) and m:
        return m
    v = header.get("variant")
    return v if isinstance(v, str) and v else "?"


def _is_session(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return SESSION_FORMAT.encode() in f.readline(65536)
    except OSError as exc:
        raise CampaignError(f"cannot read {path}: {exc.strerror or exc}") from None


def session_inputs(inputs: list[str | os.PathLike[str]]) -> list[Path]:
    """The session files ``inputs`` name: files, and folders of them (other ``*.jsonl``
    files in a folder, results files, are passed over)."""
    if not inputs:
        raise CampaignError("no sessions: give session files or folders of them")
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = [f for f in session_files(p) if _is_session(f)]
            if not found:
                raise CampaignError(f"{p}: no session files in this folder")
            out.extend(found)
        elif not p.exists():
            raise CampaignError(f"no such file or folder: {p}")
        elif not _is_session(p):
            raise CampaignError(f"{p}: not a hecg session")
        else:
            out.append(p)
    seen, unique = set(), []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique


@dataclass
class _Candidate:
    method: str
    run: str
    sha: str
    path: Path
    task: str
    events: list[StepEvent]
    graph: PlanGraph | None
    point: Point


def _events(session) -> list[StepEvent]:
    out = []
    for i, rec in enumerate(session.steps):
        try:
            out.append(StepEvent.from_json(rec["event"]))
        except (TypeError, KeyError, ValueError, AttributeError) as exc:
            why = short(str(exc).splitlines()[0] if str(exc) else type(exc).__name__, 80)
            raise SessionCorruptError(f"{session.where(i)}: not a step event ({why})") from None
    return out


def candidates(paths: list[Path]) -> tuple[list[_Candidate], dict[str, int]]:
    """Every decision point of the sessions, and how many sessions each method had."""
    out: list[_Candidate] = []
    sessions: dict[str, int] = {}
    for p in paths:
        data = safeio.read_bytes(p, kind="session", error=CampaignError)
        s = read_session(p)
        method = session_method(s.header)
        sessions[method] = sessions.get(method, 0) + 1
        try:
            graph = PlanGraph.from_json(s.header.get("plan_graph"), where=str(p))
        except PlanError:
            graph = None
        events = _events(s)
        task = str(s.header.get("task_name") or s.header.get("task_id") or "?")
        sha = hashlib.sha256(data).hexdigest()
        run = json.dumps([s.header.get("task_id"), s.header.get("seed"),
                          s.header.get("config")], sort_keys=True, default=str)
        out.extend(_Candidate(method, run, sha, p, task, events, graph, pt)
                   for pt in decision_points(events))
    return out, sessions


def new_campaign(inputs: list[str | os.PathLike[str]], per_method: int, seed: int,
                 out: str | os.PathLike[str]) -> Campaign:
    """Sample, shuffle and write a campaign into the new folder ``out``.

    Raises
    ------
    CampaignError
        ``out`` exists and is not an empty folder, ``per_method`` < 1, no decision point in
        the sessions, a session that cannot be read.
    """
    out = Path(out)
    if per_method < 1:
        raise CampaignError("--per-method must be at least 1")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise CampaignError(f"{out} exists; a campaign goes into a new folder")
    try:
        found, n_sessions = candidates(session_inputs(inputs))
    except CampaignError:
        raise
    except HECGError as exc:
        raise CampaignError(str(exc)) from None
    rng = random.Random(seed)
    by_method: dict[str, list[_Candidate]] = {m: [] for m in sorted(n_sessions)}
    for c in found:
        by_method[c.method].append(c)
    chosen: list[_Candidate] = []
    notes: list[str] = []
    methods: dict[str, dict[str, int]] = {}
    for m, cs in by_method.items():
        cs.sort(key=lambda c: (c.run, c.point.step, c.sha))
        k = min(per_method, len(cs))
        methods[m] = {"sessions": n_sessions[m], "decision_points": len(cs), "items": k}
        if k < per_method:
            notes.append(f"method {m}: {len(cs)} decision point(s) in {n_sessions[m]} "
                         f"session(s), fewer than --per-method {per_method}")
        chosen.extend(rng.sample(cs, k))
    if not chosen:
        raise CampaignError("the sessions have no decision point (a failed step with two or "
                            "more admissible edges, or an L4 answer)")
    rng.shuffle(chosen)
    width = max(4, len(str(len(chosen))))
    items, key, where = [], {}, {}
    for n, c in enumerate(chosen, start=1):
        iid = f"item-{n:0{width}d}"
        items.append(make_item(iid, c.task, c.events, c.point, c.graph))
        key[iid] = c.method
        where[iid] = {"method": c.method, "session": str(c.path), "session_sha256": c.sha,
                      "step": c.point.step, "kind": c.point.kind}
    meta = {"format": FORMAT, "version": VERSION, "seed": seed, "per_method": per_method,
            "items": len(items),
            "created": datetime.now(UTC).isoformat(timespec="milliseconds")}
    key_doc = {"format": KEY_FORMAT, "version": VERSION, "methods": methods, "items": where}
    _write(out, items, meta, key_doc)
    return Campaign(out, items, key, meta, notes)


def _write(out: Path, items: list[Item], meta: dict, key_doc: dict) -> None:
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)      # a folder as mkdir makes it, not mkdtemp's 0700
    except OSError as exc:
        raise CampaignError(f"cannot create {out}: {exc.strerror or exc}") from None
    try:
        (tmp / KEY.parent).mkdir()
        (tmp / RATINGS).mkdir()
        lines = "".join(json.dumps(i.to_json(), sort_keys=True) + "\n" for i in items)
        safeio.atomic_write(tmp / ITEMS, lines, error=CampaignError)
        safeio.atomic_write(tmp / META, json.dumps(meta, indent=1), error=CampaignError)
        safeio.atomic_write(tmp / KEY, json.dumps(key_doc, indent=1), error=CampaignError)
        if out.exists():
            out.rmdir()
        os.rename(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CampaignError(f"cannot write {out}: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    safeio.fsync_dir(parent)


# -- reading ---------------------------------------------------------------------------------
def _check_campaign(folder: Path) -> dict[str, Any]:
    if not folder.is_dir():
        raise CampaignError(f"{folder}: no such campaign folder")
    meta_path = folder / META
    if not meta_path.is_file():
        raise CampaignError(f"{folder}: not a rating campaign (no {META})")
    meta = safeio.load(meta_path, kind="campaign", error=CampaignError)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CampaignError(f"{meta_path}: not a rating campaign")
    v = meta.get("version")
    if not isinstance(v, int) or isinstance(v, bool) or v > VERSION:
        raise CampaignError(f"{meta_path}: campaign version {short(repr(v))} is not readable "
                            f"by this hecg (reads up to {VERSION})")
    return meta


def read_items(folder: str | os.PathLike[str]) -> list[Item]:
    """The items of a campaign, in the order raters see them (what a rating screen reads:
    never the key).

    Raises
    ------
    CampaignError
        Not a campaign, or a damaged item (the message names the file and the line).
    """
    folder = Path(folder)
    _check_campaign(folder)
    path = folder / ITEMS
    data = safeio.read_bytes(path, kind="campaign items", error=CampaignError)
    out, seen = [], set()
    for n, raw in enumerate(data.split(b"\n"), start=1):
        if not raw.strip():
            continue
        where = f"{path}: line {n}"
        item = Item.from_json(safeio.loads(raw, error=CampaignError, what=where), where)
        if item.id in seen:
            raise CampaignError(f"{where}: item {short(item.id)!r} twice")
        seen.add(item.id)
        out.append(item)
    if not out:
        raise CampaignError(f"{path}: no items")
    return out


def read_key(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """The campaign's key document (``items``: id -> method, session, step; ``methods``)."""
    path = Path(folder) / KEY
    if not path.is_file():
        raise CampaignError(f"{Path(folder)}: the campaign has no key ({KEY})")
    doc = safeio.load(path, kind="campaign key", error=CampaignError)
    if not isinstance(doc, dict) or doc.get("format") != KEY_FORMAT or not isinstance(
            doc.get("items"), dict):
        raise CampaignError(f"{path}: not a campaign key")
    for iid, v in doc["items"].items():
        if not isinstance(v, dict) or not isinstance(v.get("method"), str):
            raise CampaignError(f"{path}: item {short(str(iid))!r} has no method")
    return doc


def read_campaign(folder: str | os.PathLike[str]) -> Campaign:
    """Items, key and description of a campaign (for the report)."""
    folder = Path(folder)
    meta = _check_campaign(folder)
    items = read_items(folder)
    doc = read_key(folder)
    key = {iid: v["method"] for iid, v in doc["items"].items()}
    missing = [i.id for i in items if i.id not in key]
    if missing:
        raise CampaignError(f"{folder / KEY}: item {short(missing[0])!r} is not in the key")
    return Campaign(folder, items, key, {**meta, "methods": doc.get("methods", {})})


__all__ = ["Campaign", "FORMAT", "new_campaign", "read_campaign", "read_items", "read_key",
           "session_method", "session_inputs"]
