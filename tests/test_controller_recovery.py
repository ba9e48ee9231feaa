"""Recovery of a parked robot (services/robot_controller/recovery.py and the controller's use of it).

The planner is pure (no Zenoh): from poses turned away from the set (joint 1 at 120–160° from
home, the joint's limit) and from random poses within the joint limits whose camera or links are
outside the workspace box, for both arm models, the planned path stays within the joint limits,
never enters the keep-out zone, ends inside the workspace box and keeps every joint under the
stated fraction of the controller's speed cap. The controller test runs the plan through the real
control cycle (ruckig, motion guard) and checks the setpoints the robot would get.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from middleware import schemas
from middleware.config import load_studio, validate
from robot_models import kinematics as K
from services.robot_controller import recovery, safety
from services.robot_controller.service import ControllerParams, RobotController

FRACTION = 0.5
PRESENTER = np.array([0.0, 0.0])  # centre of the set
# the studio's placements, and one with the arm's back close to the box's edge (turned away = outside)
BASES = {("RX160L", "studio"): ((-1.0, -3.6, 0.0), 90.0), ("RX90", "studio"): ((1.4, -3.0, 0.6), 90.0),
         ("RX90", "edge"): ((1.4, -3.7, 0.6), 90.0)}


def _guard(model: str, where: str) -> safety.MotionGuard:
    xyz, yaw = BASES[(model, where)]
    return safety.MotionGuard(K.model(model), K.base_transform(xyz, yaw))


def _turned_away(m: K.RobotModel) -> list[np.ndarray]:
    poses = []
    for j1 in (120.0, 140.0, 160.0, -120.0, -140.0, -160.0):
        for j2 in (-30.0, 0.0, 30.0):
            q = m.home_q.copy()
            q[0], q[1] = math.radians(j1), math.radians(j2)
            poses.append(m.clamp(q))
    return poses


def _random_outside(g: safety.MotionGuard, n: int, seed: int) -> list[np.ndarray]:
    """Random poses within the joint limits with a link point outside the workspace box (none
    through the floor: a robot cannot be parked so)."""
    rng = np.random.default_rng(seed)
    m = g.m
    Q = rng.uniform(m.lower, m.upper, size=(1500, m.dof))
    ko, ws = g.clearances(Q, PRESENTER)
    above = safety.link_points(m, Q, g.base_T)[:, :, 2].min(axis=1) >= 0.0
    return list(Q[(ws < 0) & (ko >= 0) & above][:n])


def _check_plan(g: safety.MotionGuard, q0: np.ndarray, plan: recovery.RecoveryPlan, speed: np.ndarray) -> None:
    m = g.m
    t, Q = plan.samples(math.radians(0.5))
    assert np.allclose(Q[0], q0) and np.allclose(Q[-1], plan.target)
    assert np.all(Q >= m.lower - 1e-9) and np.all(Q <= m.upper + 1e-9), "the path leaves the joint limits"
    ko, ws = g.clearances(Q, PRESENTER)
    # checked twice as densely as the planner samples: 1 mm for what lies between its samples
    assert np.all(ko >= -1e-3), f"the path enters the keep-out ({ko.min():.3f} m)"
    ws0 = g.check(q0, PRESENTER)[1]
    assert np.all(ws >= min(ws0, 0.0) - 1e-3), "the path goes further out of the box than the start"
    assert ws[-1] >= 0.1 - 1e-9, f"the path ends outside the workspace box ({ws[-1]:.3f} m)"
    assert np.all(plan.speed <= FRACTION * safety.estop_speed_cap(m) * (1 + 1e-12))
    v = np.abs(np.diff(Q, axis=0)) / np.maximum(np.diff(t), 1e-12)[:, None]
    assert np.all(v <= speed * (1 + 1e-6)), "a joint is timed faster than its recovery speed"


@pytest.mark.parametrize("model,where", list(BASES))
def test_turned_away_poses_recover_into_the_box_clear_of_the_keepout(model, where):
    g = _guard(model, where)
    speed = FRACTION * safety.estop_speed_cap(g.m)
    outside = 0
    for q0 in _turned_away(g.m):
        why = recovery.needs_recovery(g, q0, PRESENTER)
        if why is None:
            continue  # parked inside the box: the look-at starts at once
        outside += 1
        assert why == "outside_workspace"
        plan = recovery.plan_recovery(g, q0, PRESENTER, speed)
        _check_plan(g, q0, plan, speed)
        assert plan.reason == "outside_workspace" and plan.duration_s > 0
    if where == "edge" or model == "RX160L":
        assert outside >= 6, "the turned-away poses should include ones outside the box"


@pytest.mark.parametrize("model,where", [("RX160L", "studio"), ("RX90", "edge")])
def test_random_outside_poses_recover_or_are_refused_never_unsafe(model, where):
    g = _guard(model, where)
    speed = FRACTION * safety.estop_speed_cap(g.m)
    poses = _random_outside(g, 40, seed=sorted(BASES).index((model, where)))
    assert len(poses) >= 20
    planned = 0
    for q0 in poses:
        try:
            plan = recovery.plan_recovery(g, q0, PRESENTER, speed)
        except recovery.RecoveryError:
            continue
        planned += 1
        _check_plan(g, q0, plan, speed)
    assert planned >= 0.8 * len(poses), f"only {planned} of {len(poses)} outside poses recovered"


def test_home_stop_goes_all_the_way_and_inside_stop_is_shorter():
    g = _guard("RX160L", "studio")
    speed = FRACTION * safety.estop_speed_cap(g.m)
    q0 = _turned_away(g.m)[7]  # joint 1 at 160°, joint 2 at 0
    near = recovery.plan_recovery(g, q0, PRESENTER, speed, stop="inside")
    home = recovery.plan_recovery(g, q0, PRESENTER, speed, stop="home")
    assert np.allclose(home.target, g.m.home_q)
    assert near.duration_s < home.duration_s
    _check_plan(g, q0, near, speed)
    _check_plan(g, q0, home, speed)


def test_a_path_to_a_given_target_is_slow_only_outside_the_box():
    """With a target and a look speed: the path ends at the target, the recovery speed holds up to
    the first waypoint inside the box, the look speed after it; every sample safe as before."""
    g = _guard("RX160L", "studio")
    m = g.m
    slow, fast = FRACTION * safety.estop_speed_cap(m), safety.estop_speed_cap(m)
    target = m.home_q.copy()
    target[0], target[4] = math.radians(-10.0), math.radians(-20.0)  # a look pose facing the set
    assert g.check(target, PRESENTER)[1] >= 0.1
    for q0 in _turned_away(m):
        if recovery.needs_recovery(g, q0, PRESENTER) is None:
            continue
        plan = recovery.plan_recovery(g, q0, PRESENTER, slow, stop="home", target=target, look_speed=fast)
        assert np.allclose(plan.target, target) and plan.reason == "outside_workspace"
        k = plan.inside_index
        assert 0 < k < len(plan.waypoints) - 1  # a real slow part and a real look part
        assert g.check(plan.waypoints[k], PRESENTER)[1] >= 0.1 - 1e-9  # back inside there
        assert np.all(g.clearances(plan.waypoints[1:k], PRESENTER)[1] < 0.1), "a slow waypoint already inside"
        for seg in range(len(plan.waypoints) - 1):
            assert np.allclose(plan.speed_of(seg), slow if seg < k else fast)
        assert 0 < plan.inside_s < plan.duration_s
        # checked like any recovery, against the speed of each segment
        t, Q = plan.samples(math.radians(0.5))
        ko, ws = g.clearances(Q, PRESENTER)
        assert np.all(ko >= -1e-3) and np.all(ws >= min(g.check(q0, PRESENTER)[1], 0.0) - 1e-3)
        assert np.all(Q >= m.lower - 1e-9) and np.all(Q <= m.upper + 1e-9)
        inside_from = np.flatnonzero(ws >= 0.1)[0]
        assert np.all(ws[inside_from:] >= -1e-3), "back out of the box after it was inside"
        # the same path timed all at the recovery speed takes longer
        everything_slow = recovery.plan_recovery(g, q0, PRESENTER, slow, stop="home", target=target)
        assert plan.duration_s < everything_slow.duration_s


def test_a_start_inside_the_box_with_a_target_is_all_look_move():
    g = _guard("RX90", "studio")
    m = g.m
    q0 = m.home_q.copy()
    q0[0] = math.radians(150.0)
    assert recovery.needs_recovery(g, q0, PRESENTER) is None
    target = m.home_q.copy()
    plan = recovery.plan_recovery(g, q0, PRESENTER, FRACTION * safety.estop_speed_cap(m), stop="home",
                                  target=target, look_speed=safety.estop_speed_cap(m))
    assert plan.reason == "" and plan.inside_index == 0 and plan.inside_s == 0.0
    assert np.allclose(plan.speed_of(0), safety.estop_speed_cap(m))
    with pytest.raises(recovery.RecoveryError, match="joint limits"):
        bad = target.copy()
        bad[0] = m.upper[0] + 0.1
        recovery.plan_recovery(g, q0, PRESENTER, safety.estop_speed_cap(m), stop="home", target=bad)


def test_a_presenter_in_the_way_changes_the_path_or_refuses_it():
    """The keep-out is part of the plan: with the presenter standing along the robot's way back
    every plan still keeps clear of her, and some positions force another path or a refusal."""
    g = _guard("RX160L", "studio")
    m = g.m
    speed = FRACTION * safety.estop_speed_cap(m)
    q0 = _turned_away(m)[7]
    free = recovery.plan_recovery(g, q0, None, speed, stop="home")
    _, Q = free.samples()
    P = safety.link_points(m, Q, g.base_T)[:, -1, :2]  # where the camera passes
    changed = 0
    for xy in P[:: max(1, len(P) // 12)]:
        for off in (np.array([0.0, 0.0]), np.array([0.8, 0.0]), np.array([0.0, 0.8])):
            p = xy + off
            if g.check(q0, p)[0] < 0:
                continue  # she would stand at the start itself
            try:
                plan = recovery.plan_recovery(g, q0, p, speed, stop="home")
            except recovery.RecoveryError:
                changed += 1
                continue
            _, Qp = plan.samples(math.radians(0.5))
            assert np.all(g.clearances(Qp, p)[0] >= 0)
            changed += plan.path != free.path
    assert changed > 0


def test_a_start_inside_the_keepout_backs_off():
    g = _guard("RX160L", "studio")
    m = g.m
    q0 = m.home_q.copy()
    cam = (g.base_T @ K.fk(m, q0)["camera_optical"])[:2, 3]
    p = cam + np.array([0.0, 0.9])  # she stands just in front of the camera
    assert recovery.needs_recovery(g, q0, p) == "keepout"
    speed = FRACTION * safety.estop_speed_cap(m)
    try:
        plan = recovery.plan_recovery(g, q0, p, speed)
    except recovery.RecoveryError:
        return  # no way out that does not get closer: refused, which is safe
    _, Q = plan.samples(math.radians(0.5))
    ko, _ = g.clearances(Q, p)
    assert np.all(ko >= ko[0] - 1e-9) and ko[-1] >= 0


def test_a_start_outside_the_joint_limits_is_refused():
    g = _guard("RX90", "studio")
    q0 = g.m.home_q.copy()
    q0[0] = g.m.upper[0] + 0.1
    with pytest.raises(recovery.RecoveryError, match="joint limits"):
        recovery.plan_recovery(g, q0, PRESENTER, safety.estop_speed_cap(g.m))


# --------------------------------------------------------------- the controller (no bus)

def _parked_controller(rid: str, q: np.ndarray, **params) -> RobotController:
    studio = load_studio()
    ctl = RobotController(studio, studio.robot(rid), validate(ControllerParams, {"robot": rid, **params}, "test"))
    ctl.on_robot_state(schemas.RobotState(
        robot=rid, seq=0, sim_time=0.0, wall_time=0.0, q=q.tolist(), qd=[0.0] * 6,
        flange_pose=[0.0] * 6 + [1.0], camera_pose=[0.0] * 6 + [1.0], zoom_hfov_deg=40.0, focus_m=3.5))
    ctl.on_track3d(schemas.Track3D(frame_seq=0, sim_time=0.0, wall_time=0.0, x=0.0, y=0.0, z=0.0,
                                   spread=[0.1] * 3, likelihood=1.0, status="tracking"))
    return ctl


def _angle_to(T: np.ndarray, target) -> float:
    d = np.asarray(target, float) - T[:3, 3]
    return math.degrees(math.acos(float(d @ T[:3, 2]) / np.linalg.norm(d)))


def _run_move(ctl: RobotController, m: K.RobotModel, now: float = 0.0, limit_s: float = 10.0):
    """Cycles until the joint-space move (recovery and look move) is over: (now, per-cycle phase,
    |dq| and the guard's (keep-out, workspace) clearances of each setpoint)."""
    phases, speeds, log = [], [], []
    while ctl.recovery is not None and now < limit_s:
        ctl.presenter_stamp = now  # she is still tracked
        sp = ctl.cycle(now)
        assert m.within_limits(sp.q) and not sp.clamped
        phases.append(ctl.phase)
        speeds.append(np.abs(sp.dq))
        log.append(ctl.guard.check(sp.q, PRESENTER))
        now += 0.004
    return now, phases, np.array(speeds), np.array(log)


def test_look_at_from_outside_the_box_recovers_slowly_then_moves_on_to_the_look_pose():
    m = K.model("RX160L")
    q0 = m.home_q.copy()
    q0[0], q0[1] = math.radians(150.0), math.radians(20.0)
    ctl = _parked_controller("rx160l", q0)
    assert ctl.guard.check(ctl.traj.q, PRESENTER)[1] < 0  # the camera is outside the box
    target = [0.0, 0.0, 1.6]
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=target), 0.0)
    assert ctl.look is None and ctl.recovery is not None
    kind, _, data = ctl.pending_events[-1]
    assert kind == "recovery" and data["code"] == "outside_workspace" and data["phase"] == "start"
    assert 0 < data["inside_s"] <= data["duration_s"]
    # a second request while on the way back only updates the look-at that follows
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=target), 0.0)
    assert sum(e[0] == "recovery" for e in ctl.pending_events) == 1
    now, phases, speeds, log = _run_move(ctl, m)
    assert ctl.recovery is None and now < 10.0
    slow = np.array([p == "recovery" for p in phases])
    assert slow[0] and set(phases) <= {"recovery", "look_at"}
    assert np.all(np.diff(slow.astype(int)) <= 0), "back to the slow recovery after the look move began"
    cap = ctl.mapper.speed_cap
    assert np.all(speeds[slow] <= FRACTION * cap * (1 + 1e-6)), "recovery faster than its fraction of the cap"
    assert np.all(speeds <= cap * (1 + 1e-6))
    assert np.all(log[:, 0] >= 0), "a link entered the keep-out on the way"
    ws0 = ctl.guard.check(q0, PRESENTER)[1]
    assert np.all(log[:, 1] >= ws0 - 1e-3), "further out of the box than at the start"
    assert np.all(log[~slow][:, 1] >= 0), "left the box during the look move"
    kinds = [(e[0], e[1]) for e in ctl.pending_events]
    assert ("recovery", "done") in kinds and kinds.index(("recovery", "done")) < len(kinds) - 1
    after = kinds[kinds.index(("recovery", "done")) + 1:]
    assert after[0][0] == "look_at" and after[0][1].startswith("turning")
    # the move ends at the look pose: the camera on her already, the look-at after it has (almost)
    # nothing left to turn
    assert _angle_to(ctl.camera_T(), target) < 1.5
    t_end = now
    while ctl.look is not None and now < t_end + 1.0:
        ctl.presenter_stamp = now
        ctl.cycle(now)
        now += 0.004
    assert ctl.look is None and now - t_end < 0.3 and ctl.pending_events[-1][:2] == ("look_at", "done")
    assert _angle_to(ctl.camera_T(), target) < 1.0
    assert ctl.guard.check(ctl.traj.q, PRESENTER)[1] >= ctl.params.recovery_margin_m - 1e-3


