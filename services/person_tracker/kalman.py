"""Kalman filter of the planar presenter pose s = (x, y, h, θ) (paper Sec. III-C.2, eq. 1).

Two motion models, chosen by the ``motion_model`` setting:

* ``"brownian"`` — the paper's eq. 1, s_t⁻ = s_{t−1} + w_t: state s, F = I, process noise
  Q = diag(q²)·Δt (a random walk whose variance grows linearly with the elapsed time).
* ``"constant_velocity"`` — the model the paper names for fast targets: state (s, ṡ),
  F = [[I, Δt I], [0, I]], Q the continuous white-noise-acceleration discretisation
  [[Δt³/3, Δt²/2], [Δt²/2, Δt]] ⊗ diag(q²).
* ``"scale_rate"`` — eq. 1 for x, y and θ, and a constant rate ρ = d ln h / dt of the scale:
  state (s, ρ), h_t⁻ = h_{t−1}·exp(ρ Δt). A presenter walking to (or from) the camera grows (or
  shrinks) in the image by a near-constant factor per frame, h ∝ 1/distance; a random walk on h
  trails that growth by a fixed share of h every frame, and a linear velocity on h (the
  constant-velocity model) trails the exponential. The prediction is nonlinear in (h, ρ); P is
  carried with its Jacobian (F[h,h] = e^{ρΔt}, F[h,ρ] = h Δt e^{ρΔt}), an extended Kalman
  prediction. ρ is driven by white noise of std-dev ``q_scale_rate`` per √s, integrated into h
  as in the constant-velocity model; a camera's known zoom scales h and leaves ρ as it is.

The measurement is the converged CCD pose Z_ccd = s* (eq. 9), H = [I 0]. Filtering is done by
filterpy's ``KalmanFilter``; this module only builds F, Q and R.

Departures from the paper: the noise of x, y and h is given in units of the current h (per √s
for the process, absolute for the measurement), so the same settings hold for a presenter at
2 m and at 8 m, or at any zoom — the paper gives no numbers. θ residuals are wrapped to (−π, π].

Known camera motion (an addition; the paper's prediction assumes a still camera). A robot
camera zooms and turns; both are *known inputs* — every frame carries its intrinsics K (fx, fy,
cx, cy) and the robot reports its camera_optical pose. Between two frames the camera centre
barely moves (the lens turns about the head axes), so image points move by the rotation-only
homography H = K₁ Rᵀ₁ R₀ K₀⁻¹ (R: world-from-camera rotations; :func:`camera_homography`; a
pure zoom is H = K₁ K₀⁻¹). :meth:`PoseFilter.transfer` maps the state through H before the
prediction of eq. 1 (neck point → H·neck; h and θ from the mapped head-top and shoulder
directions, :func:`transfer_pose`) and the covariance with its Jacobian, so the filter's
process noise need not cover a zoom or a pan.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["MotionModel", "MOTION_MODELS", "PoseFilterSettings", "PoseFilter", "CameraView", "camera_then",
           "camera_homography", "transfer_pose", "quat_matrix"]

MotionModel = Literal["brownian", "constant_velocity", "scale_rate"]
MOTION_MODELS = ("brownian", "constant_velocity", "scale_rate")


@dataclass(frozen=True)
class PoseFilterSettings:
    motion_model: MotionModel = "brownian"
    # process noise: std-dev per √s (Brownian: of the pose; constant velocity: of the velocity)
    q_pos_h: float = 0.5        # x, y, in units of h
    q_scale_h: float = 0.1      # h, in units of h
    q_theta: float = 0.3        # θ, rad
    # measurement noise of the CCD pose (std-dev)
    r_pos_h: float = 0.012
    r_scale_h: float = 0.012
    r_theta: float = 0.02
    # initial uncertainty at init / re-detection (std-dev)
    init_pos_h: float = 0.10
    init_scale_h: float = 0.15
    init_theta: float = 0.10
    init_vel_h: float = 1.0     # constant velocity: initial velocity std-dev, h per s
    q_scale_rate: float = 1.0   # scale rate: std-dev of ρ = d ln h/dt per √s (1/s per √s)
    init_scale_rate: float = 0.5  # scale rate: initial std-dev of ρ (1/s)
    max_dt: float = 1.0         # a longer gap between frames is clamped (a stalled stream)

    def __post_init__(self) -> None:
        if self.motion_model not in MOTION_MODELS:
            raise ValueError(f"motion_model must be one of {', '.join(MOTION_MODELS)}, got {self.motion_model!r}")
        for name in ("q_pos_h", "q_scale_h", "q_theta", "r_pos_h", "r_scale_h", "r_theta",
                     "init_pos_h", "init_scale_h", "init_theta", "init_vel_h", "q_scale_rate",
                     "init_scale_rate", "max_dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def quat_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (qx, qy, qz, qw) — the order of a pose7's tail."""
    x, y, z, w = (float(v) for v in q)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion must be finite and non-zero, got {list(q)}")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class CameraView:
    """What is known about the camera of one frame: pinhole intrinsics (px) and, when the robot
    reports it, the world-from-camera rotation of camera_optical (OpenCV axes), 3×3."""

    fx: float
    fy: float
    cx: float
    cy: float
    rotation: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0 and np.isfinite(self.cx) and np.isfinite(self.cy)):
            raise ValueError(f"camera intrinsics need fx, fy > 0 and finite cx, cy, got "
                             f"fx={self.fx} fy={self.fy} cx={self.cx} cy={self.cy}")
        if self.rotation is not None:
            r = np.asarray(self.rotation, float)
            if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-6):
                raise ValueError(f"camera rotation must be a 3×3 rotation matrix, got {r.tolist()}")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


