"""Scoring of `studio bench overhead` (its overhead metrics, bench/overhead.py), on scripted estimates."""
from bench import overhead as bo


def _row(px, py, vis=1.0, distractors=()):
    return {"presenter": {"x": px, "y": py, "z": 0.0},
            "cameras": {c: {"visible_fraction": vis} for c in bo.OVERHEAD},
            "distractors": [{"x": x, "y": y} for x, y in distractors]}


def test_rms_failure_rate_and_invisible_frames():
    frames = [(0.03, 0.0, 0.0, "tracking", _row(0, 0)), (0.0, 0.04, 0.02, "tracking", _row(0, 0)),
              (1.0, 0.0, 0.0, "lost", _row(0, 0)), (5.0, 5.0, 0.0, "lost", _row(0, 0, vis=0.1))]
    m = bo.score(frames, {})
    assert m["evaluated_frames"] == 3  # the invisible frame is not scored
    assert m["xy_rms_cm"] == round(((0.03 ** 2 + 0.04 ** 2 + 1.0) / 3) ** 0.5 * 100, 2)
    assert m["failure_rate"] == round(1 / 3, 4) and m["lost_frames"] == 1
    assert m["z_rms_cm"] == round(((0.02 ** 2) / 3) ** 0.5 * 100, 2)


def test_follows_distractor_only_when_on_a_differently_dressed_distractor():
    on_d0 = [(2.0, 0.1, 0.0, "tracking", _row(0, 0, distractors=[(2.0, 0.0), (-2.0, 0.0)]))]
    on_d1 = [(-2.0, 0.1, 0.0, "tracking", _row(0, 0, distractors=[(2.0, 0.0), (-2.0, 0.0)]))]
    kinds = {0: True, 1: False}  # distractor 1 is dressed like the presenter
    assert bo.score(on_d0, kinds)["follows_distractor"] and not bo.score(on_d0, kinds)["follows_lookalike"]
    assert bo.score(on_d1, kinds)["follows_lookalike"] and not bo.score(on_d1, kinds)["follows_distractor"]
    # crossing: estimate on the presenter while the distractor is close → not following
    near = [(0.05, 0.0, 0.0, "tracking", _row(0, 0, distractors=[(0.1, 0.0)]))]
    assert not bo.score(near, kinds)["follows_distractor"]


def test_distractor_clothes_from_the_scenario_file():
    kinds = bo.distractor_kinds("distractor_crossing")
    assert kinds == {0: True, 1: True, 2: False}  # the third wears the presenter's shirt and trousers
