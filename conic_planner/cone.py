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

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import as_positive, as_vector
from .camera import Camera
from .ellipse import Ellipse
from .exceptions import GeometryError

__all__ = ["EllipticCone"]


def _inverse2(G: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of a 2x2 matrix, written out."""
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    return np.array([[G[1, 1], -G[0, 1]], [-G[1, 0], G[0, 0]]]) / det


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class EllipticCone:
    """One candidate cone of eq. (12), built by :meth:`from_ellipse`.

    Attributes:
        apex: The cone's apex, the predicted threat ``X̂t`` [m].
        center: ``p0``, the world ellipse's centre on the background plane [m].
        directrix: ``M`` (3x2): ``X_ell = p0 + M u`` for ``‖u‖ ≤ 1`` [m].
        normal: ``n``, the unit optical axis ``Rᵀ e3`` (normal of the plane).
        background_range: λ, depth of the background plane [m].
        intensity: The region's visibility score (``J_visibility = −intensity``).
        soc_matrix: ``H`` (2x3) of the SOC form above.
    """

    apex: NDArray[np.float64]
    center: NDArray[np.float64]
    directrix: NDArray[np.float64]
    normal: NDArray[np.float64]
    background_range: float
    intensity: float
    soc_matrix: NDArray[np.float64]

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
            background_range: λ [m], depth of the background plane, > 0.
            apex: The cone's apex, normally the predicted threat ``X̂t`` [m].

        Raises:
            GeometryError: if the apex is not strictly between the camera and the
                background plane (``0 < depth < λ``).
        """
        lam = as_positive("background_range", background_range, GeometryError)
        apex = as_vector("apex", apex, 3, GeometryError)
        depth = float(camera.depth(apex))
        if not 0.0 < depth < lam:
            raise GeometryError(
                "the cone apex (predicted threat) must lie strictly between the "
                f"camera and the background plane, 0 < depth < {lam:g} m along the "
                f"optical axis; its depth is {depth:.6g} m"
            )
        return cls._build(camera.plane_map(lam), camera.optical_axis, ellipse, lam, apex)

    @classmethod
    def _build(cls, plane, n, ellipse: Ellipse, lam: float, apex) -> EllipticCone:
        """:meth:`from_ellipse` for validated inputs (the planner's hot path).

        ``plane`` is :meth:`Camera.plane_map` at λ and ``n`` the optical axis.
        """
        origin, J = plane
        p0 = origin + J @ ellipse.center
        M = J @ ellipse.A
        d = p0 - apex
        nd = float(n @ d)  # = λ − depth > 0
        # H = nd · M⁺ (I − d nᵀ / nd), with M⁺ = (MᵀM)⁻¹ Mᵀ (M has rank 2).
        pinv = _inverse2(M.T @ M) @ M.T
        H = nd * pinv - np.outer(pinv @ d, n)
        return cls(
            apex=_readonly(apex),
            center=_readonly(p0),
            directrix=_readonly(M),
            normal=_readonly(n),
            background_range=lam,
            intensity=ellipse.intensity,
            soc_matrix=_readonly(H),
        )

    @cached_property
    def axis(self) -> NDArray[np.float64]:
        """``d = p0 − X̂t``, from the apex to the world ellipse's centre [m]."""
        return _readonly(self.center - self.apex)

    @cached_property
    def equivalent_radius(self) -> float:
        """Radius of the circle with the world ellipse's area, ``√(ab)`` of eq. (10) [m].

        ``a`` and ``b`` are the world ellipse's semi-axes, the singular values of ``M``.
        """
        G = self.directrix.T @ self.directrix
        return float((G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]) ** 0.25)

    @cached_property
    def axial_gradient(self) -> NDArray[np.float64]:
        """``c = n / nᵀd``, so that ``v(X) = cᵀ (X − X̂t)`` [1/m]."""
        return _readonly(self.normal / float(self.normal @ self.axis))

    def axial_parameter(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """The axial parameter v of eq. (7) at world points ``X`` (v ≤ 0 behind the apex)."""
        X = np.asarray(X, dtype=float)
        return (X - self.apex) @ self.axial_gradient

    def coordinates(self, X: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Invert eq. (7): return ``(u, v)`` with ``X = X̂t + v (p0 + M u − X̂t)``.

        ``u`` has shape ``(..., 2)``. At the apex (``v = 0``) ``u`` is undefined and
        returned as NaN.
        """
        X = np.asarray(X, dtype=float)
        v = self.axial_parameter(X)
        w = (X - self.apex) @ self.soc_matrix.T
        nd = float(self.normal @ self.axis)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = w / (nd * np.asarray(v)[..., None])
        u = np.where(np.asarray(v)[..., None] == 0.0, np.nan, u)
        return u, v

    def point(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
        """The parametric point ``X̂t + v (p0 + M u − X̂t)`` of eq. (7) [m]."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        x_ell = self.center + u @ self.directrix.T
        return self.apex + v[..., None] * (x_ell - self.apex)

    def margin(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """Signed slack of the SOC form [m]: ``−nᵀ(X − X̂t) − ‖H (X − X̂t)‖``.

        Non-negative exactly when ``X`` is in the cone. Equal to
        ``|v| nᵀd (1 − ‖u‖)`` for ``v ≤ 0``.
        """
        Y = np.asarray(X, dtype=float) - self.apex
        w = Y @ self.soc_matrix.T
        return -(Y @ self.normal) - np.sqrt(np.sum(w * w, axis=-1))

    def margin_tolerance(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """Round-off allowance on :meth:`margin` at ``X`` [m]: ``10⁻⁷ (1 m + ‖X − X̂t‖)``.

        The margin scales with the distance from the apex (it is
        ``|v| nᵀd (1 − ‖u‖)``), and Clarabel's feasibility tolerance is 10⁻⁸
        relative; 10⁻⁷ of that distance leaves room for both.
        """
        Y = np.asarray(X, dtype=float) - self.apex
        return 1e-7 * (1.0 + np.linalg.norm(Y, axis=-1))

    def contains(self, X: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_] | bool:
        """Whether ``X`` is in the cone, i.e. ``margin(X) ≥ −tol`` [m]."""
        return self.margin(X) >= -tol

    def nearest_axis_point(self, X: ArrayLike) -> NDArray[np.float64]:
        """Nearest point to ``X`` on the axis ray ``{X̂t + v d : v ≤ 0}`` (§III.E) [m]."""
        X = as_vector("X", X, 3)
        d = self.axis
        v = min(0.0, float(d @ (X - self.apex)) / float(d @ d))
        return self.apex + v * d
