"""A dummy service whose import blocks until the file named by $STUDIO_TEST_GATE exists.

Stands in for a service with slow imports (numba, filterpy): tests/test_boot.py shows that
``middleware.boot`` puts the service on the bus before its module has finished importing.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from services.dummy import main  # noqa: F401 — the service's entry point

_gate = Path(os.environ["STUDIO_TEST_GATE"])
_deadline = time.monotonic() + 60
while not _gate.exists() and time.monotonic() < _deadline:
    time.sleep(0.05)
