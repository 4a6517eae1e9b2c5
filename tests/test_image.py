"""Image preparation: float, colour and BGR inputs agree with uint8, and bad images
are refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conic_planner import (
    ImageError,
    detect_ellipses,
    paper,
    score_map,
)


def test_float_colour_and_bgr_inputs_agree_with_uint8():
    img = paper.scene_image("C")
    ref = detect_ellipses(img)
    as_float = detect_ellipses(img.astype(np.float64) / 255.0)
    rgb = np.repeat(img[:, :, None], 3, axis=2)
    rgba = np.dstack([rgb, np.full(img.shape, 255, np.uint8)])
    for other in (as_float, detect_ellipses(rgb), detect_ellipses(rgba)):
        for d, t in zip(other, ref, strict=True):
            assert (d.xc, d.yc, d.a, d.b) == pytest.approx((t.xc, t.yc, t.a, t.b), abs=1e-4)
            assert d.intensity == pytest.approx(t.intensity, abs=1e-3)
    # Colour conversion: BT.601 luma, in the channel order given.
    colour = np.zeros((8, 8, 3), np.uint8)
    colour[..., 0], colour[..., 1], colour[..., 2] = 200, 100, 50  # R, G, B
    luma = 0.299 * 200 + 0.587 * 100 + 0.114 * 50
    assert score_map(colour)[0, 0] == pytest.approx(luma, abs=1e-3)
    assert score_map(colour[..., ::-1], color_order="bgr")[0, 0] == pytest.approx(luma, abs=1e-3)
    expected = cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)[0, 0]
    assert abs(score_map(colour)[0, 0] - expected) <= 0.5


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((0, 5), np.uint8), r"the image is empty \(shape \(0, 5\)\)"),
        (np.zeros((8, 8), np.uint16), r"unsupported image dtype uint16: expected uint8"),
        (np.zeros((8, 8), bool), r"unsupported image dtype bool"),
        (np.zeros((8, 8), np.int64), r"unsupported image dtype int64"),
        (np.full((8, 8), 2.0), r"a float image must lie in \[0, 1\] .* \[2, 2\]"),
        (np.full((8, 8), np.nan), r"NaN or infinite"),
        (np.zeros((8, 8, 2), np.uint8), r"must have shape \(H, W\), \(H, W, 1\)"),
        (np.zeros(8, np.uint8), r"must have shape"),
        ("not an image", r"the image must be a NumPy array \(uint8 or float\), got 'not an image'"),
    ],
)
def test_bad_images(image, match):
    with pytest.raises(ImageError, match=match):
        detect_ellipses(image)
