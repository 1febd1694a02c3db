"""Annotations of a recorded session: a person's verdict on a step.

The taxonomy is small on purpose:

* ``emc_correct`` - the error matrix classified the step right;
* ``emc_wrong`` - it did not; ``right_class`` names the error type it should have given;
* ``transition_good`` / ``transition_bad`` - the edge the policy (or a human) chose;
* ``comment`` - free text only.

Any label may carry a free ``comment``. Annotations live beside the session, in
``<session stem>.annotations.jsonl``, one JSON object per line, appended, flushed and
fsynced; the session file itself is never opened for writing. A later annotation of the same
step and kind supersedes an earlier one for exports, but nothing is ever rewritten.

Examples
--------
>>> import tempfile, pathlib
>>> session = pathlib.Path(tempfile.mkdtemp()) / "run.jsonl"
>>> path = annotations_path(session)
>>> path.name
'run.annotations.jsonl'
>>> _ = append_annotation(session, Annotation("s1", 3, "n3", "emc_wrong",
...                                           right_class="Timeout", comment="no reply"))
>>> [a.label for a in read_annotations(session)]
['emc_wrong']
"""

from __future__ import annotations

import errno
import json
import os
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hecg.error_types import ErrorType
from hecg.exceptions import AnnotationCorruptError, AnnotationError
from hecg.io import safeio
from hecg.io.records import describe, is_kind, short, type_name
from hecg.records.author import default_author

LABELS = ("emc_correct", "emc_wrong", "transition_good", "transition_bad", "comment")
EMC_LABELS = ("emc_correct", "emc_wrong")
TRANSITION_LABELS = ("transition_good", "transition_bad")
FORMAT = "hecg-annotation"
VERSION = 1
SUFFIX = ".annotations.jsonl"

#: the fields of an annotation and their kinds (:mod:`hecg.io.records`)
FIELDS = {"session_id": "str", "step": "int", "node": "str", "label": "str",
          "right_class": "str?", "comment": "str", "author": "str", "created": "str"}


def annotations_path(session_path: str | os.PathLike[str]) -> Path:
    """The annotation file of a session: ``<dir>/<stem>.annotations.jsonl``."""
    p = Path(session_path)
    stem = p.name[:-len(".jsonl")] if p.name.endswith(".jsonl") else p.name
    return p.with_name(stem + SUFFIX)


@dataclass
class Annotation:
    """A verdict on one step (``step`` = the StepEvent index) of a session."""

    session_id: str
    step: int
    node: str
    label: str
    right_class: str | None = None
    comment: str = ""
    author: str = field(default_factory=default_author)   # remembered, $USER or anonymous
    created: str = field(default_factory=lambda: datetime.now(UTC).isoformat(
        timespec="milliseconds"))

    def __post_init__(self):
        for name, kind in FIELDS.items():
            value = getattr(self, name)
            if not is_kind(value, kind):
                raise AnnotationError(f"annotation field {name!r} must be {describe(kind)}, "
                                      f"not {type_name(value)}")
        if self.label not in LABELS:
            raise AnnotationError(f"unknown annotation label {short(self.label)!r}; choose "
                                  f"from {', '.join(LABELS)}")
        if self.step < 0:
            raise AnnotationError(f"annotation step must be a step index >= 0, got "
                                  f"{short(str(self.step))}")
        if self.label == "emc_wrong":
            known = [t.value for t in ErrorType]
            if self.right_class not in known:
                got = short(self.right_class) if self.right_class is not None else None
                raise AnnotationError(f"'emc_wrong' needs the right EMC class, one of "
                                      f"{', '.join(known)}; got {got!r}")
        elif self.right_class is not None:
            raise AnnotationError(f"only 'emc_wrong' takes a right class, not {self.label!r}")
        if self.label == "comment" and not self.comment.strip():
            raise AnnotationError("a 'comment' annotation needs a comment")

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, **asdict(self)}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Annotation:
        """An annotation from its JSON; a missing field or one of the wrong kind is an
        :class:`~hecg.exceptions.AnnotationError` naming it."""
        if not isinstance(d, dict):
            raise AnnotationError(f"an annotation must be a JSON object, not {type_name(d)}")
        missing = [k for k in ("session_id", "step", "node", "label") if k not in d]
        if missing:
            raise AnnotationError(f"annotation has no field {missing[0]!r}")
        keys = cls.__dataclass_fields__
        return cls(**{k: v for k, v in d.items() if k in keys})

    def line(self) -> bytes:
        """The annotation as one line of its file: ASCII, every other character escaped
        (so any text, a lone surrogate included, is recorded and reads back the same)."""
        text = json.dumps(self.to_json(), sort_keys=True, separators=(",", ":"))
        return text.encode("ascii") + b"\n"


