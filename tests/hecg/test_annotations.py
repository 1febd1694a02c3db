"""Annotations beside a session: append-only, tolerant of a torn line, loud on damage."""

from __future__ import annotations

import pytest

from hecg.exceptions import AnnotationCorruptError, AnnotationError
from hecg.records.annotations import (
    Annotation,
    annotations_path,
    append_annotation,
    latest_by_step,
    read_annotations,
)


def test_append_and_read_never_touch_the_session(tmp_path):
    s = tmp_path / "run.jsonl"
    s.write_text('{"type":"header"}\n')
    before = s.read_bytes()
    append_annotation(s, Annotation("id", 0, "n0", "emc_correct"))
    append_annotation(s, Annotation("id", 1, "n1", "transition_bad", comment="too costly"))
    assert s.read_bytes() == before
    anns = read_annotations(s)
    assert [(a.step, a.label, a.comment) for a in anns] == [
        (0, "emc_correct", ""), (1, "transition_bad", "too costly")]
    assert annotations_path(s).read_text().count("\n") == 2


@pytest.mark.parametrize("kw", [dict(label="nice"), dict(label="emc_wrong"),
                                dict(label="emc_wrong", right_class="Nope"),
                                dict(label="comment"), dict(label="emc_correct",
                                                            right_class="Timeout")])
def test_bad_annotations_are_refused(kw):
    with pytest.raises(AnnotationError):
        Annotation("id", 0, "n0", **kw)


def test_torn_last_line_is_dropped_and_blocks_appending(tmp_path):
    s = tmp_path / "run.jsonl"
    append_annotation(s, Annotation("id", 0, "n0", "emc_correct"))
    p = annotations_path(s)
    with p.open("ab") as f:
        f.write(b'{"format":"hecg-annot')
    before = p.read_bytes()
    assert len(read_annotations(s)) == 1
    with pytest.raises(AnnotationCorruptError, match="line 2 is incomplete"):
        append_annotation(s, Annotation("id", 1, "n1", "emc_correct"))
    assert p.read_bytes() == before


def test_damage_in_the_middle_names_the_line(tmp_path):
    s = tmp_path / "run.jsonl"
    append_annotation(s, Annotation("id", 0, "n0", "emc_correct"))
    p = annotations_path(s)
    p.write_bytes(b"garbage\n" + p.read_bytes())
    before = p.read_bytes()
    with pytest.raises(AnnotationCorruptError, match=r"run.annotations.jsonl: line 1: invalid"):
        read_annotations(s)
    with pytest.raises(AnnotationCorruptError):
        append_annotation(s, Annotation("id", 1, "n1", "emc_correct"))
    assert p.read_bytes() == before


def test_latest_verdict_wins():
    a = [Annotation("s", 2, "n2", "transition_good"), Annotation("s", 2, "n2", "transition_bad"),
         Annotation("s", 2, "n2", "emc_correct", comment="ok")]
    row = latest_by_step(a)[(2, "n2")]
    assert (row["transition"], row["emc"], row["n"], row["comments"]) == ("bad", "correct", 3,
                                                                         ["ok"])
