"""The robot controller service in lockstep through real Zenoh sessions (services/robot_controller/service.py).

The test plays the simulator's lockstep clock itself: per frame it publishes the robot's joint
state and the camera's Track2D, waits for the controller's acknowledgement and the RobotCommand the
acknowledgement announces, and applies that command's 4 ms setpoints as the next joint state —
what robot_sim.service does, without rendering. Checked: an e-stop brakes to standstill within
100 ms and the controller keeps commanding (holding the same joints) and acknowledging every frame,
so a lockstep studio keeps running; an ROI override is applied from the next frame on.
"""
from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from middleware import keys, schemas
from middleware.config import ZenohSettings, load_studio, validate
from middleware.service import Service, ServiceConfig
from robot_models import kinematics as K
from services.robot_controller.service import ControllerParams, ControllerService
from tests.conftest import wait_for

FPS = 25
W, H = 640, 480
ROI_LEFT = [0.24, 0.32, 0.42, 0.48]


class LockstepSim:
    """Frame-by-frame clock of one robot (rx160l/cam1) with a still presenter at a fixed world point."""

    def __init__(self, user, studio, consumer: str):
        self.user, self.consumer = user, consumer
        r = studio.robot("rx160l")
        self.m = K.model(r.model)
        self.base_T = K.base_transform(r.base.xyz, r.base.yaw_deg)
        self.q = self.m.home_q.copy()
        self.qd = np.zeros(self.m.dof)
        self.hfov = 40.0
        Tc = self.camera()
        f = (W / 2) / math.tan(math.radians(self.hfov) / 2)
        ray = np.array([(0.5 * W - W / 2) / f, (0.45 * H - H / 2) / f, 1.0])  # image centre at home
        self.presenter = (Tc @ np.append(3.5 * ray, 1.0))[:3]
        self.k = 0
        self.lock = threading.Lock()
        self.acks: dict[int, schemas.LockstepAck] = {}
        self.commands: dict[int, schemas.RobotCommand] = {}
        self.states: list[schemas.ControllerState] = []
        self.applied: list[tuple[float, np.ndarray, np.ndarray]] = []  # (sim time, q, qd) per 4 ms tick
        user.declare_subscriber(keys.lockstep_ack(consumer), self._on(schemas.LockstepAck, self._ack))
        user.declare_subscriber(keys.robot_command("rx160l"), self._on(schemas.RobotCommand, self._cmd))
        user.declare_subscriber(keys.controller_state("rx160l"), self._on(
            schemas.ControllerState, lambda m: self.states.append(m)))

    @staticmethod
    def _on(cls, fn):
        return lambda s: fn(schemas.decode(cls, s.payload.to_bytes()))

    def _ack(self, a):
        with self.lock:
            self.acks[a.seq] = a

    def _cmd(self, c):
        with self.lock:
            self.commands[c.seq] = c

    def camera(self) -> np.ndarray:
        return self.base_T @ K.fk(self.m, self.q)["camera_optical"]

    def put(self, key, msg):
        self.user.put(key, schemas.encode(msg))

    def frame(self) -> schemas.RobotCommand:
        """Publish frame k (state + track), wait for its ack and announced command, apply it."""
        t = self.k / FPS
        self.put(keys.robot_state("rx160l"), schemas.RobotState(
            robot="rx160l", seq=self.k, sim_time=t, wall_time=time.time(), q=self.q.tolist(),
            qd=self.qd.tolist(), flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0],
            zoom_hfov_deg=self.hfov, focus_m=3.5))
        Tc = self.camera()
        Xc = np.linalg.inv(Tc) @ np.append(self.presenter, 1.0)
        f = (W / 2) / math.tan(math.radians(self.hfov) / 2)
        self.put(keys.track2d("cam1"), schemas.Track2D(
            camera="cam1", frame_seq=self.k, sim_time=t, wall_time=time.time(),
            x=float(f * Xc[0] / Xc[2] + W / 2), y=float(f * Xc[1] / Xc[2] + H / 2), h=float(f * 0.27 / Xc[2]),
            theta=0.0, covariance=[0.0] * 16, likelihood=1.0, status="tracking", width=W, height=H))
        ok = wait_for(lambda: self.k in self.acks and all(
            n in self.commands for n in self.acks[self.k].robot_seq.values()), 10.0)
        assert ok, f"frame {self.k}: no lockstep ack (or its command) from the controller"
        cmd = self.commands[self.acks[self.k].robot_seq["rx160l"]]
        assert cmd.q_seq is not None and len(cmd.q_seq) == 10 and cmd.dt == pytest.approx(0.004)
        prev = self.q
        for i, q in enumerate(cmd.q_seq):
            q = np.asarray(q)
            self.qd = (q - prev) / 0.004
            self.applied.append((t + (i + 1) * 0.004, q, self.qd))
            prev = q
        self.q = prev
        self.hfov = cmd.zoom_hfov_deg or self.hfov
        self.k += 1
        return cmd


