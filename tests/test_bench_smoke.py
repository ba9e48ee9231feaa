"""Bench smoke tier: every ``studio bench NAME`` runs with a tiny span as a real process and writes a
JSON with the documented shape and metric names (bench/schema.py) — a bench that breaks, or renames
a metric, fails CI. The checker itself is shown to fail on a renamed metric."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from bench.schema import METRICS, check_file, problems
from tests.conftest import REPO

pytestmark = pytest.mark.bench_smoke

# (bench, tiny-span arguments): seconds of work each, not the bench's figures
TINY = {
    "middleware": ["--quick"],
    "sim": ["--quick", "--frames", "3"],
    "tracker2d": ["--quick", "--frames", "8", "--scenarios", "greenwall_walk", "--methods", "ccd_kalman",
                  "opencv_mil"],
    "overhead": ["--quick", "--frames", "8", "--scenarios", "greenwall_walk", "--particles", "200",
                 "--record-missing"],
    "api": ["--quick", "--clients", "4", "--duration", "1"],
    "startup": ["--quick", "--config", "deploy/studio-1robot.yaml"],
    "closed-loop": ["--frames", "12", "--scenarios", "greenwall_walk", "--realtime-s", "0"],
    # a written scenario and the long-run family's generated one (handover_long.json beside it)
    "handover": ["--frames", "12", "--scenarios", "startup_random", "generated", "--seeds", "0"],
    "rundown": ["--quick", "--period", "0.5"],
    "demo": ["--minutes", "0.25"],
    "real": ["--methods", "ccd_kalman", "static", "--subset", "reporting"],  # on a generated sequence
    "shot_recall": ["--quick", "--pairs", "1", "--trials", "2", "--pybullet-trials", "0"],
    "console": ["--loads", "1", "--seconds", "2", "--takes", "2"],
}
FULL_STACK = {"closed-loop", "handover", "rundown", "demo", "startup", "api", "console"}


def _run(name: str, tmp_path) -> subprocess.CompletedProcess:
    args = list(TINY[name])
    if name in ("tracker2d", "overhead"):  # recorded by the bench itself, as on a fresh clone
        args += ["--recordings", str(tmp_path / "recordings")]
    if name == "real":  # no public footage in CI: a sequence in the same layout, made here
        args += _generated_sequence(tmp_path / "real")
    env = dict(os.environ, STUDIO_BENCH_RESULTS=str(tmp_path / "results"))  # never the committed figures
    return subprocess.run([sys.executable, "-m", "deploy.cli", "bench", name, *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)


def _generated_sequence(root) -> list[str]:
    """An OTB-layout sequence of scikit-image's astronaut photograph moving 3 px a frame, with its
    head box as ground truth, and a manifest naming it: ``--sequences``/``--manifest`` arguments."""
    import cv2
    import numpy as np
    import yaml
    from skimage import data

    img = np.ascontiguousarray(data.astronaut()[..., ::-1])
    folder = root / "Astronaut"
    (folder / "img").mkdir(parents=True)
    lines = []
    for k in range(12):
        m = np.float32([[1, 0, 3 * k], [0, 1, 0]])
        cv2.imwrite(str(folder / "img" / f"{k + 1:04d}.jpg"), cv2.warpAffine(img, m, (512, 512),
                                                                           borderMode=cv2.BORDER_REPLICATE))
        lines.append(f"{161 + 3 * k},15,136,150")  # the head, hand-measured, 1-based
    (folder / "groundtruth_rect.txt").write_text("\n".join(lines) + "\n")
    manifest = root / "manifest.yaml"
    manifest.write_text(yaml.safe_dump({"sequences": {"Astronaut": {
        "box": "head", "upscale": 1, "framing": "tv", "subset": "reporting", "fps": 30,
        "source": "generated from scikit-image's data.astronaut()", "licence": "public domain (NASA photograph)"}}}))
    return ["--sequences", str(root), "--manifest", str(manifest)]


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in FULL_STACK else n
                                  for n in TINY])
def test_bench_runs_and_writes_the_documented_metrics(name, tmp_path):
    r = _run(name, tmp_path)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-3000:])
    path = tmp_path / "results" / f"{name.replace('-', '_')}.json"
    assert path.is_file(), r.stderr[-2000:]
    assert check_file(path) == []
    if name == "handover":
        assert check_file(tmp_path / "results" / "handover_long.json") == []


def test_every_bench_has_a_smoke_run():
    from deploy.cli import BENCHES

    assert set(BENCHES) <= set(TINY)
    assert {b.replace("-", "_") for b in BENCHES} <= set(METRICS)


def test_the_checker_fails_on_a_renamed_metric(tmp_path):
    """A result whose metric was renamed (roi_hold_pct → roi_hold_percent) fails the checker and the CLI."""
    doc = {"bench": "closed_loop", "version": 1, "created": "x", "machine": {}, "options": {},
           "rows": [{m: 1.0 for m in METRICS["closed_loop"]}]}
    assert problems(doc) == []
    row = doc["rows"][0]
    row["roi_hold_percent"] = row.pop("roi_hold_pct")
    assert problems(doc) == ["no row has the metric 'roi_hold_pct'"]
    bad = tmp_path / "closed_loop.json"
    bad.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "bench.schema", str(bad)], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 1 and "roi_hold_pct" in r.stdout
    row["roi_hold_pct"] = "97.5"  # a number in a string is not a number
    assert problems(doc) == ["rows[0].roi_hold_pct is the number '97.5' in a string"]
    assert "no rows" in problems({**doc, "rows": []})
    assert any("missing top-level key 'machine'" in p for p in problems({k: v for k, v in doc.items() if k != "machine"}))


def test_every_committed_result_has_the_documented_shape():
    """The figures the README quotes are in bench/results in the shape the checker knows."""
    results = sorted((REPO / "bench" / "results").glob("*.json"))
    assert results
    bad = {p.name: check_file(p) for p in results if check_file(p)}
    assert bad == {}
