"""The Franka Panda in Pinocchio: forward kinematics, frame Jacobians, IK, grasp offsets.

The model (immutable, shared) and its data (mutable, one per user) are kept apart, as
Pinocchio intends: :class:`PandaKinematics` holds one ``model`` and makes ``data`` with
``model.createData()``; every call takes the joint vector it works on.

The arm's seven joints are the configuration; the two finger joints are locked (the
gripper opening is the scene's business, not the IK's).

Examples
--------
>>> import numpy as np
>>> kin = PandaKinematics()
>>> kin.nq
7
>>> target = kin.fk(kin.q_home)
>>> sol = kin.ik(target, kin.q_home + 0.05)
>>> sol.converged, sol.position_error < 1e-4
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
TCP_FRAME = "panda_hand_tcp"
# a comfortable configuration above the table, the hand pointing down
Q_HOME = np.array([0.0, -0.829, 0.0, -2.476, 0.0, 1.647, 0.785398])  # tool at (0.30, 0, 0.45)


def share_dir() -> Path:
    """The folder that holds ``example-robot-data`` (the models the wheel installs)."""
    import sysconfig

    for key in ("purelib", "platlib"):
        base = Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share"
        if (base / "example-robot-data").is_dir():
            return base
    from hecg.exceptions import ConfigError

    raise ConfigError("example-robot-data is not installed (pip install example-robot-data)")


def panda_urdf() -> Path:
    """The Panda URDF of ``example-robot-data`` (the same file PyBullet loads)."""
    return share_dir() / "example-robot-data/robots/panda_description/urdf/panda.urdf"


@lru_cache(maxsize=1)
def _arm_model() -> pin.Model:
    full = pin.buildModelFromUrdf(str(panda_urdf()))
    lock = [full.getJointId(n) for n in FINGER_JOINTS]
    return pin.buildReducedModel(full, lock, pin.neutral(full))


def top_down(yaw: float) -> np.ndarray:
    """The rotation of a hand pointing down (tool z to -z), closing axis at ``yaw``.

    >>> R = top_down(0.0)
    >>> R[:, 2].round(6).tolist(), R[:, 1].round(6).tolist()
    ([0.0, 0.0, -1.0], [0.0, -1.0, 0.0])
    """
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return rz @ rx


@dataclass
class IKSolution:
    """What the IK returns: the joints, whether it converged, residuals and iterations."""

    q: np.ndarray
    converged: bool
    position_error: float
    rotation_error: float
    iterations: int


class PandaKinematics:
    """Forward kinematics, frame Jacobians and damped-least-squares IK of the Panda arm.

    Parameters
    ----------
    frame : the controlled frame (default the tool centre point between the fingertips).
    """

    def __init__(self, frame: str = TCP_FRAME):
        self.model = _arm_model()
        self.data = self.model.createData()
        self.frame = frame
        self.frame_id = self.model.getFrameId(frame)
        self.nq = self.model.nq
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.q_home = Q_HOME.copy()

    def fk(self, q: np.ndarray, frame: str | None = None) -> pin.SE3:
        """The world pose of ``frame`` (default the controlled frame) at joints ``q``."""
        fid = self.frame_id if frame is None else self.model.getFrameId(frame)
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[fid].copy()

    def jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """The 6 x 7 frame Jacobian in the LOCAL_WORLD_ALIGNED convention (linear first)."""
        fid = self.frame_id if frame is None else self.model.getFrameId(frame)
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, float), fid,
                                        pin.LOCAL_WORLD_ALIGNED)

    def ik(self, target: pin.SE3, q0: np.ndarray, *, tol: float = 1e-4, rot_tol: float = 1e-3,
           max_iter: int = 200, damping: float = 1e-2, step: float = 1.0) -> IKSolution:
        """Damped least squares: ``dq = J^T (J J^T + lambda^2 I)^-1 err``, joints clipped to limits.

        The error is the 6-vector of position (m) and rotation (``log3``, rad) in the world
        frame. Converged when both are within ``tol`` / ``rot_tol``.
        """
        model, data, fid = self.model, self.data, self.frame_id
        q = np.clip(np.asarray(q0, float).copy(), self.lower, self.upper)
        eye = np.eye(6) * damping ** 2
        pe = re = float("inf")
        for it in range(1, max_iter + 1):
            pin.framesForwardKinematics(model, data, q)
            cur = data.oMf[fid]
            dp = target.translation - cur.translation
            dr = cur.rotation @ pin.log3(cur.rotation.T @ target.rotation)
            pe, re = float(np.linalg.norm(dp)), float(np.linalg.norm(dr))
            if pe < tol and re < rot_tol:
                return IKSolution(q, True, pe, re, it - 1)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            err = np.concatenate([dp, dr])
            dq = J.T @ np.linalg.solve(J @ J.T + eye, err)
            q = np.clip(q + step * dq, self.lower, self.upper)
        return IKSolution(q, False, pe, re, max_iter)


@dataclass(frozen=True)
class GraspCandidate:
    """A candidate grasp of L1: pre-grasp and grasp poses, their joints and its score."""

    xy: tuple[float, float]
    yaw: float
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    score: float


def capture_mask(particles: np.ndarray, xy: np.ndarray, yaw: float, along: float,
                 across: float) -> np.ndarray:
    """Which object positions a top-down grasp at ``xy``/``yaw`` would close on.

    ``along``: the tolerance along the closing axis (opening minus object width, halved);
    ``across``: the tolerance across it (how far off-centre the pads still hold).
    """
    d = particles - xy
    c, s = np.cos(yaw), np.sin(yaw)
    closing = np.array([-s, c])          # the hand's y axis under top_down(yaw)
    perp = np.array([c, s])
    return (np.abs(d @ closing) <= along) & (np.abs(d @ perp) <= across)


def grasp_offsets(kin: PandaKinematics, particles: np.ndarray, weights: np.ndarray,
                  grasp_z: float, pregrasp_dz: float, q_seed: np.ndarray, *,
                  along: float, across: float, yaws: tuple[float, ...] | None = None,
                  n_offsets: int = 5, max_candidates: int = 40) -> list[GraspCandidate]:
    """Candidate grasps of L1 local correction from an uncertain object position.

    The belief over the object's position is a set of weighted ``particles`` (the
    estimated pose and its uncertainty). Candidates are offset over the belief's spread
    (``n_offsets`` per axis, within two standard deviations along its principal axes) and
    re-oriented (``yaws``, default four); each is scored by the belief mass its gripper
    would close on (:func:`capture_mask`), then solved by IK for the pre-grasp and the
    grasp pose; candidates whose IK does not converge are dropped. Best first.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> pts = rng.normal([0.5, 0.0], [0.02, 0.005], size=(400, 2))
    >>> w = np.full(len(pts), 1 / len(pts))
    >>> kin = PandaKinematics()
    >>> best = grasp_offsets(kin, pts, w, 0.05, 0.12, kin.q_home, along=0.015, across=0.02)[0]
    >>> bool(abs(np.cos(best.yaw)) > 0.9)   # the wide spread (x) falls across the closing axis
    True
    """
    w = weights / weights.sum()
    mean = w @ particles
    cov = ((particles - mean) * w[:, None]).T @ (particles - mean) + np.eye(2) * 1e-8
    vals, vecs = np.linalg.eigh(cov)
    sd = np.sqrt(np.maximum(vals, 0.0))
    yaws = yaws if yaws is not None else (0.0, np.pi / 4, np.pi / 2, -np.pi / 4)
    steps = np.linspace(-2.0, 2.0, n_offsets)
    scored = []
    for a in steps:
        for b in steps:
            xy = mean + vecs[:, 0] * a * sd[0] + vecs[:, 1] * b * sd[1]
            for yaw in yaws:
                mass = float(w[capture_mask(particles, xy, yaw, along, across)].sum())
                scored.append((mass, -abs(a) - abs(b), tuple(xy), yaw))
    scored.sort(key=lambda t: (-t[0], -t[1]))
    out: list[GraspCandidate] = []
    for mass, _, xy, yaw in scored[:max_candidates]:
        if mass <= 0.0:
            break
        rot = top_down(yaw)
        pre = kin.ik(pin.SE3(rot, np.array([xy[0], xy[1], grasp_z + pregrasp_dz])), q_seed)
        if not pre.converged:
            continue
        grasp = kin.ik(pin.SE3(rot, np.array([xy[0], xy[1], grasp_z])), pre.q)
        if not grasp.converged:
            continue
        out.append(GraspCandidate(xy, float(yaw), pre.q, grasp.q, mass))
        if len(out) >= 5:
            break
    return out


__all__ = ["PandaKinematics", "IKSolution", "GraspCandidate", "grasp_offsets", "capture_mask",
           "top_down", "panda_urdf", "share_dir", "ARM_JOINTS", "FINGER_JOINTS", "TCP_FRAME"]
