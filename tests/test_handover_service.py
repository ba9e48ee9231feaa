"""Handover service through real Zenoh sessions: lost camera → init from the overhead estimate,
presenter out of view → look_at to the controller, overhead lost too → face re-detection; wrong
locks and coasting caught; restarted trackers initialized; timers on frame (sim) time."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from middleware import keys, schemas
from middleware.config import ZenohSettings, load_studio
from middleware.service import Service, ServiceConfig
from services.handover.projection import project_presenter
from services.handover.service import Handover, HandoverParams, pose7_matrix
from tests.conftest import wait_for


def _look_at_pose7(cam_pos, target):
    c = np.asarray(cam_pos, float)
    z = np.asarray(target, float) - c
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)  # columns: optical axes in world
    from scipy.spatial.transform import Rotation

    return list(c) + list(Rotation.from_matrix(R).as_quat())


def test_pose7_matrix_round_trip():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    for _ in range(50):
        q = Rotation.random(random_state=rng.integers(1 << 30))
        p = list(rng.normal(size=3)) + list(q.as_quat())
        T = pose7_matrix(p)
        assert np.allclose(T[:3, :3], q.as_matrix(), atol=1e-12)
        assert np.allclose(T[:3, 3], p[:3])


def _running_handover(router, client_factory, **params):
    studio = load_studio()
    cfg = ServiceConfig(name="handover", kind="handover", studio=studio,
                        zenoh=ZenohSettings(mode="client", connect=[router]))
    svc = Service(cfg, install_signals=False)
    h = Handover(svc, HandoverParams(retry_s=0.05, redetect_after_s=0.1, **params))
    svc.subscribe(keys.TRACK3D, schemas.Track3D, h.on_track3d)
    svc.subscribe(keys.TRACK2D_ALL, schemas.Track2D, h.on_track2d)
    svc.subscribe(keys.ROBOT_STATE_ALL, schemas.RobotState, h.on_robot_state)
    t = threading.Thread(target=svc.run, args=(h.step, 0.02), daemon=True)
    t.start()
    user = client_factory()
    got: dict[str, list] = {"tracker": [], "control": [], "state": [], "events": []}
    user.declare_subscriber(keys.tracker_command("cam1"), lambda s: got["tracker"].append(
        schemas.decode(schemas.TrackerCommand, s.payload.to_bytes())))
    user.declare_subscriber(keys.controller_command("rx160l"), lambda s: got["control"].append(
        schemas.decode(schemas.ControlCommand, s.payload.to_bytes())))
    user.declare_subscriber(keys.camera_state("cam1"), lambda s: got["state"].append(
        schemas.decode(schemas.CameraState, s.payload.to_bytes())))
    user.declare_subscriber(keys.event("handover"), lambda s: got["events"].append(
        schemas.decode(schemas.Event, s.payload.to_bytes())))
    time.sleep(0.3)
    yield user, got, studio
    svc.close()
    t.join(2)


@pytest.fixture
def handover(router, client_factory):
    yield from _running_handover(router, client_factory)


# a surveyed set: a flat 2 m in front of the FRONT camera, right of its axis (x 0.1 to 0.7)
FLAT = {"name": "flat", "shape": "box", "centre": [0.4, -2.0, 0.0], "size": [0.6, 0.06, 2.2]}
BEHIND_FLAT, IN_THE_OPEN = (0.8, 0.2), (-0.8, 0.2)


@pytest.fixture
def surveyed(router, client_factory):
    yield from _running_handover(router, client_factory, set_pieces=[FLAT])


def _put(session, key, msg):
    session.put(key, schemas.encode(msg))


FRONT = ((0.0, -4.0, 1.6), (0.0, 0.0, 1.5))  # camera 4 m in front of the set, looking at it


class Feeder:
    """Scripted frames: overhead estimate, robot state and cam1's track at the same frame time."""

    def __init__(self, user, studio, cam_pose7, hfov=40.0, dt=0.04):
        self.user, self.pose7, self.hfov, self.dt = user, cam_pose7, hfov, dt
        self.height_m = studio.presenter.height_m
        self.k = 0

    def projected(self, xy):
        return project_presenter(pose7_matrix(self.pose7), self.hfov, 640, 480, (xy[0], xy[1], 0.0), self.height_m)

    def frame(self, presenter_xy, status="tracking", track=None, likelihood=0.8, sd_x=1.0,
              overhead_status="tracking", wall_sleep=0.03, identity=None):
        """One frame; ``track`` = (x, y, h) of cam1's track (default: on the projected presenter)."""
        k, t = self.k, self.k * self.dt
        self.k += 1
        _put(self.user, keys.TRACK3D, schemas.Track3D(
            frame_seq=k, sim_time=t, wall_time=time.time(), x=presenter_xy[0], y=presenter_xy[1], z=0.0,
            spread=[0.05] * 3, likelihood=0.0 if overhead_status == "lost" else 0.05, status=overhead_status))
        _put(self.user, keys.robot_state("rx160l"), schemas.RobotState(
            robot="rx160l", seq=k, sim_time=t, wall_time=time.time(), q=[0.0] * 6, qd=[0.0] * 6,
            flange_pose=self.pose7, camera_pose=self.pose7, zoom_hfov_deg=self.hfov, focus_m=4.0))
        if track is None:
            p = self.projected(presenter_xy)
            track = (p.x, p.y, p.h)
        if status == "initializing":
            track, likelihood = (0.0, 0.0, 0.0), 0.0
        cov = [0.0] * 16
        cov[0] = cov[5] = sd_x * sd_x
        _put(self.user, keys.track2d("cam1"), schemas.Track2D(
            camera="cam1", frame_seq=k, sim_time=t, wall_time=time.time(), x=track[0], y=track[1], h=track[2],
            theta=0.0, covariance=cov, likelihood=likelihood, status=status, identity=identity))
        time.sleep(wall_sleep)

    def frames(self, n, *a, **kw):
        for _ in range(n):
            self.frame(*a, **kw)


