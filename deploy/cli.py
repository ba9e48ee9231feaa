"""The ``studio`` command: ``up``, ``status``, ``devices``, ``ready``, ``sim``, ``record``, ``bench``, ``calibrate``."""
from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import time

import msgspec

from middleware import keys, schemas
from middleware.config import DEFAULT_STUDIO, ConfigError, load_studio

# Subcommands implemented elsewhere: name -> "module:function(argv)".
DELEGATED = {
    "sim": "robot_sim.cli:sim_main",
    "record": "robot_sim.cli:record_main",
    "calibrate": "deploy.calibrate:main",
    "scenario": "robot_sim.generate:main",
}
BENCHES = ("middleware", "startup", "sim", "tracker2d", "overhead", "closed-loop", "handover", "rundown", "api",
           "real", "shot_recall", "demo", "console")


def _delegate(target: str, argv: list[str]) -> int:
    mod, _, fn = target.partition(":")
    try:
        func = getattr(importlib.import_module(mod), fn)
    except ModuleNotFoundError as exc:
        print(f"studio: {target} is not available in this build ({exc})", file=sys.stderr)
        return 2
    rc = func(argv)
    return int(rc or 0)


def _client(connect: list[str] | None, config: str | None = None):
    """A client of the running studio; signs in with its config's bus credentials (the default
    studio's unless ``config`` names another)."""
    from middleware.session import open_studio_client

    return open_studio_client(load_studio(config), connect or ["tcp/127.0.0.1:7447"])


def _statuses(session, wait_s: float) -> dict[str, tuple[schemas.ServiceStatus, float]]:
    seen: dict[str, tuple[schemas.ServiceStatus, float]] = {}

    def on(sample):
        try:
            st = schemas.decode(schemas.ServiceStatus, sample.payload.to_bytes())
        except schemas.MessageError:
            return
        seen[st.service] = (st, time.time())

    sub = session.declare_subscriber(keys.STATUS_ALL, on)
    time.sleep(wait_s)
    sub.undeclare()
    return seen


def _alive(session) -> list[str]:
    names = []
    for reply in session.liveliness().get(keys.ALIVE_ALL, timeout=2.0):
        if reply.ok is not None:
            names.append(keys.last_segment(reply.ok.key_expr))
    return sorted(set(names))


def cmd_status(args) -> int:
    s = _client(args.connect, args.config)
    try:
        alive = _alive(s)
        sts = _statuses(s, 1.5)
    finally:
        s.close()
    if not alive:
        print("no live service (is `studio up` running?)")
        return 1
    print(f"{'service':<22} {'kind':<18} {'pid':>7} {'heartbeat age':>14}  counters")
    for name in alive:
        st = sts.get(name)
        if st is None:
            print(f"{name:<22} {'?':<18} {'?':>7} {'none yet':>14}")
            continue
        age = time.time() - st[0].wall_time
        counters = ", ".join(f"{k}={v}" for k, v in sorted(st[0].counters.items())[:6])
        print(f"{name:<22} {st[0].kind:<18} {st[0].pid:>7} {age:>12.2f} s  {counters}")
    return 0


def cmd_devices(args) -> int:
    s = _client(args.connect, args.config)
    try:
        alive = _alive(s)
        studio = None
        for reply in s.get(keys.config("studio"), timeout=2.0):
            if reply.ok is not None:
                studio = msgspec.json.decode(reply.ok.payload.to_bytes())
    finally:
        s.close()
    print("live services:")
    for name in alive:
        print(f"  {name}")
    if studio:
        print("robots:")
        for r in studio["robots"]:
            print(f"  {r['id']:<10} {r['model']:<7} camera {r['camera']['id']}")
        print("overhead cameras:")
        for c in studio["overhead"]["cameras"]:
            print(f"  {c['id']}")
    return 0 if alive else 1


def cmd_up(args) -> int:
    from deploy import launcher

    try:
        studio = load_studio(args.config)
    except ConfigError as exc:
        print(f"studio up: {exc}", file=sys.stderr)
        return 2
    try:
        return launcher.up(studio, str(args.config or DEFAULT_STUDIO), args.only, args.connect,
                           status_period_s=args.status_every)
    except ConfigError as exc:
        print(f"studio up: {exc}", file=sys.stderr)
        return 2


