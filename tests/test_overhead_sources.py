"""The overhead tracker on OpenCV sources (image sequences on disk, as a real ceiling pair would
record them) instead of the simulator's Zenoh frames: Track3D follows the presenter, and a source
spec for a camera that is not tracked is refused naming the key."""
import threading

import cv2
import numpy as np
import pytest

from middleware import keys, schemas
from middleware.config import ConfigError, ZenohSettings
from middleware.service import Service, ServiceConfig
from services.overhead_tracker.camera_model import cameras_from_rig
from services.overhead_tracker.service import OverheadService, Params
from services.overhead_tracker.synthetic import Person, SyntheticStudio

from .conftest import Collect, wait_for

START = (0.4, -0.2)


def _record(tmp_path, cams, n=70, still=30):
    studio = SyntheticStudio(cams, seed=3)
    path = []
    # at the mark for the first 6 s (the reference is learnt from the first pair the service takes,
    # which on a loaded box comes seconds after the source started), then out and back: no jump at
    # the loop
    for k in range(n):
        m = max(0, min(k - still, n - k))
        pos = np.array(START) + m * np.array([0.012, 0.006])
        path.append(pos)
        for cam, img in zip(cams, studio.render([Person(*pos)])):
            cv2.imwrite(str(tmp_path / f"{cam.id}_{k:03d}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    return np.array(path)


def test_image_sequences_through_opencv_sources_are_tracked(router, studio_cfg, client_factory, tmp_path):
    cams = cameras_from_rig(studio_cfg.overhead)
    path = _record(tmp_path, cams)
    sources = {c.id: {"type": "opencv", "uri": str(tmp_path / f"{c.id}_%03d.png"), "fps": 5.0, "loop": True}
               for c in cams}
    cfg = ServiceConfig(name="overhead", kind="overhead_tracker", studio=studio_cfg, zenoh=ZenohSettings(connect=[router]),
                        params={"particles": 400, "learn_at": [START[0], START[1], 0.0], "sources": sources})
    client = client_factory()
    tracks = Collect(client, keys.TRACK3D, schemas.Track3D)
    svc = Service(cfg, install_signals=False)
    ot = OverheadService(svc, Params(**cfg.params))
    th = threading.Thread(target=svc.run, kwargs={"step": ot.step}, daemon=True)
    th.start()
    try:
        assert wait_for(lambda: sum(t.status == "tracking" for t in tracks.items) >= 10, 120), tracks.items[-3:]
    finally:
        svc.stop.set()
        th.join(5)
        ot.close()
        svc.close()
    got = [t for t in tracks.items if t.status == "tracking"]
    # a looping source stamps frame k of its n-th pass (k + n·len) / fps (5 per s): compare with the path there
    at = [path[round(t.sim_time * 5) % len(path)] for t in got]
    errs = [np.hypot(t.x - p[0], t.y - p[1]) for t, p in zip(got, at)]
    assert np.median(errs) < 0.15, errs


@pytest.mark.parametrize("sources, match", [
    ({"overhead_middle": {"type": "opencv", "uri": "x.mp4"}}, r"params\.sources.*overhead_middle"),
    ({"overhead_left": {"type": "firewire"}}, r"params\.sources\.overhead_left\.type.*firewire"),
])
def test_bad_sources_are_config_errors_naming_the_key(router, studio_cfg, sources, match):
    cfg = ServiceConfig(name="overhead", kind="overhead_tracker", studio=studio_cfg, zenoh=ZenohSettings(connect=[router]),
                        params={"sources": sources})
    svc = Service(cfg, install_signals=False)
    try:
        with pytest.raises(ConfigError, match=match):
            OverheadService(svc, Params(**cfg.params))
    finally:
        svc.close()
