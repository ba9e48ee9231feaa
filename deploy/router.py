"""The studio's Zenoh router as a process of its own (``router_mode: process`` in the studio
config): the launcher supervises it like any service, so a crashed router is restarted and every
client (services retry forever, see deploy/zenoh/client.json5) reconnects."""
from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading

from middleware.session import open_router


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio-router")
    ap.add_argument("--listen", action="append", required=True, metavar="ENDPOINT")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s [router] %(message)s")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    router = open_router(args.listen)
    logging.info("Zenoh router listening on %s", ", ".join(args.listen))
    try:
        stop.wait()
    finally:
        router.close()
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)