@pytest.fixture
def lockstep(router, client_factory):
    studio = load_studio()
    name = "controller_rx160l"
    params = {"robot": "rx160l", "lockstep": True, "freed": False, "track_wait_s": 2.0}
    svc = Service(ServiceConfig(name=name, kind="robot_controller", studio=studio, params=params,
                                zenoh=ZenohSettings(mode="client", connect=[router])), install_signals=False)
    user = client_factory()
    sim = LockstepSim(user, studio, name)
    cs = ControllerService(svc, validate(ControllerParams, params, "test"))
    worker = threading.Thread(target=cs.run_lockstep, daemon=True)
    worker.start()
    time.sleep(0.3)
    yield sim, cs
    svc.stop.set()
    worker.join(3)
    cs.close()
    svc.close()


def _scene(sim, roi, take_id=1):
    sim.put(keys.ACTIVE_SCENE, schemas.ActiveScene(
        rundown_id="t", scene_id="left", scene_name="left third", index=0, take_id=take_id, taken_wall=time.time(),
        transition_s=1.0, cameras={"cam1": schemas.CameraScene(roi=list(roi), target_height=0.2)}))


def test_estop_in_lockstep_brakes_within_100ms_then_keeps_commanding_hold(lockstep):
    sim, cs = lockstep
    sim.frame()  # the controller picks up the robot's state
    _scene(sim, ROI_LEFT)  # presenter at the centre, ROI on the left third: the camera turns
    assert wait_for(lambda: cs.ctl.scene is not None, 5.0)
    for _ in range(6):
        sim.frame()
    assert np.max(np.abs(sim.applied[-1][2])) > math.radians(1.0), "the camera should be framing"
    cap = cs.ctl.mapper.speed_cap
    assert all(np.all(np.abs(qd) <= cap * (1 + 1e-6)) for _, _, qd in sim.applied)
    # e-stop between two frames, as the REST API sends it
    sim.put(keys.controller_command("rx160l"), schemas.ControlCommand(robot="rx160l", action="estop", reason="test"))
    assert wait_for(lambda: cs.ctl.sup.estop.active, 5.0)
    t_estop = sim.k / FPS  # the next frame interval is the first the controller can still change
    for _ in range(15):  # 0.6 s: the controller acknowledges and commands every frame
        sim.frame()
    moving = [t for t, _, qd in sim.applied if t > t_estop and np.max(np.abs(qd)) > 1e-9]
    assert moving and moving[-1] - t_estop <= 0.1 + 1e-9, "not at standstill 100 ms after the e-stop"
    held = [q for t, q, _ in sim.applied if t >= t_estop + 0.1]
    assert len(held) >= 100 and all(np.array_equal(q, held[0]) for q in held), "joints drift while e-stopped"
    assert wait_for(lambda: sim.states and sim.states[-1].estop and sim.states[-1].phase == "estop", 2.0)
    # look_at is refused while latched; reset releases it and framing resumes
    sim.put(keys.controller_command("rx160l"), schemas.ControlCommand(robot="rx160l", action="reset"))
    assert wait_for(lambda: not cs.ctl.sup.estop.active, 5.0)
    for _ in range(10):
        sim.frame()
    assert np.max(np.abs(sim.applied[-1][2])) > 1e-6 or not np.array_equal(sim.applied[-1][1], held[0])