def cmd_run(args) -> int:
    """Run one configured service in the foreground (what systemd units call)."""
    from deploy import launcher

    try:
        studio = load_studio(args.config)
        entry = studio.service(args.name)
        module = launcher.module_for(entry.kind)
    except (ConfigError, KeyError) as exc:
        print(f"studio run: {exc}", file=sys.stderr)
        return 2
    if studio.bus.auth:  # the service signs in with <data_dir>/zenoh-auth/NAME.password
        from middleware import acl

        os.environ.setdefault(acl.ENV_AUTH_DIR, str(acl.auth_dir(studio)))
    argv = [sys.executable, "-m", module, "--name", args.name]
    if args.config:
        argv += ["--config", args.config]
    for ep in args.connect or []:
        argv += ["--connect", ep]
    os.execv(sys.executable, argv)
    return 0  # not reached


def cmd_router(args) -> int:
    """The studio router and config queryable alone (no service): the hub of a multi-host studio."""
    from deploy import launcher

    try:
        studio = load_studio(args.config)
    except ConfigError as exc:
        print(f"studio router: {exc}", file=sys.stderr)
        return 2
    return launcher.up(studio, str(args.config or DEFAULT_STUDIO), only=[], connect=None)


def cmd_ready(args) -> int:
    """Wait until the REST API's /health answers 200 (every configured service ready)."""
    from deploy.ready import wait_ready

    url = args.url
    if url is None:
        try:
            api = load_studio(args.config).api
        except ConfigError as exc:
            print(f"studio ready: {exc}", file=sys.stderr)
            return 2
        url = f"http://{'127.0.0.1' if api.host in ('0.0.0.0', '::') else api.host}:{api.port}/api/v1/health"
    return wait_ready(url, args.wait)


def cmd_bench(args, rest: list[str]) -> int:
    name = args.name.replace("-", "_")
    return _delegate(f"bench.{name}:main", rest)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=os.environ.get("STUDIO_LOG", "INFO").upper(),
                        format="%(asctime)s %(levelname)s [%(name)s] %(message)s")
    if argv and argv[0] in DELEGATED:
        return _delegate(DELEGATED[argv[0]], argv[1:])
    ap = argparse.ArgumentParser(prog="studio", description="Robotic TV cameras that keep the presenter in frame.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("up", help="start the router and every configured service")
    p.add_argument("--config", help=f"studio YAML (default {DEFAULT_STUDIO})")
    p.add_argument("--only", nargs="+", metavar="NAME", help="start only these services")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="join another host's router (e.g. tcp/10.0.0.1:7447) instead of running one")
    p.add_argument("--status-every", type=float, default=5.0, metavar="S",
                   help="print a status line per camera every S seconds (0: never)")
    for name, fn in (("status", cmd_status), ("devices", cmd_devices)):
        q = sub.add_parser(name, help=f"{name} of the running studio")
        q.add_argument("--connect", action="append", metavar="ENDPOINT")
        q.add_argument("--config", help=f"studio YAML whose data_dir holds the bus credentials (default {DEFAULT_STUDIO})")
        q.set_defaults(fn=fn)
    r = sub.add_parser("run", help="run one configured service in the foreground (systemd)")
    r.add_argument("name")
    r.add_argument("--config")
    r.add_argument("--connect", action="append", metavar="ENDPOINT")
    r.set_defaults(fn=cmd_run)
    rt = sub.add_parser("router", help="run only the studio router and config queryable")
    rt.add_argument("--config")
    rt.set_defaults(fn=cmd_router)
    rd = sub.add_parser("ready", help="wait until GET /health answers 200 (exit 0) or --wait ends (exit 1)")
    rd.add_argument("--url", help="health URL (default: the studio config's api host and port)")
    rd.add_argument("--config")
    rd.add_argument("--wait", type=float, default=0.0, metavar="S", help="seconds to keep polling (0: ask once)")
    rd.set_defaults(fn=cmd_ready)
    b = sub.add_parser("bench", help="run a benchmark: " + ", ".join(BENCHES))
    b.add_argument("name", choices=BENCHES)
    for name in DELEGATED:
        sub.add_parser(name, help=f"see `studio {name} --help`")
    args, rest = ap.parse_known_args(argv)
    if args.cmd == "bench":
        return cmd_bench(args, rest)
    if rest:
        ap.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.cmd == "up":
        return cmd_up(args)
    try:
        return args.fn(args)
    except ConfigError as exc:  # a bad config or missing bus credentials: the message, not a traceback
        print(f"studio {args.cmd}: {exc}", file=sys.stderr)
        return 2


def entry() -> None:
    code = main()
    sys.stdout.flush()
    os._exit(code)  # do not wait on zenoh runtime threads


if __name__ == "__main__":
    entry()
