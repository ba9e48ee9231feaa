"""Controller safety (services/robot_controller/safety.py): watchdog hold, e-stop latch, jog expiry,
keep-out zone and workspace box, together with the real trajectory generator."""
from __future__ import annotations

import numpy as np
import pytest

from robot_models import kinematics as K
from services.robot_controller import safety as S
from services.robot_controller.trajectory import CYCLE_S, JointTrajectory

DT = CYCLE_S


def _cycle(sup: S.Supervisor, tr: JointTrajectory, now: float, dq_auto: np.ndarray):
    d = sup.decide(now)
    if d.motion == "brake":
        sp = tr.step_brake()
    elif d.motion == "stop":
        sp = tr.step_stop()
    else:
        sp = tr.step_velocity(dq_auto)
    return d, sp


def test_watchdog_decelerates_holds_and_resumes():
    m = K.model("RX160L")
    tr = JointTrajectory(m)
    tr.reset(m.home_q)
    sup = S.Supervisor()
    dq_auto = S.estop_speed_cap(m) * np.array([0.5, 0.2, -0.3, 0.4, 0.8, -0.6])
    now, events = 0.0, []
    # 2 s of tracks at 25 Hz: automatic motion
    for k in range(500):
        now = k * DT
        if k % 10 == 0:
            sup.on_track(now, True)
        d, sp = _cycle(sup, tr, now, dq_auto)
        events += d.events
        assert d.motion == "auto"
    assert np.linalg.norm(tr.dq) > 0.1
    # tracks stop arriving: still auto until 300 ms old, then stop and hold
    last_track = 499 // 10 * 10 * DT
    motions, a_prev = [], tr.ddq.copy()
    for k in range(500, 1000):
        now = k * DT
        d, sp = _cycle(sup, tr, now, dq_auto)
        events += d.events
        motions.append((now, d.motion, d.watchdog))
        # the deceleration stays within the acceleration and jerk limits
        assert np.all(np.abs(sp.ddq) <= m.max_accel)
        assert np.all(np.abs(sp.ddq - a_prev) <= m.max_jerk * DT * (1 + 1e-6))
        a_prev = sp.ddq
    first_stop = next(t for t, mo, _ in motions if mo == "stop")
    assert first_stop - last_track == pytest.approx(0.3, abs=DT + 1e-9)
    assert all(mo == "stop" and wd == "holding" for t, mo, wd in motions if t >= first_stop)
    assert tr.standstill
    held = tr.q.copy()
    for k in range(1000, 1100):
        _cycle(sup, tr, k * DT, dq_auto)
    np.testing.assert_array_equal(tr.q, held)  # holds
    assert ("watchdog", "no fresh tracking track for 304 ms") in events or any(
        kind == "watchdog" and "no fresh" in why for kind, why in events)
    # tracking returns: automatic framing resumes by itself
    now = 1100 * DT
    sup.on_track(now, True)
    d = sup.decide(now)
    assert d.motion == "auto" and d.watchdog == "ok"
    assert any(kind == "watchdog" and "resumed" in why for kind, why in d.events)


def test_watchdog_holds_at_once_when_the_tracker_reports_lost():
    sup = S.Supervisor()
    sup.on_track(1.0, True)
    assert sup.decide(1.01).motion == "auto"
    sup.on_track(1.04, False)  # fresh, but status "lost"
    assert sup.decide(1.05).motion == "stop"
    # an old track arriving late does not count as fresh
    sup.on_track(0.5, True)
    assert sup.decide(1.06).motion == "stop"


@pytest.mark.parametrize("name", ["RX90", "RX160L"])
def test_estop_latches_and_brakes_to_standstill_within_100_ms(name):
    m = K.model(name)
    cap = S.estop_speed_cap(m)
    tr = JointTrajectory(m, speed_cap=cap)
    tr.reset(m.home_q)
    sup = S.Supervisor()
    dq_auto = m.max_speed * np.array([1, -1, -1, -1, -1, 1])  # full speed asked, away from the limits
    for k in range(150):  # reach the speed cap on every joint
        sup.on_track(k * DT, True)
        _cycle(sup, tr, k * DT, dq_auto)
    np.testing.assert_allclose(np.abs(tr.dq), cap, rtol=1e-3)
    t0 = 150 * DT  # the e-stop arrives now: the brake acts from this cycle's setpoint on
    sup.on_control(t0, "estop", reason="operator")
    stopped_at = None
    for k in range(150, 250):
        now = k * DT
        sup.on_track(now, True)  # fresh tracks keep coming: the latch must win
        d, sp = _cycle(sup, tr, now, dq_auto)
        assert d.motion == "brake" and d.phase == "estop"
        assert np.all(np.abs(sp.ddq) <= m.max_accel)
        if stopped_at is None and np.all(sp.dq == 0.0):
            stopped_at = now + DT  # the setpoint of the cycle at ``now`` holds at now + 4 ms
    assert stopped_at is not None and stopped_at - t0 <= S.ESTOP_STOP_S + 1e-9
    # resume and jog do not clear the latch; only reset does
    sup.on_control(0.0, "resume")
    sup.on_control(2.0, "jog", jog={"pan": 0.5})
    assert sup.decide(2.01).motion == "brake"
    sup.on_control(2.02, "reset")
    assert sup.decide(2.03).motion == "jog"  # the jog switched to manual; still valid
    sup.on_control(2.04, "resume")
    sup.on_track(2.05, True)
    assert sup.decide(2.06).motion == "auto"