def test_roi_override_applies_from_the_next_frame(lockstep):
    sim, cs = lockstep
    sim.frame()
    _scene(sim, [0.4, 0.3, 0.6, 0.6], take_id=7)  # presenter inside: no motion
    assert wait_for(lambda: cs.ctl.scene is not None, 5.0)
    for _ in range(5):
        sim.frame()
    q_still = sim.q.copy()
    assert np.array_equal(sim.applied[-1][1], q_still) and np.max(np.abs(sim.applied[-1][2])) == 0.0
    # an override for another take is stale and ignored; one for this take (the REST PUT) applies
    sim.put(keys.roi_override("cam1"), schemas.RoiOverride(camera="cam1", roi=ROI_LEFT, take_id=6))
    sim.frame()
    assert list(cs.ctl.scene.roi) == [0.4, 0.3, 0.6, 0.6]
    sim.put(keys.roi_override("cam1"), schemas.RoiOverride(camera="cam1", roi=ROI_LEFT, take_id=7))
    assert wait_for(lambda: list(cs.ctl.scene.roi) == ROI_LEFT, 2.0)
    sim.frame()
    assert wait_for(lambda: sim.states and sim.states[-1].settle == "switching", 2.0)
    for _ in range(4):
        sim.frame()
    assert np.max(np.abs(sim.applied[-1][2])) > math.radians(1.0), "no motion towards the new ROI"
    # the camera turns right (its yaw about world z falls) to put the presenter on the left third
    yaw = [math.atan2(*(sim.base_T @ K.fk(sim.m, q)["camera_optical"])[[1, 0], 2]) for _, q, _ in sim.applied[-20:]]
    assert yaw[-1] < yaw[0]


# ------------------------------------------------------------------ look_at (no bus: RobotController)

def _controller(balance_pan: float | None):
    from services.robot_controller.service import RobotController

    studio = load_studio()
    robot = studio.robot("rx160l")
    ctl = RobotController(studio, robot, validate(ControllerParams, {"robot": "rx160l"}, "test"))
    m = ctl.m
    ctl.on_robot_state(schemas.RobotState(
        robot="rx160l", seq=0, sim_time=0.0, wall_time=0.0, q=m.home_q.tolist(), qd=[0.0] * 6,
        flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0], zoom_hfov_deg=40.0, focus_m=3.5))
    if balance_pan is not None:
        ctl.on_scene(schemas.ActiveScene(
            rundown_id="t", scene_id="s", scene_name="s", index=0, take_id=1, taken_wall=0.0, transition_s=1.0,
            cameras={"cam1": schemas.CameraScene(roi=ROI_LEFT, target_height=0.2,
                                                 balance={"x": 50, "y": 50, "pan": balance_pan, "tilt": 50})}), 0.0)
    return ctl


