"""Person-tracker service: one process per robot camera (paper Sec. III-A, III-C).

Wraps the pure :class:`~services.person_tracker.tracker.PersonTracker` with Zenoh I/O:

* frames come from a registered frame source (``params.source.type``: ``zenoh`` — the simulated
  or any published camera stream — or ``opencv`` — a file, device or RTSP URL), see sources.py;
* every accepted frame yields one ``Track2D`` on ``keys.track2d(camera)`` carrying that frame's
  ``seq``, ``sim_time`` and ``wall_time``, the estimate s̄, its covariance and P(z | s̄);
* ``TrackerCommand`` on ``keys.tracker_command(camera)``: ``start``, ``stop``, ``redetect``
  (frontal-face re-detection on the next frames, Sec. III-B) and ``init`` (x, y, h[, θ]);
* a frame of the wrong size or pixel format is dropped with an ``Event`` (kind ``bad_frame``)
  naming what is wrong — the service keeps running;
* in lockstep it declares the liveliness token ``keys.lockstep_consumer(name)`` and publishes a
  ``LockstepAck`` on ``keys.lockstep_ack(name)`` for every frame it received, after its track;
* known camera motion: every frame's intrinsics (its zoom) and — with ``ego_motion`` (opt-in) — the
  camera_optical rotation of the robot's ``RobotState`` (``keys.robot_state(robot)``, the state
  nearest the frame's sim_time within ``state_max_age_s``) go into the tracker's prediction
  (kalman.camera_homography), so a fast pan or zoom does not throw the contour off the presenter.
  Without a fresh state for a frame the camera's rotation is taken as unchanged until one comes.
  An ``init`` stamped with a ``sim_time`` (the handover's: the camera pose it was projected with)
  is carried through the camera's turn and zoom from then to the frame it is applied to: a camera
  still turning at 15°/s moves 0.4·h or more in the time the command takes to come.
* the head-identity gate (``lookalike_gate``): a head that suddenly stops matching hers is a swap
  (status lost, identity.py) only while someone who looks like her may be near her — the overhead
  tracker's ``Track3D`` (``keys.TRACK3D``) listed one of its ``others`` within ``lookalike_radius_m``
  of her, or was ``ambiguous``, in the ``lookalike_memory_s`` before the frame. With no overhead
  estimate that knows (tracking or ambiguous) in that time a swap stays possible, as without the gate.
  The gauge ``identity_falls_waived`` counts the sudden falls not taken for a swap.
* the disparity cue (a ``method`` other than ``ccd`` whose ``cues.use`` has ``disparity``): the
  overhead tracker's newest ``Track3D`` (``keys.TRACK3D``) from before the frame's sim_time, seen
  with this robot's reported camera pose (the state nearest the frame, as above) and the frame's
  zoom, projected with the studio's configured presenter height (``presenter.height_m``). Only
  estimates older than the frame are used, so that in lockstep the cue reads the previous
  frames' estimate whatever the order the bus delivers them in; none fresh: the cue abstains.

Frames are processed on one worker thread from a one-slot mailbox (keep-latest: when tracking
falls behind a real-time stream, the older frame is dropped and counted, never queued).

Params (``services[NAME].params``): see :class:`Params`.
"""
from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import replace
from typing import Annotated, Any, Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from middleware import keys
from middleware.config import ConfigError, validate
from middleware.schemas import Frame, LockstepAck, RobotState, Track2D, Track3D, TrackerCommand
from middleware.service import Service, ServiceConfig, run_main
from services.common.lookalike import LookalikeWindow

from .ccd import ccd_fit, ccd_likelihood
from .detect import PersonDetector
from .identity import IdentityParams
from .kalman import CameraView, PoseFilterSettings, camera_then, quat_matrix
from .omega import OmegaProportions
from .sources import FrameSource, make_source
from .supervisor import Supervisor, SupervisorSettings
from .cues.config import METHOD_NAMES, CueParams
from .cues.disparity import OverheadView
from .cues.methods import make_tracker
from .tracker import PersonTracker, TrackerSettings

__all__ = ["Params", "TrackerApp", "main"]