def test_the_look_move_beats_recovering_and_then_panning():
    """From a turned-away pose outside the box, the look move is on the target sooner than the
    recovery into the box followed by the look-at's pan (the same recovery speed)."""
    m = K.model("RX160L")
    q0 = m.home_q.copy()
    q0[0] = math.radians(-150.0)
    target = [0.0, 0.0, 1.6]
    times = {}
    for name, params in (("look_move", {}), ("pan", {"look_move": False})):
        ctl = _parked_controller("rx160l", q0, **params)
        ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=target), 0.0)
        now = 0.0
        while (ctl.recovery is not None or ctl.look is not None) and now < 15.0:
            ctl.presenter_stamp = now
            ctl.cycle(now)
            now += 0.004
        times[name] = now
        assert _angle_to(ctl.camera_T(), target) < 2.0
    assert times["look_move"] < times["pan"] - 0.5, times


def test_a_turned_away_robot_inside_the_box_looks_by_a_joint_space_move():
    m = K.model("RX90")
    q0 = m.home_q.copy()
    q0[0] = math.radians(150.0)
    ctl = _parked_controller("rx90", q0)
    assert ctl.guard.check(ctl.traj.q, PRESENTER)[1] > 0  # inside the box: no recovery needed
    target = [0.0, 0.0, 1.6]
    ctl.on_control(schemas.ControlCommand(robot="rx90", action="look_at", target=target), 0.0)
    assert ctl.recovery is not None and ctl.recovery.inside
    assert not any(e[0] == "recovery" for e in ctl.pending_events)
    assert ctl.pending_events[-1][0] == "look_at" and "joint-space move" in ctl.pending_events[-1][1]
    now, phases, speeds, log = _run_move(ctl, m)
    assert set(phases) == {"look_at"} and np.all(speeds <= ctl.mapper.speed_cap * (1 + 1e-6))
    assert np.all(log[:, 0] >= 0) and np.all(log[:, 1] >= 0)
    assert _angle_to(ctl.camera_T(), target) < 1.0
    # a small re-aim stays the look-at's pan at the balance speed
    ctl.look = None
    ctl.on_control(schemas.ControlCommand(robot="rx90", action="look_at", target=[0.5, 0.0, 1.6]), now)
    assert ctl.recovery is None and ctl.look is not None


