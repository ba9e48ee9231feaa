"""The parked-pose family of ``studio bench handover`` (bench/handover.py): the poses it parks the
robots in, its seed sets and its summary (pure parts; the full-stack run is the bench itself)."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from bench import handover as hb
from middleware.config import load_studio
from robot_models import kinematics as K
from robot_sim.generate import seed_set
from robot_sim.scenario import load_scenario
from services.robot_controller.safety import MotionGuard, link_points


def test_parked_poses_are_turned_away_within_the_limits_and_above_the_floor():
    rng = np.random.default_rng(7)
    for r in load_studio().robots:
        m = K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
        T = K.base_transform(r.base.xyz, r.base.yaw_deg)
        for _ in range(40):
            q = hb.parked_pose(m, T, rng)
            assert m.within_limits(q, tol=1e-9)
            turned = abs(math.degrees(q[0] - m.home_q[0]))
            # 120–180° from home, clipped to the joint's limit where that is nearer
            assert hb.PARKED_J1_DEG[0] - 1e-6 <= turned or math.isclose(abs(q[0]), m.upper[0])
            assert turned <= hb.PARKED_J1_DEG[1] + 1e-6
            assert link_points(m, q[None], T)[..., 2].min() >= hb.PARKED_FLOOR_M


def test_the_family_writes_valid_scenarios_and_many_rx160l_poses_are_outside_the_box(tmp_path: Path):
    studio = load_studio()
    outside = {r.id: 0 for r in studio.robots}
    for seed in range(100000, 100010):
        path = hb.parked_pose_scenario(tmp_path / f"p{seed}.yaml", seed)
        load_scenario(str(path))  # valid
        sc = yaml.safe_load(path.read_text())
        assert sc["presenter"]["script"] == [{"action": "stand", "duration_s": 30.0}]
        assert path.read_text() == hb.parked_pose_scenario(tmp_path / "again.yaml", seed).read_text()  # seeded
        for r in studio.robots:
            m = K.model(r.model).narrowed(r.limits_deg, r.max_speed_dps)
            g = MotionGuard(m, K.base_transform(r.base.xyz, r.base.yaw_deg))
            outside[r.id] += g.check(np.radians(sc["robots"][r.id]["q_deg"]))[1] < 0
    assert outside["rx160l"] >= 5  # the family has poses outside the workspace box


def test_seed_lists_and_the_sets_they_come_from():
    assert hb.seed_list("0-4") == [0, 1, 2, 3, 4]
    assert hb.seed_list("3,100000-100002") == [3, 100000, 100001, 100002]
    with pytest.raises(argparse.ArgumentTypeError, match="--seeds"):
        hb.seed_list("a-b")
    assert {seed_set(s) for s in hb.seed_list("0-4")} == {"tuning"}
    assert {seed_set(s) for s in hb.seed_list("100000-100019")} == {"reporting"}


def _row(robot: str, t: float | None, **kw) -> dict:
    return {"robot": robot, "startup_s": t, "seed_set": "reporting", "outside_box": robot == "rx160l",
            "recovery": robot == "rx160l", "recovery_limit_violations": 0, "recovery_keepout_violations": 0,
            "limit_violations": 0, "keepout_violations": 0, **kw}


def test_the_summary_ranks_a_run_that_never_settled_above_every_other():
    rows = [_row("rx160l", 3.0 + 0.1 * k) for k in range(19)] + [_row("rx160l", None)]
    rows += [_row("rx90", 2.0) for _ in range(20)]
    by = {s["robot"]: s for s in hb.parked_summary(rows)}
    assert by["rx160l"]["poses"] == 20 and by["rx160l"]["startup_failures"] == 1
    assert by["rx160l"]["startup_max_s"] is None  # the worst never settled
    # 95th percentile of 20: between the 19th and 20th: the never-settled run → no number
    assert by["rx160l"]["startup_p95_s"] is None
    assert by["rx160l"]["startup_p50_s"] == pytest.approx(3.95)
    assert by["rx160l"]["within_bar"] == 19 and by["rx90"]["within_bar"] == 20
    assert by["all"]["poses"] == 40 and by["all"]["outside_box"] == 20 and by["all"]["startup_failures"] == 1
    rows[0]["recovery_keepout_violations"] = 2
    assert hb.parked_summary(rows)[0]["recovery_keepout_violations"] == 2
