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
from reference import roi_moment_fit

from conic_planner import (
    Ellipse,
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


def _same_fit(a, b) -> bool:
    """Two MomentFit results equal to the bit (NaN means equal NaN)."""
    if a is None or b is None:
        return a is b
    fields = (a.ellipse, a.residual, a.core[:2], a.grown_hold, a.inside)
    other = (b.ellipse, b.residual, b.core[:2], b.grown_hold, b.inside)
    means = (a.core[2], b.core[2])
    return fields == other and (means[0] == means[1] or all(m != m for m in means))


@pytest.mark.parametrize("seed", range(4))
def test_the_fits_of_a_frame_together_are_each_regions_fit_alone(seed):
    """moment_fits lays the frame's ROIs side by side on strips; each region's fit
    is the one it gets alone, bit for bit: ellipses of many sizes (strips of mixed
    heights), some 1–4 px from the image's edge (their ROIs cut by it, where the
    erosion reads the border), noisy and smooth-edged ones (fits that fail); and
    each is the fit of the ROI alone written out directly (tests/reference.py)."""
    from conic_planner.detection.moments import moment_fit, moment_fits
    from conic_planner.detection.regions import label_regions

    rng = np.random.default_rng(seed)
    H, W = 240, 320
    truth = random_ellipses(rng, (H, W), 14)
    for margin in (0.8, 2.5):  # near the left and the top edges, not touching them
        a = rng.uniform(4, 9)
        truth.append(Ellipse(margin + a, rng.uniform(40, 200), a, a * 0.7, 0.0, 220.0))
        truth.append(Ellipse(rng.uniform(40, 280), margin + a, a, a * 0.6, 90.0, 230.0))
    img = render_ellipses((H, W), truth, background=20.0)
    img = img + rng.normal(0, rng.choice([0.0, 4.0]), img.shape)
    if seed % 2:
        import cv2

        img = cv2.GaussianBlur(img, (0, 0), 1.5)  # smooth edges: residuals past the bar
    regions = label_regions(to_uint8(img).astype(np.float32), 128.0, 25.0, None)
    together = moment_fits(regions)
    assert len(regions) >= 10 and sum(f is not None for f in together) >= 5
    assert any(r.offset[0] == 0 or r.offset[1] == 0 for r in regions)  # ROIs cut by the edge
    for reg, fit in zip(regions, together, strict=True):
        assert _same_fit(fit, moment_fit(reg))
        direct = roi_moment_fit(reg)  # the ROI alone, step by step on its own arrays
        if fit is None or direct is None:
            assert fit is None and direct is None
        else:
            got = (fit.ellipse, fit.residual, fit.core[:2], fit.grown_hold, fit.inside)
            assert got == (direct[0], direct[1], direct[2][:2], direct[3], direct[4])
