"""``studio bench real``: the person tracker on public footage of real people (OTB-layout sequences).

Input: ``--sequences DIR`` holding one folder per sequence in the common tracking-benchmark layout,
``NAME/img/*.jpg`` and ``NAME/groundtruth_rect.txt`` with one ``x,y,w,h`` line per frame (1-based
pixel coordinates, separated by commas, tabs or spaces). Which sequences are run, and how, comes
from the manifest ``bench/real_sequences.yaml``: per sequence whether its box is a *head* box or a
*body* box, an upscale factor (the frames are resized before any method sees them), the framing
(``tv`` — close-up to medium shot — or ``walker``), the subset (``tuning`` or ``reporting``), the
frame rate, where the public data is and its licence. The data itself is never in the repository
(``--sequences`` defaults to ``$STUDIO_REAL_SEQUENCES``, else the git-ignored ``data/real``).

Methods come from a small registry, :data:`METHODS`, name → :class:`Method`. A method's factory
takes the sequence's :class:`Spec` and returns an object with

* ``init(frame, box)`` — the first frame (BGR uint8) and the first ground-truth box (x, y, w, h,
  0-based, in the upscaled frame), the way a detector's box would be handed over;
* ``update(frame)`` → :class:`Step` — the head point (x, y), the status (``tracking``, ``lost``,
  ``too_small``, …) and whether a fit ran on this frame (for ``fps_single_core_fitting``).

Other modules add methods with :func:`register`. Built in:

  ccd_kalman       ours in the deployed settings: services.person_tracker.supervisor (CCD omega +
                   Kalman, detection-based recovery), started from the box's pose
  opencv_mil       cv2.TrackerMIL on the box
  opencv_camshift  cv2.CamShift on the hue back-projection of the box
  opencv_kcf       cv2.TrackerKCF  (opencv-contrib, in the bench's own venv bench/.venv-contrib)
  opencv_csrt      cv2.TrackerCSRT (likewise)
  static           frame 1's head point, never moving: every method must beat it
  ccd+voting       ccd_kalman's supervisor with the contour fit seeded and gated by the cue voting
  voting, fuzzy    the cue fusions alone (services/person_tracker/cues), from the box's pose
  cue_<name>       one image cue alone (colour, correlation, motion, edges; no overhead pair here,
                   so no disparity)

A box tracker's head point is its box centre for a head box and (centre x, top + 0.1·height) for
a body box. All methods see the same frames from the same start, single-threaded, each timed on
one pinned CPU (the contrib worker on the other CPU, as in ``studio bench tracker2d``) by the CPU
time of its thread, so other load on the machine does not count.

Metrics (defined in docs/real-footage.md): ``stays_on_pct``, ``center_err_mean_boxh``,
``first_loss_frame``, ``held_lost_while_visible_s``, ``fps_single_core_fitting``; also the share
of frames reported ``too_small`` and ``frozen_tracking_frames`` (frames reported ``tracking`` while
the point has not moved for a second although the person moved).

Output: a table on stdout (also bench/results/real.md), bench/results/real.json, and per
sequence a PNG strip of the overlay around ccd_kalman's first loss, bench/results/real_<NAME>.png.

This file doubles as the OpenCV worker the contrib venv runs (``--worker JOB.json``): at module
level it imports only the standard library, numpy and cv2.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Protocol

if __package__ in (None, ""):  # the contrib worker runs this file directly
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench import common  # noqa: E402
from bench.tracker2d import clip_box, machine_info, other_cpu, pin_one_cpu  # noqa: E402  (sets the thread env)

import cv2  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = common.RESULTS  # bench/results, or $STUDIO_BENCH_RESULTS
MANIFEST = HERE / "real_sequences.yaml"
QUICK_FRAMES = 150
FROZEN_S = 1.0          # a point that has not moved for this long …
FROZEN_MOVE_BOXH = 0.1  # … while the true box moved more than this share of its height
STRIP_OFFSETS = (-10, -3, 0, 3, 10)  # frames around the first loss shown in the strip
HEAD_BODY_FRAC = 0.1    # a body box's head point: this share of the box height below its top
BODY_GROW = 0.1         # stays_on for a body box: the box grown by this share of its height …
BODY_TOP = 0.2          # … and its top this share


# --------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class Spec:
    """What a method may know of a sequence before its first frame."""

    name: str
    box: str          # "head" | "body": what the ground-truth box outlines
    fps: float
    width: int        # frame size after upscaling
    height: int


@dataclass(frozen=True)
class Step:
    point: tuple[float, float] | None  # the head point, None when the method gives none
    status: str = "tracking"           # tracking | lost | too_small | initializing | …
    fitted: bool = True                # a fit (a measurement of the image) ran on this frame


class Tracker(Protocol):
    def init(self, frame: np.ndarray, box: tuple[float, float, float, float]) -> None: ...
    def update(self, frame: np.ndarray) -> Step: ...


@dataclass(frozen=True)
class Method:
    name: str
    factory: Callable[[Spec], Tracker]
    venv: str = "main"  # "contrib": runs in bench/.venv-contrib (opencv-contrib-python-headless)


METHODS: dict[str, Method] = {}


def register(name: str, factory: Callable[[Spec], Tracker], venv: str = "main") -> None:
    """Add a method to the bench (``venv`` "contrib": its factory must import only numpy and cv2)."""
    if venv not in ("main", "contrib"):
        raise ValueError(f"venv must be 'main' or 'contrib', got {venv!r}")
    METHODS[name] = Method(name, factory, venv)


def box_head_point(box, kind: str) -> tuple[float, float]:
    """The head point a box stands for: its centre (head box) or near its top (body box)."""
    x, y, w, h = (float(v) for v in box)
    return (x + w / 2.0, y + h / 2.0) if kind == "head" else (x + w / 2.0, y + HEAD_BODY_FRAC * h)


class StaticPoint:
    """Frame 1's head point, forever."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.point: tuple[float, float] | None = None

    def init(self, frame, box) -> None:
        self.point = box_head_point(box, self.spec.box)

    def update(self, frame) -> Step:
        return Step(self.point, "tracking", False)


