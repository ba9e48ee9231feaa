"""The omega contour of the presenter's head, neck and shoulders (paper Sec. III-A, III-C).

The paper models the target of every robot camera as a fixed omega shape posed by the planar
state s = (x, y, h, θ) (Sec. III-C): (x, y) is the neck point (middle of the shoulder line),
h the image distance from the shoulder line to the top of the head and θ the angle of the
shoulder line. The shape is written in *model units* of h with the neck point at the origin,
x right and y down (image convention), so the head top is (0, -1), and it is posed by

    h_i(s) = (x, y) + h · R(θ) · p_i

The curve is open: it starts low on the image-left upper arm, runs over the left shoulder,
up the neck, around the head and down the right side — the torso below continues the
foreground, so there is no contour there. Normals point *into* the presenter (the foreground
side F of the CCD statistics, eq. 2).

Proportions come from the configured presenter (``presenter.build`` widens the shoulders);
``height_m`` cancels out because every length is relative to h. The defaults are the
proportions of the simulated presenter (robot_sim's body model); departures from the paper:
none — the paper gives no proportions.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["OmegaProportions", "OmegaShape", "pose_contour", "contour_jacobian_n", "render_mask"]


@dataclass(frozen=True)
class OmegaProportions:
    """Head-and-shoulders proportions in units of h (shoulder line to head top)."""

    head_half_width: float = 0.30      # half of the head's widest breadth
    head_height: float = 0.72          # head top to chin
    neck_half_width: float = 0.19      # half neck breadth where it leaves the head
    neck_base_half_width: float = 0.26  # half neck breadth where it meets the trapezius
    neck_base_y: float = -0.20         # where the neck meets the shoulder slope (above the shoulder line)
    shoulder_half_width: float = 0.70  # outer edge of the deltoid (half the silhouette width)
    shoulder_top_y: float = -0.10      # top of the shoulder rounding
    shoulder_round: float = 0.16       # radius of the shoulder rounding
    arm_drop: float = 0.55             # how far down the outer arm the contour runs

    @classmethod
    def from_presenter(cls, build: float = 1.0, **overrides: float) -> "OmegaProportions":
        """Proportions for a presenter whose shoulder-width scale is ``build``."""
        base = cls(**overrides)
        return cls(**{**base.__dict__,
                      "shoulder_half_width": base.shoulder_half_width * build,
                      "neck_base_half_width": base.neck_base_half_width * (0.5 + 0.5 * build)})


def _outline(p: OmegaProportions, n_dense: int = 600) -> np.ndarray:
    """A dense polyline of the right half (x ≥ 0) from the head top to the low right arm."""
    # head: ellipse, top at y = -1, from the top (φ = 0) clockwise to where it meets the neck
    b = p.head_height / 2.0
    a = p.head_half_width
    cy = -1.0 + b
    phi_end = np.pi - np.arcsin(min(p.neck_half_width / a, 0.999))
    phi = np.linspace(0.0, phi_end, 120)
    head = np.stack([a * np.sin(phi), cy - b * np.cos(phi)], axis=1)
    # neck: straight down-and-out from the jaw to the trapezius
    neck_top = head[-1]
    neck_base = np.array([p.neck_base_half_width, p.neck_base_y])
    neck = np.linspace(neck_top, neck_base, 20)[1:]
    # trapezius slope to the start of the shoulder rounding, then a quarter circle to the arm
    r = p.shoulder_round
    centre = np.array([p.shoulder_half_width - r, p.shoulder_top_y + r])
    slope_end = centre + np.array([0.0, -r])
    slope = np.linspace(neck_base, slope_end, 20)[1:]
    ang = np.linspace(-np.pi / 2, 0.0, 20)[1:]
    rounding = centre + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    arm_top = rounding[-1]
    arm = np.linspace(arm_top, arm_top + np.array([0.0, p.arm_drop]), 20)[1:]
    right = np.concatenate([head, neck, slope, rounding, arm])
    return right


@dataclass(frozen=True)
class OmegaShape:
    """K contour points ``points`` (K, 2) and inward unit normals ``normals`` (K, 2) in model units.

    ``mp`` = m_i · p_i and ``mq`` = m_i · perp(p_i) are the constants of the normal-projected
    Jacobian (see :func:`contour_jacobian_n`).
    """

    points: np.ndarray
    normals: np.ndarray
    proportions: OmegaProportions = field(default_factory=OmegaProportions)

    @cached_property
    def mp(self) -> np.ndarray:
        return np.einsum("ij,ij->i", self.normals, self.points)

    @cached_property
    def mq(self) -> np.ndarray:
        perp = np.stack([-self.points[:, 1], self.points[:, 0]], axis=1)
        return np.einsum("ij,ij->i", self.normals, perp)

    @property
    def size(self) -> int:
        return len(self.points)

    @classmethod
    def build(cls, proportions: OmegaProportions | None = None, n_points: int = 48) -> "OmegaShape":
        """Resample the outline to ``n_points`` equally spaced by arc length (even, symmetric)."""
        if n_points < 8 or n_points % 2:
            raise ValueError(f"n_points must be an even number ≥ 8, got {n_points}")
        prop = proportions or OmegaProportions()
        right = _outline(prop)
        seg = np.linalg.norm(np.diff(right, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        half = n_points // 2
        # samples at the centres of `half` equal arcs: symmetric, none exactly on the axis
        t = (np.arange(half) + 0.5) / half * s[-1]
        pts_r = np.stack([np.interp(t, s, right[:, 0]), np.interp(t, s, right[:, 1])], axis=1)
        pts_l = pts_r[::-1] * np.array([-1.0, 1.0])
        pts = np.concatenate([pts_l, pts_r])  # image-left arm → head → image-right arm
        # tangent by central differences on the dense outline, mirrored likewise
        tan_dense = np.gradient(right, s, axis=0)
        tan_r = np.stack([np.interp(t, s, tan_dense[:, 0]), np.interp(t, s, tan_dense[:, 1])], axis=1)
        # the left half runs in the opposite direction: mirror x and reverse → tangent (tx, -ty)
        tan_l = (tan_r * np.array([1.0, -1.0]))[::-1]
        tan = np.concatenate([tan_l, tan_r])
        tan /= np.linalg.norm(tan, axis=1, keepdims=True)
        # walking left→right over the head (x increasing, y down), inward is +90° in image axes
        normals = np.stack([-tan[:, 1], tan[:, 0]], axis=1)
        return cls(points=pts, normals=normals, proportions=prop)


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def pose_contour(shape: OmegaShape, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image contour points h_i(s) (K, 2) and inward unit normals n_i (K, 2) at ``pose``."""
    x, y, h, theta = pose
    r = _rot(theta)
    pts = shape.points @ (h * r).T + np.array([x, y])
    nrm = shape.normals @ r.T
    return pts, nrm


