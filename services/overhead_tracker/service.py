"""The overhead tracker service (paper Sec. III-A/III-D): both ceiling cameras in,
``Track3D`` out, over Zenoh.

- Takes the frames of every overhead camera of the studio config (CALIBRATED intrinsics and
  extrinsics from ``overhead.cameras``; never the simulator's truth) from a frame source per
  camera (``params.sources``: the person tracker's registry — ``zenoh``, the default, subscribes
  ``keys.frame(cam)``; ``opencv`` reads a file, an image pattern, a device or an RTSP URL).
- Pairs frames by capture time (sim time when it is set, else wall time; within half a frame
  period), keep-latest: a slow tracker skips stale pairs instead of queueing them.
- Publishes one ``Track3D`` per frame pair on ``keys.TRACK3D``: weighted mean (eq. 13), particle
  spread, likelihood of the mean state, status tracking / ambiguous / lost / initializing /
  stopped, the identity ``confidence`` and the ``others`` who look like her (``people.py``:
  ``ambiguous`` while one of them is near her; ``params.people`` tunes it).
- Obeys ``OverheadCommand`` on ``keys.OVERHEAD_COMMAND``: start (optionally at x, y, z), stop,
  reinit (at x, y, z or a global search), learn_reference (from the next pair, at x, y, z, or
  without a position where the presenter is tracked now).
- Reference appearance: ``presenter.appearance_image`` (a frontal picture) from the config, or
  ``params.learn_at`` (a floor mark where the presenter stands at start), or learn_reference.
- ``lockstep: true`` (opt-in; bench/handover.py): a lockstep consumer like the person trackers — it
  acknowledges every frame pair after publishing that pair's Track3D.
- A bad frame (wrong size, unknown pixel format, stale pair) is counted, reported as an ``Event``
  (kind ``bad_frame``, at most once per camera per ``bad_event_period_s``) and dropped; the
  service keeps running. Status changes are Events (``loss``, ``reacquired``, ``reference``…).
"""
from __future__ import annotations

import logging
import threading
import time

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from middleware import keys, schemas
from middleware.config import ConfigError, resolve_path, validate
from middleware.service import Service, ServiceConfig, run_main
from services.common.loss import LossParams
from services.person_tracker.sources import make_source

from .camera_model import PinholeCamera
from .particle_filter import ParticleFilterParams
from .people import PeopleParams
from .tracker import OverheadParams, OverheadTracker

log = logging.getLogger(__name__)

Vec3 = tuple[float, float, float]


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    cameras: list[str] | None = None  # overhead camera ids; default all of the rig
    # camera id -> frame source {type: zenoh | opencv, …} (docs/overhead-cameras.md);
    # a camera not named here: zenoh (the simulator's or any publisher's frames on keys.frame)
    sources: dict[str, dict] = {}
    particles: int = Field(1000, ge=10, le=100000)
    noise_std_m: Vec3 = (0.08, 0.08, 0.005)
    z_reversion: float = Field(0.2, ge=0, le=1)
    lam: float = Field(0.03, gt=0)
    test_lam: float = Field(0.2, gt=0)
    sample_grid: tuple[int, int, int] = (4, 3, 8)
    background_subtraction: bool = False
    search_fraction: float = Field(0.3, ge=0, le=1)
    p_min_pct: float = Field(10.0, gt=0, lt=100)
    adapt_pct: float = Field(60.0, gt=0)
    adapt_rate: float = Field(0.02, ge=0, le=1)
    recover_pct: float = Field(40.0, gt=0)
    confirm_frames: int = Field(2, ge=1)
    learn_at: Vec3 | None = None  # learn the reference here from the first frame pair
    autostart: bool = True
    seed: int = 0
    bad_event_period_s: float = Field(5.0, gt=0)
    # lockstep consumer (opt-in): acknowledge every frame pair after its Track3D, so the sim's
    # clock waits for the overhead estimate as for the camera tracks (a closed-loop run repeats);
    # needs the pair on every frame (the sim's overhead_every 1)
    lockstep: bool = False
    people: "PeopleConfig" = Field(default_factory=lambda: PeopleConfig())


