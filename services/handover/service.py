"""Handover service (paper Sec. III-A and III-E): one process for the studio.

Every camera track goes through :class:`~services.common.loss.TrackMonitor` — the paper's
likelihood test P(z | s̄) < 10 % P_ref with the adaptive P_ref at its core, plus the coasting,
distance-to-the-overhead-estimate and confirmation tests on evidence this service has anyway (the
tracks' covariance and the overhead 3D estimate projected into the camera; why each: loss.py).
When the monitor declares a loss the handover stops that camera's tracker, so the controller's
watchdog (it reads the track status) holds the robot still, and re-initializes it:

1. the overhead 3D estimate is fresh and not lost → project it into that camera with the robot's
   current camera pose (forward kinematics, carried in ``RobotState.camera_pose``) and zoom;
   in view → ``TrackerCommand(init, x, y, h, θ)``, stamped with that state's ``sim_time``, and
   ``start`` (state ``reinitializing``; the monitor confirms the new lock over its first frames
   or rejects it, then ``tracking``);
   out of view → ``ControlCommand(look_at)`` to that robot's controller so it brings the presenter
   into view first (state ``searching``);
2. the overhead tracker is lost too (for ``redetect_after_s``) → ``TrackerCommand(redetect)``:
   frontal-face detection in the tracker.

With the set surveyed (``set_pieces``: the pieces that can stand between the set and the robots,
:mod:`occlusion`; not in the paper) the handover also knows how much of the presenter each camera
sees past the set:

3. no init while less than ``init_min_visible`` of his head and shoulders is in that camera's line
   of sight, or will be ``init_lookahead_s`` ahead at the overhead estimate's velocity (Event
   ``occluded``): initialised then, the tracker learns the set piece;
4. a *re-anchor* instead of a loss: when the monitor gives up a confirmed track for coasting or for
   being off the overhead estimate (or a new lock off it, once) while the line of sight is clear
   (≥ ``reanchor_min_visible``), the projection in view and the robot's joints slow, the handover
   sends an init at the projection and no stop (Event ``reanchor``): the controller keeps framing,
   the monitor confirms the new lock like any other. Not for the likelihood test (someone walking
   in front collapses it, and the overhead does not see who), nor for an unconfirmed init.
   Measured (bench/handover.py): the presenter turning in front of a busy set made
   the tracker coast with him in full view (partial_occlusion cam2), and a face-detection lock at
   1.7x scale was rejected as he walked back in (leave_and_return cam2): each a false loss before.

Two cameras against one overhead estimate (not in the paper): a confirmed track's distance test
pauses while its neck ray and a second camera's confirmed track, itself near the projection, meet
within ``cameras_agree_m`` at a point where both tracks' sizes fit the presenter — the overhead's
particle filter can drift a few decimetres with a tight spread, and the test would otherwise
re-anchor (or stop) a track that is on her.

The same holds at start-up and after a tracker restart: a tracker that reports ``initializing``
(or ``lost`` by its own tests) is initialized from the overhead estimate, and a lock the tracker
found by itself (its automatic face detection) is confirmed like any other initialization.

With ``lockstep: true`` the handover is a lockstep consumer of the sim's clock (see
:class:`HandoverParams`): its commands no longer race the frames, so closed-loop benchmark runs
repeat (measured: identical rows from two runs; the tracks still differ by ~1e-3 px).

All timers run on the simulation/frame time the messages carry (``sim_time``: in lockstep the
results do not depend on the machine's speed; with real cameras it is the frame clock), never on
the wall clock; decisions are taken as each camera's tracks arrive. Every step is an ``Event``
with its reason and latency (frame time since the loss, ms). The overhead tracker's own likelihood
goes through the paper's test as well. Per-camera state for operators on ``keys.camera_state``.
"""
from __future__ import annotations

import logging
import threading
import time

from middleware import keys, schemas
from middleware.config import validate
from middleware.service import Service, ServiceConfig, run_main

from .logic import (CAMERA_LOSS_DEFAULTS, REANCHOR_CAUSES, CameraHandover, Decision, HandoverLogic,  # noqa: F401
                    HandoverParams, pose7_matrix)

log = logging.getLogger("studio.handover")


