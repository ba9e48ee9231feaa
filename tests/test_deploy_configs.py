"""Every shipped config loads: studio configs (1, 2, 4 robots; arm + PTZ), run-downs, Zenoh JSON5 files,
and each studio's run-down names only cameras that studio has."""
from __future__ import annotations

from pathlib import Path

import pytest
import zenoh

from middleware.config import REPO_ROOT, load_studio, resolve_path
from services.rundown.model import load_rundown_file

STUDIOS = ["studio.yaml", "studio-1robot.yaml", "studio-4robots.yaml", "studio-ptz.yaml"]


@pytest.mark.parametrize("name", STUDIOS)
def test_studio_config_and_its_rundown(name):
    cfg = load_studio(REPO_ROOT / "deploy" / name)
    cams = {r.camera.id for r in cfg.robots}
    rd = load_rundown_file(resolve_path(cfg.rundown_file))
    for scene in rd.scenes:
        assert set(scene.cameras) <= cams, (scene.id, set(scene.cameras) - cams)
    from deploy.launcher import KINDS

    assert {s.kind for s in cfg.services} <= set(KINDS)
    for s in cfg.services:
        if s.kind == "person_tracker":
            assert s.params["camera"] in cams
        if s.kind == "robot_controller":
            cfg.robot(s.params["robot"])
    from services.robot_controller.drivers import driver_params

    for i, r in enumerate(cfg.robots):
        driver_params(r.driver, f"robots[{i}].driver")


@pytest.mark.parametrize("path", sorted((REPO_ROOT / "deploy" / "zenoh").glob("*.json5")), ids=lambda p: p.name)
def test_zenoh_configs_parse(path: Path):
    zenoh.Config.from_file(str(path))


def test_the_ptz_studio_plays_a_demo_that_scripts_its_own_robots():
    from robot_sim.scenario import load_scenario

    cfg = load_studio(REPO_ROOT / "deploy" / "studio-ptz.yaml")
    assert set(load_scenario(cfg.sim.scenario).robots) == {r.id for r in cfg.robots}
    ptz = cfg.robot("ptz1")
    assert ptz.model == "PTZ" and ptz.driver["type"] == "visca"


@pytest.mark.parametrize("cmd", ["status", "devices"])
def test_studio_status_without_bus_credentials_says_so_and_exits_2(tmp_path: Path, cmd: str):
    """A client command on a host without the studio's bus credentials gets the message naming the
    missing file, not a traceback; ``--config`` names the studio whose data_dir holds them."""
    import subprocess
    import sys

    cfg = tmp_path / "studio.yaml"
    text = (REPO_ROOT / "deploy/studio.yaml").read_text()
    cfg.write_text(text.replace("\ndata_dir: data\n", f"\ndata_dir: {tmp_path / 'data'}\n"))
    r = subprocess.run([sys.executable, "-m", "deploy.cli", cmd, "--config", str(cfg),
                        "--connect", "tcp/127.0.0.1:9"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert f"studio {cmd}: no bus credentials for 'operator'" in r.stderr
    assert str(tmp_path / "data" / "zenoh-auth") in r.stderr and "Traceback" not in r.stderr
