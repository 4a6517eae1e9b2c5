"""The exception hierarchy: every bad-input error is the package's own and a
ValueError, and each public function raises the subclass of its input."""

from __future__ import annotations

import inspect

import pytest

import conic_planner
from conic_planner import (
    Camera,
    CameraError,
    ConicPlannerError,
    Ellipse,
    EllipseError,
    GeometryError,
    InputError,
    ModelError,
    Planner,
    Weights,
    WeightsError,
    exceptions,
    paper,
)

INPUT_ERRORS = (CameraError, EllipseError, GeometryError, WeightsError, exceptions.ImageError)


def test_every_exception_class_is_exported_and_the_packages_own():
    classes = {
        name: obj
        for name, obj in vars(exceptions).items()
        if inspect.isclass(obj)
        and issubclass(obj, Exception)
        and obj.__module__ == exceptions.__name__
    }
    assert set(classes) <= set(conic_planner.__all__)
    for cls in classes.values():
        assert issubclass(cls, ConicPlannerError)


@pytest.mark.parametrize("cls", INPUT_ERRORS)
def test_bad_input_errors_are_value_errors(cls):
    assert issubclass(cls, InputError) and issubclass(cls, ValueError)


def test_a_bug_in_the_model_is_not_a_value_error():
    assert not issubclass(ModelError, ValueError)


@pytest.mark.parametrize(
    "call, error",
    [
        (lambda: Camera(0.0, 50, 50, 128, 128), CameraError),
        (lambda: Ellipse(0, 0, -1, 1, 0, 255), EllipseError),
        (lambda: Weights.coerce((0, 0, 0, 0)), WeightsError),
        (lambda: Planner(paper.CAMERA, -5.0), GeometryError),
        (
            lambda: Planner(paper.CAMERA, 1000.0).plan([], None, [0, 0, 2000], [0, 0, 0], 1),
            GeometryError,
        ),
    ],
)
def test_each_input_raises_its_own_subclass(call, error):
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, ValueError) and str(info.value)
