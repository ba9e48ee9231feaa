"""The overhead stereo tracker pipeline (paper Sec. III-D, Fig. 4 right; loss test Sec. III-E).

Per frame pair: pre-processing (RGB → HSV bins, optional MOG2 foreground) → resampling over the
previous weights → Brownian prediction (eq. 10) → colour likelihood of every hypothesis in every
camera (eqs. 11–12, Gaussian form, see ``appearance``) → weighted mean (eq. 13) → likelihood of the
mean state P(z | s̄_t) → loss test (Sec. III-E, ``services.common.loss``).

Two covariances of the same Gaussian likelihood (eq. 12): ``lam`` weights the particles (sharp:
it sets how tightly the posterior concentrates, hence the precision), ``test_lam`` scores the
mean state for the loss test and for ``Track3D.likelihood`` (broad: it matches the frame-to-frame
noise of Σ_c B_c² at the true state, so the 10 % test fires on a real loss, not on histogram
noise). The loss test thus declares a loss when Σ_c B_c²(s̄) rises by more than
``test_lam``·ln(10) over its reference level.

When the loss test fires the filter re-initialises itself (Sec. III-E): while lost, a fraction of
the particles is redrawn uniformly over the floor at every frame (global search), and the track is
reported ``lost`` until P(z | s̄_t) is back at the recovery level of the kept P_ref.

Pure: images and times in, :class:`OverheadResult` out. Time only scales the Brownian noise when
frames are dropped (std ∝ √(dt / frame period)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from services.common.loss import LossParams, LossTest

from . import appearance as app
from .camera_model import PinholeCamera
from .particle_filter import Estimate, ParticleFilter, ParticleFilterParams
from .people import People, PeopleParams, PeopleVerdict, grid_states, peaks


@dataclass(frozen=True)
class OverheadParams:
    box_m: tuple[float, float, float] = (0.5, 0.35, 1.75)
    sample_grid: tuple[int, int, int] = (4, 3, 8)  # samples per box axis (x, y, z): 96 per camera
    lam: float = 0.03  # λ of the Gaussian joint likelihood (eq. 12) weighting the particles
    test_lam: float = 0.2  # λ of the likelihood of the mean state given to the loss test and published
    filter: ParticleFilterParams = field(default_factory=lambda: ParticleFilterParams(
        noise_std_m=(0.08, 0.08, 0.005), z_reversion=0.2))
    loss: LossParams = field(default_factory=lambda: LossParams(confirm_frames=2, recover_pct=40.0))
    search_fraction: float = 0.3  # particles redrawn uniformly per frame while lost
    frame_period_s: float = 0.04
    background_subtraction: bool = False
    bg_history: int = 300
    bg_var_threshold: float = 16.0
    bg_learning_rate: float = -1.0  # −1: OpenCV's automatic rate; 0 freezes the model
    people: PeopleParams = field(default_factory=PeopleParams)  # the other people (people.py)


@dataclass(frozen=True)
class OverheadResult:
    x: float
    y: float
    z: float
    spread: tuple[float, float, float]
    likelihood: float  # P(z | s̄_t), likelihood of the mean state
    status: str  # tracking | ambiguous | lost | initializing
    p_ref: float
    ess: float
    lost_changed: bool
    particles: int
    confidence: float = 1.0  # of her identity (people.py); 0 while lost
    others: tuple[tuple[float, float], ...] = ()  # x–y of the other people who look like her


class OverheadTracker:
    """Stateful pipeline object; its parts are the pure functions of ``appearance`` and the filter."""

    def __init__(self, cameras: list[PinholeCamera], params: OverheadParams, rng: np.random.Generator):
        if not cameras:
            raise ValueError("the overhead tracker needs at least one camera")
        self.cameras = list(cameras)
        self.params = params
        self.offsets = app.box_sample_offsets(params.box_m, params.sample_grid)
        self.pf = ParticleFilter(params.filter, rng)
        self.loss = LossTest(params.loss)
        self.people = People(params.people)
        self.reference: np.ndarray | None = None  # (C, 100)
        self._maps = app.undistort_maps(self.cameras)
        self._bg = (app.BackgroundSubtraction(params.bg_history, params.bg_var_threshold, params.bg_learning_rate)
                    if params.background_subtraction else None)
        self._last_t: float | None = None

    # ------------------------------------------------------------------ reference appearance
    def set_reference_histogram(self, hist: np.ndarray) -> None:
        """One reference q* for every camera (frontal picture), or one per camera (C, 100)."""
        h = np.asarray(hist, float)
        if h.shape == (app.N_COLOUR,):
            h = np.tile(h, (len(self.cameras), 1))
        if h.shape != (len(self.cameras), app.N_COLOUR) or not np.all(h >= 0):
            raise ValueError(f"reference histogram must be ({app.N_COLOUR},) or ({len(self.cameras)}, {app.N_COLOUR}) non-negative")
        s = h.sum(axis=1, keepdims=True)
        if np.any(s <= 0):
            raise ValueError("reference histogram is empty")
        self.reference = h / s
        self.loss.reset()

    def set_reference_picture(self, rgb: np.ndarray, mask: np.ndarray | None = None) -> None:
        self.set_reference_histogram(app.reference_from_picture(rgb, mask))

    def learn_reference(self, images: list[np.ndarray], position) -> None:
        """Learn q*_c from the box at a known 3D position and start tracking there."""
        frames = self._prepare(images, learn_bg=False)
        self.reference = app.learn_reference(frames, self.cameras, self.offsets, position)
        self.pf.init_at(position)
        self.loss.reset()
        self.people.reset()

    # ------------------------------------------------------------------ control
    def reinit(self, position=None) -> None:
        """Restart around ``position`` (tracking again, P_ref kept), or a global search over the
        floor (reported lost until the presenter is found against the kept P_ref)."""
        if position is None:
            self.pf.init_uniform()
            self.loss.mark_lost()
        else:
            self.pf.init_at(position)
            self.loss.reinit()
        self.people.reset()

    # ------------------------------------------------------------------ pipeline
    def _prepare(self, images: list[np.ndarray], learn_bg: bool = True) -> list[app.FrameBins]:
        fgs = None
        if self._bg is not None:
            fgs = [self._bg.apply(c, img, None if learn_bg else 0.0) for c, img in enumerate(images)]
        return app.prepare(images, self.cameras, self._maps, fgs)

    def likelihoods(self, frames: list[app.FrameBins], states: np.ndarray, lam: float | None = None) -> np.ndarray:
        """P(z | s) for states (N, 3) — eqs. (11) and (12); λ defaults to the filter's."""
        proj = app.project_samples(self.cameras, self.offsets, states)
        q = app.box_histograms(frames, proj)
        return app.joint_likelihood(app.bhattacharyya_sq(q, self.reference), lam or self.params.lam)

    def step(self, images: list[np.ndarray], t: float) -> OverheadResult:
        """One frame pair (one image per camera, RGB uint8) at time ``t`` (s)."""
        if self.reference is None:
            raise RuntimeError("no reference appearance: set a picture or learn it at a 3D position first")
        frames = self._prepare(images)
        scale = 1.0
        if self._last_t is not None:
            dt = t - self._last_t
            if dt > 0:
                scale = math.sqrt(min(dt / self.params.frame_period_s, 25.0))
        self._last_t = t
        pf = self.pf
        pf.resample()
        search = self.params.search_fraction if self.loss.lost else 0.0
        pf.predict(search, noise_scale=scale)
        weights = self.likelihoods(frames, pf.particles)
        if not self.loss.lost and self.params.people.enabled:
            weights = weights * self.people.exclusion(pf.particles, t)  # a box holds one person
        pf.update(weights)
        est: Estimate = pf.estimate()
        lik = float(self.likelihoods(frames, est.mean.reshape(1, 3), self.params.test_lam)[0])
        dec = self.loss.update(lik)
        status = "initializing" if dec.initializing else ("lost" if dec.lost else "tracking")
        verdict = self._people(frames, est.mean, lik, t) if status != "lost" else None
        if verdict is not None and verdict.reinit_at is not None:
            # the cloud went with someone else (people.py, her own motion): restart it where she is
            x, y = verdict.reinit_at
            pf.init_at((x, y, float(est.mean[2])))
            est = Estimate(mean=np.array([x, y, est.mean[2]]), spread=est.spread, ess=est.ess)
        if verdict is not None and verdict.ambiguous and status == "tracking":
            status = "ambiguous"
        return OverheadResult(x=float(est.mean[0]), y=float(est.mean[1]), z=float(est.mean[2]),
                              spread=tuple(float(v) for v in est.spread), likelihood=lik, status=status,
                              p_ref=dec.p_ref, ess=est.ess, lost_changed=dec.changed, particles=pf.n,
                              confidence=0.0 if verdict is None else verdict.confidence,
                              others=() if verdict is None else tuple(verdict.others))

    def _people(self, frames: list[app.FrameBins], mean: np.ndarray, own: float, t: float) -> PeopleVerdict | None:
        """The candidate map around her estimate (eq. 12 with ``test_lam`` on a floor grid), its
        peaks, the other people's tracks and the ambiguity verdict (people.py)."""
        pp = self.params.people
        if not pp.enabled:
            return PeopleVerdict(ambiguous=False, confidence=1.0, nearest_m=None)
        states = grid_states(mean, pp, z=float(mean[2]))
        cands = peaks(states, self.likelihoods(frames, states, self.params.test_lam), own, pp, her=mean)
        return self.people.update(t, mean, cands)
