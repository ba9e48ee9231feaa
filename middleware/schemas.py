"""Every message of the studio: one frozen typed struct each, with an explicit encoding.

Control messages are msgspec structs encoded as JSON, tagged with their type name
(``"t"``) and carrying a schema version (``"v"``). Image frames cross as a binary
header plus raw pixels (no JSON, no base64): ``b"SFRM"``, u16 version, u32 header
length, a msgpack header, then ``width*height*channels`` bytes.

Decoders raise :class:`MessageError` (or its subclass :class:`SchemaVersionError`)
on anything malformed, so every subscriber can count, log and drop a bad payload.
"""
from __future__ import annotations

import struct
from typing import ClassVar, Literal, TypeVar

import msgspec

__all__ = [
    "MessageError", "SchemaVersionError", "encode", "decode",
    "Frame", "Track2D", "Track3D", "RobotState", "RobotCommand", "ControlCommand",
    "ControllerState", "CameraPose", "CameraScene", "SceneCommand", "ActiveScene",
    "Event", "ServiceStatus", "TrackerCommand", "OverheadCommand", "CameraState",
    "TruthPresenter", "TruthCamera", "LockstepAck", "RoiOverride", "SimControl",
]


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type."""


class SchemaVersionError(MessageError):
    """A payload of a schema version this build does not speak."""


class _Msg(msgspec.Struct, frozen=True, tag_field="t", kw_only=True):
    VERSION: ClassVar[int] = 1
    v: int = 1


M = TypeVar("M", bound=_Msg)
def _enc_hook(obj: object) -> object:
    """numpy scalars and arrays go out as plain JSON numbers and lists."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot encode a {type(obj).__name__} in a message")


_encoder = msgspec.json.Encoder(enc_hook=_enc_hook)
_decoders: dict[type, msgspec.json.Decoder] = {}


def encode(msg: "_Msg | Frame") -> bytes:
    if isinstance(msg, Frame):
        return msg.encode()
    return _encoder.encode(msg)


def decode(cls: type[M], data: bytes | bytearray | memoryview) -> M:
    """Decode ``data`` as ``cls``; raise MessageError naming what is wrong."""
    if cls is Frame:
        return Frame.decode(data)  # type: ignore[return-value]
    dec = _decoders.get(cls)
    if dec is None:
        dec = _decoders[cls] = msgspec.json.Decoder(cls)
    try:
        msg = dec.decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise MessageError(f"bad {cls.__name__} payload: {exc}") from None
    except Exception as exc:  # e.g. UnicodeDecodeError, RecursionError deep inside
        raise MessageError(f"bad {cls.__name__} payload: {type(exc).__name__}: {exc}") from None
    if msg.v != cls.VERSION:
        raise SchemaVersionError(f"{cls.__name__} schema version {msg.v}, this build speaks {cls.VERSION}")
    return msg


# --------------------------------------------------------------------------- frames
PixelFormat = Literal["rgb8", "bgr8", "gray8"]
_CHANNELS = {"rgb8": 3, "bgr8": 3, "gray8": 1}
_FRAME_MAGIC = b"SFRM"
_FRAME_PREFIX = struct.Struct("<4sHI")


class _FrameHeader(msgspec.Struct, frozen=True, array_like=True):
    camera: str
    seq: int
    sim_time: float
    wall_time: float
    width: int
    height: int
    pixel_format: PixelFormat
    fx: float
    fy: float
    cx: float
    cy: float
    renderer: str


_header_enc = msgspec.msgpack.Encoder()
_header_dec = msgspec.msgpack.Decoder(_FrameHeader)


