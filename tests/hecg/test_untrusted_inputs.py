"""Hardening, second pass (issue 31): FIFOs and special files, a session header that names
files, episodes re-run from a header, integers too big for a float, TOML that nests, lone
surrogates and NUL bytes, damaged experience stores, and output paths that would replace a
recorded file.

Every case runs the real ``hecg`` command in a subprocess under a time limit
(:data:`SECONDS`) and an address-space limit (:data:`MEMORY`), and checks: one error line,
a non-zero exit, no traceback, every recorded file byte-identical afterwards.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import sqlite3
import subprocess
from pathlib import Path

import pytest

from tests.hecg.cli_helpers import REPO, hecg_command, hecg_env

EXAMPLE = REPO / "sessions" / "examples" / "27_2-full-s3-faults0.3.jsonl"
XP = REPO / "sessions" / "examples" / "experience.json"
TASK = "27_2"
#: the time and memory every case must end within
SECONDS = 20
MEMORY = 500 * 2**20
BIG = "1" + "0" * 400                      # an integer too large for a float


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def bounded(*args, cwd: Path, env: dict[str, str] | None = None, timeout: float = SECONDS,
            python: bool = False, tui: bool = False) -> subprocess.CompletedProcess:
    """``hecg ARGS`` (``python -m ARGS`` with ``python``, ``hecg-tui ARGS`` with ``tui``)
    under the time and memory limits."""
    exe = Path(hecg_command()[0])
    cmd = [str(exe.with_name("python")), "-m"] if python else \
        [str(exe.with_name("hecg-tui"))] if tui else hecg_command()
    return subprocess.run([*cmd, *map(str, args)], cwd=cwd, env={**hecg_env(), **(env or {})},
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=_limits)


def one_error(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode not in (0, None), f"exit 0:\n{proc.stdout[-2000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    lines = [ln for ln in proc.stderr.splitlines()
             if ln.strip() and not ln.startswith(("bench ━", "bench "))]
    assert len(lines) == 1, f"expected one error line, got:\n{proc.stderr[-3000:]}"
    assert lines[0].startswith(("hecg: error:", "hecg-tui: error:")), lines[0]
    assert len(lines[0]) < 1000, f"an error line of {len(lines[0])} characters"
    for n in needles:
        assert n in lines[0], f"{n!r} not in {lines[0]!r}"
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and not p.is_symlink()}


def lines_of(path: Path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_bytes().splitlines()]


def write_session(path: Path, records: list[dict]) -> Path:
    path.write_bytes(b"".join(json.dumps(r, separators=(",", ":")).encode() + b"\n"
                              for r in records))
    return path


def with_header(tmp: Path, name: str = "s.jsonl", **fields) -> Path:
    recs = lines_of(EXAMPLE)
    recs[0].update(fields)
    return write_session(tmp / name, recs)


def with_step(tmp: Path, change, name: str = "s.jsonl") -> Path:
    recs = lines_of(EXAMPLE)
    change(recs[3]["event"])
    return write_session(tmp / name, recs)


@pytest.fixture
def work(tmp_path) -> Path:
    (tmp_path / "fifo.jsonl").parent.mkdir(exist_ok=True)
    for name in ("fifo.jsonl", "fifo.json", "fifo.toml", "fifo.tsv", "fifo.txt",
                 "fifo.sqlite"):
        os.mkfifo(tmp_path / name)
    shutil.copy(EXAMPLE, tmp_path / "a.jsonl")
    (tmp_path / "tasks.txt").write_text(TASK + "\n")
    return tmp_path


# -- 1. FIFOs and special files ----------------------------------------------------------------
FIFO_COMMANDS = {
    "run-world": ["run", "--task", TASK, "-q", "--no-session", "--world", "fifo.toml"],
    "run-policy": ["run", "--task", TASK, "-q", "--no-session", "--policy", "fifo.json"],
    "run-operator": ["run", "--task", TASK, "-q", "--no-session", "--operator", "fifo.toml"],
    "run-graph": ["run", "--task", TASK, "-q", "--no-session", "--graph", "fifo.json"],
    "run-experience": ["run", "--task", TASK, "-q", "--no-session", "--retrieval", "ccgr",
                       "--experience", "fifo.json"],
    "run-store": ["run", "--task", TASK, "-q", "--no-session", "--retrieval", "ccgr",
                  "--experience", "fifo.sqlite"],
    "run-dev-zero": ["run", "--task", TASK, "-q", "--no-session", "--retrieval", "ccgr",
                     "--experience", "/dev/zero"],
    "replay": ["replay", "fifo.jsonl"],
    "diff": ["diff", "fifo.jsonl", "a.jsonl"],
    "plot": ["plot", "fifo.jsonl", "--out", "p.svg"],
    "validate": ["validate", "fifo.json"],
    "export-results": ["export", "results", "fifo.jsonl", "--out", "r.csv"],
    "export-mcap": ["export", "mcap", "fifo.jsonl", "--out", "m.mcap"],
    "bench-tasks": ["bench", "--tasks", "fifo.txt", "--seeds", "1", "--no-sessions"],
    "learn": ["learn", "fifo.jsonl", "--out", "p.json"],
    "emc-dev-zero": ["replay", "/dev/zero"],
}


@pytest.mark.parametrize("name", list(FIFO_COMMANDS))
def test_a_fifo_or_device_is_refused_in_one_line(work, name):
    before = snapshot(work)
    proc = bounded(*FIFO_COMMANDS[name], cwd=work)
    line = one_error(proc)
    assert "regular file" in line or "not a" in line, line
    assert snapshot(work) == before


def test_hecg_sessions_lists_past_a_fifo_and_says_so(work):
    (work / "d").mkdir()
    shutil.copy(EXAMPLE, work / "d" / "a.jsonl")
    os.mkfifo(work / "d" / "b.jsonl")
    proc = bounded("sessions", "d", cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert "27_2" in proc.stdout
    assert "b.jsonl" in proc.stdout and "regular file" in proc.stdout


def test_a_world_naming_a_fifo_likelihood_table_is_refused(work):
    (work / "w.toml").write_text('[emc]\nlikelihoods = "fifo.tsv"\n')
    one_error(bounded("run", "--task", TASK, "-q", "--no-session", "--world", "w.toml",
                      cwd=work), "regular file")


@pytest.mark.parametrize("target", ["/dev/zero", "fifo.tsv", "sparse.tsv"])
@pytest.mark.parametrize("option", ["policy", "world"])
def test_a_table_file_named_on_the_command_line_is_read_bounded(work, target, option):
    _sparse(work / "sparse.tsv", 2 * 2**30 + 1)
    if option == "policy":
        (work / "p.json").write_text(json.dumps({"signatures": target}))
        args = ["--policy", "p.json"]
    else:
        (work / "w.toml").write_text(f'[emc]\nlikelihoods = "{target}"\n')
        args = ["--world", "w.toml"]
    line = one_error(bounded("run", "--task", TASK, "-q", "--no-session", *args, cwd=work))
    assert "regular file" in line or "too large" in line, line


# -- 2. a session header's table references ----------------------------------------------------
def _sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as f:
        f.truncate(size)
    return path


HEADER_REFS = [(w, "/dev/zero", "replay") for w in ("policy.signatures", "policy.error_matrix",
                                                   "policy.likelihoods",
                                                   "world.emc.likelihoods")] + \
    [("policy.signatures", t, "replay") for t in ("fifo.tsv", "sparse.tsv", "/etc/passwd")] + \
    [("world.emc.likelihoods", "sparse.tsv", "replay")] + \
    [("policy.signatures", "/dev/zero", c) for c in ("learn-outcomes", "learn-emc",
                                                     "tui-replay")] + \
    [("world.emc.likelihoods", "fifo.tsv", "learn-outcomes")]


@pytest.mark.parametrize("where, target, command", HEADER_REFS)
def test_a_header_naming_a_table_file_is_refused(work, where, target, command):
    _sparse(work / "sparse.tsv", 2 * 2**30)
    block, key = where.split(".", 1)
    value = {key: target} if block == "policy" else {"emc": {"likelihoods": target}}
    s = with_header(work, **{block: value})
    before = {"s.jsonl": s.read_bytes()}
    args = {"replay": ["replay", "--check", "-q", "s.jsonl"],
            "learn-outcomes": ["learn", "--from", "outcomes", "s.jsonl", "--heldout", "a.jsonl",
                               "--out", "o.json"],
            "learn-emc": ["learn", "--emc", "s.jsonl", "--heldout", "a.jsonl", "--out", "o.json"],
            "tui-replay": ["replay", "s.jsonl"]}[command]
    proc = bounded(*args, cwd=work, tui=command.startswith("tui"))
    one_error(proc, "does not carry")
    assert s.read_bytes() == before["s.jsonl"]
    assert not (work / "o.json").exists()


def test_a_table_carried_in_the_session_replays_and_learning_drops_its_path(tmp_path):
    table = tmp_path / "my_signatures.tsv"
    shutil.copy(REPO / "hecg" / "data" / "error_signatures.tsv", table)
    (tmp_path / "p.json").write_text(json.dumps({"signatures": str(table)}))
    proc = bounded("run", "--task", TASK, "--seed", "1", "--fault-rate", "0.3", "-q",
                   "--policy", "p.json", "--sessions", "s", cwd=tmp_path, timeout=120)
    assert proc.returncode in (0, 1), proc.stderr
    session = next((tmp_path / "s").rglob("*.jsonl"))
    header = lines_of(session)[0]
    assert header["tables"] == {str(table): table.read_text()}
    table.unlink()             # replay reads the carried text, never the file
    proc = bounded("replay", "--check", "-q", session, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow
def test_learning_from_outcomes_never_copies_a_table_path_into_its_policy(tmp_path):
    table = tmp_path / "my_signatures.tsv"
    shutil.copy(REPO / "hecg" / "data" / "error_signatures.tsv", table)
    (tmp_path / "p.json").write_text(json.dumps({"signatures": str(table)}))
    for seed in (1, 2):
        proc = bounded("run", "--task", TASK, "--seed", seed, "--fault-rate", "0.4", "-q",
                       "--policy", "p.json", "--sessions", f"s{seed}", cwd=tmp_path,
                       timeout=120)
        assert proc.returncode in (0, 1), proc.stderr
    proc = bounded("learn", "--from", "outcomes", "s1", "--heldout", "s2", "--out", "o.json",
                   cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr
    params = json.loads((tmp_path / "o.json").read_text())["params"]
    assert params.get("signatures") is None
    assert str(table) not in (tmp_path / "o.json").read_text()


# -- 3. an episode re-run from a header --------------------------------------------------------
def test_learn_refuses_a_header_with_budgets_past_the_caps(work):
    s = with_header(work, policy={"steps_per_node": 10**9, "max_node_attempts": 10**9})
    one_error(bounded("learn", "--from", "outcomes", s, "--heldout", "a.jsonl", "--out",
                      "o.json", cwd=work), "cap")
    assert not (work / "o.json").exists()


@pytest.mark.parametrize("field", ["plans", "prompts", "experience"])
def test_learn_refuses_a_header_config_naming_a_file(work, field):
    recs = lines_of(EXAMPLE)
    recs[0]["config"][field] = "/dev/zero"
    write_session(work / "s.jsonl", recs)
    one_error(bounded("learn", "--from", "outcomes", "s.jsonl", "--heldout", "a.jsonl",
                      "--out", "o.json", cwd=work), f"config.{field}")


def test_learn_stops_a_re_run_at_its_wall_clock_limit(work):
    recs = lines_of(EXAMPLE)
    recs[0]["config"]["hardware_rate"] = 1.0
    recs[0]["policy"] = {"steps_per_node": 100, "steps_extra": 1000, "max_node_attempts": 100,
                         "max_replans": 20}
    write_session(work / "s.jsonl", recs)
    line = one_error(bounded("learn", "--from", "outcomes", "s.jsonl", "--heldout",
                             "a.jsonl", "--out", "o.json", cwd=work,
                             env={"HECG_RERUN_WALL_S": "0.05"}))
    assert "ran past the limit of 0.05 s" in line, line
    assert not (work / "o.json").exists()


# -- 4. integers too large for a float ----------------------------------------------------------
def _big_step(field):
    def change(ev):
        if field == "Q":
            ev["scores"][0]["Q"] = int(BIG)
        elif field == "belief":
            ev["report"]["belief"] = {"Timeout": int(BIG)}
        else:
            ev[field] = int(BIG)
    return change


BIG_STEPS = [(f, "replay") for f in ("e", "eps", "eps_max", "wall_s", "Q", "belief")] + \
    [(f, c) for f in ("e", "belief") for c in ("diff", "plot", "export-mcap", "learn")]


@pytest.mark.parametrize("field, command", BIG_STEPS)
def test_a_step_field_too_large_for_a_float(work, field, command):
    with_step(work, _big_step(field))
    before = snapshot(work)
    args = {"replay": ["replay", "--check", "-q", "s.jsonl"], "diff": ["diff", "a.jsonl",
                                                                       "s.jsonl"],
            "plot": ["plot", "s.jsonl", "--out", "p.svg"],
            "export-mcap": ["export", "mcap", "s.jsonl", "--out", "m.mcap"],
            "learn": ["learn", "s.jsonl", "--heldout", "a.jsonl", "--out", "o.json"]}[command]
    one_error(bounded(*args, cwd=work), "too large")
    assert snapshot(work) == before


@pytest.mark.parametrize("where", ["header", "last-line"])
def test_hecg_sessions_lists_past_a_huge_number(work, where):
    recs = lines_of(EXAMPLE)
    if where == "header":
        recs[0]["seed"] = int(BIG)
    else:
        recs[-1]["index"] = int(BIG)
    (work / "d").mkdir()
    write_session(work / "d" / "big.jsonl", recs)
    shutil.copy(EXAMPLE, work / "d" / "good.jsonl")
    proc = bounded("sessions", "d", cwd=work)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert "good.jsonl" in proc.stdout and "skipped: d/big.jsonl" in proc.stdout, proc.stdout


@pytest.mark.parametrize("text", [f"[durations]\ndefault = {BIG}\n",
                                  "[budget]\nslack = 1e308\n[durations]\ndefault = 1e308\n",
                                  "[durations]\ndefault = " + "1" * 4301 + "\n",
                                  "[world]\nname = " + "[" * 50_000 + "\n",
                                  "[world]\nname = " + "{a = " * 5000 + "\n"])
@pytest.mark.parametrize("kind", ["world", "operator"])
def test_a_toml_file_with_a_huge_number_or_deep_nesting(work, text, kind):
    (work / "f.toml").write_text(text)
    option = "--world" if kind == "world" else "--operator"
    one_error(bounded("run", "--task", TASK, "-q", "--no-session", option, "f.toml", cwd=work))


@pytest.mark.parametrize("policy", [{"alpha": int(BIG)}, {"handler_cost": {"retry": int(BIG)}},
                                    {"value_table": [["Timeout", "retry", 0, int(BIG)]]}])
def test_a_policy_file_with_a_huge_number(work, policy):
    (work / "p.json").write_text(json.dumps(policy))
    one_error(bounded("run", "--task", TASK, "-q", "--no-session", "--policy", "p.json",
                      cwd=work), "too large")


# -- 6. lone surrogates and NUL bytes -----------------------------------------------------------
@pytest.mark.parametrize("value", ["\ud800.tsv", "a\u0000b.tsv"])
def test_a_policy_table_path_with_a_surrogate_or_nul(work, value):
    (work / "p.json").write_text(json.dumps({"signatures": value}))
    one_error(bounded("run", "--task", TASK, "-q", "--no-session", "--policy", "p.json",
                      cwd=work), "file path")
    with_header(work, policy={"signatures": value})
    one_error(bounded("replay", "--check", "-q", "s.jsonl", cwd=work))


def test_learn_of_a_header_task_id_with_a_surrogate(work):
    with_header(work, task_id="\ud800")
    from hecg.core.params import PolicyParams

    one_error(bounded("learn", "s.jsonl", "--heldout", "a.jsonl", "--out", "o.json", cwd=work))
    assert not (work / "o.json").exists()
    # learning from outcomes re-runs the header's config (whose task id is readable): the
    # policy it writes reads back
    proc = bounded("learn", "--from", "outcomes", "s.jsonl", "--heldout", "a.jsonl", "--out",
                   "o.json", cwd=work, timeout=120)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    PolicyParams.load(work / "o.json")


@pytest.fixture(scope="module")
def bench_json(tmp_path_factory) -> dict:
    """A real ``bench --json`` file's content (one episode)."""
    tmp = tmp_path_factory.mktemp("bench")
    (tmp / "tasks.txt").write_text(TASK + "\n")
    proc = bounded("bench", "--tasks", "tasks.txt", "--seeds", "1", "--variants", "full",
                   "--no-sessions", "--json", "b.json", cwd=tmp, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads((tmp / "b.json").read_text())


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
@pytest.mark.parametrize("field, value", [("variant", "\ud800"), ("task_id", "x\udfffy"),
                                          ("seed", int(BIG))])
def test_export_results_with_a_surrogate_or_a_huge_number(work, bench_json, fmt, field, value):
    doc = json.loads(json.dumps(bench_json))
    doc["episodes"][0][field] = value
    (work / "b.json").write_text(json.dumps(doc))
    before = snapshot(work)
    one_error(bounded("export", "results", "b.json", "--format", fmt, "--out", f"r.{fmt}",
                      cwd=work, timeout=60))
    assert snapshot(work) == before


@pytest.mark.parametrize("field", ["task", "merged"])
def test_ccgr_import_of_a_surrogate(work, field):
    data = json.loads(XP.read_text())
    if field == "task":
        data["episodes"][0]["task"] = "\ud800"
    else:
        data["merged"] = {"\ud800": "x"}
    (work / "x.json").write_text(json.dumps(data))
    proc = bounded("hecg.ccgr", "import", "x.json", "x.sqlite", cwd=work, python=True)
    one_error(proc, "surrogate" if field == "task" else "")
    assert not (work / "x.sqlite").exists()


# -- 7. one record checker: hecg learn checks steps as replay does ------------------------------
STEP_CHANGES = [
    lambda ev: ev.update(e=[1]), lambda ev: ev.update(eps={"a": 1}), lambda ev: ev.update(e=None),
    lambda ev: ev.update(node=["n0"]), lambda ev: ev["scores"][0].update(Q=[1]),
    lambda ev: ev["scores"][0].update(C={"a": 1}),
]


@pytest.mark.parametrize("change", STEP_CHANGES, ids=["e-list", "eps-dict", "e-null",
                                                     "node-list", "Q-list", "C-dict"])
def test_learn_checks_step_records_as_replay_does(work, change):
    with_step(work, change)
    before = snapshot(work)
    both = change is STEP_CHANGES[0] or change is STEP_CHANGES[3]   # and learn --emc
    for extra in ([], ["--emc"]) if both else ([],):
        one_error(bounded("learn", *extra, "s.jsonl", "--heldout", "a.jsonl", "--out",
                          "o.tsv" if extra else "o.json", cwd=work), "s.jsonl")
    assert snapshot(work) == before


@pytest.mark.parametrize("world", ["abc", {"emc": {"likelihoods": ["a"]}}])
def test_learn_emc_with_a_damaged_world_block(work, world):
    with_header(work, world=world)
    one_error(bounded("learn", "--emc", "s.jsonl", "--heldout", "a.jsonl", "--out", "o.tsv",
                      cwd=work))


# -- 8. damaged SQLite stores -----------------------------------------------------------------
def _store(work: Path) -> Path:
    proc = bounded("hecg.ccgr", "import", XP, "x.sqlite", cwd=work, python=True)
    assert proc.returncode == 0, proc.stderr
    return work / "x.sqlite"


def _damage(path: Path, how: str) -> None:
    con = sqlite3.connect(path)
    with con:
        if how.startswith("drop-"):
            con.execute(f"DROP TABLE {how[5:]}")
        elif how == "attrs-not-json":
            con.execute("UPDATE nodes SET attrs = 'not json'")
        elif how == "attrs-null":
            con.execute("UPDATE nodes SET attrs = 'null'")
        elif how == "attrs-list":
            con.execute("UPDATE nodes SET attrs = '[1, 2]'")
        elif how == "attrs-deep":
            con.execute("UPDATE nodes SET attrs = ?", ("[" * 100_000 + "]" * 100_000,))
        elif how == "attrs-bad-utf8":
            con.execute("UPDATE nodes SET attrs = CAST(X'7B22FF223A317D' AS TEXT)")
        elif how == "version":
            con.execute("UPDATE meta SET value = '²' WHERE key = 'version'")
    con.execute("PRAGMA journal_mode = DELETE")
    con.close()


DAMAGE = ["drop-nodes", "drop-edges", "drop-merged", "attrs-not-json", "attrs-null",
          "attrs-list", "attrs-deep", "attrs-bad-utf8", "version"]


@pytest.mark.parametrize("how, command", [(h, "export") for h in DAMAGE] + [
    (h, "run-flat") for h in ("drop-nodes", "attrs-not-json", "attrs-bad-utf8", "version")])
def test_a_damaged_store(work, how, command):
    store = _store(work)
    _damage(store, how)
    before = snapshot(work)
    if command == "export":
        proc = bounded("hecg.ccgr", "export", "x.sqlite", "o.json", cwd=work, python=True)
    else:
        proc = bounded("run", "--task", TASK, "-q", "--no-session", "--fault-rate", "0.5",
                       "--seed", "3", "--retrieval", "flat", "--experience", "x.sqlite",
                       cwd=work)
    if command == "run-flat" and proc.returncode in (0, 1) and how.startswith("attrs-") is False:
        pytest.fail(f"a damaged store ({how}) was used:\n{proc.stderr}")
    one_error(proc)
    after = snapshot(work)
    after.pop("o.json", None)
    assert after == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into every folder")
def test_a_store_in_a_read_only_folder_can_be_read(work):
    _store(work)
    (work / "ro").mkdir()
    shutil.move(work / "x.sqlite", work / "ro" / "x.sqlite")
    for p in work.glob("x.sqlite-*"):
        p.unlink()
    os.chmod(work / "ro", 0o555)
    try:
        proc = bounded("hecg.ccgr", "export", "ro/x.sqlite", "o.json", cwd=work, python=True)
        assert proc.returncode == 0, proc.stderr
    finally:
        os.chmod(work / "ro", 0o755)


# -- 9. nothing recorded is ever replaced --------------------------------------------------------
def test_ccgr_export_onto_its_own_store_is_refused(work):
    store = _store(work)
    before = store.read_bytes()
    one_error(bounded("hecg.ccgr", "export", "x.sqlite", "x.sqlite", cwd=work, python=True))
    assert store.read_bytes() == before


@pytest.mark.parametrize("target", ["store", "results", "long-session", "readonly"])
@pytest.mark.parametrize("command", ["diff-json", "learn-out", "bench-json"])
def test_an_output_option_never_replaces_a_recorded_file(work, target, command):
    if target == "store":
        out = _store(work)
    elif target == "results":
        out = work / "r.jsonl"
        out.write_text(json.dumps({"type": "header", "format": "hecg-bench-results",
                                   "version": 1}) + "\n"
                       + json.dumps({"task_id": TASK, "seed": 1, "variant": "full"}) + "\n")
    elif target == "long-session":
        out = with_header(work, "long.jsonl", model="m" * 70_000)
    else:
        out = work / "ro.json"
        out.write_text("{}")
        os.chmod(out, 0o444)
    before = snapshot(work)
    args = {"diff-json": ["diff", "a.jsonl", "a.jsonl", "--json", out],
            "learn-out": ["learn", "a.jsonl", "--heldout", "a.jsonl", "--out", out],
            "bench-json": ["bench", "--tasks", "tasks.txt", "--seeds", "1", "--variants", "full",
                           "--no-sessions", "--json", out]}[command]
    line = one_error(bounded(*args, cwd=work, timeout=60))
    option = {"diff-json": "--json", "learn-out": "--out", "bench-json": "--json"}[command]
    assert option in line and ("is a" in line or "read-only" in line), line
    assert snapshot(work) == before


def test_learn_never_rewrites_a_read_only_experience_file(work):
    shutil.copy(XP, work / "x.json")
    os.chmod(work / "x.json", 0o444)
    before = snapshot(work)
    one_error(bounded("run", "--task", TASK, "-q", "--no-session", "--fault-rate", "0.5",
                      "--retrieval", "ccgr", "--experience", "x.json", "--learn", cwd=work,
                      timeout=60), "read-only")
    assert snapshot(work) == before


# -- issue 30, point 16: one rule for every output's folder --------------------------------------
@pytest.mark.parametrize("args", [["diff", "a.jsonl", "a.jsonl", "--json", "results/new/d.json"],
                                  ["graph", "--task", TASK, "--out", "results/g.json"],
                                  ["plot", "a.jsonl", "--out", "figs/p.svg"]],
                         ids=["diff-json", "graph-out", "plot-out"])
def test_a_missing_output_folder_inside_the_working_folder_is_created(work, args):
    proc = bounded(*args, cwd=work, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert (work / args[-1]).is_file()


@pytest.mark.parametrize("args", [
    ["diff", "a.jsonl", "a.jsonl", "--json", "{x}/d.json"],
    ["graph", "--task", TASK, "--out", "{x}/g.json"],
    ["bench", "--tasks", "tasks.txt", "--seeds", "1", "--no-sessions", "--plots", "{x}/plots"],
    ["bench", "--tasks", "tasks.txt", "--seeds", "1", "--no-sessions", "--json", "{x}/b.json"],
    ["learn", "a.jsonl", "--heldout", "a.jsonl", "--out", "{x}/p.json"],
    ["export", "results", "r.jsonl", "--out", "{x}/r.csv"],
], ids=["diff-json", "graph-out", "bench-plots", "bench-json", "learn-out", "export-out"])
def test_a_missing_output_folder_elsewhere_is_refused(work, tmp_path_factory, args):
    outside = tmp_path_factory.mktemp("outside") / "no" / "such"
    (work / "r.jsonl").write_text("")
    args = [a.replace("{x}", str(outside)) for a in args]
    one_error(bounded(*args, cwd=work, timeout=60), "only inside the working folder")
    assert not outside.parent.exists()


# -- 10. the TUI's replay and diff ---------------------------------------------------------------
@pytest.mark.parametrize("damage", ["big-step", "fifo-table"])
@pytest.mark.parametrize("command", ["replay", "diff"])
def test_hecg_tui_replay_and_diff_of_a_hostile_session(work, damage, command):
    if damage == "big-step":
        with_step(work, _big_step("e"))
    else:
        with_header(work, policy={"signatures": "fifo.tsv"})
    before = snapshot(work)
    args = ["replay", "s.jsonl"] if command == "replay" else ["diff", "s.jsonl", "a.jsonl"]
    one_error(bounded(*args, cwd=work, tui=True),
              "too large" if damage == "big-step" else "does not carry")
    assert snapshot(work) == before


# -- 11. smaller --------------------------------------------------------------------------------
def test_an_operator_error_quotes_a_short_value(work):
    for body in ("[operator]\nfragile = [" + ", ".join(["1"] * 200_000) + "]\n",
                 "[[prefer]]\nwhen_type = \"" + "T" * 200_000 + "\"\nprefer = \"retry\"\n"):
        (work / "o.toml").write_text(body)
        line = one_error(bounded("run", "--task", TASK, "-q", "--no-session", "--operator",
                                 "o.toml", cwd=work), "operator file")
        assert len(line) < 400, len(line)


def test_hecg_sessions_says_when_it_skips_an_unreadable_folder(work):
    (work / "d" / "locked").mkdir(parents=True)
    shutil.copy(EXAMPLE, work / "d" / "a.jsonl")
    os.chmod(work / "d" / "locked", 0)
    try:
        proc = bounded("sessions", "d", cwd=work)
    finally:
        os.chmod(work / "d" / "locked", 0o755)
    if os.geteuid() == 0:
        pytest.skip("root reads every folder")
    assert proc.returncode == 0, proc.stderr
    assert "locked" in proc.stdout and "cannot read the folder" in proc.stdout
