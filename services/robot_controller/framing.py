"""The ROI framing law: 2D track + active scene → X, Y, pan, tilt, zoom and focus commands.

Paper Sec. III-F (Fig. 7): "generate the relative motion parameters ... using 2D pose information
from the local tracker and convert it to 3D motion commands in the manipulator space", with the
region of interest (ROI) and the balance speeds ("an absolute percentage ranging from
[−100 %; 0 %; 100 %] of the maximum values ... The effective speed is then proportional to the
calculated distance"), in normal mode (X/Y linear and pan/tilt together) or hold-angle mode (phase 1
pan/tilt only; phase 2 linear X/Y to hold a predefined camera viewing angle). The paper gives no
equations; what follows is ours and is written by hand because no library does it.

Latency compensation in the world, not in the image: each track's reference point is
turned into a world bearing (azimuth about +z, elevation) with the camera pose *at the track's frame
time* (the controller keeps the pose of every 4 ms cycle), and an alpha-beta filter
(:class:`BearingEstimator`) gives the presenter's own angular rate ω. The reference point p at
``now`` is that bearing extrapolated by ω·(now − stamp) (at most ``max_extrapolation_s``) and
projected through the camera as it is *now*, so the camera's own motion since the frame is
compensated exactly. Departure from the brief: the Kalman image velocity (Track2D vx, vy) is not
used — it contains the camera's own rotation (fed forward, that fed back on the camera's motion:
the safety review measured up to 143 °/s commanded) and the person tracker's Brownian model
publishes 0. Per image axis:

    e      = signed distance from p to the (hysteresis-shrunk) ROI along that axis, as an angle
             (normalized distance × 2 tan(fov/2), so the loop gain does not change with zoom)
    pan    = clip(ω_az − pan_gain · e_x,  ±|balance_pan|/100 · pan_max)
    tilt   = clip(ω_el − tilt_gain · e_y, ±|balance_tilt|/100 · tilt_max)
    truck  = clip(truck_gain · e_x, X/Y balance caps)          (normal mode)

i.e. proportional to the distance from the ROI and limited by the scene's balance speed, as the
paper asks; the feed-forward ω (the presenter's world rate, independent of the camera's motion)
removes the lag of a purely proportional law when the presenter walks; it acts only while the axis
is moving, so tracker noise neither triggers motion nor keeps it going.

Deadband with hysteresis (no hunting): an idle axis starts only when p leaves the ROI (or the
presenter's image motion would take it out within ``lookahead_s``); a moving axis aims at the ROI
shrunk by ``hysteresis`` of its half-size per side and stops (exactly zero) once p is
``stop_fraction`` of that margin inside the ROI and the presenter stands (image rate below
``rate_min``), so it stops at a finite speed instead of creeping, and a walking presenter is
followed rather than caught up with again and again. A still presenter inside the ROI causes no
motion at all. Horizontal error drives pan and X/Y (trucking sideways along the camera's
floor-projected right axis, split into world X and Y, each within its balance speed); vertical
error drives tilt.

Conventions (departures the paper leaves open):
- X, Y: camera pivot velocity in the **world** floor plane, m/s. The pivot is the flange, which
  on the RX-160L lies on the head's pan axis, so pan and tilt do not move it.
- pan: rate about world +z (counter-clockwise from above positive), tilt: rate about the camera's
  horizontal axis (positive looks up), both rad/s.
- balance sign: the magnitude limits the axis; a negative X or Y balance reverses that
  translation (counter-trucking while pan frames). A reversed pan or tilt could never frame, so
  pan and tilt use the magnitude only.
- viewing angle (hold-angle mode): the pan of the optical axis in the FreeD convention
  (0 = looking along world +Y, positive clockwise seen from above, degrees), so a scene's
  ``viewing_angle_deg`` reads like the studio's FreeD pan. Phase 2 trucks the camera sideways
  (perpendicular to its line of sight) with a pan feed-forward v/D that keeps the presenter where
  he is in the image, until the viewing angle is restored.
- zoom: holds the presenter height h (shoulder line to top of head) at the scene's target
  fraction of the image height: d/dt log tan(hfov/2) = ff · s + gain · log((h/H) / target) (log tan
  rather than the brief's log hfov: image size ∝ 1/tan(hfov/2) exactly for a pinhole), where s is
  the presenter's angular-size rate fed forward (a walk to camera is zoomed out as it happens,
  not after), capped by the lens's servo speed, with a deadband; zooming in waits while the
  presenter is outside the ROI (zooming in would push an off-centre presenter further out). A
  target beyond the zoom range is reported (``zoom_limit``), the lens rests at that end.
- focus: distance camera → presenter from the overhead 3D position when given (paper Sec. III-F),
  else from h and the presenter's known head-and-shoulders height: D = f·h_m / h_px; the focus
  servo follows at its own speed. Departure: the overhead distance is carried from the overhead's
  frame to the present by the camera's own tracks (her angular size goes as 1/D), since the
  overhead comes later and less regularly than the camera's own tracker, and a walk to camera at
  1.5 m/s leaves the 5 % depth budget at 2 m within 70 ms.

Then :class:`MotionMapper` turns the axis speeds into joint velocities through the pivot's
Jacobian (damped least squares, robot_models.kinematics.camera_twist_to_joint_velocity), holding the
pivot height and a level horizon; for the RX-160L the arm joints are weighted so pan and tilt come
from the head.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from robot_models import kinematics as K

from .safety import estop_speed_cap

__all__ = [
    "FramingError", "TrackSample", "SceneFraming", "FramingParams", "AxisSpeeds", "FramingOutput",
    "FramingLaw", "LensModel", "SizeRateEstimator", "ZoomFocusLaw", "ZoomFocusOutput", "MotionMapper",
    "freed_pan_deg",
]

ControlMode = Literal["normal", "hold_angle"]


class FramingError(ValueError):
    """Bad input to the framing law (a scene or a track that cannot be used)."""


@dataclass(frozen=True)
class TrackSample:
    """The 2D track the law needs (from a ``schemas.Track2D``): pixels, px/s, seconds."""

    x: float
    y: float
    h: float
    vx: float
    vy: float
    stamp: float  # time of the frame the track belongs to (same clock as ``now``)
    width: int
    height: int
    tracking: bool = True

    @classmethod
    def from_msg(cls, msg) -> "TrackSample":
        """From a ``middleware.schemas.Track2D`` (duck-typed: the law does not import schemas)."""
        return cls(x=msg.x, y=msg.y, h=msg.h, vx=msg.vx, vy=msg.vy, stamp=msg.sim_time,
                   width=msg.width, height=msg.height, tracking=msg.status == "tracking")


def check_roi(roi) -> tuple[float, float, float, float]:
    """An ROI x0, y0, x1, y1 inside the normalized image, as a tuple; FramingError otherwise."""
    try:
        x0, y0, x1, y1 = (float(v) for v in roi)
    except (TypeError, ValueError):
        raise FramingError(f"roi {roi!r}: need four numbers x0, y0, x1, y1") from None
    if not (0.0 <= x0 < x1 <= 1.0 and 0.0 <= y0 < y1 <= 1.0):
        raise FramingError(f"roi {[x0, y0, x1, y1]}: need 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1")
    return x0, y0, x1, y1


@dataclass(frozen=True)
class SceneFraming:
    """One camera's part of the active scene (``schemas.CameraScene``)."""

    roi: tuple[float, float, float, float]  # x0, y0, x1, y1, normalized, x right, y down
    target_height: float  # h / image height
    control_mode: ControlMode = "normal"
    viewing_angle_deg: float | None = None  # FreeD pan convention, see module docstring
    balance: dict[str, float] = field(default_factory=lambda: {"x": 50.0, "y": 50.0, "pan": 50.0, "tilt": 50.0})
    focus_mode: Literal["auto", "fixed"] = "auto"
    focus_m: float | None = None

    def __post_init__(self):
        check_roi(self.roi)
        if not 0.0 < self.target_height <= 1.0:
            raise FramingError(f"target_height {self.target_height}: need 0 < target <= 1")
        for k in ("x", "y", "pan", "tilt"):
            b = self.balance.get(k)
            if b is None or not -100.0 <= b <= 100.0:
                raise FramingError(f"balance.{k} = {b!r}: need a percentage in -100..100")
        if self.focus_mode == "fixed" and self.focus_m is None:
            raise FramingError("focus_mode 'fixed' needs focus_m")

    @classmethod
    def from_msg(cls, cs) -> "SceneFraming":
        """From a ``middleware.schemas.CameraScene``."""
        return cls(roi=tuple(cs.roi), target_height=cs.target_height, control_mode=cs.control_mode,
                   viewing_angle_deg=cs.viewing_angle_deg, balance=dict(cs.balance),
                   focus_mode=cs.focus_mode, focus_m=cs.focus_m)


