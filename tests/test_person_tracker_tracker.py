"""The pure per-frame tracker (Kalman + CCD + likelihood) and face re-detection, on synthetic frames."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage import data as skdata

from services.person_tracker.ccd import CCDModel, ccd_fit
from services.person_tracker.face import FaceBoxMapping, FaceDetector, face_to_pose, pose_to_face_box
from services.person_tracker.kalman import CameraView, PoseFilterSettings
from services.person_tracker.omega import OmegaShape, render_mask
from services.person_tracker.tracker import PersonTracker, TrackerSettings
from tests.test_person_tracker_ccd import SIZE, other_person_frame, synthetic_frame


def walk(k: int) -> np.ndarray:
    """A presenter walking right, bobbing, growing slightly and tilting."""
    return np.array([200.0 + 3.5 * k, 300.0 + 12.0 * np.sin(k / 9), 95.0 + 0.25 * k, 0.08 * np.sin(k / 15)])


@pytest.mark.parametrize("motion", ["brownian", "constant_velocity"])
def test_tracker_follows_a_walking_presenter(motion):
    trk = PersonTracker(TrackerSettings(filter=PoseFilterSettings(motion_model=motion)))
    trk.init(walk(0), 0.0)
    errs, liks = [], []
    for k in range(1, 60):
        truth = walk(k)
        est = trk.step(synthetic_frame(truth, clutter=True, seed=k % 4), k / 25)
        assert est.status == "tracking" and est.accepted
        errs.append((np.hypot(*(est.pose[:2] - truth[:2])), abs(est.pose[2] / truth[2] - 1)))
        liks.append(est.likelihood)
    errs = np.array(errs)
    assert errs[:, 0].mean() < 1.0 and errs[:, 0].max() < 3.0
    assert errs[:, 1].mean() < 0.01
    assert min(liks) > 0.6
    if motion == "constant_velocity":
        assert trk.filter.velocity[0] == pytest.approx(3.5 * 25, rel=0.15)  # px/s


def test_status_initializing_stopped_and_lost_when_leaving_the_image():
    trk = PersonTracker()
    img = synthetic_frame(walk(0))
    assert trk.step(img, 0.0).status == "initializing"
    trk.init(walk(0), 0.0)
    trk.stop()
    est = trk.step(img, 0.04)
    assert est.status == "stopped" and est.iterations == 0
    trk.start()
    assert trk.step(img, 0.08).status == "tracking"
    # the presenter walks out of the right edge of the frame and stays away
    statuses = []
    for k in range(1, 60):
        truth = np.array([320.0 + 14.0 * k, 300.0, 95.0, 0.0])
        statuses.append(trk.step(synthetic_frame(truth, seed=k), 0.08 + k / 25).status)
    assert statuses[0] == "tracking" and statuses[-1] == "lost"
    assert "lost" not in statuses[:10]
    trk.init(walk(0), 2.5)
    assert trk.step(synthetic_frame(walk(0)), 2.54).status == "tracking"


def test_likelihood_drops_when_the_presenter_is_hidden_and_the_tracker_coasts():
    """A prop hides the presenter for 10 frames: low likelihood, no fit taken, no scale drift;
    the presenter is tracked again when it reappears."""
    truth = np.array([320.0, 300.0, 100.0, 0.0])
    trk = PersonTracker()
    trk.init(truth, 0.0)
    t = 0.0
    for k in range(5):
        t += 0.04
        visible = trk.step(synthetic_frame(truth, seed=k), t)
    hidden = []
    for k in range(10):
        t += 0.04
        img = synthetic_frame(truth, seed=10 + k)
        img[150:480, 200:440] = (128, 128, 128)  # the prop in front
        hidden.append(trk.step(img, t))
    assert all(h.likelihood < 0.5 * visible.likelihood for h in hidden)
    assert sum(not h.accepted for h in hidden) >= 8
    assert abs(hidden[-1].pose[2] / truth[2] - 1) < 0.05
    for k in range(3):
        t += 0.04
        back = trk.step(synthetic_frame(truth, seed=30 + k), t)
    assert back.accepted and back.likelihood > 0.8 * visible.likelihood
    assert np.hypot(*(back.pose[:2] - truth[:2])) < 2.0


def _turned_presenter(turn: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(true pose, frame) of a blue omega turned by u = ``turn`` on a green screen, with noise."""
    truth = np.array([320.0, 280.0, 110.0, 0.0])
    rng = np.random.default_rng(seed)
    img = np.empty(SIZE + (3,))
    img[:] = (60, 170, 70)
    m = render_mask(None, truth, SIZE, turn=turn)[..., None]
    img = np.clip(img * (1 - m) + np.array([40.0, 70, 160]) * m + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    return truth, img


def test_turn_parameter_fits_a_presenter_turned_from_the_camera():
    """A turned presenter shows narrower shoulders and a wider head: with the turn fitted the
    pose stays unbiased, with the fixed frontal omega the scale is off."""
    truth, img = _turned_presenter(0.6, seed=0)
    model = CCDModel(OmegaShape.build())
    cov0 = np.diag([100.0, 100.0, 150.0, 0.01])
    fitted = ccd_fit(model, img, truth + [5.0, -5.0, 8.0, 0.0], cov0, turn=0.2, turn_sigma=0.3)
    frontal = ccd_fit(model, img, truth + [5.0, -5.0, 8.0, 0.0], cov0)
    assert fitted.turn == pytest.approx(0.6, abs=0.1)
    assert np.hypot(*(fitted.pose[:2] - truth[:2])) < 1.0 and abs(fitted.pose[2] / truth[2] - 1) < 0.01
    assert abs(frontal.pose[2] / truth[2] - 1) > 0.02


def test_first_fit_after_an_init_tries_each_turn():
    """An init does not know which way the presenter faces: seen in profile (u 0.85), the first fit
    from the frontal omega alone lands off; with init_turns it starts from each turn and keeps
    the best edge score."""
    truth, img = _turned_presenter(0.85, seed=3)
    start = truth + [10.0, 6.0, -12.0, 0.0]
    errs = {}
    for turns in ((0.0,), (0.0, 0.4, 0.8)):
        trk = PersonTracker(TrackerSettings(init_turns=turns))
        trk.init(start, 0.0)
        est = trk.step(img, 0.04)
        errs[turns] = (float(np.hypot(*(est.pose[:2] - truth[:2]))), abs(est.pose[2] / truth[2] - 1), trk.turn)
    multi, single = errs[(0.0, 0.4, 0.8)], errs[(0.0,)]
    assert multi[2] > 0.6, errs
    assert multi[0] < single[0] and multi[1] < single[1], errs
    with pytest.raises(ValueError, match="init_turns"):
        TrackerSettings(init_turns=(0.0, 1.5))


def test_first_fit_searches_scales_and_refits_before_learning_the_appearance():
    """An overhead init lags a presenter walking to camera: here 0.78 of her h and a quarter of h
    beside her. From the init's scale alone the first fit stops short, the appearance is learnt
    there and her next frame does not match it; from three scales and refitted, the first fit
    lands on her and the next frame's likelihood stays near the reference."""
    truth = np.array([320.0, 260.0, 120.0, 0.0])
    start = np.array([320.0 + 0.25 * 120, 260.0 - 0.1 * 120, 0.78 * 120, 0.0])
    out = {}
    for name, kw in (("old", dict(init_scales=(1.0,), init_refits=0, init_shifts=(0.0,))), ("new", {})):
        errs = []
        for seed in (0, 1):
            trk = PersonTracker(TrackerSettings(**kw))
            trk.init(start, 0.0, search=True)  # the handover's: the overhead projected into the camera
            first = trk.step(synthetic_frame(truth, clutter=True, seed=seed), 0.04)
            second = trk.step(synthetic_frame(truth, clutter=True, seed=seed + 5), 0.08)
            errs.append((np.hypot(*(first.pose[:2] - truth[:2])) / truth[2], first.pose[2] / truth[2],
                         second.likelihood))
        out[name] = np.array(errs)
    old, new = out["old"], out["new"]
    assert np.all(new[:, 0] < 0.02) and np.all(np.abs(new[:, 1] - 1) < 0.02), out
    assert np.all(old[:, 0] > 0.1) and np.all(old[:, 1] < 0.8), out
    assert np.all(new[:, 2] > 0.5) and np.all(old[:, 2] < 0.3), out
    with pytest.raises(ValueError, match="init_scales"):
        TrackerSettings(init_scales=(0.0,))
    with pytest.raises(ValueError, match="init_refits"):
        TrackerSettings(init_refits=-1)


def test_first_fit_starts_from_neck_points_along_the_body_for_a_told_height_that_is_off():
    """The overhead places the neck at the presenter height the studio was told: told some 15 cm
    too tall, the init sits 0.45·h above her neck and 1.1× her size. From there alone the fit
    climbs onto the clutter; from the neck moved along the body it lands on her."""
    truth = np.array([320.0, 280.0, 100.0, 0.0])
    start = np.array([320.0, 280.0 - 45.0, 110.0, 0.0])
    for seed in (0, 1):
        img = synthetic_frame(truth, clutter=True, seed=seed)
        got = {}
        for name, kw, search in (("old", dict(init_shifts=(0.0,)), True), ("new", {}, True), ("image", {}, False)):
            trk = PersonTracker(TrackerSettings(**kw))
            trk.init(start, 0.0, search=search)
            est = trk.step(img, 0.04)
            got[name] = (np.hypot(*(est.pose[:2] - truth[:2])) / truth[2], est.pose[2] / truth[2])
        assert got["new"][0] < 0.02 and abs(got["new"][1] - 1) < 0.02, got
        assert got["old"][0] > 0.2 and abs(got["old"][1] - 1) > 0.2, got
        # an init from the image itself (a drawn box, a detection) is fitted from where it is
        assert got["image"][0] > 0.2, got
    with pytest.raises(ValueError, match="init_shifts"):
        TrackerSettings(init_shifts=(2.0,))


def test_first_fit_finds_a_seated_presenter_below_an_init_at_her_standing_height():
    """The overhead's floor box does not tell that she sat down: its init puts her neck where it is
    when she stands, 1.4·h above her seated neck plus the told height's error. From the standing
    shifts alone the fit never reaches her; from the seated ones it lands on her."""
    truth = np.array([330.0, 330.0, 90.0, 0.0])
    start = np.array([330.0, 330.0 - 1.7 * 90.0, 100.0, 0.0])
    for seed in (0, 1):
        img = synthetic_frame(truth, clutter=True, seed=seed)
        got = {}
        for name, kw in (("standing", dict(init_shifts=(-0.4, 0.0, 0.4))), ("new", {})):
            trk = PersonTracker(TrackerSettings(**kw))
            trk.init(start, 0.0, search=True)
            est = trk.step(img, 0.04)
            got[name] = (np.hypot(*(est.pose[:2] - truth[:2])) / truth[2], est.pose[2] / truth[2])
        assert got["new"][0] < 0.02 and abs(got["new"][1] - 1) < 0.02, got
        assert got["standing"][0] > 0.5, got
    with pytest.raises(ValueError, match="init_shifts"):
        TrackerSettings(init_shifts=(-2.5,))


def _grow(rate: float, k: int, fps: float = 25.0) -> np.ndarray:
    """A presenter walking straight at a still camera: h grows by exp(rate / fps) per frame."""
    return np.array([320.0, 200.0, 70.0 * np.exp(rate * k / fps), 0.0])


def test_scale_rate_model_keeps_up_with_a_fast_approach_where_the_random_walk_falls_behind():
    """h growing by 13 % a frame (a walk at 1.5 m/s a metre from the lens, at 12.5 fps): the
    Brownian prediction ("stay") falls behind until the fit no longer reaches her size; the scale-rate
    prediction carries the growth and every fit is taken."""
    rate, n = 3.0, 11  # h 70 → 230 px in a 480 px frame
    ratios, taken = {}, {}
    for model in ("brownian", "scale_rate"):
        trk = PersonTracker(TrackerSettings(filter=PoseFilterSettings(motion_model=model)))
        trk.init(_grow(rate, 0), 0.0)
        r, a = [], []
        for k in range(1, n + 1):
            est = trk.step(synthetic_frame(_grow(rate, k), clutter=True, seed=k % 4), k / 25)
            r.append(est.pose[2] / _grow(rate, k)[2])
            a.append(est.accepted)
        ratios[model], taken[model] = np.array(r), a
    assert all(taken["scale_rate"]), taken
    assert np.all(np.abs(ratios["scale_rate"] - 1) < 0.03), ratios
    assert ratios["brownian"].min() < 0.8, ratios
    assert trk.filter.scale_rate == pytest.approx(rate, rel=0.1)


def test_init_from_faces_picks_the_candidate_nearest_the_hint():
    trk = PersonTracker()
    assert not trk.init_from_faces([], 0.0)
    a, b = np.array([100.0, 200.0, 80.0, 0.0]), np.array([500.0, 210.0, 90.0, 0.0])
    assert trk.init_from_faces([a, b], 0.0, hint=np.array([480.0, 200.0, 90.0, 0.0]))
    np.testing.assert_allclose(trk.pose, b)
    assert trk.status == "tracking"


def test_bad_tracker_settings_are_refused():
    with pytest.raises(ValueError, match="contour_points"):
        TrackerSettings(contour_points=9)
    with pytest.raises(ValueError, match="appearance"):
        TrackerSettings(appearance_rate=2.0)


# ------------------------------------------------------------------ face re-detection
def test_face_box_maps_to_a_pose_and_back():
    m = FaceBoxMapping()
    box = (300.0, 100.0, 50.0, 50.0)
    pose = face_to_pose(box, m)
    assert pose[2] == pytest.approx(m.h_per_face_width * 50.0)
    assert pose[1] == pytest.approx(125.0 + m.neck_below * pose[2])
    np.testing.assert_allclose(pose_to_face_box(pose, m), box)
    with pytest.raises(ValueError, match="positive size"):
        face_to_pose((0, 0, 0, 10))


def test_viola_jones_finds_a_frontal_face_and_maps_it_near_the_presenter():
    """The astronaut photograph (scikit-image, public domain) pasted as the face of an omega."""
    face = cv2.resize(skdata.astronaut()[30:200, 150:300], (60, 68))
    mapping = FaceBoxMapping()
    truth = np.array([320.0, 330.0, mapping.h_per_face_width * 46.0, 0.0])
    img = synthetic_frame(truth, seed=2)
    fx, fy, fw, _ = pose_to_face_box(truth, mapping)
    cx, cy = int(fx + fw / 2), int(fy + fw / 2)
    img[cy - 34:cy + 34, cx - 30:cx + 30] = face
    poses = FaceDetector(mapping=mapping).poses(img, hint=truth)
    assert poses, "no face found"
    assert np.hypot(*(poses[0][:2] - truth[:2])) < 0.25 * truth[2]
    assert abs(poses[0][2] / truth[2] - 1) < 0.3
    assert FaceDetector().detect(synthetic_frame(truth, seed=2)) == []  # no face, no detection


# ------------------------------------------------------------------ known camera motion (ego-motion)
def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _panned(angle: float, fx: float = 800.0) -> tuple[CameraView, np.ndarray]:
    """The camera panned by ``angle`` and the pose it sees of a still presenter 3 m away."""
    view = CameraView(fx, fx, 320.0, 240.0, _rot_y(angle))
    pix = []
    for X in ([0.0, 0.05, 3.0], [0.0, -0.30, 3.0], [0.2, 0.05, 3.0]):  # neck, head top, right shoulder
        xc = view.rotation.T @ np.array(X)
        pix.append((view.K @ (xc / xc[2]))[:2])
    n, t, r = pix
    return view, np.array([n[0], n[1], np.hypot(*(t - n)), np.arctan2(*(r - n)[::-1])])


def test_a_fast_pan_is_followed_with_the_camera_rotation_and_lost_without():
    angles = [np.radians(14.0) * np.sin(k / 5) for k in range(50)]  # up to 39 px per frame
    errors = {}
    for known in (True, False):
        view0, pose0 = _panned(angles[0])
        trk = PersonTracker()
        trk.init(pose0, 0.0, view=view0 if known else None)
        errs = []
        for k in range(1, 50):
            view, truth = _panned(angles[k])
            est = trk.step(synthetic_frame(truth, clutter=True, seed=k % 4), k / 25, view if known else None)
            errs.append(np.hypot(*(est.pose[:2] - truth[:2])))
        errors[known] = np.array(errs)
    assert errors[True].max() < 2.0
    assert errors[False].mean() > 20.0  # the still-camera prediction falls off the presenter


def test_an_unknown_rotation_counts_as_unchanged_until_the_next_known_one():
    # pan 3° a frame (42 px); between frames 6 and 7 the robot stands still and frame 7's state is
    # missing (rotation None); frame 8's known rotation must be taken relative to frame 6's
    angles = [np.radians(-16.0 + 3.0 * min(k, 6) + 3.0 * max(k - 7, 0)) for k in range(13)]
    view0, pose0 = _panned(angles[0])
    trk = PersonTracker()
    trk.init(pose0, 0.0, view=view0)
    for k in range(1, 13):
        view, truth = _panned(angles[k])
        assert 40 < truth[0] < 600  # the presenter stays in the image
        if k == 7:
            view = CameraView(view.fx, view.fy, view.cx, view.cy, None)
        est = trk.step(synthetic_frame(truth, clutter=True, seed=k % 4), k / 25, view)
        assert np.hypot(*(est.pose[:2] - truth[:2])) < 2.0, k


def test_a_zoom_is_followed_from_the_frames_intrinsics():
    errs = []
    trk = PersonTracker()
    view0, pose0 = _panned(0.0, fx=600.0)
    trk.init(pose0, 0.0, view=view0)
    for k in range(1, 20):
        view, truth = _panned(0.0, fx=600.0 * 1.08 ** k)  # 8 % per frame: h 70 → 300 px
        est = trk.step(synthetic_frame(truth, clutter=True, seed=k % 4), k / 25, view)
        errs.append(abs(est.pose[2] / truth[2] - 1))
    assert max(errs) < 0.01


def _loss_ratio(trk: PersonTracker, frames) -> list[float]:
    """P(z | s̄) per frame over the first frame's, as the handover's loss test sees it."""
    out = []
    for k, img in enumerate(frames):
        out.append(trk.step(img, k / 25.0).likelihood)
    return [p / out[0] for p in out]


def test_published_likelihood_drops_when_another_person_takes_the_presenters_place():
    """A different person standing exactly where the presenter stood (same outline): P(z | s̄) falls
    below 10 % of the presenter's on the first such frame although the fit still finds an outline,
    while a slow light change (30 % over 2 s) keeps it ≥ 60 % (the interior reference adapts)."""
    pose = np.array([320.0, 280.0, 110.0, 0.0])
    blue = np.array([40.0, 70.0, 160.0])
    trk = PersonTracker()
    trk.init(pose, 0.0)
    frames = [synthetic_frame(pose, fg=tuple(blue), seed=k) for k in range(10)]
    frames += [other_person_frame(pose, seed=10 + k) for k in range(3)]
    ratio = _loss_ratio(trk, frames)
    assert min(ratio[:10]) > 0.9
    assert ratio[10] < 0.1
    assert trk._last.accepted  # an outline is still there: fits are taken …
    assert trk.status == "lost" and trk.identity.swapped  # … but not of her head (identity.py)
    assert np.hypot(*(trk.pose[:2] - pose[:2])) < 0.05 * pose[2]  # the fit itself is unchanged

    trk = PersonTracker()
    trk.init(pose, 0.0)
    dim = [synthetic_frame(pose, fg=tuple(blue * (1.0 - 0.3 * min(k, 50) / 50)),
                           bg=tuple(np.array([60.0, 170.0, 70.0]) * (1.0 - 0.3 * min(k, 50) / 50)), seed=k)
           for k in range(60)]
    assert min(_loss_ratio(trk, dim)) >= 0.6
