"""Latency-true lockstep (services/robot_controller/latency.py and RobotController.schedule): a
track of frame k takes effect in the controller's 4 ms cycles at t_k + L, not before; the cycles
before it run on the previous track; a latency above a frame period lands it in a later interval.
Unit tier: no Zenoh, no simulator."""
from __future__ import annotations

import math

import numpy as np
import pytest

from middleware import schemas
from middleware.config import ConfigError, load_studio, validate
from services.robot_controller import latency
from services.robot_controller.service import CYCLE_S, ControllerParams, RobotController

FPS = 25
W, H = 640, 480
ROI = [0.4, 0.3, 0.6, 0.6]


def _cycles(k: int) -> list[float]:
    """The sim times of frame interval k's ten 4 ms cycles."""
    return [k / FPS + i * CYCLE_S for i in range(int(round(1 / FPS / CYCLE_S)))]


@pytest.mark.parametrize("L, k_lands, i_lands", [(0.06, 6, 5), (0.0, 5, 0), (0.012, 5, 3), (0.1, 7, 5)])
def test_in_flight_track_is_released_at_the_first_cycle_at_or_after_its_due_time(L, k_lands, i_lands):
    q = latency.InFlight()
    k = 5
    assert q.push("track5", k / FPS, L) == pytest.approx(k / FPS + L)
    released = None
    for kk in range(k, k + 4):
        for i, t in enumerate(_cycles(kk)):
            got = q.pop_due(t)
            if got:
                assert released is None and got == ["track5"]
                released = (kk, i, t)
    assert released is not None
    assert released[:2] == (k_lands, i_lands)
    assert released[2] >= k / FPS + L - 1e-9 and released[2] - CYCLE_S < k / FPS + L


def test_in_flight_releases_in_due_order_and_refuses_a_bad_latency():
    q = latency.InFlight()
    q.push("late", 0.0, 0.2)
    q.push("early", 0.04, 0.01)
    q.push("tie", 0.04, 0.01)
    assert q.pop_due(0.049) == []
    assert q.pop_due(0.05) == ["early", "tie"]
    assert len(q) == 1
    q.clear()
    assert q.pop_due(10.0) == []
    for bad in (-0.01, math.nan, math.inf):
        with pytest.raises(ValueError):
            q.push("x", 0.0, bad)


def test_measured_latency_is_arrival_minus_publication_plus_compute():
    assert latency.measured_latency(100.050, 100.010, 0.001) == pytest.approx(0.041)
    assert latency.measured_latency(100.000, 100.010, 0.001) == pytest.approx(0.001)  # clocks: never negative
    assert latency.measured_latency(100.0, 0.0, 0.001) is None  # no stamp


@pytest.mark.parametrize("value", [-0.1, "fast", 9.0])
def test_bad_latency_config_names_the_key(value):
    with pytest.raises(ConfigError, match=r"services\[c\]\.params: latency"):
        validate(ControllerParams, {"robot": "rx160l", "latency": value}, "services[c].params")


# ------------------------------------------------------------------ RobotController.schedule

def _controller() -> RobotController:
    studio = load_studio()
    ctl = RobotController(studio, studio.robot("rx160l"), validate(ControllerParams, {"robot": "rx160l"}, "test"))
    ctl.on_robot_state(schemas.RobotState(
        robot="rx160l", seq=0, sim_time=0.0, wall_time=0.0, q=ctl.m.home_q.tolist(), qd=[0.0] * 6,
        flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0], zoom_hfov_deg=40.0, focus_m=3.5))
    ctl.on_scene(schemas.ActiveScene(
        rundown_id="t", scene_id="s", scene_name="s", index=0, take_id=1, taken_wall=0.0, transition_s=1.0,
        cameras={"cam1": schemas.CameraScene(roi=ROI, target_height=0.2)}), 0.0)
    return ctl


def _track(k: int, u: float) -> schemas.Track2D:
    return schemas.Track2D(camera="cam1", frame_seq=k, sim_time=k / FPS, wall_time=0.0, x=u * W, y=0.45 * H,
                           h=0.2 * H, theta=0.0, covariance=[0.0] * 16, likelihood=1.0, status="tracking",
                           width=W, height=H)


def test_a_track_with_60ms_latency_acts_from_t_k_plus_60ms_and_not_before():
    """The presenter is still, inside the ROI, for frames 0–4 (no motion); frame 5's track shows him
    far right of the ROI, with L = 60 ms at 25 fps: every cycle before t_5 + 60 ms = 0.26 s (the whole
    of interval 5, the first half of interval 6) runs on frame 4's track and holds the robot; from
    0.26 s the controller frames frame 5's track and the robot turns."""
    ctl = _controller()
    L = 0.06
    log: list[tuple[float, int, float]] = []  # (cycle time, frame of the track in use, fastest joint)
    for k in range(9):
        ctl.schedule(_track(k, 0.5 if k < 5 else 0.9), L)
        for t in _cycles(k):
            sp = ctl.cycle(t)
            log.append((t, round(ctl.track.stamp * FPS) if ctl.track else -1, float(np.max(np.abs(sp.dq)))))
    due = 5 / FPS + L
    before = [e for e in log if 4 / FPS + L <= e[0] < due - 1e-9]
    after = [e for e in log if e[0] >= due - 1e-9]
    assert before and all(frame == 4 for _, frame, _ in before)
    assert all(speed == 0.0 for _, _, speed in log if _ < due - 1e-9), "moved before the track arrived"
    assert after[0][1] == 5 and after[0][0] == pytest.approx(due)
    assert max(speed for _, _, speed in after) > math.radians(0.5), "no reaction to the arrived track"
    assert ctl.late_inputs == 0


