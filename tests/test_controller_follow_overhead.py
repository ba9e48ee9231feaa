"""Following the overhead estimate (services/robot_controller/service.py, ``follow_overhead_s``):
while the camera's 2D track is lost, automatic framing follows the overhead tracker's estimate
projected into the camera, so the presenter is still in the scene's ROI when the camera sees her
again; the zoom holds, a take never settles on it, and after ``follow_overhead_s`` (or at once with
0) the controller holds as before.

The controller runs its 4 ms cycles here without a bus (RobotController), fed the tracks a tracker
and the overhead tracker would send while the presenter walks sideways at 0.5 m/s.
"""
from __future__ import annotations

import numpy as np
import pytest

from middleware import schemas
from middleware.config import load_studio, validate
from services.handover.projection import project_presenter
from services.robot_controller.service import ControllerParams, RobotController

ROI = (0.42, 0.30, 0.58, 0.48)
DT = 0.004
FRAME = 0.04


def _controller(follow_overhead_s: float) -> RobotController:
    studio = load_studio()
    robot = studio.robot("rx160l")
    ctl = RobotController(studio, robot, validate(ControllerParams, {"robot": "rx160l", "follow_overhead_s": follow_overhead_s}, "test"))
    ctl.on_robot_state(schemas.RobotState(
        robot="rx160l", seq=0, sim_time=0.0, wall_time=0.0, q=ctl.m.home_q.tolist(), qd=[0.0] * 6,
        flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0], zoom_hfov_deg=30.0, focus_m=4.0))
    return ctl


def _take(ctl: RobotController, take_id: int, now: float) -> None:
    ctl.on_scene(schemas.ActiveScene(
        rundown_id="t", scene_id=f"s{take_id}", scene_name="s", index=0, take_id=take_id, taken_wall=0.0,
        transition_s=1.0, cameras={"cam1": schemas.CameraScene(roi=list(ROI), target_height=0.2)}), now)


def _estimate(where: np.ndarray, now: float) -> schemas.Track3D:
    """The overhead tracker's estimate of her at ``where`` (floor point), frame time ``now``."""
    return schemas.Track3D(frame_seq=0, sim_time=now, wall_time=0.0, x=float(where[0]), y=float(where[1]), z=0.0,
                           spread=[0.05] * 3, likelihood=0.9, status="tracking")


def _seen(ctl: RobotController, where: np.ndarray):
    """The presenter's omega pose in the camera as it is now (the configured height)."""
    cam = ctl.robot_cfg.camera
    return project_presenter(ctl.camera_T(), ctl.hfov, cam.width, cam.height, tuple(where), ctl.presenter_height_m)


def _run(ctl: RobotController, start: np.ndarray, t0: float, t1: float, status: str, walk: np.ndarray,
         phases: list[str]) -> tuple[float, np.ndarray]:
    """Cycles from t0 to t1; every frame a Track2D of ``status`` (at the presenter's projection) and a
    Track3D of where she is; she walks at ``walk`` m/s from ``start``."""
    now, where = t0, start.copy()
    next_frame = t0
    while now < t1:
        if now >= next_frame - 1e-9:
            where = start + walk * (now - t0)
            pose = _seen(ctl, where)
            ctl.on_track3d(_estimate(where, now))
            ctl.on_track(schemas.Track2D(camera="cam1", frame_seq=0, sim_time=now, wall_time=0.0, x=pose.x,
                                         y=pose.y, h=pose.h, theta=0.0, covariance=[0.0] * 16, likelihood=0.9,
                                         status=status))
            next_frame += FRAME
        ctl.cycle(now)
        phases.append(ctl.phase)
        now += DT
    return now, where


def _in_front(ctl: RobotController) -> np.ndarray:
    """A floor point 4.5 m along the camera's line of sight: her neck then projects near the middle."""
    T = ctl.camera_T()
    p = T[:3, 3] + 4.5 * T[:3, 2] / np.linalg.norm(T[:3, 2][:2])
    return np.array([p[0], p[1], 0.0])


def _walk(ctl: RobotController) -> np.ndarray:
    """0.5 m/s to the camera's right, on the floor."""
    right = ctl.camera_T()[:3, 0].copy()
    right[2] = 0.0
    return 0.5 * right / np.linalg.norm(right)


