"""GET /devices: live services (liveliness + heartbeat age), robots, cameras, trackers, overhead rig."""
from __future__ import annotations

import time

from fastapi import APIRouter, Depends

from ..bridge import Bridge
from .common import get_bridge

router = APIRouter(tags=["devices"])


@router.get("/devices", summary="Services, robots, cameras and trackers with presence and heartbeat age")
def devices(bridge: Bridge = Depends(get_bridge)) -> dict:
    now = time.monotonic()
    robots = []
    for r in bridge.studio.robots:
        ctrl = bridge.target("robot_controller", robot=r.id)
        st, cs = bridge.robot_state(r.id), bridge.controller_state(r.id)
        robots.append({"id": r.id, "model": r.model, "camera": r.camera.id, "controller": ctrl,
                       "controller_alive": bridge.alive(ctrl),
                       "state_age_s": round(now - st.received, 4) if st else None,
                       "mode": cs.msg.mode if cs else None, "estop": cs.msg.estop if cs else None})
    cameras = []
    for cam, robot in sorted(bridge.cameras.items()):
        tracker = bridge.target("person_tracker", camera=cam)
        tr, cst = bridge.track(cam), bridge.camera_state(cam)
        cameras.append({"id": cam, "robot": robot, "tracker": tracker, "tracker_alive": bridge.alive(tracker),
                        "track_status": tr.msg.status if tr else None,
                        "track_age_s": round(now - tr.received, 4) if tr else None,
                        "state": cst.msg.state if cst else None})
    overhead = bridge.target("overhead_tracker")
    t3 = bridge.track3d()
    return {"services": bridge.services(), "robots": robots, "cameras": cameras,
            "overhead": {"cameras": bridge.overhead_cameras, "tracker": overhead,
                         "tracker_alive": bridge.alive(overhead),
                         "track_status": t3.msg.status if t3 else None,
                         "track_age_s": round(now - t3.received, 4) if t3 else None}}