class Frame(msgspec.Struct, frozen=True, kw_only=True):
    """One camera image with its intrinsics (pinhole fx, fy, cx, cy in pixels)."""

    VERSION: ClassVar[int] = 1
    camera: str
    seq: int
    sim_time: float
    wall_time: float
    width: int
    height: int
    pixel_format: PixelFormat = "rgb8"
    fx: float
    fy: float
    cx: float
    cy: float
    renderer: str = ""
    pixels: bytes | memoryview

    @property
    def channels(self) -> int:
        return _CHANNELS[self.pixel_format]

    def image(self):
        """The pixels as a (height, width[, channels]) uint8 numpy array (no copy)."""
        import numpy as np

        arr = np.frombuffer(self.pixels, dtype=np.uint8)
        if self.channels == 1:
            return arr.reshape(self.height, self.width)
        return arr.reshape(self.height, self.width, self.channels)

    def encode(self) -> bytes:
        hdr = _header_enc.encode(_FrameHeader(
            self.camera, self.seq, self.sim_time, self.wall_time, self.width, self.height,
            self.pixel_format, self.fx, self.fy, self.cx, self.cy, self.renderer))
        return b"".join((_FRAME_PREFIX.pack(_FRAME_MAGIC, self.VERSION, len(hdr)), hdr, self.pixels))

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> "Frame":
        mv = memoryview(data)
        if len(mv) < _FRAME_PREFIX.size:
            raise MessageError(f"bad Frame payload: {len(mv)} bytes is shorter than the frame prefix")
        magic, version, hlen = _FRAME_PREFIX.unpack_from(mv)
        if magic != _FRAME_MAGIC:
            raise MessageError(f"bad Frame payload: magic {bytes(magic)!r}, expected {_FRAME_MAGIC!r}")
        if version != cls.VERSION:
            raise SchemaVersionError(f"Frame schema version {version}, this build speaks {cls.VERSION}")
        start = _FRAME_PREFIX.size
        if hlen > len(mv) - start:
            raise MessageError("bad Frame payload: header length beyond the payload")
        try:
            h = _header_dec.decode(mv[start:start + hlen])
        except (msgspec.DecodeError, msgspec.ValidationError) as exc:
            raise MessageError(f"bad Frame header: {exc}") from None
        if h.width <= 0 or h.height <= 0 or h.width > 16384 or h.height > 16384:
            raise MessageError(f"bad Frame header: size {h.width}x{h.height}")
        pixels = mv[start + hlen:]
        expected = h.width * h.height * _CHANNELS[h.pixel_format]
        if len(pixels) != expected:
            raise MessageError(
                f"bad Frame payload: {len(pixels)} pixel bytes for {h.width}x{h.height} {h.pixel_format}, expected {expected}")
        return cls(camera=h.camera, seq=h.seq, sim_time=h.sim_time, wall_time=h.wall_time,
                   width=h.width, height=h.height, pixel_format=h.pixel_format, fx=h.fx, fy=h.fy,
                   cx=h.cx, cy=h.cy, renderer=h.renderer, pixels=pixels)


# --------------------------------------------------------------------------- trackers
# too_small: the person is seen, but below the size where the 2D tracker's contour fit works;
# the pose is the tracker's best guess and is not claimed as tracked
# "ambiguous" (Track3D only): the overhead tracker has her position but someone who looks like her
# is near; a consumer that acts only on "tracking" holds, as it does for "lost"
TrackStatus = Literal["tracking", "lost", "initializing", "stopped", "too_small", "ambiguous"]


class Track2D(_Msg, frozen=True):
    """Person-tracker estimate s = (x, y, h, θ) in pixels/radians (paper Sec. III-C)."""

    camera: str
    frame_seq: int
    sim_time: float
    wall_time: float
    x: float
    y: float
    h: float
    theta: float
    covariance: list[float]  # 4x4 row-major
    likelihood: float
    status: TrackStatus
    width: int = 640
    height: int = 480
    iterations: int = 0
    vx: float = 0.0  # image-plane velocity estimate, px/s (constant-velocity model; 0 for Brownian)
    vy: float = 0.0
    identity: float | None = None  # the head's NCC with the presenter's (person_tracker/identity.py); None: not compared
    # cue integration (person_tracker/cues, fusion.py; None with method ccd): the fusion's weight per
    # cue, the weight share of the answering cues agreeing with the fused position, the cues voting there
    cue_weights: dict[str, float] | None = None
    agreement: float | None = None
    votes: int | None = None


class Track3D(_Msg, frozen=True):
    """Overhead tracker estimate (x, y, z) in the world frame, metres (paper Sec. III-D)."""

    frame_seq: int
    sim_time: float
    wall_time: float
    x: float
    y: float
    z: float
    spread: list[float]  # particle std-dev per axis, metres
    likelihood: float
    status: TrackStatus
    particles: int = 0
    # identity of the presenter, 0–1 (1: nobody who looks like her is near; 0 lost); and the floor
    # x–y of the other people in her colours the tracker follows (services/overhead_tracker/people.py)
    confidence: float = 1.0
    others: list[list[float]] = []


class TrackerCommand(_Msg, frozen=True):
    camera: str
    action: Literal["start", "stop", "redetect", "init"]
    x: float | None = None
    y: float | None = None
    h: float | None = None
    theta: float | None = None
    reason: str = ""
    # init: the sim time of the camera pose x, y, h, θ were projected with (None: the frame the
    # command is applied to). The tracker carries the pose through the camera's turn and zoom since.
    sim_time: float | None = None


