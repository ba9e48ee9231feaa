"""The overhead tracker with other people on the floor (services/overhead_tracker/people.py):
a twin in her clothes crossing close in front of her, on synthetic renders of the rig."""
import numpy as np
import pytest

from services.overhead_tracker.people import People, PeopleParams, grid_states, peaks
from services.overhead_tracker.synthetic import Person, SyntheticStudio
from tests.test_overhead_tracker import _tracker, cams  # noqa: F401 — the rig's cameras (fixture)


def _crossing(cams, gap_m: float, speed_mps: float, seed: int, people: PeopleParams | None = None,
              her_speed: float = 0.0):
    """She stands (or drifts) at x≈0; the twin (same clothes, 3 cm taller) walks along x, gap_m in
    front of her (towards the cameras' side, −y). Per frame: status, error from her, twin's distance."""
    studio = SyntheticStudio(cams, seed=seed)
    her0 = np.array([0.0, 0.6])
    start = -2.2 if seed % 2 == 0 else 2.2
    step = speed_mps * 0.04 * (1 if start < 0 else -1)
    twin = lambda k: np.array([start + step * k, her0[1] - gap_m])  # noqa: E731
    her = lambda k: her0 + np.array([her_speed * 0.04 * k, 0.0])  # noqa: E731
    kw = {} if people is None else {"people": people}
    tr = _tracker(cams, seed=seed, **kw)
    tr.learn_reference(studio.render([Person(*her(0)), Person(*twin(0), height=1.81)]), (*her(0), 0.0))
    out = []
    for k in range(1, int(4.4 / speed_mps / 0.04) + 10):  # until he is 2.2 m past her
        imgs = studio.render([Person(*her(k)), Person(*twin(k), height=1.81)])
        r = tr.step(imgs, k * 0.04)
        out.append((r.status, float(np.hypot(r.x - her(k)[0], r.y - her(k)[1])),
                    float(np.hypot(*(twin(k) - her(k)))), r))
    return out


# the last two: a slow passer-by stays merged with her for seconds (her own motion carries her
# identity through: the continuity rule)
@pytest.mark.parametrize("gap_m, speed_mps, seed", [(0.3, 0.6, 0), (0.45, 1.0, 1), (0.6, 1.4, 2), (0.35, 1.2, 3),
                                                    (0.35, 0.4, 8), (0.3, 0.3, 10)])
