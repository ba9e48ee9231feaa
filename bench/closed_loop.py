"""``studio bench closed-loop``: the whole loop of paper Sec. III (Fig. 2) in the simulator.

The sim in lockstep with both robots (RX-160L ``rx160l``/cam1, RX-90 ``rx90``/cam2), the real
person trackers (one per TV camera), the overhead tracker, the handover service, both robot
controllers and the run-down service, all as processes of ``studio up`` (bench/harness.py), on
``greenwall_walk`` and ``cluttered_walk``. The run-down written for the bench has one scene on
air from the start whose ROI lies on the left third of both images (the sample show's
``left_third``: x 0.24–0.42 around the 1/3 line, y 0.32–0.48, presenter height 0.22 of the image).
The scenario's scripted camera operators only place the cameras at frame 0 (on the presenter,
centred); the controllers' first RobotCommand takes over. The overhead tracker learns its
reference at the presenter's start mark of the scenario (the operator's "learn at this floor
mark"); nothing reads the truth except this scoring.

The lockstep is latency-true by default (``--latency measured``, docs/lockstep.md): each track
takes effect in its controller's cycles only at its frame's sim time plus its measured compute
and bus time; ``--latency zero`` is the old rule (processing costs no sim time), ``--latency
SECONDS`` a fixed latency. Each row names its rule (``latency_true``, ``latency_mode``,
``latency_fixed_ms``) and the camera's tracks' latency from their frame's publication stamp to
their arrival at the bench's observer (``track_latency_p50_ms``/``_p95_ms`` over
``track_latency_samples``).

Rows per scenario × robot (metric names in bench/schema.py, closed_loop), all from the simulator's truth:

- evaluated frames: truth visible fraction ≥ 0.8 and sim time ≥ t_track + transition_s, where
  t_track is the camera's first ``Track2D`` with status tracking (before that no controller can
  act: start-up is the handover bench's business) and transition_s the scene's transition time
  (its settle allowance, docs/metrics.md "ROI hold");
- ``roi_hold_pct``: evaluated frames whose true reference point (neck, x/W, y/H) is inside the ROI;
- ``framing_err_mean_norm``: mean distance of that point to the ROI rectangle (0 inside), in
  image-width units (the vertical part scaled by H/W);
- ``height_within_10pct_pct``: evaluated frames with |h/H − target| ≤ 10 % of the target;
- ``reaction_delay_ms`` (sim time): median over reaction events of (t_move − t_exit). t_exit is
  when the true reference point leaves the ROI (linear interpolation between the two frames around
  the crossing) after ≥ 0.3 s inside; t_move is the first 4 ms robot tick at which some joint of
  that robot moves faster than 0.2 °/s after ≥ 0.1 s of standstill, searched in
  [t_exit − 0.3 s, t_exit + 1.5 s]. An event whose robot was already moving 0.3 s before t_exit is
  no reaction and is skipped. Negative values mean the controller started before the presenter
  left the ROI (the framing law's look-ahead). This is the paper's "delay when the robot reacts to
  fast movements" measured where a deadband controller has to react. Also reported:
  ``reaction_events`` and ``reaction_xcorr_ms`` — the lag (0…800 ms, 4 ms steps, parabolic peak)
  maximizing the cross-correlation of the presenter's bearing rate seen from the camera (truth
  neck point, horizontal) with the camera's pan rate (optical axis yaw from ``RobotState``, 250 Hz),
  both smoothed over 40 ms, over the evaluated span (null when neither moves enough);
- ``max_joint_speed_ratio`` / ``max_joint_accel_ratio``: max over joints and 4 ms ticks of |q̇|/q̇_max
  and |Δq̇/Δt|/q̈_max (RobotState at 250 Hz vs robot_models.kinematics limits, narrowed by the config);
- ``limit_violations``: the sim's robot fault count (RobotState.faults, last − first), every
  position, speed or acceleration setpoint beyond a limit, plus refused commands;
- ``keepout_violations``: frames at which some point along the robot's links
  (services/robot_controller/safety.link_points) is horizontally closer than the keep-out radius
  (controller param, default 1.0 m) to the presenter's TRUE position;
- ``latency_frame_to_command_p50_ms`` / ``_p99_ms``: wall clock, from a separate real-time run of
  greenwall_walk (sim with the two TV cameras, trackers, controllers, run-down; the first 2 s of
  tracking skipped as start-up): per frame k, the first RobotCommand naming k as its source frame
  (``source_frame_seq``), ``command.wall_time`` − the frame's arrival on the bus (an observer
  client subscribed to the camera's frames, like the tracker), i.e. transport + tracking +
  control cycle + command. Extra: ``latency_stamp_to_command_p50_ms``/``_p99_ms`` from the frame's
  own ``wall_time`` stamp, which the simulator takes *before* rendering all cameras of that frame
  (so it adds the simulated camera's render time — seconds-scale on a loaded 2-core machine —
  which a real camera's exposure stamp would not).

``--config deploy/studio-ptz.yaml``: the same loop with that studio's robots (there: the RX-160L
and a PTZ head on cam2 whose controller drives it through the VISCA driver over UDP to the
simulator's VISCA port, on a free port of this run); the scenario's camera-operator scripts are
given to the robots by camera (the PTZ on cam2 gets the RX-90's), everything else identical.
Output then ``bench/results/closed_loop_<name>.json`` (``studio-ptz`` → ``closed_loop_ptz``).

Lens columns (the zoom and focus law), on the same evaluated frames:

- ``height_within_10pct_reachable_pct`` over ``height_reachable_frames``: frames where the zoom the
  target needs, 2·atan(tan(hfov/2)·(h/H)/target) with the frame's hfov from ``RobotState``, lies
  inside the camera's zoom range; ``height_unreachable_frames`` the others (reported apart: no
  law holds h there);
- ``focus_err_within_5pct_pct``: frames whose focus distance (``RobotState.focus_m``) is within 5 %
  of the true camera → presenter distance (``TruthCamera.distance_m``); ``focus_err_mean_pct``;
- ``face_blur_px_p95``: the simulated lens's blur sigma at the presenter's distance
  (robot_sim/render.py's thin-lens model: 0.5·aperture·fx·|1/focus − 1/D|), 95th percentile;
- ``false_losses`` over ``visible_frames``: tracking → not-tracking transitions of the camera's
  tracker at frames with visible fraction ≥ 0.8 (the handover bench's definition).

``--hold-angle``: the scene in hold-angle mode (the paper's Sec. III-F: pan and tilt reframe,
then the camera trucks back to the scene's viewing angle), each camera's viewing angle the
bearing from its robot's base to the presenter's start mark; ``angle_hold_pct``: evaluated frames
whose optical axis's FreeD pan is within ``HOLD_ANGLE_TOL_DEG`` of it, ``angle_err_p95_deg``.
Written to ``bench/results/closed_loop_hold_angle.json``.

``--quick``: fewer frames (≈ 2 minutes in all); default: longer spans of both scenarios.
Output: the table (README-ready), ``bench/results/closed_loop.json``, and
``bench/results/closed_loop_framing.png`` (framing error over sim time per scenario and robot).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench import common
from bench.harness import HarnessError, StudioRun, add_exact_flag, perturb_of

SCENARIOS = ("greenwall_walk", "cluttered_walk")
# fast walks to camera and back (1.0–1.5 m/s): what the zoom has to keep up with; no setting was tuned on them
APPROACH_SCENARIOS = ("approach_diagonal", "approach_straight")
ROBOTS = ("rx160l", "rx90")
LOOP_SERVICES = ["sim", "tracker_cam1", "tracker_cam2", "overhead", "handover",
                 "controller_rx160l", "controller_rx90", "rundown"]
LATENCY_SERVICES = ["sim", "tracker_cam1", "tracker_cam2", "controller_rx160l", "controller_rx90", "rundown"]
LEFT_THIRD = [0.24, 0.32, 0.42, 0.48]  # deploy/rundowns/sample_show.yaml, scene left_third
RIGHT_THIRD = [0.58, 0.32, 0.76, 0.48]  # … scene right_third
TARGET_HEIGHT = 0.22
DEFAULT_FRAMES, QUICK_FRAMES = 225, 75
DEFAULT_RT_S, QUICK_RT_S = 20.0, 6.0
VISIBLE = 0.8
MOVE_RAD_S = math.radians(0.2)
COLUMNS = ["scenario", "robot", "latency_mode", "frames", "evaluated_frames", "roi_hold_pct", "framing_err_mean_norm",
           "reaction_delay_ms", "reaction_events", "reaction_xcorr_ms", "track_latency_p50_ms",
           "height_within_10pct_pct", "max_joint_speed_ratio", "max_joint_accel_ratio", "limit_violations",
           "keepout_violations", "latency_frame_to_command_p50_ms", "latency_frame_to_command_p99_ms"]
LENS_COLUMNS = ["scenario", "robot", "evaluated_frames", "height_reachable_frames", "height_within_10pct_reachable_pct",
                "height_unreachable_frames", "focus_err_within_5pct_pct", "focus_err_mean_pct", "face_blur_px_p95",
                "false_losses", "visible_frames"]


# ------------------------------------------------------------------------------ studio set-up
def camera_scene(roi: list[float], target: float = TARGET_HEIGHT, **kw: Any) -> dict[str, Any]:
    return {"roi": list(roi), "target_height": target, **kw}


def write_rundown(path: Path, scenes: list[dict[str, Any]], rundown_id: str = "bench") -> Path:
    path.write_text(yaml.safe_dump({"id": rundown_id, "name": f"{rundown_id} (written by the bench)",
                                    "scenes": scenes}, sort_keys=False))
    return path


def left_third_rundown(path: Path) -> Path:
    return write_rundown(path, [{"id": "left_third", "name": "presenter on the left third", "transition_s": 1.5,
                                 "cameras": {"cam1": camera_scene(LEFT_THIRD), "cam2": camera_scene(LEFT_THIRD)}}],
                         "bench_closed_loop")


def studio_setup(config: Path, tmp: Path, scenario: str) -> tuple[list[str], list[str], list[str], dict, str]:
    """(robots, loop services, latency services, studio overrides, scenario) for a studio config.

    VISCA heads get a free UDP port of this run; a scenario whose operator scripts name robots the
    config lacks is rewritten with those scripts keyed by the camera they served in studio.yaml.
    """
    from middleware.config import DEFAULT_STUDIO, load_studio
    from robot_sim.scenario import scenario_path

    studio = load_studio(config)
    robots = [r.id for r in studio.robots]
    cams = [r.camera.id for r in studio.robots]
    loop = ["sim"] + [f"tracker_{c}" for c in cams] + ["overhead", "handover"] + [f"controller_{r}" for r in robots] + ["rundown"]
    latency = ["sim"] + [f"tracker_{c}" for c in cams] + [f"controller_{r}" for r in robots] + ["rundown"]
    raw = yaml.safe_load(config.read_text())
    overrides = {}
    if any((r.get("driver") or {}).get("type") == "visca" for r in raw["robots"]):
        for r in raw["robots"]:
            if (r.get("driver") or {}).get("type") == "visca":
                r["driver"] = {**r["driver"], "host": "127.0.0.1", "port": free_udp_port()}
        overrides["robots"] = raw["robots"]
    sc = yaml.safe_load(scenario_path(scenario).read_text())  # a name, or a file (studio scenario generate)
    if set(sc.get("robots", {})) - set(robots):
        by_cam = {r.camera.id: r.id for r in load_studio(DEFAULT_STUDIO).robots}
        sc["robots"] = {dict(zip(cams, robots))[c]: sc["robots"][rid] for c, rid in
                        ((c, by_cam.get(c)) for c in cams) if rid in sc.get("robots", {})}
        path = tmp / f"{Path(scenario).stem}.yaml"
        path.write_text(yaml.safe_dump(sc, sort_keys=False))
        scenario = str(path)
    return robots, loop, latency, overrides, scenario


def free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


HOLD_ANGLE_TOL_DEG = 5.0  # the camera's viewing angle counts as held within this of the scene's


def hold_angle_rundown(path: Path, studio, scenario: str) -> Path:
    """One hold-angle scene on the left third; each camera's viewing angle is the bearing (FreeD pan)
    from its robot's base to the presenter's start mark, so the start pose already holds it."""
    from robot_sim.scenario import load_scenario

    from services.robot_controller.framing import freed_pan_deg

    x, y = load_scenario(scenario).presenter.start
    cams = {}
    for r in studio.robots:
        bx, by, _ = r.base.xyz
        angle = round(freed_pan_deg(np.array([x - bx, y - by, 0.0])), 1)
        cams[r.camera.id] = camera_scene(LEFT_THIRD, control_mode="hold_angle", viewing_angle_deg=angle)
    return write_rundown(path, [{"id": "hold_angle", "name": "left third, viewing angle held",
                                 "transition_s": 1.5, "cameras": cams}], "bench_hold_angle")


def angle_figures(run: StudioRun, robot: str, s: Series, ev: np.ndarray, cs) -> dict[str, Any]:
    """Hold-angle scenes: the optical axis's FreeD pan against the scene's viewing angle."""
    if cs.control_mode != "hold_angle" or cs.viewing_angle_deg is None:
        return {}
    from services.robot_controller.framing import freed_pan_deg

    at_frame = {}
    for r in run.robot_state.get(robot, []):
        k = r.msg.sim_time * run.fps
        if abs(k - round(k)) < 1e-6:
            qx, qy, qz, qw = r.msg.camera_pose[3:]
            z_axis = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)])
            at_frame[int(round(k))] = freed_pan_deg(z_axis)
    pans = np.array([at_frame.get(int(k), np.nan) for k in np.round(s.t * run.fps).astype(int)], float)
    err = np.abs((pans - cs.viewing_angle_deg + 180.0) % 360.0 - 180.0)
    have = ev & np.isfinite(err)
    n = int(have.sum())
    return {"viewing_angle_deg": cs.viewing_angle_deg,
            "angle_hold_pct": float(100 * (err[have] <= HOLD_ANGLE_TOL_DEG).mean()) if n else None,
            "angle_err_p95_deg": float(np.percentile(err[have], 95)) if n else None}


def loop_params(scenario: str, rundown: Path, latency: str | float = "measured",
                robots: tuple[str, ...] | list[str] = ROBOTS) -> dict[str, dict[str, Any]]:
    """Service params of a closed-loop run: the run-down seeded and its first scene on air from
    frame 0 (not held for the cameras to track, as the default studio's show is), the
    overhead reference learned at the scenario's start mark, every controller's lockstep latency."""
    from robot_sim.scenario import load_scenario

    x, y = load_scenario(scenario).presenter.start
    return {"rundown": {"seed_file": str(rundown), "take_first": True, "first_take_wait_s": 0},
            "overhead": {"learn_at": [float(x), float(y), 0.0]},
            **{f"controller_{r}": {"latency": latency} for r in robots}}


def latency_arg(value: str) -> str | float:
    """``--latency``: measured, zero or a number of seconds (the controllers' ``latency`` param)."""
    if value in ("measured", "zero"):
        return value
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--latency: measured, zero or seconds, not {value!r}") from None
    if not 0 <= v <= 5:
        raise argparse.ArgumentTypeError(f"--latency: seconds in 0..5, not {v}")
    return v


def track_latency(run: StudioRun, camera: str) -> dict[str, Any]:
    """A camera's tracks from its frame's publication stamp to their arrival at the bench's observer
    (a client of the same router as the controller): the compute and bus time that the measured
    lockstep latency charges, less the controller's own cycle."""
    lat = [1000 * (r.wall - r.msg.wall_time) for r in run.track2d.get(camera, []) if r.msg.wall_time > 0]
    return {"track_latency_p50_ms": float(np.percentile(lat, 50)) if lat else None,
            "track_latency_p95_ms": float(np.percentile(lat, 95)) if lat else None,
            "track_latency_samples": len(lat)}


def latency_columns(latency: str | float) -> dict[str, Any]:
    """Which lockstep latency rule a row ran under (docs/lockstep.md)."""
    return {"latency_true": latency != "zero",
            "latency_mode": latency if isinstance(latency, str) else "fixed",
            "latency_fixed_ms": None if isinstance(latency, str) else 1000 * float(latency)}


def progress_line(run: StudioRun, wall_s: float) -> str:
    """Frames done of the span, a bar, and the time left at the rate so far."""
    n, total = run.frames_seen, run.frames or int(round(run.scenario.duration_s * run.fps))
    frac = min(1.0, n / total) if total else 0.0
    bar = "#" * int(20 * frac) + "." * (20 - int(20 * frac))
    eta = f", about {wall_s * (1 - frac) / frac / 60:.1f} min left" if frac > 0.02 else ""
    return f"[{bar}] frame {n}/{total}, sim {run.sim_time:.2f} s, wall {wall_s:.0f} s{eta}"


def run_studio(run: StudioRun, wall_timeout: float, progress: str = "") -> StudioRun:
    t0 = time.monotonic()
    with run:
        last = -10.0
        while not run.wait_end(5.0):
            if time.monotonic() - t0 > wall_timeout:
                print(f"  {progress}: wall-clock budget of {wall_timeout:.0f} s spent at sim time "
                      f"{run.sim_time:.2f} s; stopping", file=sys.stderr)
                break
            if time.monotonic() - last >= 30:
                last = time.monotonic()
                print(f"  {progress}: {progress_line(run, time.monotonic() - t0)}", file=sys.stderr, flush=True)
        run.cpu = run.cpu_seconds()
        run.wall_s = time.monotonic() - t0
    if run.leftover():
        raise HarnessError(f"processes left behind: {run.leftover()}")
    return run


# ------------------------------------------------------------------------------ truth series
@dataclass
class Series:
    """One camera's truth per frame: sim time, normalized reference point, h/H, visibility."""

    t: np.ndarray
    seq: np.ndarray
    u: np.ndarray
    v: np.ndarray
    hn: np.ndarray
    vis: np.ndarray
    aspect: float  # H / W
    dist: np.ndarray | None = None  # true camera → presenter (neck) distance, m


def truth_series(run: StudioRun, camera: str) -> Series:
    cam = run.studio.robot_for_camera(camera).camera
    W, H = cam.width, cam.height
    recs = sorted({r.msg.frame_seq: r.msg for r in run.truth_camera.get(camera, [])}.items())
    ms = [m for _, m in recs]
    return Series(t=np.array([m.sim_time for m in ms]), seq=np.array([m.frame_seq for m in ms]),
                  u=np.array([m.x / W for m in ms]), v=np.array([m.y / H for m in ms]),
                  hn=np.array([m.h / H for m in ms]), vis=np.array([m.visible_fraction for m in ms]),
                  aspect=H / W, dist=np.array([m.distance_m for m in ms]))


def inside(u, v, roi) -> np.ndarray:
    x0, y0, x1, y1 = roi
    return (np.asarray(u) >= x0) & (np.asarray(u) <= x1) & (np.asarray(v) >= y0) & (np.asarray(v) <= y1)


def roi_distance(u, v, roi, aspect: float) -> np.ndarray:
    """Distance to the ROI rectangle in image-width units (0 inside)."""
    x0, y0, x1, y1 = roi
    u, v = np.asarray(u), np.asarray(v)
    dx = np.maximum.reduce([x0 - u, np.zeros_like(u), u - x1])
    dy = np.maximum.reduce([y0 - v, np.zeros_like(v), v - y1]) * aspect
    return np.hypot(dx, dy)


def height_ok(hn, target: float, tol: float = 0.10) -> np.ndarray:
    return np.abs(np.asarray(hn) - target) <= tol * target


def first_tracking(run: StudioRun, camera: str, after: float = -1.0) -> float | None:
    ts = [r.msg.sim_time for r in run.track2d.get(camera, []) if r.msg.status == "tracking" and r.msg.sim_time >= after]
    return min(ts) if ts else None


def robot_arrays(run: StudioRun, robot: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    recs = sorted((r.msg for r in run.robot_state.get(robot, [])), key=lambda m: m.sim_time)
    if not recs:
        return np.zeros(0), np.zeros((0, 6)), np.zeros((0, 6)), []
    return (np.array([m.sim_time for m in recs]), np.array([m.q for m in recs]),
            np.array([m.qd for m in recs]), recs)


def robot_model(run: StudioRun, robot: str):
    from robot_models import kinematics as K

    r = run.studio.robot(robot)
    return K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps), K.base_transform(r.base.xyz, r.base.yaw_deg)


# ------------------------------------------------------------------------------ metrics
def joint_ratios(t: np.ndarray, qd: np.ndarray, model) -> tuple[float | None, float | None]:
    if len(t) < 2:
        return None, None
    speed = float(np.max(np.abs(qd) / model.max_speed))
    dt = np.diff(t)
    ok = (dt > 1e-4) & (dt < 0.0045)  # consecutive 4 ms ticks only
    if not np.any(ok):
        return speed, None
    acc = np.abs(np.diff(qd, axis=0)[ok] / dt[ok, None])
    return speed, float(np.max(acc / model.max_accel))


def keepout_frames(run: StudioRun, robot: str, radius: float) -> tuple[int, float]:
    """(frames with a link point horizontally within ``radius`` of the true presenter, min clearance m)."""
    from services.robot_controller.safety import link_points

    m, base_T = robot_model(run, robot)
    pres = {r.msg.seq: (r.msg.x, r.msg.y) for r in run.truth_presenter}
    states = {}
    for r in run.robot_state.get(robot, []):
        k = r.msg.sim_time * run.fps
        if abs(k - round(k)) < 1e-6:
            states[int(round(k))] = r.msg.q
    seqs = sorted(set(pres) & set(states))
    if not seqs:
        return 0, math.inf
    P = link_points(m, np.array([states[s] for s in seqs]), base_T)
    xy = np.array([pres[s] for s in seqs])
    d = np.linalg.norm(P[:, :, :2] - xy[:, None, :], axis=2).min(axis=1)
    return int(np.sum(d < radius)), float(d.min())


def reaction_events(s: Series, roi, t_from: float, t_rs: np.ndarray, qd: np.ndarray) -> list[float]:
    """Reaction delays (s) at ROI exits of the true reference point, see the module docstring."""
    if len(s.t) < 3 or len(t_rs) < 3:
        return []
    ins = inside(s.u, s.v, roi)
    moving = np.max(np.abs(qd), axis=1) > MOVE_RAD_S
    out = []
    last_out_t = -math.inf
    for i in range(1, len(s.t)):
        if not (ins[i - 1] and not ins[i]) or s.t[i] < t_from:
            if not ins[i]:
                last_out_t = s.t[i]
            continue
        if s.t[i - 1] - last_out_t < 0.3:  # not ≥ 0.3 s inside before this exit
            last_out_t = s.t[i]
            continue
        last_out_t = s.t[i]
        # crossing time by linear interpolation of the distance to the ROI edge
        x0, y0, x1, y1 = roi
        def edge_margin(u, v):
            return min(u - x0, x1 - u, v - y0, y1 - v)
        a, b = edge_margin(s.u[i - 1], s.v[i - 1]), edge_margin(s.u[i], s.v[i])
        t_exit = s.t[i - 1] + (s.t[i] - s.t[i - 1]) * (a / (a - b) if a != b else 1.0)
        lo, hi = t_exit - 0.3, t_exit + 1.5
        j0 = int(np.searchsorted(t_rs, lo))
        if j0 >= len(t_rs) or moving[j0]:
            continue  # already moving: not a reaction to this exit
        js = np.nonzero(moving[j0:] & (t_rs[j0:] <= hi))[0]
        if js.size == 0:
            continue
        j = j0 + int(js[0])
        rest_from = int(np.searchsorted(t_rs, t_rs[j] - 0.1))
        if np.any(moving[rest_from:j]):
            continue
        out.append(float(t_rs[j] - t_exit))
    return out


def _yaw_of_quat(q: list[float]) -> float:
    """Yaw (about world z) of the optical axis (camera z) of a pose (qx, qy, qz, qw)."""
    x, y, z, w = q
    zx = 2 * (x * z + w * y)
    zy = 2 * (y * z - w * x)
    return math.atan2(zy, zx)


def reaction_xcorr(run: StudioRun, robot: str, t_from: float, t_to: float, max_lag_s: float = 0.8) -> float | None:
    """Lag (s) maximizing the cross-correlation of presenter bearing rate and camera pan rate."""
    recs = sorted((r.msg for r in run.robot_state.get(robot, [])), key=lambda m: m.sim_time)
    recs = [m for m in recs if t_from <= m.sim_time <= t_to]
    pres = sorted((r.msg for r in run.truth_presenter), key=lambda m: m.sim_time)
    if len(recs) < 100 or len(pres) < 5:
        return None
    dt = 0.004
    tg = np.arange(recs[0].sim_time, recs[-1].sim_time, dt)
    if len(tg) < int(2 * max_lag_s / dt):
        return None
    t_rs = np.array([m.sim_time for m in recs])
    yaw = np.unwrap([_yaw_of_quat(m.camera_pose[3:]) for m in recs])
    cam = np.array([m.camera_pose[:3] for m in recs])
    tp = np.array([m.sim_time for m in pres])
    neck = np.array([m.neck for m in pres])
    yaw_g = np.interp(tg, t_rs, yaw)
    cx, cy = np.interp(tg, t_rs, cam[:, 0]), np.interp(tg, t_rs, cam[:, 1])
    nx, ny = np.interp(tg, tp, neck[:, 0]), np.interp(tg, tp, neck[:, 1])
    bearing = np.unwrap(np.arctan2(ny - cy, nx - cx))
    k = max(1, int(round(0.04 / dt)))
    box = np.ones(k) / k
    wp = np.convolve(np.gradient(bearing, dt), box, mode="same")
    wc = np.convolve(np.gradient(yaw_g, dt), box, mode="same")
    if np.std(wp) < math.radians(1.0) or np.std(wc) < math.radians(0.5):
        return None
    wp, wc = wp - wp.mean(), wc - wc.mean()
    lags = np.arange(0, int(max_lag_s / dt) + 1)
    n = len(tg)
    cc = np.array([np.dot(wp[: n - L], wc[L:]) / math.sqrt(np.dot(wp[: n - L], wp[: n - L]) * np.dot(wc[L:], wc[L:]) + 1e-30)
                   for L in lags])
    i = int(np.argmax(cc))
    frac = 0.0
    if 0 < i < len(cc) - 1:
        a, b, c = cc[i - 1], cc[i], cc[i + 1]
        den = a - 2 * b + c
        frac = 0.5 * (a - c) / den if den != 0 else 0.0
    return float((i + frac) * dt)


def scene_of(run: StudioRun, camera: str):
    """(CameraScene, transition_s) of the first scene on air."""
    for r in run.active_scene:
        cs = r.msg.cameras.get(camera)
        if cs is not None:
            return cs, r.msg.transition_s
    raise HarnessError(f"no ActiveScene for {camera} was seen (run-down service log: "
                       f"{run.service_log('rundown')[-5:]})")


def lens_figures(run: StudioRun, robot: str, s: Series, ev: np.ndarray, target: float) -> dict[str, Any]:
    """Zoom reach, focus error and face blur on the evaluated frames (module docstring)."""
    from robot_sim.render import APERTURE_M

    from bench.handover import _track_arrays

    cam = run.studio.robot(robot).camera
    lo, hi = cam.hfov_range_deg
    at_frame = {}
    for r in run.robot_state.get(robot, []):
        k = r.msg.sim_time * run.fps
        if abs(k - round(k)) < 1e-6:
            at_frame[int(round(k))] = (r.msg.zoom_hfov_deg, r.msg.focus_m)
    seq_of_t = np.round(s.t * run.fps).astype(int)
    lens = np.array([at_frame.get(int(k), (np.nan, np.nan)) for k in seq_of_t], float).reshape(-1, 2)
    hfov, focus = lens[:, 0], lens[:, 1]
    have = ev & np.isfinite(hfov)
    tan = np.tan(np.radians(hfov) / 2.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        needed = np.degrees(2.0 * np.arctan(tan * s.hn / target))
        reach = have & (needed >= lo) & (needed <= hi)
        rel = np.abs(focus - s.dist) / s.dist
        fx = (cam.width / 2.0) / tan
        blur = 0.5 * APERTURE_M * fx * np.abs(1.0 / focus - 1.0 / s.dist)
    tracking, _, _ = _track_arrays(run, cam.id, s.seq)
    vis = s.vis >= VISIBLE
    drops = np.zeros(len(s.t), bool)
    drops[1:] = tracking[:-1] & ~tracking[1:]
    n_reach, n_have = int(reach.sum()), int(have.sum())
    h_ok, f_ok = height_ok(s.hn, target), rel <= 0.05
    return {
        "height_reachable_frames": n_reach, "height_unreachable_frames": n_have - n_reach,
        "height_within_10pct_reachable_pct": float(100 * h_ok[reach].mean()) if n_reach else None,
        "height_ok_reachable_frames": int(h_ok[reach].sum()),
        "focus_err_within_5pct_pct": float(100 * f_ok[have].mean()) if n_have else None,
        "focus_ok_frames": int(f_ok[have].sum()), "focus_frames": n_have,
        "focus_err_mean_pct": float(100 * rel[have].mean()) if n_have else None,
        "face_blur_px_p95": float(np.percentile(blur[have], 95)) if n_have else None,
        "false_losses": int((drops & vis).sum()), "visible_frames": int(vis.sum()),
    }


def loop_rows(run: StudioRun, scenario: str, keepout_radius: float = 1.0,
              robots: tuple[str, ...] | list[str] = ROBOTS) -> tuple[list[dict], dict]:
    rows, plot = [], {}
    for robot in robots:
        camera = run.studio.robot(robot).camera.id
        cs, transition = scene_of(run, camera)
        s = truth_series(run, camera)
        t_track = first_tracking(run, camera)
        t_from = (t_track if t_track is not None else math.inf) + transition
        ev = (s.t >= t_from) & (s.vis >= VISIBLE)
        t_rs, _q, qd, recs = robot_arrays(run, robot)
        model, _ = robot_model(run, robot)
        speed, accel = joint_ratios(t_rs, qd, model)
        delays = reaction_events(s, cs.roi, t_from, t_rs, qd)
        ko, clearance = keepout_frames(run, robot, keepout_radius)
        err = roi_distance(s.u, s.v, cs.roi, s.aspect)
        n = int(ev.sum())
        rows.append({
            "scenario": scenario, "robot": robot, "model": run.studio.robot(robot).model,
            "driver": (run.studio.robot(robot).driver or {}).get("type", "sim"),
            "camera": camera, "frames": int(len(s.t)),
            "evaluated_frames": n,
            "roi_hold_pct": float(100 * inside(s.u, s.v, cs.roi)[ev].mean()) if n else None,
            "roi_hold_frames": int(inside(s.u, s.v, cs.roi)[ev].sum()),
            "framing_err_mean_norm": float(err[ev].mean()) if n else None,
            "reaction_delay_ms": float(1000 * np.median(delays)) if delays else None,
            "reaction_events": len(delays),
            "reaction_delays_ms": [round(1000 * d, 1) for d in delays],
            **reaction_percentiles([1000 * d for d in delays]),
            "reaction_xcorr_ms": (lambda x: None if x is None else 1000 * x)(
                reaction_xcorr(run, robot, t_from, float(s.t[-1]) if len(s.t) else 0.0)),
            "height_within_10pct_pct": float(100 * height_ok(s.hn, cs.target_height)[ev].mean()) if n else None,
            "height_ok_frames": int(height_ok(s.hn, cs.target_height)[ev].sum()),
            "max_joint_speed_ratio": speed, "max_joint_accel_ratio": accel,
            "limit_violations": int(recs[-1].faults - recs[0].faults) if recs else None,
            "keepout_violations": ko, "keepout_min_clearance_m": clearance if math.isfinite(clearance) else None,
            "first_tracking_s": t_track,
            "sim_s": float(s.t[-1]) if len(s.t) else 0.0,
            **lens_figures(run, robot, s, ev, cs.target_height),
            **angle_figures(run, robot, s, ev, cs),
        })
        plot[robot] = (s.t, err, t_from)
    return rows, plot


def reaction_percentiles(delays_ms: list[float]) -> dict[str, float | None]:
    return {"reaction_delay_p50_ms": float(np.percentile(delays_ms, 50)) if delays_ms else None,
            "reaction_delay_p95_ms": float(np.percentile(delays_ms, 95)) if delays_ms else None}


def scenario_set(scenario: str) -> str:
    """``tuning`` / ``reporting`` for a generated scenario (by its seed), ``fixed`` for a written one."""
    from robot_sim.generate import seed_set

    stem = Path(scenario).stem
    tail = stem.rsplit("_", 1)[-1]
    if stem.startswith("gen_") and tail.isdigit():
        which = seed_set(int(tail))
        return "fixed" if which == "other" else which
    return "fixed"


def pooled_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per robot and latency rule, every scenario's frames and events pooled: each rate with its
    count and 95 % Wilson interval, the reaction delay's median over all events with its
    distribution-free 95 % interval (docs/metrics.md)."""
    out = []
    for key in dict.fromkeys((r["robot"], r.get("latency_mode")) for r in rows):
        rs = [r for r in rows if (r["robot"], r.get("latency_mode")) == key]
        if len(rs) < 2:
            continue
        row: dict[str, Any] = {"scenario": f"all {len(rs)} scenarios", "robot": key[0], "latency_mode": key[1],
                               "pooled": True, "scenarios": [r["scenario"] for r in rs]}
        for name, k_col, n_col in (("roi_hold", "roi_hold_frames", "evaluated_frames"),
                                   ("height_within_10pct", "height_ok_frames", "evaluated_frames"),
                                   ("height_within_10pct_reachable", "height_ok_reachable_frames",
                                    "height_reachable_frames"),
                                   ("focus_err_within_5pct", "focus_ok_frames", "focus_frames")):
            k, n = sum(r.get(k_col) or 0 for r in rs), sum(r.get(n_col) or 0 for r in rs)
            lo, hi = common.wilson(k, n)
            row.update({f"{name}_pct": 100 * k / n if n else None, k_col: k, n_col: n,
                        f"{name}_ci95": [round(100 * lo, 2), round(100 * hi, 2)] if n else None})
        delays = [d for r in rs for d in r.get("reaction_delays_ms") or []]
        ci = common.median_ci(delays)
        row.update({"reaction_events": len(delays), "reaction_delay_ms": float(np.median(delays)) if delays else None,
                    "reaction_delay_ci95_ms": list(ci) if ci else None, **reaction_percentiles(delays)})
        losses, vis = sum(r.get("false_losses") or 0 for r in rs), sum(r.get("visible_frames") or 0 for r in rs)
        lo, hi = common.wilson(losses, vis)
        row.update({"false_losses": losses, "visible_frames": vis,
                    "false_loss_per_1000": 1000 * losses / vis if vis else None,
                    "false_loss_per_1000_ci95": [round(1000 * lo, 2), round(1000 * hi, 2)] if vis else None})
        for col in ("limit_violations", "keepout_violations"):
            row[col] = sum(r.get(col) or 0 for r in rs)
        for col in ("max_joint_speed_ratio", "max_joint_accel_ratio"):
            row[col] = max((r[col] for r in rs if r.get(col) is not None), default=None)
        row["frames"] = sum(r.get("frames") or 0 for r in rs)
        row["duration_s"] = round(sum(r.get("duration_s") or 0.0 for r in rs), 2)
        row["scenario_set"] = ",".join(sorted({r.get("scenario_set") or "fixed" for r in rs}))
        row["perturbed"] = all(r.get("perturbed") for r in rs)
        row["latency_true"] = all(r.get("latency_true") for r in rs)
        out.append(row)
    return out


def latency_figures(run: StudioRun, since_wall: float = 0.0,
                    robots: tuple[str, ...] | list[str] = ROBOTS) -> dict[str, dict[str, float | None]]:
    out = {}
    for robot in robots:
        cam = run.studio.robot(robot).camera.id
        first: dict[int, Any] = {}
        for r in run.robot_command.get(robot, []):
            m = r.msg
            if m.source_frame_seq >= 0 and m.source_frame_seq not in first and m.source_frame_wall >= since_wall:
                first[m.source_frame_seq] = m
        arrivals = {}
        for r in run.frame_arrivals.get(cam, []):
            arrivals.setdefault(r.msg[0], r.wall)
        lat = [1000 * (m.wall_time - arrivals[k]) for k, m in first.items() if k in arrivals]
        lat_stamp = [1000 * (m.wall_time - m.source_frame_wall) for m in first.values() if m.source_frame_wall > 0]

        def pct(x, q):
            return float(np.percentile(x, q)) if x else None
        out[robot] = {
            "latency_frame_to_command_p50_ms": pct(lat, 50), "latency_frame_to_command_p99_ms": pct(lat, 99),
            "latency_stamp_to_command_p50_ms": pct(lat_stamp, 50), "latency_stamp_to_command_p99_ms": pct(lat_stamp, 99),
            "latency_samples": len(lat),
        }
    return out


def latency_run(tmp: Path, seconds: float, config: Path | None = None) -> dict[str, dict[str, float | None]]:
    from middleware.config import DEFAULT_STUDIO

    config = config or DEFAULT_STUDIO
    robots, _, services, overrides, scenario = studio_setup(config, tmp, "greenwall_walk")
    rd = left_third_rundown(tmp / "latency_rundown.yaml")
    run = StudioRun(services=services, lockstep=False, scenario=scenario, base_config=config,
                    studio_overrides=overrides,
                    params={"rundown": {"seed_file": str(rd), "take_first": True, "first_take_wait_s": 0},
                            "sim": {"cameras": ["cam1", "cam2"], "truth": False}},
                    record_commands=True, record_frames=["cam1", "cam2"], log_path=tmp / "latency.log")
    with run:
        run.wait_until(lambda: all(run.track2d.get(c) for c in ("cam1", "cam2")), 120)
        run.wait_until(lambda: False, 2.0)  # the trackers' first frames (JIT, face detection) are start-up
        since = time.time()
        run.wait_until(lambda: False, seconds)  # record (raises if the studio died meanwhile)
        fig = latency_figures(run, since, robots)
    if run.leftover():
        raise HarnessError(f"processes left behind: {run.leftover()}")
    run.cleanup()
    return fig


def plot_framing(plots: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(plots), 1, figsize=(9, 3.2 * len(plots)), squeeze=False)
    for ax, (scenario, per) in zip(axes[:, 0], plots.items()):
        for robot, (t, err, t_from) in per.items():
            line, = ax.plot(t, err, label=robot)
            if math.isfinite(t_from):
                ax.axvline(t_from, color=line.get_color(), ls=":", lw=1)
        ax.set_title(f"{scenario}: distance of the true reference point to the ROI (left third)")
        ax.set_xlabel("sim time (s)")
        ax.set_ylabel("framing error (image widths)")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench closed-loop", description=__doc__.split("\n\n")[0])
    add_exact_flag(ap)
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_FRAMES} frames per scenario, "
                    f"{QUICK_RT_S:.0f} s real-time latency run")
    ap.add_argument("--frames", type=int, default=None, help=f"frames per scenario (default {DEFAULT_FRAMES})")
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS),
                    help=f"default {' '.join(SCENARIOS)}; the fast approaches: {' '.join(APPROACH_SCENARIOS)}")
    ap.add_argument("--hold-angle", action="store_true",
                    help="the scene in hold-angle mode (viewing angle: base → start mark); adds angle_hold_pct")
    ap.add_argument("--realtime-s", type=float, default=None, help="seconds of the real-time latency run (0: skip)")
    ap.add_argument("--latency", type=latency_arg, default="measured",
                    help="lockstep: when a track takes effect in the controllers' sim time — measured "
                    "(default: its compute and bus time, per message), zero (at once, processing costs no "
                    "sim time), or a fixed number of seconds (deterministic); docs/lockstep.md")
    ap.add_argument("--out", type=Path, default=common.RESULTS)
    ap.add_argument("--wall-budget-s", type=float, default=900.0, help="per scenario run")
    ap.add_argument("--dump", type=Path, default=None, help="also pickle each run's recording here (diagnosis)")
    ap.add_argument("--dump-frames", action="store_true",
                    help="with --dump: also write every TV camera image (replay with python -m bench.replay)")
    ap.add_argument("--config", type=Path, default=None, help="studio config (default deploy/studio.yaml), "
                    "e.g. deploy/studio-ptz.yaml for the PTZ head over VISCA")
    ap.add_argument("--name", default=None, help="results file bench/results/NAME.json (default closed_loop, "
                    "closed_loop_<config>), e.g. closed_loop_long for the long runs on generated scenarios")
    args = ap.parse_args(argv)
    from middleware.config import DEFAULT_STUDIO

    config = args.config or DEFAULT_STUDIO
    name = "closed_loop" if args.config is None else "closed_loop_" + config.stem.removeprefix("studio-")
    frames = args.frames or (QUICK_FRAMES if args.quick else DEFAULT_FRAMES)
    rt_s = args.realtime_s if args.realtime_s is not None else (QUICK_RT_S if args.quick else DEFAULT_RT_S)
    import tempfile

    rows, plots, renderer, runs_info = [], {}, None, {}
    with tempfile.TemporaryDirectory(prefix="bench-closed-loop-") as tmpd:
        tmp = Path(tmpd)
        for scenario in args.scenarios:
            label = Path(scenario).stem  # a name, or a generated scenario's file
            robots, services, _, overrides, sc_path = studio_setup(config, tmp, scenario)
            if args.hold_angle:
                from middleware.config import load_studio

                rd = hold_angle_rundown(tmp / f"rundown_{label}.yaml", load_studio(config), sc_path)
            else:
                rd = left_third_rundown(tmp / "rundown.yaml")
            print(f"closed loop: {label}, {frames} frames (lockstep), {config}", file=sys.stderr, flush=True)
            run = StudioRun(services=services, lockstep=True, scenario=sc_path, frames=frames,
                            params=loop_params(sc_path, rd, args.latency, robots), robot_states="all",
                            log_path=tmp / f"{label}.log",
                            base_config=config, studio_overrides=overrides, perturb=perturb_of(args),
                            **_frame_dump(args, label, config))
            run_studio(run, args.wall_budget_s, label)
            r, plots[label] = loop_rows(run, label, robots=robots)
            for row in r:
                row.update(latency_columns(args.latency), perturbed=not args.exact, scenario_set=scenario_set(scenario),
                           duration_s=row["sim_s"], **track_latency(run, row["camera"]))
            if args.dump:
                dump_recording(run, args.dump / f"closed_loop_{label}.pkl")
            rows += r
            runs_info[label] = {"wall_s": round(run.wall_s, 1), "frames": run.frames_seen,
                                "cpu_s": {k: round(v, 1) for k, v in run.cpu.items()}}
            renderer = renderer or _renderer(run)
            run.cleanup()
        latency = {}
        if rt_s > 0:
            print(f"closed loop: real-time latency run, {rt_s:.0f} s", file=sys.stderr, flush=True)
            latency = latency_run(tmp, rt_s, config)
    for row in rows:
        row.update(latency.get(row["robot"], {"latency_frame_to_command_p50_ms": None,
                                              "latency_frame_to_command_p99_ms": None}))
    if args.hold_angle:
        name += "_hold_angle"
    name = args.name or name
    rows += pooled_rows(rows)
    plot_framing(plots, args.out / f"{name}_framing.png")
    path = common.write(name, rows, {"quick": args.quick, "perturbed": not args.exact, "latency": args.latency,
                                     "frames": frames, "realtime_s": rt_s,
                                     "scenarios": args.scenarios, "roi": LEFT_THIRD, "config": str(config),
                                     "target_height": TARGET_HEIGHT, "runs": runs_info,
                                     "hold_angle": args.hold_angle, "hold_angle_tol_deg": HOLD_ANGLE_TOL_DEG},
                        renderer, out_dir=args.out)
    print(common.table(rows, COLUMNS))
    print()
    print(common.table(rows, LENS_COLUMNS))
    if args.hold_angle:
        print()
        print(common.table(rows, ["scenario", "robot", "viewing_angle_deg", "angle_hold_pct", "angle_err_p95_deg",
                                  "roi_hold_pct"]))
    print(f"\nwritten {path} and {args.out / f'{name}_framing.png'}")
    return 0


def _frame_dump(args: argparse.Namespace, scenario: str, config: Path) -> dict[str, Any]:
    """StudioRun's frame recording for ``--dump-frames``: every TV camera's images under the dump."""
    if not (args.dump and args.dump_frames):
        return {}
    from middleware.config import load_studio

    return {"record_frames": [r.camera.id for r in load_studio(config).robots],
            "frames_dir": args.dump / f"closed_loop_{Path(scenario).stem}_frames"}


def dump_recording(run: StudioRun, path: Path) -> None:
    """Pickle what the observer recorded (for looking into a misbehaving loop offline)."""
    import pickle

    path.parent.mkdir(parents=True, exist_ok=True)
    names = ("truth_presenter", "truth_camera", "track2d", "track3d", "robot_state", "robot_command",
             "controller_state", "active_scene", "events", "camera_state", "frame_arrivals", "tracker_command")
    with open(path, "wb") as f:
        pickle.dump({n: getattr(run, n) for n in names} | {"log": run.log_text()}, f)


def _renderer(run: StudioRun) -> str | None:
    for ln in run.service_log("sim"):
        if "renderer" in ln and "sim: scenario" in ln:
            return ln.split("renderer", 1)[1].split(",")[0].strip()
    return None


if __name__ == "__main__":
    sys.exit(main())
