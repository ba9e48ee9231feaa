"""Every Zenoh key expression of the studio, built under one versioned root.

No other module writes a literal key string. A breaking schema change bumps
``VERSION`` (a new root), so old and new services never decode each other.
"""
from __future__ import annotations

ROOT = "studio"
VERSION = "v1"
BASE = f"{ROOT}/{VERSION}"


def _seg(name: str) -> str:
    if not name or any(c in name for c in "/*$?#") or name.strip() != name:
        raise ValueError(f"invalid key segment {name!r}: must be non-empty, no '/', '*', '$', '?', '#'")
    return name


# --- presence and configuration --------------------------------------------
def alive(service: str) -> str:
    """Liveliness token of a running service."""
    return f"{BASE}/alive/{_seg(service)}"


ALIVE_ALL = f"{BASE}/alive/*"


def status(service: str) -> str:
    """Heartbeat ServiceStatus of a service."""
    return f"{BASE}/status/{_seg(service)}"


STATUS_ALL = f"{BASE}/status/*"


def config(part: str = "studio") -> str:
    """Queryable serving the studio config (``studio``) or one service's part."""
    return f"{BASE}/config/{_seg(part)}"


CONFIG_ALL = f"{BASE}/config/**"

EVENTS = f"{BASE}/events/*"


def event(source: str) -> str:
    """Events (loss, handover, fault, restart, take, …) published by ``source``."""
    return f"{BASE}/events/{_seg(source)}"


# --- cameras and trackers ---------------------------------------------------
def frame(camera: str) -> str:
    """Raw frames of a robot TV camera or an overhead camera."""
    return f"{BASE}/camera/{_seg(camera)}/frame"


FRAME_ALL = f"{BASE}/camera/*/frame"


def track2d(camera: str) -> str:
    return f"{BASE}/camera/{_seg(camera)}/track"


TRACK2D_ALL = f"{BASE}/camera/*/track"


def tracker_command(camera: str) -> str:
    """start / stop / redetect / init-from-pose for one camera's person tracker."""
    return f"{BASE}/camera/{_seg(camera)}/tracker/cmd"


def camera_state(camera: str) -> str:
    """Handover state of one camera: tracking / lost / searching / reinitializing."""
    return f"{BASE}/camera/{_seg(camera)}/state"


CAMERA_STATE_ALL = f"{BASE}/camera/*/state"

TRACK3D = f"{BASE}/overhead/track"
OVERHEAD_COMMAND = f"{BASE}/overhead/cmd"


# --- robots -----------------------------------------------------------------
def robot_state(robot: str) -> str:
    """Joint state at 250 Hz from the robot (sim or CS-8 bridge)."""
    return f"{BASE}/robot/{_seg(robot)}/state"


ROBOT_STATE_ALL = f"{BASE}/robot/*/state"


def robot_command(robot: str) -> str:
    """Joint setpoints, zoom and focus into the robot's low-level interface."""
    return f"{BASE}/robot/{_seg(robot)}/command"


def controller_command(robot: str) -> str:
    """Operator commands to a robot controller: e-stop, reset, mode, jog, goto."""
    return f"{BASE}/robot/{_seg(robot)}/control"


def controller_state(robot: str) -> str:
    """Controller status: mode, e-stop latch, watchdog, settle state."""
    return f"{BASE}/robot/{_seg(robot)}/controller"


CONTROLLER_STATE_ALL = f"{BASE}/robot/*/controller"


def camera_pose(robot: str) -> str:
    """The camera pose in SI units (the same pose FreeD carries)."""
    return f"{BASE}/robot/{_seg(robot)}/camera_pose"


# --- run-down ---------------------------------------------------------------
ACTIVE_SCENE = f"{BASE}/rundown/active"
RUNDOWN_COMMAND = f"{BASE}/rundown/cmd"  # queryable: take / load / list …
RUNDOWN_STATE = f"{BASE}/rundown/state"


def roi_override(camera: str) -> str:
    return f"{BASE}/camera/{_seg(camera)}/roi"


# --- simulator only ---------------------------------------------------------
def truth_presenter() -> str:
    """Ground truth 3D pose of the presenter. Never read by trackers or controllers."""
    return f"{BASE}/sim/truth/presenter"


def truth_camera(camera: str) -> str:
    """Ground truth reference pose (x, y, h, θ) and visible fraction in one camera."""
    return f"{BASE}/sim/truth/camera/{_seg(camera)}"


def lockstep_consumer(name: str) -> str:
    """Liveliness token of a consumer the lockstep clock waits for."""
    return f"{BASE}/sim/lockstep/consumer/{_seg(name)}"


LOCKSTEP_CONSUMER_ALL = f"{BASE}/sim/lockstep/consumer/*"


def lockstep_ack(name: str) -> str:
    return f"{BASE}/sim/lockstep/ack/{_seg(name)}"


LOCKSTEP_ACK_ALL = f"{BASE}/sim/lockstep/ack/*"
SIM_CONTROL = f"{BASE}/sim/control"


def last_segment(key: str) -> str:
    return str(key).rsplit("/", 1)[-1]


def segment(key: str, index: int) -> str:
    return str(key).split("/")[index]