def camera_then(view: CameraView, rotation: np.ndarray, hfov_then_deg: float,
                hfov_now_deg: float | None = None) -> CameraView:
    """The camera of ``view`` as it was earlier, when it had ``rotation`` and the zoom
    ``hfov_then_deg`` (° horizontal): the intrinsics scaled by the zoom's change since
    (``hfov_now_deg``, the zoom of ``view``; None or out of range: unchanged)."""
    scale = 1.0
    if hfov_now_deg is not None and 0.0 < hfov_then_deg < 180.0 and 0.0 < hfov_now_deg < 180.0:
        scale = math.tan(math.radians(hfov_now_deg) / 2) / math.tan(math.radians(hfov_then_deg) / 2)
    return CameraView(view.fx * scale, view.fy * scale, view.cx, view.cy, rotation)


def camera_homography(prev: CameraView, cur: CameraView) -> np.ndarray:
    """Image-to-image homography of a camera that zoomed and turned about its centre:
    H = K₁ R₁ᵀ R₀ K₀⁻¹ (rotation-only; without both rotations, the zoom alone, H = K₁ K₀⁻¹)."""
    if prev.rotation is not None and cur.rotation is not None:
        rel = np.asarray(cur.rotation, float).T @ np.asarray(prev.rotation, float)
    else:
        rel = np.eye(3)
    return cur.K @ rel @ np.linalg.inv(prev.K)


