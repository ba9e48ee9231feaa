"""Replay the zoom-and-focus law on a dumped closed-loop run, offline (diagnosis of the focus).

``studio bench closed-loop --dump DIR`` keeps each run's recording (``DIR/closed_loop_<scenario>.pkl``).
Nothing in the loop depends on the focus (the lens's blur aside), so the law fed the run's own
inputs gives the focus the run would have had with another law, on the same frames: each Track2D
and Track3D is released to the 4 ms cycles at its frame's sim time plus the latency the bench's
observer saw for it (its arrival minus its frame's publication; ``--zero``: at its frame's time),
the camera pose and zoom of every cycle come from the robot's RobotState. Printed per robot: the
frames ≥ 0.8 visible from the camera's first tracking frame on whose focus is within 5 % of the
true distance (the closed-loop bench's ``focus_err_within_5pct_pct``), and with ``-v`` every frame
that is not.

    python -m bench.focus_replay DIR/closed_loop_gen_approach_1.pkl [more.pkl …] [--zero] [--all-tracks] [-v]

``--all-tracks``: apply a track released after a newer one too (the controller keeps the latest).
"""
from __future__ import annotations

import argparse
import math
import pickle
import sys
from pathlib import Path

import numpy as np

from bench.closed_loop import LEFT_THIRD, TARGET_HEIGHT, VISIBLE

CYCLES_PER_FRAME = 10  # the controller's 4 ms cycles per 25 fps frame
CYCLE_S = 0.004


def _due(recs, zero: bool) -> list:
    """(due sim time, message) of each recorded track, in release order."""
    out = [(r.msg.sim_time + (0.0 if zero else max(0.0, r.wall - r.msg.wall_time) + CYCLE_S), r.msg) for r in recs]
    return sorted(out, key=lambda x: x[0])


def replay_robot(d: dict, robot, fps: float, *, zero: bool = False, keep_latest: bool = True,
                 verbose: bool = False) -> np.ndarray:
    """Relative focus errors of one robot's evaluated frames (module docstring)."""
    from services.person_tracker.kalman import quat_matrix
    from services.robot_controller import framing

    cam = robot.camera
    states = sorted((r.msg.sim_time, r.msg) for r in d["robot_state"].get(robot.id, []))
    times = np.array([t for t, _ in states])

    def pose_at(t: float):
        m = states[int(np.argmin(np.abs(times - t)))][1]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = quat_matrix(m.camera_pose[3:]), m.camera_pose[:3]
        return T, m.zoom_hfov_deg

    tracks, overhead = _due(d["track2d"][cam.id], zero), _due(d["track3d"], zero)
    law = framing.ZoomFocusLaw(cam.hfov_range_deg, cam.focus_range_m,
                               lens=framing.LensModel(cam.zoom_travel_s, cam.focus_travel_s))
    scene = framing.SceneFraming(roi=tuple(LEFT_THIRD), target_height=TARGET_HEIGHT)
    truth = {r.msg.frame_seq: r.msg for r in d["truth_camera"][cam.id]}
    first = min((m.sim_time for _, m in tracks if m.status == "tracking"), default=math.inf)
    focus, track, presenter, p_stamp = states[0][1].focus_m, None, None, -math.inf
    i2 = i3 = 0
    errors = []
    for k in range(max(truth) + 1):
        m = truth.get(k)  # the lens at frame k: after the cycles before it
        if m is not None and m.visible_fraction >= VISIBLE and m.sim_time >= first:
            errors.append((focus - m.distance_m) / m.distance_m)
            if verbose and abs(errors[-1]) > 0.05:
                print(f"  {robot.id} frame {k}: distance {m.distance_m:.2f} focus {focus:.2f} "
                      f"({100 * errors[-1]:+.1f} %), overhead {k / fps - p_stamp:.2f} s old, track "
                      f"{'tracking' if track is not None and track.tracking else 'none'}")
        for c in range(CYCLES_PER_FRAME):
            now = k / fps + c * CYCLE_S
            while i2 < len(tracks) and tracks[i2][0] <= now + 1e-6:
                msg = tracks[i2][1]
                i2 += 1
                if not (keep_latest and track is not None and msg.sim_time < track.stamp):
                    track = framing.TrackSample.from_msg(msg)
            while i3 < len(overhead) and overhead[i3][0] <= now + 1e-6:
                msg = overhead[i3][1]
                i3 += 1
                if msg.status == "tracking" and not (keep_latest and msg.sim_time < p_stamp):
                    presenter, p_stamp = np.array([msg.x, msg.y, msg.z]), msg.sim_time
            if track is None:
                continue
            T, hfov = pose_at(now)
            T0, hfov0 = pose_at(track.stamp)
            face = framing.pixel_direction(track.x, track.y - 0.5 * track.h, track.width, track.height, hfov0, T0)
            fresh = presenter if presenter is not None and now - p_stamp <= 1.0 else None
            focus = law.update(track, scene, hfov, CYCLE_S, T[:3, 3], fresh, True, focus, now=now,
                               frame_hfov_deg=hfov0, presenter_stamp=p_stamp if fresh is not None else None,
                               face_direction=face).focus_m
    return np.abs(np.array(errors))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.focus_replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("dumps", nargs="+", type=Path)
    ap.add_argument("--zero", action="store_true", help="every track at its own frame's time (no latency)")
    ap.add_argument("--all-tracks", action="store_true", help="also apply tracks released after a newer one")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    from middleware.config import load_studio

    studio = load_studio()
    pooled: dict[str, list[float]] = {}
    for path in a.dumps:
        d = pickle.loads(path.read_bytes())
        for robot in studio.robots:
            err = replay_robot(d, robot, robot.camera.fps, zero=a.zero, keep_latest=not a.all_tracks,
                               verbose=a.verbose)
            pooled.setdefault(robot.id, []).extend(err)
            print(f"{path.name} {robot.id}: focus within 5 % on {int((err <= 0.05).sum())}/{len(err)} frames, "
                  f"mean error {100 * err.mean():.2f} %")
    for rid, err in pooled.items():
        e = np.array(err)
        print(f"all {rid}: {int((e <= 0.05).sum())}/{len(e)} = {100 * (e <= 0.05).mean():.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
