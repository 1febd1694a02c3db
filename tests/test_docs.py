"""Every code block and command that README.md and the pages of ``docs/`` show, run.

The convention (written out for authors in ``docs/writing-docs.md``):

- A ``python`` block is executed. The blocks of one page run in order in one namespace, in a
  fresh folder of that page (so a later block sees what an earlier one made).
- A ``console`` (or ``bash``, ``sh``, ``shell``) block holds commands as lines that start
  with ``$ ``; they run through bash, in order, in the same folder, through the installed
  ``hecg`` and ``python``. A command passes when it exits 0 or 1 (``hecg run``: goals not
  reached; ``hecg diff``: the sessions part) and prints no traceback; one that ends in
  ``# exit N`` must exit N, and with N = 2 print the one ``hecg: error:`` line.
- ``hecg bench`` runs small: the first seed of ``--seeds``, the first of ``--fault-rates``
  and of ``--threshold-scale``, at most 2 tasks (``--limit``), one worker.
- A ``json`` block must parse, a ``toml`` block too.
- A block that cannot run here (it installs, needs an Ollama server or a terminal, takes
  minutes) is marked by the line ``<!-- docs-test: skip REASON -->`` just before it;
  :func:`test_skipped_blocks_are_listed` lists them with their reasons. A shell block with no
  ``$ `` line and no mark is an error: every command shown is either run or listed.
- Every link of README.md resolves: a relative file exists, an anchor names a heading.

The page's folder holds ``benchmarks`` (a link to the repository's) and a copy of
``sessions/examples``, as a checkout's root would.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = {"console", "bash", "sh", "shell"}
SKIP = re.compile(r"^<!--\s*docs-test:\s*skip\b(.*?)-->\s*$")
FENCE = re.compile(r"^(```+|~~~+)\s*([^\s`]*)")
BENCH_LIMIT = 2


@dataclass
class Block:
    page: Path
    line: int            # 1-based line of the opening fence
    lang: str
    text: str
    skip: str | None     # the reason, when marked

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks(page: Path) -> list[Block]:
    """The fenced blocks of a Markdown page, with the skip mark before each, if any."""
    lines = page.read_text(encoding="utf-8").split("\n")
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        fence, lang = m.group(1), m.group(2).lower()
        j = i + 1
        while j < len(lines) and not lines[j].startswith(fence):
            j += 1
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = SKIP.match(lines[k].strip()) if k >= 0 else None
        skip = (mark.group(1).strip() or "") if mark else None
        out.append(Block(page, i + 1, lang, "\n".join(lines[i + 1:j]), skip))
        i = j + 1
    return out


def commands(block: Block) -> list[str]:
    """The ``$ `` lines of a shell block, continuation lines joined."""
    cmds: list[str] = []
    lines = block.text.split("\n")
    n = 0
    while n < len(lines):
        line = lines[n]
        if line.startswith("$ "):
            cmd = line[2:]
            while cmd.endswith("\\") and n + 1 < len(lines):
                n += 1
                cmd = cmd[:-1] + " " + lines[n].strip()
            cmds.append(cmd)
        n += 1
    return cmds


def _first(value: str) -> str:
    first = value.split(",")[0]
    return first.split("-")[0] if re.fullmatch(r"\d+-\d+", first) else first


def small(cmd: str) -> str:
    """``cmd`` at the docs test's size: a bench of a few tasks, one seed, one worker."""
    cmd = re.sub(r"^\.venv/bin/", "", cmd)
    words = shlex.split(cmd, comments=True)
    if words[:2] != ["hecg", "bench"]:
        return cmd
    out, i, limited = [], 0, False
    while i < len(words):
        w = words[i]
        if w in ("--seeds", "--fault-rates", "--threshold-scale") and i + 1 < len(words):
            out += [w, _first(words[i + 1])]
            i += 2
            continue
        if w == "--limit" and i + 1 < len(words):
            out += [w, str(min(int(words[i + 1]), BENCH_LIMIT))]
            limited = True
            i += 2
            continue
        if w == "--workers" and i + 1 < len(words):
            out += [w, "1"]
            i += 2
            continue
        out.append(w)
        i += 1
    if not limited:
        out += ["--limit", str(BENCH_LIMIT)]
    return shlex.join(out)


def expected_exit(cmd: str) -> int | None:
    m = re.search(r"#\s*exit\s+(\d+)\s*$", cmd)
    return int(m.group(1)) if m else None


def _workdir(tmp: Path) -> Path:
    (tmp / "sessions").mkdir()
    shutil.copytree(ROOT / "sessions" / "examples", tmp / "sessions" / "examples")
    (tmp / "benchmarks").symlink_to(ROOT / "benchmarks")
    (tmp / "results").mkdir()
    return tmp


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = f"{ROOT}{os.pathsep}{env.get('PYTHONPATH', '')}".rstrip(os.pathsep)
    env["MPLBACKEND"] = "Agg"
    env.pop("OLLAMA_HOST", None)
    return env


