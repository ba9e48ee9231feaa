"""The overhead pipeline (paper Sec. III-D, loss test III-E) on synthetic renders of the rig."""
import numpy as np
import pytest

from middleware.config import load_studio
from services.overhead_tracker.camera_model import cameras_from_rig
from services.overhead_tracker.synthetic import Person, SyntheticStudio
from services.overhead_tracker.tracker import OverheadParams, OverheadTracker


@pytest.fixture(scope="module")
def cams():
    return cameras_from_rig(load_studio().overhead)


def _tracker(cams, seed=0, **kw):
    np.random.seed(seed)  # filterpy's resampling offset
    return OverheadTracker(cams, OverheadParams(**kw), np.random.default_rng(seed))


def _walk(k):
    t = k * 0.04
    return 0.3 + 1.2 * np.sin(t * 0.6), 0.1 + 0.8 * np.sin(t * 0.4)


@pytest.mark.parametrize("clutter", [False, True])
def test_follows_a_walking_presenter(cams, clutter):
    studio = SyntheticStudio(cams, clutter=clutter, clutter_boxes=15 if clutter else 0, seed=1)
    x0, y0 = _walk(0)
    tr = _tracker(cams)
    tr.learn_reference(studio.render([Person(x0, y0)]), (x0, y0, 0.0))
    errs, status = [], []
    for k in range(1, 90):
        x, y = _walk(k)
        r = tr.step(studio.render([Person(x, y, yaw=0.01 * k)]), k * 0.04)
        errs.append(np.hypot(r.x - x, r.y - y))
        status.append(r.status)
    rms = float(np.sqrt(np.mean(np.square(errs[10:]))))
    assert rms < (0.06 if not clutter else 0.10), rms
    assert max(errs) < 0.3
    assert status[-1] == "tracking" and "lost" not in status[10:]


def test_global_search_finds_the_presenter_from_a_uniform_start(cams):
    studio = SyntheticStudio(cams, seed=2)
    tr = _tracker(cams, seed=2)
    tr.learn_reference(studio.render([Person(0.0, 0.0)]), (0.0, 0.0, 0.0))
    tr.reinit(None)  # forget the position: particles over the whole floor
    target = (1.5, -1.0)
    for k in range(25):
        r = tr.step(studio.render([Person(*target)]), k * 0.04)
    assert np.hypot(r.x - target[0], r.y - target[1]) < 0.1


def test_never_follows_a_differently_dressed_distractor(cams):
    studio = SyntheticStudio(cams, seed=3)
    tr = _tracker(cams, seed=3)
    pres0 = (-0.2, 0.0)
    tr.learn_reference(studio.render([Person(*pres0)]), (*pres0, 0.0))
    worst_ratio = 0.0
    for k in range(1, 80):
        px, py = -0.2 + 0.005 * k, 0.0
        dx, dy = 2.0 - 0.05 * k, -0.3 + 0.004 * k  # walks across, passing close in front
        dist = Person(dx, dy, shirt=(0.7, 0.15, 0.1), trousers=(0.55, 0.5, 0.4), hair=(0.6, 0.5, 0.2))
        r = tr.step(studio.render([Person(px, py), dist]), k * 0.04)
        e_p = np.hypot(r.x - px, r.y - py)
        e_d = np.hypot(r.x - dx, r.y - dy)
        if np.hypot(px - dx, py - dy) > 0.6:
            worst_ratio = max(worst_ratio, e_p / max(e_d, 1e-6))
            assert e_p < 0.3 and e_p < e_d
    assert worst_ratio < 0.5


def test_loss_when_the_presenter_leaves_and_reacquired_on_return(cams):
    studio = SyntheticStudio(cams, seed=4)
    tr = _tracker(cams, seed=4)
    tr.learn_reference(studio.render([Person(0.5, 0.5)]), (0.5, 0.5, 0.0))
    k = 0
    for k in range(1, 20):
        r = tr.step(studio.render([Person(0.5, 0.5)]), k * 0.04)
    assert r.status == "tracking"
    statuses = []
    for k in range(20, 35):  # presenter gone
        r = tr.step(studio.render([]), k * 0.04)
        statuses.append(r.status)
    first_lost = statuses.index("lost")
    assert first_lost <= 3 and statuses[-1] == "lost"
    back = (-1.0, 0.8)
    found = None
    for j, k in enumerate(range(35, 80)):
        r = tr.step(studio.render([Person(*back)]), k * 0.04)
        if r.status == "tracking" and found is None:
            found = j
    assert found is not None and found <= 25  # ≤ 1 s at 25 fps
    assert np.hypot(r.x - back[0], r.y - back[1]) < 0.1


def test_reference_picture_and_bad_input(cams):
    tr = _tracker(cams)
    img = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(RuntimeError, match="reference"):
        tr.step([img, img], 0.0)
    pic = np.zeros((60, 30, 3), np.uint8)
    pic[:] = (40, 60, 150)
    tr.set_reference_picture(pic)
    assert tr.reference.shape == (2, 100) and np.allclose(tr.reference.sum(axis=1), 1.0)
    with pytest.raises(ValueError, match="calibrated for 640x480"):
        tr.step([img, np.zeros((240, 320, 3), np.uint8)], 0.04)
    with pytest.raises(ValueError, match="2 cameras"):
        tr.step([img], 0.08)
    with pytest.raises(ValueError):
        tr.set_reference_histogram(np.zeros(100))
