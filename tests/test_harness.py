"""System test of bench/harness.py: a tiny lockstep studio (the sim alone, ~20 frames) as real
processes; the observer (a lockstep consumer itself) records every frame's truth and the robot
states, frame hooks run at exact sim times, and no process is left afterwards."""
from __future__ import annotations

import pytest

from bench.harness import HarnessError, StudioRun

pytestmark = pytest.mark.system

FRAMES = 20


def test_tiny_lockstep_studio_records_and_leaves_nothing():
    hooked: list[tuple[int, float]] = []
    run = StudioRun(services=["sim"], lockstep=True, scenario="greenwall_walk", frames=FRAMES,
                    params={"sim": {"cameras": ["cam1"]}}, robot_states="all")
    run.on_frame(lambda r, seq, t: hooked.append((seq, t)))
    try:
        with run:
            assert run.wait_end(240), run.log_tail()
            seen = set(run._seen)
            assert seen, "the harness saw no process below `studio up`"
        assert run.leftover() == [], f"processes left behind: {run.leftover()}"
        # every frame of the lockstep run was recorded, in order, once
        seqs = [r.msg.seq for r in run.truth_presenter]
        assert seqs == list(range(FRAMES))
        assert [s for s, _ in hooked] == seqs
        assert [r.msg.frame_seq for r in run.truth_camera["cam1"]] == seqs
        assert all(0.0 <= r.msg.visible_fraction <= 1.0 for r in run.truth_camera["cam1"])
        # robot states of both robots at every 4 ms tick of sim time (10 per frame interval)
        for robot in ("rx160l", "rx90"):
            ts = [r.msg.sim_time for r in run.robot_state[robot]]
            assert len(ts) >= 10 * (FRAMES - 1)
            assert all(abs(b - a - 0.004) < 1e-6 for a, b in zip(ts, ts[1:]))
            assert len(run.robot_state[robot][0].msg.q) == 6
        # wall and sim time stamps: arrival times never go backwards for one key
        walls = [r.wall for r in run.truth_presenter]
        assert walls == sorted(walls)
        assert run.hook_errors == []
    finally:
        run.close()
        run.cleanup()


def test_unknown_service_is_refused_before_anything_starts():
    with pytest.raises(HarnessError, match="no_such_service"):
        StudioRun(services=["sim", "no_such_service"])
