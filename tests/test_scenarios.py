"""The seeded random scenarios the tests and benchmarks plan on: reproducible, the
threat in view between the camera and the background, the host where asked."""

from __future__ import annotations

import numpy as np
import pytest
from reference import pixel_of_world_point

from conic_planner import InputError
from conic_planner.fixtures import scenarios


def test_a_seed_gives_the_same_scenario():
    a = scenarios.random_scenario(np.random.default_rng(5), n_ellipses=3)
    b = scenarios.random_scenario(np.random.default_rng(5), n_ellipses=3)
    np.testing.assert_array_equal(a.host, b.host)
    np.testing.assert_array_equal(a.camera.R, b.camera.R)
    assert a.ellipses == b.ellipses and a.dt == b.dt


def test_the_threat_and_its_prediction_lie_in_view_before_the_background(rng):
    for _ in range(100):
        s = scenarios.random_scenario(rng)
        n = s.camera.optical_axis
        depth = float(n @ (s.threat - s.camera.position))
        predicted = float(n @ (s.apex - s.camera.position))
        assert 0 < depth < s.background_range
        assert 0.5 * depth <= predicted * (1 + 1e-12) < s.background_range
        (px,) = pixel_of_world_point(s.camera, s.threat[None, :])
        np.testing.assert_allclose(px, [s.camera.ox, s.camera.oy], atol=20 + 1e-6)
        np.testing.assert_allclose(s.camera.R @ s.camera.R.T, np.eye(3), atol=1e-12)


def test_host_past_threat_is_deeper_than_the_prediction(rng):
    for _ in range(100):
        s = scenarios.random_scenario(rng)
        past = scenarios.host_past_threat(s, rng)
        n = s.camera.optical_axis
        assert n @ (past.host - s.camera.position) >= n @ (s.apex - s.camera.position) - 1e-9
        assert n @ (past.host - s.camera.position) < s.background_range


def test_bad_arguments_are_refused(rng):
    with pytest.raises(InputError):
        scenarios.random_scenario(rng, n_ellipses=0)
    with pytest.raises(InputError):
        scenarios.random_scenario(rng, velocity_scale=-1.0)
    with pytest.raises(InputError):
        scenarios.host_past_threat("scenario", rng)
