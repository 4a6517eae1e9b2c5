"""Seeded inputs shared by the tests (not conftest): scenarios whose host lies
outside its cone, the options' weights, random covariances, and drawn frames
with the comparisons detection is checked by."""

from __future__ import annotations

import functools

import cv2
import numpy as np

from conic_planner import Ellipse, Planner
from conic_planner.fixtures import scenarios
from conic_planner.fixtures.synthetic import render_ellipses
from conic_planner.sim import SimConfig, simulate

#: The weights of the options' tests: all four terms present, none equal.
WEIGHTS = (0.4, 0.3, 0.2, 0.1)


def outside_scenarios(seed, count, **kw):
    """``count`` seeded random scenarios whose host lies outside its cone."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        s = scenarios.random_scenario(rng, **kw)
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        if cone.margin(s.host) < 0:
            out.append(s)
    return out


def random_covariance(rng, scale):
    """A random symmetric positive-definite 3×3 covariance of about ``scale`` [m]."""
    A = rng.normal(size=(3, 3))
    return scale**2 * (A @ A.T / 3 + 0.05 * np.eye(3))


def angle_error(g1: float, g2: float) -> float:
    """|γ1 − γ2| modulo 180° [degrees]."""
    return abs((g1 - g2 + 90.0) % 180.0 - 90.0)


def random_ellipses(rng, shape, n, intensity=(160, 255), a_range=(8, 50)):
    """n non-overlapping ellipses well inside an image of ``shape``."""
    H, W = shape
    out = []
    while len(out) < n:
        a = rng.uniform(*a_range)
        b = rng.uniform(5.0, a)
        e = Ellipse(
            rng.uniform(a + 4, W - a - 4),
            rng.uniform(a + 4, H - a - 4),
            a,
            b,
            rng.uniform(-90, 90),
            rng.uniform(*intensity),
        )
        if all(np.hypot(e.xc - o.xc, e.yc - o.yc) > e.a + o.a + 8 for o in out):
            out.append(e)
    return out


def to_uint8(image):
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def match(found, truth):
    """Pair each true ellipse with the detected one nearest to it."""
    assert len(found) == len(truth), f"found {len(found)} regions, drew {len(truth)}"
    pairs = []
    for t in truth:
        d = min(found, key=lambda e: np.hypot(e.xc - t.xc, e.yc - t.yc))
        pairs.append((d, t))
    assert len({id(d) for d, _ in pairs}) == len(truth), "two truths matched one detection"
    return pairs


def pixel_pass_fraction(e: Ellipse, mask: np.ndarray) -> float:
    """Independent count: pixels whose centres satisfy eq. (4) and pass."""
    jj, ii = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    inside = e.level(np.column_stack([ii.ravel(), jj.ravel()])).reshape(mask.shape) <= 1.0
    return float(mask[inside].mean())


def skyline():
    H = W = 256
    jj, ii = np.mgrid[0:H, 0:W]
    horizon = 100 + 20 * np.sin(ii[0] / 15.0) + 10 * np.sign(np.sin(ii[0] / 7.0))
    return np.where(jj < horizon[None, :], 230, 40).astype(np.uint8)


def gradient():
    # Fig. 1: a vertical gradient, bright at the top.
    return np.tile(np.linspace(255, 0, 256)[:, None], (1, 256)).astype(np.uint8)


def blob_with_hole():
    ring = [Ellipse(128, 128, 80, 60, 20, 240), Ellipse(128, 128, 30, 25, 20, 30)]
    return to_uint8(render_ellipses((256, 256), ring, 20.0))


def rectangle():
    img = np.full((256, 256), 30, np.uint8)
    img[60:180, 50:210] = 220
    return img


def write_image(path, image) -> str:
    """Write ``image`` with OpenCV (by the path's extension); its path as text."""
    assert cv2.imwrite(str(path), image)
    return str(path)


@functools.cache
def one_host_runs() -> dict:
    """Scene B under hover, follow and cone, 80 steps (simulated once per process)."""
    return {
        policy: simulate(SimConfig(policy=policy, steps=80, scenario="scene-b", seed=4))
        for policy in ("hover", "follow", "cone")
    }


@functools.cache
def two_host_runs() -> dict:
    """Two hosts under cone ×2 and team, constant and evasive threats, 80 steps."""
    out = {}
    for policy in ("cone", "team"):
        for motion in ("constant", "evasive"):
            cfg = SimConfig(
                scenario="scene-b",
                steps=80,
                hosts=2,
                policy=policy,
                motion=motion,
                threat=(5.0, -5.0, 60.0),
                threat_velocity=(1.0, 1.5, 0.5),
                seed=2,
            )
            out[policy, motion] = simulate(cfg)
    return out