def test_zero_latency_acts_in_the_frames_own_interval_and_a_late_track_is_counted():
    ctl = _controller()
    moving = []
    for k in range(8):
        ctl.schedule(_track(k, 0.5 if k < 5 else 0.9), 0.0)
        moving += [t for t in _cycles(k) if np.max(np.abs(ctl.cycle(t).dq)) > 0]
    assert 5 / FPS <= moving[0] < 6 / FPS  # frame 5's own interval, as in the zero-latency lockstep
    ctl.schedule(_track(7, 0.7), 0.01)  # due before the cycles already run: late, used at the next
    assert ctl.late_inputs == 1
    ctl.cycle(8 / FPS)
    assert round(ctl.track.stamp * FPS) == 7 and ctl.track.x == pytest.approx(0.7 * W)


def _track3d(k: int, x: float) -> schemas.Track3D:
    return schemas.Track3D(frame_seq=k, sim_time=k / FPS, wall_time=0.0, x=x, y=2.0, z=0.0, spread=[0.05] * 3,
                           likelihood=1.0, status="tracking")


def test_a_track_released_after_a_newer_one_is_dropped_and_a_restarted_clock_is_taken():
    """Frame 3's tracks had the longer latency and come due after frame 4's: the controller keeps
    frame 4's (the latest), for the camera's track and the overhead position alike, and counts the
    dropped ones; a track from a clock that went back by more than a second is a new clock's."""
    ctl = _controller()
    ctl.schedule(_track(3, 0.5), 0.10)
    ctl.schedule(_track(4, 0.6), 0.01)
    ctl.schedule(_track3d(3, 1.0), 0.10)
    ctl.schedule(_track3d(4, 1.2), 0.01)
    for k in range(3, 8):
        for t in _cycles(k):
            ctl.cycle(t)
    assert round(ctl.track.stamp * FPS) == 4 and ctl.track.x == pytest.approx(0.6 * W)
    assert ctl.presenter_stamp == pytest.approx(4 / FPS) and ctl.presenter[0] == pytest.approx(1.2)
    assert ctl.older_inputs == 2
    ctl.on_track(_track(4, 0.55))  # the same frame again is not older
    assert ctl.track.x == pytest.approx(0.55 * W)
    later = _track(60, 0.5)
    ctl.on_track(later)
    ctl.on_track(_track(2, 0.4))  # 2.32 s back: a restarted sim
    assert round(ctl.track.stamp * FPS) == 2 and ctl.older_inputs == 2


def test_a_handover_look_at_acts_at_its_frames_time_plus_latency_and_a_refusal_is_reported():
    ctl = _controller()
    T0 = ctl.camera_T()
    a = math.atan2(T0[1, 2], T0[0, 2]) + math.radians(20.0)
    target = (T0[:3, 3] + 3.0 * np.array([math.cos(a), math.sin(a), 0.0])).tolist()
    look = schemas.ControlCommand(robot="rx160l", action="look_at", target=target, source_sim_time=0.2)
    ctl.schedule(look, 0.05, look.source_sim_time)
    for t in _cycles(5) + _cycles(6):
        ctl.cycle(t)
        assert (ctl.look is not None) == (t >= 0.25 - 1e-9), t
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="estop"), 0.3)
    ctl.schedule(look, 0.0, 0.3)  # refused (e-stop latched): an Event, never an exception out of the cycle
    ctl.cycle(0.3)
    refused = [e for e in ctl.pending_events if e[0] == "refused"]
    assert refused and refused[-1][2]["code"] == "estop"


def test_the_focus_follows_the_overhead_while_the_watchdog_holds_for_want_of_a_track():
    """Her camera track is lost (the robot holds: no fresh tracking track) while the overhead still
    places her: the focus moves to her distance (face at the default height, no track has shown
    it) instead of staying where it was."""
    ctl = _controller()
    cam = ctl.camera_T()[:3, 3]
    her = cam[:2] + np.array([2.0, 1.5])  # 2.5 m away on the floor
    for k in range(25):
        ctl.schedule(schemas.Track2D(camera="cam1", frame_seq=k, sim_time=k / FPS, wall_time=0.0, x=0.5 * W,
                                     y=0.45 * H, h=0.2 * H, theta=0.0, covariance=[0.0] * 16, likelihood=0.0,
                                     status="lost", width=W, height=H), 0.0)
        ctl.schedule(schemas.Track3D(frame_seq=k, sim_time=k / FPS, wall_time=0.0, x=float(her[0]), y=float(her[1]),
                                     z=0.0, spread=[0.05] * 3, likelihood=1.0, status="tracking"), 0.0)
        for t in _cycles(k):
            ctl.cycle(t)
    assert ctl.phase == "holding"
    want = float(np.linalg.norm(np.array([her[0], her[1], 1.6]) - ctl.camera_T()[:3, 3]))
    assert ctl.focus == pytest.approx(want, rel=0.01)