def _inits(got):
    return [c for c in got["tracker"] if c.action == "init"]


def test_lost_camera_is_initialized_from_the_overhead_projection(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(8, (0.3, 0.2), status="lost")
    assert wait_for(lambda: _inits(got), 5), got
    init = _inits(got)[0]
    want = f.projected((0.3, 0.2))
    assert init.x == pytest.approx(want.x, abs=1e-6) and init.y == pytest.approx(want.y, abs=1e-6)
    assert init.h == pytest.approx(want.h, abs=1e-6) and init.h > 20
    assert wait_for(lambda: any(s.state == "reinitializing" for s in got["state"]), 3)
    # the tracker takes the init and tracks the presenter: confirmed, tracking again
    f.frames(8, (0.3, 0.2))
    assert wait_for(lambda: any(s.state == "tracking" for s in got["state"]), 3), got["state"]
    ev = [e for e in got["events"] if e.kind == "reacquired" and e.camera == "cam1"]
    assert ev and ev[0].latency_ms is not None and ev[0].latency_ms == pytest.approx(
        (8 + 3) * 40.0, abs=2 * 40.0 + 1e-6)  # frame time since the loss, not wall time


def test_a_swap_reported_by_the_tracker_is_a_loss_naming_the_head_identity(handover):
    """A look-alike on her mark: the tracker's head-identity test reports lost (likelihood still
    high); the handover declares the loss, says why, and re-initializes at the projection."""
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, (0.3, 0.2), identity=0.97)
    assert wait_for(lambda: any(s.state == "tracking" for s in got["state"]), 3)
    f.frames(4, (0.3, 0.2), status="lost", likelihood=0.6, identity=0.31)
    assert wait_for(lambda: _inits(got), 5), got
    loss = [e for e in got["events"] if e.kind == "loss" and e.camera == "cam1"]
    assert loss and "head identity 0.31" in loss[0].reason and loss[0].data["identity"] == pytest.approx(0.31)


def test_restarted_tracker_coming_back_initializing_is_initialized(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, (0.3, 0.2))  # tracking the presenter
    assert not _inits(got)
    f.frames(6, (0.3, 0.2), status="initializing")  # killed, restarted: a fresh tracker
    assert wait_for(lambda: _inits(got), 5), got
    assert not any(c.action == "look_at" for c in got["control"])  # in view: the robot stays put


def test_presenter_out_of_view_asks_the_controller_to_look(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7((0.0, -4.0, 1.6), (-6.0, -2.0, 1.5)))  # looking far to the side
    f.frames(8, (1.0, 0.5), status="lost")
    assert wait_for(lambda: any(c.action == "look_at" for c in got["control"]), 5), got
    la = next(c for c in got["control"] if c.action == "look_at")
    assert la.target[:2] == pytest.approx([1.0, 0.5])
    assert not _inits(got)