@pytest.mark.parametrize("balance_pan", [20.0, None])
def test_look_at_is_limited_by_the_speed_cap_and_the_scenes_balance(balance_pan):
    """Safety finding (c): look_at (the handover's "bring the presenter into view") turns at most at
    the scene's pan balance speed (default 50 %) with every joint under the e-stop speed cap."""
    ctl = _controller(balance_pan)
    T0 = ctl.camera_T()
    c = T0[:3, 3]
    az0 = math.atan2(T0[1, 2], T0[0, 2])
    a = az0 + math.radians(30.0)  # 30° to the left, at the camera's height
    target = c + 3.0 * np.array([math.cos(a), math.sin(a), 0.0])
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=target.tolist()), 0.0)
    assert ctl.look is not None
    turn = abs(ctl._look_error(T0, target)[0])  # the pan to its aim (30°, less where the ROI is left of centre)
    assert math.radians(20.0) < turn <= math.radians(30.0) + 1e-6
    pan_cap = (balance_pan if balance_pan is not None else 50.0) / 100 * ctl.law.p.pan_max_rad_s
    now, yaw_prev, fastest = 0.0, az0, 0.0
    while ctl.look is not None and now < 6.0:
        sp = ctl.cycle(now)
        assert np.all(np.abs(sp.dq) <= ctl.mapper.speed_cap * (1 + 1e-9))
        T = ctl.camera_T()
        yaw = math.atan2(T[1, 2], T[0, 2])
        fastest = max(fastest, abs(yaw - yaw_prev) / 0.004)
        yaw_prev = yaw
        now += 0.004
    assert ctl.look is None and ("look_at", "done") in ctl.pending_events
    assert fastest <= pan_cap * 1.02  # the balance speed (2 %: the horizon correction's share)
    assert fastest >= 0.9 * pan_cap  # and it did turn at about that speed
    assert now >= turn / pan_cap  # so it took at least angle / balance speed
    # where the target ends up in the image: the image centre without a scene; with one, where the
    # scene wants her head (half the target height above the ROI's centre)
    T = ctl.camera_T()
    p = np.linalg.inv(T) @ np.append(target, 1.0)
    W, H = ctl.robot_cfg.camera.width, ctl.robot_cfg.camera.height
    f = 0.5 * W / math.tan(math.radians(ctl.hfov) / 2)
    u, v = (0.5 * W + f * p[0] / p[2]) / W, (0.5 * H + f * p[1] / p[2]) / H
    want = (0.5, 0.5) if balance_pan is None else (0.5 * (ROI_LEFT[0] + ROI_LEFT[2]),
                                                   0.5 * (ROI_LEFT[1] + ROI_LEFT[3]) - 0.5 * 0.2)
    assert (u, v) == pytest.approx(want, abs=0.02)


def test_inverted_roi_override_is_refused_with_an_event_and_nothing_changes(lockstep):
    sim, cs = lockstep
    events: list[schemas.Event] = []
    sim.user.declare_subscriber(keys.event("controller_rx160l"),
                                lambda s: events.append(schemas.decode(schemas.Event, s.payload.to_bytes())))
    sim.frame()
    _scene(sim, [0.4, 0.3, 0.6, 0.6], take_id=7)
    assert wait_for(lambda: cs.ctl.scene is not None, 5.0)
    sim.put(keys.roi_override("cam1"), schemas.RoiOverride(camera="cam1", roi=ROI_LEFT, take_id=7))
    assert wait_for(lambda: list(cs.ctl.scene.roi) == ROI_LEFT, 2.0)
    errors_before = cs.svc.counters["callback_errors"]
    sim.put(keys.roi_override("cam1"), schemas.RoiOverride(camera="cam1", roi=[0.6, 0.5, 0.4, 0.3], take_id=7))
    assert wait_for(lambda: any(e.kind == "refused" and "ROI" in e.reason for e in events), 3.0)
    refusal = next(e for e in events if e.kind == "refused")
    assert refusal.camera == "cam1" and refusal.robot == "rx160l" and "0.6" in refusal.reason
    assert list(cs.ctl.scene.roi) == ROI_LEFT and list(cs.ctl.roi_override) == ROI_LEFT
    assert cs.svc.counters["roi_refused"] == 1 and cs.svc.counters["callback_errors"] == errors_before
    sim.frame()  # the controller keeps acknowledging frames