@dataclass(frozen=True)
class FramingParams:
    """Axis maxima (100 % balance) and the law's gains; every figure is our choice."""

    x_max_mps: float = 0.5
    y_max_mps: float = 0.5
    pan_max_rad_s: float = math.radians(60.0)
    tilt_max_rad_s: float = math.radians(40.0)
    pan_gain: float = 4.0  # 1/s: pan rate per radian of angular distance to the ROI
    tilt_gain: float = 4.0  # 1/s
    truck_gain: float = 1.0  # m/s per radian of angular distance to the ROI (normal mode)
    hysteresis: float = 0.6  # a moving axis aims this far inside the ROI (fraction of its half-size) …
    stop_fraction: float = 0.8  # … and stops once it is this fraction of that margin inside
    feed_forward_gain: float = 1.0  # × the presenter's (world) angular rate fed forward while an axis moves
    max_extrapolation_s: float = 0.3  # latency compensation never extrapolates further
    lookahead_s: float = 0.3  # an idle axis starts when the presenter would leave the ROI within this …
    lookahead_rate_min: float = 0.12  # … faster than this (normalized units/s, well above the rate noise)
    rate_min: float = 0.03  # normalized image units/s: slower presenter motion counts as standing
    bearing_alpha: float = 0.75  # alpha-beta filter of the presenter's world bearing (BearingEstimator):
    bearing_beta: float = 0.25  # critically damped, α = 1 − θ², β = (1 − θ)² with θ = 0.5
    bearing_reset_s: float = 0.3  # a track gap longer than this restarts the bearing filter
    angle_start_deg: float = 2.0  # hold-angle phase 2 starts beyond this viewing-angle error
    angle_stop_deg: float = 0.5  # ... and ends within this one
    angle_saturation_deg: float = 10.0  # viewing-angle error at which phase 2 trucks at full balance speed


@dataclass(frozen=True)
class AxisSpeeds:
    """X, Y (world floor plane, m/s), pan (about world z, rad/s), tilt (about the camera's horizontal axis, rad/s)."""

    x: float = 0.0
    y: float = 0.0
    pan: float = 0.0
    tilt: float = 0.0

    def is_zero(self) -> bool:
        return self.x == 0.0 and self.y == 0.0 and self.pan == 0.0 and self.tilt == 0.0


@dataclass(frozen=True)
class FramingOutput:
    axes: AxisSpeeds
    phase: str  # idle | framing | pan_tilt | restore_angle | no_track
    framing_error: float  # distance from the reference point to the ROI, image-width units (0 inside)
    point: tuple[float, float]  # extrapolated reference point, normalized
    inside_roi: bool
    viewing_angle_error_deg: float = 0.0


def freed_pan_deg(direction_world: np.ndarray) -> float:
    """Pan of a world direction in the FreeD convention (0 = +Y, clockwise from above positive)."""
    d = np.asarray(direction_world, float)
    return math.degrees(math.atan2(d[0], d[1]))


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


