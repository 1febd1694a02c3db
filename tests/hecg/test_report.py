"""Paper-shaped tables and figures of a real (small) bench, against hand-computed numbers."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rich.console import Console

from hecg.research.bench import bench
from hecg.research.report import (
    ALL_TASKS,
    correction_ablation,
    original_performance,
    paper_tables,
    policy_ablation,
    print_reports,
    regime_names,
    rich_table,
    task_success,
    threshold_sensitivity,
    transition_distribution,
)

REPO = Path(__file__).resolve().parents[2]
TASKS = ["27_2", "11_1"]
NAMES = {"27_2": "Wash clothes", "11_1": "Turn on light"}
VARIANTS = ["flat", "no_transition", "full"]
RATES = [0.05, 0.2, 0.4]
SCALES = [0.5, 1.0]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> dict:
    return bench(TASKS, VARIANTS, seeds=[1, 2], fault_rates=RATES, threshold_scales=SCALES,
                 session_dir=None)


@pytest.fixture(scope="module")
def episodes(result) -> list[dict]:
    return result["episodes"]


# -- hand computations, straight from the episode dicts ------------------------------------
def mean(xs) -> float:
    xs = list(xs)
    return sum(xs) / len(xs)


def lcs(a: list[str], b: list[str]) -> int:
    table = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            table[i + 1][j + 1] = table[i][j] + 1 if x == y else max(table[i][j + 1],
                                                                     table[i + 1][j])
    return table[-1][-1]


def select(eps, variant=None, task=None, scale=None, rate=None) -> list[dict]:
    return [e for e in eps
            if (variant is None or e["variant"] == variant)
            and (task is None or e["task_id"] == task)
            and (scale is None or e["threshold_scale"] == scale)
            and (rate is None or e["fault_rate"] == rate)]


def action_accuracy(e) -> float:
    if not e["executed"]:
        return 1.0 if not e["gold"] else 0.0
    return lcs(e["executed"], e["gold"]) / len(e["executed"])


def corrected_only(e) -> bool:
    c = e["corrections"]
    return (c["L1"] + c["L2"] > 0 and c["L3"] == 0 and c["L4"] == 0 and e["replans"] == 0
            and e["escalations"] == 0)


def close(a, b) -> bool:
    return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12)


def row_of(report, **keys) -> dict:
    found = [r for r in report.rows if all(r.get(k) == v for k, v in keys.items())]
    assert len(found) == 1, (keys, report.rows)
    return found[0]


# -- the tables -----------------------------------------------------------------------------
def test_bench_shape(result, episodes):
    assert len(episodes) == len(TASKS) * len(VARIANTS) * 2 * len(RATES) * len(SCALES)
    assert {e["threshold_scale"] for e in episodes} == set(SCALES)
    assert all(e["plan_source"] == "gold" for e in episodes)


def test_original_performance(episodes):
    rep = original_performance(episodes)
    assert not rep.skipped
    assert [r["task"] for r in rep.rows] == ["Wash clothes", "Turn on light", ALL_TASKS]
    for task, name in NAMES.items():
        flat = select(episodes, "flat", task, scale=1.0)
        assert len(flat) == 2 * len(RATES)
        row = row_of(rep, task=name, model="gold")
        assert row["episodes"] == len(flat) and row["tasks"] == 1
        assert close(row["success_rate"], mean(e["goal"]["success"] for e in flat))
        assert close(row["action_accuracy"], mean(action_accuracy(e) for e in flat))
        assert close(row["steps"], mean(e["steps"] for e in flat))
    flat = select(episodes, "flat", scale=1.0)
    total = row_of(rep, task=ALL_TASKS)
    assert total["episodes"] == len(flat) and total["tasks"] == 2
    assert close(total["success_rate"], mean(e["goal"]["success"] for e in flat))
    assert close(total["steps"], mean(e["steps"] for e in flat))


def test_task_success(episodes):
    rep = task_success(episodes)
    for task, name in [*NAMES.items(), (None, ALL_TASKS)]:
        full = select(episodes, "full", task, scale=1.0)
        failed = [e for e in full if e["failures"] > 0]
        recovered = [e for e in failed if e["goal"]["success"]]
        row = row_of(rep, task=name)
        assert row["episodes"] == len(full) and row["failed"] == len(failed)
        assert close(row["tsr"], mean(e["goal"]["ratio"] for e in full))
        assert close(row["tsr_r"], mean(e["goal"]["ratio"] for e in failed) if failed else 0.0)
        assert close(row["tsr_c"], (sum(map(corrected_only, recovered)) / len(recovered))
                     if recovered else 0.0)
        assert close(row["er"], mean(e["unrecoverable"] for e in full))


def test_correction_ablation(episodes):
    rep = correction_ablation(episodes)
    assert [r["variant"] for r in rep.rows] == VARIANTS
    for v in VARIANTS:
        eps = select(episodes, v, scale=1.0)
        row = row_of(rep, variant=v)
        assert row["episodes"] == len(eps)
        for lvl in ("L1", "L2", "L3", "L4"):
            assert close(row[lvl], mean(e["corrections"][lvl] for e in eps))
        assert close(row["tsr"], mean(e["goal"]["ratio"] for e in eps))
    assert row_of(rep, variant="flat")["L1"] == 0.0
    assert rep.rows[2]["L1"] + rep.rows[2]["L2"] > 0


def test_policy_ablation_needs_two_variants(episodes):
    rep = policy_ablation(episodes)
    assert rep.skipped and rep.rows == []
    assert "(1 ran)" in rep.note


def test_policy_ablation_rows():
    ok = {"ratio": 1.0, "success": True}
    half = {"ratio": 0.5, "success": False}

    def ep(task, variant, goal, rec, executed):
        return {"task_id": task, "variant": variant, "seed": 0, "fault_rate": 0.1,
                "goal": goal, "state": "DONE", "recovery_steps": rec,
                "executed": ["a"] * executed, "gold": ["a"] * 2, "threshold_scale": 1.0}

    eps = [ep("27_2", "full", ok, 1, 2), ep("11_1", "full", half, 3, 4),
           ep("27_2", "no_risk", half, 2, 4), ep("11_1", "no_risk", half, 4, 4),
           ep("11_1", "flat", half, 0, 1)]
    rep = policy_ablation(eps)
    assert [(r["variant"], r["episodes"]) for r in rep.rows] == [("full", 2), ("no_risk", 2)]
    assert rep.rows[0]["tsr"] == 0.75 and rep.rows[0]["recovery_steps"] == 2.0
    assert rep.rows[0]["efficiency"] == 0.75 and rep.rows[1]["efficiency"] == 0.5
    by_task = policy_ablation(eps, by_task=True)
    assert [(r["task"], r["variant"]) for r in by_task.rows] == [
        ("Wash clothes", "full"), ("Wash clothes", "no_risk"),
        ("Turn on light", "full"), ("Turn on light", "no_risk")]
    assert row_of(by_task, task="Turn on light", variant="no_risk")["recovery_steps"] == 4.0


def test_transition_distribution(episodes):
    rep = transition_distribution(episodes)
    assert [r["regime"] for r in rep.rows] == ["low"] * 3 + ["moderate"] * 3 + ["high"] * 3
    for rate in RATES:
        for v in VARIANTS:
            eps = select(episodes, v, scale=1.0, rate=rate)
            counts = {k: sum(e["transitions"].get(k, 0) for e in eps)
                      for k in ("main", "opt", "corr", "fb")}
            total = sum(counts.values())
            row = row_of(rep, fault_rate=rate, variant=v)
            assert row["decisions"] == total > 0
            for k, n in counts.items():
                assert close(row[k], 100.0 * n / total)
            assert close(sum(row[k] for k in counts), 100.0)
    assert all(row_of(rep, fault_rate=r, variant="flat")["main"] == 100.0 for r in RATES)


def test_transition_distribution_regime_names(episodes):
    two = [e for e in episodes if e["fault_rate"] != 0.2]
    rep = transition_distribution(two)
    assert {r["regime"] for r in rep.rows} == {"fault rate 0.05", "fault rate 0.4"}
    assert regime_names([0.4, 0.05, 0.2]) == {0.05: "low", 0.2: "moderate", 0.4: "high"}
    one = [e for e in episodes if e["fault_rate"] == 0.2]
    assert transition_distribution(one).skipped


def test_threshold_sensitivity(episodes):
    rep = threshold_sensitivity(episodes)
    assert [r["variant"] for r in rep.rows] == VARIANTS
    for v in VARIANTS:
        row = row_of(rep, variant=v)
        assert row["scales"] == SCALES
        for s in SCALES:
            eps = select(episodes, v, scale=s)
            assert len(eps) == len(TASKS) * 2 * len(RATES)
            assert close(row[f"tsr@{s:g}"], mean(e["goal"]["ratio"] for e in eps))
    nominal = [e for e in episodes if e["threshold_scale"] == 1.0]
    assert threshold_sensitivity(nominal).skipped


def test_nominal_scale_only_when_run(episodes):
    """Without threshold scale 1 in the bench, the tables read every episode."""
    half = [e for e in episodes if e["threshold_scale"] == 0.5]
    rep = task_success(half)
    assert row_of(rep, task=ALL_TASKS)["episodes"] == len(select(half, "full"))
    assert "every threshold scale" in rep.caption


def render(reports) -> str:
    console = Console(record=True, width=200, color_system=None)
    print_reports(reports, console)
    return console.export_text()


def test_printed_tables(episodes):
    text = render(paper_tables(episodes))
    table2 = original_performance(episodes)
    total = row_of(table2, task=ALL_TASKS)
    assert f"{total['success_rate']:.3f}" in text and f"{total['steps']:.2f}" in text
    row = row_of(transition_distribution(episodes), fault_rate=0.4, variant="full")
    assert f"{row['corr']:.1f}" in text
    skipped = [ln for ln in text.splitlines() if "skipped" in ln]
    assert len(skipped) == 1 and "Policy component ablation" in skipped[0]
    assert "paper Table 2" in text and "paper Table 6" in text and "TSR @ 0.5" in text
    # only one fault rate and one scale: two more one-line notes, nothing printed empty
    few = [e for e in episodes if e["fault_rate"] == 0.2 and e["threshold_scale"] == 1.0]
    text = render(paper_tables(few))
    assert len([ln for ln in text.splitlines() if "skipped" in ln]) == 3
    assert "fallback (%)" not in text and "TSR @" not in text


def test_rich_table_rows(episodes):
    table = rich_table(correction_ablation(episodes))
    assert table.row_count == 3
    assert [c.header for c in table.columns][:3] == ["variant", "episodes", "L1 / episode"]


# -- the figures ----------------------------------------------------------------------------
SIZES = {"threshold_sensitivity.png": (1200, 750), "transition_distribution.png": (1800, 825),
         "emc_confusion.png": (1350, 1125), "belief_reliability.png": (1200, 900)}


def check_png(path: Path, size: tuple[int, int]) -> None:
    import numpy as np
    from matplotlib import image
    from PIL import Image

    assert path.read_bytes()[:8] == PNG_MAGIC
    with Image.open(path) as im:
        assert im.size == size
        colours = len(set(im.convert("RGB").getdata()))
    pixels = image.imread(path)
    assert pixels.shape[:2] == (size[1], size[0])
    assert float(np.std(pixels[..., :3])) > 0.05, f"{path.name} looks blank"
    assert colours > 20, f"{path.name} has only {colours} colours"


def test_write_plots(result, tmp_path):
    pytest.importorskip("matplotlib")
    from hecg.research.plots import write_plots

    notes: list[str] = []
    written = write_plots(result, tmp_path / "img" / "sub", on_skip=notes.append)
    assert [p.name for p in written] == list(SIZES)
    assert notes == []
    for p in written:
        check_png(p, SIZES[p.name])


def test_write_plots_skips_what_has_no_data(episodes, tmp_path):
    pytest.importorskip("matplotlib")
    from hecg.research.plots import write_plots

    notes: list[str] = []
    one_scale = [e for e in episodes if e["threshold_scale"] == 1.0]
    written = write_plots({"episodes": one_scale}, tmp_path, on_skip=notes.append)
    assert [p.name for p in written] == ["transition_distribution.png", "emc_confusion.png",
                                         "belief_reliability.png"]
    assert len(notes) == 1 and notes[0].startswith("threshold_sensitivity.png:")
    assert not (tmp_path / "threshold_sensitivity.png").exists()


def test_plots_never_import_pyplot(result, tmp_path):
    pytest.importorskip("matplotlib")
    data = tmp_path / "bench.json"
    data.write_text(json.dumps(result, default=str))
    code = ("import json, sys; from hecg.research.plots import write_plots; "
            f"write_plots(json.load(open({str(data)!r})), {str(tmp_path / 'img')!r}); "
            "import matplotlib; "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'; "
            "print(matplotlib.get_backend() if 'matplotlib.backends' in sys.modules else '')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path, env=_env())
    assert proc.returncode == 0, proc.stderr
    assert len(list((tmp_path / "img").glob("*.png"))) == 4


# -- the command ----------------------------------------------------------------------------
def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.pop("MPLBACKEND", None)
    return env


def hecg(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("hecg")
    cmd = [str(exe)] if exe.exists() else [
        sys.executable, "-c", "import sys; from hecg.cli.main import main; sys.exit(main())"]
    return subprocess.run([*cmd, *args], cwd=cwd, env=_env(), stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=300)


BENCH = ["bench", "--tasks", "tasks.txt", "--variants", "flat,no_transition,full",
         "--seeds", "1", "--fault-rates", "0.05,0.4", "--threshold-scale", "0.5,1",
         "--no-sessions"]


def test_cli_writes_plots_and_tables(tmp_path):
    pytest.importorskip("matplotlib")
    (tmp_path / "tasks.txt").write_text("27_2\n")
    proc = hecg(*BENCH, "--plots", "figs/bench", "--json", "b.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name, size in SIZES.items():
        path = tmp_path / "figs" / "bench" / name
        assert f"plot: figs/bench/{name}" in proc.stdout
        check_png(path, size)
    assert "paper Table 2" in proc.stdout and "paper Table 6" in proc.stdout
    assert "TSR @ 0.5" in proc.stdout
    notes = [ln for ln in proc.stdout.splitlines() if "skipped" in ln]
    assert len(notes) == 1 and "Policy component ablation" in notes[0]
    data = json.loads((tmp_path / "b.json").read_text())
    assert len(data["episodes"]) == 3 * 2 * 2


def test_cli_no_tables(tmp_path):
    (tmp_path / "tasks.txt").write_text("27_2\n")
    proc = hecg(*BENCH, "--no-tables", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "fault rate 0.4" in proc.stdout
    assert "paper Table" not in proc.stdout and "skipped" not in proc.stdout


@pytest.mark.parametrize("target", ["afile", "afile/figs"])
def test_cli_plots_folder_is_a_file(tmp_path, target):
    (tmp_path / "tasks.txt").write_text("27_2\n")
    (tmp_path / "afile").write_text("keep me\n")
    proc = hecg(*BENCH, "--plots", target, "--json", "b.json", cwd=tmp_path)
    assert proc.returncode != 0
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("hecg: error: --plots"), proc.stderr
    assert proc.stdout.strip() == ""
    assert (tmp_path / "afile").read_text() == "keep me\n"
    assert not (tmp_path / "b.json").exists()
