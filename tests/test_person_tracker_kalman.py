"""Kalman filter of s = (x, y, h, θ): Brownian motion (paper eq. 1) and constant velocity."""
from __future__ import annotations

import numpy as np
import pytest

from services.person_tracker.kalman import PoseFilter, PoseFilterSettings

POSE = np.array([320.0, 240.0, 100.0, 0.1])


def test_brownian_prediction_keeps_the_mean_and_grows_the_covariance_linearly_in_time():
    st = PoseFilterSettings(motion_model="brownian")
    f = PoseFilter(st)
    f.initialize(POSE, t=0.0)
    p0 = f.covariance
    mean, p1 = f.predict(0.04)
    np.testing.assert_allclose(mean, POSE)  # eq. 1: s⁻ = s + w, E[w] = 0
    q = np.array([st.q_pos_h * 100, st.q_pos_h * 100, st.q_scale_h * 100, st.q_theta]) ** 2
    np.testing.assert_allclose(np.diag(p1 - p0), q * 0.04, rtol=1e-9)
    _, p2 = f.predict(0.04 + 0.16)  # four times the interval, four times the added variance
    np.testing.assert_allclose(np.diag(p2 - p1), q * 0.16, rtol=1e-9)
    assert np.allclose(f.velocity, 0.0)


def test_update_moves_towards_the_measurement_by_the_kalman_gain():
    st = PoseFilterSettings(motion_model="brownian")
    f = PoseFilter(st)
    f.initialize(POSE, t=0.0)
    prior_mean, prior_cov = f.predict(0.04)
    z = POSE + np.array([10.0, -6.0, 4.0, 0.05])
    R = f.measurement_noise(z[2])
    post, post_cov = f.update(z)
    gain = np.diag(prior_cov) / (np.diag(prior_cov) + np.diag(R))  # diagonal P and R
    np.testing.assert_allclose(post, prior_mean + gain * (z - prior_mean), rtol=1e-9)
    assert np.all(np.diag(post_cov) < np.diag(prior_cov))
    assert np.all(np.diag(post_cov) < np.diag(R))


def test_constant_velocity_model_learns_and_extrapolates_a_steady_motion():
    f = PoseFilter(PoseFilterSettings(motion_model="constant_velocity"))
    f.initialize(POSE, t=0.0)
    v = np.array([50.0, -20.0, 5.0, 0.2])  # px/s, px/s, px/s, rad/s
    for k in range(1, 40):
        t = k * 0.04
        f.predict(t)
        f.update(POSE + v * t)
    np.testing.assert_allclose(f.velocity, v, rtol=0.02, atol=0.02)
    mean, _ = f.predict(40 * 0.04)
    np.testing.assert_allclose(mean, POSE + v * 1.6, atol=0.3)
    brown = PoseFilter(PoseFilterSettings(motion_model="brownian"))
    brown.initialize(POSE, t=0.0)
    for k in range(1, 40):
        brown.predict(k * 0.04)
        brown.update(POSE + v * k * 0.04)
    lag_brownian = np.abs(brown.predict(1.6)[0][:2] - (POSE + v * 1.6)[:2]).max()
    assert lag_brownian > 1.5  # the random walk predicts "stay", so it lags a steady walk


def test_angle_innovation_wraps_around_pi():
    f = PoseFilter()
    f.initialize(np.array([100.0, 100.0, 50.0, np.pi - 0.05]), t=0.0)
    f.predict(0.04)
    post, _ = f.update(np.array([100.0, 100.0, 50.0, -np.pi + 0.05]))
    # the measurement is 0.1 rad away across ±π, not 2π − 0.1 the other way
    assert abs(abs(post[3]) - np.pi) < 0.06


def test_a_stalled_stream_clamps_the_prediction_interval():
    st = PoseFilterSettings(max_dt=0.5)
    f = PoseFilter(st)
    f.initialize(POSE, t=0.0)
    _, p = f.predict(100.0)
    q = (st.q_pos_h * 100) ** 2
    assert p[0, 0] - (st.init_pos_h * 100) ** 2 == pytest.approx(q * 0.5)


def test_bad_settings_and_poses_are_refused():
    with pytest.raises(ValueError, match="motion_model"):
        PoseFilterSettings(motion_model="ballistic")
    with pytest.raises(ValueError, match="q_pos_h"):
        PoseFilterSettings(q_pos_h=0.0)
    f = PoseFilter()
    with pytest.raises(RuntimeError):
        f.predict(1.0)
    with pytest.raises(ValueError, match="h > 0"):
        f.initialize(np.array([1.0, 2.0, -5.0, 0.0]), t=0.0)
