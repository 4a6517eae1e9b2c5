"""The image ellipse of eq. (4): its input range and its forms."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import (
    angle_error,
)
from reference import ellipse_level

from conic_planner import Ellipse, EllipseError, Planner
from conic_planner.fixtures import scenarios
from conic_planner.geometry.ellipse import ellipse_from_shape_values
from conic_planner.validation import MIN_SEMI_AXIS


@pytest.mark.parametrize("a, b", [(1e-200, 1.0), (10.0, 1e-200), (5.0, 0.5 * MIN_SEMI_AXIS)])
def test_semi_axes_below_the_limit_are_refused(a, b):
    with pytest.raises(EllipseError, match="at least"):
        Ellipse(128.0, 128.0, a, b, 0.0, 255.0)


def test_cones_at_the_smallest_semi_axis_are_planned(rng):
    # At MIN_SEMI_AXIS (10⁻³ px) every cone of random poses is solved and verified
    # (at 10⁻⁶ px Clarabel failed on 3 % of them, at 10⁻²⁰⁰ px on all).
    for _ in range(40):
        s = scenarios.random_scenario(rng)
        e = s.ellipse
        thin = Ellipse(e.xc, e.yc, max(e.a, 1.0), MIN_SEMI_AXIS, e.gamma_deg, e.intensity)
        planner = Planner(s.camera, s.background_range)
        (plan,) = planner.plan([thin], s.host, s.threat, s.threat_velocity, s.dt).cones
        assert plan.status == "optimal", plan.message
        assert plan.verified


def test_from_shape_matches_the_quadratic_form_of_eq_4(rng):
    for _ in range(50):
        a, b = sorted(rng.uniform(1.0, 40.0, 2), reverse=True)
        e = Ellipse(*rng.uniform(0, 256, 2), a, b, rng.uniform(-90, 90), 200.0)
        g = np.deg2rad(e.gamma_deg)
        R = np.array([[np.cos(g), -np.sin(g)], [np.sin(g), np.cos(g)]])
        S = R.T @ np.diag([a**2, b**2]) @ R
        again = ellipse_from_shape_values(e.xc, e.yc, S[0, 0], S[0, 1], S[1, 1], e.intensity)
        np.testing.assert_allclose(ellipse_level(e, again.boundary(64)), 1.0, atol=1e-9)
        np.testing.assert_allclose([again.a, again.b], [a, b], rtol=1e-12)
        np.testing.assert_allclose([again.xc, again.yc], [e.xc, e.yc])


def test_a_shape_that_is_not_positive_definite_has_no_ellipse():
    assert ellipse_from_shape_values(0.0, 0.0, 1.0, 2.0, 1.0, 100.0) is None


def test_level_and_contains_against_the_independent_quadratic_form(rng):
    e = Ellipse(100.0, 80.0, 30.0, 12.0, 35.0, 200.0)
    pixels = rng.uniform(50, 150, (500, 2))
    np.testing.assert_allclose(e.level(pixels), ellipse_level(e, pixels), rtol=1e-12)
    np.testing.assert_array_equal(e.contains(pixels), ellipse_level(e, pixels) <= 1.0)


def test_ellipse_from_shape_round_trips():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = rng.uniform(2, 50)
        e = Ellipse(
            rng.uniform(0, 99), rng.uniform(0, 99), a, rng.uniform(1, a), rng.uniform(-89, 89), 1
        )
        back = Ellipse.from_shape(e.center, e.shape_matrix, 1)
        assert (back.a, back.b) == pytest.approx((e.a, e.b), rel=1e-9)
        if e.a / e.b > 1.01:
            assert angle_error(back.gamma_deg, e.gamma_deg) < 1e-6


@pytest.mark.parametrize("grow", [0.0, -0.8, 1.5])
def test_pixels_inside_and_its_box_against_the_independent_quadratic_form(rng, grow):
    """Every pixel centre of the image that the independent form puts inside the
    (grown) ellipse is in ``pixel_box`` and marked by ``pixels_inside``, and no
    other; a box that is not empty lies within the image, also for ellipses past
    its edge."""
    H, W = 40, 56
    y, x = np.mgrid[0:H, 0:W]
    centres = np.column_stack([x.ravel(), y.ravel()]).astype(float)
    for _ in range(40):
        a = rng.uniform(1.0, 25.0)
        e = Ellipse(*rng.uniform(-10, 60, 2), a, rng.uniform(1.0, a), rng.uniform(-90, 90), 0.0)
        grown = Ellipse(e.xc, e.yc, e.a + grow, e.b + grow, e.gamma_deg, 0.0)
        want = (ellipse_level(grown, centres) <= 1.0).reshape(H, W)
        i0, i1, j0, j1 = e.pixel_box((H, W), grow)
        if i1 < i0 or j1 < j0:  # an empty box: off the image
            assert not want.any()
            continue
        assert 0 <= i0 and i1 <= W - 1 and 0 <= j0 and j1 <= H - 1
        box, inside = e.pixels_inside((H, W), grow)
        got = np.zeros((H, W), bool)
        got[box] = inside
        np.testing.assert_array_equal(got, want)
        assert not want[:j0].any() and not want[j1 + 1 :].any()
        assert not want[:, :i0].any() and not want[:, i1 + 1 :].any()
    small = Ellipse(5.0, 5.0, 2.0, 1.0, 0.0, 0.0)
    assert small.pixel_box((10, 10), -1.0) == (0, -1, 0, -1)  # nothing left of it


def test_pixel_boxes_are_pixel_box_and_quadratic_form_of_each_ellipse(rng):
    """The array form gives each ellipse's own box and form, to the bit (they are
    the same operations; NumPy's and the math module's cos and sin agree)."""
    from conic_planner.geometry.ellipse import pixel_boxes

    es = []
    for _ in range(300):
        a = rng.uniform(0.2, 60.0)
        es.append(
            Ellipse(*rng.uniform(-40, 300, 2), a, rng.uniform(0.1, a), rng.uniform(-90, 90), 0)
        )
    shapes = rng.integers(0, 260, (300, 2))
    for grow in (0.0, -1.0, 2.5):
        x = np.array([(e.xc, e.yc, e.a + grow, e.b + grow, e.gamma_deg) for e in es])
        boxes, forms = pixel_boxes(*x.T, shapes)
        for e, shape, box, form in zip(es, shapes, boxes, forms, strict=True):
            H, W = (int(v) for v in shape)
            assert tuple(box) == e.pixel_box((H, W), grow)
            if min(e.a, e.b) + grow > 0:
                assert tuple(form) == e.quadratic_form(grow)
