"""The handover's decisions without Zenoh and without sleeps: scripted tracks, overhead estimates
and robot states with their frame times go into HandoverLogic; the commands and events it
returns are checked."""
import numpy as np
import pytest

from middleware import keys, schemas
from middleware.config import load_studio
from services.handover.logic import HandoverLogic, HandoverParams, pose7_matrix
from services.handover.projection import project_presenter
from tests.test_handover_service import FRONT, _look_at_pose7


class Script:
    """Frame k at time k·dt: the overhead estimate, rx160l's state and cam1's track."""

    def __init__(self, pose7=None, hfov=40.0, **params):
        self.studio = load_studio()
        self.logic = HandoverLogic(self.studio, HandoverParams(retry_s=0.05, redetect_after_s=0.1, **params))
        self.pose7 = pose7 or _look_at_pose7(*FRONT)
        self.hfov, self.k, self.dt = hfov, 0, 0.04
        self.commands, self.events = [], []

    def projected(self, xy):
        return project_presenter(pose7_matrix(self.pose7), self.hfov, 640, 480, (xy[0], xy[1], 0.0),
                                 self.studio.presenter.height_m)

    def frame(self, xy, status="tracking", track=None, likelihood=0.8, overhead="tracking", identity=None,
              others=()):
        k, t = self.k, self.k * self.dt
        self.k += 1
        d = self.logic.on_track3d(schemas.Track3D(
            frame_seq=k, sim_time=t, wall_time=100.0 + t, x=xy[0], y=xy[1], z=0.0, spread=[0.05] * 3,
            likelihood=0.0 if overhead == "lost" else 0.05, status=overhead,
            confidence=0.2 if overhead == "ambiguous" else 1.0, others=[list(o) for o in others]), wall=100.0 + t)
        self._take(d)
        self.logic.on_robot_state(schemas.RobotState(
            robot="rx160l", seq=k, sim_time=t, wall_time=100.0 + t, q=[0.0] * 6, qd=[0.0] * 6,
            flange_pose=self.pose7, camera_pose=self.pose7, zoom_hfov_deg=self.hfov, focus_m=4.0))
        if track is None:
            p = self.projected(xy)
            track = (p.x, p.y, p.h)
        cov = [0.0] * 16
        cov[0] = cov[5] = 1.0
        d = self.logic.on_track2d(schemas.Track2D(
            camera="cam1", frame_seq=k, sim_time=t, wall_time=100.0 + t, x=track[0], y=track[1], h=track[2],
            theta=0.0, covariance=cov, likelihood=likelihood, status=status, identity=identity), wall=100.0 + t)
        return self._take(d)

    def _take(self, d):
        self.commands += d.commands
        self.events += d.events
        return d

    def sent(self, key, action=None):
        return [m for k, m in self.commands if k == key and (action is None or getattr(m, "action", None) == action)]


def test_a_lost_camera_is_initialized_at_the_overhead_projection_then_confirmed():
    s = Script()
    s.frame((0.3, 0.2), status="lost")
    s.frame((0.3, 0.2), status="lost")  # the tracker has not taken the init yet: no second one so soon
    inits = s.sent(keys.tracker_command("cam1"), "init")
    assert len(inits) == 1
    p = s.projected((0.3, 0.2))
    assert (inits[0].x, inits[0].y, inits[0].h) == pytest.approx((p.x, p.y, p.h), abs=0.5)
    # stamped with the time of the robot state it was projected with (the first frame's)
    assert inits[0].sim_time == 0.0
    assert s.logic.cams["cam1"].state == "reinitializing"
    for _ in range(20):  # the new lock, on the presenter: confirmed
        s.frame((0.3, 0.2))
    assert s.logic.cams["cam1"].state == "tracking"
    assert any(kind == "reacquired" for kind, _, _ in s.events)
    states = [m.state for m in s.sent(keys.camera_state("cam1"))]
    assert states[-2:] == ["reinitializing", "tracking"]


def test_a_presenter_out_of_view_makes_the_robot_look_at_the_overhead_estimate():
    s = Script()
    s.frame((6.0, 0.5), status="lost")  # far to the side of the front camera
    looks = s.sent(keys.controller_command("rx160l"), "look_at")
    assert len(looks) == 1 and s.logic.cams["cam1"].state == "searching"
    H = s.studio.presenter.height_m
    assert looks[0].target == pytest.approx([6.0, 0.5, 0.9 * H])
    assert not s.sent(keys.tracker_command("cam1"), "init")


def test_without_a_usable_overhead_estimate_the_tracker_is_asked_to_redetect():
    s = Script()
    for _ in range(5):  # 0.2 s > redetect_after_s
        s.frame((0.3, 0.2), status="lost", overhead="lost")
    assert len(s.sent(keys.tracker_command("cam1"), "redetect")) == 1
    assert s.logic.cams["cam1"].state == "searching"


