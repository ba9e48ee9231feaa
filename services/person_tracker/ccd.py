"""Contracting Curve Density (CCD) pose fitting of the omega contour (paper Sec. III-C.3, eqs. 2–9).

One Gauss–Newton iteration, vectorised over the K contour points and the 2D samples per point:

* eq. 2 — pixels I(h_i ± L_i d̄ n_i), d̄ = d/D, d = 1…D, are sampled (bilinear) along each normal
  n_i on both sides of the contour; per side and per point the weighted statistics up to 2nd
  order v⁰ = Σ w, v¹ = Σ w I, v² = Σ w I Iᵀ with weights w_d = exp(−κ d̄) that decay with the
  normalized distance.
* eq. 3 — the per-line statistics are blurred along the contour, ṽ_i = Σ_j exp(−λ|i−j|) v_j
  (one K×K matrix product), then normalized into local means Ī_i^{F/B} and 3×3 matrices R̄_i^{F/B}.
* eq. 4 — the fuzzy foreground membership a(d̄) = ½[erf(d̄ / (√2 σ)) + 1].
* eq. 5 — mixed statistics Î_id = a Ī^F + (1−a) Ī^B and R̂_id = a R̄^F + (1−a) R̄^B.
* eq. 6 — residuals E_id = I(h_i + L_i d̄ n_i) − Î_id with covariances R̂_id.
* eq. 7 — J_id = ∂Î_id/∂s = (Ī^F − Ī^B) a'(d̄) ∂d̄/∂s with ∂d̄/∂s = −(1/L_i) n_iᵀ ∂h_i/∂s
  (R̂'s dependence on s neglected, as in the paper's footnote). J_id is rank one
  (a colour vector times a pose row), so JᵀR̂⁻¹J and JᵀR̂⁻¹E reduce to two scalars per sample and
  no 3×4 matrix is ever formed.
* eq. 8 — the Gauss–Newton step Δs = (Jᵀ W J)⁻¹ Jᵀ W E, W = diag(w_id R̂_id⁻¹), s ← s + Δs.
  After each step the measurement (pose) covariance Σ decays exponentially, Σ ← c Σ, and the
  sampling distance of every point follows it, L_i = k·sqrt(n_iᵀ∂h_i/∂s Σ (…)ᵀ): coarse to fine.
* eq. 9 — the converged pose s* is the measurement Z_ccd of the Kalman filter.

Departures from the paper, each for a stated reason:
* R̄ is the *central* second moment, ṽ²/ṽ⁰ − Ī Īᵀ, plus a small colour floor: the raw moment
  ṽ²/ṽ⁰ of eq. 3 is not a covariance of the residual E = I − Î and is ill-conditioned for uniform
  regions (the green wall).
* The sign of eq. 7 follows from differentiating eq. 4 with the normal pointing into the
  presenter (d̄ > 0 on the foreground side): ∂d̄/∂s = −n_iᵀ ∂h_i/∂s / L_i. The paper prints the
  magnitude only.
* A tiny Levenberg term (1e-3 of the Hessian's diagonal) keeps the normal equations solvable when
  the contour touches the image border and a pose direction is unobserved.

The likelihood of a pose (published with every track, used by loss detection, Sec. III-E) is
defined from the same residuals, see :func:`ccd_likelihood`.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import erf, sqrt

import numpy as np

from .omega import OmegaShape, contour_jacobian_n, pose_contour

try:  # the compiled kernels are optional; the numpy path computes the same numbers
    import numba
except ImportError:  # pragma: no cover - exercised only where numba is absent
    numba = None

__all__ = ["CCDParams", "CCDResult", "CCDModel", "ccd_fit", "ccd_likelihood", "bilinear", "BACKENDS"]

BACKENDS = ("numpy", "numba") if numba is not None else ("numpy",)

_IA = np.array([0, 0, 0, 1, 1, 2])  # the 6 unique entries of a symmetric 3×3 (xx xy xz yy yz zz)
_IB = np.array([0, 1, 2, 1, 2, 2])
_DIAG = np.array([0, 3, 5])


@dataclass(frozen=True)
class CCDParams:
    samples_per_side: int = 6        # D (eq. 2)
    weight_decay: float = 2.0        # κ in w_d = exp(−κ d̄) (eq. 2)
    blur_lambda: float = 0.6         # λ of eq. 3, per contour point index
    sigma: float = 0.35              # σ of eq. 4, in normalized distance units
    max_iterations: int = 12
    min_iterations: int = 3
    cov_decay: float = 0.6           # c: Σ ← c Σ after every Gauss–Newton step
    search_sigmas: float = 2.5       # k: L_i = k · (pose std-dev projected on n_i)
    l_min_px: float = 3.0            # L_i never below this many pixels …
    l_max_h: float = 0.45            # … nor above this fraction of h
    colour_floor: float = 16.0       # added to the diagonal of every R̄ (grey levels²)
    damping: float = 1e-3            # Levenberg term, fraction of diag(JᵀWJ)
    tol_px: float = 0.2              # stop when no contour point moves more than this
    likelihood_l_h: float = 0.12     # sampling distance of the likelihood, fraction of h

    def __post_init__(self) -> None:
        checks = {
            "samples_per_side": self.samples_per_side >= 2,
            "weight_decay": self.weight_decay >= 0,
            "blur_lambda": self.blur_lambda > 0,
            "sigma": 0 < self.sigma < 2,
            "max_iterations": self.max_iterations >= 1,
            "min_iterations": 0 <= self.min_iterations <= self.max_iterations,
            "cov_decay": 0 < self.cov_decay <= 1,
            "search_sigmas": self.search_sigmas > 0,
            "l_min_px": self.l_min_px > 0,
            "l_max_h": self.l_max_h > 0,
            "colour_floor": self.colour_floor > 0,
            "damping": self.damping >= 0,
            "tol_px": self.tol_px > 0,
            "likelihood_l_h": self.likelihood_l_h > 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid CCD parameter(s) {bad}: {[getattr(self, k) for k in bad]}")


@dataclass(frozen=True)
class CCDResult:
    pose: np.ndarray          # s* (x, y, h, θ), the measurement Z_ccd (eq. 9)
    covariance: np.ndarray    # (JᵀWJ)⁻¹ at s*: the Gauss–Newton estimate of the pose covariance
    iterations: int
    converged: bool
    valid_fraction: float     # fraction of contour points whose normal lies inside the image


class CCDModel:
    """Pose-independent parts of the CCD for one omega shape, and the per-iteration kernels.

    ``backend`` picks how one iteration's normal equations are summed: ``"numpy"`` (vectorised
    over points × samples, the reference) or ``"numba"`` (the same arithmetic compiled into one
    loop — the numpy path's ~40 small array operations cost more in dispatch than in arithmetic
    at K·2D ≈ 600 samples). ``"auto"`` takes numba when it is installed.
    """

    def __init__(self, shape: OmegaShape, params: CCDParams | None = None, backend: str = "auto") -> None:
        if backend == "auto":
            backend = "numba" if "numba" in BACKENDS else "numpy"
        if backend not in BACKENDS:
            raise ValueError(f"CCD backend {backend!r} is not available; choose one of {list(BACKENDS)}")
        self.backend = backend
        self.shape = shape
        self.params = p = params or CCDParams()
        D = p.samples_per_side
        dpos = np.arange(1, D + 1) / D
        self.dbar = np.concatenate([-dpos[::-1], dpos])             # (2D,) background, then foreground
        self.fg = self.dbar > 0
        self.w = np.exp(-p.weight_decay * np.abs(self.dbar))         # eq. 2 weights
        self.a = np.array([0.5 * (erf(d / (sqrt(2.0) * p.sigma)) + 1.0) for d in self.dbar])  # eq. 4
        self.da = np.exp(-0.5 * (self.dbar / p.sigma) ** 2) / (sqrt(2.0 * np.pi) * p.sigma)  # a'(d̄)
        idx = np.arange(shape.size)
        self.blur = np.exp(-p.blur_lambda * np.abs(idx[:, None] - idx[None, :]))  # eq. 3 kernel
        self.blur_r = float(np.exp(-p.blur_lambda))

    # ------------------------------------------------------------------ geometry
    def search_distance(self, pose: np.ndarray, qn: np.ndarray, sigma_pose: np.ndarray) -> np.ndarray:
        """L_i from the pose covariance projected on each normal, clipped to [l_min, l_max·h]."""
        p = self.params
        std_n = np.sqrt(np.maximum(np.einsum("ka,ab,kb->k", qn, sigma_pose, qn), 0.0))
        return np.clip(p.search_sigmas * std_n, p.l_min_px, max(p.l_min_px, p.l_max_h * pose[2]))

    # ------------------------------------------------------------------ numpy reference path
    def sample(self, image: np.ndarray, pts: np.ndarray, nrm: np.ndarray, L: np.ndarray):
        """Bilinear colours I(h_i + L_i d̄ n_i) (K, 2D, 3) and the point mask (K, 2D) (eq. 2)."""
        xy = pts[:, None, :] + (L[:, None] * self.dbar[None, :])[..., None] * nrm[:, None, :]
        colours, inside = bilinear(image, xy)
        # a point counts only if its whole normal lies inside the image: one-sided statistics
        # at the border would pull the contour out of the frame
        return colours, np.broadcast_to(inside.all(axis=1, keepdims=True), inside.shape).astype(float)

    def statistics(self, colours: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Blurred two-sided sums ṽ⁰, ṽ¹, ṽ² per point, (K, 2, 10): [v⁰, v¹(3), v²(6)] (eqs. 2–3)."""
        D = self.params.samples_per_side
        K = colours.shape[0]
        w = self.w[None, :] * valid                                   # (K, 2D)
        sq = colours[..., _IA] * colours[..., _IB]                    # (K, 2D, 6)
        raw = np.concatenate([w[..., None], w[..., None] * colours, w[..., None] * sq], axis=2)
        stats = np.stack([raw[:, :D].sum(1), raw[:, D:].sum(1)], axis=1)  # (K, 2, 10), eq. 2
        return (self.blur @ stats.reshape(K, 20)).reshape(K, 2, 10)   # eq. 3

    def moments(self, sums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized means Ī (…, 3) and covariances R̄ (…, 6) of blurred sums (…, 10)."""
        v0 = np.maximum(sums[..., 0:1], 1e-9)
        mean = sums[..., 1:4] / v0
        cov = sums[..., 4:] / v0 - mean[..., _IA] * mean[..., _IB]
        cov[..., _DIAG] += self.params.colour_floor
        return mean, cov

    def _normal_equations_numpy(self, image, pts, nrm, L, qn):
        colours, valid = self.sample(image, pts, nrm, L)
        mean, cov = self.moments(self.statistics(colours, valid))
        a = self.a[None, :, None]
        mb, mf = mean[:, 0], mean[:, 1]
        du = mf - mb                                                   # Ī^F − Ī^B (K, 3)
        i_hat = mb[:, None, :] + a * du[:, None, :]                    # eq. 5
        r_hat = cov[:, 0][:, None, :] + a * (cov[:, 1] - cov[:, 0])[:, None, :]
        e = colours - i_hat                                            # eq. 6
        adj = _sym_adjugate(r_hat)
        du_b = np.broadcast_to(du[:, None, :], e.shape)
        alpha = _quad(adj, du_b, du_b)                                 # duᵀ R̂⁻¹ du
        beta = _quad(adj, du_b, e)                                     # duᵀ R̂⁻¹ E
        c = -self.da[None, :] / L[:, None]                             # eq. 7: J_id = c_id du_i q_iᵀ
        w = self.w[None, :] * valid
        hk = (w * c * c * alpha).sum(1)
        gk = (w * c * beta).sum(1)
        hess = (qn * hk[:, None]).T @ qn                               # JᵀWJ
        grad = qn.T @ gk                                               # JᵀWE
        return hess, grad, float(valid.mean())

    def _point_llr_numpy(self, image, pts, nrm, L):
        colours, valid = self.sample(image, pts, nrm, L)
        sums = self.statistics(colours, valid)
        mean, cov = self.moments(sums)
        fg = self.fg[None, :, None]
        side_mean = np.where(fg, mean[:, 1][:, None, :], mean[:, 0][:, None, :])
        side_cov = np.where(fg, cov[:, 1][:, None, :], cov[:, 0][:, None, :])
        e = colours - side_mean
        adj = _sym_adjugate(side_cov)
        ll = -0.5 * (_quad(adj, e, e) + np.log(np.maximum(adj[-1], 1e-300)))
        pmean, pcov = self.moments(sums[:, 0] + sums[:, 1])          # no-contour hypothesis
        e0 = colours - pmean[:, None, :]
        adj0 = _sym_adjugate(np.broadcast_to(pcov[:, None, :], side_cov.shape))
        ll0 = -0.5 * (_quad(adj0, e0, e0) + np.log(np.maximum(adj0[-1], 1e-300)))
        w = self.w[None, :] * valid
        wsum = w.sum(1)
        return np.where(wsum > 0, (w * (ll - ll0)).sum(1) / np.maximum(wsum, 1e-12), 0.0)

    # ------------------------------------------------------------------ dispatch
    def normal_equations(self, image: np.ndarray, pose: np.ndarray, sigma_pose: np.ndarray):
        """JᵀWJ (4, 4), JᵀWE (4,), in-image fraction, n_iᵀ∂h_i/∂s (K, 4) and L (K,) at ``pose``."""
        pts, nrm = pose_contour(self.shape, pose)
        qn = contour_jacobian_n(self.shape, pose, nrm)
        L = self.search_distance(pose, qn, sigma_pose)
        if self.backend == "numba":
            hess, grad, vf = _nb_normal_equations(
                image, pts, nrm, L, qn, self.dbar, self.w, self.a, self.da, self.blur_r,
                self.params.colour_floor)
        else:
            hess, grad, vf = self._normal_equations_numpy(image, pts, nrm, L, qn)
        return hess, grad, vf, qn, L

    def point_llr(self, image: np.ndarray, pose: np.ndarray, L: np.ndarray) -> np.ndarray:
        pts, nrm = pose_contour(self.shape, pose)
        if self.backend == "numba":
            return _nb_point_llr(image, pts, nrm, L, self.dbar, self.w, self.blur_r,
                                 self.params.colour_floor)
        return self._point_llr_numpy(image, pts, nrm, L)


def bilinear(image: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colours (…, C) at sub-pixel points ``xy`` (…, 2) of an (H, W, C) uint8 image; in-image mask."""
    H, W = image.shape[:2]
    flat = image.reshape(H * W, -1)
    x = xy[..., 0]
    y = xy[..., 1]
    valid = (x >= 0.0) & (x <= W - 1.0) & (y >= 0.0) & (y <= H - 1.0)
    x = np.clip(x, 0.0, W - 1.001)
    y = np.clip(y, 0.0, H - 1.001)
    x0 = x.astype(np.intp)
    y0 = y.astype(np.intp)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    i00 = y0 * W + x0
    c00 = flat[i00].astype(np.float64)
    c01 = flat[i00 + 1]
    c10 = flat[i00 + W].astype(np.float64)
    c11 = flat[i00 + W + 1]
    top = c00 + fx * (c01 - c00)
    bot = c10 + fx * (c11 - c10)
    return top + fy * (bot - top), valid


def _sym_adjugate(c: np.ndarray) -> tuple[np.ndarray, ...]:
    """Adjugate entries (6) and determinant of symmetric 3×3 matrices given as (…, 6)."""
    xx, xy, xz, yy, yz, zz = (c[..., i] for i in range(6))
    a00 = yy * zz - yz * yz
    a01 = xz * yz - xy * zz
    a02 = xy * yz - xz * yy
    a11 = xx * zz - xz * xz
    a12 = xy * xz - xx * yz
    a22 = xx * yy - xy * xy
    det = xx * a00 + xy * a01 + xz * a02
    return a00, a01, a02, a11, a12, a22, det


def _quad(adj: tuple[np.ndarray, ...], u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """uᵀ R⁻¹ v for per-sample symmetric R given by its adjugate and determinant."""
    a00, a01, a02, a11, a12, a22, det = adj
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    y0 = a00 * u0 + a01 * u1 + a02 * u2
    y1 = a01 * u0 + a11 * u1 + a12 * u2
    y2 = a02 * u0 + a12 * u1 + a22 * u2
    return (y0 * v[..., 0] + y1 * v[..., 1] + y2 * v[..., 2]) / det


# ---------------------------------------------------------------------- compiled kernels
def _njit(fn):
    return numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn


@_njit
def _nb_sample_stats(image, pts, nrm, L, dbar, w, r, colours, valid, sums):
    """Samples (eq. 2), per-side weighted sums and their blur along the contour (eq. 3)."""
    K = pts.shape[0]
    S = dbar.shape[0]
    D = S // 2
    H = image.shape[0]
    W = image.shape[1]
    raw = np.zeros((K, 2, 10))
    for i in range(K):
        point_ok = True
        for d in range(S):
            x = pts[i, 0] + L[i] * dbar[d] * nrm[i, 0]
            y = pts[i, 1] + L[i] * dbar[d] * nrm[i, 1]
            if not (x >= 0.0 and x <= W - 1.0 and y >= 0.0 and y <= H - 1.0):
                point_ok = False
            x = min(max(x, 0.0), W - 1.001)
            y = min(max(y, 0.0), H - 1.001)
            x0 = int(x)
            y0 = int(y)
            fx = x - x0
            fy = y - y0
            for c in range(3):
                c00 = float(image[y0, x0, c])
                c01 = float(image[y0, x0 + 1, c])
                c10 = float(image[y0 + 1, x0, c])
                c11 = float(image[y0 + 1, x0 + 1, c])
                top = c00 + fx * (c01 - c00)
                bot = c10 + fx * (c11 - c10)
                colours[i, d, c] = top + fy * (bot - top)
        for d in range(S):  # the whole normal must lie inside the image (see CCDModel.sample)
            valid[i, d] = 1.0 if point_ok else 0.0
        if not point_ok:
            continue
        for d in range(S):
            side = 1 if d >= D else 0
            wd = w[d]
            c0 = colours[i, d, 0]
            c1 = colours[i, d, 1]
            c2 = colours[i, d, 2]
            raw[i, side, 0] += wd
            raw[i, side, 1] += wd * c0
            raw[i, side, 2] += wd * c1
            raw[i, side, 3] += wd * c2
            raw[i, side, 4] += wd * c0 * c0
            raw[i, side, 5] += wd * c0 * c1
            raw[i, side, 6] += wd * c0 * c2
            raw[i, side, 7] += wd * c1 * c1
            raw[i, side, 8] += wd * c1 * c2
            raw[i, side, 9] += wd * c2 * c2
    # eq. 3 with the kernel r^|i−j| as a causal plus an anticausal first-order recursion (exact)
    fwd = np.zeros((2, 10))
    for i in range(K):
        for s in range(2):
            for o in range(10):
                fwd[s, o] = raw[i, s, o] + r * fwd[s, o]
                sums[i, s, o] = fwd[s, o]
    bwd = np.zeros((2, 10))
    for i in range(K - 2, -1, -1):
        for s in range(2):
            for o in range(10):
                bwd[s, o] = r * (raw[i + 1, s, o] + bwd[s, o])
                sums[i, s, o] += bwd[s, o]


@_njit
def _nb_moments(sums, floor, mean, cov):
    v0 = max(sums[0], 1e-9)
    for c in range(3):
        mean[c] = sums[1 + c] / v0
    cov[0] = sums[4] / v0 - mean[0] * mean[0] + floor
    cov[1] = sums[5] / v0 - mean[0] * mean[1]
    cov[2] = sums[6] / v0 - mean[0] * mean[2]
    cov[3] = sums[7] / v0 - mean[1] * mean[1] + floor
    cov[4] = sums[8] / v0 - mean[1] * mean[2]
    cov[5] = sums[9] / v0 - mean[2] * mean[2] + floor


@_njit
def _nb_quad(m, u0, u1, u2, v0, v1, v2):
    """(uᵀ M⁻¹ v, det M) for a symmetric 3×3 M given as 6 entries."""
    xx, xy, xz, yy, yz, zz = m[0], m[1], m[2], m[3], m[4], m[5]
    a00 = yy * zz - yz * yz
    a01 = xz * yz - xy * zz
    a02 = xy * yz - xz * yy
    a11 = xx * zz - xz * xz
    a12 = xy * xz - xx * yz
    a22 = xx * yy - xy * xy
    det = xx * a00 + xy * a01 + xz * a02
    y0 = a00 * u0 + a01 * u1 + a02 * u2
    y1 = a01 * u0 + a11 * u1 + a12 * u2
    y2 = a02 * u0 + a12 * u1 + a22 * u2
    return (y0 * v0 + y1 * v1 + y2 * v2) / det, det


@_njit
def _nb_normal_equations(image, pts, nrm, L, qn, dbar, w, a, da, r, floor):
    """One Gauss–Newton iteration's JᵀWJ and JᵀWE (eqs. 2–8), same arithmetic as the numpy path."""
    K = pts.shape[0]
    S = dbar.shape[0]
    colours = np.empty((K, S, 3))
    valid = np.empty((K, S))
    sums = np.empty((K, 2, 10))
    _nb_sample_stats(image, pts, nrm, L, dbar, w, r, colours, valid, sums)
    mb = np.empty(3)
    mf = np.empty(3)
    cb = np.empty(6)
    cf = np.empty(6)
    rh = np.empty(6)
    hess = np.zeros((4, 4))
    grad = np.zeros(4)
    nvalid = 0.0
    for i in range(K):
        _nb_moments(sums[i, 0], floor, mb, cb)
        _nb_moments(sums[i, 1], floor, mf, cf)
        u0 = mf[0] - mb[0]
        u1 = mf[1] - mb[1]
        u2 = mf[2] - mb[2]
        hk = 0.0
        gk = 0.0
        for d in range(S):
            if valid[i, d] == 0.0:
                continue
            nvalid += 1.0
            ad = a[d]
            for k in range(6):
                rh[k] = cb[k] + ad * (cf[k] - cb[k])                  # eq. 5
            e0 = colours[i, d, 0] - (mb[0] + ad * u0)                  # eq. 6
            e1 = colours[i, d, 1] - (mb[1] + ad * u1)
            e2 = colours[i, d, 2] - (mb[2] + ad * u2)
            alpha, _ = _nb_quad(rh, u0, u1, u2, u0, u1, u2)
            beta, _ = _nb_quad(rh, u0, u1, u2, e0, e1, e2)
            c = -da[d] / L[i]                                          # eq. 7
            hk += w[d] * c * c * alpha
            gk += w[d] * c * beta
        for p in range(4):
            grad[p] += gk * qn[i, p]
            for q in range(4):
                hess[p, q] += hk * qn[i, p] * qn[i, q]
    return hess, grad, nvalid / (K * S)


@_njit
def _nb_point_llr(image, pts, nrm, L, dbar, w, r, floor):
    """Per-point log-likelihood ratio, two-region vs pooled statistics (see ccd_likelihood)."""
    K = pts.shape[0]
    S = dbar.shape[0]
    D = S // 2
    colours = np.empty((K, S, 3))
    valid = np.empty((K, S))
    sums = np.empty((K, 2, 10))
    _nb_sample_stats(image, pts, nrm, L, dbar, w, r, colours, valid, sums)
    mb = np.empty(3)
    mf = np.empty(3)
    mp = np.empty(3)
    cb = np.empty(6)
    cf = np.empty(6)
    cp = np.empty(6)
    pooled = np.empty(10)
    out = np.zeros(K)
    for i in range(K):
        _nb_moments(sums[i, 0], floor, mb, cb)
        _nb_moments(sums[i, 1], floor, mf, cf)
        for o in range(10):
            pooled[o] = sums[i, 0, o] + sums[i, 1, o]
        _nb_moments(pooled, floor, mp, cp)
        acc = 0.0
        wsum = 0.0
        for d in range(S):
            if valid[i, d] == 0.0:
                continue
            if d >= D:
                e0 = colours[i, d, 0] - mf[0]
                e1 = colours[i, d, 1] - mf[1]
                e2 = colours[i, d, 2] - mf[2]
                q, det = _nb_quad(cf, e0, e1, e2, e0, e1, e2)
            else:
                e0 = colours[i, d, 0] - mb[0]
                e1 = colours[i, d, 1] - mb[1]
                e2 = colours[i, d, 2] - mb[2]
                q, det = _nb_quad(cb, e0, e1, e2, e0, e1, e2)
            ll = -0.5 * (q + np.log(max(det, 1e-300)))
            f0 = colours[i, d, 0] - mp[0]
            f1 = colours[i, d, 1] - mp[1]
            f2 = colours[i, d, 2] - mp[2]
            q0, det0 = _nb_quad(cp, f0, f1, f2, f0, f1, f2)
            ll0 = -0.5 * (q0 + np.log(max(det0, 1e-300)))
            acc += w[d] * (ll - ll0)
            wsum += w[d]
        out[i] = acc / wsum if wsum > 0.0 else 0.0
    return out


@_njit
def _nb_solve4(a, b):
    """Solve the 4×4 system a x = b by Gaussian elimination with partial pivoting; ok flag."""
    m = a.copy()
    x = b.copy()
    n = 4
    for col in range(n):
        piv = col
        for r_ in range(col + 1, n):
            if abs(m[r_, col]) > abs(m[piv, col]):
                piv = r_
        if abs(m[piv, col]) < 1e-300:
            return x, False
        if piv != col:
            for c_ in range(n):
                t = m[col, c_]
                m[col, c_] = m[piv, c_]
                m[piv, c_] = t
            t = x[col]
            x[col] = x[piv]
            x[piv] = t
        for r_ in range(col + 1, n):
            f = m[r_, col] / m[col, col]
            for c_ in range(col, n):
                m[r_, c_] -= f * m[col, c_]
            x[r_] -= f * x[col]
    for col in range(n - 1, -1, -1):
        acc = x[col]
        for c_ in range(col + 1, n):
            acc -= m[col, c_] * x[c_]
        x[col] = acc / m[col, col]
    return x, True


@_njit
def _nb_fit(image, model_pts, model_nrm, mp, mq, s0, cov0, dbar, w, a, da, r, floor,
            max_iterations, min_iterations, cov_decay, search_sigmas, l_min, l_max_h,
            damping, tol_px, h_min):
    """The whole Gauss–Newton loop of :func:`ccd_fit` compiled (same steps as the numpy loop)."""
    K = model_pts.shape[0]
    s = s0.copy()
    sig = cov0.copy()
    pts = np.empty((K, 2))
    nrm = np.empty((K, 2))
    qn = np.empty((K, 4))
    L = np.empty(K)
    hess = np.eye(4)
    vf = 0.0
    converged = False
    k = 0
    for k in range(1, max_iterations + 1):
        c = np.cos(s[3])
        sn = np.sin(s[3])
        lmax = max(l_min, l_max_h * s[2])
        for i in range(K):
            px = model_pts[i, 0]
            py = model_pts[i, 1]
            pts[i, 0] = s[0] + s[2] * (c * px - sn * py)
            pts[i, 1] = s[1] + s[2] * (sn * px + c * py)
            mx = model_nrm[i, 0]
            my = model_nrm[i, 1]
            nrm[i, 0] = c * mx - sn * my
            nrm[i, 1] = sn * mx + c * my
            qn[i, 0] = nrm[i, 0]
            qn[i, 1] = nrm[i, 1]
            qn[i, 2] = mp[i]
            qn[i, 3] = s[2] * mq[i]
            var = 0.0
            for p_ in range(4):
                for q_ in range(4):
                    var += qn[i, p_] * sig[p_, q_] * qn[i, q_]
            L[i] = min(max(search_sigmas * np.sqrt(max(var, 0.0)), l_min), lmax)
        hess, grad, vf = _nb_normal_equations(image, pts, nrm, L, qn, dbar, w, a, da, r, floor)
        lhs = hess.copy()
        for p_ in range(4):
            lhs[p_, p_] += damping * hess[p_, p_] + 1e-12
        ds, ok = _nb_solve4(lhs, grad)
        if not ok:
            break
        biggest = 0.0
        limit = 0.0
        for i in range(K):
            st = abs(qn[i, 0] * ds[0] + qn[i, 1] * ds[1] + qn[i, 2] * ds[2] + qn[i, 3] * ds[3])
            biggest = max(biggest, st)
            limit = max(limit, L[i])
        if biggest > limit:
            for p_ in range(4):
                ds[p_] *= limit / biggest
            biggest = limit
        for p_ in range(4):
            s[p_] += ds[p_]
        s[2] = max(s[2], h_min)
        for p_ in range(4):
            for q_ in range(4):
                sig[p_, q_] *= cov_decay
        if k >= min_iterations and biggest < tol_px:
            converged = True
            break
    return s, hess, k, converged, vf


# ---------------------------------------------------------------------- public API
def ccd_fit(model: CCDModel, image: np.ndarray, pose0: np.ndarray, cov0: np.ndarray) -> CCDResult:
    """Fit the omega contour to ``image`` from ``pose0`` with pose covariance ``cov0`` (eqs. 2–9).

    ``image`` is an (H, W, 3) uint8 array in any 3-channel colour order. The sampling distance
    of each contour point starts at ``search_sigmas`` standard deviations of ``cov0`` projected
    on its normal and shrinks with the exponentially decaying covariance (coarse to fine).
    """
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"CCD needs an (H, W, 3) uint8 image, got {image.shape} {image.dtype}")
    p = model.params
    s = np.asarray(pose0, dtype=float).copy()
    sigma_pose = np.asarray(cov0, dtype=float).copy()
    if s.shape != (4,) or sigma_pose.shape != (4, 4):
        raise ValueError(f"pose must be (4,) and covariance (4, 4), got {s.shape} and {sigma_pose.shape}")
    h_min = 2.0 * p.l_min_px
    if model.backend == "numba":
        s, hess, k, converged, valid_frac = _nb_fit(
            image, model.shape.points, model.shape.normals, model.shape.mp, model.shape.mq, s,
            sigma_pose, model.dbar, model.w, model.a, model.da, model.blur_r, p.colour_floor,
            p.max_iterations, p.min_iterations, p.cov_decay, p.search_sigmas, p.l_min_px,
            p.l_max_h, p.damping, p.tol_px, h_min)
    else:
        hess = np.eye(4)
        converged = False
        valid_frac = 0.0
        k = 0
        for k in range(1, p.max_iterations + 1):
            hess, grad, valid_frac, qn, L = model.normal_equations(image, s, sigma_pose)
            lhs = hess + np.diag(p.damping * np.diag(hess) + 1e-12)
            try:
                ds = np.linalg.solve(lhs, grad)                        # eq. 8
            except np.linalg.LinAlgError:
                break
            biggest = float(np.abs(qn @ ds).max())
            limit = float(L.max())
            if biggest > limit:  # never jump further than the current search range
                ds *= limit / biggest
                biggest = limit
            s = s + ds
            s[2] = max(s[2], h_min)
            sigma_pose = p.cov_decay * sigma_pose                      # exponential decay
            if k >= p.min_iterations and biggest < p.tol_px:
                converged = True
                break
    try:
        cov_out = np.linalg.inv(hess + 1e-9 * np.eye(4))
    except np.linalg.LinAlgError:
        cov_out = np.eye(4) * 1e6
    return CCDResult(pose=np.asarray(s), covariance=cov_out, iterations=int(k),
                     converged=bool(converged), valid_fraction=float(valid_frac))


def ccd_likelihood(model: CCDModel, image: np.ndarray, pose: np.ndarray) -> tuple[float, np.ndarray]:
    """P(z | s): how much better the omega contour at ``pose`` explains the pixels than no contour.

    At ``pose`` the samples along each normal (distance L = likelihood_l_h · h) are classified
    with the sharp membership of eq. 4 (σ → 0), so eqs. 5–6 give each sample the residual
    E_id = I − Ī_i^{side} under the covariance R̄_i^{side}. Its Gaussian log-likelihood
    ℓ_id = −½(E_idᵀ R̄⁻¹ E_id + log det R̄) is compared with that of the *no-contour* hypothesis,
    where both sides share the pooled statistics of point i: LLR_i = Σ_d w_d (ℓ_id − ℓ⁰_id) / Σ_d w_d
    (nats per sample). A contour point on the presenter's true outline separates two colour
    populations and scores LLR_i ≫ 0; one on a uniform region scores ≈ 0. The likelihood is the
    mean over the K contour points of 1 − exp(−max(LLR_i, 0)), in [0, 1): roughly the fraction of
    the omega outline seen as an edge between the presenter and the surroundings. It falls
    towards 0 when the presenter leaves or is occluded (Sec. III-E), and does not depend on the
    image size or the number of contour points.

    Returns (likelihood, per-point LLR (K,)).
    """
    p = model.params
    pose = np.asarray(pose, dtype=float)
    L = np.full(model.shape.size, max(p.l_min_px, p.likelihood_l_h * float(pose[2])))
    llr = model.point_llr(image, pose, L)
    score = 1.0 - np.exp(-np.maximum(llr, 0.0))
    return float(score.mean()), llr
