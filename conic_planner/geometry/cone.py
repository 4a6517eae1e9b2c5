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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import CameraError, GeometryError, InputError
from conic_planner.geometry.camera import Camera
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.geometry.kernels import axis_parameter, soc_margin
from conic_planner.validation import (
    MAX_COORDINATE,
    MAX_RANGE,
    MIN_RANGE,
    as_in_range,
    as_points,
    as_vector,
    is_numeric,
)

__all__ = ["ConeBatch", "EllipticCone", "check_between", "check_ellipses", "point_margin"]


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def point_margin(cone: EllipticCone, X: Sequence[float]) -> float:
    """:meth:`EllipticCone.margin` [m] of one point ``X`` (three floats, not checked),
    in plain floats: the planner's per-cone path."""
    a, n, H = cone.kernel_data
    return soc_margin(H, n, (X[0] - a[0], X[1] - a[1], X[2] - a[2]))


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


def _world_ellipses(ellipses, origin, J) -> list[tuple]:
    """Per image ellipse, its world ellipse on the background plane ``origin + J x``:
    ``(e, p0, M⁺'s two rows, √(ab) [m], p0 and M read-only)``, eq. (5)–(6)."""
    (j00, j01), (j10, j11), (j20, j21) = J.tolist()
    o0, o1, o2 = origin.tolist()
    # J⁺ = (JᵀJ)⁻¹ Jᵀ (2x3), written out.
    g00 = j00 * j00 + j10 * j10 + j20 * j20
    g01 = j00 * j01 + j10 * j11 + j20 * j21
    g11 = j01 * j01 + j11 * j11 + j21 * j21
    det = g00 * g11 - g01 * g01
    i00, i01, i11 = g11 / det, -g01 / det, g00 / det
    p00, p01, p02 = i00 * j00 + i01 * j01, i00 * j10 + i01 * j11, i00 * j20 + i01 * j21
    p10, p11, p12 = i01 * j00 + i11 * j01, i01 * j10 + i11 * j11, i01 * j20 + i11 * j21
    # √(ab) of the world ellipse: det(MᵀM)^{1/4} = √(ab)_pixels · det(JᵀJ)^{1/4}.
    world_scale = det**0.25
    worlds = []
    for e in ellipses:
        g = math.radians(e.gamma_deg)
        c, s = math.cos(g), math.sin(g)
        cc, ss, cs = c * c, s * s, c * s
        # A = R(γ)ᵀ diag(a, b) R(γ) and A⁻¹ (the same with 1/a, 1/b), eq. (5).
        A00, A01, A11 = e.a * cc + e.b * ss, (e.b - e.a) * cs, e.a * ss + e.b * cc
        ia, ib = 1.0 / e.a, 1.0 / e.b
        B00, B01, B11 = ia * cc + ib * ss, (ib - ia) * cs, ia * ss + ib * cc
        # p0 = origin + J x_c and M = J A (3x2).
        x, y = e.xc, e.yc
        p0 = (o0 + j00 * x + j01 * y, o1 + j10 * x + j11 * y, o2 + j20 * x + j21 * y)
        M = (
            (j00 * A00 + j01 * A01, j00 * A01 + j01 * A11),
            (j10 * A00 + j11 * A01, j10 * A01 + j11 * A11),
            (j20 * A00 + j21 * A01, j20 * A01 + j21 * A11),
        )
        # M⁺ = A⁻¹ J⁺: exact for any ellipse aspect ratio.
        m0 = (B00 * p00 + B01 * p10, B00 * p01 + B01 * p11, B00 * p02 + B01 * p12)
        m1 = (B01 * p00 + B11 * p10, B01 * p01 + B11 * p11, B01 * p02 + B11 * p12)
        radius = math.sqrt(e.a * e.b) * world_scale
        worlds.append((e, p0, m0, m1, radius, _readonly(p0), _readonly(M)))
    return worlds


