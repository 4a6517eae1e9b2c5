"""Region labelling: no spurious regions in noise, and small specks dropped."""

from __future__ import annotations

import numpy as np
from inputs import (
    to_uint8,
)

from conic_planner import (
    detect_ellipses,
)


def test_no_spurious_regions_in_noise_and_small_specks_dropped():
    rng = np.random.default_rng(5)
    img = to_uint8(rng.normal(60.0, 6.0, (256, 256)))
    assert detect_ellipses(img) == []
    img[100:103, 100:103] = 255  # a 9-pixel speck is below min_area (25 px²)
    assert detect_ellipses(img) == []
    assert len(detect_ellipses(img, min_area=4)) == 1
