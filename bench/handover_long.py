"""The long-run family of ``studio bench handover`` (``--scenarios generated --seeds A-B``).

One run of the whole studio per seed of ``studio scenario generate --seed N --kind KIND``
(``--kind``, default ``mixed``: a presenter nobody measured walking up to 1.5 m/s, turning,
sitting; props and occluders; distractors, some in her clothes; light cues), for the scenario's
whole 60 s, perturbed and latency-true (``--latency``: measured by default, or a fixed latency
that does not depend on the machine's load, docs/lockstep.md). The show on air is the run-down
bench's (bench/rundown.py): ``left`` from the start, then a take every ``TAKE_PERIOD_S`` of sim
time through ``TAKE_SEQUENCE`` (left and right thirds, wide and close), taken by a lockstep frame
hook. So each run gives two families of figures at once, from the same frames:

- the handover's (bench/handover.py ``camera_rows``: loss delay, false losses, re-acquisition,
  wrong-target locks) per seed × camera, plus ``reanchors`` (the handover's ``reanchor`` events
  for that camera: a track re-initialised from the overhead without the tracker declaring a loss)
  and ``loss_early`` (declared in the second before the truth onset, counted as delay 0);
- the run-down's settle times per take (bench/rundown.py ``settle_samples``), moving presenter.

Summary rows (camera ``all`` and per camera), every seed pooled (docs/metrics.md):

- ``loss_delay_p95_frames`` over every truth-loss event, with ``loss_events``;
- ``false_losses`` over ``visible_frames``, ``false_loss_per_1000`` and its 95 % Wilson interval
  ``false_loss_per_1000_ci95``; the same for the on-target ones;
- ``reacquire_p95_s`` over every re-acquisition, with ``reacquire_events`` and ``reacquire_failures``;
- ``wrong_target_locks``, ``reanchors``, ``loss_early``, ``loss_missed``;
- the run-down's ``settle_p50_s`` / ``settle_p95_s`` over every take, with ``takes`` and
  ``settle_failures``, and ``settle_p95_with_failures_s``, the p95 over every take with one not
  settled before the next take ranked above every settle time (null when the p95 falls on one).

Tune only on the tuning seeds (0–999); the README reports the reporting seeds (100000+).
Output: ``bench/results/handover_long.json`` (the seed rows, the take samples and the summaries).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bench import common

KIND = "mixed"
TAKE_PERIOD_S = 5.0
NEVER_S = 1e9
# left is on air from the start; the takes then cycle through the run-down bench's switches
TAKE_SEQUENCE = ("right", "left", "right", "left", "wide", "close", "wide", "close")
COLUMNS = ["seed", "camera", "frames", "visible_frames", "loss_events", "loss_delay_frames", "loss_early",
           "false_losses", "false_losses_on_target", "reacquire_s", "reacquire_failures", "wrong_target_locks",
           "reanchors"]
SUMMARY_COLUMNS = ["camera", "seeds", "visible_frames", "loss_events", "loss_delay_p95_frames", "loss_early",
                   "loss_missed", "false_losses", "false_loss_per_1000", "false_loss_per_1000_ci95",
                   "false_losses_on_target", "false_loss_on_target_per_1000_ci95", "reacquire_events",
                   "reacquire_p95_s", "reacquire_failures", "wrong_target_locks", "reanchors", "takes",
                   "settle_p50_s", "settle_p95_s", "settle_failures", "settle_p95_with_failures_s"]


def scenario(path: Path, seed: int, kind: str = KIND) -> Path:
    """The generated scenario of ``seed`` and ``kind`` written to ``path``."""
    from robot_sim.generate import write

    return write(seed, kind, path)


def take_plan(duration_s: float, period_s: float = TAKE_PERIOD_S) -> list[tuple[float, str]]:
    """(sim time, scene) of every take inside the run, the first one period after the start."""
    n = int((duration_s - 1e-9) // period_s)
    return [((i + 1) * period_s, TAKE_SEQUENCE[i % len(TAKE_SEQUENCE)]) for i in range(n)]


class Takes:
    """A lockstep frame hook that takes the plan's scenes at their sim times and records each take
    as (sim time, scene before, scene after)."""

    def __init__(self, plan: list[tuple[float, str]], first: str = "left") -> None:
        self.plan, self.on_air, self.next = plan, first, 0
        self.taken: list[tuple[float, str, str]] = []

    def __call__(self, run, seq: int, sim_time: float) -> None:
        if self.next < len(self.plan) and sim_time + 1e-6 >= self.plan[self.next][0]:
            sid = self.plan[self.next][1]
            run.take_scene(sid)
            self.taken.append((sim_time, self.on_air, sid))
            self.on_air, self.next = sid, self.next + 1


def reanchors(run, camera: str) -> int:
    return sum(1 for e in run.events_of("reanchor", "handover") if e.camera == camera)


def rows_of(run, seed: int, kind: str, camera_rows, settle_samples, takes: Takes, perturbed: bool,
            latency: dict[str, Any]) -> tuple[list, list]:
    """(per-camera handover rows, per-take settle samples) of one run."""
    from robot_sim.generate import seed_set

    rows = [{**r, "seed": seed, "seed_set": seed_set(seed), "scenario_set": seed_set(seed), "kind": kind,
             "reanchors": reanchors(run, r["camera"]), "duration_s": round(r["frames"] / run.fps, 2),
             "perturbed": perturbed, **latency,
             "false_loss_per_1000_upper95": _per_1000(r["false_losses"], r["visible_frames"])[1][1]
             if r["visible_frames"] else None}
            for r in camera_rows(run, f"gen_{kind}_{seed}")]
    t_end = run.sim_time + 1.0 / run.fps
    samples = [{**x, "seed": seed} for x in settle_samples(run, takes.taken, t_end)]
    return rows, samples


def _p(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _per_1000(k: int, n: int) -> tuple[float | None, list[float] | None]:
    if n == 0:
        return None, None
    lo, hi = common.wilson(k, n)
    return 1000.0 * k / n, [round(1000 * lo, 2), round(1000 * hi, 2)]


def summary(rows: list[dict[str, Any]], samples: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every seed pooled, per camera and over both cameras."""
    out = []
    for camera in sorted({r["camera"] for r in rows}) + ["all"]:
        rs = [r for r in rows if camera in ("all", r["camera"])]
        ss = [x for x in samples if camera in ("all", x["camera"])]
        vis = sum(r["visible_frames"] for r in rs)
        fl, fl_on = sum(r["false_losses"] for r in rs), sum(r["false_losses_on_target"] for r in rs)
        delays = [d for r in rs for d in r["loss_delays_frames"]]
        reacq = [x for r in rs for x in r["reacquire_events_s"]]
        settled = [x["settle_s"] for x in ss if x["settle_s"] is not None]
        # a take that never settled ranks above every settle time (a stand-in far above any bar)
        with_fail = [NEVER_S if x["settle_s"] is None else x["settle_s"] for x in ss]
        rate, ci = _per_1000(fl, vis)
        rate_on, ci_on = _per_1000(fl_on, vis)
        p95_all = float(np.percentile(with_fail, 95)) if with_fail else None
        out.append({
            "scenario": "generated_summary", "camera": camera, "seeds": len({r["seed"] for r in rs}),
            "seed_sets": ",".join(sorted({r["seed_set"] for r in rs})), "kind": rs[0]["kind"] if rs else None,
            "scenario_set": ",".join(sorted({r["scenario_set"] for r in rs})),
            "perturbed": all(r["perturbed"] for r in rs), "latency_true": all(r["latency_true"] for r in rs),
            "latency_mode": ",".join(sorted({str(r.get("latency_mode")) for r in rs})),
            "latency_fixed_ms": rs[0].get("latency_fixed_ms") if rs else None,
            "duration_s": round(sum(r["duration_s"] for r in rs), 2),
            "frames": sum(r["frames"] for r in rs), "visible_frames": vis,
            "loss_events": len(delays), "loss_delay_p95_frames": _p(delays, 95),
            "loss_delay_frames": max(delays) if delays else None,
            "loss_early": sum(r["loss_early"] for r in rs), "loss_missed": sum(r["loss_missed"] for r in rs),
            "false_losses": fl, "false_loss_per_1000": rate, "false_loss_per_1000_ci95": ci,
            "false_loss_per_1000_upper95": ci[1] if ci else None,
            "false_losses_on_target": fl_on, "false_loss_on_target_per_1000": rate_on,
            "false_loss_on_target_per_1000_ci95": ci_on,
            "reacquire_events": len(reacq), "reacquire_p95_s": _p(reacq, 95),
            "reacquire_s": max(reacq) if reacq else None,
            "reacquire_failures": sum(r["reacquire_failures"] for r in rs),
            "wrong_target_locks": sum(r["wrong_target_locks"] for r in rs),
            "reanchors": sum(r["reanchors"] for r in rs),
            "takes": len(ss), "settle_p50_s": _p(settled, 50), "settle_p95_s": _p(settled, 95),
            "settle_failures": len(ss) - len(settled),
            "settle_p95_with_failures_s": None if p95_all is None or p95_all >= TAKE_PERIOD_S else p95_all,
        })
    return out
