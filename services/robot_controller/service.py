"""Robot camera controller service (paper Sec. III-F): one process per robot.

Wraps the pure modules (framing law, zoom/focus law, motion mapper, safety supervisor, keep-out
guard, ruckig trajectory, FreeD) with Zenoh I/O:

- in: ``Track2D`` of its camera, ``Track3D`` (presenter position: keep-out zone, focus, hold-angle
  distance), ``RobotState`` (measured joints), ``ActiveScene`` and ``RoiOverride`` (what to frame),
  ``ControlCommand`` (e-stop, reset, mode, jog, look_at);
- out: joint setpoints through the robot's driver (``robots[].driver``: ``sim`` = ``RobotCommand``
  into the simulator's low-level interface, ``visca`` = a PTZ head over UDP; drivers/), ``ControllerState`` (mode, e-stop,
  watchdog, settle state of the scene on air — the run-down's acknowledgement), ``CameraPose`` and
  FreeD D1 packets over UDP at the frame rate, ``Event`` for every safety transition.

Clocks. The control cycle is 4 ms of the robot's clock (sim time in the simulator: the tracks carry
their frame's sim time, so latency compensation and the watchdog compare like with like).

- real time: a 250 Hz loop of the robot's clock; each cycle sends one position setpoint (the
  paper: "the robot controller send commands to the robot with a cycle time of 4msec"). The
  robot clock is carried between RobotStates at its measured rate (:class:`ClockRate`), so a
  simulator slower than the wall clock gets its cycles that much further apart.
- lockstep: the controller is a lockstep consumer. For frame k it waits for its camera's Track2D of
  frame k (at most ``track_wait_s`` of wall time, so a dead tracker cannot stall the studio — the
  watchdog then holds the robot), runs the ten 4 ms cycles of the next frame interval and sends
  them as one ``RobotCommand.q_seq`` that the simulator applies one per tick; then it acknowledges
  frame k. The cycle code is the same in both modes. While e-stopped (or holding) it keeps doing
  so — the brake's setpoints, then the same joints every tick — so a lockstep studio keeps running
  and the robot's state stream shows it standing (tests/test_controller_service.py).
- latency-true lockstep (``latency``, default ``studio.sim.latency`` = ``measured``): a track does
  not act at once. The Track2D of frame k, and every Track3D, takes effect from the first cycle at
  or after t_k + L (latency.py); the cycles before run on the previous track, and an L above a frame
  period lands the track in a later interval. L is measured per message (its arrival minus its
  frame's publication stamp ``wall_time``, plus one cycle's compute time) or a configured number
  of seconds (deterministic: same scenario + seed ⇒ same frames); ``zero`` applies every track on
  arrival, the frame's own interval (processing costs no sim time). A look-at that names the frame
  it was decided on (``source_sim_time``: the handover's) follows the same rule; every other
  ControlCommand (the operator's e-stop, jog, mode) acts on arrival.

Speeds. Every motion but the e-stop brake — framing, jog, the watchdog's stop and the handover's
``look_at`` — runs under ``safety.estop_speed_cap`` per joint (from the model's accelerations: the
brake then stops within 100 ms). ``look_at`` turns the camera with the framing law's pan/tilt axes,
proportional to the angle still to turn and limited by the active scene's balance speeds, instead
of a full-speed joint move.

Recovery. A robot can be parked anywhere within its joint limits, also with its camera outside the
workspace box or a link inside the keep-out zone; a look-at from there would be refused by the
motion guard. A ``look_at`` then starts with a recovery move in joint space (recovery.py): slow
(``recovery_speed_fraction`` × the e-stop speed cap per joint), its path checked against the
keep-out and the box before it starts and filtered by the keep-out guard every cycle, reported as
Events of kind ``recovery`` (``data``: code, phase start | done | timed_out | cancelled, path,
planned duration, from / to in degrees); the look-at follows once it is done.

Look move. Where it can, the controller plans that recovery to end at the look pose itself (the
camera on the target, solved by inverse kinematics, inside the box and clear of the keep-out):
the path is slow only while it is outside the box (the recovery, ``done`` once it is back
inside) and runs on, without a stop, at ``look_move_speed_fraction`` × the e-stop speed cap to
the look pose, so the look-at after it has (almost) nothing left to turn. A look-at from inside
the box that would turn the camera more than ``look_move_deg`` is the same planned joint-space
move (a robot parked turned away from the set), instead of a pan at the balance speed. During a
look move the lens goes to the scene's target height, and a new tracking lock once it is inside
the box hands over to the framing law. Every look-at aims her head where the scene wants it (half
the target height above the ROI's centre). A path that cannot be planned falls back to the
recovery into the box and the pan. In real time a look-at is planned on a worker thread, off the
control loop's lock (its inverse kinematics and path checks take many 4 ms cycles, and the
250 Hz cycles must go on meanwhile): from the joints at the request; if another command came meanwhile the
plan is dropped, and if the robot moved meanwhile by more than ``LOOK_REPLAN_DEG`` it is planned
again from where the robot is. In lockstep it is planned at once (the sim's clock waits anyway).
A refused command's
Event carries ``data["code"]`` (safety.SafetyError.code), so the handover can tell a robot that is
recovering from one that cannot do it.

Shot recall. A scene camera that names a shot (``CameraScene.shot``) is recalled from the shot
store under the studio's ``data_dir`` (``shots_db``, written by the REST API) instead of framed:
``services.shots.recall.RecallDriver`` moves to the stored joints and zoom, then servos on ESM.
While such a scene is on air the controller subscribes to its camera's frames; they go into a
one-slot mailbox (keep-latest) and a worker thread aligns the newest one that shows the robot at
its target, so the alignment never holds up the bus's callbacks. The recall's convergence settles
the take; a missing shot, a lost template or a target in the keep-out fails it.

Following the overhead estimate (``follow_overhead_s``). When the camera's tracker reports its
track lost — the presenter behind a set piece, a loss declared, a re-initialisation under way —
the paper's controller stops and waits for the overhead tracker to re-initialise the camera
tracker. Here automatic framing follows the overhead estimate instead, projected into the camera
with the configured presenter height (the handover's projection), for at most
``follow_overhead_s`` after the last tracking frame: the viewer keeps a camera that moves with
her, and she is in the scene's ROI when she comes out from behind the flat, before the handover's
init has even run. Pan and tilt follow it; the zoom holds (there is no measured h to zoom on, and a
zoom under the handover's init would make its scale stale); the focus follows her overhead range.
The watchdog and the phase then read ``overhead``; a take never settles on it (the settle
acknowledgement stays the camera's own track's). It starts only once the camera has tracked her,
so start-up is the handover's look-at and init as before, and a silent tracker (no track at all)
is a fault the watchdog holds for, as before.

Departure from the paper: the paper requests tracker data every 100 ms; here every track is used
as it arrives (25 Hz), which is what brings the reaction delay under the issue's 80 ms.
"""
from __future__ import annotations

import collections
import logging
import math
import socket
import threading
import time
from dataclasses import dataclass, replace
from typing import Annotated, Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from middleware import keys, schemas
from middleware.config import Robot, StudioConfig, resolve_path, validate
from middleware.service import Service, ServiceConfig, run_main
from robot_models import kinematics as K
from services.handover.projection import NECK_FRACTION, project_presenter

from . import framing, freed, latency, recovery, safety, trajectory
from .drivers import DriverError, make_driver

log = logging.getLogger("studio.controller")

CYCLE_S = trajectory.CYCLE_S
CLOCK_RESTART_S = 1.0  # the robot clock jumping back by more than this: a restarted sim, a new clock
RESYNC_CYCLES = 5  # real time: how far (in cycles) the cycle grid may drift from the robot clock
# the tracker statuses that mean it had her and lost her: the framing may follow the overhead
# estimate (lost by its own tests or the handover's, or stopped by the handover to re-initialise)
FOLLOW_STATUSES = ("lost", "stopped")


class ClockRate:
    """The robot clock's rate against the wall clock, from its (clock, wall) samples.

    Between two RobotStates the controller carries the robot clock forward by the wall time
    since the last one, times this rate. A real robot's clock is the wall clock (rate 1); a
    simulator run at ``realtime_factor`` 0.5 advances half as fast, and its states come in
    bursts after each render: extrapolated at rate 1, the clock would run ahead of the robot's
    by half the render time, and every track would look that much older than it is (to the
    watchdog and to the latency compensation). The rate is measured over ``window_s`` of wall
    time and restarts with a new clock (a clock going back)."""

    def __init__(self, window_s: float = 2.0, lo: float = 0.01, hi: float = 10.0):
        self.window_s, self.lo, self.hi = window_s, lo, hi
        self.rate = 1.0
        self._anchor: tuple[float, float] | None = None

    def sample(self, clock: float, wall: float) -> None:
        if self._anchor is None or clock < self._anchor[0]:
            self._anchor = (clock, wall)
            return
        c0, w0 = self._anchor
        if wall - w0 >= self.window_s:
            self.rate = min(self.hi, max(self.lo, (clock - c0) / (wall - w0)))
            self._anchor = (clock, wall)
# × each joint's max acceleration: a recovery brakes into its waypoints this gently (the jerk-limited
# servo lags a velocity target, so the approach leaves it room)
RECOVERY_DECEL = 0.25
# a look-at planned off the lock is planned again when the robot moved more than this meanwhile
LOOK_REPLAN_DEG = 0.5


