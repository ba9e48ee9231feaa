"""Safety of one robot camera: watchdog, e-stop latch, manual jog, keep-out zone, workspace box.

(the paper has no safety section; studios and STYLE.md §10 expect it). Pure state
machines and geometry: time is an argument, nothing here reads a clock or does I/O.

- :class:`Watchdog` — automatic framing needs a fresh ``Track2D`` (frame time within ``timeout_s``,
  default 300 ms, of now) with status "tracking"; otherwise the controller decelerates to
  standstill within the joint limits (trajectory.step_stop) and holds; it resumes by itself when
  tracking returns.
- :class:`EStopLatch` — an e-stop latches until an explicit reset. The controller then brakes at
  ``trajectory.BRAKE_ACCEL_FRACTION`` (95 %) of each joint's max acceleration with the jerk limit
  waived (trajectory.step_brake). To stop within ``ESTOP_STOP_S`` = 100 ms the brake
  must start from a speed v ≤ a_brake · (100 ms − one 4 ms cycle until the brake acts), so every
  automatic motion (framing, look-at, jog, watchdog stop) is capped per joint at
  :func:`estop_speed_cap` — derived from the robot model's accelerations, not a fixed fraction
  (with the models' a_max = 3 · v_max/s that is 0.274 · v_max).
- :class:`ManualJog` — operator override: each jog command (axis → fraction −1..1 of the axis
  maximum) is valid for ``timeout_s`` (300 ms), so a lost connection stops the robot.
- :class:`Supervisor` — combines the above with the auto/manual mode into one decision per cycle.
- :class:`MotionGuard` — keep-out cylinder (default radius 1.0 m) around the presenter's 3D position
  and a workspace box: points along every moving link (from forward kinematics) are checked at the
  joint positions the commanded velocity reaches within ``horizon_s``; the offending motion is
  scaled down (largest allowed scale on a 1/16 grid) or zeroed. Motion that increases the clearance is always allowed, so a
  robot the presenter walked up to can back off. The keep-out zone is a vertical cylinder (a
  presenter is tall); the paper says nothing about its shape.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from robot_models import kinematics as K

from .trajectory import BRAKE_ACCEL_FRACTION, CYCLE_S

__all__ = [
    "SafetyError", "ESTOP_STOP_S", "estop_speed_cap", "Watchdog", "EStopLatch", "ManualJog", "JOG_AXES",
    "Decision", "Supervisor", "MotionGuard", "GuardResult", "link_points",
]

ESTOP_STOP_S = 0.1  # an e-stop stops the robot within 100 ms


def estop_speed_cap(m: K.RobotModel, stop_s: float = ESTOP_STOP_S,
                    brake_accel_fraction: float = BRAKE_ACCEL_FRACTION, reaction_s: float = CYCLE_S) -> np.ndarray:
    """Per-joint speed cap (rad/s) from which the e-stop brake reaches standstill within ``stop_s``.

    The brake (trajectory.step_brake) decelerates at ``brake_accel_fraction`` · max_accel and acts
    from the cycle after the e-stop arrives (``reaction_s``): v ≤ a_brake · (stop_s − reaction_s).
    """
    if not 0.0 < reaction_s < stop_s:
        raise SafetyError(f"e-stop budget: need 0 < reaction_s ({reaction_s}) < stop_s ({stop_s})")
    if not 0.0 < brake_accel_fraction <= 1.0:
        raise SafetyError(f"brake_accel_fraction {brake_accel_fraction}: need 0 < fraction <= 1")
    return np.minimum(brake_accel_fraction * m.max_accel * (stop_s - reaction_s), m.max_speed)

JOG_AXES = ("x", "y", "pan", "tilt", "zoom", "focus")


class SafetyError(ValueError):
    """A safety command that cannot be used (unknown jog axis, value out of range …).

    ``code`` says why, for a client to act on (the controller's refusal Event carries it in
    ``data["code"]``): "estop", "keepout", "outside_workspace", "unreachable", or "invalid".
    """

    def __init__(self, message: str, code: str = "invalid"):
        super().__init__(message)
        self.code = code


class Watchdog:
    """Freshness of the 2D track that drives automatic framing."""

    def __init__(self, timeout_s: float = 0.3):
        if timeout_s <= 0:
            raise SafetyError(f"watchdog timeout_s {timeout_s} must be > 0")
        self.timeout_s = timeout_s
        self._stamp: float | None = None
        self._tracking = False
        self._last_tracking: float | None = None  # frame time of the newest track that was tracking

    def feed(self, stamp: float, tracking: bool) -> None:
        """A track arrived: ``stamp`` is its frame time, ``tracking`` its status == "tracking"."""
        if self._stamp is None or stamp >= self._stamp:
            self._stamp, self._tracking = stamp, tracking
            if tracking:
                self._last_tracking = stamp

    def ok(self, now: float) -> bool:
        return self._tracking and self._stamp is not None and now - self._stamp <= self.timeout_s

    def age(self, now: float) -> float:
        return math.inf if self._stamp is None else now - self._stamp

    def since_tracking(self, now: float) -> float:
        """Time since the frame of the newest track that was tracking (inf: none yet)."""
        return math.inf if self._last_tracking is None else now - self._last_tracking


class EStopLatch:
    """Latched emergency stop: ``trigger`` sets it, only ``reset`` clears it."""

    def __init__(self):
        self.active = False
        self.since: float | None = None
        self.reason = ""

    def trigger(self, now: float, reason: str = "") -> bool:
        """Latch the e-stop; True if it was not active before."""
        new = not self.active
        if new:
            self.active, self.since, self.reason = True, now, reason
        return new

    def reset(self, now: float) -> bool:
        """Clear the latch; True if it was active."""
        was = self.active
        self.active, self.since, self.reason = False, None, ""
        return was


class ManualJog:
    """The operator's jog: axis → signed fraction of the axis maximum, each command valid ``timeout_s``."""

    def __init__(self, timeout_s: float = 0.3):
        self.timeout_s = timeout_s
        self._axes: dict[str, float] = {}
        self._stamp: float | None = None

    def command(self, now: float, axes: dict[str, float]) -> None:
        """A jog command (e.g. ``{"pan": 0.2, "zoom": -0.5}``); axes not named are zero."""
        for k, v in axes.items():
            if k not in JOG_AXES:
                raise SafetyError(f"jog axis {k!r} unknown; axes are {list(JOG_AXES)}")
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not -1.0 <= v <= 1.0:
                raise SafetyError(f"jog.{k} = {v!r}: need a fraction in -1..1")
        self._axes = {k: float(v) for k, v in axes.items()}
        self._stamp = now

    def stop(self) -> None:
        self._axes, self._stamp = {}, None

    def valid(self, now: float) -> bool:
        return self._stamp is not None and 0.0 <= now - self._stamp <= self.timeout_s

    def current(self, now: float) -> dict[str, float]:
        """Every jog axis's fraction now: the last command while valid, else all zero."""
        live = self.valid(now)
        return {k: (self._axes.get(k, 0.0) if live else 0.0) for k in JOG_AXES}


