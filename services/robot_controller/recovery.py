"""Recovery of a robot parked outside its safe envelope: a slow joint-space move back into the
workspace box (and out of the keep-out zone), planned before any look-at from there; and the
look move, the same planned joint-space path on to a pose that already looks at the target.

A robot can be parked anywhere within its joint limits: turned away from the set, folded, with its
camera outside the controller's workspace box. A look-at from there is a pose the motion guard
refuses, so start-up has no way back by the camera's own axes. The recovery moves in joint space
instead, towards the model's home pose (the studio's designed pose: camera level, looking along
the base's +x), which this module plans and checks; the controller executes it (service.py).

Plan (pure: no clock, no I/O):

- target: the home pose, each joint taken by its nearest equivalent within the limits (a joint
  with more than a full turn of travel reaches the same camera pose a turn away); or a given
  ``target`` (the controller's look pose: the camera already on the look-at target, inside the
  box and clear of the keep-out), so the look-at after the recovery has nothing left to turn;
- candidate paths, piecewise linear in joint space: straight to the target; the arm's other joints
  first, then joint 1 (fold, then swing); joint 1 first, then the others; shoulder and elbow, then
  the wrist, then joint 1 (and the wrist first); through the upright arm (shoulder and elbow at
  zero, the most compact pose) and then home; any one joint first, then the others;
- every candidate is sampled at most ``step_rad`` apart on every joint and checked with the motion
  guard's link points (safety.MotionGuard.clearances): the keep-out clearance never below zero,
  or never worse than at the start where the start is inside the keep-out; the workspace
  clearance never worse than at the start, and inside the box (``margin_m``) at the end;
- with ``stop="inside"`` a path ends at its first sample that is inside the box by ``margin_m``
  and clear of the keep-out (the nearest configuration inside the workspace along that path), so a
  robot only a little outside does not swing all the way home; ``stop="home"`` goes all the way;
- of the valid candidates the fastest one is taken (ties: the larger smallest keep-out clearance);
- timing: every segment at the recovery speed, per joint ``speed_fraction`` × the controller's
  speed cap (the e-stop cap: safety.estop_speed_cap), all joints in sync along the straight
  segment (the slowest joint sets the segment's duration); with ``look_speed`` the path is split
  at its first sample inside the box by ``margin_m`` (``inside_index``): the recovery proper
  (outside the box) stays at the recovery speed, the rest (inside the box, where every motion may
  use the controller's speed cap) runs at ``look_speed``, without a stop in between. A start
  already inside the box is all look move (``reason`` "").

No candidate valid: :class:`RecoveryError` (the controller refuses with the code of why the robot
needed recovering).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .safety import MotionGuard, SafetyError

__all__ = ["RecoveryError", "RecoveryPlan", "needs_recovery", "plan_recovery", "home_equivalent"]

Stop = Literal["inside", "home"]


class RecoveryError(SafetyError):
    """No recovery path that keeps out of the keep-out zone and ends inside the workspace."""


@dataclass(frozen=True)
class RecoveryPlan:
    waypoints: np.ndarray  # (K, dof): the start, then each corner of the path, the target last
    durations: np.ndarray  # (K-1,) seconds per segment at ``speed``
    speed: np.ndarray  # (dof,) rad/s: the recovery speed per joint (the cap of every segment)
    reason: str  # "outside_workspace" | "keepout": why the robot needed recovering ("" it did not)
    path: str  # which candidate (``_candidates``): "direct", "fold_then_swing", …
    min_keepout_m: float  # smallest keep-out clearance along the path (inf without a presenter)
    end_workspace_m: float  # workspace clearance at the target
    # the waypoint at which the path is back inside the box (the recovery proper ends there; the
    # segments after it run at the look speed)
    inside_index: int = -1
    segment_speed: np.ndarray | None = None  # (K-1, dof) rad/s per segment; None: ``speed`` for all

    @property
    def target(self) -> np.ndarray:
        return self.waypoints[-1]

    @property
    def duration_s(self) -> float:
        return float(self.durations.sum())

    @property
    def inside_s(self) -> float:
        """Time from the start until the path is back inside the box (the slow part)."""
        return float(self.durations[:self.inside_index % len(self.waypoints)].sum())

    def speed_of(self, segment: int) -> np.ndarray:
        """Per-joint speed cap of segment ``segment`` (0-based: from waypoint k to k+1)."""
        return self.speed if self.segment_speed is None else self.segment_speed[segment]

    def samples(self, step_rad: float = math.radians(1.0)) -> tuple[np.ndarray, np.ndarray]:
        """(times (N,), joints (N, dof)) along the path, at most ``step_rad`` apart on every joint."""
        ts, qs, t0 = [0.0], [self.waypoints[0]], 0.0
        for a, b, dur in zip(self.waypoints[:-1], self.waypoints[1:], self.durations):
            n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / step_rad)))
            s = np.linspace(0.0, 1.0, n + 1)[1:]
            qs.extend(a + s[:, None] * (b - a))
            ts.extend(t0 + s * dur)
            t0 += float(dur)
        return np.asarray(ts), np.asarray(qs)


def needs_recovery(guard: MotionGuard, q: np.ndarray, presenter_xy: np.ndarray | None) -> str | None:
    """Why the pose ``q`` needs a recovery first: "keepout", "outside_workspace", or None."""
    ko, ws = guard.check(q, presenter_xy)
    if ko < 0:
        return "keepout"
    if ws < 0:
        return "outside_workspace"
    return None


def home_equivalent(lower: np.ndarray, upper: np.ndarray, home: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Per joint, the angle home + k·2π within [lower, upper] nearest to ``q0`` (the same camera pose
    a turn away where the joint has the travel for it); home itself where no other fits."""
    out = np.clip(np.asarray(home, float), lower, upper)
    for j in range(out.size):
        for k in (-2, -1, 1, 2):
            c = home[j] + 2.0 * math.pi * k
            if lower[j] <= c <= upper[j] and abs(c - q0[j]) < abs(out[j] - q0[j]):
                out[j] = c
    return out


