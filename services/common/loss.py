"""Loss detection by a likelihood test with an adaptive reference (paper Sec. III-E),
and the handover's loss monitor of a camera track that combines it with the other evidence at hand.

**The paper's test** (:class:`LossTest`), applied to every camera tracker and to the overhead
tracker, on the likelihood of the estimated state P(z | s̄_t):

- lost when P(z | s̄_t) < P_min = ``p_min_pct`` % (10 %) of P_ref;
- P_ref starts at the maximum likelihood observed during the first ``init_frames`` frames after
  an initialisation;
- P_ref is slowly adapted (exponential smoothing with ``adapt_rate`` per frame) while the last
  likelihood is ≥ ``adapt_pct`` % (60 %) of P_ref, to follow posture, light and shading changes.

Additions to the test (configurable; the defaults keep the paper's behaviour apart from the
hysteresis): ``confirm_frames`` consecutive low frames before a loss is declared (1 = the
paper's immediate test); once lost, the state is kept — never adapted — until a re-initialisation
(:meth:`LossTest.reinit`, keeps P_ref: a re-found presenter is compared with the presenter, not
with whatever the re-initialisation found) or until the likelihood is back at ≥ ``recover_pct`` %
of P_ref for ``confirm_frames`` frames (None disables self-recovery). ``p_ref_floor`` (default 0,
the paper) is a lower bound on the P_ref the test uses: P_ref learnt from a bad first lock (a
fit that never converged, a lock on clutter) is small, and a P_min of 10 % of a small P_ref never
fires; with a floor the test also runs during the learning frames (lost below P_min of the floor).
The camera tracker's P(z | s̄) ∈ [0, 1) is the fraction of the outline seen as an edge, ~0.5–0.9 on
the presenter, so the handover sets a floor of 0.3 for camera tracks (measured: bench/handover.py).

**The handover's monitor of one camera track** (:class:`TrackMonitor`) keeps the paper's test as
its core and adds three tests on evidence the handover has anyway, each because a measured case
defeated the likelihood test alone (bench/handover.py traces):

1. *Coasting.* The person tracker refuses a CCD fit whose likelihood falls below half its
   reference (its occlusion test) and coasts on the Kalman prediction; its published P(z | s̄)
   stays moderate (30–50 % of P_ref) for several frames while a flat slides over the presenter —
   the paper's 10 % came 6 frames after the visible fraction fell below 0.3 (recorded
   partial_occlusion, cam1), the coasting test 2 frames before it. A coasting filter
   shows in the published covariance: the posterior σ_x grows frame over frame (prediction without
   correction) above ``coast_sd_h``·h, instead of staying at its converged few px. Lost after
   ``coast_frames`` coasting frames in a row with P < ``coast_pct`` % (60 %) of P_ref.
2. *Away from the overhead estimate.* The overhead 3D estimate projected into the camera
   (:mod:`projection`: within 0.08·h of the simulator's neck point and 1 % of its h from the true
   floor position, within 0.2·h from the overhead estimate in the closed loop) is
   where the presenter is: a track whose neck point is farther than ``off_x_h``·h across /
   ``off_y_h``·h up or down, or whose scale is off by more than a factor ``off_scale``, for
   ``off_frames`` frames in a row, follows something else (a face-detection lock onto a poster,
   a fit that slid onto the background at start-up) — a wrong lock the likelihood cannot see,
   since the tracker learnt the wrong target's appearance at its initialisation. The scale test
   also catches the tracker's weak locks after a re-initialisation whose first fit did not
   converge (measured: h growing to 1.3–1.5× at 35–45 % of P_ref, centre 0.3–0.6·h off). Only
   applied while the overhead tracker tracks (the caller passes no projection otherwise).
3. *Confirmation after a (re-)initialisation.* The tracker learns its reference appearance on the
   first frame after an init; initialised onto an occluder (the presenter is behind a flat in
   this camera although the overhead sees him), it happily tracks the flat. The first
   ``confirm_frames`` frames after an initialisation must reach P ≥ ``accept_pct`` % of P_ref
   at least once (``accept_min`` absolute while P_ref is learnt from this very lock: a first lock
   onto clutter must not become the reference), or the initialisation is rejected (reason
   ``init not confirmed``). Measured: re-initialised while the flat still covered half of him,
   the tracker learnt half a flat and locked at 35-40 % of P_ref with a scale growing to 1.5×;
   good re-initialisations reach 60-90 % within the window.

Pure: likelihoods, covariances and projected poses in, decisions out; no clock.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class LossParams:
    p_min_pct: float = 10.0
    adapt_pct: float = 60.0
    adapt_rate: float = 0.02
    init_frames: int = 5
    confirm_frames: int = 1
    recover_pct: float | None = 60.0
    p_ref_floor: float = 0.0  # lower bound of the P_ref the test uses (0: the paper's test)

    def __post_init__(self) -> None:
        if not self.p_ref_floor >= 0:
            raise ValueError(f"p_ref_floor must be ≥ 0, got {self.p_ref_floor}")
        if not 0 < self.p_min_pct < 100:
            raise ValueError(f"p_min_pct must be in (0, 100), got {self.p_min_pct}")
        if not 0 < self.adapt_pct <= 1000:
            raise ValueError(f"adapt_pct must be in (0, 1000], got {self.adapt_pct}")
        if not 0 <= self.adapt_rate <= 1:
            raise ValueError(f"adapt_rate must be in [0, 1], got {self.adapt_rate}")
        if self.init_frames < 1:
            raise ValueError(f"init_frames must be ≥ 1, got {self.init_frames}")
        if self.confirm_frames < 1:
            raise ValueError(f"confirm_frames must be ≥ 1, got {self.confirm_frames}")
        if self.recover_pct is not None and not self.p_min_pct <= self.recover_pct:
            raise ValueError(f"recover_pct must be ≥ p_min_pct ({self.p_min_pct}), got {self.recover_pct}")


@dataclass(frozen=True)
class LossDecision:
    lost: bool
    changed: bool  # lost ↔ tracking transition at this frame
    likelihood: float
    p_ref: float
    p_min: float
    adapted: bool
    initializing: bool

    @property
    def ratio(self) -> float:
        return self.likelihood / self.p_ref if self.p_ref > 0 else 0.0


@dataclass
class LossTest:
    params: LossParams = field(default_factory=LossParams)
    p_ref: float = 0.0
    lost: bool = False
    _init_left: int = 0
    _low: int = 0
    _high: int = 0

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """A fresh initialisation (new target): P_ref is learned again from the next frames."""
        self.p_ref = 0.0
        self.lost = False
        self._init_left = self.params.init_frames
        self._low = self._high = 0

    def reinit(self) -> None:
        """Re-initialised onto the same target (handover): tracking again, P_ref kept."""
        self.lost = False
        self._low = self._high = 0
        if self.p_ref <= 0:
            self._init_left = self.params.init_frames

    def mark_lost(self) -> None:
        """The owner knows the target is lost (e.g. a global re-search was started); P_ref kept."""
        if self.p_ref <= 0:
            self.reset()
            return
        self.lost = True
        self._low = self._high = 0

    @property
    def p_ref_used(self) -> float:
        """The reference the test compares with: the learnt P_ref, not below ``p_ref_floor``."""
        return max(self.p_ref, self.params.p_ref_floor)

    @property
    def p_min(self) -> float:
        return self.params.p_min_pct / 100.0 * self.p_ref_used

    def update(self, likelihood: float) -> LossDecision:
        """Test one frame's P(z | s̄_t); a NaN or negative likelihood counts as zero."""
        lik = float(likelihood)
        if not math.isfinite(lik) or lik < 0:
            lik = 0.0
        p = self.params
        was_lost = self.lost
        adapted = False
        if self._init_left > 0:
            self.p_ref = max(self.p_ref, lik)
            self._init_left -= 1
            if p.p_ref_floor > 0 and lik < p.p_min_pct / 100.0 * p.p_ref_floor:
                self.lost = True  # not even a tenth of what a lock on the presenter scores
                self._high = 0
            return LossDecision(self.lost, self.lost != was_lost, lik, self.p_ref_used, self.p_min, False, True)
        if not self.lost:
            if lik < self.p_min:
                self._low += 1
                if self._low >= p.confirm_frames:
                    self.lost = True
                    self._high = 0
            else:
                self._low = 0
                if lik >= p.adapt_pct / 100.0 * self.p_ref:
                    self.p_ref += p.adapt_rate * (lik - self.p_ref)
                    adapted = True
        elif p.recover_pct is not None:
            if lik >= p.recover_pct / 100.0 * self.p_ref:
                self._high += 1
                if self._high >= p.confirm_frames:
                    self.lost = False
                    self._low = 0
            else:
                self._high = 0
        return LossDecision(self.lost, self.lost != was_lost, lik, self.p_ref_used, self.p_min, adapted, False)


