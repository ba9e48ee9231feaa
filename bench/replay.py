"""Replay one camera of a dumped closed-loop run through the person tracker, frame by frame (diagnosis).

``studio bench handover --dump DIR --dump-frames`` keeps each run's recording
(``DIR/handover_<scenario>.pkl``: tracks, truth, events, tracker commands, robot states) and every
TV camera image (``DIR/handover_<scenario>_frames/<camera>/``). This replays the images through a
fresh :class:`~services.person_tracker.tracker.PersonTracker` with the live service's settings,
applying the run's re-initialisations (at the frame the tracker reported them) and its stops and
starts, and prints per frame what the handover saw and what the tracker knew: status, whether the
CCD pose was taken, the published likelihood (and the one recorded live — they agree between
re-initialisations), edge score and interior match, errors against the truth, the head's identity
score (identity.py).

    python -m bench.replay DIR/handover_partial_occlusion.pkl DIR/handover_partial_occlusion_frames cam2 \\
        --frames 100 140 [--free-from 110] [--set occlusion_ratio=0.4] [--ego-motion]

``--free-from K``: from frame K on, ignore the run's stops and inits (would the tracker have
recovered by itself?); ``--set KEY=VALUE``: a TrackerSettings field (``filter.KEY`` for the
Kalman filter's), to judge a change offline on the very frames that failed.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pickle
import sys
from pathlib import Path

import cv2
import numpy as np
import yaml


def _settings(items: list[str]):
    from services.person_tracker.kalman import PoseFilterSettings
    from services.person_tracker.tracker import TrackerSettings

    top, filt = {}, {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set {item!r}: expected KEY=VALUE")
        target, name = (filt, key[7:]) if key.startswith("filter.") else (top, key)
        known = {f.name for f in dataclasses.fields(PoseFilterSettings if target is filt else TrackerSettings)}
        if name not in known:
            raise ValueError(f"--set {item!r}: no setting {key!r}")
        v = yaml.safe_load(value)
        target[name] = tuple(v) if isinstance(v, list) else v
    return TrackerSettings(filter=PoseFilterSettings(**{"motion_model": "brownian", **filt}), **top)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("dump", type=Path)
    ap.add_argument("frames_dir", type=Path)
    ap.add_argument("camera")
    ap.add_argument("--frames", type=int, nargs=2, metavar=("FROM", "TO"), help="print only these frames")
    ap.add_argument("--free-from", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--ego-motion", action="store_true", help="feed the robot's camera rotation too")
    ap.add_argument("--scenario", default=None,
                    help="a closed-loop dump's scenario: the presenter's omega from the bench's perturbed studio")
    a = ap.parse_args(argv)
    from middleware.config import load_studio
    from services.person_tracker.ccd import ccd_likelihood
    from services.person_tracker.kalman import CameraView, camera_then, quat_matrix
    from services.person_tracker.omega import OmegaProportions
    from services.person_tracker.tracker import PersonTracker

    try:
        settings = _settings(a.set)
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    cam = a.camera
    d = pickle.loads(a.dump.read_bytes())
    folder = a.frames_dir / cam
    studio = load_studio()
    build = studio.presenter.build
    if a.scenario is not None:  # the closed-loop bench's studio: the services are told a perturbed one
        import tempfile

        from bench.closed_loop import loop_params, studio_setup
        from bench.harness import PERTURB_DEFAULT, StudioRun
        from middleware.config import DEFAULT_STUDIO

        tmp = Path(tempfile.mkdtemp(prefix="replay-"))
        robots, services, _, overrides, sc = studio_setup(DEFAULT_STUDIO, tmp, a.scenario)
        build = StudioRun(services=services, lockstep=True, scenario=sc, frames=1,
                          params=loop_params(sc, tmp / "rundown.yaml", "zero", robots), base_config=DEFAULT_STUDIO,
                          studio_overrides=overrides, perturb=PERTURB_DEFAULT).studio.presenter.build
    trk = PersonTracker(settings, OmegaProportions.from_presenter(build))
    heads = {j["seq"]: j for j in map(json.loads, (folder / "frames.jsonl").read_text().splitlines())}
    truth = {r.msg.frame_seq: r.msg for r in d["truth_camera"][cam]}
    recs = sorted(d["track2d"][cam], key=lambda r: r.msg.frame_seq)
    tracks = {r.msg.frame_seq: r for r in recs}
    inits = {}  # frame -> (pose, search): the first track published after the tracker's reinit event
    cmds = sorted((r for r in d.get("tracker_command", {}).get(cam, []) if r.msg.action == "init"), key=lambda r: r.wall)
    for e in sorted((r for r in d["events"] if r.msg.source == f"tracker_{cam}" and r.msg.kind == "reinit"),
                    key=lambda r: r.wall):
        k = next((r.msg.frame_seq for r in recs if r.wall >= e.wall), None)
        near = [c for c in cmds if abs(c.wall - e.wall) < 1.0]
        cmd = min(near, key=lambda c: abs(c.wall - e.wall)).msg if near else None
        theta = cmd.theta if cmd is not None else None
        if k is not None and "x" in e.msg.data:
            # the handover's init is a projection from the overhead: the first fit searches (service.py),
            # carried from the camera of its projection time (cmd.sim_time) when the run recorded one
            inits[k] = (np.array([e.msg.data["x"], e.msg.data["y"], e.msg.data["h"], theta or 0.0]),
                        "handover" in e.msg.reason, getattr(cmd, "sim_time", None))
    robot = studio.robot_for_camera(cam).id
    states = sorted((r.msg.sim_time, r.msg.camera_pose, r.msg.zoom_hfov_deg) for r in d["robot_state"].get(robot, []))

    def state(t: float):
        if not a.ego_motion or not states:
            return None
        near = min(states, key=lambda s: abs(s[0] - t))
        return near if abs(near[0] - t) <= 0.01 else None

    def rotation(t: float):
        near = state(t)
        return None if near is None else quat_matrix(near[1][3:])

    def view_then(view: CameraView, then: float | None, now: float) -> CameraView:
        """The camera at an init's projection time (service.py ``view_then``)."""
        s0 = None if then is None else state(then)
        if s0 is None:
            return view
        s1 = state(now)
        return camera_then(view, quat_matrix(s0[1][3:]), s0[2], None if s1 is None else s1[2])

    differ = 0
    for k in sorted(heads):
        hd, t = heads[k], heads[k]["sim_time"]
        img = cv2.imread(str(folder / f"{k:06d}.png"))[..., ::-1].copy()
        view = CameraView(hd["fx"], hd["fy"], hd["cx"], hd["cy"], rotation(t))
        rec = tracks.get(k)
        free = a.free_from is not None and k >= a.free_from
        if k in inits and not free:
            trk.init(inits[k][0], t, view=view_then(view, inits[k][2], t), search=inits[k][1])
        if rec is not None and not free:
            if rec.msg.status == "stopped" and trk.running:
                trk.stop()
            elif rec.msg.status != "stopped" and not trk.running:
                trk.start()
        est = trk.step(img, t, view)
        live = rec.msg.likelihood if rec is not None else math.nan
        differ += int(not free and rec is not None and abs(live - est.likelihood) > 1e-3)
        m = truth.get(k)
        if m is None or (a.frames and not a.frames[0] <= k <= a.frames[1]):
            continue
        edge = match = math.nan
        if trk.filter.initialized and trk.reference is not None:
            edge, match = trk._likelihoods(img, est.pose)
        at_truth = ccd_likelihood(trk.model, img, np.array([m.x, m.y, m.h, m.theta]), trk.reference, trk.turn,
                                  interior=False)[0]  # the tracker's own edge score, at the true pose
        z = est.measurement
        zerr = math.hypot(z[0] - m.x, z[1] - m.y) / m.h if z is not None else math.nan
        print(f"{k:4d} vis {m.visible_fraction:.2f} {est.status:11s} taken {int(est.accepted)} "
              f"P {est.likelihood:.3f} (live {live:.3f}) edge {edge:.3f} A {match:.3f} "
              f"edge@truth {at_truth:.3f} ref {trk._reference_likelihood:.3f} turn {trk.turn:.2f} "
              f"err {math.hypot(est.pose[0] - m.x, est.pose[1] - m.y) / m.h:.2f}h fit {zerr:.2f}h "
              f"h/h_true {est.pose[2] / m.h:.2f} identity {'-' if est.identity is None else f'{est.identity:.3f}'}")
    print(f"frames whose likelihood differs from the live one by > 1e-3 (before --free-from): {differ}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
