"""The long runs' pooling (bench/closed_loop.py ``pooled_rows``, bench/handover_long.py ``summary``)
and the interval helpers (bench/common.py), on hand-made rows whose answers are known."""
from __future__ import annotations

import math

import pytest

from bench import common, handover_long
from bench.closed_loop import pooled_rows, scenario_set


def test_wilson_matches_the_textbook_interval():
    lo, hi = common.wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = common.wilson(0, 10000)
    assert lo == 0.0 and hi == pytest.approx(3.84e-4, rel=0.01)  # zero events still bound the rate
    assert all(math.isnan(v) for v in common.wilson(0, 0))


def test_median_interval_brackets_the_median_from_order_statistics():
    assert common.median_ci([1.0, 2.0, 3.0]) is None  # too few for a 95 % interval
    lo, hi = common.median_ci(range(100))
    assert (lo, hi) == (40, 59)
    assert lo <= 49.5 <= hi


def _loop_row(scenario, robot, hold, n, delays, losses=0, vis=0):
    return {"scenario": scenario, "robot": robot, "latency_mode": "measured", "latency_true": True,
            "perturbed": True, "scenario_set": "reporting", "duration_s": 60.0, "frames": 1500,
            "evaluated_frames": n, "roi_hold_frames": hold, "height_ok_frames": n,
            "height_reachable_frames": n, "height_ok_reachable_frames": n, "focus_frames": n, "focus_ok_frames": n,
            "reaction_delays_ms": delays, "false_losses": losses, "visible_frames": vis,
            "limit_violations": 0, "keepout_violations": 1 if robot == "rx90" else 0,
            "max_joint_speed_ratio": 0.5, "max_joint_accel_ratio": 0.7}


def test_pooled_rows_add_up_frames_and_events_per_robot():
    rows = [_loop_row("gen_a", "rx160l", 90, 100, [10.0, 20.0], 1, 100),
            _loop_row("gen_b", "rx160l", 100, 100, [30.0], 0, 400),
            _loop_row("gen_a", "rx90", 50, 100, []), _loop_row("gen_b", "rx90", 50, 100, [])]
    pooled = {r["robot"]: r for r in pooled_rows(rows)}
    a = pooled["rx160l"]
    assert a["scenario"] == "all 2 scenarios" and a["roi_hold_frames"] == 190 and a["evaluated_frames"] == 200
    assert a["roi_hold_pct"] == pytest.approx(95.0)
    lo, hi = a["roi_hold_ci95"]
    assert lo < 95.0 < hi
    assert a["reaction_events"] == 3 and a["reaction_delay_ms"] == 20.0 and a["reaction_delay_p50_ms"] == 20.0
    assert a["false_losses"] == 1 and a["visible_frames"] == 500 and a["false_loss_per_1000"] == 2.0
    assert a["duration_s"] == 120.0 and a["latency_true"] and a["perturbed"]
    b = pooled["rx90"]
    assert b["reaction_events"] == 0 and b["reaction_delay_ms"] is None and b["keepout_violations"] == 2
    assert pooled_rows(rows[:1]) == []  # one scenario: nothing to pool


def test_scenario_set_from_a_generated_file_name():
    assert scenario_set("data/scenarios/gen_mixed_100100.yaml") == "reporting"
    assert scenario_set("gen_approach_3") == "tuning"
    assert scenario_set("greenwall_walk") == "fixed"


def test_take_plan_cycles_the_rundown_switches_inside_the_run():
    plan = handover_long.take_plan(60.0, 5.0)
    assert [t for t, _ in plan] == [5.0 * k for k in range(1, 12)]
    assert [s for _, s in plan][:9] == list(handover_long.TAKE_SEQUENCE) + ["right"]


def _ho_row(seed, camera, delays, fl, vis, reacq, reanchors=0):
    return {"seed": seed, "camera": camera, "seed_set": "reporting", "scenario_set": "reporting", "kind": "mixed",
            "frames": 1500, "visible_frames": vis, "duration_s": 60.0, "perturbed": True, "latency_true": True,
            "loss_delays_frames": delays, "loss_early": 1, "loss_missed": 0, "false_losses": fl,
            "false_losses_on_target": fl, "reacquire_events_s": reacq, "reacquire_failures": 0,
            "wrong_target_locks": 0, "reanchors": reanchors}


def test_handover_summary_pools_events_and_counts_unsettled_takes_above_any_bar():
    rows = [_ho_row(1, "cam1", [0, 1, 2], 0, 1000, [0.2, 0.4], 2), _ho_row(2, "cam1", [10], 1, 1000, [1.5]),
            _ho_row(1, "cam2", [], 0, 500, [])]
    takes = [{"camera": "cam1", "settle_s": x} for x in (0.5, 1.0, 1.5, None)] + [{"camera": "cam2", "settle_s": 0.8}]
    by = {r["camera"]: r for r in handover_long.summary(rows, takes)}
    c1 = by["cam1"]
    assert c1["seeds"] == 2 and c1["loss_events"] == 4 and c1["loss_delay_frames"] == 10
    assert c1["loss_delay_p95_frames"] == pytest.approx(8.8)
    assert c1["false_losses"] == 1 and c1["false_loss_per_1000"] == 0.5
    assert 0 < c1["false_loss_per_1000_ci95"][0] < 0.5 < c1["false_loss_per_1000_upper95"]
    assert c1["reacquire_events"] == 3 and c1["reanchors"] == 2 and c1["loss_early"] == 2
    assert c1["takes"] == 4 and c1["settle_failures"] == 1 and c1["settle_p50_s"] == 1.0
    assert c1["settle_p95_with_failures_s"] is None  # the p95 falls on the take that never settled
    assert by["cam2"]["settle_p95_with_failures_s"] == 0.8
    assert by["all"]["visible_frames"] == 2500 and by["all"]["takes"] == 5


def test_results_name_no_folder_of_the_machine():
    opts = {"config": str(common.REPO / "deploy" / "studio.yaml"), "recordings": "/tmp/x/recs",
            "scenarios": ["greenwall_walk", str(common.REPO / "data" / "scenarios" / "gen_mixed_1.yaml")],
            "frames": 12, "nested": {"out": common.REPO / "bench" / "results"}}
    got = common.portable(opts)
    assert got == {"config": "deploy/studio.yaml", "recordings": "a path outside the repository",
                   "scenarios": ["greenwall_walk", "data/scenarios/gen_mixed_1.yaml"], "frames": 12,
                   "nested": {"out": "bench/results"}}
    assert common.portable({"endpoints": ["/console", "/scenes/next"]}) == {"endpoints": ["/console", "/scenes/next"]}