def test_a_likelihood_collapse_stops_the_tracker_then_reinitializes_and_restarts_it():
    s = Script()
    for _ in range(25):
        s.frame((0.3, 0.2))
    assert s.logic.cams["cam1"].state == "tracking"
    s.commands.clear()
    for _ in range(10):  # the outline is gone: P(z|s) far under 10 % of P_ref
        s.frame((0.3, 0.2), likelihood=0.01)
        if s.sent(keys.tracker_command("cam1")):
            break
    actions = [m.action for m in s.sent(keys.tracker_command("cam1"))]
    assert actions[0] == "stop"
    assert any(kind == "loss" for kind, _, _ in s.events)
    for _ in range(3):  # the tracker reports stopped; the handover re-initializes and restarts it
        s.frame((0.3, 0.2), status="stopped", likelihood=0.0)
    actions = [m.action for m in s.sent(keys.tracker_command("cam1"))]
    assert actions[:3] == ["stop", "init", "start"]


def test_a_tracking_frame_in_flight_after_the_stop_does_not_leave_the_camera_waiting_for_a_lock():
    """The stop takes a frame to reach the tracker: the frame after it may still say tracking (it
    begins a lock to confirm), then every frame says stopped. The stopped tracker confirms nothing,
    so the handover re-initializes and restarts it."""
    s = Script()
    for _ in range(25):
        s.frame((0.3, 0.2))
    s.commands.clear()
    for _ in range(10):
        s.frame((0.3, 0.2), likelihood=0.01)
        if s.sent(keys.tracker_command("cam1")):
            break
    assert [m.action for m in s.sent(keys.tracker_command("cam1"))] == ["stop"]
    s.frame((0.3, 0.2))  # in flight: tracked before the stop arrived
    for _ in range(5):
        s.frame((0.3, 0.2), status="stopped", likelihood=0.0)
    actions = [m.action for m in s.sent(keys.tracker_command("cam1"))]
    assert actions[:3] == ["stop", "init", "start"]


def test_a_track_of_an_unknown_camera_is_counted_and_changes_nothing():
    s = Script()
    d = s.logic.on_track2d(schemas.Track2D(camera="cam9", frame_seq=0, sim_time=0.0, wall_time=0.0, x=1, y=1, h=1,
                                           theta=0.0, covariance=[0.0] * 16, likelihood=0.5, status="tracking"))
    assert d.commands == [] and d.events == [] and s.logic.counters["unknown_camera"] == 1


def test_the_same_inputs_give_the_same_decisions():
    runs = []
    for _ in range(2):
        s = Script()
        for k in range(30):
            s.frame((0.3 + 0.01 * k, 0.2), status="lost" if k < 3 else "tracking",
                    likelihood=0.01 if 18 <= k < 22 else 0.8)
        runs.append([(k, schemas.encode(m)) for k, m in s.commands])
    assert runs[0] == runs[1] and len(runs[0]) > 3


def _controller_event(kind, t, **data):
    return schemas.Event(source="controller_rx160l", kind=kind, reason=kind, wall_time=100.0 + t, sim_time=t,
                         robot="rx160l", camera="cam1", data=data)


def test_a_robot_recovering_into_its_workspace_is_not_asked_to_look_again_until_it_is_back():
    s = Script()
    look_key = keys.controller_command("rx160l")
    s.frame((6.0, 0.5), status="lost")
    assert len(s.sent(look_key, "look_at")) == 1
    # the controller answers with a 1.5 s recovery (parked outside the box), then looks by itself
    s.logic.on_controller_event(_controller_event("recovery", s.k * s.dt, code="outside_workspace",
                                                  phase="start", duration_s=1.5))
    for _ in range(50):  # 2 s: past look_at_retry_s, within the recovery's hold
        s.frame((6.0, 0.5), status="lost")
    assert len(s.sent(look_key, "look_at")) == 1
    assert s.logic.counters["look_at_held_recovery"] > 0
    s.logic.on_controller_event(_controller_event("recovery", s.k * s.dt, code="outside_workspace", phase="done"))
    s.frame((6.0, 0.5), status="lost")
    s.frame((6.0, 0.5), status="lost")  # (retry_s spans two frames)
    assert len(s.sent(look_key, "look_at")) == 2  # back in the box: asked again at once


def test_a_look_at_refused_as_outside_the_workspace_waits_before_the_next():
    s = Script(recovery_wait_s=3.0)
    look_key = keys.controller_command("rx160l")
    s.frame((6.0, 0.5), status="lost")
    s.logic.on_controller_event(_controller_event("refused", s.k * s.dt, code="outside_workspace"))
    for _ in range(50):  # 2 s: a blind retry would have come after 1 s
        s.frame((6.0, 0.5), status="lost")
    assert len(s.sent(look_key, "look_at")) == 1
    for _ in range(30):
        s.frame((6.0, 0.5), status="lost")
    assert len(s.sent(look_key, "look_at")) == 2
    # a refusal for another reason (e-stop) keeps the usual retry
    s.logic.on_controller_event(_controller_event("refused", s.k * s.dt, code="estop"))
    for _ in range(30):
        s.frame((6.0, 0.5), status="lost")
    assert len(s.sent(look_key, "look_at")) == 3