def test_published_sim_time_follows_a_restarted_sim_clock(lockstep):
    """A looped scenario or a restarted sim starts its clock at 0 again: the controller's
    CameraPose, RobotCommand and ControllerState stay on that clock, and lockstep frames go on."""
    sim, cs = lockstep
    poses: list[schemas.CameraPose] = []
    sim.user.declare_subscriber(keys.camera_pose("rx160l"),
                                lambda s: poses.append(schemas.decode(schemas.CameraPose, s.payload.to_bytes())))
    sim.k = 40 * FPS  # a sim 40 s into its run
    for _ in range(3):
        sim.frame()
    assert wait_for(lambda: poses and poses[-1].sim_time >= 40.0, 2.0)
    sim.k = 0  # its next run
    for _ in range(3):
        cmd = sim.frame()  # acknowledged: the controller follows the new clock
    assert cmd.sim_time < 1.0
    assert wait_for(lambda: poses[-1].sim_time < 1.0, 2.0), poses[-1].sim_time
    assert wait_for(lambda: sim.states[-1].sim_time < 1.0, 2.0)


def test_look_at_from_a_parked_pose_outside_the_box_recovers_then_looks(lockstep):
    """A robot parked within its joint limits with its camera outside the workspace box: the
    handover's look_at now starts a slow joint-space recovery (Event ``recovery``, code
    outside_workspace) and then the look-at, with every setpoint within the joint limits."""
    sim, cs = lockstep
    events: list[schemas.Event] = []
    sim.user.declare_subscriber(keys.event("controller_rx160l"),
                                lambda s: events.append(schemas.decode(schemas.Event, s.payload.to_bytes())))
    sim.q = sim.m.home_q.copy()
    sim.q[0], sim.q[1] = math.radians(150.0), math.radians(20.0)  # turned away, leaning back
    sim.put(keys.TRACK3D, schemas.Track3D(
        frame_seq=0, sim_time=0.0, wall_time=time.time(), x=float(sim.presenter[0]), y=float(sim.presenter[1]),
        z=0.0, spread=[0.05] * 3, likelihood=1.0, status="tracking"))
    def known_after_a_frame() -> bool:  # the overhead track takes effect after its (measured) latency
        sim.frame()
        return cs.ctl.presenter is not None

    assert wait_for(known_after_a_frame, 5.0)
    assert cs.ctl.guard.check(cs.ctl.traj.q)[1] < 0  # the camera starts outside the box
    target = [float(sim.presenter[0]), float(sim.presenter[1]), 1.6]
    sim.put(keys.controller_command("rx160l"), schemas.ControlCommand(robot="rx160l", action="look_at", target=target))
    assert wait_for(lambda: any(e.kind == "recovery" for e in events), 5.0)
    start = next(e for e in events if e.kind == "recovery")
    assert start.data["code"] == "outside_workspace" and start.data["phase"] == "start"
    assert not any(e.kind == "refused" for e in events)
    for _ in range(150):  # up to 6 s of frames
        sim.frame()
        if any(e.kind == "look_at" for e in events):
            break
    kinds = [(e.kind, e.data.get("phase")) for e in events]
    assert ("recovery", "done") in kinds, kinds
    assert kinds.index(("recovery", "done")) < [k for k, _ in kinds].index("look_at")
    m, guard = cs.ctl.m, cs.ctl.guard
    assert all(m.within_limits(q) for _, q, _ in sim.applied), "a setpoint outside the joint limits"
    cap = cs.ctl.params.recovery_speed_fraction * cs.ctl.mapper.speed_cap
    assert all(np.all(np.abs(qd) <= cap * (1 + 1e-3)) for _, _, qd in sim.applied[:-10])
    Q = np.array([q for _, q, _ in sim.applied])
    assert np.all(guard.clearances(Q, sim.presenter[:2])[0] >= 0), "a link entered the keep-out"
    assert guard.check(sim.q)[1] >= 0  # back inside the box


