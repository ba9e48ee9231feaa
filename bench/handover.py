"""``studio bench handover``: loss detection, re-acquisition and start-up in the closed loop.

The sim in lockstep with every camera, both person trackers, the overhead tracker (reference
learned at the scenario's start mark), the handover service, both controllers and the run-down
service (one scene on air: presenter centred, ROI x 0.40–0.60, y 0.30–0.48, height 0.18) as
processes of ``studio up`` (bench/harness.py), on ``partial_occlusion``, ``leave_and_return``,
``distractor_crossing`` and ``startup_random``: a scenario written by the bench in which the
presenter stands at the set centre and both robots start from random joint poses (seeded:
each joint uniform within ±``RANDOM_SPREAD_DEG`` of home, clipped to the joint limits; random
zoom 20–50°), commanded only over Zenoh (``mode: external``). ``startup_parked`` (not in the
default set): the parked-pose family, one run per seed (``--seeds``; robot_sim.generate's tuning
and reporting sets, disjoint): both robots parked turned away from the set (joint 1
``PARKED_J1_DEG`` from home, either side, clipped to its limits; the other joints within
±``PARKED_SPREAD_DEG`` of home; every link point above the floor), many with the camera outside
the controller's workspace box, the presenter standing at a seeded mark; the rows add the seed,
the start pose, whether it was outside the box, the recovery's events, and the joint-limit and
keep-out violations of the measured joints (every 4 ms tick) during the recovery and over the run
(keep-out: a link point within the controller's ``keepout_radius_m`` of the true presenter). A run
in which the launcher restarted services (the box stalled them as hung, so the recording ends
short of the run's frames) is run again, up to ``PARKED_ATTEMPTS`` in all; the rows say which
attempt they are from, and the JSON's options list the reruns.
``generated`` (not in the default set either): the long-run family, one 60-s run of a generated
scenario per seed with run-down takes every 5 s (bench/handover_long.py; output
``bench/results/handover_long.json``). Every run is latency-true (``--latency``: measured by
default, or a fixed number of seconds; docs/lockstep.md).
Output of the parked family: ``bench/results/handover_parked.json`` (per-camera rows and a summary row
per robot and overall: start-up p50/p95 with counts, a run that never settled counted as above
any bar). The trackers, the controllers, the
overhead tracker and the handover are all lockstep consumers (the last two with ``lockstep: true``):
the sim's clock waits for every estimate and command of a frame, so a run repeats. The handover
has the scenario's set survey (``set_pieces``, bench.harness.scenario_survey), the trackers the
studio config's ``ego_motion``.

Rows per scenario × camera (metric names in bench/schema.py, handover), all against the simulator's truth
(frames matched by sequence number; "tracking" = the camera's Track2D status, which is what the
controller's watchdog and the handover act on):

- ``loss_delay_frames``: for every truth-loss onset (visible fraction drops below 0.3 while the
  tracker was tracking), frames until the tracker's status is no longer tracking; the worst event
  (null without events). A loss not declared before the presenter is visible (≥ 0.3) again counts
  as the whole episode and in ``loss_missed``; one declared already in the second before the onset
  (the occluder coming in) as 0 and in ``loss_early``. Extra: ``loss_events``, ``loss_delay_mean_frames``;
- ``false_loss_per_1000``: tracking → not-tracking transitions at frames with visible fraction
  ≥ 0.8, per 1000 such frames (every such transition, also the rejection of a track that was
  off the presenter). Extra: ``false_loss_on_target_per_1000`` counts only the transitions whose
  last tracking frame was on the presenter (centre error < 0.25·h_true and h within ±25 %) —
  the losses that really were false — and ``losses_off_target`` the others;
- ``reacquire_s``: for every truth-loss episode, sim time from the first frame with visible
  fraction ≥ 0.8 again to the first frame re-acquired (status tracking and centre error
  < 0.25·h_true); the worst event. Never re-acquired before the run ends: ``reacquire_failures``;
- ``wrong_target_locks``: runs of ≥ 5 consecutive frames (0.2 s) in which the tracker reports
  tracking with its neck point more than 1.0·h_true from the true one (it follows something else);
- ``startup_s`` (``startup_random`` only): sim time from frame 0 until the camera frames the
  presenter — from then on, for a full 1.0 s inside the run, she is visible (≥ 0.8) and the true
  reference point stays inside the scene's ROI with h within ±10 % of the target (docs/metrics.md
  "settled"; bench/rundown.py ``settle_time`` with ``strict``). A run that ends before such a
  second has passed scores "not settled": null, ``startup_not_settled`` true, counted in
  ``startup_failures``.

``--quick``: shorter spans (the first loss/return events only); ``--frames N`` one span for every
scenario. Diagnosis: ``--dump DIR`` pickles each run's recording (tracks, truth, events, tracker
commands), ``--dump-frames`` also writes every TV camera image so a run can be replayed through the
tracker offline, ``--param SERVICE.KEY=VALUE`` tries a setting without editing the studio config
(recorded in the JSON's options). Output: the table, ``bench/results/handover.json``.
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
from bench import handover_long as hg
from bench import handover_lookalike as hl
from bench.closed_loop import (LOOP_SERVICES, ROBOTS, _renderer, camera_scene, height_ok, inside, latency_arg,
                               latency_columns, loop_params, run_studio, truth_series, write_rundown)
from bench.harness import StudioRun, add_exact_flag, perturb_of
from bench.rundown import SCENES, bench_rundown, settle_samples, settle_time

CENTRE = [0.40, 0.30, 0.60, 0.48]
TARGET = 0.18
LOST, VISIBLE = 0.3, 0.8
LOCK_FRAMES = 5
FRAME_WALL_S = 0.3  # wall seconds per lockstep frame of the whole studio on the 2-core box (the estimate printed)
EARLY_FRAMES = 25  # a loss declared up to 1 s before the truth onset counts as on time (delay 0)
RANDOM_SPREAD_DEG = (50.0, 20.0, 20.0, 45.0, 30.0, 45.0)
# (scenario, default frames, quick frames): spans that hold the scenario's loss and return events
SCENARIOS = (("partial_occlusion", 275, 175), ("leave_and_return", 475, 150),
             ("distractor_crossing", 475, 125), ("startup_random", 175, 100), ("startup_parked", 225, 150),
             ("lookalike", None, None), ("generated", None, None))
DEFAULT_SCENARIOS = ("partial_occlusion", "leave_and_return", "distractor_crossing", "startup_random")
STARTUP_SCENARIOS = ("startup_random", "startup_parked")
FAMILIES = ("startup_parked", "lookalike", "generated")  # one generated run per seed (--seeds)
# the parked-pose family: joint 1 this far from home (either side), the other joints within this of home
PARKED_J1_DEG = (120.0, 180.0)
PARKED_SPREAD_DEG = (0.0, 30.0, 30.0, 45.0, 30.0, 45.0)
PARKED_FLOOR_M = 0.05  # every link point at least this high (a pose a robot can stand in)
PARKED_BAR_S = 5.0
PARKED_ATTEMPTS = 3  # a run the launcher restarted services in (the box stalled them) is run again
# the overhead tracker and the handover as lockstep consumers too: the sim's clock waits for their
# estimates and commands, so a run repeats (without, the timing of the handover's commands
# against the frames varied between runs: 3 and 4 false losses from the same code)
LOCKSTEP_ALL = {"overhead": {"lockstep": True}, "handover": {"lockstep": True}}
PARKED_COLUMNS = ["seed", "camera", "j1_deg", "outside_box", "recovery", "recovery_end_s", "startup_s",
                  "recovery_limit_violations", "recovery_keepout_violations", "min_keepout_m"]
PARKED_SUMMARY_COLUMNS = ["robot", "poses", "seed_sets", "outside_box", "recoveries", "startup_p50_s", "startup_p95_s",
                          "startup_max_s", "within_bar", "startup_failures", "recovery_limit_violations",
                          "recovery_keepout_violations", "limit_violations", "keepout_violations"]
COLUMNS = ["scenario", "camera", "frames", "loss_delay_frames", "false_loss_per_1000",
           "false_loss_on_target_per_1000", "reacquire_s", "wrong_target_locks", "startup_s"]


def centre_rundown(path: Path) -> Path:
    return write_rundown(path, [{"id": "centre", "name": "presenter centred", "transition_s": 1.5,
                                 "cameras": {"cam1": camera_scene(CENTRE, TARGET),
                                             "cam2": camera_scene(CENTRE, TARGET)}}], "bench_handover")


def random_pose_scenario(path: Path, seed: int) -> Path:
    """The start-up scenario: random robot poses and zooms, presenter at the set centre."""
    from middleware.config import load_studio
    from robot_models import kinematics as K

    rng = np.random.default_rng(seed)
    robots = {}
    for r in load_studio().robots:
        m = K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
        spread = np.radians(RANDOM_SPREAD_DEG)
        q = np.clip(m.home_q + rng.uniform(-spread, spread), m.lower, m.upper)
        lo, hi = r.camera.hfov_range_deg
        robots[r.id] = {"mode": "external", "q_deg": [round(float(v), 2) for v in np.degrees(q)],
                        "hfov_deg": round(float(np.clip(rng.uniform(20.0, 50.0), lo, hi)), 1)}
    sc = {"name": "startup_random", "duration_s": 30, "set": "greenwall", "seed": seed,
          "description": "start-up from random robot poses (written by bench/handover.py)",
          "presenter": {"start": [0.0, 0.5], "start_yaw_deg": -90, "script": [
              {"action": "stand", "duration_s": 4.0}, {"action": "gesture", "arm": "right", "duration_s": 2.5},
              {"action": "stand", "duration_s": 30.0}]},
          "robots": robots}
    path.write_text(yaml.safe_dump(sc, sort_keys=False))
    return path


def parked_pose(m, base_T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A pose a robot can be parked in, turned away from the set: joint 1 ``PARKED_J1_DEG`` from
    home on a random side (clipped to its limits), the others within ``PARKED_SPREAD_DEG`` of home,
    every link point above the floor (redrawn until so)."""
    from services.robot_controller.safety import link_points

    spread = np.radians(PARKED_SPREAD_DEG)
    for _ in range(1000):
        q = np.clip(m.home_q + rng.uniform(-spread, spread), m.lower, m.upper)
        q[0] = np.clip(m.home_q[0] + rng.choice([-1.0, 1.0]) * np.radians(rng.uniform(*PARKED_J1_DEG)),
                       m.lower[0], m.upper[0])
        if link_points(m, q[None], base_T)[..., 2].min() >= PARKED_FLOOR_M:
            return q
    raise RuntimeError("no parked pose above the floor in 1000 draws")


