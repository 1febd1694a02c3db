"""The experience store: an experience graph in an SQLite file that grows by appending.

A ``.json`` experience file is read whole and rewritten whole to add one episode, which at
a million nodes costs seconds for an episode that ran in milliseconds. An experience file
named ``*.sqlite`` or ``*.db`` is an :class:`ExperienceStore` instead:

* adding an episode is one transaction that inserts that episode's nodes, edges and cases
  (its cost is in proportion to the episode, not to the graph);
* several processes can learn into one store at once: a writer takes SQLite's write lock
  (``BEGIN IMMEDIATE``), reads the next episode and case ids inside it, and commits; the
  others wait (``busy_timeout``) and lose nothing; readers are never blocked (WAL);
* opening reads only the cases and the episodes' task names, from which retrieval's index
  is built; a node's fields are read from the file when a result shows its subgraph (the
  nodes of one episode are one range of rows).

Why SQLite: it is in the standard library, its transactions are atomic across processes
and survive a crash mid-write (an append-only JSON-lines file would need its own lock, its
own repair of a torn last line and its own offsets to read one episode back), and one file
is easy to copy and share. ``journal_mode=WAL`` lets readers run beside the writer;
``synchronous=FULL`` syncs the log at every commit, so an episode reported as added
survives a power cut as well as a crash (``NORMAL`` would only survive a crash of the
process, and may lose the last commits when the machine goes down; the sync costs a few
milliseconds per episode, which is affordable here).

The JSON file stays the format for sharing: :func:`hecg.ccgr.share.export_json` writes a
store as the JSON file that :meth:`ExperienceGraph.save` would write for the same
episodes, and :func:`hecg.ccgr.share.import_json` adds a JSON file's episodes to a store
(``python -m hecg.ccgr export STORE OUT.json`` / ``import IN.json STORE``).
:func:`open_experience` and :func:`updating` choose the format by the file's suffix.

Examples
--------
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "xp.sqlite"
>>> ev = [{"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)", "e": 1.0,
...        "eps": 0.1, "report": {"type": "Timeout"}, "chosen": "n0>n0:corr/retry",
...        "handler": "retry"},
...       {"kind": "action", "node": "n0", "action": "[GRAB] <cup> (7)", "e": 0.0,
...        "eps": 0.1, "report": {"type": "None"}}]
>>> with updating(path) as xp:
...     xp.add_episode(ev, "grab cup", success=True)
0
>>> xp = open_experience(path)
>>> xp.n_nodes, xp.n_cases, xp.cases[0].handler
(8, 1, 'retry')
>>> xp.close()
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import sqlite3
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hecg.ccgr.model import Case, ExperienceGraph, tokens
from hecg.ccgr.schema import CAUSES, FLR, FORMAT, VERSION, show
from hecg.exceptions import ConfigError

SUFFIXES = (".sqlite", ".db")
_MAGIC = b"SQLite format 3\x00"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS episodes(id INTEGER PRIMARY KEY, task TEXT NOT NULL,
    success INTEGER NOT NULL, steps INTEGER NOT NULL, node_lo INTEGER NOT NULL,
    node_hi INTEGER NOT NULL, edge_lo INTEGER NOT NULL, edge_hi INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS nodes(seq INTEGER PRIMARY KEY, id TEXT NOT NULL, attrs TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS edges(seq INTEGER PRIMARY KEY, u TEXT NOT NULL, v TEXT NOT NULL,
    kind TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cases(cid INTEGER PRIMARY KEY, episode INTEGER NOT NULL,
    outcome TEXT NOT NULL, action TEXT NOT NULL, objects TEXT NOT NULL, error TEXT NOT NULL,
    prev_action TEXT NOT NULL, prev_error TEXT NOT NULL, attempt INTEGER NOT NULL, kind TEXT,
    handler TEXT, worked INTEGER NOT NULL, recovered INTEGER NOT NULL, steps INTEGER NOT NULL,
    next_action TEXT, next_objects TEXT NOT NULL, after_error TEXT);
CREATE TABLE IF NOT EXISTS merged(name TEXT PRIMARY KEY);
"""
_SEP = "\x1f"                 # joins object classes in one column (never in a class name)


