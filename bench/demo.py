"""``studio bench demo``: the default studio and its sample show in real time, scored from the
sim's truth — what ``make demo`` shows, measured.

Every service of deploy/studio.yaml but the REST API runs as a process of ``studio up``
(bench/harness.py) with the sim in real time and its scenario looping (the demo's), the run-down
playing its show from the top; the observer records for ``--minutes`` of wall time. The only
change to the default studio: the sim also publishes the truth of both robot cameras (the
default studio saves that render), which costs the studio some of its speed — the reported
``realtime_factor`` includes it.

Per robot camera (rows; metric names in bench/schema.py, demo), all from the truth frames:

- ``takes``: scenes taken while the camera was in the scene; ``takes_settled_pct``: share of them
  in which the camera settled before the next take (or the run's end): the presenter visible
  (≥ 0.3) with the true reference point inside the scene's ROI and h within ±10 % of its target
  height (docs/metrics.md "settled") without a break for ``HOLD_S``; ``settle_p50_s`` /
  ``settle_p95_s``: take to settled, sim seconds, over the settled takes;
- ``losses``: the tracker's status going from tracking to anything else;
- ``settled_onair_pct``: share of on-air sim time (from the first take on) in which the camera is
  settled on the presenter (the same test, frame by frame, weighted by frame spacing);
- ``realtime_factor``: sim seconds per wall second over the run;
- ``first_take_s`` (the "both" row): sim seconds from the sim's first frame to the first take —
  the start-up, off air (the run-down's ``first_take_wait_s`` holds the first take until the
  cameras track).

Extra rows per camera × scene (``scene`` set) break takes and settles down by scene; the summary
row (``camera`` "both") counts the takes that settled on both cameras. The bar of the project:
≥ 90 % of takes settle on both cameras, each camera settled ≥ 80 % of on-air time.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench import common
from bench.closed_loop import _renderer, height_ok, inside
from bench.harness import StudioRun
from bench.rundown import HOLD_S, settle_time
from middleware.config import DEFAULT_STUDIO

LOST = 0.3
COLUMNS = ["camera", "scene", "minutes", "takes", "takes_settled_pct", "settle_p50_s", "settle_p95_s", "losses",
           "settled_onair_pct", "realtime_factor", "first_take_s"]


def unwrap(recs: list, get_t) -> tuple[np.ndarray, list]:
    """Messages in arrival order with a monotonic show time: a looping scenario's restart (sim time
    going back) continues from where the previous pass ended."""
    recs = sorted(recs, key=lambda r: r.wall)
    out_t, offset, last = [], 0.0, None
    for r in recs:
        t = float(get_t(r.msg))
        if last is not None and t + offset < last - 1e-9:
            offset = last - t + 1e-3
        last = t + offset
        out_t.append(last)
    return np.array(out_t), recs


def _pct(num: int, den: int) -> float | None:
    return round(100.0 * num / den, 1) if den else None


def _q(vals: list[float], q: float) -> float | None:
    return round(float(np.percentile(vals, q)), 3) if vals else None


def score(run: StudioRun, minutes: float) -> list[dict[str, Any]]:
    tp_t, tp = unwrap(run.truth_presenter, lambda m: m.sim_time)
    if len(tp) < 2:
        raise SystemExit("bench demo: the sim published no truth (did it start?)\n" + run.log_tail())
    walls = np.array([r.wall for r in tp])
    rtf = float((tp_t[-1] - tp_t[0]) / max(1e-6, walls[-1] - walls[0]))

    def sim_at(wall: float) -> float:
        return float(np.interp(wall, walls, tp_t))

    takes = [(sim_at(r.wall), r.msg) for r in sorted(run.active_scene, key=lambda r: r.wall)]
    t_end = float(tp_t[-1])
    rows, settled_by_take = [], {}
    for robot in run.studio.robots:
        cam = robot.camera.id
        W, H = robot.camera.width, robot.camera.height
        t, recs = unwrap(run.truth_camera.get(cam, []), lambda m: m.sim_time)
        if len(recs) < 2:
            continue
        ms = [r.msg for r in recs]
        u = np.array([m.x / W for m in ms])
        v = np.array([m.y / H for m in ms])
        hn = np.array([m.h / H for m in ms])
        vis = np.array([m.visible_fraction for m in ms])
        # the scene in force on each truth frame and whether the camera frames the presenter for it
        ok = np.zeros(len(t), bool)
        onair = np.zeros(len(t), bool)
        per_scene: dict[str, dict[str, Any]] = {}
        settles: list[float] = []
        n_takes = n_settled = 0
        for i, (t0, a) in enumerate(takes):
            t1 = takes[i + 1][0] if i + 1 < len(takes) else t_end + 1.0
            cs = a.cameras.get(cam)
            if cs is None:
                continue
            sel = (t >= t0) & (t < t1)
            onair |= sel
            ok[sel] = (vis[sel] >= LOST) & inside(u[sel], v[sel], cs.roi) & height_ok(hn[sel], cs.target_height)
            st = settle_time(t, ok, t0, t1, HOLD_S, strict=i + 1 < len(takes))
            sc = per_scene.setdefault(a.scene_id, {"takes": 0, "settled": 0, "settle_s": []})
            sc["takes"] += 1
            n_takes += 1
            if st is not None:
                sc["settled"] += 1
                sc["settle_s"].append(st)
                settles.append(st)
                n_settled += 1
            settled_by_take.setdefault(a.take_id, []).append(st is not None)
        dt = np.diff(t, append=t[-1] + (t[-1] - t[-2]))
        share = float((dt * (ok & onair)).sum() / max(1e-9, (dt * onair).sum())) if onair.any() else None
        tracks = sorted(run.track2d.get(cam, []), key=lambda r: r.wall)
        status = [r.msg.status for r in tracks]
        losses = sum(1 for a_, b in zip(status, status[1:]) if a_ == "tracking" and b != "tracking")
        rows.append({"camera": cam, "scene": "all", "robot": robot.id, "minutes": minutes, "takes": n_takes,
                     "takes_settled_pct": _pct(n_settled, n_takes), "settle_p50_s": _q(settles, 50),
                     "settle_p95_s": _q(settles, 95), "losses": losses,
                     "settled_onair_pct": round(100 * share, 1) if share is not None else None,
                     "realtime_factor": round(rtf, 3), "truth_frames": len(t),
                     "tracking_pct": _pct(status.count("tracking"), len(status))})
        for sid, sc in per_scene.items():
            rows.append({"camera": cam, "scene": sid, "robot": robot.id, "minutes": minutes, "takes": sc["takes"],
                         "takes_settled_pct": _pct(sc["settled"], sc["takes"]),
                         "settle_p50_s": _q(sc["settle_s"], 50), "settle_p95_s": _q(sc["settle_s"], 95)})
    both = [all(v) and len(v) == len(run.studio.robots) for v in settled_by_take.values()]
    rows.append({"camera": "both", "scene": "all", "minutes": minutes, "takes": len(both),
                 "takes_settled_pct": _pct(sum(both), len(both)), "realtime_factor": round(rtf, 3),
                 "first_take_s": round(takes[0][0] - float(tp_t[0]), 2) if takes else None})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=3.0, help="wall minutes of the show (default 3)")
    ap.add_argument("--config", default=str(DEFAULT_STUDIO), help="studio config (default deploy/studio.yaml)")
    ap.add_argument("--out", type=Path, default=common.RESULTS)
    ap.add_argument("--dump", type=Path, default=None, help="also pickle the run's recording here (diagnosis)")
    args = ap.parse_args(argv)
    base = yaml.safe_load(Path(args.config).read_text())
    names = [s["name"] for s in base["services"] if s.get("kind") != "api"]
    sim = next(s for s in base["services"] if s.get("kind") == "sim")
    cams = [r["camera"]["id"] for r in base["robots"]]
    sim_params = {**sim.get("params", {}), "truth_cameras": cams}
    print(f"demo: {args.minutes:g} min of the default studio in real time (+ about 1 min to start and stop); "
          f"scenario {base['sim']['scenario']}, run-down {base.get('rundown_file')}", file=sys.stderr, flush=True)
    run = StudioRun(services=names, lockstep=False, scenario=base["sim"]["scenario"],
                    seed=int(base["sim"].get("seed", 0)), params={sim["name"]: sim_params}, base_config=args.config,
                    consumer=None, loop=True)
    t0 = time.monotonic()
    with run:
        start = time.monotonic()
        total = args.minutes * 60.0
        while (left := total - (time.monotonic() - start)) > 0:
            time.sleep(min(15.0, left))
            done = time.monotonic() - start
            print(f"  demo: {done:.0f}/{total:.0f} s ({100 * done / total:.0f} %), sim {run.sim_time:.1f} s, "
                  f"{len(run.active_scene)} take(s)", file=sys.stderr, flush=True)
        run.cpu = run.cpu_seconds()
    if args.dump:
        from bench.closed_loop import dump_recording

        dump_recording(run, args.dump)
    rows = score(run, args.minutes)
    renderer = _renderer(run)
    path = common.write("demo", rows, {"minutes": args.minutes, "config": args.config, "hold_s": HOLD_S,
                                       "visible_min": LOST, "wall_s": round(time.monotonic() - t0, 1),
                                       "cpu_s": {k: round(v, 1) for k, v in run.cpu.items()}},
                        renderer, out_dir=args.out)
    print(common.table(rows, COLUMNS))
    print(f"\nwritten {path}")
    run.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
