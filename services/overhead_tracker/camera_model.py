"""Pinhole camera model of the overhead rig (paper Sec. III-A: "calibrated with respect to a
common world frame, with individual intrinsic and extrinsic parameters"; Sec. III-D: hypotheses
are projected "using the respective intrinsic and extrinsic parameters").

OpenCV conventions: X_cam = R(rvec) X_world + tvec, camera z forward, x right, y down; pixel
(u, v) = (fx·X/Z + cx, fy·Y/Z + cy) after the Brown–Conrady distortion (k1, k2, p1, p2[, k3]),
exactly as ``cv2.projectPoints`` (tested against it). Pure numpy, batch over any leading shape.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def rodrigues(rvec) -> np.ndarray:
    """Rotation matrix of a rotation vector (same result as ``cv2.Rodrigues``)."""
    r = np.asarray(rvec, float).reshape(3)
    th = float(np.linalg.norm(r))
    if th < 1e-12:
        return np.eye(3)
    k = r / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)


def rotation_to_rvec(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rodrigues` (angle in [0, π])."""
    R = np.asarray(R, float)
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    if th < 1e-9:
        return np.zeros(3)
    if np.pi - th < 1e-6:  # near π: axis from the symmetric part
        M = (R + np.eye(3)) / 2
        k = np.sqrt(np.clip(np.diag(M), 0, None))
        i = int(np.argmax(k))
        k = M[i] / k[i]
        return k / np.linalg.norm(k) * th
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(th))
    return w * th


@dataclass(frozen=True)
class PinholeCamera:
    """One calibrated camera: intrinsics (px), distortion, world→camera extrinsics."""

    id: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    rvec: tuple[float, float, float]
    tvec: tuple[float, float, float]
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    R: np.ndarray = field(init=False, repr=False, compare=False)
    t: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "R", rodrigues(self.rvec))
        object.__setattr__(self, "t", np.asarray(self.tvec, float).reshape(3))
        d = tuple(float(v) for v in self.dist) + (0.0,) * max(0, 5 - len(self.dist))
        object.__setattr__(self, "dist", d[:5])

    @classmethod
    def from_config(cls, cam) -> "PinholeCamera":
        """From a ``middleware.config.OverheadCamera``."""
        return cls(id=cam.id, width=cam.width, height=cam.height, fx=cam.fx, fy=cam.fy,
                   cx=cam.cx, cy=cam.cy, rvec=tuple(cam.rvec), tvec=tuple(cam.tvec),
                   dist=tuple(cam.dist))

    @classmethod
    def from_pose(cls, id: str, width: int, height: int, fx: float, fy: float, cx: float,
                  cy: float, world_T_cam: np.ndarray) -> "PinholeCamera":
        """From the camera (OpenCV optical frame) pose in the world, a 4×4 world_T_cam."""
        T = np.asarray(world_T_cam, float)
        R = T[:3, :3].T
        t = -R @ T[:3, 3]
        return cls(id=id, width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy,
                   rvec=tuple(rotation_to_rvec(R)), tvec=tuple(t))

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        """Camera centre in the world frame."""
        return -self.R.T @ self.t

    @property
    def has_distortion(self) -> bool:
        return any(abs(v) > 0 for v in self.dist)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) → camera-frame points (..., 3)."""
        return np.asarray(points, float) @ self.R.T + self.t

    def project_camera_points(self, pc: np.ndarray, distort: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (..., 3) → pixels (..., 2) and an in-front mask (Z > 1 cm)."""
        z = pc[..., 2]
        front = z > 1e-2
        zs = np.where(front, z, 1e-2)
        x = pc[..., 0] / zs
        y = pc[..., 1] / zs
        if distort and self.has_distortion:
            k1, k2, p1, p2, k3 = self.dist
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                    y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
        uv = np.stack([self.fx * x + self.cx, self.fy * y + self.cy], axis=-1)
        return uv, front

    def project(self, points: np.ndarray, distort: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 3) → pixels (..., 2) and an in-front mask."""
        return self.project_camera_points(self.to_camera(points), distort)

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        return ((uv[..., 0] >= -margin) & (uv[..., 0] <= self.width - 1 + margin)
                & (uv[..., 1] >= -margin) & (uv[..., 1] <= self.height - 1 + margin))

    def ray(self, uv) -> tuple[np.ndarray, np.ndarray]:
        """World ray (origin, unit direction) through an undistorted pixel."""
        u, v = float(uv[0]), float(uv[1])
        d_cam = np.array([(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0])
        d = self.R.T @ d_cam
        return self.position, d / np.linalg.norm(d)


def cameras_from_rig(rig) -> list[PinholeCamera]:
    """All cameras of a ``middleware.config.OverheadRig``."""
    return [PinholeCamera.from_config(c) for c in rig.cameras]
