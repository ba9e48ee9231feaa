"""Colour likelihood of the overhead tracker (paper Sec. III-D 1 and 3, eqs. 11–12).

Pre-processing (III-D 1): RGB → HSV per camera, with an optional background subtraction
(OpenCV MOG2) before the colour conversion. Each pixel becomes one H–S bin of a 10×10 grid
(``bin = 10·h + s``); masked-out (background) pixels and samples outside the image fall into one
extra bin ``OTHER_BIN`` that counts in the normalisation but never matches the reference, so a box
that covers less of the presenter scores lower.

Likelihood (III-D 3): every hypothesis' person box is represented by a fixed 3D grid of sample
points inside the box; projecting them with the camera's calibrated intrinsics and extrinsics
gives a fixed number of samples inside the projected box whatever its size. Their bins are
histogrammed for all particles and cameras at once with one ``np.bincount`` (no per-particle
loop). Bhattacharyya distance to the reference, eq. (11):
``B_c = [1 − Σ_n √(q*_c(n) q_c(s, n))]^½``.

Joint likelihood — departure from the printed eq. (12). The paper prints
``P ∝ exp(−Σ_c log(B_c²/λ))`` = ``Π_c λ / B_c²`` while saying "independent Gaussian models in
the overall residual with a given covariance λ". The printed form is not Gaussian: it is a power
law that diverges as B_c → 0, and λ only scales every particle by the same factor λ^C, so it
cancels in the weight normalisation and cannot set how sharp the likelihood is. The Gaussian
model the text describes is ``P ∝ exp(−Σ_c B_c² / λ)`` (B_c a zero-mean residual with variance
λ/2); that is what :func:`joint_likelihood` computes. It is bounded by 1 (perfect match in
every camera), which also gives the loss test (Sec. III-E) a fixed scale.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .camera_model import PinholeCamera

H_BINS = 10
S_BINS = 10
N_COLOUR = H_BINS * S_BINS  # 100 colour bins, eq. (11) sums over these
OTHER_BIN = N_COLOUR  # background (masked) or outside the image
N_BINS = N_COLOUR + 1

_LUT_H = (np.arange(256) * H_BINS // 180).clip(0, H_BINS - 1).astype(np.uint8) * S_BINS  # OpenCV H ∈ [0,180)
_LUT_S = (np.arange(256) * S_BINS // 256).astype(np.uint8)
_LUT3 = np.stack([_LUT_H, _LUT_S, np.zeros(256, np.uint8)], axis=-1).reshape(256, 1, 3)
_SUM = np.array([[1.0, 1.0, 0.0]], np.float32)


def hs_bins(rgb: np.ndarray, foreground: np.ndarray | None = None, bgr: bool = False) -> np.ndarray:
    """H–S bin index (0…99) per pixel of an RGB (or BGR) uint8 image; OTHER_BIN where ``foreground`` is 0."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"need an HxWx3 uint8 image, got shape {rgb.shape} dtype {rgb.dtype}")
    hsv = cv2.cvtColor(rgb, cv2.COLOR_BGR2HSV if bgr else cv2.COLOR_RGB2HSV)
    bins = cv2.transform(cv2.LUT(hsv, _LUT3), _SUM)  # 10·hbin + sbin in one channel, in C
    if foreground is not None:
        if foreground.shape != bins.shape:
            raise ValueError(f"foreground mask {foreground.shape} does not match the image {bins.shape}")
        bins[foreground == 0] = OTHER_BIN
    return bins


def histogram(bins: np.ndarray) -> np.ndarray:
    """Normalised colour histogram (100,) of a bin image; OTHER_BIN pixels are left out."""
    counts = np.bincount(bins.ravel(), minlength=N_BINS)[:N_COLOUR].astype(float)
    total = counts.sum()
    if total <= 0:
        raise ValueError("no foreground pixels to build a histogram from")
    return counts / total


def reference_from_picture(rgb: np.ndarray, mask: np.ndarray | None = None, bgr: bool = False) -> np.ndarray:
    """Reference histogram q* from a frontal picture of the presenter (Sec. III-A), optional mask."""
    return histogram(hs_bins(rgb, mask, bgr=bgr))


