"""The threat's state: a constant-velocity Kalman filter (§II.B, §III.E).

The paper assumes the host tracks the threat with "a Kalman filter with a constant
velocity model" and knows the threat's pixel and range (§II.B); the cone apex is
the predicted threat ``X̂t = Xt + ΔT vt`` (eq. (12)). :class:`ThreatFilter` is that
filter, with filterpy's names (``x``, ``P``, ``F``, ``Q``, ``H``, ``R``,
``predict``/``update``, ``x_prior``/``x_post``) on 1-D arrays, and
:func:`measurement_from_pixel` turns a pixel and a range into the filter's world
measurement and its covariance.

State ``x = [X, Y, Z, vx, vy, vz]`` [m, m/s] in world coordinates. Per axis the
model is the discretised constant-velocity one with white-noise acceleration of
standard deviation ``accel_std``:

.. math::

    F = \\begin{bmatrix} I & Δt\\,I \\\\ 0 & I \\end{bmatrix}, \\qquad
    Q = σ_a^2 \\begin{bmatrix} Δt^4/4\\,I & Δt^3/2\\,I \\\\ Δt^3/2\\,I & Δt^2\\,I
    \\end{bmatrix}, \\qquad H = [I\\ 0],

which is filterpy's ``Q_discrete_white_noise(dim=2, dt, var=σ_a², block_size=3,
order_by_dim=False)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.camera import Camera
from conic_planner.model.uncertainty import chi2_quantile_3
from conic_planner.validation import (
    MAX_COORDINATE,
    MAX_DT,
    as_in_range,
    as_points,
    as_positive,
    as_vector,
    is_numeric,
)

__all__ = ["FilterUpdate", "ThreatFilter", "as_covariance", "is_spd", "measurement_from_pixel"]

_I3, _I6 = np.eye(3), np.eye(6)
_H = np.hstack([_I3, np.zeros((3, 3))])  # the filter's measurement matrix [I 0]
for _fixed in (_I3, _I6, _H):
    _fixed.setflags(write=False)


#: A covariance is symmetric when ``|aᵢⱼ − aⱼᵢ| ≤ SYM_ATOL·max|a| + SYM_RTOL·|aⱼᵢ|``
#: (both checks of :func:`as_covariance`, the scalar one and NumPy's, use these).
_SYM_ATOL, _SYM_RTOL = 1e-12, 1e-9


def is_spd(a: list[list[float]]) -> bool:
    """Whether the square matrix ``a`` (nested lists) is finite, symmetric to the
    tolerance of :func:`as_covariance` and positive definite (its Cholesky pivots,
    taken from the lower triangle as LAPACK's, are > 0): scalar arithmetic, for the
    small covariances of a filter step."""
    n = len(a)
    flat = [v for row in a for v in row]
    if not all(math.isfinite(v) for v in flat):
        return False
    atol = _SYM_ATOL * (max(abs(v) for v in flat) or 1.0)
    for i in range(n):
        for j in range(i):
            if abs(a[i][j] - a[j][i]) > atol + _SYM_RTOL * min(abs(a[i][j]), abs(a[j][i])):
                return False
    L = [[0.0] * n for _ in range(n)]
    for j in range(n):
        d = a[j][j] - sum(L[j][k] * L[j][k] for k in range(j))
        if not d > 0.0:
            return False
        L[j][j] = math.sqrt(d)
        for i in range(j + 1, n):
            L[i][j] = (a[i][j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    return True


def as_covariance(name: str, value: ArrayLike, dim: int) -> NDArray[np.float64]:
    """A finite, symmetric positive definite ``dim × dim`` covariance, or raise."""
    if (
        type(value) is np.ndarray
        and value.shape == (dim, dim)
        and value.dtype.kind == "f"
        and is_spd(value.tolist())
    ):
        return value.astype(float)
    arr = as_points(name, value, dim)
    if arr.shape != (dim, dim):
        raise InputError(f"{name} must have shape ({dim}, {dim}), got {arr.shape}")
    # np.allclose(arr, arr.T, rtol=_SYM_RTOL, atol=_SYM_ATOL max|arr|), in fewer calls.
    mag = np.abs(arr)
    atol = _SYM_ATOL * (float(mag.max()) or 1.0)
    if not bool(np.all(np.abs(arr - arr.T) <= atol + _SYM_RTOL * mag.T)):
        raise InputError(f"{name} must be symmetric")
    try:
        np.linalg.cholesky(arr)
    except np.linalg.LinAlgError as exn:
        raise InputError(f"{name} must be positive definite") from exn
    return arr


@dataclass(frozen=True)
class FilterUpdate:
    """What one :meth:`ThreatFilter.update` did.

    Attributes:
        accepted: Whether the measurement changed the state (False when it was
            gated out, or when there was none).
        initialised: Whether this update initialised the filter.
        nis: The normalised innovation squared ``yᵀ S⁻¹ y`` (None when there was
            no innovation: no measurement, or the initialising one).
        reason: Why the measurement was not used ("" when it was).
    """

    accepted: bool
    initialised: bool = False
    nis: float | None = None
    reason: str = ""


class ThreatFilter:
    """Constant-velocity Kalman filter of the threat (§II.B, §III.E).

    Args:
        accel_std: σ_a, the white-noise acceleration's standard deviation [m/s²],
            > 0: how far the threat may depart from constant velocity.
        measurement_std: Standard deviation of each position measurement
            component [m], > 0; the default ``R = measurement_std² I`` of
            :meth:`update` (each call may pass its own R, e.g. from
            :func:`measurement_from_pixel`).
        initial_velocity_std: Standard deviation of the velocity at the first
            update [m/s], > 0 (the velocity starts at zero).
        gate: Optional probability in (0, 1): a measurement whose NIS exceeds the
            chi-square quantile of ``gate`` (3 degrees of freedom) is rejected,
            reported and leaves the state unchanged. None: no gate.

    Attributes follow filterpy: ``x`` (6,), ``P`` (6, 6), ``F``, ``Q`` (of the last
    :meth:`predict`), ``H`` (3 × 6, the fixed ``[I 0]``, read-only), ``R`` (3, 3),
    ``x_prior``/``P_prior`` and ``x_post``/``P_post``, ``y`` and ``S`` (the last
    innovation and its covariance).

    Example:
        >>> f = ThreatFilter(accel_std=1.0, measurement_std=0.5, initial_velocity_std=10.0)
        >>> f.update([0.0, 0.0, 50.0]).initialised
        True
        >>> f.predict(0.1); f.update([0.0, -0.5, 50.2]).accepted
        True
    """

    def __init__(
        self,
        accel_std: float,
        measurement_std: float,
        initial_velocity_std: float,
        gate: float | None = None,
    ) -> None:
        self.accel_std = as_positive("accel_std", accel_std)
        self.measurement_std = as_positive("measurement_std", measurement_std)
        self.initial_velocity_std = as_positive("initial_velocity_std", initial_velocity_std)
        self.gate = None if gate is None else as_in_range("gate", gate, 0.0, 1.0)
        self.gate_threshold = None if gate is None else chi2_quantile_3(self.gate)
        self.x = np.zeros(6)
        self.P = np.eye(6)
        self.F = np.eye(6)
        self.Q = np.zeros((6, 6))
        self.R = self.measurement_std**2 * np.eye(3)
        self.y = np.zeros(3)
        self.S = np.zeros((3, 3))
        self.nis: float | None = None
        self.initialised = False
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self._model: tuple | None = None  # (dt, σa, F, Q) of the last step's model

    def _model_for(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(F, Q)`` for a step of ``dt`` [s] (read-only arrays), kept while ``dt``
        and ``accel_std`` stay the same: a loop steps at one rate."""
        key = (dt, self.accel_std)
        if self._model is None or self._model[0:2] != key:
            F, Q = self.transition(dt), self.process_noise(dt)
            F.setflags(write=False)
            Q.setflags(write=False)
            self._model = (*key, F, Q)
        return self._model[2], self._model[3]

    @staticmethod
    def transition(dt: float) -> NDArray[np.float64]:
        """``F`` of the constant-velocity model for a step of ``dt`` [s]."""
        F = np.eye(6)
        F[0:3, 3:6] = dt * np.eye(3)
        return F

    def process_noise(self, dt: float) -> NDArray[np.float64]:
        """``Q`` of the white-noise acceleration model for a step of ``dt`` [s]."""
        a2 = self.accel_std**2
        Q = np.zeros((6, 6))  # kron([[dt⁴/4, dt³/2], [dt³/2, dt²]] σa², I₃)
        i = np.arange(3)
        Q[i, i] = a2 * (dt**4 / 4)
        Q[i, i + 3] = Q[i + 3, i] = a2 * (dt**3 / 2)
        Q[i + 3, i + 3] = a2 * dt**2
        return Q

    def predict(self, dt: float) -> None:
        """Propagate the state by ``dt`` [s] (≥ 0, irregular steps and 0 allowed):
        ``x = F x``, ``P = F P Fᵀ + Q``. Before the first update it does nothing
        but record the prior."""
        dt = as_in_range("dt", dt, 0.0, MAX_DT, InputError, " s")
        if self.initialised:
            F, Q = self._model_for(dt)
            self.F, self.Q = F.copy(), Q.copy()
            self.x = F @ self.x
            self.P = F @ self.P @ F.T + Q
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(self, z: ArrayLike | None, R: ArrayLike | None = None) -> FilterUpdate:
        """Fuse a position measurement ``z`` [m] with covariance ``R`` (3 × 3,
        default :attr:`R`), or none (``z=None``: the prior is kept, as filterpy).

        The first measurement initialises the state: position ``z``, velocity
        zero, covariance ``diag(R, initial_velocity_std² I)``. Later ones use the
        Joseph form ``P = (I − KH) P (I − KH)ᵀ + K R Kᵀ``, as filterpy does.

        Raises:
            InputError: for a measurement that is not three finite numbers, or an
                R that is not a symmetric positive definite 3 × 3 matrix.
        """
        if z is None:
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            self.nis = None
            return FilterUpdate(False, reason="no measurement")
        z = as_vector("z", z, 3, InputError, MAX_COORDINATE)
        R = self.R if R is None else as_covariance("R", R, 3)
        if not self.initialised:
            self.x = np.concatenate([z, np.zeros(3)])
            self.P = np.zeros((6, 6))
            self.P[0:3, 0:3] = R
            self.P[3:6, 3:6] = self.initial_velocity_std**2 * np.eye(3)
            self.initialised = True
            self.nis = None
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            return FilterUpdate(True, initialised=True)
        # H = [I 0]: H x, P Hᵀ and H P Hᵀ are slices (the same values as the products).
        y = z - self.x[0:3]
        PHT = self.P[:, 0:3].copy()  # contiguous, as the product was
        S = PHT[0:3] + R
        SI = np.linalg.inv(S)
        nis = float(y @ SI @ y)
        self.y, self.S, self.nis = y, S, nis
        if self.gate_threshold is not None and nis > self.gate_threshold:
            self.x_post, self.P_post = self.x.copy(), self.P.copy()
            return FilterUpdate(
                False,
                nis=nis,
                reason=(
                    f"gated out: NIS {nis:.3g} > {self.gate_threshold:.3g}, the chi-square "
                    f"quantile of {self.gate:g} with 3 degrees of freedom"
                ),
            )
        K = PHT @ SI
        self.x = self.x + K @ y
        I_KH = _I6.copy()
        I_KH[:, 0:3] -= K  # I − K H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        return FilterUpdate(True, nis=nis)

    @property
    def H(self) -> NDArray[np.float64]:
        """The measurement matrix ``[I 0]`` (3 × 6, read-only): the filter measures
        the position, and :meth:`update` relies on that form."""
        return _H

    @property
    def position(self) -> NDArray[np.float64]:
        """The threat's estimated position ``Xt`` [m]."""
        return self.x[0:3].copy()

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The threat's estimated velocity ``vt`` [m/s]."""
        return self.x[3:6].copy()

    def predicted(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(mean, cov)`` of the position ``dt`` [s] ahead, without changing the
        filter: the cone apex ``X̂t = Xt + ΔT vt`` of eq. (12) and its 3 × 3
        covariance (the position block of ``F P Fᵀ + Q``)."""
        dt = as_in_range("dt", dt, 0.0, MAX_DT, InputError, " s")
        F, Q = self._model_for(dt)
        P = F @ self.P @ F.T + Q
        return (F @ self.x)[0:3], P[0:3, 0:3]


def measurement_from_pixel(
    camera: Camera,
    pixel: ArrayLike,
    range: float,
    pixel_std: float | ArrayLike,
    range_std: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The threat's world position from its pixel and range, with its covariance.

    §II.B: the host knows the threat's location in the image and its range. With
    ``w = Rᵀ K⁻¹ [x, y, 1]ᵀ`` the line of sight and ``r̂ = w/‖w‖``, the measurement
    is ``z = position + ρ r̂`` (ρ the Euclidean range [m]); its covariance is the
    first-order propagation ``J diag(σx², σy², σρ²) Jᵀ`` with ``∂z/∂ρ = r̂`` and
    ``∂z/∂(x, y) = ρ (I − r̂ r̂ᵀ)/‖w‖ · Rᵀ K⁻¹[:, :2]``.

    Args:
        camera: The camera that saw the threat (pose and intrinsics).
        pixel: The threat's pixel ``(x, y)``.
        range: ρ, the distance from the camera to the threat [m], > 0.
        pixel_std: Standard deviation of the pixel [pixels]: one number, or one
            per image axis.
        range_std: Standard deviation of the range [m], > 0.

    Returns:
        ``(z, R)``: the world position [m] and its 3 × 3 covariance [m²].
    """
    if not isinstance(camera, Camera):
        raise InputError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
    px = as_vector("pixel", pixel, 2)
    rho = as_positive("range", range, InputError, MAX_COORDINATE)
    if type(pixel_std) in (float, int) and 0 < pixel_std < math.inf:
        sx = sy = float(pixel_std)  # one plain number: the loop's case
    else:
        std = np.atleast_1d(np.asarray(pixel_std, dtype=float)) if is_numeric(pixel_std) else None
        if (
            std is None
            or std.shape not in ((1,), (2,))
            or not np.all(np.isfinite(std))
            or np.any(std <= 0)
        ):
            raise InputError(f"pixel_std must be one or two finite numbers > 0, got {pixel_std!r}")
        sx, sy = (std[0], std[0]) if std.shape == (1,) else std
    s_rho = as_positive("range_std", range_std)
    B = camera.R.T @ camera.K_inv  # world ray per homogeneous pixel
    w = B @ np.array([px[0], px[1], 1.0])
    norm = float(np.linalg.norm(w))
    r_hat = w / norm
    z = camera.position + rho * r_hat
    J = np.empty((3, 3))
    J[:, 0:2] = rho * (_I3 - np.outer(r_hat, r_hat)) / norm @ B[:, 0:2]
    J[:, 2] = r_hat
    cov = J @ np.diag([sx * sx, sy * sy, s_rho * s_rho]) @ J.T
    return z, 0.5 * (cov + cov.T)