def run_command(cmd: str, cwd: Path, where: str) -> None:
    want = expected_exit(cmd)
    line = small(cmd)
    proc = subprocess.run(["bash", "-c", line], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=300, stdin=subprocess.DEVNULL)
    said = f"{where}: `{line}` exited {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, said
    if want is None:
        assert proc.returncode in (0, 1), said
    else:
        assert proc.returncode == want, said
        if want == 2:
            errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("hecg: error:")]
            assert len(errors) == 1, said


def run_page(page: Path, tmp: Path, monkeypatch) -> int:
    """Run the blocks of one page; the number of blocks run or checked."""
    cwd = _workdir(tmp)
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict = {"__name__": "__docs__"}
    ran = 0
    for b in blocks(page):
        if b.skip is not None:
            continue
        if b.lang in ("python", "py"):
            exec(compile(b.text, b.where, "exec"), namespace)
            ran += 1
        elif b.lang in SHELL:
            cmds = commands(b)
            assert cmds, (f"{b.where}: a shell block with no `$ ` command line: write its "
                          "commands as `$ ...` or mark it `<!-- docs-test: skip REASON -->`")
            for cmd in cmds:
                run_command(cmd, cwd, b.where)
            ran += 1
        elif b.lang == "json":
            json.loads(b.text)
            ran += 1
        elif b.lang == "toml":
            tomllib.loads(b.text)
            ran += 1
    return ran


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_page_blocks_run(page, tmp_path, monkeypatch):
    run_page(page, tmp_path, monkeypatch)


def test_skipped_blocks_are_listed(capsys):
    skipped = [b for p in PAGES for b in blocks(p) if b.skip is not None]
    for b in skipped:
        assert b.skip, f"{b.where}: a skipped block says why (`<!-- docs-test: skip REASON -->`)"
    with capsys.disabled():
        print(f"\n{len(skipped)} code blocks of the docs are not run here:")
        for b in skipped:
            print(f"  {b.where} ({b.lang or 'text'}): {b.skip}")


def test_every_shell_block_is_run_or_marked():
    bad = [b.where for p in PAGES for b in blocks(p)
           if b.lang in SHELL and b.skip is None and not commands(b)]
    assert bad == [], f"shell blocks with no `$ ` command and no skip mark: {bad}"


# --- README links -------------------------------------------------------------------------

LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def github_slug(heading: str) -> str:
    """The anchor GitHub makes of a heading."""
    text = re.sub(r"[`*_]|<[^>]+>", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    found, seen = set(), {}
    in_code = False
    for line in page.read_text(encoding="utf-8").split("\n"):
        if FENCE.match(line):
            in_code = not in_code
        if in_code or not line.startswith("#"):
            continue
        slug = github_slug(line.lstrip("#"))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def readme_links() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    return LINK.findall(text)


def test_github_slug():
    assert github_slug("Set up") == "set-up"
    assert github_slug("The workbench: `hecg-tui`") == "the-workbench-hecg-tui"
    assert github_slug("Manipulation: the tabletop (robots/)") == "manipulation-the-tabletop-robots"


def test_every_readme_link_resolves():
    links = readme_links()
    assert links, "README.md has no links"
    broken = []
    for target in links:
        if re.match(r"^[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        file = (ROOT / path) if path else ROOT / "README.md"
        if not file.exists():
            broken.append(f"{target}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target}: no heading with that anchor")
    assert broken == []


def test_small_bench_commands():
    assert small("hecg bench --tasks t.txt --seeds 1-20 --fault-rates 0.05,0.15 --workers 2") \
        == "hecg bench --tasks t.txt --seeds 1 --fault-rates 0.05 --workers 1 --limit 2"
    assert small("hecg bench --limit 10 --seeds 0-2") == "hecg bench --limit 2 --seeds 0"
    assert small(".venv/bin/hecg run --task 27_2") == "hecg run --task 27_2"
    assert expected_exit("hecg run --task nope   # exit 2") == 2


# --- the CI command -----------------------------------------------------------------------

CHECKS = re.compile(r"ruff check .*? sphinx-build [^\n`]*")


def test_the_ci_command_is_the_one_the_docs_show():
    """``.ci/run``, README.md and the getting-started page run the same lint, tests and build
    (the install step differs only by pip's ``-q``)."""
    shown = {f: CHECKS.findall((ROOT / f).read_text(encoding="utf-8"))
             for f in (".ci/run", "README.md", "docs/getting-started.md")}
    assert all(len(found) == 1 for found in shown.values()), shown
    assert len({found[0].strip() for found in shown.values()}) == 1, shown