class OpenCVBox:
    """One of OpenCV's box trackers (MIL; KCF and CSRT need opencv-contrib)."""

    def __init__(self, spec: Spec, make: Callable[[], object]) -> None:
        self.spec, self.make = spec, make
        self.tracker = None
        self.last: tuple[float, float] | None = None

    def init(self, frame, box) -> None:
        H, W = frame.shape[:2]
        self.tracker = self.make()
        self.tracker.init(frame, tuple(int(round(v)) for v in clip_box(box, W, H)))
        self.last = box_head_point(box, self.spec.box)

    def update(self, frame) -> Step:
        ok, box = self.tracker.update(frame)
        if not ok or box[2] <= 0 or box[3] <= 0:
            return Step(self.last, "lost", True)
        self.last = box_head_point(box, self.spec.box)
        return Step(self.last, "tracking", True)


class CamShiftBox:
    """cv2.CamShift on the hue back-projection of the first box (as in bench tracker2d)."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)

    def init(self, frame, box) -> None:
        H, W = frame.shape[:2]
        self.box0 = self.window = tuple(int(round(v)) for v in clip_box(box, W, H))
        x, y, w, h = self.window
        roi = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)[y:y + h, x:x + w]
        mask = cv2.inRange(roi, np.array((0, 60, 32)), np.array((180, 255, 255)))
        self.hist = cv2.calcHist([roi], [0], mask, [32], [0, 180])
        cv2.normalize(self.hist, self.hist, 0, 255, cv2.NORM_MINMAX)
        self.last = box_head_point(box, self.spec.box)

    def update(self, frame) -> Step:
        prob = cv2.calcBackProject([cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)], [0], self.hist, [0, 180], 1)
        if self.window[2] <= 0 or self.window[3] <= 0:
            self.window = self.box0
        _, self.window = cv2.CamShift(prob, self.window, self.crit)
        if self.window[2] <= 0 or self.window[3] <= 0:
            return Step(self.last, "lost", True)
        self.last = box_head_point(self.window, self.spec.box)
        return Step(self.last, "tracking", True)


def _contrib(name: str) -> Callable[[], object]:
    return lambda: getattr(cv2, name)()


register("opencv_mil", lambda spec: OpenCVBox(spec, cv2.TrackerMIL_create))
register("opencv_camshift", CamShiftBox)
register("opencv_kcf", lambda spec: OpenCVBox(spec, _contrib("TrackerKCF_create")), venv="contrib")
register("opencv_csrt", lambda spec: OpenCVBox(spec, _contrib("TrackerCSRT_create")), venv="contrib")
register("static", StaticPoint)


class CCDKalman:
    """Ours in the deployed settings: services.person_tracker.supervisor (tracker + recovery),
    fed RGB as the service is, the clock advancing by 1/fps per frame."""

    def __init__(self, spec: Spec, settings=None) -> None:
        from dataclasses import replace

        from services.person_tracker.supervisor import Supervisor, SupervisorSettings

        st = settings or SupervisorSettings()
        if spec.box == "body" and st.detector == "faces":  # whole people: the HOG detector too
            st = replace(st, detector="both")
        self.spec, self.sup, self.t = spec, Supervisor(st), 0.0

    def init(self, frame, box) -> None:
        self.sup.init_box(_rgb(frame), box, self.spec.box, self.t)

    def update(self, frame) -> Step:
        self.t += 1.0 / self.spec.fps
        out = self.sup.step(_rgb(frame), self.t)
        return Step(out.head, out.status, out.fitted)


def _rgb(frame: np.ndarray) -> np.ndarray:
    """The bench's BGR frame as the RGB image the service gets from the bus. OpenCV's conversion:
    it runs inside the timed update, and numpy's reversed-channel copy costs a third of a fit."""
    return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def _ccd_kalman(spec: Spec):
    return CCDKalman(spec)


