"""The moment fit of sharp-edged ellipses: sub-pixel accuracy on exact-coverage
images (conic_planner.fixtures.synthetic) with and without noise, and the fit of
many regions on one canvas against each region's own."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import (
    angle_error,
    match,
    random_ellipses,
    to_uint8,
)

from conic_planner import Ellipse, detect_ellipses
from conic_planner.detection import moments
from conic_planner.detection.moments import moment_fit, moment_fits
from conic_planner.detection.regions import label_regions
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


@pytest.mark.parametrize("as_float", [False, True])
def test_regions_fitted_together_get_each_regions_own_fit(as_float, monkeypatch):
    # The fit lays the ROIs of all its regions out on one canvas: each region's fit
    # (ellipse, residual, counts, means) is the one it gets alone, also for regions
    # a few pixels apart (their ROIs overlap in the frame) and near the border.
    rng = np.random.default_rng(21 + as_float)
    fitted = cut = 0
    for _ in range(6):
        truth = []
        for _ in range(8):  # anywhere: some a few px apart, some on the border
            a = rng.uniform(4.0, 30.0)
            xc, yc = rng.uniform(a - 2, 242 - a), rng.uniform(a - 2, 202 - a)
            truth.append(Ellipse(xc, yc, a, rng.uniform(3.0, a), rng.uniform(-90, 90), 230.0))
        for side in range(4):  # 1–4 px inside an edge: the ROI is cut by the border
            e = Ellipse(0, 0, rng.uniform(4, 12), rng.uniform(3, 4), rng.uniform(-90, 90), 230.0)
            ex, ey = e.extents()
            gap = rng.uniform(0.6, 4.5)
            x = [ex + gap, 239 - ex - gap, rng.uniform(40, 200), rng.uniform(40, 200)][side]
            y = [rng.uniform(40, 160), rng.uniform(40, 160), ey + gap, 199 - ey - gap][side]
            truth.append(Ellipse(x, y, e.a, e.b, e.gamma_deg, 230.0))
        img = render_ellipses((200, 240), truth, background=float(rng.uniform(0, 60)))
        j, i = int(rng.integers(20, 150)), int(rng.integers(20, 190))
        img[j : j + 30, 1:12] = img[1:12, i : i + 30] = 230.0  # bars 1 px from an edge
        img = img + rng.normal(0.0, 2.0, img.shape)
        score = np.clip(img, 0, 255).astype(np.float32) if as_float else to_uint8(img)
        regions = label_regions(score, 128.0, 25.0, None)
        alone = [moment_fit(reg) for reg in regions]
        for _ in range(3):  # in any order: a ROI's sides face other ROIs or the canvas's edge
            order = rng.permutation(len(regions))
            together = moment_fits([regions[k] for k in order])
            assert [alone[k] for k in order] == together
        # Every ROI on one canvas, or each on its own (its arrays, the values
        # broadcast): the same fits.
        monkeypatch.setattr(moments, "CANVAS_ROI_PIXELS", np.inf)
        assert moment_fits(regions) == alone
        monkeypatch.setattr(moments, "CANVAS_ROI_PIXELS", 0)
        assert moment_fits(regions) == alone
        monkeypatch.undo()
        for reg, fit in zip(regions, alone, strict=True):
            fitted += fit is not None
            H, W = score.shape
            (i0, j0), (h, w) = reg.offset, reg.score.shape
            cut += fit is not None and (i0 == 0 or j0 == 0 or i0 + w == W or j0 + h == H)
    assert fitted >= 20 and cut >= 6