KIND = "person_tracker"
log = logging.getLogger(__name__)


class Params(BaseModel):
    """``services[NAME].params`` of a person tracker."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    camera: str = Field(min_length=1)
    source: dict[str, Any] = {"type": "zenoh"}          # {type: zenoh|opencv, …that source's params}
    motion_model: Literal["brownian", "constant_velocity", "scale_rate"] = "brownian"
    width: int | None = Field(None, gt=0)                # expected frame size; default: the camera's
    height: int | None = Field(None, gt=0)
    pixel_formats: list[Literal["rgb8", "bgr8", "gray8"]] = ["rgb8", "bgr8"]
    lockstep: bool | None = None                         # default: studio.sim.lockstep
    consumer: str | None = None                          # lockstep consumer name; default: the service name
    autostart: bool = True
    init_pose: list[float] | None = None                 # x, y, h[, θ] at start
    auto_redetect: bool = True                           # re-detection while initializing or lost (supervisor.py)
    redetect_every: int = Field(5, ge=1)                 # … on every N-th frame
    detector: Literal["faces", "hog", "both"] = "faces"  # … with Viola–Jones faces, HOG people, or both (detect.py)
    identity_min: float = Field(0.55, ge=0.0, le=1.0)    # … a re-detection's head colours must match this well
    min_h_px: float = Field(24.0, gt=0.0)                # omega height below which the status is too_small
    redetect_frames: int = Field(50, ge=1)               # a redetect command tries over this many frames
    lost_likelihood: float = Field(0.0, ge=0.0, lt=1.0)  # > 0: tracker itself declares loss below it
    method: Literal[METHOD_NAMES] = "ccd"                # ccd | voting | fuzzy | ccd+voting (docs/cues.md)
    cues: CueParams = CueParams()                        # the cue integration's settings (docs/cues.md)
    init_turns: list[Annotated[float, Field(ge=0.0, le=1.0)]] = Field([0.0, 0.4, 0.8], min_length=1)  # first fit after an init from each u (tracker.py)
    init_scales: list[Annotated[float, Field(ge=0.2, le=5.0)]] = Field([0.8, 1.0, 1.25], min_length=1)  # … and from each multiple of the init's h
    init_refits: int = Field(2, ge=0)                    # … the best first fit fitted again this often before learning
    init_shifts: list[Annotated[float, Field(ge=-2.0, le=1.0)]] = Field([-1.8, -1.4, -1.0, -0.4, 0.0, 0.4], min_length=1)  # … and from the neck moved by these ·h along the body
    backend: Literal["auto", "numpy", "numba"] = "auto"
    threads: int = Field(1, ge=1)                        # OpenCV threads (face detection)
    use_intrinsics: bool = True                          # the frames' fx, fy, cx, cy: a zoom is a known input
    ego_motion: bool = False                             # the robot's reported camera rotation, too (opt-in)
    identity: bool = True                                # the head-identity test (identity.py): lost on a swap
    lookalike_gate: bool = True                          # … a swap only while the overhead sees someone in her colours near her
    lookalike_radius_m: float = Field(2.0, gt=0.0)       # … within this of her overhead estimate
    lookalike_memory_s: float = Field(2.0, gt=0.0)       # … in the overhead estimates of this long before the frame
    robot: str | None = None                             # whose RobotState; default: the robot carrying the camera
    state_max_age_s: float = Field(0.01, gt=0.0)         # a state this far from the frame's sim_time is not used


class TrackerApp:
    """The service's state: tracker, source, command queue and worker thread."""

    def __init__(self, svc: Service, params: Params) -> None:
        self.svc = svc
        self.p = params
        self.camera = params.camera
        studio = svc.studio
        width, height = params.width, params.height
        try:
            cam = studio.robot_for_camera(params.camera).camera
            width = width or cam.width
            height = height or cam.height
        except KeyError:
            if width is None or height is None:
                raise ConfigError(f"invalid config services[{svc.name}].params.camera: no robot carries "
                                  f"camera {params.camera!r}; give width and height explicitly") from None
        self.expected = (int(width), int(height))
        self.robot = params.robot
        # the disparity cue reads the overhead estimate through this robot's camera pose
        self.uses_overhead = params.method != "ccd" and "disparity" in params.cues.use
        if self.robot is None and (params.ego_motion or self.uses_overhead):
            try:
                self.robot = studio.robot_for_camera(params.camera).id
            except KeyError:  # a camera on no robot (a file, a fixed camera): no ego-motion input
                self.robot = None
        # (sim_time, camera_pose, zoom_hfov_deg)
        self._states: deque[tuple[float, list[float], float]] = deque(maxlen=256)
        self._states_lock = threading.Lock()
        self._track3d: deque[Track3D] = deque(maxlen=16)  # the overhead's newest estimates (disparity)
        # the head-identity gate: is someone who looks like her near her (the overhead's people)
        self.lookalike_gate = params.identity and params.lookalike_gate
        self.lookalikes = LookalikeWindow(params.lookalike_radius_m, params.lookalike_memory_s)
        self.lockstep = studio.sim.lockstep if params.lockstep is None else params.lockstep
        self.consumer = params.consumer or svc.name
        cv2.setNumThreads(params.threads)
        pres = studio.presenter
        settings = TrackerSettings(filter=PoseFilterSettings(motion_model=params.motion_model),
                                   backend=params.backend, lost_likelihood=params.lost_likelihood,
                                   init_turns=tuple(params.init_turns),
                                   init_scales=tuple(params.init_scales), init_refits=params.init_refits,
                                   init_shifts=tuple(params.init_shifts),
                                   identity=IdentityParams() if params.identity else None)
        self._settings, self._omega = settings, OmegaProportions.from_presenter(pres.build)
        sup = SupervisorSettings(tracker=settings, min_h_px=params.min_h_px, redetect_every=params.redetect_every,
                                 identity_min=params.identity_min,
                                 detector=params.detector if params.auto_redetect else "none")
        self.supervisor = Supervisor(sup, self._omega)
        self.tracker = self.supervisor.tracker
        if params.method != "ccd":
            try:
                cue_settings, fused = params.cues.settings()
                if self.uses_overhead:  # the presenter's height as the studio is told it
                    told = {"height_m": pres.height_m, **cue_settings.cue_params.get("disparity", {})}
                    cue_settings = replace(cue_settings, cue_params={**cue_settings.cue_params, "disparity": told})
                trk = make_tracker(params.method, settings, self.supervisor.proportions, cue_settings, fused=fused)
            except ValueError as exc:
                raise ConfigError(f"invalid config services[{svc.name}].params.cues: {exc}") from None
            if isinstance(trk, type(self.tracker)):  # a contour tracker (ccd+voting): the supervisor drives it
                self.supervisor.tracker = trk
            self.tracker = trk
        if not params.autostart:
            self.tracker.stop()
        self._init_pose = params.init_pose
        if params.init_pose is not None and not 3 <= len(params.init_pose) <= 4:
            raise ConfigError(f"invalid config services[{svc.name}].params.init_pose: need x, y, h[, θ], "
                              f"got {params.init_pose}")
        self.source: FrameSource = make_source(dict(params.source), params.camera, svc,
                                               f"services[{svc.name}].params.source")
        self._mail: Frame | None = None
        self._mail_lock = threading.Condition()
        self._commands: deque[TrackerCommand] = deque()
        self._redetect_left = 0
        self._frames_seen = 0
        self._bad_last: dict[str, float] = {}
        self._worker: threading.Thread | None = None
        self._closed = threading.Event()  # close() ends the worker even while the service runs on
        self._track_pub = svc.publisher(keys.track2d(self.camera))
        self._ack_pub = svc.publisher(keys.lockstep_ack(self.consumer)) if self.lockstep else None
        self._token = None
        self._proc_ms: deque[float] = deque(maxlen=100)

    # ------------------------------------------------------------------ lifecycle
    def warm_up(self) -> float:
        """Fit a throw-away tracker once on a synthetic frame, so the contour fit's compiled
        kernels are built (first run of a checkout) or loaded from their cache now, before the
        service takes frames — not at its first real fit, where a lockstep clock would stall on
        it and a live camera would go untracked. Returns the seconds it took."""
        t0 = time.perf_counter()
        w, h = self.expected
        drawn = np.full((h, w, 3), 90, np.uint8)
        cv2.ellipse(drawn, (w // 2, h // 2), (w // 10, h // 6), 0, 0, 360, (200, 170, 150), -1)
        # the kind of array the frames come as: a read-only view of the message's bytes (Zenoh), or
        # a writable image (a file or device); the compiled kernels are typed by it
        if self.p.source.get("type", "zenoh") == "zenoh":
            img = np.frombuffer(drawn.tobytes(), np.uint8).reshape(h, w, 3)
        else:
            img = drawn
        trk = PersonTracker(self._settings, self._omega)
        pose = np.array([w / 2, h / 2, h / 4, 0.0])
        trk.init(pose, 0.0)
        for k in (1, 2):
            trk.step(img, k / 25.0)
        # the fit and the likelihood themselves, whatever the steps above decided to run
        res = ccd_fit(trk.model, img, pose, np.diag([25.0, 25.0, 25.0, 0.01]), None, turn=0.4, turn_sigma=0.1)
        ccd_fit(trk.model, img, pose, np.diag([25.0, 25.0, 25.0, 0.01]), None, turn=0.0)
        ccd_likelihood(trk.model, img, res.pose, None, res.turn, interior=False)
        ccd_likelihood(trk.model, img, res.pose, trk.model.appearance(img, res.pose, res.turn), res.turn)
        dt = time.perf_counter() - t0
        self.svc.gauges["warm_up_s"] = round(dt, 3)
        log.info("%s: tracker warmed up in %.1f s", self.svc.name, dt)
        return dt

    def start(self) -> None:
        self.warm_up()
        self.svc.subscribe(keys.tracker_command(self.camera), TrackerCommand, self._on_command)
        if (self.p.ego_motion or self.uses_overhead) and self.robot is not None:
            self.svc.subscribe(keys.robot_state(self.robot), RobotState, self._on_state)
        if self.uses_overhead or self.lookalike_gate:
            self.svc.subscribe(keys.TRACK3D, Track3D, self._on_track3d)
        self._worker = threading.Thread(target=self._work, name=f"tracker-{self.camera}", daemon=True)
        self._worker.start()
        self.source.start(self._on_frame)
        if self.lockstep:  # last: the lockstep clock waits for us once we can take frames
            self._token = self.svc.declare_token(keys.lockstep_consumer(self.consumer))

    def close(self) -> None:
        self.source.stop()
        self._closed.set()
        with self._mail_lock:
            self._mail_lock.notify_all()
        if self._worker is not None:
            self._worker.join(timeout=5.0)
        self._token = None  # undeclared by Service.close() with the other declarations

    # ------------------------------------------------------------------ inputs (any thread)
    def _on_frame(self, frame: Frame) -> None:
        with self._mail_lock:
            if self._mail is not None:
                self.svc.counters["frames_dropped"] += 1
                if self.lockstep:  # the clock still waits for this frame's acknowledgement
                    self._ack(self._mail.seq)
            self._mail = frame
            self._mail_lock.notify()

    def _on_state(self, st: RobotState, _key: str) -> None:
        if st.robot != self.robot or len(st.camera_pose) != 7 or not np.all(np.isfinite(st.camera_pose)):
            self.svc.counters["robot_states_bad"] += 1
            return
        with self._states_lock:
            self._states.append((float(st.sim_time), list(st.camera_pose), float(st.zoom_hfov_deg)))

    def _on_track3d(self, tr: Track3D, _key: str) -> None:
        if not (np.all(np.isfinite([tr.x, tr.y, tr.z, tr.sim_time])) and len(tr.spread) >= 2
                and np.all(np.isfinite(tr.spread))):
            self.svc.counters["track3d_bad"] += 1
            return
        with self._states_lock:
            self._track3d.append(tr)
        self.lookalikes.observe(tr.sim_time, tr.status, tr.x, tr.y, tr.others)

    def _state_near(self, sim_time: float) -> tuple[list[float], float] | None:
        """(camera pose (x, y, z, qx, qy, qz, qw), zoom hfov °) of the state nearest ``sim_time``
        (None: none fresh)."""
        with self._states_lock:
            if not self._states:
                return None
            t, pose, hfov = min(self._states, key=lambda s: abs(s[0] - sim_time))
        return (pose, hfov) if abs(t - sim_time) <= self.p.state_max_age_s else None

    def _pose_near(self, sim_time: float) -> list[float] | None:
        """The camera pose (x, y, z, qx, qy, qz, qw) of the state nearest ``sim_time`` (None: none fresh)."""
        near = self._state_near(sim_time)
        return None if near is None else near[0]

    def camera_rotation(self, sim_time: float) -> np.ndarray | None:
        """World-from-camera_optical rotation of the state nearest ``sim_time`` (None: none fresh)."""
        pose = self._pose_near(sim_time)
        if pose is None:
            return None
        try:
            return quat_matrix(pose[3:])
        except ValueError:
            self.svc.counters["robot_states_bad"] += 1
            return None

    def overhead_context(self, frame: Frame) -> dict | None:
        """The disparity cue's input for ``frame`` (module docstring); None when it has none."""
        t = float(frame.sim_time)
        with self._states_lock:
            older = [tr for tr in self._track3d if tr.sim_time < t - 1e-6]
        pose = self._pose_near(t)
        if not older or pose is None:
            return None
        tr = max(older, key=lambda m: m.sim_time)
        try:
            T = OverheadView.camera_matrix(pose)
        except ValueError:
            self.svc.counters["robot_states_bad"] += 1
            return None
        hfov = float(np.degrees(2.0 * np.arctan(0.5 * frame.width / frame.fx)))
        return {"overhead": OverheadView(position=(tr.x, tr.y, tr.z), spread_m=float(np.hypot(*tr.spread[:2])),
                                         age_s=t - tr.sim_time, status=tr.status, world_T_optical=T,
                                         hfov_deg=hfov)}

    def view(self, frame: Frame) -> CameraView | None:
        """What is known of the camera of ``frame``: its intrinsics and, if reported, its rotation."""
        if not self.p.use_intrinsics:
            return None
        rot = None
        if self.p.ego_motion and self.robot:
            rot = self.camera_rotation(float(frame.sim_time))
            if rot is None:  # no state near this frame: the rotation counts as unchanged
                self.svc.counters["robot_states_missing"] += 1
        return CameraView(float(frame.fx), float(frame.fy), float(frame.cx), float(frame.cy), rot)

    def view_then(self, view: CameraView | None, then_time: float, now_time: float) -> CameraView | None:
        """The camera as it was at ``then_time`` (an init's projection time), for the frame of
        ``now_time`` seen through ``view``: the reported rotation then, and the intrinsics scaled by
        the zoom's change since (both from the robot's states; ``view`` itself where not known)."""
        if view is None or not self.p.ego_motion or not self.robot:
            return view
        then = self._state_near(then_time)
        if then is None:
            return view
        try:
            rot = quat_matrix(then[0][3:])
        except ValueError:
            self.svc.counters["robot_states_bad"] += 1
            return view
        now = self._state_near(now_time)
        return camera_then(view, rot, then[1], None if now is None else now[1])

    def _on_command(self, cmd: TrackerCommand, _key: str) -> None:
        if cmd.camera != self.camera:
            self.svc.counters["commands_wrong_camera"] += 1
            return
        self._commands.append(cmd)

    # ------------------------------------------------------------------ worker
    def _work(self) -> None:
        stop = self.svc.stop
        while not stop.is_set() and not self._closed.is_set():
            with self._mail_lock:
                if self._mail is None:
                    self._mail_lock.wait(timeout=0.1)
                frame, self._mail = self._mail, None
            if frame is None:
                if self.source.finished:
                    err = getattr(self.source, "error", None)
                    self.svc.event("source_end", err or "the frame source delivered its last frame",
                                   camera=self.camera)
                    stop.set()
                continue
            try:
                self.process(frame)
            except Exception as exc:  # keep serving: one bad frame must not end the tracker
                self.svc.counters["frame_errors"] += 1
                self._rate_limited_event("fault", type(exc).__name__,
                                         f"frame {frame.seq}: {type(exc).__name__}: {exc}")
            finally:
                if self.lockstep:
                    self._ack(frame.seq)

    def _ack(self, seq: int) -> None:
        self._ack_pub.put(LockstepAck(consumer=self.consumer, seq=int(seq)))

    def _rate_limited_event(self, kind: str, what: str, reason: str, **fields: Any) -> None:
        """An Event per kind and cause at most once a second (a stream of bad frames is one story)."""
        now = time.monotonic()
        key = f"{kind}:{what}"
        if now - self._bad_last.get(key, -1e9) >= 1.0:
            self._bad_last[key] = now
            self.svc.event(kind, reason, camera=self.camera, **fields)

    def _check(self, frame: Frame) -> str | None:
        w, h = self.expected
        if frame.pixel_format not in self.p.pixel_formats:
            return (f"pixel format {frame.pixel_format!r} not accepted "
                    f"(services[{self.svc.name}].params.pixel_formats = {list(self.p.pixel_formats)})")
        if (frame.width, frame.height) != (w, h):
            return f"frame size {frame.width}x{frame.height}, expected {w}x{h}"
        if self.p.use_intrinsics and not (frame.fx > 0 and frame.fy > 0 and np.isfinite(frame.cx)
                                          and np.isfinite(frame.cy)):
            return f"intrinsics fx={frame.fx} fy={frame.fy} cx={frame.cx} cy={frame.cy} are not a pinhole camera"
        return None

    def _colour(self, frame: Frame) -> np.ndarray:
        img = frame.image()
        if frame.pixel_format == "gray8":
            return cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        return img if img.flags.c_contiguous else np.ascontiguousarray(img)

    def _apply_commands(self, image: np.ndarray, t: float, view: CameraView | None = None) -> None:
        while self._commands:
            cmd = self._commands.popleft()
            self.svc.counters["commands"] += 1
            if cmd.action == "start":
                self.tracker.start()
                self.svc.event("command", cmd.reason or "tracking started", camera=self.camera)
            elif cmd.action == "stop":
                self.tracker.stop()
                self.svc.event("command", cmd.reason or "tracking stopped", camera=self.camera)
            elif cmd.action == "redetect":
                self._redetect_left = self.p.redetect_frames
            elif cmd.action == "init":
                if cmd.x is None or cmd.y is None or cmd.h is None or not cmd.h > 0:
                    self.svc.counters["commands_bad"] += 1
                    self.svc.event("bad_command", f"init needs x, y and h > 0, got x={cmd.x} y={cmd.y} h={cmd.h}",
                                   camera=self.camera)
                    continue
                # the handover's init is the overhead estimate projected into this camera as it was
                # at cmd.sim_time: the first step carries it through the camera's turn and zoom since
                seen = view if cmd.sim_time is None else self.view_then(view, float(cmd.sim_time), t)
                self.tracker.init(np.array([cmd.x, cmd.y, cmd.h, cmd.theta or 0.0]), t, view=seen, search=True)
                self._redetect_left = 0
                self.svc.event("reinit", cmd.reason or "init command", camera=self.camera,
                               data={"x": cmd.x, "y": cmd.y, "h": cmd.h})

    def _detect(self, image: np.ndarray, frame: Frame, t: float, why: str) -> bool:
        """A ``redetect`` command: the detection nearest the current pose re-initializes."""
        sup = self.supervisor
        if sup.detector is None:  # auto re-detection is off: a detector for commands only
            sup.detector = PersonDetector(faces=self.p.detector != "hog", people=self.p.detector != "faces")
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if frame.pixel_format == "bgr8" else cv2.COLOR_RGB2GRAY)
        dets = sup.detector.detect(gray)
        self.svc.counters["face_detections"] += 1
        if not dets:
            return False
        poses = [sup.detection_pose(d) for d in dets]
        hint = self.tracker.pose
        if hint is not None:
            poses.sort(key=lambda p: (p[0] - hint[0]) ** 2 + (p[1] - hint[1]) ** 2)
        what = "face" if dets[0].kind == "face" else "people"
        sup.init_pose(image, poses[0], t, f"{what} re-detection ({why}, {len(dets)} found)")
        if not self.tracker.running:
            self.tracker.start()
        return True

    def process(self, frame: Frame) -> Track2D | None:
        """Track one frame and publish its Track2D (None when the frame was rejected)."""
        self.svc.counters["frames"] += 1
        bad = self._check(frame)
        if bad is not None:
            self.svc.counters["bad_frames"] += 1
            self._rate_limited_event("bad_frame", bad, f"frame {frame.seq} dropped: {bad}",
                                     data={"seq": frame.seq, "width": frame.width, "height": frame.height,
                                           "pixel_format": frame.pixel_format})
            return None
        t0 = time.perf_counter()
        image = self._colour(frame)
        t = float(frame.sim_time)
        view = self.view(frame)
        if self._init_pose is not None:
            ip = list(self._init_pose) + [0.0] * (4 - len(self._init_pose))
            self.tracker.init(np.array(ip, float), t, view=view)
            self._init_pose = None
        self._apply_commands(image, t, view)
        self._frames_seen += 1
        if self._redetect_left > 0:
            # a re-detect command detects on its first frame and then on every redetect_every-th, as
            # the supervisor's own re-detection does: the cascades over a whole frame cost several
            # frame periods of CPU, and a tracker detecting on every frame holds the studio up
            tried = self.p.redetect_frames - self._redetect_left
            self._redetect_left -= 1
            if tried % self.p.redetect_every == 0 and self._detect(image, frame, t, "command"):
                self._redetect_left = 0
            elif self._redetect_left == 0:
                self.svc.event("redetect_failed", f"no frontal face in {self.p.redetect_frames} frames",
                               camera=self.camera)
        context = self.overhead_context(frame) if self.uses_overhead else None
        if self.lookalike_gate:
            self.supervisor.tracker.lookalike_near = self.lookalikes.near(t)
        # the supervisor re-detects by itself while initializing or lost (auto_redetect)
        if self.supervisor.tracker is self.tracker:
            out = self.supervisor.step(image, t, view, context)
            for kind, reason, data in out.events:
                self.svc.event(kind, reason, camera=self.camera, data=data)
            est, status = out.estimate, out.status
        else:  # voting / fuzzy: the fused cues alone (face re-detection as above)
            est = self.tracker.step(image, t, view, context)
            status = est.status
        vel = est.velocity
        track = Track2D(camera=self.camera, frame_seq=frame.seq, sim_time=frame.sim_time,
                        wall_time=frame.wall_time, x=float(est.pose[0]), y=float(est.pose[1]),
                        h=float(est.pose[2]), theta=float(est.pose[3]),
                        covariance=[float(v) for v in est.covariance.ravel()],
                        likelihood=float(est.likelihood), status=status, width=frame.width,
                        height=frame.height, iterations=est.iterations, vx=float(vel[0]), vy=float(vel[1]),
                        identity=est.identity, cue_weights=getattr(est, "cue_weights", None),
                        agreement=getattr(est, "agreement", None), votes=getattr(est, "votes", None))
        self._track_pub.put(track)
        self.svc.counters["tracks"] += 1
        self._proc_ms.append((time.perf_counter() - t0) * 1e3)
        self.svc.gauges["likelihood"] = float(est.likelihood)
        if self.supervisor.tracker.identity is not None:
            self.svc.gauges["identity_falls_waived"] = self.supervisor.tracker.identity.waived
        self.svc.gauges["process_ms_median"] = float(np.median(self._proc_ms))
        return track


def main(cfg: ServiceConfig) -> None:
    params = validate(Params, cfg.params, f"services[{cfg.name}].params")
    with Service(cfg) as svc:
        app = TrackerApp(svc, params)
        app.start()
        try:
            svc.run()
        finally:
            app.close()


if __name__ == "__main__":
    run_main(KIND, main)