def test_overhead_lost_falls_back_to_face_detection(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(8, (0.3, 0.2), status="lost", overhead_status="lost")
    assert wait_for(lambda: any(c.action == "redetect" for c in got["tracker"]), 5), got
    assert not _inits(got)


def test_tracking_camera_is_left_alone(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(25, (0.3, 0.2))
    time.sleep(0.3)
    assert got["tracker"] == [] and got["control"] == []


def test_wrong_lock_far_from_the_overhead_estimate_is_stopped_and_reinitialized(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, (0.3, 0.2))
    p = f.projected((0.3, 0.2))
    # the tracker slides onto something 2·h to the side, with a fine likelihood
    f.frames(6, (0.3, 0.2), track=(p.x + 2 * p.h, p.y, p.h), likelihood=0.75)
    assert wait_for(lambda: any(c.action == "stop" for c in got["tracker"]), 5), got
    f.frames(6, (0.3, 0.2), status="stopped")
    assert wait_for(lambda: _inits(got), 5), got
    assert _inits(got)[0].x == pytest.approx(p.x, abs=1e-6)
    loss = next(e for e in got["events"] if e.kind == "loss" and e.camera == "cam1")
    assert loss.data["cause"] == "off_projection" and "overhead estimate" in loss.reason


def test_coasting_tracker_is_declared_lost_at_once(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, (0.3, 0.2))
    p = f.projected((0.3, 0.2))
    for sd in (0.12 * p.h, 0.17 * p.h):  # fits refused: the filter coasts, the likelihood sags
        f.frame((0.3, 0.2), likelihood=0.35, sd_x=sd)
    assert wait_for(lambda: any(c.action == "stop" for c in got["tracker"]), 5), got
    loss = next(e for e in got["events"] if e.kind == "loss" and e.camera == "cam1")
    assert loss.data["cause"] == "coasting" and loss.sim_time == pytest.approx(11 * 0.04)


def test_retry_timer_runs_on_frame_time_not_wall_time(handover):
    user, got, studio = handover
    f = Feeder(user, studio, _look_at_pose7(*FRONT), dt=0.005)
    # 8 frames over 0.04 s of frame time but ~0.8 s of wall time: retry_s = 0.05 allows one init only
    f.frames(8, (0.3, 0.2), status="lost", wall_sleep=0.1)
    assert wait_for(lambda: _inits(got), 5)
    time.sleep(0.2)
    assert len(_inits(got)) == 1, got["tracker"]


def test_bad_monitor_params_name_the_key(router):
    from middleware.config import ConfigError

    cfg = ServiceConfig(name="handover", kind="handover", studio=load_studio(),
                        zenoh=ZenohSettings(mode="client", connect=[router]))
    with Service(cfg, install_signals=False) as svc:
        with pytest.raises(ConfigError, match=r"services\[handover\]\.params\.monitor"):
            Handover(svc, HandoverParams(monitor={"coast_frames": 0}))
        with pytest.raises(ConfigError, match=r"camera_loss"):
            Handover(svc, HandoverParams(camera_loss={"no_such": 1}))


def test_lockstep_handover_acks_each_frame_once_every_camera_is_decided(router, client_factory):
    """lockstep: frame k acknowledged after both cameras' tracks of k; a missing camera given up on
    after lockstep_wait_s."""
    studio = load_studio()
    cfg = ServiceConfig(name="handover", kind="handover", studio=studio,
                        zenoh=ZenohSettings(mode="client", connect=[router]))
    svc = Service(cfg, install_signals=False)
    h = Handover(svc, HandoverParams(lockstep=True, lockstep_wait_s=0.8))
    svc.subscribe(keys.TRACK2D_ALL, schemas.Track2D, h.on_track2d)
    t = threading.Thread(target=svc.run, args=(h.step, 0.02), daemon=True)
    t.start()
    user = client_factory()
    acks = []
    user.declare_subscriber(keys.lockstep_ack("handover"), lambda s: acks.append(
        schemas.decode(schemas.LockstepAck, s.payload.to_bytes()).seq))
    try:
        def track(cam, k):
            _put(user, keys.track2d(cam), schemas.Track2D(
                camera=cam, frame_seq=k, sim_time=k * 0.04, wall_time=time.time(), x=0.0, y=0.0, h=0.0,
                theta=0.0, covariance=[0.0] * 16, likelihood=0.0, status="initializing"))

        time.sleep(0.3)
        track("cam1", 0)
        time.sleep(0.3)
        assert acks == [], "acknowledged before cam2's track of frame 0"
        track("cam2", 0)
        assert wait_for(lambda: acks == [0], 3), acks
        track("cam2", 1)  # cam1's tracker is down: frame 1 is given up on after 0.8 s
        assert wait_for(lambda: acks == [0, 1], 3), acks
        assert svc.counters["lockstep_gave_up"] == 1
        track("cam1", 1)  # late: already acknowledged, no second ack
        time.sleep(0.3)
        assert acks == [0, 1]
    finally:
        svc.close()
        t.join(2)


def test_no_init_while_a_set_piece_hides_the_presenter_from_the_camera(surveyed):
    user, got, studio = surveyed
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    assert f.projected(BEHIND_FLAT).in_view  # in the picture, but behind the flat
    f.frames(10, BEHIND_FLAT, status="lost")
    assert wait_for(lambda: any(e.kind == "occluded" for e in got["events"]), 5), got["events"]
    ev = next(e for e in got["events"] if e.kind == "occluded")
    assert "flat" in ev.reason and ev.data["visible"] < 0.85
    assert not _inits(got)
    f.frames(6, IN_THE_OPEN, status="lost")  # he steps out: the init follows at once
    assert wait_for(lambda: _inits(got), 5), got["tracker"]
    assert _inits(got)[0].x == pytest.approx(f.projected(IN_THE_OPEN).x, abs=1e-6)


def test_no_init_while_the_presenter_walks_behind_a_set_piece_and_one_once_he_stops(surveyed):
    """In view now (0.78–0.89 of him past the flat's edge) but walking towards it at 1 m/s, 0.3 s
    from behind it: the init waits; standing at the same place, he is initialized."""
    user, got, studio = surveyed
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    for i in range(12):  # tracked walking right, so the overhead history has his velocity
        f.frame((-0.44 + 0.04 * i, 0.2))
    for i in range(3):
        f.frame((0.04 + 0.04 * i, 0.2), status="lost")
    assert wait_for(lambda: any(e.kind == "occluded" for e in got["events"]), 5), got["events"]
    ev = next(e for e in got["events"] if e.kind == "occluded")
    assert "walking behind flat" in ev.reason, ev.reason
    assert ev.data["visible"] >= 0.6 > ev.data["visible_ahead"], ev.data
    assert not _inits(got)
    f.frames(14, (0.12, 0.2), status="lost")  # he stops there: no velocity after 0.4 s, the init goes out
    assert wait_for(lambda: _inits(got), 5), got["events"]
    assert _inits(got)[0].x == pytest.approx(f.projected((0.12, 0.2)).x, abs=1e-6)


def test_coasting_in_full_view_is_reanchored_without_stopping_the_robot(surveyed):
    user, got, studio = surveyed
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, IN_THE_OPEN)
    p = f.projected(IN_THE_OPEN)
    for sd in (0.12 * p.h, 0.17 * p.h):  # the tracker coasts (its fits refused), he is in plain view
        f.frame(IN_THE_OPEN, likelihood=0.35, sd_x=sd)
    assert wait_for(lambda: _inits(got), 5), got["tracker"]
    assert not any(c.action == "stop" for c in got["tracker"])  # the track never stopped
    assert _inits(got)[0].x == pytest.approx(p.x, abs=1e-6) and "re-anchor" in _inits(got)[0].reason
    ev = next(e for e in got["events"] if e.kind == "reanchor")
    assert ev.data["cause"] == "coasting"
    assert not any(e.kind == "loss" for e in got["events"])
    f.frames(8, IN_THE_OPEN)  # the new lock is confirmed like any other
    assert wait_for(lambda: any(s.state == "tracking" for s in got["state"][-3:]), 3), got["state"]


def test_coasting_behind_a_set_piece_is_a_loss(surveyed):
    user, got, studio = surveyed
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(10, IN_THE_OPEN)
    p = f.projected(BEHIND_FLAT)
    for sd in (0.12 * p.h, 0.17 * p.h):  # he walked behind the flat: the same coasting is a loss
        f.frame(BEHIND_FLAT, likelihood=0.35, sd_x=sd)
    assert wait_for(lambda: any(c.action == "stop" for c in got["tracker"]), 5), got["tracker"]
    assert not _inits(got) and not any(e.kind == "reanchor" for e in got["events"])


def test_bad_set_piece_names_the_key():
    from middleware.config import ConfigError, validate

    with pytest.raises(ConfigError, match=r"set_pieces\[0\].*box needs a positive size"):
        validate(HandoverParams, {"set_pieces": [{"shape": "box", "centre": [0, 0, 0]}]},
                 "services[handover].params")


def test_a_presenter_partly_behind_a_set_piece_is_still_initialized(surveyed):
    """Standing with a shoulder behind the flat (~78 % of head and shoulders in sight, above
    init_min_visible) he is still to be framed: the init goes out."""
    user, got, studio = surveyed
    f = Feeder(user, studio, _look_at_pose7(*FRONT))
    f.frames(8, (0.12, 0.2), status="lost")
    assert wait_for(lambda: _inits(got), 5), got["events"]
    assert not any(e.kind == "occluded" for e in got["events"])