class BackgroundSubtraction:
    """Optional pre-processing step (Sec. III-D 1): per-camera OpenCV MOG2 foreground masks.

    Shadows are treated as background. ``learning_rate`` 0 freezes the model after training
    (so a presenter who stands still is not absorbed into the background).
    """

    def __init__(self, history: int = 300, var_threshold: float = 16.0, learning_rate: float = -1.0):
        self._args = (int(history), float(var_threshold))
        self.learning_rate = float(learning_rate)
        self._models: dict[int, cv2.BackgroundSubtractor] = {}

    def apply(self, camera_index: int, image: np.ndarray, learning_rate: float | None = None) -> np.ndarray:
        m = self._models.get(camera_index)
        if m is None:
            m = self._models[camera_index] = cv2.createBackgroundSubtractorMOG2(*self._args, detectShadows=True)
        rate = self.learning_rate if learning_rate is None else learning_rate
        mask = m.apply(image, learningRate=rate)
        return (mask == 255).astype(np.uint8)


def box_sample_offsets(box_m, grid=(4, 3, 10)) -> np.ndarray:
    """(S, 3) sample points inside a person box (width x, depth y, height z), relative to the
    centre of its floor face: cell centres of a regular grid."""
    w, d, h = (float(v) for v in box_m)
    nx, ny, nz = (int(v) for v in grid)
    if min(w, d, h) <= 0 or min(nx, ny, nz) < 1:
        raise ValueError(f"box {box_m} and grid {grid} must be positive")
    xs = (np.arange(nx) + 0.5) / nx * w - w / 2
    ys = (np.arange(ny) + 0.5) / ny * d - d / 2
    zs = (np.arange(nz) + 0.5) / nz * h
    g = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    return g


@dataclass(frozen=True)
class Projection:
    """Flat pixel index (v·W + u) of every box sample, (C, N, S) int32, −1 outside/behind; and per
    camera the pixel rectangle (x0, y0, x1, y1) that holds every valid sample."""

    flat: np.ndarray
    rects: list[tuple[int, int, int, int]]


