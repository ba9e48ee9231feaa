"""GET /metrics in the Prometheus text exposition format (0.0.4).

From the bridge: every service's liveliness, heartbeat age and the counters and gauges of its
ServiceStatus; per camera the tracker's likelihood, status and track rate; the overhead
tracker's likelihood; event counts per source and kind (losses, handovers, faults …) and recent
event latencies (e.g. settle); the run-down's take id and settle states; the API's own requests.
"""
from __future__ import annotations

import math
import time
from collections import defaultdict

from fastapi import APIRouter, Depends, Request
from fastapi.responses import PlainTextResponse

from ..bridge import Bridge
from .common import get_bridge

router = APIRouter(tags=["metrics"])
CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"


def _esc(v: object) -> str:
    return str(v).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _num(v: float) -> str:
    if v is None:
        return "NaN"
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float) and math.isinf(v):
        return "+Inf" if v > 0 else "-Inf"
    return repr(float(v)) if isinstance(v, float) else str(v)


class Exposition:
    def __init__(self) -> None:
        self.families: dict[str, tuple[str, str, list[str]]] = {}

    def add(self, name: str, mtype: str, help_: str, value: float, /, **labels: object) -> None:
        fam = self.families.setdefault(name, (mtype, help_, []))
        lab = ",".join(f'{k}="{_esc(v)}"' for k, v in labels.items())
        fam[2].append(f"{name}{{{lab}}} {_num(value)}" if lab else f"{name} {_num(value)}")

    def text(self) -> str:
        out = []
        for name, (mtype, help_, lines) in self.families.items():
            out += [f"# HELP {name} {help_}", f"# TYPE {name} {mtype}", *lines]
        return "\n".join(out) + "\n"


def _quantile(vals: list[float], q: float) -> float:
    s = sorted(vals)
    return s[min(len(s) - 1, int(round(q * (len(s) - 1))))]


def render(bridge: Bridge, api_stats: "RequestStats | None" = None) -> str:
    e = Exposition()
    now = time.monotonic()
    for s in bridge.services():
        e.add("studio_service_up", "gauge", "1 while the service's liveliness token is present", s["alive"],
              service=s["name"], kind=s["kind"])
        if s["heartbeat_age_s"] is not None:
            e.add("studio_service_heartbeat_age_seconds", "gauge", "seconds since the last ServiceStatus",
                  round(s["heartbeat_age_s"], 3), service=s["name"])
        for k, v in sorted(s["counters"].items()):
            e.add("studio_service_counter_total", "counter", "counters of the service's heartbeat", v,
                  service=s["name"], counter=k)
        for k, v in sorted(s["gauges"].items()):
            e.add("studio_service_gauge", "gauge", "gauges of the service's heartbeat (fps, latency …)", v,
                  service=s["name"], gauge=k)
    for cam, st in sorted(bridge.tracks().items()):
        t = st.msg
        e.add("studio_tracker_likelihood", "gauge", "likelihood of the latest 2D track", t.likelihood, camera=cam)
        e.add("studio_tracker_tracking", "gauge", "1 while the 2D tracker reports tracking",
              t.status == "tracking", camera=cam)
        e.add("studio_tracker_track_age_seconds", "gauge", "seconds since the latest 2D track",
              round(now - st.received, 3), camera=cam)
        e.add("studio_tracker_fps", "gauge", "2D tracks per second over the last seconds",
              round(bridge.track_rate(cam), 3), camera=cam)
    t3 = bridge.track3d()
    if t3 is not None:
        e.add("studio_overhead_likelihood", "gauge", "likelihood of the latest 3D track", t3.msg.likelihood)
        e.add("studio_overhead_tracking", "gauge", "1 while the overhead tracker reports tracking",
              t3.msg.status == "tracking")
    for (src, kind), n in sorted(bridge.event_counts.items()):
        e.add("studio_events_total", "counter", "events seen by the API since it started", n, source=src, kind=kind)
    for kind, vals in sorted(bridge.latency_ms.items()):
        if vals:
            for q in (0.5, 0.95, 0.99):
                e.add("studio_event_latency_ms", "summary", "latency carried by recent events (last 200)",
                      _quantile(vals, q), kind=kind, quantile=q)
    rs = bridge.rundown_state()
    if rs is not None and rs.on_air is not None:
        e.add("studio_rundown_take_id", "gauge", "take id of the scene on air", rs.on_air.take_id)
        for cam, c in sorted(rs.cameras.items()):
            e.add("studio_rundown_camera_settled", "gauge", "1 settled, 0 switching, -1 failed",
                  {"settled": 1, "switching": 0, "failed": -1}[c.state], camera=cam)
            if c.settle_s is not None:
                e.add("studio_rundown_settle_seconds", "gauge", "settle time of the latest take", c.settle_s,
                      camera=cam)
    if api_stats is not None:
        for (method, route, status), (n, total) in sorted(api_stats.snapshot().items()):
            e.add("studio_api_requests_total", "counter", "REST requests handled", n,
                  method=method, route=route, status=status)
            e.add("studio_api_request_seconds_sum", "counter", "time spent in REST requests", round(total, 6),
                  method=method, route=route, status=status)
    return e.text()


class RequestStats:
    """Counts and total durations of REST requests per (method, route, status)."""

    def __init__(self) -> None:
        self._d: dict[tuple[str, str, str], list[float]] = defaultdict(lambda: [0, 0.0])

    def add(self, method: str, route: str, status: int, dt: float) -> None:
        v = self._d[(method, route, str(status))]
        v[0] += 1
        v[1] += dt

    def snapshot(self) -> dict[tuple[str, str, str], tuple[int, float]]:
        return {k: (int(v[0]), v[1]) for k, v in list(self._d.items())}


@router.get("/metrics", response_class=PlainTextResponse, summary="Prometheus metrics",
            responses={200: {"content": {CONTENT_TYPE: {}}}})
def metrics(request: Request, bridge: Bridge = Depends(get_bridge)) -> PlainTextResponse:
    return PlainTextResponse(render(bridge, getattr(request.app.state, "api_stats", None)), media_type=CONTENT_TYPE)
