"""``studio bench tracker2d``: the per-camera person tracker against OpenCV's trackers.

Every method runs on the same recorded scenarios (``studio record``: PNG frames + truth.jsonl),
on every robot TV camera, initialized from the same truth on the first frame where that camera
sees the presenter (visible fraction ≥ 0.8; usually frame 0), with one thread
everywhere (the process is pinned to one CPU; cv2.setNumThreads(1); OMP/OPENBLAS/numba threads 1).

Methods (the benches' method names, docs/metrics.md):
  ccd_kalman       ours: CCD on the omega contour + Kalman filter (services/person_tracker)
  opencv_mil       cv2.TrackerMIL
  opencv_camshift  cv2.CamShift on the hue back-projection of the first-frame box
  opencv_kcf       cv2.TrackerKCF   (opencv-contrib, run in a separate venv the bench creates)
  opencv_csrt      cv2.TrackerCSRT  (opencv-contrib, likewise)
  voting           weighted consensus voting of the cues (services/person_tracker/cues, fusion.py)
  fuzzy            fuzzy max–min fusion of the same cues
  ccd+voting       the contour tracker seeded and gated by the voting
  cue_<name>       one cue alone (colour, correlation, motion, edges, disparity)

The cue methods get the robots' reported camera rotation with the intrinsics (``--cue-inputs``,
default zoom+rotation: the motion cue needs it to difference a turning camera's frames; in the
service that is ``ego_motion: true``); in ccd+voting the contour fit itself still gets the zoom
only, as ccd_kalman. The disparity cue reads the overhead tracker's estimate: the bench runs the
overhead tracker (services/overhead_tracker, learnt at the first frame's true position, as
``bench overhead`` does) on the recording's overhead pair and projects its estimate with each
robot's reported camera pose and zoom; without an overhead pair in the recording the cue is off.

Known camera inputs (``--inputs``): our tracker gets what the live service gets with every frame —
its intrinsics, so a zoom is a known input (default) — and, with ``zoom+rotation``, the robot's
reported camera rotation (RobotState.camera_pose) as well. The box trackers take no such input.
On these recordings the scripted camera operators pan slowly (≤ 0.5° per frame); the rotation
input gains 0.05 px on the walks and costs partial_occlusion (where cam2's track drifts on a
shirt-blue poster, the compensated prediction drifts faster), so it is not the default here.

Box trackers report boxes; a box maps to a pose (x, y, h, θ=0) by keeping the neck point's
relative position in the box and h ∝ box height, both calibrated on the method's own first-frame
output against the first-frame truth (the fairest mapping a user of that tracker could make).

Metrics per (method, scenario), pooled over the cameras, over frames where the presenter is
visible (truth visible fraction ≥ 0.8): centre error (mean, median, p95, px), scale error
(mean |h/h_true − 1|, %), angle error (mean, deg), failure rate (centre error > 0.5·h_true), and
single-core fps (1 / median per-frame processing time, image decoding excluded).

Recordings of the README's figures (``studio record``, renderer egl): turn_and_sit whole (32 s,
800 frames — the turns, then the sit from 12.5 s, seated gestures, standing up and the walk-off:
the scale changes the scenario exists for); the other five their first 12 s (300 frames), which
hold each one's defining event (the walks, the zoom, the flat, the crossing). A 12-s cut of
turn_and_sit holds only the turns, during which the true h stays within 0.4 px: a box tracker of
constant size scores 0.09 % there, ours 1.12 % (its CCD carries a ~1 % bias on the busy set).

Output: a table on stdout (also bench/results/tracker2d.md), JSON bench/results/tracker2d.json,
one error-over-time plot per scenario, bench/results/tracker2d_<scenario>.png.

This file doubles as the OpenCV worker the contrib venv runs (``--worker JOB.json``): at module
level it imports only the standard library, numpy and cv2. The worker (KCF, CSRT) runs beside
the main process (ours, MIL, CamShift), each pinned to its own CPU and single-threaded.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
RESULTS = Path(os.environ.get("STUDIO_BENCH_RESULTS") or HERE / "results")  # see bench/common.py
CONTRIB_VENV = HERE / ".venv-contrib"
SCENARIOS = ("greenwall_walk", "cluttered_walk", "turn_and_sit", "zoom_sweep", "partial_occlusion",
             "distractor_crossing")
CUE_METHODS = ("voting", "fuzzy", "ccd+voting", "cue_colour", "cue_correlation", "cue_motion", "cue_edges",
               "cue_disparity")
METHODS = ("ccd_kalman", "opencv_mil", "opencv_camshift", "opencv_kcf", "opencv_csrt") + CUE_METHODS
OVERHEAD_PAIR = ("overhead_left", "overhead_right")
CONTRIB_METHODS = ("opencv_kcf", "opencv_csrt")
VISIBLE = 0.8
QUICK_FRAMES = 120
# --quick on a checkout without recordings records these itself (robot TV cameras only, the
# quick span): three scenarios that hold a plain walk, an occlusion and a distractor
QUICK_SCENARIOS = ("greenwall_walk", "partial_occlusion", "distractor_crossing")
QUICK_RECORD_FRAMES = 60

# box around the head and shoulders in units of h, relative to the neck point
BOX_HALF_WIDTH = 0.75
BOX_TOP = 1.05
BOX_BOTTOM = 0.45


# --------------------------------------------------------------------------- geometry
def truth_box(pose) -> tuple[int, int, int, int]:
    x, y, h = float(pose[0]), float(pose[1]), float(pose[2])
    x0, y0 = x - BOX_HALF_WIDTH * h, y - BOX_TOP * h
    return (int(round(x0)), int(round(y0)), int(round(2 * BOX_HALF_WIDTH * h)), int(round((BOX_TOP + BOX_BOTTOM) * h)))


def clip_box(box, width: int, height: int) -> tuple[int, int, int, int]:
    x, y, w, h = (int(round(float(v))) for v in box)  # OpenCV's trackers take integer boxes
    x0, y0 = max(0, x), max(0, y)
    x1, y1 = min(width, x + w), min(height, y + h)
    return (x0, y0, max(1, x1 - x0), max(1, y1 - y0))


class BoxToPose:
    """Pose of a box: the first-frame truth's place in the method's first-frame box, scaled."""

    def __init__(self, box, truth) -> None:
        bx, by, bw, bh = (float(v) for v in box)
        self.rx = (float(truth[0]) - bx) / bw
        self.ry = (float(truth[1]) - by) / bh
        self.rh = float(truth[2]) / bh

    def __call__(self, box) -> list[float]:
        bx, by, bw, bh = (float(v) for v in box)
        return [bx + self.rx * bw, by + self.ry * bh, self.rh * bh, 0.0]


# --------------------------------------------------------------------------- OpenCV worker
def _make_cv_tracker(method: str):
    if method == "opencv_mil":
        return cv2.TrackerMIL_create()
    if method == "opencv_kcf":
        return cv2.TrackerKCF_create()
    if method == "opencv_csrt":
        return cv2.TrackerCSRT_create()
    raise ValueError(f"not an OpenCV box tracker: {method}")


def _bgr(frame) -> np.ndarray:
    return cv2.imread(frame, cv2.IMREAD_COLOR) if isinstance(frame, str) else frame


def run_opencv(method: str, frames: list, init_pose) -> dict:
    """Run one OpenCV method over frames (BGR arrays or PNG paths); poses and per-frame seconds."""
    cv2.setNumThreads(1)
    first = _bgr(frames[0])
    H, W = first.shape[:2]
    box0 = clip_box(truth_box(init_pose), W, H)
    poses: list[list[float] | None] = []
    times: list[float] = []
    if method == "opencv_camshift":
        hsv = cv2.cvtColor(first, cv2.COLOR_BGR2HSV)
        x, y, w, h = box0
        roi = hsv[y:y + h, x:x + w]
        mask = cv2.inRange(roi, np.array((0, 60, 32)), np.array((180, 255, 255)))
        hist = cv2.calcHist([roi], [0], mask, [32], [0, 180])
        cv2.normalize(hist, hist, 0, 255, cv2.NORM_MINMAX)
        crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 10, 1)
        window = box0
        _, window = cv2.CamShift(cv2.calcBackProject([hsv], [0], hist, [0, 180], 1), window, crit)
        to_pose = BoxToPose(window, init_pose)
        poses.append(to_pose(window))
        for frame in frames[1:]:
            img = _bgr(frame)
            t0 = time.perf_counter()
            prob = cv2.calcBackProject([cv2.cvtColor(img, cv2.COLOR_BGR2HSV)], [0], hist, [0, 180], 1)
            if window[2] <= 0 or window[3] <= 0:
                window = box0
            _, window = cv2.CamShift(prob, window, crit)
            times.append(time.perf_counter() - t0)
            poses.append(to_pose(window) if window[2] > 0 and window[3] > 0 else None)
        return {"poses": poses, "times": times}
    tracker = _make_cv_tracker(method)
    tracker.init(first, box0)
    to_pose = BoxToPose(box0, init_pose)
    poses.append(to_pose(box0))
    for frame in frames[1:]:
        img = _bgr(frame)
        t0 = time.perf_counter()
        ok, box = tracker.update(img)
        times.append(time.perf_counter() - t0)
        poses.append(to_pose(box) if ok and box[2] > 0 and box[3] > 0 else None)
    return {"poses": poses, "times": times}


def worker_main(job_file: str) -> int:
    """Entry of the contrib venv: run the job's methods, print JSON results."""
    job = json.loads(Path(job_file).read_text())
    pin_one_cpu(job.get("cpu"))
    out = {m: run_opencv(m, job["frames"], job["init_pose"]) for m in job["methods"]}
    sys.stdout.write(json.dumps(out))
    return 0