def test_refusals_carry_a_reason_code():
    m = K.model("RX160L")
    ctl = _parked_controller("rx160l", m.home_q.copy())
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="estop"), 0.0)
    with pytest.raises(safety.SafetyError) as exc:
        ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=[0.0, 0.0, 1.6]), 0.0)
    assert exc.value.code == "estop"
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="reset"), 0.0)
    # a workspace box that no pose of this robot fits in: no recovery, refused as outside the workspace
    ctl.guard = safety.MotionGuard(ctl.m, ctl.base_T, workspace_min=(5.0, 5.0, 0.05), workspace_max=(5.5, 5.5, 0.5))
    with pytest.raises(safety.SafetyError, match="no recovery path") as exc:
        ctl.on_control(schemas.ControlCommand(robot="rx160l", action="look_at", target=[0.0, 0.0, 1.6]), 0.0)
    assert exc.value.code == "outside_workspace" and ctl.recovery is None and ctl.look is None


# ---------------------------------------- the look-at hands over to the framing; the lens prepares

ROI, TARGET_H, W, H = (0.40, 0.30, 0.60, 0.48), 0.18, 640, 480


def _on_air(ctl: RobotController) -> None:
    ctl.on_scene(schemas.ActiveScene(
        rundown_id="t", scene_id="s", scene_name="s", index=0, take_id=1, taken_wall=0.0, transition_s=1.0,
        cameras={ctl.camera: schemas.CameraScene(roi=ROI, target_height=TARGET_H)}), 0.0)


