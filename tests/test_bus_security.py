"""The studio bus admits only the studio's services and lets each publish only what it owns
(middleware/acl.py), against real Zenoh routers and sessions on loopback."""
from __future__ import annotations

import json
import stat

import pytest
import zenoh

from middleware import acl, keys
from middleware.config import ConfigError, load_studio
from middleware.session import build_config, open_session

from .conftest import wait_for

STUDIO = load_studio()
# every key that commands something or carries the run-down, with one member that owns it
PROTECTED = [
    (keys.robot_command("rx90"), "controller_rx90"),
    (keys.robot_command("rx160l"), "controller_rx160l"),
    (keys.controller_command("rx90"), "api"),
    (keys.controller_command("rx160l"), "handover"),
    (keys.tracker_command("cam1"), "handover"),
    (keys.roi_override("cam2"), "api"),
    (keys.OVERHEAD_COMMAND, "api"),
    (keys.ACTIVE_SCENE, "rundown"),
    (keys.RUNDOWN_STATE, "rundown"),
    (keys.robot_state("rx90"), "sim"),
    (keys.frame("cam1"), "sim"),
    (keys.SIM_CONTROL, "operator"),
]


def test_each_protected_key_has_only_its_owners():
    assert acl.owners(keys.robot_command("rx90"), "put", STUDIO) == ["operator", "controller_rx90"]
    assert set(acl.owners(keys.controller_command("rx90"), "put", STUDIO)) == {"operator", "api", "handover"}
    assert set(acl.owners(keys.RUNDOWN_COMMAND, "query", STUDIO)) == {"operator", "api"}
    assert set(acl.owners(keys.RUNDOWN_COMMAND, "serve", STUDIO)) == {"operator", "rundown"}
    assert set(acl.owners(keys.ACTIVE_SCENE, "put", STUDIO)) == {"operator", "rundown"}
    assert set(acl.owners(keys.roi_override("cam1"), "put", STUDIO)) == {"operator", "api"}
    assert set(acl.owners(keys.OVERHEAD_COMMAND, "put", STUDIO)) == {"operator", "api"}
    assert set(acl.owners(keys.tracker_command("cam2"), "put", STUDIO)) == {"operator", "api", "handover"}
    assert acl.owners(keys.track2d("cam2"), "put", STUDIO) == ["operator", "tracker_cam2"]
    assert acl.owners(keys.status("rundown"), "put", STUDIO) == ["operator", "rundown"]
    for key, owner in PROTECTED:
        assert owner in acl.owners(key, "put", STUDIO), key


def test_router_access_control_denies_by_default_and_names_every_member():
    a = acl.router_acl(STUDIO)
    assert a["enabled"] is True and a["default_permission"] == "deny"
    users = {u for s in a["subjects"] for u in s["usernames"]}
    assert users == {"launcher", "operator"} | {s.name for s in STUDIO.services}
    ingress_put = [r for r in a["rules"] if "put" in r["messages"] and "ingress" in r["flows"]]
    assert all(r["permission"] == "allow" for r in a["rules"])
    assert not any(f"{keys.BASE}/**" in r["key_exprs"] for r in ingress_put if r["id"] != "operator-put")


def test_provision_writes_private_files_and_keeps_passwords(tmp_path):
    d = tmp_path / "auth"
    users = acl.provision(d, STUDIO)
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    for f in d.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    pw = {u: acl.credentials(d, u)[1] for u in users}
    assert len(set(pw.values())) == len(users) and all(len(p) >= 24 for p in pw.values())
    acl.provision(d, STUDIO)
    assert {u: acl.credentials(d, u)[1] for u in users} == pw  # copies on other hosts stay valid
    lines = dict(line.split(":", 1) for line in (d / acl.USERS_FILE).read_text().split())
    assert lines == pw
    assert json.loads((d / acl.ACL_FILE).read_text()) == acl.router_acl(STUDIO)
    with pytest.raises(ConfigError, match="nobody.password"):
        acl.credentials(d, "nobody")


def _raw_client(endpoint, usrpwd=None):
    conf = build_config("client", connect=[endpoint])
    conf.insert_json5("connect/timeout_ms", "2000")
    if usrpwd is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    return zenoh.open(conf)


@pytest.mark.parametrize("usrpwd", [None, {"user": "api", "password": "not-its-password"},
                                    {"user": "intruder", "password": "x" * 32}], ids=["none", "wrong", "unknown"])
def test_client_without_valid_credentials_is_refused_at_connect(router, usrpwd):
    with pytest.raises(Exception, match="Unable to connect"):
        _raw_client(router, usrpwd)


@pytest.fixture
def as_user(router, monkeypatch):
    """Sessions signed in as a given service (not the operator the other tests use)."""
    monkeypatch.delenv(acl.ENV_USER, raising=False)
    opened = []

    def make(user):
        s = open_session(connect=[router], mode="client", user=user)
        opened.append(s)
        return s

    yield make
    for s in opened:
        s.close()