class OverheadCommand(_Msg, frozen=True):
    action: Literal["start", "stop", "reinit", "learn_reference"]
    x: float | None = None
    y: float | None = None
    z: float | None = None
    reason: str = ""


class CameraState(_Msg, frozen=True):
    """Per-camera handover state for operators."""

    camera: str
    state: Literal["tracking", "lost", "searching", "reinitializing", "stopped", "initializing"]
    since_wall: float
    wall_time: float
    likelihood: float = 0.0
    p_ref: float = 0.0
    last_event: str = ""


# --------------------------------------------------------------------------- robots
Pose7 = list[float]  # x, y, z (m), qx, qy, qz, qw


class RobotState(_Msg, frozen=True):
    robot: str
    seq: int
    sim_time: float
    wall_time: float
    q: list[float]
    qd: list[float]
    flange_pose: Pose7
    camera_pose: Pose7
    zoom_hfov_deg: float
    focus_m: float
    faults: int = 0


class RobotCommand(_Msg, frozen=True):
    """Joint setpoint into the low-level interface (like the CS-8's), up to 250 Hz."""

    robot: str
    seq: int
    wall_time: float
    sim_time: float = 0.0
    mode: Literal["position", "velocity", "hold"] = "position"
    q: list[float] | None = None
    qd: list[float] | None = None
    zoom_hfov_deg: float | None = None
    focus_m: float | None = None
    source_frame_seq: int = -1
    source_frame_wall: float = 0.0
    # Lockstep: the controller's 4 ms cycles for the next frame interval, applied one per tick.
    q_seq: list[list[float]] | None = None
    dt: float = 0.004


class ControlCommand(_Msg, frozen=True):
    """Operator command to a robot controller."""

    robot: str
    action: Literal["estop", "reset", "mode", "jog", "look_at", "resume"]
    mode: Literal["auto", "manual"] | None = None
    jog: dict[str, float] | None = None  # axis -> fraction of max speed, −1..1: x, y, pan, tilt, zoom, focus
    target: list[float] | None = None  # world point for look_at
    reason: str = ""
    wall_time: float = 0.0
    # a look_at decided on a frame (the handover's): that frame's sim time and publication stamp, so
    # a latency-true lockstep controller applies it at the sim time it would arrive (docs/lockstep.md)
    source_sim_time: float | None = None
    source_frame_wall: float = 0.0


class ControllerState(_Msg, frozen=True):
    robot: str
    camera: str
    wall_time: float
    sim_time: float
    mode: Literal["auto", "manual"]
    estop: bool
    # ok: a fresh tracking 2D track; overhead: the track is lost and the framing follows the overhead
    # estimate (ControllerParams.follow_overhead_s); holding: neither, automatic framing stopped
    watchdog: Literal["ok", "overhead", "holding"]
    phase: str  # idle | framing | pan_tilt | restore_angle | overhead | look_at | recovery | recall | jog | estop | holding
    scene_id: str
    settle: Literal["switching", "settled", "failed", "idle"]
    framing_error: float = 0.0
    height_error: float = 0.0
    # ok, or the zoom end the scene's target height lies beyond (the lens rests there)
    zoom_limit: Literal["ok", "wide_limit", "tele_limit"] = "ok"


class CameraPose(_Msg, frozen=True):
    """Camera pose from forward kinematics, SI units (FreeD carries the same)."""

    robot: str
    camera_id: int
    wall_time: float
    sim_time: float
    pan_deg: float
    tilt_deg: float
    roll_deg: float
    x_m: float
    y_m: float
    z_m: float
    zoom_hfov_deg: float
    focus_m: float


# --------------------------------------------------------------------------- run-down
class CameraScene(msgspec.Struct, frozen=True, kw_only=True):
    """Per-camera part of a scene (paper Sec. III-F): ROI, zoom, focus, mode, balance speeds."""

    roi: list[float]  # x0, y0, x1, y1 in normalized image coordinates (0..1)
    target_height: float  # presenter height h as a fraction of the image height
    focus_mode: Literal["auto", "fixed"] = "auto"
    focus_m: float | None = None
    control_mode: Literal["normal", "hold_angle"] = "normal"
    viewing_angle_deg: float | None = None
    balance: dict[str, float] = msgspec.field(
        default_factory=lambda: {"x": 50.0, "y": 50.0, "pan": 50.0, "tilt": 50.0})
    shot: str | None = None  # a stored shot to recall instead of framing the presenter


class ActiveScene(_Msg, frozen=True):
    rundown_id: str
    scene_id: str
    scene_name: str
    index: int
    take_id: int
    taken_wall: float
    transition_s: float
    cameras: dict[str, CameraScene]


