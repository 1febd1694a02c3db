"""A recorded tabletop session as a self-contained meshcat animation (HTML).

The session is replayed from its log (:class:`hecg.research.replay.SessionReplayer`: the same environment,
seed and plan graph, every world-state hash checked) with a :class:`MeshcatView` recording
the scene, then written out: one HTML file that plays the episode in any browser.

    python -m robots.replay3d sessions/RUN.jsonl --out RUN.html [--meshes collision]

Examples
--------
>>> import tempfile, pathlib
>>> from hecg.episodes.episode import EpisodeConfig, run_episode
>>> tmp = pathlib.Path(tempfile.mkdtemp())
>>> res = run_episode(EpisodeConfig("pick_place", seed=1, env="tabletop"), session_dir=tmp)
>>> export_session(res.session, tmp / "run.html", meshes="collision") > 50
True
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hecg.exceptions import ConfigError, HECGError


def export_session(session: str | Path, out: str | Path, meshes: str = "visual") -> int:
    """Replay ``session`` (checking every state hash) and export it; returns the frames."""
    from hecg.research.replay import SessionReplayer
    from robots.env import TabletopEnv
    from robots.meshcat_view import MeshcatView

    r = SessionReplayer.open(session)
    env = r.executor.env
    from hecg.envs.world_env import WorldEnv

    while isinstance(env, WorldEnv):        # a world profile's clock around the tabletop
        env = env.env
    if not isinstance(env, TabletopEnv):
        raise ConfigError(f"{session} is not a tabletop session (its environment has no scene)")
    try:
        with MeshcatView(env.scene, meshes=meshes) as view:
            for _ in r.events(check=True):
                pass
            try:
                return view.export_html(out)
            except OSError as exc:
                raise ConfigError(f"cannot write {out}: {exc.strerror}") from None
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m robots.replay3d", description=__doc__.split(
        "\n\n")[0])
    p.add_argument("session", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--meshes", choices=("visual", "collision"), default="visual")
    args = p.parse_args(argv)
    try:
        n = export_session(args.session, args.out, args.meshes)
    except HECGError as exc:
        sys.stderr.write(f"robots.replay3d: error: {exc}\n")
        return exc.exit_code
    print(f"{args.out}: {n} frames")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
