"""Markdown tables of the latest bench/results/*.json, for the README (`python -m bench.report`)."""
from __future__ import annotations

import json
import sys

from bench.common import RESULTS, table

COLUMNS = {
    "middleware": ["path", "payload_bytes", "latency_p50_us", "latency_p99_us", "throughput_msgs_per_s"],
    "startup": ["config", "services", "runs", "listed_p50_s", "listed_max_s", "slowest", "stop_s", "left_behind",
                "load_avg_1min"],
    "sim": ["scenario", "path", "renderer", "width", "height", "render_ms", "blur_ms", "noise_ms", "truth_ms",
            "all_in_ms", "speedup", "all_in_cpu_ms", "speedup_cpu", "render_ms_per_frame", "realtime_factor",
            "fps_cam1", "fps_cam2", "fps_overhead_left", "fps_overhead_right", "track_fps_cam1", "track_fps_cam2"],
    "tracker2d": ["method", "scenario", "frames", "center_err_mean_px", "center_err_median_px", "center_err_p95_px",
                  "scale_err_mean_pct", "angle_err_mean_deg", "failure_rate", "fps_single_core"],
    "overhead": ["scenario", "particles", "cameras", "xy_rms_cm", "z_rms_cm", "failure_rate", "hz_single_core",
                 "follows_distractor"],
    "closed_loop": ["scenario", "robot", "latency_mode", "roi_hold_pct", "framing_err_mean_norm", "reaction_delay_ms",
                    "height_within_10pct_pct", "max_joint_speed_ratio", "max_joint_accel_ratio", "limit_violations",
                    "keepout_violations", "latency_frame_to_command_p50_ms", "latency_frame_to_command_p99_ms"],
    "handover": ["scenario", "camera", "loss_delay_frames", "false_loss_per_1000", "reacquire_s",
                 "wrong_target_locks", "startup_s"],
    "rundown": ["switch", "camera", "switches", "settle_p50_s", "settle_p95_s", "settle_failures"],
    "api": ["endpoint", "clients", "requests", "p50_ms", "p99_ms", "errors_5xx"],
    "closed_loop_ptz": ["scenario", "robot", "model", "driver", "evaluated_frames", "roi_hold_pct",
                        "framing_err_mean_norm", "height_within_10pct_pct", "max_joint_speed_ratio",
                        "max_joint_accel_ratio", "limit_violations", "keepout_violations"],
    "closed_loop_approach": ["scenario", "robot", "latency_mode", "evaluated_frames", "roi_hold_pct", "reaction_delay_ms",
                             "height_reachable_frames", "height_within_10pct_reachable_pct",
                             "height_unreachable_frames", "focus_err_within_5pct_pct", "face_blur_px_p95",
                             "false_losses", "visible_frames", "limit_violations", "keepout_violations"],
    "closed_loop_hold_angle": ["scenario", "robot", "viewing_angle_deg", "angle_hold_pct", "angle_err_p95_deg",
                               "roi_hold_pct", "height_within_10pct_reachable_pct", "false_losses", "visible_frames"],
    "real": ["sequence", "subset", "framing", "method", "frames", "stays_on_pct", "stays_on_ci95",
             "center_err_mean_boxh", "first_loss_frame", "held_lost_while_visible_s", "too_small_pct",
             "fps_single_core_fitting"],
    "shot_recall": ["part", "method", "kind", "limit_px", "trials", "converged", "success_rate", "iterations_median",
                    "ms_per_alignment", "alignments_per_s", "pose_err_mm_median", "pose_err_deg_median",
                    "image_err_px_rms_median", "converge_s_median"],
    "console": ["figure", "median", "max", "n", "within_bar", "bar"],
    "demo": ["camera", "scene", "takes", "takes_settled_pct", "settle_p50_s", "settle_p95_s", "losses",
             "settled_onair_pct", "realtime_factor", "first_take_s"],
    "handover_parked": ["scenario", "seed", "camera", "robot", "j1_deg", "outside_box", "recovery_end_s", "startup_s",
                        "startup_p95_s", "startup_max_s", "within_bar", "recovery_limit_violations",
                        "recovery_keepout_violations", "limit_violations", "keepout_violations"],
    "closed_loop_long": ["scenario", "robot", "evaluated_frames", "roi_hold_pct", "roi_hold_ci95",
                         "height_within_10pct_pct", "height_within_10pct_ci95", "reaction_events",
                         "reaction_delay_p50_ms", "reaction_delay_ci95_ms", "false_losses", "visible_frames",
                         "limit_violations", "keepout_violations", "track_latency_p50_ms"],
    "handover_long": ["scenario", "seed", "camera", "visible_frames", "loss_events", "loss_delay_frames",
                      "loss_delay_p95_frames", "loss_early", "false_losses", "false_loss_per_1000",
                      "false_loss_per_1000_upper95", "reacquire_events", "reacquire_p95_s", "reacquire_failures",
                      "wrong_target_locks", "reanchors", "takes", "settle_p50_s", "settle_p95_s", "settle_failures",
                      "settle_p95_with_failures_s"],
    "handover_lookalike": ["scenario", "seed", "camera", "crossings", "wrong_target_locks", "false_losses",
                           "reacquire_s", "overhead_err_max_cm", "overhead_tracking_far_frames", "ambiguous_s",
                           "crossings_within_30cm_or_ambiguous"],
}


# the command that writes each result (default: the name with "-" for "_")
COMMANDS = {"closed_loop_ptz": "closed-loop --config deploy/studio-ptz.yaml --scenarios greenwall_walk",
            "closed_loop_approach": ("closed-loop --scenarios approach_straight gen_approach_100000.yaml … "
                                     "gen_approach_100005.yaml --frames 350 --realtime-s 0 --latency zero|measured"),
            "closed_loop_hold_angle": "closed-loop --scenarios approach_straight --hold-angle --frames 350 --realtime-s 0",
            "shot_recall": "shot_recall",
            "handover_parked": "handover --scenarios startup_parked --seeds 100000-100019",
            "handover_lookalike": "handover --scenarios lookalike --seeds 100007-100013",
            "handover": "handover --latency 0.06",
            "closed_loop_long": ("closed-loop --scenarios data/scenarios/gen_mixed_100110.yaml … gen_mixed_100119.yaml "
                                 "--frames 1500 --realtime-s 0 --name closed_loop_long"),
            "handover_long": "handover --scenarios generated --seeds 100130-100139 --latency 0.06"}


def command(name: str) -> str:
    return f"studio bench {COMMANDS.get(name, name.replace('_', '-'))}"


def render(names: list[str] | None = None) -> str:
    out = []
    for name in names or list(COLUMNS):  # in the order asked for
        cols = COLUMNS[name]
        path = RESULTS / f"{name}.json"
        if not path.exists():
            out.append(f"### {name}\n\nnot measured yet (`{command(name)}`)\n")
            continue
        doc = json.loads(path.read_text())
        m = doc.get("machine", {})
        head = (f"### {name}\n\n`{command(name)}` · {doc.get('created', '?')} · "
                f"{m.get('cpu', '?')}, {m.get('cores', '?')} cores"
                + (f", renderer {m['renderer']}" if m.get("renderer") else "")
                + (" · quick" if doc.get("options", {}).get("quick") else ""))
        rows = doc.get("rows", [])
        present = [c for c in cols if any(c in r for r in rows)]
        out.append(head + "\n\n" + table(rows, present) + "\n")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    print(render(list(argv if argv is not None else sys.argv[1:]) or None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
