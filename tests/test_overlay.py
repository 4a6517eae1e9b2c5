"""Drawing ellipses over a frame: every ellipse's boundary is drawn where eq. (4)
puts it, on gray, colour and float frames; bad frames are refused."""

from __future__ import annotations

import numpy as np
import pytest
from reference import ellipse_level

from conic_planner import Ellipse, ImageError
from conic_planner.plotting.overlay import overlay_ellipses


def test_the_drawn_pixels_lie_on_each_ellipses_boundary():
    e = Ellipse(120.0, 100.0, 60.0, 25.0, 30.0, 255.0)
    out = overlay_ellipses(np.zeros((256, 256), np.uint8), [e], color=(0, 0, 255), numbers=False)
    assert out.shape == (256, 256, 3)
    jj, ii = np.nonzero(out[:, :, 2] > 128)
    assert len(ii) > 200
    level = ellipse_level(e, np.column_stack([ii, jj]).astype(float))
    # A 1-px antialiased line: every lit pixel lies within 1.5 px of the boundary,
    # i.e. between the level sets of the ellipse grown and shrunk by 1.5 px.
    assert np.all((level >= (1 - 1.5 / e.b) ** 2) & (level <= (1 + 1.5 / e.b) ** 2))


@pytest.mark.parametrize(
    "frame",
    [np.zeros((40, 50), np.uint8), np.zeros((40, 50, 3), np.uint8), np.zeros((40, 50), float)],
)
def test_gray_colour_and_float_frames_give_bgr(frame):
    out = overlay_ellipses(frame, [Ellipse(25, 20, 10, 5, 0, 255)], numbers=False)
    assert out.shape == (40, 50, 3) and out.dtype == np.uint8 and out.any()


def test_bad_frames_are_refused():
    with pytest.raises(ImageError):
        overlay_ellipses(np.zeros((0, 5), np.uint8), [])
    with pytest.raises(ImageError):
        overlay_ellipses(np.full((5, 5), np.nan), [])


def test_each_ellipse_is_numbered_at_its_centre():
    # With numbers, ink lies at each centre (the label 1, 2, …); without, none does
    # (the outlines are far from the centres: semi-axes ≥ 15 px).
    from conic_planner import paper

    scene = paper.scene_image("B")
    ellipses = paper.SCENES["B"]
    bare = overlay_ellipses(scene, ellipses, numbers=False)
    numbered = overlay_ellipses(scene, ellipses)
    for e in ellipses:
        y, x = round(e.yc), round(e.xc)
        window = (slice(y - 4, y + 5), slice(x - 4, x + 5))
        assert np.array_equal(bare[window], np.stack([scene[window]] * 3, axis=-1))
        assert not np.array_equal(numbered[window], bare[window])
