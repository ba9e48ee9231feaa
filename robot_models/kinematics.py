"""Forward and inverse kinematics of the studio's camera robots, in pure numpy (no pybullet).

Paper Sec. III-F: the CS-8 controller's own kinematics are bypassed; "we compute the kinematics and
motion trajectories externally". This module is that external kinematics for every robot model (the
two arms and the PTZ head, whose two joints the same framing law drives):

- :func:`model` — a :class:`RobotModel` built by parsing the robot's URDF (``robot_models/rx160l/rx160l.urdf``,
  ``robot_models/rx90/rx90.urdf``, ``robot_models/ptz/ptz.urdf``), so the URDF is the single source of truth for joint origins, axes,
  position limits and speeds. Accelerations and jerks are not in URDF; they are set here as
  ``ACCEL_PER_SPEED`` × speed and ``JERK_PER_ACCEL`` × acceleration (our choice, see the models' READMEs).
- :func:`fk` — every link frame (4×4, robot base frame) incl. ``flange``, ``camera`` and ``camera_optical``
  (OpenCV: z along the lens axis, x right, y down). World pose = ``base_T @ T``.
- :func:`fk_batch` / :func:`fk_camera` — the same, vectorised over many joint vectors.
- :func:`jacobian` — geometric Jacobian of a link frame, rows ``[v; ω]`` in the base frame.
- :func:`ik_camera` — numerical IK (the paper names no method): damped least squares with a damping
  that grows only near singularities (Nakamura & Hanafusa's singularity-robust inverse), joint-limit
  clamping with saturated joints removed from the task, per-joint weights, and partial targets
  (:class:`CameraTarget`: full pose, "look at P from C", "keep position, change pan/tilt").
- :func:`camera_twist_to_joint_velocity` — the velocity-level version used by the controller's framing
  law every 4 ms cycle: camera twist → joint velocities, within speed limits and able to stop before a
  position limit.

Conventions: angles rad, lengths m. The base frame has z up (the robot stands on the floor or a level
pedestal; studio.yaml turns it by a yaw only). Pan/tilt of a viewing direction ``a`` in the base
frame: ``pan = atan2(a_y, a_x)`` (0 = base +x, positive counter-clockwise seen from above),
``tilt = asin(a_z)`` (positive looking up).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

MODELS_DIR = Path(__file__).resolve().parent
URDF_PATHS = {
    "RX160L": MODELS_DIR / "rx160l" / "rx160l.urdf",
    "RX90": MODELS_DIR / "rx90" / "rx90.urdf",
    "PTZ": MODELS_DIR / "ptz" / "ptz.urdf",
}
# Studio home poses (degrees), documented in each model's README: camera level, looking along base +x.
HOME_DEG = {
    "RX160L": (0.0, 0.0, 90.0, -90.0, 0.0, 0.0),
    "RX90": (0.0, 0.0, 90.0, 180.0, 90.0, 0.0),
    "PTZ": (0.0, 0.0),
}
ACCEL_PER_SPEED = 3.0  # max acceleration = 3 × max speed per second: full speed in 1/3 s
JERK_PER_ACCEL = 10.0  # max jerk = 10 × max acceleration per second: full acceleration in 0.1 s
CAMERA_FRAMES = ("flange", "camera", "camera_optical")


class KinematicsError(ValueError):
    """A robot model, URDF or joint vector that cannot be used; the message says what is wrong."""


@dataclass(frozen=True, eq=False)
class _Joint:
    name: str
    parent: str
    child: str
    revolute: bool
    origin: np.ndarray  # 4x4 parent -> joint frame at q = 0
    axis: np.ndarray  # unit axis in the joint frame


@dataclass(frozen=True, eq=False)
class RobotModel:
    """One robot model: its serial chain (from the URDF) and its joint limits.

    Arrays are per actuated joint, in chain order (joint_1 … joint_6).
    """

    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    max_speed: np.ndarray  # rad/s
    max_accel: np.ndarray  # rad/s²
    max_jerk: np.ndarray  # rad/s³
    home_q: np.ndarray  # rad
    urdf_path: Path
    base_link: str
    link_names: tuple[str, ...]  # base link first, then each joint's child in chain order
    chain: tuple[_Joint, ...] = field(repr=False)

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    def clamp(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped into the position limits."""
        return np.clip(np.asarray(q, float), self.lower, self.upper)

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        q = np.asarray(q, float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def narrowed(self, limits_deg: list[tuple[float, float]] | None = None,
                 max_speed_dps: list[float] | None = None) -> "RobotModel":
        """This model with per-joint limits narrowed (config ``robots[].limits_deg`` / ``max_speed_dps``).

        Widening is refused: the URDF figures are the robot's physical limits.
        """
        lower, upper, speed = self.lower.copy(), self.upper.copy(), self.max_speed.copy()
        if limits_deg is not None:
            if len(limits_deg) != self.dof:
                raise KinematicsError(f"limits_deg needs {self.dof} (lower, upper) pairs, got {len(limits_deg)}")
            lim = np.radians(np.asarray(limits_deg, float))
            if np.any(lim[:, 0] < self.lower - 1e-9) or np.any(lim[:, 1] > self.upper + 1e-9) or np.any(lim[:, 0] >= lim[:, 1]):
                raise KinematicsError(f"limits_deg {limits_deg} must lie inside the {self.name} limits "
                                      f"{np.degrees(np.stack([self.lower, self.upper], 1)).round(1).tolist()}")
            lower, upper = lim[:, 0], lim[:, 1]
        if max_speed_dps is not None:
            v = np.radians(np.asarray(max_speed_dps, float))
            if v.shape != (self.dof,) or np.any(v <= 0) or np.any(v > self.max_speed + 1e-9):
                raise KinematicsError(f"max_speed_dps {max_speed_dps} must be {self.dof} positive values within "
                                      f"{np.degrees(self.max_speed).round(1).tolist()}")
            speed = v
        accel = speed * ACCEL_PER_SPEED
        return replace(self, lower=lower, upper=upper, max_speed=speed, max_accel=accel,
                       max_jerk=accel * JERK_PER_ACCEL, home_q=np.clip(self.home_q, lower, upper))


# --------------------------------------------------------------------------------------- URDF parsing

def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _floats(text: str | None, n: int, what: str) -> np.ndarray:
    vals = np.array([float(t) for t in (text or " ".join(["0"] * n)).split()], float)
    if vals.shape != (n,):
        raise KinematicsError(f"{what}: expected {n} numbers, got {text!r}")
    return vals


def _parse_urdf(path: Path) -> tuple[str, list[_Joint], dict[str, tuple[float, float, float]]]:
    if not path.is_file():
        raise KinematicsError(f"URDF {path} does not exist")
    root = ET.parse(path).getroot()
    joints: dict[str, _Joint] = {}
    limits: dict[str, tuple[float, float, float]] = {}
    by_parent: dict[str, list[str]] = {}
    children = set()
    for j in root.findall("joint"):
        name, jtype = j.get("name"), j.get("type")
        if jtype not in ("revolute", "fixed"):
            raise KinematicsError(f"{path.name}: joint {name!r} has type {jtype!r}; only revolute and fixed are supported")
        o = j.find("origin")
        xyz = _floats(o.get("xyz") if o is not None else None, 3, f"{path.name} joint {name} origin xyz")
        rpy = _floats(o.get("rpy") if o is not None else None, 3, f"{path.name} joint {name} origin rpy")
        T = np.eye(4)
        T[:3, :3] = _rpy_matrix(*rpy)
        T[:3, 3] = xyz
        ax = j.find("axis")
        axis = _floats(ax.get("xyz") if ax is not None else "1 0 0", 3, f"{path.name} joint {name} axis")
        axis = axis / np.linalg.norm(axis)
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        joints[name] = _Joint(name, parent, child, jtype == "revolute", T, axis)
        by_parent.setdefault(parent, []).append(name)
        children.add(child)
        if jtype == "revolute":
            lim = j.find("limit")
            if lim is None:
                raise KinematicsError(f"{path.name}: revolute joint {name!r} has no <limit>")
            limits[name] = (float(lim.get("lower")), float(lim.get("upper")), float(lim.get("velocity")))
    roots = [l.get("name") for l in root.findall("link") if l.get("name") not in children]
    if len(roots) != 1:
        raise KinematicsError(f"{path.name}: expected one root link, found {roots}")
    # Walk the tree from the root; the camera robots are serial chains (a branch would be an error here).
    chain: list[_Joint] = []
    link = roots[0]
    while link in by_parent:
        if len(by_parent[link]) != 1:
            raise KinematicsError(f"{path.name}: link {link!r} has {len(by_parent[link])} child joints; expected a serial chain")
        jt = joints[by_parent[link][0]]
        chain.append(jt)
        link = jt.child
    return roots[0], chain, limits


_MODELS: dict[str, RobotModel] = {}


def model(name: str) -> RobotModel:
    """The :class:`RobotModel` for ``"RX160L"``, ``"RX90"`` or ``"PTZ"`` (parsed once from its URDF)."""
    if name not in URDF_PATHS:
        raise KinematicsError(f"unknown robot model {name!r}; known: {sorted(URDF_PATHS)}")
    if name not in _MODELS:
        path = URDF_PATHS[name]
        base, chain, limits = _parse_urdf(path)
        names = tuple(j.name for j in chain if j.revolute)
        lim = np.array([limits[n] for n in names])
        speed = lim[:, 2]
        accel = speed * ACCEL_PER_SPEED
        home = np.radians(np.asarray(HOME_DEG[name], float))
        if home.shape != (len(names),):
            raise KinematicsError(f"{name}: home pose has {home.size} joints, the URDF {len(names)}")
        _MODELS[name] = RobotModel(
            name=name, joint_names=names, lower=lim[:, 0], upper=lim[:, 1], max_speed=speed,
            max_accel=accel, max_jerk=accel * JERK_PER_ACCEL, home_q=home, urdf_path=path,
            base_link=base, link_names=(base,) + tuple(j.child for j in chain), chain=tuple(chain))
    return _MODELS[name]


# ------------------------------------------------------------------------------------ forward kinematics

_EYE3 = np.eye(3)
_SKEW: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # axis → (K, K @ K): a model's few joint axes


def _skew(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    key = np.asarray(axis, float).tobytes()
    if key not in _SKEW:
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], float)
        _SKEW[key] = (K, K @ K)
    return _SKEW[key]


