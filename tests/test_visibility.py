"""Visibility metrics: a custom metric is used, and the clutter-penalised intensity
prefers plain background."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import (
    to_uint8,
)

from conic_planner import (
    Ellipse,
    ImageError,
    InputError,
    clutter_penalized_intensity,
    detect_ellipses,
    score_map,
)
from conic_planner.fixtures.synthetic import render_ellipses


def test_custom_metric_is_used():
    # Inverting the image makes the dark background the "good" region.
    img = np.full((64, 64), 220, np.uint8)
    img = to_uint8(render_ellipses((64, 64), [Ellipse(32, 32, 12, 8, 20, 30)], 220.0))
    found = detect_ellipses(img, 128, metric=lambda im: 255.0 - im)
    assert len(found) == 1
    assert found[0].a == pytest.approx(12, abs=0.15) and found[0].intensity > 220
    with pytest.raises(ImageError, match=r"score map of shape \(64, 64\), got \(3,\)"):
        detect_ellipses(img, metric=lambda im: np.zeros(3))
    with pytest.raises(ImageError, match="NaN or infinite scores"):
        detect_ellipses(img, metric=lambda im: np.full(im.shape[:2], np.nan))
    with pytest.raises(InputError, match="metric must be a callable"):
        detect_ellipses(img, metric="intensity")


def test_clutter_metric_prefers_plain_background():
    # Two bright regions of the same mean gray: one plain, one textured (a
    # checkerboard of 160/240). Raw intensity cannot tell them apart; the
    # clutter-penalised metric keeps the plain one and scores the busy one low.
    img = np.full((128, 256), 40.0)
    img[32:96, 16:112] = 200.0
    jj, ii = np.mgrid[32:96, 144:240]
    img[32:96, 144:240] = np.where((ii // 2 + jj // 2) % 2 == 0, 160.0, 240.0)
    img = img.astype(np.uint8)
    plain_mean = score_map(img)[40:88, 24:104].mean()
    busy_mean = score_map(img)[40:88, 152:232].mean()
    assert abs(plain_mean - busy_mean) < 1.0
    score = score_map(img, clutter_penalized_intensity)
    assert score[40:88, 24:104].mean() == pytest.approx(200.0, abs=0.5)
    assert score[40:88, 152:232].mean() < 170.0
    found = detect_ellipses(img, 180, clutter_penalized_intensity)
    assert len(found) == 1 and found[0].xc < 128  # only the plain region is good background