# --------------------------------------------------------------------------- camera-track monitor
@dataclass(frozen=True)
class MonitorParams:
    """The tests :class:`TrackMonitor` adds to the paper's (see the module docstring)."""

    coast_sd_h: float = 0.06  # posterior σ_x above this·h (converged: ~0.012·h; one refused fit: ~0.1·h)
    coast_growth: float = 1.05  # … and the variance grew by this factor since the last frame
    coast_pct: float = 60.0  # … while P < this % of P_ref
    coast_frames: int = 2
    off_x_h: float = 0.8  # neck point this·h_proj across the projected presenter's shoulder line
    off_y_h: float = 2.0  # … or this·h_proj along the body axis (sitting, bending: wider)
    off_scale: float = 1.25  # … or h off the projected h by more than this factor (projection: ±10 %)
    off_frames: int = 3
    confirm_frames: int = 4  # after a (re-)initialisation
    accept_pct: float = 50.0  # … P must reach this % of P_ref once
    accept_min: float = 0.45  # … and at least this while P_ref is learnt from this very lock

    def __post_init__(self) -> None:
        for name in ("coast_sd_h", "off_x_h", "off_y_h"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.coast_growth >= 1 or not self.off_scale > 1:
            raise ValueError(f"coast_growth must be ≥ 1 and off_scale > 1, got {self.coast_growth}, {self.off_scale}")
        if not 0 <= self.accept_min < 1:
            raise ValueError(f"accept_min must be in [0, 1), got {self.accept_min}")
        for name in ("coast_pct", "accept_pct"):
            if not 0 <= getattr(self, name) <= 100:
                raise ValueError(f"{name} must be in [0, 100], got {getattr(self, name)!r}")
        for name in ("coast_frames", "off_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)!r}")
        if self.confirm_frames < 0:
            raise ValueError(f"confirm_frames must be ≥ 0, got {self.confirm_frames}")


@dataclass(frozen=True)
class MonitorDecision:
    lost: bool
    changed: bool  # became lost at this frame
    reason: str  # why lost ('' while tracking)
    cause: str  # likelihood | coasting | off_projection | unconfirmed | ''
    likelihood: float
    p_ref: float
    confirming: bool  # still within the confirmation frames after an initialisation


@dataclass
class TrackMonitor:
    """Loss monitor of one camera track: the paper's likelihood test plus coasting, distance to the
    projected overhead estimate and confirmation after an initialisation (module docstring).

    Call :meth:`begin` at every (re-)initialisation of the tracker, then :meth:`update` once per
    tracking frame. The projected presenter is anything with ``x, y, h, theta`` (e.g.
    :class:`~services.handover.projection.OmegaPose`), or None when the overhead estimate is not
    usable (the distance test then pauses).
    """

    loss: LossTest = field(default_factory=LossTest)
    params: MonitorParams = field(default_factory=MonitorParams)
    lost: bool = False
    _prev_var: float | None = None
    _coast: int = 0
    _off: int = 0
    _confirm_left: int = 0
    _best: float = 0.0
    _fresh_ref: bool = True  # P_ref is being learnt from this lock

    def begin(self) -> None:
        """A (re-)initialisation: P_ref kept (learnt if there is none), confirmation starts."""
        self.loss.reinit()
        self.lost = False
        self._prev_var, self._coast, self._off = None, 0, 0
        self._confirm_left, self._best = self.params.confirm_frames, 0.0
        self._fresh_ref = self.loss.p_ref <= 0

    @property
    def off_frames(self) -> int:
        """Frames in a row the distance test has found the track away from the projection."""
        return self._off

    def forget_reference(self) -> None:
        """The lock P_ref was learnt from was not the presenter: learn it again at the next lock."""
        self.loss.reset()

    def update(self, likelihood: float, x: float, y: float, h: float, var_x: float,
               projected=None) -> MonitorDecision:
        p = self.params
        if self.lost:
            return MonitorDecision(True, False, "", "", float(likelihood), self.loss.p_ref_used,
                                   self._confirm_left > 0)
        d = self.loss.update(likelihood)
        lik, ref = d.likelihood, self.loss.p_ref_used
        # 1. coasting: the posterior variance grows frame over frame (no CCD fit taken)
        var = float(var_x) if math.isfinite(var_x) and var_x >= 0 else 0.0
        coasting = (self._prev_var is not None and var > p.coast_growth * self._prev_var
                    and math.sqrt(var) > p.coast_sd_h * max(h, 1.0))
        self._prev_var = var
        self._coast = self._coast + 1 if coasting and lik < p.coast_pct / 100.0 * ref else 0
        # 2. distance to the projected overhead estimate, in the projected presenter's frame
        off_why = ""
        if projected is not None and projected.h > 0:
            c, s = math.cos(projected.theta), math.sin(projected.theta)
            dx, dy = x - projected.x, y - projected.y
            across, along = dx * c + dy * s, -dx * s + dy * c
            scale = max(h, 1e-6) / projected.h
            if abs(across) > p.off_x_h * projected.h or abs(along) > p.off_y_h * projected.h:
                off_why = f"neck point {math.hypot(dx, dy) / projected.h:.1f}·h from the projected presenter"
            elif not 1.0 / p.off_scale <= scale <= p.off_scale:
                off_why = f"scale {scale:.2f}× the projected presenter's"
            self._off = self._off + 1 if off_why else 0
        else:
            self._off = 0
        # 3. confirmation after an initialisation
        confirming = self._confirm_left > 0
        unconfirmed = False
        if confirming:
            self._best = max(self._best, lik)
            self._confirm_left -= 1
            need = p.accept_pct / 100.0 * ref
            if self._fresh_ref:
                need = max(need, p.accept_min)
            unconfirmed = self._confirm_left == 0 and self._best < need
        cause, reason = "", ""
        if d.lost:
            cause = "likelihood"
            reason = (f"likelihood {lik:.3g} < P_min {d.p_min:.3g} "
                      f"({self.loss.params.p_min_pct:g} % of P_ref {ref:.3g})")
        elif self._coast >= p.coast_frames:
            cause = "coasting"
            reason = (f"tracker coasting on its prediction for {self._coast} frames (σ_x {math.sqrt(var):.0f} px) "
                      f"with likelihood {lik:.3g} < {p.coast_pct:g} % of P_ref {ref:.3g}")
        elif self._off >= p.off_frames:
            cause = "off_projection"
            reason = f"track away from the overhead estimate for {self._off} frames: {off_why}"
        elif unconfirmed:
            cause = "unconfirmed"
            reason = (f"init not confirmed: best likelihood {self._best:.3g} in {p.confirm_frames} frames "
                      f"< {need:.3g} ({p.accept_pct:g} % of P_ref {ref:.3g}"
                      f"{f', at least {p.accept_min:g} for a first lock' if self._fresh_ref else ''})")
        if cause:
            self.lost = True
            if cause == "off_projection" or (cause == "unconfirmed" and self._fresh_ref):
                self.forget_reference()
        return MonitorDecision(self.lost, bool(cause), reason, cause, lik, ref, confirming)
