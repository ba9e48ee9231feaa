"""``studio bench rundown``: scene switches in the closed loop, settle times from the truth.

The sim in lockstep (the two TV cameras rendered), both person trackers, the handover service,
both robot controllers and the run-down service as processes of ``studio up`` (bench/harness.py).
The overhead tracker is left out with its two cameras (not rendered): a standing presenter needs
no re-initialization, focus then comes from h, and the sim runs about twice as fast. The
presenter stands at the set centre facing the cameras, with gestures (a scenario written by the
bench; both robots start framing him). The bench's run-down:

- ``left``: ROI on the left third (x 0.24–0.42, y 0.32–0.48), presenter height 0.22 of the image;
- ``right``: ROI on the right third (x 0.58–0.76), height 0.22;
- ``wide``: ROI at the centre (x 0.42–0.58, y 0.30–0.48), height 0.14;
- ``close``: the same ROI, height 0.30 (a zoom-in by ×2.1, nothing else changes).

``left`` is on air from the start (the run-down service's ``take_first``); then the observer takes
scenes through the run-down service's Zenoh queryable at exact sim times (a lockstep frame hook,
so the take lands between two frames): left → right → left → right → left → wide → close → wide →
close every ``--period`` s (default 3 s; ``--quick``: left → right → wide → close).

Rows per switch kind × camera (metric names in bench/schema.py, rundown): ``switches``, ``settle_p50_s``,
``settle_p95_s``, ``settle_failures``. Settle time = sim time from the take to the first frame from
which the TRUE reference point stays inside the new ROI and the true h within ±10 % of the new
target height (docs/metrics.md "settled") without a break for 1.0 s (or until the next take if that
comes first, ≥ 0.2 s), so an overshoot that passes through the ROI does not count; a switch not
settled so before the next take is a failure. Percentiles over the settled switches (linear
interpolation). Extra: ``claimed_settle_p50_s`` — the controller's
own settle report (ControllerState.settle == "settled" for the new scene) for comparison.
Output: the table, ``bench/results/rundown.json``.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bench import common
from bench.closed_loop import (LEFT_THIRD, RIGHT_THIRD, ROBOTS, camera_scene, height_ok, inside, run_studio,
                               truth_series, write_rundown)
from bench.harness import StudioRun, add_exact_flag, perturb_of

SERVICES = ["sim", "tracker_cam1", "tracker_cam2", "handover", "controller_rx160l", "controller_rx90", "rundown"]
CENTRE = [0.42, 0.30, 0.58, 0.48]
SCENES = {
    "left": (LEFT_THIRD, 0.22),
    "right": (RIGHT_THIRD, 0.22),
    "wide": (CENTRE, 0.14),
    "close": (CENTRE, 0.30),
}
KINDS = {("left", "right"): "left_to_right", ("right", "left"): "right_to_left",
         ("wide", "close"): "wide_to_close", ("close", "wide"): "close_to_wide"}
DEFAULT_SEQUENCE = ["right", "left", "right", "left", "wide", "close", "wide", "close"]
QUICK_SEQUENCE = ["right", "wide", "close"]
FIRST_TAKE_S = 4.0  # start-up: the trackers initialize and the first scene settles
HOLD_S = 1.0  # the settled condition must then hold this long (or until the next take)
COLUMNS = ["switch", "camera", "switches", "settle_p50_s", "settle_p95_s", "settle_failures", "claimed_settle_p50_s"]


def bench_rundown(path: Path) -> Path:
    scenes = [{"id": sid, "name": f"{sid} ({roi}, h {h})", "transition_s": 1.5,
               "cameras": {"cam1": camera_scene(roi, h), "cam2": camera_scene(roi, h)}}
              for sid, (roi, h) in SCENES.items()]
    return write_rundown(path, scenes, "bench_rundown")


def standing_scenario(path: Path) -> Path:
    """A presenter standing at the set centre, gesturing now and then; both cameras start on him."""
    sc = {
        "name": "bench_rundown_standing",
        "description": "presenter stands at the set centre with gestures (written by bench/rundown.py)",
        "duration_s": 60, "set": "greenwall", "seed": 11,
        "presenter": {"start": [0.0, 0.5], "start_yaw_deg": -90, "script": [
            {"action": "stand", "duration_s": 3.0},
            {"action": "gesture", "arm": "right", "duration_s": 2.5},
            {"action": "stand", "duration_s": 4.0},
            {"action": "gesture", "arm": "left", "duration_s": 2.5},
            {"action": "stand", "duration_s": 5.0},
            {"action": "gesture", "arm": "both", "duration_s": 2.5},
            {"action": "stand", "duration_s": 60.0}]},
        "robots": {"rx160l": {"mode": "follow", "hfov_deg": 26, "follow_target": "neck"},
                   "rx90": {"mode": "follow", "hfov_deg": 34, "follow_target": "neck"}},
    }
    path.write_text(yaml.safe_dump(sc, sort_keys=False))
    return path


def settle_time(t: np.ndarray, ok: np.ndarray, t_take: float, t_end: float, hold_s: float = HOLD_S,
                strict: bool = False) -> float | None:
    """Sim time from ``t_take`` to the first frame from which ``ok`` holds without a break for
    ``hold_s`` (or up to ``t_end``, the next take, when that comes sooner); None if never.
    Passing through the ROI on the way (an overshoot) is therefore not settling. ``strict``: the
    whole ``hold_s`` must pass inside the window (a hold cut short by the window's end is not a settle)."""
    idx = np.nonzero((t > t_take + 1e-9) & (t < t_end - 1e-9))[0]
    if idx.size == 0:
        return None
    start = None
    for i in idx:
        if not ok[i]:
            start = None
            continue
        if start is None:
            start = i
        if t[i] - t[start] >= hold_s - 1e-9:
            return float(t[start] - t_take)
    if not strict and start is not None and t[idx[-1]] - t[start] >= min(hold_s, 0.2) - 1e-9:
        return float(t[start] - t_take)  # settled until the window's end (shorter than hold_s)
    return None


def claimed_settle(run: StudioRun, robot: str, scene_id: str, t_take: float, t_end: float) -> float | None:
    for r in run.controller_state.get(robot, []):
        m = r.msg
        if m.scene_id == scene_id and m.settle == "settled" and t_take < m.sim_time < t_end:
            return float(m.sim_time - t_take)
    return None


def settle_samples(run: StudioRun, takes: list[tuple[float, str, str]], t_end: float) -> list[dict[str, Any]]:
    """One sample per take and camera: the switch kind, the settle time (None: not settled before
    the next take) and the controller's claimed one. Takes between scenes no kind names are skipped."""
    out = []
    for robot in ROBOTS:
        camera = run.studio.robot(robot).camera.id
        s = truth_series(run, camera)
        for i, (t_take, prev, new) in enumerate(takes):
            kind = KINDS.get((prev, new))
            if kind is None:
                continue
            until = takes[i + 1][0] if i + 1 < len(takes) else t_end
            roi, target = SCENES[new]
            ok = inside(s.u, s.v, roi) & height_ok(s.hn, target)
            out.append({"switch": kind, "camera": camera, "t_take": round(t_take, 3),
                        "settle_s": settle_time(s.t, ok, t_take, until),
                        "claimed_s": claimed_settle(run, robot, new, t_take, until)})
    return out


def switch_rows(run: StudioRun, takes: list[tuple[float, str, str]], t_end: float) -> list[dict[str, Any]]:
    return settle_rows(settle_samples(run, takes, t_end))


def settle_rows(samples: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per switch kind × camera: the settle percentiles over the settled switches, the failures."""
    rows = []
    for kind, camera in sorted({(x["switch"], x["camera"]) for x in samples}):
        vals = [x for x in samples if (x["switch"], x["camera"]) == (kind, camera)]
        st = [x["settle_s"] for x in vals if x["settle_s"] is not None]
        cl = [x["claimed_s"] for x in vals if x["claimed_s"] is not None]
        rows.append({"switch": kind, "camera": camera, "switches": len(vals),
                     "settle_p50_s": float(np.percentile(st, 50)) if st else None,
                     "settle_p95_s": float(np.percentile(st, 95)) if st else None,
                     "settle_failures": len(vals) - len(st),
                     "settle_max_s": float(max(st)) if st else None,
                     "claimed_settle_p50_s": float(np.percentile(cl, 50)) if cl else None})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench rundown", description=__doc__.split("\n\n")[0])
    add_exact_flag(ap)
    ap.add_argument("--quick", action="store_true", help="left → right → wide → close only")
    ap.add_argument("--period", type=float, default=3.0, help="seconds of sim time between two takes")
    ap.add_argument("--out", type=Path, default=common.RESULTS)
    ap.add_argument("--wall-budget-s", type=float, default=1500.0)
    ap.add_argument("--dump", type=Path, default=None, help="also pickle the run's recording here (diagnosis)")
    args = ap.parse_args(argv)
    sequence = QUICK_SEQUENCE if args.quick else DEFAULT_SEQUENCE
    plan = [(FIRST_TAKE_S + i * args.period, sid) for i, sid in enumerate(sequence)]
    t_end = plan[-1][0] + args.period
    frames = int(math.ceil(t_end * 25.0)) + 1
    takes: list[tuple[float, str, str]] = []
    state = {"on_air": "left", "next": 0}

    def hook(run: StudioRun, seq: int, sim_time: float) -> None:
        i = state["next"]
        if i < len(plan) and sim_time + 1e-6 >= plan[i][0]:
            sid = plan[i][1]
            run.take_scene(sid)
            takes.append((sim_time, state["on_air"], sid))
            state["on_air"], state["next"] = sid, i + 1

    with tempfile.TemporaryDirectory(prefix="bench-rundown-") as tmpd:
        tmp = Path(tmpd)
        rd = bench_rundown(tmp / "rundown.yaml")
        scenario = standing_scenario(tmp / "standing.yaml")
        run = StudioRun(services=SERVICES, lockstep=True, scenario=str(scenario), frames=frames, perturb=perturb_of(args),
                        params={"sim": {"cameras": ["cam1", "cam2"]},
                                "rundown": {"seed_file": str(rd), "take_first": True, "first_take_wait_s": 0}},
                        log_path=tmp / "studio.log")
        run.on_frame(hook)
        print(f"rundown: {len(plan)} takes, {frames} frames (lockstep)", file=sys.stderr, flush=True)
        run_studio(run, args.wall_budget_s, "rundown")
        if run.hook_errors:
            print("rundown: hook errors: " + "; ".join(run.hook_errors[:5]), file=sys.stderr)
        rows = switch_rows(run, takes, min(t_end, run.sim_time + 0.04))
        if args.dump:
            from bench.closed_loop import dump_recording

            dump_recording(run, args.dump / "rundown.pkl")
        info = {"wall_s": round(run.wall_s, 1), "frames": run.frames_seen,
                "cpu_s": {k: round(v, 1) for k, v in run.cpu.items()}}
        from bench.closed_loop import _renderer

        renderer = _renderer(run)
        run.cleanup()
    path = common.write("rundown", rows, {"quick": args.quick, "perturbed": not args.exact, "period_s": args.period,
                                          "takes": [[round(t, 3), a, b] for t, a, b in takes],
                                          "scenes": {k: {"roi": v[0], "target_height": v[1]} for k, v in SCENES.items()},
                                          "run": info}, renderer, out_dir=args.out)
    print(common.table(rows, COLUMNS))
    print(f"\nwritten {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
