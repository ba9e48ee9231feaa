"""Handover service (paper Sec. III-A and III-E; issue 7 §2–§4): one process for the studio.

For every robot camera whose person tracker is not tracking (lost, or initializing at start-up):

1. the overhead 3D estimate is fresh and not lost → project it into that camera with the robot's
   current camera pose (forward kinematics, carried in ``RobotState.camera_pose``) and zoom;
   in view → ``TrackerCommand(init, x, y, h, θ)``  (state ``reinitializing``);
   out of view → ``ControlCommand(look_at)`` to that robot's controller so it brings the presenter
   into view first (state ``searching``);
2. the overhead tracker is lost too → ``TrackerCommand(redetect)``: frontal-face detection.

While a camera is not tracking its controller holds the robot still (the controller's watchdog
reads the track status). Every step is an ``Event`` with its reason and latency (since the loss).
The overhead tracker's own likelihood goes through the same loss test as the camera trackers
(:mod:`services.handover.loss`). Per-camera state for operators on ``keys.camera_state``.
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from middleware import keys, schemas
from middleware.config import validate
from middleware.service import Service, ServiceConfig, run_main

from .loss import LossParams, LossTest
from .projection import project_presenter

log = logging.getLogger("studio.handover")


class HandoverParams(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    retry_s: float = Field(0.4, gt=0, le=10)  # between two re-initialization attempts of one camera
    redetect_retry_s: float = Field(2.0, gt=0, le=60)  # between two face re-detection requests
    overhead_max_age_s: float = Field(0.5, gt=0)
    robot_state_max_age_s: float = Field(0.5, gt=0)
    margin_px: float = Field(20.0, ge=0)  # presenter must be this far inside the image to init
    period_s: float = Field(0.04, gt=0, le=1)
    overhead_loss: dict = {}  # LossParams overrides for the overhead track
    camera_loss: dict = {}  # LossParams overrides for the camera tracks (issue 7 §1: every tracker)
    # no init while the robot sweeps (e.g. a look_at): the projection is stale within a frame and
    # the tracker could not follow an image moving that fast; retried after retry_s
    max_init_joint_speed: float = Field(0.35, gt=0)  # rad/s, any joint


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


@dataclass
class CameraHandover:
    camera: str
    robot: str
    width: int
    height: int
    state: str = "initializing"
    since: float = field(default_factory=time.time)
    lost_at: float | None = None
    last_attempt: float = 0.0
    last_redetect: float = -1e9
    last_event: str = ""
    last_track: schemas.Track2D | None = None
    loss: LossTest = field(default_factory=LossTest)  # the likelihood test on this camera's track
    held: bool = False  # we stopped its tracker after a likelihood loss (the controller holds)
    grace: int = 0  # frames after a (re-)initialization the loss test waits: the fit converges first


class Handover:
    """The decision logic, fed by the service's subscriptions (time passed in)."""

    def __init__(self, svc: Service, params: HandoverParams) -> None:
        self.svc = svc
        self.p = params
        studio = svc.studio
        self.height_m = studio.presenter.height_m
        self.cams = {r.camera.id: CameraHandover(r.camera.id, r.id, r.camera.width, r.camera.height,
                                                 loss=LossTest(LossParams(**params.camera_loss)))
                     for r in studio.robots}
        self.overhead_loss = LossTest(LossParams(**params.overhead_loss))
        self.overhead: schemas.Track3D | None = None
        self.overhead_wall = 0.0
        self.overhead_lost = True
        self.robot_states: dict[str, tuple[schemas.RobotState, float]] = {}
        self.lock = threading.Lock()

    # -- inputs ---------------------------------------------------------------
    def on_track3d(self, t: schemas.Track3D, _key: str) -> None:
        d = self.overhead_loss.update(t.likelihood)
        with self.lock:
            self.overhead = t
            self.overhead_wall = time.monotonic()
            self.overhead_lost = t.status != "tracking" or d.lost
        if d.changed:
            self.svc.event("loss" if d.lost else "reacquired",
                           f"overhead tracker {'lost' if d.lost else 'tracking again'}: likelihood "
                           f"{d.likelihood:.3g} vs P_ref {d.p_ref:.3g}", camera="overhead")

    def on_robot_state(self, s: schemas.RobotState, _key: str) -> None:
        self.robot_states[s.robot] = (s, time.monotonic())

    def on_track2d(self, t: schemas.Track2D, _key: str) -> None:
        cam = self.cams.get(t.camera)
        if cam is None:
            self.svc.counters["unknown_camera"] += 1
            return
        now = time.time()
        cam.last_track = t
        if t.status == "tracking":
            if cam.state != "tracking":
                cam.held = False
                cam.loss.reinit()  # (re-)initialized onto the presenter: P_ref kept, learnt if new
                cam.grace = cam.loss.params.init_frames
                latency = (now - cam.lost_at) * 1000 if cam.lost_at else None
                self._set(cam, "tracking", "reacquired", f"{cam.camera} tracking again", latency)
                cam.lost_at = None
            if cam.grace > 0:
                cam.grace -= 1
                return
            d = cam.loss.update(t.likelihood)
            if d.lost:
                # P(z | s̄) < P_min: the tracker follows something else (an occluder, the background).
                # Stop it so the controller's watchdog holds the robot, then re-initialize below.
                self.svc.put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                    camera=cam.camera, action="stop", reason="likelihood loss (handover)"))
                cam.held, cam.lost_at, cam.last_attempt = True, now, 0.0
                self._set(cam, "lost", "loss", f"{cam.camera}: likelihood {d.likelihood:.3g} < P_min "
                          f"{d.p_min:.3g} ({cam.loss.params.p_min_pct:g} % of P_ref {d.p_ref:.3g})")
            return
        if t.status == "stopped" and cam.held:
            return  # stopped by us after a loss: still lost, re-initialization continues
        if t.status == "stopped":
            if cam.state != "stopped":
                self._set(cam, "stopped", "", "")
            return
        if cam.state == "tracking":
            cam.lost_at = now
            self._set(cam, "lost", "loss", f"{cam.camera} tracker reports {t.status} "
                      f"(likelihood {t.likelihood:.3g})")
        elif cam.lost_at is None:
            cam.lost_at = now

    # -- decisions ------------------------------------------------------------
    def step(self) -> None:
        now_m = time.monotonic()
        for cam in self.cams.values():
            if cam.state in ("tracking", "stopped"):
                continue
            if cam.last_track is None:
                continue  # no tracker alive for this camera yet
            if now_m - cam.last_attempt < self.p.retry_s:
                continue
            cam.last_attempt = now_m
            self._acquire(cam, now_m)
        self._publish_states()

    def _acquire(self, cam: CameraHandover, now_m: float) -> None:
        latency = (time.time() - cam.lost_at) * 1000 if cam.lost_at else None
        with self.lock:
            ov, ov_age, ov_lost = self.overhead, now_m - self.overhead_wall, self.overhead_lost
        rs = self.robot_states.get(cam.robot)
        if ov is None or ov_lost or ov_age > self.p.overhead_max_age_s:
            if now_m - cam.last_redetect < self.p.redetect_retry_s:
                return  # face detection is running in the tracker: give it time
            cam.last_redetect = now_m
            why = "overhead tracker lost" if ov is not None and ov_lost else "no fresh overhead estimate"
            self.svc.put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                camera=cam.camera, action="redetect", reason=f"{why}: face re-detection"))
            self._set(cam, "searching", "reinit", f"{cam.camera}: {why}, asked for face re-detection", latency)
            return
        if rs is None or now_m - rs[1] > self.p.robot_state_max_age_s:
            self.svc.counters["no_robot_state"] += 1
            return
        state = rs[0]
        if max((abs(v) for v in state.qd), default=0.0) > self.p.max_init_joint_speed:
            self.svc.counters["init_deferred_moving"] += 1
            return
        pose = project_presenter(pose7_matrix(state.camera_pose), state.zoom_hfov_deg, cam.width, cam.height,
                                 (ov.x, ov.y, ov.z), self.height_m, margin_px=self.p.margin_px)
        if pose.in_view and pose.h > 4:
            self.svc.put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                camera=cam.camera, action="init", x=pose.x, y=pose.y, h=pose.h, theta=pose.theta,
                reason="handover from the overhead tracker"))
            if cam.held:  # init first, then start: a frame in between still finds it stopped
                self.svc.put(keys.tracker_command(cam.camera), schemas.TrackerCommand(
                    camera=cam.camera, action="start", reason="handover from the overhead tracker"))
            self._set(cam, "reinitializing", "handover",
                      f"{cam.camera}: init from overhead at ({pose.x:.0f}, {pose.y:.0f}) h {pose.h:.0f} px", latency)
        else:
            target = [ov.x, ov.y, ov.z + 0.9 * self.height_m]
            self.svc.put(keys.controller_command(cam.robot), schemas.ControlCommand(
                robot=cam.robot, action="look_at", target=target, wall_time=time.time(),
                reason=f"presenter out of {cam.camera}'s view"))
            self._set(cam, "searching", "search", f"{cam.camera}: presenter out of view, "
                      f"asked {cam.robot} to look at ({ov.x:.2f}, {ov.y:.2f})", latency)

    def _set(self, cam: CameraHandover, state: str, kind: str, reason: str, latency_ms: float | None = None) -> None:
        changed = state != cam.state
        if changed:
            cam.state = state
            cam.since = time.time()
        if kind and (changed or reason != cam.last_event):
            cam.last_event = reason
            self.svc.event(kind, reason, camera=cam.camera, robot=cam.robot, latency_ms=latency_ms)
        if changed:
            self._publish(cam)

    def _publish(self, cam: CameraHandover) -> None:
        t = cam.last_track
        self.svc.put(keys.camera_state(cam.camera), schemas.CameraState(
            camera=cam.camera, state=cam.state, since_wall=cam.since, wall_time=time.time(),
            likelihood=t.likelihood if t else 0.0, last_event=cam.last_event))

    def _publish_states(self) -> None:
        now = time.time()
        if now - getattr(self, "_last_pub", 0.0) < 0.5:
            return
        self._last_pub = now
        for cam in self.cams.values():
            self._publish(cam)
        self.svc.gauges.update({f"{c.camera}_tracking": float(c.state == "tracking") for c in self.cams.values()})


def main(cfg: ServiceConfig) -> None:
    params = validate(HandoverParams, cfg.params, f"services[{cfg.name}].params")
    with Service(cfg) as svc:
        h = Handover(svc, params)
        svc.subscribe(keys.TRACK3D, schemas.Track3D, h.on_track3d)
        svc.subscribe(keys.TRACK2D_ALL, schemas.Track2D, h.on_track2d)
        svc.subscribe(keys.ROBOT_STATE_ALL, schemas.RobotState, h.on_robot_state)
        svc.run(h.step, params.period_s)


if __name__ == "__main__":
    run_main("handover", main)