def is_store(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a store (by its suffix) rather than a JSON file.

    >>> is_store("xp.sqlite"), is_store("runs/xp.DB"), is_store("xp.json")
    (True, True, False)
    """
    return Path(path).suffix.lower() in SUFFIXES


_S, _N, _I = str, (str, type(None)), int
_EPISODE_TYPES = (_I, _S, _I, _I)
_CASE_TYPES = (_I, _I, _S, _S, _S, _S, _S, _S, _I, _N, _N, _I, _I, _I, _N, _S, _N)


_TABLES = ("meta", "episodes", "nodes", "edges", "cases", "merged")


def _attrs(text: Any, where: str) -> dict[str, Any]:
    """A node's ``attrs`` column read back: a JSON object, else a one-line ConfigError."""
    from hecg.io import safeio

    if not isinstance(text, str | bytes):
        raise ConfigError(f"{where}: node attributes that are not JSON text")
    value = safeio.loads(text, error=ConfigError, what=f"{where}: node attributes",
                         limit=16 * 2**20)
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: node attributes that are not a JSON object")
    return value


def _typed(row: tuple, types: tuple) -> bool:
    """Whether a row has its columns' types (SQLite keeps whatever a column was given)."""
    return len(row) == len(types) and all(isinstance(v, t) for v, t in zip(row, types, strict=True))


def _join(items: Sequence[str]) -> str:
    return _SEP.join(items)


def _split(text: str) -> tuple[str, ...]:
    return tuple(text.split(_SEP)) if text else ()


class _Merged:
    """The store's record of what was merged in (``name in merged``, ``merged.add(name)``)."""

    def __init__(self, store: ExperienceStore):
        self._store = store

    def __contains__(self, name: object) -> bool:
        return self._store._conn.execute("SELECT 1 FROM merged WHERE name = ?",
                                         (str(name),)).fetchone() is not None

    def add(self, name: str) -> None:
        with self._store.transaction():
            self._store._conn.execute("INSERT OR IGNORE INTO merged VALUES (?)", (str(name),))

    def __iter__(self) -> Iterator[str]:
        rows = self._store._conn.execute("SELECT name FROM merged ORDER BY name").fetchall()
        return iter([r[0] for r in rows])

    def __len__(self) -> int:
        return self._store._conn.execute("SELECT COUNT(*) FROM merged").fetchone()[0]


def _when_unlocked(step, wait_s: float = 60.0):
    """Run ``step()``, again while SQLite answers "locked" or "busy" without waiting.

    The busy timeout covers writers, not every moment of a store opened by several processes
    at once (switching to WAL, reading the WAL index while another rebuilds it): retried here.
    """
    deadline, pause = time.monotonic() + wait_s, 0.005
    while True:
        try:
            return step()
        except sqlite3.OperationalError as exc:
            text = str(exc).lower()
            if ("locked" not in text and "busy" not in text) or time.monotonic() > deadline:
                raise
        time.sleep(pause)
        pause = min(pause * 2, 0.25)


class ExperienceStore:
    """An experience graph kept in an SQLite file (see the module's text).

    It offers what retrieval reads of an :class:`ExperienceGraph` (``cases``, ``episodes``,
    ``episode_cases``, :meth:`case_subgraph`, ``n_nodes``, ``n_edges``) and what learning
    writes (:meth:`add_episode`, :meth:`add_executor`, :meth:`add_session`, ``merged``).
    The cases and episodes are read on first use and kept in step with the file after each
    of this object's transactions; :meth:`refresh` reads what other processes added since.

    Parameters
    ----------
    path : the store's file (created, with its tables, unless ``readonly``).
    readonly : open for reading only (the file must exist).

    Raises
    ------
    ConfigError
        The file is not an SQLite database, not a hecg experience store, or from a newer
        version (a one-line message naming the file).
    """

    def __init__(self, path: str | os.PathLike[str], readonly: bool = False):
        self.path = Path(path)
        self.readonly = readonly
        self._depth = 0
        self._cases: list[Case] | None = None
        self._episodes: list[dict[str, Any]] = []
        self._episode_cases: list[list[int]] = []
        self._tokens: list[frozenset[str]] = []
        what = f"experience store {self.path}"
        from hecg.io.safeio import is_regular

        if self.path.exists() and not is_regular(self.path):
            raise ConfigError(f"{what}: not a regular file")
        try:
            if readonly and not self.path.is_file():
                raise ConfigError(f"{what} does not exist")
            self._connect()
            try:
                meta = _when_unlocked(self._open_tables)
            except sqlite3.OperationalError:
                # a store in a folder this process cannot write (no -shm file can be made
                # beside it): read it as the immutable file it is to this process
                if not readonly or os.access(self.path.parent, os.W_OK):
                    raise
                self._connection.close()
                self._connect(immutable=True)
                meta = _when_unlocked(self._open_tables)
        except sqlite3.Error as exc:
            raise ConfigError(f"{what} cannot be opened: {exc}") from None
        if meta.get("format") != FORMAT:
            self._conn.close()
            raise ConfigError(f"{self.path} is not a hecg experience store (format {FORMAT!r})")
        version = str(meta.get("version", ""))
        if not (version.isascii() and version.isdigit()) or int(version) > VERSION:
            self._conn.close()
            raise ConfigError(f"{what} has version {meta.get('version')!r}; "
                              f"this hecg reads version {VERSION}")
        self.merged = _Merged(self)

    def _open_tables(self) -> dict[str, str]:
        """Switch to WAL and create the tables (unless read-only); the store's meta rows.
        A store that has its meta table but lacks another is damaged, and refused."""
        have = {r[0] for r in self._conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        missing = [t for t in _TABLES if t not in have]
        if "meta" in have and missing and FORMAT in {r[0] for r in self._conn.execute(
                "SELECT value FROM meta WHERE key = 'format'")}:
            raise ConfigError(f"experience store {self.path} is damaged: no such table "
                              f"{missing[0]!r}")
        if not self.readonly:
            if self._conn.execute("PRAGMA journal_mode").fetchone()[0].lower() != "wal":
                self._conn.execute("PRAGMA journal_mode = WAL")
            conn = self._conn
            conn.execute("BEGIN IMMEDIATE")
            try:
                for stmt in _SCHEMA.split(";"):
                    if stmt.strip():
                        conn.execute(stmt)
                conn.execute("INSERT OR IGNORE INTO meta VALUES ('format', ?)", (FORMAT,))
                conn.execute("INSERT OR IGNORE INTO meta VALUES ('version', ?)", (str(VERSION),))
                conn.execute("COMMIT")
            except BaseException:
                with contextlib.suppress(sqlite3.Error):
                    conn.execute("ROLLBACK")
                raise
        return dict(self._conn.execute("SELECT key, value FROM meta").fetchall())

    def _connect(self, immutable: bool = False) -> None:
        if self.readonly:
            uri = self.path.resolve().as_uri() + "?mode=ro" + ("&immutable=1" if immutable
                                                                else "")
            conn = sqlite3.connect(uri, uri=True, timeout=60.0, isolation_level=None,
                                   check_same_thread=False)
        else:
            conn = sqlite3.connect(self.path, timeout=60.0, isolation_level=None,
                                   check_same_thread=False)
        conn.execute("PRAGMA busy_timeout = 60000")
        if not self.readonly:
            conn.execute("PRAGMA synchronous = FULL")
        self._pid, self._connection = os.getpid(), conn

    @property
    def _conn(self) -> sqlite3.Connection:
        """The connection (a process forked from the one that opened it opens its own: a
        connection must not cross a fork)."""
        if self._pid != os.getpid():
            self._connect()
        return self._connection

    def close(self) -> None:
        """Close the connection (what was committed stays)."""
        self._connection.close()

    # -- transactions -------------------------------------------------------------------------
    @contextlib.contextmanager
    def transaction(self) -> Iterator[ExperienceStore]:
        """One write transaction (nested calls join the outer one): all or nothing, durable
        when the outermost block ends; other writers wait for it."""
        if self.readonly:
            raise ConfigError(f"experience store {self.path} is open for reading only")
        what = f"experience store {self.path}"
        if self._depth == 0:
            try:
                self._conn.execute("BEGIN IMMEDIATE")
            except sqlite3.Error as exc:
                raise ConfigError(f"{what}: cannot write: {exc}") from None
        self._depth += 1
        try:
            yield self
        except BaseException as exc:
            self._depth -= 1
            if self._depth == 0:
                with contextlib.suppress(sqlite3.Error):
                    self._conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise ConfigError(f"{what}: cannot write: {exc}") from None
            raise
        self._depth -= 1
        if self._depth == 0:
            try:
                self._conn.execute("COMMIT")
            except sqlite3.Error as exc:
                with contextlib.suppress(sqlite3.Error):
                    self._conn.execute("ROLLBACK")
                raise ConfigError(f"{what}: cannot write: {exc}") from None
            if self._cases is not None:
                self.refresh()

    # -- size ---------------------------------------------------------------------------------
    def _max(self, table: str, col: str) -> int:
        row = self._conn.execute(f"SELECT MAX({col}) FROM {table}").fetchone()
        return -1 if row[0] is None else int(row[0])

    @property
    def n_nodes(self) -> int:
        return self._max("nodes", "seq") + 1

    @property
    def n_edges(self) -> int:
        return self._max("edges", "seq") + 1

    @property
    def n_cases(self) -> int:
        return self._max("cases", "cid") + 1

    @property
    def n_episodes(self) -> int:
        return self._max("episodes", "id") + 1

    def __len__(self) -> int:
        return self.n_nodes

    # -- reading ------------------------------------------------------------------------------
    @property
    def cases(self) -> list[Case]:
        """Every failure case, in the order added (read from the file on first use)."""
        self._read()
        return self._cases

    @property
    def episodes(self) -> list[dict[str, Any]]:
        """One dict per episode (``id, task, success, steps``), in the order added."""
        self._read()
        return self._episodes

    @property
    def episode_cases(self) -> list[list[int]]:
        self._read()
        return self._episode_cases

    def _read(self) -> None:
        if self._cases is None:
            try:
                self.refresh()
            except sqlite3.Error as exc:
                self._cases = None
                raise ConfigError(f"experience store {self.path} is damaged: {exc}") from None

    def refresh(self) -> None:
        """Read the episodes and cases added to the file since they were last read."""
        if self._cases is None:
            self._cases = []
        conn = self._conn
        what = f"experience store {self.path} is damaged"
        for row in conn.execute("SELECT id, task, success, steps FROM episodes WHERE id >= ? "
                                "ORDER BY id", (len(self._episodes),)):
            if not _typed(row, _EPISODE_TYPES) or row[0] != len(self._episodes):
                raise ConfigError(f"{what}: episode row {show(row, 80)}")
            ep, task, ok, steps = row
            self._episodes.append({"id": ep, "task": task, "success": bool(ok), "steps": steps})
            self._episode_cases.append([])
            self._tokens.append(tokens(task))
        toks, cases, per_ep = self._tokens, self._cases, self._episode_cases
        for row in conn.execute("SELECT * FROM cases WHERE cid >= ? ORDER BY cid",
                                (len(cases),)):
            if not _typed(row, _CASE_TYPES) or row[0] != len(cases) or row[1] >= len(toks):
                raise ConfigError(f"{what}: case row {show(row, 80)}")
            (cid, ep, outcome, action, objects, error, prev_action, prev_error, attempt, kind,
             handler, worked, recovered, steps, next_action, next_objects, after_error) = row
            cases.append(Case(cid, ep, outcome, toks[ep], action, frozenset(_split(objects)),
                              error, prev_action, prev_error, attempt, kind, handler,
                              bool(worked), bool(recovered), steps, next_action,
                              _split(next_objects), after_error))
            per_ep[ep].append(cid)

    def episode_graph(self, ep: int) -> ExperienceGraph:
        """An :class:`ExperienceGraph` holding the nodes and edges of episode ``ep`` only
        (with their ids as in the store), in the order the store holds them."""
        row = self._conn.execute("SELECT node_lo, node_hi, edge_lo, edge_hi FROM episodes "
                                 "WHERE id = ?", (ep,)).fetchone()
        xg = ExperienceGraph()
        if row is None:
            return xg
        for nid, attrs in self._conn.execute("SELECT id, attrs FROM nodes WHERE seq >= ? "
                                             "AND seq < ? ORDER BY seq", row[:2]):
            xg.g.add_node(nid, **_attrs(attrs, f"experience store {self.path}"))
        for u, v, k in self._conn.execute("SELECT u, v, kind FROM edges WHERE seq >= ? "
                                          "AND seq < ? ORDER BY seq", row[2:]):
            xg._edge(u, v, k)
        return xg

    def case_subgraph(self, case: Case) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """The nodes and typed edges around a case, exactly as
        :meth:`ExperienceGraph.case_subgraph` gives them, read from the case's episode
        (only the fields of the nodes shown are decoded)."""
        try:
            return self._subgraph(case)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            raise ConfigError(f"experience store {self.path} is damaged: the nodes of case "
                              f"{case.cid} ({type(exc).__name__})") from None

    def _subgraph(self, case: Case) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        row = self._conn.execute("SELECT node_lo, node_hi, edge_lo, edge_hi FROM episodes "
                                 "WHERE id = ?", (case.episode,)).fetchone()
        attrs = dict(self._conn.execute("SELECT id, attrs FROM nodes WHERE seq >= ? AND "
                                        "seq < ?", row[:2]).fetchall())
        rows = self._conn.execute("SELECT u, v, kind FROM edges WHERE seq >= ? AND seq < ? "
                                  "ORDER BY seq", row[2:]).fetchall()
        where = f"experience store {self.path}"
        ep, step = case.episode, _attrs(attrs[case.outcome], where)["step"]
        ids = [f"ep{ep}", f"ep{ep}/s{step}", f"ep{ep}/a{step}", case.outcome]
        rec = f"ep{ep}/r{step}"
        succ, pred = _adjacency(rows)
        if rec in attrs:
            ids.append(rec)
            for v, kinds in succ.get(rec, {}).items():
                if FLR in kinds:
                    ids.extend(u for u, ks in pred.get(v, {}).items() if CAUSES in ks)
                    ids.append(v)
        keep = set(ids)
        nodes = [{"id": n, **_attrs(attrs[n], where)} for n in ids]
        edges = [{"source": u, "target": v, "type": k}
                 for u in ids for v, keys in succ.get(u, {}).items() if v in keep for k in keys]
        return nodes, edges

    def to_graph(self) -> ExperienceGraph:
        """The whole store as an in-memory :class:`ExperienceGraph` (for export, and for the
        flat baseline, which reads every episode)."""
        xg = ExperienceGraph()
        where = f"experience store {self.path}"
        for nid, attrs in self._conn.execute("SELECT id, attrs FROM nodes ORDER BY seq"):
            xg.g.add_node(nid, **_attrs(attrs, where))
        for u, v, k in self._conn.execute("SELECT u, v, kind FROM edges ORDER BY seq"):
            xg._edge(u, v, k)
        xg.episodes = [dict(e) for e in self.episodes]
        xg.cases = list(self.cases)
        xg.episode_cases = [list(c) for c in self.episode_cases]
        xg.merged = set(self.merged)
        return xg

    # -- writing ------------------------------------------------------------------------------
    def add_episode(self, events: Sequence[Any], task: str, success: bool) -> int:
        """Add one episode's StepEvents (or their ``to_json()`` dicts) in one transaction
        (or in the enclosing one); returns its id. The graph built is the one
        :meth:`ExperienceGraph.add_episode` builds."""
        one = ExperienceGraph()
        one.add_episode(events, task, success)
        return self._append(one)

    add_executor = ExperienceGraph.add_executor
    add_session = ExperienceGraph.add_session

    def _append(self, one: ExperienceGraph) -> int:
        """Write the single episode of ``one`` (its id 0) as the store's next episode."""
        with self.transaction():
            conn = self._conn
            ep, cid0 = self.n_episodes, self.n_cases
            node0, edge0 = self.n_nodes, self.n_edges
            head = f"ep{ep}"

            def rename(nid: str) -> str:
                return head + nid[3:]          # "ep0..." -> "ep<ep>..."

            nodes = [(node0 + i, rename(n), json.dumps({**d, "episode": ep},
                                                       separators=(",", ":")))
                     for i, (n, d) in enumerate(one.g.nodes(data=True))]
            edges = [(edge0 + i, rename(u), rename(v), k)
                     for i, (u, v, k) in enumerate(one.g.edges(keys=True))]
            info = one.episodes[0]
            conn.execute("INSERT INTO episodes VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                         (ep, info["task"], int(info["success"]), info["steps"], node0,
                          node0 + len(nodes), edge0, edge0 + len(edges)))
            conn.executemany("INSERT INTO nodes VALUES (?, ?, ?)", nodes)
            conn.executemany("INSERT INTO edges VALUES (?, ?, ?, ?)", edges)
            conn.executemany(
                "INSERT INTO cases VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                [(cid0 + i, ep, rename(c.outcome), c.action, _join(sorted(c.objects)), c.error,
                  c.prev_action, c.prev_error, c.attempt, c.kind, c.handler, int(c.worked),
                  int(c.recovered), c.steps, c.next_action, _join(c.next_objects),
                  c.after_error) for i, c in enumerate(one.cases)])
        return ep

    def add_graph(self, xg: ExperienceGraph) -> int:
        """Add every episode of an in-memory graph (and its merge record) in one
        transaction; returns how many episodes were added."""
        nodes: list[list[tuple[str, dict]]] = [[] for _ in xg.episodes]
        edges: list[list[tuple[str, str, str]]] = [[] for _ in xg.episodes]
        for n, d in xg.g.nodes(data=True):
            nodes[d["episode"]].append((n, d))
        for u, v, k in xg.g.edges(keys=True):
            edges[xg.g.nodes[u]["episode"]].append((u, v, k))
        with self.transaction():
            for ep in range(len(xg.episodes)):
                self._append(_one_episode(xg, ep, nodes[ep], edges[ep]))
            for name in sorted(xg.merged):
                self.merged.add(name)
        return len(xg.episodes)


