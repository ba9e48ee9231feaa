"""`studio bench middleware`: one-way latency and throughput between two processes.

Paths: ``client-router-client`` (two client processes through the embedded studio router, which
runs in the bench process itself) and ``peer-peer`` (the subscriber listens, the publisher
connects). Payloads: 64 B (control messages) and 640×480×3 (one RGB frame). The send time
(CLOCK_MONOTONIC, shared by all processes of the machine) travels in the first 8 bytes.
"""
from __future__ import annotations

import argparse
import json
import struct
import subprocess
import sys
import time

import numpy as np

from bench.common import table, write

KEY = "studio/v1/bench/payload"
FRAME_BYTES = 640 * 480 * 3


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _session(mode: str, connect: list[str], listen: list[str]):
    from middleware.session import open_session

    return open_session(mode=mode, connect=connect, listen=listen)


def run_sub(args) -> None:
    s = _session(args.mode, args.connect, args.listen)
    lat: list[int] = []
    first = [0]
    last = [0]

    def on(sample):
        now = time.monotonic_ns()
        data = sample.payload.to_bytes()
        (sent,) = struct.unpack_from("<q", data)
        if sent < 0:  # throughput phase marker
            if not first[0]:
                first[0] = now
            last[0] = now
            lat.append(-1)
        else:
            lat.append(now - sent)

    sub = s.declare_subscriber(KEY, on)
    print("ready", flush=True)
    sys.stdin.readline()  # the publisher is done
    time.sleep(0.3)
    latencies = [x for x in lat if x >= 0]
    tput = sum(1 for x in lat if x < 0)
    span = (last[0] - first[0]) / 1e9 if tput > 1 else 0.0
    print(json.dumps({"latencies_ns": latencies, "tput_count": tput, "tput_span_s": span}), flush=True)
    sub.undeclare()
    s.close()


def run_pub(args) -> None:
    s = _session(args.mode, args.connect, args.listen)
    pub = s.declare_publisher(KEY)
    body = bytearray(args.size)
    time.sleep(0.5)  # let routes establish
    period = 1.0 / args.rate
    nxt = time.monotonic()
    for _ in range(args.count):
        struct.pack_into("<q", body, 0, time.monotonic_ns())
        pub.put(body)  # a bytearray goes in without an extra Python-side copy
        nxt += period
        d = nxt - time.monotonic()
        if d > 0:
            time.sleep(d)
    struct.pack_into("<q", body, 0, -1)
    payload = bytes(body)
    t_end = time.monotonic() + args.tput_s
    while time.monotonic() < t_end:
        pub.put(payload)
    time.sleep(0.2)
    print("done", flush=True)
    pub.undeclare()
    s.close()


def _child(role: str, extra: list[str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bench.middleware", "--role", role, *extra],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def measure(path: str, size: int, count: int, rate: float, tput_s: float) -> dict:
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    router = None
    if path == "client-router-client":
        from middleware.session import open_router

        router = open_router([ep])
        sub_args = ["--mode", "client", "--connect", ep]
        pub_args = ["--mode", "client", "--connect", ep]
    else:
        sub_args = ["--mode", "peer", "--listen", ep]
        pub_args = ["--mode", "peer", "--connect", ep]
    sub = _child("sub", sub_args)
    try:
        assert sub.stdout is not None and sub.stdin is not None
        if sub.stdout.readline().strip() != "ready":
            raise RuntimeError("subscriber did not start")
        pub = _child("pub", pub_args + ["--size", str(size), "--count", str(count), "--rate", str(rate),
                                        "--tput-s", str(tput_s)])
        out, _ = pub.communicate(timeout=120)
        sub.stdin.write("done\n")
        sub.stdin.flush()
        res = json.loads(sub.stdout.readline())
        sub.wait(10)
    finally:
        if sub.poll() is None:
            sub.kill()
        if router is not None:
            router.close()
    lat_us = np.asarray(res["latencies_ns"], float) / 1e3
    tput = res["tput_count"] / res["tput_span_s"] if res["tput_span_s"] > 0 else 0.0
    return {"path": path, "payload_bytes": size, "messages": int(lat_us.size),
            "latency_p50_us": float(np.percentile(lat_us, 50)) if lat_us.size else None,
            "latency_p99_us": float(np.percentile(lat_us, 99)) if lat_us.size else None,
            "throughput_msgs_per_s": float(tput),
            "lost": int(count - lat_us.size)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench middleware")
    ap.add_argument("--role", choices=["sub", "pub"], help=argparse.SUPPRESS)
    ap.add_argument("--mode", default="client", help=argparse.SUPPRESS)
    ap.add_argument("--connect", action="append", default=[], help=argparse.SUPPRESS)
    ap.add_argument("--listen", action="append", default=[], help=argparse.SUPPRESS)
    ap.add_argument("--size", type=int, default=64, help=argparse.SUPPRESS)
    ap.add_argument("--count", type=int, default=1000, help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, default=500, help=argparse.SUPPRESS)
    ap.add_argument("--tput-s", type=float, default=2.0, help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="fewer messages (≤ 2 minutes)")
    args = ap.parse_args(argv)
    if args.role == "sub":
        run_sub(args)
        return 0
    if args.role == "pub":
        run_pub(args)
        return 0
    n_small, n_frame, tput_s = (500, 100, 1.0) if args.quick else (5000, 750, 3.0)
    rows = []
    for path in ("client-router-client", "peer-peer"):
        rows.append(measure(path, 64, n_small, 1000.0, tput_s))
        rows.append(measure(path, FRAME_BYTES, n_frame, 25.0, tput_s))
    out = write("middleware", rows, {"quick": args.quick, "threads": 1})
    print(table(rows, ["path", "payload_bytes", "messages", "latency_p50_us", "latency_p99_us",
                       "throughput_msgs_per_s", "lost"]))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
