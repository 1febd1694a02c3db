"""A sweep: many episodes through a runner, rows streamed to a results file, resumable.

:func:`run_sweep` is what ``hecg bench`` runs. It

1. keys every episode (:func:`hecg.records.results.episode_key`);
2. takes the experience snapshot: the ``--experience`` file is copied once, at sweep start,
   and every worker reads the copy, so what an episode retrieves does not depend on what
   other episodes did or when they ran;
3. with ``resume``, reads the results file and skips the episodes already in it;
4. runs the others through the runner (:mod:`hecg.research.pool`), appending each row to the
   results file as it arrives;
5. with ``learn``, adds the sweep's episodes (from their session files, in sweep order) to
   the experience file afterwards, under the file's lock; the experience file records which
   episodes of which results file it holds, so a sweep killed after the merge and resumed
   does not merge them again.

>>> from hecg.research.bench import episode_configs
>>> from hecg.research.pool import LocalPool
>>> rows = run_sweep(episode_configs(["27_2"], ["flat", "full"], [1], [0.3]), LocalPool(1))
>>> [r["variant"] for r in rows]
['flat', 'full']
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hecg.episodes.episode import EpisodeConfig
from hecg.exceptions import ConfigError
from hecg.io.safeio import atomic_write, read_bytes
from hecg.records.results import ResultsWriter, episode_key, read_results
from hecg.research.pool import LocalPool, Runner, job


def session_path(folder: str | Path, key: str) -> Path:
    """The session file of an episode: ``<task>-<variant>-s<seed>-<digest>.jsonl``.

    A name left by an earlier, killed run gets ``-2``, ``-3``... (that file is kept).
    """
    task, variant, seed, *_, digest = key.split("/")
    stem = "-".join(_slug(p) for p in (task, variant, seed, digest))
    p, n = Path(folder) / f"{stem}.jsonl", 2
    while p.exists():
        p, n = Path(folder) / f"{stem}-{n}.jsonl", n + 1
    return p


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "._" else "_" for c in text)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    from hecg.exceptions import ConfigError
    from hecg.io import safeio

    with safeio.open_regular(path, error=ConfigError) as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclasses.dataclass
class Snapshot:
    """The experience file as it was at sweep start, and the copy the workers read."""

    source: Path | None = None
    path: Path | None = None
    sha256: str | None = None
    temporary: bool = False

    def header(self) -> dict[str, Any]:
        return {"source": str(self.source) if self.source else None, "sha256": self.sha256}

    def remove(self) -> None:
        if self.temporary and self.path is not None:
            shutil.rmtree(self.path.parent, ignore_errors=True)


def experience_of(configs: Sequence[EpisodeConfig]) -> Path | None:
    """The one experience file that the sweep's retrieving episodes read (or None)."""
    paths = {c.experience for c in configs if c.retrieval != "none" and c.experience}
    if len(paths) > 1:
        raise ConfigError("a sweep reads one experience file; got " + ", ".join(sorted(paths)))
    return Path(paths.pop()) if paths else None


def take_snapshot(source: Path | None, results: Path | None, recorded: dict | None = None
                  ) -> Snapshot:
    """Copy the experience file for the workers (beside the results file, else a temporary
    folder). ``recorded``: the header of the results file being resumed; its snapshot is
    reused, and must be the one it names."""
    if source is None:
        return Snapshot()
    if source.is_dir():
        raise ConfigError(f"experience file {source} is a folder")
    from hecg.ccgr.store import is_store, snapshot

    store = is_store(source)     # a store is copied by SQLite's backup: one consistent file
    ext = ".sqlite" if store else ".json"
    if results is not None:
        path, temporary = results.with_name(results.name + ".experience" + ext), False
    else:
        path, temporary = Path(tempfile.mkdtemp(prefix="hecg-sweep-")) / ("experience" + ext), True
    want = ((recorded or {}).get("experience") or {}).get("sha256")
    if not (recorded is not None and path.exists()):
        if source.exists() and store:
            snapshot(source, path)
        elif source.exists():
            content = read_bytes(source, kind="experience", error=ConfigError,
                                 what=f"experience file {source}")
            atomic_write(path, content, error=ConfigError, replace_kind="an experience file")
        else:
            path.unlink(missing_ok=True)   # an absent file is an empty experience
    sha = _sha256(path) if path.exists() else None
    if recorded is not None and sha != want:
        raise ConfigError(f"the experience snapshot of {results} is gone or differs from the "
                          f"one the sweep started with (the experience file {source} changed "
                          "since); start a new results file")
    return Snapshot(source, path, sha, temporary)