def _transfer(pose, H) -> list[float]:
    """s' of s through H (plain floats: this runs 9 times a frame)."""
    x, y, h, th = pose
    (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = H
    si, co = math.sin(th), math.cos(th)
    eps = 1e-3 * max(h, 1.0)
    out = []
    for px, py in ((x, y), (x + h * si, y - h * co), (x + eps * co, y + eps * si)):
        w = c0 * px + c1 * py + c2
        if not w > 1e-9:
            raise ValueError(f"the homography maps ({px:.1f}, {py:.1f}) behind the camera")
        out.append(((a0 * px + a1 * py + a2) / w, (b0 * px + b1 * py + b2) / w))
    (x0, y0), (x1, y1), (x2, y2) = out
    return [x0, y0, math.hypot(x1 - x0, y1 - y0), math.atan2(y2 - y0, x2 - x0)]


def transfer_pose(pose: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose s = (x, y, h, θ) seen through the homography ``H`` and its Jacobian ∂s'/∂s (4×4).

    The neck point maps as a point; h is the distance of the mapped head top (h above the neck
    point, perpendicular to the shoulder line) from it; θ the angle of the mapped shoulder line.
    The Jacobian is taken by central differences (8 evaluations of three mapped points).
    """
    pose = np.asarray(pose, float)
    H = np.asarray(H, float)
    if pose.shape != (4,) or H.shape != (3, 3) or not (np.all(np.isfinite(pose)) and np.all(np.isfinite(H))):
        raise ValueError(f"need a finite pose (4,) and homography (3, 3), got {pose.shape} and {H.shape}")
    s0 = [float(v) for v in pose]
    Hl = H.tolist()
    out = _transfer(s0, Hl)
    J = np.empty((4, 4))
    steps = (1e-3, 1e-3, 1e-3 * max(s0[2], 1.0), 1e-5)
    for j in range(4):
        sp, sm = list(s0), list(s0)
        sp[j] += steps[j]
        sm[j] -= steps[j]
        a, b = _transfer(sp, Hl), _transfer(sm, Hl)
        for i in range(4):
            d = a[i] - b[i]
            J[i, j] = (_wrap(d) if i == 3 else d) / (2 * steps[j])
    return np.array(out), J


class PoseFilter:
    """Prediction and correction of s = (x, y, h, θ) with filterpy; time is an argument."""

    def __init__(self, settings: PoseFilterSettings | None = None) -> None:
        self.settings = st = settings or PoseFilterSettings()
        self.dim = {"brownian": 4, "constant_velocity": 8, "scale_rate": 5}[st.motion_model]
        # imported here, not at module level: filterpy pulls in scipy.stats (~1 s), which would
        # delay the service's liveliness token at start-up
        from filterpy.kalman import KalmanFilter

        self.kf = KalmanFilter(dim_x=self.dim, dim_z=4)
        self.kf.H = np.zeros((4, self.dim))
        self.kf.H[:, :4] = np.eye(4)
        self.time: float | None = None

    @property
    def initialized(self) -> bool:
        return self.time is not None

    @property
    def pose(self) -> np.ndarray:
        return self.kf.x[:4].copy()

    @property
    def covariance(self) -> np.ndarray:
        return self.kf.P[:4, :4].copy()

    @property
    def velocity(self) -> np.ndarray:
        """(ẋ, ẏ, ḣ, θ̇) per second; zero for the Brownian model, (0, 0, ρh, 0) for the scale rate."""
        if self.dim == 8:
            return self.kf.x[4:].copy()
        if self.dim == 5:
            return np.array([0.0, 0.0, float(self.kf.x[4] * self.kf.x[2]), 0.0])
        return np.zeros(4)

    @property
    def scale_rate(self) -> float:
        """ρ = d ln h / dt (1/s): the scale-rate model's state, ḣ/h of the others."""
        if self.dim == 5:
            return float(self.kf.x[4])
        return float(self.kf.x[6] / max(self.kf.x[2], 1.0)) if self.dim == 8 else 0.0

    def _pose_scale(self, h: float) -> np.ndarray:
        return np.array([h, h, h, 1.0])

    def initialize(self, pose: np.ndarray, t: float, sigma: np.ndarray | None = None) -> None:
        """Start at ``pose`` at time ``t`` (s) with std-devs ``sigma`` (default: the init_* settings)."""
        st = self.settings
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (4,) or not np.all(np.isfinite(pose)) or pose[2] <= 0:
            raise ValueError(f"pose must be 4 finite numbers (x, y, h, θ) with h > 0, got {pose}")
        h = pose[2]
        if sigma is None:
            sigma = np.array([st.init_pos_h * h, st.init_pos_h * h, st.init_scale_h * h, st.init_theta])
        x = np.zeros(self.dim)
        x[:4] = pose
        x[3] = _wrap(x[3])
        P = np.zeros((self.dim, self.dim))
        P[:4, :4] = np.diag(np.asarray(sigma, float) ** 2)
        if self.dim == 8:
            P[4:, 4:] = np.diag((st.init_vel_h * self._pose_scale(h)) ** 2)
        elif self.dim == 5:
            P[4, 4] = st.init_scale_rate ** 2
        self.kf.x = x
        self.kf.P = P
        self.time = float(t)

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        st = self.settings
        h = max(float(self.kf.x[2]), 1.0)
        q2 = (np.array([st.q_pos_h, st.q_pos_h, st.q_scale_h, st.q_theta]) * self._pose_scale(h)) ** 2
        if self.dim == 4:
            return np.eye(4), np.diag(q2 * dt)
        if self.dim == 5:  # the Jacobian at the prior state (the mean is propagated exactly in predict)
            rho = float(self.kf.x[4])
            e = math.exp(rho * dt)
            F = np.eye(5)
            F[2, 2] = e
            F[2, 4] = h * dt * e
            qr2 = st.q_scale_rate ** 2
            Q = np.zeros((5, 5))
            Q[:4, :4] = np.diag(q2 * dt)
            Q[2, 2] += h * h * qr2 * dt ** 3 / 3.0
            Q[2, 4] = Q[4, 2] = h * qr2 * dt ** 2 / 2.0
            Q[4, 4] = qr2 * dt
            return F, Q
        F = np.eye(8)
        F[:4, 4:] = dt * np.eye(4)
        block = np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
        return F, np.kron(block, np.diag(q2))

    def transfer(self, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map the state through the known image motion ``H`` (a zoom and/or camera turn between
        the last frame and this one, :func:`camera_homography`): s ← H(s), ṡ ← J ṡ, P ← T P Tᵀ."""
        if self.time is None:
            raise RuntimeError("PoseFilter.transfer before initialize")
        pose, J = transfer_pose(self.kf.x[:4], H)
        if not (np.all(np.isfinite(pose)) and pose[2] > 0):
            raise ValueError(f"the camera motion maps the pose {self.kf.x[:4]} to {pose}")
        T = np.eye(self.dim)
        T[:4, :4] = J
        if self.dim == 8:
            T[4:, 4:] = J
            self.kf.x[4:] = J @ self.kf.x[4:]
        # scale rate: a zoom multiplies h and leaves ρ = d ln h/dt (T[4, 4] = 1)
        self.kf.x[:4] = pose
        self.kf.P = T @ self.kf.P @ T.T
        return self.pose, self.covariance

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Prior s_t⁻ and its covariance at time ``t`` (eq. 1, or the constant-velocity model)."""
        if self.time is None:
            raise RuntimeError("PoseFilter.predict before initialize")
        dt = min(max(float(t) - self.time, 0.0), self.settings.max_dt)
        F, Q = self._transition(dt)
        if self.dim == 5:  # extended: the mean through h·exp(ρΔt), P with the Jacobian F
            x = self.kf.x.copy()
            x[2] = x[2] * math.exp(float(x[4]) * dt)
            self.kf.P = F @ self.kf.P @ F.T + Q
            self.kf.x = x
        else:
            self.kf.predict(F=F, Q=Q)
        self.kf.x[2] = max(self.kf.x[2], 1.0)
        self.time = float(t)
        return self.pose, self.covariance

    def measurement_noise(self, h: float) -> np.ndarray:
        st = self.settings
        return np.diag((np.array([st.r_pos_h, st.r_pos_h, st.r_scale_h, st.r_theta]) * self._pose_scale(h)) ** 2)

    def update(self, z: np.ndarray, R: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Correct with the CCD measurement z = s* (eq. 9); ``R`` defaults to the settings' noise."""
        if self.time is None:
            raise RuntimeError("PoseFilter.update before initialize")
        z = np.asarray(z, dtype=float).copy()
        z[3] = self.kf.x[3] + _wrap(z[3] - self.kf.x[3])  # innovation of θ within (−π, π]
        self.kf.update(z, R=self.measurement_noise(z[2]) if R is None else R)
        self.kf.x[3] = _wrap(self.kf.x[3])
        return self.pose, self.covariance
