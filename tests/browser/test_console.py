"""The operator console in a real Chromium (Debian's, driven by Playwright) against the real
studio in lockstep: the simulator, both person trackers, both robot controllers, the run-down
and the REST API as separate processes (tests/data/console_show.yaml: the presenter stands in
front of the green wall, both cameras start on him, so no overhead rig is needed).

Every check goes through the page the way an operator works it (clicks, drags, the token
form) and is read back from the REST API. Timings (take latency, tile frame rate, first
picture) are printed for the record, and bounded only by generous safety limits.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time
from urllib.parse import urlparse

import httpx
import pytest

from bench.harness import StudioRun
from middleware.config import REPO_ROOT
from tests.conftest import api_client, running_studio

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.timeout(900)]  # the studio start + waits

TOKEN = "browser-test-token-0123456789"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
PAGE_BUDGET = 300 * 1024
SLOW_S = 240.0  # this shared box renders a few frames a second: waits for the studio are generous
FIGURES: dict[str, float] = {}


@pytest.fixture(scope="module")
def studio():
    run = StudioRun(
        services=["sim", "tracker_cam1", "tracker_cam2", "controller_rx160l", "controller_rx90", "rundown", "api"],
        lockstep=True, scenario=str(REPO_ROOT / "tests" / "data" / "console_show.yaml"), seed=5,
        studio_overrides={"rundown_file": str(REPO_ROOT / "tests" / "data" / "integration_rundown.yaml")},
        params={"sim": {"cameras": ["cam1", "cam2"]},  # the TV cameras only: no overhead pair to render
                "tracker_cam1": {"auto_redetect": True}, "tracker_cam2": {"auto_redetect": True},
                # the run-down's settle deadline runs on the wall clock; the lockstep sim on a shared box
                # runs far slower than real time, so the deadline here is wide
                "rundown": {"take_first": True, "settle_timeout_s": 600.0}},
        env={"STUDIO_API_TOKEN": TOKEN}, lockstep_timeout_s=30.0)
    with running_studio(run):
        yield run


@pytest.fixture(scope="module")
def api(studio):
    with api_client(studio, TOKEN) as c:
        assert studio.wait_until(lambda: _get(c, "/health") is not None, 60), studio.log_tail()
        c.base = f"http://127.0.0.1:{studio.studio.api.port}"
        yield c


def _get(c: httpx.Client, path: str):
    try:
        r = c.get(path)
    except httpx.HTTPError:
        return None
    return r.json() if r.status_code == 200 else None


@pytest.fixture(scope="module")
def browser():
    """Debian's Chromium with a fresh profile; each test opens its own tab (its own sessionStorage)."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.fail(f"{CHROMIUM} is missing: apt-get install -y chromium chromium-driver (.ci/run does)")
    from playwright.sync_api import sync_playwright

    user_data = tempfile.mkdtemp(prefix="console-chromium-")
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                       headless=True, viewport={"width": 1400, "height": 950})
            yield ctx
            ctx.close()
    finally:
        shutil.rmtree(user_data, ignore_errors=True)


class Console:
    """One browser tab on the console, with every request it makes recorded."""

    def __init__(self, browser, base: str, token: str | None):
        self.page = browser.new_page()
        self.requests: list[tuple[str, str]] = []
        self.sizes: dict[str, int] = {}
        self.errors: list[str] = []
        self.page.on("request", lambda r: self.requests.append((r.method, r.url)))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("response", self._on_response)
        self.t_load = time.monotonic()
        self.page.goto(base + "/")
        if token:  # entered once in the form, as an operator does
            self.page.fill("#token", token)
            self.page.click("#unlock")

    def _on_response(self, r) -> None:
        path = urlparse(r.url).path
        if path == "/" or path.startswith("/static/"):
            try:
                self.sizes[path] = len(r.body())
            except Exception:  # the body of a navigation can be gone when the page moves on
                pass

    def js(self, expr: str, arg=None):
        return self.page.evaluate(expr, arg)

    def frames(self, cam: str) -> int:
        return int(self.page.get_attribute(f"#tile-{cam}", "data-frames") or 0)

    def mutations(self) -> list[tuple[str, str]]:
        return [(m, u) for m, u in self.requests if m not in ("GET", "HEAD")]

    def close(self) -> None:
        self.page.close()


