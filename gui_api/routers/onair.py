"""GET /onair: the scene on air with each camera's settle state, served from the bridge's cache
of the run-down state (no Zenoh round trip); POST /onair/take takes on the loaded run-down."""
from __future__ import annotations

from fastapi import APIRouter, Depends
from fastapi.responses import Response

from ..auth import Auth
from ..bridge import Bridge
from ..errors import AUTH_ERRORS, CONFLICT, ERRORS, unavailable
from ..models import OnAir, TakeBody, TakeResult
from .common import get_bridge
from .rundowns import do_take

router = APIRouter(prefix="/onair", tags=["onair"], responses=ERRORS)


@router.get("", response_class=Response, responses={200: {"model": OnAir}},
            summary="The scene on air and each camera's switching / settled / failed state")
async def onair(bridge: Bridge = Depends(get_bridge)) -> Response:
    body = bridge.onair_json()
    if not body or not bridge.alive(bridge.target("rundown")):
        raise unavailable(f"the run-down service {bridge.target('rundown')!r} is not alive")
    return Response(body, media_type="application/json")


@router.post("/take", dependencies=[Auth], responses={**AUTH_ERRORS, **CONFLICT},
             summary="Take on the loaded run-down: {action: next|previous} or {scene_id}")
def take(body: TakeBody | None = None, bridge: Bridge = Depends(get_bridge)) -> TakeResult:
    return do_take(bridge, body or TakeBody(), None)
