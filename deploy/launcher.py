"""``studio up``: the embedded Zenoh router, the config queryable and one OS process per service.

Each configured service runs as ``python -m <module> --name NAME --connect ENDPOINT`` in its own
process group; its log lines are prefixed with its name; a crashed service is restarted with
exponential backoff and a ``restart`` Event; Ctrl-C / SIGTERM stops everything within 5 s and
leaves no process behind. Across hosts the Zenoh routers do the routing: run
``studio up --only NAME … --connect tcp/HOST:7447`` on the other machine.
"""
from __future__ import annotations

import importlib.util
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from middleware import keys, schemas
from middleware.config import ConfigError, StudioConfig, ZenohSettings
from middleware.service import Service, ServiceConfig
from middleware.session import open_router

log = logging.getLogger("studio.launcher")

# Service kinds → module with main(cfg) and a run_main entry. Variants register by type string.
KINDS: dict[str, str] = {
    "sim": "robot_sim.service",
    "person_tracker": "services.person_tracker.service",
    "overhead_tracker": "services.overhead_tracker.service",
    "handover": "services.handover.service",
    "robot_controller": "services.robot_controller.service",
    "rundown": "services.rundown.service",
    "api": "gui_api.service",
    "dummy": "services.dummy",
}

BACKOFF_INITIAL_S = 0.5
BACKOFF_MAX_S = 10.0
HEALTHY_AFTER_S = 30.0
STOP_GRACE_S = 3.0


def module_for(kind: str) -> str:
    try:
        return KINDS[kind]
    except KeyError:
        raise ConfigError(f"services[].kind: unknown service kind {kind!r}; known: {sorted(KINDS)}") from None


def module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


@dataclass
class Child:
    name: str
    kind: str
    argv: list[str]
    proc: subprocess.Popen | None = None
    started: float = 0.0
    restarts: int = 0
    backoff: float = BACKOFF_INITIAL_S
    next_start: float = 0.0
    readers: list[threading.Thread] = field(default_factory=list)


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM if the launcher dies, even by SIGKILL (Linux)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _pump(stream, name: str, width: int) -> None:
    for raw in iter(stream.readline, b""):
        line = raw.decode(errors="replace").rstrip("\n")
        sys.stdout.write(f"{name:<{width}} | {line}\n")
        sys.stdout.flush()
    stream.close()


class Launcher:
    def __init__(self, studio: StudioConfig, config_path: str, only: list[str] | None = None,
                 connect: list[str] | None = None, env: dict[str, str] | None = None) -> None:
        self.studio = studio
        self.config_path = config_path
        self.connect = connect or []
        self.endpoints = self.connect or list(studio.router_listen)
        entries = [s for s in studio.services if only is None or s.name in only]
        unknown = set(only or []) - {s.name for s in studio.services}  # only=[]: router alone
        if unknown:
            raise ConfigError(f"--only: no service named {sorted(unknown)} in the studio config")
        self.children: list[Child] = []
        width = max([len(s.name) for s in entries] + [8])
        self.width = width
        self.env = dict(os.environ, **(env or {}), PYTHONUNBUFFERED="1")
        for s in entries:
            mod = module_for(s.kind)
            if not module_exists(mod):
                log.warning("service %s: module %s is not built yet, not started", s.name, mod)
                continue
            argv = [sys.executable, "-m", mod, "--name", s.name]
            for ep in self.endpoints:
                argv += ["--connect", ep]
            self.children.append(Child(s.name, s.kind, argv))
        self.stop = threading.Event()
        self.router = None
        self.svc: Service | None = None

    # -- lifecycle ---------------------------------------------------------
    def start(self) -> None:
        if not self.connect:
            self.router = open_router(self.studio.router_listen)
            log.info("embedded Zenoh router listening on %s", ", ".join(self.studio.router_listen))
        zs = ZenohSettings(mode="client", connect=self.endpoints)
        cfg = ServiceConfig(name="launcher" if not self.connect else f"launcher-{os.getpid()}",
                            kind="launcher", studio=self.studio, zenoh=zs)
        self.svc = Service(cfg, session=self.router, install_signals=False)
        payload = self.studio.model_dump_json().encode()
        self.svc.queryable(keys.config("studio"), lambda _k, _p: payload)
        for c in self.children:
            self._spawn(c)

    def _spawn(self, c: Child) -> None:
        c.proc = subprocess.Popen(c.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, start_new_session=True, env=self.env,
                                  preexec_fn=_die_with_parent)
        c.started = time.monotonic()
        t = threading.Thread(target=_pump, args=(c.proc.stdout, c.name, self.width), daemon=True)
        t.start()
        c.readers = [t]
        log.info("started %s (%s) pid %d", c.name, c.kind, c.proc.pid)

    def supervise_once(self) -> None:
        now = time.monotonic()
        for c in self.children:
            if c.proc is None:
                if now >= c.next_start:
                    self._spawn(c)
                    assert self.svc is not None
                    self.svc.event("restart", f"{c.name} restarted (restart #{c.restarts})",
                                   data={"service": c.name, "restarts": c.restarts})
                continue
            rc = c.proc.poll()
            if rc is None:
                if now - c.started > HEALTHY_AFTER_S:
                    c.backoff = BACKOFF_INITIAL_S
                continue
            c.restarts += 1
            c.proc = None
            c.next_start = now + c.backoff
            assert self.svc is not None
            self.svc.counters["restarts"] += 1
            self.svc.event("fault", f"{c.name} exited with code {rc}; restarting in {c.backoff:.1f} s",
                           data={"service": c.name, "exit_code": rc})
            c.backoff = min(c.backoff * 2, BACKOFF_MAX_S)

    def run(self) -> None:
        self.start()
        try:
            while not self.stop.wait(0.1):
                self.supervise_once()
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        procs = [c.proc for c in self.children if c.proc is not None]
        for p in procs:
            _signal_group(p, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for p in procs:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in procs:
            _signal_group(p, signal.SIGKILL)  # the whole group: no grandchild left behind
            try:
                p.wait(1.0)
            except subprocess.TimeoutExpired:
                log.error("pid %d did not die", p.pid)
        if self.svc is not None:
            self.svc.close()
        if self.router is not None:
            self.router.close()


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)
    except ProcessLookupError:
        pass


def up(studio: StudioConfig, config_path: str, only: list[str] | None, connect: list[str] | None) -> int:
    launcher = Launcher(studio, config_path, only, connect)

    def on_signal(signum, _frame):
        log.info("%s: stopping every service", signal.Signals(signum).name)
        launcher.stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f"studio {studio.name}: starting {len(launcher.children)} service(s): "
          + ", ".join(c.name for c in launcher.children), flush=True)
    launcher.run()
    return 0


def decode_status(data: bytes) -> schemas.ServiceStatus:
    return schemas.decode(schemas.ServiceStatus, data)
