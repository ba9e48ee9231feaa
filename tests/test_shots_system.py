"""System test: a shot taught through REST and recalled by the robot controller, every service a
real process on a real Zenoh bus.

`studio up` runs the sim (pybullet; the RX-160L built off its data sheet: `sim.perturb`), the
RX-160L's controller, the run-down and the REST API, once in lockstep and once in real time. The scenario
(tests/data/shot_recall_show.yaml) stands a textured poster 2.5 m in front of the camera. Through
REST the test stores two shots of it from the camera's newest frame and the robot's state — one
as it is, one with joints recorded before a re-homing of the robot (its stored joints no longer
reach the view, so only the image can bring the camera back) — jogs the robot away in manual
mode, and takes run-down scenes that name the shots. The controller returns to the stored joints,
servos on ESM from its camera frames and reports the take settled; the camera's true pose (the
sim's joints through the robot as built) must end at the pose the shot was taught from.
"""
from __future__ import annotations

import re
import time

import httpx
import numpy as np
import pytest

from bench.harness import PERTURB_DEFAULT, StudioRun
from bench.shot_recall_sim import _pose_err
from middleware.config import REPO_ROOT
from robot_models import kinematics as kin
from robot_sim.geometry import base_transform
from robot_sim.studio import built_model
from tests.conftest import api_client, running_studio

pytestmark = [pytest.mark.system, pytest.mark.slow]

TOKEN = "shot-recall-test-token-0123456789"
DATA = REPO_ROOT / "tests" / "data"
RUNDOWN = "shot_recall_show"
# The poster in the image at the taught pose, inset from its edges (the wall behind is not on its plane).
REGION = [80, 60, 478, 358]
# The operator's measure of the poster's distance: 10 cm more than its 2.5 m.
DEPTH_M = 2.6
# The re-homing: the stored joints of the second shot are this far (degrees) from those it was taught at.
REHOMED_DEG = np.array([1.0, -0.8, 0.6, 0.8, -1.0, 0.6])
# Accuracy of one recall against the taught pose. The bench's bar is a median of 1 mm and 0.1°;
# a single recall's position error has a tail of a few millimetres along the one motion the
# image barely shows (a sideways move cancelled by a turn), so one trial is held to 5 mm.
TOL_MM, TOL_DEG = 5.0, 0.1


@pytest.fixture(scope="module", params=["lockstep", "realtime"])
def studio(request):
    run = StudioRun(
        services=["sim", "controller_rx160l", "rundown", "api"], lockstep=request.param == "lockstep",
        scenario=str(DATA / "shot_recall_show.yaml"), seed=5, perturb=PERTURB_DEFAULT,
        studio_overrides={"rundown_file": str(DATA / "shot_recall_rundown.yaml")},
        # only cam1 is rendered; no tracker runs, so the controller waits for no Track2D
        params={"sim": {"cameras": ["cam1"], "truth_cameras": []},
                "controller_rx160l": {"track_wait_s": 0.02},
                # the run-down's settle deadline runs on the wall clock, and a lockstep sim on a
                # shared box runs slower than real time
                "rundown": {"take_first": False, "at_start": "resume", "settle_timeout_s": 600.0}},
        env={"STUDIO_API_TOKEN": TOKEN}, lockstep_timeout_s=10.0, robot_states="all")
    with running_studio(run):
        yield run


@pytest.fixture(scope="module")
def api(studio):
    with api_client(studio, TOKEN, timeout=20.0) as c:
        assert studio.wait_until(lambda: _robot_state(c) is not None, 120), studio.log_tail()
        yield c


@pytest.fixture(scope="module")
def taught(studio, api):
    """Both shots stored at the start pose; returns (joints taught at, true camera pose there)."""
    r = api.post("/shots", json={"id": "poster", "camera": "cam1", "name": "Poster", "region": REGION,
                                 "depth_m": DEPTH_M})
    assert r.status_code == 201, r.text
    q = np.asarray(r.json()["joints"])
    r = api.post("/shots", json={"id": "poster_rehomed", "camera": "cam1", "region": REGION, "depth_m": DEPTH_M,
                                 "joints": (q + np.radians(REHOMED_DEG)).tolist()})
    assert r.status_code == 201, r.text
    return q, true_camera(studio, q)


