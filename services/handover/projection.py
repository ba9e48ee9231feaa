"""Project the overhead 3D estimate into a posed, zoomed robot camera (paper Sec. III-A and
III-E: the overhead tracker re-initialises a lost camera tracker).

Input: the ``camera_optical`` pose in the world (4×4 world_T_optical from forward kinematics and
the robot base; OpenCV axes: z along the lens axis, x right, y down), the zoom as a horizontal
field of view and the image size. Intrinsics follow the studio convention fx = fy =
(W/2)/tan(hfov/2), cx = W/2, cy = H/2, pixel centres at integer coordinates.

Output: the omega pose (x, y, h, θ) of the presenter's head and shoulders as the trackers define
it (notes/common.md): (x, y) the projected neck point (middle of the shoulder line), h the image
distance from the shoulder line to the top of the head, θ the angle of the projected shoulder line
from the image-left to the image-right shoulder. The overhead tracker knows the presenter's
position, not the yaw: the shoulder line is assumed square to the camera (the presenter faces it,
the usual case on air); θ then follows from the camera's roll. Pure numpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# body proportions (fractions of the standing height), the simulated presenter's too
NECK_FRACTION = 0.818  # shoulder line height / standing height (anthropometric)
SHOULDER_HALF_WIDTH_M = 0.215  # at 1.78 m, build 1.0 (anthropometric)


def intrinsics(hfov_deg: float, width: int, height: int) -> tuple[float, float, float, float]:
    """fx, fy, cx, cy of a camera zoomed to ``hfov_deg``."""
    if not 0 < hfov_deg < 180:
        raise ValueError(f"hfov must be in (0, 180) degrees, got {hfov_deg}")
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return f, f, width / 2.0, height / 2.0


def project_points(world_T_optical: np.ndarray, hfov_deg: float, width: int, height: int,
                   points_world) -> np.ndarray:
    """(N, 3) array of (u, v, depth) per world point; depth ≤ 0 means behind the camera."""
    T = np.asarray(world_T_optical, float)
    if T.shape != (4, 4):
        raise ValueError(f"world_T_optical must be 4x4, got {T.shape}")
    fx, fy, cx, cy = intrinsics(hfov_deg, width, height)
    P = np.atleast_2d(np.asarray(points_world, float))
    R, c = T[:3, :3], T[:3, 3]
    Xc = (P - c) @ R  # = R^T (P − c) per row
    z = Xc[:, 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    return np.stack([fx * Xc[:, 0] / zs + cx, fy * Xc[:, 1] / zs + cy, z], axis=1)


def project_point(world_T_optical: np.ndarray, hfov_deg: float, width: int, height: int,
                  point_world) -> tuple[float, float, float]:
    u, v, d = project_points(world_T_optical, hfov_deg, width, height, [point_world])[0]
    return float(u), float(v), float(d)


def point_in_view(u: float, v: float, depth: float, width: int, height: int, margin_px: float = 0.0) -> bool:
    """In front of the lens and inside the image shrunk by ``margin_px``."""
    return bool(depth > 0.05 and margin_px <= u <= width - 1 - margin_px and margin_px <= v <= height - 1 - margin_px)


@dataclass(frozen=True)
class OmegaPose:
    x: float
    y: float
    h: float
    theta: float
    depth_m: float  # distance of the neck point along the lens axis
    in_view: bool  # neck point and head top in front of the lens and inside the image


def presenter_points(position, height_m: float, neck_fraction: float = NECK_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """World neck point and head top of a presenter standing at ``position`` = (x, y, z floor)."""
    x, y, z = (float(v) for v in position)
    return np.array([x, y, z + neck_fraction * height_m]), np.array([x, y, z + height_m])


def project_presenter(world_T_optical: np.ndarray, hfov_deg: float, width: int, height: int,
                      position, height_m: float = 1.78, neck_fraction: float = NECK_FRACTION,
                      shoulder_half_width_m: float = SHOULDER_HALF_WIDTH_M,
                      margin_px: float = 0.0) -> OmegaPose:
    """Omega pose (x, y, h, θ) of the presenter's head and shoulders in a posed, zoomed camera.

    ``position`` is the overhead estimate (x, y of the presenter on the floor, z the floor height
    under them).
    """
    neck, top = presenter_points(position, height_m, neck_fraction)
    c = np.asarray(world_T_optical, float)[:3, 3]
    look = neck - c
    side = np.array([look[1], -look[0], 0.0])  # horizontal, square to the line of sight
    n = np.linalg.norm(side)
    side = side / n if n > 1e-9 else np.asarray(world_T_optical, float)[:3, 0]
    pts = project_points(world_T_optical, hfov_deg, width, height,
                         [neck, top, neck - side * shoulder_half_width_m, neck + side * shoulder_half_width_m])
    (nu, nv, nd), (tu, tv, td), a, b = pts
    left, right = (a, b) if a[0] <= b[0] else (b, a)
    dx, dy = right[0] - left[0], right[1] - left[1]
    theta = math.atan2(dy, dx)
    # distance from the head top to the shoulder line (through the neck point, direction θ)
    ex, ey = math.cos(theta), math.sin(theta)
    h = abs(-(tu - nu) * ey + (tv - nv) * ex)
    inside = (point_in_view(nu, nv, nd, width, height, margin_px)
              and point_in_view(tu, tv, td, width, height, margin_px))
    return OmegaPose(x=float(nu), y=float(nv), h=float(h), theta=float(theta), depth_m=float(nd), in_view=inside)


def pixel_ray(world_T_optical: np.ndarray, hfov_deg: float, width: int, height: int,
              u: float, v: float) -> tuple[np.ndarray, np.ndarray]:
    """(camera centre, unit world direction) of the ray through pixel (u, v)."""
    T = np.asarray(world_T_optical, float)
    fx, fy, cx, cy = intrinsics(hfov_deg, width, height)
    d = T[:3, :3] @ np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
    return T[:3, 3].copy(), d / np.linalg.norm(d)


def rays_meet(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray],
              min_angle_deg: float = 5.0) -> tuple[np.ndarray, float] | None:
    """Where two rays (centre, unit direction) come closest: (midpoint of the closest points, their
    distance in metres); None when they are nearly parallel (less than ``min_angle_deg`` apart,
    no depth from them) or meet behind either camera."""
    (p, d), (q, e) = a, b
    w = p - q
    c = float(d @ e)
    den = 1.0 - c * c
    if den < math.sin(math.radians(min_angle_deg)) ** 2:
        return None
    s = (c * float(e @ w) - float(d @ w)) / den
    t = (float(e @ w) - c * float(d @ w)) / den
    if s <= 0 or t <= 0:
        return None
    x, y = p + s * d, q + t * e
    return (x + y) / 2.0, float(np.linalg.norm(x - y))
