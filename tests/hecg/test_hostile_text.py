"""Names from plan graphs and sessions on the terminal: shown as they are, never obeyed.

Node ids and object names holding Rich markup (``[bold red]kitchen[/]``, a stray ``[/x]``),
an OSC 8 hyperlink, an OSC 0 window title, a C1 CSI (``0x9b``) or ``\\[bold red]X`` go
through the real ``hecg run --graph``, ``hecg replay`` (with and without ``--check``) and
``hecg validate``: no traceback, the documented exit status, no control character in the
output (under a terminal: only the program's own colour codes), every name visible.
"""

from __future__ import annotations

import json
import os
import pty
import re
import select
import subprocess
import time
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rich.console import Console

from hecg.io.termtext import UNSAFE, UNSAFE_BLOCK, line, pad, text, visible, visible_text
from tests.hecg.cli_helpers import hecg, hecg_command, hecg_env, one_error_line
from tests.hecg.hostile import (
    HOSTILE,
    OBJECT,
    TASK,
    assert_no_control,
    assert_shown,
    base_graph,
    hostile_graph,
    rewrite_session,
)

RUN = ["run", "--task", TASK, "--fault-rate", "0.3", "--seed", "1"]


@pytest.fixture(scope="module")
def graph_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("hostile") / "hostile.json"
    path.write_text(json.dumps(hostile_graph(base_graph())))
    return path