class _AxisDeadband:
    """Deadband with hysteresis for one image axis (normalized coordinates).

    Idle → moving when p leaves [lo, hi], or when the presenter's image motion (faster than
    ``lookahead_rate_min``) would take it out within ``lookahead`` s. Moving: aim at [lo, hi] shrunk by ``margin``;
    moving → idle once p is ``stop_fraction`` of that margin inside [lo, hi] and the presenter has
    (nearly) stopped, so a walking presenter is followed instead of caught up with again and again.
    """

    def __init__(self):
        self.moving = False

    def error(self, p: float, lo: float, hi: float, hysteresis: float, stop_fraction: float,
              rate: float, lookahead: float, lookahead_rate_min: float, rate_min: float) -> tuple[bool, float]:
        """(moving, signed distance to the aim band); (False, 0) while idle."""
        if not self.moving:
            ahead = p + rate * lookahead
            leaving = abs(rate) > lookahead_rate_min and not lo <= ahead <= hi
            if lo <= p <= hi and not leaving:
                return False, 0.0
            self.moving = True
        margin = hysteresis * (hi - lo) / 2.0
        stop = stop_fraction * margin
        if lo + stop <= p <= hi - stop and abs(rate) <= rate_min:
            self.moving = False
            return False, 0.0
        return True, p - min(max(p, lo + margin), hi - margin)


def pixel_direction(x: float, y: float, width: int, height: int, hfov_deg: float,
                    T_world_cam: np.ndarray) -> np.ndarray:
    """Unit world direction of the ray through pixel (x, y) of a pinhole camera (fx = fy, centred)."""
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    d = np.asarray(T_world_cam, float)[:3, :3] @ np.array([(x - width / 2.0) / f, (y - height / 2.0) / f, 1.0])
    return d / np.linalg.norm(d)


def bearing(d: np.ndarray) -> tuple[float, float]:
    """(azimuth about world +z, counter-clockwise from +X; elevation above the floor plane), radians."""
    return math.atan2(float(d[1]), float(d[0])), math.atan2(float(d[2]), math.hypot(float(d[0]), float(d[1])))


def direction(az: float, el: float) -> np.ndarray:
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def project_direction(d: np.ndarray, T_world_cam: np.ndarray, hfov_deg: float,
                      aspect: float) -> tuple[float, float] | None:
    """Normalized image point (x/W, y/H) of world direction ``d`` seen by the camera; None behind it."""
    c = np.asarray(T_world_cam, float)[:3, :3].T @ np.asarray(d, float)
    if c[2] <= 1e-6:
        return None
    t = math.tan(math.radians(hfov_deg) / 2.0)  # (W/2)/f
    return 0.5 + c[0] / c[2] / (2.0 * t), 0.5 + c[1] / c[2] / (2.0 * t * aspect)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class BearingEstimator:
    """The presenter's world bearing (azimuth, elevation) and its rate, from tracks (alpha-beta filter).

    Each track's reference point is turned into a world ray with the camera pose *at the track's
    frame time*, so the camera's own pan and tilt never show up as presenter motion (a feed-forward
    from raw image velocities would feed back on the camera's own rotation). Alpha-beta
    (g-h) filter per angle, a constant-rate model: predict, then correct by α·r and β·r/Δt.
    A gap longer than ``reset_gap_s`` (tracker lost, watchdog) restarts it with a zero rate.
    """

    def __init__(self, alpha: float = 0.75, beta: float = 0.25, reset_gap_s: float = 0.3):
        if not (0.0 < alpha <= 1.0 and 0.0 <= beta < 2.0):
            raise FramingError(f"bearing filter alpha {alpha}, beta {beta}: need 0 < alpha <= 1, 0 <= beta < 2")
        self.alpha, self.beta, self.reset_gap_s = alpha, beta, reset_gap_s
        self.reset()

    def reset(self) -> None:
        self.stamp: float | None = None
        self.angle = (0.0, 0.0)
        self.rate = (0.0, 0.0)

    def update(self, az: float, el: float, stamp: float) -> None:
        if self.stamp is None or stamp - self.stamp > self.reset_gap_s or stamp < self.stamp:
            self.stamp, self.angle, self.rate = stamp, (az, el), (0.0, 0.0)
            return
        dt = stamp - self.stamp
        if dt <= 0.0:  # a second track of the same frame: take its position, keep the rate
            self.angle = (az, el)
            return
        out_a, out_w = [], []
        for a, w, z in zip(self.angle, self.rate, (az, el)):
            pred = a + w * dt
            r = _wrap(z - pred)
            out_a.append(_wrap(pred + self.alpha * r))
            out_w.append(w + self.beta * r / dt)
        self.angle, self.rate, self.stamp = (out_a[0], out_a[1]), (out_w[0], out_w[1]), stamp

    def predict(self, t: float) -> tuple[float, float]:
        assert self.stamp is not None
        lag = t - self.stamp
        return _wrap(self.angle[0] + self.rate[0] * lag), self.angle[1] + self.rate[1] * lag


