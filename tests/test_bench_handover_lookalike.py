"""The look-alike family of ``studio bench handover`` (bench/handover_lookalike.py): its crossings,
spans and overhead figures (pure parts; the full-stack run is the bench itself)."""
from __future__ import annotations

from pathlib import Path

import pytest

from bench import handover as hb
from bench import handover_lookalike as hl
from middleware import schemas
from robot_sim.scenario import load_scenario


def test_every_generated_crossing_is_found_and_the_span_runs_them_through(tmp_path: Path):
    for seed in (0, 100000):
        path = hl.scenario(tmp_path / f"la{seed}.yaml", seed)
        sc = load_scenario(str(path))
        w = hl.crossings(path)
        assert len(w) == len(sc.distractors) >= 2  # one pass per twin walk
        assert all(0.3 - 0.02 <= c["min_gap_m"] <= 0.6 + 0.05 for c in w)  # 0.3–0.6 m in front of her
        n = hb.lookalike_span(str(path), quick=False)
        assert n / sc.fps >= w[-1]["t1"] + hl.CROSS_TAIL_S
        assert len(hl.counted(w, (n - 1) / sc.fps)) == len(w)
        quick = hb.lookalike_span(str(path), quick=True)
        assert len(hl.counted(w, (quick - 1) / sc.fps)) == 1
        # a run cut short counts only the crossings it ran through whole
        assert hl.counted(w, w[0]["t1"] + 0.5) == []


def _t3(seq, x, status="tracking"):
    return schemas.Track3D(frame_seq=seq, sim_time=seq * 0.04, wall_time=0.0, x=x, y=0.0, z=0.0,
                           spread=[0.0] * 3, likelihood=0.5, status=status)


def _truth(seq):
    return schemas.TruthPresenter(seq=seq, sim_time=seq * 0.04, x=0.0, y=0.0, z=0.0, yaw=0.0, neck=[0, 0, 1.5],
                                  head_top=[0, 0, 1.8], height_m=1.8)


def test_overhead_figures_count_tracking_far_from_her_and_ambiguous_time():
    truth = [_truth(k) for k in range(100)]
    win = [{"t0": 1.0, "t1": 2.0}]  # frames 25–50
    tracks = [_t3(k, 0.05) for k in range(100)]
    tracks[30] = _t3(30, 0.6)  # on the twin, saying tracking: counted
    tracks[31] = _t3(31, 0.9, "ambiguous")  # far but ambiguous: not a far tracking frame
    tracks[80] = _t3(80, 0.4)  # outside the crossing: a far frame, not in the crossing's max
    ov = hl.overhead_columns(tracks, truth, win, 0.04)
    assert ov["overhead_err_max_cm"] == pytest.approx(60.0)
    assert ov["overhead_tracking_far_frames"] == 2
    assert ov["ambiguous_s"] == pytest.approx(0.04)
    assert ov["crossings_within_30cm_or_ambiguous"] == 0
    tracks[30] = _t3(30, 0.6, "ambiguous")
    ov = hl.overhead_columns(tracks, truth, win, 0.04)
    assert ov["crossings_within_30cm_or_ambiguous"] == 1 and ov["overhead_err_max_cm"] == pytest.approx(5.0)


def test_the_summary_sums_the_seeds_once_each():
    row = {"crossings": 3, "overhead_err_max_cm": 12.0, "overhead_tracking_far_frames": 1, "ambiguous_s": 2.0,
           "crossings_within_30cm_or_ambiguous": 2, "wrong_target_locks": 1, "crossing_wrong_target_locks": 1,
           "false_losses": 0, "reacquire_s": 0.4, "reacquire_failures": 0, "seed_set": "tuning"}
    rows = [{**row, "seed": 1, "camera": "cam1"}, {**row, "seed": 1, "camera": "cam2"},
            {**row, "seed": 2, "camera": "cam1", "overhead_err_max_cm": 40.0}]
    s = hl.summary(rows)
    assert s["seeds"] == 2 and s["crossings"] == 6 and s["wrong_target_locks"] == 3
    assert s["overhead_err_max_cm"] == 40.0 and s["overhead_tracking_far_frames"] == 2 and s["ambiguous_s"] == 4.0
