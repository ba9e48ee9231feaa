"""The look-alike family of ``studio bench handover`` (``--scenarios lookalike --seeds A-B``).

One run per seed of ``studio scenario generate --seed N --kind lookalike`` (robot_sim/generate.py:
a twin in her clothes and her height, mirrored face, crossing 0.3–0.6 m in front of her every
14–20 s at 0.6–1.4 m/s). Tune only on the tuning seeds (0–999); report the reporting seeds
(100000+).

A *crossing* is a span of sim time in which the twin is within ``CROSS_NEAR_M`` of her (both
positions from the scenario's scripts: the scripts are pure functions of time, the same ones the
sim plays). A crossing is counted only when the run goes on for ``CROSS_TAIL_S`` after it (every
counted crossing is run through whole, and its re-acquisition has time to show); the default span
ends that long after the last crossing of the scenario (``--quick``: after the first).

Rows per seed × camera: the handover rows' metrics (bench/handover.py ``camera_rows``: loss delay,
false losses, re-acquisition, wrong-target locks) plus the seed's overhead figures:

- ``crossings``: twin passes counted in the run;
- ``overhead_err_max_cm``: the largest distance of the overhead estimate from her true position on
  the frames of the crossings where the overhead reports ``tracking`` (null: it never did);
- ``overhead_tracking_far_frames``: frames of the whole run on which the overhead reports
  ``tracking`` more than ``FAR_M`` from her;
- ``ambiguous_s``: sim time the overhead reports ``ambiguous`` (frames × frame period);
- ``crossing_wrong_target_locks``: the camera's wrong-target locks that start inside a crossing or
  the ``CROSS_TAIL_S`` after it.

Summary row (``lookalike_summary``, camera ``all``): the sums and the worst over every seed.
Output: ``bench/results/handover_lookalike.json``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

CROSS_NEAR_M = 1.0  # the twin this close to her (x–y): a crossing
CROSS_TAIL_S = 2.0  # a crossing counts when the run goes on this long after it
FAR_M = 0.30  # the overhead "tracking" further than this from her: on someone else
SAMPLE_S = 0.04
COLUMNS = ["seed", "camera", "frames", "crossings", "wrong_target_locks", "crossing_wrong_target_locks",
           "false_losses", "reacquire_s", "overhead_err_max_cm", "overhead_tracking_far_frames", "ambiguous_s"]
SUMMARY_COLUMNS = ["scenario", "seeds", "seed_sets", "crossings", "wrong_target_locks", "crossing_wrong_target_locks",
                   "false_losses", "reacquire_failures", "overhead_err_max_cm", "overhead_tracking_far_frames",
                   "ambiguous_s", "crossings_within_30cm_or_ambiguous"]


def scenario(path: Path, seed: int) -> Path:
    """The generated look-alike scenario of ``seed`` written to ``path``."""
    from robot_sim.generate import write

    return write(seed, "lookalike", path)


def crossings(scenario_path: str | Path, duration_s: float | None = None) -> list[dict[str, float]]:
    """Every span in which a distractor is within ``CROSS_NEAR_M`` of the presenter (sim time,
    from the scenario's scripts), with its closest distance; in time order."""
    from robot_sim.scenario import load_scenario
    from robot_sim.studio import person_script

    sc = load_scenario(str(scenario_path))
    me = person_script(sc.presenter)
    end = sc.duration_s if duration_s is None else duration_s
    ts = np.arange(0.0, end + 1e-9, SAMPLE_S)
    mine = np.array([[me.state(t)["x"], me.state(t)["y"]] for t in ts])
    out = []
    for i, d in enumerate(sc.distractors):
        scr = person_script(d)
        xy = np.array([[scr.state(t)["x"], scr.state(t)["y"]] for t in ts])
        dist = np.hypot(*(xy - mine).T)
        near = dist < CROSS_NEAR_M
        k = 0
        while k < len(ts):
            if near[k]:
                j = k
                while j + 1 < len(ts) and near[j + 1]:
                    j += 1
                out.append({"distractor": i, "t0": round(float(ts[k]), 3), "t1": round(float(ts[j]), 3),
                            "min_gap_m": round(float(dist[k:j + 1].min()), 3),
                            "t_closest": round(float(ts[k + int(np.argmin(dist[k:j + 1]))]), 3)})
                k = j + 1
            else:
                k += 1
    return sorted(out, key=lambda c: c["t0"])


def span_frames(windows: list[dict[str, float]], fps: float, duration_s: float, first_only: bool = False) -> int:
    """Frames that run every crossing (the first only) through whole plus ``CROSS_TAIL_S``."""
    fit = [c for c in windows if c["t1"] + CROSS_TAIL_S <= duration_s]
    if first_only:
        fit = fit[:1]
    if not fit:
        return int(math.ceil(duration_s * fps))
    return int(math.ceil((fit[-1]["t1"] + CROSS_TAIL_S) * fps)) + 1


def counted(windows: list[dict[str, float]], last_t: float) -> list[dict[str, float]]:
    """The crossings a run that ended at ``last_t`` (sim time) ran through whole."""
    return [c for c in windows if c["t1"] + CROSS_TAIL_S <= last_t + 1e-6]


def overhead_columns(track3d: list, truth: list, windows: list[dict[str, float]],
                     frame_period_s: float) -> dict[str, Any]:
    """The overhead figures of one run: ``track3d`` the Track3D messages, ``truth`` the
    TruthPresenter messages (matched by frame sequence number), ``windows`` the counted crossings."""
    at = {m.seq: (m.x, m.y) for m in truth}
    statuses: dict[str, int] = {}
    for m in track3d:
        statuses[m.status] = statuses.get(m.status, 0) + 1
    far, amb, err_in, per = 0, 0, [], [{"tracking_err_max_cm": None, "ambiguous_frames": 0, "tracking_far_frames": 0,
                                        "frames": 0} for _ in windows]
    for m in track3d:
        if m.frame_seq not in at:
            continue
        e = math.hypot(m.x - at[m.frame_seq][0], m.y - at[m.frame_seq][1])
        tracking = m.status == "tracking"
        far += tracking and e > FAR_M
        amb += m.status == "ambiguous"
        for c, p in zip(windows, per):
            if c["t0"] - 1e-6 <= m.sim_time <= c["t1"] + 1e-6:
                p["frames"] += 1
                p["ambiguous_frames"] += m.status == "ambiguous"
                if tracking:
                    err_in.append(e)
                    p["tracking_far_frames"] += e > FAR_M
                    cm = round(100 * e, 1)
                    p["tracking_err_max_cm"] = cm if p["tracking_err_max_cm"] is None else max(p["tracking_err_max_cm"], cm)
    return {"crossings": len(windows), "overhead_err_max_cm": round(100 * max(err_in), 1) if err_in else None,
            "overhead_tracking_far_frames": int(far), "ambiguous_s": round(amb * frame_period_s, 3),
            "crossings_within_30cm_or_ambiguous": sum(p["tracking_far_frames"] == 0 for p in per),
            "overhead_statuses": statuses, "overhead_matched_frames": sum(m.frame_seq in at for m in track3d),
            "crossing_detail": [{**c, **p} for c, p in zip(windows, per)]}


def wrong_lock_starts(run, camera: str, truth_series) -> list[float]:
    """Sim times at which the camera's wrong-target locks start (bench/handover.py's rule: ≥
    LOCK_FRAMES frames tracking with the neck point more than 1.0·h_true from the true one)."""
    from bench.handover import LOCK_FRAMES, _track_arrays

    s = truth_series(run, camera)
    H = run.studio.robot_for_camera(camera).camera.height
    W = run.studio.robot_for_camera(camera).camera.width
    tracking, tx, ty = _track_arrays(run, camera, s.seq)
    with np.errstate(invalid="ignore"):
        wrong = tracking & ~(np.hypot(tx - s.u * W, ty - s.v * H) <= s.hn * H)
    out, runlen = [], 0
    for k, w in enumerate(wrong):
        runlen = runlen + 1 if w else 0
        if runlen == LOCK_FRAMES:
            out.append(float(s.t[k - LOCK_FRAMES + 1]))
    return out


def in_any(t: float, windows: list[dict[str, float]]) -> bool:
    """Whether ``t`` falls in a crossing or the ``CROSS_TAIL_S`` after it (a lock the pass caused)."""
    return any(c["t0"] - 1e-6 <= t <= c["t1"] + CROSS_TAIL_S for c in windows)


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Over every seed: counts summed (the overhead's once per seed), the worst error."""
    per_seed = {r["seed"]: r for r in rows}
    errs = [r["overhead_err_max_cm"] for r in per_seed.values() if r["overhead_err_max_cm"] is not None]
    reacq = [r["reacquire_s"] for r in rows if r.get("reacquire_s") is not None]
    return {"scenario": "lookalike_summary", "camera": "all", "seeds": len(per_seed),
            "seed_sets": ",".join(sorted({r["seed_set"] for r in rows})),
            "crossings": sum(r["crossings"] for r in per_seed.values()),
            "wrong_target_locks": sum(r["wrong_target_locks"] for r in rows),
            "crossing_wrong_target_locks": sum(r["crossing_wrong_target_locks"] for r in rows),
            "false_losses": sum(r["false_losses"] for r in rows),
            "reacquire_s": max(reacq) if reacq else None,
            "reacquire_failures": sum(r["reacquire_failures"] for r in rows),
            "overhead_err_max_cm": max(errs) if errs else None,
            "overhead_tracking_far_frames": sum(r["overhead_tracking_far_frames"] for r in per_seed.values()),
            "ambiguous_s": round(sum(r["ambiguous_s"] for r in per_seed.values()), 3),
            "crossings_within_30cm_or_ambiguous": sum(r["crossings_within_30cm_or_ambiguous"]
                                                      for r in per_seed.values())}


def rows_of(run, seed: int, scenario_path: str, camera_rows, truth_series) -> list[dict[str, Any]]:
    """The per-camera rows of one look-alike run."""
    from robot_sim.generate import seed_set

    truth = [r.msg for r in run.truth_presenter]
    last_t = max((m.sim_time for m in truth), default=0.0)
    windows = counted(crossings(scenario_path), last_t)
    ov = overhead_columns([r.msg for r in run.track3d], truth, windows, 1.0 / run.fps)
    out = []
    for row in camera_rows(run, "lookalike"):
        starts = wrong_lock_starts(run, row["camera"], truth_series)
        out.append({**row, "seed": seed, "seed_set": seed_set(seed), **ov,
                    "crossing_wrong_target_locks": sum(in_any(t, windows) for t in starts),
                    "wrong_lock_starts_s": [round(t, 2) for t in starts]})
    return out