class FramingLaw:
    """Stateful framing law of one robot camera (hysteresis and hold-angle phase live here).

    ``update`` is called every control cycle with the newest track; ``now`` is the control clock
    (sim time in lockstep), the track's ``stamp`` the time of its frame.
    """

    def __init__(self, params: FramingParams = FramingParams()):
        self.p = params
        self.scene: SceneFraming | None = None
        self._h = _AxisDeadband()
        self._v = _AxisDeadband()
        self._restoring = False
        self.bearing = BearingEstimator(params.bearing_alpha, params.bearing_beta, params.bearing_reset_s)
        self._seen: tuple[float, float, float] | None = None  # (stamp, x, y) of the last track observed

    def set_scene(self, scene: SceneFraming) -> None:
        """A new scene is on air: its ROI, balance and mode apply from the next update."""
        self.scene = scene
        self._h, self._v = _AxisDeadband(), _AxisDeadband()
        self._restoring = False

    def observe(self, track: TrackSample, frame_camera: tuple[np.ndarray, float]) -> None:
        """Feed a track (once per frame; repeats are ignored) with the camera (pose, hfov) of its frame."""
        if (track.stamp, track.x, track.y) == self._seen:
            return
        self._seen = (track.stamp, track.x, track.y)
        T, hfov = frame_camera
        self.bearing.update(*bearing(pixel_direction(track.x, track.y, track.width, track.height, hfov, T)),
                            track.stamp)

    def predict_point(self, track: TrackSample, now: float, T_world_cam: np.ndarray,
                      hfov_deg: float) -> tuple[float, float]:
        """Reference point at ``now`` in the camera as it is now (normalized): the presenter's bearing
        extrapolated from the frame time (at most ``max_extrapolation_s``, never backwards), projected
        through the current camera pose, so the camera's own motion since the frame is compensated."""
        if self.bearing.stamp is None:
            return track.x / track.width, track.y / track.height
        lag = min(max(now - self.bearing.stamp, 0.0), self.p.max_extrapolation_s)
        uv = project_direction(direction(*self.bearing.predict(self.bearing.stamp + lag)), T_world_cam,
                               hfov_deg, track.height / track.width)
        return uv if uv is not None else (track.x / track.width, track.y / track.height)

    def _truck_cap(self, right_floor: np.ndarray, scene: SceneFraming) -> float:
        """Fastest sideways pivot speed (m/s along the camera's floor-projected right axis) whose world
        X and Y components stay within their balance speeds."""
        caps = [abs(scene.balance[k]) / 100.0 * vmax / abs(float(r))
                for k, vmax, r in (("x", self.p.x_max_mps, right_floor[0]), ("y", self.p.y_max_mps, right_floor[1]))
                if abs(float(r)) > 1e-6]
        return min(caps) if caps else 0.0

    def _truck(self, speed: float, right_floor: np.ndarray, scene: SceneFraming) -> tuple[float, float]:
        """World (X, Y) pivot velocity for ``speed`` m/s to the camera's right, clipped to the balance
        caps; a negative X or Y balance reverses that component."""
        cap = self._truck_cap(right_floor, scene)
        v = float(np.clip(speed, -cap, cap))
        return (math.copysign(1.0, scene.balance["x"]) * v * float(right_floor[0]),
                math.copysign(1.0, scene.balance["y"]) * v * float(right_floor[1]))

    def update(self, track: TrackSample | None, T_world_cam: np.ndarray, now: float, hfov_deg: float,
               presenter_world: np.ndarray | None = None,
               frame_camera: tuple[np.ndarray, float] | None = None) -> FramingOutput:
        """Axis speeds for this cycle.

        ``T_world_cam``: the camera's ``camera_optical`` pose in the world now; ``hfov_deg`` its zoom.
        ``presenter_world``: the overhead tracker's 3D position (optional; hold-angle mode uses its
        distance). ``frame_camera``: (pose, hfov) of the camera at the track's frame time, which
        turns the track into a world bearing (see :class:`BearingEstimator`); None: the camera as it
        is now (exact while it stands).
        """
        if self.scene is None:
            raise FramingError("no scene set: call set_scene() before update()")
        if track is None or not track.tracking:
            return FramingOutput(AxisSpeeds(), "no_track", 0.0, (float("nan"), float("nan")), False)
        if track.width <= 0 or track.height <= 0 or not all(map(math.isfinite, (track.x, track.y, track.vx, track.vy))):
            raise FramingError(f"track with unusable values: {track}")
        if not 0.0 < hfov_deg < 170.0:
            raise FramingError(f"hfov_deg {hfov_deg}: need 0 < hfov < 170")
        s, p = self.scene, self.p
        tan_h = math.tan(math.radians(hfov_deg) / 2.0)
        aspect = track.height / track.width
        self.observe(track, frame_camera if frame_camera is not None else (T_world_cam, hfov_deg))
        w_pan, w_tilt = self.bearing.rate  # the presenter's own angular rates (world), rad/s
        u, v = self.predict_point(track, now, T_world_cam, hfov_deg)
        x0, y0, x1, y1 = s.roi
        outer_x = u - min(max(u, x0), x1)
        outer_y = v - min(max(v, y0), y1)
        inside = outer_x == 0.0 and outer_y == 0.0
        framing_error = math.hypot(outer_x, outer_y * track.height / track.width)
        rate_x = -w_pan / (2.0 * tan_h)  # the presenter's rates as normalized image rates (x right, y down)
        rate_y = -w_tilt / (2.0 * tan_h * aspect)
        mx, ex = self._h.error(u, x0, x1, p.hysteresis, p.stop_fraction, rate_x, p.lookahead_s, p.lookahead_rate_min, p.rate_min)
        my, ey = self._v.error(v, y0, y1, p.hysteresis, p.stop_fraction, rate_y, p.lookahead_s, p.lookahead_rate_min, p.rate_min)
        # normalized image distances → angles (pinhole: both axes share the focal length)
        ang_x = 2.0 * tan_h * ex  # ≈ radians near the image centre
        ang_y = 2.0 * tan_h * aspect * ey

        R = np.asarray(T_world_cam, float)[:3, :3]
        right = R[:, 0].copy()
        right[2] = 0.0
        nr = np.linalg.norm(right)
        right = right / nr if nr > 1e-9 else np.zeros(3)
        pan_cap = abs(s.balance["pan"]) / 100.0 * p.pan_max_rad_s
        tilt_cap = abs(s.balance["tilt"]) / 100.0 * p.tilt_max_rad_s
        ff_pan, ff_tilt = p.feed_forward_gain * w_pan, p.feed_forward_gain * w_tilt
        pan = float(np.clip(ff_pan - p.pan_gain * ang_x, -pan_cap, pan_cap)) if mx else 0.0  # right of ROI → turn right
        tilt = float(np.clip(ff_tilt - p.tilt_gain * ang_y, -tilt_cap, tilt_cap)) if my else 0.0  # below → tilt down

        if s.control_mode == "normal":
            vx, vy = self._truck(p.truck_gain * ang_x, right, s) if mx else (0.0, 0.0)  # truck right moves him left
            phase = "framing" if (mx or my) else "idle"
            return FramingOutput(AxisSpeeds(vx, vy, pan, tilt), phase, framing_error, (u, v), inside)

        # hold-angle mode
        target = s.viewing_angle_deg
        angle_err = 0.0 if target is None else _wrap_deg(freed_pan_deg(R[:, 2]) - target)
        if mx or my:  # phase 1: pan/tilt only until the presenter is back in the ROI
            self._restoring = False
            return FramingOutput(AxisSpeeds(0.0, 0.0, pan, tilt), "pan_tilt", framing_error, (u, v), inside, angle_err)
        if target is None:
            return FramingOutput(AxisSpeeds(), "idle", framing_error, (u, v), inside, 0.0)
        if not self._restoring and abs(angle_err) > p.angle_start_deg:
            self._restoring = True
        if self._restoring and abs(angle_err) < p.angle_stop_deg:
            self._restoring = False
        if not self._restoring:
            return FramingOutput(AxisSpeeds(), "idle", framing_error, (u, v), inside, angle_err)
        # phase 2: panned too far clockwise (angle_err > 0): the presenter stands to the camera's right
        # of the wanted line of sight, so truck right (and vice versa)
        frac = float(np.clip(angle_err / p.angle_saturation_deg, -1.0, 1.0))
        vx, vy = self._truck(frac * self._truck_cap(right, s), right, s)
        cam = np.asarray(T_world_cam, float)[:3, 3]
        if presenter_world is not None:
            dist = float(np.linalg.norm((np.asarray(presenter_world, float) - cam)[:2]))
        else:
            dist = 3.0  # no 3D: a typical studio distance; the pan term of phase 1 corrects the rest
        v_right = vx * right[0] + vy * right[1]
        pan_ff = v_right / max(dist, 0.5)  # trucking right at v turns the line of sight left by v/D
        return FramingOutput(AxisSpeeds(vx, vy, pan_ff, 0.0), "restore_angle", framing_error, (u, v), inside, angle_err)


