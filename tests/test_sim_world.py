"""The simulated world: the paper's scenes as walls (Fig. 5), random walls, and the
seeded threat motions."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import InputError, paper
from conic_planner.sim import ThreatMotion, preset, render


def test_the_paper_scenes_render_as_fig_5():
    for name in "ABC":
        bg = preset(f"scene-{name.lower()}")
        img = render(paper.CAMERA, bg, np.array([0.0, 0.0, -1e6]), 1.0)
        ref = paper.scene_image(name).astype(float)
        # Resampled through the homography (identity here up to the wall's scale):
        # at most a level or two off except along the ellipses' anti-aliased rims.
        assert np.mean(np.abs(img - ref)) < 2.0


def test_motions_are_seeded_and_bounded():
    for kind in ("constant", "random", "weave"):
        a = ThreatMotion(kind, [0, 0, 50], [0, -5, 2], seed=3, max_speed=8.0)
        b = ThreatMotion(kind, [0, 0, 50], [0, -5, 2], seed=3, max_speed=8.0)
        for _ in range(100):
            a.step(0.1)
            b.step(0.1)
            np.testing.assert_array_equal(a.position, b.position)
            if kind == "random":
                assert np.linalg.norm(a.velocity) <= 8.0 + 1e-12
    c = ThreatMotion("constant", [0, 0, 50], [0, -5, 2])
    c.step(2.0)
    np.testing.assert_allclose(c.position, [0, -10, 54])
    w = ThreatMotion("weave", [0, 0, 50], [0, 0, 2], amplitude=10.0, period=8.0)
    w.step(2.0)  # a quarter period: the full amplitude sideways
    assert np.linalg.norm(w.position - [0, 0, 54]) == pytest.approx(10.0)
    with pytest.raises(InputError, match="motion must be one of"):
        ThreatMotion("zigzag", [0, 0, 50], [0, 0, 1])
    with pytest.raises(InputError, match="scenario must be one of"):
        preset("moon")


def test_random_walls_are_not_brightest_where_the_threat_starts():
    # The threat starts near the wall's middle: there it must be no more often on
    # bright background than the walls' bright share says (an earlier generator's
    # polygons, hulls of points drawn over the whole wall, covered the middle in
    # 83 % of seeds against a bright share of 34 %). Binomial bound: 3 σ.
    n = 60
    share, middle = [], []
    for seed in range(n):
        t = preset("random", seed=seed).texture
        share.append(np.mean(t[32:-32, 32:-32] >= 128))
        middle.append(t[127, 127] >= 128)
    p = float(np.mean(share))
    assert 0.15 <= p <= 0.5  # a dark wall with bright shapes
    assert abs(np.mean(middle) - p) <= 3 * np.sqrt(p * (1 - p) / n)
