"""The likelihood table corrected from ``emc_wrong`` / ``emc_correct`` annotations, on real
sessions of the realistic world annotated by the scripted annotator that knows the faults."""

from __future__ import annotations

from pathlib import Path

import pytest

from hecg.core.emc import ErrorMatrix, read_likelihoods
from hecg.core.events import StepEvent
from hecg.core.params import PolicyParams
from hecg.episodes.episode import EpisodeConfig, run_episode
from hecg.exceptions import ConfigError
from hecg.learning.annotator import AUTHOR, annotate_truth
from hecg.learning.emc_learn import learn_emc
from hecg.records.annotations import (
    Annotation,
    annotations_path,
    append_annotation,
    read_annotations,
)
from hecg.records.session import read_session

TRAIN = ("3_1", "6_1", "7_1", "11_1", "12_2", "15_2")
HELD = ("16_2", "21_2", "27_2", "31_1")


def record(folder: Path, tasks, seeds) -> list[Path]:
    return [Path(run_episode(EpisodeConfig(t, "full", s, world="realistic"),
                             session_dir=folder).session) for t in tasks for s in seeds]


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("emc")
    train = record(root / "train", TRAIN, (1, 2, 3))
    held = record(root / "held", HELD, (1, 2, 3))
    written = sum(annotate_truth(p) for p in train)
    return root, train, held, written


def failed_steps(path: Path) -> list[StepEvent]:
    return [ev for ev in (StepEvent.from_json(r["event"]) for r in read_session(path).steps)
            if ev.failed]


def test_annotator_writes_truth_verdicts(sessions):
    _, train, _, written = sessions
    assert written > 0
    notes = [a for p in train for a in read_annotations(p)]
    assert len(notes) == written
    assert {a.author for a in notes} == {AUTHOR}
    assert {a.label for a in notes} <= {"emc_wrong", "emc_correct"}
    assert any(a.label == "emc_wrong" and a.right_class for a in notes)


def test_annotator_share_is_seeded(tmp_path):
    paths = record(tmp_path, ("3_1", "6_1", "7_1", "11_1"), (1, 2))
    assert sum(annotate_truth(p, share=0.0) for p in paths) == 0
    assert not any(annotations_path(p).exists() for p in paths)
    with pytest.raises(ConfigError, match="share"):
        annotate_truth(paths[0], share=1.5)


def test_report_and_table(sessions):
    root, train, held, _ = sessions
    out = root / "corrected.tsv"
    report = learn_emc(train, held, out)
    for key in ("cases", "train", "heldout", "table_size", "accuracy_before",
                "accuracy_after", "heldout_steps", "patterns_changed", "base"):
        assert key in report
    assert report["train"] == len(train) and report["heldout"] == len(held)
    assert report["base"] == "realistic" and report["cases"] > 0
    assert report["heldout_steps"] > 0
    assert 0.0 <= report["accuracy_before"] <= 1.0 and 0.0 <= report["accuracy_after"] <= 1.0
    text = out.read_text()
    assert text.startswith("# Likelihood table corrected from")
    assert len(read_likelihoods(out)) == report["table_size"]


def test_corrected_table_changes_the_class_it_should(tmp_path):
    paths = record(tmp_path / "s", TRAIN, (1, 2, 3))
    path, step = next((p, ev) for p in paths for ev in failed_steps(p)
                      if ev.report.failures_at_node == 0 and ev.report.type != "Timeout")
    sid = read_session(path).session_id
    append_annotation(path, Annotation(sid, step.index, step.node, "emc_wrong",
                                       right_class="Timeout"))
    out = tmp_path / "fixed.tsv"
    report = learn_emc([path], [], out, prior_strength=0.5)
    assert report["cases"] == 1 and report["accuracy_before"] is None
    feats = dict(step.report.features)
    old = ErrorMatrix.for_params(PolicyParams(), likelihoods="realistic")
    new = ErrorMatrix.for_params(PolicyParams(likelihoods=str(out)))
    assert old.classify_features(feats, step.e, 0).type == step.report.type
    assert new.classify_features(feats, step.e, 0).type == "Timeout"
    assert new.classify_features(feats, step.e, 0).handler == "wait_retry"


def test_no_annotations_is_one_line(tmp_path):
    paths = record(tmp_path, ("3_1",), (1,))
    with pytest.raises(ConfigError, match="no emc_wrong or emc_correct") as err:
        learn_emc(paths, [], tmp_path / "t.tsv")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("damage", ["session", "annotations"])
def test_damaged_input_is_one_line(sessions, tmp_path, damage):
    _, train, _, _ = sessions
    src = train[0]
    bad = tmp_path / src.name
    bad.write_bytes(src.read_bytes())
    if damage == "session":
        bad.write_bytes(b'{"type": "header"\n{broken\n' + src.read_bytes())
    else:
        annotations_path(bad).write_text('{"no": "annotation"}\n' + "x" * 20 + "\n")
    with pytest.raises(ConfigError) as err:
        learn_emc([bad], [], tmp_path / "t.tsv")
    assert "\n" not in str(err.value)
    assert not (tmp_path / "t.tsv").exists()
