"""The per-camera 2D person tracker: Kalman prediction, CCD measurement, likelihood (paper Sec. III-C).

One frame of the paper's top pipeline (Fig. 4):

1. pre-processing — none: the CCD reads the colour pixels directly (Sec. III-C.1);
2. prediction — s_t⁻ and P_t⁻ from the Kalman filter (eq. 1, or constant velocity);
3. measurement — CCD fitted from s_t⁻ with the prior covariance P_t⁻ as its initial measurement
   covariance (eqs. 2–8), so the search range along the normals follows the prediction's
   uncertainty; the converged pose s* is the measurement (eq. 9);
4. correction — the Kalman update with s*, giving the estimate s̄_t;
5. the likelihood P(z | s̄_t) of the estimate, :func:`ccd.ccd_likelihood`, published with every
   track for the loss test of Sec. III-E.

Pure: images and times in, :class:`TrackEstimate` out; no clock, no I/O. Face re-detection
(Sec. III-B) enters as a list of candidate poses from :mod:`face`.

Status: ``initializing`` until a pose is given, ``tracking`` while the estimate is a usable pose,
``lost`` when it leaves the image (neck point more than ``lost_margin_h``·h outside, or fewer than
``min_valid_fraction`` of the CCD samples inside) or its scale leaves [h_min_px, h_max_frac·H];
``stopped`` after :meth:`PersonTracker.stop`. Declaring loss from the likelihood is the handover's
job (issue 7); ``lost_likelihood`` > 0 lets a stand-alone tracker do it as well.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .ccd import CCDModel, CCDParams, ccd_fit, ccd_likelihood
from .kalman import PoseFilter, PoseFilterSettings
from .omega import OmegaProportions, OmegaShape

__all__ = ["TrackerSettings", "TrackEstimate", "PersonTracker"]


@dataclass(frozen=True)
class TrackerSettings:
    filter: PoseFilterSettings = field(default_factory=PoseFilterSettings)
    ccd: CCDParams = field(default_factory=CCDParams)
    contour_points: int = 48
    backend: str = "auto"
    search_floor_h: float = 0.03     # the CCD starts with σ_xy, σ_h at least this fraction of h
    search_floor_theta: float = 0.03  # … and σ_θ at least this (rad)
    gate_chi2: float = 400.0         # reject a CCD pose whose innovation exceeds this (4 dof)
    lost_margin_h: float = 0.5
    min_valid_fraction: float = 0.25
    h_min_px: float = 8.0
    h_max_frac: float = 1.5
    lost_likelihood: float = 0.0     # > 0: also lost when P(z | s̄) falls below this

    def __post_init__(self) -> None:
        if self.contour_points < 8 or self.contour_points % 2:
            raise ValueError(f"contour_points must be an even number ≥ 8, got {self.contour_points}")
        for name in ("search_floor_h", "search_floor_theta", "gate_chi2", "lost_margin_h", "h_min_px",
                     "h_max_frac"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.min_valid_fraction <= 1 or not 0 <= self.lost_likelihood < 1:
            raise ValueError("min_valid_fraction must be in [0, 1] and lost_likelihood in [0, 1)")


@dataclass(frozen=True)
class TrackEstimate:
    status: str                      # tracking | lost | initializing | stopped
    time: float
    pose: np.ndarray                 # s̄ = (x, y, h, θ); zeros before initialization
    covariance: np.ndarray           # 4×4 posterior covariance of s̄
    likelihood: float                # P(z | s̄) ∈ [0, 1)
    velocity: np.ndarray             # (ẋ, ẏ, ḣ, θ̇) per second (0 for the Brownian model)
    iterations: int = 0              # CCD Gauss–Newton iterations this frame
    measurement: np.ndarray | None = None  # the CCD pose s* (eq. 9), None when none was taken
    accepted: bool = False           # whether s* passed the innovation gate


class PersonTracker:
    """Kalman + CCD tracker of one camera's presenter; feed it frames with :meth:`step`."""

    def __init__(self, settings: TrackerSettings | None = None,
                 proportions: OmegaProportions | None = None) -> None:
        self.settings = st = settings or TrackerSettings()
        self.shape = OmegaShape.build(proportions, n_points=st.contour_points)
        self.model = CCDModel(self.shape, st.ccd, backend=st.backend)
        self.filter = PoseFilter(st.filter)
        self.running = True
        self.status = "initializing"
        self._last: TrackEstimate | None = None

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        self.running = True
        self.status = "tracking" if self.filter.initialized else "initializing"

    def stop(self) -> None:
        self.running = False
        self.status = "stopped"

    def init(self, pose: np.ndarray, t: float, sigma: np.ndarray | None = None) -> None:
        """(Re)initialize at ``pose`` (x, y, h, θ) at time ``t``; std-devs default to the settings'."""
        self.filter.initialize(pose, t, sigma)
        if self.running:
            self.status = "tracking"

    def init_from_faces(self, candidates: list[np.ndarray], t: float,
                        hint: np.ndarray | None = None) -> bool:
        """Initialize from face-derived poses, nearest to ``hint`` (else the first); False if none."""
        if not candidates:
            return False
        pick = candidates[0]
        if hint is not None:
            pick = min(candidates, key=lambda p: float(np.hypot(p[0] - hint[0], p[1] - hint[1])))
        self.init(pick, t)
        return True

    @property
    def pose(self) -> np.ndarray | None:
        return self.filter.pose if self.filter.initialized else None

    # ------------------------------------------------------------------ one frame
    def _pose_ok(self, pose: np.ndarray, image_shape: tuple[int, ...]) -> bool:
        st = self.settings
        H, W = image_shape[:2]
        x, y, h = pose[0], pose[1], pose[2]
        if not np.all(np.isfinite(pose)):
            return False
        if not st.h_min_px <= h <= st.h_max_frac * H:
            return False
        m = st.lost_margin_h * h
        return -m <= x <= W + m and -m <= y <= H + m

    def likelihood(self, image: np.ndarray, pose: np.ndarray) -> float:
        return ccd_likelihood(self.model, image, pose)[0]

    def step(self, image: np.ndarray, t: float) -> TrackEstimate:
        """Track one (H, W, 3) uint8 frame taken at time ``t`` (seconds)."""
        st = self.settings
        if not self.running or not self.filter.initialized:
            status = "stopped" if not self.running else "initializing"
            pose = self.filter.pose if self.filter.initialized else np.zeros(4)
            cov = self.filter.covariance if self.filter.initialized else np.zeros((4, 4))
            lik = self.likelihood(image, pose) if self.filter.initialized and self._pose_ok(pose, image.shape) else 0.0
            return self._emit(status, t, pose, cov, lik, 0, None, False)
        if self.status == "lost":  # hold the last pose until re-initialized
            pose = self.filter.pose
            lik = self.likelihood(image, pose) if self._pose_ok(pose, image.shape) else 0.0
            return self._emit("lost", t, pose, self.filter.covariance, lik, 0, None, False)

        prior, prior_cov = self.filter.predict(t)
        h = prior[2]
        floor = np.array([st.search_floor_h * h, st.search_floor_h * h, st.search_floor_h * h,
                          st.search_floor_theta]) ** 2
        cov0 = prior_cov + np.diag(floor)
        res = ccd_fit(self.model, image, prior, cov0)
        z = res.pose
        accepted = False
        if self._pose_ok(z, image.shape) and res.valid_fraction >= st.min_valid_fraction:
            innov = z - prior
            innov[3] = (innov[3] + np.pi) % (2 * np.pi) - np.pi
            S = prior_cov + self.filter.measurement_noise(z[2])
            d2 = float(innov @ np.linalg.solve(S, innov))
            if d2 <= st.gate_chi2:
                self.filter.update(z)
                accepted = True
        pose, cov = self.filter.pose, self.filter.covariance
        status = "tracking"
        lik = 0.0
        if not self._pose_ok(pose, image.shape) or res.valid_fraction < st.min_valid_fraction:
            status = "lost"
        else:
            lik = self.likelihood(image, pose)
            if st.lost_likelihood > 0 and lik < st.lost_likelihood:
                status = "lost"
        self.status = status
        return self._emit(status, t, pose, cov, lik, res.iterations, z, accepted)

    def _emit(self, status, t, pose, cov, lik, iterations, z, accepted) -> TrackEstimate:
        est = TrackEstimate(status=status, time=float(t), pose=np.asarray(pose, float).copy(),
                            covariance=np.asarray(cov, float).copy(), likelihood=float(lik),
                            velocity=self.filter.velocity if self.filter.initialized else np.zeros(4),
                            iterations=int(iterations), measurement=None if z is None else z.copy(),
                            accepted=accepted)
        self._last = est
        return est
