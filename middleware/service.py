"""Service base: one OS process per studio service (paper Fig. 2: every device and tracker is a
separate node on the COSROBE bus).

A service has an importable ``main(cfg: ServiceConfig)``; :func:`run_main` is the command-line
entry that builds the config (from ``--config FILE`` or by querying the launcher's config
queryable) and calls it. :class:`Service` gives a service its Zenoh session, a liveliness token,
a 1 Hz ``ServiceStatus`` heartbeat, subscribers that count and drop malformed payloads (logging
once per key per minute), events, and a shutdown that always runs: SIGINT/SIGTERM set
``stop``; ``close()`` undeclares everything and closes the session.
"""
from __future__ import annotations

import argparse
import collections
import logging
import os
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Generic, TypeVar

import msgspec
import zenoh
from pydantic import BaseModel, ConfigDict

from . import keys, schemas
from .config import ConfigError, StudioConfig, ZenohSettings, load_studio, validate
from .session import open_session

log = logging.getLogger("studio")
M = TypeVar("M")

BAD_LOG_PERIOD_S = 60.0


class ServiceConfig(BaseModel):
    """Everything one service process needs: its name and kind, the studio, its params."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True)
    name: str
    kind: str
    studio: StudioConfig
    zenoh: ZenohSettings
    params: dict[str, Any] = {}


class Latest(Generic[M]):
    """Newest message per key of a subscription (keep-latest, never queue)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._msgs: dict[str, tuple[M, float]] = {}

    def _set(self, msg: M, key: str) -> None:
        with self._lock:
            self._msgs[key] = (msg, time.monotonic())

    def get(self, key: str | None = None) -> M | None:
        with self._lock:
            if key is None:
                if not self._msgs:
                    return None
                return max(self._msgs.values(), key=lambda mt: mt[1])[0]
            item = self._msgs.get(key)
            return item[0] if item else None

    def age(self, key: str | None = None) -> float:
        """Seconds since the newest message (inf if none)."""
        with self._lock:
            stamps = [t for k, (_, t) in self._msgs.items() if key is None or k == key]
        return time.monotonic() - max(stamps) if stamps else float("inf")

    def items(self) -> dict[str, M]:
        with self._lock:
            return {k: m for k, (m, _) in self._msgs.items()}


class _Pub:
    def __init__(self, pub: zenoh.Publisher) -> None:
        self._pub = pub

    def put(self, msg: Any) -> None:
        self._pub.put(schemas.encode(msg))

    def put_bytes(self, data: bytes) -> None:
        self._pub.put(data)

    def undeclare(self) -> None:
        self._pub.undeclare()

    def has_subscribers(self) -> bool:
        """Whether the bus knows a subscriber this publisher's messages would reach."""
        return bool(self._pub.matching_status.matching)


def event_data(data: dict[str, Any]) -> dict[str, Any]:
    """An Event's ``data`` as the bus carries it: scalar values as they are, anything else (a point,
    a list of positions) as compact JSON text, so that every consumer can decode the event."""
    return {k: v if v is None or isinstance(v, (str, bool, int, float))
            else msgspec.json.encode(v, enc_hook=float).decode() for k, v in data.items()}


