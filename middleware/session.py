"""Open Zenoh sessions from the JSON5 files in ``deploy/zenoh/`` plus overrides.

One machine (default): ``studio up`` opens an embedded router on ``tcp/127.0.0.1:7447``
(multicast scouting off) and every service connects to it as a client. Another host:
``--connect tcp/HOST:7447`` or a config file named by ``ZENOH_CONFIG``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable

import zenoh

from .config import REPO_ROOT, ConfigError, ZenohSettings

ZENOH_DIR = REPO_ROOT / "deploy" / "zenoh"
_MODE_FILES = {"client": "client.json5", "router": "router.json5", "peer": "peer.json5"}


def build_config(mode: str = "client", connect: Iterable[str] | None = None,
                 listen: Iterable[str] | None = None, config_file: str | Path | None = None) -> zenoh.Config:
    """A zenoh.Config: the JSON5 file (explicit, else $ZENOH_CONFIG, else the mode's default file)
    with ``mode``, ``connect`` and ``listen`` overrides applied on top."""
    path = config_file or os.environ.get("ZENOH_CONFIG") or (ZENOH_DIR / _MODE_FILES[mode])
    path = Path(path)
    if not path.is_absolute() and not path.exists():
        path = REPO_ROOT / path
    try:
        conf = zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises ZError with the parser's message
        raise ConfigError(f"zenoh config {path}: {exc}") from None
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    connect = list(connect or [])
    listen = list(listen or [])
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    return conf


def open_session(settings: ZenohSettings | None = None, *, connect: Iterable[str] | None = None,
                 mode: str | None = None, listen: Iterable[str] | None = None) -> zenoh.Session:
    """Open a session; explicit ``connect``/``mode``/``listen`` override the settings."""
    s = settings or ZenohSettings()
    conf = build_config(mode or s.mode, connect if connect is not None else s.connect,
                        listen if listen is not None else s.listen, s.config_file)
    return zenoh.open(conf)


def open_router(listen: Iterable[str] = ("tcp/127.0.0.1:7447",), config_file: str | Path | None = None) -> zenoh.Session:
    """The embedded studio router (a zenoh session in router mode).

    Its JSON5 file: ``config_file``, else ``$STUDIO_ROUTER_CONFIG`` (e.g. the studio-LAN router with
    TLS and access control), else ``deploy/zenoh/router.json5``. ``$ZENOH_CONFIG`` is for clients.
    """
    path = config_file or os.environ.get("STUDIO_ROUTER_CONFIG") or ZENOH_DIR / "router.json5"
    return zenoh.open(build_config("router", listen=listen, config_file=path))