def _adjacency(rows: list[tuple[str, str, str]]
               ) -> tuple[dict[str, dict[str, list[str]]], dict[str, dict[str, list[str]]]]:
    """Successors and predecessors of every node of the edges ``rows``, each neighbour with
    its edge keys, in the order networkx keeps them when the edges are added in turn (the
    first edge between two nodes places the neighbour; one edge per key).

    Examples
    --------
    >>> succ, pred = _adjacency([("a", "b", "x"), ("a", "c", "y"), ("a", "b", "y"),
    ...                          ("a", "b", "x")])
    >>> succ["a"], pred["b"]
    ({'b': ['x', 'y'], 'c': ['y']}, {'a': ['x', 'y']})
    """
    succ: dict[str, dict[str, list[str]]] = {}
    pred: dict[str, dict[str, list[str]]] = {}
    for u, v, k in rows:
        keys = succ.setdefault(u, {}).setdefault(v, [])
        if k not in keys:
            keys.append(k)
            pred.setdefault(v, {})[u] = keys
    return succ, pred


def _one_episode(xg: ExperienceGraph, ep: int, nodes: list[tuple[str, dict]],
                 edges: list[tuple[str, str, str]]) -> ExperienceGraph:
    """Episode ``ep`` of ``xg`` (its ``nodes`` and ``edges`` in order) as a graph of its
    own, renumbered as episode 0."""
    cut = len(f"ep{ep}")
    one = ExperienceGraph()
    for n, d in nodes:
        one.g.add_node("ep0" + n[cut:], **{**d, "episode": 0})
    for u, v, k in edges:
        one._edge("ep0" + u[cut:], "ep0" + v[cut:], k)
    one.episodes.append({**xg.episodes[ep], "id": 0})
    one.episode_cases.append([])
    for i, cid in enumerate(xg.episode_cases[ep]):
        c = xg.cases[cid]
        one.cases.append(dataclasses.replace(c, cid=i, episode=0, outcome="ep0" + c.outcome[cut:]))
        one.episode_cases[0].append(i)
    return one