def pin_one_cpu(cpu: int | None = None) -> int | None:
    """Pin this process to one CPU (``cpu``, else the first allowed) so 'single core' is literal."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
        pick = cpu if cpu in cpus else cpus[0]
        os.sched_setaffinity(0, {pick})
        return pick
    except (AttributeError, OSError):
        return None


def other_cpu(mine: int | None) -> int | None:
    """A second CPU for the contrib worker, so both run single-threaded side by side."""
    try:
        cpus = sorted(os.sched_getaffinity(0) | set(range(os.cpu_count() or 1)))
    except AttributeError:
        return None
    rest = [c for c in cpus if c != mine]
    return rest[0] if rest else mine


# --------------------------------------------------------------------------- contrib venv
def ensure_contrib_venv(log) -> Path | None:
    """The separate venv with opencv-contrib-python-headless (it conflicts with the main venv's
    opencv-python-headless); created on first use. None (with a message) if it cannot be made."""
    py = CONTRIB_VENV / "bin" / "python"
    probe = [str(py), "-c", "import cv2; cv2.TrackerKCF_create(); cv2.TrackerCSRT_create()"]
    if py.exists() and subprocess.run(probe, capture_output=True).returncode == 0:
        return py
    log(f"creating {CONTRIB_VENV} with opencv-contrib-python-headless (once) …")
    try:
        subprocess.run([sys.executable, "-m", "venv", str(CONTRIB_VENV)], check=True, capture_output=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "opencv-contrib-python-headless", "numpy"],
                       check=True, capture_output=True, timeout=900)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        log(f"could not create the contrib venv ({exc}); KCF and CSRT are skipped")
        return None
    return py if subprocess.run(probe, capture_output=True).returncode == 0 else None


class ContribRun:
    """KCF and CSRT in the contrib venv, running beside the main process on another CPU."""

    def __init__(self, py: Path, methods: list[str], frames: list[str], init_pose, tmp: Path, cpu) -> None:
        self.job = tmp / f"job_{os.getpid()}.json"
        self.job.write_text(json.dumps({"methods": methods, "frames": frames, "cpu": cpu,
                                        "init_pose": list(map(float, init_pose))}))
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        self.proc = subprocess.Popen([str(py), str(Path(__file__).resolve()), "--worker", str(self.job)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)

    def result(self) -> dict:
        out, err = self.proc.communicate()
        self.job.unlink(missing_ok=True)
        if self.proc.returncode != 0:
            raise RuntimeError(f"contrib worker failed: {err[-2000:]}")
        return json.loads(out)


# --------------------------------------------------------------------------- ours
def camera_views(rows: list[dict], camera: str, inputs: str) -> list | None:
    """Per frame, what the live service knows of its camera: the Frame's intrinsics (zoom) and,
    with ``inputs`` = zoom+rotation, the robot's reported camera_optical pose (RobotState)."""
    if inputs == "none":
        return None
    from services.person_tracker.kalman import CameraView, quat_matrix

    views = []
    for row in rows:
        c = row["cameras"][camera]
        rot = None
        if inputs == "zoom+rotation" and c.get("robot") in row.get("robots", {}):
            rot = quat_matrix(row["robots"][c["robot"]]["camera_pose"][3:])
        views.append(CameraView(c["fx"], c["fy"], c["cx"], c["cy"], rot))
    return views