register("ccd_kalman", _ccd_kalman)


class CCDVoting(CCDKalman):
    """``ccd+voting`` (services/person_tracker/cues/methods.py): the same supervisor, its contour
    tracker seeded and gated by the voting of the image cues (no overhead pair here: disparity off)."""

    def __init__(self, spec: Spec) -> None:
        from services.person_tracker.cues.methods import make_tracker

        super().__init__(spec)
        sup = self.sup
        sup.tracker = make_tracker("ccd+voting", sup.settings.tracker, sup.proportions)


class CueMethod:
    """A fused-cue or single-cue method (``voting``, ``fuzzy``, ``cue_<name>``) started from the
    box's pose (supervisor.box_to_pose), with no re-detection: what the fusion alone holds."""

    def __init__(self, spec: Spec, method: str) -> None:
        from services.person_tracker.cues.methods import make_tracker

        self.spec, self.t = spec, 0.0
        self.trk = make_tracker(method)

    def init(self, frame, box) -> None:
        from services.person_tracker.supervisor import box_to_pose

        self.trk.init(box_to_pose(box, self.spec.box), self.t)
        self.trk.step(_rgb(frame), self.t)  # the cues learn the person

    def update(self, frame) -> Step:
        from services.person_tracker.supervisor import head_point

        self.t += 1.0 / self.spec.fps
        est = self.trk.step(_rgb(frame), self.t)
        return Step(head_point(est.pose), est.status, True)


register("ccd+voting", CCDVoting)
for _m in ("voting", "fuzzy", "cue_colour", "cue_correlation", "cue_motion", "cue_edges"):
    register(_m, lambda spec, _m=_m: CueMethod(spec, _m))
DEFAULT_METHODS = ("ccd_kalman", "opencv_mil", "opencv_camshift", "opencv_kcf", "opencv_csrt", "static",
                   "voting", "fuzzy", "ccd+voting", "cue_colour", "cue_correlation", "cue_motion", "cue_edges")


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Sequence:
    name: str
    box: str
    upscale: float
    framing: str
    subset: str
    fps: float
    frames: list[Path]
    truth: np.ndarray  # (N, 4) x, y, w, h, 0-based, upscaled; NaN rows: no box (not visible)


def parse_truth(text: str) -> np.ndarray:
    """``x,y,w,h`` lines (commas, tabs or spaces) → (N, 4), still 1-based."""
    rows = []
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        vals = [v for v in re.split(r"[,\s]+", line) if v]
        if len(vals) != 4:
            raise ValueError(f"ground-truth line {line!r} is not x,y,w,h")
        rows.append([float(v) for v in vals])
    return np.array(rows, float).reshape(-1, 4)


