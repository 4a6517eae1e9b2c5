"""Input checks shared by the public constructors (internal)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .exceptions import InputError


def as_vector(
    name: str, value: Any, size: int = 3, error: type[InputError] = InputError
) -> np.ndarray:
    """Return ``value`` as a finite float vector of shape ``(size,)``, or raise."""
    try:
        if np.asarray(value).dtype.kind not in "iuf":
            raise TypeError("not a numeric array")
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exn:
        raise error(f"{name} must be a sequence of {size} finite numbers, got {value!r}") from exn
    if arr.shape != (size,):
        raise error(f"{name} must have shape ({size},), got an array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must be finite, got {arr.tolist()}")
    return arr


def as_scalar(name: str, value: Any, error: type[InputError] = InputError) -> float:
    """Return ``value`` as a finite float, or raise."""
    if isinstance(value, bool | str | bytes):
        raise error(f"{name} must be a finite number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exn:
        raise error(f"{name} must be a finite number, got {value!r}") from exn
    if not math.isfinite(x):
        raise error(f"{name} must be finite, got {x}")
    return x


def as_positive(name: str, value: Any, error: type[InputError] = InputError) -> float:
    """Return ``value`` as a finite float > 0, or raise."""
    x = as_scalar(name, value, error)
    if x <= 0.0:
        raise error(f"{name} must be > 0, got {x}")
    return x
