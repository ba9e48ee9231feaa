"""The operator console's server side: the page and its files at / and /static, the /console
view (contour, states, ROI, scene on air) and the bare preview frames the page draws on."""
from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from gui_api import preview
from gui_api.routers.console import controller_status
from middleware import schemas

from .api_backend import AUTH
from .conftest import wait_for
from .test_api_cameras import env  # noqa: F401  (the fixture: run-down, rx160l controller, cam1 tracker, API)

STATIC = Path(__file__).resolve().parent.parent / "gui_api" / "static"
PAGE_BUDGET = 300 * 1024  # the whole console: HTML + JS + CSS


def test_the_page_and_every_file_it_names_are_served_from_the_package(env):
    client, *_ = env
    r = client.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    refs = re.findall(r'(?:src|href)="([^"]+)"', r.text)
    local = [u for u in refs if not u.startswith("data:")]
    assert local and all(u.startswith("/static/") for u in local), refs  # nothing from another origin
    total = len(r.content)
    for u in local:
        f = client.get(u)
        assert f.status_code == 200, u
        total += len(f.content)
    assert total <= PAGE_BUDGET
    assert client.get("/static/nope.js").status_code == 404
    js = (STATIC / "console.js").read_text()
    assert not re.search(r"https?://", js), "the console's script reaches outside its origin"


def test_console_view_carries_contour_states_and_roi(env):
    client, bridge, _rd, ctrl, trk = env
    assert client.get("/api/v1/console").json()["onair"]["on_air"] is None  # nothing taken yet
    assert client.post("/api/v1/onair/take", json={"action": "next"}, headers=AUTH).status_code == 200

    def view():
        v = client.get("/api/v1/console").json()
        cam = v["cameras"][0]
        return v if cam["contour"] and v["robots"][0]["controller_age_s"] is not None else None

    v = wait_for(view)
    assert v, client.get("/api/v1/console").json()
    cam1 = v["cameras"][0]
    assert [c["id"] for c in v["cameras"]] == ["cam1", "cam2"]
    assert cam1["robot"] == "rx160l" and cam1["tracker_alive"] and cam1["track"]["status"] == "tracking"
    assert "covariance" not in cam1["track"]
    pts = np.array(cam1["contour"])
    # the omega contour is posed at the track: centred on x, spanning about h (LoopbackTracker: 320, 260, h=110)
    assert pts.shape[1] == 2 and len(pts) >= 16
    assert abs(pts[:, 0].mean() - 320.0) < 40 and 0.5 * 110 < np.ptp(pts[:, 1]) < 2.0 * 110
    assert cam1["roi"]["effective"] == cam1["roi"]["scene_roi"] and cam1["roi"]["effective"] is not None
    cam2 = v["cameras"][1]
    assert cam2["track"] is None and cam2["contour"] is None and not cam2["tracker_alive"]
    rx160l = next(r for r in v["robots"] if r["id"] == "rx160l")
    assert rx160l["controller_alive"] and rx160l["camera"] == "cam1" and rx160l["estop"] is False
    assert wait_for(lambda: next(r for r in client.get("/api/v1/console").json()["robots"]
                                 if r["id"] == "rx160l")["status"] == "settled")  # after the take
    assert v["rundown_alive"] and v["onair"]["on_air"]["scene_id"]

    assert client.post("/api/v1/robots/rx160l/estop", json={}, headers=AUTH).status_code == 200  # latched, confirmed
    assert wait_for(lambda: next(r for r in client.get("/api/v1/console").json()["robots"]
                                 if r["id"] == "rx160l")["status"] == "e-stop")

    trk.status = "stopped"
    assert wait_for(lambda: client.get("/api/v1/console").json()["cameras"][0]["contour"] is None)


def test_console_view_is_a_read_without_a_token(env):
    client, *_ = env
    assert client.get("/api/v1/console").status_code == 200
    assert client.post("/api/v1/console").status_code in (401, 405)  # no mutating verb on the view


@pytest.mark.parametrize("estop,watchdog,mode,settle,word", [
    (True, "holding", "manual", "settled", "e-stop"),
    (False, "holding", "auto", "settled", "hold"),
    (False, "overhead", "auto", "switching", "overhead"),
    (False, "overhead", "manual", "settled", "manual"),
    (False, "ok", "manual", "settled", "manual"),
    (False, "ok", "auto", "switching", "switching"),
    (False, "ok", "auto", "settled", "settled"),
])
def test_controller_status_word(estop, watchdog, mode, settle, word):
    cs = schemas.ControllerState(robot="r", camera="c", wall_time=0.0, sim_time=0.0, mode=mode, estop=estop,
                                 watchdog=watchdog, phase="framing", scene_id="s", settle=settle)
    assert controller_status(cs) == word
    assert controller_status(None) == "unknown"


def test_bare_preview_has_no_overlay(env):
    client, *_ = env
    with client.stream("GET", "/api/v1/cameras/cam1/preview.mjpeg", params={"overlay": "false", "frames": 1}) as r:
        assert r.status_code == 200
        body = b"".join(r.iter_bytes())
    jpg = body[body.index(b"\xff\xd8"):body.rindex(b"\xff\xd9") + 2]
    img = cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR)
    # LoopbackTracker's frames are a plain green wall: no contour, no ROI, no label drawn on them
    assert img.shape == (240, 320, 3) and img.std(axis=(0, 1)).max() < 3.0
    with client.stream("GET", "/api/v1/cameras/cam1/preview.mjpeg", params={"frames": 1}) as r:
        drawn = b"".join(r.iter_bytes())
    jpg = drawn[drawn.index(b"\xff\xd8"):drawn.rindex(b"\xff\xd9") + 2]
    assert cv2.imdecode(np.frombuffer(jpg, np.uint8), cv2.IMREAD_COLOR).std(axis=(0, 1)).max() > 3.0


def test_contour_scales_with_the_image_and_refuses_runaway_poses():
    t = schemas.Track2D(camera="cam1", frame_seq=1, sim_time=0.0, wall_time=0.0, x=320.0, y=240.0, h=100.0,
                        theta=0.0, covariance=[0.0] * 16, likelihood=0.9, status="tracking")
    full = preview.contour(t, 640, 480)
    half = preview.contour(t, 320, 240)
    assert np.allclose(half, full / 2)
    assert preview.contour(None, 640, 480) is None
    import msgspec

    assert preview.contour(msgspec.structs.replace(t, status="stopped"), 640, 480) is None
    assert preview.contour(msgspec.structs.replace(t, x=float("nan")), 640, 480) is None
    assert preview.contour(msgspec.structs.replace(t, h=1e9), 640, 480) is None
