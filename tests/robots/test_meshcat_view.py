"""The meshcat view: served on 127.0.0.1, shut down by its owner, and an exported HTML
animation that headless Chromium renders with the mug in it (checked by pixels)."""

from __future__ import annotations

import shutil
import time

import numpy as np
import pytest

from hecg.core.environment import Action
from robots.env import TabletopEnv
from robots.meshcat_view import MeshcatView, start_server
from robots.scene import MUG_RGBA

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "pick.html"
    env = TabletopEnv("pick_place", seed=1)
    try:
        with MeshcatView(env.scene) as view:
            proc = view.vis.window.server_proc
            urls = (view.url, view.vis.window.zmq_url)
            for a in env.plan_actions()[:3]:
                env.execute(a)
            frames = view.export_html(out)
            n_links = len(view._links)
        yield out, frames, urls, proc, n_links
    finally:
        env.close()


def test_the_server_listens_on_localhost_only_and_is_shut_down(exported):
    _, _, (web, zmq), proc, _ = exported
    assert web.startswith("http://127.0.0.1:") and zmq.startswith("tcp://127.0.0.1:")
    assert proc.poll() is not None               # the view that started it stopped it


def test_the_export_is_a_self_contained_animation(exported):
    path, frames, _, _, n_links = exported
    html = path.read_text()
    assert frames > 30                           # recorded while the arm moved
    assert "MeshCat.Viewer" in html and "http" not in html.split("<script>")[0]
    assert n_links >= 12                         # the Panda's links, table, mug, ...


def test_a_view_handed_a_visualizer_mirrors_poses_and_leaves_it_running():
    env = TabletopEnv("noisy_mug", seed=0)
    vis = start_server()
    try:
        view = MeshcatView(env.scene, vis=vis, record=True)
        env.execute(Action("MOVE_TO", (("mug", 10),)))
        assert len(view.frames) > 5
        hand = [p for p, _, link, _ in view._links if link == env.scene.tcp_link - 1]
        assert hand                               # the hand's visual is mirrored
        view.close()
        assert vis.window.server_proc.poll() is None
    finally:
        vis.window.server_proc.kill()
        vis.window.server_proc.wait()
        env.close()


def _red_and_table(png: bytes) -> tuple[int, int]:
    """Mug-coloured and table-coloured pixel counts of a PNG screenshot."""
    import io

    from PIL import Image

    px = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    red = (r > 120) & (g < 0.45 * r) & (b < 0.45 * r)      # the mug's red, lit or shaded
    table = (np.abs(r - 190) < 40) & (np.abs(g - 165) < 40) & (np.abs(b - 128) < 45)
    return int(red.sum()), int(table.sum())


@pytest.mark.slow
@pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                    reason="needs the Debian chromium and chromium-driver packages (.ci/run)")
def test_headless_chromium_renders_the_mug(exported):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    path, *_ = exported
    want = np.array(MUG_RGBA[:3]) * 255
    assert want[0] > 2 * want[1]                             # (the mug is red)
    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--window-size=800,600"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    drv.set_page_load_timeout(120)
    try:
        drv.get(path.as_uri())
        # WebGL under SwiftShader draws when it is ready: look until the scene is there
        counts, t = (0, 0), time.monotonic()
        while time.monotonic() - t < 120:
            counts = _red_and_table(drv.get_screenshot_as_png())
            if counts[0] > 150 and counts[1] > 5000:
                break
            time.sleep(1.0)
    finally:
        drv.quit()
    red, table = counts
    assert red > 150, f"only {red} mug-coloured pixels"
    assert table > 5000, f"only {table} table-coloured pixels"   # and the table around it
