"""System test: the run-down service and the REST API as real processes (``python -m``), driven
over HTTP on loopback: generated token printed once and stored, 401 without it, a take through
REST reaches the run-down service, /docs is served, SIGINT stops the API with exit code 0."""
from __future__ import annotations

import signal
import sys

import httpx
import pytest

from middleware.config import REPO_ROOT

from .conftest import free_port, wait_for

pytestmark = pytest.mark.system
CONFIG = str(REPO_ROOT / "deploy" / "studio.yaml")


def _start(processes, module, name, endpoint, data_dir, *extra, env=None):
    return processes.start([sys.executable, "-m", module, "--name", name, "--config", CONFIG, "--connect", endpoint,
                            "--param", f"data_dir={data_dir}", *extra],
                           env={"PYTHONPATH": str(REPO_ROOT), "STUDIO_LOG": "WARNING", **(env or {})})


def _get(url):
    try:
        return httpx.get(url, timeout=2.0)
    except httpx.HTTPError:
        return None


def test_api_process_end_to_end(router, processes, tmp_path):
    # no scene on air until the operator takes one (the default studio takes the first at start)
    _start(processes, "services.rundown.service", "rundown", router, tmp_path, "--param", "take_first=false")
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    api = _start(processes, "gui_api.service", "api", router, tmp_path, "--param", f"port={port}")
    ready = wait_for(lambda: (r := _get(f"{base}/api/v1/onair")) is not None and r.status_code == 200, timeout=30)
    assert ready, "the API process did not come up"
    token = (tmp_path / "api_token").read_text().strip()
    assert len(token) >= 32
    assert _get(f"{base}/docs").status_code == 200 and "swagger" in _get(f"{base}/docs").text.lower()
    assert httpx.post(f"{base}/api/v1/onair/take", json={}).status_code == 401
    assert httpx.get(f"{base}/api/v1/onair").json()["on_air"] is None
    h = {"Authorization": f"Bearer {token}"}
    r = httpx.post(f"{base}/api/v1/rundowns/sample_show/take", json={"scene_id": "right_third"}, headers=h)
    assert r.status_code == 200 and r.json()["on_air"]["scene_id"] == "right_third"
    assert httpx.get(f"{base}/api/v1/onair").json()["on_air"]["take_id"] == 1
    devices = {s["name"]: s for s in httpx.get(f"{base}/api/v1/devices").json()["services"]}
    assert devices["api"]["alive"] and devices["rundown"]["alive"]
    api.send_signal(signal.SIGINT)
    out, _ = api.communicate(timeout=15)
    assert api.returncode == 0
    assert out.decode().count(token) == 1 and "generated once" in out.decode()
    # a second start finds the stored token and does not print it again
    port2 = free_port()
    api2 = _start(processes, "gui_api.service", "api", router, tmp_path, "--param", f"port={port2}")
    assert wait_for(lambda: (r := _get(f"http://127.0.0.1:{port2}/api/v1/health")) is not None, timeout=30)
    api2.send_signal(signal.SIGINT)
    out2, _ = api2.communicate(timeout=15)
    assert api2.returncode == 0 and token not in out2.decode()


def test_api_refuses_a_busy_port(router, processes, tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        api = _start(processes, "gui_api.service", "api", router, tmp_path, "--param", f"port={port}",
                     env={"STUDIO_API_TOKEN": "a-test-token-of-some-length"})
        out, _ = api.communicate(timeout=30)
    assert api.returncode == 2 and "could not serve" in out.decode()
