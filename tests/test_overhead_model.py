"""Overhead tracker building blocks: camera model, H–S bins, Bhattacharyya, likelihood, filter."""
import cv2
import numpy as np
import pytest

from middleware.config import load_studio
from services.overhead_tracker import appearance as app
from services.overhead_tracker.camera_model import PinholeCamera, cameras_from_rig, rodrigues, rotation_to_rvec
from services.overhead_tracker.particle_filter import ParticleFilter, ParticleFilterParams


@pytest.fixture(scope="module")
def cams():
    return cameras_from_rig(load_studio().overhead)


def test_rodrigues_roundtrip_and_matches_opencv():
    rng = np.random.default_rng(1)
    for _ in range(20):
        r = rng.normal(size=3) * rng.uniform(0.1, 3.0)
        if np.linalg.norm(r) > np.pi:
            r *= 3.0 / np.linalg.norm(r)
        R = rodrigues(r)
        assert np.allclose(R, cv2.Rodrigues(r)[0], atol=1e-12)
        assert np.allclose(rodrigues(rotation_to_rvec(R)), R, atol=1e-9)


@pytest.mark.parametrize("dist", [(0, 0, 0, 0, 0), (-0.21, 0.05, 0.001, -0.002, -0.004)])
def test_projection_matches_cv2_projectPoints(dist):
    cam = PinholeCamera("c", 640, 480, 300.0, 310.0, 322.0, 241.0, (0.3, -2.8, -0.3), (-0.3, -0.2, 4.9), dist)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-2, 2, 200), rng.uniform(-2, 2, 200), rng.uniform(0, 2, 200)]
    uv, front = cam.project(pts)
    ref, _ = cv2.projectPoints(pts, np.array(cam.rvec), np.array(cam.tvec), cam.K, np.array(dist, float))
    assert front.all()
    assert np.allclose(uv, ref.reshape(-1, 2), atol=1e-6)


def test_from_pose_inverts_position(cams):
    c = cams[0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = c.R.T, c.position
    c2 = PinholeCamera.from_pose("x", c.width, c.height, c.fx, c.fy, c.cx, c.cy, T)
    assert np.allclose(c2.R, c.R) and np.allclose(c2.t, c.t)


def test_hs_bins_follow_opencv_hsv():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(int)
    expect = (hsv[..., 0] * 10 // 180) * 10 + hsv[..., 1] * 10 // 256
    assert np.array_equal(app.hs_bins(img), expect)
    fg = np.ones((40, 50), np.uint8)
    fg[:10] = 0
    b = app.hs_bins(img, fg)
    assert (b[:10] == app.OTHER_BIN).all() and np.array_equal(b[10:], expect[10:])


def test_bhattacharyya_eq11_and_gaussian_joint_likelihood():
    ref = np.zeros((1, app.N_COLOUR))
    ref[0, [3, 40]] = 0.5
    same = np.zeros((1, 1, app.N_BINS))
    same[0, 0, [3, 40]] = 0.5
    half = np.zeros((1, 1, app.N_BINS))
    half[0, 0, [3, app.OTHER_BIN]] = 0.5  # half the box off the presenter
    other = np.zeros((1, 1, app.N_BINS))
    other[0, 0, 77] = 1.0
    assert app.bhattacharyya(same, ref)[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert app.bhattacharyya_sq(half, ref)[0, 0] == pytest.approx(1 - 0.5)
    assert app.bhattacharyya(other, ref)[0, 0] == pytest.approx(1.0)
    b2 = np.array([[0.1, 0.5], [0.2, 0.3]])  # 2 cameras × 2 particles
    assert app.joint_likelihood(b2, 0.1) == pytest.approx(np.exp(-np.array([0.3, 0.8]) / 0.1))
    with pytest.raises(ValueError):
        app.joint_likelihood(b2, 0.0)


def test_box_histograms_count_every_sample_and_outside_is_other(cams):
    img = np.zeros((480, 640, 3), np.uint8)
    img[:] = (200, 30, 30)
    frames = app.prepare([img, img], cams)
    off = app.box_sample_offsets((0.5, 0.35, 1.75), (3, 2, 5))
    states = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0]])  # in view; far outside the floor
    proj = app.project_samples(cams, off, states)
    q = app.box_histograms(frames, proj)
    assert q.shape == (2, 2, app.N_BINS)
    assert np.allclose(q.sum(axis=2), 1.0)
    assert np.allclose(q[:, 1, app.OTHER_BIN], 1.0)
    red = app.hs_bins(img)[0, 0]
    assert np.allclose(q[:, 0, red], 1.0)


