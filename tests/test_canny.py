"""The Canny route: less accurate than the moments and not inscribed."""

from __future__ import annotations

import numpy as np
from inputs import (
    match,
    pixel_pass_fraction,
    random_ellipses,
    skyline,
    to_uint8,
)

from conic_planner import (
    detect_ellipses,
)
from conic_planner.fixtures.synthetic import render_ellipses


def test_canny_route_is_less_accurate_and_not_inscribed():
    rng = np.random.default_rng(11)
    err = {"moments": [], "canny": []}
    for _ in range(8):
        truth = random_ellipses(rng, (256, 256), 2, a_range=(12, 45))
        img = to_uint8(render_ellipses((256, 256), truth, background=20.0))
        for method in err:
            for d, t in match(detect_ellipses(img, method=method), truth):
                err[method].append([np.hypot(d.xc - t.xc, d.yc - t.yc), abs(d.a - t.a)])
    moments, canny = np.array(err["moments"]), np.array(err["canny"])
    # The paper's route works, to about a pixel ...
    assert canny.max(axis=0)[0] <= 1.0 and canny.max(axis=0)[1] <= 1.5
    # ... and the coverage-weighted moments are several times more accurate.
    assert moments.mean(axis=0)[0] * 5 < canny.mean(axis=0)[0]
    assert moments.mean(axis=0)[1] * 2 < canny.mean(axis=0)[1]
    # On a skyline, the edge fit spills over the good region; the moment route does not.
    img = skyline()
    mask = img >= 128
    canny_fits = detect_ellipses(img, method="canny")
    assert canny_fits and min(pixel_pass_fraction(e, mask) for e in canny_fits) < 0.99
    assert pixel_pass_fraction(detect_ellipses(img)[0], mask) >= 0.99