def test_jog_expires_after_300_ms_and_rejects_bad_axes():
    sup = S.Supervisor()
    sup.on_track(0.0, True)
    sup.on_control(0.0, "mode", mode="manual")
    assert sup.decide(0.01).motion == "stop"  # manual without a jog: stand still
    sup.on_control(1.0, "jog", jog={"pan": 0.4, "zoom": -1.0})
    d = sup.decide(1.2)
    assert d.motion == "jog" and d.jog["pan"] == 0.4 and d.jog["zoom"] == -1.0 and d.jog["x"] == 0.0
    assert sup.decide(1.29).motion == "jog"
    d = sup.decide(1.31)
    assert d.motion == "stop" and all(v == 0.0 for v in sup.jog.current(1.31).values())
    with pytest.raises(S.SafetyError, match="jog axis 'roll'"):
        sup.on_control(2.0, "jog", jog={"roll": 0.1})
    with pytest.raises(S.SafetyError, match="jog.pan"):
        sup.on_control(2.0, "jog", jog={"pan": 1.5})
    with pytest.raises(S.SafetyError, match="mode"):
        sup.on_control(2.0, "mode", mode="turbo")
    # hand back to automatic
    sup.on_control(3.0, "resume")
    sup.on_track(3.0, True)
    assert sup.decide(3.01).motion == "auto"


def _rx160l_in_studio():
    m = K.model("RX160L")
    return m, K.base_transform((-1.0, -3.6, 0.0), 90.0)


def test_keepout_zone_stops_motion_towards_the_presenter_and_allows_backing_off():
    m, base_T = _rx160l_in_studio()
    guard = S.MotionGuard(m, base_T, keepout_radius_m=1.0, margin_m=0.1)
    q = m.home_q.copy()
    cam = (base_T @ K.fk(m, q)["camera_optical"])[:3, 3]
    presenter = cam[:2] + np.array([0.0, 1.5])  # 1.5 m in front of the lens
    ko, _ = guard.check(q, presenter)
    assert ko > 0
    # J2 forward tips the arm towards the presenter (+y in the world)
    towards = np.zeros(6)
    towards[1] = 0.5
    tr = JointTrajectory(m)
    tr.reset(q)
    min_clear = np.inf
    for _ in range(750):
        g = guard.filter(tr.q, towards, presenter)
        tr.step_velocity(g.dq)
        ko, _ = guard.check(tr.q, presenter)
        min_clear = min(min_clear, ko + guard.radius)
    assert min_clear >= 1.0  # no link point ever came within the 1.0 m keep-out radius
    g = guard.filter(tr.q, towards, presenter)
    assert g.scale < 0.05 and g.reason == "keep-out"
    g = guard.filter(tr.q, -towards, presenter)  # backing off is always allowed
    assert g.scale == 1.0


def test_keepout_already_violated_allows_only_increasing_clearance():
    m, base_T = _rx160l_in_studio()
    guard = S.MotionGuard(m, base_T, keepout_radius_m=1.0)
    q = m.home_q.copy()
    cam = (base_T @ K.fk(m, q)["camera_optical"])[:3, 3]
    presenter = cam[:2] + np.array([0.0, 0.6])  # the presenter walked up to the camera
    assert guard.check(q, presenter)[0] < 0
    towards, away = np.zeros(6), np.zeros(6)
    towards[1], away[1] = 0.3, -0.3
    assert guard.filter(q, towards, presenter).scale == 0.0
    assert guard.filter(q, away, presenter).scale == 1.0


def test_workspace_box_limits_motion():
    m, base_T = _rx160l_in_studio()
    guard = S.MotionGuard(m, base_T, workspace_max=(4.5, 3.5, 2.0))  # low ceiling at 2 m
    q = m.home_q.copy()
    up = np.zeros(6)
    up[2] = -0.6  # J3 back: the forearm rises
    tr = JointTrajectory(m)
    tr.reset(q)
    for _ in range(750):
        tr.step_velocity(guard.filter(tr.q, up, None).dq)
        assert guard.check(tr.q, None)[1] >= 0.0
    g = guard.filter(tr.q, up, None)
    assert g.scale < 0.05 and g.reason == "workspace"


