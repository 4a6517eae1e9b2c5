"""The pinhole camera of eq. (6).

A world point ``X`` (metres) has camera coordinates ``R (X - position)`` and pixel
coordinates ``(x, y)`` with

.. math::

    \\lambda \\begin{bmatrix} x \\\\ y \\\\ 1 \\end{bmatrix}
    = K \\left( R X + T \\right), \\qquad
    K = \\begin{bmatrix} f s_x & f s_\\theta & o_x \\\\ 0 & f s_y & o_y \\\\
    0 & 0 & 1 \\end{bmatrix}, \\qquad T = -R\\,\\mathrm{position},

where λ is the point's depth along the optical axis ``Rᵀ e3``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import CameraError, GeometryError
from conic_planner.validation import (
    MAX_COORDINATE,
    MAX_FOCAL_PX,
    MAX_PIXEL,
    MAX_RANGE,
    MIN_FOCAL_PX,
    MIN_RANGE,
    as_in_range,
    as_points,
    as_positive,
    as_scalar,
    as_vector,
)

__all__ = ["Camera"]

#: Tolerance on ``‖RᵀR − I‖_max`` and ``|det R − 1|`` for a proper rotation.
ROTATION_TOLERANCE = 1e-6


def _as_rotation(value: ArrayLike) -> NDArray[np.float64]:
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exn:
        raise CameraError(f"R must be a 3x3 rotation matrix, got {value!r}") from exn
    if R.shape != (3, 3):
        raise CameraError(f"R must have shape (3, 3), got an array of shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise CameraError(f"R must be finite, got {R.tolist()}")
    orth = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if orth > ROTATION_TOLERANCE or abs(det - 1.0) > ROTATION_TOLERANCE:
        raise CameraError(
            "R must be a proper rotation (RᵀR = I and det R = +1, within "
            f"{ROTATION_TOLERANCE:g}), got max|RᵀR − I| = {orth:.3g} and "
            f"det R = {det:.6g}"
        )
    return R


@dataclass(frozen=True)
class Camera:
    """Pinhole camera of eq. (6), with its current pose.

    Args:
        f: Focal length [m], > 0.
        sx: Horizontal scale; ``f * sx`` is pixels per metre on the sensor, > 0.
        sy: Vertical scale; ``f * sy`` is pixels per metre on the sensor, > 0.
        ox: Principal point, column [pixels].
        oy: Principal point, row [pixels].
        skew: Skew factor ``s_θ`` (0 for rectangular pixels).
        R: World→camera rotation (a proper rotation, 3x3). Identity by default.
        position: Optical centre in world coordinates [m]. Origin by default.

    Pixel (column i, row j) is centred at ``(x, y) = (i, j)``. The optical axis in
    world coordinates is ``Rᵀ e3``.

    A calibrated camera's ``fx, fy, cx, cy`` [pixels] are ``Camera(f=1, sx=fx,
    sy=fy, ox=cx, oy=cy)``. Accepted magnitudes: pixel focal lengths ``f·sx`` and
    ``f·sy`` in [10⁻², 10⁸] pixels, ``|ox|``, ``|oy|``, ``|f·skew|`` ≤ 10⁸ pixels,
    position components ≤ 10⁷ m; others raise :class:`CameraError`.

    Example:
        >>> cam = Camera(f=1.0, sx=50.0, sy=50.0, ox=128.0, oy=128.0)
        >>> cam.project([0.0, 0.0, 50.0])
        array([128., 128.])
    """

    f: float
    sx: float
    sy: float
    ox: float
    oy: float
    skew: float = 0.0
    R: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    position: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "f", as_positive("f", self.f, CameraError))
        set_(self, "sx", as_positive("sx", self.sx, CameraError))
        set_(self, "sy", as_positive("sy", self.sy, CameraError))
        set_(self, "ox", as_scalar("ox", self.ox, CameraError, MAX_PIXEL))
        set_(self, "oy", as_scalar("oy", self.oy, CameraError, MAX_PIXEL))
        set_(self, "skew", as_scalar("skew", self.skew, CameraError))
        for name, value in (("f·sx", self.f * self.sx), ("f·sy", self.f * self.sy)):
            if not MIN_FOCAL_PX <= value <= MAX_FOCAL_PX:
                raise CameraError(
                    f"the pixel focal length {name} must lie in [{MIN_FOCAL_PX:g}, "
                    f"{MAX_FOCAL_PX:g}] pixels, got {value:g} (f = {self.f:g}, "
                    f"sx = {self.sx:g}, sy = {self.sy:g})"
                )
        if abs(self.f * self.skew) > MAX_PIXEL:
            raise CameraError(
                f"f·skew must have magnitude ≤ {MAX_PIXEL:g} pixels, got {self.f * self.skew:g}"
            )
        R = _as_rotation(self.R)
        R.setflags(write=False)
        set_(self, "R", R)
        pos = as_vector("position", self.position, 3, CameraError, MAX_COORDINATE)
        pos.setflags(write=False)
        set_(self, "position", pos)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        return (
            (self.f, self.sx, self.sy, self.ox, self.oy, self.skew)
            == (other.f, other.sx, other.sy, other.ox, other.oy, other.skew)
            and np.array_equal(self.R, other.R)
            and np.array_equal(self.position, other.position)
        )

    __hash__ = None  # type: ignore[assignment]

    @cached_property
    def K(self) -> NDArray[np.float64]:
        """Intrinsic matrix of eq. (6) [pixels per metre; pixels] (read-only)."""
        K = np.array(
            [
                [self.f * self.sx, self.f * self.skew, self.ox],
                [0.0, self.f * self.sy, self.oy],
                [0.0, 0.0, 1.0],
            ]
        )
        K.setflags(write=False)
        return K

    @cached_property
    def K_inv(self) -> NDArray[np.float64]:
        """``K⁻¹`` [metres per pixel; dimensionless] (read-only)."""
        K_inv = np.linalg.inv(self.K)
        K_inv.setflags(write=False)
        return K_inv

    @property
    def T(self) -> NDArray[np.float64]:
        """Translation of eq. (6), ``T = −R · position`` [m]."""
        return -self.R @ self.position

    @property
    def optical_axis(self) -> NDArray[np.float64]:
        """Unit line-of-sight vector ``Rᵀ e3`` in world coordinates."""
        return self.R[2].copy()

    def with_pose(self, R: ArrayLike | None = None, position: ArrayLike | None = None) -> Camera:
        """Return a copy with a new rotation and/or optical centre (validated)."""
        return Camera(
            self.f,
            self.sx,
            self.sy,
            self.ox,
            self.oy,
            self.skew,
            self.R if R is None else R,
            self.position if position is None else position,
        )

    def looking_at(
        self,
        target: ArrayLike,
        up: ArrayLike = (0.0, -1.0, 0.0),
        position: ArrayLike | None = None,
    ) -> Camera:
        """The camera at the same position (or at ``position``), with the same
        intrinsics, turned so that its optical axis passes through ``target`` and it
        stays level (§II.A's 5-DOF gimballed camera: pitch and yaw only, no roll).

        The rows of the new ``R`` are the camera's axes in world coordinates:
        ``z = (target − position)/‖·‖`` (the optical axis), ``x = (−up × z)/‖·‖``
        (image right, orthogonal to ``up``: no roll) and ``y = z × x`` (image
        down).

        Args:
            target: The world point to look at [m].
            up: The world direction that is image-up, default world −Y (the
                image-up direction of ``R = I``). For ENU coordinates pass
                ``(0, 0, 1)``; for NED, ``(0, 0, -1)``.
            position: The optical centre to look from [m] (a host that moved);
                default the camera's own. One call then gives the gimbal's camera
                of a frame, with no second validation of the intrinsics.

        Raises:
            GeometryError: if ``target`` is at the camera's position, or straight
                along ``up`` (the roll is then undefined).
            CameraError: for a ``position`` that is not three finite numbers of
                magnitude ≤ 10⁷ m.
        """
        target = as_vector("target", target, 3, GeometryError, MAX_COORDINATE)
        up = as_vector("up", up, 3, GeometryError)
        if position is None:
            position = self.position
        else:
            position = as_vector("position", position, 3, CameraError, MAX_COORDINATE)
            position.setflags(write=False)
        norm_up = math.sqrt(float(up @ up))
        if norm_up == 0.0:
            raise GeometryError("up must be a non-zero direction")
        z = target - position
        dist = math.sqrt(float(z @ z))
        if dist <= 1e-9 * max(1.0, float(np.abs(position).max())):
            raise GeometryError(
                f"the target {target.tolist()} is at the camera's position: no direction to look"
            )
        zx, zy, zz = (float(v) / dist for v in z)
        ux, uy, uz = (-float(v) / norm_up for v in up)
        x = (uy * zz - uz * zy, uz * zx - ux * zz, ux * zy - uy * zx)  # −up × z
        sin_angle = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        if sin_angle < 1e-9:
            raise GeometryError(
                "the target lies straight along up (or down) from the camera: a level "
                "camera cannot look there (the roll is undefined)"
            )
        xx, xy, xz = (v / sin_angle for v in x)
        y = (zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx)  # z × x
        # Orthonormal rows with det +1 by construction: no rotation check needed.
        R = np.array([[xx, xy, xz], y, [zx, zy, zz]])
        return self._posed(R, position)

    def _posed(self, R: NDArray[np.float64], position: NDArray[np.float64]) -> Camera:
        """This camera's (validated) intrinsics with the pose ``R``, ``position``, which
        the caller guarantees valid; the cached ``K`` and ``K⁻¹`` carry over."""
        cam = object.__new__(Camera)
        set_ = object.__setattr__
        for name in ("f", "sx", "sy", "ox", "oy", "skew"):
            set_(cam, name, getattr(self, name))
        R.setflags(write=False)
        set_(cam, "R", R)
        set_(cam, "position", position)
        # Computed once on this camera and shared (read-only) by every posed copy: a
        # loop poses one camera per frame.
        cam.__dict__["K"], cam.__dict__["K_inv"] = self.K, self.K_inv
        return cam

    def to_camera(self, X: ArrayLike) -> NDArray[np.float64]:
        """Camera coordinates ``R (X − position)`` of world points ``X`` [m].

        ``X`` has shape ``(3,)`` or ``(n, 3)``.
        """
        X = as_points("X", X, 3, CameraError)
        return (X - self.position) @ self.R.T

    def depth(self, X: ArrayLike) -> NDArray[np.float64] | float:
        """Depth of world points along the optical axis [m] (λ of eq. (6))."""
        return self.to_camera(X)[..., 2]

    def project(self, X: ArrayLike) -> NDArray[np.float64]:
        """Pixel coordinates ``(x, y)`` of world points, eq. (6) [pixels].

        ``X`` has shape ``(3,)`` or ``(n, 3)``; every point must lie in front of the
        camera (positive depth), else :class:`CameraError`.
        """
        Xc = self.to_camera(X)
        depth = Xc[..., 2]
        if not np.all(depth > 0.0):
            raise CameraError(
                "project() needs points in front of the camera (depth > 0 along the "
                f"optical axis); got depths {np.atleast_1d(depth)[depth <= 0.0][:3].tolist()} m"
            )
        h = Xc @ self.K.T
        return h[..., :2] / h[..., 2:3]

    def backproject(self, pixels: ArrayLike, depth: float) -> NDArray[np.float64]:
        """World points at ``depth`` [m] along the optical axis seen at ``pixels``.

        This inverts eq. (6) for a known λ: ``X = position + λ Rᵀ K⁻¹ [x, y, 1]ᵀ``.
        ``pixels`` has shape ``(2,)`` or ``(n, 2)``; ``depth`` > 0 [m].
        """
        origin, J = self.plane_map(depth)
        return origin + as_points("pixels", pixels, 2, CameraError) @ J.T

    def plane_map(self, depth: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(origin, J)`` with ``backproject(x, depth) = origin + J x`` [m, m/pixel].

        On a plane of constant depth eq. (6) is affine: ``J = λ Rᵀ K⁻¹[:, :2]`` (3x2)
        and ``origin = position + λ Rᵀ K⁻¹[:, 2]`` (the world point of pixel (0, 0)).
        ``depth`` must lie in [10⁻³, 10⁷] m.
        """
        depth = as_in_range("depth", depth, MIN_RANGE, MAX_RANGE, CameraError, " m")
        Kinv = self.K_inv
        return self.position + depth * self.R.T @ Kinv[:, 2], depth * self.R.T @ Kinv[:, :2]
