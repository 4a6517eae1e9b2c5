"""The threat filter against filterpy's KalmanFilter, its statistical consistency
(NEES and NIS over Monte-Carlo runs), its gate, and the pixel-and-range
measurement against Monte-Carlo propagation."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy import stats

from conic_planner import InputError
from conic_planner.fixtures.scenarios import random_camera
from conic_planner.model.uncertainty import chi2_quantile_3
from conic_planner.tracking.estimation import ThreatFilter, measurement_from_pixel


def random_spd(rng, scale):
    A = rng.normal(size=(3, 3))
    return scale**2 * (A @ A.T / 3 + 0.2 * np.eye(3))


@pytest.mark.parametrize("seed", range(10))
def test_equals_filterpys_kalman_filter(seed):
    rng = np.random.default_rng(seed)
    accel = rng.uniform(0.1, 3.0)
    kf = ThreatFilter(accel_std=accel, measurement_std=0.7, initial_velocity_std=5.0)
    ref = KalmanFilter(dim_x=6, dim_z=3)
    ref.H = np.hstack([np.eye(3), np.zeros((3, 3))])
    z0 = rng.normal(0, 50, 3)
    kf.update(z0)
    ref.x, ref.P = kf.x.copy(), kf.P.copy()  # the same initialisation
    for _ in range(40):
        dt = float(rng.choice([0.0, rng.uniform(0.01, 0.5), rng.uniform(0.5, 3.0)]))
        kf.predict(dt)
        # filterpy's own model builder, in the filter's state order [X, Y, Z, vx, vy, vz].
        ref.F = np.eye(6)
        ref.F[0:3, 3:6] = dt * np.eye(3)
        ref.Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel**2, block_size=3, order_by_dim=False)
        ref.predict()
        np.testing.assert_allclose(kf.x, ref.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(kf.P, ref.P, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(kf.Q, ref.Q, rtol=1e-12, atol=1e-14)
        if rng.uniform() < 0.2:
            kf.update(None)
            ref.update(None)
        else:
            R = random_spd(rng, rng.uniform(0.1, 2.0))
            z = kf.position + rng.normal(0, 1.0, 3)
            kf.update(z, R)
            ref.update(z, R)
        np.testing.assert_allclose(kf.x, ref.x, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(kf.P, ref.P, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(kf.x_post, ref.x_post, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(kf.x_prior, ref.x_prior, rtol=1e-10, atol=1e-10)


def test_a_changed_accel_std_takes_effect_at_the_next_predict():
    # F and Q are kept while dt and σa stay the same: against filterpy's
    # Q_discrete_white_noise for the new σa after it is changed.
    f = ThreatFilter(accel_std=1.0, measurement_std=0.5, initial_velocity_std=2.0)
    f.update([0.0, 0.0, 50.0])
    f.predict(0.1)
    f.accel_std = 3.0
    f.predict(0.1)
    want = Q_discrete_white_noise(dim=2, dt=0.1, var=9.0, block_size=3, order_by_dim=False)
    np.testing.assert_allclose(f.Q, want, rtol=1e-12, atol=1e-15)
    f.Q[0, 0] = 1e9  # the filter's own copy: the next step's Q is not this one
    f.predict(0.1)
    np.testing.assert_allclose(f.Q, want, rtol=1e-12, atol=1e-15)


def test_the_measurement_matrix_is_the_fixed_position_selector():
    # update() takes H x and P Hᵀ as slices, so H is [I 0] and cannot be changed.
    f = ThreatFilter(accel_std=1.0, measurement_std=0.5, initial_velocity_std=2.0)
    np.testing.assert_array_equal(f.H, np.hstack([np.eye(3), np.zeros((3, 3))]))
    assert not f.H.flags.writeable
    with pytest.raises(AttributeError):
        f.H = np.eye(3, 6)


def test_the_covariance_check_against_numpy():
    # update() takes R through a scalar check (finite, symmetric to 1e-9 relative,
    # Cholesky pivots > 0) before NumPy's. Against NumPy's own test on random 3 × 3
    # matrices: positive definite, singular, indefinite, asymmetric by a little and
    # by more than the tolerance; accepted exactly where NumPy's test accepts.
    from conic_planner.tracking.estimation import as_covariance, is_spd

    rng = np.random.default_rng(11)
    verdicts = []
    for k in range(400):
        A = rng.normal(size=(3, 3))
        kind = k % 5
        M = A @ A.T + (0.1 if kind != 1 else 0.0) * np.eye(3)
        if kind == 1:
            M = np.outer(A[0], A[0])  # rank one
        if kind == 2:
            M = M - rng.uniform(0.5, 2.0) * np.linalg.eigvalsh(M).max() * np.eye(3)
        if kind in (3, 4):
            E = rng.normal(size=(3, 3))
            M = M + (1e-12 if kind == 3 else 1e-6) * np.abs(M).max() * (E - E.T)
        mag = np.abs(M)
        symmetric = np.all(np.abs(M - M.T) <= 1e-12 * mag.max() + 1e-9 * mag.T)
        try:
            np.linalg.cholesky(M)
            definite = True
        except np.linalg.LinAlgError:
            definite = False
        want = bool(symmetric and definite)
        try:
            as_covariance("R", M, 3)
            got = True
        except InputError:
            got = False
        assert got == want, (kind, M)
        assert is_spd(M.tolist()) == want, (kind, M)  # the fast check alone, too
        verdicts.append(want)
    assert 0.3 < np.mean(verdicts) < 0.8


def test_nees_and_nis_are_consistent_over_monte_carlo_runs():
    # The truth follows the filter's own model exactly: constant velocity driven
    # by white-noise acceleration (drawn from Q), the initial velocity from the
    # initial prior, measurements with covariance R. Then the average NEES over N
    # runs is χ²(6N)/N and the average NIS χ²(3N)/N: both must lie in their 95 %
    # two-sided intervals at (nearly) every step.
    rng = np.random.default_rng(11)
    runs, steps, dt, accel, sigma_z, sigma_v0 = 250, 30, 0.2, 1.5, 0.8, 4.0
    nees = np.zeros((runs, steps))
    nis = np.zeros((runs, steps))
    for r in range(runs):
        f = ThreatFilter(accel, sigma_z, sigma_v0)
        Q = f.process_noise(dt)
        F = f.transition(dt)
        x = np.concatenate([rng.normal(0, 20, 3), rng.normal(0, sigma_v0, 3)])
        f.update(x[:3] + rng.normal(0, sigma_z, 3))
        for k in range(steps):
            x = F @ x + rng.multivariate_normal(np.zeros(6), Q)
            f.predict(dt)
            f.update(x[:3] + rng.normal(0, sigma_z, 3))
            e = x - f.x
            nees[r, k] = e @ np.linalg.solve(f.P, e)
            nis[r, k] = f.nis
    lo6, hi6 = stats.chi2.ppf([0.025, 0.975], 6 * runs) / runs
    lo3, hi3 = stats.chi2.ppf([0.025, 0.975], 3 * runs) / runs
    mean_nees, mean_nis = nees.mean(axis=0), nis.mean(axis=0)
    # At 95 % per step, about 1 step in 20 falls outside by chance: allow 3 of 30.
    assert np.count_nonzero((mean_nees < lo6) | (mean_nees > hi6)) <= 3, mean_nees
    assert np.count_nonzero((mean_nis < lo3) | (mean_nis > hi3)) <= 3, mean_nis
    # And over all steps together, tightly.
    assert lo6 < nees.mean() < hi6 + 0.2
    assert lo3 < nis.mean() < hi3 + 0.1


def test_the_gate_rejects_a_10_sigma_outlier_and_keeps_a_1_sigma_measurement():
    rng = np.random.default_rng(2)
    f = ThreatFilter(1.0, 0.5, 2.0, gate=0.999)
    f.update([0.0, 0.0, 50.0])
    for _ in range(20):
        f.predict(0.1)
        f.update(np.array([0.0, 0.0, 50.0]) + rng.normal(0, 0.5, 3))
    f.predict(0.1)
    S = f.H @ f.P @ f.H.T + f.R
    direction = np.array([1.0, 0.0, 0.0])
    sigma = float(np.sqrt(direction @ S @ direction))
    before = f.x.copy()
    out = f.update(f.position + 10 * sigma * direction)
    assert not out.accepted and "gated out" in out.reason and out.nis > 99
    np.testing.assert_array_equal(f.x, before)
    np.testing.assert_array_equal(f.x_post, before)
    out = f.update(f.position + 1 * sigma * direction)
    assert out.accepted and out.nis == pytest.approx(1.0, rel=1e-9)
    assert not np.array_equal(f.x, before)


def test_predicted_is_the_cone_apex_and_its_covariance():
    f = ThreatFilter(2.0, 0.5, 3.0)
    f.update([1.0, 2.0, 40.0])
    f.predict(0.5)
    f.update([1.2, 1.9, 40.5])
    mean, cov = f.predicted(1.5)
    np.testing.assert_allclose(mean, f.position + 1.5 * f.velocity, rtol=1e-12)
    F = np.eye(6)
    F[0:3, 3:6] = 1.5 * np.eye(3)
    q = 4.0 * np.array([[1.5**4 / 4, 1.5**3 / 2], [1.5**3 / 2, 1.5**2]])
    np.testing.assert_allclose(cov, (F @ f.P @ F.T + np.kron(q, np.eye(3)))[0:3, 0:3], rtol=1e-12)
    state = f.x.copy()
    f.predicted(3.0)
    np.testing.assert_array_equal(f.x, state)  # predicted() changes nothing


def test_bad_measurements_raise():
    f = ThreatFilter(1.0, 0.5, 2.0)
    for bad in ([0, 0], [0, np.nan, 0], [[1, 2, 3]], "here", [0, 0, np.inf]):
        with pytest.raises(InputError, match="z must"):
            f.update(bad)
    f.update([0, 0, 0])
    with pytest.raises(InputError, match="R must be positive definite"):
        f.update([0, 0, 1], R=-np.eye(3))
    with pytest.raises(InputError, match="R must have shape"):
        f.update([0, 0, 1], R=np.eye(2))
    with pytest.raises(InputError, match="dt must"):
        f.predict(-0.1)
    with pytest.raises(InputError, match="dt must"):
        f.predict(np.nan)
    f.predict(0.0)  # a zero step is allowed and changes nothing
    np.testing.assert_array_equal(f.x_prior, f.x_post)


def test_chi2_quantile_matches_scipy():
    for p in (0.5, 0.9, 0.95, 0.99, 0.999, 0.999999):
        assert chi2_quantile_3(p) == pytest.approx(stats.chi2.ppf(p, 3), rel=1e-10)


@pytest.mark.parametrize("seed", range(6))
def test_measurement_from_pixel_against_monte_carlo(seed):
    rng = np.random.default_rng(70 + seed)
    cam = random_camera(rng)
    pixel = np.array([cam.ox, cam.oy]) + rng.uniform(-60, 60, 2)
    rho = rng.uniform(20, 200)
    z, R = measurement_from_pixel(cam, pixel, rho, (0.4, 0.6), 0.5)
    # The point is on the line of sight at that range.
    np.testing.assert_allclose(cam.project(z), pixel, atol=1e-9)
    assert np.linalg.norm(z - cam.position) == pytest.approx(rho, rel=1e-12)
    # Monte-Carlo: noisy pixels and ranges through the exact (non-linear) map.
    n = 20000
    px = pixel + rng.normal(0, 1, (n, 2)) * (0.4, 0.6)
    rr = rho + rng.normal(0, 0.5, n)
    w = (np.column_stack([px, np.ones(n)]) @ cam.K_inv.T) @ cam.R
    pts = cam.position + rr[:, None] * w / np.linalg.norm(w, axis=1, keepdims=True)
    sample = np.cov(pts.T)
    # First order is exact to O(σ²/ρ) here; the sample covariance of 20 000
    # draws is within about 3 % (√(2/n) per entry, relative to the largest).
    np.testing.assert_allclose(sample, R, atol=0.03 * np.abs(R).max())
    with pytest.raises(InputError, match="pixel_std must be"):
        measurement_from_pixel(cam, pixel, rho, -1.0, 0.5)
    with pytest.raises(InputError, match="range must be"):
        measurement_from_pixel(cam, pixel, 0.0, 1.0, 0.5)
