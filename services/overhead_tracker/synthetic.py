"""Synthetic overhead frames for tests and development (no simulator needed).

Flat-shaded 3D boxes — a floor of tiles, optional clutter boxes, and people made of trousers,
shirt, head and hair boxes — projected into the pinhole cameras of the rig and filled with
``cv2.fillConvexPoly`` (painter's algorithm, far faces first). Simple shading per face normal and
Gaussian pixel noise keep the colour statistics from being trivially clean.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera_model import PinholeCamera

RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Person:
    x: float
    y: float
    yaw: float = 0.0  # rad; 0 faces −y
    height: float = 1.78
    shirt: RGB = (0.15, 0.25, 0.6)
    trousers: RGB = (0.15, 0.15, 0.18)
    skin: RGB = (0.85, 0.68, 0.55)
    hair: RGB = (0.2, 0.14, 0.1)
    sitting: bool = False


_FACES = [(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (0, 3, 7, 4)]
_NORMALS = np.array([[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]], float)
_LIGHT = np.array([0.3, -0.4, 0.87])


def _box(centre, size, yaw=0.0):
    cx, cy, cz = centre
    sx, sy, sz = (s / 2 for s in size)
    corners = np.array([[-sx, -sy, -sz], [sx, -sy, -sz], [sx, sy, -sz], [-sx, sy, -sz],
                        [-sx, -sy, sz], [sx, -sy, sz], [sx, sy, sz], [-sx, sy, sz]])
    c, s = np.cos(yaw), np.sin(yaw)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return corners @ Rz.T + (cx, cy, cz), _NORMALS @ Rz.T


def person_boxes(p: Person) -> list[tuple[np.ndarray, np.ndarray, RGB]]:
    H = p.height
    parts = []
    if p.sitting:
        hip = 0.47
        top = hip + 0.52 * H - 0.05
        parts.append(((0, -0.2, hip / 2), (0.36, 0.4, hip), p.trousers))  # lower legs + seat
        parts.append(((0, 0.0, hip + 0.3 * H / 2), (0.44, 0.26, 0.3 * H), p.shirt))
        base = hip + 0.3 * H
    else:
        top = H
        parts.append(((0, 0, 0.25 * H), (0.34, 0.22, 0.5 * H), p.trousers))
        parts.append(((0, 0, 0.5 * H + 0.16 * H), (0.46, 0.26, 0.32 * H), p.shirt))
        base = 0.82 * H
    head_h = top - base
    parts.append(((0, 0, base + head_h * 0.4), (0.18, 0.2, head_h * 0.8), p.skin))
    parts.append(((0, 0.02, top - head_h * 0.1), (0.2, 0.22, head_h * 0.2), p.hair))
    c, s = np.cos(p.yaw), np.sin(p.yaw)
    out = []
    for (ox, oy, oz), size, col in parts:
        wx, wy = p.x + c * ox - s * oy, p.y + s * ox + c * oy
        corners, normals = _box((wx, wy, oz), size, p.yaw)
        out.append((corners, normals, col))
    return out


def floor_tiles(clutter: bool, rng: np.random.Generator, tile=0.5):
    """Floor (and the set wall at y = 3) as coloured tiles; green for the green wall studio."""
    boxes = []
    xs = np.arange(-4.5, 4.5, tile)
    ys = np.arange(-4.0, 3.0, tile)
    for x in xs:
        for y in ys:
            if clutter:
                col = tuple(rng.uniform(0.1, 0.9, 3))
            else:
                col = (0.1, 0.6 + 0.05 * rng.standard_normal(), 0.15)
            boxes.append((np.array([[x, y, 0], [x + tile, y, 0], [x + tile, y + tile, 0], [x, y + tile, 0]]), col))
    for x in xs:
        for z in np.arange(0, 3.0, tile):
            col = tuple(rng.uniform(0.1, 0.9, 3)) if clutter else (0.1, 0.65, 0.15)
            boxes.append((np.array([[x, 3, z], [x + tile, 3, z], [x + tile, 3, z + tile], [x, 3, z + tile]]), col))
    return boxes


class SyntheticStudio:
    def __init__(self, cameras: list[PinholeCamera], clutter: bool = False, seed: int = 0,
                 noise_std: float = 3.0, clutter_boxes: int = 0):
        self.cameras = cameras
        self.rng = np.random.default_rng(seed)
        self.noise_std = noise_std
        self.background = []
        quads = floor_tiles(clutter, self.rng)
        props = []
        for _ in range(clutter_boxes):
            x, y = self.rng.uniform(-4, 4), self.rng.uniform(-3.5, 2.8)
            if np.hypot(x, y) < 1.2:
                continue
            size = self.rng.uniform(0.3, 1.0, 3)
            corners, normals = _box((x, y, size[2] / 2), size, self.rng.uniform(0, np.pi))
            props.append((corners, normals, tuple(self.rng.uniform(0.05, 0.95, 3))))
        for cam in cameras:
            img = np.zeros((cam.height, cam.width, 3), np.uint8)
            for q, col in quads:
                self._poly(img, cam, q, col, 1.0)
            for b in sorted(props, key=lambda b: -np.linalg.norm(b[0].mean(0) - cam.position)):
                self._draw_box(img, cam, b)
            self.background.append(img)

    @staticmethod
    def _poly(img, cam: PinholeCamera, pts3, col, shade):
        uv, front = cam.project(pts3)
        if not front.all():
            return
        colour = tuple(float(np.clip(c * shade * 255, 0, 255)) for c in col)
        cv2.fillConvexPoly(img, np.round(uv * 16).astype(np.int32), colour, lineType=cv2.LINE_AA, shift=4)

    def _draw_box(self, img, cam, box):
        corners, normals, col = box
        centre = corners.mean(0)
        order = []
        for f, n in zip(_FACES, normals):
            fc = corners[list(f)].mean(0)
            if np.dot(n, cam.position - fc) <= 0:
                continue  # back face
            order.append((np.linalg.norm(fc - cam.position), f, n))
        for _, f, n in sorted(order, key=lambda o: -o[0]):
            shade = 0.55 + 0.45 * max(0.0, float(np.dot(n, _LIGHT)))
            self._poly(img, cam, corners[list(f)], col, shade)
        return centre

    def render(self, people: list[Person]) -> list[np.ndarray]:
        out = []
        boxes = [b for p in people for b in person_boxes(p)]
        for cam, bg in zip(self.cameras, self.background):
            img = bg.copy()
            for b in sorted(boxes, key=lambda b: -np.linalg.norm(b[0].mean(0) - cam.position)):
                self._draw_box(img, cam, b)
            if self.noise_std > 0:
                noise = self.rng.normal(0, self.noise_std, img.shape)
                img = np.clip(img + noise, 0, 255).astype(np.uint8)
            out.append(img)
        return out
