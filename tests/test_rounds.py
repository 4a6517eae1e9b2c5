"""The grid and the pattern search of many starts at once: the grid is each
start's candidates in their order, and the batched search, which computes the
starts still searching as compact copies, gives each start the bits of the
search written plainly for it alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conic_planner.detection.inscribed import (
    MAX_ITERATIONS,
    RHO_MAX,
    STEP_TOLERANCE,
    distance_to_outside,
    weight_rows,
)
from conic_planner.detection.rounds import (
    GRID_SIZE,
    MOVES,
    VERIFY_ROUNDS,
    grid,
    grid_best,
    pattern_search,
)
from conic_planner.detection.scoring import Batch, least_forms
from conic_planner.detection.search import Start


def _region(rng, shape=(70, 80)) -> np.ndarray:
    """A random region: a rotated ellipse, a second blob, and sometimes a bar."""
    H, W = shape
    jj, ii = np.mgrid[:H, :W]
    cx, cy = rng.uniform(25, W - 25), rng.uniform(25, H - 25)
    a, b, g = rng.uniform(6, 22), rng.uniform(2.5, 8), rng.uniform(0, math.pi)
    u = (ii - cx) * math.cos(g) + (jj - cy) * math.sin(g)
    v = -(ii - cx) * math.sin(g) + (jj - cy) * math.cos(g)
    region = (u / a) ** 2 + (v / b) ** 2 <= 1.0
    bx, by, r = rng.uniform(10, W - 10), rng.uniform(10, H - 10), rng.uniform(3, 9)
    region |= (ii - bx) ** 2 + (jj - by) ** 2 <= r * r
    if rng.random() < 0.5:
        j0 = int(rng.integers(5, H - 8))
        region[j0 : j0 + int(rng.integers(2, 5)), 4 : W - 4] = True
    return region


def _starts(rng, n):
    starts, feats = [], []
    for _ in range(n):
        region = _region(rng)
        s = Start(region, distance_to_outside(region), None)
        starts.append(s)
        feats.append(s.window(4.0 * s.r0 + 2.0))  # the own start's first window
    return starts, feats


def test_the_grid_is_each_starts_candidates_in_order():
    # Written out per start: each centre × the distinct aspects 0, ½, 1, 1½ of ρ_m
    # (capped) × 8 orientations by π/8 (one for ρ = 0); the rest repeat the first.
    rng = np.random.default_rng(2)
    starts, _ = _starts(rng, 12)
    starts[0].rho_m = 0.0  # a disc: one candidate per centre
    starts[1].rho_m = RHO_MAX  # the cap: 1½ ρ_m is ρ_m
    params, valid = grid(starts)
    assert params.shape == (12, GRID_SIZE, 4)
    for s, p, v in zip(starts, params, valid, strict=True):
        rhos = sorted({0.0, 0.5 * s.rho_m, s.rho_m, min(1.5 * s.rho_m, RHO_MAX)})
        want = [
            (cx, cy, rho, s.theta_m + k * math.pi / 8)
            for cx, cy in s.centres
            for rho in rhos
            for k in range(1 if rho == 0.0 else 8)
        ]
        assert v.sum() == len(want) and v[: len(want)].all()
        assert np.array_equal(p[: len(want)], np.array(want))
        assert np.array_equal(p[len(want) :], np.repeat(p[:1], GRID_SIZE - len(want), axis=0))
    assert valid[0].sum() in (1, 2) and valid[1].sum() in (17, 34)


def _plain_search(batch: Batch, best, best_t2):
    """The pattern search of :func:`pattern_search`'s docstring, for the one start
    of ``batch``, written as a plain loop."""
    best, best_t2 = best.copy(), float(best_t2)
    r0 = float(batch.r0[0])
    steps = np.array([0.5 * r0, 0.5 * r0, 0.25, 0.2])
    checked, checked_t2 = best.copy(), best_t2
    batch.kept(best[None], np.array([best_t2]), np.array([True]))
    active = True
    for round_ in range(1, MAX_ITERATIONS + 1):
        if not active:
            break
        trial = best + MOVES * steps
        rows = weight_rows(trial[None], batch.x0[:1, None], batch.y0[:1, None])
        t2 = batch.admissible(trial[None], least_forms(rows, batch.phi))[0]
        k = int(np.argmax(t2))
        if t2[k] > best_t2 * (1.0 + 1e-9):
            best, best_t2 = trial[k].copy(), float(t2[k])
        else:
            steps *= 0.5
            active = steps[0] >= STEP_TOLERANCE
        if round_ % VERIFY_ROUNDS == 0 or not active or round_ == MAX_ITERATIONS:
            true = float(batch.t2(best[None, None])[0, 0])
            if true < best_t2 * (1.0 - 1e-9):
                best, best_t2 = checked.copy(), checked_t2
                steps *= 0.5
                active = steps[0] >= STEP_TOLERANCE
                batch.kept(best[None], np.array([best_t2]), np.array([True]))
            else:
                checked, checked_t2, best_t2 = best.copy(), true, true
    return checked, checked_t2


@pytest.mark.parametrize("seed", range(4))
def test_the_batched_search_gives_each_start_its_plain_search(seed):
    rng = np.random.default_rng(seed)
    starts, feats = _starts(rng, 10)
    batch = Batch(starts, feats, 1.0)
    best, best_t2 = grid_best(batch)
    active = np.ones(batch.n, bool)
    active[::4] = False  # some start keeps its grid best, as a rival that lost does
    grid_t2 = best_t2.copy()
    pattern_search(batch, best, best_t2, active)
    rounds = []
    for i, (s, f) in enumerate(zip(starts, feats, strict=True)):
        alone = Batch([s], [f], 1.0)
        b, t2 = grid_best(alone)
        if i % 4 == 0:  # kept, its t² checked from its own row with the others'
            want, want_t2 = b[0], alone.t2(b[:1, None, :])[0, 0]
        else:
            want, want_t2 = _plain_search(alone, b[0], t2[0])
        assert np.array_equal(best[i], want) and best_t2[i] == want_t2
        assert best_t2[i] >= grid_t2[i]
        rounds.append(best_t2[i] > grid_t2[i])
    assert sum(rounds) >= 5  # the search moves most starts off their grid best