def test_a_lost_track_follows_the_overhead_estimate_and_keeps_her_in_the_roi():
    ctl = _controller(follow_overhead_s=8.0)
    start = _in_front(ctl)
    _take(ctl, 1, 0.0)
    phases: list[str] = []
    now, where = _run(ctl, start, 0.0, 1.0, "tracking", np.zeros(3), phases)
    assert ctl.watchdog == "ok"
    # the track is lost (behind a flat, say) as she walks off to the right; a new take comes on
    _take(ctl, 2, now)
    ctl.pending_events.clear()
    phases.clear()
    hfov = ctl.hfov
    now, where = _run(ctl, where, now, now + 3.0, "lost", _walk(ctl), phases)
    assert ctl.watchdog == "overhead" and ctl.phase == "overhead"
    assert ctl.hfov == hfov  # the zoom held
    assert phases.count("overhead") > 0.8 * len(phases)
    assert ("watchdog", "no fresh tracking track: framing follows the overhead estimate") in ctl.pending_events
    pose = _seen(ctl, where)  # 1.5 m further right, still in (or at the edge of) the ROI
    u, v = pose.x / 640, pose.y / 480
    assert ROI[0] - 0.05 <= u <= ROI[2] + 0.05 and ROI[1] - 0.05 <= v <= ROI[3] + 0.05, (u, v)
    assert ctl.settle == "switching"  # a take never settles on the overhead estimate
    # the tracker has her again: framing on the track resumes, and the take settles
    now, where = _run(ctl, where, now, now + 1.5, "tracking", np.zeros(3), phases)
    assert ctl.watchdog == "ok" and ctl.settle == "settled"


@pytest.mark.parametrize("follow_overhead_s", [0.0, 1.0])
def test_without_following_or_after_follow_overhead_s_the_camera_holds_and_she_walks_out(follow_overhead_s):
    ctl = _controller(follow_overhead_s=follow_overhead_s)
    start = _in_front(ctl)
    _take(ctl, 1, 0.0)
    phases: list[str] = []
    now, where = _run(ctl, start, 0.0, 1.0, "tracking", np.zeros(3), phases)
    phases.clear()
    now, where = _run(ctl, where, now, now + 3.0, "lost", _walk(ctl), phases)
    assert ctl.watchdog == "holding" and ctl.phase == "holding"
    # follow_overhead_s counts from the last tracking frame, one frame before the loss
    assert phases.count("overhead") == pytest.approx(max(0.0, follow_overhead_s - FRAME) / DT, abs=2)
    u = _seen(ctl, where).x / 640
    assert u > ROI[2] + 0.1  # the camera stopped: she walked out of the ROI


def test_no_following_before_the_first_track():
    """At start-up there is no track to have lost: the camera waits for the handover's look_at and
    init instead of driving towards an estimate it never confirmed."""
    ctl = _controller(follow_overhead_s=8.0)
    start = _in_front(ctl)
    _take(ctl, 1, 0.0)
    ctl.on_track3d(_estimate(start, 0.0))
    for k in range(50):
        ctl.cycle(k * DT)
    assert ctl.watchdog == "holding" and ctl.phase == "holding"


@pytest.mark.parametrize("status", ["initializing", "too_small"])
def test_a_tracker_that_does_not_report_her_lost_holds(status):
    """Only a tracker that had her and lost her (lost, or stopped by the handover to re-initialise)
    lets the framing follow the overhead: a restarted tracker, initializing, holds the robot."""
    ctl = _controller(follow_overhead_s=8.0)
    start = _in_front(ctl)
    _take(ctl, 1, 0.0)
    phases: list[str] = []
    now, where = _run(ctl, start, 0.0, 1.0, "tracking", np.zeros(3), phases)
    now, where = _run(ctl, where, now, now + 1.0, status, _walk(ctl), phases)
    assert ctl.watchdog == "holding" and "overhead" not in phases


def test_a_silent_tracker_holds_even_with_a_fresh_overhead_estimate():
    """A tracker that stops publishing (dead, or its link) is a fault: the watchdog holds the robot;
    only a tracker that reports the track lost lets the framing follow the overhead estimate."""
    ctl = _controller(follow_overhead_s=8.0)
    start = _in_front(ctl)
    _take(ctl, 1, 0.0)
    phases: list[str] = []
    now, where = _run(ctl, start, 0.0, 1.0, "tracking", np.zeros(3), phases)
    walk = _walk(ctl)
    t_dead = now
    while now < t_dead + 2.0:  # only the overhead tracker speaks
        if round((now - t_dead) / DT) % 10 == 0:
            p = where + walk * (now - t_dead)
            ctl.on_track3d(_estimate(p, now))
        ctl.cycle(now)
        now += DT
    assert ctl.watchdog == "holding" and ctl.phase == "holding"
