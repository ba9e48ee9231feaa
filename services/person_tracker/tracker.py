"""The per-camera 2D person tracker: Kalman prediction, CCD measurement, likelihood (paper Sec. III-C).

One frame of the paper's top pipeline (Fig. 4):

1. pre-processing — none: the CCD reads the colour pixels directly (Sec. III-C.1);
2. prediction — s_t⁻ and P_t⁻ from the Kalman filter (eq. 1, constant velocity or scale rate), after the
   state was carried through the camera's known zoom and turn since the last frame when the
   frame's :class:`~kalman.CameraView` is given (kalman.camera_homography; an addition);
3. measurement — CCD fitted from s_t⁻ with the prior covariance P_t⁻ as its initial measurement
   covariance (eqs. 2–8), so the search range along the normals follows the prediction's
   uncertainty; the converged pose s* is the measurement (eq. 9);
4. correction — the Kalman update with s*, giving the estimate s̄_t;
5. the likelihood P(z | s̄_t) of the estimate, :func:`ccd.ccd_likelihood`, published with every
   track for the loss test of Sec. III-E: the edge score times the interior colour match A(s̄)
   (``interior_appearance``; an addition, see ccd.py). The occlusion test and the gate of the
   contour appearance's adaptation below use the edge score alone, so the fit is as without A.
   The reference's interior cells adapt faster than the contour statistics (``interior_rate``
   0.2 per frame, while A ≥ ``interior_gate``): a presenter turning or walking through changing
   light over a second is followed, another person stepping in within 2–3 frames is not
   (measured on the recordings: P/P_ref < 0.1 one frame after the visible fraction fell below 0.3
   on distractor_crossing, ≥ 0.2 on the unoccluded walks).

Additions to the paper's pipeline (each measured on the simulator's scenarios, see ccd.py):
the presenter's appearance along the contour is learnt on the first frame after every
(re)initialization and adapted slowly (``appearance_rate``, only while the likelihood stays
within ``appearance_gate`` of its first value); the presenter's turn u is fitted with the pose
and carried to the next frame; and an *occlusion test* refuses a CCD pose whose likelihood is
below ``occlusion_ratio`` of the reference — a prop or a person in front, or the presenter gone —
so the filter coasts on its prediction instead of following the occluder. The first fit after
an initialization starts from each turn of ``init_turns`` (0, 0.4, 0.8) and keeps the best edge
score: an init from the overhead estimate or a face does not know which way the presenter faces,
and the frontal omega fitted onto a presenter seen in profile shrinks to 0.7–0.8 of his h
(measured, bench/handover.py leave_and_return cam2 as he walks back in; from the three turns the
same init converged within 0.02·h in two frames, bench.replay). After an init projected from
elsewhere (the handover's, from the overhead: ``init(..., search=True)``) the first fit also
starts from each of ``init_scales`` times the init's h (about its neck point) and the best fit is fitted again
from where it converged (``init_refits``) before the presenter's appearance is learnt from it: an
overhead init lags a presenter walking to the camera, and a first fit from an init a fraction of
h off stops short, so the reference was learnt off her and her next, converged fit failed to
match it (a low interior match A: a loss declared while she stood in full view; bench.replay on
the closed-loop bench's approach_diagonal, the scenario these were chosen on). And it starts from
the init's neck point moved along the body axis by each of ``init_shifts``·h: the overhead places
the neck at the presenter height the studio was told, and a height off by some centimetres puts
it a good part of h above or below hers, beyond the init's search range (bench.replay on a
generated approach of the tuning set, whose told height is perturbed: from the shifted starts
the same inits converged onto her). Three of the shifts start from where her neck is when she sits
(about 1.4·h lower): the overhead follows a floor box and does not see her sit, and from the
standing shifts alone every init onto a seated presenter climbed onto the set behind her
(bench.replay on a generated scenario of the tuning set, where she sits twice).

Known camera motion (an addition): with a :class:`~kalman.CameraView` per frame the state is
carried through the camera's zoom and turn before the prediction. While the tracker coasts on
its prediction (the last fit was refused: occluded or lost) only the zoom is applied, unless
``turn_while_coasting``: a camera that keeps turning while the presenter is hidden is, in a
studio, usually following her, so her image position is the better guess than a world-still
presenter (measured: partial_occlusion, where the world-still guess drifts out of the image).

Head identity (an addition, :mod:`identity`): after every accepted fit the head inside the omega
is compared with the template of the presenter's head at the same turn; a sudden mismatch on a
template that had matched is another person where she was (a look-alike walking through her mark:
the likelihood does not see it) — status ``lost`` until her head matches again. The identity
outlives a re-initialization (``identity.memory_s``), so an init onto the look-alike is refused.
A swap is only declared while :attr:`PersonTracker.lookalike_near` (set per frame by the caller
from the overhead tracker's people; True where nothing is known).

Pure: images and times in, :class:`TrackEstimate` out; no clock, no I/O. Face re-detection
(Sec. III-B) enters as a list of candidate poses from :mod:`face`.

Status: ``initializing`` until a pose is given; ``tracking``; ``lost`` after ``lost_after_frames``
refused fits in a row (fitting goes on, so a presenter reappearing near the held pose is taken
up again), while the head identity reports a swap, or while the estimate is out of the image
(neck point more than ``lost_margin_h``·h outside, or the scale outside [h_min_px, h_max_frac·H]).
No state is held until an outside init: every frame fits again from the prediction, and the
supervisor (supervisor.py) re-detects and re-initializes by itself. Contour normals outside the
image are ignored by the CCD (a close-up whose shoulders leave the frame); a fit with fewer than
``min_valid_fraction`` of them inside is refused like an occluded one, never a reason to hold.
``stopped`` after :meth:`PersonTracker.stop`. The loss test proper (P < 10 %
P_ref) is the handover's; ``lost_likelihood`` > 0 lets a stand-alone tracker apply a
fixed threshold as well.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .ccd import Appearance, CCDModel, CCDParams, ccd_fit, ccd_likelihood
from .identity import HeadIdentity, IdentityParams
from .kalman import CameraView, PoseFilter, PoseFilterSettings, camera_homography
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
    min_valid_fraction: float = 0.1   # a fit with fewer of its normals inside the image is refused (close-ups: low)
    h_min_px: float = 8.0
    h_max_frac: float = 1.5
    lost_likelihood: float = 0.0     # > 0: also lost when P(z | s̄) falls below this
    appearance_rate: float = 0.02    # per-frame adaptation of the presenter's reference appearance
    appearance_gate: float = 0.8     # … only while P(z | s̄) ≥ this share of its value at capture
    likelihood_uses_appearance: bool = True
    turn_sigma: float = 0.15         # per-frame std-dev of the presenter's turn u = sin²φ; 0: never turn
    occlusion_ratio: float = 0.5     # a fit below this share of the reference likelihood is not taken
    lost_after_frames: int = 25      # this many refused fits in a row: status lost (fitting goes on)
    turn_while_coasting: bool = False  # apply the camera's known turn also while no fit is taken
    interior_appearance: bool = True  # the published P(z | s̄) includes the interior colour match A(s)
    interior_rate: float = 0.2       # per-frame adaptation of the reference's interior cells …
    interior_gate: float = 0.3       # … only while A(s̄) ≥ this and the fit was not refused
    # the first fit after an initialization starts from each of these turns u and keeps the one
    # with the best edge score: an init (from the overhead, from a face) does not know which way
    # the presenter faces, and fitted frontal onto a presenter seen in profile the omega shrinks
    init_turns: tuple[float, ...] = (0.0, 0.4, 0.8)
    # … and from each of these multiples of the init's h (about its neck point): an init from
    # the overhead estimate lags a presenter walking to the camera, its h too small
    init_scales: tuple[float, ...] = (0.8, 1.0, 1.25)
    # the best first fit is fitted again from where it converged, this many times, before the
    # presenter's appearance is learnt from it: a first fit from an init a fraction of h off stops
    # short, and a reference learnt there does not match her on the next frames
    init_refits: int = 2
    # … and from the init's neck point moved along the body axis by these fractions of h (> 0:
    # towards the head): an overhead init places the neck at the told presenter height, off by
    # the error of that height (−0.4, 0, 0.4); and she may be seated, her neck about 1.4 h below
    # where she stands (0.42 m below for a 0.31 m head and neck), which the overhead's floor box
    # does not tell (−1.8, −1.4, −1.0: seated, with the same height error)
    init_shifts: tuple[float, ...] = (-1.8, -1.4, -1.0, -0.4, 0.0, 0.4)
    # the head's appearance (identity.py): a tracked head that no longer looks like the one the
    # tracker was following at the same turn is another person — status lost; None: no such test
    identity: IdentityParams | None = field(default_factory=IdentityParams)

    def __post_init__(self) -> None:
        if self.contour_points < 8 or self.contour_points % 2:
            raise ValueError(f"contour_points must be an even number ≥ 8, got {self.contour_points}")
        for name in ("search_floor_h", "search_floor_theta", "gate_chi2", "lost_margin_h", "h_min_px",
                     "h_max_frac"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.appearance_rate <= 1 or not 0 <= self.appearance_gate <= 1:
            raise ValueError("appearance_rate and appearance_gate must be in [0, 1]")
        if not 0 <= self.interior_rate <= 1 or not 0 <= self.interior_gate <= 1:
            raise ValueError("interior_rate and interior_gate must be in [0, 1]")
        if not 0 <= self.min_valid_fraction <= 1 or not 0 <= self.lost_likelihood < 1:
            raise ValueError("min_valid_fraction must be in [0, 1] and lost_likelihood in [0, 1)")
        if not self.init_turns or not all(0 <= u <= 1 for u in self.init_turns):
            raise ValueError(f"init_turns must be one or more turns u = sin²φ in [0, 1], got {self.init_turns!r}")
        if not self.init_scales or not all(0.2 <= k <= 5 for k in self.init_scales):
            raise ValueError(f"init_scales must be one or more factors in [0.2, 5], got {self.init_scales!r}")
        if not self.init_shifts or not all(-2 <= f <= 1 for f in self.init_shifts):
            raise ValueError(f"init_shifts must be one or more fractions of h in [-2, 1], got {self.init_shifts!r}")
        if self.init_refits < 0:
            raise ValueError(f"init_refits must be ≥ 0, got {self.init_refits!r}")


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
    identity: float | None = None    # the head's NCC with the identity template (None: not compared)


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
        self.reference: Appearance | None = None  # the presenter's colours along the contour
        self.turn = 0.0                           # u = sin²φ, the presenter's turn from the camera
        self._search_first = False                # the next first fit searches scales and shifts
        self.occluded = False                     # the last fit was refused by the occlusion test
        self._refused = 0                         # consecutive frames without an accepted fit
        self._reference_likelihood = 0.0
        self._last: TrackEstimate | None = None
        self._view: CameraView | None = None      # the camera of the last frame (known motion)
        self.transfer_failures = 0                # camera motions that could not be applied
        # who the tracker follows; outlives a re-initialization (identity.memory_s)
        self.identity = HeadIdentity(st.identity) if st.identity is not None else None
        # whether someone who looks like her may be near her (identity.py: only then is a sudden
        # head mismatch a swap); the caller sets it per frame from what the studio knows (the
        # overhead tracker's people, service.py), True where nothing is known
        self.lookalike_near = True

    # ------------------------------------------------------------------ control
    def start(self) -> None:
        self.running = True
        self.status = "tracking" if self.filter.initialized else "initializing"

    def stop(self) -> None:
        self.running = False
        self.status = "stopped"

    def init(self, pose: np.ndarray, t: float, sigma: np.ndarray | None = None,
             view: CameraView | None = None, search: bool = False) -> None:
        """(Re)initialize at ``pose`` (x, y, h, θ) at time ``t``; std-devs default to the settings'.
        ``view``: the camera of the frame ``pose`` was seen in (None: that of the next frame).
        ``search``: the pose is a projection of the presenter from elsewhere (the overhead's, by
        the handover), off by a fraction of h: the first fit also starts from ``init_scales`` and
        ``init_shifts`` and is refitted. A pose from the image itself (a hand-drawn box, a
        detection already scale-searched) is fitted from where it is (and its turns only)."""
        self.filter.initialize(pose, t, sigma)
        self._view = view
        self._search_first = search
        self.reference = None  # learnt again on the first frame after (re)initialization
        self.turn = 0.0
        self._refused = 0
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
    def pose_ok(self, pose: np.ndarray, image_shape: tuple[int, ...]) -> bool:
        """Whether ``pose`` is one the tracker keeps: finite, its scale within bounds, near the image."""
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
        """The published P(z | s̄): the edge score times the interior colour match (ccd_likelihood)."""
        edge, match = self._likelihoods(image, pose)
        return edge * match

    def _likelihoods(self, image: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
        """(edge score, interior match A) at ``pose``; A = 1 when not used or not learnt."""
        st = self.settings
        ref = self.reference if st.likelihood_uses_appearance else None
        edge = ccd_likelihood(self.model, image, pose, ref, self.turn, interior=False)[0]
        match = self.model.interior_match(image, pose, ref) if st.interior_appearance else 1.0
        return edge, match

    def _learn_appearance(self, image: np.ndarray, pose: np.ndarray, lik: float, match: float = 1.0) -> None:
        """Learn (first frame) or adapt the reference. ``lik`` is the *edge* score: the contour
        statistics adapt as before the interior term existed (they feed the fit); the interior
        cells adapt faster (``interior_rate``), while their match A stays ≥ ``interior_gate`` —
        a turn over a second is followed, a person stepping in within a few frames is not."""
        st = self.settings
        if self.reference is None:
            self.reference = self.model.appearance(image, pose, self.turn)
            self._reference_likelihood = lik
            return
        band = (st.appearance_rate > 0 and not self.occluded
                and lik >= st.appearance_gate * self._reference_likelihood)
        inner = st.interior_rate > 0 and not self.occluded and match >= st.interior_gate
        if band or inner:
            self.reference = self.reference.blend(self.model.appearance(image, pose, self.turn),
                                                  st.appearance_rate if band else 0.0,
                                                  st.interior_rate if inner else 0.0)

    def _first_fit(self, image: np.ndarray, prior: np.ndarray, cov0: np.ndarray, res):
        """The first fit after an initialization: the best of the fits from each ``init_turns`` ×
        ``init_scales`` (edge score at the fitted pose, no reference yet), fitted again from where
        it converged ``init_refits`` times while that raises the score. ``res`` is the fit from the
        current turn and the prior's scale."""
        st = self.settings

        def score(r) -> float:
            if not self.pose_ok(r.pose, image.shape) or r.valid_fraction < st.min_valid_fraction:
                return -1.0
            return ccd_likelihood(self.model, image, r.pose, None, r.turn, interior=False)[0]

        best, best_score = res, score(res)
        x0, y0, h0, th0 = (float(v) for v in prior)
        shifts, scales, refits = ((st.init_shifts, st.init_scales, st.init_refits) if self._search_first
                                  else ((0.0,), (1.0,), 0))
        for f in shifts:
            # the neck moved by f·h along the body axis (towards the head top for f > 0)
            xs, ys = x0 + f * h0 * np.sin(th0), y0 - f * h0 * np.cos(th0)
            for k in scales:
                # h scaled about that neck point; the search covariance scales with it (units of h)
                pose0 = np.array([xs, ys, h0 * k, th0])
                D = np.diag([k, k, k, 1.0])
                for u in st.init_turns:
                    if u == self.turn and k == 1.0 and f == 0.0:
                        continue
                    r = ccd_fit(self.model, image, pose0, D @ cov0 @ D, None, turn=u, turn_sigma=st.turn_sigma)
                    sc = score(r)
                    if sc > best_score:
                        best, best_score = r, sc
        for _ in range(refits):
            # from the converged pose, searched as widely as the prediction's uncertainty (in h)
            k = best.pose[2] / max(prior[2], 1.0)
            D = np.diag([k, k, k, 1.0])
            r = ccd_fit(self.model, image, best.pose, D @ cov0 @ D, None, turn=best.turn, turn_sigma=st.turn_sigma)
            sc = score(r)
            if sc <= best_score:
                break
            best, best_score = r, sc
        return best

    def _follow_camera(self, view: CameraView | None) -> None:
        """Carry the state through the camera's zoom and turn since the last frame (known inputs).
        An unknown rotation (None) counts as unchanged: the last known one is kept as the
        reference, so the next known rotation covers the whole turn since then."""
        prev = self._view
        if view is not None and view.rotation is None and prev is not None and prev.rotation is not None:
            view = replace(view, rotation=prev.rotation)
        if view is not None and prev is not None and self.filter.initialized and not (
                (prev.fx, prev.fy, prev.cx, prev.cy) == (view.fx, view.fy, view.cx, view.cy)
                and (prev.rotation is None or view.rotation is None
                     or np.array_equal(prev.rotation, view.rotation))):
            if self._refused and not self.settings.turn_while_coasting:
                # coasting (no fit taken last frame): keep the image position, follow the zoom only
                H = camera_homography(replace(prev, rotation=None), replace(view, rotation=None))
            else:
                H = camera_homography(prev, view)
            try:
                self.filter.transfer(H)
            except ValueError:  # the motion maps the pose to nothing sensible (behind the camera)
                self.transfer_failures += 1
        if view is not None:
            self._view = view

    def step(self, image: np.ndarray, t: float, view: CameraView | None = None) -> TrackEstimate:
        """Track one (H, W, 3) uint8 frame taken at time ``t`` (seconds) by the camera ``view``
        (intrinsics and, if known, rotation; None: the camera is taken as unchanged)."""
        st = self.settings
        self._follow_camera(view)
        if not self.running or not self.filter.initialized:
            status = "stopped" if not self.running else "initializing"
            pose = self.filter.pose if self.filter.initialized else np.zeros(4)
            cov = self.filter.covariance if self.filter.initialized else np.zeros((4, 4))
            lik = self.likelihood(image, pose) if self.filter.initialized and self.pose_ok(pose, image.shape) else 0.0
            return self._emit(status, t, pose, cov, lik, 0, None, False)
        prior, prior_cov = self.filter.predict(t)
        h = prior[2]
        floor = np.array([st.search_floor_h * h, st.search_floor_h * h, st.search_floor_h * h,
                          st.search_floor_theta]) ** 2
        cov0 = prior_cov + np.diag(floor)
        res = ccd_fit(self.model, image, prior, cov0, self.reference, turn=self.turn,
                      turn_sigma=st.turn_sigma)
        if self.reference is None and (len(st.init_turns) > 1 or self._search_first and (
                st.init_scales != (1.0,) or st.init_shifts != (0.0,) or st.init_refits)):
            res = self._first_fit(image, prior, cov0, res)
        z = res.pose
        accepted = False
        if self.pose_ok(z, image.shape) and res.valid_fraction >= st.min_valid_fraction:
            innov = z - prior
            innov[3] = (innov[3] + np.pi) % (2 * np.pi) - np.pi
            S = prior_cov + self.filter.measurement_noise(z[2])
            d2 = float(innov @ np.linalg.solve(S, innov))
            # occlusion test: a fit whose likelihood fell far below the reference's is not the
            # presenter's outline (a prop or a person in front, or the presenter gone) — coast
            seen = True
            if self.reference is not None and st.occlusion_ratio > 0:
                ref = self.reference if st.likelihood_uses_appearance else None
                lik_z = ccd_likelihood(self.model, image, z, ref, res.turn, interior=False)[0]
                seen = lik_z >= st.occlusion_ratio * self._reference_likelihood
            if d2 <= st.gate_chi2 and seen:
                self.filter.update(z)
                self.turn = res.turn
                accepted = True
            self.occluded = not seen
        pose, cov = self.filter.pose, self.filter.covariance
        self._refused = 0 if accepted else self._refused + 1
        status = "tracking" if self._refused < st.lost_after_frames else "lost"
        lik, identity = 0.0, None
        if not self.pose_ok(pose, image.shape):
            # the estimate left the image: lost, but nothing is held — the next frames fit from
            # the prediction again, and a re-detection (supervisor.py) re-initializes
            status = "lost"
        elif accepted or res.valid_fraction >= st.min_valid_fraction:
            if self.identity is not None and accepted and status == "tracking":
                identity = self.identity.update(image, pose, self.turn, t, self.lookalike_near)
            # another head where hers was (kept through inits, identity.py): lost, and nothing
            # of what stands there is learnt — after an init the appearance waits for her head
            swapped = self.identity is not None and self.identity.swapped
            fresh = self.reference is None
            if fresh and not swapped:  # first frame after (re)initialization: learn from this fit
                self._learn_appearance(image, pose, 0.0)
            edge, match = self._likelihoods(image, pose)
            lik = edge * match
            if fresh and not swapped:
                self._reference_likelihood = edge
            elif not fresh and not swapped:
                self._learn_appearance(image, pose, edge, match)
            if (st.lost_likelihood > 0 and lik < st.lost_likelihood) or swapped:
                status = "lost"
        self.status = status
        return self._emit(status, t, pose, cov, lik, res.iterations, z, accepted, identity)

    def _emit(self, status, t, pose, cov, lik, iterations, z, accepted, identity=None) -> TrackEstimate:
        est = TrackEstimate(status=status, time=float(t), pose=np.asarray(pose, float).copy(),
                            covariance=np.asarray(cov, float).copy(), likelihood=float(lik),
                            velocity=self.filter.velocity if self.filter.initialized else np.zeros(4),
                            iterations=int(iterations), measurement=None if z is None else z.copy(),
                            accepted=accepted, identity=identity)
        self._last = est
        return est
