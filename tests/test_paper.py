"""The paper's data as fixtures: Table 2's camera, Table 3's scenes scaled to other
sizes and rendered as Fig. 5."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import InputError, paper


def test_table_2_and_fig_6():
    cam = paper.CAMERA
    assert (cam.f, cam.sx, cam.sy, cam.ox, cam.oy) == (1.0, 50.0, 50.0, 128.0, 128.0)
    np.testing.assert_array_equal(cam.R, np.eye(3))
    assert paper.BACKGROUND_RANGE == 1000.0
    np.testing.assert_array_equal(paper.THREAT - paper.HOST, [0.0, 0.0, 50.0])
    assert [e.name for e in paper.EXAMPLES] == ["I", "II", "III", "IV", "V", "VI", "VII", "VIII"]


@pytest.mark.parametrize("size", [64, 256, 512])
def test_scaled_scenes_cover_the_same_share_of_the_image(size):
    for name in paper.SCENES:
        base = paper.scene_ellipses(name, 256)
        scaled = paper.scene_ellipses(name, size)
        for e0, e in zip(base, scaled, strict=True):
            k = size / 256
            assert e.a == pytest.approx(e0.a * k) and e.b == pytest.approx(e0.b * k)
            assert (e.xc + 0.5) / size == pytest.approx((e0.xc + 0.5) / 256)


def test_rendered_scenes_hold_each_ellipses_intensity_at_its_centre():
    for name, ellipses in paper.SCENES.items():
        img = paper.scene_image(name)
        assert img.shape == (256, 256) and img.dtype == np.uint8
        for e in ellipses:
            assert img[round(e.yc), round(e.xc)] == e.intensity


def test_unknown_scenes_and_sizes_are_refused():
    with pytest.raises(InputError):
        paper.scene_image("D")
    with pytest.raises(InputError):
        paper.scene_ellipses("A", 4)
