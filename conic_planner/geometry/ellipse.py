"""The pixel ellipse of eqs. (4) and (5).

.. math::

    \\mathcal{E}_{ell,pix} = \\{ x \\mid (x - x_c)^T R(γ)^T P^{-1} R(γ) (x - x_c) \\le 1 \\}
                         = \\{ x_c + A u \\mid \\|u\\|_2 \\le 1 \\},

with ``P = diag(a², b²)``, ``R(γ) = [[cos γ, −sin γ], [sin γ, cos γ]]`` and
``A = (R(γ)ᵀ P R(γ))^{1/2}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import EllipseError
from conic_planner.validation import (
    MAX_PIXEL,
    MIN_SEMI_AXIS,
    as_int,
    as_points,
    as_positive,
    as_scalar,
)

__all__ = ["Ellipse", "ellipse_from_shape_values", "pixel_boxes", "quadratic_level"]


@dataclass(frozen=True)
class Ellipse:
    """A bright background region in the image, eq. (4).

    Args:
        xc: Centre column [pixels].
        yc: Centre row [pixels].
        a: First semi-axis [pixels], ≥ 10⁻³ (the paper's semi-major axis; the limit is
            :data:`~conic_planner.validation.MIN_SEMI_AXIS`).
        b: Second semi-axis [pixels], ≥ 10⁻³.
        gamma_deg: Rotation γ of eq. (4) [degrees]. The ``a`` axis points along
            ``R(γ)ᵀ e1 = (cos γ, −sin γ)`` in pixel coordinates.
        intensity: Visibility score of the region; for the paper's grayscale
            metric, the region's mean intensity (0–255). ``J_visibility = −intensity``.

    Pixel (column i, row j) is centred at ``(x, y) = (i, j)``. Centres and
    semi-axes of magnitude above 10⁸ pixels raise :class:`EllipseError`.
    """

    xc: float
    yc: float
    a: float
    b: float
    gamma_deg: float
    intensity: float

    def __post_init__(self) -> None:
        xc, yc, a, b = self.xc, self.yc, self.a, self.b
        if (
            type(xc) is float
            and type(yc) is float
            and type(a) is float
            and type(b) is float
            and type(self.gamma_deg) is float
            and type(self.intensity) is float
            and -MAX_PIXEL <= xc <= MAX_PIXEL
            and -MAX_PIXEL <= yc <= MAX_PIXEL
            and MIN_SEMI_AXIS <= a <= MAX_PIXEL
            and MIN_SEMI_AXIS <= b <= MAX_PIXEL
            and math.isfinite(self.gamma_deg)
            and math.isfinite(self.intensity)
        ):
            return  # already valid floats (the detector's path): nothing to convert
        set_ = object.__setattr__
        set_(self, "xc", as_scalar("ellipse xc", self.xc, EllipseError, MAX_PIXEL))
        set_(self, "yc", as_scalar("ellipse yc", self.yc, EllipseError, MAX_PIXEL))
        set_(self, "a", as_positive("ellipse semi-axis a", self.a, EllipseError, MAX_PIXEL))
        set_(self, "b", as_positive("ellipse semi-axis b", self.b, EllipseError, MAX_PIXEL))
        for name in ("a", "b"):
            if getattr(self, name) < MIN_SEMI_AXIS:
                raise EllipseError(
                    f"ellipse semi-axis {name} must be at least {MIN_SEMI_AXIS:g} px, "
                    f"got {getattr(self, name):g}"
                )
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

    @classmethod
    def from_shape(cls, center: ArrayLike, shape: ArrayLike, intensity: float = 0.0) -> Ellipse:
        """The ellipse with centre ``center`` and shape matrix ``shape`` (eq. (4)).

        ``shape`` is ``S = R(γ)ᵀ diag(a², b²) R(γ)`` [pixels²], symmetric positive
        definite; the result has ``a ≥ b`` and ``γ ∈ (−90°, 90°]``.

        Raises:
            EllipseError: if ``shape`` is not a finite, symmetric positive definite
                2x2 matrix.
        """
        c = as_points("center", center, 2, EllipseError)
        S = as_points("shape", shape, 2, EllipseError)
        if S.shape != (2, 2) or c.shape != (2,):
            raise EllipseError(
                f"center must have shape (2,) and shape (2, 2), got {c.shape} and {S.shape}"
            )
        (p, q), (q2, r) = S.tolist()
        if abs(q - q2) > 1e-9 * (abs(p) + abs(r)):
            raise EllipseError(f"the shape matrix must be symmetric, got {S.tolist()}")
        xc, yc = c.tolist()
        e = ellipse_from_shape_values(
            xc, yc, p, q, r, as_scalar("intensity", intensity, EllipseError)
        )
        if e is None:
            raise EllipseError(f"the shape matrix must be positive definite, got {S.tolist()}")
        return e

    def inset(self, margin: float) -> Ellipse:
        """The ellipse with both semi-axes ``margin`` [pixels] shorter (the centres a
        disc of radius ``margin`` can take while it stays inside, to first order);
        ``margin`` must be ≥ 0 and shorter than the minor semi-axis."""
        if not 0.0 <= margin < self.b:
            raise EllipseError(
                f"inset margin must lie in [0, b = {self.b:g}) pixels, got {margin!r}"
            )
        return Ellipse(
            self.xc, self.yc, self.a - margin, self.b - margin, self.gamma_deg, self.intensity
        )

    def with_intensity(self, intensity: float) -> Ellipse:
        """The same ellipse with another visibility score."""
        return Ellipse(self.xc, self.yc, self.a, self.b, self.gamma_deg, intensity)

    def shifted(self, dx: float, dy: float) -> Ellipse:
        """The same ellipse moved by ``(dx, dy)`` pixels."""
        return Ellipse(self.xc + dx, self.yc + dy, self.a, self.b, self.gamma_deg, self.intensity)

    def shrunk(self, delta: float) -> Ellipse:
        """Both semi-axes reduced by ``delta`` pixels (< the smaller semi-axis)."""
        delta = as_scalar("delta", delta, EllipseError)
        return Ellipse(
            self.xc, self.yc, self.a - delta, self.b - delta, self.gamma_deg, self.intensity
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
    def A_inv(self) -> NDArray[np.float64]:
        """``A⁻¹ = R(γ)ᵀ P^{-1/2} R(γ)`` [1/pixels], exact for any aspect ratio."""
        R = self.rotation
        return R.T @ np.diag([1.0 / self.a, 1.0 / self.b]) @ R

    @property
    def area(self) -> float:
        """Area ``π a b`` [pixels²]."""
        return float(np.pi * self.a * self.b)

    def quadratic_form(self, grow: float = 0.0) -> tuple[float, float, float]:
        """``(p, q, r)`` with ``S⁻¹ = [[p, q], [q, r]]``, the matrix of eq. (4)'s
        quadratic form [1/pixels²], for the semi-axes grown by ``grow`` pixels
        (``grow`` > −b)."""
        a, b = self._grown(grow)
        g = math.radians(self.gamma_deg)
        c, s = math.cos(g), math.sin(g)
        ia, ib = 1.0 / (a * a), 1.0 / (b * b)
        return c * c * ia + s * s * ib, c * s * (ib - ia), s * s * ia + c * c * ib

    def extents(self, grow: float = 0.0) -> tuple[float, float]:
        """Half-width and half-height of the bounding box [pixels], semi-axes grown
        by ``grow`` (> −b): ``√S_xx`` and ``√S_yy``."""
        a, b = self._grown(grow)
        g = math.radians(self.gamma_deg)
        c, s = math.cos(g), math.sin(g)
        return math.sqrt(c * c * a * a + s * s * b * b), math.sqrt(s * s * a * a + c * c * b * b)

    def _grown(self, grow: float) -> tuple[float, float]:
        if type(grow) is float and -min(self.a, self.b) < grow < math.inf:
            return self.a + grow, self.b + grow  # a valid float (the detector's path)
        grow = as_scalar("grow", grow, EllipseError)
        if not grow > -min(self.a, self.b):
            raise EllipseError(
                f"grow must be > −{min(self.a, self.b):g} pixels (minus the smaller "
                f"semi-axis), got {grow:g}"
            )
        return self.a + grow, self.b + grow

    def level(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """The quadratic form of eq. (4) at ``pixels`` (≤ 1 inside), shape ``(n,)``.

        ``pixels`` has shape ``(2,)`` or ``(n, 2)`` [pixels].
        """
        d = np.atleast_2d(as_points("pixels", pixels, 2, EllipseError)) - self.center
        p, q, r = self.quadratic_form()
        return p * d[:, 0] ** 2 + 2.0 * q * d[:, 0] * d[:, 1] + r * d[:, 1] ** 2

    def contains(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """Whether each pixel coordinate lies in the ellipse of eq. (4), shape ``(n,)``."""
        return self.level(pixels) <= 1.0

    def pixels_inside(
        self, shape: tuple[int, int], grow: float = 0.0
    ) -> tuple[tuple[slice, slice], NDArray[np.bool_]]:
        """The pixel centres of an ``(H, W)`` image that lie in the ellipse (eq. (4)).

        Returns ``(box, inside)``: the row and column slices of the ellipse's
        bounding box (semi-axes grown by ``grow`` pixels, clipped to the image,
        :meth:`pixel_box`) and the boolean mask of the pixel centres in that box
        that lie inside (:func:`quadratic_level` ≤ 1). This is the one inside test
        that detection, rendering and the tests share.
        """
        i0, i1, j0, j1 = self.pixel_box(shape, grow)
        box = (slice(j0, j1 + 1), slice(i0, i1 + 1))
        if self.a + grow <= 0.0 or self.b + grow <= 0.0:
            return box, np.zeros((0, 0), bool)
        p, q, r = self.quadratic_form(grow)
        dx = np.arange(i0, i1 + 1) - self.xc
        dy = (np.arange(j0, j1 + 1) - self.yc)[:, None]
        return box, quadratic_level(p, q, r, dx, dy) <= 1.0

    def pixel_box(self, shape: tuple[int, int], grow: float = 0.0) -> tuple[int, int, int, int]:
        """``(i0, i1, j0, j1)``: the first and last column and row [pixels] of the
        pixel centres of an ``(H, W)`` image in the ellipse's bounding box (semi-axes
        grown by ``grow``), clipped to the image; ``i1 < i0`` (or ``j1 < j0``) when
        no centre is in it."""
        H, W = _image_shape(shape)
        grow = as_scalar("grow", grow, EllipseError)
        if self.a + grow <= 0.0 or self.b + grow <= 0.0:
            return 0, -1, 0, -1
        ex, ey = self.extents(grow)
        i0, i1 = max(0, math.ceil(self.xc - ex)), min(W - 1, math.floor(self.xc + ex))
        j0, j1 = max(0, math.ceil(self.yc - ey)), min(H - 1, math.floor(self.yc + ey))
        return i0, max(i1, i0 - 1), j0, max(j1, j0 - 1)

    def point(self, u: ArrayLike) -> NDArray[np.float64]:
        """The parametric point ``x_c + A u`` of eq. (5) [pixels], ``u`` of shape
        ``(2,)`` or ``(n, 2)``."""
        u = as_points("u", u, 2, EllipseError)
        return self.center + u @ self.A.T

    def boundary(self, n: int = 64) -> NDArray[np.float64]:
        """``n`` points on the boundary, shape ``(n, 2)`` [pixels]."""
        n = as_int("n", n, 1, EllipseError)
        t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        return self.point(np.stack([np.cos(t), np.sin(t)], axis=1))


def quadratic_level(p, q, r, dx, dy):
    """Eq. (4)'s quadratic form ``p dx² + 2q dx dy + r dy²`` at offsets ``(dx, dy)``
    [pixels] from the centre (arrays, broadcast), for ``(p, q, r)`` of
    :meth:`Ellipse.quadratic_form`: ≤ 1 inside. One expression, so that every
    inside test evaluates it with the same rounding."""
    return (p * dx) * dx + (2.0 * q * dx) * dy + r * dy * dy


def pixel_boxes(
    xc: NDArray, yc: NDArray, a: NDArray, b: NDArray, gamma_deg: NDArray, shapes: NDArray
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """:meth:`Ellipse.pixel_box` and :meth:`Ellipse.quadratic_form` of many ellipses
    at once (arrays of their parameters, semi-axes already grown; ``shapes`` the
    ``(H, W)`` of each one's image, n × 2): ``(boxes, forms)``, n × 4
    ``(i0, i1, j0, j1)`` and n × 3 ``(p, q, r)``, the same operations in the same
    order, so the same values wherever NumPy's cos and sin are the math module's
    (the tests check it). An ellipse with a semi-axis ≤ 0 has the empty box
    ``(0, −1, 0, −1)``."""
    live = (a > 0.0) & (b > 0.0)
    a, b = np.where(live, a, 1.0), np.where(live, b, 1.0)
    g = np.radians(gamma_deg)
    c, s = np.cos(g), np.sin(g)
    ia, ib = 1.0 / (a * a), 1.0 / (b * b)
    forms = np.stack([c * c * ia + s * s * ib, c * s * (ib - ia), s * s * ia + c * c * ib], axis=1)
    ex = np.sqrt(c * c * a * a + s * s * b * b)
    ey = np.sqrt(s * s * a * a + c * c * b * b)
    H, W = shapes[:, 0], shapes[:, 1]
    i0 = np.maximum(0, np.ceil(xc - ex)).astype(np.intp)
    i1 = np.minimum(W - 1, np.floor(xc + ex)).astype(np.intp)
    j0 = np.maximum(0, np.ceil(yc - ey)).astype(np.intp)
    j1 = np.minimum(H - 1, np.floor(yc + ey)).astype(np.intp)
    boxes = np.stack([i0, np.maximum(i1, i0 - 1), j0, np.maximum(j1, j0 - 1)], axis=1)
    boxes[~live] = (0, -1, 0, -1)
    return boxes, forms


def _image_shape(shape) -> tuple[int, int]:
    """``shape`` as ``(H, W)``, two whole numbers ≥ 0, or :class:`EllipseError`."""
    if type(shape) is tuple and len(shape) == 2 and all(type(n) is int and n >= 0 for n in shape):
        return shape  # an array's own shape (the detector's path)
    try:
        H, W = shape
    except (TypeError, ValueError) as exn:
        raise EllipseError(f"shape must be (H, W), two whole numbers, got {shape!r}") from exn
    return as_int("shape H", H, 0, EllipseError), as_int("shape W", W, 0, EllipseError)


def ellipse_from_shape_values(
    xc: float, yc: float, p: float, q: float, r: float, intensity: float
) -> Ellipse | None:
    """:meth:`Ellipse.from_shape` on finite floats: the ellipse of centre ``(xc, yc)``
    and shape matrix ``[[p, q], [q, r]]``, or None if that is not positive definite.
    Raises :class:`EllipseError` for a centre or semi-axes past the pixel limit."""
    # Eigen-decomposition of the symmetric 2x2 S in closed form: the a axis is at
    # angle φ = ½ atan2(2q, p − r) in pixel coordinates, and γ = −φ.
    mid, half = 0.5 * (p + r), math.hypot(0.5 * (p - r), q)
    lo = mid - half
    if not lo > 0.0:
        return None
    gamma = -math.degrees(0.5 * math.atan2(2.0 * q, p - r))
    if gamma <= -90.0:
        gamma += 180.0
    return Ellipse(float(xc), float(yc), math.sqrt(mid + half), math.sqrt(lo), gamma, intensity)
