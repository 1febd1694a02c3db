"""Acceptance 1 in a real browser: JupyterLab serves notebook 01, headless Chromium runs all
its cells, then presses the widget's buttons the way a person does (step, run, the
escalation form's answer, run) until the task is done. On the way, the plan graph drawn
below the panels changes as steps are taken: its picture, the node statuses written beside
it, and the status colours in the picture as the browser shows it.

Needs ``chromium`` and ``chromedriver`` on the PATH and the ``selenium`` package (CI
installs all three); skipped without them.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from hecg.research.graph_draw import STATUS_COLOUR

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                       reason="needs chromium and chromedriver on the PATH"),
]


def _pixels(png: bytes, colour: str, tolerance: int = 6) -> int:
    """How many pixels of a screenshot have ``colour`` (``#rrggbb``), give or take."""
    from PIL import Image

    want = tuple(int(colour[i:i + 2], 16) for i in (1, 3, 5))
    img = Image.open(io.BytesIO(png)).convert("RGB")
    return sum(n for n, px in img.getcolors(img.width * img.height)
               if all(abs(a - b) <= tolerance for a, b in zip(px, want, strict=True)))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _until(cond, timeout: float, what: str):
    t = time.monotonic()
    while time.monotonic() - t < timeout:
        try:
            got = cond()
        except Exception:       # the page is still being built: ask again
            got = None
        if got:
            return got
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def lab(tmp_path):
    port, token = _free_port(), "hecg-test"
    # a copy: JupyterLab's autosave and checkpoints never touch the committed notebook
    root = tmp_path / "lab"
    (root / "notebooks").mkdir(parents=True)
    shutil.copy(ROOT / "notebooks" / "01_quickstart.ipynb", root / "notebooks")
    env = dict(os.environ, HECG_NOTEBOOK_SESSIONS=str(tmp_path / "sessions"),
               JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "workspaces"),
               JUPYTER_RUNTIME_DIR=str(tmp_path / "runtime"))
    log = open(tmp_path / "lab.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}",
         "--ServerApp.ip=127.0.0.1", f"--ServerApp.token={token}",
         f"--ServerApp.root_dir={root}", "--LabApp.expose_app_in_browser=True",
         "--allow-root"], env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        _until(lambda: urllib.request.urlopen(f"{base}/api/status?token={token}").status == 200,
               60, "the Jupyter server")
        yield base, token, tmp_path / "sessions"
    finally:
        proc.terminate()
        proc.wait(20)
        log.close()


def test_quickstart_in_jupyterlab_is_stepped_to_the_end_in_the_widget(lab):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    base, token, sessions = lab
    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1400,1800"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    kernel_idle = ("const w = window.jupyterapp.shell.currentWidget; const k = w && "
                   "w.sessionContext.session && w.sessionContext.session.kernel; "
                   "return !!k && k.status === 'idle'")
    try:
        drv.get(f"{base}/lab/tree/notebooks/01_quickstart.ipynb?token={token}")
        _until(lambda: drv.execute_script(kernel_idle), 120, "the kernel")
        drv.execute_script("window.jupyterapp.commands.execute('notebook:run-all-cells')")
        _until(lambda: len(drv.find_elements(By.CSS_SELECTOR, ".jp-Cell .widget-vbox")) >= 2,
               180, "the two steppers")
        _until(lambda: drv.execute_script(kernel_idle), 180, "Run All to finish")
        errors = drv.find_elements(By.CSS_SELECTOR, ".jp-OutputArea-output[data-mime-type="
                                                    "'application/vnd.jupyter.error']")
        assert errors == [], [e.text[:300] for e in errors]
        widget = drv.find_elements(By.CSS_SELECTOR, ".jp-Cell .widget-vbox")[0]

        def press(label: str) -> None:
            b = next(b for b in widget.find_elements(By.CSS_SELECTOR, "button")
                     if b.text.strip() == label and b.is_displayed())
            drv.execute_script("arguments[0].scrollIntoView({block: 'center'})", b)
            b.click()

        def status() -> dict[str, str]:
            return {c.get_attribute("data-col"): c.text
                    for c in widget.find_elements(By.CSS_SELECTOR, "table.hecg-status td")}

        def drawn() -> tuple[dict[str, str], str, bytes]:
            """The node statuses beside the plan graph, its picture's source and pixels."""
            data = widget.find_element(By.CSS_SELECTOR, "div.hecg-graph-status")
            img = widget.find_element(By.CSS_SELECTOR, "img.hecg-graph-image")
            drv.execute_script("arguments[0].scrollIntoView({block: 'start'})", img)
            return (json.loads(data.get_attribute("data-statuses")), img.get_attribute("src"),
                    img.screenshot_as_png)

        def changed(before):
            now = drawn()
            return now if now[0] != before[0] and now[1] != before[1] else None

        assert status()["state"] == "RUNNING" and status()["steps"] == "0"
        first = drawn()
        assert first[0]["n0"] == "current" and "ok" not in first[0].values()
        assert _pixels(first[2], STATUS_COLOUR["current"]) > 0
        assert _pixels(first[2], STATUS_COLOUR["ok"]) == 0
        press("step")
        _until(lambda: status()["steps"] == "1", 30, "one step")
        second = _until(lambda: changed(first), 30, "the plan graph redrawn")
        assert second[0]["n0"] == "ok" and second[0]["n1"] == "current"
        assert _pixels(second[2], STATUS_COLOUR["ok"]) > 0      # n0 drawn green now
        press("run")
        _until(lambda: status()["state"] == "AWAITING_HUMAN", 60, "the escalation")
        third = _until(lambda: changed(second), 30, "the plan graph at the escalation")
        assert "awaiting" in third[0].values()
        assert _pixels(third[2], STATUS_COLOUR["awaiting"]) > 0
        form = _until(lambda: [e for e in widget.find_elements(By.CSS_SELECTOR,
                                                               "pre.hecg-escalation")
                               if e.is_displayed()], 30, "the escalation form")
        assert "hardware fault" in form[0].text
        press("answer")                       # the form's first answer: retry
        _until(lambda: status()["state"] == "RUNNING", 30, "the answer")
        press("run")
        _until(lambda: status()["state"] == "DONE", 60, "the end of the task")
        goal = widget.find_element(By.CSS_SELECTOR, "pre.hecg-goal").text
        assert "reached" in goal
    finally:
        drv.quit()
    # the widget's episode and the one driven from code, each answered once by a human
    files = sorted(sessions.glob("*-27_2-full-s4*.jsonl"))
    assert len(files) == 2
    for f in files:
        lines = [json.loads(ln) for ln in f.read_text().splitlines()]
        assert lines[-1]["type"] == "footer" and lines[-1]["status"] == "DONE"
        answers = [r["event"]["answer"] for r in lines
                   if r.get("type") == "step" and r["event"]["kind"] == "human"]
        assert answers == [{"kind": "retry", "by": "human"}]
