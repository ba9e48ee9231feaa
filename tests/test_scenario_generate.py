"""Generated scenarios (robot_sim/generate.py): valid, repeatable, in their ranges, two disjoint seed sets."""
from __future__ import annotations

import math

import numpy as np
import pytest

from robot_sim import generate as G
from robot_sim.scenario import load_scenario

SEEDS = [0, 1, 7, 999, 100000, 100001, 100999]


@pytest.mark.parametrize("kind", G.KINDS)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_kind_and_seed_gives_a_valid_scenario(kind, seed):
    d = G.generate(seed, kind)
    assert d["duration_s"] >= 60.0
    assert 1.55 <= d["presenter"]["appearance"]["height_m"] <= 1.95
    for step in d["presenter"]["script"]:
        if step["action"] == "walk":
            assert 0.3 <= step["speed_mps"] <= 1.5


def test_a_seed_repeats_and_seeds_differ():
    assert G.generate(5, "mixed") == G.generate(5, "mixed")
    assert G.generate(5, "mixed") != G.generate(6, "mixed")
    assert G.generate(5, "walk") != G.generate(5, "approach")


def test_the_seed_sets_are_disjoint_and_named():
    assert not set(G.TUNING_SEEDS) & set(G.REPORTING_SEEDS)
    assert G.seed_set(3) == "tuning" and G.seed_set(100003) == "reporting" and G.seed_set(5000) == "other"


def test_approaches_walk_to_the_front_at_1_to_1_5_mps():
    for seed in range(100000, 100010):
        walks = [s for s in G.generate(seed, "approach")["presenter"]["script"] if s["action"] == "walk"]
        assert len(walks) >= 4
        assert all(1.0 <= w["speed_mps"] <= 1.5 for w in walks)
        assert min(w["to"][1] for w in walks) == pytest.approx(G.AREA_Y[0] + 0.1)


def _closest(start, end, p):
    a, b, p = np.array(start), np.array(end), np.array(p)
    t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
    return float(np.linalg.norm(a + t * (b - a) - p))


def test_lookalikes_wear_her_clothes_and_cross_close_in_front():
    crossings = 0
    for seed in range(100000, 100010):
        d = G.generate(seed, "lookalike")
        me = d["presenter"]["appearance"]
        mark = d["presenter"]["start"]
        assert d["distractors"]
        for other in d["distractors"]:
            a = other["appearance"]
            assert a["shirt_rgb"] == me["shirt_rgb"] and a["trousers_rgb"] == me["trousers_rgb"]
            assert abs(a["height_m"] - me["height_m"]) <= 0.05 + 1e-9
            walk = next(s for s in other["script"] if s["action"] == "walk")
            gap = _closest(other["start"], walk["to"], mark)
            assert 0.3 - 0.02 <= gap <= 0.6 + 0.02  # positions are rounded to 1 cm
            assert walk["to"][1] < mark[1] + 1.5  # passes the cameras' side of her mark somewhere
            crossings += 1
    assert crossings >= 20


def _floor_points(start, script, step=0.02):
    """Points every 2 cm along a person's floor path (independent of the generator's geometry)."""
    corners = [start] + [q for s in script if s["action"] == "walk" for q in (s.get("path") or [s["to"]])]
    out = [np.array(start, float)]
    for a, b in zip(corners, corners[1:]):
        a, b = np.array(a, float), np.array(b, float)
        n = max(1, int(np.linalg.norm(b - a) / step))
        out += [a + (b - a) * k / n for k in range(1, n + 1)]
    return np.array(out)


def _footprint_points(prop):
    """The prop's footprint edge as points: a circle for a column (r 0.25) or a plant (r 0.35), the
    face of a flat (its width along its yaw, 6 cm deep)."""
    c = np.array(prop["xy"], float)
    if prop["kind"] == "flat":
        yaw = math.radians(prop["yaw_deg"])
        u, v = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
        w = prop["size"][0]
        return np.array([c + u * s + v * t for s in np.linspace(-w / 2, w / 2, 41) for t in (-0.03, 0.03)])
    r = {"column": 0.25, "plant": 0.35}[prop["kind"]]
    a = np.linspace(0, 2 * math.pi, 64, endpoint=False)
    return c + r * np.stack([np.cos(a), np.sin(a)], axis=1)


@pytest.mark.parametrize("kind", ["mixed", "occlusion"])
def test_nobody_walks_through_a_prop(kind):
    """Every prop stands ≥ 0.45 m (half her shoulders and arms, and a margin) from every path that
    she or a distractor walks, and the props are still drawn (a clear place is found)."""
    props = 0
    for seed in list(range(0, 40)) + list(range(100000, 100040)):
        d = G.generate(seed, kind)
        people = [_floor_points(d["presenter"]["start"], d["presenter"]["script"])]
        people += [_floor_points(o["start"], o["script"]) for o in d["distractors"]]
        for prop in d["props"]:
            edge = _footprint_points(prop)
            for path in people:
                gap = np.min(np.linalg.norm(path[:, None, :] - edge[None, :, :], axis=2))
                assert gap >= 0.45 - 0.02, (seed, prop, gap)  # the path is sampled every 2 cm
            props += 1
    assert props >= (40 if kind == "mixed" else 120)  # mixed draws 0–2 props, occlusion 1–3


def test_the_written_file_loads_as_a_scenario(tmp_path):
    path = G.write(100002, "mixed", tmp_path / "gen.yaml")
    text = path.read_text()
    assert "&id" not in text and "*id" not in text  # plain YAML, no anchors
    sc = load_scenario(str(path))
    assert sc.name == "gen_mixed_100002" and math.isclose(sc.duration_s, 60.0)


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="known kinds"):
        G.generate(1, "ballet")


def test_cli_writes_and_names_the_set(tmp_path, capsys):
    assert G.main(["generate", "--seed", "100004", "--kind", "walk", "--out", str(tmp_path / "s.yaml")]) == 0
    assert "reporting set" in capsys.readouterr().out
    assert (tmp_path / "s.yaml").is_file()


@pytest.mark.slow
def test_a_generated_lookalike_scenario_plays_in_the_studio(studio_cfg, tmp_path):
    """The sim loads it and renders it; the look-alike's walk passes her mark at its gap."""
    from robot_sim.studio import Studio

    sc = load_scenario(str(G.write(100003, "lookalike", tmp_path / "la.yaml")))
    st = Studio("tiny")
    try:
        st.load(sc, studio_cfg)
        per, script = st.distractors[0]
        walk_from = sc.distractors[0].script[0].duration_s
        mark = np.array(sc.presenter.start)
        ts = np.arange(walk_from, walk_from + 9.0, 0.1)
        gaps = [np.linalg.norm(np.array([script.pose(t, per.dims).x, script.pose(t, per.dims).y]) - mark)
                for t in ts]
        assert 0.28 <= min(gaps) <= 0.62  # within the generated 0.3–0.6 m, what the sim plays
        st.step(walk_from + 1.0)
        f = st.frame("cam1")
        assert (f.width, f.height) == (640, 480)
    finally:
        st.close()