def run_ccd(frames: list, init_pose, times_s: list[float], settings=None, views: list | None = None) -> dict:
    """Our tracker over the frames (fed RGB, as the simulator publishes them); poses and seconds.
    ``views``: per frame the camera's known intrinsics / rotation (None: not used)."""
    from services.person_tracker.tracker import PersonTracker

    trk = PersonTracker(settings)
    poses: list[list[float] | None] = []
    times: list[float] = []
    view = (lambda k: views[k]) if views is not None else (lambda k: None)
    first = np.ascontiguousarray(_bgr(frames[0])[:, :, ::-1])
    trk.init(np.asarray(init_pose, float), times_s[0], view=view(0))
    trk.step(first, times_s[0] + 1e-6, view(0))  # compile and learn the appearance on the first frame …
    trk.init(np.asarray(init_pose, float), times_s[0], view=view(0))  # … then start from the same truth
    poses.append([float(v) for v in init_pose])
    for k, frame in enumerate(frames[1:], start=1):
        img = np.ascontiguousarray(_bgr(frame)[:, :, ::-1])
        t0 = time.perf_counter()
        est = trk.step(img, times_s[k], view(k))
        times.append(time.perf_counter() - t0)
        poses.append([float(v) for v in est.pose])
    return {"poses": poses, "times": times}