@dataclass(frozen=True)
class LensModel:
    """The zoom and focus servos of a broadcast box lens: how fast the law may move them.

    The zoom servo drives the field of view from one end of the range to the other in
    ``zoom_travel_s`` at full speed, evenly in degrees (broadcast lenses take about 1–2 s); the
    focus servo drives from the nearest to the farthest distance in ``focus_travel_s``, evenly in
    dioptres (1/m) as a focus ring does, so a near presenter needs more of it per metre than a far
    one. Studio config: ``robots[].camera.zoom_travel_s`` and ``focus_travel_s``; the simulated
    lens moves at the same speeds.
    """

    zoom_travel_s: float = 1.5
    focus_travel_s: float = 1.0

    def __post_init__(self):
        if not (self.zoom_travel_s > 0 and self.focus_travel_s > 0):
            raise FramingError(f"lens travel times {self.zoom_travel_s}, {self.focus_travel_s} s: need > 0")

    def zoom_rate_max(self, hfov_range_deg: tuple[float, float], hfov_deg: float) -> float:
        """Fastest zoom at ``hfov_deg`` in d/dt log tan(hfov/2), 1/s: the servo's degrees per second
        times d log tan(θ/2)/dθ = 1/sin θ."""
        deg_per_s = (hfov_range_deg[1] - hfov_range_deg[0]) / self.zoom_travel_s
        return math.radians(deg_per_s) / math.sin(math.radians(hfov_deg))

    def focus_rate_max(self, focus_range_m: tuple[float, float]) -> float:
        """Fastest focus change in dioptres per second."""
        near, far = focus_range_m
        return (1.0 / near - 1.0 / far) / self.focus_travel_s


class SizeRateEstimator:
    """Rate of a logarithmic size signal (1/s), from samples at their own times (alpha-beta filter).

    The zoom law feeds two through it: the presenter's angular height from the tracks,
    log(h_px · tan(hfov/2)) with the hfov *of the track's frame* (so the camera's own zoom does not
    show up as presenter motion), and the overhead range, −log D (angular size ∝ 1/D). A gap longer
    than ``reset_gap_s`` restarts it with a zero rate.
    """

    def __init__(self, alpha: float = 0.6, beta: float = 0.2, reset_gap_s: float = 0.3):
        self.alpha, self.beta, self.reset_gap_s = alpha, beta, reset_gap_s
        self.reset()

    def reset(self) -> None:
        self.stamp: float | None = None
        self.value = 0.0
        self.rate = 0.0

    def update(self, value: float, stamp: float) -> None:
        if self.stamp is not None and stamp == self.stamp:
            return  # the same sample again (the law runs every cycle, samples come per frame)
        if self.stamp is None or stamp - self.stamp > self.reset_gap_s or stamp < self.stamp:
            self.stamp, self.value, self.rate = stamp, value, 0.0
            return
        dt = stamp - self.stamp
        pred = self.value + self.rate * dt
        r = value - pred
        self.value, self.rate, self.stamp = pred + self.alpha * r, self.rate + self.beta * r / dt, stamp

    def fresh(self, now: float, max_age_s: float) -> bool:
        return self.stamp is not None and now - self.stamp <= max_age_s


ZoomLimit = Literal["ok", "wide_limit", "tele_limit"]
# the presenter's size as learnt from the overhead keeps this much of its old value per overhead
# position: about ten positions' average (each is off by the overhead's centimetres)
LEARN_KEEP = 0.9
# her face above her floor point before a track has shown it: a standing adult's eyes
FACE_HEIGHT_M = 1.6


