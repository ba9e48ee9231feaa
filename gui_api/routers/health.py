"""GET /health: the API is up; how many services are alive; is the run-down service there."""
from __future__ import annotations

from fastapi import APIRouter, Depends

from ..bridge import Bridge
from .common import get_bridge

router = APIRouter(tags=["health"])


@router.get("/health", summary="API health and the studio services' presence")
def health(bridge: Bridge = Depends(get_bridge)) -> dict:
    services = bridge.services()
    return {"status": "ok", "api": bridge.svc.name, "zenoh_session": not bridge.svc.session.is_closed(),
            "services_alive": sum(1 for s in services if s["alive"]),
            "services_configured": sum(1 for s in services if s["configured"]),
            "rundown_alive": bridge.alive(bridge.target("rundown"))}
