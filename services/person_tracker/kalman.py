"""Kalman filter of the planar presenter pose s = (x, y, h, θ) (paper Sec. III-C.2, eq. 1).

Two motion models, chosen by the ``motion_model`` setting:

* ``"brownian"`` — the paper's eq. 1, s_t⁻ = s_{t−1} + w_t: state s, F = I, process noise
  Q = diag(q²)·Δt (a random walk whose variance grows linearly with the elapsed time).
* ``"constant_velocity"`` — the model the paper names for fast targets: state (s, ṡ),
  F = [[I, Δt I], [0, I]], Q the continuous white-noise-acceleration discretisation
  [[Δt³/3, Δt²/2], [Δt²/2, Δt]] ⊗ diag(q²).

The measurement is the converged CCD pose Z_ccd = s* (eq. 9), H = [I 0]. Filtering is done by
filterpy's ``KalmanFilter``; this module only builds F, Q and R.

Departures from the paper: the noise of x, y and h is given in units of the current h (per √s
for the process, absolute for the measurement), so the same settings hold for a presenter at
2 m and at 8 m, or at any zoom — the paper gives no numbers. θ residuals are wrapped to (−π, π].
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from filterpy.kalman import KalmanFilter

__all__ = ["MotionModel", "PoseFilterSettings", "PoseFilter"]

MotionModel = Literal["brownian", "constant_velocity"]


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
    max_dt: float = 1.0         # a longer gap between frames is clamped (a stalled stream)

    def __post_init__(self) -> None:
        if self.motion_model not in ("brownian", "constant_velocity"):
            raise ValueError(f"motion_model must be 'brownian' or 'constant_velocity', got {self.motion_model!r}")
        for name in ("q_pos_h", "q_scale_h", "q_theta", "r_pos_h", "r_scale_h", "r_theta",
                     "init_pos_h", "init_scale_h", "init_theta", "init_vel_h", "max_dt"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


class PoseFilter:
    """Prediction and correction of s = (x, y, h, θ) with filterpy; time is an argument."""

    def __init__(self, settings: PoseFilterSettings | None = None) -> None:
        self.settings = st = settings or PoseFilterSettings()
        self.dim = 4 if st.motion_model == "brownian" else 8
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
        """(ẋ, ẏ, ḣ, θ̇) per second; zero for the Brownian model."""
        return self.kf.x[4:].copy() if self.dim == 8 else np.zeros(4)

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
        self.kf.x = x
        self.kf.P = P
        self.time = float(t)

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        st = self.settings
        h = max(float(self.kf.x[2]), 1.0)
        q2 = (np.array([st.q_pos_h, st.q_pos_h, st.q_scale_h, st.q_theta]) * self._pose_scale(h)) ** 2
        if self.dim == 4:
            return np.eye(4), np.diag(q2 * dt)
        F = np.eye(8)
        F[:4, 4:] = dt * np.eye(4)
        block = np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
        return F, np.kron(block, np.diag(q2))

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Prior s_t⁻ and its covariance at time ``t`` (eq. 1, or the constant-velocity model)."""
        if self.time is None:
            raise RuntimeError("PoseFilter.predict before initialize")
        dt = min(max(float(t) - self.time, 0.0), self.settings.max_dt)
        F, Q = self._transition(dt)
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