Motion = Literal["brake", "stop", "auto", "jog"]


@dataclass(frozen=True)
class Decision:
    """What the controller may do this cycle."""

    motion: Motion  # brake: e-stop brake; stop: decelerate and hold; auto: framing law; jog: operator
    phase: str  # for ControllerState.phase: estop | holding | framing | overhead | jog | idle
    # ok: a fresh tracking track; overhead: none, the framing follows the overhead estimate; holding:
    # neither, automatic framing stops
    watchdog: Literal["ok", "overhead", "holding"]
    jog: dict[str, float] = field(default_factory=dict)
    events: tuple[tuple[str, str], ...] = ()  # (kind, reason) transitions to publish as Events


class Supervisor:
    """Mode (auto | manual), e-stop, watchdog and jog of one robot → one :class:`Decision` per cycle."""

    def __init__(self, watchdog_timeout_s: float = 0.3, jog_timeout_s: float = 0.3):
        self.mode: Literal["auto", "manual"] = "auto"
        self.estop = EStopLatch()
        self.watchdog = Watchdog(watchdog_timeout_s)
        self.jog = ManualJog(jog_timeout_s)
        self._pending: list[tuple[str, str]] = []
        self._last_wd: str | None = None  # the watchdog state of the last cycle in auto mode

    def on_track(self, stamp: float, tracking: bool) -> None:
        self.watchdog.feed(stamp, tracking)

    def on_control(self, now: float, action: str, *, mode: str | None = None,
                   jog: dict[str, float] | None = None, reason: str = "") -> None:
        """An operator command (``schemas.ControlCommand`` fields); raises SafetyError when unusable."""
        if action == "estop":
            if self.estop.trigger(now, reason):
                self._pending.append(("estop", reason or "e-stop"))
        elif action == "reset":
            if self.estop.reset(now):
                self._pending.append(("estop", "reset"))
        elif action == "mode":
            if mode not in ("auto", "manual"):
                raise SafetyError(f"mode {mode!r}: need 'auto' or 'manual'")
            self._set_mode(mode, reason)
        elif action == "resume":
            self._set_mode("auto", reason or "resume")
        elif action == "jog":
            if jog is None:
                raise SafetyError("jog command without jog axes")
            self.jog.command(now, jog)
            if self.mode != "manual":
                self._set_mode("manual", "jog")
        else:
            raise SafetyError(f"control action {action!r} is not handled by the supervisor")

    def _set_mode(self, mode: str, reason: str) -> None:
        if mode != self.mode:
            self.mode = mode  # type: ignore[assignment]
            self._pending.append(("mode", f"{mode}" + (f": {reason}" if reason else "")))
            if mode == "auto":
                self.jog.stop()

    def decide(self, now: float, follow_overhead: bool = False) -> Decision:
        """What this cycle may do. ``follow_overhead``: the caller has a fresh overhead estimate of the
        presenter to frame instead of a lost 2D track (the controller's ``follow_overhead_s`` rule); without a
        fresh tracking track automatic framing then follows it instead of holding."""
        wd_ok = self.watchdog.ok(now)
        wd: Literal["ok", "overhead", "holding"] = "ok" if wd_ok else "overhead" if follow_overhead else "holding"
        if self.estop.active:
            d = Decision("brake", "estop", wd)
        elif self.mode == "manual":
            d = Decision("jog", "jog", wd, self.jog.current(now)) if self.jog.valid(now) else Decision("stop", "idle", wd)
        elif wd_ok:
            d = Decision("auto", "framing", wd)
        elif follow_overhead:
            d = Decision("auto", "overhead", wd)
        else:
            d = Decision("stop", "holding", wd)
        if self.mode == "auto" and not self.estop.active and wd != self._last_wd:
            if wd == "holding" and self._last_wd in (None, "ok", "overhead"):
                age = self.watchdog.age(now)
                self._pending.append(("watchdog", "no fresh tracking track" + ("" if math.isinf(age) else f" for {age * 1000:.0f} ms")))
            elif wd == "overhead":
                self._pending.append(("watchdog", "no fresh tracking track: framing follows the overhead estimate"))
            elif wd == "ok" and self._last_wd in ("holding", "overhead"):
                self._pending.append(("watchdog", "tracking resumed"))
        self._last_wd = wd
        events, self._pending = tuple(self._pending), []
        return Decision(d.motion, d.phase, d.watchdog, d.jog, events)