def parked_pose_scenario(path: Path, seed: int) -> Path:
    """One run of the parked-pose family: both robots parked turned away (:func:`parked_pose`),
    random zooms 20–50°, the presenter standing at a seeded mark on the set. She only stands
    (``startup_random``'s gesture at 4 s hides a fifth of her head and shoulders from a camera
    in front of her, which would score the script rather than the start-up)."""
    from middleware.config import load_studio
    from robot_models import kinematics as K
    from robot_sim.generate import seed_set

    rng = np.random.default_rng([seed, 25])
    robots = {}
    for r in load_studio().robots:
        m = K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
        q = parked_pose(m, K.base_transform(r.base.xyz, r.base.yaw_deg), rng)
        lo, hi = r.camera.hfov_range_deg
        robots[r.id] = {"mode": "external", "q_deg": [round(float(v), 2) for v in np.degrees(q)],
                        "hfov_deg": round(float(np.clip(rng.uniform(20.0, 50.0), lo, hi)), 1)}
    x, y = float(rng.uniform(-1.0, 1.0)), float(rng.uniform(0.0, 1.2))
    sc = {"name": "startup_parked", "duration_s": 30, "set": "greenwall", "seed": int(seed % (2**31)),
          "description": f"start-up from parked poses, seed {seed} ({seed_set(seed)} set; written by bench/handover.py)",
          "presenter": {"start": [round(x, 2), round(y, 2)], "start_yaw_deg": -90, "script": [
              {"action": "stand", "duration_s": 30.0}]},
          "robots": robots}
    path.write_text(yaml.safe_dump(sc, sort_keys=False))
    return path


