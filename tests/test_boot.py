"""middleware.boot: a service is listed (liveliness) while its module is still importing, and the
Service it builds takes over that session and token instead of declaring a second one."""
from __future__ import annotations

import signal

import pytest

from middleware import keys, schemas
from tests.conftest import PYTHON, REPO, wait_for

pytestmark = pytest.mark.system


def _tokens(session, name):
    return [r for r in session.liveliness().get(keys.alive(name), timeout=1.0) if r.ok is not None]


def test_listed_before_the_slow_import_then_one_token_and_a_heartbeat(tmp_path, router, client_factory, processes):
    gate = tmp_path / "gate"
    s = client_factory()
    statuses = []
    s.declare_subscriber(keys.status("gated"), lambda smp: statuses.append(
        schemas.decode(schemas.ServiceStatus, smp.payload.to_bytes())))
    p = processes.start([PYTHON, "-m", "middleware.boot", "dummy", "tests.gated_service", "--name", "gated",
                         "--config", str(REPO / "tests" / "data" / "two_dummies.yaml"), "--connect", router],
                        env={"STUDIO_TEST_GATE": str(gate)})
    assert wait_for(lambda: _tokens(s, "gated"), 20), "no liveliness token while the module imports"
    assert not statuses, "a heartbeat before the module was imported: the token was not early"
    gate.touch()  # let the import finish: main() builds the Service on the same session
    assert wait_for(lambda: statuses, 20), "no heartbeat once the service is built"
    assert statuses[-1].service == "gated" and statuses[-1].kind == "dummy"
    assert len(_tokens(s, "gated")) == 1, "the Service declared a second token instead of adopting the first"
    p.send_signal(signal.SIGINT)
    assert p.wait(10) == 0
    assert wait_for(lambda: not _tokens(s, "gated"), 5), "token outlived the process"


def test_usage_error_names_the_arguments():
    import subprocess

    r = subprocess.run([PYTHON, "-m", "middleware.boot", "--name", "x"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode != 0 and "usage: python -m middleware.boot KIND MODULE" in r.stderr
