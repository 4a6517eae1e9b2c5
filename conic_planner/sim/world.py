"""The simulated world (§V's "simulation environment"): a textured background wall,
a black spherical threat with a motion model, in the paper's frame.

The camera of ``R = I`` looks along world +Z, world −Y is up. The wall is the plane
``Z = distance`` [m], textured by an image: texture pixel (i, j) lies at
``X = cx + (i − (W−1)/2)·s``, ``Y = cy + (j − (H−1)/2)·s`` with ``s = width/W``
metres per pixel; outside the texture the wall has the intensity ``fill``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.fixtures import paper
from conic_planner.validation import (
    MAX_COORDINATE,
    as_in_range,
    as_int,
    as_positive,
    as_scalar,
    as_vector,
)

__all__ = [
    "MOTIONS",
    "PRESETS",
    "Background",
    "ThreatMotion",
    "make_motion",
    "preset",
]


@dataclass(frozen=True, eq=False)
class Background:
    """A textured wall, the plane ``Z = distance``.

    Attributes:
        texture: (H, W) float32 gray levels 0–255 (colour is turned into BT.601
            luma by :meth:`from_image`).
        width: The texture's width on the wall [m].
        center: ``(cx, cy)``, the world X, Y of the texture's centre [m].
        distance: The wall's Z [m], > 0.
        fill: The intensity outside the texture (0–255).
    """

    texture: NDArray[np.float32] = field(repr=False)
    width: float
    center: tuple[float, float]
    distance: float
    fill: float = 0.0

    @classmethod
    def from_image(
        cls,
        image: ArrayLike,
        width: float,
        center: ArrayLike = (0.0, 0.0),
        distance: float = 1000.0,
        fill: float = 0.0,
    ) -> Background:
        """The wall textured by ``image`` (uint8 0–255 or float 0–1, gray or colour
        in RGB order), ``width`` metres wide, centred at ``center`` (X, Y) [m], at
        ``Z = distance`` [m]."""
        from conic_planner.detection.image import prepare_image
        from conic_planner.detection.visibility import grayscale

        texture = np.ascontiguousarray(grayscale(prepare_image(image)), dtype=np.float32)
        texture.setflags(write=False)
        c = as_vector("center", center, 2, InputError, MAX_COORDINATE)
        return cls(
            texture,
            as_positive("width", width, InputError, MAX_COORDINATE),
            (float(c[0]), float(c[1])),
            as_positive("distance", distance, InputError, MAX_COORDINATE),
            as_in_range("fill", fill, 0.0, 255.0),
        )

    @property
    def scale(self) -> float:
        """``s``, metres per texture pixel."""
        return self.width / self.texture.shape[1]

    def texture_to_world(self) -> NDArray[np.float64]:
        """``M`` (3 × 3) with ``X = M [i, j, 1]ᵀ``: texture pixel to world point."""
        H, W = self.texture.shape
        s = self.scale
        return np.array(
            [
                [s, 0.0, self.center[0] - 0.5 * (W - 1) * s],
                [0.0, s, self.center[1] - 0.5 * (H - 1) * s],
                [0.0, 0.0, self.distance],
            ]
        )

    def hit(self, origin: ArrayLike, through: ArrayLike) -> NDArray[np.float64]:
        """Where the ray from ``origin`` through ``through`` meets the wall, (n, 3)
        [m]; NaN rows where it does not (parallel, or the wall behind)."""
        o = np.atleast_2d(np.asarray(origin, dtype=float))
        d = np.atleast_2d(np.asarray(through, dtype=float)) - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.distance - o[:, 2]) / d[:, 2]
        t = np.where(np.isfinite(t) & (t > 0), t, np.nan)
        return o + t[:, None] * d

    def intensity_at(self, points: ArrayLike) -> NDArray[np.float64]:
        """The wall's intensity at world points on it (n, 3), bilinear in the
        texture, ``fill`` outside it (and NaN for NaN points)."""
        P = np.atleast_2d(np.asarray(points, dtype=float))
        H, W = self.texture.shape
        s = self.scale
        i = (P[:, 0] - self.center[0]) / s + 0.5 * (W - 1)
        j = (P[:, 1] - self.center[1]) / s + 0.5 * (H - 1)
        out = np.full(len(P), float(self.fill))
        ok = np.isfinite(i) & np.isfinite(j)
        out[~ok] = np.nan
        inside = ok & (i >= 0) & (i <= W - 1) & (j >= 0) & (j <= H - 1)
        ii, jj = i[inside], j[inside]
        i0 = np.minimum(np.floor(ii).astype(int), W - 2 if W > 1 else 0)
        j0 = np.minimum(np.floor(jj).astype(int), H - 2 if H > 1 else 0)
        fi, fj = ii - i0, jj - j0
        T = self.texture
        i1, j1 = np.minimum(i0 + 1, W - 1), np.minimum(j0 + 1, H - 1)
        out[inside] = (
            (1 - fi) * (1 - fj) * T[j0, i0]
            + fi * (1 - fj) * T[j0, i1]
            + (1 - fi) * fj * T[j1, i0]
            + fi * fj * T[j1, i1]
        )
        return out


# -- presets ----------------------------------------------------------------------------


def _paper_scene(name: str, distance: float, focal_px: float) -> Background:
    """Scene A, B or C on the wall, sized so that a camera of focal length
    ``focal_px`` [pixels] and principal point (127.5, 127.5) at the origin looking
    along +Z sees Fig. 5 (for the paper's camera, Table 2, focal_px = 50)."""
    image = paper.scene_image(name)
    s = distance / focal_px  # metres per pixel at depth λ
    return Background.from_image(image, 256 * s, (0.0, 0.0), distance)


def _gradient(distance: float, focal_px: float, rng) -> Background:
    """Fig. 1a: a left-to-right gradient from black to white."""
    del rng
    texture = np.tile(np.linspace(0.0, 255.0, 256), (256, 1)).astype(np.uint8)
    return Background.from_image(texture, 256 * distance / focal_px, (0, 0), distance)


def _skyline(distance: float, focal_px: float, rng) -> Background:
    """Bright sky (230) above a dark city (30) of seeded blocks."""
    H = W = 256
    texture = np.full((H, W), 230, np.uint8)
    x = 0
    while x < W:
        w = int(rng.integers(8, 32))
        h = int(rng.integers(60, 170))
        texture[H - h :, x : x + w] = 30
        x += w
    return Background.from_image(texture, 256 * distance / focal_px, (0, 0), distance)


def _random(distance: float, focal_px: float, rng) -> Background:
    """Seeded bright ellipses (8–15) and convex polygons (3–7) on a dark wall (level
    25), each shape 8–40 texels in radius about a uniformly drawn centre: about a
    third of the wall is bright, and any point of it (the threat's start among
    them) is bright with about that probability."""
    import cv2

    H = W = 256
    texture = np.full((H, W), 25, np.uint8)
    for _ in range(int(rng.integers(8, 16))):
        center = (int(rng.integers(20, W - 20)), int(rng.integers(20, H - 20)))
        axes = (int(rng.integers(8, 40)), int(rng.integers(8, 40)))
        level = int(rng.integers(170, 256))
        cv2.ellipse(
            texture, center, axes, float(rng.uniform(0, 180)), 0, 360, level, -1, cv2.LINE_AA
        )
    for _ in range(int(rng.integers(3, 8))):
        # The hull of 3–7 points at radii 8–40 texels about the centre (points drawn
        # over the whole wall made hulls that nearly always covered its middle).
        center = rng.integers(20, W - 20, 2)
        n = int(rng.integers(3, 7))
        angle = rng.uniform(0.0, 2.0 * np.pi, n)
        radius = rng.uniform(8.0, 40.0, n)
        pts = center + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        pts = np.clip(np.rint(pts), 0, W - 1).astype(np.int32)
        cv2.fillPoly(texture, [cv2.convexHull(pts)], int(rng.integers(170, 256)), cv2.LINE_AA)
    return Background.from_image(texture, 256 * distance / focal_px, (0, 0), distance)


def _stars(distance: float, focal_px: float, rng) -> Background:
    """A star field: 300 bright discs (levels 170–255) of 3–10 pixels across as
    the loop's camera sees the wall from its start, on a dark sky (level 10); a
    512-texel texture, 2 texels a pixel there."""
    import cv2

    N = 512
    texture = np.full((N, N), 10, np.uint8)
    for _ in range(300):
        center = (int(rng.integers(0, N) * 16), int(rng.integers(0, N) * 16))
        radius = int(rng.uniform(3.0, 10.0) * 16)  # diameter 3–10 px = radius 3–10 texels
        cv2.circle(texture, center, radius, int(rng.integers(170, 256)), -1, cv2.LINE_AA, 4)
    return Background.from_image(texture, 256 * distance / focal_px, (0, 0), distance)


def _windows(distance: float, focal_px: float, rng) -> Background:
    """Distant lit windows: a dark facade (level 20) with a grid of windows 2–4 by
    3–6 pixels (as the loop's camera sees the wall from its start), 30 % of them
    lit (levels 180–255); a 512-texel texture, 2 texels a pixel there."""
    N = 512
    texture = np.full((N, N), 20, np.uint8)
    pitch = 16
    for j in range(4, N - pitch, pitch):
        for i in range(4, N - pitch, pitch):
            if rng.uniform() < 0.3:
                w, h = 2 * int(rng.integers(2, 5)), 2 * int(rng.integers(3, 7))
                texture[j : j + h, i : i + w] = int(rng.integers(180, 256))
    return Background.from_image(texture, 256 * distance / focal_px, (0, 0), distance)


#: The preset walls, built by :func:`preset`: the paper's scenes, a gradient, a
#: skyline, random shapes, and two worlds of small bright regions (``stars``,
#: ``windows``).
PRESETS = ("scene-a", "scene-b", "scene-c", "gradient", "skyline", "random", "stars", "windows")


def preset(
    name: str, seed: int = 0, distance: float = 1000.0, focal_px: float = 50.0
) -> Background:
    """A preset wall at ``Z = distance`` [m]: the paper's Scenes A–C (Fig. 5),
    ``gradient`` (Fig. 1a), ``skyline``, ``random``, ``stars`` and ``windows``
    (seeded), each texture sized so that a camera of focal length ``focal_px``
    [pixels] at the origin looking along +Z sees it whole in 256 pixels (the
    paper's camera: 50)."""
    if not isinstance(name, str) or name not in PRESETS:
        raise InputError(f"scenario must be one of {PRESETS}, got {name!r}")
    distance = as_positive("distance", distance, InputError, MAX_COORDINATE)
    focal_px = as_positive("focal_px", focal_px)
    rng = np.random.default_rng(_seed(seed))
    if name.startswith("scene-"):
        return _paper_scene(name[-1].upper(), distance, focal_px)
    build = {
        "gradient": _gradient,
        "skyline": _skyline,
        "random": _random,
        "stars": _stars,
        "windows": _windows,
    }[name]
    return build(distance, focal_px, rng)


def _seed(seed) -> int:
    return as_int("seed", seed, 0)


# -- threat motion ----------------------------------------------------------------------


class ThreatMotion:
    """A seeded threat trajectory, advanced in steps: ``position`` and ``velocity``
    now, :meth:`step` to move on by ``dt`` [s].

    Args:
        kind: ``"constant"`` (the paper's), ``"random"`` (piecewise-constant velocity,
            changed at Poisson times of rate ``change_rate`` [1/s] to a random
            direction at a random speed up to ``max_speed``), or ``"weave"``
            (sinusoidal motion of ``amplitude`` [m] and ``period`` [s] across the
            initial velocity and the up direction), or ``"evasive"`` (antagonistic,
            §V's "intentional camouflage": see :meth:`step`).
        position: Initial position [m].
        velocity: Initial velocity [m/s].
        seed: Seed of the random motion.
        evade_every: For ``"evasive"``: the time between heading decisions [s]
            (default 0.5 s).
        turn_rate: For ``"evasive"``: the largest turn [deg/s] (default 60°/s, so
            at most 30° per decision).
        look_ahead: For ``"evasive"``: how far ahead [s] it scores a heading
            (default 1 s).
    """

    def __init__(
        self,
        kind: str,
        position: ArrayLike,
        velocity: ArrayLike,
        seed: int = 0,
        change_rate: float = 0.5,
        max_speed: float | None = None,
        amplitude: float = 10.0,
        period: float = 8.0,
        up: ArrayLike = (0.0, -1.0, 0.0),
        evade_every: float = 0.5,
        turn_rate: float = 60.0,
        look_ahead: float = 1.0,
    ) -> None:
        if not isinstance(kind, str) or kind not in MOTIONS:
            raise InputError(f"motion must be one of {MOTIONS}, got {kind!r}")
        self.kind = kind
        self._p = as_vector("threat position", position, 3, InputError, MAX_COORDINATE)
        self._v0 = as_vector("threat velocity", velocity, 3, InputError, 1e4)
        self._v = self._v0.copy()
        self.t = 0.0
        self.rng = np.random.default_rng(_seed(seed))
        self.change_rate = as_positive("change_rate", change_rate)
        speed0 = float(np.linalg.norm(self._v0))
        self.max_speed = (
            max(speed0, 1e-9) if max_speed is None else as_positive("max_speed", max_speed)
        )
        self.amplitude = as_scalar("amplitude", amplitude)
        self.period = as_positive("period", period)
        up = as_vector("up", up)
        side = np.cross(self._v0, up)
        self._side = (
            side / np.linalg.norm(side) if np.linalg.norm(side) > 0 else np.array([1.0, 0.0, 0.0])
        )
        self._next_change = self._draw_change()
        self.evade_every = as_positive("evade_every", evade_every)
        self.turn_rate = as_in_range("turn_rate", turn_rate, 0.0, 3600.0, InputError, " deg/s")
        self.look_ahead = as_in_range("look_ahead", look_ahead, 0.0, 1e3, InputError, " s")
        self._next_decision = 0.0
        self.decisions = 0

    def _draw_change(self) -> float:
        return self.t + float(self.rng.exponential(1.0 / self.change_rate))

    @property
    def position(self) -> NDArray[np.float64]:
        """The threat's position now [m]."""
        return self._p.copy()

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The threat's velocity now [m/s]."""
        if self.kind == "weave":
            w = 2 * math.pi / self.period
            return self._v0 + self.amplitude * w * math.cos(w * self.t) * self._side
        return self._v.copy()

    def headings(self) -> NDArray[np.float64]:
        """For ``"evasive"``: the 17 candidate velocities of the next decision: the
        current one, and 8 directions around it at each of half and all the turn
        allowed in one decision (``turn_rate · evade_every``), at the same speed."""
        speed = float(np.linalg.norm(self._v))
        if speed == 0.0:
            return self._v[None, :].copy()
        h = self._v / speed
        e1 = np.cross(h, [0.0, 0.0, 1.0] if abs(h[2]) < 0.9 else [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(h, e1)
        turn = math.radians(self.turn_rate * self.evade_every)
        out = [h]
        for angle in (0.5 * turn, turn):
            for k in range(8):
                phi = 2.0 * math.pi * k / 8
                side = math.cos(phi) * e1 + math.sin(phi) * e2
                out.append(math.cos(angle) * h + math.sin(angle) * side)
        return speed * np.array(out)

    def evade(self, hosts: ArrayLike, wall: Background) -> None:
        """For ``"evasive"``: turn to the candidate heading (:meth:`headings`) whose
        position ``look_ahead`` seconds ahead has the darkest wall behind it as seen
        from the hosts' current positions (the brightest of the hosts' views, so
        that every host sees it against dark). The threat knows the wall's texture;
        it does not know the hosts' plans. Ties keep the current heading."""
        hosts = np.atleast_2d(np.asarray(hosts, dtype=float))
        best, best_score = self._v, math.inf
        for v in self.headings():
            ahead = self._p + self.look_ahead * v
            seen = wall.intensity_at(wall.hit(hosts, np.broadcast_to(ahead, hosts.shape)))
            score = float(np.max(np.where(np.isnan(seen), -1.0, seen)))
            if score < best_score - 1e-9:
                best, best_score = v, score
        self._v = np.array(best)
        self.decisions += 1

    def step(self, dt: float, hosts: ArrayLike | None = None, wall=None) -> None:
        """Move on by ``dt`` [s] (≥ 0). An ``"evasive"`` threat takes its heading
        decisions (:meth:`evade`) every ``evade_every`` seconds from the ``hosts``
        positions and the ``wall`` given; without them it flies straight."""
        dt = as_in_range("dt", dt, 0.0, 1e4, InputError, " s")
        if self.kind == "evasive":
            if hosts is not None and wall is not None and self.t >= self._next_decision - 1e-12:
                self.evade(hosts, wall)
                self._next_decision = self.t + self.evade_every
            self._p = self._p + dt * self._v
            self.t += dt
            return
        if self.kind == "weave":
            w = 2 * math.pi / self.period
            t1 = self.t + dt
            self._p = (
                self._p
                + dt * self._v0
                + self.amplitude * (math.sin(w * t1) - math.sin(w * self.t)) * self._side
            )
            self.t = t1
            return
        end = self.t + dt
        while self.kind == "random" and self._next_change <= end:
            self._p = self._p + (self._next_change - self.t) * self._v
            self.t = self._next_change
            direction = self.rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            self._v = direction * self.rng.uniform(0.3, 1.0) * self.max_speed
            self._next_change = self._draw_change()
        self._p = self._p + (end - self.t) * self._v
        self.t = end


#: The threat motion models.
MOTIONS = ("constant", "random", "weave", "evasive")


def make_motion(kind: str, position, velocity, seed: int = 0, **options) -> ThreatMotion:
    """A :class:`ThreatMotion` (a function for configs and CLIs)."""
    return ThreatMotion(kind, position, velocity, seed, **options)
