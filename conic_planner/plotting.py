"""Drawing helpers for notebooks and the CLI (optional: needs matplotlib for plots).

Kept out of the core import path: ``import conic_planner`` never imports this
module, and matplotlib is imported only by the functions that plot.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from .ellipse import Ellipse

__all__ = ["cone_surface", "draw_ellipses", "overlay_ellipses", "plot_plan_3d"]


def overlay_ellipses(
    image: NDArray, ellipses: Sequence[Ellipse], color=(0, 0, 255), thickness: int = 1
) -> NDArray[np.uint8]:
    """A BGR uint8 copy of ``image`` (uint8 gray or BGR) with the ellipses drawn.

    OpenCV's ellipse angle θ turns the first axis to ``(cos θ, sin θ)`` in pixel
    coordinates; eq. (4)'s ``a`` axis is ``(cos γ, −sin γ)``, so θ = −γ.
    """
    from .cone import check_ellipses
    from .exceptions import ImageError

    ellipses = check_ellipses(ellipses)
    img = np.asarray(image) if isinstance(image, np.ndarray) else None
    if img is None or img.size == 0 or img.ndim not in (2, 3) or img.dtype.kind not in "uf":
        raise ImageError("image must be a non-empty uint8 or float array, gray or BGR(A)")
    if img.ndim == 3 and img.shape[2] not in (1, 3, 4):
        raise ImageError(f"image must have 1, 3 or 4 channels, got shape {img.shape}")
    if img.dtype != np.uint8 and not np.all(np.isfinite(img)):
        raise ImageError("image contains NaN or infinite values")
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img * (255.0 if img.dtype.kind == "f" else 1.0)), 0, 255)
        img = img.astype(np.uint8)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim == 2:
        out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        out = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    else:
        out = img[:, :, :3].copy()
    shift = 4  # sub-pixel drawing: coordinates in 1/16 pixel
    for e in ellipses:
        center = (round(e.xc * 16), round(e.yc * 16))
        axes = (round(e.a * 16), round(e.b * 16))
        cv2.ellipse(out, center, axes, -e.gamma_deg, 0, 360, color, thickness, cv2.LINE_AA, shift)
    return out


def draw_ellipses(
    ax, ellipses: Sequence[Ellipse], color="tab:red", label=True, linestyle="-"
) -> None:
    """Outline pixel ellipses on a matplotlib image axis (y down)."""
    for i, e in enumerate(ellipses):
        pts = e.boundary(200)
        ax.plot(*np.vstack([pts, pts[:1]]).T, color=color, lw=1.5, ls=linestyle)
        if label:
            ax.text(e.xc, e.yc, str(i + 1), color=color, ha="center", va="center")


def cone_surface(cone, v_min: float = -0.08, n_u: int = 60, n_v: int = 8):
    """Grid points ``(X, Y, Z)`` of the cone's surface ``‖u‖ = 1`` for v ∈ [v_min, 0]."""
    from ._validation import as_int, as_scalar
    from .cone import EllipticCone
    from .exceptions import InputError

    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
    v_min = as_scalar("v_min", v_min)
    n_u, n_v = as_int("n_u", n_u, 2), as_int("n_v", n_v, 2)
    t = np.linspace(0, 2 * np.pi, n_u)
    v = np.linspace(v_min, 0.0, n_v)
    u = np.stack([np.cos(t), np.sin(t)], axis=1)
    pts = np.stack([cone.point(u, np.full(n_u, vi)) for vi in v])  # (n_v, n_u, 3)
    return pts[..., 0], pts[..., 1], pts[..., 2]


def plot_plan_3d(ax, result, host, threat, v_min: float = -0.08) -> None:
    """Figs. 3 and 6: each cone, the host, the threat and the chosen position."""
    colors = ["tab:green", "tab:blue", "tab:orange", "tab:purple"]
    for i, plan in enumerate(result.cones):
        X, Y, Z = cone_surface(plan.cone, v_min)
        c = colors[i % len(colors)]
        ax.plot_wireframe(X, Y, Z, color=c, alpha=0.35, linewidth=0.6)
        if plan.found:
            ax.scatter(*plan.position, color=c, s=40, marker="o", label=f"cone {i + 1} optimum")
    host, threat = np.asarray(host), np.asarray(threat)
    ax.scatter(*host, color="k", s=40, marker="^", label="host $X_h$")
    ax.scatter(*threat, color="k", s=40, marker="x", label="threat $X_t$")
    ax.scatter(*result.predicted_threat, color="gray", s=30, marker="x", label=r"$\hat X_t$")
    if result.best is not None:
        ax.scatter(*result.best.position, color="red", s=120, marker="*", label="selected")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")
    ax.legend(loc="upper left", fontsize=8)
