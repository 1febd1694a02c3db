"""`hecg.records.results.to_dataframe` and `hecg export results`: a results file and a bench --json
file of the same small sweep, one row per episode."""

from __future__ import annotations

import json
import sys

import pandas as pd
import pytest

from hecg.exceptions import ConfigError
from hecg.records.results import read_results, to_dataframe
from hecg.research.bench import bench
from tests.hecg.cli_helpers import hecg, one_error_line

CONFIG = ["task_id", "variant", "seed", "fault_rate", "threshold_scale", "key",
          "config_digest"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    results = d / "sweep.jsonl"
    out = bench(["27_2", "11_1"], ["flat", "full"], seeds=[1, 2], fault_rates=[0.3],
                threshold_scales=[1.0, 2.0], results=results)
    as_json = d / "bench.json"
    as_json.write_text(json.dumps(out, indent=1, default=str))
    return results, as_json


def test_one_row_per_episode_with_its_configuration(sweep):
    results, _ = sweep
    rows = read_results(results).rows
    df = to_dataframe(results)
    assert len(df) == len(rows) == 16
    assert set(CONFIG) <= set(df.columns)
    assert df[["task_id", "variant", "seed", "fault_rate", "threshold_scale"]]\
        .drop_duplicates().shape[0] == 16
    for _, r in df.iterrows():
        row = rows[r["key"]]
        assert (r["task_id"], r["variant"], r["seed"], r["fault_rate"]) == (
            row["task_id"], row["variant"], row["seed"], row["fault_rate"])
        assert r["threshold_scale"] == row["threshold_scale"]
        assert r["success"] == row["goal"]["success"] and r["steps"] == row["steps"]
        for lvl in ("L1", "L2", "L3", "L4"):
            assert r[f"corrections_{lvl}"] == row["corrections"][lvl]
        for t, n in row["errors_by_type"].items():
            assert r[f"errors_{t}"] == n
        assert r["config_digest"] == row["key"].rsplit("/", 1)[1]
    assert df["seed"].dtype == "int64" and df["fault_rate"].dtype == "float64"


def test_a_bench_json_file_gives_the_same_rows(sweep):
    results, as_json = sweep
    a = to_dataframe(results).set_index("key").sort_index()
    b = to_dataframe(as_json).set_index("key").sort_index()
    assert list(a.index) == list(b.index)
    same = [c for c in a.columns if c in b.columns and not c.endswith("_s")
            and c not in ("session", "sessions", "experience")]
    pd.testing.assert_frame_equal(a[same], b[same], check_dtype=False)
    assert {"plans", "retrieval", "hardware_rate"} <= set(b.columns)
    assert (b["plans"] == "gold").all()


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_results(sweep, tmp_path, fmt):
    results, _ = sweep
    out = tmp_path / f"r.{fmt}"
    p = hecg("export", "results", results, "--format", fmt, "--out", out, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "16 episodes" in p.stdout
    back = pd.read_csv(out) if fmt == "csv" else pd.read_parquet(out)
    want = to_dataframe(results)
    assert list(back.columns) == list(want.columns) and len(back) == 16
    assert sorted(back["key"]) == sorted(want["key"])
    assert back["corrections_L1"].sum() == want["corrections_L1"].sum()


def test_bad_inputs_are_one_line(sweep, tmp_path):
    results, _ = sweep
    junk = tmp_path / "junk.json"
    junk.write_text('{"episodes": [{"key": 3}]}')
    session = tmp_path / "x.jsonl"
    session.write_text('{"type": "header", "format": "hecg-session"}\n')
    for args in (("export", "results", tmp_path / "missing.jsonl", "--out", tmp_path / "a.csv"),
                 ("export", "results", junk, "--out", tmp_path / "a.csv"),
                 ("export", "results", session, "--out", tmp_path / "a.csv"),
                 ("export", "results", results, "--out", results),
                 ("export", "results", results, "--out", tmp_path / "no" / "a.csv"),
                 ("export", "results", results, "--format", "xls", "--out", tmp_path / "a")):
        # (from another folder: a missing folder outside the working folder is refused)
        (tmp_path / "w").mkdir(exist_ok=True)
        p = hecg(*args, cwd=tmp_path / "w")
        assert p.returncode == 2, args
        one_error_line(p)
    assert not (tmp_path / "a.csv").exists()


def test_without_pandas_one_line(sweep, monkeypatch):
    results, _ = sweep
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ConfigError, match="needs pandas") as exc:
        to_dataframe(results)
    assert "\n" not in str(exc.value)


def test_realistic_rows_keep_their_world_end_reason_and_robot_time(tmp_path):
    from hecg.envs.world import resolve_world

    results = tmp_path / "real.jsonl"
    bench(["27_2"], ["full"], seeds=[1], fault_rates=[0.3], results=results,
          world=resolve_world("realistic"))
    (row,) = read_results(results).rows.values()
    assert row["world"] == "realistic" and row["end_reason"] and row["robot_time"] > 0
    df = to_dataframe(results)
    assert df.loc[0, "world"] == "realistic"
    assert df.loc[0, "end_reason"] == row["end_reason"]
    assert df.loc[0, "robot_time"] == pytest.approx(row["robot_time"])
    out = tmp_path / "r.csv"
    p = hecg("export", "results", results, "--format", "csv", "--out", out, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    back = pd.read_csv(out)
    assert {"world", "end_reason", "robot_time"} <= set(back.columns)
    assert back.loc[0, "end_reason"] == row["end_reason"]
