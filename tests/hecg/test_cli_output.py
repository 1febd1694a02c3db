"""What ``hecg`` prints, read as a newcomer reads it: the EMC line of a step, the run summary,
lines in a pipe and columns on an 80-column terminal, the formats ``hecg graph`` writes,
``hecg diff`` of an old session and a fresh run, searches that find nothing, and the help of
``hecg bench-ccgr``. Every test runs the real command in a subprocess."""

from __future__ import annotations

import json
import os
import pty
import re
import select
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hecg.records.session import SessionWriter, read_session
from tests.hecg.cli_helpers import REPO, hecg, hecg_command, hecg_env, one_error_line

EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"


@pytest.fixture(scope="module")
def failing_run(tmp_path_factory):
    """A real run whose failures the error matrix routes to handlers no edge carries, and
    its session."""
    root = tmp_path_factory.mktemp("run")
    proc = hecg("run", "--task", "27_2", "--seed", "1", "--fault-rate", "0.5",
                "--sessions", root / "s", cwd=root)
    assert proc.returncode == 0, proc.stderr
    (session,) = (root / "s").glob("*.jsonl")
    return proc.stdout, read_session(session)


# -- 15: the EMC line names the handler carried out ---------------------------------------
def test_emc_line_names_the_handler_the_edge_taken_carries_out(failing_run):
    stdout, s = failing_run
    lines = {int(m.group(1)): ln for ln in stdout.splitlines()
             if (m := re.match(r"#(\d+)\s", ln))}
    unavailable = 0
    for rec in s.steps:
        ev = rec["event"]
        report = ev.get("report") or {}
        if ev["kind"] != "action" or report.get("type", "None") == "None" or not ev.get("chosen"):
            continue
        taken = next(sc for sc in ev["scores"] if sc["key"] == ev["chosen"])
        printed = lines[ev["index"]]
        named = f"-> {report['level']} {report['handler']}"
        assert named in printed, printed
        if taken["handler"] != report["handler"]:
            unavailable += 1
            assert f"taken {taken['kind']}/{taken['handler']}" in printed, printed
            carried = {sc["handler"] for sc in ev["scores"]}
            if report["handler"] not in carried:
                assert f"no edge of {ev['node']} carries it" in printed, printed
        else:
            assert "taken" not in printed.split("EMC", 1)[1], printed
    assert unavailable >= 2      # the run holds the case the line used to hide


# -- 26: the summary and a pipe ------------------------------------------------------------
def test_summary_is_readable_and_piped_lines_are_never_wrapped(failing_run):
    stdout, s = failing_run
    summary = next(ln for ln in stdout.splitlines() if ln.startswith("27_2 full seed 1"))
    assert "{" not in summary and "'" not in summary
    corr = s.footer["corrections"] if "corrections" in s.footer else None
    m = re.search(r"corrections (L1=\d+ L2=\d+ L3=\d+ L4=\d+),", summary)
    assert m, summary
    if isinstance(corr, dict):
        assert m.group(1) == " ".join(f"{k}={v}" for k, v in corr.items())
    # every line is a whole record: a step, its edges, the summary and its notes
    known = re.compile(r"^(#\d+ |      edges: |27_2 full seed 1: |  session: )")
    bad = [ln for ln in stdout.splitlines() if ln and not known.match(ln)]
    assert bad == [], bad
    assert max(map(len, stdout.splitlines())) > 160     # long lines are kept whole