def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (…, 3, 3) about a fixed unit ``axis`` by ``angle`` (…), Rodrigues' formula."""
    angle = np.asarray(angle, float)
    K, KK = _skew(axis)
    if angle.size == 1:  # one pose (the control cycle's case): scalar trigonometry
        a = float(angle.reshape(()))
        return (_EYE3 + math.sin(a) * K + (1.0 - math.cos(a)) * KK).reshape(angle.shape + (3, 3))
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return _EYE3 + s * K + (1.0 - c) * KK


def _check_q(m: RobotModel, Q: np.ndarray) -> np.ndarray:
    Q = np.asarray(Q, float)
    if Q.shape[-1] != m.dof:
        raise KinematicsError(f"{m.name}: joint vector needs {m.dof} values, got shape {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise KinematicsError(f"{m.name}: joint vector has non-finite values: {Q}")
    return Q


def fk_batch(m: RobotModel, Q: np.ndarray, links: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Link frames for joint vectors ``Q`` (N, dof): ``{link: (N, 4, 4)}`` in the base frame."""
    Q = _check_q(m, np.atleast_2d(Q))
    n = Q.shape[0]
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    out = {m.base_link: T.copy()} if links is None or m.base_link in links else {}
    k = 0
    for j in m.chain:
        T = T @ j.origin
        if j.revolute:  # T @ [[R, 0], [0, 1]]: only the rotation block changes
            T = T.copy()
            T[:, :3, :3] = T[:, :3, :3] @ _axis_rotation(j.axis, Q[:, k])
            k += 1
        if links is None or j.child in links:
            out[j.child] = T
    return out


# id(model) → (model, pose, frames) of the last pose asked (the model is held, so its id stays its own)
_FK_LAST: dict[int, tuple["RobotModel", bytes, dict[str, np.ndarray]]] = {}


def fk(m: RobotModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Every link frame (4×4, base frame) for one joint vector ``q`` (rad). The frames are
    read-only: the last pose's are kept per model, because a control cycle asks for the same pose
    more than once (its camera, then the motion mapper's pivot)."""
    q = _check_q(m, q)
    if q.ndim != 1:
        raise KinematicsError(f"fk takes one joint vector, got shape {q.shape}; use fk_batch")
    key = q.tobytes()
    last = _FK_LAST.get(id(m))
    if last is None or last[0] is not m or last[1] != key:
        frames = {k: v[0] for k, v in fk_batch(m, q[None]).items()}
        for T in frames.values():
            T.flags.writeable = False
        if len(_FK_LAST) > 16:  # models come and go (a bench's perturbed robots): keep a few
            _FK_LAST.clear()
        last = _FK_LAST[id(m)] = (m, key, frames)
    return dict(last[2])


def fk_camera(m: RobotModel, Q: np.ndarray, frame: str = "camera_optical") -> np.ndarray:
    """Pose of ``frame`` (default the OpenCV optical frame) for many joint vectors: (N, 4, 4)."""
    return fk_batch(m, Q, (frame,))[frame]


def jacobian(m: RobotModel, q: np.ndarray, frame: str = "camera_optical") -> np.ndarray:
    """Geometric Jacobian (6, dof) of ``frame``'s origin: rows [v (3); ω (3)] in the base frame."""
    q = _check_q(m, q)
    T = np.eye(4)
    axes, origins = [], []
    target = None
    for j in m.chain:
        T = T @ j.origin
        if j.revolute:
            axes.append(T[:3, :3] @ j.axis)
            origins.append(T[:3, 3].copy())
            T = T.copy()
            T[:3, :3] = T[:3, :3] @ _axis_rotation(j.axis, q[len(axes) - 1])
        if j.child == frame:
            target = T
            break
    if target is None:
        raise KinematicsError(f"{m.name} has no link {frame!r}")
    J = np.zeros((6, m.dof))
    Z, O = np.array(axes), np.array(origins)
    J[:3, :len(axes)] = np.cross(Z, target[:3, 3] - O).T
    J[3:, :len(axes)] = Z.T
    return J


# ----------------------------------------------------------------------------------- rotation helpers

def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle) of a rotation matrix, robust near 0 and π."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-7:
        return 0.5 * w
    if np.pi - angle < 1e-4:
        # near π: axis from the symmetric part (R + I)/2 = a aᵀ
        B = (R + np.eye(3)) / 2.0
        i = int(np.argmax(np.diag(B)))
        a = B[:, i] / np.sqrt(max(B[i, i], 1e-12))
        if np.dot(a, w) < 0:
            a = -a
        return a * angle
    return w * (angle / (2.0 * np.sin(angle)))


def pan_tilt_of(direction: np.ndarray) -> tuple[float, float]:
    """(pan, tilt) rad of a viewing direction in the base frame (see module docstring)."""
    a = np.asarray(direction, float)
    a = a / np.linalg.norm(a)
    return float(np.arctan2(a[1], a[0])), float(np.arcsin(np.clip(a[2], -1.0, 1.0)))


def direction_of(pan: float, tilt: float) -> np.ndarray:
    """Unit viewing direction for (pan, tilt) rad, the inverse of :func:`pan_tilt_of`."""
    return np.array([np.cos(tilt) * np.cos(pan), np.cos(tilt) * np.sin(pan), np.sin(tilt)])


def level_camera_rotation(axis: np.ndarray) -> np.ndarray:
    """OpenCV camera rotation (columns x right, y down, z = ``axis``) with a level horizon."""
    z = np.asarray(axis, float)
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])  # right = forward × up
    if np.linalg.norm(x) < 1e-9:
        raise KinematicsError("a level camera cannot look straight up or down")
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