def _corners(offsets: np.ndarray) -> np.ndarray:
    lo, hi = offsets.min(axis=0), offsets.max(axis=0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def project_samples(cameras: list[PinholeCamera], offsets: np.ndarray, states: np.ndarray) -> Projection:
    """Pixel of each sample of each hypothesis' box in each camera.

    The state is a pure translation, so camera coordinates split into a per-particle and a
    per-sample term (R·(s + o) + t = (R·s + t) + R·o), and so does the numerator of the pinhole
    projection (fx·X + cx·Z): per camera, broadcast adds, one reciprocal and two multiplies on
    the N×S grid, no matrix product. The 8 corners of each box (N×8, cheap) give the rectangle
    holding every sample (their convex hull contains the samples). Pixels are truncated to integers
    after +0.5 (pixel centres at integers); a sample less than one pixel left of/above the image
    counts as the border pixel. Projection is undistorted pinhole: frames are undistorted by
    :class:`FrameBins`.
    """
    states = np.asarray(states, np.float64).reshape(-1, 3)
    N, S = states.shape[0], offsets.shape[0]
    flat = np.empty((len(cameras), N, S), np.int32)
    rects = []
    corners = _corners(offsets)
    for c, cam in enumerate(cameras):  # C is 2: a loop over cameras, never over particles
        W, H = cam.width, cam.height
        P = np.array([[cam.fx, 0, cam.cx + 0.5], [0, cam.fy, cam.cy + 0.5], [0, 0, 1.0]]) @ cam.R
        pt = np.array([cam.fx * cam.t[0] + (cam.cx + 0.5) * cam.t[2],
                       cam.fy * cam.t[1] + (cam.cy + 0.5) * cam.t[2], cam.t[2]])
        a = (offsets @ P.T).astype(np.float32)  # (S, 3): per-sample numerators and depth
        b64 = states @ P.T + pt  # (N, 3): per-particle terms
        b = b64.astype(np.float32)
        z = b[:, 2:3] + a[:, 2]
        inv = np.float32(1.0) / z
        ui = ((b[:, 0:1] + a[:, 0]) * inv).astype(np.int32)
        vi = ((b[:, 1:2] + a[:, 1]) * inv).astype(np.int32)
        ok = (ui.view(np.uint32) < W) & (vi.view(np.uint32) < H) & (z > 1e-2)  # negative → huge unsigned
        f = flat[c]
        np.multiply(vi, np.int32(W), out=f)
        f += ui
        np.copyto(f, -1, where=~ok)
        pc = b64[:, None, :] + corners @ P.T  # (N, 8, 3) box corners
        zc = pc[..., 2]
        if not np.all(zc > 1e-2):
            rects.append((0, 0, W, H))
            continue
        uc, vc = pc[..., 0] / zc, pc[..., 1] / zc
        rects.append((int(np.clip(np.floor(uc.min()), 0, W)), int(np.clip(np.floor(vc.min()), 0, H)),
                      int(np.clip(np.floor(uc.max()) + 1, 0, W)), int(np.clip(np.floor(vc.max()) + 1, 0, H))))
    return Projection(flat, rects)


class FrameBins:
    """H–S bins of one camera frame, computed lazily over the region the hypotheses look at.

    Bins live in a full-size flat buffer (plus one trailing OTHER_BIN for index −1), but only the
    rectangles that projections need are converted (grown when a later lookup needs more), so
    the per-frame cost follows where the particles are, not the image size. Lens distortion is
    removed by remapping the crop (``cv2.remap`` with the camera's undistortion maps), so
    projections are plain pinhole.
    """

    def __init__(self, image: np.ndarray, camera: PinholeCamera, undistort_map=None,
                 foreground: np.ndarray | None = None, bgr: bool = False):
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"camera {camera.id}: need an HxWx3 uint8 image, got shape {image.shape} dtype {image.dtype}")
        if image.shape[:2] != (camera.height, camera.width):
            raise ValueError(f"camera {camera.id}: image {image.shape[1]}x{image.shape[0]}, "
                             f"calibrated for {camera.width}x{camera.height}")
        if foreground is not None and foreground.shape != image.shape[:2]:
            raise ValueError(f"camera {camera.id}: foreground mask {foreground.shape} does not match the image")
        self.image, self.camera, self.map, self.foreground, self.bgr = image, camera, undistort_map, foreground, bgr
        self.rect = (0, 0, 0, 0)  # x0, y0, x1, y1 (exclusive) of the converted region
        self._buf = np.full(camera.width * camera.height + 1, OTHER_BIN, np.uint8)

    def _convert(self, x0: int, y0: int, x1: int, y1: int) -> None:
        fg = None
        if self.map is None:
            crop = self.image[y0:y1, x0:x1]
            if self.foreground is not None:
                fg = self.foreground[y0:y1, x0:x1]
        else:
            m1, m2 = self.map[0][y0:y1, x0:x1], self.map[1][y0:y1, x0:x1]
            crop = cv2.remap(self.image, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            if self.foreground is not None:
                fg = cv2.remap(self.foreground, m1, m2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        W, H = self.camera.width, self.camera.height
        self._buf[:-1].reshape(H, W)[y0:y1, x0:x1] = hs_bins(np.ascontiguousarray(crop), fg, bgr=self.bgr)
        self.rect = (x0, y0, x1, y1)

    def ensure(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """Convert at least the rectangle [x0, x1) × [y0, y1)."""
        if x1 <= x0 or y1 <= y0:
            return
        r = self.rect
        if r[0] <= x0 and r[1] <= y0 and x1 <= r[2] and y1 <= r[3]:
            return
        if r[2] > r[0]:
            x0, y0, x1, y1 = min(x0, r[0]), min(y0, r[1]), max(x1, r[2]), max(y1, r[3])
        self._convert(x0, y0, x1, y1)

    def lookup(self, flat: np.ndarray, rect: tuple[int, int, int, int]) -> np.ndarray:
        """Bins at flat pixel indices (−1 → OTHER_BIN); ``rect`` must hold every valid index."""
        self.ensure(*rect)
        return self._buf[flat]

    def full(self) -> np.ndarray:
        """Bins of the whole (undistorted) frame, (H, W)."""
        self.ensure(0, 0, self.camera.width, self.camera.height)
        return self._buf[:-1].reshape(self.camera.height, self.camera.width)


def box_histograms(frames: list[FrameBins], proj: Projection) -> np.ndarray:
    """Normalised (C, N, N_BINS) histograms of the projected samples; samples outside → OTHER_BIN."""
    C, N, S = proj.flat.shape
    bins = np.empty((C, N, S), np.intp)
    for c, fb in enumerate(frames):
        bins[c] = fb.lookup(proj.flat[c], proj.rects[c])
    bins += (np.arange(C * N, dtype=np.intp) * N_BINS).reshape(C, N, 1)
    counts = np.bincount(bins.ravel(), minlength=C * N * N_BINS).reshape(C, N, N_BINS)
    return counts * (1.0 / S)


def bhattacharyya_sq(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Squared Bhattacharyya distance B² = 1 − Σ_n √(q*(n) q(n)) of eq. (11).

    ``q``: (C, N, N_BINS) or (C, N, N_COLOUR); ``ref``: (C, N_COLOUR), normalised. Returns (C, N).
    """
    sq = np.sqrt(q[..., :N_COLOUR])
    coef = np.einsum("cnk,ck->cn", sq, np.sqrt(ref))
    return np.clip(1.0 - coef, 0.0, 1.0)


def bhattacharyya(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Bhattacharyya distance B of eq. (11)."""
    return np.sqrt(bhattacharyya_sq(q, ref))


def joint_likelihood(b_sq: np.ndarray, lam: float) -> np.ndarray:
    """P(z | s) = exp(−Σ_c B_c² / λ) over the cameras (Gaussian form of eq. 12, see module doc)."""
    if not lam > 0:
        raise ValueError(f"likelihood covariance λ must be > 0, got {lam}")
    return np.exp(-b_sq.sum(axis=0) / lam)


def prepare(images: list[np.ndarray], cameras: list[PinholeCamera], undistort_maps=None,
            foregrounds: list[np.ndarray | None] | None = None, bgr: bool = False) -> list[FrameBins]:
    """One :class:`FrameBins` per camera (nothing is converted until a lookup needs it)."""
    if len(images) != len(cameras):
        raise ValueError(f"{len(images)} images for {len(cameras)} cameras")
    maps = undistort_maps or [None] * len(cameras)
    fgs = foregrounds or [None] * len(cameras)
    return [FrameBins(img, cam, m, fg, bgr) for img, cam, m, fg in zip(images, cameras, maps, fgs)]


def undistort_maps(cameras: list[PinholeCamera]):
    """Remap tables per camera (None when undistorted already) for :func:`prepare`."""
    maps = []
    for cam in cameras:
        if not cam.has_distortion:
            maps.append(None)
            continue
        K = cam.K
        maps.append(cv2.initUndistortRectifyMap(K, np.asarray(cam.dist), None, K, (cam.width, cam.height), cv2.CV_16SC2))
    return maps


def learn_reference(frames: list[FrameBins], cameras: list[PinholeCamera], offsets: np.ndarray,
                    position, surround_m: float | None = 0.8) -> np.ndarray:
    """Per-camera reference q*_c (C, N_COLOUR) learned from the box at a known 3D position.

    The box also covers floor and set behind the presenter. With ``surround_m`` the colours of
    the surroundings (the same box moved ``surround_m`` to eight sides) are subtracted bin by bin
    (clipped at 0) before normalising, so the reference holds the presenter's colours and a
    change of background under the presenter does not change the likelihood.
    """
    pos = np.asarray(position, float).reshape(3)
    states = [pos]
    if surround_m:
        for a in np.arange(8) * (np.pi / 4):
            states.append(pos + surround_m * np.array([np.cos(a), np.sin(a), 0.0]))
    proj = project_samples(cameras, offsets, np.stack(states))
    q = box_histograms(frames, proj)[:, :, :N_COLOUR]  # (C, 1 + 8, 100)
    box = q[:, 0]
    if surround_m:
        box = np.clip(box - q[:, 1:].mean(axis=1), 0.0, None)
    refs = []
    for c, h in enumerate(box):
        s = h.sum()
        if s <= 0.05 * (0 if not surround_m else 1) or s <= 0:
            raise ValueError(f"camera {cameras[c].id}: the box at {list(pos)} shows no colours that "
                             "differ from its surroundings (is the presenter there?)")
        refs.append(h / s)
    return np.stack(refs)
