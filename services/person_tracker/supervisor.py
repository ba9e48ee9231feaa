"""Recovery around the per-camera tracker: init from a box, re-detection, identity, too-small.

The paper (Sec. III-B, III-E) re-initializes the tracker by frontal-face detection when the loss
test fires; here that loop runs by itself, with no state that only an outside init clears:

1. **Init from a detector's box** (:func:`box_to_pose`): a head box (a face detector's, or a
   tracking benchmark's head box) or a whole-body box (a people detector's) is mapped to the
   omega pose with the omega's own proportions — the head ellipse spans the box (head box), or
   the shoulder line lies at the anthropometric fraction of the body height (body box). The
   *scale* is then learnt from the image: the first fit starts from each of ``init_scales`` × h
   and keeps the pose with the best edge score (a box says where a head is, not where its
   shoulders are — hair, a collar, a box drawn loosely).
2. **The detection → pose mapping is learnt at init**: the detector is run on the init frame;
   the detection that overlaps the init pose's head gives the offset and the scale of the pose
   relative to that detection (in units of the detection's width), used for every later
   re-detection. Until then (no detection at init) the mapping of :class:`face.FaceBoxMapping`
   applies.
3. **Re-detection**: while the tracker reports ``lost`` (its own test: refused fits in a row,
   the estimate out of the image, the head identity), every ``redetect_every`` frames the
   detector runs on the whole frame; each detection becomes a pose through the learnt mapping.
   Before anyone was followed (no init yet) the largest detection starts the tracker.
4. **Identity**: a candidate is taken only if the colours of its head region match the person's
   (hue–saturation histogram learnt at init, adapted while tracking; Bhattacharyya similarity ≥
   ``identity_min``); the best match wins. The supervisor then re-initializes the tracker and
   says so in its events (``reinit`` with the detector and the similarity; ``redetect_refused``
   when only other people were found).
5. **Drift and coasting**: after ``coast_max_frames`` refused fits in a row the status is
   ``lost`` (the pose no longer moves, so it is not claimed) and re-detection runs; while
   tracking, every ``verify_every`` frames a face detection of this person (colours match)
   whose head is away from the estimate's re-initializes (event ``reinit``, reason ``drift``).
6. **Too small**: below ``min_h_px`` (docs/real-footage.md says how it was chosen) the status is
   ``too_small`` instead of ``tracking`` or ``lost``, also while a fit started on a person below
   it has swollen past it (a small walker's fit grows onto the clutter): the fit still runs, but
   its pose is not claimed; a re-detection at a larger size ends it.

Departures from the paper (Nair, Roeder, Panin, Knoll): its pipeline stays — CCD on the omega
contour (Sec. III-C, eqs. 2–9) with the Kalman filter (eq. 1), re-initialized by Viola–Jones
frontal faces (Sec. III-B). Added here: the profile cascade and the HOG people detector as
further re-detectors; the person's proportions and scale fitted at init (the paper uses one
fixed omega); the identity test on re-detections; the drift check while tracking; and the
``too_small`` status (the paper tracks at one framing).

Pure: images and times in, estimates and events out; the detector's cascades are read once at
construction from the files OpenCV ships (nothing is downloaded).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from .ccd import CCDModel, ccd_fit, ccd_likelihood
from .detect import Detection, PersonDetector
from .face import FaceBoxMapping
from .omega import OmegaProportions, OmegaShape, pose_contour
from .tracker import PersonTracker, TrackerSettings, TrackEstimate

__all__ = ["SupervisorSettings", "Supervisor", "SupervisedEstimate", "box_to_pose", "head_point"]

# A body's shoulder line lies at 0.818 of its height from the feet, so h = 0.182 × body height
# (the anthropometric fraction omega.OmegaProportions is written in).
H_PER_BODY = 0.182


def head_point(pose: np.ndarray, proportions: OmegaProportions | None = None) -> tuple[float, float]:
    """The centre of the head ellipse of ``pose`` (x, y, h, θ) in the image."""
    p = proportions or OmegaProportions()
    x, y, h, th = (float(v) for v in pose[:4])
    d = h * (1.0 - p.head_height / 2.0)  # neck point → head centre, along the pose's up axis
    return (x + d * np.sin(th), y - d * np.cos(th))


def widened(p: OmegaProportions, head: float, shoulders: float) -> OmegaProportions:
    """``p`` with the head ``head`` × and the shoulders (and upper arms) ``shoulders`` × as broad."""
    nhw = min(p.neck_half_width, 0.9 * p.head_half_width * head)
    prof = tuple((x * shoulders if i else max(x * shoulders, nhw * 1.05), y)
                 for i, (x, y) in enumerate(p.shoulder_profile))
    return replace(p, head_half_width=p.head_half_width * head, neck_half_width=nhw, shoulder_profile=prof)


def box_to_pose(box, kind: str, proportions: OmegaProportions | None = None) -> np.ndarray:
    """The omega pose a head box or a body box (left, top, width, height) stands for (θ = 0)."""
    p = proportions or OmegaProportions()
    x, y, w, bh = (float(v) for v in box)
    if w <= 0 or bh <= 0:
        raise ValueError(f"box needs a positive size, got {box}")
    if kind == "head":
        # the box spans the head: its height is head_height·h, its width 2·head_half_width·h
        h = float(np.sqrt((bh / p.head_height) * (w / (2.0 * p.head_half_width))))
        cx, cy = x + w / 2.0, y + bh / 2.0
        return np.array([cx, cy + h * (1.0 - p.head_height / 2.0), h, 0.0])
    if kind == "body":
        h = H_PER_BODY * bh
        return np.array([x + w / 2.0, y + h, h, 0.0])
    raise ValueError(f"box kind must be 'head' or 'body', got {kind!r}")


@dataclass(frozen=True)
class SupervisorSettings:
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    min_h_px: float = 24.0           # below this omega height: too_small (docs/real-footage.md)
    # the first fit after an init from each of these × h: a box or a face says where a head is,
    # and people's head-to-shoulder proportions differ (the widest factors cover a face mapping
    # fitted on one person applied to another)
    init_scales: tuple[float, ...] = (0.75, 1.0, 1.3, 1.7)
    # first init: the head breadth × each (at the given shoulders), then the shoulder breadth × each
    head_widths: tuple[float, ...] = (0.85, 1.0, 1.2, 1.4)
    shoulder_widths: tuple[float, ...] = (0.85, 1.0, 1.25, 1.5)
    redetect_every: int = 3          # while lost: run the detector on every N-th frame
    coast_max_frames: int = 8        # this many refused fits in a row: reported lost (a pose that
                                     # does not move is not claimed as tracked), re-detection starts
    verify_every: int = 15           # while tracking: a detection check for drift every N frames (0: never)
    identity_min: float = 0.55       # Bhattacharyya similarity of the head colours to accept a re-init
    identity_rate: float = 0.02      # per-frame adaptation of the head colours while tracking
    detector: str = "faces"          # faces (Viola–Jones frontal + profile) | hog (people) | both | none

    def __post_init__(self) -> None:
        if not self.min_h_px > 0 or self.redetect_every < 1:
            raise ValueError("min_h_px must be > 0 and redetect_every ≥ 1")
        if not 0 <= self.identity_min <= 1 or not 0 <= self.identity_rate <= 1:
            raise ValueError("identity_min and identity_rate must be in [0, 1]")
        if not self.init_scales or not all(s > 0 for s in self.init_scales):
            raise ValueError(f"init_scales must be one or more factors > 0, got {self.init_scales!r}")
        if self.detector not in ("faces", "hog", "both", "none"):
            raise ValueError(f"detector must be faces, hog, both or none, got {self.detector!r}")


@dataclass(frozen=True)
class SupervisedEstimate:
    estimate: TrackEstimate
    status: str                      # the tracker's, or too_small
    head: tuple[float, float]        # head centre in the image
    events: list[tuple[str, str, dict]]  # (kind, reason, data) since the last frame
    fitted: bool                     # a CCD fit ran on this frame


class Supervisor:
    """PersonTracker + detector: initializes from boxes and recovers by itself."""

    def __init__(self, settings: SupervisorSettings | None = None,
                 proportions: OmegaProportions | None = None,
                 detector: PersonDetector | None = None) -> None:
        self.settings = st = settings or SupervisorSettings()
        self.proportions = proportions or OmegaProportions()
        self.tracker = PersonTracker(st.tracker, self.proportions)
        if detector is None and st.detector != "none":
            detector = PersonDetector(faces=st.detector in ("faces", "both"), people=st.detector in ("hog", "both"))
        self.detector = detector
        self.face_mapping = FaceBoxMapping()
        self.learnt_mapping: dict[str, tuple[float, float, float]] = {}  # kind → (dx/w, dy/w, h/w)
        self.colours: np.ndarray | None = None  # the person's head hue–saturation histogram
        self._frame = 0
        self._pending_scales = False
        self._shape_learnt = False
        self._small = False  # started on a person below min_h_px: too_small until a larger start
        self._events: list[tuple[str, str, dict]] = []

    # ------------------------------------------------------------------ init
    def init_box(self, image: np.ndarray, box, kind: str, t: float) -> np.ndarray:
        """Start on a head or body box in the RGB ``image`` taken at ``t``; returns the pose."""
        pose = box_to_pose(box, kind, self.proportions)
        self.init_pose(image, pose, t, "box")
        return pose

    def init_pose(self, image: np.ndarray, pose: np.ndarray, t: float, why: str) -> None:
        self.tracker.init(np.asarray(pose, float), t)
        self._small = float(pose[2]) < self.settings.min_h_px
        self._pending_scales = True
        self.colours = self._head_colours(image, pose)
        if self.detector is not None:
            self._learn_mapping(image, pose)
        self._events.append(("reinit", why, {"x": float(pose[0]), "y": float(pose[1]), "h": float(pose[2])}))

    def _learn_mapping(self, image: np.ndarray, pose: np.ndarray) -> None:
        """Offset and scale of ``pose`` relative to the detection on its head (per detector kind)."""
        hx, hy = head_point(pose, self.proportions)
        for d in self.detector.detect(image):
            x, y, w, bh = d.box
            if x <= hx <= x + w and y <= hy <= y + bh:  # a detection on this person's head / body
                if d.kind not in self.learnt_mapping:
                    self.learnt_mapping[d.kind] = ((pose[0] - (x + w / 2)) / w, (pose[1] - (y + bh / 2)) / w,
                                                   pose[2] / w)

    def detection_pose(self, d: Detection) -> np.ndarray:
        x, y, w, bh = d.box
        if d.kind in self.learnt_mapping:
            dx, dy, hw = self.learnt_mapping[d.kind]
            return np.array([x + w / 2 + dx * w, y + bh / 2 + dy * w, hw * w, 0.0])
        if d.kind == "body":
            return box_to_pose(d.box, "body", self.proportions)
        m = self.face_mapping
        h = m.h_per_face_width * w
        return np.array([x + w / 2 + m.neck_right * h, y + bh / 2 + m.neck_below * h, h, 0.0])

    # ------------------------------------------------------------------ appearance of the head
    def _head_colours(self, image: np.ndarray, pose: np.ndarray) -> np.ndarray | None:
        p = self.proportions
        hx, hy = head_point(pose, p)
        h = float(pose[2])
        a, b = p.head_half_width * h, p.head_height * h / 2.0
        H, W = image.shape[:2]
        x0, x1 = int(max(0, hx - a)), int(min(W, hx + a + 1))
        y0, y1 = int(max(0, hy - b)), int(min(H, hy + b + 1))
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        patch = np.ascontiguousarray(image[y0:y1, x0:x1])
        mask = np.zeros(patch.shape[:2], np.uint8)
        cv2.ellipse(mask, (int(hx - x0), int(hy - y0)), (max(1, int(a)), max(1, int(b))), 0, 0, 360, 255, -1)
        hsv = cv2.cvtColor(patch, cv2.COLOR_RGB2HSV)
        hist = cv2.calcHist([hsv], [0, 1], mask, [16, 8], [0, 180, 0, 256]).astype(np.float32)
        s = hist.sum()
        return hist / s if s > 0 else None

    def similarity(self, image: np.ndarray, pose: np.ndarray) -> float:
        """Bhattacharyya similarity (1 − distance) of the head colours at ``pose`` with the person's."""
        if self.colours is None:
            return 1.0
        c = self._head_colours(image, pose)
        if c is None:
            return 0.0
        return float(1.0 - cv2.compareHist(self.colours, c, cv2.HISTCMP_BHATTACHARYYA))

    # ------------------------------------------------------------------ one frame
    def _score(self, model: CCDModel, image: np.ndarray, pose: np.ndarray, turn: float) -> float:
        """Edge score of a fitted pose over the contour points inside the image (a close-up's
        shoulders below the frame do not count as missing edges), times the square root of the
        share inside (so a pose is not preferred for putting its hard parts outside the frame);
        −1 if too few are inside or the pose is not one the tracker would keep."""
        if not np.all(np.isfinite(pose)) or pose[2] <= 0:
            return -1.0
        llr = ccd_likelihood(model, image, pose, None, turn, interior=False)[1]
        pts, _ = pose_contour(model.shape, pose, turn)
        H, W = image.shape[:2]
        inside = (pts[:, 0] >= 0) & (pts[:, 0] <= W - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= H - 1)
        if inside.mean() < self.settings.tracker.min_valid_fraction or not self.tracker.pose_ok(pose, image.shape):
            return -1.0
        return float((1.0 - np.exp(-np.maximum(llr[inside], 0.0))).mean() * np.sqrt(inside.mean()))

    def _fit_score(self, model: CCDModel, image: np.ndarray, start: np.ndarray) -> tuple[float, np.ndarray]:
        h = float(start[2])
        cov = np.diag([(0.05 * h) ** 2, (0.05 * h) ** 2, (0.05 * h) ** 2, 0.03 ** 2])
        r = ccd_fit(model, image, start, cov, None, turn=0.0, turn_sigma=self.settings.tracker.turn_sigma)
        return self._score(model, image, r.pose, r.turn), r.pose

    def _scaled(self, pose0: np.ndarray, s: float, proportions: OmegaProportions) -> np.ndarray:
        """``pose0`` scaled by ``s`` about its head centre (the box says where the head is)."""
        start = pose0.copy()
        start[2] *= s
        start[1] = pose0[1] + (s - 1.0) * pose0[2] * (1.0 - proportions.head_height / 2.0)
        return start

    def _learn_at_init(self, image: np.ndarray, t: float) -> None:
        """The first fit after an init: the scale from each of ``init_scales`` × h, then (first
        init only) the person's head and shoulder widths from ``head_widths`` × ``shoulder_widths``;
        the best edge score wins and the tracker restarts from its start pose."""
        st = self.settings
        trk = self.tracker
        pose0 = trk.filter.pose.copy()
        best, best_score = pose0, -1.0
        for s in st.init_scales:
            start = self._scaled(pose0, s, self.proportions)
            sc, _ = self._fit_score(trk.model, image, start)
            if sc > best_score:
                best, best_score = start, sc
        if not self._shape_learnt and (len(st.head_widths) > 1 or len(st.shoulder_widths) > 1):
            self._shape_learnt = True
            base = self.proportions
            chosen = None
            head = 1.0
            # coordinate-wise: the head breadth first (at the given shoulders), then the shoulders
            for axis, factors in (("head", st.head_widths), ("shoulders", st.shoulder_widths)):
                for f in factors:
                    if f == 1.0:
                        continue
                    hw, sw = (f, 1.0) if axis == "head" else (head, f)
                    props = widened(base, hw, sw)
                    model = CCDModel(OmegaShape.build(props, n_points=st.tracker.contour_points),
                                     st.tracker.ccd, backend=st.tracker.backend)
                    sc, _ = self._fit_score(model, image, best)
                    if sc > best_score:
                        chosen, best_score = (props, model), sc
                        if axis == "head":
                            head = f
            if chosen is not None:
                self.proportions, trk.model = chosen
                trk.shape = trk.model.shape
                self._events.append(("shape_learnt", "the omega proportions fitted to this person",
                                     {"head_half_width": chosen[0].head_half_width,
                                      "shoulder_x": float(chosen[0].shoulder_profile[-1][0])}))
        trk.init(best, t)

    def step(self, image: np.ndarray, t: float, view=None, context: dict | None = None) -> SupervisedEstimate:
        """Track one RGB frame; re-detect and re-initialize by itself while lost. ``context`` (the
        overhead view of the disparity cue) goes to a tracker that fuses cues."""
        st = self.settings
        self._frame += 1
        trk = self.tracker
        coasting = trk.filter.initialized and trk._refused >= st.coast_max_frames
        if self.detector is not None and trk.running and self._frame % st.redetect_every == 0:
            if not trk.filter.initialized:
                self._first_detection(image, t)
            elif trk.status == "lost" or coasting:
                self._redetect(image, t)
        elif (self.detector is not None and trk.running and trk.status == "tracking" and st.verify_every
              and self._frame % st.verify_every == 0):
            self._verify(image, t)
        if self._pending_scales and trk.filter.initialized:
            self._learn_at_init(image, t)
        self._pending_scales = False
        est = trk.step(image, t, view) if context is None else trk.step(image, t, view, context)
        status = est.status
        if status == "tracking" and trk._refused >= st.coast_max_frames:
            status = "lost"
        # a fit that swells past min_h_px on a person who was started below it is not trusted
        if status in ("tracking", "lost") and (est.pose[2] < st.min_h_px or self._small):
            status = "too_small"
        if status == "tracking" and est.accepted and self.colours is not None and st.identity_rate > 0:
            c = self._head_colours(image, est.pose)
            if c is not None:
                self.colours = (1 - st.identity_rate) * self.colours + st.identity_rate * c
        events, self._events = self._events, []
        return SupervisedEstimate(est, status, head_point(est.pose, self.proportions), events,
                                  fitted=est.iterations > 0)

    def _verify(self, image: np.ndarray, t: float) -> bool:
        """While tracking: a detection of this person (colours match) whose head is not where the
        estimate's head is means the fit drifted — re-initialize on the detection."""
        pose = self.tracker.filter.pose
        hx, hy = head_point(pose, self.proportions)
        here = self.similarity(image, pose)
        faces = self.detector.detect(image, kinds=("face",))
        for d in faces:
            x, y, w, bh = d.box
            if x - 0.25 * w <= hx <= x + 1.25 * w and y - 0.25 * bh <= hy <= y + 1.25 * bh:
                return False  # the estimate's head is on a detected face
        best = None
        for d in faces:
            cand = self.detection_pose(d)
            sim = self.similarity(image, cand)
            if sim >= self.settings.identity_min and sim > here and (best is None or sim > best[0]):
                best = (sim, d, cand)
        if best is None:
            return False
        sim, d, cand = best
        colours = self.colours
        self.tracker.init(cand, t)
        self._small = float(cand[2]) < self.settings.min_h_px
        self._pending_scales = True
        self.colours = colours
        self._events.append(("reinit", f"drift: the {d.detector} face is not where the estimate's head is "
                             f"(similarity {sim:.2f} there, {here:.2f} at the estimate)",
                             {"x": float(cand[0]), "y": float(cand[1]), "h": float(cand[2]), "similarity": sim}))
        return True

    def _first_detection(self, image: np.ndarray, t: float) -> bool:
        """Nobody followed yet: start on the largest detection (faces before bodies)."""
        dets = self.detector.detect(image)
        if not dets:
            return False
        d = min(dets, key=lambda d: (d.kind != "face", -d.box[2] * d.box[3]))
        self.init_pose(image, self.detection_pose(d), t, f"first detection ({d.detector})")
        return True

    def _redetect(self, image: np.ndarray, t: float) -> bool:
        st = self.settings
        dets = self.detector.detect(image)
        if not dets:
            return False
        scored = []
        for d in dets:
            pose = self.detection_pose(d)
            if pose[2] <= 0:
                continue
            scored.append((self.similarity(image, pose), d, pose))
        if not scored:
            return False
        sim, d, pose = max(scored, key=lambda s: s[0])
        if sim < st.identity_min:
            self._events.append(("redetect_refused", f"{len(scored)} {d.kind} detection(s), none matches the "
                                 f"person (best similarity {sim:.2f} < {st.identity_min})", {"best": sim}))
            return False
        colours = self.colours
        self.tracker.init(pose, t)
        self._small = float(pose[2]) < st.min_h_px
        self._pending_scales = True
        self.colours = colours  # the person's, not the candidate's
        self._events.append(("reinit", f"{'face' if d.kind == 'face' else 'people'} re-detection "
                             f"({d.detector}, similarity {sim:.2f})",
                             {"x": float(pose[0]), "y": float(pose[1]), "h": float(pose[2]), "similarity": sim,
                              "detector": d.detector}))
        return True