# ------------------------------------------------------------------------------------ inverse kinematics

@dataclass(frozen=True, eq=False)
class CameraTarget:
    """What the camera IK must achieve; ``None`` parts are free.

    position: camera frame origin in the base frame (3,).
    rotation: full orientation (3×3); if given, ``axis`` and ``level`` are ignored.
    axis:     optical axis (z of ``camera_optical``) in the base frame (3,); roll is then free unless
              ``level`` asks the image x axis to stay horizontal.
    """

    position: np.ndarray | None = None
    rotation: np.ndarray | None = None
    axis: np.ndarray | None = None
    level: bool = True

    @classmethod
    def pose(cls, T: np.ndarray) -> "CameraTarget":
        """Full 6-D pose of the camera frame."""
        T = np.asarray(T, float)
        return cls(position=T[:3, 3].copy(), rotation=T[:3, :3].copy())

    @classmethod
    def look_at(cls, camera: np.ndarray, point: np.ndarray, level: bool = True) -> "CameraTarget":
        """Camera at ``camera`` looking at ``point`` (both base frame), horizon level by default."""
        c, p = np.asarray(camera, float), np.asarray(point, float)
        d = p - c
        if np.linalg.norm(d) < 1e-6:
            raise KinematicsError("look_at: the camera position and the point coincide")
        return cls(position=c, axis=d / np.linalg.norm(d), level=level)

    @classmethod
    def pan_tilt(cls, pan: float, tilt: float, position: np.ndarray | None = None) -> "CameraTarget":
        """Point the optical axis at (pan, tilt); keep ``position`` (None = position free)."""
        return cls(position=None if position is None else np.asarray(position, float),
                   axis=direction_of(pan, tilt), level=True)