@dataclass(frozen=True)
class ZoomFocusOutput:
    hfov_deg: float  # zoom command for the next cycle
    zoom_rate: float  # d/dt log tan(hfov/2), 1/s (positive = zooming out)
    focus_m: float
    height_error: float  # (h/H) / target − 1, predicted for now
    # ok, or the zoom end the scene's target lies beyond (the presenter is too close for the
    # widest angle, or too far for the longest): the lens stays at that end, it does not hunt
    zoom_limit: ZoomLimit = "ok"
    focus_target_m: float = 0.0  # the distance the focus servo is driving to


class ZoomFocusLaw:
    """Zoom holds h at the scene's target fraction; focus follows the presenter distance.

    Predictive zoom: with g = log(h/H) the image height and z = log tan(hfov/2) the zoom,
    dg/dt = s − dz/dt, where s is the rate of the presenter's angular size (walking to camera:
    s > 0). The law commands dz/dt = ff·s + gain·e with e = log((h/H)/target), so e decays at
    ``gain`` instead of lagging behind a walk, and the command is capped by the lens's servo speed
    (:class:`LensModel`). s comes from the tracked h, taken with the hfov of its own frame, or, when
    no track is fresh, from the overhead range rate (−Ḋ/D). The track's h is carried to ``now``:
    scaled by the zoom change since its frame (the zoom is a known input) and by s over the
    latency, so the law never answers its own past zoom. Deadband with hysteresis: zooming starts
    when |e| exceeds ``start_tolerance`` now or within ``lookahead_s`` at the rate s, and stops
    below ``stop_tolerance`` once the presenter's size is steady. Zooming in waits while the
    presenter is outside the ROI.

    Focus: the distance camera → presenter from the overhead 3D position, carried from the overhead's
    frame to ``now`` by the camera's own image: her angular size a = h·tan(hfov/2) goes as 1/D, so
    D(now) = D(t_oh) · a(t_oh) / a(now), with a from the tracks (smoothed, taken at the overhead's
    frame time from their history, carried from the newest track to ``now`` along s). The camera
    sees every frame with a tracker's latency, the overhead comes later and less regularly; its
    range rate carries it only when the tracks do not cover its time. Without an overhead
    position (lost, or older than the controller keeps): D = f·h_m / h_px from h and her
    head-and-shoulders height h_m as learnt where the overhead's distances met the tracks, or the
    told ``head_shoulder_m`` before any did. Without a track of her in this camera (lost,
    re-initializing): the overhead distance to her face at the height the tracks last put it. The
    focus servo moves towards it at its speed in dioptres.
    """

    def __init__(self, hfov_range_deg: tuple[float, float] = (8.0, 60.0),
                 focus_range_m: tuple[float, float] = (0.5, 20.0), *, gain: float = 2.0,
                 max_rate: float | None = None, start_tolerance: float = 0.06,
                 stop_tolerance: float = 0.02, head_shoulder_m: float = 0.27,
                 lens: LensModel = LensModel(), feed_forward_gain: float = 1.0,
                 lookahead_s: float = 0.2, steady_rate: float = 0.05,
                 max_extrapolation_s: float = 0.3, size_max_age_s: float = 0.3,
                 size_history_s: float = 2.0):
        if not 0 < hfov_range_deg[0] < hfov_range_deg[1] < 170:
            raise FramingError(f"hfov_range_deg {hfov_range_deg}: need 0 < min < max < 170")
        if not 0 < focus_range_m[0] < focus_range_m[1]:
            raise FramingError(f"focus_range_m {focus_range_m}: need 0 < near < far")
        self.hfov_range = hfov_range_deg
        self.focus_range = focus_range_m
        self.lens = lens
        self.gain = gain
        self.max_rate = max_rate  # a comfort cap below the lens's speed (None: the lens's)
        self.focus_rate = lens.focus_rate_max(focus_range_m)
        self.start_tol, self.stop_tol = math.log1p(start_tolerance), math.log1p(stop_tolerance)
        self.head_shoulder_m = head_shoulder_m
        self.ff_gain, self.lookahead_s, self.steady_rate = feed_forward_gain, lookahead_s, steady_rate
        self.max_extrapolation_s, self.size_max_age_s = max_extrapolation_s, size_max_age_s
        self.size = SizeRateEstimator()
        self.range = SizeRateEstimator()
        self.size_history_s = size_history_s
        # log(D · h_px · tan(hfov/2)) of the presenter, learnt wherever an overhead distance meets the
        # tracks: D from h without the overhead then needs no told height (kept across scenes: it is hers)
        self._learned: float | None = None
        self._learned_stamp: float | None = None
        self._face_height = FACE_HEIGHT_M  # learnt from the tracks' face rays
        self.reset()

    def reset(self) -> None:
        self._zooming = False
        self.size.reset()
        self.range.reset()
        # (stamp, log angular size) of every track of the current stretch (no gap above reset_gap_s)
        self._sizes: list[tuple[float, float]] = []

    def _note_size(self, g: float, stamp: float) -> None:
        if self._sizes and self._sizes[-1][0] == stamp:
            return  # the same sample again (the law runs every cycle, samples come per frame)
        if self._sizes and not 0.0 < stamp - self._sizes[-1][0] <= self.size.reset_gap_s:
            self._sizes.clear()  # a gap, or time going back: another stretch of tracks
        self._sizes.append((stamp, g))
        while self._sizes[0][0] < stamp - self.size_history_s:
            self._sizes.pop(0)

    def size_at(self, stamp: float) -> float | None:
        """The log angular size at ``stamp`` (interpolated between tracks), None outside the
        tracks' history."""
        h = self._sizes
        if not h or not h[0][0] <= stamp <= h[-1][0]:
            return None
        for (t0, g0), (t1, g1) in zip(reversed(h[:-1]), reversed(h[1:])):
            if t0 <= stamp <= t1:
                return g0 if t1 == t0 else g0 + (g1 - g0) * (stamp - t0) / (t1 - t0)
        return h[-1][1]

    def size_rate(self, now: float) -> float:
        """The presenter's angular-size rate s (1/s): from the tracks, else from the overhead range."""
        if self.size.fresh(now, self.size_max_age_s):
            return self.size.rate
        if self.range.fresh(now, self.size_max_age_s):
            return self.range.rate
        return 0.0

    def update(self, track: TrackSample | None, scene: SceneFraming, hfov_deg: float, dt: float,
               camera_world: np.ndarray | None = None, presenter_world: np.ndarray | None = None,
               presenter_inside_roi: bool = True, focus_now_m: float | None = None, *,
               now: float | None = None, frame_hfov_deg: float | None = None,
               presenter_stamp: float | None = None,
               face_direction: np.ndarray | None = None) -> ZoomFocusOutput:
        """Zoom and focus for the next ``dt`` seconds.

        ``now``: the control clock (default: the track's own time, no extrapolation);
        ``frame_hfov_deg``: the zoom at the track's frame (default: ``hfov_deg``, the zoom stood);
        ``presenter_stamp``: the time of the overhead position (default: ``now``);
        ``face_direction``: world ray from the camera through the presenter's face in the track.
        The overhead estimate is the foot of the person box (its floor point), so the focus
        distance is taken along that ray to the presenter's vertical: D = r / |d_xy| with r the
        floor distance — no assumption on how tall the presenter is. Without it: |presenter − camera|.
        """
        focus_now = focus_now_m if focus_now_m is not None else self.focus_range[1]
        if track is None or not track.tracking or track.h <= 0:
            return self._focus_without_track(hfov_deg, scene, dt, camera_world, presenter_world, focus_now,
                                             now, presenter_stamp)
        now = track.stamp if now is None else now
        frame_hfov = hfov_deg if frame_hfov_deg is None else frame_hfov_deg
        tan_now = math.tan(math.radians(hfov_deg) / 2.0)
        tan_frame = math.tan(math.radians(frame_hfov) / 2.0)
        self.size.update(math.log(track.h * tan_frame), track.stamp)
        self._note_size(math.log(track.h * tan_frame), track.stamp)
        D = None
        if presenter_world is not None and camera_world is not None:
            gap = np.asarray(presenter_world, float) - np.asarray(camera_world, float)
            if face_direction is not None and math.hypot(face_direction[0], face_direction[1]) > 0.2:
                across = math.hypot(face_direction[0], face_direction[1])
                D = float(math.hypot(gap[0], gap[1]) / across)
                # her face's height above her floor point, for the frames without a track
                self._face_height = float(-gap[2] + D * face_direction[2])
            else:
                D = float(np.linalg.norm(gap))
            if D > 1e-3:
                self.range.update(-math.log(D), now if presenter_stamp is None else presenter_stamp)
        s = self.size_rate(now)
        lag = min(max(now - track.stamp, 0.0), self.max_extrapolation_s)
        ratio = (track.h / track.height) / scene.target_height * (tan_frame / tan_now) * math.exp(s * lag)
        e = math.log(ratio)

        # the zoom the target needs, and whether the lens has it
        lo, hi = self.hfov_range
        needed = math.degrees(2.0 * math.atan(tan_now * ratio))
        limit: ZoomLimit = "wide_limit" if needed > hi else ("tele_limit" if needed < lo else "ok")

        if not self._zooming and (abs(e) > self.start_tol or abs(e + s * self.lookahead_s) > self.start_tol):
            self._zooming = True
        if self._zooming and abs(e) < self.stop_tol and abs(s) < self.steady_rate:
            self._zooming = False
        rate = self.ff_gain * s + self.gain * e if self._zooming else 0.0
        cap = self.lens.zoom_rate_max(self.hfov_range, hfov_deg)
        cap = cap if self.max_rate is None else min(cap, self.max_rate)
        rate = float(np.clip(rate, -cap, cap))
        if rate < 0 and not presenter_inside_roi:
            rate = 0.0
        if rate == 0.0:
            hfov = hfov_deg  # exactly unchanged: no zoom creep inside the deadband
        else:
            t = tan_now * math.exp(rate * dt)
            hfov = float(np.clip(math.degrees(2.0 * math.atan(t)), lo, hi))
        zoom_rate = (math.log(math.tan(math.radians(hfov) / 2.0)) - math.log(tan_now)) / dt if dt > 0 else 0.0

        if scene.focus_mode == "fixed":
            target = float(scene.focus_m)
        elif D is not None and D > 1e-3:
            target = self._carry(D, now, presenter_stamp, s, lag)
        elif self._learned is not None and self._sizes:  # her size as learnt from the overhead's distances
            target = math.exp(self._learned - self._sizes[-1][1] - s * lag)
        else:
            fy = (track.width / 2.0) / tan_frame  # fx = fy, square pixels
            target = fy * self.head_shoulder_m / track.h * math.exp(-s * lag)
        target = float(np.clip(target, *self.focus_range))
        focus = self._focus_step(min(max(focus_now, self.focus_range[0]), self.focus_range[1]), target, dt)
        return ZoomFocusOutput(hfov, zoom_rate, focus, ratio - 1.0, limit, target)

    def _focus_without_track(self, hfov_deg: float, scene: SceneFraming, dt: float, camera_world, presenter_world,
                             focus_now: float, now: float | None, presenter_stamp: float | None) -> ZoomFocusOutput:
        """No track of her in this camera (lost, re-initializing): the zoom stays; the focus still
        follows the overhead position, to her face at the height the tracks last put it (paper Sec.
        III-F: focus from the overhead estimate), carried along its range rate."""
        if scene.focus_mode != "auto" or presenter_world is None or camera_world is None:
            return ZoomFocusOutput(hfov_deg, 0.0, focus_now, 0.0)
        face = np.asarray(presenter_world, float) + np.array([0.0, 0.0, self._face_height])
        D = float(np.linalg.norm(face - np.asarray(camera_world, float)))
        if D <= 1e-3:
            return ZoomFocusOutput(hfov_deg, 0.0, focus_now, 0.0)
        since = 0.0 if presenter_stamp is None or now is None else \
            min(max(now - presenter_stamp, 0.0), self.max_extrapolation_s)
        target = float(np.clip(D * math.exp(-self.range.rate * since), *self.focus_range))
        focus = self._focus_step(min(max(focus_now, self.focus_range[0]), self.focus_range[1]), target, dt)
        return ZoomFocusOutput(hfov_deg, 0.0, focus, 0.0, focus_target_m=target)

    def _carry(self, D: float, now: float, presenter_stamp: float | None, s: float, lag: float) -> float:
        """The overhead distance ``D`` of ``presenter_stamp`` carried to ``now`` (class docstring)."""
        if presenter_stamp is None:
            return D
        if self._sizes and self.size.fresh(now, self.size_max_age_s):
            newest, g = self._sizes[-1]
            # a position newer than the newest track: the tracks' rate covers the rest
            then = self.size_at(presenter_stamp) if presenter_stamp <= newest else g + s * (presenter_stamp - newest)
            if then is not None:
                if presenter_stamp != self._learned_stamp:  # log(D·a) = log(W/2 · her head-and-shoulders m)
                    c = math.log(D) + then
                    self._learned = c if self._learned is None else c + LEARN_KEEP * (self._learned - c)
                    self._learned_stamp = presenter_stamp
                return D * math.exp(then - (g + s * lag))
        since = min(max(now - presenter_stamp, 0.0), self.max_extrapolation_s)
        return D * math.exp(-self.range.rate * since)  # −log D advances at the range rate

    def _focus_step(self, focus_now: float, target: float, dt: float) -> float:
        """One servo step from ``focus_now`` towards ``target`` at the lens's dioptre rate."""
        d_now, d_target = 1.0 / focus_now, 1.0 / target
        step = self.focus_rate * dt
        d = d_target if abs(d_target - d_now) <= step else d_now + math.copysign(step, d_target - d_now)
        return float(np.clip(1.0 / d, *self.focus_range))