# ----------------------------------------------------------------------------- keep-out, workspace

def link_points(m: K.RobotModel, Q: np.ndarray, base_T: np.ndarray, per_segment: int = 3) -> np.ndarray:
    """World points along every moving link for joint vectors Q (N, dof): (N, P, 3).

    The origins of every frame after the shoulder plus ``per_segment`` points between consecutive
    origins (the links are straight between joint frames in these URDFs).
    """
    frames = K.fk_batch(m, np.atleast_2d(Q))
    names = [n for n in m.link_names[2:]]  # skip the base and the shoulder (they turn on the spot)
    O = np.stack([frames[n][:, :3, 3] for n in [m.link_names[1]] + names], axis=1)  # (N, L, 3)
    a, d = O[:, :-1, None], (O[:, 1:] - O[:, :-1])[:, :, None]  # each segment's start and span
    ts = np.linspace(0, 1, per_segment + 2)[1:, None]  # per segment: its inner points and its end
    seg = (a + ts * d).reshape(O.shape[0], (O.shape[1] - 1) * len(ts), 3)
    P = np.concatenate([O[:, :1], seg], axis=1)
    R, t = np.asarray(base_T)[:3, :3], np.asarray(base_T)[:3, 3]
    return P @ R.T + t


@dataclass(frozen=True)
class GuardResult:
    dq: np.ndarray
    scale: float  # fraction of the commanded velocity let through (1 = untouched)
    reason: str = ""  # "keep-out" | "workspace" | "" when untouched
    clearance_m: float = math.inf  # smallest horizontal distance of a link point to the presenter


