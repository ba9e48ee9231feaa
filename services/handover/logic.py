"""The handover's decision logic (paper Sec. III-A and III-E), pure: tracks, robot states and
their frame times in; tracker and controller commands, events and camera states out.

:class:`HandoverLogic` is what the module docstring of ``service.py`` describes (loss monitor,
re-initialization from the overhead estimate, look-at, face re-detection, the set survey's
occlusion and re-anchor rules); ``service.py`` is the thin Zenoh shell that feeds it and sends
what it returns. Its tests need neither Zenoh nor sleeps (tests/test_handover_logic.py).
"""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from middleware import keys, schemas
from middleware.config import ConfigError, StudioConfig

from services.common.lookalike import LookalikeWindow
from services.common.loss import LossParams, LossTest, MonitorDecision, MonitorParams, TrackMonitor
from .occlusion import LineOfSight, SetPiece, line_of_sight
from .projection import NECK_FRACTION, OmegaPose, pixel_ray, project_presenter, rays_meet

# camera tracks: P_ref not below 0.3 (a lock on the presenter scores 0.5-0.9, see loss.py); no
# self-recovery: a lost camera is re-initialized by the handover
CAMERA_LOSS_DEFAULTS = {"p_ref_floor": 0.3, "recover_pct": None}
# monitor causes a re-anchor may answer (the track is unsure, the presenter in full view); not the
# likelihood test (a person walking in front), nor an unconfirmed init (that would loop)
REANCHOR_CAUSES = ("coasting", "off_projection")
MIN_INIT_H_PX = 4.0  # a projection smaller than this is no pose to initialize a tracker at
VELOCITY_WINDOW_S = 0.4  # the overhead estimate's velocity over this long (its jitter, ~4 cm, is 0.1 m/s then)


class HandoverParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    # all times in seconds of frame (sim) time
    retry_s: float = Field(0.2, gt=0, le=10)  # between two re-initialization attempts of one camera
    look_at_retry_s: float = Field(1.0, gt=0, le=30)  # between two look_at requests to one robot
    # a robot recovering into its workspace (controller Event "recovery", code outside_workspace or
    # keepout) is not asked to look again until it reports the recovery over, or twice its planned
    # duration plus this long; a look_at refused as outside_workspace waits this long before the next
    recovery_wait_s: float = Field(2.0, gt=0, le=60)
    redetect_after_s: float = Field(1.0, ge=0, le=60)  # overhead unusable this long → face detection
    redetect_retry_s: float = Field(2.0, gt=0, le=60)  # between two face re-detection requests
    overhead_max_age_s: float = Field(0.5, gt=0)  # overhead estimate older than the track: unusable
    robot_state_max_age_s: float = Field(0.5, gt=0)
    match_s: float = Field(0.1, gt=0)  # overhead / robot state this close to a track's time for the distance test
    margin_px: float = Field(20.0, ge=0)  # presenter must be this far inside the image to init
    period_s: float = Field(0.04, gt=0, le=1)
    overhead_loss: dict = {}  # LossParams overrides for the overhead track
    camera_loss: dict = {}  # LossParams overrides for the camera tracks (over CAMERA_LOSS_DEFAULTS)
    monitor: dict = {}  # MonitorParams overrides (coasting, distance, confirmation tests)
    # no init while the robot sweeps (e.g. a look_at): the projection is stale within a frame and
    # the tracker could not follow an image moving that fast; retried after retry_s
    max_init_joint_speed: float = Field(0.35, gt=0)  # rad/s, any joint
    # the set survey (occlusion.py): pieces that can hide the presenter from a robot camera. With
    # it, no init while less than init_min_visible of his head and shoulders is in the camera's
    # line of sight (an init at 0.5 learnt half a flat; one standing 70 % visible at his mark is
    # still to be framed: integration_show cam2), and a confirmed track that the coasting or
    # distance test gives up while the line of sight is clear (≥ reanchor_min_visible) is
    # re-anchored on the overhead estimate (an init without a stop: the robot keeps framing)
    # instead of lost; so is a new lock (the tracker's face detection, an init) that the distance
    # test finds away from the overhead estimate, once. None: the set is not surveyed, neither
    # (a turn on a busy set and a flat sliding over the presenter look alike to the monitor);
    # []: surveyed, nothing stands in the way.
    set_pieces: list[SetPiece] | None = None
    init_min_visible: float = Field(0.6, ge=0, le=1)
    # … and no init while his walk, at the overhead estimate's velocity, puts less than that in
    # sight this long ahead: an init as he goes behind a piece is confirmed on the piece's edge
    # before the confirmation can tell (partial_occlusion cam2: an init at 0.78 surveyed, 0.30
    # rendered and falling, held a flat for 0.5 s). 0: the position now only.
    init_lookahead_s: float = Field(0.3, ge=0, le=2)
    reanchor: bool = True
    reanchor_min_visible: float = Field(0.95, ge=0, le=1)
    # two cameras against one overhead estimate: a confirmed track's distance test pauses while
    # its neck ray and a second camera's confirmed track (itself near the projection) meet within
    # cameras_agree_m, at a point where both tracks' sizes fit a presenter there (the overhead is
    # off by more than its test allows: a drift of the particle filter, not the two tracks)
    cameras_agree_m: float | None = Field(0.15, gt=0, le=1)
    # someone who looks like her near her: while the overhead reports ``ambiguous`` (and for
    # ambiguous_hold_s after) the handover holds — no init, no re-anchor, no look_at, no face
    # re-detection from the overhead; a lost camera stays stopped (its robot holds the framing).
    # After that, a re-anchor of a confirmed track off the overhead estimate is refused while the
    # track's head identity is at least keep_identity_min, or while a second camera agrees with it
    # (Event reanchor_refused, with the evidence) and the track's distance test pauses instead.
    # The head identity only overrules the overhead while someone in her colours may be near her
    # (keep_identity_needs_lookalike; services/common/lookalike.py): the overhead listed one within
    # lookalike_radius_m of her, or was ambiguous, in the lookalike_memory_s before. With nobody
    # like her near, a head that matches says only that the track holds *a* head steadily.
    ambiguous_hold_s: float = Field(1.0, ge=0, le=30)
    keep_identity_min: float | None = Field(0.6, ge=0, le=1)
    keep_identity_needs_lookalike: bool = True
    lookalike_radius_m: float = Field(2.0, gt=0)
    lookalike_memory_s: float = Field(2.0, gt=0)
    # lockstep consumer (opt-in; bench/handover.py): acknowledge frame k once every camera's
    # Track2D of k is decided, so the sim's clock waits for the handover's commands, and decide on
    # overhead estimates of earlier frames only (not on whether this frame's arrived first), so a
    # closed-loop run repeats. A camera whose track does not come (its tracker is down)
    # is given up on after lockstep_wait_s of wall time.
    lockstep: bool = False
    lockstep_wait_s: float = Field(2.0, gt=0, le=60)


def pose7_matrix(p: list[float]) -> np.ndarray:
    """4x4 from (x, y, z, qx, qy, qz, qw)."""
    x, y, z, qx, qy, qz, qw = p
    n = qx * qx + qy * qy + qz * qz + qw * qw
    s = 2.0 / n if n > 0 else 0.0
    T = np.eye(4)
    T[:3, :3] = [
        [1 - s * (qy * qy + qz * qz), s * (qx * qy - qz * qw), s * (qx * qz + qy * qw)],
        [s * (qx * qy + qz * qw), 1 - s * (qx * qx + qz * qz), s * (qy * qz - qx * qw)],
        [s * (qx * qz - qy * qw), s * (qy * qz + qx * qw), 1 - s * (qx * qx + qy * qy)],
    ]
    T[:3, 3] = (x, y, z)
    return T


def _nearest(hist, t: float, max_dt: float, before: float | None = None):
    """The entry of ``hist`` (deque of (time, item)) closest to ``t``, if within ``max_dt``; with
    ``before``, among the entries stamped earlier than that only."""
    best, best_dt = None, max_dt
    for ts, item in reversed(hist):
        if before is not None and ts >= before:
            continue
        dt = abs(ts - t)
        if dt <= best_dt:
            best, best_dt = item, dt
        elif ts < t - max_dt:
            break
    return best