def test_guard_refuses_bad_configuration():
    m, base_T = _rx160l_in_studio()
    with pytest.raises(S.SafetyError, match="keepout_radius_m"):
        S.MotionGuard(m, base_T, keepout_radius_m=-1)
    with pytest.raises(S.SafetyError, match="empty"):
        S.MotionGuard(m, base_T, workspace_min=(0, 0, 0), workspace_max=(0, 1, 1))


def test_speed_cap_is_derived_from_the_models_accelerations():
    """Safety finding (b): v ≤ a_brake · (100 ms − one cycle), per joint, from the model — not a constant."""
    from dataclasses import replace

    from services.robot_controller.framing import MotionMapper
    from services.robot_controller.trajectory import BRAKE_ACCEL_FRACTION

    for name in ("RX160L", "RX90"):
        m = K.model(name)
        cap = S.estop_speed_cap(m)
        np.testing.assert_allclose(cap, BRAKE_ACCEL_FRACTION * m.max_accel * (S.ESTOP_STOP_S - DT))
        assert np.all(cap / (BRAKE_ACCEL_FRACTION * m.max_accel) + DT <= S.ESTOP_STOP_S + 1e-12)
        slow = replace(m, max_accel=m.max_accel * 0.5)  # a weaker brake: half the cap
        np.testing.assert_allclose(S.estop_speed_cap(slow), cap * 0.5)
        strong = replace(m, max_accel=m.max_accel * 100)  # never above the joint's own max speed
        np.testing.assert_allclose(S.estop_speed_cap(strong), m.max_speed)
        base_T = K.base_transform((0.0, -3.0, 0.0), 90.0)
        np.testing.assert_allclose(MotionMapper(m, base_T).speed_cap, cap)
        np.testing.assert_allclose(MotionMapper(m, base_T, speed_fraction=0.5).speed_cap, 0.5 * cap)
    with pytest.raises(S.SafetyError, match="reaction_s"):
        S.estop_speed_cap(K.model("RX90"), stop_s=0.004)


@pytest.mark.parametrize("name,seed", [("RX160L", 0), ("RX90", 1)])
def test_every_automatic_interface_stays_under_the_cap_and_the_brake_stops_in_100_ms(name, seed):
    """Velocity targets beyond the max speed, the limit brake zone (position interface), position
    moves across the range and the watchdog stop: |q̇| ≤ cap on every cycle, and from any state
    reached that way the e-stop brake stands still within 100 ms."""
    m = K.model(name)
    cap = S.estop_speed_cap(m)
    rng = np.random.default_rng(seed)
    tr = JointTrajectory(m, speed_cap=cap)
    tr.reset(m.home_q)
    worst = 0.0
    states = []
    for phase in range(12):
        kind = phase % 4
        target = rng.uniform(-2, 2, m.dof) * m.max_speed if kind < 2 else rng.uniform(m.lower, m.upper)
        for _ in range(int(rng.integers(50, 400))):
            if kind < 2:
                sp = tr.step_velocity(target)  # runs into the limits: the brake zone acts
            elif kind == 2:
                sp = tr.step_position(target)
            else:
                sp = tr.step_stop()
            worst = max(worst, float(np.max(np.abs(sp.dq) / cap)))
            assert np.all(sp.q <= m.upper + 1e-12) and np.all(sp.q >= m.lower - 1e-12)
            states.append((sp.q, sp.dq, sp.ddq))
    assert worst <= 1.0 + 1e-9
    assert worst > 0.99  # the cap was reached, so it was really tested
    for i in rng.choice(len(states), 40, replace=False):
        q, dq, ddq = states[i]
        br = JointTrajectory(m, speed_cap=cap)
        br.reset(q, dq, ddq)
        n = 0
        while not np.all(br.dq == 0.0):
            br.step_brake()
            n += 1
        assert (n + 1) * DT <= S.ESTOP_STOP_S + 1e-9  # + the cycle until the brake acts


def test_link_points_of_no_poses_and_of_one_pose_are_consistent():
    """The batched link points: none for no poses; one pose's points equal its row of a batch."""
    m = K.model("RX160L")
    none = S.link_points(m, np.zeros((0, m.dof)), np.eye(4))
    one = S.link_points(m, m.home_q[None], np.eye(4))
    batch = S.link_points(m, np.stack([m.home_q, m.home_q + 0.1]), np.eye(4))
    assert none.shape == (0, one.shape[1], 3)
    np.testing.assert_array_equal(batch[0], one[0])
