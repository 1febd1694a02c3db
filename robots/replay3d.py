"""A recorded tabletop session as a self-contained meshcat animation (HTML).

The session is replayed from its log (:class:`hecg.research.replay.SessionReplayer`: the same environment,
seed and plan graph, every world-state hash checked) with a :class:`MeshcatView` recording
the scene, then written out: one HTML file that plays the episode in any browser.

    python -m robots.replay3d sessions/RUN.jsonl --out RUN.html [--meshes auto|visual|collision]

The file holds every mesh whole: the Panda's coloured visual meshes alone make about 14 MB
of HTML, its grey collision meshes well under 1 MB. ``--meshes auto`` (the default) takes the
visual meshes while they would make no more than :data:`LARGE_MB` of the file and the
collision meshes otherwise, and says so; ``--meshes visual`` insists on the coloured ones.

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

#: the megabytes of meshes in a file above which ``--meshes auto`` takes the collision ones
LARGE_MB = 5.0
#: how much larger a mesh is in the file than on disk (base64 in the HTML)
EMBEDDED = 4 / 3


def mesh_megabytes(scene, meshes: str) -> float:
    """About how many megabytes the meshes of ``scene`` drawn as ``meshes`` make in a file."""
    from robots.meshcat_view import MeshcatView

    return EMBEDDED * sum(f.stat().st_size for f in MeshcatView.mesh_files(scene, meshes)) / 1e6


def choose_meshes(scene, meshes: str = "auto", note=None) -> str:
    """``meshes``, or for ``auto`` the visual meshes unless they would make more than
    :data:`LARGE_MB` of the file (then the collision ones, told to ``note``)."""
    if meshes != "auto":
        return meshes
    visual = mesh_megabytes(scene, "visual")
    if visual <= LARGE_MB:
        return "visual"
    if note is not None:
        note(f"the visual meshes would make about {visual:.0f} MB of the file: writing the "
             f"collision meshes ({mesh_megabytes(scene, 'collision'):.1f} MB; "
             "--meshes visual for the coloured ones)")
    return "collision"


def export_session(session: str | Path, out: str | Path, meshes: str = "auto",
                   note=None) -> int:
    """Replay ``session`` (checking every state hash) and export it; returns the frames.

    ``meshes``: ``visual``, ``collision`` or ``auto`` (:func:`choose_meshes`; what it chose
    is told to ``note``)."""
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
        meshes = choose_meshes(env.scene, meshes, note)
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
    p.add_argument("--meshes", choices=("auto", "visual", "collision"), default="auto",
                   help="the Panda's coloured visual meshes (about 14 MB of HTML) or its "
                        f"light collision meshes; auto (default): visual up to {LARGE_MB:g} MB "
                        "of meshes, else collision")
    args = p.parse_args(argv)
    try:
        n = export_session(args.session, args.out, args.meshes,
                           note=lambda text: sys.stderr.write(f"robots.replay3d: {text}\n"))
    except HECGError as exc:
        sys.stderr.write(f"robots.replay3d: error: {exc}\n")
        return exc.exit_code
    print(f"{args.out}: {n} frames, {args.out.stat().st_size / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