def run_cue_method(method: str, frames: list, init_pose, times_s: list[float], views: list | None = None,
                   contexts: list | None = None) -> dict:
    """A cue method (services/person_tracker/cues/methods.py) over the frames, started as
    run_ccd starts ours: one step on the first frame, then initialized again at the same truth."""
    from services.person_tracker.cues.methods import make_tracker

    trk = make_tracker(method)
    poses: list[list[float] | None] = []
    times: list[float] = []
    view = (lambda k: views[k]) if views is not None else (lambda k: None)
    ctx = (lambda k: contexts[k]) if contexts is not None else (lambda k: None)
    first = np.ascontiguousarray(_bgr(frames[0])[:, :, ::-1])
    trk.init(np.asarray(init_pose, float), times_s[0], view=view(0))
    trk.step(first, times_s[0] + 1e-6, view(0), ctx(0))
    trk.init(np.asarray(init_pose, float), times_s[0], view=view(0))
    poses.append([float(v) for v in init_pose])
    for k, frame in enumerate(frames[1:], start=1):
        img = np.ascontiguousarray(_bgr(frame)[:, :, ::-1])
        t0 = time.perf_counter()
        est = trk.step(img, times_s[k], view(k), ctx(k))
        times.append(time.perf_counter() - t0)
        poses.append([float(v) for v in est.pose] if est.status != "initializing" else None)
    return {"poses": poses, "times": times}


def overhead_track(folder: Path, truth: list[dict], log) -> list[dict] | None:
    """The overhead tracker's estimate per frame of the recording (None: no overhead pair)."""
    if not all((folder / c / "000000.png").is_file() for c in OVERHEAD_PAIR):
        return None
    from middleware.config import load_studio
    from services.overhead_tracker.camera_model import cameras_from_rig
    from services.overhead_tracker.tracker import OverheadParams, OverheadTracker

    def pair(k: int) -> list[np.ndarray]:
        return [cv2.cvtColor(cv2.imread(str(folder / c / f"{k:06d}.png")), cv2.COLOR_BGR2RGB) for c in OVERHEAD_PAIR]

    studio = load_studio(None)
    by_id = {c.id: c for c in cameras_from_rig(studio.overhead)}
    tr = OverheadTracker([by_id[c] for c in OVERHEAD_PAIR], OverheadParams(box_m=tuple(studio.overhead.box_m)),
                         np.random.default_rng(0))
    p0 = truth[0]["presenter"]
    tr.learn_reference(pair(0), (p0["x"], p0["y"], p0["z"]))
    out = [{"x": p0["x"], "y": p0["y"], "z": p0["z"], "spread": 0.05, "status": "tracking"}]
    for k in range(1, len(truth)):
        r = tr.step(pair(k), truth[k]["sim_time"])
        out.append({"x": r.x, "y": r.y, "z": r.z, "spread": float(np.hypot(r.spread[0], r.spread[1])),
                    "status": r.status})
    log(f"overhead tracker over {len(truth)} frames for the disparity cue")
    return out


