"""Camera rendering: pinhole model, pybullet renderer choice, focus blur (issue 3 §4).

The camera model is the one every tracker assumes (notes/common.md): OpenCV axes (z forward,
x right, y down), zoom as a horizontal field of view, fx = fy = (W/2)/tan(hfov/2), cx = W/2,
cy = H/2, pixel centres at integer coordinates. The OpenGL projection handed to pybullet is
built from these intrinsics with the half-pixel shift between OpenGL (pixel centre at i + 0.5)
and OpenCV (centre at i), so a world point projected with :func:`project` lands on the pixel
that renders it (tested in tests/test_sim_truth.py).

Renderer: pybullet's EGL plugin (hardware OpenGL path, here Mesa llvmpipe) when it loads,
else TinyRenderer; the choice is logged and carried in every Frame's ``renderer`` field.
Departure: EGL in pybullet 3.2.7 honours only the light direction, so the studio light's
intensity and colour are applied as a per-channel gain after rendering (same for both
renderers), see :class:`Lighting`.
"""
from __future__ import annotations

import logging
import math
import pkgutil
from dataclasses import dataclass

import cv2
import numpy as np
import pybullet as p

log = logging.getLogger("robot_sim.render")

NEAR_M = 0.1  # EGL's depth buffer is coarse: keep near/far ratio moderate
FAR_M = 40.0


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_hfov(cls, hfov_deg: float, width: int, height: int) -> "Intrinsics":
        f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(width, height, f, f, width / 2.0, height / 2.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.width / 2.0 / self.fx))


# Where each renderer puts pixel centres relative to OpenCV's integer centres (measured with a
# small sphere's segmentation centroid; TinyRenderer rasterizes with its y axis flipped).
PIXEL_CENTRE = {"egl": (0.5, 0.5), "tiny": (0.0, 1.0)}


def projection_matrix(K: Intrinsics, near: float = NEAR_M, far: float = FAR_M,
                      window: tuple[int, int, int, int] | None = None,
                      renderer: str = "egl") -> list[float]:
    """OpenGL projection (column-major, pybullet's layout) equal to the OpenCV intrinsics.

    ``window = (u0, v0, w, h)`` renders only that pixel window of the (possibly larger than the
    image) image plane at the same scale: pixel (i, j) of the window is image pixel (u0+i, v0+j).
    """
    u0, v0, w, h = window if window else (0, 0, K.width, K.height)
    ox, oy = PIXEL_CENTRE.get(renderer, (0.5, 0.5))
    cx, cy = K.cx - u0 + ox, K.cy - v0 + oy
    P = np.zeros((4, 4))
    P[0, 0] = 2 * K.fx / w
    P[0, 2] = 1 - 2 * cx / w
    P[1, 1] = 2 * K.fy / h
    P[1, 2] = 2 * cy / h - 1
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = -1
    return [float(v) for v in P.T.ravel()]


_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(T_world_cam: np.ndarray) -> list[float]:
    """OpenGL view matrix (column-major) of an OpenCV-convention camera pose."""
    V = _GL_FROM_CV @ np.linalg.inv(T_world_cam)
    return [float(v) for v in V.T.ravel()]


def project(K: Intrinsics, T_world_cam: np.ndarray, pts_world) -> np.ndarray:
    """Pixel coordinates (N x 2) and depth (N,) of world points; depth ≤ 0 is behind."""
    P = np.atleast_2d(np.asarray(pts_world, float))
    T_cw = np.linalg.inv(T_world_cam)
    Xc = P @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = Xc[:, 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    uv = np.stack([K.fx * Xc[:, 0] / zs + K.cx, K.fy * Xc[:, 1] / zs + K.cy], axis=1)
    return np.concatenate([uv, z[:, None]], axis=1)


def depth_from_buffer(depth_buf: np.ndarray, near: float = NEAR_M, far: float = FAR_M) -> np.ndarray:
    """Metric z-depth from pybullet's non-linear depth buffer."""
    return far * near / (far - (far - near) * depth_buf)


@dataclass
class Lighting:
    """The studio's key light: direction (world, towards the light), intensity and colour.

    Ambient/diffuse/specular coefficients reach TinyRenderer only; intensity and colour act as
    a gain on the rendered image for both renderers (see module docstring).
    """

    direction: tuple[float, float, float] = (0.3, -1.0, 2.0)
    intensity: float = 1.0
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.4
    specular: float = 0.05

    def gain(self) -> np.ndarray:
        return self.intensity * np.asarray(self.color, float)


def load_renderer(client: int, want: str = "auto") -> str:
    """Load the EGL plugin into ``client`` when wanted and possible; return 'egl' or 'tiny'."""
    if want == "tiny":
        return "tiny"
    try:
        loader = pkgutil.get_loader("eglRenderer")
        plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=client) \
            if loader else -1
    except Exception as exc:  # noqa: BLE001 - any failure means: fall back
        log.warning("EGL renderer plugin failed to load (%s); using TinyRenderer", exc)
        plugin = -1
    if plugin < 0:
        if want == "egl":
            raise RuntimeError("renderer 'egl' requested but pybullet's eglRenderer plugin did not load")
        log.info("renderer: tiny (EGL plugin unavailable)")
        return "tiny"
    return "egl"


