"""The documented shape of every benchmark's JSON (docs/metrics.md), as data, and a
checker: ``python -m bench.schema FILE…`` exits 1 naming each missing or misspelt metric.

A result must have the top-level keys of the shared shape, at least one row, and every metric
name documented for its bench in some row (a bench with several row kinds, e.g. the sim's
renderer rows and closed-scene row, spreads them over its rows); values are plain JSON numbers,
booleans, strings or null, never a number in a string.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

TOP_LEVEL = ("bench", "version", "created", "machine", "options", "rows")

METRICS: dict[str, tuple[str, ...]] = {
    "middleware": ("payload_bytes", "latency_p50_us", "latency_p99_us", "throughput_msgs_per_s", "path"),
    "sim": ("renderer", "width", "height", "render_ms_per_frame", "realtime_factor"),
    "tracker2d": ("method", "scenario", "frames", "center_err_mean_px", "center_err_median_px",
                  "center_err_p95_px", "scale_err_mean_pct", "angle_err_mean_deg", "failure_rate",
                  "fps_single_core"),
    "overhead": ("particles", "cameras", "xy_rms_cm", "z_rms_cm", "failure_rate", "hz_single_core",
                 "follows_distractor"),
    "closed_loop": ("roi_hold_pct", "framing_err_mean_norm", "reaction_delay_ms", "height_within_10pct_pct",
                    "max_joint_speed_ratio", "max_joint_accel_ratio", "limit_violations", "keepout_violations",
                    "latency_frame_to_command_p50_ms", "latency_frame_to_command_p99_ms", "latency_true"),
    # the long runs on generated scenarios (closed_loop_long.json): the second wave's added fields
    "closed_loop_long": ("roi_hold_pct", "height_within_10pct_pct", "limit_violations", "keepout_violations",
                         "scenario_set", "perturbed", "latency_true", "duration_s", "reaction_events",
                         "reaction_delay_p50_ms", "reaction_delay_p95_ms", "reaction_xcorr_ms"),
    "handover": ("loss_delay_frames", "false_loss_per_1000", "reacquire_s", "wrong_target_locks", "startup_s"),
    # the long-run family of studio bench handover on generated scenarios (handover_long.json)
    "handover_long": ("loss_delay_frames", "false_loss_per_1000", "reacquire_s", "wrong_target_locks",
                      "scenario_set", "perturbed", "latency_true", "duration_s", "visible_frames", "false_losses",
                      "false_loss_per_1000_upper95", "reanchors", "loss_early", "settle_p50_s", "settle_p95_s",
                      "settle_failures"),
    # the parked-pose family of studio bench handover (its own file: handover_parked.json)
    "handover_parked": ("seed", "seed_set", "camera", "outside_box", "startup_s", "startup_p50_s", "startup_p95_s",
                        "within_bar", "startup_failures", "recovery_limit_violations", "recovery_keepout_violations"),
    # the look-alike family of studio bench handover (handover_lookalike.json)
    "handover_lookalike": ("seed", "seed_set", "camera", "crossings", "wrong_target_locks", "overhead_err_max_cm",
                           "overhead_tracking_far_frames", "ambiguous_s"),
    "rundown": ("switches", "settle_p50_s", "settle_p95_s", "settle_failures"),
    "api": ("clients", "requests", "p50_ms", "p99_ms", "errors_5xx"),
    "startup": ("config", "runs", "services", "listed_p50_s", "listed_max_s", "stop_s", "left_behind"),
    "demo": ("camera", "minutes", "takes", "takes_settled_pct", "settle_p50_s", "settle_p95_s", "losses",
             "settled_onair_pct", "realtime_factor"),
    "real": ("sequence", "method", "frames", "stays_on_pct", "center_err_mean_boxh", "first_loss_frame",
             "held_lost_while_visible_s", "fps_single_core_fitting"),
    # studio bench real --detection and --min-size
    "real_detection": ("sequence", "detector", "frames", "false_per_frame", "ms_per_frame"),
    "real_min_size": ("h_px", "head_err_mean_h", "on_pct"),
    "shot_recall": ("part", "method", "trials", "success_rate", "iterations_median", "ms_per_alignment",
                    "alignments_per_s", "pose_err_mm_median", "pose_err_deg_median", "image_err_px_rms_median",
                    "converge_s_median"),
    "console": ("figure", "median", "max", "n"),
}


def problems(doc: Any, bench: str | None = None) -> list[str]:
    """What is wrong with one result document (empty: it has the documented shape)."""
    if not isinstance(doc, dict):
        return ["not a JSON object"]
    out = [f"missing top-level key {k!r}" for k in TOP_LEVEL if k not in doc]
    name = family((bench or str(doc.get("bench", ""))).replace("-", "_"))
    if name not in METRICS:
        return out + [f"unknown bench {name!r} (documented: {', '.join(sorted(METRICS))})"]
    rows = doc.get("rows")
    if not isinstance(rows, list) or not rows:
        return out + ["no rows"]
    seen: set[str] = set()
    for i, r in enumerate(rows):
        if not isinstance(r, dict):
            out.append(f"rows[{i}] is not an object")
            continue
        seen |= set(r)
        for k, v in r.items():
            if isinstance(v, str) and _numeric(v):
                out.append(f"rows[{i}].{k} is the number {v!r} in a string")
    out += [f"no row has the metric {m!r}" for m in METRICS[name] if m not in seen]
    return out


def family(name: str) -> str:
    """A bench's documented name: itself, or for a variant written under its own name (a config's,
    ``closed_loop_ptz``; a mode's, ``closed_loop_hold_angle``) the longest documented prefix."""
    if name in METRICS:
        return name
    return next((k for k in sorted(METRICS, key=len, reverse=True) if name.startswith(k + "_")), name)


def _numeric(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def check_file(path: str | Path) -> list[str]:
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        return [f"cannot read: {exc}"]
    return problems(doc)


def main(argv: list[str] | None = None) -> int:
    files = sys.argv[1:] if argv is None else argv
    bad = 0
    for f in files:
        found = check_file(f)
        for p in found:
            print(f"{f}: {p}")
        bad += bool(found)
    return 1 if bad or not files else 0


if __name__ == "__main__":
    sys.exit(main())