def overhead_contexts(track: list[dict] | None, rows: list[dict], camera: str, start: int) -> list | None:
    """Per frame of ``camera`` from ``start``, the disparity cue's context: the overhead estimate
    and the robot's reported camera pose and zoom."""
    if track is None:
        return None
    from services.person_tracker.cues import OverheadView

    out = []
    for row, ov in zip(rows, track[start:]):
        robot = row["cameras"][camera].get("robot")
        rs = row.get("robots", {}).get(robot)
        if rs is None:
            out.append(None)
            continue
        out.append({"overhead": OverheadView(position=(ov["x"], ov["y"], ov["z"]), spread_m=ov["spread"], age_s=0.0,
                                             status=ov["status"], world_T_optical=OverheadView.camera_matrix(rs["camera_pose"]),
                                             hfov_deg=float(rs["zoom_hfov_deg"]))})
    return out


# --------------------------------------------------------------------------- data and metrics
def load_truth(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "truth.jsonl").read_text().splitlines() if line.strip()]


def camera_ids(rows: list[dict], wanted: list[str] | None) -> list[str]:
    cams = [c for c, v in rows[0]["cameras"].items() if "robot" in v]  # robot TV cameras only
    return [c for c in cams if wanted is None or c in wanted]


def errors(poses, truth_rows, camera) -> np.ndarray:
    """Per frame: centre error px, scale error %, angle error deg, h_true, visible fraction (NaN if no pose)."""
    out = []
    for pose, row in zip(poses, truth_rows):
        tr = row["cameras"][camera]
        if pose is None:
            out.append([np.nan, np.nan, np.nan, tr["h"], tr["visible_fraction"]])
            continue
        ce = float(np.hypot(pose[0] - tr["x"], pose[1] - tr["y"]))
        se = abs(pose[2] / tr["h"] - 1.0) * 100.0 if tr["h"] > 0 else np.nan
        da = (pose[3] - tr["theta"] + np.pi) % (2 * np.pi) - np.pi
        out.append([ce, se, abs(np.degrees(da)), tr["h"], tr["visible_fraction"]])
    return np.array(out, float)


def _finite(v) -> float | None:
    """A JSON number, or None where a statistic is undefined (more than half the frames lost)."""
    v = float(v)
    return v if np.isfinite(v) else None


def summarize(err: np.ndarray, times: list[float]) -> dict:
    vis = err[:, 4] >= VISIBLE
    e = err[vis]
    lost = np.isnan(e[:, 0])
    ce = np.where(lost, np.inf, e[:, 0])  # a tracker that gave no box failed on that frame
    finite = ~lost
    row = {
        "frames": int(vis.sum()),
        "center_err_mean_px": float(np.mean(e[finite, 0])) if finite.any() else None,
        "center_err_median_px": _finite(np.median(ce)) if len(ce) else None,
        "center_err_p95_px": _finite(np.percentile(ce, 95)) if len(ce) else None,
        "scale_err_mean_pct": float(np.mean(e[finite, 1])) if finite.any() else None,
        "angle_err_mean_deg": float(np.mean(e[finite, 2])) if finite.any() else None,
        "failure_rate": float(np.mean(ce > 0.5 * e[:, 3])) if len(ce) else None,
        "fps_single_core": float(1.0 / np.median(times)) if times else None,
    }
    return row


# --------------------------------------------------------------------------- scenario recordings
def recordings_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("STUDIO_RECORDINGS")
    return Path(env) if env else REPO / "data" / "recordings"


