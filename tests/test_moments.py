"""The moment fit of sharp-edged ellipses: sub-pixel accuracy on exact-coverage
images (conic_planner.fixtures.synthetic) with and without noise."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import (
    angle_error,
    match,
    random_ellipses,
    to_uint8,
)

from conic_planner import (
    detect_ellipses,
)
from conic_planner.fixtures.synthetic import render_ellipses


@pytest.mark.parametrize("shape", [(256, 256), (480, 640), (1080, 1920)])
def test_noise_free_accuracy(shape):
    rng = np.random.default_rng(shape[0])
    n_images = 12 if shape[0] == 256 else 3
    for _ in range(n_images):
        truth = random_ellipses(rng, shape, 3 if shape[0] == 256 else 4)
        img = to_uint8(render_ellipses(shape, truth, background=0.0))
        for d, t in match(detect_ellipses(img), truth):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.1
            assert abs(d.a - t.a) <= 0.15 and abs(d.b - t.b) <= 0.15
            if t.a / t.b >= 1.3:
                assert angle_error(d.gamma_deg, t.gamma_deg) <= 1.0
            assert abs(d.intensity - t.intensity) <= 2.0


@pytest.mark.parametrize("shape", [(256, 256), (720, 1280)])
def test_accuracy_with_noise_on_a_gradient(shape):
    rng = np.random.default_rng(7 + shape[0])
    H, W = shape
    jj, ii = np.mgrid[0:H, 0:W]
    background = 20.0 + 70.0 * ii / W + 20.0 * jj / H  # 20 … 110 gray levels
    for _ in range(10 if H == 256 else 3):
        truth = random_ellipses(rng, shape, 3, intensity=(190, 250))
        img = render_ellipses(shape, truth, background)
        img = to_uint8(img + rng.normal(0.0, 6.0, img.shape))
        for d, t in match(detect_ellipses(img), truth):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.5
            assert abs(d.a - t.a) <= 1.0 + 0.01 * t.a
            assert abs(d.b - t.b) <= 1.0 + 0.01 * t.b
            if t.a / t.b >= 1.3:
                assert angle_error(d.gamma_deg, t.gamma_deg) <= 2.0
            assert abs(d.intensity - t.intensity) <= 6.0