@pytest.fixture
def console(browser, api):
    tabs: list[Console] = []

    def open_tab(token: str | None = TOKEN) -> Console:
        tabs.append(Console(browser, api.base, token))
        return tabs[-1]

    yield open_tab
    for t in tabs:
        assert not t.errors, t.errors  # no script error on the page
        assert all(urlparse(u).hostname == "127.0.0.1" for _, u in t.requests), \
            [u for _, u in t.requests if urlparse(u).hostname != "127.0.0.1"]
        t.close()


def _wait_js(c: Console, expr: str, timeout_s: float, arg=None):
    c.page.wait_for_function(expr, arg=arg, timeout=timeout_s * 1000, polling=100)


def _wait_page(c: Console, cond, timeout_s: float, what: str) -> None:
    """Wait for a condition on the test's side while the page runs (its route handlers included)."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, what
        c.page.wait_for_timeout(50)


def test_1_both_tiles_render_frames(studio, api, console):
    c = console(token=None)
    _wait_js(c, "() => ['cam1', 'cam2'].every(id => +document.querySelector('#tile-' + id)?.dataset.frames > 0)",
             SLOW_S)
    FIGURES["first_picture_both_s"] = time.monotonic() - c.t_load
    # a real picture: the canvas holds the studio (wall, presenter), not a blank
    for cam in ("cam1", "cam2"):
        spread = c.js("""id => { const cv = document.querySelector('#tile-' + id + ' canvas');
            const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
            let lo = 255, hi = 0; for (let i = 1; i < d.length; i += 4 * 97) { lo = Math.min(lo, d[i]); hi = Math.max(hi, d[i]); }
            return hi - lo; }""", cam)
        assert spread > 40, f"{cam}: the tile shows no picture (green channel spread {spread})"
    f0 = {cam: c.frames(cam) for cam in ("cam1", "cam2")}
    t0, sim0 = time.monotonic(), studio.frames_seen
    time.sleep(10.0)
    dt = time.monotonic() - t0
    for cam in ("cam1", "cam2"):
        FIGURES[f"tile_fps_{cam}"] = (c.frames(cam) - f0[cam]) / dt
        assert c.frames(cam) > f0[cam], f"{cam}: the tile stopped updating"
    FIGURES["sim_fps"] = (studio.frames_seen - sim0) / dt
    # the page and its files are within budget
    assert {"/", "/static/console.js", "/static/console.css"} <= set(c.sizes), c.sizes
    FIGURES["page_bytes"] = sum(c.sizes.values())
    assert sum(c.sizes.values()) <= PAGE_BUDGET, c.sizes
    print("\nconsole figures:", {k: round(v, 2) for k, v in FIGURES.items()})


def test_2_without_a_token_controls_are_locked_and_clicks_change_nothing(studio, api, console):
    before_onair = api.get("/onair").json()
    before_roi = api.get("/cameras/cam1/roi").json()
    c = console(token=None)
    _wait_js(c, "() => document.querySelectorAll('#scenes li').length >= 2 && document.querySelector('.estop')", 60)
    assert c.js("() => document.body.classList.contains('locked')")
    assert c.page.is_visible("#controls-locked")
    locked = c.js("() => [...document.querySelectorAll('.ctl, .estop')].map(b => b.getAttribute('aria-disabled'))")
    assert locked and all(v == "true" for v in locked), locked
    # force: Playwright itself refuses to click an aria-disabled control; an operator's mouse does not
    for sel in (".take-next", ".estop[data-robot='rx160l']", "#scenes li:last-child button",
                "#tile-cam1 [data-tracking='stop']", "#tile-cam1 [data-act='reset']"):
        c.page.click(sel, force=True)
    box = c.page.locator("#tile-cam1 canvas").bounding_box()
    c.page.mouse.move(box["x"] + 0.2 * box["width"], box["y"] + 0.2 * box["height"])
    c.page.mouse.down()
    c.page.mouse.move(box["x"] + 0.6 * box["width"], box["y"] + 0.6 * box["height"], steps=5)
    c.page.mouse.up()
    time.sleep(1.5)
    assert c.mutations() == [], c.mutations()  # nothing was even sent
    assert "locked" in c.page.inner_text("#notice")
    after = api.get("/onair").json()
    assert after["on_air"]["take_id"] == before_onair["on_air"]["take_id"]
    assert api.get("/cameras/cam1/roi").json()["override"] == before_roi["override"]
    assert api.get("/robots/rx160l").json()["estop"] is False
    assert c.page.inner_text("#tile-cam1 .tracker-state") != "stopped"


def _tracking(api) -> bool:
    v = _get(api, "/console")
    return bool(v) and all(cam["track"] and cam["track"]["status"] == "tracking" for cam in v["cameras"])


def test_3_take_next_by_click_moves_on_air_and_both_cameras_settle(studio, api, console):
    assert studio.wait_until(lambda: _tracking(api), SLOW_S), (_get(api, "/console"), studio.log_tail())
    c = console()
    _wait_js(c, "() => document.querySelector('#scenes li.on-air')?.dataset.scene === 'left'", 60)
    assert not c.js("() => document.body.classList.contains('locked')")
    # a poll under way when the take is clicked: its answer (still 'left') is taken from the API now
    # and handed to the page only after the take's reply; the polls after it wait until checked
    held: list = []
    released = []

    def on_poll(route) -> None:
        if released:
            route.continue_()
        else:
            held.append((route, None if held else route.fetch()))

    c.page.route("**/api/v1/console", on_poll)
    _wait_page(c, lambda: held, 30, "no console poll was caught")
    # an observer of the page's own DOM: click time (capturing listener) to the highlight moving
    c.js("""() => { window.__take = {t0: null, t1: null};
        document.addEventListener('click', e => { if (e.target.closest('.take-next')) window.__take.t0 = performance.now(); }, true);
        new MutationObserver(() => { const li = document.querySelector('#scenes li.on-air');
            if (li && li.dataset.scene === 'right' && window.__take.t0 !== null && window.__take.t1 === null)
                window.__take.t1 = performance.now(); })
          .observe(document.querySelector('#scenes'), {subtree: true, attributes: true, attributeFilter: ['class']}); }""")
    c.page.click(".take-next")
    _wait_js(c, "() => window.__take.t1 !== null", 30)
    latency_ms = c.js("() => window.__take.t1 - window.__take.t0")
    FIGURES["take_latency_ms"] = latency_ms
    assert 0 <= latency_ms < 5000
    assert c.page.get_attribute("#scenes li.on-air", "data-scene") == "right"
    route, stale = held[0]
    assert stale.json()["onair"]["on_air"]["scene_id"] == "left"
    route.fulfill(response=stale)
    _wait_page(c, lambda: len(held) > 1, 30, "the page sent no poll after the stale one")  # that one is applied
    assert c.page.get_attribute("#scenes li.on-air", "data-scene") == "right", "a stale poll undid the take"
    released.append(True)
    for route, _ in held[1:]:
        route.continue_()
    c.page.unroute("**/api/v1/console")
    assert api.get("/onair").json()["on_air"]["scene_id"] == "right"
    print(f"\ntake latency (click to on-air highlight): {latency_ms:.0f} ms")
    # both cameras settle on the new scene, and the page says so
    settled = ("() => ['cam1', 'cam2'].every(id => "
               "document.querySelector(`#settle tr[data-camera='${id}'] .settle-state`)?.textContent === 'settled')")
    try:
        _wait_js(c, settled, SLOW_S)
    except Exception:
        pytest.fail(f"not settled: page {c.page.inner_text('#settle')!r}, API {api.get('/onair').json()['cameras']}")
    cams = api.get("/onair").json()["cameras"]
    assert all(cams[cam]["state"] == "settled" for cam in ("cam1", "cam2")), cams
    # the live event list has the take and the settles; the plots have the last minute's samples
    _wait_js(c, "() => ['take', 'settle'].every(k => document.querySelector(`#event-list li[data-kind='${k}']`))", 30)
    assert "'right'" in c.page.inner_text("#event-list li[data-kind='take']")
    series = c.js("() => { const h = window.studioConsole.history; return {"
                  "lik: [...h.likelihood].map(([k, s]) => [k, s.length]), fe: [...h.framing].map(([k, s]) => [k, s.length])}; }")
    assert {k for k, n in series["lik"] if n > 5} == {"cam1", "cam2"}, series
    assert {k for k, n in series["fe"] if n > 5} == {"rx160l", "rx90"}, series
    if os.environ.get("CONSOLE_SCREENSHOT"):  # the README's picture: CONSOLE_SCREENSHOT=docs/console.png
        time.sleep(3.0)  # a few frames with the contours after the settle
        c.page.screenshot(path=os.environ["CONSOLE_SCREENSHOT"])
    print("\nconsole figures:", {k: round(v, 2) for k, v in FIGURES.items()})


def test_4_drag_an_roi_on_cam1(studio, api, console):
    c = console()
    _wait_js(c, "() => +document.querySelector('#tile-cam1')?.dataset.frames > 0", SLOW_S)
    box = c.page.locator("#tile-cam1 canvas").bounding_box()
    a, b = (0.30, 0.25), (0.62, 0.55)
    c.page.mouse.move(box["x"] + a[0] * box["width"], box["y"] + a[1] * box["height"])
    c.page.mouse.down()
    c.page.mouse.move(box["x"] + b[0] * box["width"], box["y"] + b[1] * box["height"], steps=8)
    c.page.mouse.up()
    assert studio.wait_until(lambda: (_get(api, "/cameras/cam1/roi") or {}).get("override"), 10)
    roi = api.get("/cameras/cam1/roi").json()
    assert roi["effective"] == roi["override"]
    assert all(abs(got - want) <= 0.01 for got, want in zip(roi["override"], (*a, *b))), roi
    _wait_js(c, "() => document.querySelector('#tile-cam1 .roi').textContent.includes('override')", 10)
    # and cleared again from the tile
    c.page.click("#tile-cam1 [data-act='roi-clear']")
    assert studio.wait_until(lambda: (_get(api, "/cameras/cam1/roi") or {"override": 1}).get("override") is None, 10)


def test_5_estop_stops_the_robot_and_a_take_shows_the_409_reason(studio, api, console):
    c = console()
    _wait_js(c, "() => document.querySelector(\".estop[data-robot='rx160l']\")", 60)
    c.page.click(".estop[data-robot='rx160l']")
    assert studio.wait_until(lambda: api.get("/robots/rx160l").json()["estop"] is True, 30)
    _wait_js(c, "() => document.querySelector('#tile-cam1 .controller-state').textContent === 'e-stop'", 30)
    _wait_js(c, "() => document.querySelector('#tile-cam1 .robot-motion').textContent === 'stopped'", SLOW_S)
    assert "latched" in c.page.inner_text(".estop[data-robot='rx160l']")
    c.page.click("[data-act='take'][data-take='previous']")
    _wait_js(c, "() => document.querySelector('#rundown-msg').textContent.includes('409')", 30)
    msg = c.page.inner_text("#rundown-msg")
    assert "e-stop" in msg and "rx160l" in msg, msg
    assert c.js("() => document.querySelector('#rundown-msg').classList.contains('error')")
    assert api.get("/onair").json()["on_air"]["scene_id"] == "right"  # the take was refused
    c.page.click("#tile-cam1 [data-act='reset']")
    assert studio.wait_until(lambda: api.get("/robots/rx160l").json()["estop"] is False, 30)
    print("\nconsole figures:", {k: round(v, 2) for k, v in FIGURES.items()})


def _jogs(c: Console) -> int:
    return sum(1 for m, u in c.mutations() if m == "POST" and urlparse(u).path.endswith("/robots/rx90/jog"))


def _hold_while_the_sim_advances(studio, frames: int = 2) -> None:
    """Keep a jog held until the lockstep sim has rendered ``frames`` more frames (it moves only then)."""
    n0 = studio.frames_seen
    assert studio.wait_until(lambda: studio.frames_seen >= n0 + frames, SLOW_S), "the sim stopped"


def test_6_manual_jog_by_held_button_and_keyboard(studio, api, console):
    c = console()
    _wait_js(c, "() => document.querySelector('#jog-robot').options.length === 2", 60)
    c.page.select_option("#jog-robot", "rx90")
    c.page.click("[data-act='mode'][data-mode='manual']")
    _wait_js(c, "() => document.querySelector('#jog-mode').textContent === 'manual'", 60)
    assert api.get("/robots/rx90").json()["mode"] == "manual"
    q0 = api.get("/robots/rx90").json()["state"]["q"]
    box = c.page.locator("#jogpad [data-axis='pan'][data-dir='1']").bounding_box()
    c.page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    c.page.mouse.down()
    _hold_while_the_sim_advances(studio)
    # repeated while held, however fast the sim renders its frames meanwhile
    deadline = time.monotonic() + SLOW_S
    while _jogs(c) < 3 and time.monotonic() < deadline:
        c.page.wait_for_timeout(100)  # the page's requests reach the recorder during Playwright calls
    c.page.mouse.up()
    held = _jogs(c)
    assert held >= 3, c.mutations()
    time.sleep(1.0)
    assert _jogs(c) <= held + 1, "the page went on jogging after the button was released"
    assert not c.page.inner_text("#jog-msg"), c.page.inner_text("#jog-msg")  # every jog accepted
    q1 = api.get("/robots/rx90").json()["state"]["q"]
    assert max(abs(a - b) for a, b in zip(q0, q1)) > 1e-4, (q0, q1)  # the robot moved
    # the keyboard: an arrow key held jogs too, released stops
    c.page.click("#manual h2")  # focus off the select: keys go to the page
    before = _jogs(c)
    c.page.keyboard.down("ArrowLeft")
    time.sleep(1.0)
    c.page.keyboard.up("ArrowLeft")
    keyed = _jogs(c)
    assert keyed - before >= 3, c.mutations()
    time.sleep(1.0)
    assert _jogs(c) <= keyed + 1
    c.page.click("[data-act='mode'][data-mode='auto']")
    assert studio.wait_until(lambda: api.get("/robots/rx90").json()["mode"] == "auto", 60)


def test_7_tracking_stop_and_start_from_the_tile(studio, api, console):
    c = console()
    _wait_js(c, "() => document.querySelector('#tile-cam2 .tracker-state').textContent === 'tracking'", SLOW_S)
    c.page.click("#tile-cam2 [data-tracking='stop']")
    _wait_js(c, "() => document.querySelector('#tile-cam2 .tracker-state').textContent === 'stopped'", SLOW_S)
    assert api.get("/cameras/cam2/track").json()["status"] == "stopped"
    c.page.click("#tile-cam2 [data-tracking='start']")
    _wait_js(c, "() => document.querySelector('#tile-cam2 .tracker-state').textContent !== 'stopped'", SLOW_S)
    assert studio.wait_until(lambda: api.get("/cameras/cam2/track").json()["status"] == "tracking", SLOW_S)
