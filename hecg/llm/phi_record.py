"""Recorded Phi: the ratings sessions hold, by decision context, served without a model.

``hecg export phi SESSIONS... --out PHI.jsonl`` writes one line per decision context
(:meth:`hecg.llm.phi.LLMPhi.key`: the task, the failed action, its error type and source,
how often the step failed, the candidates), with the Phi of each candidate in order; the
first line is a header (``{"format": "hecg-phi", "version": 1, ...}``). ``--phi PHI.jsonl``
on ``hecg run``, ``hecg bench`` and ``hecg-tui`` scores decisions from such a file with
:class:`PhiFromFile`: a context the file does not hold gets Phi = 0 and is counted
(``phi_missing`` in the results).

Examples
--------
>>> import tempfile, pathlib, json
>>> ctx = {"task": "t", "action": "a", "error": "E", "source": "S", "failures": 1,
...        "options": [["corr", "retry", "n1"], ["fb", "replan", "n1"]]}
>>> path = pathlib.Path(tempfile.mkdtemp()) / "phi.jsonl"
>>> write_phi_file(path, [{"context": ctx, "phi": [0.7, 0.2], "model": "m"}])
1
>>> table = read_phi_file(path)
>>> table[context_text(ctx)]
[0.7, 0.2]
"""

from __future__ import annotations

import json
import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from hecg.core.graph import Edge
from hecg.core.policy import Context
from hecg.exceptions import ConfigError, HECGError
from hecg.io import safeio
from hecg.llm.phi import LLMPhi, context_text, parse_ratings

FORMAT = "hecg-phi"
VERSION = 1


def phi_records(sessions: list[str | os.PathLike[str]]) -> tuple[list[dict[str, Any]],
                                                                  dict[str, int]]:
    """The Phi ratings ``sessions`` hold (files, or folders of them), one record per decision
    context in the order first met, and counts: ``sessions``, ``exchanges`` (Phi
    exchanges read), ``without_context`` (recorded before contexts were kept: left out),
    ``conflicts`` (a context met again with other ratings: the first kept)."""
    from hecg.records.session import read_session
    from hecg.records.sessions_index import session_files

    files: list[Path] = []
    for s in sessions:
        p = Path(s)
        files.extend(session_files(p) if p.is_dir() else [p])
    records: dict[str, dict[str, Any]] = {}
    counts = {"sessions": len(files), "exchanges": 0, "without_context": 0, "conflicts": 0}
    for f in files:
        session = read_session(f)
        for step in session.steps:
            for call in (step.get("event") or {}).get("llm_calls") or []:
                if not isinstance(call, dict) or call.get("purpose") != "phi":
                    continue
                counts["exchanges"] += 1
                ctx = call.get("context")
                if not isinstance(ctx, dict) or not isinstance(ctx.get("options"), list):
                    counts["without_context"] += 1
                    continue
                names = [f"option{i}" for i in range(1, len(ctx["options"]) + 1)]
                ratings = parse_ratings(call.get("response"), names)
                phi = [ratings[n] for n in names]
                key = context_text(ctx)
                if key in records:
                    counts["conflicts"] += records[key]["phi"] != phi
                    continue
                records[key] = {"context": ctx, "phi": phi, "model": str(call.get("model", ""))}
    return list(records.values()), counts


def write_phi_file(out: str | os.PathLike[str], records: list[dict[str, Any]]) -> int:
    """Write a recorded-Phi file (atomically); the number of contexts written."""
    models = sorted({r.get("model", "") for r in records} - {""})
    lines = [json.dumps({"format": FORMAT, "version": VERSION, "models": models,
                         "contexts": len(records)})]
    lines += [json.dumps(r, ensure_ascii=False, sort_keys=True) for r in records]
    safeio.atomic_write(Path(out), "\n".join(lines) + "\n", error=ConfigError)
    return len(records)


def read_phi_file(path: str | os.PathLike[str]) -> dict[str, list[float]]:
    """``{context text: [Phi of each candidate]}`` of a recorded-Phi file; anything else
    (a missing file, another format, a damaged line) is one :class:`ConfigError`."""
    p = Path(path)
    st = p.stat() if p.is_file() else None
    if st is None:
        raise ConfigError(f"--phi {p} is not a file")
    return dict(_read(str(p.resolve()), st.st_size, st.st_mtime_ns))


@lru_cache(maxsize=8)
def _read(path: str, size: int, mtime_ns: int) -> tuple[tuple[str, list[float]], ...]:
    what = f"--phi {path}"
    text = safeio.read_text(path, kind="results", error=ConfigError, what=what)
    lines = text.splitlines()
    try:
        head = safeio.loads(lines[0], error=ConfigError, what=what) if lines else None
    except HECGError:
        head = None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise ConfigError(f"{what} is not a recorded-Phi file (make one with `hecg export "
                          f"phi SESSIONS --out PATH`)")
    if head.get("version") != VERSION:
        raise ConfigError(f"{what} is version {head.get('version')!r}; this hecg reads "
                          f"{VERSION}")
    out = []
    for n, ln in enumerate(lines[1:], start=2):
        if not ln.strip():
            continue
        rec = safeio.loads(ln, error=ConfigError, what=f"{what}: line {n}")
        ctx = rec.get("context") if isinstance(rec, dict) else None
        phi = rec.get("phi") if isinstance(rec, dict) else None
        if not isinstance(ctx, dict) or not isinstance(ctx.get("options"), list) \
                or not isinstance(phi, list) or len(phi) != len(ctx["options"]) \
                or not all(isinstance(v, int | float) and not isinstance(v, bool)
                           and math.isfinite(v) and 0.0 <= v <= 1.0 for v in phi):
            raise ConfigError(f"{what}: line {n} is not a recorded Phi (context, and one "
                              f"Phi in 0..1 per option)")
        out.append((context_text(ctx), [float(v) for v in phi]))
    return tuple(out)


class PhiFromFile(LLMPhi):
    """The policy's ``phi`` hook, served from a recorded-Phi file (no model).

    Attributes
    ----------
    missing : decisions whose context the file does not hold (they got Phi = 0).
    """

    def __init__(self, table: dict[str, list[float]], task: str = "", graph=None):
        super().__init__(None, task, graph)
        self.table = table
        self.missing = 0

    def __call__(self, ctx: Context, edges: list[Edge]) -> dict[str, float]:
        if len(edges) < 2:
            return {}
        from hecg.llm.phi import context_json

        phi = self.table.get(context_text(context_json(self.key(ctx, edges))))
        if phi is None:
            self.missing += 1
            return {}
        return {e.key: phi[i] for i, e in enumerate(edges)}


__all__ = ["PhiFromFile", "phi_records", "write_phi_file", "read_phi_file", "FORMAT"]
