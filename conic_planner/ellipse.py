"""The pixel ellipse of eqs. (4) and (5).

.. math::

    \\mathcal{E}_{ell,pix} = \\{ x \\mid (x - x_c)^T R(γ)^T P^{-1} R(γ) (x - x_c) \\le 1 \\}
                         = \\{ x_c + A u \\mid \\|u\\|_2 \\le 1 \\},

with ``P = diag(a², b²)``, ``R(γ) = [[cos γ, −sin γ], [sin γ, cos γ]]`` and
``A = (R(γ)ᵀ P R(γ))^{1/2}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import as_positive, as_scalar
from .exceptions import EllipseError

__all__ = ["Ellipse"]


@dataclass(frozen=True)
class Ellipse:
    """A bright background region in the image, eq. (4).

    Args:
        xc: Centre column [pixels].
        yc: Centre row [pixels].
        a: First semi-axis [pixels], > 0 (the paper's semi-major axis).
        b: Second semi-axis [pixels], > 0.
        gamma_deg: Rotation γ of eq. (4) [degrees]. The ``a`` axis points along
            ``R(γ)ᵀ e1 = (cos γ, −sin γ)`` in pixel coordinates.
        intensity: Visibility score of the region; for the paper's grayscale
            metric, the region's mean intensity (0–255). ``J_visibility = −intensity``.

    Pixel (column i, row j) is centred at ``(x, y) = (i, j)``.
    """

    xc: float
    yc: float
    a: float
    b: float
    gamma_deg: float
    intensity: float

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "xc", as_scalar("ellipse xc", self.xc, EllipseError))
        set_(self, "yc", as_scalar("ellipse yc", self.yc, EllipseError))
        set_(self, "a", as_positive("ellipse semi-axis a", self.a, EllipseError))
        set_(self, "b", as_positive("ellipse semi-axis b", self.b, EllipseError))
        set_(
            self,
            "gamma_deg",
            as_scalar("ellipse gamma_deg", self.gamma_deg, EllipseError),
        )
        set_(
            self,
            "intensity",
            as_scalar("ellipse intensity", self.intensity, EllipseError),
        )

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre ``x_c = (xc, yc)`` [pixels]."""
        return np.array([self.xc, self.yc])

    @property
    def rotation(self) -> NDArray[np.float64]:
        """``R(γ)`` of eq. (4)."""
        g = np.deg2rad(self.gamma_deg)
        c, s = np.cos(g), np.sin(g)
        return np.array([[c, -s], [s, c]])

    @property
    def shape_matrix(self) -> NDArray[np.float64]:
        """``R(γ)ᵀ P R(γ)`` [pixels²]; the ellipse is ``(x−x_c)ᵀ S⁻¹ (x−x_c) ≤ 1``."""
        R = self.rotation
        return R.T @ np.diag([self.a**2, self.b**2]) @ R

    @property
    def A(self) -> NDArray[np.float64]:
        """The symmetric square root ``A = (R(γ)ᵀ P R(γ))^{1/2}`` of eq. (5) [pixels]."""
        R = self.rotation
        return R.T @ np.diag([self.a, self.b]) @ R

    @property
    def area(self) -> float:
        """Area ``π a b`` [pixels²]."""
        return float(np.pi * self.a * self.b)

    def level(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """The quadratic form of eq. (4) at ``pixels`` (≤ 1 inside), shape ``(n,)``."""
        d = np.atleast_2d(np.asarray(pixels, dtype=float)) - self.center
        Sinv = np.linalg.inv(self.shape_matrix)
        return np.einsum("ni,ij,nj->n", d, Sinv, d)

    def contains(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """Whether each pixel coordinate lies in the ellipse of eq. (4)."""
        return self.level(pixels) <= 1.0

    def point(self, u: ArrayLike) -> NDArray[np.float64]:
        """The parametric point ``x_c + A u`` of eq. (5) [pixels]."""
        u = np.asarray(u, dtype=float)
        return self.center + u @ self.A.T

    def boundary(self, n: int = 64) -> NDArray[np.float64]:
        """``n`` points on the boundary, shape ``(n, 2)`` [pixels]."""
        t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        return self.point(np.stack([np.cos(t), np.sin(t)], axis=1))