def _collinear(a: np.ndarray, b: np.ndarray) -> bool:
    """Two joint-space steps along the same straight line (same direction)."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    return na > 1e-12 and nb > 1e-12 and float(a @ b) / (na * nb) > 1.0 - 1e-9


class ControllerParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    robot: str
    keepout_radius_m: float = Field(1.0, ge=0, le=5)
    watchdog_timeout_s: float = Field(0.3, gt=0, le=5)
    jog_timeout_s: float = Field(0.3, gt=0, le=5)
    settle_timeout_s: float = Field(6.0, gt=0, le=60)
    settle_hold_s: float = Field(0.2, ge=0, le=5)  # inside the ROI and h within ±10 % this long = settled
    presenter_max_age_s: float = Field(1.0, gt=0)
    # while the camera's tracker reports its track lost (occluded, a loss declared, a re-init under
    # way), automatic framing follows the overhead estimate projected into the camera for at most
    # this long, so she is in the scene's ROI when she reappears; 0 holds at once (the paper's)
    follow_overhead_s: float = Field(8.0, ge=0, le=60)
    lockstep: bool | None = None  # default: studio.sim.lockstep
    track_wait_s: float = Field(1.0, gt=0, le=10)
    # lockstep: when a track reaches the cycles (latency.py): "measured" per message, "zero" (at once,
    # the frame's own interval), or seconds after its frame's sim time; default studio.sim.latency
    latency: Literal["measured", "zero"] | Annotated[float, Field(ge=0, le=5)] | None = None
    look_at_timeout_s: float = Field(5.0, gt=0, le=30)
    freed: bool = True
    # × safety.estop_speed_cap (the joint speed from which the e-stop brake stops within 100 ms)
    speed_fraction: float = Field(1.0, gt=0, le=1)
    # × the model's max jerk for every profile but the e-stop brake: smoother camera moves, and a
    # jerk-limited servo (the simulator's, a real drive's) has headroom to follow the setpoints
    jerk_fraction: float = Field(0.4, gt=0, le=1)
    look_at_gain: float = Field(3.0, gt=0, le=20)  # 1/s: look-at pan/tilt rate per radian still to turn
    look_at_done_deg: float = Field(0.5, gt=0, le=10)  # look-at ends within this angle of the target
    shots_db: str = "shots.sqlite"  # the shot store under the studio's data_dir (the API writes it)
    # recovery of a robot parked outside the workspace box or in the keep-out (recovery.py): joint
    # speeds × the e-stop speed cap; "inside": stop at the first pose inside the box by
    # recovery_margin_m on the way home, "home": go all the way to the model's home pose
    recovery_speed_fraction: float = Field(0.5, gt=0, le=1)
    recovery_stop: Literal["inside", "home"] = "inside"
    recovery_margin_m: float = Field(0.1, ge=0, le=2)
    # look move (module docstring): a look-at turning the camera more than look_move_deg (and one
    # from outside the box) is a planned joint-space move to the look pose; its part inside the box
    # at look_move_speed_fraction × the e-stop speed cap; 180: only from outside the box; look_move
    # false: never (a recovery into the box, then the look-at's pan)
    look_move: bool = True
    look_move_deg: float = Field(45.0, ge=0, le=180)
    look_move_speed_fraction: float = Field(1.0, gt=0, le=1)


@dataclass
class Recovery:
    plan: recovery.RecoveryPlan
    deadline: float
    look_target: np.ndarray | None  # the look-at that follows it
    index: int = 1  # the waypoint it moves to
    inside: bool = False  # back inside the box (the recovery proper over; the look move goes on)


@dataclass
class LookAt:
    deadline: float
    target: np.ndarray
    since: float = -math.inf  # when it started: a lock after it is the presenter found


class RobotController:
    """One robot's controller state; ``cycle(now)`` is one 4 ms control cycle (no I/O, no clock)."""

    def __init__(self, studio: StudioConfig, robot: Robot, params: ControllerParams):
        self.robot_cfg = robot
        self.params = params
        self.camera = robot.camera.id
        self.m = K.model(robot.model).narrowed(robot.limits_deg, robot.max_speed_dps)
        self.base_T = K.base_transform(robot.base.xyz, robot.base.yaw_deg)
        self.law = framing.FramingLaw()
        self.zf = framing.ZoomFocusLaw(robot.camera.hfov_range_deg, robot.camera.focus_range_m,
                                       lens=framing.LensModel(robot.camera.zoom_travel_s, robot.camera.focus_travel_s))
        self.mapper = framing.MotionMapper(self.m, self.base_T, speed_fraction=params.speed_fraction)
        self.guard = safety.MotionGuard(self.m, self.base_T, keepout_radius_m=params.keepout_radius_m)
        self.sup = safety.Supervisor(params.watchdog_timeout_s, params.jog_timeout_s)
        # every motion but the e-stop brake stays under the speed from which that brake stops in 100 ms
        self.traj = trajectory.JointTrajectory(self.m, speed_cap=self.mapper.speed_cap,
                                               jerk_fraction=params.jerk_fraction)
        self.initialized = False
        self.track: framing.TrackSample | None = None
        self.presenter: np.ndarray | None = None
        self.presenter_stamp = -math.inf
        self.presenter_height_m = studio.presenter.height_m  # the configured height, as the handover's
        self._overhead_sample: tuple[float, framing.TrackSample, tuple[np.ndarray, float]] | None = None
        self.track_status = ""  # the newest Track2D's status
        self.scene: framing.SceneFraming | None = None
        self.scene_msg: schemas.CameraScene | None = None
        self.scene_id = ""
        self.take_id = -1
        self.roi_override: tuple[float, float, float, float] | None = None
        self.settle = "idle"
        self.settle_since = 0.0
        self.settle_ok_since: float | None = None
        self.hfov = float(np.mean(robot.camera.hfov_range_deg))
        self.focus = 3.0
        self.z_ref: float | None = None
        self.look: LookAt | None = None
        self.recovery: Recovery | None = None
        self.control_epoch = 0  # counts commands other than look_at: a look-at planned before one is stale
        # the presenter's head and shoulders (head top to shoulder line: the tracker's h) from the
        # studio's configured height, for the zoom a look-at prepares
        self.head_shoulder_m = (1.0 - NECK_FRACTION) * studio.presenter.height_m
        self.lock_since = -math.inf  # frame time of the newest lock's first tracking track
        self.look_since = -math.inf  # when the look-at (pan or look move) in progress began
        self.last_out: framing.FramingOutput | None = None
        self.height_error = 0.0
        self.zoom_limit = "ok"
        self.phase = "idle"
        self.watchdog = "holding"
        # (time, camera_optical pose, hfov) of every cycle: the camera at a track's frame time
        self._poses: collections.deque[tuple[float, np.ndarray, float]] = collections.deque(maxlen=256)
        self._measured: collections.deque[tuple[float, list[float], float]] = collections.deque(maxlen=300)
        self._cam_cache: tuple[float, tuple[np.ndarray, float]] | None = None
        # (kind, reason) or (kind, reason, data) of Events to publish
        self.pending_events: list[tuple] = []
        # a scene naming a shot: the recall (services.shots.recall) replaces the framing law
        self.recall = None
        self.load_shot = None  # shot id -> services.shots.store.Shot | None (set by the service)
        self._recall_checked: np.ndarray | None = None
        # latency-true lockstep: tracks in flight until their frame's sim time + latency (latency.py)
        self.inflight = latency.InFlight()
        self.last_cycle_t = -math.inf
        self.late_inputs = 0  # tracks due before a cycle already computed: applied at the next cycle
        self.older_inputs = 0  # tracks older than the one held when they came: dropped

    # -- inputs ---------------------------------------------------------------
    def on_robot_state(self, s: schemas.RobotState) -> None:
        # the measured camera (what the camera really saw at that time; the robot may lag the setpoints)
        if self._measured and s.sim_time < self._measured[-1][0] - CLOCK_RESTART_S:
            # the sim restarted (its scenario looped, or its process came back): a new clock
            self._measured.clear()
            self._poses.clear()
            self._cam_cache = None
            self.inflight.clear()
            self.last_cycle_t = -math.inf
        if not self._measured or s.sim_time > self._measured[-1][0]:
            self._measured.append((s.sim_time, s.q, s.zoom_hfov_deg))  # pose computed when looked up
        if not self.initialized:
            self.traj.reset(np.asarray(s.q, float))
            self.hfov, self.focus = s.zoom_hfov_deg, s.focus_m
            self.z_ref = float((self.base_T @ K.fk(self.m, self.traj.q)["flange"])[2, 3])
            self.initialized = True

    @staticmethod
    def _older(stamp: float, held: float) -> bool:
        """A track older than the one held (released after it: its latency was the longer one) is
        dropped — keep the latest; a jump back by more than CLOCK_RESTART_S is a new clock."""
        return held - CLOCK_RESTART_S <= stamp < held

    def on_track(self, t: schemas.Track2D) -> None:
        if self.track is not None and self._older(t.sim_time, self.track.stamp):
            self.older_inputs += 1
            return
        self.sup.on_track(t.sim_time, t.status == "tracking")
        if t.status == "tracking" and (self.track is None or not self.track.tracking):
            self.lock_since = t.sim_time  # a new lock (the handover's init, the tracker's detection)
        self.track = framing.TrackSample.from_msg(t)
        self.track_status = t.status

    def on_track3d(self, t: schemas.Track3D) -> None:
        if self._older(t.sim_time, self.presenter_stamp):
            self.older_inputs += 1
        elif t.status == "tracking":
            self.presenter = np.array([t.x, t.y, t.z])
            self.presenter_stamp = t.sim_time

    def schedule(self, t: schemas.Track2D | schemas.Track3D | schemas.ControlCommand, latency_s: float,
                 stamp: float | None = None) -> None:
        """A track (or a look_at decided on a frame) that takes effect ``latency_s`` after its frame's
        sim time ``stamp`` (default: the track's): from the first cycle at or after that time
        (latency-true lockstep); one due before a cycle already run is late."""
        if self.inflight.push(t, t.sim_time if stamp is None else stamp, latency_s) < self.last_cycle_t - 1e-6:
            self.late_inputs += 1

    def _release_due(self, now: float) -> None:
        for t in self.inflight.pop_due(now):
            if isinstance(t, schemas.Track2D):
                self.on_track(t)
            elif isinstance(t, schemas.Track3D):
                self.on_track3d(t)
            else:
                try:
                    self.on_control(t, now)
                except (safety.SafetyError, K.KinematicsError) as exc:
                    self.pending_events.append(("refused", f"{t.action}: {exc}",
                                                {"code": getattr(exc, "code", "invalid")}))

    def on_scene(self, a: schemas.ActiveScene, now: float) -> bool:
        """A scene on air; True when it is a new take for this camera."""
        cs = a.cameras.get(self.camera)
        if cs is None or a.take_id == self.take_id:
            return False
        self.scene_msg, self.scene_id, self.take_id = cs, a.scene_id, a.take_id
        self.roi_override = None
        self._apply_scene(now)
        return True

    def on_roi(self, r: schemas.RoiOverride, now: float) -> None:
        if r.take_id not in (-1, self.take_id):
            return  # an override for another take (the run-down moved on): stale
        # validated before it is stored: a bad ROI leaves the framing as it was
        self.roi_override = None if r.roi is None else framing.check_roi(r.roi)
        if self.scene_msg is not None:
            self._apply_scene(now)

    def _apply_scene(self, now: float) -> None:
        assert self.scene_msg is not None
        self.recall = self._start_recall(self.scene_msg.shot, now)
        scene = framing.SceneFraming.from_msg(self.scene_msg)
        if self.roi_override is not None:
            scene = replace(scene, roi=self.roi_override)
        self.scene = scene
        self.law.set_scene(scene)
        self.zf.reset()
        self.settle, self.settle_since, self.settle_ok_since = "switching", now, None

    def _start_recall(self, shot_id: str | None, now: float):
        if not shot_id:
            return None
        from services.shots.recall import RecallDriver, ShotRecall

        shot = self.load_shot(shot_id) if self.load_shot else None
        if shot is None or shot.camera != self.camera or len(shot.joints) != self.m.dof:
            self.pending_events.append(("settle_failed", f"{self.camera}: no usable shot {shot_id!r}"))
            return None
        img = shot.image()
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img  # the store keeps BGR
        rec = ShotRecall(gray, shot.region, np.asarray(shot.joints), shot.zoom_hfov_deg, shot.depth_m, self.m)
        return RecallDriver(rec, shot.focus_m, shot_id)

    def recall_wants_frame(self, frame_time: float, frame_period: float) -> bool:
        """Whether the recall takes the frame captured at ``frame_time``: a frame period after the
        trajectory reached the step's joints (the controller's clock), and showing the robot there by
        its measured joints and zoom at or before the frame's time. The frame's own clock decides:
        in real time the controller's clock runs behind the robot's by the states' delivery, so a
        frame that the controller's clock places after the arrival may show the robot still moving
        (or not yet gone from the previous shot)."""
        drv = self.recall
        if drv is None or not drv.wants_frame(frame_time, frame_period):
            return False
        seen = next(((q, hfov) for t, q, hfov in reversed(self._measured) if t <= frame_time + 1e-6), None)
        return seen is not None and drv.shows_target(np.asarray(seen[0], float), float(seen[1]))

    def recall_done(self, event: str | None, now: float) -> None:
        """The recall's outcome settles (or fails) the take."""
        if event is None or self.settle != "switching":
            return
        ok = self.recall is not None and self.recall.state == "converged"
        self.settle = "settled" if ok else "failed"
        self.pending_events.append(("settle" if ok else "settle_failed",
                                    f"{self.camera} {event} after {now - self.settle_since:.2f} s"))

    def on_control(self, c: schemas.ControlCommand, now: float) -> None:
        """Operator or handover command; raises safety.SafetyError / KinematicsError when unusable."""
        if c.action == "look_at":
            begun = self.begin_look_at(c)
            if begun is not None:
                target, q, epoch = begun
                self.finish_look_at(target, self.plan_look_at(target, q), q, epoch, now)
            return
        self.control_epoch += 1
        if c.action == "jog" and c.jog:
            self.look = None
            self._end_recovery("cancelled", "cancelled by a jog")
        self.sup.on_control(now, c.action, mode=c.mode, jog=c.jog, reason=c.reason)
        if c.action in ("estop", "reset"):
            self.look = None
            self._end_recovery("cancelled", f"cancelled by {c.action}")

    # -- look-at: begin (checks), plan (no state changes, may run off the lock), finish ----------
    def begin_look_at(self, c: schemas.ControlCommand) -> tuple[np.ndarray, np.ndarray, int] | None:
        """The checks of a look-at that need no planning. None when nothing is left to plan (a
        recovery under way takes the new target); else (target, the joints to plan from, the
        command epoch). Raises safety.SafetyError when refused."""
        if c.target is None or len(c.target) != 3:
            raise safety.SafetyError("look_at needs a target [x, y, z] in the world")
        target = np.asarray(c.target, float)
        if self._look_at_taken(target):
            return None
        return target, self.traj.q.copy(), self.control_epoch

    def _look_at_taken(self, target: np.ndarray) -> bool:
        """Refuse a look-at under a latched e-stop; True when a recovery under way takes its target
        (on its way back, the newer target follows the recovery), so nothing is left to plan."""
        if self.sup.estop.active:
            raise safety.SafetyError("look_at refused: e-stop is latched", "estop")
        if self.recovery is not None:
            self.recovery.look_target = target
            return True
        return False

    def plan_look_at(self, target_world: np.ndarray, q: np.ndarray) -> recovery.RecoveryPlan | None:
        """The joint-space move a look-at from joints ``q`` starts with (a look move or a recovery),
        or None for the look-at's pan alone. Changes no state, so it may run off the service's lock.
        Raises safety.SafetyError when the look-at is refused."""
        presenter = self.presenter
        presenter_xy = None if presenter is None else presenter[:2]
        why = recovery.needs_recovery(self.guard, q, presenter_xy)
        plan = self._plan_look_move(target_world, presenter_xy, why, q)
        if plan is not None:  # its end pose is the checked look pose
            return plan
        if why is not None:
            try:
                plan = self._plan_recovery(presenter_xy, self.params.recovery_stop, q)
                if self._look_at_goal(target_world, plan.target, presenter_xy) and self.params.recovery_stop != "home":
                    plan = self._plan_recovery(presenter_xy, "home", q)  # the look-at needs more than "inside"
            except recovery.RecoveryError as exc:
                raise safety.SafetyError(f"look_at refused: {exc}", why) from None
        code = self._look_at_goal(target_world, q if plan is None else plan.target, presenter_xy)
        if code:
            raise safety.SafetyError("look_at refused: the pose would " + (
                "enter the keep-out zone" if code == "keepout" else "leave the workspace"), code)
        return plan

    def finish_look_at(self, target_world: np.ndarray, plan: recovery.RecoveryPlan | None, q_planned: np.ndarray,
                       epoch: int, now: float) -> None:
        """Start a look-at planned (:meth:`plan_look_at`) from ``q_planned`` at command epoch
        ``epoch``: dropped when another command came since, planned again when the robot has moved
        more than ``LOOK_REPLAN_DEG`` since. Raises safety.SafetyError when refused."""
        if self.control_epoch != epoch:
            self.pending_events.append(("look_at", f"look at {self._target_text(target_world)} dropped: "
                                        "another command came while it was planned"))
            return
        if self._look_at_taken(target_world):
            return
        if np.max(np.abs(self.traj.q - q_planned)) > math.radians(LOOK_REPLAN_DEG):
            plan = self.plan_look_at(target_world, self.traj.q.copy())
        if plan is not None:
            self._start_recovery(plan, now, target_world)
            return
        self.look = LookAt(now + self.params.look_at_timeout_s, target_world, now)
        self.pending_events.append(("look_at", f"turning to look at {target_world.round(2).tolist()}"))

    def _plan_look_move(self, target_world: np.ndarray, presenter_xy, why: str | None,
                        q: np.ndarray) -> recovery.RecoveryPlan | None:
        """The joint-space move from ``q`` to a pose that looks at ``target_world`` (module
        docstring), for a robot outside the box (``why``) or a turn of more than ``look_move_deg``;
        None: not wanted, or no look pose / path that passes the checks (the caller falls back)."""
        if not self.params.look_move:
            return None
        T_cam = self.base_T @ K.fk(self.m, q)["camera_optical"]
        e_az, e_el = self._look_error(T_cam, target_world)
        if why is None and math.hypot(e_az, e_el) <= math.radians(self.params.look_move_deg):
            return None
        best = None
        goals = [g for g in (self._look_pose(target_world, seed) for seed in self._look_seeds(q, e_az)) if g is not None]
        goals += [g for g in (self._look_pose(target_world, s) for s in
                              (self._shared_turn(q, g) for g in list(goals)) if s is not None) if g is not None]
        slow = self.params.recovery_speed_fraction * self.mapper.speed_cap
        fast = self.params.look_move_speed_fraction * self.mapper.speed_cap
        # no path to a goal is quicker than its largest joint turn at the faster speed: the goals in
        # the order of that bound, and one that cannot beat the best so far is not planned
        bound = [float(np.max(np.abs(g - q) / np.maximum(slow, fast))) for g in goals]
        for lower, goal in sorted(zip(bound, goals), key=lambda b: b[0]):
            if best is not None and lower >= best.duration_s:
                break
            ko, ws = self.guard.check(goal, presenter_xy)
            if ko < 0 or ws < self.params.recovery_margin_m:
                continue
            try:
                plan = recovery.plan_recovery(self.guard, q, presenter_xy, slow, stop="home",
                                              margin_m=self.params.recovery_margin_m, target=goal, look_speed=fast)
            except recovery.RecoveryError:
                continue
            if best is None or plan.duration_s < best.duration_s:
                best = plan
        return best

    def _look_seeds(self, q: np.ndarray, e_az: float) -> list[np.ndarray]:
        """Where the look pose's inverse kinematics starts: this pose with joint 1 turned by the
        camera's bearing error (the arm's posture kept; the turn that stays within the joint's
        limits, the shorter where both do), and the home pose."""
        m = self.m
        seeds = []
        turns = [t for t in (e_az, e_az - 2 * math.pi, e_az + 2 * math.pi) if m.lower[0] <= q[0] + t <= m.upper[0]]
        if turns:
            s = q.copy()
            s[0] += min(turns, key=abs)
            seeds.append(s)
        seeds.append(recovery.home_equivalent(m.lower, m.upper, m.home_q, q))
        return seeds

    def _shared_turn(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """``goal`` with joint 1's turn shared with the wrist joint that pans the camera there (the
        one whose motion turns the camera's bearing most, without tilting it): each takes the part
        it turns in the same time at its look speed, so the turn takes about as long as the faster
        share. None without such a joint, or when the share leaves its limits."""
        m = self.m
        az0, el0 = framing.bearing(K.fk(m, goal)["camera_optical"][:3, 2])
        best, gain = None, 0.0
        for j in range(1, m.dof):
            g = goal.copy()
            g[j] += 1e-3
            az, el = framing.bearing(K.fk(m, g)["camera_optical"][:3, 2])
            d_az, d_el = (az - az0) / 1e-3, (el - el0) / 1e-3
            if abs(d_az) > 0.9 and abs(d_el) < 0.2 and abs(d_az) > abs(gain):
                best, gain = j, d_az
        if best is None:
            return None
        cap = self.mapper.speed_cap
        share = cap[0] / (cap[0] + cap[best])  # joint 1's part of the turn
        turn = goal[0] - q[0]
        s = goal.copy()
        s[0] = q[0] + share * turn
        s[best] = goal[best] + (1.0 - share) * turn / gain
        return s if m.within_limits(s, tol=1e-6) else None

    def _look_pose(self, target_world: np.ndarray, q_from: np.ndarray) -> np.ndarray | None:
        """The joints (inverse kinematics from ``q_from``) that aim the camera, level, at the target
        the way :meth:`_aim` wants it (at the zoom the lens is preparing, :meth:`_zoom_for`); None
        when no solution gets within ``look_at_done_deg`` of that aim."""
        Rbw = self.base_T[:3, :3].T
        q = np.asarray(q_from, float)
        for _ in range(4):  # the camera moves with the joints: aim again from where the last solution put it
            T = self.base_T @ K.fk(self.m, q)["camera_optical"]
            hfov = self._zoom_for(float(np.linalg.norm(target_world - T[:3, 3])))
            axis = Rbw @ framing.direction(*self._aim(T[:3, 3], target_world, hfov))
            res = K.ik_camera(self.m, K.CameraTarget(axis=axis, level=True), q, weights=self.mapper.joint_weights)
            if res.angle_error > math.radians(2.0) or not self.m.within_limits(res.q, tol=1e-6):
                return None
            q = res.q
            T = self.base_T @ K.fk(self.m, q)["camera_optical"]
            hfov = self._zoom_for(float(np.linalg.norm(target_world - T[:3, 3])))
            if math.hypot(*self._look_error(T, target_world, hfov)) <= math.radians(self.params.look_at_done_deg):
                return q
        return None

    def _aim(self, cam_world: np.ndarray, target_world: np.ndarray, hfov_deg: float) -> tuple[float, float]:
        """(azimuth, elevation) of the camera axis that shows ``target_world`` (her head) where the
        active scene wants it: the reference point (half the target height below the head) at the
        ROI's centre; the image centre without a scene."""
        az, el = framing.bearing(np.asarray(target_world, float) - cam_world)
        if self.scene is None:
            return az, el
        cam = self.robot_cfg.camera
        x0, y0, x1, y1 = self.scene.roi
        u, v = 0.5 * (x0 + x1), 0.5 * (y0 + y1) - 0.5 * self.scene.target_height
        t = math.tan(math.radians(hfov_deg) / 2.0)
        # the target right of the axis by x (down by y) in the normalized image plane: the axis turns
        # left of it (up from it) by atan(x) (atan(y))
        return az + math.atan((u - 0.5) * 2.0 * t), el + math.atan((v - 0.5) * 2.0 * t * cam.height / cam.width)

    def _look_error(self, T_cam: np.ndarray, target_world: np.ndarray,
                    hfov_deg: float | None = None) -> tuple[float, float]:
        """(azimuth, elevation) still to turn from the camera ``T_cam`` to the aim at the target
        (:meth:`_aim`, at ``hfov_deg``, default the zoom now), radians."""
        az_t, el_t = self._aim(T_cam[:3, 3], target_world, self.hfov if hfov_deg is None else hfov_deg)
        az_c, el_c = framing.bearing(T_cam[:3, 2])
        return (az_t - az_c + math.pi) % (2 * math.pi) - math.pi, el_t - el_c

    def _zoom_for(self, dist_m: float) -> float:
        """The field of view (degrees) at which the scene's target height fits a presenter ``dist_m``
        away (head and shoulders ``head_shoulder_m`` tall); the zoom now without a scene."""
        if self.scene is None or dist_m < 0.3:
            return self.hfov
        cam = self.robot_cfg.camera
        lo, hi = cam.hfov_range_deg
        t = 0.5 * cam.width * self.head_shoulder_m / (dist_m * cam.height * self.scene.target_height)
        return float(np.clip(math.degrees(2.0 * math.atan(t)), lo, hi))

    def _look_at_goal(self, target_world: np.ndarray, q_from: np.ndarray, presenter_xy) -> str:
        """Why the look-at pose (inverse kinematics from ``q_from``) is not allowed: "" when it is."""
        Rbw = self.base_T[:3, :3].T
        target_base = Rbw @ (target_world - self.base_T[:3, 3])
        cam_base = K.fk(self.m, q_from)["camera_optical"][:3, 3]
        axis = target_base - cam_base
        goal = K.CameraTarget(axis=axis / np.linalg.norm(axis), level=True)
        res = K.ik_camera(self.m, goal, q_from, weights=self.mapper.joint_weights)
        if res.angle_error > math.radians(2.0):
            raise safety.SafetyError(f"look_at ({target_world.round(2).tolist()}) is out of reach "
                                     f"(best {math.degrees(res.angle_error):.1f}° off)", "unreachable")
        ko, ws = self.guard.check(res.q, presenter_xy)
        return "keepout" if ko < 0 else ("outside_workspace" if ws < 0 else "")

    # -- recovery of a parked robot (recovery.py) ----------------------------------
    def _plan_recovery(self, presenter_xy, stop: str, q: np.ndarray) -> recovery.RecoveryPlan:
        return recovery.plan_recovery(self.guard, q, presenter_xy,
                                      self.params.recovery_speed_fraction * self.mapper.speed_cap,
                                      stop=stop, margin_m=self.params.recovery_margin_m)  # type: ignore[arg-type]

    def _recovery_data(self, phase: str) -> dict:
        assert self.recovery is not None
        p = self.recovery.plan
        return {"code": p.reason, "phase": phase, "path": p.path, "duration_s": round(p.duration_s, 3),
                "inside_s": round(p.inside_s, 3), "from_deg": str(np.degrees(p.waypoints[0]).round(1).tolist()),
                "to_deg": str(np.degrees(p.target).round(1).tolist())}

    def _start_recovery(self, plan: recovery.RecoveryPlan, now: float, look_target: np.ndarray | None) -> None:
        self.look = None
        self.look_since = now
        # the path at the recovery speed, with room for the accelerations and the guard's slow-downs
        self.recovery = Recovery(plan, now + 2.0 * plan.duration_s + 2.0, look_target, inside=not plan.reason)
        if not plan.reason:  # inside the box already: a look move only
            self.pending_events.append(("look_at", f"turning to look at {self._target_text(look_target)}: "
                                        f"joint-space move ({plan.path}, {plan.duration_s:.1f} s)"))
            return
        what = "camera outside the workspace box" if plan.reason == "outside_workspace" else "a link in the keep-out zone"
        self.pending_events.append(("recovery", f"{what}: joint-space move ({plan.path}, {plan.inside_s:.1f} s to "
                                    f"the box, {plan.duration_s:.1f} s in all) back into the workspace before the "
                                    f"look-at", self._recovery_data("start")))

    @staticmethod
    def _target_text(target: np.ndarray | None) -> str:
        return "nothing" if target is None else str(np.asarray(target).round(2).tolist())

    def _end_recovery(self, phase: str, why: str) -> None:
        rec = self.recovery
        if rec is None:
            return
        if not rec.inside:
            self.pending_events.append(("recovery", why, self._recovery_data(phase)))
        elif phase != "done":  # the look move after it (or alone) did not get there
            self.pending_events.append(("look_at", f"joint-space move {why}"))
        self.recovery = None

    def _recovery_velocity(self, now: float) -> np.ndarray | None:
        """Joint velocity along the recovery path this cycle: straight towards the next waypoint, every
        joint under its recovery speed and in proportion (so the path stays the planned line), slowing
        down into each waypoint. None when the recovery has ended."""
        rec = self.recovery
        assert rec is not None
        plan = rec.plan
        wps = plan.waypoints
        while rec.index < len(wps) and np.max(np.abs(wps[rec.index] - self.traj.q)) < math.radians(0.2):
            rec.index += 1
        if not rec.inside and rec.index > plan.inside_index:
            # back inside the box: the recovery is over; the look move runs on without a stop
            self.pending_events.append(("recovery", "done", self._recovery_data("done")))
            rec.inside = True
            if rec.index < len(wps):
                self.pending_events.append(("look_at", f"turning to look at {self._target_text(rec.look_target)}: "
                                            f"joint-space move on from the recovery"))
        if rec.inside and self._found(now, self.look_since):
            # the camera found her on the way (a new lock, fresh): the framing law takes over from here
            self._end_recovery("done", "done")
            self.pending_events.append(("look_at", "done: tracking, the framing takes over"))
            return None
        if rec.index >= len(wps) or now > rec.deadline:
            done = rec.index >= len(wps)
            look = rec.look_target
            self._end_recovery("done" if done else "timed_out", "done" if done else "timed out")
            if done and look is not None:
                self.look = LookAt(now + self.params.look_at_timeout_s, look, now)
                self.pending_events.append(("look_at", f"turning to look at {look.round(2).tolist()}"))
            return None
        e = wps[rec.index] - self.traj.q
        d = np.maximum(np.abs(e), 1e-12)
        # the joint distance to the next stop: through waypoints that only split a straight line
        # (where the recovery's speed gives way to the look move's), into the next corner
        brake = d.copy()
        k = rec.index
        while k + 1 < len(wps) and _collinear(wps[k] - wps[k - 1], wps[k + 1] - wps[k]):
            brake += np.abs(wps[k + 1] - wps[k])
            k += 1
        # path rate (1/s, joint velocity = rate · e): every joint under its segment's speed and under
        # the speed from which RECOVERY_DECEL × its acceleration stops it at that stop
        speed = plan.speed_of(rec.index - 1)
        rate = float(np.min(np.minimum(speed / d, np.sqrt(2.0 * RECOVERY_DECEL * self.traj.a_max * brake) / d)))
        return e * rate

    def _look_at_axes(self, T_cam: np.ndarray) -> tuple[framing.AxisSpeeds, float]:
        """Pan/tilt towards the look-at target: proportional to the angle still to turn, each limited
        by the active scene's balance speed (default 50 %) like the framing law; the mapper then
        keeps every joint under the e-stop speed cap. (axes, remaining angle in radians)."""
        assert self.look is not None
        e_az, e_el = self._look_error(T_cam, self.look.target)
        bal = self.scene.balance if self.scene is not None else {"pan": 50.0, "tilt": 50.0}
        p, k = self.law.p, self.params.look_at_gain
        pan_cap, tilt_cap = abs(bal["pan"]) / 100.0 * p.pan_max_rad_s, abs(bal["tilt"]) / 100.0 * p.tilt_max_rad_s
        axes = framing.AxisSpeeds(pan=float(np.clip(k * e_az, -pan_cap, pan_cap)),
                                  tilt=float(np.clip(k * e_el, -tilt_cap, tilt_cap)))
        return axes, math.hypot(e_az, e_el)

    def _found(self, now: float, since: float) -> bool:
        """A lock that began at or after ``since`` and is tracking now (fresh): the presenter found."""
        return (self.lock_since >= since - 1e-9 and self.track is not None and self.track.tracking
                and now - self.track.stamp <= self.params.watchdog_timeout_s)

    def _camera_at(self, stamp: float) -> tuple[np.ndarray, float] | None:
        """(pose, hfov) of the camera at ``stamp``: from the measured RobotState at that time when there
        is one (the rendered frame's true camera, even when the robot lags its setpoints), else from
        the newest cycle not after it."""
        if self._cam_cache is not None and self._cam_cache[0] == stamp:
            return self._cam_cache[1]
        for t, q, hfov in reversed(self._measured):
            if abs(t - stamp) <= 1e-6:
                found = self.base_T @ K.fk(self.m, np.asarray(q, float))["camera_optical"], hfov
                self._cam_cache = (stamp, found)  # the law needs it once per track, the cycle asks 10×
                return found
            if t < stamp:
                break
        best = None
        for t, T, hfov in reversed(self._poses):
            best = (T, hfov)
            if t <= stamp + 1e-9:
                break
        return best

    # -- one control cycle ---------------------------------------------------------
    def _presenter_fresh(self, now: float) -> np.ndarray | None:
        if self.presenter is not None and now - self.presenter_stamp <= self.params.presenter_max_age_s:
            return self.presenter
        return None

    def cycle(self, now: float) -> trajectory.JointSetpoint:
        self._release_due(now)
        self.last_cycle_t = now
        follow = self._overhead_track(now)
        d = self.sup.decide(now, follow_overhead=follow is not None)
        self.pending_events.extend(d.events)
        self.watchdog = d.watchdog
        presenter = self._presenter_fresh(now)
        presenter_xy = None if presenter is None else presenter[:2]
        T_cam = self.base_T @ K.fk(self.m, self.traj.q)["camera_optical"]
        self._poses.append((now, T_cam, self.hfov))
        out = None
        jog_lens = None
        axes = None
        joint_dq = None
        if self.recovery is not None and d.motion not in ("brake", "jog"):
            joint_dq = self._recovery_velocity(now)
        if d.motion == "brake":
            sp, self.phase = self.traj.step_brake(), "estop"
        elif joint_dq is not None:
            self.phase = "look_at" if self.recovery is not None and self.recovery.inside else "recovery"
        elif self.look is not None and d.motion != "jog":
            axes, remaining = self._look_at_axes(T_cam)
            self.phase = "look_at"
            if remaining < math.radians(self.params.look_at_done_deg) or now > self.look.deadline:
                self.pending_events.append(("look_at", "done" if now <= self.look.deadline else "timed out"))
                self.look = None
                axes = framing.AxisSpeeds()
                self.z_ref = float((self.base_T @ K.fk(self.m, self.traj.q)["flange"])[2, 3])
        elif self.recall is not None and self.sup.mode == "auto" and d.motion in ("auto", "stop"):
            # a recall needs frames, not a presenter track: without new frames it holds its target
            self.phase = "recall"
            self.hfov, self.focus = self.recall.zoom, self.recall.focus
            target = self.recall.target(self.traj.q, now)
            if target is not self._recall_checked:  # each new target once through the keep-out check
                self._recall_checked = target
                ko, ws = self.guard.check(target, presenter_xy)
                if ko < 0 or ws < 0:
                    self.recall_done(self.recall.fail("the pose would enter the keep-out zone or leave the "
                                                      "workspace"), now)
            sp = self.traj.step_stop() if self.recall.state == "failed" else self.traj.step_position(target)
            self.last_out = None
            return sp
        elif d.motion == "stop" or (d.motion == "auto" and self.scene is None):
            self.phase = "holding" if d.motion == "stop" else "idle"
        elif d.motion == "auto":
            if follow is not None:
                track, cam0 = follow
            else:
                track, cam0 = self.track, (self._camera_at(self.track.stamp) if self.track else None)
            out = self.law.update(track, T_cam, now, self.hfov, presenter, cam0)
            axes, self.phase = out.axes, ("overhead" if follow is not None else out.phase)
        else:
            p = self.law.p
            j = d.jog
            axes = framing.AxisSpeeds(j["x"] * p.x_max_mps, j["y"] * p.y_max_mps,
                                      j["pan"] * p.pan_max_rad_s, j["tilt"] * p.tilt_max_rad_s)
            jog_lens = (j["zoom"], j["focus"])
            self.phase = "jog"
        if d.motion != "brake":
            if joint_dq is not None:  # keep-out only on the way back in (the path is planned to end inside the box)
                inside = self.recovery is not None and self.recovery.inside
                g = self.guard.filter(self.traj.q, joint_dq, presenter_xy, workspace=inside)
                if g.reason and g.scale < 1.0:
                    self.pending_events.append(("keepout", f"recovery {g.reason}: motion scaled to {g.scale:.2f}"))
                sp = self.traj.step_velocity(g.dq)
            elif axes is None:
                sp = self.traj.step_stop()
            else:
                dq, _ = self.mapper.joint_velocity(self.traj.q, axes, self.z_ref)
                g = self.guard.filter(self.traj.q, dq, presenter_xy)
                if g.reason and g.scale < 1.0:
                    self.pending_events.append(("keepout", f"{g.reason}: motion scaled to {g.scale:.2f}"))
                sp = self.traj.step_velocity(g.dq)
        self._lens(now, T_cam, presenter, out, jog_lens, d.motion, follow)
        self._settle(now, out)
        self.last_out = out
        return sp

    def _overhead_track(self, now: float) -> tuple[framing.TrackSample, tuple[np.ndarray, float]] | None:
        """The overhead estimate as the track to frame while the 2D track is lost
        (``follow_overhead_s``), with the camera of its time: the configured presenter projected from the camera at the
        estimate's time, like the handover's init; None when following it does not apply: a fresh
        tracking track; no fresh track at all (a silent tracker is a fault: hold); a tracker that is
        not reporting her lost (``FOLLOW_STATUSES``: a restarted one initializing); no fresh estimate;
        lost longer than ``follow_overhead_s`` or never tracked; the presenter behind the lens or far
        outside the image (the handover's look_at then)."""
        if self.params.follow_overhead_s <= 0 or self.sup.watchdog.ok(now) or self.track is None:
            return None
        if self.sup.watchdog.age(now) > self.params.watchdog_timeout_s:
            return None  # the tracker is silent (dead, or its link): the watchdog holds, as for any fault
        if self.track_status not in FOLLOW_STATUSES:
            return None  # e.g. a restarted tracker, initializing: it never had her, a fault like silence
        if (self.sup.watchdog.since_tracking(now) > self.params.follow_overhead_s
                or self._presenter_fresh(now) is None):
            return None
        if self._overhead_sample is None or self._overhead_sample[0] != self.presenter_stamp:
            cam = self._camera_at(self.presenter_stamp)
            if cam is None:
                return None
            T, hfov = cam
            W, H = self.robot_cfg.camera.width, self.robot_cfg.camera.height
            pose = project_presenter(T, hfov, W, H, tuple(self.presenter), self.presenter_height_m)
            usable = pose.depth_m > 0.05 and -0.5 * W <= pose.x <= 1.5 * W and -0.5 * H <= pose.y <= 1.5 * H
            sample = framing.TrackSample(x=pose.x, y=pose.y, h=pose.h, vx=0.0, vy=0.0, stamp=self.presenter_stamp,
                                         width=W, height=H) if usable else None
            self._overhead_sample = (self.presenter_stamp, sample, cam)
        _, sample, cam = self._overhead_sample
        return None if sample is None else (sample, cam)

    def _lens(self, now, T_cam, presenter, out, jog_lens, motion, follow=None) -> None:
        lo, hi = self.robot_cfg.camera.hfov_range_deg
        if jog_lens is not None:
            zoom, focus = jog_lens
            t = math.tan(math.radians(self.hfov) / 2) * math.exp(0.5 * zoom * CYCLE_S)
            self.hfov = float(np.clip(math.degrees(2 * math.atan(t)), lo, hi))
            flo, fhi = self.robot_cfg.camera.focus_range_m
            self.focus = float(np.clip(self.focus + 2.0 * focus * CYCLE_S, flo, fhi))
            return
        if motion != "auto" and self.scene is not None and self.recovery is not None \
                and self.recovery.look_target is not None:
            self._prezoom(T_cam, self.recovery.look_target)  # a look move: the lens made ready for the scene
            return
        if self.scene is None or motion not in ("auto", "stop") or self.sup.mode != "auto":
            return
        if out is None or follow is not None:
            # no track of her to zoom on (holding without one, or following the overhead estimate):
            # the zoom stays, the focus follows the overhead
            if (motion == "stop" or follow is not None) and self.recall is None:
                self.focus = self.zf.update(None, self.scene, self.hfov, CYCLE_S, T_cam[:3, 3], presenter,
                                            focus_now_m=self.focus, now=now, presenter_stamp=self.presenter_stamp
                                            if presenter is not None else None).focus_m
            return
        tr, cam0 = self.track, (self._camera_at(self.track.stamp) if self.track else None)
        face = None
        if cam0 is not None and tr is not None:  # the ray through the middle of the head
            face = framing.pixel_direction(tr.x, tr.y - 0.5 * tr.h, tr.width, tr.height, cam0[1], cam0[0])
        zo = self.zf.update(tr, self.scene, self.hfov, CYCLE_S, T_cam[:3, 3], presenter,
                            out.inside_roi, self.focus, now=now,
                            frame_hfov_deg=cam0[1] if cam0 is not None else None,
                            presenter_stamp=self.presenter_stamp if presenter is not None else None,
                            face_direction=face)
        self.hfov, self.focus, self.height_error = zo.hfov_deg, zo.focus_m, zo.height_error
        self.zoom_limit = zo.zoom_limit

    def _prezoom(self, T_cam: np.ndarray, target: np.ndarray) -> None:
        """While a look move turns to ``target`` (her head, from the overhead estimate), the lens goes
        to the zoom and focus at which the scene's target height fits that distance (head and
        shoulders ``head_shoulder_m`` tall), at the lens's servo speeds: the framing
        law then starts near its target height instead of zooming after the lock."""
        cam = self.robot_cfg.camera
        dist = float(np.linalg.norm(np.asarray(target, float) - T_cam[:3, 3]))
        if dist < 0.3:
            return
        lo, hi = cam.hfov_range_deg
        goal = self._zoom_for(dist)
        step = (hi - lo) / self.zf.lens.zoom_travel_s * CYCLE_S
        self.hfov = float(self.hfov + np.clip(goal - self.hfov, -step, step))
        flo, fhi = cam.focus_range_m
        f_goal = float(np.clip(dist, flo, fhi))
        dstep = self.zf.focus_rate * CYCLE_S  # dioptres per cycle
        inv = 1.0 / self.focus + np.clip(1.0 / f_goal - 1.0 / self.focus, -dstep, dstep)
        self.focus = float(np.clip(1.0 / inv, flo, fhi))

    def _settle(self, now: float, out: framing.FramingOutput | None) -> None:
        if self.settle != "switching":
            return
        # a take settles on the camera's own track: never while following the overhead estimate
        ok = (out is not None and out.inside_roi and abs(self.height_error) <= 0.10
              and self.phase not in ("no_track", "overhead"))
        if ok:
            self.settle_ok_since = now if self.settle_ok_since is None else self.settle_ok_since
            if now - self.settle_ok_since >= self.params.settle_hold_s:
                self.settle = "settled"
                self.pending_events.append(("settle", f"{self.camera} settled on scene {self.scene_id} "
                                            f"after {now - self.settle_since:.2f} s"))
        else:
            self.settle_ok_since = None
        if self.settle == "switching" and now - self.settle_since > self.params.settle_timeout_s:
            self.settle = "failed"
            self.pending_events.append(("settle_failed", f"{self.camera} did not settle on scene "
                                        f"{self.scene_id} within {self.params.settle_timeout_s:.1f} s"))

    def state_msg(self, now_sim: float) -> schemas.ControllerState:
        return schemas.ControllerState(
            robot=self.robot_cfg.id, camera=self.camera, wall_time=time.time(), sim_time=now_sim,
            mode=self.sup.mode, estop=self.sup.estop.active, watchdog=self.watchdog, phase=self.phase,
            scene_id=self.scene_id, settle=self.settle,  # type: ignore[arg-type]
            framing_error=self.last_out.framing_error if self.last_out else 0.0,
            height_error=self.height_error, zoom_limit=self.zoom_limit)  # type: ignore[arg-type]

    def camera_T(self) -> np.ndarray:
        return self.base_T @ K.fk(self.m, self.traj.q)["camera_optical"]


class ControllerService:
    """Zenoh I/O and clocking around :class:`RobotController`."""

    def __init__(self, svc: Service, params: ControllerParams):
        self.svc = svc
        self.p = params
        studio = svc.studio
        self.robot = studio.robot(params.robot)
        self.ctl = RobotController(studio, self.robot, params)
        self.lockstep = studio.sim.lockstep if params.lockstep is None else params.lockstep
        self.latency = studio.sim.latency if params.latency is None else params.latency
        # latency-true lockstep: a track takes effect at its frame's sim time + its latency
        self.latency_true = self.lockstep and self.latency != "zero"
        self.cycle_compute_s = 0.0  # wall time of one control cycle (the last frame interval's mean)
        self.fps = self.robot.camera.fps
        self.lock = threading.RLock()
        self.driver = make_driver(self.robot, f"robots[{self.robot.id}].driver", svc)
        self.state_pub = svc.publisher(keys.controller_state(self.robot.id))
        self.pose_pub = svc.publisher(keys.camera_pose(self.robot.id))
        self.seq = 0
        self.sim_now = 0.0  # robot clock (sim time) estimate
        self.sim_wall = time.monotonic()
        self.clock = ClockRate()  # the robot clock's rate against wall time, to extrapolate it
        self.last_frame_pub = -math.inf
        self.last_state_pub = -math.inf
        self.frame_tracks: dict[int, schemas.Track2D] = {}
        self.last_track: schemas.Track2D | None = None  # real time: the newest track, named in each command
        self.track_cv = threading.Condition(self.lock)
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if params.freed else None
        self.freed_dest = [(h, int(p)) for h, _, p in (d.rpartition(":") for d in self.robot.camera.freed.destinations)]
        if self.driver.type_name == "sim":
            self.driver.start(lambda s: self._on_state(s, ""))
        else:
            # the robot's joints come from its driver; the clock from the simulator's RobotState
            # stream when a simulator runs (lockstep needs it), else it runs free from start
            svc.subscribe(keys.robot_state(self.robot.id), schemas.RobotState, self._on_clock)
            self.driver.start(lambda s: self._locked(self.ctl.on_robot_state, s), clock=self._now,
                              threaded=not self.lockstep)
        svc.subscribe(keys.track2d(self.ctl.camera), schemas.Track2D, self._on_track)
        svc.subscribe(keys.TRACK3D, schemas.Track3D, self._on_track3d)
        svc.subscribe(keys.ACTIVE_SCENE, schemas.ActiveScene, self._on_scene)
        svc.subscribe(keys.roi_override(self.ctl.camera), schemas.RoiOverride, self._on_roi)
        svc.subscribe(keys.controller_command(self.robot.id), schemas.ControlCommand, self._on_control)
        self.shots = None          # the shot store, opened at the first scene that names a shot
        self.frame_sub = None      # camera frames, subscribed while a scene recalls a shot
        # the newest frame for the recall worker (one slot, keep-latest) and the worker itself
        self.frame_mail: schemas.Frame | None = None
        self.frame_cv = threading.Condition()
        self.recall_worker: threading.Thread | None = None
        # real time: the newest look_at for the planner thread (one slot, keep-latest)
        self.look_mail: schemas.ControlCommand | None = None
        self.look_cv = threading.Condition()
        self.look_worker: threading.Thread | None = None
        self.ctl.load_shot = self._load_shot
        if self.lockstep:
            svc.declare_token(keys.lockstep_consumer(svc.name))
        # late joiner: the scene already on air
        for a in svc.query(keys.ACTIVE_SCENE, schemas.ActiveScene, timeout=1.0):
            self._on_scene(a, keys.ACTIVE_SCENE)

    def _locked(self, fn, *args):
        with self.lock:
            return fn(*args)

    # -- callbacks (Zenoh threads) -------------------------------------------------
    def _on_state(self, s: schemas.RobotState, _key: str) -> None:
        with self.lock:
            self.ctl.on_robot_state(s)
            # a clock that jumps back by more than CLOCK_RESTART_S is the sim's next run: follow
            # it, so that everything published carries the sim's time, never a wall-clock count
            if s.sim_time >= self.sim_now or s.sim_time < self.sim_now - CLOCK_RESTART_S:
                self.sim_now, self.sim_wall = s.sim_time, time.monotonic()
                self.clock.sample(self.sim_now, self.sim_wall)

    def _on_clock(self, s: schemas.RobotState, _key: str) -> None:
        with self.lock:
            if s.sim_time >= self.sim_now:
                self.sim_now, self.sim_wall = s.sim_time, time.monotonic()
                self.clock.sample(self.sim_now, self.sim_wall)

    def _now(self) -> float:
        with self.lock:
            if self.lockstep:
                return self.sim_now
            return self.sim_now + self.clock.rate * (time.monotonic() - self.sim_wall)

    def _latency_of(self, frame_wall: float, gauge: str) -> float:
        """L of one message: the configured seconds, or measured — its arrival now minus its frame's
        publication stamp ``frame_wall``, plus one control cycle's compute time."""
        if not isinstance(self.latency, str):
            return float(self.latency)
        L = latency.measured_latency(time.time(), frame_wall, self.cycle_compute_s)
        if L is None:  # a frame without a wall stamp: only the controller's own time is known
            self.svc.counters["latency_unmeasured"] += 1
            return self.cycle_compute_s
        self.svc.gauges[gauge] = 1000 * L
        return L

    def _take_track(self, t: schemas.Track2D | schemas.Track3D) -> None:
        """Into the controller at once (real time, or lockstep with latency zero), or in flight."""
        if not self.latency_true:
            (self.ctl.on_track if isinstance(t, schemas.Track2D) else self.ctl.on_track3d)(t)
            return
        self.ctl.schedule(t, self._latency_of(t.wall_time, "track_latency_ms" if isinstance(t, schemas.Track2D)
                                              else "track3d_latency_ms"))
        self.svc.gauges["tracks_late"] = float(self.ctl.late_inputs)
        self.svc.gauges["tracks_older"] = float(self.ctl.older_inputs)

    def _on_track3d(self, t: schemas.Track3D, _key: str) -> None:
        with self.lock:
            self._take_track(t)

    def _on_track(self, t: schemas.Track2D, _key: str) -> None:
        with self.track_cv:
            self._take_track(t)
            self.frame_tracks[t.frame_seq] = t
            self.last_track = t
            if len(self.frame_tracks) > 64:
                for k in sorted(self.frame_tracks)[:-32]:
                    del self.frame_tracks[k]
            self.track_cv.notify_all()

    def _on_roi(self, r: schemas.RoiOverride, _key: str) -> None:
        with self.lock:
            try:
                self.ctl.on_roi(r, self.sim_now)
            except framing.FramingError as exc:
                self.svc.counters["roi_refused"] += 1
                self.svc.event("refused", f"ROI override: {exc}", robot=self.robot.id, camera=self.ctl.camera)

    def _on_scene(self, a: schemas.ActiveScene, _key: str) -> None:
        with self.lock:
            if self.ctl.on_scene(a, self.sim_now):
                log.info("%s: scene %s (take %d) on air", self.robot.id, a.scene_id, a.take_id)
            recalling = self.ctl.recall is not None
        if recalling and self.frame_sub is None:
            if self.recall_worker is None:
                self.recall_worker = threading.Thread(target=self._recall_work, name="recall", daemon=True)
                self.recall_worker.start()
            self.frame_sub = self.svc.subscribe(keys.frame(self.ctl.camera), schemas.Frame, self._on_frame)
        elif not recalling and self.frame_sub is not None:  # a scene without a shot: no frames needed
            self.svc.unsubscribe(self.frame_sub)
            self.frame_sub = None
        self._flush_events()
        self._publish_state(force=True)

    def _load_shot(self, shot_id: str):
        from services.shots.store import ShotStore, ShotStoreError

        try:
            if self.shots is None:
                self.shots = ShotStore(resolve_path(self.svc.studio.data_dir) / self.p.shots_db)
            return self.shots.get(shot_id)
        except ShotStoreError as exc:
            self.svc.event("fault", f"shot store: {exc}", robot=self.robot.id)
            return None

    def _on_frame(self, f: schemas.Frame, _key: str) -> None:
        """A camera frame while a shot is recalled: into the recall worker's one-slot mailbox. The
        alignment never runs on the bus's thread, where it would hold up every message behind it
        (states, tracks, an e-stop) for as long as it takes."""
        with self.frame_cv:
            if self.frame_mail is not None:
                self.svc.counters["recall_frames_dropped"] += 1
            self.frame_mail = f
            self.frame_cv.notify()

    def _recall_work(self) -> None:
        while not self.svc.stop.is_set():
            with self.frame_cv:
                if self.frame_mail is None:
                    self.frame_cv.wait(0.2)
                f, self.frame_mail = self.frame_mail, None
            if f is not None:
                self._recall_step(f)

    def _recall_step(self, f: schemas.Frame) -> None:
        """One servo step from a frame the recall wants (taken once the robot stood at its target),
        computed outside the cycle's lock."""
        from services.shots.recall import presenter_box

        with self.lock:
            drv = self.ctl.recall
            if drv is None or not self.ctl.recall_wants_frame(f.sim_time, 1.0 / self.fps):
                return
            q, hfov, t = drv.q_target.copy(), self.ctl.hfov, self.last_track
        img = f.image()
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY if f.pixel_format == "rgb8" else cv2.COLOR_BGR2GRAY) \
            if img.ndim == 3 else img
        box = presenter_box(t.x, t.y, t.h, f.height) if t is not None and t.status == "tracking" else None
        step = drv.recall.step(gray, q, hfov, presenter_box=box)
        with self.lock:
            if self.ctl.recall is drv:
                self.ctl.recall_done(drv.apply(step), self.sim_now)
        self._flush_events()

    def _on_control(self, c: schemas.ControlCommand, _key: str) -> None:
        if c.robot != self.robot.id:
            self.svc.counters["control_wrong_robot"] += 1
            return
        if self.latency_true and c.action == "look_at" and c.source_sim_time is not None:
            with self.lock:  # decided on a frame: it acts at that frame's sim time + its latency
                self.ctl.schedule(c, self._latency_of(c.source_frame_wall, "look_at_latency_ms"), c.source_sim_time)
                self.svc.gauges["tracks_late"] = float(self.ctl.late_inputs)
            return
        if c.action == "look_at" and not self.lockstep:
            self._post_look_at(c)
            return
        with self.lock:
            try:
                self.ctl.on_control(c, self.sim_now)
            except (safety.SafetyError, K.KinematicsError) as exc:
                self._refused(c, exc)
                return
            if c.action == "estop":
                # brake at once, not at the next cycle: the e-stop must act within 100 ms
                self.svc.counters["estops"] += 1
        if c.action == "estop":
            self.driver.estop()
        self._flush_events()
        self._publish_state(force=True)

    def _refused(self, c: schemas.ControlCommand, exc: Exception) -> None:
        self.svc.event("refused", f"{c.action}: {exc}", robot=self.robot.id,
                       sim_time=self.sim_now, data={"code": getattr(exc, "code", "invalid")})

    def _post_look_at(self, c: schemas.ControlCommand) -> None:
        """A real-time look_at into the planner's one-slot mailbox (a newer one replaces it)."""
        with self.look_cv:
            if self.look_mail is not None:
                self.svc.counters["look_at_superseded"] += 1
            self.look_mail = c
            self.look_cv.notify()
            if self.look_worker is None:
                self.look_worker = threading.Thread(target=self._look_work, name="look-at", daemon=True)
                self.look_worker.start()

    def _look_work(self) -> None:
        while not self.svc.stop.is_set():
            with self.look_cv:
                if self.look_mail is None:
                    self.look_cv.wait(0.2)
                c, self.look_mail = self.look_mail, None
            if c is not None:
                self._look_at_step(c)

    def _look_at_step(self, c: schemas.ControlCommand) -> None:
        """Plan one look_at outside the lock (the control loop cycles on meanwhile), start it under it."""
        try:
            with self.lock:
                begun = self.ctl.begin_look_at(c)
            if begun is not None:
                target, q, epoch = begun
                plan = self.ctl.plan_look_at(target, q)
                with self.lock:
                    self.ctl.finish_look_at(target, plan, q, epoch, self._now())
        except (safety.SafetyError, K.KinematicsError) as exc:
            self._refused(c, exc)
            return
        self._flush_events()
        self._publish_state(force=True)

    # -- outputs -------------------------------------------------------------------
    def _flush_events(self) -> None:
        with self.lock:
            evs, self.ctl.pending_events = self.ctl.pending_events, []
        for kind, reason, *data in evs:
            self.svc.event(kind, reason, robot=self.robot.id, camera=self.ctl.camera, sim_time=self.sim_now,
                           data=data[0] if data else {})

    def _publish_state(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last_state_pub < 0.1:
            return
        self.last_state_pub = now
        for k, v in self.driver.counters.items():  # the robot link's retries, time-outs, errors
            self.svc.counters[f"driver_{k}"] = v
        with self.lock:
            msg = self.ctl.state_msg(self.sim_now)
        self.state_pub.put(msg)

    def _publish_pose(self, sim_time: float) -> None:
        with self.lock:
            T = self.ctl.camera_T()
            hfov, focus = self.ctl.hfov, self.ctl.focus
        fp = freed.pose_from_camera(self.robot.camera.freed.camera_id, T, hfov, focus)
        self.pose_pub.put(schemas.CameraPose(
            robot=self.robot.id, camera_id=fp.camera_id, wall_time=time.time(), sim_time=sim_time,
            pan_deg=fp.pan_deg, tilt_deg=fp.tilt_deg, roll_deg=fp.roll_deg, x_m=fp.x_m, y_m=fp.y_m,
            z_m=fp.z_m, zoom_hfov_deg=hfov, focus_m=focus))
        if self.udp is not None:
            try:
                packet = freed.encode_d1(fp)
            except freed.FreeDError as exc:  # a pose outside the 24-bit ranges: count, never crash
                self.svc.counters["freed_unencodable"] += 1
                self.svc._log_limited("freed", "FreeD: %s", exc)
                return
            for dest in self.freed_dest:
                try:
                    self.udp.sendto(packet, dest)
                except OSError:
                    self.svc.counters["freed_send_errors"] += 1

    def _command(self, setpoints: list[trajectory.JointSetpoint], sim_time: float,
                 track: schemas.Track2D | None) -> None:
        self.seq += 1
        with self.lock:
            hfov, focus = self.ctl.hfov, self.ctl.focus
        try:
            self.driver.send(setpoints, hfov, focus, sim_time, track.frame_seq if track else -1,
                             track.wall_time if track else 0.0)
        except DriverError as exc:  # a lost link: counted and logged; the watchdog of the track holds
            self.svc.counters["driver_errors"] += 1
            self.svc._log_limited("driver", "%s: %s", self.robot.id, exc)

    # -- clocks --------------------------------------------------------------------
    def run_realtime(self) -> None:
        """One 4 ms cycle per 4 ms of the robot's clock: a cycle steps the trajectory by CYCLE_S,
        so under a simulator at realtime_factor r the cycles come every CYCLE_S / r of wall time
        (a cycle per 4 ms of wall time would drive the robot 1 / r times faster than its limits)."""
        next_t = time.monotonic()
        now = -math.inf
        while not self.svc.stop.is_set():
            with self.lock:
                ready = self.ctl.initialized
                rate = self.clock.rate
                # the cycles' times stay on a 4 ms grid (each steps the trajectory by exactly one
                # cycle, and the setpoints say so to the robot), re-synchronised to the robot clock
                # when they drift more than RESYNC_CYCLES from it
                clock = self.sim_now + rate * (time.monotonic() - self.sim_wall)
                now = now + CYCLE_S if abs(now + CYCLE_S - clock) <= RESYNC_CYCLES * CYCLE_S else clock
                if ready:
                    sp = self.ctl.cycle(now)
                    track = self.last_track
            if abs(rate - self.svc.gauges.get("clock_rate", 1.0)) > 0.05:
                log.info("%s: the robot clock runs at %.2f x wall time", self.robot.id, rate)
            self.svc.gauges["clock_rate"] = round(rate, 3)
            if ready:
                self._command([sp], now, track)
                if now - self.last_frame_pub >= 1.0 / self.fps:
                    self.last_frame_pub = now
                    self._publish_pose(now)
                self._flush_events()
                self._publish_state()
            next_t += CYCLE_S / rate
            delay = next_t - time.monotonic()
            if delay < -0.1:
                self.svc.counters["cycles_late"] += 1
                next_t = time.monotonic()
            elif delay > 0:
                time.sleep(delay)

    def run_lockstep(self) -> None:
        """Per frame: wait for this frame's track, run the next interval's 4 ms cycles, ack."""
        ack_pub = self.svc.publisher(keys.lockstep_ack(self.svc.name))
        n_cycles = int(round(1.0 / self.fps / CYCLE_S))
        last_frame = -1
        while not self.svc.stop.is_set():
            if not self.ctl.initialized and self.driver.polled:
                try:  # a polled robot (VISCA) is read once to start from where it stands
                    self.driver.sync(self._now())
                except DriverError as exc:
                    self.svc._log_limited("driver", "%s: %s", self.robot.id, exc)
                    self.svc.stop.wait(0.2)
                    continue
            with self.track_cv:
                k = int(math.floor(self.sim_now * self.fps + 1e-6))
                if k < last_frame - CLOCK_RESTART_S * self.fps:  # the sim's next run starts at frame 0
                    last_frame = -1
                ready = self.ctl.initialized and k > last_frame
                if not ready:
                    self.track_cv.wait(0.01)
                    continue
                deadline = time.monotonic() + self.p.track_wait_s
                while k not in self.frame_tracks and not self.svc.stop.is_set():
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.svc.counters["frames_without_track"] += 1
                        break
                    self.track_cv.wait(min(left, 0.05))
                track = self.frame_tracks.get(k)
                t0 = k / self.fps
            try:
                self.driver.sync(t0)  # a polled robot (VISCA) is read at the frame's start
            except DriverError as exc:
                self.svc.counters["driver_errors"] += 1
                self.svc._log_limited("driver", "%s: %s", self.robot.id, exc)
            with self.track_cv:
                c0 = time.perf_counter()
                setpoints = [self.ctl.cycle(t0 + i * CYCLE_S) for i in range(n_cycles)]
                self.cycle_compute_s = (time.perf_counter() - c0) / n_cycles
            self._command(setpoints, t0, track)
            self._publish_pose(t0)
            self._flush_events()
            self._publish_state(force=True)
            # the simulator waits for commands named here to arrive on the bus; a driver with its own
            # link (VISCA) has had its commands acknowledged by the robot before this ack
            robot_seq = {self.robot.id: self.seq} if self.driver.commands_on_bus else {}
            ack_pub.put(schemas.LockstepAck(consumer=self.svc.name, seq=k, robot_seq=robot_seq))
            last_frame = k

    def close(self) -> None:
        for cv in (self.frame_cv, self.look_cv):
            with cv:
                cv.notify_all()
        for worker in (self.recall_worker, self.look_worker):
            if worker is not None:
                worker.join(timeout=5.0)
        self.driver.close()
        if self.udp is not None:
            self.udp.close()


def main(cfg: ServiceConfig) -> None:
    params = validate(ControllerParams, cfg.params, f"services[{cfg.name}].params")
    try:
        cfg.studio.robot(params.robot)
    except KeyError as exc:
        from middleware.config import ConfigError

        raise ConfigError(f"services[{cfg.name}].params.robot: {exc.args[0]}") from None
    with Service(cfg) as svc:
        cs = ControllerService(svc, params)
        failed: list[BaseException] = []

        def control_loop() -> None:
            # a control loop that dies must take the process with it: a controller that keeps its
            # liveliness and takes commands while no cycle runs would be trusted with a robot it
            # no longer drives (the launcher restarts a process that exits with an error)
            try:
                (cs.run_lockstep if cs.lockstep else cs.run_realtime)()
            except BaseException as exc:
                failed.append(exc)
                log.critical("%s: the control loop failed; stopping the controller", cfg.name, exc_info=True)
                svc.stop.set()

        try:
            worker = threading.Thread(target=control_loop, name="control-loop", daemon=True)
            worker.start()
            svc.run()
            worker.join(1.0)
        finally:
            cs.close()
        if failed:
            raise RuntimeError(f"{cfg.name}: the control loop failed: {failed[0]!r}") from failed[0]


if __name__ == "__main__":
    run_main("robot_controller", main)