def check_options(results: str | Path | None, resume: bool, learn: bool,
                  experience: str | Path | None, sessions: bool) -> None:
    """The one-line errors of a sweep's options, before anything runs.

    >>> check_options(None, True, False, None, True)
    Traceback (most recent call last):
    ...
    hecg.exceptions.ConfigError: --resume needs --results PATH (the file to continue)
    """
    if resume and results is None:
        raise ConfigError("--resume needs --results PATH (the file to continue)")
    if learn and not experience:
        raise ConfigError("--learn needs --experience PATH (the file to merge into)")
    if learn and not sessions:
        raise ConfigError("--learn reads the episodes from their sessions; drop --no-sessions")
    if learn and os.path.exists(experience) and not os.stat(experience).st_mode & 0o222:
        raise ConfigError(f"--experience {experience} is read-only; --learn cannot add to it")
    if results is not None:
        results = Path(results)
        if results.is_dir():
            raise ConfigError(f"--results {results} is a folder; give a file name")
        from hecg.io.safeio import missing_folder_problem, output_path

        why = missing_folder_problem(results.absolute().parent)
        if why is not None:
            raise ConfigError(f"--results {results}: {why}")
        if results.exists() and resume:       # continued, never replaced: a results file
            output_path("--results", results, error=ConfigError,
                        replace_kind="a results file")
        if results.exists() and not resume:
            raise ConfigError(f"results file {results} exists; pass --resume to continue it, "
                              "or name another file")
        if resume and results.exists():
            read_results(results)      # a damaged file fails here, before anything runs


