"""Helpers shared by the routers: the bridge from the app state, msgspec structs as plain JSON."""
from __future__ import annotations

from typing import Any

import msgspec
from fastapi import Request

from ..bridge import Bridge, Stamped


async def get_bridge(request: Request) -> Bridge:
    """async on purpose: FastAPI runs a plain ``def`` dependency in a worker thread (a costly hop)."""
    return request.app.state.bridge


def plain(msg: Any) -> Any:
    """A message as JSON-ready builtins without the wire tag ``t``."""
    if msg is None:
        return None
    d = msgspec.to_builtins(msg)
    if isinstance(d, dict):
        d.pop("t", None)
    return d


def stamped(s: Stamped | None, now: float) -> dict[str, Any] | None:
    if s is None:
        return None
    return {**plain(s.msg), "age_s": round(now - s.received, 4)}
