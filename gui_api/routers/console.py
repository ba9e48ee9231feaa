"""GET /console: everything the operator console (gui_api/static) draws, in one read.

Per camera: the latest Track2D with the tracker's omega contour posed at it (pixels of the
track's ``width`` x ``height`` image; the page scales them to its canvas), the handover's camera state and
the ROI in force. Per robot: the controller's mode, e-stop, watchdog, phase, settle state and
framing error, the lens (zoom, focus) and whether the robot is moving. And the scene on air.
All of it comes from the bridge's caches: no Zenoh round trip, cheap to poll several times a second.
"""
from __future__ import annotations

import time

import msgspec
import numpy as np
from fastapi import APIRouter, Depends

from .. import preview
from ..bridge import Bridge
from .cameras import _roi_view
from .common import get_bridge, stamped

router = APIRouter(tags=["console"])
CONTOUR_DECIMALS = 1  # a tenth of a pixel: finer than the canvas draws, short JSON
STILL_QD = 1e-3  # rad/s: every joint slower than this is a robot standing still


def controller_status(cs) -> str:
    """One word for the operator: e-stop > hold / overhead (watchdog) > manual > the settle state."""
    if cs is None:
        return "unknown"
    if cs.estop:
        return "e-stop"
    if cs.watchdog == "holding":
        return "hold"
    if cs.watchdog == "overhead" and cs.mode == "auto":
        return "overhead"  # the 2D track is lost: the camera follows the overhead estimate
    if cs.mode == "manual":
        return "manual"
    return cs.settle


def _camera(bridge: Bridge, cam: str, now: float) -> dict:
    tracker = bridge.target("person_tracker", camera=cam)
    t = bridge.track(cam)
    track = stamped(t, now)
    contour = None
    if t is not None:
        track.pop("covariance", None)
        pts = preview.contour(t.msg, t.msg.width, t.msg.height)
        if pts is not None:
            contour = np.round(pts, CONTOUR_DECIMALS).tolist()
    cst = bridge.camera_state(cam)
    return {"id": cam, "robot": bridge.cameras[cam], "tracker": tracker, "tracker_alive": bridge.alive(tracker),
            "track": track, "contour": contour, "state": stamped(cst, now), "roi": _roi_view(bridge, cam)}


def _robot(bridge: Bridge, robot_id: str, now: float) -> dict:
    ctrl = bridge.target("robot_controller", robot=robot_id)
    cs, rs = bridge.controller_state(robot_id), bridge.robot_state(robot_id)
    c, r = (cs.msg if cs else None), (rs.msg if rs else None)
    return {"id": robot_id, "camera": bridge.robots[robot_id].camera.id, "controller": ctrl,
            "controller_alive": bridge.alive(ctrl), "status": controller_status(c),
            "mode": c.mode if c else None, "estop": c.estop if c else None,
            "watchdog": c.watchdog if c else None, "phase": c.phase if c else None,
            "settle": c.settle if c else None, "scene_id": c.scene_id if c else None,
            "framing_error": c.framing_error if c else None, "height_error": c.height_error if c else None,
            "controller_age_s": round(now - cs.received, 4) if cs else None,
            "zoom_hfov_deg": r.zoom_hfov_deg if r else None, "focus_m": r.focus_m if r else None,
            "moving": bool(np.max(np.abs(r.qd)) >= STILL_QD) if r is not None and r.qd else None,
            "state_age_s": round(now - rs.received, 4) if rs else None}


@router.get("/console", summary="The operator console's view: cameras with contours, robots, the scene on air")
def console(bridge: Bridge = Depends(get_bridge)) -> dict:
    now = time.monotonic()
    onair = bridge.onair_json()
    return {"cameras": [_camera(bridge, c, now) for c in sorted(bridge.cameras)],
            "robots": [_robot(bridge, r, now) for r in sorted(bridge.robots)],
            "rundown_alive": bridge.alive(bridge.target("rundown")),
            "onair": msgspec.json.decode(onair) if onair else None}
