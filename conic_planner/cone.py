"""The elliptic cone of host positions, eqs. (7) and (12).

A pixel ellipse (eq. (4)) seen on the background plane at depth λ along the
optical axis is the world ellipse ``E_ell,world = {p0 + M u : ‖u‖ ≤ 1}``. The cone
of host positions that put the predicted threat ``X̂t = Xt + ΔT vt`` in front of it
is (eq. (12))

.. math::

    \\mathcal{E}_{cone,predict} = \\{ \\hat X_t + v (X_{ell} - \\hat X_t) \\mid
        X_{ell} \\in \\mathcal{E}_{ell,world},\\ v \\le 0 \\}.

With ``n`` the optical axis and ``d = p0 − X̂t`` the cone's axis, the axial
parameter is affine in X, ``v(X) = nᵀ(X − X̂t) / nᵀd``, and membership is the exact
second-order-cone constraint (the directrix condition ``‖u‖ ≤ 1`` multiplied by
``|v| nᵀd``)

.. math::

    \\| H (X - \\hat X_t) \\|_2 \\le -n^T (X - \\hat X_t), \\qquad
    H = (n^T d)\\, M^+ \\left(I - \\frac{d\\, n^T}{n^T d}\\right),

which also implies ``v ≤ 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import MAX_COORDINATE, MAX_RANGE, MIN_RANGE, as_in_range, as_points, as_vector
from .camera import Camera
from .ellipse import Ellipse
from .exceptions import CameraError, GeometryError, InputError

__all__ = ["ConeBatch", "EllipticCone", "check_between", "check_ellipses"]


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def check_between(camera: Camera, point: NDArray[np.float64], lam: float, name: str) -> float:
    """The depth of ``point`` along ``camera``'s optical axis [m], which must lie in
    ``(0, λ)``: a cone's apex (the threat) strictly between the camera and the
    background plane (§II). Raises :class:`GeometryError` otherwise."""
    depth = float(camera.R[2] @ (point - camera.position))
    if not 0.0 < depth < lam:
        raise GeometryError(
            f"the {name} must lie strictly between the camera and the background "
            f"plane (0 < depth < λ = {lam:g} m along the optical axis); its depth is "
            f"{depth:.6g} m"
        )
    return depth


def check_ellipses(ellipses: object) -> list[Ellipse]:
    """``ellipses`` as a list of :class:`Ellipse`, or :class:`InputError`."""
    if isinstance(ellipses, Ellipse):
        raise InputError("ellipses must be a sequence of Ellipse; wrap a single one in a list")
    if isinstance(ellipses, str | bytes):
        raise InputError(f"ellipses must be a sequence of conic_planner.Ellipse, got {ellipses!r}")
    try:
        items = list(ellipses)  # type: ignore[call-overload]
    except TypeError as exn:
        raise InputError(
            f"ellipses must be a sequence of conic_planner.Ellipse, got {type(ellipses).__name__}"
        ) from exn
    for i, e in enumerate(items):
        if not isinstance(e, Ellipse):
            raise InputError(
                f"ellipses[{i}] must be a conic_planner.Ellipse, got {type(e).__name__}"
            )
    return items


@dataclass(frozen=True, eq=False)
class ConeBatch:
    """The cones of k ellipses that share one camera, λ and apex, as arrays.

    The planner works on these arrays (every per-cone quantity at once);
    :meth:`cones` gives the :class:`EllipticCone` objects, which are views of them.

    Attributes:
        apex: ``X̂t`` (3,) [m].
        normal: ``n`` (3,), the unit optical axis.
        background_range: λ [m].
        plane_distance: ``D = nᵀd`` [m], the same for every cone (all ``p0`` lie on
            the plane).
        centers: ``p0`` (k, 3) [m].
        directrices: ``M`` (k, 3, 2) [m].
        soc_matrices: ``H`` (k, 2, 3).
        equivalent_radii: ``√(ab)`` (k,) [m].
        intensities: (k,).
    """

    apex: NDArray[np.float64]
    normal: NDArray[np.float64]
    background_range: float
    plane_distance: float
    centers: NDArray[np.float64]
    directrices: NDArray[np.float64]
    soc_matrices: NDArray[np.float64]
    equivalent_radii: NDArray[np.float64]
    intensities: NDArray[np.float64]

    @classmethod
    def build(
        cls,
        camera: Camera,
        ellipses: Sequence[Ellipse],
        background_range: float,
        apex: ArrayLike,
    ) -> ConeBatch:
        """Map pixel ellipses to their cones, eqs. (4)–(7) and (12), all at once.

        Args:
            camera: The current camera (its pose defines the background plane).
            ellipses: The pixel ellipses of eq. (4).
            background_range: λ [m], depth of the background plane, in [10⁻³, 10⁷].
            apex: The cones' apex, normally the predicted threat ``X̂t`` [m].

        Raises:
            GeometryError: if the apex is not strictly between the camera and the
                background plane (``0 < depth < λ``).
        """
        if not isinstance(camera, Camera):
            raise CameraError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
        ellipses = check_ellipses(ellipses)
        lam = as_in_range(
            "background_range", background_range, MIN_RANGE, MAX_RANGE, GeometryError, " m"
        )
        apex = as_vector("apex", apex, 3, GeometryError, MAX_COORDINATE)
        depth = check_between(camera, apex, lam, "cone apex (predicted threat)")
        k = len(ellipses)
        origin, J = camera.plane_map(lam)
        n = _readonly(camera.R[2])
        centers = np.array([[e.xc, e.yc] for e in ellipses]).reshape(k, 2)
        A = np.array([e.A for e in ellipses]).reshape(k, 2, 2)
        A_inv = np.array([e.A_inv for e in ellipses]).reshape(k, 2, 2)
        p0 = origin + centers @ J.T  # (k, 3)
        M = np.einsum("ij,kjl->kil", J, A)  # (k, 3, 2)
        # M⁺ = A⁻¹ J⁺ with J⁺ = (JᵀJ)⁻¹ Jᵀ: exact for any ellipse aspect ratio.
        JtJ = J.T @ J
        M_pinv = np.einsum("kij,jl->kil", A_inv, np.linalg.solve(JtJ, J.T))  # (k, 2, 3)
        d = p0 - apex
        nd = lam - depth  # nᵀd, the same for every cone
        # H = nd · M⁺ (I − d nᵀ / nd) = nd M⁺ − (M⁺ d) nᵀ.
        H = nd * M_pinv - np.einsum("kij,kj->ki", M_pinv, d)[:, :, None] * n[None, None, :]
        # √(ab) of the world ellipse: det(MᵀM)^{1/4} = √(ab)_pixels · det(JᵀJ)^{1/4}.
        scale = float(np.linalg.det(JtJ)) ** 0.25
        radii = np.array([np.sqrt(e.a * e.b) for e in ellipses]).reshape(k) * scale
        intensities = np.array([e.intensity for e in ellipses], dtype=float).reshape(k)
        for arr in (p0, M, H, radii, intensities):
            arr.setflags(write=False)
        return cls(_readonly(apex), n, lam, nd, p0, M, H, radii, intensities)

    def __len__(self) -> int:
        return len(self.centers)

    def cones(self) -> list[EllipticCone]:
        """One :class:`EllipticCone` per ellipse, in input order."""
        return [
            EllipticCone(
                self.apex,
                self.centers[k],
                self.directrices[k],
                self.normal,
                self.background_range,
                float(self.intensities[k]),
                self.soc_matrices[k],
                float(self.equivalent_radii[k]),
            )
            for k in range(len(self))
        ]


@dataclass(frozen=True, eq=False)
class EllipticCone:
    """One candidate cone of eq. (12), built by :meth:`from_ellipse` or
    :meth:`from_ellipses`.

    Attributes:
        apex: The cone's apex, the predicted threat ``X̂t`` [m].
        center: ``p0``, the world ellipse's centre on the background plane [m].
        directrix: ``M`` (3x2): ``X_ell = p0 + M u`` for ``‖u‖ ≤ 1`` [m].
        normal: ``n``, the unit optical axis ``Rᵀ e3`` (normal of the plane).
        background_range: λ, depth of the background plane [m].
        intensity: The region's visibility score (``J_visibility = −intensity``).
        soc_matrix: ``H`` (2x3) of the SOC form above.
        equivalent_radius: ``√(ab)`` of eq. (10), the world ellipse's semi-axes'
            geometric mean [m].
    """

    apex: NDArray[np.float64]
    center: NDArray[np.float64]
    directrix: NDArray[np.float64]
    normal: NDArray[np.float64]
    background_range: float
    intensity: float
    soc_matrix: NDArray[np.float64]
    equivalent_radius: float

    @classmethod
    def from_ellipse(
        cls,
        camera: Camera,
        ellipse: Ellipse,
        background_range: float,
        apex: ArrayLike,
    ) -> EllipticCone:
        """Map a pixel ellipse to its cone, eqs. (4)–(7) and (12).

        Args:
            camera: The current camera (its pose defines the background plane).
            ellipse: The pixel ellipse of eq. (4).
            background_range: λ [m], depth of the background plane, in [10⁻³, 10⁷].
            apex: The cone's apex, normally the predicted threat ``X̂t`` [m].

        Raises:
            GeometryError: if the apex is not strictly between the camera and the
                background plane (``0 < depth < λ``).
        """
        return cls.from_ellipses(camera, [ellipse], background_range, apex)[0]

    @classmethod
    def from_ellipses(
        cls,
        camera: Camera,
        ellipses: Sequence[Ellipse],
        background_range: float,
        apex: ArrayLike,
    ) -> list[EllipticCone]:
        """The cones of several pixel ellipses with one apex, computed together.

        Same arguments as :meth:`from_ellipse`, with a sequence of ellipses.
        """
        return ConeBatch.build(camera, ellipses, background_range, apex).cones()

    @cached_property
    def axis(self) -> NDArray[np.float64]:
        """``d = p0 − X̂t``, from the apex to the world ellipse's centre [m]."""
        return _readonly(self.center - self.apex)

    @cached_property
    def axial_gradient(self) -> NDArray[np.float64]:
        """``c = n / nᵀd``, so that ``v(X) = cᵀ (X − X̂t)`` [1/m]."""
        return _readonly(self.normal / float(self.normal @ self.axis))

    @cached_property
    def plane_distance(self) -> float:
        """``D = nᵀd = λ − nᵀ(X̂t − camera position)``, the apex's distance to the
        background plane along the optical axis [m], > 0."""
        return float(self.normal @ self.axis)

    def axial_parameter(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """The axial parameter v of eq. (7) at world points ``X`` (v ≤ 0 behind the apex).

        ``X`` has shape ``(3,)`` or ``(n, 3)`` [m].
        """
        X = as_points("X", X, 3, GeometryError)
        return (X - self.apex) @ self.axial_gradient

    def coordinates(self, X: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Invert eq. (7): return ``(u, v)`` with ``X = X̂t + v (p0 + M u − X̂t)``.

        ``X`` has shape ``(3,)`` or ``(n, 3)``; ``u`` has shape ``(..., 2)``. At the
        apex (``v = 0``) ``u`` is undefined and returned as NaN.
        """
        X = as_points("X", X, 3, GeometryError)
        v = (X - self.apex) @ self.axial_gradient
        w = (X - self.apex) @ self.soc_matrix.T
        denom = self.plane_distance * np.asarray(v)[..., None]
        safe = np.where(denom == 0.0, 1.0, denom)
        u = np.where(denom == 0.0, np.nan, w / safe)
        return u, v

    def point(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """The parametric point ``X̂t + v (p0 + M u − X̂t)`` of eq. (7) [m].

        ``u`` has shape ``(2,)`` or ``(n, 2)``, ``v`` a scalar or shape ``(n,)``.
        """
        u = as_points("u", u, 2, GeometryError)
        v_arr = np.asarray(v, dtype=float) if _is_numeric(v) else None
        if v_arr is None or v_arr.ndim > 1 or not np.all(np.isfinite(v_arr)):
            raise GeometryError(f"v must be a finite number or a 1-D array of them, got {v!r}")
        if u.ndim == 2 and v_arr.ndim == 1 and len(v_arr) != len(u):
            raise GeometryError(
                f"u and v must have matching lengths, got {len(u)} points u and {len(v_arr)} v"
            )
        x_ell = self.center + u @ self.directrix.T
        return self.apex + v_arr[..., None] * (x_ell - self.apex)

    def margin(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """Signed slack of the SOC form [m]: ``−nᵀ(X − X̂t) − ‖H (X − X̂t)‖``.

        Non-negative exactly when ``X`` is in the cone. Equal to
        ``|v| nᵀd (1 − ‖u‖)`` for ``v ≤ 0``. ``X`` has shape ``(3,)`` or ``(n, 3)``.
        """
        Y = as_points("X", X, 3, GeometryError) - self.apex
        w = Y @ self.soc_matrix.T
        return -(Y @ self.normal) - np.sqrt(np.sum(w * w, axis=-1))

    def margin_tolerance(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """Round-off allowance on :meth:`margin` at ``X`` [m]: ``10⁻⁷ (1 m + ‖X − X̂t‖)``.

        The margin scales with the distance from the apex (it is
        ``|v| nᵀd (1 − ‖u‖)``), and Clarabel's feasibility tolerance is 10⁻⁸
        relative; 10⁻⁷ of that distance leaves room for both.
        """
        Y = as_points("X", X, 3, GeometryError) - self.apex
        return 1e-7 * (1.0 + np.sqrt(np.sum(Y * Y, axis=-1)))

    def contains(self, X: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_] | bool:
        """Whether ``X`` is in the cone, i.e. ``margin(X) ≥ −tol`` [m]."""
        tol = as_in_range("tol", tol, 0.0, np.inf, GeometryError, " m")
        return self.margin(X) >= -tol

    def standoff_parameter(self, min_standoff: float) -> float:
        """The largest axial parameter v that keeps ``min_standoff`` σ [m].

        Inside the cone every ``X_ell`` lies on the background plane, so
        ``‖X − X̂t‖ ≥ |nᵀ(X − X̂t)| = |v| D`` (D = :attr:`plane_distance`);
        ``v ≤ −σ / D`` is the linear, sufficient stand-off constraint.
        """
        sigma = as_in_range("min_standoff", min_standoff, 0.0, MAX_COORDINATE, GeometryError, " m")
        return -sigma / self.plane_distance

    def nearest_axis_parameter(self, X: ArrayLike, min_standoff: float = 0.0) -> float:
        """The v of the point of the axis ray nearest ``X`` (§III.E), at most
        :meth:`standoff_parameter` so that the point keeps the stand-off."""
        X = as_vector("X", X, 3, GeometryError)
        d = self.axis
        v = float(d @ (X - self.apex)) / float(d @ d)
        return min(self.standoff_parameter(min_standoff), v)

    def nearest_axis_point(self, X: ArrayLike, min_standoff: float = 0.0) -> NDArray[np.float64]:
        """Nearest point to ``X`` on the axis ray ``{X̂t + v d : v ≤ −σ/D}`` (§III.E) [m]."""
        return self.apex + self.nearest_axis_parameter(X, min_standoff) * self.axis


def _is_numeric(value: object) -> bool:
    if isinstance(value, str | bytes | bool) or value is None:
        return False
    try:
        return np.asarray(value).dtype.kind in "iuf"
    except (TypeError, ValueError):
        return False
