"""Overhead tracker service over real Zenoh (router on a free loopback port): synthetic frame
pairs in, Track3D out; commands; bad frames reported as Events while the service keeps running."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import zenoh

from middleware import keys, schemas
from middleware.config import ZenohSettings
from middleware.service import Service, ServiceConfig
from services.overhead_tracker.camera_model import cameras_from_rig
from services.overhead_tracker.service import OverheadService, Params
from services.overhead_tracker.synthetic import Person, SyntheticStudio

from .conftest import Collect, wait_for

START = (0.4, -0.2)


@pytest.fixture
def running(router, studio_cfg, client_factory):
    cfg = ServiceConfig(name="overhead", kind="overhead_tracker", studio=studio_cfg,
                        zenoh=ZenohSettings(connect=[router]),
                        params={"particles": 400, "learn_at": [START[0], START[1], 0.0]})
    svc = Service(cfg, install_signals=False)
    ot = OverheadService(svc, Params(**cfg.params))
    th = threading.Thread(target=svc.run, kwargs={"step": ot.step}, daemon=True)
    th.start()
    client = client_factory()
    tracks = Collect(client, keys.TRACK3D, schemas.Track3D)
    events = Collect(client, keys.event("overhead"), schemas.Event)
    time.sleep(0.3)  # let the subscriptions reach the router
    yield svc, ot, client, tracks, events
    svc.stop.set()
    th.join(5)
    svc.close()


def _frame(cam, seq, t, img, **kw):
    f = dict(camera=cam.id, seq=seq, sim_time=t, wall_time=time.time(), width=img.shape[1], height=img.shape[0],
             pixel_format="rgb8", fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, pixels=img.tobytes())
    f.update(kw)
    return schemas.Frame(**f)


def _send_pair(client, cams, seq, images):
    t = seq * 0.04
    for cam, img in zip(cams, images):
        client.put(keys.frame(cam.id), schemas.encode(_frame(cam, seq, t, img)),
                   congestion_control=zenoh.CongestionControl.BLOCK)  # a loaded box must not drop a frame


def _pair_and_track(client, cams, seq, images, tracks, timeout=10.0):
    """Send a pair (again every 0.5 s, the same capture time, until the service answers)."""
    n = len(tracks.items)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        _send_pair(client, cams, seq, images)
        if wait_for(lambda: len(tracks.items) > n, 0.5):
            return tracks.items[-1]
    raise AssertionError(f"no Track3D for pair {seq}")


def test_track3d_per_pair_commands_and_bad_frames(running, studio_cfg):
    svc, ot, client, tracks, events = running
    cams = cameras_from_rig(studio_cfg.overhead)
    studio = SyntheticStudio(cams, seed=5)
    pos = np.array(START)
    for seq in range(1, 31):
        pos = pos + (0.02, 0.01)
        _pair_and_track(client, cams, seq, studio.render([Person(*pos)]), tracks)
    last = tracks.items[-1]
    assert last.frame_seq == 30 and last.particles == 400
    assert last.status == "tracking"
    assert np.hypot(last.x - pos[0], last.y - pos[1]) < 0.1
    assert len(last.spread) == 3 and 0 < last.likelihood <= 1
    assert any(e.kind == "reference" for e in events.items)

    # bad frames: wrong size, garbage bytes, a camera that is not calibrated → counted, reported, dropped
    small = np.zeros((240, 320, 3), np.uint8)
    client.put(keys.frame(cams[0].id), schemas.encode(_frame(cams[0], 31, 31 * 0.04, small)))
    client.put(keys.frame(cams[1].id), b"not a frame")
    assert wait_for(lambda: any(e.kind == "bad_frame" for e in events.items), 5.0)
    assert wait_for(lambda: svc.counters["bad_messages"] >= 1 and svc.counters["bad_frames"] >= 1, 5.0)
    _pair_and_track(client, cams, 32, studio.render([Person(*pos)]), tracks)  # still publishing

    # stop → a 'stopped' Track3D, then nothing; start → tracking again
    client.put(keys.OVERHEAD_COMMAND, schemas.encode(schemas.OverheadCommand(action="stop", reason="test")))
    assert wait_for(lambda: tracks.items[-1].status == "stopped", 5.0)
    assert tracks.items[-1].sim_time == tracks.items[-2].sim_time == 32 * 0.04  # on the sim clock, never 0
    n = len(tracks.items)
    _send_pair(client, cams, 33, studio.render([Person(*pos)]))
    time.sleep(0.5)
    assert len(tracks.items) == n
    target = (-1.2, 0.9)
    client.put(keys.OVERHEAD_COMMAND, schemas.encode(schemas.OverheadCommand(action="reinit", reason="test")))
    time.sleep(0.2)
    for seq in range(34, 60):
        _pair_and_track(client, cams, seq, studio.render([Person(*target)]), tracks)
    last = tracks.items[-1]
    assert np.hypot(last.x - target[0], last.y - target[1]) < 0.15, last

    # learn_reference without a position (as the REST layer sends it): re-learned where tracked
    n_ref = sum(e.kind == "reference" for e in events.items)
    client.put(keys.OVERHEAD_COMMAND, schemas.encode(schemas.OverheadCommand(action="learn_reference")))
    time.sleep(0.2)
    _pair_and_track(client, cams, 60, studio.render([Person(*target)]), tracks)
    assert wait_for(lambda: sum(e.kind == "reference" for e in events.items) > n_ref, 5.0)
    assert "learned" in [e for e in events.items if e.kind == "reference"][-1].reason


def test_unknown_camera_in_params_is_a_config_error(router, studio_cfg):
    from middleware.config import ConfigError

    cfg = ServiceConfig(name="overhead", kind="overhead_tracker", studio=studio_cfg,
                        zenoh=ZenohSettings(connect=[router]), params={"cameras": ["nope"]})
    with Service(cfg, install_signals=False) as svc:
        with pytest.raises(ConfigError, match="params.cameras"):
            OverheadService(svc, Params(**cfg.params))


def test_lockstep_overhead_acks_every_pair_and_needs_the_pair_on_every_frame(router, studio_cfg, client_factory):
    """lockstep: true — one LockstepAck per frame pair, also before a reference is learnt; refused
    when the sim renders the pair only every other frame (it could not ack the frames between)."""
    from middleware.config import ConfigError

    def every(n):
        services = [s.model_copy(update={"params": {**{k: v for k, v in s.params.items() if k != "overhead_fps"},
                                                     "overhead_every": n}}) if s.kind == "sim" else s
                    for s in studio_cfg.services]
        return studio_cfg.model_copy(update={"services": services})

    cfg = ServiceConfig(name="overhead", kind="overhead_tracker", studio=every(1),
                        zenoh=ZenohSettings(connect=[router]), params={"particles": 200, "lockstep": True})
    svc = Service(cfg, install_signals=False)
    ot = OverheadService(svc, Params(**cfg.params))
    th = threading.Thread(target=svc.run, kwargs={"step": ot.step}, daemon=True)
    th.start()
    client = client_factory()
    acks = Collect(client, keys.lockstep_ack("overhead"), schemas.LockstepAck)
    try:
        cams = cameras_from_rig(studio_cfg.overhead)
        # a pair sent before the service's subscriptions reach the router is lost: wait for them
        probes = [client.declare_publisher(keys.frame(c.id)) for c in cams]
        probes.append(svc.session.declare_publisher(keys.lockstep_ack("overhead")))
        assert wait_for(lambda: all(p.matching_status.matching for p in probes), 20), "subscriptions not routed"
        for p in probes:
            p.undeclare()
        studio = SyntheticStudio(cams)
        for seq in range(1, 4):  # no reference learnt (no learn_at): acked all the same
            _send_pair(client, cams, seq, studio.render([Person(START[0], START[1])]))
            assert wait_for(lambda: [a.seq for a in acks.items] == list(range(1, seq + 1)), 20), acks.items
    finally:
        svc.stop.set()
        th.join(5)
        svc.close()
    cfg2 = ServiceConfig(name="overhead", kind="overhead_tracker", studio=every(2),
                         zenoh=ZenohSettings(connect=[router]), params={"lockstep": True})
    with Service(cfg2, install_signals=False) as svc2:
        with pytest.raises(ConfigError, match="overhead_every"):
            OverheadService(svc2, Params(**cfg2.params))
