"""``python -m robots.replay3d``: the file's size decides the meshes (the real command on a
real tabletop session)."""

from __future__ import annotations

import subprocess
import sys

from hecg.episodes.episode import EpisodeConfig, make_env, run_episode
from robots.replay3d import LARGE_MB, choose_meshes, mesh_megabytes
from tests.hecg.cli_helpers import hecg_env


def _scene(env):
    while not hasattr(env, "scene"):     # a world profile's clock around the tabletop
        env = env.env
    return env.scene


def test_auto_takes_the_collision_meshes_when_the_visual_ones_are_large():
    env = make_env(EpisodeConfig("pick_place", env="tabletop"))
    try:
        scene = _scene(env)
        visual, collision = mesh_megabytes(scene, "visual"), mesh_megabytes(scene, "collision")
        assert visual > LARGE_MB > collision       # the Panda's coloured meshes are large
        told = []
        assert choose_meshes(scene, "auto", told.append) == "collision"
        assert len(told) == 1 and f"about {visual:.0f} MB" in told[0]
        assert choose_meshes(scene, "visual", told.append) == "visual" and len(told) == 1
    finally:
        env.close()


def test_default_export_is_small_and_says_why(tmp_path):
    res = run_episode(EpisodeConfig("pick_place", seed=1, env="tabletop"), session_dir=tmp_path)
    out = tmp_path / "run.html"
    p = subprocess.run([sys.executable, "-m", "robots.replay3d", res.session, "--out", out],
                       cwd=tmp_path, env=hecg_env(), capture_output=True, text=True,
                       timeout=300, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stderr
    size = out.stat().st_size / 1e6
    assert size < LARGE_MB, size                   # 15.4 MB with the visual meshes
    assert "writing the collision meshes" in p.stderr and "--meshes visual" in p.stderr
    assert p.stdout.strip().endswith(f"{size:.1f} MB")