def parked_columns(run: StudioRun, robot: str, q0_deg: list[float]) -> dict[str, Any]:
    """The start pose, its workspace clearance, the recovery's events and the violations of the
    measured joints (joint limits; keep-out against the true presenter) during the recovery and
    over the whole run."""
    from robot_models import kinematics as K
    from services.robot_controller.service import ControllerParams
    from services.robot_controller.safety import MotionGuard

    r = run.studio.robot(robot)
    m = K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
    svc = next((s for s in run.studio.services if s.name == f"controller_{robot}"), None)
    radius = ControllerParams(robot=robot, **{k: v for k, v in (svc.params if svc else {}).items()
                                              if k == "keepout_radius_m"}).keepout_radius_m
    guard = MotionGuard(m, K.base_transform(r.base.xyz, r.base.yaw_deg), keepout_radius_m=radius, margin_m=0.0)
    truth = sorted((p.msg.sim_time, p.msg.x, p.msg.y) for p in run.truth_presenter)
    states = [s.msg for s in run.robot_state.get(robot, [])]
    q0 = np.radians(q0_deg)
    ko0, ws0 = guard.check(q0, np.array(truth[0][1:]) if truth else None)
    rec = [e for e in run.events_of("recovery", f"controller_{robot}") if e.sim_time is not None]
    start = next((e.sim_time for e in rec if e.data.get("phase") == "start"), None)
    end = next((e.sim_time for e in rec if e.data.get("phase") != "start"), None)
    ended = next((str(e.data.get("phase")) for e in rec if e.data.get("phase") != "start"), None)
    tt = np.array([t for t, _, _ in truth]) if truth else np.zeros(0)
    lim_all = lim_rec = ko_all = ko_rec = 0
    min_ko = min_ko_rec = np.inf
    for s in states:
        q = np.asarray(s.q, float)
        during = start is not None and start <= s.sim_time <= (end if end is not None else np.inf)
        bad_lim = not m.within_limits(q, tol=1e-6)
        xy = None
        if tt.size:
            k = int(np.clip(np.searchsorted(tt, s.sim_time), 0, tt.size - 1))
            xy = np.array(truth[k][1:])
        ko = guard.check(q, xy)[0] if xy is not None else np.inf
        lim_all += bad_lim
        ko_all += ko < 0
        min_ko = min(min_ko, ko)
        if during:
            lim_rec += bad_lim
            ko_rec += ko < 0
            min_ko_rec = min(min_ko_rec, ko)
    fin = lambda v: None if not np.isfinite(v) else round(float(v), 3)  # noqa: E731
    return {"j1_deg": round(float(q0_deg[0]), 1), "start_workspace_m": round(ws0, 3), "outside_box": bool(ws0 < 0),
            "start_keepout_m": fin(ko0), "recovery": start is not None, "recovery_start_s": start,
            "recovery_end_s": end, "recovery_end": ended, "states": len(states),
            "recovery_limit_violations": lim_rec, "recovery_keepout_violations": ko_rec,
            "recovery_min_keepout_m": fin(min_ko_rec), "limit_violations": lim_all, "keepout_violations": ko_all,
            "min_keepout_m": fin(min_ko)}


