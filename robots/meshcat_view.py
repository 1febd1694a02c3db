"""The tabletop in meshcat: a live mirror of the PyBullet scene, and a replayable HTML export.

:class:`MeshcatView` reads every body's visual shapes from PyBullet (the Panda's meshes,
the table, mug, boxes) once, then mirrors link poses into meshcat at a bounded rate while
the physics runs (the scene calls it every few simulation steps). It also records those
poses (at :data:`FPS` frames per simulated second), and :meth:`MeshcatView.export_html`
writes them as a self-contained meshcat animation: one HTML file that replays the session
in any browser, with no server.

meshcat serves on 127.0.0.1 only: :func:`start_server` runs meshcat's server through
:mod:`robots._meshcat_server`, whose web server and ZMQ socket both listen on the loopback
interface (meshcat's own ``Visualizer()`` would listen on every interface). A view that
started its own server shuts it down in :meth:`MeshcatView.close` (also as a context
manager); one handed a visualizer leaves it to its owner.

Examples
--------
>>> from robots.env import TabletopEnv
>>> env = TabletopEnv("pick_place", seed=1)
>>> with MeshcatView(env.scene) as view:          # starts a meshcat server on 127.0.0.1
...     _ = [env.execute(a) for a in env.plan_actions()[:2]]
...     n = view.export_html("/tmp/hecg-tabletop-doctest.html")
>>> n > 10                                          # frames recorded while it moved
True
>>> env.close()
"""

from __future__ import annotations

import atexit
import os
import selectors
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from meshcat import Visualizer
from meshcat.visualizer import ViewerWindow

from robots.quiet import quiet_stdout

with quiet_stdout():
    import pybullet as p

FPS = 30
STEPS_PER_FRAME = 8          # 240 Hz physics / 8 = 30 frames per simulated second
ROOT = "tabletop"
CAMERA = [0.75, 0.55, 0.45]   # the view's camera, relative to the table's middle (y up)
START_TIMEOUT_S = 30.0        # the server prints its addresses within this, or is given up


def _matrix(pos, orn) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    m[:3, 3] = pos
    return m


