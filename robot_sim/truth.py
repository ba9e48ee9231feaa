"""Ground truth: the presenter's reference pose and visible fraction per camera.

Definitions (also in robot_sim/README.md; shared with every benchmark, docs/metrics.md):

- 3D landmarks of the presenter's body model: the shoulder points S_l, S_r (outer ends of the
  shoulder line, at shoulder height 0.818 H on the torso), the neck point N = (S_l + S_r)/2 (on
  the body axis, inside the torso, so it always projects onto the presenter), the head top T
  (top of the head ellipsoid along the head's up axis).
- Reference pose in a camera with intrinsics K and pose T_wc (OpenCV pinhole, no distortion):
  (x, y) = π(N); h = |π(T) − π(N)| (pixels); θ = atan2(dy, dx) of the vector from the image-left
  to the image-right of π(S_l), π(S_r) (radians, in (−π/2, π/2]).
- Visible fraction: the head-and-shoulders silhouette is the set of pixels covered by the
  presenter's head, neck and chest parts (chest = torso from 0.16·H/1.78 m below the shoulder line
  up, which carries the shoulder slopes: the omega) when rendered alone on an unbounded image
  plane of the same camera. Visible fraction = (silhouette pixels that lie inside the image and
  show one of those same parts in the full render) / (all silhouette pixels). Occluders are props,
  other people, robots and the presenter's own arms and hands. Computed with pybullet renders
  in the same client and renderer as the image (so the rasterization is identical): the
  silhouette is rendered with every other body moved out of sight through an off-axis window
  covering the silhouette's projected bounding box at the camera's pixel scale (decimated by an
  integer factor when larger than 1280 px); a silhouette pixel shows the part in the full render
  when the image's depth there is the silhouette render's within one depth-buffer step (nothing
  nearer), so neither render needs a segmentation pass (a decimated window samples the image's
  segmentation mask instead).
  pybullet's EGL plugin keeps one scene per process, so a second presenter-only client is not an
  option.
- Facing: the horizontal angle between the head's forward axis and the direction from the head
  to the camera is below 30°.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from .render import Intrinsics, Lighting, RenderResult, project, render

MAX_WINDOW_PX = 1280
# pybullet's EGL depth buffer has 16-bit steps (1/65536): two renders of the same triangle at the
# same pixel agree within one step, so an occluder within one step of a part (about 1.4 mm at
# 3 m, e.g. the upper arm lying against the chest) counts as not hiding it
DEPTH_SAME = 1.6e-5
FACING_DEG = 30.0


@dataclass(frozen=True)
class ReferencePose:
    x: float
    y: float
    h: float
    theta: float
    distance_m: float
    in_front: bool
    facing: bool


def reference_pose(K: Intrinsics, T_wc: np.ndarray, lm: dict[str, np.ndarray]) -> ReferencePose:
    pts = project(K, T_wc, [lm["neck"], lm["head_top"], lm["shoulder_l"], lm["shoulder_r"]])
    n, t, a, b = pts
    if a[0] > b[0]:
        a, b = b, a
    theta = math.atan2(b[1] - a[1], b[0] - a[0])
    h = float(math.hypot(t[0] - n[0], t[1] - n[1]))
    cam = T_wc[:3, 3]
    d = cam - lm["head_centre"]
    fwd = lm["forward"]
    ang = math.degrees(abs(math.atan2(fwd[0] * d[1] - fwd[1] * d[0], fwd[0] * d[0] + fwd[1] * d[1])))
    return ReferencePose(float(n[0]), float(n[1]), h, float(theta), float(np.linalg.norm(cam - lm["neck"])),
                         bool(min(n[2], t[2], a[2], b[2]) > 0.05), ang < FACING_DEG)


def silhouette_window(K: Intrinsics, T_wc: np.ndarray, corners_world: np.ndarray):
    """(u0, v0, w, h, k): integer window (in image pixels) covering the projected corners, and the
    decimation factor k; None when the silhouette is behind the camera."""
    P = project(K, T_wc, corners_world)
    front = P[:, 2] > 0.05
    if not front.any():
        return None
    if not front.all():  # straddles the camera plane: cover a generous area around the image
        u0, v0, u1, v1 = -K.width, -K.height, 2 * K.width, 2 * K.height
    else:
        u0, v0 = math.floor(P[:, 0].min()) - 2, math.floor(P[:, 1].min()) - 2
        u1, v1 = math.ceil(P[:, 0].max()) + 3, math.ceil(P[:, 1].max()) + 3
    w, h = u1 - u0, v1 - v0
    k = max(1, math.ceil(max(w, h) / MAX_WINDOW_PX))
    return u0, v0, w, h, k


def visible_fraction(client: int, renderer: str, K: Intrinsics, T_wc: np.ndarray,
                     main: RenderResult, hs_ids: set[int], corners_world: np.ndarray,
                     image_mask: bool = False) -> float:
    """Fraction of the head-and-shoulders silhouette visible in ``main``, the camera's image (see
    module docstring). Moves every body but ``hs_ids`` away for the silhouette render and puts
    them back.

    At the image's own pixel scale (the usual case) a silhouette pixel is shown when the image's
    depth there equals the silhouette render's (the same triangle rasterized by the same renderer
    at the same pixel; anything in front is nearer): then neither render needs a segmentation
    mask, since every pixel of the silhouette render is a head-and-shoulders part. When the
    window is decimated, or with ``image_mask``, the image's mask is sampled instead (rendered here
    if ``main`` has none)."""
    win = silhouette_window(K, T_wc, corners_world)
    if win is None:
        return 0.0
    u0, v0, w, h, k = win
    from_mask = k > 1 or image_mask
    if from_mask and main.seg is None:
        main = render(client, renderer, K, T_wc, Lighting(), seg=True)
    if k == 1:
        Kw, window, ww, hh = K, (u0, v0, w, h), w, h
    else:  # same image plane at 1/k resolution; coarse pixel i is centred on fine pixel u0 + k·i + (k−1)/2
        ww, hh = math.ceil(w / k), math.ceil(h / k)
        Kw = Intrinsics(K.width, K.height, K.fx / k, K.fy / k, (K.cx + 0.5) / k - 0.5, (K.cy + 0.5) / k - 0.5)
        window = (math.floor(u0 / k), math.floor(v0 / k), ww, hh)
    others = [b for b in (p.getBodyUniqueId(i, physicsClientId=client)
                          for i in range(p.getNumBodies(physicsClientId=client))) if b not in hs_ids]
    saved = [p.getBasePositionAndOrientation(b, physicsClientId=client) for b in others]
    try:
        for b, (pos, orn) in zip(others, saved):
            p.resetBasePositionAndOrientation(b, (pos[0], pos[1], pos[2] - 1000.0), orn, physicsClientId=client)
        alone = render(client, renderer, Kw, T_wc, Lighting(), window=window, seg=from_mask)
    finally:
        for b, (pos, orn) in zip(others, saved):
            p.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=client)
    sil = np.isin(alone.seg, list(hs_ids)) if from_mask else alone.depth_buf < 1.0
    total = int(sil.sum())
    if total == 0:
        return 0.0
    jj, ii = np.nonzero(sil)
    if k == 1:
        fu, fv = ii + u0, jj + v0
    else:
        fu = np.round(k * (ii + window[0]) + (k - 1) / 2).astype(int)
        fv = np.round(k * (jj + window[1]) + (k - 1) / 2).astype(int)
    inside = (fu >= 0) & (fu < K.width) & (fv >= 0) & (fv < K.height)
    shown = np.zeros_like(inside)
    idx = np.nonzero(inside)[0]
    if from_mask:
        shown[idx] = np.isin(main.seg[fv[idx], fu[idx]], list(hs_ids))
    else:
        shown[idx] = np.abs(main.depth_buf[fv[idx], fu[idx]] - alone.depth_buf[jj[idx], ii[idx]]) <= DEPTH_SAME
    return float(shown.sum()) / total
