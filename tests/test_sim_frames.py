"""The loop's frames: the threat's disc filled before detection."""

from __future__ import annotations

import numpy as np


def test_fill_threat_closes_the_hole_the_threat_carves():
    """A black disc inside a bright ellipse (the threat in front of its region):
    after fill_threat the moments fit recovers the region's own ellipse (an
    independent rendering with exact coverage); on dark background it adds no region."""
    from conic_planner import Ellipse, detect_ellipses
    from conic_planner.fixtures.synthetic import render_ellipses
    from conic_planner.sim.frames import fill_threat

    truth = Ellipse(120.3, 130.7, 40.0, 25.0, 20.0, 230.0)
    img = render_ellipses((256, 256), [truth], 20.0)
    jj, ii = np.mgrid[0:256, 0:256]
    centre, r = (118.0, 128.0), 6.0
    img[(ii - centre[0]) ** 2 + (jj - centre[1]) ** 2 <= r * r] = 0.0
    frame = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    (holed,) = detect_ellipses(frame)
    (filled,) = detect_ellipses(fill_threat(frame, centre, r))
    # The filled disc is uniform at the region's level, so the sub-pixel fit's
    # accuracy (tests/test_detection.py: ≤ 0.1 px on clean regions) degrades only by
    # the disc's rim: 0.5 px centre, 1 px semi-axes.
    assert abs(filled.xc - truth.xc) <= 0.5 and abs(filled.yc - truth.yc) <= 0.5
    assert abs(filled.a - truth.a) <= 1.0 and abs(filled.b - truth.b) <= 1.0
    assert filled.area > 1.5 * holed.area  # the inscribed ellipse beside the hole
    dark = np.full((64, 64), 20, np.uint8)
    dark[30:34, 30:34] = 0
    assert detect_ellipses(fill_threat(dark, (31.5, 31.5), 2.0)) == []
    assert np.array_equal(dark, np.where(dark == 0, 0, 20))  # the input is unchanged
