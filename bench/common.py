"""Shared benchmark plumbing: the JSON shape of docs/metrics.md, machine facts, tables, intervals."""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
from pathlib import Path
from typing import Any, Iterable

# where results go unless a bench's --out says otherwise; $STUDIO_BENCH_RESULTS redirects every
# bench at once (the smoke tests: tiny runs must not overwrite the committed figures)
RESULTS = Path(os.environ.get("STUDIO_BENCH_RESULTS") or Path(__file__).resolve().parent / "results")


def single_thread() -> None:
    """One thread everywhere (numpy BLAS, OpenCV) for single-core figures."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
        os.environ[var] = "1"
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:
        pass


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n (fractions; NaN for n = 0)."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def median_ci(values: Iterable[float], z: float = 1.96) -> tuple[float, float] | None:
    """Distribution-free 95 % interval of the median: the order statistics at n/2 ∓ z·√n/2
    (the binomial's normal approximation); None below 6 values, where no such interval exists."""
    x = sorted(values)
    n = len(x)
    if n < 6:
        return None
    lo = max(0, int(math.floor(n / 2 - z * math.sqrt(n) / 2)))
    hi = min(n - 1, int(math.ceil(n / 2 + z * math.sqrt(n) / 2)) - 1)
    return (x[lo], x[hi])


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine(renderer: str | None = None) -> dict[str, Any]:
    m: dict[str, Any] = {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()}
    if renderer:
        m["renderer"] = renderer
    return m


REPO = Path(__file__).resolve().parent.parent


def portable(value: Any) -> Any:
    """``value`` with every absolute path in its strings made machine-independent: a path inside
    the repository by its repository path, any other by what it is (a results file names no
    folder of the machine it ran on)."""
    if isinstance(value, dict):
        return {k: portable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [portable(v) for v in value]
    if isinstance(value, Path):
        value = str(value)
    # a folder of this machine, not a URL path such as an endpoint's "/console"
    if isinstance(value, str) and value.startswith("/") and len(Path(value).parts) > 1 \
            and Path("/", Path(value).parts[1]).is_dir():
        try:
            return str(Path(value).resolve().relative_to(REPO))
        except ValueError:
            return "a path outside the repository"
    return value


def write(bench: str, rows: list[dict[str, Any]], options: dict[str, Any], renderer: str | None = None,
          out_dir: Path | None = None) -> Path:
    doc = {
        "bench": bench,
        "version": 1,
        "created": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": machine(renderer),
        "options": portable(options),
        "rows": rows,
    }
    out = (out_dir or RESULTS)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{bench.replace('-', '_')}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    return path


def table(rows: Iterable[dict[str, Any]], columns: list[str]) -> str:
    """A GitHub-markdown table of ``columns`` (numbers to 3 significant decimals)."""
    def fmt(v: Any) -> str:
        if v is None:
            return "–"
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |")
    return "\n".join(lines)