def _staged(q0: np.ndarray, target: np.ndarray, stages: tuple[tuple[int, ...], ...]) -> list[np.ndarray]:
    """Corners that bring the joints of each stage to their target in turn (the rest last)."""
    corners, q = [q0], q0.copy()
    for joints in stages:
        q = q.copy()
        q[list(joints)] = target[list(joints)]
        corners.append(q)
    if not np.array_equal(corners[-1], target):
        corners.append(target)
    return corners


def _candidates(q0: np.ndarray, target: np.ndarray) -> dict[str, list[np.ndarray]]:
    wrist = tuple(range(3, q0.size))
    cand = {"direct": [q0, target],
            "fold_then_swing": _staged(q0, target, (tuple(range(1, q0.size)),)),
            "swing_then_fold": _staged(q0, target, ((0,),)),
            "arm_wrist_swing": _staged(q0, target, ((1, 2), wrist)),
            "wrist_arm_swing": _staged(q0, target, (wrist, (1, 2)))}
    # through the upright arm (shoulder and elbow at the zero pose, the most compact): a retract
    # for an arm reaching out of the box
    up = q0.copy()
    up[1:3] = 0.0
    cand["upright_then_home"] = [q0, up, target]
    for j in range(q0.size):  # one joint home first (the one whose motion leads back in), then the rest
        cand[f"joint{j + 1}_first"] = _staged(q0, target, ((j,),))
    return cand