@dataclass(frozen=True, eq=False)
class IKResult:
    q: np.ndarray
    success: bool
    position_error: float  # m (0 when the position is free)
    angle_error: float  # rad (orientation part of the task)
    iterations: int


def _task(T: np.ndarray, J: np.ndarray, target: CameraTarget, angle_scale: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Stacked task rows, errors, position error, angle error for the current frame pose ``T``."""
    rows, errs = [], []
    pos_err = ang_err = 0.0
    if target.position is not None:
        e = np.asarray(target.position, float) - T[:3, 3]
        rows.append(J[:3])
        errs.append(e)
        pos_err = float(np.linalg.norm(e))
    R = T[:3, :3]
    Jw = J[3:]
    if target.rotation is not None:
        e = rotation_log(np.asarray(target.rotation, float) @ R.T)
        rows.append(angle_scale * Jw)
        errs.append(angle_scale * e)
        ang_err = float(np.linalg.norm(e))
    else:
        if target.axis is not None:
            z, zd = R[:, 2], np.asarray(target.axis, float) / np.linalg.norm(target.axis)
            cr = np.cross(z, zd)
            ang = float(np.arctan2(np.linalg.norm(cr), np.dot(z, zd)))
            e = cr / np.linalg.norm(cr) * ang if np.linalg.norm(cr) > 1e-12 else (
                np.zeros(3) if ang < 1.0 else R[:, 0] * ang)
            # only the two rotations that move the optical axis take part
            B = R[:, :2].T
            rows.append(angle_scale * (B @ Jw))
            errs.append(angle_scale * (B @ e))
            ang_err = ang
        if target.level:
            x = R[:, 0]
            g = np.cross(x, [0.0, 0.0, 1.0])  # d(x·ẑ)/dt = ω · (x × ẑ)
            rows.append(angle_scale * (g @ Jw)[None])
            errs.append(angle_scale * np.array([-x[2]]))
            ang_err = max(ang_err, float(abs(np.arcsin(np.clip(x[2], -1, 1)))))
    if not rows:
        raise KinematicsError("CameraTarget has neither position nor orientation")
    return np.vstack(rows), np.concatenate(errs), pos_err, ang_err


def dls_solve(A: np.ndarray, e: np.ndarray, weights: np.ndarray | None = None,
              damping: float = 0.05, sigma_min: float = 0.05) -> np.ndarray:
    """Singularity-robust weighted damped least squares: x = W⁻¹Aᵀ(AW⁻¹Aᵀ + λ²I)⁻¹e.

    λ is zero while the smallest singular value of A W^-1/2 exceeds ``sigma_min`` and grows smoothly
    to ``damping`` at a singularity (Nakamura & Hanafusa 1986), so the joint speeds stay bounded.
    ``weights`` > 1 make a joint expensive to move.
    """
    n = A.shape[1]
    winv = np.ones(n) if weights is None else 1.0 / np.asarray(weights, float)
    Aw = A * np.sqrt(winv)[None, :]
    s = np.linalg.svd(Aw, compute_uv=False)
    smin = s[min(A.shape) - 1] if s.size else 0.0
    lam2 = 0.0 if smin >= sigma_min else damping ** 2 * (1.0 - (smin / sigma_min) ** 2)
    lam2 = max(lam2, 1e-10)
    if A.shape[0] <= n:
        y = np.linalg.solve(Aw @ Aw.T + lam2 * np.eye(A.shape[0]), e)
        return np.sqrt(winv) * (Aw.T @ y)
    # more task rows than joints: the equivalent n×n normal form stays well conditioned
    return np.sqrt(winv) * np.linalg.solve(Aw.T @ Aw + lam2 * np.eye(n), Aw.T @ e)


def _lm_step(A: np.ndarray, e: np.ndarray, weights: np.ndarray, damping: float) -> np.ndarray:
    """Levenberg–Marquardt step with Sugihara's damping λ = ½|e|² + λ̄ (IEEE T-RO 2011).

    The damping vanishes as the error does (fast final convergence) and never vanishes at a
    singularity (λ̄ = ``damping``²), so steps stay bounded there.
    """
    winv = 1.0 / weights
    Aw = A * np.sqrt(winv)[None, :]
    lam = 0.5 * float(e @ e) + damping ** 2
    return np.sqrt(winv) * np.linalg.solve(Aw.T @ Aw + lam * np.eye(A.shape[1]), Aw.T @ e)


def ik_camera(m: RobotModel, target: CameraTarget | np.ndarray, q0: np.ndarray, *,
              frame: str = "camera_optical", weights: np.ndarray | None = None,
              max_iter: int = 300, tol_pos: float = 1e-4, tol_ang: float = 1e-4,
              max_step: float = 0.15, damping: float = 0.01, angle_scale: float = 0.5) -> IKResult:
    """Joint vector that puts ``frame`` at ``target`` (a :class:`CameraTarget` or a 4×4 pose), from ``q0``.

    Damped least squares (Levenberg–Marquardt, :func:`_lm_step`) iterations; every iterate stays within the position limits — joints at a
    limit that the step would push further are removed from the step (clamping) and the step is
    solved again. ``angle_scale`` (m/rad) balances angle errors against position errors. Returns the
    best iterate; ``success`` says whether the tolerances were met.
    """
    if not isinstance(target, CameraTarget):
        target = CameraTarget.pose(np.asarray(target, float))
    q = m.clamp(_check_q(m, q0))
    w = np.ones(m.dof) if weights is None else np.asarray(weights, float)
    best = None
    for it in range(max_iter + 1):
        T = fk_batch(m, q[None], (frame,))[frame][0]
        J = jacobian(m, q, frame)
        A, e, pe, ae = _task(T, J, target, angle_scale)
        score = pe + angle_scale * ae
        if best is None or score < best[0]:
            best = (score, q.copy(), pe, ae, it)
        if pe <= tol_pos and ae <= tol_ang:
            return IKResult(q, True, pe, ae, it)
        if it == max_iter:
            break
        active = np.ones(m.dof, bool)
        for _ in range(m.dof):
            dq = np.zeros(m.dof)
            dq[active] = _lm_step(A[:, active], e, w[active], damping)
            blocked = active & (((q <= m.lower + 1e-9) & (dq < 0)) | ((q >= m.upper - 1e-9) & (dq > 0)))
            if not blocked.any():
                break
            active &= ~blocked
            if not active.any():
                break
        big = np.max(np.abs(dq))
        if big > max_step:
            dq *= max_step / big
        q = m.clamp(q + dq)
    _, qb, pe, ae, it = best
    return IKResult(qb, False, pe, ae, max_iter)


def camera_twist_to_joint_velocity(
        m: RobotModel, q: np.ndarray, twist: np.ndarray, *, frame: str = "camera_optical",
        task_weights: np.ndarray | None = None, joint_weights: np.ndarray | None = None,
        dq_prev: np.ndarray | None = None, dt: float = 0.004, damping: float = 0.05) -> tuple[np.ndarray, float]:
    """Joint velocities (rad/s) that give ``frame`` the twist ``[v; ω]`` (base frame, m/s and rad/s).

    Velocity-level damped least squares (see :func:`dls_solve`) with:

    - ``task_weights`` (6,): relative importance of each twist row (0 drops a row);
    - ``joint_weights`` (dof,): cost of moving each joint (the RX-160L controller makes the arm
      expensive so pan/tilt come mostly from the head);
    - limits: a joint may approach a position limit only as fast as it can still stop before it
      (``v ≤ sqrt(2 a (distance))``); joints that would violate that are frozen and the rest re-solved;
      the result is then scaled uniformly (keeping the camera's direction of motion) so every joint
      is within its max speed and — given ``dq_prev`` and ``dt`` — its max acceleration.

    Returns ``(dq, scale)``: ``scale`` ≤ 1 is the fraction of the requested twist that is delivered.
    """
    q = _check_q(m, q)
    twist = np.asarray(twist, float)
    if twist.shape != (6,) or not np.all(np.isfinite(twist)):
        raise KinematicsError(f"twist must be 6 finite values [v; w], got {twist}")
    J = jacobian(m, q, frame)
    tw = np.ones(6) if task_weights is None else np.asarray(task_weights, float)
    rows = tw > 0
    A, e = (J * tw[:, None])[rows], (twist * tw)[rows]
    jw = np.ones(m.dof) if joint_weights is None else np.asarray(joint_weights, float)
    # speed allowed towards each limit so that the joint can still brake before it
    room_up = np.sqrt(2.0 * m.max_accel * np.clip(m.upper - q, 0.0, None))
    room_dn = np.sqrt(2.0 * m.max_accel * np.clip(q - m.lower, 0.0, None))
    active = np.ones(m.dof, bool)
    dq, scale = np.zeros(m.dof), 1.0
    for _ in range(m.dof + 1):
        dq = np.zeros(m.dof)
        if active.any() and A.shape[0]:
            dq[active] = dls_solve(A[:, active], e, jw[active], damping)
        ratio = float(np.max(np.abs(dq) / m.max_speed))
        scale = 1.0 / ratio if ratio > 1.0 else 1.0
        bad = active & ((scale * dq > room_up + 1e-9) | (scale * dq < -room_dn - 1e-9))
        if not bad.any():
            break
        active &= ~bad
    dq = np.clip(dq * scale, -room_dn, room_up)
    if dq_prev is not None and dt > 0:
        dq_prev = np.asarray(dq_prev, float)
        acc = np.abs(dq - dq_prev) / (m.max_accel * dt)
        if np.max(acc) > 1.0:
            # step from the previous command towards the new one, within the acceleration limit
            out = dq_prev + (dq - dq_prev) / np.max(acc)
            full = dq / scale  # the unscaled solution of the requested twist
            nrm2 = float(full @ full)
            return out, (float(out @ full) / nrm2 if nrm2 > 0 else 0.0)
    return dq, scale


def base_transform(xyz: tuple[float, float, float], yaw_deg: float) -> np.ndarray:
    """World ← robot base (studio.yaml ``robots[].base``: position and a yaw about world z)."""
    T = np.eye(4)
    T[:3, :3] = _axis_rotation(np.array([0.0, 0.0, 1.0]), np.radians(yaw_deg))
    T[:3, 3] = np.asarray(xyz, float)
    return T


# ------------------------------------------------------------------------------------ model errors

def perturbed(m: RobotModel, rng: np.random.Generator, *, joint_offset_deg: float = 0.3, link_mm: float = 3.0,
              mount_deg: float = 0.5) -> RobotModel:
    """A copy of ``m`` with the errors of a real robot against its data sheet, drawn from ``rng``:

    - a zero offset per revolute joint, uniform in ±``joint_offset_deg`` (the encoder reads q, the
      link turns q + δ);
    - every link length (a joint origin's translation) longer or shorter by up to ±``link_mm``;
    - the camera's mount on the flange turned by up to ``mount_deg`` about a random axis.

    The simulator moves and renders the perturbed robot while the services are told the nominal
    one, as a studio's controller knows only the data sheet and its calibration.
    """
    chain = []
    for j in m.chain:
        T = j.origin.copy()
        t = T[:3, 3]
        n = float(np.linalg.norm(t))
        if n > 1e-3:
            T[:3, 3] = t * (1.0 + rng.uniform(-link_mm, link_mm) / 1000.0 / n)
        if j.revolute:
            R = np.eye(4)
            R[:3, :3] = _axis_rotation(j.axis, np.radians(rng.uniform(-joint_offset_deg, joint_offset_deg)))
            T = T @ R
        elif j.child == "camera":
            ax = rng.normal(size=3)
            R = np.eye(4)
            R[:3, :3] = _axis_rotation(ax / np.linalg.norm(ax), np.radians(rng.uniform(-mount_deg, mount_deg)))
            T = T @ R
        chain.append(replace(j, origin=T))
    return replace(m, chain=tuple(chain))