def _rgb(rgba) -> int:
    r, g, b = (int(round(255 * max(0.0, min(1.0, c)))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b


def start_server(timeout: float = START_TIMEOUT_S):
    """A meshcat ``Visualizer`` with its own server, listening on 127.0.0.1 only.

    The server is a child process (``vis.window.server_proc``) running
    :mod:`robots._meshcat_server`; kill it to stop it (:meth:`MeshcatView.close` does for a
    view that started it, and it is killed at exit).

    Raises
    ------
    EnvSetupError
        The server did not print its addresses within ``timeout`` seconds, or exited.
    """
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    errors = tempfile.TemporaryFile()
    proc = subprocess.Popen([sys.executable, "-u", "-m", "robots._meshcat_server"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=errors,
                            env=env, start_new_session=True)
    try:
        zmq_url, web_url = _server_urls(proc, errors, timeout)
    except BaseException:
        _kill(proc)
        raise
    finally:
        errors.close()
        proc.stdout.close()
    atexit.register(_kill, proc)
    return Visualizer(window=_Window(proc, zmq_url, web_url))


def _server_urls(proc, errors, timeout: float) -> tuple[str, str]:
    """The ``zmq_url=`` and ``web_url=`` lines the server prints first."""
    from hecg.exceptions import EnvSetupError

    deadline = time.monotonic() + timeout
    out = b""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while out.count(b"\n") < 2:
            left = deadline - time.monotonic()
            chunk = os.read(proc.stdout.fileno(), 4096) if left > 0 and sel.select(left) \
                else None
            if chunk is None:
                raise EnvSetupError(f"the meshcat server did not start within {timeout:g} s")
            if not chunk:
                errors.seek(0)
                lines = errors.read().decode("utf-8", "replace").strip().splitlines()
                why = lines[-1] if lines else f"exit status {proc.wait()}"
                raise EnvSetupError(f"the meshcat server exited before it listened: {why}")
            out += chunk
    found = dict(line.partition("=")[::2] for line in out.decode().splitlines() if "=" in line)
    if not {"zmq_url", "web_url"} <= found.keys():
        raise EnvSetupError("the meshcat server did not say where it listens")
    return found["zmq_url"].strip(), found["web_url"].strip()


def _kill(proc) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


class _Window(ViewerWindow):
    """meshcat's window onto a server started here (its addresses already known)."""

    def __init__(self, proc, zmq_url: str, web_url: str):
        self.server_proc, self.zmq_url, self.web_url = proc, zmq_url, web_url
        self.connect_zmq()


class MeshcatView:
    """Mirror a :class:`~robots.scene.TabletopScene` into meshcat.

    Parameters
    ----------
    scene : the scene to mirror (its physics steps call :meth:`tick`).
    vis : a meshcat visualizer to draw into; ``None`` starts a server on 127.0.0.1
        (:func:`start_server`).
    max_rate_hz : live updates per wall-clock second at most.
    record : keep frames for :meth:`export_html`.
    meshes : ``visual`` (the Panda's coloured meshes, about 11 MB in an export) or
        ``collision`` (its light collision meshes, grey: small exports for notebooks).
    """

    def __init__(self, scene, vis=None, max_rate_hz: float = 30.0, record: bool = True,
                 meshes: str = "visual"):
        if meshes not in ("visual", "collision"):
            from hecg.exceptions import ConfigError

            raise ConfigError(f"meshes must be visual or collision, not {meshes!r}")
        self.scene = scene
        self.meshes = meshes
        self._owns = vis is None
        if vis is None:
            vis = start_server()
            atexit.register(self.close)      # never leave a server behind
        self.vis = vis
        self.max_rate_hz = max_rate_hz
        self.record = record
        self.frames: list[dict[str, np.ndarray]] = []
        self._last = 0.0
        self._tick = 0
        self._links: list[tuple[str, int, int, np.ndarray]] = []   # path, body, link, local
        self._load()
        self.update(force=True)
        scene.watchers.append(self.tick)

    # -- geometry ---------------------------------------------------------------------------
    def _load(self) -> None:
        import meshcat.geometry as g

        c = self.scene.c
        self.vis[ROOT].delete()
        # look at the table from beyond its far corner (meshcat's camera frame is y-up)
        self.vis["/Cameras/default"].set_transform(_matrix((0.45, 0.0, 0.0), (0, 0, 0, 1)))
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", CAMERA)
        names = {b.uid: b.name for b in self.scene.bodies.values()}
        names[self.scene.robot] = "panda"
        for uid, name in names.items():
            for k, shape in enumerate(c.getVisualShapeData(uid)):
                link, gtype, dims, mesh, lpos, lorn, rgba = (shape[1], shape[2], shape[3],
                                                             shape[4], shape[5], shape[6],
                                                             shape[7])
                mesh = mesh.decode() if isinstance(mesh, bytes) else str(mesh)
                if self.meshes == "collision" and mesh.endswith(".dae"):
                    light = mesh.replace("/visual/", "/collision/")[:-4] + ".stl"
                    if Path(light).is_file():
                        mesh, rgba = light, (0.82, 0.82, 0.84, 1.0)
                geom = self._geometry(g, gtype, dims, mesh)
                if geom is None:
                    continue
                path = f"{ROOT}/{name}/{link}/{k}"
                if gtype == p.GEOM_MESH and mesh.endswith(".dae"):
                    material = None          # the mesh brings its own colours
                else:
                    material = g.MeshLambertMaterial(color=_rgb(rgba), opacity=rgba[3])
                self.vis[path].set_object(geom, material) if material else \
                    self.vis[path].set_object(geom)
                local = _matrix(lpos, lorn)
                if gtype == p.GEOM_CYLINDER:      # meshcat's cylinders stand along y
                    local = local @ np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0],
                                              [0, 0, 0, 1.0]])
                self._links.append((path, uid, link, local))

    @staticmethod
    def mesh_files(scene, meshes: str = "visual") -> list[Path]:
        """The mesh files a view of ``scene`` with ``meshes`` draws (each once): what makes
        an export large (an export holds each file whole)."""
        c = scene.c
        uids = [b.uid for b in scene.bodies.values()] + [scene.robot]
        found: dict[str, Path] = {}
        for uid in uids:
            for shape in c.getVisualShapeData(uid):
                mesh = shape[4].decode() if isinstance(shape[4], bytes) else str(shape[4])
                if shape[2] != p.GEOM_MESH:
                    continue
                if meshes == "collision" and mesh.endswith(".dae"):
                    light = mesh.replace("/visual/", "/collision/")[:-4] + ".stl"
                    mesh = light if Path(light).is_file() else mesh
                if Path(mesh).is_file():
                    found.setdefault(mesh, Path(mesh))
        return list(found.values())

    @staticmethod
    def _geometry(g, gtype, dims, mesh):
        if gtype == p.GEOM_BOX:
            return g.Box(list(dims))
        if gtype == p.GEOM_CYLINDER:
            return g.Cylinder(dims[0], dims[1])
        if gtype == p.GEOM_SPHERE:
            return g.Sphere(dims[0])
        if gtype == p.GEOM_MESH:
            fname = mesh
            if fname.endswith(".dae"):
                return g.DaeMeshGeometry.from_file(fname)
            if fname.endswith(".stl"):
                return g.StlMeshGeometry.from_file(fname)
            if fname.endswith(".obj"):
                return g.ObjMeshGeometry.from_file(fname)
        return None

    # -- poses ------------------------------------------------------------------------------
    def poses(self) -> dict[str, np.ndarray]:
        """The world transform of every visual shape now (PyBullet's inertial frames)."""
        c = self.scene.c
        out = {}
        for path, uid, link, local in self._links:
            if link < 0:
                pos, orn = c.getBasePositionAndOrientation(uid)
            else:
                st = c.getLinkState(uid, link, computeForwardKinematics=True)
                pos, orn = st[0], st[1]      # visual frames are given relative to these
            out[path] = _matrix(pos, orn) @ local
        return out

    def tick(self) -> None:
        """Called by the scene's physics; records and (rate-limited) redraws."""
        self._tick += 1
        if self._tick % STEPS_PER_FRAME:
            return
        self.update()

    def update(self, force: bool = False) -> None:
        now = time.monotonic()
        live = force or now - self._last >= 1.0 / self.max_rate_hz
        if not (live or self.record):
            return
        poses = self.poses()
        if self.record:
            self.frames.append(poses)
        if live:
            self._last = now
            for path, m in poses.items():
                self.vis[path].set_transform(m)

    # -- export -----------------------------------------------------------------------------
    def animation_html(self) -> str:
        """The recorded frames as a self-contained meshcat animation (HTML text)."""
        from meshcat.animation import Animation

        anim = Animation(default_framerate=FPS)
        for i, poses in enumerate(self.frames or [self.poses()]):
            with anim.at_frame(self.vis, i) as frame:
                for path, m in poses.items():
                    frame[path].set_transform(m)
        self.vis.set_animation(anim, play=True, repetitions=0)
        return self.vis.static_html()

    def export_html(self, path: str | Path) -> int:
        """Write :meth:`animation_html` to ``path``; returns the number of frames.

        The file is written whole or not at all (a temporary file, fsync, rename), and a
        session or annotation file at ``path`` is never replaced (a one-line
        :class:`~hecg.exceptions.ConfigError`).
        """
        from hecg.exceptions import ConfigError
        from hecg.io.safeio import atomic_write

        atomic_write(path, self.animation_html(), error=ConfigError)
        return max(1, len(self.frames))

    # -- lifetime ---------------------------------------------------------------------------
    def close(self) -> None:
        """Stop mirroring; shut the meshcat server down if this view started it."""
        if self.tick in self.scene.watchers:
            self.scene.watchers.remove(self.tick)
        if self._owns:
            proc = getattr(self.vis.window, "server_proc", None)
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
            try:
                self.vis.window.zmq_socket.close(linger=0)
            except Exception:  # noqa: BLE001 - the socket may already be gone
                pass
            self._owns = False
            atexit.unregister(self.close)

    def embed_html(self, height: int = 420) -> str:
        """The recorded animation in an ``<iframe srcdoc>`` (for a notebook cell)."""
        from meshcat.visualizer import srcdoc_escape

        return (f'<iframe srcdoc="{srcdoc_escape(self.animation_html())}" width="100%" '
                f'height="{height}px" style="border: none"></iframe>')

    def __enter__(self) -> MeshcatView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def url(self) -> str:
        return self.vis.url()


class MeshcatObserver:
    """An executor observer that redraws the view after every step (it never steers)."""

    def __init__(self, view: MeshcatView):
        self.view = view

    def on_step(self, event, executor) -> None:
        self.view.update(force=True)


__all__ = ["MeshcatView", "MeshcatObserver", "FPS"]