def _robot_state(c):
    try:
        r = c.get("/robots/rx160l")
    except httpx.HTTPError:
        return None
    return r.json().get("state") if r.status_code == 200 else None


def true_camera(studio, q) -> np.ndarray:
    """World pose of cam1 at joints q on the robot as the sim built it (truth, for judging only)."""
    st = studio.studio
    i, r = next((i, r) for i, r in enumerate(st.robots) if r.id == "rx160l")
    model = kin.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
    true = built_model(model, st.sim.perturb, i)
    return base_transform(r.base.xyz, r.base.yaw_deg) @ kin.fk_camera(true, np.asarray(q, float)[None])[0]


def _settled(studio, shot, after):
    return next((e for e in studio.events_of("settle", "controller_rx160l")
                 if e.sim_time is not None and e.sim_time > after and f"shot {shot} recalled" in e.reason), None)


def _failed(studio, after):
    return [e.reason for e in studio.events_of("settle_failed", "controller_rx160l")
            if e.sim_time is not None and e.sim_time > after]


def _still(studio, t_after, seconds=0.2):
    """The robot's newest state once it has stood still for ``seconds`` of sim time after t_after."""
    rows = [r.msg for r in studio.robot_state.get("rx160l", []) if r.msg.sim_time > t_after]
    if not rows or rows[-1].sim_time - rows[0].sim_time < seconds:
        return None
    tail = [m for m in rows if m.sim_time >= rows[-1].sim_time - seconds]
    return rows[-1] if all(np.max(np.abs(m.qd)) < 1e-4 for m in tail) else None


def _arrived(studio, q, t0):
    """Sim time the robot first stood at joints q after t0 (the kinematic return's end)."""
    return next((r.msg.sim_time for r in studio.robot_state.get("rx160l", []) if r.msg.sim_time > t0
                 and np.max(np.abs(np.asarray(r.msg.q) - q)) < 1e-4), float("nan"))


def _recall(studio, api, scene, shot):
    t0 = studio.sim_time
    r = api.post(f"/rundowns/{RUNDOWN}/take", json={"scene_id": scene})
    assert r.status_code == 200, r.text
    assert studio.wait_until(lambda: _settled(studio, shot, t0) or _failed(studio, t0), 300), studio.log_tail()
    assert not _failed(studio, t0), _failed(studio, t0)
    ev = _settled(studio, shot, t0)
    m = re.search(r"image error ([0-9.]+) px RMS after (\d+) servo steps", ev.reason)
    assert m, ev.reason
    end = studio.wait_until(lambda: _still(studio, ev.sim_time), 120)
    assert end is not None, "the robot did not stand still after the recall"
    assert studio.wait_until(lambda: any(c.msg.settle == "settled" and c.msg.scene_id == scene
                                         and c.msg.phase == "recall" for c in studio.controller_state["rx160l"][-5:]),
                             30), "the controller does not report the take settled"

    def onair_settled():
        body = api.get("/onair").json()
        return body["on_air"]["scene_id"] == scene and body["cameras"]["cam1"]["state"] == "settled"

    assert studio.wait_until(onair_settled, 30), api.get("/onair").json()     # what the operator sees
    return ev, float(m.group(1)), int(m.group(2)), end, t0


def test_1_taught_shots_are_stored_with_the_robots_state(studio, api, taught):
    q, _ = taught
    state = _robot_state(api)
    np.testing.assert_allclose(q, state["q"], atol=1e-6)      # the joints: the robot's, standing still
    got = api.get("/shots", params={"camera": "cam1"}).json()
    assert [s["id"] for s in got] == ["poster", "poster_rehomed"]
    assert all(s["region"] == REGION and s["width"] == 640 and abs(s["zoom_hfov_deg"] - 40.0) < 1e-6 for s in got)