def append_annotation(session_path: str | os.PathLike[str], annotation: Annotation) -> Path:
    """Append one annotation beside ``session_path``; return the annotation file's path.

    The existing annotations are read first, so a damaged file is reported
    (:class:`~hecg.exceptions.AnnotationCorruptError`) and never appended to; a file whose
    last line is incomplete (a write was interrupted) is reported too rather than glued to.
    """
    path = annotations_path(session_path)
    if path.exists():
        anns, torn = _read(path)
        if torn:
            raise AnnotationCorruptError(
                f"{path}: line {len(anns) + 1} is incomplete (an interrupted write); "
                f"remove that line to add annotations")
    line = annotation.line()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    except OSError as exc:
        raise AnnotationError(f"cannot write {path}: {_strerror(exc)}") from None
    try:
        size = os.fstat(fd).st_size
        try:
            view = memoryview(line)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError as exc:
            try:   # cut a part-written line off again: the file stays as it was
                os.ftruncate(fd, size)
            except OSError:
                pass
            raise AnnotationError(f"cannot write {path}: {_strerror(exc)}") from None
    finally:
        os.close(fd)
    return path


def _strerror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device"
    return exc.strerror or str(exc)


def read_annotations(session_path: str | os.PathLike[str]) -> list[Annotation]:
    """Every annotation of a session, in the order written (none when there is no file).

    A torn last line is dropped; damage anywhere else raises
    :class:`~hecg.exceptions.AnnotationCorruptError` naming the file and line.
    """
    path = annotations_path(session_path)
    if not path.exists():
        return []
    return _read(path)[0]


def read_annotation_file(path: str | os.PathLike[str]) -> list[Annotation]:
    """Read an annotation file given by its own path."""
    return _read(Path(path))[0]


def _read(path: Path) -> tuple[list[Annotation], bool]:
    data = safeio.read_bytes(path, kind="annotations", error=AnnotationError)
    lines = data.split(b"\n")
    torn = lines.pop() != b""   # no newline at the end: a write was interrupted there
    out = []
    for n, raw in enumerate(lines, start=1):
        where = f"{path}: line {n}"
        if not raw.strip():
            raise AnnotationCorruptError(f"{where}: empty line")
        d = safeio.loads(raw, error=AnnotationCorruptError, what=where)
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise AnnotationCorruptError(f"{where}: not a hecg annotation")
        version = d.get("version")
        if not isinstance(version, int) or isinstance(version, bool) or version > VERSION:
            shown = version if is_kind(version, "int") and abs(version) < 10**6 \
                else type_name(version)
            raise AnnotationCorruptError(
                f"{where}: annotation version {shown} is not readable by this hecg "
                f"(reads up to {VERSION})")
        try:
            out.append(Annotation.from_json(d))
        except (TypeError, AnnotationError) as exc:
            raise AnnotationCorruptError(f"{where}: {short(str(exc), 200)}") from None
    return out, torn


def latest_by_step(annotations: list[Annotation]) -> dict[tuple[int, str], dict[str, Any]]:
    """Per ``(step, node)``: the latest EMC verdict, the latest transition verdict and every
    comment, in order.

    >>> a = [Annotation("s", 1, "n1", "emc_correct"), Annotation("s", 1, "n1", "emc_wrong",
    ...      right_class="Timeout"), Annotation("s", 1, "n1", "comment", comment="late")]
    >>> latest_by_step(a)[(1, "n1")]["emc"], latest_by_step(a)[(1, "n1")]["comments"]
    ('wrong', ['late'])
    """
    out: dict[tuple[int, str], dict[str, Any]] = {}
    for a in annotations:
        row = out.setdefault((a.step, a.node), {"emc": None, "right_class": None,
                                                "transition": None, "comments": [], "n": 0,
                                                "authors": [], "last": None})
        row["n"] += 1
        row["last"] = a.created
        if a.author and a.author not in row["authors"]:
            row["authors"].append(a.author)
        if a.label in EMC_LABELS:
            row["emc"] = a.label.removeprefix("emc_")
            row["right_class"] = a.right_class
        elif a.label in TRANSITION_LABELS:
            row["transition"] = a.label.removeprefix("transition_")
        if a.comment:
            row["comments"].append(a.comment)
    return out


__all__ = ["Annotation", "LABELS", "annotations_path", "append_annotation",
           "read_annotations", "read_annotation_file", "latest_by_step"]