def load_manifest(path: Path = MANIFEST) -> dict[str, dict]:
    import yaml

    doc = yaml.safe_load(path.read_text())
    seqs = doc.get("sequences") if isinstance(doc, dict) else None
    if not isinstance(seqs, dict) or not seqs:
        raise ValueError(f"{path}: needs a non-empty 'sequences' mapping")
    for name, s in seqs.items():
        for key, allowed in (("box", ("head", "body")), ("framing", ("tv", "walker", "other")),
                             ("subset", ("tuning", "reporting"))):
            if s.get(key) not in allowed:
                raise ValueError(f"{path}: sequences.{name}.{key} must be one of {allowed}, got {s.get(key)!r}")
        for key in ("upscale", "fps"):
            if not isinstance(s.get(key), (int, float)) or not s[key] > 0:
                raise ValueError(f"{path}: sequences.{name}.{key} must be a number > 0, got {s.get(key)!r}")
        for key in ("source", "licence"):
            if not isinstance(s.get(key), str) or not s[key]:
                raise ValueError(f"{path}: sequences.{name}.{key} must be a non-empty string")
    return seqs


def load_sequence(root: Path, name: str, entry: dict) -> Sequence:
    folder = root / name
    frames = sorted((folder / "img").glob("*.jpg"))
    if not frames:
        raise FileNotFoundError(f"{folder}/img has no .jpg frames")
    truth = parse_truth((folder / "groundtruth_rect.txt").read_text())
    first = int(entry.get("first_frame", 1))  # the image number the first truth line belongs to
    frames = [f for f in frames if int(re.sub(r"\D", "", f.stem) or 0) >= first][:len(truth)]
    truth = truth[:len(frames)].copy()
    bad = (truth[:, 2] <= 0) | (truth[:, 3] <= 0)
    truth[:, :2] -= 1.0  # 1-based → 0-based
    truth *= float(entry["upscale"])
    truth[bad] = np.nan
    return Sequence(name, entry["box"], float(entry["upscale"]), entry["framing"], entry["subset"],
                    float(entry["fps"]), frames, truth)


def read_frame(path: Path | str, upscale: float) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"cannot read {path}")
    if upscale != 1.0:
        img = cv2.resize(img, None, fx=upscale, fy=upscale, interpolation=cv2.INTER_CUBIC)
    return img


# --------------------------------------------------------------------------- running
def run_method(method: Method, spec: Spec, frames: list[str], upscale: float, box0) -> dict:
    """One method over the frames: per frame point, status, fitted; per fitted frame seconds."""
    cv2.setNumThreads(1)
    trk = method.factory(spec)
    first = read_frame(frames[0], upscale)
    trk.init(first, tuple(float(v) for v in box0))
    pts, status, fitted, times = [box_head_point(box0, spec.box)], ["tracking"], [False], []
    for f in frames[1:]:
        img = read_frame(f, upscale)
        t0 = time.thread_time()  # CPU time of this thread: what one core spends, whatever else runs
        st = trk.update(img)
        dt = time.thread_time() - t0
        if st.fitted:
            times.append(dt)
        pts.append(None if st.point is None else [float(st.point[0]), float(st.point[1])])
        status.append(st.status)
        fitted.append(bool(st.fitted))
    return {"points": pts, "status": status, "fitted": fitted, "times": times}


def worker_main(job_file: str) -> int:
    """Entry of the contrib venv: run the job's methods, print JSON results."""
    job = json.loads(Path(job_file).read_text())
    pin_one_cpu(job.get("cpu"))
    spec = Spec(**job["spec"])
    out = {m: run_method(METHODS[m], spec, job["frames"], job["upscale"], job["box0"]) for m in job["methods"]}
    sys.stdout.write(json.dumps(out))
    return 0


# --------------------------------------------------------------------------- metrics
def on_target(point, box, kind: str) -> bool:
    """The head point inside the head box, or inside the top BODY_TOP of the grown body box."""
    if point is None or not np.all(np.isfinite(box)):
        return False
    x, y, w, h = (float(v) for v in box)
    px, py = point
    if kind == "head":
        return x <= px <= x + w and y <= py <= y + h
    g = BODY_GROW * h
    x0, y0, x1 = x - g, y - g, x + w + g
    return x0 <= px <= x1 and y0 <= py <= y0 + BODY_TOP * (h + 2 * g)