class TwoCameras:
    """Frame k: the overhead estimate, both robots' states and both cameras' tracks of the TRUE
    presenter (each camera's projection of where she really is)."""

    CAMS = {"cam1": ("rx160l", ((0.0, -4.0, 1.6), (0.3, 0.2, 1.5))),  # in front of her
            "cam2": ("rx90", ((4.5, 0.2, 1.6), (0.3, 0.2, 1.5)))}  # at her side, looking along −x

    def __init__(self, **params):
        self.studio = load_studio()
        self.logic = HandoverLogic(self.studio, HandoverParams(retry_s=0.05, **params))
        self.pose7 = {c: _look_at_pose7(*v[1]) for c, v in self.CAMS.items()}
        self.k, self.commands, self.events = 0, [], []

    def frame(self, true_xy, overhead_xy, cam2_on=None):
        k, t = self.k, self.k * 0.04
        self.k += 1
        for d in [self.logic.on_track3d(schemas.Track3D(
                frame_seq=k, sim_time=t, wall_time=100.0 + t, x=overhead_xy[0], y=overhead_xy[1], z=0.0,
                spread=[0.05] * 3, likelihood=0.05, status="tracking"), wall=100.0 + t)]:
            self.commands += d.commands
        for cam, (robot, _) in self.CAMS.items():
            pose7 = self.pose7[cam]
            self.logic.on_robot_state(schemas.RobotState(
                robot=robot, seq=k, sim_time=t, wall_time=100.0 + t, q=[0.0] * 6, qd=[0.0] * 6,
                flange_pose=pose7, camera_pose=pose7, zoom_hfov_deg=40.0, focus_m=4.0))
        for cam in self.CAMS:
            xy = cam2_on if cam == "cam2" and cam2_on is not None else true_xy
            p = project_presenter(pose7_matrix(self.pose7[cam]), 40.0, 640, 480, (xy[0], xy[1], 0.0),
                                  self.studio.presenter.height_m)
            cov = [0.0] * 16
            cov[0] = cov[5] = 1.0
            d = self.logic.on_track2d(schemas.Track2D(
                camera=cam, frame_seq=k, sim_time=t, wall_time=100.0 + t, x=p.x, y=p.y, h=p.h, theta=p.theta,
                covariance=cov, likelihood=0.8, status="tracking"), wall=100.0 + t)
            self.commands += d.commands
            self.events += d.events


@pytest.mark.parametrize("agree", [0.15, None])
def test_two_cameras_that_place_her_together_overrule_a_drifting_overhead_estimate(agree):
    """The overhead estimate drifts 0.4 m sideways of cam1's line of sight (along cam2's): cam1's
    confirmed track is 1.2·h from the projection, cam2's still near it. Their neck rays meet where
    she is, at her size in both: cam1 keeps tracking. Without the rule, the distance test stops it."""
    s = TwoCameras(cameras_agree_m=agree)
    her = (0.3, 0.2)
    for _ in range(10):
        s.frame(her, her)
    assert s.logic.tracking() == {"cam1": True, "cam2": True}
    for _ in range(10):
        s.frame(her, (0.7, 0.2))
    stops = [m for k, m in s.commands if k == keys.tracker_command("cam1") and m.action == "stop"]
    if agree is None:
        assert stops and not s.logic.tracking()["cam1"]
    else:
        assert not stops and s.logic.tracking() == {"cam1": True, "cam2": True}
        assert s.logic.counters["overhead_overruled"] >= 8


def test_a_second_camera_on_someone_else_does_not_overrule_the_overhead():
    """cam2 follows a person nearer its lens on the same line of sight (its neck ray still passes
    through her, at twice her size there): the two tracks do not fit one presenter, and cam2's
    own distance test finds it off too; cam1's distance test stops it as before."""
    s = TwoCameras()
    her = (0.3, 0.2)
    for _ in range(10):
        s.frame(her, her)
    for _ in range(10):
        s.frame(her, (0.7, 0.2), cam2_on=(2.5, 0.2))
    assert [m for k, m in s.commands if k == keys.tracker_command("cam1") and m.action == "stop"]
    # overruled only at the first frame, against cam2's track of the frame before (still on her)
    assert s.logic.counters["overhead_overruled"] <= 1


