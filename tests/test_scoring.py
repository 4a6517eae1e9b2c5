"""Scoring many candidates of many starts at once: products in blocks have the
values of the whole, a start's t² is the least form over its points whatever the
others in its batch, and the admissibility rules hold candidate by candidate."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from reference import ellipse_level

from conic_planner.detection.inscribed import RHO_MAX, distance_to_outside
from conic_planner.detection.scoring import (
    BLOCK_COLUMNS,
    BLOCK_ROWS,
    FAR_POINT,
    Batch,
    grouped,
    least_forms,
    stacked,
)
from conic_planner.detection.search import Start


def test_large_products_are_taken_in_blocks_with_the_same_values():
    # Products of many candidates and thousands of edge points are taken in blocks
    # (OpenBLAS would run one whole on threads that then spin for 0.1 s): against
    # the whole product in NumPy, to the round-off of a 6-term dot product (each
    # block is the same BLAS kernel on fewer rows and columns; 1e-12 relative to
    # the terms' size is far above a few ulps of them).
    rng = np.random.default_rng(8)
    for g, m, n in [
        (1, 1, 5000),
        (3, 50, 2880),
        (2, 33, 1025),
        (4, 8, 300),
        (1, BLOCK_ROWS, BLOCK_COLUMNS),
    ]:
        rows = rng.normal(size=(g, m, 6))
        phi = rng.normal(size=(g, 6, n)) * rng.uniform(1, 100, (g, 6, 1))
        whole = np.matmul(rows, phi)
        scale = np.matmul(np.abs(rows), np.abs(phi))
        least = least_forms(rows, phi)
        assert least.shape == (g, m)
        assert np.all(np.abs(least - whole.min(axis=2)) <= 1e-12 * scale.max(axis=2))


def test_groups_pad_each_count_to_its_own_power_of_two_with_far_points():
    counts = [1, 2, 3, 5, 8, 9, 300, 0]
    sizes = {}
    for members, size in grouped(counts):
        for i in members:
            sizes[int(i)] = size
    assert [sizes[i] for i in range(len(counts))] == [1, 2, 4, 8, 8, 16, 512, 1]
    feats = [np.arange(6.0 * n).reshape(6, n) for n in (3, 4)]
    out = stacked(feats, 4)
    assert np.array_equal(out[0, :, :3], feats[0]) and np.array_equal(out[1], feats[1])
    assert np.array_equal(out[0, :, 3], FAR_POINT)


def _blob(rng, shape=(60, 70)) -> np.ndarray:
    """A union of two random discs and a bar: a region of a few parts."""
    H, W = shape
    jj, ii = np.mgrid[:H, :W]
    region = np.zeros(shape, bool)
    for _ in range(2):
        cx, cy, r = rng.uniform(15, W - 15), rng.uniform(15, H - 15), rng.uniform(4, 12)
        region |= (ii - cx) ** 2 + (jj - cy) ** 2 <= r * r
    j0 = int(rng.integers(5, H - 10))
    region[j0 : j0 + int(rng.integers(2, 6)), 5 : W - 5] = True
    return region


def _batch(rng, n=6, min_axis=1.0):
    starts, feats = [], []
    for _ in range(n):
        region = _blob(rng)
        start = Start(region, distance_to_outside(region), None)
        starts.append(start)
        feats.append(start.window(4.0 * start.r0 + 2.0))
    return Batch(starts, feats, min_axis), starts, feats


def _form(params, points):
    """Independently: eq. (4)'s form at ``points`` (N × 2) of the ellipse of the
    candidate ``(cx, cy, ρ, θ)`` at scale 1 (semi-axes e^ρ and e^−ρ, γ = θ), whose
    least value over the edge points is the candidate's t²."""
    cx, cy, rho, theta = params
    e = SimpleNamespace(
        xc=cx, yc=cy, a=math.exp(rho), b=math.exp(-rho), gamma_deg=math.degrees(theta)
    )
    return ellipse_level(e, points)


def test_t2_is_the_least_form_over_each_starts_points_and_admissible():
    rng = np.random.default_rng(4)
    batch, starts, feats = _batch(rng)
    C = 40
    params = np.empty((batch.n, C, 4))
    for i, s in enumerate(starts):
        H, W = s.region.shape
        params[i, :, 0] = rng.uniform(-3, W + 3, C)
        params[i, :, 1] = rng.uniform(-3, H + 3, C)
        params[i, :, 2] = rng.uniform(-1.6, 1.6, C)
        params[i, :, 3] = rng.uniform(-math.pi, math.pi, C)
    got = batch.t2(params)
    for i, (s, f) in enumerate(zip(starts, feats, strict=True)):
        # The window's points back from their features: x = −f₃/2, y = −f₄/2.
        points = np.column_stack([-0.5 * f[3] + s.x0, -0.5 * f[4] + s.y0])
        H, W = s.region.shape
        for c in range(C):
            cx, cy, rho, _ = params[i, c]
            t2 = float(_form(params[i, c], points).min())
            ci, cj = round(cx), round(cy)
            on = 0 <= ci < W and 0 <= cj < H and s.region[cj, ci]
            ok = on and abs(rho) <= RHO_MAX and t2 * math.exp(-2 * abs(rho)) >= 1.0
            if ok:
                # The batch expands the form about the start's point (x0, y0): its
                # 6 terms are at most 4 e^{2|ρ|} (|q − x0|² + |c − x0|²), and their
                # round-off a few ulps of that; 1e-13 of it is 20 times more.
                reach = np.sum((points - (s.x0, s.y0)) ** 2, axis=1).max()
                scale = math.exp(2 * abs(rho)) * (reach + (cx - s.x0) ** 2 + (cy - s.y0) ** 2)
                assert abs(got[i, c] - t2) <= 1e-13 * scale
            else:
                assert got[i, c] == 0.0


def test_a_subset_of_starts_gets_the_bits_of_the_whole_batch():
    rng = np.random.default_rng(12)
    batch, starts, _ = _batch(rng, n=9)
    params = np.stack(
        [
            np.column_stack(
                [
                    np.full(5, s.x0) + rng.normal(0, 1, 5),
                    np.full(5, s.y0) + rng.normal(0, 1, 5),
                    rng.uniform(0, 1, 5),
                    rng.uniform(0, 3, 5),
                ]
            )
            for s in starts
        ]
    )
    whole = batch.t2(params)
    for which in (np.arange(9) % 2 == 0, np.arange(9) == 4, np.ones(9, bool)):
        assert np.array_equal(batch.t2(params, which=which), whole[which])