def run_sweep(configs: Sequence[EpisodeConfig], runner: Runner | None = None, *,
              results: str | Path | None = None, resume: bool = False,
              session_dir: str | Path | None = None, learn: bool = False,
              on_result: Callable[[dict], None] | None = None, sync_s: float = 0.5,
              notes: list[str] | None = None) -> list[dict[str, Any]]:
    """Run every episode of ``configs`` (skipping those already in ``results`` when
    resuming); the rows in config order.

    Parameters
    ----------
    runner : where episodes run (default: this process).
    results : the results file (JSONL); without it rows are only returned.
    resume : continue ``results`` (a missing file starts afresh); without it an existing
        results file is an error, so nothing recorded is ever overwritten.
    session_dir : record a session file per episode there (needed by ``learn``).
    learn : afterwards, add this sweep's episodes to the experience file (all of them, in
        config order, whichever run made them; once per results file).
    on_result : called with every row: the resumed ones first, then each as it finishes.
    notes : lines about what was done (resumed rows, torn line dropped, merge) go here.
    """
    runner = runner or LocalPool(1)
    notes = notes if notes is not None else []
    keys = [episode_key(c) for c in configs]
    seen: set[str] = set()
    for k in keys:
        if k in seen:
            raise ConfigError(f"the sweep lists episode {k} twice (a seed, variant or rate "
                              "repeated)")
        seen.add(k)
    learn_to = {c.experience for c in configs if c.experience}
    check_options(results, resume, learn, next(iter(learn_to), None), session_dir is not None)
    source = experience_of(configs) or (Path(learn_to.pop()) if learn else None)
    results = Path(results) if results is not None else None
    done: dict[str, dict] = {}
    recorded = None
    resume_at = None
    merged_before = False
    if results is not None:
        if resume and results.exists():
            r = read_results(results)
            recorded, resume_at = r.header or None, r.good_size
            done = {k: r.episode_row(k) for k in r.rows if k in seen}
            merged_before = _sweep_digest(keys) in r.merges
            if r.torn:
                notes.append(f"torn last line of {results} dropped")
            notes.append(f"resumed: {len(done)} of {len(keys)} episodes already in {results}")
    snap = take_snapshot(experience_of(configs), results, recorded)
    try:
        if snap.path is not None:
            configs = [dataclasses.replace(c, experience=str(snap.path))
                       if c.retrieval != "none" else c for c in configs]
        header = {"experience": snap.header(), "episodes": len(keys),
                  "sessions": str(session_dir) if session_dir else None,
                  "sweep": uuid.uuid4().hex}
        sweep_id = _sweep_id(recorded if recorded is not None else header) \
            if results is not None else None
        writer = ResultsWriter(results, header, resume_at=resume_at, sync_s=sync_s) \
            if results is not None else None
        try:
            for k in keys:
                if k in done and on_result:
                    on_result(done[k])
            folder = Path(session_dir) if session_dir is not None else None
            todo = [job(c, str(session_path(folder, k)) if folder else None)
                    for c, k in zip(configs, keys, strict=True) if k not in done]
            for row in runner.run(todo):
                line = json.dumps(row, sort_keys=True)
                if writer is not None:
                    writer.write_line(line)
                done[row["key"]] = row = json.loads(line)
                if on_result:
                    on_result(row)
        finally:
            if writer is not None:
                writer.close()
        rows = [done[k] for k in keys]
        if learn:
            if merged_before:
                notes.append(f"experience: this sweep was merged into {source} already")
            else:
                n, added = merge_experience(rows, source, sweep_id)
                before = f", {len(rows) - added} of them there already" if added < len(rows) \
                    else ""
                notes.append(f"experience: {added} episodes merged into {source} "
                             f"({n} failure cases{before})")
                if writer is not None:
                    with open(results, "a", encoding="utf-8") as f:
                        f.write(json.dumps({"type": "merge", "sweep": _sweep_digest(keys),
                                            "experience": str(source),
                                            "episodes": len(rows)}) + "\n")
                        f.flush()
                        os.fsync(f.fileno())
        return rows
    finally:
        snap.remove()


def _sweep_digest(keys: Sequence[str]) -> str:
    return hashlib.sha1("\n".join(sorted(keys)).encode()).hexdigest()[:16]


def _sweep_id(header: dict[str, Any]) -> str | None:
    """What names a results file's sweep in the experience file's merge record: a digest of
    the id its header got when it was created (a file from before such ids: of its creation
    time)."""
    found = header.get("sweep") or header.get("created")
    return hashlib.sha256(str(found).encode()).hexdigest()[:16] if found else None


def merge_experience(rows: Sequence[dict], experience: Path,
                     sweep: str | None = None) -> tuple[int, int]:
    """Add the episodes of ``rows`` (read from their session files, in this order) to the
    experience file; returns its number of failure cases and how many episodes were added.

    The load -> add -> save holds the file's lock (a store: all of it is one transaction),
    so concurrent learners lose nothing.
    With ``sweep`` (the id of the sweep's results file), each episode is recorded in the
    file as merged (``<sweep>/<episode key>``) in the same atomic save, and one recorded
    already is skipped: a merge interrupted before the results file noted it, then
    resumed, adds nothing twice.
    """
    from hecg.ccgr.store import updating

    added = 0
    with updating(experience) as xg:
        for row in rows:
            mark = f"{sweep}/{row.get('key')}" if sweep else None
            if mark is not None and mark in xg.merged:
                continue
            path = row.get("session")
            if not path or not Path(path).is_file():
                raise ConfigError(f"cannot merge episode {row.get('key')}: its session file "
                                  f"{path or '(none)'} is missing")
            xg.add_session(path)
            added += 1
            if mark is not None:
                xg.merged.add(mark)
        cases = xg.n_cases
    return cases, added


__all__ = ["run_sweep", "check_options", "take_snapshot", "Snapshot", "session_path", "merge_experience",
           "experience_of"]
