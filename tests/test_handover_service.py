"""Handover service through real Zenoh sessions: lost camera → init from the overhead estimate,
presenter out of view → look_at to the controller, overhead lost too → face re-detection."""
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


@pytest.fixture
def handover(router, client_factory):
    studio = load_studio()
    cfg = ServiceConfig(name="handover", kind="handover", studio=studio,
                        zenoh=ZenohSettings(mode="client", connect=[router]))
    svc = Service(cfg, install_signals=False)
    h = Handover(svc, HandoverParams(retry_s=0.05))
    svc.subscribe(keys.TRACK3D, schemas.Track3D, h.on_track3d)
    svc.subscribe(keys.TRACK2D_ALL, schemas.Track2D, h.on_track2d)
    svc.subscribe(keys.ROBOT_STATE_ALL, schemas.RobotState, h.on_robot_state)
    t = threading.Thread(target=svc.run, args=(h.step, 0.02), daemon=True)
    t.start()
    user = client_factory()
    got: dict[str, list] = {"tracker": [], "control": [], "state": []}
    user.declare_subscriber(keys.tracker_command("cam1"), lambda s: got["tracker"].append(
        schemas.decode(schemas.TrackerCommand, s.payload.to_bytes())))
    user.declare_subscriber(keys.controller_command("rx160l"), lambda s: got["control"].append(
        schemas.decode(schemas.ControlCommand, s.payload.to_bytes())))
    user.declare_subscriber(keys.camera_state("cam1"), lambda s: got["state"].append(
        schemas.decode(schemas.CameraState, s.payload.to_bytes())))
    time.sleep(0.3)
    yield user, got, studio
    svc.close()
    t.join(2)


def _put(session, key, msg):
    session.put(key, schemas.encode(msg))


def _feed(user, presenter_xy, cam_pose7, track_status="lost", overhead_status="tracking", n=8):
    for i in range(n):
        _put(user, keys.TRACK3D, schemas.Track3D(frame_seq=i, sim_time=i * 0.04, wall_time=time.time(),
                                                 x=presenter_xy[0], y=presenter_xy[1], z=0.0, spread=[0.05] * 3,
                                                 likelihood=0.0 if overhead_status == "lost" else 0.8,
                                                 status=overhead_status))
        _put(user, keys.robot_state("rx160l"), schemas.RobotState(
            robot="rx160l", seq=i, sim_time=0, wall_time=time.time(), q=[0.0] * 6, qd=[0.0] * 6,
            flange_pose=cam_pose7, camera_pose=cam_pose7, zoom_hfov_deg=40.0, focus_m=4.0))
        _put(user, keys.track2d("cam1"), schemas.Track2D(
            camera="cam1", frame_seq=i, sim_time=0, wall_time=time.time(), x=0, y=0, h=0, theta=0,
            covariance=[0.0] * 16, likelihood=0.0, status=track_status))
        time.sleep(0.03)


def test_lost_camera_is_initialized_from_the_overhead_projection(handover):
    user, got, studio = handover
    pose = _look_at_pose7((0.0, -4.0, 1.6), (0.0, 0.0, 1.5))
    _feed(user, (0.3, 0.2), pose)
    assert wait_for(lambda: any(c.action == "init" for c in got["tracker"]), 5), got
    init = next(c for c in got["tracker"] if c.action == "init")
    want = project_presenter(pose7_matrix(pose), 40.0, 640, 480, (0.3, 0.2, 0.0), studio.presenter.height_m)
    assert init.x == pytest.approx(want.x, abs=1e-6) and init.y == pytest.approx(want.y, abs=1e-6)
    assert init.h == pytest.approx(want.h, abs=1e-6) and init.h > 20
    assert wait_for(lambda: any(s.state == "reinitializing" for s in got["state"]), 3)


def test_presenter_out_of_view_asks_the_controller_to_look(handover):
    user, got, _ = handover
    pose = _look_at_pose7((0.0, -4.0, 1.6), (-6.0, -2.0, 1.5))  # looking far to the side
    _feed(user, (1.0, 0.5), pose)
    assert wait_for(lambda: any(c.action == "look_at" for c in got["control"]), 5), got
    la = next(c for c in got["control"] if c.action == "look_at")
    assert la.target[:2] == pytest.approx([1.0, 0.5])
    assert not any(c.action == "init" for c in got["tracker"])


def test_overhead_lost_falls_back_to_face_detection(handover):
    user, got, _ = handover
    pose = _look_at_pose7((0.0, -4.0, 1.6), (0.0, 0.0, 1.5))
    _feed(user, (0.3, 0.2), pose, overhead_status="lost")
    assert wait_for(lambda: any(c.action == "redetect" for c in got["tracker"]), 5), got
    assert not any(c.action == "init" for c in got["tracker"])


def test_tracking_camera_is_left_alone(handover):
    user, got, _ = handover
    pose = _look_at_pose7((0.0, -4.0, 1.6), (0.0, 0.0, 1.5))
    _feed(user, (0.3, 0.2), pose, track_status="tracking")
    time.sleep(0.3)
    assert got["tracker"] == [] and got["control"] == []