class PeopleConfig(BaseModel):
    """The other people who look like her (services/overhead_tracker/people.py; docs/config.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = True
    radius_m: float = Field(1.6, gt=0, le=5)
    cell_m: float = Field(0.1, gt=0.01, le=0.5)
    peak_rel: float = Field(0.35, gt=0, le=1)
    nms_m: float = Field(0.3, gt=0)
    valley_rel: float = Field(0.6, gt=0, le=1)
    self_m: float = Field(0.3, gt=0)
    gate_m: float = Field(0.45, gt=0)
    merge_gate_m: float = Field(0.15, gt=0)
    confirm_frames: int = Field(3, ge=1)
    max_coast_s: float = Field(2.0, gt=0)
    exclusion_m: float = Field(0.3, gt=0)
    exclusion_weight: float = Field(0.02, ge=0, le=1)
    ambiguous_m: float = Field(0.9, gt=0)
    clear_frames: int = Field(6, ge=0)
    continuity: bool = True
    swap_m: float = Field(0.3, gt=0)
    swap_margin_m: float = Field(0.15, ge=0)


Params.model_rebuild()


def tracker_params(p: Params, box_m, fps: float) -> OverheadParams:
    return OverheadParams(
        box_m=tuple(box_m), sample_grid=p.sample_grid, lam=p.lam, test_lam=p.test_lam,
        filter=ParticleFilterParams(particles=p.particles, noise_std_m=p.noise_std_m, z_reversion=p.z_reversion),
        loss=LossParams(p_min_pct=p.p_min_pct, adapt_pct=p.adapt_pct, adapt_rate=p.adapt_rate,
                        confirm_frames=p.confirm_frames, recover_pct=p.recover_pct),
        search_fraction=p.search_fraction, frame_period_s=1.0 / fps,
        background_subtraction=p.background_subtraction, people=PeopleParams(**p.people.model_dump()))


class OverheadService:
    def __init__(self, svc: Service, params: Params):
        self.svc = svc
        self.params = params
        rig = svc.studio.overhead
        ids = params.cameras or [c.id for c in rig.cameras]
        by_id = {c.id: c for c in rig.cameras}
        missing = [i for i in ids if i not in by_id]
        if missing:
            raise ConfigError(f"services[{svc.name}].params.cameras: {missing} not in overhead.cameras {sorted(by_id)}")
        self.cams = [PinholeCamera.from_config(by_id[i]) for i in ids]
        fps = min(by_id[i].fps for i in ids)
        self.pair_tol = 0.5 / fps
        try:
            tp = tracker_params(params, rig.box_m, fps)
        except ValueError as exc:
            raise ConfigError(f"services[{svc.name}].params: {exc}") from None
        import filterpy.monte_carlo  # noqa: F401 — the slow import now, after liveliness, not on frame 1

        np.random.seed(params.seed)  # filterpy's resampling offset: repeatable runs
        self.tracker = OverheadTracker(self.cams, tp, np.random.default_rng(params.seed))
        self.running = params.autostart
        self._cv = threading.Condition()  # guards the newest frames (zenoh callback threads)
        self._tlock = threading.Lock()  # guards the tracker: commands apply between pairs
        self._frames: dict[str, schemas.Frame] = {}
        self._last_pair_t = -np.inf
        self._pending_learn: Vec3 | None = params.learn_at
        self._bad_event_t: dict[str, float] = {}
        self._status = "initializing"
        self._sim_time = 0.0  # of the newest frame pair: what a message without a frame is stamped with
        pic = svc.studio.presenter.appearance_image
        if pic:
            path = resolve_path(pic)
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is None:
                raise ConfigError(f"presenter.appearance_image: cannot read an image from {path}")
            self.tracker.set_reference_picture(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
            log.info("reference appearance from the frontal picture %s", path)
        self._pub = svc.publisher(keys.TRACK3D)
        if unknown := sorted(set(params.sources) - set(ids)):
            raise ConfigError(f"services[{svc.name}].params.sources: {unknown} are not tracked cameras {ids}")
        self.sources = [make_source(params.sources.get(cam.id, {"type": "zenoh"}), cam.id, svc,
                                    f"services[{svc.name}].params.sources.{cam.id}") for cam in self.cams]
        for cam, src in zip(self.cams, self.sources):
            src.start(lambda f, key=keys.frame(cam.id): self._on_frame(f, key))
        svc.subscribe(keys.OVERHEAD_COMMAND, schemas.OverheadCommand, self._on_command)
        svc.gauges["particles"] = float(params.particles)
        self._ack_pub = None
        if params.lockstep:
            sim = next((sv.params for sv in svc.studio.services if sv.kind == "sim"), {})
            every = sim.get("overhead_every", 1)
            if every != 1 or sim.get("overhead_fps") is not None:
                rate = f"every {every} frames" if every != 1 else f"at {sim['overhead_fps']} fps"
                raise ConfigError(f"services[{svc.name}].params.lockstep needs the overhead pair on every frame; "
                                  f"the sim renders it {rate} (sim params.overhead_every / overhead_fps)")
            self._ack_pub = svc.publisher(keys.lockstep_ack(svc.name))
            svc.declare_token(keys.lockstep_consumer(svc.name))  # last: we can take frames now

    # ------------------------------------------------------------------ input
    def _bad(self, camera: str, reason: str) -> None:
        self.svc.counters["bad_frames"] += 1
        now = time.monotonic()
        if now - self._bad_event_t.get(camera, -np.inf) >= self.params.bad_event_period_s:
            self._bad_event_t[camera] = now
            self.svc.event("bad_frame", reason, camera=camera, data={"bad_frames": self.svc.counters["bad_frames"]})

    def _on_frame(self, f: schemas.Frame, key: str) -> None:
        cam = next((c for c in self.cams if c.id == f.camera), None)
        if cam is None or keys.segment(key, -2) != f.camera:
            self._bad(keys.segment(key, -2), f"frame names camera {f.camera!r} on {key}")
            return
        if (f.width, f.height) != (cam.width, cam.height) or f.pixel_format == "gray8":
            self._bad(cam.id, f"frame {f.width}x{f.height} {f.pixel_format}; calibrated for "
                              f"{cam.width}x{cam.height} colour")
            return
        with self._cv:
            self._frames[cam.id] = f
            self._cv.notify()

    @staticmethod
    def _t(f: schemas.Frame) -> float:
        # simulated frames (they name their renderer) carry sim time, from 0.0 at frame 0; real
        # cameras only the wall clock
        return f.sim_time if (f.sim_time > 0 or f.renderer) else f.wall_time

    def _take_pair(self) -> list[schemas.Frame] | None:
        """The newest complete pair (caller holds the lock), or None."""
        if len(self._frames) < len(self.cams):
            return None
        frames = [self._frames[c.id] for c in self.cams]
        ts = [self._t(f) for f in frames]
        if max(ts) - min(ts) > self.pair_tol or max(ts) <= self._last_pair_t:
            return None
        self._last_pair_t = max(ts)
        return frames

    def close(self) -> None:
        for src in self.sources:
            src.stop()

    def _on_command(self, cmd: schemas.OverheadCommand, _key: str) -> None:
        pos = None if cmd.x is None or cmd.y is None else (cmd.x, cmd.y, cmd.z or 0.0)
        with self._tlock:
            if cmd.action == "start":
                self.running = True
                if pos is not None:
                    self.tracker.reinit(pos)
            elif cmd.action == "stop":
                self.running = False
            elif cmd.action == "reinit":
                self.running = True
                self.tracker.reinit(pos)
            elif cmd.action == "learn_reference":
                if pos is None:  # re-learn where the presenter is tracked now
                    if self.tracker.reference is None or self._status != "tracking":
                        self.svc.event("command_refused", "learn_reference without x, y needs a tracked presenter "
                                                          f"(status {self._status}); give x, y (and z)")
                        return
                    pos = tuple(float(v) for v in self.tracker.pf.estimate().mean)
                self._pending_learn = pos
                self.running = True
        self.svc.event("command", f"{cmd.action} {cmd.reason}".strip(),
                       data={"x": cmd.x, "y": cmd.y, "z": cmd.z})
        if cmd.action == "stop":
            self._publish_stopped()

    # ------------------------------------------------------------------ processing
    def _publish_stopped(self) -> None:
        self._status = "stopped"
        self._pub.put(schemas.Track3D(frame_seq=-1, sim_time=self._sim_time, wall_time=time.time(), x=0.0, y=0.0, z=0.0,
                                      spread=[0.0, 0.0, 0.0], likelihood=0.0, status="stopped",
                                      particles=self.params.particles))

    def step(self, wait_s: float = 0.1) -> bool:
        """Process the newest frame pair, if any (waits up to ``wait_s``). True if one was processed."""
        with self._cv:
            pair = self._take_pair()
            if pair is None:
                self._cv.wait(wait_s)
                pair = self._take_pair()
        if pair is None:
            return False
        try:
            return self._process(pair)
        finally:
            if self._ack_pub is not None:
                self._ack_pub.put(schemas.LockstepAck(consumer=self.svc.name, seq=int(pair[0].seq)))

    def _process(self, pair: list[schemas.Frame]) -> bool:
        if not self.running:
            return False
        images = []
        for f in pair:
            img = f.image()
            images.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if f.pixel_format == "bgr8" else img)
        t = self._t(pair[0])
        t0 = time.perf_counter()
        with self._tlock:  # commands change the tracker between pairs, never during one
            learn, self._pending_learn = self._pending_learn, None
            if learn is not None:
                try:
                    self.tracker.learn_reference(images, learn)
                except ValueError as exc:
                    self.svc.event("reference", f"learning the reference failed: {exc}")
                    return False
                self.svc.event("reference", f"reference learned at {list(learn)}")
            if self.tracker.reference is None:
                return False  # waiting for a reference (picture, learn_at or learn_reference)
            r = self.tracker.step(images, t)
        ms = (time.perf_counter() - t0) * 1e3
        self.svc.gauges["step_ms"] = ms
        self.svc.gauges["likelihood"] = r.likelihood
        self.svc.gauges["p_ref"] = r.p_ref
        self.svc.counters["pairs"] += 1
        self._sim_time = pair[0].sim_time
        self._pub.put(schemas.Track3D(frame_seq=pair[0].seq, sim_time=pair[0].sim_time, wall_time=pair[0].wall_time,
                                      x=r.x, y=r.y, z=r.z, spread=list(r.spread), likelihood=r.likelihood,
                                      status=r.status, particles=r.particles, confidence=r.confidence,
                                      others=[list(o) for o in r.others]))
        if r.status != self._status:
            kind = {"lost": "loss", "ambiguous": "ambiguous",
                    "tracking": "reacquired" if self._status == "lost" else "tracking"}.get(r.status, "status")
            self.svc.event(kind, f"overhead track {self._status} -> {r.status}", sim_time=pair[0].sim_time,
                           data={"likelihood": r.likelihood, "p_ref": r.p_ref, "x": r.x, "y": r.y,
                                 "confidence": r.confidence, "others": [list(o) for o in r.others]})
            self._status = r.status
        return True


def main(cfg: ServiceConfig) -> None:
    params = validate(Params, cfg.params, f"services[{cfg.name}].params")
    with Service(cfg) as svc:
        ot = OverheadService(svc, params)
        try:
            svc.run(ot.step)
        finally:
            ot.close()


if __name__ == "__main__":
    run_main("overhead_tracker", main)