def _lock(ctl: RobotController, t: float, status: str = "tracking") -> None:
    ctl.on_track(schemas.Track2D(camera=ctl.camera, frame_seq=int(round(t * 25)), sim_time=t, wall_time=0.0,
                                 x=0.5 * W, y=0.4 * H, h=TARGET_H * H, theta=0.0, covariance=[0.0] * 16,
                                 likelihood=1.0, status=status, width=W, height=H))


def test_a_new_lock_ends_the_look_move_and_the_framing_takes_over_a_pan_runs_on():
    m = K.model("RX90")
    q0 = m.home_q.copy()
    q0[0] = math.radians(150.0)  # turned away, inside the box: a look move
    ctl = _parked_controller("rx90", q0)
    _on_air(ctl)
    _lock(ctl, 0.0)  # a lock from before the look-at (the track it lost) does not end it
    _lock(ctl, 0.04, "lost")
    ctl.on_control(schemas.ControlCommand(robot="rx90", action="look_at", target=[0.0, 0.0, 1.6]), 0.08)
    assert ctl.recovery is not None and ctl.recovery.inside
    now = 0.08
    for k in range(50):  # she is not in view yet: the move goes on
        ctl.presenter_stamp = now
        if k % 10 == 0:
            _lock(ctl, now, "lost")
        ctl.cycle(now)
        now += 0.004
    assert ctl.recovery is not None and ctl.phase == "look_at"
    _lock(ctl, now)  # the handover's init on her: a new lock
    ctl.presenter_stamp = now
    ctl.cycle(now)
    assert ctl.recovery is None and ctl.look is None and ctl.phase not in ("look_at", "recovery")
    assert ("look_at", "done: tracking, the framing takes over") in [(e[0], e[1]) for e in ctl.pending_events]
    # a pan look-at (a small turn) runs on to its aim whatever the tracker says, as before
    q1 = m.home_q.copy()
    ctl = _parked_controller("rx90", q1)
    _on_air(ctl)
    ctl.on_control(schemas.ControlCommand(robot="rx90", action="look_at", target=[0.5, 0.0, 1.6]), 0.0)
    assert ctl.look is not None and ctl.recovery is None
    _lock(ctl, 0.01)
    ctl.presenter_stamp = 0.012
    ctl.cycle(0.012)
    assert ctl.look is not None