def test_2_displaced_robot_recalls_the_shot(studio, api, taught):
    q_ref, T_ref = taught
    assert api.put("/robots/rx160l/mode", params={"wait": 10}, json={"mode": "manual"}).status_code == 200
    t0 = studio.sim_time

    def zoomed_away():
        rows = studio.robot_state.get("rx160l", [])
        return bool(rows) and abs(rows[-1].msg.zoom_hfov_deg - 40.0) > 3.0

    # the operator jogs away for a second of sim time, and on until the lens is well off the shot's
    # zoom: each jog lasts jog_timeout_s, and on a loaded box the next one may come later than that
    deadline = time.monotonic() + 60.0
    while (studio.sim_time < t0 + 1.0 or not zoomed_away()) and time.monotonic() < deadline:
        r = api.post("/robots/rx160l/jog", json={"x": 0.4, "pan": 0.5, "tilt": -0.3, "zoom": 0.6})
        assert r.status_code in (200, 202), r.text
        time.sleep(0.05)
    assert api.put("/robots/rx160l/mode", params={"wait": 10}, json={"mode": "auto"}).status_code == 200
    away = studio.wait_until(lambda: _still(studio, t0 + 1.0), 120)
    assert away is not None
    mm0, deg0 = _pose_err(true_camera(studio, away.q), T_ref)
    assert mm0 > 50 or deg0 > 3, f"the jog moved the camera only {mm0:.1f} mm, {deg0:.2f} deg"
    assert abs(away.zoom_hfov_deg - 40.0) > 2.0, away.zoom_hfov_deg
    ev, px, steps, end, t_take = _recall(studio, api, "poster", "poster")
    mm, deg = _pose_err(true_camera(studio, end.q), T_ref)
    servo_s = ev.sim_time - _arrived(studio, q_ref, t_take)
    print(f"recall from {mm0:.0f} mm / {deg0:.1f} deg / zoom {away.zoom_hfov_deg:.1f} deg away: settled "
          f"{ev.sim_time - t_take:.2f} s sim after the take ({servo_s:.2f} s after the kinematic return), "
          f"{steps} servo steps, image {px:.3f} px, pose error {mm:.2f} mm {deg:.3f} deg")
    assert px <= 0.5 and mm < TOL_MM and deg < TOL_DEG
    assert abs(end.zoom_hfov_deg - 40.0) < 0.05      # the lens back at the shot's zoom


def test_3_stale_joints_are_corrected_by_the_image(studio, api, taught):
    q_ref, T_ref = taught
    q_stored = q_ref + np.radians(REHOMED_DEG)
    kin_mm, kin_deg = _pose_err(true_camera(studio, q_stored), T_ref)
    assert kin_mm > 3 * TOL_MM and kin_deg > 3 * TOL_DEG     # the stored joints alone miss the view
    ev, px, steps, end, t_take = _recall(studio, api, "poster_rehomed", "poster_rehomed")
    mm, deg = _pose_err(true_camera(studio, end.q), T_ref)
    print(f"recall with re-homed joints (kinematic return {kin_mm:.1f} mm / {kin_deg:.2f} deg off): settled "
          f"{ev.sim_time - t_take:.2f} s sim after the take ({ev.sim_time - _arrived(studio, q_stored, t_take):.2f} s "
          f"after the kinematic return), {steps} servo steps, image {px:.3f} px, "
          f"pose error {mm:.2f} mm {deg:.3f} deg")
    assert steps >= 1 and px <= 0.5
    assert mm < TOL_MM and deg < TOL_DEG
    assert np.max(np.abs(np.asarray(end.q) - q_stored)) > np.radians(0.1)   # it servoed away from the stored joints


def test_4_a_scene_without_a_shot_ends_the_recall(studio, api):
    t0 = studio.sim_time
    r = api.post(f"/rundowns/{RUNDOWN}/take", json={"scene_id": "presenter"})
    assert r.status_code == 200, r.text
    # the controller drops the recall (and its frames) and holds for want of a presenter track
    assert studio.wait_until(lambda: any(c.msg.scene_id == "presenter" and c.msg.sim_time > t0
                                         and c.msg.phase not in ("recall", "")
                                         for c in studio.controller_state["rx160l"][-5:]), 60), \
        [(c.msg.scene_id, c.msg.phase) for c in studio.controller_state["rx160l"][-5:]]
    t1 = studio.sim_time
    assert studio.wait_sim_time(t1 + 1.0, 60), "the studio stopped after the scene change"
