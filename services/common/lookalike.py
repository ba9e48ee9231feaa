"""Whether someone who looks like the presenter may be near her, from the overhead tracker.

The overhead tracker lists the other people in her colours it sees on the floor (its ``others``,
overhead_tracker/people.py) and reports ``ambiguous`` while one is close. Two decisions rest on
a camera's head identity (person_tracker/identity.py) that only such a person can make wrong:
the person tracker's swap rule and the handover's refusal to re-anchor a track off the overhead
estimate. Both ask this window; with nobody like her near, a head that stops matching is her
own look changing, and the overhead estimate is the better evidence of where she is.

No I/O: overhead estimates in, a yes or no out.
"""
from __future__ import annotations

import math
import threading
from collections import deque

__all__ = ["LookalikeWindow"]


class LookalikeWindow:
    """Whether someone who looks like her may be near her, from the overhead tracker's estimates
    (its ``others``: the people in her colours, overhead_tracker/people.py): one was within
    ``radius_m`` of her, or the overhead was ``ambiguous``, in the ``memory_s`` before ``t`` (estimates
    of ``t`` itself are not read: in lockstep they may or may not have come yet). An estimate
    that knows is one with status tracking or ambiguous; with none in that time nothing is known
    and someone may be near. :meth:`observe` and :meth:`near` may be called from different threads."""

    def __init__(self, radius_m: float, memory_s: float) -> None:
        if not radius_m > 0 or not memory_s > 0:
            raise ValueError(f"radius_m and memory_s must be > 0, got {radius_m!r}, {memory_s!r}")
        self.radius_m, self.memory_s = float(radius_m), float(memory_s)
        self._seen: deque[tuple[float, bool]] = deque(maxlen=1024)
        self._lock = threading.Lock()

    def observe(self, t: float, status: str, x: float, y: float, others) -> None:
        if status not in ("tracking", "ambiguous"):
            return
        near = status == "ambiguous" or any(len(o) >= 2 and math.hypot(o[0] - x, o[1] - y) <= self.radius_m
                                            for o in others)
        with self._lock:
            self._seen.append((float(t), bool(near)))

    def near(self, t: float) -> bool:
        lo = t - self.memory_s
        with self._lock:
            window = [near for ts, near in self._seen if lo <= ts < t - 1e-9]
        return not window or any(window)