class MotionGuard:
    """Keep-out zone around the presenter and a workspace box for one robot (all in world metres)."""

    def __init__(self, m: K.RobotModel, base_T: np.ndarray, *, keepout_radius_m: float = 1.0,
                 margin_m: float = 0.1, workspace_min=(-4.5, -4.0, 0.05), workspace_max=(4.5, 3.5, 3.2),
                 horizon_s: float = 0.3):
        if keepout_radius_m < 0:
            raise SafetyError(f"keepout_radius_m {keepout_radius_m} must be >= 0")
        self.m, self.base_T = m, np.asarray(base_T, float)
        self.radius = keepout_radius_m + margin_m
        self.box_lo, self.box_hi = np.asarray(workspace_min, float), np.asarray(workspace_max, float)
        if np.any(self.box_lo >= self.box_hi):
            raise SafetyError(f"workspace box {list(workspace_min)}..{list(workspace_max)} is empty")
        self.horizon_s = horizon_s

    def clearances(self, Q: np.ndarray, presenter_xy: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(keep-out clearance, workspace clearance) per joint vector, metres (negative = violated)."""
        P = link_points(self.m, Q, self.base_T)
        ws = np.minimum(P - self.box_lo, self.box_hi - P).min(axis=(1, 2))
        if presenter_xy is None:
            return np.full(P.shape[0], np.inf), ws
        d = np.linalg.norm(P[:, :, :2] - np.asarray(presenter_xy, float)[:2], axis=2).min(axis=1)
        return d - self.radius, ws

    def check(self, q: np.ndarray, presenter_xy: np.ndarray | None = None) -> tuple[float, float]:
        ko, ws = self.clearances(np.asarray(q, float)[None], presenter_xy)
        return float(ko[0]), float(ws[0])

    def filter(self, q: np.ndarray, dq: np.ndarray, presenter_xy: np.ndarray | None = None, *,
               workspace: bool = True) -> GuardResult:
        """``dq`` scaled so that no link point enters the keep-out zone or leaves the box within the horizon.

        Allowed is a motion whose whole horizon is clear, or not getting worse where a clearance is
        already violated. ``workspace=False`` checks the keep-out only (a recovery move, planned to
        end inside the box, may pass poses where the box clearance dips on its way back). The largest allowed scale of ``dq`` is taken from a grid of 1/16 steps
        (batched forward kinematics: the full motion first, the smaller scales only when it is not
        allowed).
        """
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        scales = np.linspace(1.0, 0.0, 17)[:-1]  # 1, 15/16, …, 1/16
        steps = np.linspace(0.0, 1.0, 9)[1:] * self.horizon_s
        Q = q[None, None] + (scales[:, None, None] * steps[None, :, None]) * dq[None, None]
        Q = self.m.clamp(Q.reshape(-1, self.m.dof)).reshape(len(scales), len(steps), self.m.dof)
        # the pose now and the full motion's horizon first (one batched forward kinematics): the
        # usual case, clear, needs no other scale
        ko, ws = self.clearances(np.concatenate([q[None], Q[0]]), presenter_xy)
        ko0, ws0 = ko[:1], ws[:1]
        clearance = float(ko0[0] + self.radius) if presenter_xy is not None else math.inf

        def allowed(ko: np.ndarray, ws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ko_ok = np.all((ko >= 0) | (ko >= ko0[0] - 1e-9), axis=-1)
            ws_ok = np.all((ws >= 0) | (ws >= ws0[0] - 1e-9), axis=-1) | (not workspace)
            return ko_ok, ws_ok

        ko_ok, ws_ok = allowed(ko[1:], ws[1:])
        if ko_ok and ws_ok:
            return GuardResult(dq, 1.0, "", clearance)
        reason = "keep-out" if not ko_ok else "workspace"
        ko, ws = self.clearances(Q[1:].reshape(-1, self.m.dof), presenter_xy)
        ko_ok, ws_ok = allowed(ko.reshape(len(scales) - 1, len(steps)), ws.reshape(len(scales) - 1, len(steps)))
        good = np.flatnonzero(ko_ok & ws_ok) + 1
        # the first allowed scale from the top (larger scales reach further, so are checked first)
        s = float(scales[good[0]]) if good.size else 0.0
        return GuardResult(dq * s, s, reason, clearance)
