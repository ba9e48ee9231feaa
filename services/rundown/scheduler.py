"""Scene switching along the run-down: a pure state machine (paper Sec. III-F, last paragraph).

The paper asks that the robots "react intuitively to a switch from one scene to the other ...
automatically, with almost no need for human intervention". This module decides *what* goes on
air and tracks *how* each camera gets there; the service wraps it with Zenoh and SQLite.

- takes: next / previous / a scene by id (of the loaded run-down or another one), manual or
  timed (a scene with ``duration_s`` advances itself ``duration_s`` after its take);
- each take gets a new, monotonically increasing ``take_id``; the controllers acknowledge with
  ``ControllerState(scene_id, settle)``; per camera the scheduler keeps switching -> settled |
  failed (controller failure, e-stop during the move, or no settle within
  ``transition_s + settle_timeout_s``);
- a take is refused, with the reason, while a robot of the target scene is in e-stop, and a timed
  auto-advance waits until the e-stop is cleared (refused once in the log, not once per tick).

Departures from the paper (which leaves the mechanism open): a new take while cameras are still
switching supersedes the previous take (newsroom practice: the operator's latest take wins);
takes are serialized by the caller (the service holds one lock around every call here).

Pure: no clock reads (``now`` is an argument), no I/O. Every call returns a :class:`Step` with
the ActiveScene to publish (if any), the events to emit and the switch-log rows to append.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from middleware import schemas
from .model import Rundown

__all__ = ["Scheduler", "Step", "Note", "LogRow", "CameraProgress"]

Code = Literal["ok", "invalid", "not_found", "conflict"]
TakeAction = Literal["next", "previous", "scene"]


@dataclass(frozen=True)
class Note:
    """An event for the service to publish (schemas.Event kind/reason/camera/robot)."""

    kind: str  # take | take_refused | settle | failed | superseded | load | resume
    reason: str
    camera: str | None = None
    robot: str | None = None
    latency_ms: float | None = None
    data: dict = field(default_factory=dict)


@dataclass(frozen=True)
class LogRow:
    """One row of the append-only switch log."""

    wall_time: float
    take_id: int | None
    rundown_id: str | None
    scene_id: str | None
    from_scene_id: str | None
    trigger: str  # manual | auto | resume
    outcome: str  # taken | refused | settled | failed | superseded
    reason: str = ""
    camera: str | None = None
    settle_s: float | None = None
    requested_by: str = ""


@dataclass
class Step:
    ok: bool = True
    code: Code = "ok"
    reason: str = ""
    active: schemas.ActiveScene | None = None  # a new take to persist, then publish
    notes: list[Note] = field(default_factory=list)
    log: list[LogRow] = field(default_factory=list)

    def extend(self, other: "Step") -> "Step":
        self.notes += other.notes
        self.log += other.log
        if other.active is not None:
            self.active = other.active
        return self

    @property
    def changed(self) -> bool:
        return bool(self.active is not None or self.notes or self.log)


@dataclass
class CameraProgress:
    camera: str
    robot: str
    state: Literal["switching", "settled", "failed"]
    taken_wall: float
    deadline: float
    acked: bool = False
    settle_s: float | None = None
    reason: str = ""
    last_seen: str = ""  # the controller's last mode/phase, for the timeout reason

    def msg(self) -> schemas.CameraSettle:
        return schemas.CameraSettle(robot=self.robot, state=self.state, acked=self.acked,
                                    settle_s=self.settle_s, reason=self.reason)


class Scheduler:
    """Run-down switching state; every method takes ``now`` (wall seconds) and returns a Step."""

    def __init__(self, camera_robot: dict[str, str], settle_timeout_s: float = 8.0):
        if settle_timeout_s <= 0:
            raise ValueError("settle_timeout_s must be > 0")
        self.camera_robot = dict(camera_robot)
        self.settle_timeout_s = float(settle_timeout_s)
        self.rundown: Rundown | None = None  # the loaded run-down
        self.on_air: schemas.ActiveScene | None = None
        self.cameras: dict[str, CameraProgress] = {}
        self.estop: dict[str, bool] = {}  # robot -> latched e-stop, from ControllerState
        self.last_take_id = 0
        self._auto_refused_take: int | None = None  # take_id whose auto-advance was refused once
        self._resumed_due: tuple[int, float] | None = None  # (take_id, re-armed auto-advance time)

    # ------------------------------------------------------------------ queries
    def position(self, rd: Rundown | None = None) -> int | None:
        """Index of the scene on air inside ``rd`` (default: the loaded run-down), or None."""
        rd = rd or self.rundown
        if rd is None or self.on_air is None or self.on_air.rundown_id != rd.id:
            return None
        return rd.index_of(self.on_air.scene_id)

    def _target(self, rd: Rundown, action: TakeAction, scene_id: str | None) -> tuple[int | None, Code, str]:
        pos = self.position(rd)
        n = len(rd.scenes)
        if action == "next":
            if pos is None:
                return 0, "ok", ""
            if pos + 1 < n:
                return pos + 1, "ok", ""
            if rd.loop:
                return 0, "ok", ""
            return None, "conflict", f"scene {rd.scenes[pos].id!r} is the last of run-down {rd.id!r}"
        if action == "previous":
            if pos is None:
                return None, "conflict", f"no scene of run-down {rd.id!r} is on air, so there is no previous one"
            if pos == 0:
                return None, "conflict", f"scene {rd.scenes[0].id!r} is the first of run-down {rd.id!r}"
            return pos - 1, "ok", ""
        if action == "scene":
            if not scene_id:
                return None, "invalid", "take 'scene' needs a scene_id"
            idx = rd.index_of(scene_id)
            if idx is None:
                return None, "not_found", f"run-down {rd.id!r} has no scene {scene_id!r}"
            return idx, "ok", ""
        return None, "invalid", f"unknown take action {action!r} (next | previous | scene)"

    def neighbours(self) -> tuple[str | None, str | None]:
        """(next, previous) scene ids of the loaded run-down as a take would pick them."""
        rd = self.rundown
        if rd is None:
            return None, None
        nxt, _, _ = self._target(rd, "next", None)
        prev, _, _ = self._target(rd, "previous", None)
        return (rd.scenes[nxt].id if nxt is not None else None,
                rd.scenes[prev].id if prev is not None else None)

    def auto_advance_wall(self) -> float | None:
        pos = self.position()
        if pos is None or self.rundown is None or self.on_air is None:
            return None
        scene = self.rundown.scenes[pos]
        if scene.duration_s is None or (pos + 1 >= len(self.rundown.scenes) and not self.rundown.loop):
            return None
        if self._resumed_due is not None and self._resumed_due[0] == self.on_air.take_id:
            return self._resumed_due[1]
        return self.on_air.taken_wall + scene.duration_s

    def estopped(self) -> list[str]:
        return sorted(r for r, e in self.estop.items() if e)

    def state(self, service: str, now: float) -> schemas.RundownState:
        nxt, prev = self.neighbours()
        return schemas.RundownState(
            service=service, wall_time=now, rundown_id=self.rundown.id if self.rundown else None,
            on_air=self.on_air, next_scene_id=nxt, previous_scene_id=prev,
            auto_advance_wall=self.auto_advance_wall(),
            cameras={c: p.msg() for c, p in self.cameras.items()}, estop=self.estopped())

    # ------------------------------------------------------------------ run-down changes
    def load(self, rd: Rundown, now: float) -> Step:
        """Make ``rd`` the loaded run-down; nothing moves until the next take."""
        self.rundown = rd
        self._auto_refused_take = None
        return Step(notes=[Note("load", f"run-down {rd.id!r} loaded ({len(rd.scenes)} scenes)",
                                data={"rundown_id": rd.id})])

    def replaced(self, rd: Rundown) -> None:
        """A new revision of a stored run-down; the loaded one follows it (scene on air untouched)."""
        if self.rundown is not None and self.rundown.id == rd.id:
            self.rundown = rd

    def in_use(self, rundown_id: str) -> bool:
        return ((self.rundown is not None and self.rundown.id == rundown_id)
                or (self.on_air is not None and self.on_air.rundown_id == rundown_id))

    # ------------------------------------------------------------------ takes
    def take(self, action: TakeAction, now: float, scene_id: str | None = None, rundown: Rundown | None = None,
             trigger: str = "manual", requested_by: str = "") -> Step:
        rd = rundown or self.rundown
        from_scene = self.on_air.scene_id if self.on_air else None
        if rd is None:
            return Step(False, "conflict", "no run-down is loaded; load one or name rundown_id in the take")

        def refuse(code: Code, reason: str, target: str | None) -> Step:
            row = LogRow(now, None, rd.id, target, from_scene, trigger, "refused", reason, requested_by=requested_by)
            return Step(False, code, reason, notes=[Note("take_refused", reason, data={"rundown_id": rd.id})],
                        log=[row])

        idx, code, reason = self._target(rd, action, scene_id)
        if idx is None:
            return refuse(code, reason, scene_id)
        scene = rd.scenes[idx]
        stopped = [(self.camera_robot.get(cam, ""), cam) for cam in scene.cameras
                   if self.estop.get(self.camera_robot.get(cam, ""), False)]
        if stopped:
            who = ", ".join(f"robot {r!r} (camera {c!r})" for r, c in stopped)
            return refuse("conflict", f"e-stop: {who} latched in e-stop; reset it before taking scene {scene.id!r}",
                          scene.id)

        step = Step()
        for p in self.cameras.values():
            if p.state == "switching" and self.on_air is not None:
                step.log.append(LogRow(now, self.on_air.take_id, self.on_air.rundown_id, self.on_air.scene_id,
                                       None, trigger, "superseded", f"take of {scene.id!r} before settling",
                                       camera=p.camera))
                step.notes.append(Note("superseded", f"camera {p.camera} had not settled on "
                                       f"{self.on_air.scene_id!r}", camera=p.camera, robot=p.robot or None))
        self.last_take_id += 1
        active = schemas.ActiveScene(
            rundown_id=rd.id, scene_id=scene.id, scene_name=scene.name, index=idx, take_id=self.last_take_id,
            taken_wall=now, transition_s=scene.transition_s,
            cameras={cam: s.to_msg() for cam, s in scene.cameras.items()})
        self.rundown = rd
        self.on_air = active
        self._auto_refused_take = None
        deadline = now + scene.transition_s + self.settle_timeout_s
        self.cameras = {cam: CameraProgress(cam, self.camera_robot.get(cam, ""), "switching", now, deadline)
                        for cam in scene.cameras}
        step.active = active
        step.log.append(LogRow(now, active.take_id, rd.id, scene.id, from_scene, trigger, "taken",
                               requested_by=requested_by))
        step.notes.append(Note("take", f"{trigger} take of scene {scene.id!r} ({idx + 1}/{len(rd.scenes)}) "
                                       f"of run-down {rd.id!r}",
                               data={"rundown_id": rd.id, "scene_id": scene.id, "take_id": active.take_id,
                                     "index": idx, "trigger": trigger}))
        return step

    # ------------------------------------------------------------------ acknowledgements and time
    def on_controller_state(self, cs: schemas.ControllerState, now: float) -> Step:
        step = Step()
        self.estop[cs.robot] = bool(cs.estop)
        if cs.camera and cs.robot:
            self.camera_robot.setdefault(cs.camera, cs.robot)  # learn cameras the studio config did not map
        p = self.cameras.get(cs.camera)
        if p is None or p.state != "switching" or self.on_air is None:
            return step
        if not p.robot:
            p.robot = cs.robot
        p.last_seen = f"mode {cs.mode}, phase {cs.phase}, settle {cs.settle}"
        if cs.estop:
            return self._resolve(p, "failed", now, f"robot {cs.robot!r} in e-stop during the switch")
        if cs.scene_id != self.on_air.scene_id:
            return step  # the controller has not picked the take up yet
        if cs.wall_time < p.taken_wall and not p.acked:
            return step  # a state from before this take (the same scene taken again)
        if cs.settle == "switching":
            p.acked = True
        elif cs.settle == "settled":
            return self._resolve(p, "settled", now, "", settle_s=max(0.0, cs.wall_time - p.taken_wall))
        elif cs.settle == "failed":
            return self._resolve(p, "failed", now, f"controller {cs.robot!r} reported failed ({p.last_seen})")
        return step

    def _resolve(self, p: CameraProgress, state: Literal["settled", "failed"], now: float, reason: str,
                 settle_s: float | None = None) -> Step:
        assert self.on_air is not None
        p.state, p.reason, p.settle_s = state, reason, settle_s
        a = self.on_air
        row = LogRow(now, a.take_id, a.rundown_id, a.scene_id, None, "ack", state, reason, camera=p.camera,
                     settle_s=settle_s)
        if state == "settled":
            note = Note("settle", f"camera {p.camera} settled on scene {a.scene_id!r} in {settle_s:.2f} s",
                        camera=p.camera, robot=p.robot or None, latency_ms=(settle_s or 0.0) * 1000.0,
                        data={"scene_id": a.scene_id, "take_id": a.take_id})
        else:
            note = Note("failed", f"camera {p.camera} failed to settle on scene {a.scene_id!r}: {reason}",
                        camera=p.camera, robot=p.robot or None, data={"scene_id": a.scene_id, "take_id": a.take_id})
        return Step(notes=[note], log=[row])

    def tick(self, now: float) -> Step:
        """Settle timeouts and the timed auto-advance."""
        step = Step()
        for p in self.cameras.values():
            if p.state == "switching" and now >= p.deadline:
                seen = p.last_seen or "no controller state for this camera"
                step.extend(self._resolve(p, "failed", now, f"no settle within {p.deadline - p.taken_wall:.1f} s "
                                                            f"({'acknowledged' if p.acked else 'never acknowledged'}; "
                                                            f"{seen})"))
        due = self.auto_advance_wall()
        if due is not None and now >= due and self.on_air is not None:
            take_id = self.on_air.take_id
            took = self.take("next", now, trigger="auto")
            if took.ok:
                step.extend(took)
            elif self._auto_refused_take != take_id:
                self._auto_refused_take = take_id  # log the refusal once; retry every tick
                step.extend(took)
        return step

    # ------------------------------------------------------------------ restart
    def resume(self, active: schemas.ActiveScene, last_take_id: int, outcomes: dict[str, LogRow], now: float,
               rundown: Rundown | None) -> Step:
        """Restore the scene on air after a restart; the caller re-publishes ``active`` unchanged.

        ``outcomes`` holds the last logged settle outcome per camera of ``active.take_id``;
        unresolved cameras go on switching with a fresh timeout so live acks can settle them.
        A timed scene keeps its schedule if that is still ahead; if the outage outlasted it, the
        scene gets its full duration again from ``now`` -- a restart never moves a robot by itself.
        """
        self.on_air = active
        self.last_take_id = max(last_take_id, active.take_id)
        if rundown is not None:
            self.rundown = rundown
        self._resumed_due = None
        pos = self.position()
        if pos is not None and self.rundown is not None:
            dur = self.rundown.scenes[pos].duration_s
            if dur is not None and active.taken_wall + dur <= now:
                self._resumed_due = (active.take_id, now + dur)
        self.cameras = {}
        for cam in active.cameras:
            row = outcomes.get(cam)
            p = CameraProgress(cam, self.camera_robot.get(cam, ""), "switching", active.taken_wall,
                               max(active.taken_wall + active.transition_s + self.settle_timeout_s,
                                   now + self.settle_timeout_s))
            if row is not None and row.outcome in ("settled", "failed"):
                p = replace(p, state=row.outcome, settle_s=row.settle_s, reason=row.reason, acked=True)
            self.cameras[cam] = p
        return Step(notes=[Note("resume", f"resumed scene {active.scene_id!r} of run-down {active.rundown_id!r} "
                                          f"(take {active.take_id}) without a new take",
                                data={"scene_id": active.scene_id, "take_id": active.take_id})],
                    log=[LogRow(now, active.take_id, active.rundown_id, active.scene_id, None, "resume", "resumed")])
