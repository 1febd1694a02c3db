"""Export recorded sessions: their annotations as a table, a session as MCAP.

``hecg export annotations SESSION... --format jsonl|csv|parquet --out PATH`` writes one row
per (session, step, node) that carries at least one annotation; the columns are
:data:`ANNOTATION_COLUMNS` (documented in the README). ``hecg export mcap SESSION --out
PATH`` writes the session as an MCAP file of JSON messages for Foxglove: the header on
``/hecg/header``, one message per step on ``/hecg/step``, the annotations on
``/hecg/annotation``.

Nothing here writes to a session or an annotation file; the output is written to a
temporary file beside ``--out`` and renamed into place, so a failed export leaves no half
file.

Examples
--------
>>> import tempfile, pathlib
>>> from hecg.records.session import SessionWriter
>>> from hecg.records.annotations import Annotation, append_annotation
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with SessionWriter(d / "s.jsonl", {"task_id": "t1", "variant": "full", "seed": 0}) as w:
...     _ = w.write_step({"index": 0, "event": {"index": 0, "kind": "action", "node": "n0"}})
>>> _ = append_annotation(d / "s.jsonl", Annotation(w.session_id, 0, "n0", "transition_bad"))
>>> rows = annotation_rows([d / "s.jsonl"])
>>> rows[0]["node"], rows[0]["transition"]
('n0', 'bad')
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.exceptions import ConfigError, SessionCorruptError
from hecg.io import safeio
from hecg.io.jsonvalues import float_or_none
from hecg.io.records import check
from hecg.records.annotations import annotations_path, latest_by_step, read_annotations
from hecg.records.session import Session, read_session
from hecg.records.step_records import step_event

FORMATS = ("jsonl", "csv", "parquet")

#: the header fields an export reads, and their kinds (:mod:`hecg.io.records`)
HEADER_FIELDS = {"task_id": "str?", "variant": "str?", "seed": "int?", "created": "str?"}

#: the latest log time MCAP can hold (nanoseconds since 1970, a signed 64-bit number)
MAX_NS = 2**63 - 1

#: the columns of an annotation export, in order
ANNOTATION_COLUMNS = (
    "session_id", "session", "task_id", "variant", "seed", "step", "node", "kind", "action",
    "e", "eps", "eps_max", "emc_type", "emc_source", "emc_severity", "emc_level", "injected",
    "chosen", "chosen_by", "correction", "emc", "right_class", "transition", "comments",
    "n_annotations", "authors", "annotated_at")


def _events(session: Session) -> list[dict[str, Any]]:
    """The event of every step record, its fields checked (``{}`` for a record without one).

    Raises
    ------
    SessionCorruptError
        A step record or header field of the wrong kind, naming the file, line and field.
    """
    h = check(session.header, HEADER_FIELDS, where=f"{session.path}: line 1",
              error=SessionCorruptError, what="header")
    if h.get("seed") is not None and not -(2**63) <= h["seed"] < 2**63:
        raise SessionCorruptError(f"{session.path}: line 1: field 'seed' is out of range")
    out = []
    for k, rec in enumerate(session.steps):
        if isinstance(rec, dict) and "event" not in rec:
            check(rec, {"index": "int"}, where=session.where(k), error=SessionCorruptError)
            out.append({})
        else:
            out.append(step_event(session, k, required=()))
    return out


def _step_event(session: Session, events: list[dict[str, Any]], step: int) -> dict[str, Any]:
    for rec, ev in zip(session.steps, events, strict=True):
        if ev and ev.get("index", rec.get("index")) == step:
            return ev
    return {}


def annotation_rows(sessions: list[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """One row per (session, step, node) with annotations, columns :data:`ANNOTATION_COLUMNS`.

    The row holds the step as logged (EMC class, error against its thresholds, the chosen
    edge) beside the latest EMC verdict, the latest transition verdict and all comments.
    """
    rows = []
    for path in sessions:
        s = read_session(path)
        events = _events(s)
        h = s.header
        anns = read_annotations(path)
        for (step, node), a in sorted(latest_by_step(anns).items()):
            ev = _step_event(s, events, step)
            rep = ev.get("report") or {}
            rows.append({
                "session_id": s.session_id, "session": str(path), "task_id": h.get("task_id"),
                "variant": h.get("variant"), "seed": h.get("seed"), "step": step,
                "node": node, "kind": ev.get("kind"), "action": ev.get("action"),
                "e": float_or_none(ev.get("e")), "eps": float_or_none(ev.get("eps")),
                "eps_max": float_or_none(ev.get("eps_max")), "emc_type": rep.get("type"),
                "emc_source": rep.get("source"), "emc_severity": rep.get("severity"),
                "emc_level": rep.get("level"), "injected": ev.get("injected"),
                "chosen": ev.get("chosen"), "chosen_by": ev.get("chosen_by"),
                "correction": ev.get("correction"), "emc": a["emc"],
                "right_class": a["right_class"], "transition": a["transition"],
                "comments": " | ".join(a["comments"]), "n_annotations": a["n"],
                "authors": ",".join(a["authors"]), "annotated_at": a["last"]})
    return rows


def _check_out(out: str | os.PathLike[str],
               sources: list[str | os.PathLike[str]] = ()) -> Path:
    """``out`` as a path, refusing a folder, a missing folder, or any source it would replace."""
    out = Path(out)
    protected = {Path(s).resolve() for s in sources}
    protected |= {annotations_path(s).resolve() for s in sources}
    if out.resolve() in protected:
        raise ConfigError(f"--out {out} would replace a session or its annotations; "
                          "choose another file")
    return safeio.output_path("--out", out, inputs=sources, error=ConfigError)


check_out = _check_out     # (for the other exports: ``hecg export phi``)


def _write_atomic(out: Path, data: bytes) -> None:
    """Write through a unique temporary file, fsync and rename; never over a session or
    annotation file (:func:`hecg.io.safeio.atomic_write`)."""
    safeio.atomic_write(out, data, error=ConfigError)


def export_annotations(sessions: list[str | os.PathLike[str]], fmt: str,
                       out: str | os.PathLike[str]) -> int:
    """Write the annotation rows of ``sessions`` to ``out``; return the number of rows."""
    if fmt not in FORMATS:
        raise ConfigError(f"unknown export format {fmt!r}; choose from {', '.join(FORMATS)}")
    out = _check_out(out, sessions)
    rows = annotation_rows(sessions)
    if fmt == "jsonl":
        data = "".join(json.dumps(r, sort_keys=False) + "\n" for r in rows).encode()
    elif fmt == "csv":
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=ANNOTATION_COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        data = buf.getvalue().encode()
    else:
        data = _parquet(rows)
    _write_atomic(out, data)
    return len(rows)


def _parquet(rows: list[dict[str, Any]]) -> bytes:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError("--format parquet needs pyarrow (pip install "
                          "'hecg-workbench[export]')") from None
    types = {"seed": pa.int64(), "step": pa.int64(), "n_annotations": pa.int64(),
             "e": pa.float64(), "eps": pa.float64(), "eps_max": pa.float64()}
    schema = pa.schema([(c, types.get(c, pa.string())) for c in ANNOTATION_COLUMNS])
    cols = {c: [r[c] for r in rows] for c in ANNOTATION_COLUMNS}
    table = pa.table(cols, schema=schema)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


# -- MCAP -----------------------------------------------------------------------------------
def _ns(iso: str | None) -> int:
    """Nanoseconds since 1970 of an ISO time (0 when absent, unreadable or out of range)."""
    if not iso:
        return 0
    try:
        t = datetime.fromisoformat(iso)
        if t.tzinfo is None:
            t = t.replace(tzinfo=UTC)
        ns = int(t.timestamp() * 1e9)
    except (ValueError, OverflowError, OSError):
        return 0
    return ns if 0 <= ns <= MAX_NS else 0


def _step_ns(session: Session, k: int, ev: dict[str, Any]) -> int:
    """The wall time of step ``k`` in nanoseconds (at least 1), checked."""
    wall = float_or_none(ev.get("wall_s"))
    if wall is None:
        return 1
    if not math.isfinite(wall) or wall < 0 or wall > MAX_NS / 1e9:
        raise SessionCorruptError(f"{session.where(k)}: field 'event.wall_s' must be a finite "
                                  "number of seconds >= 0")
    return max(1, int(wall * 1e9))


def _schema(title: str) -> bytes:
    return json.dumps({"type": "object", "title": title}).encode()


def export_mcap(session: str | os.PathLike[str], out: str | os.PathLike[str]) -> int:
    """Write a session (and its annotations) as MCAP; return the number of messages.

    Log times: the session's creation time, plus each step's wall time summed up to it.
    """
    try:
        from mcap.writer import CompressionType, Writer
    except ImportError:
        raise ConfigError("export mcap needs mcap (pip install 'hecg-workbench[export]')") \
            from None
    out = _check_out(out, [session])
    s = read_session(session)
    events = _events(s)
    anns = read_annotations(session)
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start(profile="", library="hecg-workbench")
    ids = {}
    for topic, title in (("/hecg/header", "hecg.SessionHeader"), ("/hecg/step", "hecg.StepEvent"),
                         ("/hecg/annotation", "hecg.Annotation")):
        sid = w.register_schema(name=title, encoding="jsonschema", data=_schema(title))
        ids[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
    t0 = _ns(s.header.get("created"))
    n = 0

    def put(topic: str, t: int, msg: dict[str, Any], seq: int) -> None:
        nonlocal n
        w.add_message(ids[topic], log_time=t, publish_time=t, sequence=seq,
                      data=json.dumps(msg, default=str).encode())
        n += 1

    put("/hecg/header", t0, s.header, 0)
    t = t0
    step_time = {}
    for i, (rec, ev) in enumerate(zip(s.steps, events, strict=True)):
        t += _step_ns(s, i, ev)
        if t > MAX_NS:
            raise SessionCorruptError(f"{s.where(i)}: the steps' wall times add up past the "
                                      "latest time MCAP can hold")
        step_time[ev.get("index", i)] = t
        put("/hecg/step", t, {"step": ev.get("index", i), "state_hash": rec.get("state_hash"),
                              **ev}, i)
    for i, a in enumerate(anns):
        put("/hecg/annotation", step_time.get(a.step, t), a.to_json(), i)
    w.finish()
    _write_atomic(out, buf.getvalue())
    return n


__all__ = ["FORMATS", "ANNOTATION_COLUMNS", "annotation_rows", "export_annotations",
           "export_mcap"]