# -- choosing the format by suffix ------------------------------------------------------------
def open_experience(path: str | os.PathLike[str] | None, readonly: bool = True
                    ) -> ExperienceGraph | ExperienceStore:
    """The experience at ``path`` for retrieval: a store (``.sqlite``/``.db``, opened for
    reading), else the JSON file loaded; a missing file (or ``None``) is an empty graph."""
    if path is None or not Path(path).exists():
        return ExperienceGraph()
    if is_store(path):
        from hecg.io.safeio import is_regular

        if not is_regular(path):
            raise ConfigError(f"experience store {path}: not a regular file")
        if readonly and _blank(Path(path)):
            return ExperienceGraph()         # a learner is creating it this moment
        return ExperienceStore(path, readonly=readonly)
    return ExperienceGraph.load(path)


def _blank(path: Path) -> bool:
    """Whether ``path`` is an SQLite file without any table yet (or empty)."""
    try:
        if path.stat().st_size == 0:
            return True
        con = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True, timeout=60.0)
        try:
            return con.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()[0] == 0
        finally:
            con.close()
    except (sqlite3.Error, OSError):
        return False                         # (opening it says what is wrong)


@contextlib.contextmanager
def updating(path: str | os.PathLike[str]) -> Iterator[ExperienceGraph | ExperienceStore]:
    """Add to the experience at ``path`` in one atomic step that concurrent learners do not
    undo: a store's transaction (created if absent), or for a JSON file
    :meth:`ExperienceGraph.updating` (locked load, add, rename). A read-only file is
    refused before anything is locked or added."""
    if os.path.exists(path) and not os.stat(path).st_mode & 0o222:
        raise ConfigError(f"experience {path} is read-only; refusing to add to it")
    if not is_store(path):
        with ExperienceGraph.updating(path) as xg:
            yield xg
        return
    store = ExperienceStore(path)
    try:
        with store.transaction():
            yield store
    finally:
        store.close()


def snapshot(source: str | os.PathLike[str], dest: str | os.PathLike[str]) -> None:
    """A consistent copy of the store ``source`` at ``dest``, as one self-contained file
    (no write-ahead log beside it), put in place by a rename."""
    dest = Path(dest)
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        src = ExperienceStore(source, readonly=True)
        try:
            tmp.unlink(missing_ok=True)
            out = sqlite3.connect(tmp)
            try:
                src._conn.backup(out)
                out.execute("PRAGMA journal_mode = DELETE")
            finally:
                out.close()
        finally:
            src.close()
        os.replace(tmp, dest)
    except (sqlite3.Error, OSError) as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"cannot copy experience store {source} to {dest}: {exc}") from None


def suffix_of(content: bytes) -> str:
    """The file suffix for an experience snapshot's bytes (``.sqlite`` for a store).

    >>> suffix_of(b"SQLite format 3\\x00..."), suffix_of(b'{"format": ...')
    ('.sqlite', '.json')
    """
    return ".sqlite" if content.startswith(_MAGIC) else ".json"


__all__ = ["ExperienceStore", "SUFFIXES", "is_store", "open_experience", "updating",
           "snapshot", "suffix_of"]
