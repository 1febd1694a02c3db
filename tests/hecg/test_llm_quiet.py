"""No library prints to the terminal of hecg: llama.cpp's log goes through its log callback
into logging, shown with --verbose (output captured at the file descriptors, in a
subprocess with pipes)."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from hecg.llm import embedded
from tests.hecg.cli_helpers import hecg, hecg_env

pytestmark = pytest.mark.skipif(not embedded.available(),
                                reason="llama-cpp-python or the packaged model is missing")
LIBRARY = re.compile(r"llama|ggml|gguf|load_tensors|print_info|kv_cache|swa", re.I)
LOAD = ("import sys; from hecg.cli.logs import setup_logging; "
        "setup_logging(sys.argv[1] == 'v'); from hecg.llm.embedded import load; load('gemma3')")


def _load(flag: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", LOAD, flag], cwd=cwd, env=hecg_env(),
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)


def test_llama_cpp_lines_go_to_logging_and_show_only_when_verbose(tmp_path):
    quiet, verbose = _load("q", tmp_path), _load("v", tmp_path)
    assert quiet.returncode == 0 and verbose.returncode == 0, quiet.stderr + verbose.stderr
    assert quiet.stdout == "" and quiet.stderr == ""
    lines = verbose.stderr.splitlines()
    assert len(lines) > 10 and all(ln.startswith("llama_cpp: ") for ln in lines), lines[:5]
    assert any("llama_kv_cache" in ln for ln in lines)     # the line that reached users


@pytest.mark.slow
def test_a_real_llm_run_prints_only_its_own_lines(tmp_path):
    proc = hecg("run", "--task", "27_2", "--planner", "llm", "--llm", "embedded", "--seed",
                "1", "--llm-cache", "off", "--no-session", cwd=tmp_path, timeout=1200)
    assert proc.returncode in (0, 1), proc.stderr
    assert proc.stderr == ""
    assert not [ln for ln in proc.stdout.splitlines() if LIBRARY.search(ln)], proc.stdout
    assert re.search(r"^27_2 full seed 1: state ", proc.stdout, re.M), proc.stdout
