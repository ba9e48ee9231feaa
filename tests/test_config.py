"""The studio config is validated on load; errors name the key path and the bad value."""
from __future__ import annotations

import pytest
import yaml

from middleware.config import ConfigError, StudioConfig, load_studio, validate


def test_default_studio_loads():
    cfg = load_studio()
    assert {r.model for r in cfg.robots} == {"RX160L", "RX90"}
    assert len(cfg.overhead.cameras) == 2
    assert cfg.router_listen == ["tcp/127.0.0.1:7447"]


def _default():
    from middleware.config import DEFAULT_STUDIO

    return yaml.safe_load(DEFAULT_STUDIO.read_text())


@pytest.mark.parametrize("mutate, path", [
    (lambda d: d["robots"][1].update(model="KR16"), "robots[1].model"),
    (lambda d: d["robots"][0]["camera"].update(hfov_range_deg=[60, 8]), "robots[0].camera.hfov_range_deg"),
    (lambda d: d["robots"][0]["camera"].update(width=-640), "robots[0].camera.width"),
    (lambda d: d["overhead"]["cameras"][0].update(fx="wide"), "overhead.cameras[0].fx"),
    (lambda d: d["robots"][0].update(colour="red"), "robots[0].colour"),
    (lambda d: d["robots"][0]["camera"]["freed"].update(destinations=["nowhere"]),
     "robots[0].camera.freed.destinations"),
])
def test_bad_value_names_key_path(mutate, path):
    d = _default()
    mutate(d)
    with pytest.raises(ConfigError) as err:
        validate(StudioConfig, d, "studio.yaml")
    assert path in str(err.value)


def test_duplicate_ids_refused():
    d = _default()
    d["robots"][1]["id"] = d["robots"][0]["id"]
    with pytest.raises(ConfigError, match="duplicate id"):
        validate(StudioConfig, d)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_studio(tmp_path / "nope.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("robots: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_studio(p)