def ensure_recording(root: Path, scenario: str, frames: int | None, record: bool, log,
                     cameras: list[str] | None = None) -> Path | None:
    folder = root / scenario
    if (folder / "truth.jsonl").is_file():
        n = len(load_truth(folder))
        if frames is None or n >= frames:
            return folder
    if not record:
        log(f"{scenario}: no recording in {folder} (run `studio record {scenario} --out {folder}` or pass --record)")
        return None
    from robot_sim.cli import record as record_scenario

    log(f"{scenario}: recording {frames or 'all'} frames of {', '.join(cameras) if cameras else 'every camera'} "
        f"into {folder} …")
    record_scenario(scenario, folder, frames, cameras, None, "auto", None, progress=True)
    return folder


def robot_cameras() -> list[str]:
    from middleware.config import load_studio

    return [r.camera.id for r in load_studio().robots]


# --------------------------------------------------------------------------- report
def table(rows: list[dict]) -> str:
    cols = [("method", "{}"), ("scenario", "{}"), ("frames", "{}"), ("center_err_mean_px", "{:.2f}"),
            ("center_err_median_px", "{:.2f}"), ("center_err_p95_px", "{:.1f}"), ("scale_err_mean_pct", "{:.2f}"),
            ("angle_err_mean_deg", "{:.2f}"), ("failure_rate", "{:.3f}"), ("fps_single_core", "{:.0f}")]
    head = "| " + " | ".join(c for c, _ in cols) + " |"
    sep = "|" + "|".join("---" for _ in cols) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for c, f in cols:
            v = r.get(c)
            cells.append("–" if v is None else (f.format(v) if not isinstance(v, str) else v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(scenario: str, series: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cams = sorted({cam for (_m, cam) in series})
    fig, axes = plt.subplots(len(cams), 2, figsize=(12, 3.2 * len(cams)), squeeze=False)
    for i, cam in enumerate(cams):
        for (method, c), err in sorted(series.items()):
            if c != cam:
                continue
            axes[i, 0].plot(err[:, 0], label=method, lw=1)
            axes[i, 1].plot(err[:, 1], label=method, lw=1)
        axes[i, 0].set_ylabel(f"{cam}: centre error (px)")
        axes[i, 1].set_ylabel(f"{cam}: scale error (%)")
        for ax in axes[i]:
            ax.set_yscale("symlog", linthresh=10)
            ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("frame")
    axes[-1, 1].set_xlabel("frame")
    axes[0, 1].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"tracker2d — {scenario}")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def machine_info() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "renderer": ""}


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench tracker2d", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"first {QUICK_FRAMES} frames of each scenario")
    ap.add_argument("--frames", type=int, default=None, help="frames per scenario (default: all recorded)")
    ap.add_argument("--scenarios", nargs="+", default=None,
                    help=f"default: all; with --quick {', '.join(QUICK_SCENARIOS)}")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    ap.add_argument("--cameras", nargs="+", default=None, help="robot cameras (default: all in the recording)")
    ap.add_argument("--recordings", default=None, help="folder of <scenario>/ recordings "
                    "(default $STUDIO_RECORDINGS, else data/recordings)")
    ap.add_argument("--record", action="store_true", help="record missing scenarios with the simulator")
    ap.add_argument("--inputs", default="zoom", choices=("none", "zoom", "zoom+rotation"),
                    help="known camera inputs our tracker uses: none, the frames' intrinsics (zoom, "
                    "default), or also the robots' reported camera rotation")
    ap.add_argument("--cue-inputs", default="zoom+rotation", choices=("none", "zoom", "zoom+rotation"),
                    help="known camera inputs of the cue methods (default: zoom and the robots' reported rotation)")
    ap.add_argument("--out", default=str(RESULTS))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker_main(args.worker)

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    cv2.setNumThreads(1)
    cpu = pin_one_cpu()
    worker_cpu = other_cpu(cpu)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frames_limit = QUICK_FRAMES if args.quick and args.frames is None else args.frames
    scenarios = args.scenarios or list(QUICK_SCENARIOS if args.quick else SCENARIOS)
    root = recordings_dir(args.recordings)
    # --quick records what it lacks by itself, short and of the robot cameras only (≤ 2 minutes)
    record = args.record or args.quick
    record_frames = frames_limit if not args.quick or args.frames else QUICK_RECORD_FRAMES
    record_cams = robot_cameras() if args.quick and not args.record else None
    contrib = None
    if args.quick and not (CONTRIB_VENV / "bin" / "python").exists() and any(m in CONTRIB_METHODS for m in args.methods):
        log(f"--quick: {', '.join(CONTRIB_METHODS)} need {CONTRIB_VENV} (built by a full run, minutes of "
            "downloading); skipped here")
        args.methods = [m for m in args.methods if m not in CONTRIB_METHODS]
    if any(m in CONTRIB_METHODS for m in args.methods):
        contrib = ensure_contrib_venv(log)
    rows: list[dict] = []
    renderers = set()
    for scenario in scenarios:
        folder = ensure_recording(root, scenario, min(frames_limit or 10**9, record_frames or 10**9)
                                  if args.quick else frames_limit, record, log, record_cams)
        if folder is None:
            continue
        truth = load_truth(folder)[:frames_limit] if frames_limit else load_truth(folder)
        renderers.add(truth[0].get("renderer", ""))
        times_s = [float(r["sim_time"]) for r in truth]
        pooled: dict[str, list[np.ndarray]] = {m: [] for m in args.methods}
        pooled_t: dict[str, list[float]] = {m: [] for m in args.methods}
        series: dict[tuple[str, str], np.ndarray] = {}
        uses_overhead = any(m in ("voting", "fuzzy", "ccd+voting", "cue_disparity") for m in args.methods)
        ov_track = overhead_track(folder, truth, log) if uses_overhead else None
        for cam in camera_ids(truth, args.cameras):
            # every method starts on the first frame where this camera sees the presenter
            start = next((k for k, r in enumerate(truth) if r["cameras"][cam]["visible_fraction"] >= VISIBLE), None)
            if start is None:
                log(f"{scenario}/{cam}: the presenter is never visible; skipped")
                continue
            rows_c = truth[start:]
            files = [str(folder / cam / f"{k:06d}.png") for k in range(start, len(truth))]
            t0 = rows_c[0]["cameras"][cam]
            init = [t0["x"], t0["y"], t0["h"], t0["theta"]]
            results: dict[str, dict] = {}
            wanted = [m for m in args.methods if m in CONTRIB_METHODS]
            side = ContribRun(contrib, wanted, files, init, out, worker_cpu) if wanted and contrib else None
            images = [cv2.imread(f, cv2.IMREAD_COLOR) for f in files]  # decoded once, outside the timing
            for m in args.methods:
                if m == "ccd_kalman":
                    results[m] = run_ccd(images, init, times_s[start:],
                                         views=camera_views(rows_c, cam, args.inputs))
                elif m in CUE_METHODS:
                    results[m] = run_cue_method(m, images, init, times_s[start:],
                                                views=camera_views(rows_c, cam, args.cue_inputs),
                                                contexts=overhead_contexts(ov_track, rows_c, cam, start))
                elif m not in CONTRIB_METHODS:
                    results[m] = run_opencv(m, images, init)
            del images
            if side is not None:
                results.update(side.result())
            for m, res in results.items():
                err = errors(res["poses"], rows_c, cam)
                pooled[m].append(err)
                pooled_t[m].extend(res["times"])
                series[(m, cam)] = err
            log(f"{scenario}/{cam}: " + ", ".join(
                f"{m} {np.nanmean(series[(m, cam)][:, 0]):.1f}px" for m in results))
        for m in args.methods:
            if not pooled[m]:
                continue
            row = {"method": m, "scenario": scenario, **summarize(np.concatenate(pooled[m]), pooled_t[m])}
            rows.append(row)
        plot(scenario, series, out / f"tracker2d_{scenario}.png")
    if not rows:
        log("no scenario could be benchmarked")
        return 1
    machine = machine_info()
    machine["renderer"] = "|".join(sorted(r for r in renderers if r))
    doc = {
        "bench": "tracker2d", "version": 1,
        "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine,
        "options": {"quick": bool(args.quick), "threads": 1, "frames": frames_limit, "pinned_cpu": cpu,
                    "contrib_cpu": worker_cpu,
                    "cameras": args.cameras or "all robot cameras", "visible_min": VISIBLE,
                    "ccd_camera_inputs": args.inputs, "cue_camera_inputs": args.cue_inputs},
        "rows": rows,
    }
    (out / "tracker2d.json").write_text(json.dumps(doc, indent=1))
    text = table(rows)
    (out / "tracker2d.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