# -- 17: hecg graph --out FILE --------------------------------------------------------------
def test_graph_format_from_the_suffix_of_out(tmp_path):
    p = hecg("graph", "--task", "27_2", "--out", "plan2.png", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "plan2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = hecg("graph", "--task", "27_2", "--out", "plan.dot", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "plan.dot").read_text().lstrip().startswith("digraph")
    p = hecg("graph", "--task", "27_2", "--out", "plan.json", cwd=tmp_path)
    assert json.loads((tmp_path / "plan.json").read_text())["format"] == "hecg-plan-graph"
    line = one_error_line(hecg("graph", "--task", "27_2", "--format", "json", "--out",
                               "other.png", cwd=tmp_path))
    assert "--format json" in line and "other.png" in line
    assert not (tmp_path / "other.png").exists()


# -- 18: hecg diff compares effective settings ------------------------------------------
def test_diff_of_an_old_session_and_the_same_fresh_run_lists_no_setting(tmp_path):
    header = json.loads(EXAMPLE.read_text().splitlines()[0])
    assert header.get("policy") is None and "env" not in header["config"]   # an older header
    p = hecg("run", "--task", "27_2", "--seed", "3", "--fault-rate", "0.3", "-q",
             "--sessions", tmp_path / "s", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    (fresh,) = (tmp_path / "s").glob("*.jsonl")
    p = hecg("diff", EXAMPLE, fresh, "--json", tmp_path / "d.json", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "null" not in p.stdout and "policy" not in p.stdout, p.stdout
    assert json.loads((tmp_path / "d.json").read_text())["config_differs"] == {}
    # a setting that differs is still listed, against the older header's default
    p = hecg("run", "--task", "27_2", "--seed", "3", "--fault-rate", "0.3", "-q",
             "--threshold-scale", "2", "--sessions", tmp_path / "t", cwd=tmp_path)
    (scaled,) = (tmp_path / "t").glob("*.jsonl")
    p = hecg("diff", EXAMPLE, scaled, cwd=tmp_path)
    assert "threshold_scale: 1.0 | 2.0" in p.stdout, p.stdout
    assert "env:" not in p.stdout and "policy:" not in p.stdout


# -- 21: a search that finds nothing ------------------------------------------------------
def test_tasks_search_that_finds_nothing_is_an_error_line(tmp_path):
    line = one_error_line(hecg("tasks", "zzzzz", cwd=tmp_path))
    assert "no virtualhome task matches 'zzzzz'" in line
    p = hecg("tasks", "wash", cwd=tmp_path)
    assert p.returncode == 0 and "27_2" in p.stdout


# -- 22: python -m hecg.ccgr export of a missing store ----------------------------------
def test_ccgr_export_of_a_missing_store_says_it_is_missing(tmp_path):
    p = subprocess.run([sys.executable, "-m", "hecg.ccgr", "export", "nostore.sqlite",
                        "o.json"], cwd=tmp_path, env=hecg_env(), capture_output=True,
                       text=True, timeout=60)
    line = one_error_line(p)
    assert "nostore.sqlite: no such file" in line and "is not an" not in line
    assert not (tmp_path / "o.json").exists()


# -- 23: hecg bench-ccgr --help ------------------------------------------------------------
def test_bench_ccgr_help_describes_every_option_its_errors_name(tmp_path):
    p = hecg("bench-ccgr", "--help", cwd=tmp_path)
    assert p.returncode == 0
    helptext = " ".join(p.stdout.split())
    for option in ("--nodes", "--queries", "--k", "--real", "--fault-rate", "--seed",
                   "--json", "--store", "--adds"):
        assert option in helptext, option
    for default in ("default 100000", "default 200", "default 3", "default 342",
                    "default 0.2", "default 20"):
        assert default in helptext, default
    for option in ("--nodes", "--queries", "--k", "--real", "--adds"):
        line = one_error_line(hecg("bench-ccgr", option, "0", cwd=tmp_path))
        named = set(re.findall(r"--[a-z-]+", line))
        assert named == {option}, line
        assert f"{option} must be at least 1, got 0" in line


# -- 25: columns at 80 columns -------------------------------------------------------------
def test_tasks_of_tabletop_in_one_column(tmp_path):
    p = hecg("tasks", "--env", "tabletop", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = p.stdout.splitlines()
    ids = [r.split()[0] for r in rows]
    starts = {r.index(r.split()[1], len(i)) for r, i in zip(rows, ids, strict=True)}
    assert len(starts) == 1, rows         # every name starts in the same column
    assert starts.pop() > max(map(len, ids))


def on_terminal(args, cwd: Path, columns: int = 80) -> str:
    """``hecg ARGS`` on a pseudo-terminal ``columns`` wide; what it shows, colours removed."""
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, columns, 0, 0))
    env = {k: v for k, v in hecg_env().items() if k not in ("COLUMNS", "LINES")}
    env["TERM"] = "xterm-256color"
    proc = subprocess.Popen([*hecg_command(), *map(str, args)], cwd=cwd, env=env,
                            stdin=slave, stdout=slave, stderr=slave, close_fds=True)
    os.close(slave)
    out = b""
    while True:
        r, _, _ = select.select([master], [], [], 60)
        if not r:
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    proc.wait(timeout=60)
    os.close(master)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", out.decode("utf-8", "replace"))
    return text.replace("\r\n", "\n")


def test_sessions_columns_stay_inside_80_columns(tmp_path):
    d = tmp_path / "sessions"
    d.mkdir()
    shutil.copy(EXAMPLE, d / EXAMPLE.name)
    with SessionWriter(d / "20261224-111111-multi_object-no_transition-s12.jsonl",
                       {"task_id": "multi_object", "variant": "no_transition", "seed": 12,
                        "config": {"task_id": "multi_object", "env": "tabletop"}}):
        pass
    shown = on_terminal(["sessions", "sessions"], tmp_path)
    rows = [ln for ln in shown.splitlines() if ln.strip()]
    assert rows[0].split()[:7] == ["created", "task", "variant", "seed", "outcome", "steps",
                                   "path"], shown
    assert max(len(r.rstrip()) for r in rows) <= 80, shown
    path_col = rows[0].index("path")
    header = rows[0]
    for name in ("task", "variant", "seed", "outcome", "steps"):
        col = header.index(name)
        for r in rows[1:]:
            if re.match(r"\d{4}-\d\d-\d\d ", r):           # a session's first line
                assert r[col - 1] == " " and r[col] != " ", (name, r)
            elif not r.startswith("2 session(s)"):
                assert r[:path_col].strip() == "", r    # a folded path, in its column
    assert "2 session(s) in" in shown


# -- 27: hecg graph --session S --step -1 ----------------------------------------------------
def test_graph_step_minus_one_is_refused(tmp_path):
    for step in ("-1", "-5"):
        line = one_error_line(hecg("graph", "--session", EXAMPLE, "--step", step, cwd=tmp_path))
        assert f"--step {step}: give a step number, 0 or more" in line
    p = hecg("graph", "--session", EXAMPLE, "--step", "0", cwd=tmp_path)
    assert p.returncode == 0 and json.loads(p.stdout)["format"] == "hecg-plan-graph"