@pytest.fixture(scope="module")
def recorded(graph_file, tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    """The session of ``hecg run --graph`` over the hostile graph, and that run's output."""
    root = tmp_path_factory.mktemp("run")
    proc = hecg(*RUN, "--graph", graph_file, "--sessions", "s", cwd=root)
    sessions = sorted((root / "s").glob("*.jsonl"))
    assert len(sessions) == 1, proc.stderr
    return sessions[0], proc


def check_output(proc: subprocess.CompletedProcess, *names: str) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr == "", proc.stderr
    assert_no_control(proc.stdout)
    assert_shown(proc.stdout, *names)


# -- hecg run --graph -----------------------------------------------------------------------
def test_run_graph_prints_hostile_names_as_they_are(recorded):
    _, proc = recorded
    assert proc.returncode == 0, proc.stderr   # the goals are reached: exit 0
    check_output(proc, *HOSTILE, f"<{OBJECT}> (201)")
    # the failing step's edge line names its hostile target too
    assert "edges: *corr/retry->\\x1b]0;title\\x07 p=" in proc.stdout


def test_run_graph_without_session(graph_file, tmp_path):
    proc = hecg(*RUN, "--graph", graph_file, "--no-session", "-q", cwd=tmp_path)
    assert proc.returncode == 0
    check_output(proc, "27_2 full seed 1: state DONE")
    assert list(tmp_path.iterdir()) == []


def read_pty(cmd: list[str], cwd: Path, timeout: float = 120) -> tuple[int, str]:
    """Run ``cmd`` with a terminal as its stdin, stdout and stderr; its exit status and
    everything it wrote."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(cmd, cwd=cwd, stdin=follower, stdout=follower, stderr=follower,
                            env={**hecg_env(), "TERM": "xterm-256color", "COLUMNS": "200"})
    os.close(follower)
    chunks, deadline = [], time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 1.0)
            if not ready:
                if proc.poll() is not None:
                    break
                continue
            try:
                data = os.read(leader, 65536)
            except OSError:     # the other end closed
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(leader)
        if proc.poll() is None:
            proc.kill()
    return proc.wait(timeout=10), b"".join(chunks).decode("utf-8", "replace")


def test_run_graph_on_a_terminal_sends_only_colour_codes(graph_file, tmp_path):
    rc, out = read_pty([*hecg_command(), *RUN, "--graph", str(graph_file), "--no-session"],
                       tmp_path)
    assert rc == 0, out
    assert "Traceback" not in out
    sgr = re.compile(r"\x1b\[[0-9;]*m")
    assert "\x1b[" in out, "no colour at all: not a terminal?"
    rest = sgr.sub("", out).replace("\r\n", "\n")
    assert_no_control(rest)           # no OSC, no BEL, no C1 CSI, no other escape
    assert_shown(rest, *HOSTILE)
    # the markup in names was not read: the node id is shown without any colour around it
    assert "action   [bold red]kitchen[/] [WALK]" in rest


# -- hecg replay ----------------------------------------------------------------------------
@pytest.mark.parametrize("check", [False, True], ids=["print", "check"])
def test_replay_prints_hostile_session(recorded, tmp_path, check):
    session, run = recorded
    before = session.read_bytes()
    proc = hecg("replay", session, *(["--check"] if check else []), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    check_output(proc, *HOSTILE, OBJECT)
    steps = [ln for ln in proc.stdout.splitlines() if ln.startswith("#")]
    assert steps == [ln for ln in run.stdout.splitlines() if ln.startswith("#")]
    assert ("replay check passed" if check else "17 steps; DONE") in proc.stdout
    assert session.read_bytes() == before


def test_replay_of_hostile_notes_and_footer(recorded, tmp_path):
    """Step notes (here of a step-budget step) and the footer's status come from the file too."""
    session, _ = recorded

    def edit(n, ev):
        if n == 0:
            ev["kind"], ev["note"] = "budget", " ".join(HOSTILE)

    crafted = rewrite_session(session, tmp_path / "crafted.jsonl", edit=edit,
                              footer={"status": "\x1b]0;pwned\x07[/x]\x9b2J"})
    before = crafted.read_bytes()
    proc = hecg("replay", crafted, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    check_output(proc, *HOSTILE, "\x1b]0;pwned\x07[/x]\x9b2J")
    assert crafted.read_bytes() == before


def test_replay_check_mismatch_names_hostile_node_in_one_line(recorded, tmp_path):
    session, _ = recorded

    def edit(n, ev):
        if n == 2:
            ev["node"] = "\x1b]0;evil\x07[/x]"

    crafted = rewrite_session(session, tmp_path / "mismatch.jsonl", edit=edit)
    proc = hecg("replay", "--check", crafted, "-q", cwd=tmp_path)
    err = one_error_line(proc)
    assert_no_control(proc.stderr)
    assert "\\x1b]0;evil\\x07[/x]" in err


# -- hecg validate --------------------------------------------------------------------------
def test_validate_hostile_file_name_and_ids(graph_file, tmp_path):
    name = "[bold red]g \x1b]0;t\x07 \x9b1m.json"   # no "/" in a file name
    (tmp_path / name).write_bytes(graph_file.read_bytes())
    proc = hecg("validate", name, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    check_output(proc, f"{name}: valid")


def test_validate_problems_with_hostile_names_are_one_line(tmp_path):
    g = hostile_graph(base_graph())
    g["edges"].append({"source": HOSTILE[2], "target": "\x9b31m\ud800gone", "kind": "main"})
    g["nodes"].append({"id": "\x1b[2J[/x]", "kind": "action"})
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(g))      # the lone surrogate written as \ud800
    before = path.read_bytes()
    for cmd in (["validate", "bad.json"], [*RUN, "--graph", "bad.json", "--no-session"]):
        proc = hecg(*cmd, cwd=tmp_path)
        err = one_error_line(proc)
        assert proc.returncode == 1 if cmd[0] == "validate" else proc.returncode != 0
        assert_no_control(proc.stderr.rstrip("\n"))
        assert proc.stdout == ""
        assert "invalid plan graph" in err
        assert "\\x1b]8;;http://x\\x07link" in err and "\\ud800gone" in err
        assert "\\x1b[2J[/x]" in err
    assert path.read_bytes() == before


# -- errors ---------------------------------------------------------------------------------
def test_bad_argument_is_one_line_without_controls(tmp_path):
    proc = hecg("run", "--task", TASK, "\x1b]0;pwn\x07[/x]", cwd=tmp_path)
    err = one_error_line(proc)
    assert proc.returncode == 2
    assert_no_control(proc.stderr)
    assert "unrecognized arguments: \\x1b]0;pwn\\x07[/x]" in err


def test_missing_session_named_with_controls_is_one_line(tmp_path):
    proc = hecg("replay", "gone\x1b]0;t\x07\x9b2J.jsonl", cwd=tmp_path)
    err = one_error_line(proc)
    assert_no_control(proc.stderr)
    assert "gone\\x1b]0;t\\x07\\x9b2J.jsonl" in err


# -- the functions ---------------------------------------------------------------------------
def render(renderable, color: bool = False) -> str:
    console = Console(file=None, record=True, width=400, color_system="truecolor" if color
                      else None, force_terminal=color, highlight=False, emoji=False)
    with console.capture() as cap:
        console.print(renderable)
    return cap.get()


#: any text, lone surrogates and every control character included
ANY_TEXT = st.text(st.characters(exclude_categories=()), max_size=40)


@settings(max_examples=300, deadline=None)
@given(ANY_TEXT)
def test_visible_leaves_no_control_and_is_stable(s):
    v = visible(s)
    assert UNSAFE.search(v) is None
    assert visible(v) == v                    # made visible once is enough
    assert UNSAFE_BLOCK.search(visible(s, multiline=True)) is None
    if UNSAFE.search(s) is None:
        assert v == s                         # ordinary text is not touched
    v.encode("utf-8")                         # lone surrogates too


@settings(max_examples=200, deadline=None)
@given(ANY_TEXT, ANY_TEXT)
def test_printed_lines_show_the_text_as_it_is(a, b):
    t = line(("#", "bold"), pad(a, 8), " ", (b, "red"))
    assert t.plain == "#" + visible(a).ljust(8) + " " + visible(b)
    out = render(t, color=True)
    assert re.sub(r"\x1b\[[0-9;]*m", "", out) == t.plain + "\n"
    assert render(text(a)) == visible(a) + "\n"


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(ANY_TEXT, st.sampled_from(["", "bold", "red", "dim italic"])),
                max_size=5))
@example([("\x1f", ""), ("\r", "bold")])    # a styled part whose characters a Text drops
def test_visible_text_keeps_each_style_on_its_characters(parts):
    from rich.control import strip_control_codes
    from rich.text import Text

    shown = visible_text(Text.assemble(*parts))
    # a Text drops BEL, BS, VT, FF and CR when made; the rest is made visible
    expected = Text.assemble(*[(visible(strip_control_codes(s)), style) for s, style in parts])
    assert shown.plain == expected.plain
    assert render(shown, color=True) == render(expected, color=True)


def test_hostile_names_stay_literal_in_rich():
    for name in HOSTILE:
        shown = render(line(name))
        assert shown == visible(name) + "\n"