def test_clock_rate_follows_a_half_speed_sim_clock_and_restarts_with_a_new_one():
    from services.robot_controller.service import ClockRate

    c = ClockRate(window_s=1.0)
    assert c.rate == 1.0  # a real robot's clock until samples say otherwise
    for i in range(31):  # states in bursts, as after each render: 0.5 s of clock per wall second
        wall = 0.1 * i
        c.sample(0.5 * wall, wall)
    assert c.rate == pytest.approx(0.5)
    c.sample(0.0, 3.2)  # the sim's next run: the clock goes back, the rate is measured afresh
    c.sample(1.0, 4.2)
    assert c.rate == pytest.approx(1.0)


def test_a_control_loop_that_dies_stops_the_controller_with_an_error(router, monkeypatch):
    """A control loop that raises ends the controller process with an error (the launcher then
    restarts it) instead of leaving a live service that takes commands and drives nothing."""
    from services.robot_controller import service as svc_mod

    def broken(self):
        raise ZeroDivisionError("cycle arithmetic")

    monkeypatch.setattr(svc_mod.ControllerService, "run_realtime", broken)
    studio = load_studio()
    cfg = ServiceConfig(name="controller_rx160l", kind="robot_controller", studio=studio,
                        params={"robot": "rx160l", "lockstep": False, "freed": False},
                        zenoh=ZenohSettings(mode="client", connect=[router]))
    result: list[BaseException | None] = []

    def run():
        try:
            svc_mod.main(cfg)
            result.append(None)
        except BaseException as exc:  # noqa: BLE001 - the test looks at what main raised
            result.append(exc)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(20.0)
    assert result, "the controller kept running after its control loop died"
    assert isinstance(result[0], RuntimeError) and "control loop failed" in str(result[0])
    assert isinstance(result[0].__cause__, ZeroDivisionError)


def test_real_time_look_at_is_planned_off_the_lock_so_the_control_loop_goes_on(router, client_factory):
    """In real time a look-at's plan (a large share of a second of CPU on a busy box) runs on the
    planner thread without the service's lock, which the 250 Hz control loop takes every cycle;
    the recovery starts once the plan is done, with its Event."""
    studio = load_studio()
    params = {"robot": "rx160l", "lockstep": False, "freed": False}
    svc = Service(ServiceConfig(name="controller_rx160l", kind="robot_controller", studio=studio, params=params,
                                zenoh=ZenohSettings(mode="client", connect=[router])), install_signals=False)
    cs = ControllerService(svc, validate(ControllerParams, params, "test"))
    user = client_factory()
    events: list[schemas.Event] = []
    user.declare_subscriber(keys.event("controller_rx160l"),
                            lambda s: events.append(schemas.decode(schemas.Event, s.payload.to_bytes())))
    try:
        q = cs.ctl.m.home_q.copy()
        q[0], q[1] = math.radians(150.0), math.radians(20.0)  # parked turned away, outside the box
        cs._on_state(schemas.RobotState(robot="rx160l", seq=0, sim_time=0.0, wall_time=time.time(), q=q.tolist(),
                                        qd=[0.0] * 6, flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0],
                                        zoom_hfov_deg=40.0, focus_m=3.5), "")
        planning, go = threading.Event(), threading.Event()
        plan = cs.ctl.plan_look_at

        def slow_plan(target, q):
            planning.set()
            assert go.wait(10.0)
            return plan(target, q)

        cs.ctl.plan_look_at = slow_plan
        user.put(keys.controller_command("rx160l"), schemas.encode(
            schemas.ControlCommand(robot="rx160l", action="look_at", target=[0.0, 0.0, 1.6])))
        assert planning.wait(10.0), "the look_at was never planned"
        assert cs.lock.acquire(timeout=2.0), "planning holds the control loop's lock"
        cs.lock.release()
        assert cs.ctl.recovery is None  # nothing starts before its plan is done
        go.set()
        assert wait_for(lambda: any(e.kind == "recovery" for e in events), 10.0), [e.reason for e in events]
        assert cs.ctl.recovery is not None and cs.ctl.recovery.plan.reason == "outside_workspace"
    finally:
        svc.stop.set()
        cs.close()
        svc.close()