class Service:
    """A running studio service: session, liveliness, heartbeat, safe subscriptions."""

    def __init__(self, cfg: ServiceConfig, *, session: zenoh.Session | None = None,
                 heartbeat_s: float = 1.0, install_signals: bool = True) -> None:
        self.cfg = cfg
        self.name = cfg.name
        self.kind = cfg.kind
        self.studio = cfg.studio
        self.stop = threading.Event()
        self.counters: collections.Counter[str] = collections.Counter()
        self.gauges: dict[str, float] = {}
        self.state = "starting"  # "running" once the service is set up (mark_ready); then "stopping"
        early = _take_early(cfg.name) if session is None else None
        self._own_session = session is None
        self.session = session or (early.session if early else open_session(cfg.zenoh, user=cfg.name))
        self._declared: list[Any] = []
        self._bad_logged: dict[str, float] = {}
        self._lock = threading.Lock()
        self._started = time.time()
        self._status_pub = self.session.declare_publisher(keys.status(self.name),
                                                          congestion_control=zenoh.CongestionControl.BLOCK)
        self._event_pub = self.session.declare_publisher(keys.event(self.name),
                                                         congestion_control=zenoh.CongestionControl.BLOCK)
        self._token = early.token if early and early.token is not None else \
            self.session.liveliness().declare_token(keys.alive(self.name))
        self._heartbeat_s = heartbeat_s
        self._hb = threading.Thread(target=self._heartbeat_loop, name=f"{self.name}-heartbeat", daemon=True)
        self._hb.start()
        if install_signals and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._on_signal)
            signal.signal(signal.SIGTERM, self._on_signal)

    # -- lifecycle -----------------------------------------------------------
    def _on_signal(self, signum: int, _frame: Any) -> None:
        log.info("%s: %s received, stopping", self.name, signal.Signals(signum).name)
        self.stop.set()

    def __enter__(self) -> "Service":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.stop.set()
        self.state = "stopping"
        for d in reversed(self._declared):
            try:
                d.undeclare()
            except Exception:  # already gone with a closed session
                pass
        self._declared.clear()
        try:
            self._token.undeclare()
            self._status_pub.undeclare()
            self._event_pub.undeclare()
        except Exception:
            pass
        if self._own_session and not self.session.is_closed():
            self.session.close()

    def mark_ready(self) -> None:
        """The service is set up and serving: its heartbeat says ``state: running`` from now on
        (announced at once, not at the next beat), which is what ``/health`` and ``studio up`` wait for."""
        if self.state != "starting":
            return
        self.state = "running"
        try:
            self._status_pub.put(schemas.encode(self.status()))
        except Exception:
            self._log_limited("heartbeat", "heartbeat publish failed")

    def run(self, step: Callable[[], None] | None = None, period_s: float | None = None,
            ready: bool = True) -> None:
        """Block until stop; call ``step`` every ``period_s`` if given (errors counted, not fatal).

        Entering the loop marks the service ready (``ready=False``: the service calls
        :meth:`mark_ready` itself, e.g. the API once its HTTP server answers)."""
        if ready:
            self.mark_ready()
        next_t = time.monotonic()
        while not self.stop.is_set():
            if step is None:
                self.stop.wait(0.2)
                continue
            try:
                step()
            except Exception:
                self.counters["step_errors"] += 1
                self._log_limited("step", "step failed", exc_info=True)
            if period_s:
                next_t += period_s
                delay = next_t - time.monotonic()
                if delay < -period_s:  # fell behind: resynchronise, never burst
                    next_t = time.monotonic()
                elif delay > 0:
                    self.stop.wait(delay)

    # -- publishing ------------------------------------------------------------
    def publisher(self, key: str, *, drop_when_congested: bool = False, **kw: Any) -> _Pub:
        """A publisher on ``key``. Its messages block while the link is congested: Zenoh's default
        drops a message (a large frame's fragments, and whatever small message queues behind it)
        when the transmit queue has not drained within a millisecond, which a loaded machine
        does. Only a stream where the newest message supersedes the rest (real-time frames) asks
        for ``drop_when_congested``."""
        kw.setdefault("congestion_control", zenoh.CongestionControl.DROP if drop_when_congested
                      else zenoh.CongestionControl.BLOCK)
        pub = self.session.declare_publisher(key, **kw)
        self._declared.append(pub)
        return _Pub(pub)

    def put(self, key: str, msg: Any) -> None:
        self.session.put(key, schemas.encode(msg), congestion_control=zenoh.CongestionControl.BLOCK)

    def event(self, kind: str, reason: str, **fields: Any) -> schemas.Event:
        if fields.get("data"):
            fields["data"] = event_data(fields["data"])
        ev = schemas.Event(source=self.name, kind=kind, reason=reason, wall_time=time.time(), **fields)
        self.counters[f"events_{kind}"] += 1
        try:
            self._event_pub.put(schemas.encode(ev))
        except Exception:
            self._log_limited("event", "event publish failed", exc_info=True)
        log.info("%s event %s: %s", self.name, kind, reason)
        return ev

    def status(self) -> schemas.ServiceStatus:
        return schemas.ServiceStatus(
            service=self.name, kind=self.kind, pid=os.getpid(), host=socket.gethostname(),
            started_wall=self._started, wall_time=time.time(), state=self.state,
            counters=dict(self.counters), gauges=dict(self.gauges))

    def _heartbeat_loop(self) -> None:
        while not self.stop.wait(self._heartbeat_s):
            try:
                self._status_pub.put(schemas.encode(self.status()))
            except Exception:
                if self.stop.is_set():
                    return
                self._log_limited("heartbeat", "heartbeat publish failed")

    # -- subscribing -------------------------------------------------------------
    def _log_limited(self, key: str, msg: str, *args: Any, exc_info: bool = False) -> None:
        now = time.monotonic()
        with self._lock:
            last = self._bad_logged.get(key)
            if last is not None and now - last < BAD_LOG_PERIOD_S:
                return
            self._bad_logged[key] = now
        log.warning("%s: " + msg, self.name, *args, exc_info=exc_info)

    def _decoder(self, cls: type[M], callback: Callable[[M, str], None]) -> Callable[[zenoh.Sample], None]:
        def handler(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            if sample.kind != zenoh.SampleKind.PUT:
                return
            try:
                msg = schemas.decode(cls, sample.payload.to_bytes())
            except schemas.MessageError as exc:
                self.counters["bad_messages"] += 1
                self._log_limited(key, "dropped bad message on %s: %s", key, exc)
                return
            try:
                callback(msg, key)
            except Exception:
                self.counters["callback_errors"] += 1
                self._log_limited("cb:" + key, "handler for %s failed", key, exc_info=True)
        return handler

    def subscribe(self, key: str, cls: type[M], callback: Callable[[M, str], None]) -> zenoh.Subscriber:
        sub = self.session.declare_subscriber(key, self._decoder(cls, callback))
        self._declared.append(sub)
        return sub

    def unsubscribe(self, sub: zenoh.Subscriber) -> None:
        """Undeclare a subscriber of ``subscribe`` before the service closes."""
        if sub in self._declared:
            self._declared.remove(sub)
        sub.undeclare()

    def latest(self, key: str, cls: type[M]) -> Latest[M]:
        store: Latest[M] = Latest()
        self.subscribe(key, cls, store._set)
        return store

    def subscribe_liveliness(self, key: str, callback: Callable[[str, bool], None], history: bool = True) -> Any:
        """callback(key, alive) when a token under ``key`` appears (True) or goes (False)."""
        def handler(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                self.counters["callback_errors"] += 1
                self._log_limited("live:" + key, "liveliness handler failed", exc_info=True)
        sub = self.session.liveliness().declare_subscriber(key, handler, history=history)
        self._declared.append(sub)
        return sub

    def declare_token(self, key: str) -> Any:
        tok = self.session.liveliness().declare_token(key)
        self._declared.append(tok)
        return tok

    # -- queries -------------------------------------------------------------------
    def query(self, key: str, cls: type[M], timeout: float = 1.0, payload: bytes | None = None) -> list[M]:
        out: list[M] = []
        kw: dict[str, Any] = {"timeout": timeout}
        if payload is not None:
            kw["payload"] = payload
        for reply in self.session.get(key, **kw):
            if reply.ok is None:
                continue
            try:
                out.append(schemas.decode(cls, reply.ok.payload.to_bytes()))
            except schemas.MessageError as exc:
                self.counters["bad_messages"] += 1
                self._log_limited("q:" + key, "bad reply on %s: %s", key, exc)
        return out

    def queryable(self, key: str, handler: Callable[[str, bytes | None], bytes | None]) -> zenoh.Queryable:
        """handler(selector_key, payload) -> reply bytes (None: no reply). Errors → reply_err."""
        def on_query(query: zenoh.Query) -> None:
            qkey = str(query.key_expr)
            payload = query.payload.to_bytes() if query.payload is not None else None
            try:
                reply = handler(qkey, payload)
            except (schemas.MessageError, ConfigError, ValueError, KeyError) as exc:
                self.counters["bad_queries"] += 1
                query.reply_err(str(exc).encode())
                return
            except Exception as exc:
                self.counters["query_errors"] += 1
                self._log_limited("qh:" + key, "query handler for %s failed", key, exc_info=True)
                query.reply_err(f"internal error: {type(exc).__name__}".encode())
                return
            if reply is not None:
                query.reply(key if "*" not in key else qkey, reply)
        q = self.session.declare_queryable(key, on_query)
        self._declared.append(q)
        return q


# ------------------------------------------------------------------------------- CLI entry
def setup_logging(name: str) -> None:
    level = os.environ.get("STUDIO_LOG", "INFO").upper()
    logging.basicConfig(level=getattr(logging, level, logging.INFO),
                        format=f"%(asctime)s %(levelname)s [{name}] %(message)s", stream=sys.stderr)


def fetch_studio(session: zenoh.Session, timeout: float = 10.0) -> StudioConfig:
    """Ask the launcher's config queryable for the studio config (retrying until ``timeout``)."""
    deadline = time.monotonic() + timeout
    while True:
        for reply in session.get(keys.config("studio"), timeout=1.0):
            if reply.ok is not None:
                data = msgspec.json.decode(reply.ok.payload.to_bytes())
                return validate(StudioConfig, data, "config served by the launcher")
        if time.monotonic() > deadline:
            raise ConfigError(f"no studio config served on {keys.config('studio')} within {timeout:.0f} s "
                              "(is `studio up` running, or pass --config FILE)")
        time.sleep(0.2)


def build_service_config(kind: str, name: str, studio: StudioConfig, zenoh_settings: ZenohSettings,
                         params: dict[str, Any] | None = None) -> ServiceConfig:
    entry_params: dict[str, Any] = {}
    for s in studio.services:
        if s.name == name:
            entry_params = dict(s.params)
    entry_params.update(params or {})
    return ServiceConfig(name=name, kind=kind, studio=studio, zenoh=zenoh_settings, params=entry_params)


@dataclass
class _Early:
    """A session (and liveliness token) opened before the service's own imports, for its Service."""

    name: str
    session: zenoh.Session
    token: Any = None


_early: _Early | None = None


def _take_early(name: str) -> _Early | None:
    global _early
    e, _early = _early, None
    if e is not None and e.name != name:  # not ours (a test building several services): close it
        e.session.close()
        return None
    return e


def _parser(kind: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=f"studio-{kind}")
    ap.add_argument("--name", default=kind, help="service name (its entry in the studio config)")
    ap.add_argument("--config", help="studio YAML; default: fetch from the launcher over Zenoh")
    ap.add_argument("--connect", action="append", help="Zenoh endpoint to connect to (repeatable)")
    ap.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                    help="override a service param (YAML value)")
    return ap


def _zenoh_settings(args: argparse.Namespace) -> tuple[ZenohSettings, StudioConfig | None]:
    studio = load_studio(args.config) if args.config else None
    zs = studio.zenoh if studio else ZenohSettings()
    if args.connect:
        zs = zs.model_copy(update={"connect": args.connect})
    return zs, studio


def early_start(kind: str, argv: list[str]) -> None:
    """Join the bus and declare this service's liveliness token now, before its slow imports.

    Called by :mod:`middleware.boot`; :func:`run_main` and :class:`Service` then reuse the
    session and the token, so the process is listed by ``studio devices`` while numpy, OpenCV,
    filterpy and numba still load.
    Errors are left to :func:`run_main`, which reports them with the key path.
    """
    global _early
    args, _ = _parser(kind).parse_known_args(argv)
    try:
        session = open_session(_zenoh_settings(args)[0], user=args.name)
    except Exception:  # a bad config or endpoint: run_main says what is wrong
        return
    _early = _Early(args.name, session, session.liveliness().declare_token(keys.alive(args.name)))


def run_main(kind: str, main: Callable[[ServiceConfig], None], argv: list[str] | None = None) -> None:
    """Command-line entry of a service process: ``python -m services.X --name N [--config F] [--connect E]``."""
    global _early
    ap = _parser(kind)
    args = ap.parse_args(argv)
    setup_logging(args.name)
    import yaml

    params: dict[str, Any] = {}
    for kv in args.param:
        k, sep, v = kv.partition("=")
        if not sep:
            ap.error(f"--param {kv!r}: expected KEY=VALUE")
        params[k] = yaml.safe_load(v)
    try:
        zs, studio = _zenoh_settings(args)
        if studio is None:
            # one session for the config query and the service (opened early by middleware.boot, or now)
            if _early is None:
                _early = _Early(args.name, open_session(zs, user=args.name))
            studio = fetch_studio(_early.session)
        cfg = build_service_config(kind, args.name, studio, zs, params)
        main(cfg)
    except ConfigError as exc:
        log.error("%s: %s", args.name, exc)
        code = 2
    except KeyboardInterrupt:
        code = 0
    else:
        code = 0
    if _early is not None and not _early.session.is_closed():  # a config error before the Service took it
        _early.session.close()
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # zenoh's runtime threads must not hold the process open after close
