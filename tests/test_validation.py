"""Bad input raises the package's own ValueError subclasses, with a clear message."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import (
    Camera,
    CameraError,
    Ellipse,
    EllipseError,
    GeometryError,
    InputError,
    Planner,
    References,
    WeightsError,
    paper,
)

E = paper.SCENES["B"]


@pytest.fixture(scope="module")
def planner():
    return Planner(paper.CAMERA, paper.BACKGROUND_RANGE)


def plan(planner, host=paper.HOST, threat=paper.THREAT, vt=(0, 0, 2), dt=1.0, ellipses=E):
    return planner.plan(ellipses, host, threat, vt, dt)


def test_every_error_is_a_value_error():
    for cls in (InputError, CameraError, EllipseError, GeometryError, WeightsError):
        assert issubclass(cls, ValueError) and issubclass(cls, InputError)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"host": [0, 0]}, r"host must have shape \(3,\), got an array of shape \(2,\)"),
        ({"host": [[0, 0, 0]]}, r"host must have shape \(3,\), got an array of shape \(1, 3\)"),
        ({"host": [0, np.nan, 0]}, r"host must be finite, got \[0.0, nan, 0.0\]"),
        ({"threat": [0, 0, np.inf]}, r"threat must be finite"),
        ({"vt": "fast"}, r"threat_velocity must be a sequence of 3 finite numbers"),
        ({"vt": [1, 2, 3, 4]}, r"threat_velocity must have shape \(3,\)"),
        ({"dt": -0.5}, r"dt \(the prediction step ΔT\) must be ≥ 0 s and ≤ 10000 s, got -0.5"),
        ({"dt": np.nan}, r"dt must be finite"),
        ({"dt": "1"}, r"dt must be a finite number, got '1'"),  # no silent parsing
        ({"vt": ["0", "0", "2"]}, r"threat_velocity must be a sequence of 3 finite numbers"),
        ({"host": [True, False, True]}, r"host must be a sequence of 3 finite numbers"),
    ],
)
def test_bad_vectors_and_dt(planner, kwargs, match):
    if match is None:
        assert plan(planner, **kwargs).status == "optimal"
        return
    with pytest.raises(InputError, match=match):
        plan(planner, **kwargs)


@pytest.mark.parametrize(
    ("threat", "vt", "dt", "what"),
    [
        ([0, 0, -10], [0, 0, 0], 0.0, "threat"),  # behind the camera
        ([0, 0, 0], [0, 0, 0], 0.0, "threat"),  # at the camera
        ([0, 0, 1000], [0, 0, 0], 0.0, "threat"),  # on the background plane
        ([0, 0, 1500], [0, 0, 0], 0.0, "threat"),  # beyond it
        ([0, 0, 995], [0, 0, 10], 1.0, r"predicted threat Xt \+ dt·vt"),
        ([0, 0, 5], [0, 0, -10], 1.0, r"predicted threat Xt \+ dt·vt"),
    ],
)
def test_threat_not_between_camera_and_background(planner, threat, vt, dt, what):
    with pytest.raises(
        GeometryError,
        match=rf"the {what} must lie strictly between the camera and the background plane "
        r"\(0 < depth < λ = 1000 m along the optical axis\); its depth is",
    ):
        plan(planner, threat=threat, vt=vt, dt=dt)


def test_threat_depth_uses_the_camera_pose():
    # Looking along −Z (rotation of π about X), a threat at +Z is behind the camera.
    R = np.diag([1.0, -1.0, -1.0])
    planner = Planner(paper.CAMERA.with_pose(R=R), 1000.0)
    with pytest.raises(GeometryError, match=r"its depth is -50 m"):
        plan(planner)
    assert plan(planner, threat=[0, 0, -50]).status in {"optimal", "no_usable_cone"}


@pytest.mark.parametrize("lam", [0.0, -5.0, np.nan, np.inf, "far"])
def test_non_positive_background_range(lam):
    with pytest.raises(
        GeometryError, match=r"background_range must (be|lie in \[0.001, 1e\+07\] m)"
    ):
        Planner(paper.CAMERA, lam)


@pytest.mark.parametrize(
    ("weights", "match"),
    [
        ((0.5, -0.1, 0.3, 0.3), r"weights must be ≥ 0, got \[0.5, -0.1, 0.3, 0.3\]"),
        ((0.5, np.nan, 0.3, 0.2), r"weights must be finite"),
        ((0, 0, 0, 0), r"at least one weight must be > 0"),
        ((0.5, 0.5, 0.0), r"weights must be four numbers .* got 3"),
        ((0.2,) * 5, r"weights must be four numbers .* got 5"),
        (0.25, r"weights must be four numbers \(w1, w2, w3, w4\), got 0.25"),
        (("a", 1, 1, 1), r"weights must be four numbers"),
    ],
)
def test_bad_weights(weights, match):
    with pytest.raises(WeightsError, match=match):
        Planner(paper.CAMERA, 1000.0, weights)


@pytest.mark.parametrize("field", ["d_ref", "r_ref", "v_ref", "I_ref"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan])
def test_bad_references(field, value):
    with pytest.raises(WeightsError, match=rf"refs.{field} must be"):
        References(**{field: value})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"a": 0.0}, r"ellipse semi-axis a must be > 0, got 0.0"),
        ({"b": -3.0}, r"ellipse semi-axis b must be > 0, got -3.0"),
        ({"xc": np.nan}, r"ellipse xc must be finite, got nan"),
        ({"yc": np.inf}, r"ellipse yc must be finite"),
        ({"gamma_deg": np.nan}, r"ellipse gamma_deg must be finite"),
        ({"intensity": np.inf}, r"ellipse intensity must be finite"),
        ({"a": None}, r"ellipse semi-axis a must be a finite number, got None"),
    ],
)
def test_bad_ellipse(kwargs, match):
    fields = {"xc": 100, "yc": 100, "a": 20, "b": 10, "gamma_deg": 0, "intensity": 255}
    fields.update(kwargs)
    with pytest.raises(EllipseError, match=match):
        Ellipse(**fields)


def test_ellipses_must_be_ellipses(planner):
    match = r"ellipses\[1\] must be a conic_planner.Ellipse, got tuple"
    with pytest.raises(InputError, match=match):
        plan(planner, ellipses=[E[0], (146, 160, 19, 15, -85, 255)])
    with pytest.raises(InputError, match=r"wrap a single one in a list"):
        plan(planner, ellipses=E[0])


@pytest.mark.parametrize(
    ("R", "match"),
    [
        (np.diag([1.0, 1.0, -1.0]), r"R must be a proper rotation .* det R = -1"),
        (2.0 * np.eye(3), r"R must be a proper rotation"),
        (np.array([[1, 0.1, 0], [0, 1, 0], [0, 0, 1.0]]), r"R must be a proper rotation"),
        (np.eye(2), r"R must have shape \(3, 3\), got an array of shape \(2, 2\)"),
        (np.full((3, 3), np.nan), r"R must be finite"),
    ],
)
def test_rotation_must_be_proper(R, match):
    with pytest.raises(CameraError, match=match):
        Camera(1.0, 50.0, 50.0, 128.0, 128.0, R=R)


@pytest.mark.parametrize("field", ["f", "sx", "sy"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_intrinsics(field, value):
    args = {"f": 1.0, "sx": 50.0, "sy": 50.0, "ox": 128.0, "oy": 128.0}
    args[field] = value
    with pytest.raises(CameraError, match=rf"^{field} must be > 0, got {value}$"):
        Camera(**args)


def test_camera_position_and_planner_camera_type():
    with pytest.raises(CameraError, match=r"position must have shape \(3,\)"):
        Camera(1.0, 50.0, 50.0, 128.0, 128.0, position=[0, 0])
    with pytest.raises(CameraError, match=r"camera must be a conic_planner.Camera, got dict"):
        Planner({"f": 1}, 1000.0)
