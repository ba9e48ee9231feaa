"""``studio bench sim``: rendering cost and real-time factor of the simulated studio (issue 3 §9).

Rows (../shared/BENCHMARKS.md, sim):

- one per renderer × resolution: ``render_ms_per_frame`` = wall time of one TV-camera render
  (pybullet getCameraImage of the greenwall_walk studio from cam1's pose, incl. the focus blur and
  sensor noise of ``Studio.render``), averaged over the frames of the scenario's first seconds;
- one closed-scene row per renderer (``resolution`` of the studio config, "closed_scene": true):
  ``realtime_factor`` = sim seconds per wall second when the sim does what ``studio sim`` does per
  frame — step the two robots at 250 Hz with their scripted operators, render both TV cameras and
  the overhead pair, and compute every camera's ground truth. Extra fields:
  ``realtime_factor_no_truth`` (frames and robot ticks only) and ``truth_ms_per_camera``.

Default: 40 frames per row; ``--quick``: 12.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

from bench import common

RESOLUTIONS = ((320, 240), (640, 480), (1280, 720))
SCENARIO = "greenwall_walk"


def _render_rows(renderer: str, frames: int) -> tuple[list[dict], str]:
    from robot_sim.render import Intrinsics, apply_focus, render
    from robot_sim.studio import Studio

    rows = []
    with Studio(renderer) as st:
        st.load(SCENARIO)
        got = st.renderer
        if renderer != "auto" and got != renderer:
            return [], got
        cam = st.tv["cam1"]
        for w, h in RESOLUTIONS:
            st.load(SCENARIO)
            K0 = Intrinsics.from_hfov(cam.robot.hfov, w, h)
            render(st.client, st.renderer, K0, cam.robot.camera_T(), st.lighting(0.0))  # warm-up
            times = []
            for _ in range(frames):
                st.step(1.0 / st.fps)
                st._sync(st.sim_time)
                K = Intrinsics.from_hfov(cam.robot.hfov, w, h)
                t0 = time.perf_counter()
                res = render(st.client, st.renderer, K, cam.robot.camera_T(), st.lighting(st.sim_time))
                rgb = apply_focus(res.rgb, res.depth, K, cam.robot.focus)
                st.noise.apply(rgb, "cam1", st.frame_seq)
                times.append(time.perf_counter() - t0)
            rows.append({"renderer": got, "width": w, "height": h, "frames": frames,
                         "render_ms_per_frame": 1000 * statistics.mean(times),
                         "render_ms_p95": 1000 * sorted(times)[int(0.95 * (len(times) - 1))],
                         "realtime_factor": None})
    return rows, got


def _closed_scene(renderer: str, frames: int) -> dict:
    from robot_sim.studio import Studio

    with Studio(renderer) as st:
        st.load(SCENARIO)
        cams = st.cameras
        for c in cams:  # warm-up
            st.render(c)
        st.step(1.0 / st.fps)
        t_truth = 0.0
        t0 = time.perf_counter()
        for _ in range(frames):
            for c in cams:
                st.render(c)
            t1 = time.perf_counter()
            for c in cams:
                st.truth(c)
            st.truth_presenter()
            t_truth += time.perf_counter() - t1
            st.step(1.0 / st.fps)
        wall = time.perf_counter() - t0
        sim = frames / st.fps
        w, h = st.tv["cam1"].width, st.tv["cam1"].height
        return {"renderer": st.renderer, "width": w, "height": h, "frames": frames, "closed_scene": True,
                "cameras": len(cams), "robots": len(st.robots),
                "render_ms_per_frame": 1000 * (wall - t_truth) / (frames * len(cams)),
                "realtime_factor": sim / wall, "realtime_factor_no_truth": sim / (wall - t_truth),
                "truth_ms_per_camera": 1000 * t_truth / (frames * len(cams))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench sim", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames (≤ 2 minutes)")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--renderers", nargs="+", default=["egl", "tiny"], choices=["egl", "tiny"])
    args = ap.parse_args(argv)
    frames = args.frames or (12 if args.quick else 40)
    rows: list[dict] = []
    machine_renderer = None
    for r in args.renderers:
        got_rows, got = _render_rows(r, frames)
        if not got_rows:
            print(f"bench sim: renderer {r} unavailable (got {got}); skipped", file=sys.stderr)
            continue
        machine_renderer = machine_renderer or got
        rows += got_rows
        rows.append(_closed_scene(r, max(4, frames // 2)))
    if not rows:
        print("bench sim: no renderer available", file=sys.stderr)
        return 1
    path = common.write("sim", rows, {"quick": args.quick, "frames": frames, "scenario": SCENARIO},
                        renderer=machine_renderer)
    print(common.table(rows, ["renderer", "width", "height", "frames", "render_ms_per_frame",
                              "realtime_factor", "realtime_factor_no_truth", "truth_ms_per_camera"]))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
