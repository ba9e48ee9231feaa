"""System test of bench/harness.py: a tiny lockstep studio (the sim alone, ~20 frames) as real
processes; the observer (a lockstep consumer itself) records every frame's truth and the robot
states, frame hooks run at exact sim times, and no process is left afterwards."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from bench.handover import merge_params, parse_params
from bench.harness import HarnessError, StudioRun

pytestmark = pytest.mark.system

FRAMES = 20


def test_tiny_lockstep_studio_records_and_leaves_nothing(tmp_path):
    hooked: list[tuple[int, float]] = []
    run = StudioRun(services=["sim"], lockstep=True, scenario="greenwall_walk", frames=FRAMES,
                    params={"sim": {"cameras": ["cam1"]}}, robot_states="all",
                    record_frames=["cam1"], frames_dir=tmp_path / "frames")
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
        # the frames written for an offline replay: one PNG per frame and its header
        folder = tmp_path / "frames" / "cam1"
        heads = [json.loads(line) for line in (folder / "frames.jsonl").read_text().splitlines()]
        assert [h["seq"] for h in heads] == seqs
        img = cv2.imread(str(folder / f"{seqs[-1]:06d}.png"))
        assert img is not None and img.shape == (480, 640, 3) and img.std() > 5
        assert heads[-1]["fx"] > 0 and heads[-1]["sim_time"] == pytest.approx(seqs[-1] / 25.0)
    finally:
        run.close()
        run.cleanup()


def test_unknown_service_is_refused_before_anything_starts():
    with pytest.raises(HarnessError, match="no_such_service"):
        StudioRun(services=["sim", "no_such_service"])


def test_bench_param_overrides_parse_and_name_the_bad_one():
    got = parse_params(["tracker_cam1.ego_motion=true", "handover.retry_s=0.5", "tracker_cam1.camera=cam1"])
    assert got == {"tracker_cam1": {"ego_motion": True, "camera": "cam1"}, "handover": {"retry_s": 0.5}}
    assert merge_params({"rundown": {"take_first": True}, "handover": {"retry_s": 0.2}}, got)["handover"] == \
        {"retry_s": 0.5}
    for bad in ("tracker_cam1=true", "ego_motion", ".x=1"):
        with pytest.raises(ValueError, match="SERVICE.KEY=VALUE"):
            parse_params([bad])


def test_the_handover_gets_the_simulated_scenarios_set_survey():
    """The derived config's handover surveys the scenario's set (its flat, not the demo set's);
    a caller's own set_pieces win."""
    import yaml

    from bench.harness import DEFAULT_STUDIO

    base = yaml.safe_load(Path(DEFAULT_STUDIO).read_text())
    run = StudioRun(services=["sim", "handover"], scenario="partial_occlusion")
    try:
        _, cfg = run._derive(base, ["sim", "handover"])
        pieces = next(s for s in cfg["services"] if s["kind"] == "handover")["params"]["set_pieces"]
        assert any(p["name"].startswith("flat@(-0.55, -0.90)") for p in pieces), pieces
        assert not any(p.get("centre") == [1.1, -0.7, 0.0] for p in pieces)  # the demo set's flat is not there
    finally:
        run.cleanup()
    run = StudioRun(services=["sim", "handover"], scenario="greenwall_walk", params={"handover": {"set_pieces": []}})
    try:
        _, cfg = run._derive(base, ["sim", "handover"])
        assert next(s for s in cfg["services"] if s["kind"] == "handover")["params"]["set_pieces"] == []
    finally:
        run.cleanup()
