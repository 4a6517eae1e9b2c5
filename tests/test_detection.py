"""Image → ellipses: the paper's scenes give Table 3 back and, through the planner,
Table 4; bad options are refused."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import (
    match,
)

from conic_planner import (
    ImageError,
    InputError,
    clutter_penalized_intensity,
    detect_ellipses,
    paper,
)

# -- accuracy ----------------------------------------------------------------------


def test_paper_scenes_give_table_3_back():
    for name, table in paper.SCENES.items():
        found = detect_ellipses(paper.scene_image(name))
        for d, t in match(found, table):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.1
            assert abs(d.a - t.a) <= 0.15 and abs(d.b - t.b) <= 0.15
            assert abs(d.intensity - t.intensity) <= 2.0


def test_from_images_reproduces_table_4():
    from conic_planner.fixtures.reproduce import detected_scene_ellipses, reproduce_table4

    detected = {s: detected_scene_ellipses(s) for s in paper.SCENES}
    for row in reproduce_table4(lambda ex: detected[ex.scene]):
        assert row.selection_matches, row.example.name
        assert max(row.cost_errors) <= 0.015
        assert max(row.position_errors) <= 3.0


# -- input forms and metrics ---------------------------------------------------------


# -- regions that are not ellipses ---------------------------------------------------


# -- helpers, options, bad input ------------------------------------------------------


def test_bad_options():
    img = paper.scene_image("A")
    with pytest.raises(InputError, match=r"method must be one of \('moments', 'canny'\)"):
        detect_ellipses(img, method="hough")
    with pytest.raises(InputError, match="threshold must be finite"):
        detect_ellipses(img, threshold=np.nan)
    with pytest.raises(InputError, match="min_area must be ≥ 0"):
        detect_ellipses(img, min_area=-1)
    with pytest.raises(ImageError, match="color_order must be 'rgb' or 'bgr'"):
        detect_ellipses(img, color_order="hsv")
    with pytest.raises(InputError, match="window must be an odd whole number"):
        clutter_penalized_intensity(img.astype(np.float32), window=4)