@dataclass
class RenderResult:
    rgb: np.ndarray  # H x W x 3 uint8
    seg: np.ndarray  # H x W int32, body unique id (−1 background)
    depth: np.ndarray  # H x W float32 metres (z-depth)


def render(client: int, renderer: str, K: Intrinsics, T_world_cam: np.ndarray, light: Lighting,
           window: tuple[int, int, int, int] | None = None) -> RenderResult:
    w, h = (window[2], window[3]) if window else (K.width, K.height)
    kw = dict(lightDirection=list(light.direction))
    if renderer == "tiny":
        kw.update(lightAmbientCoeff=light.ambient, lightDiffuseCoeff=light.diffuse,
                  lightSpecularCoeff=light.specular, shadow=0)
    _, _, rgba, dep, seg = p.getCameraImage(
        w, h, view_matrix(T_world_cam), projection_matrix(K, window=window, renderer=renderer),
        renderer=p.ER_BULLET_HARDWARE_OPENGL if renderer == "egl" else p.ER_TINY_RENDERER,
        physicsClientId=client, **kw)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)
    seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
    depth = depth_from_buffer(np.asarray(dep, dtype=np.float32).reshape(h, w))
    rgb = rgba[..., :3]
    g = light.gain()
    if not np.allclose(g, 1.0):
        rgb = np.clip(rgb.astype(np.float32) * g, 0, 255).astype(np.uint8)
    else:
        rgb = np.ascontiguousarray(rgb)
    return RenderResult(rgb, seg, depth.astype(np.float32))


# --------------------------------------------------------------------------- focus
APERTURE_M = 0.012  # effective lens aperture radius behind the blur model below
_BLUR_LEVELS = (0.0, 0.7, 1.4, 2.8, 5.6, 11.2)  # Gaussian sigmas, px


def blur_sigma_px(K: Intrinsics, focus_m: float, depth_m) -> np.ndarray:
    """Defocus blur (Gaussian sigma, px) of a point at ``depth_m`` with the lens focused at
    ``focus_m``: thin-lens circle of confusion radius ≈ A·f·|1/s − 1/d| (f in pixels), halved
    to a Gaussian sigma. Grows with the focus-distance error, shrinks with a wider zoom."""
    d = np.maximum(np.asarray(depth_m, float), NEAR_M)
    return 0.5 * APERTURE_M * K.fx * np.abs(1.0 / max(focus_m, 1e-3) - 1.0 / d)


def apply_focus(rgb: np.ndarray, depth: np.ndarray, K: Intrinsics, focus_m: float) -> np.ndarray:
    """Depth-dependent defocus: per pixel, a linear blend of the two Gaussian-blurred copies whose
    sigmas bracket the pixel's blur sigma (tent weights over the levels in ``_BLUR_LEVELS``)."""
    sig = blur_sigma_px(K, focus_m, depth).astype(np.float32)
    top = float(sig.max())
    if top < 0.35:
        return rgb
    lv = [v for v in _BLUR_LEVELS if v < top] + [next((v for v in _BLUR_LEVELS if v >= top), _BLUR_LEVELS[-1])]
    lv = np.asarray(sorted(set(lv)), np.float32)
    flat = np.clip(sig, 0.0, lv[-1]).ravel()
    out = np.zeros(rgb.shape, np.float32)
    for i, s_i in enumerate(lv):
        onehot = np.zeros(len(lv), np.float32)
        onehot[i] = 1.0
        w = np.interp(flat, lv, onehot).astype(np.float32).reshape(sig.shape)
        if not w.any():
            continue
        img = rgb if s_i == 0 else cv2.GaussianBlur(rgb, (0, 0), float(s_i))
        out += img * w[..., None]
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


@dataclass
class SensorNoise:
    """Seeded Gaussian sensor noise (std in grey levels); deterministic per (seed, camera, frame).

    Drawn as random bytes through a table of 256 Gaussian quantiles (a 256-level discretized
    Gaussian): an order of magnitude cheaper than a float normal generator on this machine."""

    std: float = 1.5
    seed: int = 0

    def __post_init__(self) -> None:
        from statistics import NormalDist

        nd = NormalDist(0.0, 1.0)
        self._lut = np.array([nd.inv_cdf((k + 0.5) / 256) for k in range(256)], np.float32) * self.std + 0.5

    def apply(self, rgb: np.ndarray, camera: str, seq: int) -> np.ndarray:
        if self.std <= 0:
            return rgb
        rng = np.random.default_rng((self.seed, zlib_crc(camera), seq))
        idx = np.frombuffer(rng.bytes(rgb.size), np.uint8).reshape(rgb.shape)
        n = self._lut[idx]
        n += rgb
        return np.clip(n, 0, 255).astype(np.uint8)


def zlib_crc(s: str) -> int:
    import zlib

    return zlib.crc32(s.encode())
