"""GET /events: the studio's Events (loss, handover, take, settle, fault, restart …) as
Server-Sent Events. Each event carries its sequence number as the SSE ``id``; a reconnecting
client sends ``Last-Event-ID`` (or ``?since=``) and gets what it missed from the ring buffer."""
from __future__ import annotations

import asyncio
import time

import msgspec
from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import StreamingResponse

from ..bridge import Bridge
from ..errors import ERRORS
from .common import get_bridge, plain

router = APIRouter(tags=["events"], responses=ERRORS)
KEEPALIVE_S = 15.0


def _sse(seq: int, ev) -> bytes:
    return f"id: {seq}\nevent: {ev.kind}\ndata: ".encode() + msgspec.json.encode(plain(ev)) + b"\n\n"


@router.get("/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}, "description": "SSE stream"}},
            summary="Live studio events as Server-Sent Events")
async def events(request: Request,
                 kind: str | None = Query(None, max_length=400, pattern=r"^[a-z][a-z0-9_]*(,[a-z][a-z0-9_]*)*$",
                                          description="only these kinds, comma-separated (take,settle,loss)"),
                 source: str | None = Query(None, max_length=64, description="only events of this service"),
                 camera: str | None = Query(None, max_length=64),
                 since: int | None = Query(None, ge=0, description="replay buffered events after this id"),
                 limit: int | None = Query(None, ge=1, le=100000, description="close after this many events"),
                 timeout_s: float | None = Query(None, gt=0, le=86400, description="close after this long"),
                 last_event_id: str | None = Header(None, max_length=32),
                 bridge: Bridge = Depends(get_bridge)) -> StreamingResponse:
    if since is None and last_event_id and last_event_id.strip().isdigit():
        since = int(last_event_id.strip())
    kinds = set(kind.split(",")) if kind else None

    def wanted(ev) -> bool:
        return ((kinds is None or ev.kind in kinds) and (source is None or ev.source == source)
                and (camera is None or ev.camera == camera))

    loop = asyncio.get_running_loop()
    q = bridge.listen(loop)
    replay = bridge.events_since(since) if since is not None else []

    async def stream():
        sent, last = 0, since or 0
        end = time.monotonic() + timeout_s if timeout_s else None
        try:
            yield b": studio events\n\n"
            for seq, ev in replay:
                last = seq
                if wanted(ev):
                    yield _sse(seq, ev)
                    sent += 1
                    if limit is not None and sent >= limit:
                        return
            while True:
                wait = KEEPALIVE_S if end is None else min(KEEPALIVE_S, end - time.monotonic())
                if wait <= 0:
                    return
                try:
                    seq, ev = await asyncio.wait_for(q.get(), wait)
                except asyncio.TimeoutError:
                    if end is not None and time.monotonic() >= end:
                        return
                    if await request.is_disconnected():
                        return
                    yield b": keepalive\n\n"
                    continue
                if seq <= last or not wanted(ev):
                    continue
                last = seq
                yield _sse(seq, ev)
                sent += 1
                if limit is not None and sent >= limit:
                    return
        finally:
            bridge.unlisten(loop, q)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})