def target_point(box, kind: str) -> tuple[float, float]:
    """The reference point of a ground-truth box (centre of the region ``on_target`` accepts)."""
    x, y, w, h = (float(v) for v in box)
    if kind == "head":
        return (x + w / 2, y + h / 2)
    g = BODY_GROW * h
    return (x + w / 2, y - g + BODY_TOP * (h + 2 * g) / 2)


def metrics(res: dict, seq: Sequence) -> dict:
    truth, kind = seq.truth, seq.box
    n = len(truth)
    visible = np.all(np.isfinite(truth), axis=1)
    on = np.array([on_target(res["points"][k], truth[k], kind) for k in range(n)])
    errs = []
    for k in range(n):
        p = res["points"][k]
        if visible[k] and p is not None:
            tx, ty = target_point(truth[k], kind)
            errs.append(np.hypot(p[0] - tx, p[1] - ty) / truth[k, 3])
    miss = np.flatnonzero(visible & ~on)
    lost = np.array([s == "lost" for s in res["status"]]) & visible
    longest = run = 0
    for v in lost:
        run = run + 1 if v else 0
        longest = max(longest, run)
    # frames reported tracking while the point stood still for FROZEN_S although the person moved
    win = max(1, int(round(FROZEN_S * seq.fps)))
    frozen = 0
    for k in range(win, n):
        p, q = res["points"][k], res["points"][k - win]
        if res["status"][k] != "tracking" or p is None or q is None or not (visible[k] and visible[k - win]):
            continue
        still = np.hypot(p[0] - q[0], p[1] - q[1]) < 0.5
        tp, tq = target_point(truth[k], kind), target_point(truth[k - win], kind)
        moved = np.hypot(tp[0] - tq[0], tp[1] - tq[1]) > FROZEN_MOVE_BOXH * truth[k, 3]
        frozen += bool(still and moved)
    times = res["times"]
    n_vis = int(visible.sum())
    hits = int((on & visible).sum())
    return {
        "frames": n_vis,
        "stays_on": hits,
        "stays_on_pct": 100.0 * hits / n_vis if n_vis else None,
        "stays_on_ci95": _wilson_pct(hits, n_vis),
        "center_err_mean_boxh": float(np.mean(errs)) if errs else None,
        "first_loss_frame": int(miss[0]) + 1 if len(miss) else None,  # 1-based frame number
        "held_lost_while_visible_s": longest / seq.fps,
        "too_small_pct": 100.0 * float(np.mean([s == "too_small" for s in res["status"]])),
        "frozen_tracking_frames": int(frozen),
        "fitted_frames": len(times),
        "fps_single_core_fitting": float(1.0 / np.median(times)) if times else None,
    }


def _wilson_pct(k: int, n: int) -> list[float]:
    """95 % Wilson interval of k/n in percent (0–100 when nothing was visible)."""
    if n == 0:
        return [0.0, 100.0]
    return [round(100 * v, 2) for v in common.wilson(k, n)]


# --------------------------------------------------------------------------- report
_COLOURS = {"ccd_kalman": (0, 220, 0), "opencv_mil": (255, 128, 0), "opencv_camshift": (200, 0, 200),
            "opencv_kcf": (0, 200, 255), "opencv_csrt": (0, 0, 255), "static": (160, 160, 160)}