def test_a_look_move_ends_where_the_scene_wants_her_with_the_lens_ready():
    """The look pose puts her head half the target height above the ROI's centre; on the way the
    zoom goes, at the lens's speed, to the field of view at which her head and shoulders fill the
    target height."""
    m = K.model("RX90")
    q0 = m.home_q.copy()
    q0[0] = math.radians(-150.0)
    ctl = _parked_controller("rx90", q0)
    _on_air(ctl)
    ctl.hfov = 55.0
    target = np.array([0.0, 0.0, 1.6])
    ctl.on_control(schemas.ControlCommand(robot="rx90", action="look_at", target=target.tolist()), 0.0)
    assert ctl.recovery is not None
    cam = ctl.robot_cfg.camera
    lens_step = (cam.hfov_range_deg[1] - cam.hfov_range_deg[0]) / ctl.zf.lens.zoom_travel_s * 0.004
    now, zooms = 0.0, [ctl.hfov]
    while ctl.recovery is not None and now < 10.0:
        ctl.presenter_stamp = now
        ctl.cycle(now)
        zooms.append(ctl.hfov)
        now += 0.004
    assert ctl.recovery is None
    assert np.all(np.abs(np.diff(zooms)) <= lens_step + 1e-9), "the zoom moved faster than the lens"
    T = ctl.camera_T()
    dist = float(np.linalg.norm(target - T[:3, 3]))
    want = math.degrees(2 * math.atan(0.5 * W * ctl.head_shoulder_m / (dist * H * TARGET_H)))
    assert ctl.hfov == pytest.approx(want, abs=0.5) and ctl.hfov < 50.0
    # where her head lands in the image: half the target height above the ROI's centre
    p = np.linalg.inv(T) @ np.append(target, 1.0)
    f = 0.5 * W / math.tan(math.radians(ctl.hfov) / 2)
    u, v = (0.5 * W + f * p[0] / p[2]) / W, (0.5 * H + f * p[1] / p[2]) / H
    assert u == pytest.approx(0.5 * (ROI[0] + ROI[2]), abs=0.02)
    assert v == pytest.approx(0.5 * (ROI[1] + ROI[3]) - 0.5 * TARGET_H, abs=0.02)