def test_while_the_overhead_is_ambiguous_a_lost_camera_is_held_then_initialized_on_her():
    """A twin passes close: the overhead says ambiguous. The lost camera gets no init, no look_at and
    no face re-detection until ambiguous_hold_s after the overhead is sure again (Events hold and
    resume, with the overhead's evidence); then the usual init at the projection."""
    s = Script(ambiguous_hold_s=0.4)
    for _ in range(5):
        s.frame((0.3, 0.2))
    s.commands.clear()
    for _ in range(25):  # 1 s ambiguous, the camera lost
        s.frame((0.3, 0.2), status="lost", overhead="ambiguous", others=[(0.3, -0.2)])
    for _ in range(5):  # 0.2 s sure again: still within ambiguous_hold_s
        s.frame((0.3, 0.2), status="lost")
    assert not s.sent(keys.tracker_command("cam1"), "init")
    assert not s.sent(keys.tracker_command("cam1"), "redetect")
    assert not s.sent(keys.controller_command("rx160l"), "look_at")
    assert s.logic.counters["acquire_held_ambiguous"] > 0
    holds = [f for kind, _, f in s.events if kind == "hold"]
    assert holds and holds[0]["data"]["others"] == [[0.3, -0.2]] and holds[0]["data"]["confidence"] == 0.2
    assert [kind for kind, _, _ in s.events].count("resume") == 1
    for _ in range(10):
        s.frame((0.3, 0.2), status="lost")
    inits = s.sent(keys.tracker_command("cam1"), "init")
    assert inits and inits[0].x == pytest.approx(s.projected((0.3, 0.2)).x, abs=0.5)


def _confirmed_then_overhead_jumps(identity, overhead_jump="tracking", others=((0.3, 0.2),), **params):
    """cam1 tracks her (confirmed); then the overhead estimate goes 0.6 m to her side (onto someone
    else in her colours: it lists her, where cam1's track stays, among its ``others``)."""
    s = Script(set_pieces=[], **params)
    her = (0.3, 0.2)
    for _ in range(25):
        s.frame(her, identity=identity)
    assert s.logic.cams["cam1"].state == "tracking"
    p = s.projected(her)
    s.commands.clear()
    for _ in range(25):
        s.frame((0.9, 0.2), track=(p.x, p.y, p.h), identity=identity, overhead=overhead_jump,
                others=[list(o) for o in others])
    return s


def test_a_track_with_her_head_identity_is_not_re_anchored_towards_the_overhead():
    s = _confirmed_then_overhead_jumps(identity=0.85)
    assert not s.sent(keys.tracker_command("cam1"))  # no stop, no re-anchor init
    assert s.logic.cams["cam1"].state == "tracking"
    refused = [f for kind, _, f in s.events if kind == "reanchor_refused"]
    assert len(refused) == 1  # once per disagreement, with its evidence
    ev = refused[0]["data"]
    assert ev["identity"] == 0.85 and ev["overhead"] == pytest.approx([0.9, 0.2], abs=1e-3)
    assert ev["track"][0] != ev["projection"][0]


def test_with_nobody_like_her_near_the_overhead_overrules_a_matching_head():
    """The same disagreement with nobody in her colours on the overhead's floor: the track that
    holds a head steadily is off her (a drift onto the set, a person in other clothes), and the
    overhead estimate is the better evidence — the track is re-anchored or stopped."""
    s = _confirmed_then_overhead_jumps(identity=0.85, others=())
    acts = [m.action for m in s.sent(keys.tracker_command("cam1"))]
    assert acts and acts[0] in ("init", "stop")
    assert not [kind for kind, _, _ in s.events if kind == "reanchor_refused"]


def test_a_track_with_a_poor_head_identity_still_yields_to_the_overhead():
    s = _confirmed_then_overhead_jumps(identity=0.3)
    acts = [m.action for m in s.sent(keys.tracker_command("cam1"))]
    assert acts and acts[0] in ("init", "stop")  # re-anchored or stopped, as before
    assert not [kind for kind, _, _ in s.events if kind == "reanchor_refused"]


def test_just_after_an_ambiguous_overhead_a_confirmed_track_is_kept_without_identity():
    """The overhead was ambiguous a moment ago and comes back 0.6 m off cam1's track: within
    ambiguous_hold_s the track is kept even with no head identity to weigh."""
    s = Script(set_pieces=[], ambiguous_hold_s=2.0)
    her = (0.3, 0.2)
    for _ in range(25):
        s.frame(her)
    p = s.projected(her)
    s.frame(her, overhead="ambiguous", others=[(0.9, 0.2)])
    s.commands.clear()
    for _ in range(25):  # 1 s, within the hold
        s.frame((0.9, 0.2), track=(p.x, p.y, p.h))
    assert not s.sent(keys.tracker_command("cam1"))
    assert s.logic.cams["cam1"].state == "tracking"
    assert any(kind == "reanchor_refused" for kind, _, _ in s.events)