def strip(seq: Sequence, results: dict[str, dict], focus: str, out: Path) -> int:
    """A PNG strip around ``focus``'s first loss (or spread over the sequence): the truth box in
    white, every method's head point as a coloured dot, ccd_kalman's status under each frame."""
    res = results.get(focus) or next(iter(results.values()))
    m = metrics(res, seq)
    n = len(seq.frames)
    if m["first_loss_frame"] is not None:
        k0 = m["first_loss_frame"] - 1
        ks = sorted({min(n - 1, max(0, k0 + d)) for d in STRIP_OFFSETS})
    else:
        ks = [int(round(v)) for v in np.linspace(0, n - 1, len(STRIP_OFFSETS))]
    tiles = []
    for k in ks:
        img = read_frame(seq.frames[k], seq.upscale)
        s = 240.0 / img.shape[0]
        img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        if np.all(np.isfinite(seq.truth[k])):
            x, y, w, h = seq.truth[k] * s
            cv2.rectangle(img, (int(x), int(y)), (int(x + w), int(y + h)), (255, 255, 255), 1)
        for name, r in results.items():
            p = r["points"][k]
            if p is not None and np.all(np.isfinite(p)):
                cv2.circle(img, (int(p[0] * s), int(p[1] * s)), 4, _COLOURS.get(name, (0, 255, 255)), -1)
        cv2.putText(img, f"{k + 1} {res['status'][k]}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(img)
    legend = np.zeros((18, sum(t.shape[1] for t in tiles), 3), np.uint8)
    x = 4
    for name in results:
        cv2.circle(legend, (x + 5, 9), 4, _COLOURS.get(name, (0, 255, 255)), -1)
        cv2.putText(legend, name, (x + 12, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
        x += 12 + 8 * len(name) + 10
    cv2.imwrite(str(out), np.vstack([np.hstack(tiles), legend]))
    return len(ks)


def table(rows: list[dict]) -> str:
    cols = [("sequence", "{}"), ("framing", "{}"), ("method", "{}"), ("frames", "{}"), ("stays_on_pct", "{:.1f}"),
            ("center_err_mean_boxh", "{:.3f}"), ("first_loss_frame", "{}"), ("held_lost_while_visible_s", "{:.2f}"),
            ("too_small_pct", "{:.1f}"), ("frozen_tracking_frames", "{}"), ("fps_single_core_fitting", "{:.0f}")]
    lines = ["| " + " | ".join(c for c, _ in cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in rows:
        cells = []
        for c, f in cols:
            v = r.get(c)
            cells.append("–" if v is None else (v if isinstance(v, str) else f.format(v)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- detection
DETECTORS = ("vj_frontal", "vj_profile", "hog")


def _detector(name: str):
    from services.person_tracker.detect import PersonDetector

    if name == "vj_frontal":
        return PersonDetector(faces=True, profile=False), ("face",)
    if name == "vj_profile":
        return PersonDetector(faces=True, profile=True), ("face",)
    return PersonDetector(faces=False, people=True), ("body",)


def view_of(entry: dict, frame: int) -> str:
    """The hand-labelled view of a 1-based frame (manifest ``views``), else ``unlabelled``."""
    for view, ranges in (entry.get("views") or {}).items():
        if any(a <= frame <= b for a, b in ranges):
            return view
    return "unlabelled"


def detection_rows(seq: Sequence, entry: dict, step: int) -> list[dict]:
    """Per detector and view: detection rate (a detection on the person: its head point passes
    ``on_target``), false boxes per frame (every other detection) and CPU ms per frame."""
    rows = []
    for name in DETECTORS:
        det, kinds = _detector(name)
        hits: dict[str, list[int]] = {}
        false = 0
        times = []
        for k in range(0, len(seq.frames), step):
            if not np.all(np.isfinite(seq.truth[k])):
                continue
            img = _rgb(read_frame(seq.frames[k], seq.upscale))
            t0 = time.thread_time()
            found = det.detect(img, kinds)
            times.append(time.thread_time() - t0)
            if name == "vj_profile":  # the profile detector's own boxes only
                found = [d for d in found if d.detector == "vj_profile"]
            on = [on_target(box_head_point(d.box, "head" if d.kind == "face" else "body"), seq.truth[k], seq.box)
                  for d in found]
            hits.setdefault(view_of(entry, k + 1), []).append(int(any(on)))
            false += sum(1 for o in on if not o)
        n = sum(len(v) for v in hits.values())
        rows.append({"sequence": seq.name, "detector": name, "frames": n,
                     **{f"rate_{v}": round(100.0 * float(np.mean(h)), 1) for v, h in sorted(hits.items())},
                     **{f"n_{v}": len(h) for v, h in sorted(hits.items())},
                     "false_per_frame": round(false / n, 3) if n else None,
                     "ms_per_frame": round(1e3 * float(np.median(times)), 1) if times else None})
    return rows


# --------------------------------------------------------------------------- smallest omega
ASTRONAUT_POSE = (228.0, 245.0, 231.0, 0.0)  # hand-measured on skimage.data.astronaut (tests too)


def min_size_rows(heights=(8, 10, 12, 16, 20, 24, 32, 48, 64), frames: int = 40) -> list[dict]:
    """Where the CCD stops working: the astronaut photo scaled so the omega is h px tall, pasted
    on a 320×240 frame of its own border colours and moved 1.5 px/frame right and 0.5 down; the
    tracker (detector off) starts on the true pose. Per h: mean and max head error in units of h,
    and the share of frames whose head point stays inside the true head ellipse's box."""
    from skimage.data import astronaut

    from services.person_tracker.supervisor import Supervisor, SupervisorSettings, head_point

    photo = np.ascontiguousarray(astronaut())
    rows = []
    for h in heights:
        s = h / ASTRONAUT_POSE[2]
        small = cv2.resize(photo, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        pose0 = np.array([ASTRONAUT_POSE[0] * s, ASTRONAUT_POSE[1] * s, h, 0.0])
        off = np.array([160.0 - pose0[0], 150.0 - pose0[1]])
        sup = Supervisor(SupervisorSettings(detector="none", min_h_px=1.0))
        errs, on = [], []
        for k in range(frames):
            m = np.float32([[1, 0, off[0] + 1.5 * k], [0, 1, off[1] + 0.5 * k]])
            frame = cv2.warpAffine(small, m, (320, 240), borderMode=cv2.BORDER_REPLICATE)
            truth = pose0 + np.array([off[0] + 1.5 * k, off[1] + 0.5 * k, 0, 0])
            if k == 0:
                sup.init_pose(frame, truth, 0.0, "truth")
                continue
            out = sup.step(frame, k / 25.0)
            hx, hy = head_point(truth)
            e = np.hypot(out.head[0] - hx, out.head[1] - hy) / h
            errs.append(e)
            on.append(e < 0.3)
        rows.append({"h_px": h, "head_err_mean_h": round(float(np.mean(errs)), 3),
                     "head_err_max_h": round(float(np.max(errs)), 3), "on_pct": round(100 * float(np.mean(on)), 1)})
    return rows


def sequences_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("STUDIO_REAL_SEQUENCES")
    return Path(env) if env else REPO / "data" / "real"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench real", description=__doc__.split("\n")[0])
    ap.add_argument("--sequences", default=None,
                    help="folder of NAME/img/*.jpg + NAME/groundtruth_rect.txt (default $STUDIO_REAL_SEQUENCES, "
                    "else data/real)")
    ap.add_argument("--manifest", default=str(MANIFEST))
    ap.add_argument("--subset", default="reporting", choices=("tuning", "reporting", "all"))
    ap.add_argument("--only", nargs="+", default=None, help="these sequences of the manifest only")
    ap.add_argument("--methods", nargs="+", default=None, help=f"default: {' '.join(DEFAULT_METHODS)}")
    ap.add_argument("--quick", action="store_true", help=f"first {QUICK_FRAMES} frames of each sequence")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--detection", action="store_true",
                    help="measure the detectors (Viola–Jones frontal, profile; HOG people) instead of the trackers")
    ap.add_argument("--detection-step", type=int, default=2, help="--detection: every N-th frame")
    ap.add_argument("--min-size", action="store_true",
                    help="measure the omega height below which the CCD stops working (astronaut photo, scaled)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker_main(args.worker)
    if args.min_size:
        rows = min_size_rows()
        Path(args.out).mkdir(parents=True, exist_ok=True)
        doc = {"bench": "real-min-size", "version": 1, "machine": machine_info(),
               "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
               "options": {"image": "skimage.data.astronaut, scaled"}, "rows": rows}
        (Path(args.out) / "real_min_size.json").write_text(json.dumps(doc, indent=1))
        print(json.dumps(rows, indent=1))
        return 0

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    methods = args.methods or [m for m in DEFAULT_METHODS if m in METHODS]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        log(f"unknown method(s) {unknown}; registered: {sorted(METHODS)}")
        return 2
    try:
        manifest = load_manifest(Path(args.manifest))
    except (OSError, ValueError) as exc:
        log(f"manifest: {exc}")
        return 2
    root = sequences_dir(args.sequences)
    limit = QUICK_FRAMES if args.quick and args.frames is None else args.frames
    cv2.setNumThreads(1)
    cpu = pin_one_cpu()
    other = other_cpu(cpu)
    contrib_wanted = [m for m in methods if METHODS[m].venv == "contrib"]
    contrib_py = None
    if contrib_wanted:
        from bench.tracker2d import ensure_contrib_venv

        contrib_py = ensure_contrib_venv(log)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    for name, entry in manifest.items():
        if args.only and name not in args.only:
            continue
        if not args.only and args.subset != "all" and entry["subset"] != args.subset:
            continue
        try:
            seq = load_sequence(root, name, entry)
        except (OSError, ValueError) as exc:
            log(f"{name}: skipped ({exc}); get it from {entry['source']}")
            continue
        if limit:
            seq = Sequence(seq.name, seq.box, seq.upscale, seq.framing, seq.subset, seq.fps,
                           seq.frames[:limit], seq.truth[:limit])
        if args.detection:
            rows += detection_rows(seq, entry, max(1, args.detection_step))
            log(f"{name}: " + "; ".join(f"{r['detector']} " + ", ".join(
                f"{k[5:]} {v}%" for k, v in r.items() if k.startswith("rate_")) for r in rows if r["sequence"] == name))
            continue
        if not np.all(np.isfinite(seq.truth[0])):
            log(f"{name}: no box on the first frame; skipped")
            continue
        first = read_frame(seq.frames[0], seq.upscale)
        spec = Spec(name, seq.box, seq.fps, first.shape[1], first.shape[0])
        frames = [str(f) for f in seq.frames]
        box0 = [float(v) for v in seq.truth[0]]
        side = None
        if contrib_wanted and contrib_py is not None:
            job = Path(tempfile.mkstemp(prefix="real_job_", suffix=".json")[1])
            job.write_text(json.dumps({"methods": contrib_wanted, "frames": frames, "upscale": seq.upscale,
                                       "box0": box0, "cpu": other, "spec": spec.__dict__}))
            import subprocess

            env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
            side = (job, subprocess.Popen([str(contrib_py), str(Path(__file__).resolve()), "--worker", str(job)],
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env))
        results: dict[str, dict] = {}
        for m in methods:
            if METHODS[m].venv == "main":
                results[m] = run_method(METHODS[m], spec, frames, seq.upscale, box0)
        if side is not None:
            job, proc = side
            so, se = proc.communicate()
            job.unlink(missing_ok=True)
            if proc.returncode == 0:
                results.update(json.loads(so))
            else:
                log(f"{name}: contrib worker failed: {se[-1500:]}")
        results = {m: results[m] for m in methods if m in results}
        for m, res in results.items():
            rows.append({"sequence": name, "framing": seq.framing, "subset": seq.subset, "box": seq.box,
                         "upscale": seq.upscale, "size": [spec.width, spec.height], "method": m,
                         **metrics(res, seq)})
        strip(seq, results, "ccd_kalman", out / f"real_{name}.png")
        log(f"{name}: " + ", ".join(f"{r['method']} {r['stays_on_pct']:.1f}%" for r in rows if r["sequence"] == name))
    if not rows:
        log(f"no sequence could be benchmarked (looked in {root})")
        return 1
    if args.detection:
        doc = {"bench": "real-detection", "version": 1, "machine": machine_info(),
               "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
               "options": {"subset": args.subset, "only": args.only, "frames": limit, "step": args.detection_step},
               "rows": rows}
        (out / "real_detection.json").write_text(json.dumps(doc, indent=1))
        print(json.dumps(rows, indent=1))
        return 0
    doc = {"bench": "real", "version": 1, "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
           "machine": machine_info(),
           "options": {"subset": args.subset, "only": args.only, "quick": bool(args.quick), "frames": limit,
                       "threads": 1, "pinned_cpu": cpu, "contrib_cpu": other, "methods": methods},
           "rows": rows}
    (out / "real.json").write_text(json.dumps(doc, indent=1))
    text = table(rows)
    (out / "real.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
