"""Input checks shared by every public function (internal).

Each check returns the validated value or raises the package's own
:class:`~conic_planner.InputError` (or the subclass passed as ``error``) with a
message that names the argument, what was received and what was expected.

The documented plausible ranges (docs, Concepts, "Tested ranges") live here as
constants, so that every public entry point refuses the same magnitudes.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from conic_planner.exceptions import InputError

#: Largest accepted coordinate of a world point (host, threat, camera) [m]: about
#: the Earth's radius. The tests plan with hosts and threats up to this far out.
MAX_COORDINATE = 1e7
#: Largest accepted threat speed [m/s] (ten times a hypersonic vehicle).
MAX_SPEED = 1e4
#: Accepted prediction step ΔT and loop or MPC step [s].
MIN_DT, MAX_DT = 1e-6, 1e4
#: Most steps of one horizon plan (:meth:`~conic_planner.Planner.plan_horizon`).
MAX_HORIZON_STEPS = 200
#: Largest accepted host speed and acceleration limits [m/s, m/s²] (per axis).
MAX_HOST_SPEED, MAX_ACCEL = 1e5, 1e5
#: Accepted background range λ [m].
MIN_RANGE, MAX_RANGE = 1e-3, 1e7
#: Accepted pixel focal lengths ``f·sx``, ``f·sy`` [pixels] and principal point /
#: skew magnitude [pixels].
MIN_FOCAL_PX, MAX_FOCAL_PX = 1e-2, 1e8
MAX_PIXEL = 1e8
#: Smallest accepted ellipse semi-axis [pixels]: a thousandth of a pixel, far below
#: any region a detector reports. Thinner cones are numerically lines: on random
#: poses Clarabel solves every cone down to 10⁻⁴ px and fails on 3 % at 10⁻⁶ px.
MIN_SEMI_AXIS = 1e-3

#: The largest finite float: ``|x| ≤ _FLOAT_MAX`` is False for ±inf and NaN.
_FLOAT_MAX = sys.float_info.max


def is_numeric(value: Any) -> bool:
    """Whether ``value`` is a number or an array of numbers (not a bool, string or
    None): what every numeric argument must be before its checks."""
    if isinstance(value, str | bytes | bool) or value is None:
        return False
    try:
        return np.asarray(value).dtype.kind in "iuf"
    except (TypeError, ValueError):
        return False


def _numeric_array(name: str, value: Any, what: str, error: type[InputError]) -> np.ndarray:
    if isinstance(value, str | bytes) or value is None:
        raise error(f"{name} must be {what}, got {value!r}")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iuf":
            raise TypeError("not a numeric array")
        return arr.astype(float)
    except (TypeError, ValueError) as exn:
        raise error(f"{name} must be {what}, got {value!r}") from exn


def as_vector(
    name: str,
    value: Any,
    size: int = 3,
    error: type[InputError] = InputError,
    limit: float | None = None,
) -> np.ndarray:
    """Return ``value`` as a finite float vector of shape ``(size,)``, or raise.

    ``limit``, when given, bounds every component's magnitude.
    """
    # Fast path (the planner's per-frame inputs): a float or int array or a
    # list/tuple of plain numbers of the right size; one reduction checks both
    # finiteness and the limit (NaN fails every comparison).
    if type(value) is np.ndarray and value.shape == (size,) and value.dtype.kind in "fiu":
        arr = value.astype(float)
        bound = _FLOAT_MAX if limit is None else limit
        if float(abs(arr).max()) <= bound:
            return arr
    elif (
        type(value) in (list, tuple)
        and len(value) == size
        and all(type(v) in (float, int) for v in value)
    ):
        bound = _FLOAT_MAX if limit is None else limit
        if all(abs(v) <= bound for v in value):
            return np.array(value, dtype=float)
    arr = _numeric_array(name, value, f"a sequence of {size} finite numbers", error)
    if arr.shape != (size,):
        raise error(f"{name} must have shape ({size},), got an array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must be finite, got {arr.tolist()}")
    if limit is not None and float(np.max(np.abs(arr))) > limit:
        raise error(f"{name} must have components of magnitude ≤ {limit:g}, got {arr.tolist()}")
    return arr


def as_points(
    name: str, value: Any, dim: int = 3, error: type[InputError] = InputError
) -> np.ndarray:
    """Return ``value`` as finite points of shape ``(dim,)`` or ``(n, dim)``, or raise."""
    # Fast path (the loop's per-frame arrays): a numeric array of the right shape
    # whose values are all finite, checked by two array methods.
    if (
        type(value) is np.ndarray
        and value.dtype.kind in "fiu"
        and value.ndim in (1, 2)
        and value.shape[-1] == dim
    ):
        arr = value.astype(float)
        if np.isfinite(arr).all():
            return arr
    arr = _numeric_array(name, value, f"finite points of shape ({dim},) or (n, {dim})", error)
    if arr.ndim not in (1, 2) or arr.shape[-1] != dim:
        raise error(
            f"{name} must have shape ({dim},) or (n, {dim}), got an array of shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise error(f"{name} must be finite, got non-finite values")
    return arr


def as_scalar(
    name: str,
    value: Any,
    error: type[InputError] = InputError,
    limit: float | None = None,
) -> float:
    """Return ``value`` as a finite float (of magnitude ≤ ``limit``), or raise."""
    if isinstance(value, bool | str | bytes) or value is None:
        raise error(f"{name} must be a finite number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError) as exn:
        raise error(f"{name} must be a finite number, got {value!r}") from exn
    if not math.isfinite(x):
        raise error(f"{name} must be finite, got {x}")
    if limit is not None and abs(x) > limit:
        raise error(f"{name} must have magnitude ≤ {limit:g}, got {x:g}")
    return x


def as_positive(
    name: str,
    value: Any,
    error: type[InputError] = InputError,
    limit: float | None = None,
) -> float:
    """Return ``value`` as a finite float > 0 (and ≤ ``limit``), or raise."""
    x = as_scalar(name, value, error)
    if x <= 0.0:
        raise error(f"{name} must be > 0, got {x}")
    if limit is not None and x > limit:
        raise error(f"{name} must be ≤ {limit:g}, got {x:g}")
    return x


def as_in_range(
    name: str, value: Any, lo: float, hi: float, error: type[InputError] = InputError, unit=""
) -> float:
    """Return ``value`` as a finite float in ``[lo, hi]``, or raise."""
    x = as_scalar(name, value, error)
    if not lo <= x <= hi:
        if math.isinf(hi):
            raise error(f"{name} must be ≥ {lo:g}{unit}, got {x:g}")
        raise error(f"{name} must lie in [{lo:g}, {hi:g}]{unit}, got {x:g}")
    return x


def as_int(name: str, value: Any, minimum: int = 0, error: type[InputError] = InputError) -> int:
    """Return ``value`` as a whole number ≥ ``minimum``, or raise."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if not (isinstance(value, float | np.floating) and float(value).is_integer()):
            raise error(f"{name} must be a whole number ≥ {minimum}, got {value!r}")
    n = int(value)
    if n < minimum:
        raise error(f"{name} must be a whole number ≥ {minimum}, got {n}")
    return n


def as_bool(name: str, value: Any, error: type[InputError] = InputError) -> bool:
    """Return ``value`` if it is a bool (or numpy bool), or raise."""
    if not isinstance(value, bool | np.bool_):
        raise error(f"{name} must be True or False, got {value!r}")
    return bool(value)


def as_choice(name: str, value: Any, choices: tuple, error: type[InputError] = InputError):
    """Return ``value`` if it is one of ``choices``, or raise."""
    if not isinstance(value, str) or value not in choices:
        raise error(f"{name} must be one of {choices}, got {value!r}")
    return value


def as_generator(name: str, value: Any, allow_none: bool = False):
    """Return ``value`` if it is a :class:`numpy.random.Generator` (or None, when
    allowed: then a fresh unseeded one), or raise."""
    if value is None and allow_none:
        return np.random.default_rng()
    if not isinstance(value, np.random.Generator):
        raise InputError(
            f"{name} must be a numpy.random.Generator (np.random.default_rng(seed))"
            + (" or None" if allow_none else "")
            + f", got {type(value).__name__}"
        )
    return value