@dataclass(slots=True, eq=False)
class ConeBatch:
    """The cones of k ellipses that share one camera, λ and apex.

    Built in scalar arithmetic (the arrays are 2x2 and 3x2: NumPy's per-call cost
    would dominate), it holds the :class:`EllipticCone` of each ellipse and, for
    the planner's hot path, the same quantities as plain floats.

    Attributes:
        cones: One :class:`EllipticCone` per ellipse, in input order.
        apex: ``X̂t`` as a tuple (x, y, z) [m].
        normal: ``n``, the unit optical axis, as a tuple.
        background_range: λ [m].
        plane_distance: ``D = nᵀd`` [m], the same for every cone (every ``p0`` lies
            on the plane).
        soc_rows: Per cone, ``H`` as six floats (row-major).
        axes: Per cone, ``d = p0 − X̂t`` as three floats [m].
        equivalent_radii: Per cone, ``√(ab)`` [m].
        intensities: Per cone, the region's score.
    """

    cones: list[EllipticCone]
    apex: tuple[float, float, float]
    normal: tuple[float, float, float]
    background_range: float
    plane_distance: float
    soc_rows: list[tuple[float, ...]]
    axes: list[tuple[float, float, float]]
    equivalent_radii: list[float]
    intensities: list[float]

    @classmethod
    def build(
        cls,
        camera: Camera,
        ellipses: Sequence[Ellipse],
        background_range: float,
        apex: ArrayLike,
        apex_name: str = "cone apex (predicted threat)",
    ) -> ConeBatch:
        """Map pixel ellipses to their cones, eqs. (4)–(7) and (12).

        Args:
            camera: The current camera (its pose defines the background plane).
            ellipses: The pixel ellipses of eq. (4).
            background_range: λ [m], depth of the background plane, in [10⁻³, 10⁷].
            apex: The cones' apex, normally the predicted threat ``X̂t`` [m].
            apex_name: What error messages call the apex.

        Raises:
            GeometryError: if the apex is not strictly between the camera and the
                background plane (``0 < depth < λ``).
        """
        return cls.build_many(camera, ellipses, background_range, [apex], [apex_name])[0]

    @classmethod
    def build_many(
        cls,
        camera: Camera,
        ellipses: Sequence[Ellipse],
        background_range: float,
        apexes: Sequence[ArrayLike],
        apex_names: Sequence[str],
    ) -> list[ConeBatch]:
        """:meth:`build` for several apexes (a horizon's predicted threats): the
        world ellipses, the same for every apex, are computed once."""
        if not isinstance(camera, Camera):
            raise CameraError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
        ellipses = check_ellipses(ellipses)
        lam = as_in_range(
            "background_range", background_range, MIN_RANGE, MAX_RANGE, GeometryError, " m"
        )
        checked = []
        for apex, name in zip(apexes, apex_names, strict=True):
            apex_arr = as_vector("apex", apex, 3, GeometryError, MAX_COORDINATE)
            checked.append((apex_arr, check_between(camera, apex_arr, lam, name)))
        origin, J = camera.plane_map(lam)
        n = camera.R[2].tolist()
        worlds = _world_ellipses(ellipses, origin, J)
        normal = _readonly(n)
        return [
            cls._of_apex(worlds, apex_arr.tolist(), lam - depth, lam, n, normal)
            for apex_arr, depth in checked
        ]

    @classmethod
    def _of_apex(cls, worlds, apex, D, lam, n, normal) -> ConeBatch:
        """The batch of one apex over the world ellipses of :func:`_world_ellipses`;
        ``D = nᵀd`` is the apex's distance to the background plane, the same for every cone."""
        a0, a1, a2 = apex
        apex_ro = _readonly(apex)
        cones, soc_rows, axes, radii, intensities = [], [], [], [], []
        for e, p0, m0, m1, radius, p0_ro, M_ro in worlds:
            d = (p0[0] - a0, p0[1] - a1, p0[2] - a2)
            # H = D M⁺ − (M⁺ d) nᵀ.
            w0 = m0[0] * d[0] + m0[1] * d[1] + m0[2] * d[2]
            w1 = m1[0] * d[0] + m1[1] * d[1] + m1[2] * d[2]
            H = (
                D * m0[0] - w0 * n[0],
                D * m0[1] - w0 * n[1],
                D * m0[2] - w0 * n[2],
                D * m1[0] - w1 * n[0],
                D * m1[1] - w1 * n[1],
                D * m1[2] - w1 * n[2],
            )
            soc_rows.append(H)
            axes.append(d)
            radii.append(radius)
            intensities.append(e.intensity)
            cone = EllipticCone(
                apex_ro, p0_ro, M_ro, normal, lam, e.intensity, _readonly(H).reshape(2, 3), radius
            )
            cone.__dict__["plane_distance"] = D  # known here; the cached property's slot
            cones.append(cone)
        return cls(cones, tuple(apex), tuple(n), lam, D, soc_rows, axes, radii, intensities)

    def __len__(self) -> int:
        return len(self.cones)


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
        return ConeBatch.build(camera, ellipses, background_range, apex).cones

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
        v_arr = np.asarray(v, dtype=float) if is_numeric(v) else None
        if v_arr is None or v_arr.ndim > 1 or not np.all(np.isfinite(v_arr)):
            raise GeometryError(f"v must be a finite number or a 1-D array of them, got {v!r}")
        if u.ndim == 2 and v_arr.ndim == 1 and len(v_arr) != len(u):
            raise GeometryError(
                f"u and v must have matching lengths, got {len(u)} points u and {len(v_arr)} v"
            )
        x_ell = self.center + u @ self.directrix.T
        return self.apex + v_arr[..., None] * (x_ell - self.apex)

    @property
    def kernel_data(self) -> tuple[list[float], list[float], list[float]]:
        """``(X̂t, n, H)`` as Python floats (H row-major, 6 entries): the data of
        the per-point kernels (:func:`point_margin`), computed once per cone.
        (Not a ``cached_property``, whose lock costs more than the lookup.)"""
        data = self.__dict__.get("_kernel_data")
        if data is None:
            data = (self.apex.tolist(), self.normal.tolist(), self.soc_matrix.ravel().tolist())
            self.__dict__["_kernel_data"] = data
        return data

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
        Y = (X - self.apex).tolist()
        return axis_parameter(self.axis.tolist(), Y, self.standoff_parameter(min_standoff))

    def nearest_axis_point(self, X: ArrayLike, min_standoff: float = 0.0) -> NDArray[np.float64]:
        """Nearest point to ``X`` on the axis ray ``{X̂t + v d : v ≤ −σ/D}`` (§III.E) [m]."""
        return self.apex + self.nearest_axis_parameter(X, min_standoff) * self.axis