def parked_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per robot and over both: start-up p50/p95 (a run that never settled counts as infinitely
    slow), how many within the bar, how many started outside the box, the violations."""
    out = []
    for robot in sorted({r["robot"] for r in rows}) + ["all"]:
        rs = [r for r in rows if robot in ("all", r["robot"])]
        t = np.array([np.inf if r["startup_s"] is None else r["startup_s"] for r in rs], float)
        pct = lambda q: _percentile_or_none(t, q)  # noqa: E731
        out.append({"scenario": "startup_parked_summary", "camera": "all", "robot": robot, "poses": len(rs),
                    "seed_sets": ",".join(sorted({r["seed_set"] for r in rs})),
                    "outside_box": sum(r["outside_box"] for r in rs), "recoveries": sum(r["recovery"] for r in rs),
                    "startup_s": pct(50), "startup_p50_s": pct(50), "startup_p95_s": pct(95),
                    "startup_max_s": None if not np.isfinite(t.max()) else float(t.max()),
                    "within_bar": int((t <= PARKED_BAR_S).sum()), "bar_s": PARKED_BAR_S,
                    "startup_failures": int((~np.isfinite(t)).sum()),
                    "recovery_limit_violations": sum(r["recovery_limit_violations"] for r in rs),
                    "recovery_keepout_violations": sum(r["recovery_keepout_violations"] for r in rs),
                    "limit_violations": sum(r["limit_violations"] for r in rs),
                    "keepout_violations": sum(r["keepout_violations"] for r in rs)})
    return out


def _percentile_or_none(t: np.ndarray, q: float) -> float | None:
    """The ``q``th percentile (linear between ranks, numpy's default) of start-up times, where a
    run that never settled (inf) ranks above every other; None when it takes part in the percentile."""
    v = np.sort(np.asarray(t, float))
    rank = q / 100.0 * (len(v) - 1)
    lo, hi = int(math.floor(rank)), int(math.ceil(rank))
    if not np.isfinite(v[hi]) or not np.isfinite(v[lo]):
        return None
    return float(v[lo] + (rank - lo) * (v[hi] - v[lo]))


def startup_ok(s, roi, target) -> np.ndarray:
    """Frames on which the camera frames the presenter: she is visible (≥ VISIBLE) and the true
    reference point is inside the ROI with h within ±10 % of the target (docs/metrics.md "settled")."""
    return (s.vis >= VISIBLE) & inside(s.u, s.v, roi) & height_ok(s.hn, target)


def _track_arrays(run: StudioRun, camera: str, seqs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tracks = {r.msg.frame_seq: r.msg for r in run.track2d.get(camera, [])}
    tracking = np.array([k in tracks and tracks[k].status == "tracking" for k in seqs], dtype=bool)
    tx = np.array([tracks[k].x if k in tracks else np.nan for k in seqs], dtype=float)
    ty = np.array([tracks[k].y if k in tracks else np.nan for k in seqs], dtype=float)
    return tracking, tx, ty


def camera_rows(run: StudioRun, scenario: str) -> list[dict[str, Any]]:
    rows = []
    for robot in ROBOTS:
        cam_cfg = run.studio.robot(robot).camera
        camera, W, H = cam_cfg.id, cam_cfg.width, cam_cfg.height
        s = truth_series(run, camera)
        n = len(s.t)
        tracking, tx, ty = _track_arrays(run, camera, s.seq)
        tracks_h = {r.msg.frame_seq: r.msg.h for r in run.track2d.get(camera, [])}
        h_true = s.hn * H
        err = np.hypot(tx - s.u * W, ty - s.v * H)
        th = np.array([tracks_h.get(k, np.nan) for k in s.seq], dtype=float)
        with np.errstate(invalid="ignore"):
            good = tracking & (err < 0.25 * h_true)
            on_target = good & (np.abs(th / h_true - 1.0) <= 0.25)
            wrong = tracking & ~(err <= 1.0 * h_true)
        # loss onsets and episodes (truth)
        delays, missed, early, episodes = [], 0, 0, []
        k = 1
        while k < n:
            if s.vis[k] < LOST <= s.vis[k - 1]:
                end = k
                while end < n and s.vis[end] < LOST:
                    end += 1
                episodes.append((k, end))
                if tracking[k - 1]:
                    j = next((i for i in range(k, end) if not tracking[i]), None)
                    if j is None:
                        missed += 1
                        delays.append(end - k)
                    else:
                        delays.append(j - k)
                elif tracking[max(0, k - EARLY_FRAMES):k].any():
                    early += 1  # declared while the occluder was coming in: before the onset, delay 0
                    delays.append(0)
                k = end
            k += 1
        # false losses while visible
        vis_ok = s.vis >= VISIBLE
        drops = np.zeros(n, bool)
        drops[1:] = tracking[:-1] & ~tracking[1:]
        n_vis = int(vis_ok.sum())
        false_losses = int((drops & vis_ok).sum())
        prev_on = np.zeros(n, bool)
        prev_on[1:] = on_target[:-1]
        false_on_target = int((drops & vis_ok & prev_on).sum())
        # re-acquisition after each episode
        reacq, reacq_fail = [], 0
        for (k0, end) in episodes:
            m = next((i for i in range(end, n) if s.vis[i] >= VISIBLE), None)
            if m is None:
                continue  # the presenter did not come back within the run
            j = next((i for i in range(m, n) if good[i]), None)
            if j is None:
                reacq_fail += 1
            else:
                reacq.append(float(s.t[j] - s.t[m]))
        # wrong-target locks: runs of >= LOCK_FRAMES
        locks, runlen = 0, 0
        for w in wrong:
            runlen = runlen + 1 if w else 0
            if runlen == LOCK_FRAMES:
                locks += 1
        row = {"scenario": scenario, "camera": camera, "robot": robot, "frames": n,
               "loss_delay_frames": int(max(delays)) if delays else None,
               "loss_delay_mean_frames": float(np.mean(delays)) if delays else None,
               "loss_events": len(delays), "loss_missed": missed, "loss_early": early,
               "loss_delays_frames": [int(d) for d in delays],
               "false_loss_per_1000": 1000.0 * false_losses / n_vis if n_vis else None,
               "false_losses": false_losses, "visible_frames": n_vis,
               "false_loss_on_target_per_1000": 1000.0 * false_on_target / n_vis if n_vis else None,
               "losses_off_target": false_losses - false_on_target,
               "reacquire_s": max(reacq) if reacq else None,
               "reacquire_mean_s": float(np.mean(reacq)) if reacq else None,
               "reacquire_events": len(reacq), "reacquire_failures": reacq_fail,
               "reacquire_events_s": [round(x, 3) for x in reacq],
               "false_losses_on_target": false_on_target,
               "wrong_target_locks": locks,
               "tracking_pct": float(100 * tracking.mean()) if n else None,
               "startup_s": None}
        if scenario in STARTUP_SCENARIOS:
            roi, target = CENTRE, TARGET
            for r in run.active_scene:
                cs = r.msg.cameras.get(camera)
                if cs is not None:
                    roi, target = cs.roi, cs.target_height
                    break
            ok = startup_ok(s, roi, target)
            row["startup_s"] = settle_time(s.t, ok, 0.0 - 1e-3, float(s.t[-1]) + 1.0, strict=True) if n else None
            row["startup_not_settled"] = row["startup_s"] is None
            row["startup_failures"] = int(row["startup_s"] is None)
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio bench handover", description=__doc__.split("\n\n")[0])
    add_exact_flag(ap)
    ap.add_argument("--quick", action="store_true", help="shorter spans of every scenario")
    ap.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS),
                    help=f"of {', '.join(s for s, _, _ in SCENARIOS)} (default: all but startup_parked)")
    ap.add_argument("--seed", type=int, default=3, help="seed of the random start-up poses")
    ap.add_argument("--seeds", type=seed_list, default=seed_list("100000-100019"),
                    help="startup_parked, lookalike and generated: one run per seed, e.g. 0-4 (tuning set) "
                         "or 100000-100019 (reporting set, the default); robot_sim.generate's sets")
    ap.add_argument("--kind", default=hg.KIND, help="generated: the scenarios' kind (studio scenario generate "
                    f"--kind; default {hg.KIND}); each run lasts the scenario's 60 s, with run-down takes "
                    f"every {hg.TAKE_PERIOD_S:.0f} s")
    ap.add_argument("--out", type=Path, default=common.RESULTS)
    ap.add_argument("--wall-budget-s", type=float, default=900.0, help="per scenario run")
    ap.add_argument("--dump", type=Path, default=None, help="also pickle each run's recording here (diagnosis)")
    ap.add_argument("--dump-frames", action="store_true",
                    help="with --dump: also write every camera image of the run (replay offline)")
    ap.add_argument("--param", action="append", default=[], metavar="SERVICE.KEY=VALUE",
                    help="override a service param for the runs (YAML value; repeatable), "
                         "e.g. tracker_cam1.ego_motion=true")
    ap.add_argument("--frames", type=int, default=None, help="override every scenario's span (diagnosis)")
    ap.add_argument("--latency", type=latency_arg, default="measured",
                    help="lockstep: when a track takes effect in the controllers' sim time — measured (default), "
                         "zero, or a fixed number of seconds (deterministic whatever the machine's load); "
                         "docs/lockstep.md")
    args = ap.parse_args(argv)
    try:
        overrides = parse_params(args.param)
    except ValueError as exc:
        ap.error(str(exc))
    spans = {s: (args.frames or (q if args.quick else d)) for s, d, q in SCENARIOS}
    runs_of = {s: (len(args.seeds) if s in FAMILIES else 1) for s in spans}
    # the look-alike family's span follows each seed's crossings: about 50 s
    total = sum((spans[s] or 1250) * runs_of[s] for s in args.scenarios if s in spans)
    print(f"handover: {len(args.scenarios)} scenario(s), {total} lockstep frames; about "
          f"{total * FRAME_WALL_S / 60:.0f} min on the 2-core box (+ ~20 s start-up per scenario)",
          file=sys.stderr, flush=True)
    for scenario in args.scenarios:
        if scenario not in spans:
            ap.error(f"unknown scenario {scenario!r}; known: {', '.join(spans)}")
    rows, parked, lookalike, info, renderer, reruns = [], [], [], {}, None, []
    long_rows, long_samples = [], []
    with tempfile.TemporaryDirectory(prefix="bench-handover-") as tmpd:
        tmp = Path(tmpd)
        rd = centre_rundown(tmp / "rundown.yaml")
        for scenario in args.scenarios:
            for seed in (args.seeds if scenario in FAMILIES else [None]):
                name = scenario if seed is None else f"{scenario}_{seed}"
                if scenario == "startup_random":
                    path = str(random_pose_scenario(tmp / "startup_random.yaml", args.seed))
                elif scenario == "startup_parked":
                    path = str(parked_pose_scenario(tmp / f"{name}.yaml", seed))
                elif scenario == "lookalike":
                    path = str(hl.scenario(tmp / f"{name}.yaml", seed))
                elif scenario == "generated":
                    path = str(hg.scenario(tmp / f"{name}.yaml", seed, args.kind))
                else:
                    path = scenario
                frames = spans[scenario] or (generated_span(path) if scenario == "generated"
                                             else lookalike_span(path, args.quick))
                for attempt in range(1, PARKED_ATTEMPTS + 1):
                    print(f"handover: {name}, {frames} frames (lockstep)", file=sys.stderr, flush=True)
                    show = rd if scenario != "generated" else bench_rundown(tmp / "rundown_long.yaml")
                    params = merge_params(merge_params(loop_params(path, show, args.latency), LOCKSTEP_ALL), overrides)
                    run = StudioRun(services=LOOP_SERVICES, lockstep=True, scenario=path, frames=frames, params=params,
                                    log_path=tmp / f"{name}.log", perturb=perturb_of(args),
                                    robot_states="all" if seed is not None else "frame", **_frame_dump(args, name))
                    if scenario == "generated":  # the long-run family's show: takes by a frame hook
                        takes = hg.Takes(hg.take_plan(frames / run.fps))
                        run.on_frame(takes)
                    run_studio(run, args.wall_budget_s, name)
                    faults = [e.reason for e in run.events_of("fault", "launcher")]
                    # the sim's own exit at the run's end is a fault to the launcher too: only a run
                    # short of its frames was cut
                    if seed is None or run.frames_seen >= frames or attempt == PARKED_ATTEMPTS:
                        break
                    # the launcher restarted services mid-run (the box stalled them: "hung"): the
                    # recording ends there; a parked-pose run is run again, and says so
                    why = faults[0] if faults else "no launcher fault"
                    print(f"  {name}: {run.frames_seen} of {frames} frames ({why}); running it again",
                          file=sys.stderr, flush=True)
                    reruns.append({"run": name, "frames": run.frames_seen, "fault": why})
                    run.cleanup()
                if args.dump:
                    from bench.closed_loop import dump_recording

                    dump_recording(run, args.dump / f"handover_{name}.pkl")
                if seed is None:
                    rows += camera_rows(run, scenario)
                elif scenario == "lookalike":
                    lookalike += [{**r, "attempt": attempt, "launcher_faults": len(faults)}
                                  for r in hl.rows_of(run, seed, path, camera_rows, truth_series)]
                elif scenario == "generated":
                    r, x = hg.rows_of(run, seed, args.kind, camera_rows, settle_samples, takes,
                                      perturbed=not args.exact, latency=latency_columns(args.latency))
                    long_rows += [{**row, "attempt": attempt, "launcher_faults": len(faults),
                                   "hook_errors": len(run.hook_errors)} for row in r]
                    long_samples += x
                else:
                    parked += [{**r, "attempt": attempt, "launcher_faults": len(faults)}
                               for r in parked_rows(run, seed, path)]
                info[name] = {"wall_s": round(run.wall_s, 1), "frames": run.frames_seen,
                              "cpu_s": {k: round(v, 1) for k, v in run.cpu.items()},
                              "events": _event_counts(run)}
                renderer = renderer or _renderer(run)
                run.cleanup()
    options = {"quick": args.quick, "perturbed": not args.exact, "latency": args.latency,
               "spans_frames": spans, "seed": args.seed,
               "roi": CENTRE, "target_height": TARGET, "params": overrides, "runs": info}
    if rows:
        path = common.write("handover", rows, options, renderer, out_dir=args.out)
        print(common.table(rows, COLUMNS))
        print(f"\nwritten {path}")
    if parked:
        summary = parked_summary(parked)
        path = common.write("handover_parked", parked + summary,
                            {**options, "seeds": args.seeds, "reruns": reruns, "j1_from_home_deg": list(PARKED_J1_DEG),
                             "spread_deg": list(PARKED_SPREAD_DEG)}, renderer, out_dir=args.out)
        print(common.table(parked, PARKED_COLUMNS))
        print()
        print(common.table(summary, PARKED_SUMMARY_COLUMNS))
        print(f"\nwritten {path}")
    if lookalike:
        summary = hl.summary(lookalike)
        path = common.write("handover_lookalike", lookalike + [summary],
                            {**options, "seeds": args.seeds, "reruns": reruns, "cross_near_m": hl.CROSS_NEAR_M,
                             "cross_tail_s": hl.CROSS_TAIL_S, "far_m": hl.FAR_M}, renderer, out_dir=args.out)
        print(common.table(lookalike, hl.COLUMNS))
        print()
        print(common.table([summary], hl.SUMMARY_COLUMNS))
        print(f"\nwritten {path}")
    if long_rows:
        summary = hg.summary(long_rows, long_samples)
        path = common.write("handover_long", long_rows + summary,
                            {**options, "seeds": args.seeds, "kind": args.kind, "reruns": reruns,
                             "take_period_s": hg.TAKE_PERIOD_S, "take_sequence": list(hg.TAKE_SEQUENCE),
                             "scenes": {k: {"roi": v[0], "target_height": v[1]} for k, v in SCENES.items()},
                             "take_samples": long_samples}, renderer, out_dir=args.out)
        print(common.table(long_rows, hg.COLUMNS))
        print()
        print(common.table(summary, hg.SUMMARY_COLUMNS))
        print(f"\nwritten {path}")
    return 0


def generated_span(path: str) -> int:
    """Frames of one long run: the generated scenario's whole duration."""
    from robot_sim.scenario import load_scenario

    sc = load_scenario(path)
    return int(round(sc.duration_s * sc.fps))


def lookalike_span(path: str, quick: bool) -> int:
    """Frames of one look-alike run: every crossing (``--quick``: the first) run through whole."""
    from robot_sim.scenario import load_scenario

    sc = load_scenario(path)
    return hl.span_frames(hl.crossings(path), sc.fps, sc.duration_s, first_only=quick)


def seed_list(text: str) -> list[int]:
    """``"0-4"`` → [0, 1, 2, 3, 4]; ``"3,7,100000-100002"`` → [3, 7, 100000, 100001, 100002]."""
    out: list[int] = []
    try:
        for part in text.split(","):
            lo, sep, hi = part.strip().partition("-")
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds: integers and ranges like 0-4, not {text!r}") from None
    if not out:
        raise argparse.ArgumentTypeError("--seeds: no seed given")
    return out


def parked_rows(run: StudioRun, seed: int, scenario_path: str) -> list[dict[str, Any]]:
    """The per-camera rows of one parked-pose run with its start pose and recovery columns."""
    from robot_sim.generate import seed_set

    sc = yaml.safe_load(Path(scenario_path).read_text())
    rows = []
    for row in camera_rows(run, "startup_parked"):
        rows.append({**row, "seed": seed, "seed_set": seed_set(seed), "presenter_start": sc["presenter"]["start"],
                     "q0_deg": sc["robots"][row["robot"]]["q_deg"],
                     **parked_columns(run, row["robot"], sc["robots"][row["robot"]]["q_deg"])})
    return rows


def parse_params(items: list[str]) -> dict[str, dict[str, Any]]:
    """``["tracker_cam1.ego_motion=true", …]`` → ``{"tracker_cam1": {"ego_motion": True}}``."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, sep, value = item.partition("=")
        service, dot, key = name.partition(".")
        if not (sep and dot and service and key):
            raise ValueError(f"--param {item!r}: expected SERVICE.KEY=VALUE")
        out.setdefault(service, {})[key] = yaml.safe_load(value)
    return out


def merge_params(base: dict[str, dict[str, Any]], extra: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {k: {**base.get(k, {}), **extra.get(k, {})} for k in {*base, *extra}}


def _frame_dump(args: argparse.Namespace, scenario: str) -> dict[str, Any]:
    if not (args.dump and args.dump_frames):
        return {}
    from middleware.config import load_studio

    return {"record_frames": [r.camera.id for r in load_studio().robots],
            "frames_dir": args.dump / f"handover_{scenario}_frames"}


def _event_counts(run: StudioRun) -> dict[str, int]:
    out: dict[str, int] = {}
    for e in run.events_of():
        if e.source in ("handover",) or e.kind in ("loss", "reacquired", "reinit", "handover", "search", "look_at"):
            k = f"{e.source}:{e.kind}"
            out[k] = out.get(k, 0) + 1
    return out


if __name__ == "__main__":
    sys.exit(main())
