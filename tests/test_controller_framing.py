"""ROI framing law (services/robot_controller/framing.py): deadband, balance speeds, hold-angle
phases, latency compensation, zoom/focus, and closed loops through the real kinematics and ruckig.

The closed loops use a pinhole camera on the robot's own forward kinematics as the "tracker": the
presenter's neck point is projected every 40 ms (25 Hz) and delivered after a latency; no
simulator is needed for the algorithm (STYLE.md §2).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from robot_models import kinematics as K
from services.robot_controller import framing as F
from services.robot_controller.trajectory import CYCLE_S, JointTrajectory

W, H = 640, 480
BASES = {"RX160L": ((-1.0, -3.6, 0.0), 90.0), "RX90": ((1.4, -3.0, 0.6), 90.0)}  # deploy/studio.yaml


def _track(u: float, v: float, vx: float = 0.0, vy: float = 0.0, stamp: float = 0.0, h: float = 80.0):
    return F.TrackSample(x=u * W, y=v * H, h=h, vx=vx, vy=vy, stamp=stamp, width=W, height=H)


def _home_camera(name="RX160L"):
    m = K.model(name)
    base_T = K.base_transform(*BASES[name])
    return m, base_T, base_T @ K.fk(m, m.home_q)["camera_optical"]


class Loop:
    """Robot + trajectory + framing law + zoom law, with a pinhole 'tracker' of a scripted presenter."""

    def __init__(self, name: str, scene: F.SceneFraming, presenter, *, latency=0.08, noise_px=0.0,
                 hfov=40.0, seed=0, params=F.FramingParams()):
        self.m = K.model(name)
        self.base_T = K.base_transform(*BASES[name])
        self.scene, self.presenter = scene, presenter
        self.law = F.FramingLaw(params)
        self.law.set_scene(scene)
        self.zoom = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0))
        self.mapper = F.MotionMapper(self.m, self.base_T)
        self.traj = JointTrajectory(self.m)
        self.traj.reset(self.m.home_q)
        self.z_ref = (self.base_T @ K.fk(self.m, self.m.home_q)["flange"])[2, 3]
        self.latency, self.noise, self.hfov = latency, noise_px, hfov
        self.rng = np.random.default_rng(seed)
        self.pending, self.track, self.prev = [], None, None
        self.t = 0.0
        self.frames = []  # (t, u, v, inside) per camera frame
        self.cycles = []  # (t, phase, axes, dq)

    def camera(self) -> np.ndarray:
        return self.base_T @ K.fk(self.m, self.traj.q)["camera_optical"]

    def _shoot(self, Tc):
        P = self.presenter(self.t)
        Xc = np.linalg.inv(Tc) @ np.append(P, 1.0)
        f = (W / 2) / math.tan(math.radians(self.hfov) / 2)
        x = f * Xc[0] / Xc[2] + W / 2 + self.rng.normal(0, self.noise) if self.noise else f * Xc[0] / Xc[2] + W / 2
        y = f * Xc[1] / Xc[2] + H / 2 + (self.rng.normal(0, self.noise) if self.noise else 0.0)
        vx, vy = ((x - self.prev[0]) * 25.0, (y - self.prev[1]) * 25.0) if self.prev else (0.0, 0.0)
        self.prev = (x, y)
        x0, y0, x1, y1 = self.scene.roi
        self.frames.append((self.t, x / W, y / H, x0 <= x / W <= x1 and y0 <= y / H <= y1))
        tr = F.TrackSample(x, y, f * 0.27 / Xc[2], vx, vy, self.t, W, H)
        self.pending.append((self.t + self.latency, tr, (Tc, self.hfov)))  # the camera at the frame time

    def run(self, seconds: float):
        n = int(round(seconds / CYCLE_S))
        for _ in range(n):
            Tc = self.camera()
            if round(self.t / CYCLE_S) % 10 == 0:  # 25 Hz frames
                self._shoot(Tc)
            while self.pending and self.pending[0][0] <= self.t + 1e-9:
                _, self.track, self.frame_cam = self.pending.pop(0)
            if self.track is None:
                self.traj.step_stop()
            else:
                out = self.law.update(self.track, Tc, self.t, self.hfov, self.presenter(self.t), self.frame_cam)
                zo = self.zoom.update(self.track, self.scene, self.hfov, CYCLE_S, Tc[:3, 3],
                                      self.presenter(self.t), out.inside_roi)
                self.hfov = zo.hfov_deg
                dq, _ = self.mapper.joint_velocity(self.traj.q, out.axes, self.z_ref)
                self.traj.step_velocity(dq)
                self.cycles.append((self.t, out.phase, out.axes, dq.copy(), out.viewing_angle_error_deg))
            self.t += CYCLE_S
        return self


def _presenter_at_image_point(name: str, u: float, v: float, dist: float = 3.5) -> np.ndarray:
    """A world point that projects to normalized (u, v) of the home camera at 40° hfov."""
    _, _, Tc = _home_camera(name)
    f = (W / 2) / math.tan(math.radians(40.0) / 2)
    ray = np.array([(u * W - W / 2) / f, (v * H - H / 2) / f, 1.0])
    return (Tc @ np.append(ray * dist, 1.0))[:3]


# ------------------------------------------------------------------------------------ deadband

@pytest.mark.parametrize("name", ["RX160L", "RX90"])
def test_still_presenter_inside_roi_causes_no_motion(name):
    scene = F.SceneFraming(roi=(0.35, 0.3, 0.65, 0.6), target_height=80 / H)
    P = _presenter_at_image_point(name, 0.5, 0.45)
    loop = Loop(name, scene, lambda t: P, noise_px=1.5).run(4.0)
    assert all(phase == "idle" for _, phase, *_ in loop.cycles)
    assert all(np.all(dq == 0.0) for *_, dq, _ in loop.cycles)
    np.testing.assert_array_equal(loop.traj.q, loop.m.home_q)


def test_presenter_outside_roi_is_framed_then_motion_stops_without_hunting():
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.17)
    P = _presenter_at_image_point("RX160L", 0.85, 0.7)  # right of and below the ROI
    loop = Loop("RX160L", scene, lambda t: P, noise_px=1.5).run(8.0)
    inside_from = next(t for t, u, v, ins in loop.frames if ins)
    assert inside_from < 2.0
    assert all(ins for t, u, v, ins in loop.frames if t > inside_from + 0.5)  # stays in the ROI
    moving = [np.any(dq != 0.0) for *_, dq, _ in loop.cycles]
    starts = sum(1 for a, b in zip(moving, moving[1:]) if b and not a)
    assert starts <= 2, f"the camera restarted {starts} times: hunting"
    assert not any(moving[-int(3.0 / CYCLE_S):]), "still moving 5 s after the presenter stopped"


# --------------------------------------------------------------------------- balance speeds

def test_speed_proportional_to_distance_and_limited_by_balance():
    _, _, Tc = _home_camera()
    p = F.FramingParams()

    def pan_at(u, balance=50.0):
        law = F.FramingLaw(p)
        law.set_scene(F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2,
                                     balance={"x": 50, "y": 50, "pan": balance, "tilt": 50}))
        return law.update(_track(u, 0.45), Tc, 0.0, 40.0).axes.pan

    aim = 0.6 - p.hysteresis * 0.1  # a moving axis aims inside the ROI edge
    d1, d2 = 0.62 - aim, 0.64 - aim
    assert pan_at(0.64) / pan_at(0.62) == pytest.approx(d2 / d1, rel=0.02)  # proportional
    assert pan_at(0.62) < 0  # presenter right of the ROI: turn right (clockwise)
    assert pan_at(0.99) == pytest.approx(-0.5 * p.pan_max_rad_s)  # capped at the 50 % balance speed
    assert pan_at(0.99, balance=20.0) == pytest.approx(-0.2 * p.pan_max_rad_s)
    assert pan_at(0.99, balance=0.0) == 0.0
    assert pan_at(0.5) == 0.0  # inside: exactly zero


def test_truck_direction_caps_and_signed_balance():
    _, _, Tc = _home_camera()  # looks along world +Y: its right is world +X
    p = F.FramingParams()
    for bx, sign in ((50.0, 1.0), (-50.0, -1.0)):
        law = F.FramingLaw(p)
        law.set_scene(F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2,
                                     balance={"x": bx, "y": 50, "pan": 50, "tilt": 50}))
        a = law.update(_track(0.99, 0.45), Tc, 0.0, 40.0).axes
        assert sign * a.x > 0  # truck right (world +X), reversed by a negative balance
        assert abs(a.x) <= 0.5 * p.x_max_mps + 1e-12
        assert abs(a.y) < 1e-9
    law = F.FramingLaw(p)
    law.set_scene(F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2))
    a = law.update(_track(0.5, 0.9), Tc, 0.0, 40.0).axes  # below the ROI
    assert a.tilt < 0 and a.pan == 0.0 and a.x == 0.0  # tilt down only


def test_scene_validation_names_the_bad_field():
    with pytest.raises(F.FramingError, match="roi"):
        F.SceneFraming(roi=(0.6, 0.3, 0.4, 0.6), target_height=0.2)
    with pytest.raises(F.FramingError, match="balance.pan"):
        F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2,
                       balance={"x": 50, "y": 50, "pan": 150, "tilt": 50})
    with pytest.raises(F.FramingError, match="set_scene"):
        F.FramingLaw().update(_track(0.5, 0.5), np.eye(4), 0.0, 40.0)


# --------------------------------------------------------------------- latency compensation

def _yawed(T: np.ndarray, angle: float) -> np.ndarray:
    """``T`` turned by ``angle`` about the world vertical through its own origin (a pure pan)."""
    c, s_ = math.cos(angle), math.sin(angle)
    out = T.copy()
    out[:3, :3] = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ T[:3, :3]
    return out


def _pixel(Tc: np.ndarray, P: np.ndarray, hfov: float = 40.0) -> tuple[float, float]:
    Xc = np.linalg.inv(Tc) @ np.append(P, 1.0)
    f = (W / 2) / math.tan(math.radians(hfov) / 2)
    return f * Xc[0] / Xc[2] + W / 2, f * Xc[1] / Xc[2] + H / 2


@pytest.mark.parametrize("camera_rate", [0.0, 0.5, -0.4])
def test_latency_compensation_uses_world_bearing_not_the_cameras_own_motion(camera_rate):
    """Safety finding (a): the presenter walks round the camera at 0.2 rad/s while the camera pans at
    its own rate. The law's presenter rate (its feed-forward) is the presenter's 0.2 rad/s whatever the
    camera does; the track's image velocity (here deliberately wrong) is not used; the predicted point
    is where the presenter is at ``now`` in the camera as it is at ``now``."""
    _, _, T0 = _home_camera()
    c = T0[:3, 3]
    d0 = T0[:3, 2] * np.array([1.0, 1.0, 0.0])
    d0 /= np.linalg.norm(d0)
    w_presenter = 0.2

    def presenter(t):
        a = w_presenter * t
        return c + 3.5 * (_yawed(np.eye(4), a)[:3, :3] @ d0) + np.array([0.0, 0.0, -0.3])

    law = F.FramingLaw()
    law.set_scene(F.SceneFraming(roi=(0.0, 0.0, 1.0, 1.0), target_height=0.2))  # never leaves: ff only
    for k in range(40):  # 1.6 s of 25 Hz tracks
        t = k * 0.04
        Tk = _yawed(T0, camera_rate * t)
        x, y = _pixel(Tk, presenter(t))
        tr = F.TrackSample(x=x, y=y, h=80.0, vx=-500.0, vy=300.0, stamp=t, width=W, height=H)
        law.update(tr, Tk, t, 40.0, frame_camera=(Tk, 40.0))
    assert law.bearing.rate[0] == pytest.approx(w_presenter, abs=0.01)
    assert abs(law.bearing.rate[1]) < 0.01
    # 80 ms after the last frame, the camera has turned on by its own rate
    t_now = 39 * 0.04 + 0.08
    T_now = _yawed(T0, camera_rate * t_now)
    u, v = law.predict_point(tr, t_now, T_now, 40.0)
    x, y = _pixel(T_now, presenter(t_now))
    assert (u, v) == pytest.approx((x / W, y / H), abs=0.003)
    # never extrapolated backwards, nor further than max_extrapolation_s
    assert law.predict_point(tr, 0.0, T_now, 40.0) == pytest.approx(
        law.predict_point(tr, 39 * 0.04, T_now, 40.0))
    far = law.predict_point(tr, 100.0, T_now, 40.0)
    assert far == pytest.approx(law.predict_point(tr, 39 * 0.04 + law.p.max_extrapolation_s, T_now, 40.0))


def test_feed_forward_does_not_feed_back_on_the_cameras_own_rotation():
    """A presenter standing still while the camera turns (e.g. after a look-at) gives no
    presenter rate: the commanded pan is only the proportional term towards the ROI."""
    _, _, T0 = _home_camera()
    P = _presenter_at_image_point("RX160L", 0.5, 0.45)
    law = F.FramingLaw()
    law.set_scene(F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2))
    for k in range(25):
        t = k * 0.04
        Tk = _yawed(T0, 0.6 * t)  # the camera pans left at 0.6 rad/s
        x, y = _pixel(Tk, P)
        out = law.update(F.TrackSample(x=x, y=y, h=80.0, vx=0.0, vy=0.0, stamp=t, width=W, height=H),
                         Tk, t, 40.0, frame_camera=(Tk, 40.0))
    assert abs(law.bearing.rate[0]) < 0.01 and abs(law.bearing.rate[1]) < 0.01
    assert out.axes.pan <= 0.0  # the presenter drifted right in the image: turn right, never on to the left


# --------------------------------------------------------------------------- hold-angle mode

def test_hold_angle_phases_closed_loop():
    """Phase 1 pan/tilt only until framed; phase 2 trucks to the scene's viewing angle while the
    presenter stays framed; then idle at the viewing angle."""
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.17, control_mode="hold_angle",
                           viewing_angle_deg=0.0)
    P = np.array([-0.35, 0.4, 1.5])  # 0.65 m right of the home camera's line of sight
    loop = Loop("RX160L", scene, lambda t: P).run(12.0)
    phases = [ph for _, ph, *_ in loop.cycles]
    order = [ph for i, ph in enumerate(phases) if i == 0 or ph != phases[i - 1]]
    assert order[0] == "pan_tilt"
    assert "restore_angle" in order and order.index("restore_angle") > 0
    assert order[-1] == "idle"
    for _, ph, axes, _, _ in loop.cycles:
        if ph == "pan_tilt":
            assert axes.x == 0.0 and axes.y == 0.0  # phase 1: no translation
    restore_t = [t for t, ph, *_ in loop.cycles if ph == "restore_angle"]
    framed = [ins for t, u, v, ins in loop.frames if restore_t[0] <= t <= restore_t[-1]]
    assert np.mean(framed) >= 0.95  # phase 2 keeps the framing
    final_err = loop.cycles[-1][4]
    assert abs(final_err) < 1.0
    pan_now = F.freed_pan_deg(loop.camera()[:3, 2])
    assert abs(pan_now - 0.0) < 1.0
    assert loop.frames[-1][3]  # and the presenter is in the ROI


def test_hold_angle_open_loop_phase_selection():
    _, _, Tc = _home_camera()  # FreeD pan 0
    law = F.FramingLaw()
    law.set_scene(F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2, control_mode="hold_angle",
                                 viewing_angle_deg=-10.0))  # wants the camera 10° further left
    out = law.update(_track(0.9, 0.45), Tc, 0.0, 40.0)
    assert out.phase == "pan_tilt" and out.axes.x == 0.0 and out.axes.y == 0.0 and out.axes.pan < 0
    law.set_scene(law.scene)
    out = law.update(_track(0.5, 0.45), Tc, 0.0, 40.0, presenter_world=Tc[:3, 3] + [0, 3.0, 0])
    assert out.phase == "restore_angle"
    assert out.viewing_angle_error_deg == pytest.approx(10.0)
    assert out.axes.x > 0  # presenter right of the wanted line of sight: truck right
    assert out.axes.pan == pytest.approx(out.axes.x / 3.0)  # feed-forward keeps him in frame


# -------------------------------------------------------------------------------- zoom, focus

def test_zoom_holds_height_and_focus_follows_distance():
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), head_shoulder_m=0.27)
    big = _track(0.5, 0.45, h=0.3 * H)
    out = zf.update(big, scene, 30.0, 0.1)
    assert out.hfov_deg > 30.0 and out.height_error == pytest.approx(0.5)  # too big: zoom out
    zf.reset()
    small = _track(0.5, 0.45, h=0.1 * H)
    assert zf.update(small, scene, 30.0, 0.1, presenter_inside_roi=True).hfov_deg < 30.0  # zoom in
    zf.reset()
    assert zf.update(small, scene, 30.0, 0.1, presenter_inside_roi=False).hfov_deg == 30.0  # not while out
    zf.reset()
    near = _track(0.5, 0.45, h=0.203 * H)
    assert zf.update(near, scene, 30.0, 0.1).hfov_deg == 30.0  # within the deadband
    # focus from h: D = f · 0.27 m / h; the servo gets there within one step from nearby
    f = (W / 2) / math.tan(math.radians(30.0) / 2)
    out = zf.update(near, scene, 30.0, 0.1, focus_now_m=3.0)
    assert out.focus_target_m == pytest.approx(f * 0.27 / (0.203 * H))
    assert out.focus_m == pytest.approx(out.focus_target_m)
    # focus from the overhead 3D position when there is one
    assert zf.update(near, scene, 30.0, 0.1, np.zeros(3), np.array([3.0, 4.0, 0.0]),
                     focus_now_m=5.1).focus_m == pytest.approx(5.0)
    fixed = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2, focus_mode="fixed", focus_m=4.0)
    assert zf.update(near, fixed, 30.0, 0.1, focus_now_m=4.0).focus_m == 4.0
    # the overhead gives the floor point: the face lies along the ray through it, 1.5 m up
    cam, foot = np.array([0.0, 0.0, 3.0]), np.array([4.0, 0.0, 0.0])
    ray = np.array([4.0, 0.0, -1.5]) / math.hypot(4.0, 1.5)
    out = zf.update(near, scene, 30.0, 0.1, cam, foot, focus_now_m=4.3, face_direction=ray)
    assert out.focus_target_m == pytest.approx(math.hypot(4.0, 1.5))


def test_focus_servo_moves_at_the_lens_speed_in_dioptres():
    lens = F.LensModel(zoom_travel_s=1.5, focus_travel_s=1.0)
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), lens=lens)
    fixed = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2, focus_mode="fixed", focus_m=1.0)
    out = zf.update(_track(0.5, 0.45, h=0.2 * H), fixed, 30.0, 0.1, focus_now_m=20.0)
    rate = (1 / 0.5 - 1 / 20.0) / 1.0  # dioptres per second, full range in focus_travel_s
    assert 1.0 / out.focus_m == pytest.approx(1 / 20.0 + rate * 0.1)
    assert out.focus_target_m == 1.0


def test_zoom_speed_is_the_lens_servo_speed():
    lens = F.LensModel(zoom_travel_s=1.5)
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), lens=lens)
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    hfov, t = 8.0, 0.0
    while hfov < 60.0 and t < 5.0:  # presenter far too big at the tele end: full speed to wide
        hfov = zf.update(_track(0.5, 0.45, h=0.9 * H, stamp=t), scene, hfov, 0.004, now=t,
                         frame_hfov_deg=hfov).hfov_deg
        t += 0.004
    assert t == pytest.approx(1.5, abs=0.03)  # the servo's full travel, evenly in degrees


def test_zoom_beyond_its_range_is_reported_and_does_not_hunt():
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0))
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    hfovs, limits = [], []
    for k in range(500):  # 2 s: a presenter far too close for the widest angle
        t = k * 0.004
        out = zf.update(_track(0.5, 0.45, h=0.45 * H, stamp=t), scene, 60.0, 0.004, now=t, frame_hfov_deg=60.0)
        hfovs.append(out.hfov_deg)
        limits.append(out.zoom_limit)
    assert set(hfovs) == {60.0} and set(limits) == {"wide_limit"}
    out = zf.update(_track(0.5, 0.45, h=0.02 * H, stamp=3.0), scene, 8.0, 0.004, now=3.0, frame_hfov_deg=8.0)
    assert out.zoom_limit == "tele_limit" and out.hfov_deg == 8.0
    assert zf.update(_track(0.5, 0.45, h=0.2 * H, stamp=4.0), scene, 30.0, 0.004, now=4.0).zoom_limit == "ok"


def test_the_track_is_carried_to_now_through_the_zoom_since_its_frame():
    """A track taken at 50° whose h reads too small is on target once the zoom has closed to 40°
    (the lens moved after the frame): the law must not zoom in again on that old h."""
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0))
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    stale = _track(0.5, 0.45, h=0.2 * H * math.tan(math.radians(20)) / math.tan(math.radians(25)), stamp=0.0)
    out = zf.update(stale, scene, 40.0, 0.004, now=0.04, frame_hfov_deg=50.0)
    assert abs(out.height_error) < 1e-9 and out.hfov_deg == 40.0


@pytest.mark.parametrize("speed", [1.0, 1.5])
def test_predictive_zoom_holds_height_through_a_fast_approach(speed):
    """The presenter walks straight at the camera from 6 m to 2 m and back at ``speed`` m/s; tracks at
    25 Hz arrive 80 ms late. h stays within ±10 % of the target on ≥ 90 % of the frames where the
    target lies inside the zoom range — the feed-forward, the zoom carried to now and the lens speed
    together; without the feed-forward (ff 0) the law lags behind the walk."""
    target, head = 0.2, 0.27
    def dist(t):
        leg = 4.0 / speed
        return 6.0 - speed * t if t < leg else min(6.0, 2.0 + speed * (t - leg))

    def run(ff):
        zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), feed_forward_gain=ff)
        hfov, hist, pending, track, within = 30.0, {}, [], None, []
        lo, hi = zf.hfov_range
        for k in range(int(round(2 * 4.0 / speed / 0.004)) + 250):
            t = k * 0.004
            hist[k] = hfov
            if k % 10 == 0:
                f = (W / 2) / math.tan(math.radians(hfov) / 2)
                h_frac = f * head / dist(t) / H
                reachable = lo <= math.degrees(2 * math.atan(math.tan(math.radians(hfov) / 2) * h_frac / target)) <= hi
                if t > 1.0 and reachable:
                    within.append(abs(h_frac / target - 1.0) <= 0.10)
                pending.append((t + 0.08, _track(0.5, 0.45, h=h_frac * H, stamp=t), hfov))
            while pending and pending[0][0] <= t + 1e-9:
                _, track, frame_hfov = pending.pop(0)
            if track is not None:
                hfov = zf.update(track, scene, hfov, 0.004, now=t, frame_hfov_deg=frame_hfov).hfov_deg
        return np.mean(within), len(within)

    scene = F.SceneFraming(roi=(0.3, 0.2, 0.7, 0.7), target_height=target)
    held, n = run(1.0)
    assert n > 100 and held >= 0.90
    assert run(0.0)[0] < held


def test_zoom_closed_loop_reaches_target_height():
    scene = F.SceneFraming(roi=(0.35, 0.3, 0.65, 0.6), target_height=0.25)
    P = _presenter_at_image_point("RX90", 0.5, 0.45, dist=3.0)
    loop = Loop("RX90", scene, lambda t: P).run(5.0)
    f = (W / 2) / math.tan(math.radians(loop.hfov) / 2)
    Xc = np.linalg.inv(loop.camera()) @ np.append(P, 1.0)
    h_frac = f * 0.27 / Xc[2] / H
    assert h_frac == pytest.approx(0.25, rel=0.06)


# --------------------------------------------------------------------------------- the mapper

def test_rx160l_pan_and_tilt_come_from_the_head():
    m, base_T, _ = _home_camera("RX160L")
    mapper = F.MotionMapper(m, base_T)
    z_ref = (base_T @ K.fk(m, m.home_q)["flange"])[2, 3]
    for axes, head_joint in ((F.AxisSpeeds(pan=0.3), 4), (F.AxisSpeeds(tilt=0.2), 5)):
        dq, scale = mapper.joint_velocity(m.home_q, axes, z_ref)
        assert scale == 1.0
        assert abs(dq[head_joint]) > 10 * np.max(np.abs(dq[:3]))
        pan, tilt = mapper.camera_rates(m.home_q, dq)
        assert pan == pytest.approx(axes.pan, abs=1e-3) and tilt == pytest.approx(axes.tilt, abs=1e-3)
    dq, _ = mapper.joint_velocity(m.home_q, F.AxisSpeeds(), z_ref)
    assert np.all(dq == 0.0)


def test_mapper_caps_joint_speeds_for_the_estop_budget():
    m, base_T, _ = _home_camera("RX90")
    mapper = F.MotionMapper(m, base_T)
    dq, scale = mapper.joint_velocity(m.home_q, F.AxisSpeeds(x=3.0, pan=5.0))
    assert np.all(np.abs(dq) <= mapper.speed_cap + 1e-12) and scale < 1.0
    assert np.max(np.abs(dq) / mapper.speed_cap) == pytest.approx(1.0)  # the cap, not less


# ------------------------------------------------------------------------ walking presenter

@pytest.mark.parametrize("name", ["RX160L", "RX90"])
def test_walking_presenter_stays_in_the_left_third(name):
    """Presenter walks 1.5 m across at 0.6 m/s and back; ROI = left third; 80 ms tracker latency."""
    scene = F.SceneFraming(roi=(0.0, 0.25, 1 / 3, 0.55), target_height=0.2)
    start = _presenter_at_image_point(name, 0.17, 0.4, dist=3.5)

    def presenter(t):
        s = 0.0 if t < 3.0 else min(0.6 * (t - 3.0), 1.5) - max(0.0, 0.6 * (t - 7.0))
        return start + np.array([max(s, 0.0), 0.0, 0.0])

    loop = Loop(name, scene, presenter, noise_px=1.0).run(12.0)
    held = [ins for t, u, v, ins in loop.frames if t > 2.0]
    assert np.mean(held) >= 0.95
    assert max(np.max(np.abs(dq) / loop.mapper.speed_cap) for *_, dq, _ in loop.cycles) <= 1.0 + 1e-9


def _approach_focus(law: F.ZoomFocusLaw, d_of_t, overhead_late_s: float, overhead_every_s: float,
                    t_end: float) -> list[tuple[float, float, float]]:
    """The focus law's cycles (4 ms) for a presenter at distance d_of_t(t) straight ahead of a camera at
    the origin (hfov 30°): a track every 40 ms, 20 ms after its frame, with her true size; the overhead
    position ``overhead_late_s`` after its frame, only every ``overhead_every_s``. (t, target, truth)."""
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    fy = (W / 2) / math.tan(math.radians(30.0) / 2)
    cam, face = np.zeros(3), np.array([1.0, 0.0, 0.0])
    out, track, oh, focus = [], None, None, 3.0
    for i in range(int(round(t_end / 0.004))):
        now = i * 0.004
        k = math.floor((now - 0.02) / 0.04 + 1e-9)  # the newest frame whose track has come
        if k >= 0:
            t_k = k * 0.04
            track = F.TrackSample(x=0.5 * W, y=0.45 * H, h=fy * 0.27 / d_of_t(t_k), vx=0, vy=0, stamp=t_k,
                                  width=W, height=H)
        j = math.floor((now - overhead_late_s) / overhead_every_s + 1e-9)
        if j >= 0:
            t_j = j * overhead_every_s
            oh = (np.array([d_of_t(t_j), 0.0, 0.0]), t_j)
        if track is None:
            continue
        zo = law.update(track, scene, 30.0, 0.004, cam, None if oh is None else oh[0], True, focus, now=now,
                        presenter_stamp=None if oh is None else oh[1], face_direction=face)
        focus = zo.focus_m
        out.append((now, zo.focus_target_m, d_of_t(now)))
    return out


def test_focus_carries_a_late_overhead_distance_with_the_cameras_own_tracks():
    """She walks to the camera at 1.5 m/s from 5 m and stops at 2 m; the overhead position comes
    0.2 s after its frame and only every 0.35 s (a loaded overhead tracker). Its own range rate
    cannot carry it (restarted at every gap), so it lags the walk by 10 % and more; carried by
    the camera's tracks the focus target stays within 1.5 % of her distance, walking and standing,
    and within 5 % in the 0.15 s after her sudden stop (the tracks' rate carries the newest track
    over its latency)."""
    def d(t):
        return max(2.0, 5.0 - 1.5 * t)
    out = _approach_focus(F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0)), d, 0.2, 0.35, 3.5)
    err = [(t, abs(target - truth) / truth) for t, target, truth in out if t > 0.6]
    assert max(e for t, e in err if not 2.0 <= t < 2.15) < 0.015
    assert max(e for t, e in err) < 0.05
    # the same inputs with no tracks covering the overhead's frame time: the range rate alone
    stale = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), size_history_s=0.01)
    err_stale = [abs(target - truth) / truth for t, target, truth in _approach_focus(stale, d, 0.2, 0.35, 3.5)
                 if 0.6 < t < 2.0]
    assert max(err_stale) > 0.10


def test_focus_size_history_follows_the_tracks_and_restarts_after_a_gap():
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0))
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    for k, h in enumerate([80.0, 80.0, 80.0]):
        zf.update(_track(0.5, 0.45, h=h, stamp=0.04 * k), scene, 30.0, 0.004)
    g = math.log(80.0 * math.tan(math.radians(15.0)))
    assert zf.size_at(0.06) == pytest.approx(g)
    assert zf.size_at(0.2) is None and zf.size_at(-0.1) is None
    zf.update(_track(0.5, 0.45, h=100.0, stamp=1.0), scene, 30.0, 0.004)  # 0.92 s later: a restart
    assert zf.size_at(0.06) is None
    assert zf.size_at(1.0) == pytest.approx(math.log(100.0 * math.tan(math.radians(15.0))))


def test_focus_without_the_overhead_uses_her_size_as_learnt_from_its_distances():
    """A short presenter (head-and-shoulders 0.238 m, the law told 0.27 m): while the overhead gives
    her distance, the law learns her size in the image; when the overhead is gone, D = f·h_m / h
    with the learnt size holds within 1 %, where the told one is 13 % off."""
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    fy = (W / 2) / math.tan(math.radians(30.0) / 2)
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), head_shoulder_m=0.27)
    cam, face = np.zeros(3), np.array([1.0, 0.0, 0.0])

    def track(t, d):
        return F.TrackSample(x=0.5 * W, y=0.45 * H, h=fy * 0.238 / d, vx=0, vy=0, stamp=t, width=W, height=H)
    for k in range(40):  # walking from 4 m to 2.5 m, the overhead with each frame
        t, d = 0.04 * k, 4.0 - 0.0375 * k
        zf.update(track(t, d), scene, 30.0, 0.004, cam, np.array([d, 0.0, 0.0]), True, 3.0, now=t,
                  presenter_stamp=t, face_direction=face)
    out = zf.update(track(1.6, 2.5), scene, 30.0, 0.004, cam, None, True, 2.5, now=1.6)
    assert out.focus_target_m == pytest.approx(2.5, rel=0.01)
    fresh = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0), head_shoulder_m=0.27)  # never saw the overhead
    assert fresh.update(track(1.6, 2.5), scene, 30.0, 0.004, focus_now_m=2.5).focus_target_m == \
        pytest.approx(2.5 * 0.27 / 0.238, rel=0.01)


def test_focus_follows_the_overhead_while_the_camera_has_no_track_of_her():
    """Her track is lost (the handover re-initializes it) while she walks on: the zoom stays, the
    focus follows the overhead position, to her face at the height the tracks last showed it."""
    scene = F.SceneFraming(roi=(0.4, 0.3, 0.6, 0.6), target_height=0.2)
    zf = F.ZoomFocusLaw((8.0, 60.0), (0.5, 20.0))
    cam = np.array([0.0, 0.0, 2.0])
    foot = np.array([4.0, 0.0, 0.0])
    ray = np.array([4.0, 0.0, -0.45]) / math.hypot(4.0, 0.45)  # her face 1.55 m up
    zf.update(_track(0.5, 0.45, h=80.0), scene, 30.0, 0.004, cam, foot, True, 4.0, face_direction=ray)
    lost = F.TrackSample(x=0.5 * W, y=0.45 * H, h=80.0, vx=0, vy=0, stamp=0.04, width=W, height=H, tracking=False)
    out = zf.update(lost, scene, 30.0, 0.1, cam, np.array([2.5, 0.0, 0.0]), True, 4.0)
    assert out.hfov_deg == 30.0
    assert out.focus_target_m == pytest.approx(math.hypot(2.5, 0.45))
    assert out.focus_m == pytest.approx(out.focus_target_m)  # 1.95 dioptres/s: 0.16 D in 0.1 s is enough
    # no overhead either: nothing to focus on, the lens stays
    assert zf.update(lost, scene, 30.0, 0.1, cam, None, True, 3.3).focus_m == 3.3
