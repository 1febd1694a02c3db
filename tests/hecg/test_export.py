"""`hecg export annotations|mcap` on a real recorded session."""

from __future__ import annotations

import csv
import json

import pytest

from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.records.annotations import Annotation, append_annotation
from hecg.records.export import ANNOTATION_COLUMNS, export_annotations, export_mcap
from hecg.records.session import read_session
from tests.hecg.cli_helpers import hecg, one_error_line


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("sessions")
    res = run_episode(EpisodeConfig("27_2", seed=1, fault_rate=0.3), session_dir=d)
    s = read_session(res.session)
    failed = next(r["event"] for r in s.steps if r["event"]["kind"] == "action"
                  and r["event"]["report"]["type"] != "None")
    append_annotation(res.session, Annotation(s.session_id, failed["index"], failed["node"],
                                              "emc_wrong", right_class="Timeout"))
    append_annotation(res.session, Annotation(s.session_id, failed["index"], failed["node"],
                                              "transition_good", comment="fine"))
    append_annotation(res.session, Annotation(s.session_id, 0, s.steps[0]["event"]["node"],
                                              "emc_correct"))
    return res.session, failed


@pytest.mark.parametrize("fmt", ["jsonl", "csv", "parquet"])
def test_annotation_export_formats(session, tmp_path, fmt):
    path, failed = session
    before = open(path, "rb").read()
    out = tmp_path / f"a.{fmt}"
    assert export_annotations([path], fmt, out) == 2
    if fmt == "jsonl":
        rows = [json.loads(x) for x in out.read_text().splitlines()]
    elif fmt == "csv":
        rows = list(csv.DictReader(out.open()))
    else:
        import pyarrow.parquet as pq

        rows = pq.read_table(out).to_pylist()
    assert list(rows[0]) == list(ANNOTATION_COLUMNS)
    row = next(r for r in rows if int(r["step"]) == failed["index"])
    assert (row["emc"], row["right_class"], row["transition"], row["comments"]) == (
        "wrong", "Timeout", "good", "fine")
    assert row["emc_type"] == failed["report"]["type"]
    assert open(path, "rb").read() == before


def test_mcap_export_reads_back(session, tmp_path):
    from mcap.reader import make_reader

    path, _ = session
    out = tmp_path / "s.mcap"
    n = export_mcap(path, out)
    s = read_session(path)
    with out.open("rb") as f:
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in make_reader(f).iter_messages()]
    assert n == len(msgs) == 1 + len(s.steps) + 3
    steps = [m for t, m in msgs if t == "/hecg/step"]
    assert [m["step"] for m in steps] == list(range(len(s.steps)))
    assert sum(t == "/hecg/annotation" for t, _ in msgs) == 3


def test_cli_export_and_its_errors(session, tmp_path):
    path, _ = session
    p = hecg("export", "annotations", path, "--format", "csv", "--out", tmp_path / "x.csv",
             cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "x.csv").read_text().startswith("session_id,")
    (tmp_path / "w").mkdir()     # a missing folder outside the working folder is refused
    p = hecg("export", "mcap", path, "--out", tmp_path / "no" / "x.mcap", cwd=tmp_path / "w")
    assert p.returncode != 0 and "does not exist" in one_error_line(p)
    assert not (tmp_path / "no").exists()
    bad = tmp_path / "bad.jsonl"
    bad.write_text("nonsense\n{}\n")
    p = hecg("export", "annotations", bad, "--out", tmp_path / "y.jsonl", cwd=tmp_path)
    assert p.returncode != 0 and "bad.jsonl" in one_error_line(p)
    assert not (tmp_path / "y.jsonl").exists()


def test_export_never_replaces_the_session_or_its_annotations(session, tmp_path):
    from hecg.records.annotations import annotations_path

    path, _ = session
    ann = annotations_path(path)
    before = (path.read_bytes() if hasattr(path, "read_bytes") else open(path, "rb").read(),
              ann.read_bytes())
    for args in (("annotations", path, "--format", "jsonl", "--out", path),
                 ("annotations", path, "--format", "csv", "--out", ann),
                 ("mcap", path, "--out", path)):
        p = hecg("export", *args, cwd=tmp_path)
        assert p.returncode != 0 and "would replace" in one_error_line(p)
    assert (open(path, "rb").read(), ann.read_bytes()) == before
