"""Two real Zenoh sessions on explicit loopback endpoints, scouting off: pub/sub, query, liveliness,
and the service base's handling of malformed payloads."""
from __future__ import annotations

import time

import pytest

from middleware import keys, schemas
from middleware.config import ZenohSettings, load_studio
from middleware.service import Service, ServiceConfig
from middleware.session import open_session
from tests.conftest import free_port, wait_for


@pytest.fixture
def peer_pair():
    ep = f"tcp/127.0.0.1:{free_port()}"
    a = open_session(mode="peer", listen=[ep], connect=[])
    b = open_session(mode="peer", connect=[ep])
    yield a, b
    b.close()
    a.close()


def test_peer_pub_sub_and_query(peer_pair):
    a, b = peer_pair
    got = []
    sub = b.declare_subscriber(keys.track2d("cam1"), lambda s: got.append(s.payload.to_bytes()))
    t = schemas.Track2D(camera="cam1", frame_seq=1, sim_time=0, wall_time=0, x=1, y=2, h=3, theta=0,
                        covariance=[0.0] * 16, likelihood=1.0, status="tracking")
    assert wait_for(lambda: (a.put(keys.track2d("cam1"), schemas.encode(t)), got)[1], 5)
    assert schemas.decode(schemas.Track2D, got[0]) == t
    q = a.declare_queryable(keys.config("studio"), lambda query: query.reply(keys.config("studio"), b"cfg"))
    time.sleep(0.2)
    replies = [r.ok.payload.to_bytes() for r in b.get(keys.config("studio"), timeout=2.0) if r.ok is not None]
    assert replies == [b"cfg"]
    q.undeclare()
    sub.undeclare()


def test_liveliness_appears_and_disappears(peer_pair):
    a, b = peer_pair
    events = []
    sub = b.liveliness().declare_subscriber(keys.ALIVE_ALL, lambda s: events.append((str(s.key_expr), s.kind)))
    tok = a.liveliness().declare_token(keys.alive("tracker_cam1"))
    assert wait_for(lambda: any(k == keys.alive("tracker_cam1") for k, _ in events))
    tok.undeclare()
    import zenoh

    assert wait_for(lambda: any(kind == zenoh.SampleKind.DELETE for _, kind in events))
    sub.undeclare()


def _svc_cfg(name, endpoint):
    return ServiceConfig(name=name, kind="test", studio=load_studio(),
                         zenoh=ZenohSettings(mode="client", connect=[endpoint]))


def test_service_counts_and_drops_garbage_and_keeps_running(router, client_factory):
    svc = Service(_svc_cfg("victim", router), install_signals=False, heartbeat_s=0.1)
    try:
        good = []
        svc.subscribe(keys.track2d("cam1"), schemas.Track2D, lambda m, k: good.append(m))
        svc.subscribe(keys.FRAME_ALL, schemas.Frame, lambda m, k: good.append(m))
        other = client_factory()
        time.sleep(0.3)
        for junk in (b"", b"\x00\xff" * 50, b'{"t":"Track2D"}', b"SFRM\x01\x00\xff\xff\xff\xff", b"[[[["):
            other.put(keys.track2d("cam1"), junk)
            other.put(keys.frame("cam1"), junk)
        t = schemas.Track2D(camera="cam1", frame_seq=9, sim_time=0, wall_time=0, x=1, y=2, h=3, theta=0,
                            covariance=[0.0] * 16, likelihood=1.0, status="tracking")
        other.put(keys.track2d("cam1"), schemas.encode(t))
        assert wait_for(lambda: good and svc.counters["bad_messages"] == 10, 5)
        assert good[-1].frame_seq == 9
        # its heartbeat reports the count
        seen = []
        other.declare_subscriber(keys.status("victim"),
                                 lambda s: seen.append(schemas.decode(schemas.ServiceStatus, s.payload.to_bytes())))
        assert wait_for(lambda: seen and seen[-1].counters.get("bad_messages") == 10, 5)
    finally:
        svc.close()


def test_service_liveliness_token_and_queryable(router, client_factory):
    svc = Service(_svc_cfg("answerer", router), install_signals=False)
    try:
        svc.queryable(keys.config("answerer"), lambda k, p: b'{"ok": true}')
        svc.queryable(keys.config("picky"), lambda k, p: (_ for _ in ()).throw(ValueError("bad request: x")))
        c = client_factory()
        alive = wait_for(lambda: [str(r.ok.key_expr) for r in c.liveliness().get(keys.ALIVE_ALL, timeout=1.0)
                                  if r.ok is not None], 5)
        assert keys.alive("answerer") in alive
        replies = [r.ok.payload.to_bytes() for r in c.get(keys.config("answerer"), timeout=2.0) if r.ok]
        assert replies == [b'{"ok": true}']
        errs = [r.err.payload.to_bytes() for r in c.get(keys.config("picky"), timeout=2.0) if r.err]
        assert errs == [b"bad request: x"]
    finally:
        svc.close()