@dataclass(frozen=True)
class ConeGeometry:
    """Per-cone quantities of the options (from the cone alone).

    Attributes:
        D: The apex's distance to the background plane [m].
        b_min: σ_min(M), the world ellipse's semi-minor axis [m].
        pinv: M⁺ (2 × 3) [1/m]: a plane point's ellipse coordinates ``u = M⁺(P − p0)``.
        tan_u: T = (‖M⁺d_⊥‖ + 1)/D [1/m], the largest ``‖M⁺Y_⊥‖/h`` in the cone.
    """

    D: float
    b_min: float
    pinv: NDArray[np.float64]
    tan_u: float

    @classmethod
    def of(cls, cone: EllipticCone) -> ConeGeometry:
        """The cone's geometry (computed once per cone: cones are immutable)."""
        cached = cone.__dict__.get("_extended_geometry")
        if cached is None:
            cached = cls._compute(cone)
            cone.__dict__["_extended_geometry"] = cached
        return cached

    @classmethod
    def _compute(cls, cone: EllipticCone) -> ConeGeometry:
        M = cone.directrix
        n = cone.normal
        d = cone.center - cone.apex
        D = float(n @ d)
        # M (3 × 2) has full column rank (a world ellipse's two axes), so with the
        # 2 × 2 Gram matrix G = MᵀM: M⁺ = G⁻¹Mᵀ and σ_min(M)² = λ_min(G) = det G / λ_max(G),
        # in closed form (λ_min as det/λ_max: no cancellation for a narrow ellipse).
        (g00, g01), (_, g11) = (M.T @ M).tolist()
        det = g00 * g11 - g01 * g01
        pinv = np.array([[g11, -g01], [-g01, g00]]) @ M.T / det
        b_min = math.sqrt(max(det, 0.0) / (0.5 * (g00 + g11) + math.hypot(0.5 * (g00 - g11), g01)))
        d_perp = d - (n @ d) * n
        return cls(D, b_min, pinv, (float(np.linalg.norm(pinv @ d_perp)) + 1.0) / D)