def test_frame_bins_crop_equals_full_conversion(cams):
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    off = app.box_sample_offsets((0.5, 0.35, 1.75))
    states = np.c_[rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), np.zeros(50)]
    lazy = app.prepare([img, img], cams)
    full = app.prepare([img, img], cams)
    for f in full:
        f.full()
    proj = app.project_samples(cams, off, states)
    assert np.array_equal(app.box_histograms(lazy, proj), app.box_histograms(full, proj))
    assert lazy[0].rect != (0, 0, 640, 480)  # only the region the particles see was converted
    x0, y0, x1, y1 = lazy[0].rect
    valid = proj.flat[0][proj.flat[0] >= 0]
    assert np.all((valid % 640 >= x0) & (valid % 640 < x1) & (valid // 640 >= y0) & (valid // 640 < y1))


def test_projected_samples_land_on_the_cv2_pixel(cams):
    off = app.box_sample_offsets((0.5, 0.35, 1.75), (2, 2, 3))
    states = np.array([[0.3, -0.2, 0.0], [-1.0, 1.0, 0.1]])
    proj = app.project_samples(cams, off, states)
    for c, cam in enumerate(cams):
        pts = (states[:, None, :] + off[None]).reshape(-1, 3)
        ref, _ = cv2.projectPoints(pts, np.array(cam.rvec), np.array(cam.tvec), cam.K, None)  # undistorted
        uv = np.floor(ref.reshape(-1, 2) + 0.5).astype(int)  # nearest pixel centre
        flat = proj.flat[c].ravel()
        assert np.array_equal(flat, uv[:, 1] * cam.width + uv[:, 0])


def test_undistortion_lets_pinhole_samples_hit_the_distorted_pixel():
    """With lens distortion, FrameBins remaps the crop so an undistorted projection reads the
    pixel where the distorted camera imaged the point."""
    cam = PinholeCamera("c", 640, 480, 300.0, 300.0, 320.0, 240.0, (0.0, 0.0, 0.0), (0.0, 0.0, 3.0),
                        (-0.25, 0.06, 0.0, 0.0, 0.0))
    world = np.array([[1.2, 0.8, 0.0]])
    uv_d, _ = cam.project(world)  # where the real (distorted) camera sees it
    img = np.zeros((480, 640, 3), np.uint8)
    u, v = np.round(uv_d[0]).astype(int)
    img[v - 4:v + 5, u - 4:u + 5] = (255, 0, 0)
    fb = app.prepare([img], [cam], app.undistort_maps([cam]))[0]
    proj = app.project_samples([cam], np.zeros((1, 3)), world)
    got = fb.lookup(proj.flat[0], proj.rects[0])[0, 0]
    assert got == app.hs_bins(img)[v, u]
    # without undistortion the pinhole sample misses the marker
    fb0 = app.prepare([img], [cam])[0]
    assert fb0.lookup(proj.flat[0], proj.rects[0])[0, 0] != got


def test_particle_filter_converges_on_a_static_likelihood_peak():
    params = ParticleFilterParams(particles=500, noise_std_m=(0.03, 0.03, 0.01))
    pf = ParticleFilter(params, np.random.default_rng(0))
    np.random.seed(0)  # filterpy's systematic resampling draws its offset from the global RNG
    target = np.array([1.2, -0.7, 0.0])

    def lik(p):
        return np.exp(-np.sum((p[:, :2] - target[:2]) ** 2, axis=1) / (2 * 0.1 ** 2))

    for _ in range(40):
        est = pf.step(lik)
    assert np.hypot(*(est.mean[:2] - target[:2])) < 0.03
    assert est.spread[0] < 0.15 and est.spread[1] < 0.15
    assert np.all(pf.particles[:, 0] >= -4.5) and np.all(pf.particles[:, 1] <= 3.5)


def test_systematic_resampling_keeps_particles_in_proportion_to_weights():
    pf = ParticleFilter(ParticleFilterParams(particles=1000), np.random.default_rng(0))
    pf.particles[:] = 0.0
    pf.particles[:250, 0] = 1.0
    w = np.ones(1000)
    w[:250] = 3.0  # 250·3 / (250·3 + 750) = 1/2 of the mass
    pf.update(w)
    pf.resample()
    assert abs(int((pf.particles[:, 0] == 1.0).sum()) - 500) <= 1
    assert np.allclose(pf.weights, 1e-3)


def test_zero_likelihoods_leave_uniform_weights():
    pf = ParticleFilter(ParticleFilterParams(particles=100), np.random.default_rng(0))
    assert pf.update(np.zeros(100)) == 0.0
    assert np.allclose(pf.weights, 0.01)
    with pytest.raises(ValueError):
        pf.update(np.ones(5))
    with pytest.raises(ValueError):
        ParticleFilterParams(particles=0)


def test_boxes_partly_outside_the_image_get_bounds_tested_samples(cams):
    cam = cams[0]
    off = app.box_sample_offsets((0.5, 0.35, 1.75))
    # walk a box towards and past the image border: every sample index must be −1 or in the image
    states = np.c_[np.linspace(-6, 6, 400), np.full(400, 0.2), np.zeros(400)]
    proj = app.project_samples([cam], off, states)
    f = proj.flat[0]
    assert np.all((f == -1) | ((f >= 0) & (f < cam.width * cam.height)))
    pts = (states[:, None, :] + off[None]).reshape(-1, 3)
    uv, front = cam.project(pts, distort=False)  # frames are undistorted before lookup
    u, v = np.floor(uv[:, 0] + 0.5), np.floor(uv[:, 1] + 0.5)
    inside = front & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
    got = f.ravel() >= 0
    # identical except samples within one pixel left of/above the border (documented truncation)
    edge = (uv[:, 0] > -1.5) & (uv[:, 0] < 0.5) | (uv[:, 1] > -1.5) & (uv[:, 1] < 0.5)
    assert np.array_equal(got[~edge], inside[~edge])
    assert (~got).any() and got.any()


def test_mog2_background_subtraction_masks_the_static_set(cams):
    """Optional pre-processing (Sec. III-D 1): after learning the empty set, only the presenter is
    foreground, and background pixels fall into OTHER_BIN before the histogram."""
    from services.overhead_tracker.synthetic import Person, SyntheticStudio

    studio = SyntheticStudio(cams[:1], seed=7, noise_std=2.0)
    bg = app.BackgroundSubtraction(history=20)
    for _ in range(15):
        bg.apply(0, studio.render([])[0])
    img = studio.render([Person(0.3, 0.1)])[0]
    mask = bg.apply(0, img, learning_rate=0.0)
    person = np.any(img != studio.background[0], axis=2) & (np.abs(img.astype(int) - studio.background[0]).sum(axis=2) > 60)
    assert mask[person].mean() > 0.8  # the presenter is foreground
    assert mask[~person].mean() < 0.02  # the set is not
    bins = app.hs_bins(img, mask)
    assert np.all(bins[mask == 0] == app.OTHER_BIN)