@pytest.mark.parametrize("key,owner", PROTECTED, ids=[k.split("v1/")[1] for k, _ in PROTECTED])
def test_a_member_cannot_publish_what_another_owns(client_factory, as_user, key, owner):
    watcher = client_factory()  # the operator
    got = []
    watcher.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    intruder = as_user("tracker_cam1")  # a real member, e.g. a compromised tracker PC
    rightful = as_user(owner) if owner != "operator" else watcher
    for _ in range(5):
        intruder.put(key, b"intruder")
    assert wait_for(lambda: (rightful.put(key, b"owner"), got)[1], 5), f"the owner's put on {key} never arrived"
    wait_for(lambda: False, 0.3)
    assert b"intruder" not in got and b"owner" in got


def test_only_the_api_and_the_operator_ask_the_rundown_service(client_factory, as_user):
    server = client_factory()
    server.declare_queryable(keys.RUNDOWN_COMMAND, lambda q: q.reply(keys.RUNDOWN_COMMAND, b"answered"))
    api, tracker = as_user("api"), as_user("tracker_cam1")

    def ask(session):
        return [r.ok.payload.to_bytes() for r in session.get(keys.RUNDOWN_COMMAND, timeout=1.0) if r.ok is not None]

    assert wait_for(lambda: ask(api) == [b"answered"], 5)
    assert ask(tracker) == []


def test_a_member_cannot_answer_for_the_rundown_service(client_factory, as_user):
    fake = as_user("tracker_cam1")
    fake.declare_queryable(keys.RUNDOWN_COMMAND, lambda q: q.reply(keys.RUNDOWN_COMMAND, b"forged"))
    api = as_user("api")
    wait_for(lambda: False, 0.3)
    replies = [r.ok.payload.to_bytes() for r in api.get(keys.RUNDOWN_COMMAND, timeout=1.0) if r.ok is not None]
    assert replies == []


def test_heartbeats_only_under_ones_own_name(client_factory, as_user):
    watcher = client_factory()
    got = []
    watcher.declare_subscriber(keys.STATUS_ALL, lambda s: got.append(str(s.key_expr)))
    t = as_user("tracker_cam1")
    assert wait_for(lambda: (t.put(keys.status("tracker_cam1"), b"{}"), t.put(keys.status("rundown"), b"{}"), got)[2], 5)
    wait_for(lambda: False, 0.3)
    assert keys.status("tracker_cam1") in got and keys.status("rundown") not in got


def test_a_service_cannot_take_the_operators_name():
    bad = STUDIO.model_copy(update={"services": [*STUDIO.services, STUDIO.services[0].model_copy(update={"name": "operator"})]})
    with pytest.raises(ConfigError, match="'operator' is reserved"):
        acl.router_acl(bad)


def test_studio_up_connect_needs_the_copied_credentials_and_hands_them_on(tmp_path):
    from deploy.launcher import Launcher

    studio = STUDIO.model_copy(update={"data_dir": str(tmp_path / "data")})
    with pytest.raises(ConfigError, match="launcher.password"):
        Launcher(studio, "studio.yaml", only=["rundown"], connect=["tcp/127.0.0.1:7447"])
    d = acl.auth_dir(studio)
    acl.provision(d, studio)  # as on the router's host; here the copy
    (d / "rundown.password").unlink()
    with pytest.raises(ConfigError, match="rundown.password"):
        Launcher(studio, "studio.yaml", only=["rundown"], connect=["tcp/127.0.0.1:7447"])
    acl.provision(d, studio)
    la = Launcher(studio, "studio.yaml", only=["rundown"], connect=["tcp/127.0.0.1:7447"])
    assert la.env[acl.ENV_AUTH_DIR] == str(d) and acl.ENV_USER not in la.env
    assert la.children[0].name == "rundown"


@pytest.mark.slow
@pytest.mark.parametrize("commander,moves", [("tracker_cam1", False), ("controller_rx160l", True)])
def test_only_its_controller_moves_the_robot_checked_from_robot_state(router, as_user, studio_cfg, commander, moves):
    """The real sim in lockstep; a consumer signed in as ``commander`` sends RobotCommands for
    rx160l with every frame. A tracker's are dropped by the router (the robot stays where it
    is), the robot's controller's arrive (it moves) — seen in the sim's RobotState."""
    from middleware.config import ZenohSettings
    from middleware.service import ServiceConfig
    from robot_sim import service as sim_service

    from .test_sim_service import Consumer

    c = Consumer(as_user(commander))
    # the consumer's acks name the command it sent, so the clock waits each frame for a refused
    # command until the lockstep timeout: a short one keeps that case quick
    cfg = ServiceConfig(name="sim", kind="sim", studio=studio_cfg, zenoh=ZenohSettings(mode="client", connect=[router]),
                        params={"scenario": "greenwall_walk", "lockstep": True, "frames": 6, "cameras": ["cam1"],
                                "wait_consumers": ["tester"], "lockstep_timeout_s": 20.0 if moves else 2.0,
                                "truth": False})
    sim_service.main(cfg)
    assert wait_for(lambda: len(c.hashes) == 6, 60.0)
    pans = [s.q[0] for s in c.states if s.robot == "rx160l"]
    assert len(pans) > 20
    moved = max(pans) - min(pans)
    timeouts = [e for e in c.events if e.kind == "lockstep_timeout"]
    c.close()
    assert (moved > 1e-3) == moves, moved
    assert bool(timeouts) == (not moves), [e.reason for e in timeouts]  # the refused commands never reached it
