"""Generated scenarios: ``studio scenario generate --seed N [--kind KIND]``.

A seed gives one valid scenario (``robot_sim.scenario.Scenario``, validated before it is
returned) drawn from the distributions below, so benches can run many scenarios that nobody
wrote — and nobody tuned on. Two disjoint seed sets:

- **tuning set** ``TUNING_SEEDS`` (0–999): settings may be chosen by looking at runs on these;
- **reporting set** ``REPORTING_SEEDS`` (100000–100999): figures in the README come from these
  only, and no setting is ever changed because of them.

:func:`seed_set` tells which set a seed belongs to; a bench reporting on a seed of the tuning set
says so.

What a scenario draws (``kind`` narrows it):

- the presenter: height 1.55–1.95 m, build 0.85–1.2, shirt and trousers colours — one in five
  shirts close to the chroma wall's green or the set's grey — skin and hair tones; the studio
  config still says 1.78 m and its own colours, as a studio's config is not the person on air;
- her script: stands, walks at 0.3–1.5 m/s through 2–5 waypoints in the area the cameras frame,
  turns, gestures, sits and stands up;
- props and occluders: 0–3 flats, columns or plants between her paths and the robots, each
  footprint ``PROP_CLEARANCE_M`` clear of every path she or a distractor walks (nobody walks
  through a column; a prop that finds no clear place in ``PROP_TRIES`` draws is left out);
- distractors: 0–2 people crossing, one of them possibly in her clothes;
- light cues: 0–3 changes of intensity, colour or key-light direction.

Kinds: ``mixed`` (all of the above), ``walk`` (presenter only), ``approach`` (fast walks to
camera and back, 1.0–1.5 m/s, straight or diagonal), ``lookalike`` (a person in her clothes and
her height crossing 0.3–0.6 m in front of her at 0.6–1.4 m/s), ``occlusion`` (occluders on her
path), ``lights`` (light cues while she moves).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from middleware.config import validate

from .scenario import Scenario
from .world import CHROMA_GREEN

KINDS = ("mixed", "walk", "approach", "lookalike", "occlusion", "lights")
TUNING_SEEDS = range(0, 1000)
REPORTING_SEEDS = range(100000, 101000)
DURATION_S = 60.0
# where the presenter may go: the part of the floor the two TV cameras frame from their bases
AREA_X = (-1.6, 1.6)
AREA_Y = (-0.6, 1.8)
SET_GREY = (0.22, 0.22, 0.24)
# a prop's footprint stays this far from every path a person walks: half a presenter's shoulders
# with her arms (0.25 m) and a margin
PROP_CLEARANCE_M = 0.45
PROP_TRIES = 50
# footprint radius of a prop kind about its centre (world.py: a column's radius, a plant's widest
# foliage at scale 1); a flat is its face, a segment, thickened by half its depth
PROP_RADIUS_M = {"column": 0.25, "plant": 0.35, "flat": 0.03}


def seed_set(seed: int) -> str:
    """``tuning``, ``reporting`` or ``other``."""
    if seed in TUNING_SEEDS:
        return "tuning"
    if seed in REPORTING_SEEDS:
        return "reporting"
    return "other"


def _rgb(rng: np.random.Generator, near: tuple[float, float, float] | None = None) -> list[float]:
    if near is not None:
        return [round(float(np.clip(c + rng.normal(0, 0.06), 0, 1)), 3) for c in near]
    return [round(float(c), 3) for c in rng.uniform(0.05, 0.9, 3)]


def _appearance(rng: np.random.Generator) -> dict[str, Any]:
    roll = rng.uniform()
    shirt = _rgb(rng, CHROMA_GREEN) if roll < 0.1 else (_rgb(rng, SET_GREY) if roll < 0.2 else _rgb(rng))
    skin = rng.uniform(0.25, 0.95)
    return {"height_m": round(float(rng.uniform(1.55, 1.95)), 3), "build": round(float(rng.uniform(0.85, 1.2)), 3),
            "shirt_rgb": shirt, "trousers_rgb": _rgb(rng),
            "skin_rgb": [round(skin, 3), round(skin * 0.8, 3), round(skin * 0.65, 3)],
            "hair_rgb": _rgb(rng, (0.12, 0.09, 0.06)) if rng.uniform() < 0.7 else _rgb(rng),
            "face": "astronaut"}


def _point(rng: np.random.Generator) -> list[float]:
    return [round(float(rng.uniform(*AREA_X)), 2), round(float(rng.uniform(*AREA_Y)), 2)]


def _presenter_script(rng: np.random.Generator, start: list[float], fast: bool = False) -> list[dict]:
    script: list[dict] = [{"action": "stand", "duration_s": round(float(rng.uniform(2.0, 3.5)), 2)}]
    t = script[0]["duration_s"]
    pos = start
    while t < DURATION_S - 4.0:
        roll = rng.uniform()
        if roll < 0.45:
            n = int(rng.integers(1, 4))
            pts = [_point(rng) for _ in range(n)]
            speed = round(float(rng.uniform(1.0, 1.5) if fast else rng.uniform(0.3, 1.5)), 2)
            step = {"action": "walk", "path": pts, "speed_mps": speed}
            if rng.uniform() < 0.7:
                step["facing_deg"] = -90.0
            script.append(step)
            dist = sum(math.dist(a, b) for a, b in zip([pos] + pts[:-1], pts))
            t += dist / speed
            pos = pts[-1]
        elif roll < 0.6:
            d = round(float(rng.uniform(0.8, 2.0)), 2)
            script.append({"action": "turn", "by_deg": round(float(rng.uniform(-120, 120)), 1), "duration_s": d})
            script.append({"action": "turn", "yaw_deg": -90.0, "duration_s": d})
            t += 2 * d
        elif roll < 0.72:
            d = round(float(rng.uniform(1.5, 3.0)), 2)
            script.append({"action": "gesture", "arm": str(rng.choice(["left", "right", "both"])), "duration_s": d})
            t += d
        elif roll < 0.8:
            d = round(float(rng.uniform(3.0, 6.0)), 2)
            script += [{"action": "sit", "duration_s": 1.5}, {"action": "stand", "duration_s": d},
                       {"action": "stand_up", "duration_s": 1.5}]
            t += d + 3.0
        else:
            d = round(float(rng.uniform(1.0, 4.0)), 2)
            script.append({"action": "stand", "duration_s": d})
            t += d
    script.append({"action": "stand", "duration_s": 60.0})
    return script


def _approach_script(rng: np.random.Generator, start: list[float]) -> list[dict]:
    """Walks to camera and back at 1.0–1.5 m/s: from the back of the area to its front edge."""
    script: list[dict] = [{"action": "stand", "duration_s": 2.5}]
    t = 2.5
    back = start
    while t < DURATION_S - 6.0:
        diagonal = rng.uniform() < 0.5
        front = [round(float(np.clip(back[0] + (rng.uniform(-1.6, 1.6) if diagonal else 0.0), *AREA_X)), 2),
                 AREA_Y[0] + 0.1]
        speed_in, speed_out = (round(float(rng.uniform(1.0, 1.5)), 2) for _ in range(2))
        script += [{"action": "walk", "to": front, "speed_mps": speed_in, "facing_deg": -90.0},
                   {"action": "stand", "duration_s": round(float(rng.uniform(0.5, 2.0)), 2)},
                   {"action": "walk", "to": back, "speed_mps": speed_out, "facing_deg": -90.0},
                   {"action": "stand", "duration_s": round(float(rng.uniform(0.5, 2.0)), 2)}]
        d = math.dist(front, back)
        t += d / speed_in + d / speed_out + 2.5
    script.append({"action": "stand", "duration_s": 60.0})
    return script


def _crossing(rng: np.random.Generator, appearance: dict, mark: list[float], gap_m: float, t0: float) -> dict:
    """A person crossing ``gap_m`` in front of ``mark`` (on the cameras' side, -y) at ``t0``: a straight
    walk whose closest point to the mark is ``gap_m`` away, at up to 25° from square to the cameras."""
    side = 1 if rng.uniform() < 0.5 else -1
    angle = math.radians(rng.uniform(-25, 25))
    u = np.array([math.cos(angle), math.sin(angle)]) * side  # walking direction
    n = np.array([math.sin(angle), -math.cos(angle)])  # towards the cameras
    q = np.asarray(mark, float) + gap_m * n
    half = 3.5
    a = np.clip(q - half * u, (-4.3, -3.8), (4.3, 3.3)).round(2).tolist()
    b = np.clip(q + half * u, (-4.3, -3.8), (4.3, 3.3)).round(2).tolist()
    return {"start": a, "start_yaw_deg": 0.0 if side > 0 else 180.0, "appearance": appearance,
            "script": [{"action": "stand", "duration_s": round(t0, 2)},
                       {"action": "walk", "to": b, "speed_mps": round(float(rng.uniform(0.6, 1.4)), 2)},
                       {"action": "stand", "duration_s": 60.0}]}


def _lookalike_presenter(rng: np.random.Generator, start: list[float]) -> list[dict]:
    """She stands on her mark for the crossings, with small moves in between."""
    return [{"action": "stand", "duration_s": 60.0}] if rng.uniform() < 0.5 else [
        {"action": "stand", "duration_s": 12.0},
        {"action": "walk", "to": [round(start[0] + float(rng.uniform(-0.4, 0.4)), 2), start[1]], "speed_mps": 0.4,
         "facing_deg": -90.0},
        {"action": "stand", "duration_s": 60.0}]


def _walk_points(start: list[float], script: list[dict]) -> list[list[float]]:
    """The corners of a person's floor path: the start and every walk's waypoints, in order."""
    pts = [start]
    for step in script:
        if step["action"] == "walk":
            pts += step["path"] if "path" in step else [step["to"]]
    return pts


def _point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def _segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> float:
    """Distance between the floor segments ab and cd (0 where they cross)."""
    def side(p, q, r):
        return float(np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])))
    if side(a, b, c) * side(a, b, d) < 0 and side(c, d, a) * side(c, d, b) < 0:
        return 0.0
    return min(_point_segment(c, a, b), _point_segment(d, a, b), _point_segment(a, c, d), _point_segment(b, c, d))


def _clearance(prop: dict, paths: list[list[list[float]]]) -> float:
    """How far the prop's footprint is from the nearest of ``paths`` (each a list of corners)."""
    centre = np.asarray(prop["xy"], float)
    half = prop["size"][0] / 2 if prop["kind"] == "flat" else 0.0
    yaw = math.radians(prop["yaw_deg"])
    u = np.array([math.cos(yaw), math.sin(yaw)]) * half
    best = math.inf
    for path in paths:
        corners = [np.asarray(q, float) for q in path]
        for a, b in zip(corners, corners[1:] or corners):
            best = min(best, _segment_distance(centre - u, centre + u, a, b))
    return best - PROP_RADIUS_M[prop["kind"]]


def _props(rng: np.random.Generator, n: int, paths: list[list[list[float]]]) -> list[dict]:
    """Up to ``n`` props, each drawn again until it stands ``PROP_CLEARANCE_M`` clear of ``paths``."""
    out = []
    for _ in range(n):
        kind = str(rng.choice(["flat", "column", "plant"]))
        size = ([round(float(rng.uniform(0.4, 1.0)), 2), 0.06, round(float(rng.uniform(1.6, 2.2)), 2)]
                if kind == "flat" else None)
        for _ in range(PROP_TRIES):
            xy = [round(float(rng.uniform(-1.8, 1.8)), 2), round(float(rng.uniform(-1.4, 0.0)), 2)]
            p: dict[str, Any] = {"kind": kind, "xy": xy, "yaw_deg": round(float(rng.uniform(-30, 30)), 1)}
            if size is not None:
                p["size"] = size
            if _clearance(p, paths) >= PROP_CLEARANCE_M:
                out.append(p)
                break
    return out


def _light_cues(rng: np.random.Generator, n: int) -> list[dict]:
    cues = []
    for t in sorted(rng.uniform(5.0, DURATION_S - 5.0, n)):
        cue: dict[str, Any] = {"t_s": round(float(t), 2), "ramp_s": round(float(rng.uniform(0.0, 3.0)), 2)}
        roll = rng.uniform()
        if roll < 0.4:
            cue["intensity"] = round(float(rng.uniform(0.5, 1.4)), 2)
        elif roll < 0.7:
            cue["color"] = [1.0, round(float(rng.uniform(0.75, 1.0)), 2), round(float(rng.uniform(0.55, 1.0)), 2)]
        else:
            cue["direction"] = [round(float(rng.uniform(-1, 1)), 2), -1.0, round(float(rng.uniform(1.0, 2.5)), 2)]
        cues.append(cue)
    return cues


def generate(seed: int, kind: str = "mixed") -> dict[str, Any]:
    """The scenario of ``seed`` and ``kind`` as a plain dict, validated."""
    if kind not in KINDS:
        raise ValueError(f"kind {kind!r}: known kinds are {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    me = _appearance(rng)
    start = _point(rng) if kind != "approach" else [round(float(rng.uniform(-1.2, 1.2)), 2), AREA_Y[1]]
    distractors: list[dict] = []
    props: list[dict] = []
    cues: list[dict] = []
    if kind == "approach":
        script = _approach_script(rng, start)
    elif kind == "lookalike":
        script = _lookalike_presenter(rng, start)
        twin = dict(me, height_m=round(me["height_m"] + float(rng.uniform(-0.05, 0.05)), 3),
                    face="astronaut_mirrored")
        t = float(rng.uniform(4.0, 8.0))
        while t < DURATION_S - 12.0:
            distractors.append(_crossing(rng, twin, start, float(rng.uniform(0.3, 0.6)), t))
            t += float(rng.uniform(14.0, 20.0))
    else:
        script = _presenter_script(rng, start)
    if kind == "mixed":
        for _ in range(int(rng.integers(0, 3))):
            looks = dict(me, face="astronaut_mirrored") if rng.uniform() < 0.3 else _appearance(rng) | {"face": "none"}
            distractors.append(_crossing(rng, looks, _point(rng), float(rng.uniform(-1.0, 1.0)),
                                         float(rng.uniform(3.0, 40.0))))
    if kind in ("mixed", "occlusion"):
        paths = [_walk_points(start, script)] + [_walk_points(o["start"], o["script"]) for o in distractors]
        props = _props(rng, int(rng.integers(1, 4)) if kind == "occlusion" else int(rng.integers(0, 3)), paths)
    if kind in ("mixed", "lights"):
        cues = _light_cues(rng, int(rng.integers(1, 4)) if kind == "lights" else int(rng.integers(0, 3)))
    data = {
        "name": f"gen_{kind}_{seed}",
        "description": f"generated ({kind}, seed {seed}, {seed_set(seed)} set)",
        "duration_s": DURATION_S,
        "set": "cluttered" if rng.uniform() < 0.4 else "greenwall",
        "seed": int(seed % (2**31)),
        "presenter": {"start": start, "start_yaw_deg": -90.0, "appearance": me, "script": script},
        "distractors": distractors,
        "props": props,
        "light_cues": cues,
        "robots": {"rx160l": {"mode": "follow", "hfov_deg": 30.0, "follow_lag_s": 0.5, "follow_target": "neck"},
                   "rx90": {"mode": "follow", "hfov_deg": 34.0, "follow_lag_s": 0.7, "follow_target": "neck"}},
    }
    data = json.loads(json.dumps(data))  # no shared sub-objects: the YAML has no anchors or aliases
    validate(Scenario, data, f"generated scenario (seed {seed}, kind {kind})")
    return data


def write(seed: int, kind: str, out: Path) -> Path:
    data = generate(seed, kind)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(f"# studio scenario generate --seed {seed} --kind {kind} ({seed_set(seed)} set)\n"
                   + yaml.safe_dump(data, sort_keys=False))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="studio scenario", description="generated scenarios (robot_sim/generate.py)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="write one generated scenario")
    g.add_argument("--seed", type=int, required=True, help="tuning set 0–999, reporting set 100000–100999")
    g.add_argument("--kind", choices=KINDS, default="mixed")
    g.add_argument("--out", type=Path, default=None, help="default data/scenarios/gen_KIND_SEED.yaml")
    args = ap.parse_args(argv)
    from middleware.config import resolve_path

    out = args.out or resolve_path(f"data/scenarios/gen_{args.kind}_{args.seed}.yaml")
    path = write(args.seed, args.kind, out)
    print(f"{path} ({seed_set(args.seed)} set)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