class SceneCommand(_Msg, frozen=True):
    action: Literal["next", "previous", "scene"]
    rundown_id: str | None = None
    scene_id: str | None = None
    requested_by: str = ""


class RoiOverride(_Msg, frozen=True):
    camera: str
    roi: list[float] | None  # None clears the override
    take_id: int = -1


# --------------------------------------------------------------------------- service plumbing
class Event(_Msg, frozen=True):
    source: str
    kind: str  # loss, handover, reinit, fault, restart, take, settle, estop, watchdog, bad_frame …
    reason: str
    wall_time: float
    sim_time: float | None = None
    camera: str | None = None
    robot: str | None = None
    latency_ms: float | None = None
    data: dict[str, float | int | str | bool | None] = {}


class ServiceStatus(_Msg, frozen=True):
    service: str
    kind: str
    pid: int
    host: str
    started_wall: float
    wall_time: float
    state: str = "running"  # starting (building, not serving yet) | running (ready) | stopping
    counters: dict[str, int] = {}
    gauges: dict[str, float] = {}


# --------------------------------------------------------------------------- simulator
class TruthPresenter(_Msg, frozen=True):
    seq: int
    sim_time: float
    x: float
    y: float
    z: float  # floor height under the presenter (0 standing on the floor)
    yaw: float
    neck: list[float]  # world neck point, metres
    head_top: list[float]
    height_m: float
    sitting: bool = False


class TruthCamera(_Msg, frozen=True):
    camera: str
    frame_seq: int
    sim_time: float
    x: float
    y: float
    h: float
    theta: float
    visible_fraction: float
    distance_m: float
    facing: bool = False  # presenter faces this camera (within 30°)


class LockstepAck(_Msg, frozen=True):
    consumer: str
    seq: int
    # robot -> seq of the last RobotCommand this consumer sent for the frame: the clock applies the
    # frame's commands only once they have all arrived (commands and acks travel on different keys)
    robot_seq: dict[str, int] = {}


class SimControl(_Msg, frozen=True):
    action: Literal["pause", "resume", "set_light", "set_presenter_visible"]
    value: float | None = None


# --------------------------------------------------------------------------- run-down service
from typing import Any as _Any  # noqa: E402  (additive block: the run-down service's request/reply)


class CameraSettle(msgspec.Struct, frozen=True, kw_only=True):
    """One camera's progress towards the scene on air: switching -> settled | failed (timeout)."""

    robot: str = ""
    state: Literal["switching", "settled", "failed"]
    acked: bool = False  # the controller reported this scene (switching) at least once
    settle_s: float | None = None
    reason: str = ""


class RundownState(_Msg, frozen=True):
    """The run-down service's state, published on keys.RUNDOWN_STATE on every change and at 1 Hz."""

    service: str
    wall_time: float
    rundown_id: str | None = None  # the loaded run-down
    on_air: ActiveScene | None = None
    next_scene_id: str | None = None
    previous_scene_id: str | None = None
    auto_advance_wall: float | None = None  # when the timed scene on air advances
    cameras: dict[str, CameraSettle] = {}
    estop: list[str] = []  # robots whose controller reports a latched e-stop


class RundownSummary(msgspec.Struct, frozen=True, kw_only=True):
    id: str
    name: str
    scenes: int
    revision: int
    updated_wall: float


class FieldError(msgspec.Struct, frozen=True, kw_only=True):
    path: str  # key path, e.g. scenes[1].cameras.cam2.roi
    message: str


class RundownRequest(_Msg, frozen=True):
    """A request to the run-down service's queryable on keys.RUNDOWN_COMMAND."""

    action: Literal["take", "load", "list", "get", "put", "delete", "state"]
    take: Literal["next", "previous", "scene"] | None = None
    rundown_id: str | None = None
    scene_id: str | None = None
    rundown: dict[str, _Any] | None = None  # put: a run-down as a JSON object
    text: str | None = None  # put: a run-down as YAML or JSON text (import)
    format: Literal["json", "yaml"] = "json"
    create_only: bool = False  # put: refuse an existing id (conflict)
    requested_by: str = ""


class RundownReply(_Msg, frozen=True):
    ok: bool
    code: Literal["ok", "created", "invalid", "not_found", "conflict"]
    reason: str = ""
    errors: list[FieldError] = []
    rundown: dict[str, _Any] | None = None
    rundowns: list[RundownSummary] = []
    active: ActiveScene | None = None
    state: RundownState | None = None
    take_id: int | None = None


__all__ += ["CameraSettle", "RundownState", "RundownSummary", "FieldError", "RundownRequest", "RundownReply"]
