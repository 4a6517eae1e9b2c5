"""Drawing helpers for notebooks and the CLI (optional: needs matplotlib for plots).

Kept out of the core import path: ``import conic_planner`` never imports this
module, and matplotlib is imported only by the functions that plot.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.ellipse import Ellipse

__all__ = [
    "CONE_COLORS",
    "cone_surface",
    "draw_ellipses",
    "overlay_ellipses",
    "plot_geometry",
    "plot_plan_3d",
    "set_equal_3d",
]

#: One colour per cone index, the same in every figure.
CONE_COLORS = ("tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink")


def overlay_ellipses(
    image: NDArray,
    ellipses: Sequence[Ellipse],
    color=(0, 0, 255),
    thickness: int | None = None,
    numbers: bool = True,
) -> NDArray[np.uint8]:
    """A BGR uint8 copy of ``image`` (uint8 gray or BGR) with the ellipses drawn and,
    with ``numbers``, each labelled 1, 2, … at its centre, as ``conic-planner detect``
    numbers them in its table.

    ``thickness`` [px] defaults to 1 per 256 px of the image's larger side (at least
    1). OpenCV's ellipse angle θ turns the first axis to ``(cos θ, sin θ)`` in pixel
    coordinates; eq. (4)'s ``a`` axis is ``(cos γ, −sin γ)``, so θ = −γ.
    """
    from conic_planner.exceptions import ImageError
    from conic_planner.geometry.cone import check_ellipses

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
    size = max(out.shape[:2])
    if thickness is None:
        thickness = max(1, round(size / 256))
    shift = 4  # sub-pixel drawing: coordinates in 1/16 pixel
    scale = max(0.35, size / 700)
    for i, e in enumerate(ellipses):
        center = (round(e.xc * 16), round(e.yc * 16))
        axes = (round(e.a * 16), round(e.b * 16))
        cv2.ellipse(out, center, axes, -e.gamma_deg, 0, 360, color, thickness, cv2.LINE_AA, shift)
        if numbers:
            text = str(i + 1)
            (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thickness)
            at = (round(e.xc - w / 2), round(e.yc + h / 2))
            for ink, width in (((0, 0, 0), thickness + 2), (color, thickness)):
                cv2.putText(out, text, at, cv2.FONT_HERSHEY_SIMPLEX, scale, ink, width, cv2.LINE_AA)
    return out


def draw_ellipses(
    ax, ellipses: Sequence[Ellipse], color=None, label=True, linestyle="-", lw=1.5
) -> None:
    """Outline pixel ellipses on a matplotlib image axis (y down).

    ``color=None`` gives ellipse i the colour of cone i (:data:`CONE_COLORS`), as in
    :func:`plot_plan_3d`.
    """
    for i, e in enumerate(ellipses):
        pts = e.boundary(200)
        c = CONE_COLORS[i % len(CONE_COLORS)] if color is None else color
        ax.plot(*np.vstack([pts, pts[:1]]).T, color=c, lw=lw, ls=linestyle)
        if label:
            ax.text(e.xc, e.yc, str(i + 1), color=c, ha="center", va="center")


def cone_surface(cone, v_min: float = -0.08, n_u: int = 60, n_v: int = 8):
    """Grid points ``(X, Y, Z)`` of the cone's surface ``‖u‖ = 1`` for v ∈ [v_min, 0]."""
    from conic_planner.exceptions import InputError
    from conic_planner.geometry.cone import EllipticCone
    from conic_planner.validation import as_int, as_scalar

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
    for i, plan in enumerate(result.cones):
        X, Y, Z = cone_surface(plan.cone, v_min)
        c = CONE_COLORS[i % len(CONE_COLORS)]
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
    set_equal_3d(ax)


def set_equal_3d(ax) -> None:
    """Equal scales on the three axes of a matplotlib 3-D axis (a cone looks like
    a cone), about the middle of what is drawn."""
    limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    middle = limits.mean(axis=1)
    half = 0.5 * float(np.max(limits[:, 1] - limits[:, 0]))
    ax.set_xlim3d(middle[0] - half, middle[0] + half)
    ax.set_ylim3d(middle[1] - half, middle[1] + half)
    ax.set_zlim3d(middle[2] - half, middle[2] + half)
    ax.set_box_aspect((1, 1, 1))


def plot_geometry(ax, camera, cone, plan=None, image_size=(256, 256), depth=None) -> None:
    """The paper's geometry (Figs. 3–4) on a 3-D axis: the camera and its view
    frustum, the background plane at λ with the world ellipse, the threat (the
    cone's apex) and the cone of host positions behind it, and a planned position.

    Args:
        ax: A matplotlib 3-D axis.
        camera: The :class:`~conic_planner.Camera`.
        cone: The :class:`~conic_planner.EllipticCone` (its apex is the threat).
        plan: Optionally a :class:`~conic_planner.ConePlan` of that cone.
        image_size: ``(width, height)`` of the image [pixels], for the frustum.
        depth: How far to draw the frustum [m]; default the background range λ.
    """
    lam = cone.background_range
    depth = lam if depth is None else depth
    w, h = image_size
    corners = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1], [0, 0]], float)
    far = camera.backproject(corners, depth)
    for p in far[:4]:
        ax.plot(*np.vstack([camera.position, p]).T, color="0.6", lw=0.7)
    ax.plot(*far.T, color="0.4", lw=1.0, label="background plane (depth λ)")
    t = np.linspace(0, 2 * np.pi, 100)
    rim = cone.center + np.stack([np.cos(t), np.sin(t)], axis=1) @ cone.directrix.T
    ax.plot(*rim.T, color=CONE_COLORS[0], lw=2, label="bright region (world ellipse)")
    v_far = -1.2 * np.linalg.norm(cone.apex - camera.position) / np.linalg.norm(cone.axis)
    X, Y, Z = cone_surface(cone, v_far, n_v=6)
    ax.plot_wireframe(X, Y, Z, color=CONE_COLORS[0], alpha=0.35, linewidth=0.6)
    ax.plot(
        *np.vstack([rim[0], cone.apex, cone.apex + v_far * (rim[0] - cone.apex)]).T,
        color=CONE_COLORS[0],
        lw=0.8,
        alpha=0.6,
    )
    ax.scatter(*camera.position, color="k", marker="^", s=50, label="camera / host")
    ax.scatter(*cone.apex, color="k", marker="o", s=50, label="threat (cone apex)")
    if plan is not None and plan.found:
        ax.scatter(*plan.position, color="red", marker="*", s=140, label="planned position")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")
    ax.legend(loc="upper left", fontsize=8)
    set_equal_3d(ax)