def test_a_look_at_is_planned_without_touching_the_controller_then_started_dropped_or_replanned():
    """The real-time service plans a look-at off its lock: planning changes no state; a command that
    came meanwhile drops the plan; a robot that moved meanwhile gets a plan from where it is."""
    m = K.model("RX160L")
    q0 = m.home_q.copy()
    q0[0], q0[1] = math.radians(150.0), math.radians(20.0)
    ctl = _parked_controller("rx160l", q0)
    look = schemas.ControlCommand(robot="rx160l", action="look_at", target=[0.0, 0.0, 1.6])
    target, q, epoch = ctl.begin_look_at(look)
    events = list(ctl.pending_events)
    plan = ctl.plan_look_at(target, q)
    assert plan is not None and plan.reason == "outside_workspace"
    assert ctl.recovery is None and ctl.look is None and ctl.pending_events == events
    # an operator's command while it was planned: the plan is stale
    ctl.on_control(schemas.ControlCommand(robot="rx160l", action="mode", mode="auto"), 0.0)
    ctl.finish_look_at(target, plan, q, epoch, 0.0)
    assert ctl.recovery is None and ctl.look is None
    assert ctl.pending_events[-1][0] == "look_at" and "dropped" in ctl.pending_events[-1][1]
    # the robot moved by 2° while it was planned: planned again from where it is
    target, q, epoch = ctl.begin_look_at(look)
    plan = ctl.plan_look_at(target, q)
    ctl.traj.q = ctl.traj.q + np.radians([2.0, 0, 0, 0, 0, 0])
    ctl.finish_look_at(target, plan, q, epoch, 0.0)
    assert ctl.recovery is not None
    assert np.allclose(ctl.recovery.plan.waypoints[0], ctl.traj.q)
    assert not np.allclose(plan.waypoints[0], ctl.traj.q)
    # a second look-at while the recovery runs only hands it the new target: nothing to plan
    assert ctl.begin_look_at(schemas.ControlCommand(robot="rx160l", action="look_at", target=[0.5, 0.0, 1.6])) is None
    assert np.allclose(ctl.recovery.look_target, [0.5, 0.0, 1.6])