def contour_jacobian_n(shape: OmegaShape, pose: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """n_iᵀ ∂h_i/∂s (K, 4), the normal component of the contour Jacobian used by eq. 7.

    With h_i = t + h R(θ) p_i and n_i = R(θ) m_i:
    ∂h_i/∂(x, y) = I, ∂h_i/∂h = R p_i, ∂h_i/∂θ = h R perp(p_i), perp(p) = (−p_y, p_x), so
    n_iᵀ ∂h_i/∂s = (n_x, n_y, m_i·p_i, h m_i·perp(p_i)) — rotation cancels in the last two.
    """
    h = pose[2]
    return np.column_stack([normals[:, 0], normals[:, 1], shape.mp, h * shape.mq])


def render_mask(proportions: OmegaProportions | None, pose: np.ndarray, size: tuple[int, int],
                supersample: int = 8) -> np.ndarray:
    """Anti-aliased float mask (H, W) ∈ [0, 1] of the head-and-shoulders silhouette at ``pose``.

    The torso continues straight down from the arms to the image bottom. Used to draw synthetic
    test frames with a known pose (pixel centres at integer coordinates, as in the CCD sampling).
    """
    import cv2

    H, W = size
    right = _outline(proportions or OmegaProportions())
    left = (right * np.array([-1.0, 1.0]))[::-1]
    outline = np.concatenate([left, right])
    x, y, h, theta = (float(v) for v in pose)
    r = _rot(theta)
    pts = outline @ (h * r).T + np.array([x, y])
    far = 4.0 * (H + W)
    down = r @ np.array([0.0, 1.0])
    poly = np.concatenate([pts, [pts[-1] + far * down, pts[0] + far * down]])
    k = supersample
    hi = np.zeros((H * k, W * k), np.uint8)
    cv2.fillPoly(hi, [np.round(poly * k + (k - 1) / 2.0).astype(np.int32)], 255, lineType=cv2.LINE_8)
    return cv2.resize(hi, (W, H), interpolation=cv2.INTER_AREA).astype(np.float64) / 255.0