@dataclass
class CameraHandover:
    camera: str
    robot: str
    width: int
    height: int
    monitor: TrackMonitor
    state: str = "initializing"
    since: float = 0.0  # wall time of the last state change (operators)
    lost_at: float | None = None  # frame time of the loss (latency of every later step)
    unusable_since: float | None = None  # frame time since which the overhead could not help
    last_attempt: float = -1e9
    last_look_at: float = -1e9
    last_redetect: float = -1e9
    last_event: str = ""
    last_track: schemas.Track2D | None = None
    held: bool = False  # we stopped its tracker after a loss (the controller holds)
    begun: bool = False  # the monitor runs on the current lock
    reanchored: bool = False  # the current lock is a re-anchor, not yet confirmed (no second one)
    look_at_hold_until: float | None = None  # frame time: no look_at before (its robot is recovering)
    refusing: bool = False  # a re-anchor off the overhead is being refused (its Event sent)


@dataclass
class Decision:
    """What one input leads to: (key, message) to send, in order, and (kind, reason, fields) events."""

    commands: list[tuple[str, object]] = field(default_factory=list)
    events: list[tuple[str, str, dict]] = field(default_factory=list)


class HandoverLogic:
    """The handover's decisions: tracks, robot states and their times in; commands, events and
    camera states out (:class:`Decision`). No I/O, no clock: the wall time for the operators'
    ``since`` stamps comes in as an argument."""

    def __init__(self, studio: StudioConfig, params: HandoverParams, where: str = "handover.params",
                 counters: Counter | None = None) -> None:
        self.p = params
        self.counters = Counter() if counters is None else counters
        self.height_m = studio.presenter.height_m
        self._out = Decision()
        self._wall = 0.0
        self._frame_wall = 0.0
        cam_loss = self._params(LossParams, {**CAMERA_LOSS_DEFAULTS, **params.camera_loss}, f"{where}.camera_loss")
        mon = self._params(MonitorParams, params.monitor, f"{where}.monitor")
        self.cams = {r.camera.id: CameraHandover(r.camera.id, r.id, r.camera.width, r.camera.height,
                                                 monitor=TrackMonitor(LossTest(cam_loss), mon))
                     for r in studio.robots}
        self.overhead_loss = LossTest(self._params(LossParams, params.overhead_loss, f"{where}.overhead_loss"))
        self.overhead: deque[tuple[float, tuple[schemas.Track3D, bool]]] = deque(maxlen=64)
        self.ambiguous_until = -np.inf  # frame time: the overhead's identity is in doubt until then
        self._ambiguous = False
        self.lookalikes = LookalikeWindow(params.lookalike_radius_m, params.lookalike_memory_s)
        self.robot_states: dict[str, deque[tuple[float, schemas.RobotState]]] = {}
        self.now = 0.0  # newest frame time seen

    @staticmethod
    def _params(cls, overrides: dict, where: str):
        try:
            return cls(**overrides)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"invalid config {where}: {exc}") from None

    # -- inputs ---------------------------------------------------------------
    def _take(self) -> "Decision":
        out, self._out = self._out, Decision()
        return out

    def on_track3d(self, t: schemas.Track3D, wall: float = 0.0) -> "Decision":
        """An overhead estimate: through the paper's loss test, kept for the projections."""
        self._wall = wall
        d = self.overhead_loss.update(t.likelihood) if t.status == "tracking" else None
        lost = t.status != "tracking" or (d is not None and d.lost)
        self.overhead.append((t.sim_time, (t, lost)))
        self.lookalikes.observe(t.sim_time, t.status, t.x, t.y, t.others)
        self.now = max(self.now, t.sim_time)
        amb = t.status == "ambiguous"
        if amb:
            self.ambiguous_until = max(self.ambiguous_until, t.sim_time + self.p.ambiguous_hold_s)
        if amb != self._ambiguous:
            self._ambiguous = amb
            self.counters["overhead_ambiguous" if amb else "overhead_unambiguous"] += 1
            self._event("hold" if amb else "resume",
                        "overhead: someone who looks like her is near, cameras hold (no init, re-anchor or look_at)"
                        if amb else f"overhead: her identity is clear again; acting on it from "
                        f"{self.p.ambiguous_hold_s:.1f} s on", camera="overhead", sim_time=t.sim_time,
                        data={"confidence": t.confidence, "others": t.others, "x": t.x, "y": t.y})
        if d is not None and d.changed:
            self._event("loss" if d.lost else "reacquired",
                        f"overhead tracker {'lost' if d.lost else 'tracking again'}: likelihood "
                        f"{d.likelihood:.3g} vs P_ref {d.p_ref:.3g}", camera="overhead", sim_time=t.sim_time)
        return self._take()

    def on_robot_state(self, s: schemas.RobotState) -> None:
        self.robot_states.setdefault(s.robot, deque(maxlen=64)).append((s.sim_time, s))

    def on_track2d(self, t: schemas.Track2D, wall: float = 0.0) -> "Decision":
        """One camera track: the monitor's verdict, and what to do about a loss (the module docstring)."""
        self._wall = wall
        self._frame_wall = t.wall_time  # the frame's publication stamp: a look_at's latency runs from it
        cam = self.cams.get(t.camera)
        if cam is None:
            self.counters["unknown_camera"] += 1
            return self._take()
        self._decide(cam, t)
        return self._take()

    def on_controller_event(self, ev: schemas.Event) -> None:
        """A controller's Event: a recovery back into the workspace holds the look_at requests to that
        robot (the controller looks once it is back, at the newest target it was sent), and a look_at
        refused as outside_workspace waits ``recovery_wait_s``, instead of asking again every
        ``look_at_retry_s``."""
        cam = next((c for c in self.cams.values() if c.robot == ev.robot), None)
        if cam is None or ev.kind not in ("recovery", "refused"):
            return
        t = self.now if ev.sim_time is None else ev.sim_time
        code, phase = ev.data.get("code"), ev.data.get("phase")
        if ev.kind == "recovery" and phase == "start":
            duration = ev.data.get("duration_s")
            duration = float(duration) if isinstance(duration, (int, float)) else 0.0
            cam.look_at_hold_until = t + 2.0 * duration + self.p.recovery_wait_s
            self.counters["robot_recoveries"] += 1
        elif ev.kind == "recovery":
            cam.look_at_hold_until = None  # done, timed out or cancelled: look_at requests resume
        elif code == "outside_workspace":
            cam.look_at_hold_until = t + self.p.recovery_wait_s

    def camera_states(self, wall: float) -> list[tuple[str, schemas.CameraState]]:
        """Every camera's operator state (the service republishes them periodically)."""
        self._wall = wall
        for cam in self.cams.values():
            self._publish(cam)
        return self._take().commands

    def tracking(self) -> dict[str, bool]:
        return {c.camera: c.state == "tracking" for c in self.cams.values()}

    def _decide(self, cam: CameraHandover, t: schemas.Track2D) -> None:
        now = t.sim_time
        self.now = max(self.now, now)
        cam.last_track = t
        if t.status == "tracking":
            self._on_tracking(cam, t)
        elif t.status == "stopped" and not cam.held:
            if cam.state != "stopped":  # stopped by an operator: leave it alone
                self._set(cam, "stopped", "", "")
            return
        elif t.status == "stopped":
            # stopped by us: a lock begun on a frame still in flight when the stop went out has
            # nothing left to confirm it; the camera waits for our next init, not for that lock
            cam.begun = False
        else:  # initializing, or lost by the tracker's own tests
            # (while an init of ours is on its way, the tracker still reports its old status)
            if cam.state == "tracking" or (cam.state == "reinitializing" and cam.begun):
                if cam.state == "tracking":
                    cam.lost_at = now
                who = "" if t.identity is None else f", head identity {t.identity:.2f}"
                self._set(cam, "lost", "loss", f"{cam.camera} tracker reports {t.status} "
                          f"(likelihood {t.likelihood:.3g}{who})", sim_time=now,
                          data={"cause": "tracker", "identity": t.identity})
            elif cam.state == "stopped":
                self._set(cam, "initializing", "", "")
            cam.begun = False
            if cam.lost_at is None:
                cam.lost_at = now
        self._maybe_acquire(cam, now)

    def _on_tracking(self, cam: CameraHandover, t: schemas.Track2D) -> None:
        now = t.sim_time
        if not cam.begun:  # a new lock: ours (init), or the tracker's own face detection
            cam.monitor.begin()
            cam.begun = True
            if cam.state != "reinitializing":
                self._set(cam, "reinitializing", "", "")
        var_x = t.covariance[0] if t.covariance else 0.0
        projected = self._projection(cam, now)
        if projected is not None and cam.state == "tracking" and self._cameras_agree(cam, t, projected):
            projected = None  # the distance test pauses: two cameras place her, not the overhead
        if projected is not None and cam.state == "tracking" and self._keeps_identity(cam, t, projected, now):
            projected = None  # the distance test pauses: her head identity outweighs the overhead here
        md = cam.monitor.update(t.likelihood, t.x, t.y, t.h, var_x, projected)
        if (md.changed and md.cause in REANCHOR_CAUSES and not cam.reanchored
                and (cam.state == "tracking" or md.cause == "off_projection") and self._reanchor(cam, now, md)):
            return
        if md.lost:
            # the tracker follows something else (an occluder, the background, another person):
            # stop it so the controller's watchdog holds the robot, then re-initialize
            self._put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                camera=cam.camera, action="stop", reason=f"loss ({md.cause}), handover"))
            cam.held, cam.begun = True, False
            again = cam.state == "reinitializing" and cam.lost_at is not None
            if not again:
                cam.lost_at = now
            cam.last_attempt = now  # the tracker needs a frame to stop
            self._set(cam, "lost", "loss", f"{cam.camera}: {md.reason}", self._latency(cam, now) if again else None,
                      sim_time=now, data={"cause": md.cause})
        elif not md.confirming and cam.state != "tracking":
            self._set(cam, "tracking", "reacquired", f"{cam.camera} tracking again", self._latency(cam, now),
                      sim_time=now)
            cam.held, cam.lost_at, cam.unusable_since, cam.reanchored = False, None, None, False

    # -- decisions ------------------------------------------------------------
    def _usable_overhead(self, t: float, max_dt: float) -> schemas.Track3D | None:
        # lockstep: earlier frames only, not on whether this frame's estimate came first
        rec = _nearest(self.overhead, t, max_dt, before=t - 1e-6 if self.p.lockstep else None)
        if rec is None or rec[1]:
            return None
        return rec[0]

    def _projection(self, cam: CameraHandover, t: float) -> OmegaPose | None:
        """The overhead estimate projected into the camera at frame time ``t`` (None if unusable)."""
        ov = self._usable_overhead(t, self.p.match_s)
        rs = _nearest(self.robot_states.get(cam.robot, ()), t, self.p.match_s)
        if ov is None or rs is None:
            return None
        pose = self._project(cam, rs, ov)
        return pose if pose.depth_m > 0.05 else None

    def _cameras_agree(self, cam: CameraHandover, t: schemas.Track2D, projected: OmegaPose) -> bool:
        """Whether a second camera's confirmed track places the presenter where this camera's track
        does, away from the overhead estimate (``cameras_agree_m`` in HandoverParams)."""
        p = self.cams[cam.camera].monitor.params
        if self.p.cameras_agree_m is None or projected.h <= 0 or (
                abs(t.h / projected.h - 1.0) < p.off_scale - 1.0
                and np.hypot(t.x - projected.x, t.y - projected.y) < 0.5 * p.off_x_h * projected.h):
            return False  # near the projection: nothing to overrule
        me = self._neck_ray(cam, t)
        ov = self._usable_overhead(t.sim_time, self.p.match_s)
        if me is None or ov is None:
            return False
        for other in self.cams.values():
            o = other.last_track
            if (other is cam or other.state != "tracking" or o is None or o.status != "tracking"
                    or abs(o.sim_time - t.sim_time) > self.p.match_s or other.monitor.off_frames):
                continue
            ray = self._neck_ray(other, o)
            met = rays_meet(me, ray) if ray is not None else None
            if met is None or met[1] > self.p.cameras_agree_m:
                continue
            floor = (met[0][0], met[0][1], met[0][2] - NECK_FRACTION * self.height_m)
            sizes = []
            for c, tr in ((cam, t), (other, o)):
                rs = _nearest(self.robot_states.get(c.robot, ()), tr.sim_time, self.p.match_s)
                pose = self._project(c, rs, schemas.Track3D(
                    frame_seq=-1, sim_time=tr.sim_time, wall_time=0.0, x=floor[0], y=floor[1], z=ov.z,
                    spread=[0.0] * 3, likelihood=1.0, status="tracking"))
                sizes.append(tr.h / pose.h if pose.h > 0 else 0.0)
            if all(1.0 / p.off_scale <= r <= p.off_scale for r in sizes):
                self.counters["overhead_overruled"] += 1
                return True
        return False

    def _keeps_identity(self, cam: CameraHandover, t: schemas.Track2D, projected: OmegaPose, now: float) -> bool:
        """Whether a confirmed track that is off the overhead's projection keeps her anyway: the
        overhead's identity was in doubt moments ago (``held_ambiguous``), or the track's head
        identity is at least ``keep_identity_min`` while someone like her may be near her
        (``keep_identity_needs_lookalike``). Then the re-anchor is refused (Event
        ``reanchor_refused`` with the evidence, once per disagreement)."""
        p = cam.monitor.params
        if projected.h <= 0 or (abs(t.h / projected.h - 1.0) < p.off_scale - 1.0
                                and np.hypot(t.x - projected.x, t.y - projected.y) < 0.5 * p.off_x_h * projected.h):
            cam.refusing = False
            return False  # near the projection: nothing to weigh
        doubt = self.held_ambiguous(now)
        ident = (t.identity is not None and self.p.keep_identity_min is not None
                 and t.identity >= self.p.keep_identity_min
                 and (not self.p.keep_identity_needs_lookalike or self.lookalikes.near(now)))
        if not (doubt or ident):
            cam.refusing = False
            return False
        self.counters["reanchor_refused"] += 1
        if not cam.refusing:
            cam.refusing = True
            ov = self._usable_overhead(now, self.p.match_s)
            why = "the overhead's identity was ambiguous moments ago" if doubt else \
                f"its head identity {t.identity:.2f} ≥ {self.p.keep_identity_min:.2f}"
            self._event("reanchor_refused", f"{cam.camera}: track off the overhead projection kept: {why}",
                        camera=cam.camera, robot=cam.robot, sim_time=now,
                        data={"identity": t.identity, "ambiguous_until_s": None if not doubt else round(self.ambiguous_until, 3),
                              "overhead": None if ov is None else [round(ov.x, 3), round(ov.y, 3)],
                              "overhead_confidence": None if ov is None else ov.confidence,
                              "track": [round(t.x, 1), round(t.y, 1), round(t.h, 1)],
                              "projection": [round(projected.x, 1), round(projected.y, 1), round(projected.h, 1)]})
        return True

    def _neck_ray(self, cam: CameraHandover, t: schemas.Track2D):
        rs = _nearest(self.robot_states.get(cam.robot, ()), t.sim_time, self.p.match_s)
        if rs is None:
            return None
        return pixel_ray(pose7_matrix(rs.camera_pose), rs.zoom_hfov_deg, cam.width, cam.height, t.x, t.y)

    def _sight(self, state: schemas.RobotState, ov: schemas.Track3D, ahead_s: float = 0.0) -> LineOfSight:
        """How much of the presenter the camera of ``state`` sees past the surveyed set pieces, where
        the overhead estimate ``ov`` is, or where its velocity takes him in ``ahead_s``."""
        x, y = ov.x, ov.y
        if ahead_s > 0:
            vx, vy = self._overhead_velocity(ov)
            x, y = x + vx * ahead_s, y + vy * ahead_s
        return line_of_sight(state.camera_pose[:3], (x, y, ov.z), self.height_m, self.p.set_pieces)

    def _overhead_velocity(self, ov: schemas.Track3D) -> tuple[float, float]:
        """Floor velocity of the overhead estimate over the VELOCITY_WINDOW_S before ``ov`` (m/s; 0
        without an estimate that old in the history, or across a loss of the overhead track)."""
        for ts, (old, lost) in reversed(self.overhead):
            dt = ov.sim_time - ts
            if dt <= 0:
                continue  # ov itself, or newer (lockstep decides on earlier frames)
            if lost:
                return 0.0, 0.0
            if dt >= VELOCITY_WINDOW_S:
                return (ov.x - old.x) / dt, (ov.y - old.y) / dt
        return 0.0, 0.0

    def _fresh_state(self, cam: CameraHandover, now: float) -> schemas.RobotState | None:
        """The robot's newest state, if not older than ``robot_state_max_age_s``."""
        hist = self.robot_states.get(cam.robot)
        return hist[-1][1] if hist and now - hist[-1][0] <= self.p.robot_state_max_age_s else None

    def _moving(self, state: schemas.RobotState) -> bool:
        """A joint faster than an init allows (the projection would be stale within a frame)."""
        return max((abs(v) for v in state.qd), default=0.0) > self.p.max_init_joint_speed

    def _project(self, cam: CameraHandover, state: schemas.RobotState, ov: schemas.Track3D,
                 margin_px: float = 0.0) -> OmegaPose:
        """The overhead estimate projected into the camera of ``state`` (in view: ``margin_px`` inside)."""
        return project_presenter(pose7_matrix(state.camera_pose), state.zoom_hfov_deg, cam.width, cam.height,
                                 (ov.x, ov.y, ov.z), self.height_m, margin_px=margin_px)

    def _init_pose(self, cam: CameraHandover, state: schemas.RobotState, ov: schemas.Track3D) -> OmegaPose | None:
        """Where to initialize the camera's tracker: the projection, if in view (``margin_px``
        inside the image) and large enough; else None."""
        pose = self._project(cam, state, ov, self.p.margin_px)
        return pose if pose.in_view and pose.h > MIN_INIT_H_PX else None

    def _send_init(self, cam: CameraHandover, pose: OmegaPose, state: schemas.RobotState, reason: str) -> None:
        # stamped with the camera pose's time: a camera still turning has moved on by the frame the
        # tracker applies it to, and the tracker knows by how much (its ego-motion)
        self._put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
            camera=cam.camera, action="init", x=pose.x, y=pose.y, h=pose.h, theta=pose.theta, reason=reason,
            sim_time=state.sim_time))

    def _reanchor(self, cam: CameraHandover, now: float, md: MonitorDecision) -> bool:
        """Re-initialize a track that the monitor gives up (a confirmed one coasting or off the
        overhead estimate; a new lock off it) on the overhead estimate without stopping it, when
        the surveyed set leaves the presenter in full view: his outline is what the tracker lost,
        not the presenter. The robot keeps framing; the new lock is confirmed like any other."""
        if not self.p.reanchor or self.p.set_pieces is None or self.held_ambiguous(now):
            return False
        ov = self._usable_overhead(now, self.p.overhead_max_age_s)
        state = self._fresh_state(cam, now)
        if ov is None or state is None or self._moving(state):
            return False
        sight = self._sight(state, ov)
        if sight.visible < self.p.reanchor_min_visible:
            return False
        pose = self._init_pose(cam, state, ov)
        if pose is None:
            return False
        self._send_init(cam, pose, state, f"re-anchor on the overhead tracker ({md.cause})")
        cam.begun, cam.reanchored = False, True  # the monitor confirms the new lock over its first frames
        cam.last_attempt = now
        self.counters["reanchors"] += 1
        self._set(cam, "reinitializing", "reanchor",
                  f"{cam.camera}: {md.reason}; presenter in view ({sight.visible:.0%} past the set), "
                  f"re-anchored on the overhead at ({pose.x:.0f}, {pose.y:.0f}) h {pose.h:.0f} px",
                  sim_time=now, data={"cause": md.cause})
        return True

    def _latency(self, cam: CameraHandover, now: float) -> float | None:
        return (now - cam.lost_at) * 1000.0 if cam.lost_at is not None else None

    def _maybe_acquire(self, cam: CameraHandover, now: float) -> None:
        if cam.state in ("tracking", "stopped") or cam.begun:
            return  # tracking, an operator's stop, or a new lock being confirmed
        if now - cam.last_attempt < self.p.retry_s:
            return
        self._acquire(cam, now)

    def held_ambiguous(self, now: float) -> bool:
        """Whether the overhead's identity is in doubt at frame time ``now`` (its newest estimate is
        ``ambiguous``, or was within ``ambiguous_hold_s``)."""
        return now <= self.ambiguous_until

    def _acquire(self, cam: CameraHandover, now: float) -> None:
        latency = self._latency(cam, now)
        if self.held_ambiguous(now):
            # no init, look_at or face re-detection while the overhead may be on someone else:
            # the tracker stays stopped and the controller holds the framing
            self.counters["acquire_held_ambiguous"] += 1
            cam.unusable_since = None
            self._set(cam, cam.state if cam.state in ("lost", "searching") else "lost", "hold",
                      f"{cam.camera}: overhead identity ambiguous, holding", latency, sim_time=now,
                      data={"until_s": round(self.ambiguous_until, 3)})
            return
        ov = self._usable_overhead(now, self.p.overhead_max_age_s)
        if ov is None:
            if cam.unusable_since is None:
                cam.unusable_since = now
            if now - cam.unusable_since < self.p.redetect_after_s:
                return  # the overhead tracker may be starting or recovering: wait for it first
            if now - cam.last_redetect < self.p.redetect_retry_s:
                return  # face detection is running in the tracker: give it time
            cam.last_redetect = cam.last_attempt = now
            rec = _nearest(self.overhead, now, self.p.overhead_max_age_s)
            why = "overhead tracker lost" if rec is not None else "no fresh overhead estimate"
            self._put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                camera=cam.camera, action="redetect", reason=f"{why}: face re-detection"))
            self._set(cam, "searching", "reinit", f"{cam.camera}: {why}, asked for face re-detection", latency,
                      sim_time=now)
            return
        cam.unusable_since = None
        state = self._fresh_state(cam, now)
        if state is None:
            self.counters["no_robot_state"] += 1
            return
        if self._moving(state):
            self.counters["init_deferred_moving"] += 1
            return
        pose = self._init_pose(cam, state, ov)
        if pose is not None and self.p.set_pieces:
            sight = self._sight(state, ov)
            ahead = self._sight(state, ov, self.p.init_lookahead_s) if self.p.init_lookahead_s > 0 else sight
            if min(sight.visible, ahead.visible) < self.p.init_min_visible:  # an init would learn the piece
                self.counters["init_deferred_occluded"] += 1
                what = (f"behind {sight.blocked_by}" if sight.visible < self.p.init_min_visible
                        else f"walking behind {ahead.blocked_by}")
                self._set(cam, "lost" if cam.state == "lost" else "searching", "occluded",
                          f"{cam.camera}: presenter {what} in this camera's line of sight, init deferred", latency,
                          sim_time=now, data={"visible": round(sight.visible, 2), "visible_ahead": round(ahead.visible, 2)})
                return
        cam.last_attempt = now
        if pose is not None:
            self._send_init(cam, pose, state, "handover from the overhead tracker")
            if cam.held:  # init first, then start: a frame in between still finds it stopped
                self._put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                    camera=cam.camera, action="start", reason="handover from the overhead tracker"))
            self._set(cam, "reinitializing", "handover",
                      f"{cam.camera}: init from overhead at ({pose.x:.0f}, {pose.y:.0f}) h {pose.h:.0f} px", latency,
                      sim_time=now)
        else:
            if now - cam.last_look_at < self.p.look_at_retry_s:
                return
            if cam.look_at_hold_until is not None and now < cam.look_at_hold_until:
                self.counters["look_at_held_recovery"] += 1
                return
            cam.last_look_at = now
            target = [ov.x, ov.y, ov.z + 0.9 * self.height_m]
            self._put(keys.controller_command(cam.robot), schemas.ControlCommand(
                robot=cam.robot, action="look_at", target=target, wall_time=self._wall,
                source_sim_time=now, source_frame_wall=self._frame_wall,
                reason=f"presenter out of {cam.camera}'s view"))
            self._set(cam, "searching", "search", f"{cam.camera}: presenter out of view, "
                      f"asked {cam.robot} to look at ({ov.x:.2f}, {ov.y:.2f})", latency, sim_time=now)

    def _set(self, cam: CameraHandover, state: str, kind: str, reason: str, latency_ms: float | None = None,
             **fields) -> None:
        changed = state != cam.state
        if changed:
            cam.state = state
            cam.since = self._wall
        if kind and (changed or reason != cam.last_event):
            cam.last_event = reason
            self._event(kind, reason, camera=cam.camera, robot=cam.robot, latency_ms=latency_ms, **fields)
        if changed:
            self._publish(cam)

    def _publish(self, cam: CameraHandover) -> None:
        t = cam.last_track
        self._put(keys.camera_state(cam.camera), schemas.CameraState(
            camera=cam.camera, state=cam.state, since_wall=cam.since, wall_time=self._wall,
            likelihood=t.likelihood if t else 0.0, p_ref=cam.monitor.loss.p_ref_used, last_event=cam.last_event))

    def _put(self, key: str, msg) -> None:
        self._out.commands.append((key, msg))

    def _event(self, kind: str, reason: str, **fields) -> None:
        self._out.events.append((kind, reason, fields))