def test_never_tracking_on_the_twin_and_tracking_her_again_after(cams, gap_m, speed_mps, seed):
    out = _crossing(cams, gap_m, speed_mps, seed)
    for status, err, _, _ in out:
        assert status != "tracking" or err < 0.3, (status, err)
    # the twin came within the ambiguity radius: that was said
    assert any(s == "ambiguous" for s, _, d, _ in out if d < 0.7)
    # once he is well past, she is tracked again, on her
    tail = [(s, e) for i, (s, e, d, _) in enumerate(out) if d > 1.4 and i > len(out) // 2]
    assert tail and tail[-1][0] == "tracking" and tail[-1][1] < 0.15


def test_the_others_are_reported_and_confidence_falls_as_the_twin_comes_close(cams):
    out = _crossing(cams, 0.4, 0.8, 5)
    far = [r.confidence for s, e, d, r in out if d > 1.3 and s == "tracking"]
    close = [r.confidence for s, e, d, r in out if d < 0.5]
    assert far and close and min(far) > 0.9 and max(close) <= 0.5
    # the twin's track is among the others while he is near, within a few decimetres of him
    assert any(r.others for s, e, d, r in out if d < 0.9)


def test_without_the_people_model_the_filter_can_go_with_him(cams):
    """The same crossing with the people model off: the old single-target filter reports tracking
    far from her on some frame of at least one of these crossings (what the people model fixes)."""
    off = PeopleParams(enabled=False)
    worst = max(e for gap, v, seed in [(0.3, 0.6, 0), (0.35, 1.2, 3)]
                for s, e, _, _ in _crossing(cams, gap, v, seed, people=off) if s == "tracking")
    assert worst > 0.3


def test_a_lone_presenter_is_never_ambiguous(cams):
    studio = SyntheticStudio(cams, seed=7)
    tr = _tracker(cams, seed=7)
    tr.learn_reference(studio.render([Person(0.3, 0.2)]), (0.3, 0.2, 0.0))
    for k in range(1, 60):
        x = 0.3 + 0.01 * k
        r = tr.step(studio.render([Person(x, 0.2, yaw=0.02 * k)]), k * 0.04)
        assert r.status in ("tracking", "initializing") and r.confidence == 1.0 and r.others == ()
    assert r.status == "tracking"


def test_peaks_and_tracks_on_scripted_maps():
    p = PeopleParams(confirm_frames=2, clear_frames=2)
    states = grid_states((0.0, 0.0), p)
    assert np.all(np.hypot(states[:, 0], states[:, 1]) <= p.radius_m + 1e-9)
    # two bumps: her at the origin, someone 1.5 m to the right scoring 0.6 of her
    lik = np.exp(-np.hypot(states[:, 0], states[:, 1]) ** 2 / 0.02)
    lik += 0.6 * np.exp(-np.hypot(states[:, 0] - 1.5, states[:, 1]) ** 2 / 0.02)
    pk = peaks(states, lik, 1.0, p)
    assert len(pk) == 2 and np.allclose(pk[1][0], (1.5, 0.0)) and pk[1][1] == pytest.approx(0.6, abs=0.01)
    ppl = People(p)
    v = ppl.update(0.0, np.zeros(2), pk)
    assert not v.ambiguous and v.others == []  # tentative: one sighting is no person yet
    v = ppl.update(0.04, np.zeros(2), pk)
    assert not v.ambiguous and v.others and v.nearest_m == pytest.approx(1.5, abs=0.01)
    # he walks left at 1 m/s and merges with her: his track coasts on, and her particles
    # where he is predicted are excluded
    for k in range(2, 12):
        x = 1.5 - 0.04 * (k - 1) * 2.5
        v = ppl.update(0.04 * k, np.zeros(2), [(np.zeros(2), 1.0), (np.array([x, 0.0]), 0.8)])
    assert ppl.update(0.04 * 12, np.zeros(2), [(np.zeros(2), 1.0), (np.array([0.5, 0.0]), 0.8)]).ambiguous
    for k in range(13, 30):  # merged: only her peak
        v = ppl.update(0.04 * k, np.zeros(2), [(np.zeros(2), 1.0)])
    tr = ppl.confirmed()[0]
    assert tr.vel[0] < -1.0  # it learnt his walk
    assert tr.pos[0] < 0.0  # and carried on past her
    f = ppl.exclusion(np.array([[tr.pos[0], 0.0, 0.0], [0.6, 0.0, 0.0]]), 0.04 * 29)
    assert f[0] == p.exclusion_weight and f[1] == 1.0
    assert v.ambiguous


@pytest.mark.parametrize("bad", [{"peak_rel": 0.0}, {"radius_m": 0.0}, {"exclusion_weight": 2.0}, {"alpha": 0.0}])
def test_bad_people_params_are_refused(bad):
    with pytest.raises(ValueError, match="people\\."):
        PeopleParams(**bad)


def test_a_lobe_of_her_own_box_is_not_a_second_person():
    """One elongated bump (her box seen obliquely) has a second maximum 0.35 m along it with no dip
    in between: not a person. Two bumps with a valley between them: two people."""
    p = PeopleParams()
    states = grid_states((0.0, 0.0), p)
    x, y = states[:, 0], states[:, 1]
    ridge = np.exp(-(x ** 2 / 0.01 + y ** 2 / 0.2)) * (1.0 + 0.15 * np.exp(-((y - 0.35) ** 2) / 0.005))
    assert len(peaks(states, ridge, 1.0, p)) >= 2  # two maxima on the map …
    assert len(peaks(states, ridge, 1.0, p, her=(0.0, 0.0))) == 1  # … but one person
    two = np.exp(-(x ** 2 + y ** 2) / 0.01) + 0.8 * np.exp(-(x ** 2 + (y - 0.5) ** 2) / 0.01)
    assert len(peaks(states, two, 1.0, p, her=(0.0, 0.0))) == 2
