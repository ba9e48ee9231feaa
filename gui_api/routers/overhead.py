"""The overhead stereo tracker (paper Sec. III-D): its latest 3D track and start/stop/re-init."""
from __future__ import annotations

import time

from fastapi import APIRouter, Depends

from middleware import keys, schemas

from ..auth import Auth
from ..bridge import Bridge
from ..errors import AUTH_ERRORS, ERRORS, unavailable
from ..models import Accepted, OverheadBody
from .common import get_bridge, plain, stamped

router = APIRouter(prefix="/overhead", tags=["overhead"], responses=ERRORS)


@router.get("/track", summary="The latest 3D presenter position (world frame, metres)")
def track(bridge: Bridge = Depends(get_bridge)) -> dict:
    name = bridge.target("overhead_tracker")
    t = bridge.track3d()
    if not bridge.alive(name):
        raise unavailable(f"overhead tracker {name!r} is not alive")
    if t is None:
        raise unavailable(f"overhead tracker {name!r} has published no track yet")
    return stamped(t, time.monotonic())


@router.post("/tracking", status_code=202, dependencies=[Auth], responses=AUTH_ERRORS,
             summary="Start, stop or re-initialize the overhead tracker, or learn the reference histogram")
def tracking(body: OverheadBody, bridge: Bridge = Depends(get_bridge)) -> Accepted:
    name = bridge.require("overhead_tracker")
    cmd = schemas.OverheadCommand(action=body.action, reason=body.reason or "operator REST")
    bridge.put(keys.OVERHEAD_COMMAND, cmd)
    return Accepted(sent=True, target=name, key=keys.OVERHEAD_COMMAND, command=plain(cmd))