def _dense(corners: list[np.ndarray], step_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples along the corners (N, dof) and the index of the corner each sample ends a segment at."""
    qs, seg = [corners[0]], [0]
    for i, (a, b) in enumerate(zip(corners[:-1], corners[1:])):
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / step_rad)))
        s = np.linspace(0.0, 1.0, n + 1)[1:]
        qs.extend(a + s[:, None] * (b - a))
        seg.extend([i + 1] * n)
    return np.asarray(qs), np.asarray(seg)


def _timed(corners: list[np.ndarray], speeds: np.ndarray) -> np.ndarray:
    return np.array([float(np.max(np.abs(b - a) / v)) for a, b, v in zip(corners[:-1], corners[1:], speeds)])


def _speed_arg(v, dof: int, name: str) -> np.ndarray:
    v = np.asarray(v, float)
    if v.shape != (dof,) or np.any(v <= 0):
        raise RecoveryError(f"recovery: {name} needs {dof} positive values, got {v}")
    return v


def plan_recovery(guard: MotionGuard, q0: np.ndarray, presenter_xy: np.ndarray | None, speed: np.ndarray, *,
                  stop: Stop = "inside", margin_m: float = 0.1, step_rad: float = math.radians(1.0),
                  target: np.ndarray | None = None, look_speed: np.ndarray | None = None) -> RecoveryPlan:
    """The recovery from ``q0`` (module docstring); raises :class:`RecoveryError` when none is valid.
    ``target`` replaces the home pose (``stop="home"`` then goes all the way to it); ``look_speed``
    times the part of the path inside the box."""
    m = guard.m
    q0 = np.asarray(q0, float)
    if q0.shape != (m.dof,) or not m.within_limits(q0, tol=1e-6):
        raise RecoveryError(f"recovery: start {np.degrees(q0).round(1).tolist()} deg is not within the joint limits")
    speed = _speed_arg(speed, m.dof, "speed")
    fast = speed if look_speed is None else _speed_arg(look_speed, m.dof, "look_speed")
    reason = needs_recovery(guard, q0, presenter_xy) or ("" if target is not None else "outside_workspace")
    if target is None:
        target = home_equivalent(m.lower, m.upper, m.home_q, q0)
    else:
        target = np.asarray(target, float)
        if target.shape != (m.dof,) or not m.within_limits(target, tol=1e-6):
            raise RecoveryError(f"recovery: target {np.degrees(target).round(1).tolist()} deg is not within the "
                                f"joint limits")
    ko0, ws0 = guard.check(q0, presenter_xy)
    best: RecoveryPlan | None = None
    tried = []
    cands = _candidates(q0, target)
    dense = [_dense(corners, step_rad) for corners in cands.values()]
    # every candidate's samples through the guard at once (one batched forward-kinematics call)
    ko_all, ws_all = guard.clearances(np.concatenate([Q for Q, _ in dense]), presenter_xy)
    cuts = np.cumsum([0] + [len(Q) for Q, _ in dense])
    for (name, corners), (Q, seg), a, b in zip(cands.items(), dense, cuts[:-1], cuts[1:]):
        ko, ws = ko_all[a:b], ws_all[a:b]
        # keep-out: clear everywhere, or (from a start inside it) never closer than at the start
        bad_ko = (ko < 0) & (ko < ko0 - 1e-9)
        bad_ws = ws < min(ws0, 0.0) - 1e-9
        end = len(Q) - 1
        inside = np.flatnonzero((ws >= margin_m) & (ko >= 0))
        first_in = int(inside[0]) if inside.size else end
        if stop == "inside":
            end = first_in
        if np.any(bad_ko[:end + 1]) or np.any(bad_ws[:end + 1]) or ws[end] < margin_m or ko[end] < 0:
            tried.append(f"{name}: " + ("keep-out" if np.any(bad_ko[:end + 1]) else "workspace"))
            continue
        # corners up to the first sample inside the box, that sample, then the corners after it
        kept = [c for c in corners[:int(seg[first_in])]] + [Q[first_in]]
        n_in = len(kept) - 1
        if end > first_in:
            kept += [c for c in corners[int(seg[first_in]):int(seg[end])]] + [Q[end]]
        pts, idx = [kept[0]], 0
        for i, c in enumerate(kept[1:], start=1):
            if np.max(np.abs(c - pts[-1])) > 1e-12:
                pts.append(c)
            if i == n_in:
                idx = len(pts) - 1
        if len(pts) < 2:
            pts, idx = [q0, q0], 1
        speeds = np.array([speed if k < idx else fast for k in range(len(pts) - 1)])
        plan = RecoveryPlan(np.asarray(pts), _timed(pts, speeds), speed.copy(), reason, name,
                            float(np.min(ko[:end + 1])), float(ws[end]), idx, speeds)
        if best is None or (plan.duration_s, -plan.min_keepout_m) < (best.duration_s, -best.min_keepout_m):
            best = plan
    if best is None:
        raise RecoveryError(f"no recovery path from {np.degrees(q0).round(1).tolist()} deg: " + "; ".join(tried))
    return best
