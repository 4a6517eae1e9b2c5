"""conic_planner.fixtures.synthetic: exact per-pixel area coverage, and the paper's scenes
rendered with it (the ground truth of the detection tests)."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import Ellipse, InputError, paper
from conic_planner.fixtures.synthetic import ellipse_coverage, render_ellipses


def test_coverage_is_exact():
    e = Ellipse(31.3, 30.7, 20.2, 11.4, 30.0, 255)
    cover = ellipse_coverage((64, 64), e)
    assert cover.sum() == pytest.approx(np.pi * e.a * e.b, rel=1e-12)
    assert cover.min() >= 0.0 and cover.max() <= 1.0
    # Brute force on boundary pixels: 400 × 400 sub-samples per pixel (error ≤ ~0.005).
    rng = np.random.default_rng(0)
    edge = np.argwhere((cover > 0.02) & (cover < 0.98))
    for j, i in edge[rng.choice(len(edge), 12, replace=False)]:
        s = (np.arange(400) + 0.5) / 400 - 0.5
        sx, sy = np.meshgrid(i + s, j + s)
        frac = e.contains(np.column_stack([sx.ravel(), sy.ravel()])).mean()
        assert cover[j, i] == pytest.approx(frac, abs=0.005)
    # A tiny ellipse inside one pixel covers exactly its area.
    tiny = Ellipse(10.1, 9.9, 0.3, 0.2, 10.0, 255)
    assert ellipse_coverage((20, 20), tiny)[10, 10] == pytest.approx(np.pi * 0.06, rel=1e-12)


def test_scene_images_render_table_3():
    for name, ellipses in paper.SCENES.items():
        img = paper.scene_image(name)
        assert img.shape == (256, 256) and img.dtype == np.uint8
        for e in ellipses:
            assert img[int(e.yc), int(e.xc)] == round(e.intensity)
    big = paper.scene_image("B", size=512)
    assert big.shape == (512, 512)
    assert paper.scene_ellipses("B", 512)[0].a == pytest.approx(2 * 67)
    with pytest.raises(InputError, match="scene must be one of"):
        paper.scene_image("D")
    with pytest.raises(InputError, match=r"size \(pixels\) must be a whole number ≥ 16"):
        paper.scene_image("A", size=3.5)


def test_render_blends_each_ellipse_by_its_coverage():
    e = Ellipse(20.2, 18.7, 9.3, 6.1, -25.0, 200)
    img = render_ellipses((40, 40), [e], background=50.0)
    np.testing.assert_allclose(img, 50.0 + 150.0 * ellipse_coverage((40, 40), e), atol=1e-12)
    with pytest.raises(InputError, match="shape H must be a whole number ≥ 1"):
        render_ellipses((0, 5), [e])