class Handover:
    """Zenoh shell around :class:`~services.handover.logic.HandoverLogic`: feeds it the
    subscriptions, sends what it decides, publishes the camera states and, in lockstep, the acks."""

    def __init__(self, svc: Service, params: HandoverParams) -> None:
        self.svc = svc
        self.p = params
        self.logic = HandoverLogic(svc.studio, params, f"services[{svc.name}].params", svc.counters)
        self.cams = self.logic.cams
        self.lock = threading.RLock()
        self._last_pub = 0.0
        # lockstep: frame seq -> (cameras decided, wall time first seen); acks go out in order
        self._pending: dict[int, tuple[set[str], float]] = {}
        self._acked = -1
        self._ack_pub = svc.publisher(keys.lockstep_ack(svc.name)) if params.lockstep else None

    def _send(self, d: Decision) -> None:
        for key, msg in d.commands:
            self.svc.put(key, msg)
        for kind, reason, fields in d.events:
            self.svc.event(kind, reason, **fields)

    # -- inputs ---------------------------------------------------------------
    def on_track3d(self, t: schemas.Track3D, _key: str) -> None:
        with self.lock:
            d = self.logic.on_track3d(t, time.time())
        self._send(d)

    def on_robot_state(self, s: schemas.RobotState, _key: str) -> None:
        with self.lock:
            self.logic.on_robot_state(s)

    def on_event(self, ev: schemas.Event, _key: str) -> None:
        with self.lock:
            self.logic.on_controller_event(ev)

    def on_track2d(self, t: schemas.Track2D, _key: str) -> None:
        try:
            with self.lock:
                d = self.logic.on_track2d(t, time.time())
            self._send(d)
        finally:
            if self._ack_pub is not None and t.camera in self.cams:
                self._decided(t.camera, t.frame_seq)

    # -- lockstep ---------------------------------------------------------------
    def _decided(self, camera: str, seq: int) -> None:
        """Camera ``camera``'s track of frame ``seq`` is decided: ack every frame all cameras are done with."""
        with self.lock:
            if seq <= self._acked:
                return
            seen = self._pending.setdefault(seq, (set(), time.monotonic()))[0]
            seen.add(camera)
            if len(seen) == len(self.cams):
                self._ack_upto(seq)

    def _ack_upto(self, seq: int) -> None:
        for k in [k for k in self._pending if k <= seq]:
            del self._pending[k]
        self._acked = seq
        self._ack_pub.put(schemas.LockstepAck(consumer=self.svc.name, seq=int(seq)))

    def _ack_overdue(self) -> None:
        """Give up waiting for a camera whose track of the oldest pending frame did not come."""
        with self.lock:
            if not self._pending:
                return
            seq = min(self._pending)
            if time.monotonic() - self._pending[seq][1] >= self.p.lockstep_wait_s:
                missing = sorted(set(self.cams) - self._pending[seq][0])
                self.svc.counters["lockstep_gave_up"] += 1
                log.warning("frame %d: no track from %s within %.1f s; acknowledged without it",
                            seq, missing, self.p.lockstep_wait_s)
                self._ack_upto(seq)

    # -- periodic --------------------------------------------------------------
    def step(self) -> None:
        """Periodic (wall clock): the operator states (and overdue lockstep acks); decisions are
        taken per track."""
        self._publish_states()
        if self._ack_pub is not None:
            self._ack_overdue()

    def _publish_states(self) -> None:
        now = time.time()
        if now - self._last_pub < 0.5:
            return
        self._last_pub = now
        with self.lock:
            states = self.logic.camera_states(now)
            tracking = self.logic.tracking()
        for key, msg in states:
            self.svc.put(key, msg)
        self.svc.gauges.update({f"{c}_tracking": float(v) for c, v in tracking.items()})


def main(cfg: ServiceConfig) -> None:
    params = validate(HandoverParams, cfg.params, f"services[{cfg.name}].params")
    with Service(cfg) as svc:
        h = Handover(svc, params)
        svc.subscribe(keys.TRACK3D, schemas.Track3D, h.on_track3d)
        svc.subscribe(keys.TRACK2D_ALL, schemas.Track2D, h.on_track2d)
        svc.subscribe(keys.ROBOT_STATE_ALL, schemas.RobotState, h.on_robot_state)
        svc.subscribe(keys.EVENTS, schemas.Event, h.on_event)  # the controllers' recoveries, refusals
        if params.lockstep:  # last: the sim's clock waits for us once we take tracks
            svc.declare_token(keys.lockstep_consumer(svc.name))
        svc.run(h.step, params.period_s)


if __name__ == "__main__":
    run_main("handover", main)