class MotionMapper:
    """Axis speeds → joint velocities of one robot, through the pivot frame's Jacobian.

    Holds the pivot height at ``z_ref`` and the horizon level (small proportional corrections),
    caps every joint at ``speed_fraction`` × :func:`safety.estop_speed_cap` (the speed from which
    the e-stop brake stops within 100 ms). Accelerations and jerks are left to trajectory.py.
    """

    def __init__(self, robot: K.RobotModel, base_T: np.ndarray, *, pivot: str = "flange",
                 joint_weights: np.ndarray | None = None, speed_fraction: float = 1.0,
                 height_gain: float = 2.0, roll_gain: float = 2.0):
        self.m = robot
        self.base_T = np.asarray(base_T, float)
        self.R_bw = self.base_T[:3, :3].T
        self.pivot = pivot
        if joint_weights is None:
            # RX-160L: the arm is 20× dearer than the head, so pan and tilt come from the head
            joint_weights = np.array([20, 20, 20, 1, 1, 1.0]) if robot.name == "RX160L" else np.ones(robot.dof)
        self.joint_weights = np.asarray(joint_weights, float)
        if not 0.0 < speed_fraction <= 1.0:
            raise FramingError(f"speed_fraction {speed_fraction}: need 0 < fraction <= 1")
        self.speed_fraction, self.height_gain, self.roll_gain = speed_fraction, height_gain, roll_gain
        # same accelerations, capped speeds: the DLS scaling then keeps every joint under the cap
        self.speed_cap = estop_speed_cap(robot) * speed_fraction
        self._capped = replace(robot, max_speed=self.speed_cap)

    def twist(self, q: np.ndarray, axes: AxisSpeeds, z_ref: float | None) -> np.ndarray:
        """The pivot twist [v; ω] in the robot base frame for these axis speeds."""
        frames = K.fk(self.m, q)
        Tw_pivot = self.base_T @ frames[self.pivot]
        Tw_cam = self.base_T @ frames["camera_optical"]
        R = Tw_cam[:3, :3]
        vz = 0.0 if z_ref is None else self.height_gain * (z_ref - Tw_pivot[2, 3])
        v_w = np.array([axes.x, axes.y, vz])
        x_cam, y_cam, z_cam = R[:, 0], R[:, 1], R[:, 2]
        # roll about the lens axis moves x by φ·y: φ = −k (x·ẑ)/(y·ẑ) drives x·ẑ → 0 (y·ẑ < 0 when upright)
        roll = -self.roll_gain * x_cam[2] / min(y_cam[2], -0.2)
        w_w = axes.pan * np.array([0.0, 0.0, 1.0]) + axes.tilt * x_cam + roll * z_cam
        return np.concatenate([self.R_bw @ v_w, self.R_bw @ w_w])

    def joint_velocity(self, q: np.ndarray, axes: AxisSpeeds, z_ref: float | None = None) -> tuple[np.ndarray, float]:
        """(dq rad/s, fraction of the requested motion delivered): the target for the trajectory.

        Zero axis speeds give exactly zero joint velocities (the height and horizon corrections act
        only while the camera moves), so a presenter inside the ROI causes no motion at all.
        """
        if axes.is_zero():
            return np.zeros(self.m.dof), 1.0
        tw = self.twist(q, axes, z_ref)
        return K.camera_twist_to_joint_velocity(
            self._capped, q, tw, frame=self.pivot, joint_weights=self.joint_weights)

    def camera_rates(self, q: np.ndarray, dq: np.ndarray) -> tuple[float, float]:
        """The camera's current (pan rate about world z, tilt rate about its horizontal axis), rad/s."""
        J = K.jacobian(self.m, q, "camera_optical")
        w_world = self.base_T[:3, :3] @ (J[3:] @ np.asarray(dq, float))
        x_cam = (self.base_T @ K.fk(self.m, q)["camera_optical"])[:3, 0]
        return float(w_world[2]), float(w_world @ x_cam)
