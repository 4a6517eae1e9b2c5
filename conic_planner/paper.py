"""The paper's examples as data: Tables 2, 3 and 4 of Marquis & Woolsey.

- :data:`CAMERA`, :data:`BACKGROUND_RANGE`: Table 2 (identity pose, f = 1,
  sx = sy = 50, principal point (128, 128), λ = 1000 m).
- :data:`HOST`, :data:`THREAT`: Fig. 6 (host at the origin, threat at (0, 0, 50) m).
- :data:`SCENES`: Table 3, the ellipses detected in Scenes A, B and C (pixels,
  rounded to whole pixels in the paper).
- :data:`EXAMPLES`: Table 4, each example's inputs and published results.
- :func:`scene_image`: Scenes A, B and C of Fig. 5, rendered from Table 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .ellipse import Ellipse

__all__ = [
    "BACKGROUND_RANGE",
    "CAMERA",
    "EXAMPLES",
    "HOST",
    "SCENES",
    "THREAT",
    "PaperExample",
]

#: Table 2: the virtual camera (T = 0, R = I).
CAMERA = Camera(f=1.0, sx=50.0, sy=50.0, ox=128.0, oy=128.0, skew=0.0)
#: Table 2: λ, the range to the background [m].
BACKGROUND_RANGE = 1000.0
#: Fig. 6: host position X_h [m].
HOST = np.array([0.0, 0.0, 0.0])
#: Fig. 6: threat position X_t [m].
THREAT = np.array([0.0, 0.0, 50.0])

#: Table 3: detected ellipses per scene, ``Ellipse(xc, yc, a, b, γ°, intensity)``.
SCENES: dict[str, tuple[Ellipse, ...]] = {
    "A": (Ellipse(128, 66, 92, 42, 0, 255),),
    "B": (Ellipse(82, 53, 67, 37, 0, 255), Ellipse(146, 160, 19, 15, -85, 255)),
    "C": (Ellipse(64, 130, 42, 32, 0, 255), Ellipse(192, 130, 42, 32, 0, 199)),
}


@dataclass(frozen=True)
class PaperExample:
    """One row of Table 4.

    Attributes:
        name: Roman numeral, "I" … "VIII".
        scene: "A", "B" or "C" (Table 3).
        threat_velocity: vt [m/s].
        dt: ΔT [s].
        weights: (w1, w2, w3, w4).
        costs: Published J per cone (Scene A has one cone).
        positions: Published optimal host position per cone [m].
    """

    name: str
    scene: str
    threat_velocity: tuple[float, float, float]
    dt: float
    weights: tuple[float, float, float, float]
    costs: tuple[float, ...]
    positions: tuple[tuple[float, float, float], ...]

    @property
    def ellipses(self) -> tuple[Ellipse, ...]:
        """Table 3's ellipses for this example's scene."""
        return SCENES[self.scene]

    @property
    def selected(self) -> int:
        """0-based index of the cone with the lower published cost."""
        return int(np.argmin(self.costs))


_EQUAL = (0.25, 0.25, 0.25, 0.25)

#: Table 4, in order.
EXAMPLES: tuple[PaperExample, ...] = (
    PaperExample("I", "A", (0, 0, 2), 1, (0.5, 0.5, 0, 0), (0.378,), ((0.1, 25.1, -6.1),)),
    PaperExample("II", "A", (0, 0, 2), 1, (0.4, 0.6, 0, 0), (0.326,), ((0.1, 36.1, -31.6),)),
    PaperExample(
        "III",
        "B",
        (0, 0, 2),
        1,
        _EQUAL,
        (0.344, 0.302),
        ((10.9, 34.4, 14.0), (-10.2, -15.4, 3.7)),
    ),
    PaperExample(
        "IV",
        "B",
        (0, 0, 2),
        1,
        (0.15, 0.35, 0.25, 0.25),
        (0.300, 0.346),
        ((22.1, 69.6, -25.0), (-11.1, -16.7, -0.6)),
    ),
    PaperExample(
        "V",
        "B",
        (0, -5, 2),
        1,
        _EQUAL,
        (0.383, 0.387),
        ((9.9, 29.6, 11.9), (-10.5, -19.1, 4.5)),
    ),
    PaperExample(
        "VI",
        "C",
        (0, 0, 2),
        1,
        _EQUAL,
        (0.270, 0.324),
        ((23.3, -0.5, 1.8), (-23.3, -0.5, 1.8)),
    ),
    PaperExample(
        "VII",
        "C",
        (5, 0, 2),
        1,
        _EQUAL,
        (0.362, 0.364),
        ((28.3, -0.5, 2.4), (-18.3, -0.5, 1.3)),
    ),
    PaperExample(
        "VIII",
        "C",
        (5, 0, 2),
        1,
        (0.3, 0.3, 0.3, 0.1),
        (0.435, 0.393),
        ((28.3, -0.5, 2.4), (-18.3, -0.5, 1.3)),
    ),
)


def scene_ellipses(name: str, size: int = 256) -> tuple[Ellipse, ...]:
    """Table 3's ellipses for Scene ``name``, scaled to a ``size × size`` image.

    The paper's scenes are 256 × 256. Pixel (i, j) covers ``[i − ½, i + ½]``, so a
    coordinate maps as ``x' = (x + ½)·size/256 − ½`` and semi-axes scale by
    ``size/256`` [pixels].
    """
    if not isinstance(name, str) or name not in SCENES:
        from .exceptions import InputError

        raise InputError(f"scene must be one of {sorted(SCENES)}, got {name!r}")
    k = _scene_scale(size)
    return tuple(
        Ellipse(
            (e.xc + 0.5) * k - 0.5,
            (e.yc + 0.5) * k - 0.5,
            e.a * k,
            e.b * k,
            e.gamma_deg,
            e.intensity,
        )
        for e in SCENES[name]
    )


def scene_image(name: str, size: int = 256) -> np.ndarray:
    """Render Scene A, B or C (Fig. 5) from Table 3 as a uint8 ``size × size`` image.

    White (or, in Scene C, gray 199) ellipses on black, drawn with exact per-pixel
    area coverage (:func:`conic_planner.synthetic.render_ellipses`) and rounded
    to 8 bits.
    """
    from .synthetic import render_ellipses

    ellipses = scene_ellipses(name, size)  # validates name and size
    image = render_ellipses((size, size), ellipses, background=0.0)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _scene_scale(size: int) -> float:
    from ._validation import as_int

    return as_int("size (pixels)", size, 16) / 256.0
