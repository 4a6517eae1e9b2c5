"""The inscribed search's grid and pattern search, for every start of a
:class:`~conic_planner.detection.scoring.Batch` at once.

The grid scores a fixed set of candidates per start in one pass
(:func:`grid_best`). The pattern search (:func:`pattern_search`) then moves each
start's best, round by round, all starts still searching in one stacked product
per round. A round's cost is then mostly its fixed count of NumPy calls, whatever
the number of starts: the starts computed shrink only when at most half of them
still search (:class:`LiveStarts`), so that the many rounds where a few starts
have stopped need no re-indexing of the others.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from conic_planner.detection.inscribed import MAX_ITERATIONS, RHO_MAX, STEP_TOLERANCE, weight_rows
from conic_planner.detection.scoring import Batch

__all__ = [
    "GRID_SIZE",
    "MOVES",
    "VERIFY_ROUNDS",
    "LiveStarts",
    "grid",
    "grid_best",
    "pattern_search",
]

#: Candidates of the grid: 2 centres × (1 + 3 aspects × 8 orientations).
GRID_SIZE = 50
#: Rounds between checks of the pattern search's best over all points.
VERIFY_ROUNDS = 8
#: The 8 moves of a round, in units of each start's steps: + then − along the
#: centre's x and y, ρ and θ (the first of the best wins).
MOVES = np.concatenate([np.eye(4), -np.eye(4)])


def grid(starts) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The grid ``(cx, cy, ρ, θ)`` of each start (n × GRID_SIZE × 4) and which of
    its entries are candidates: each of the start's ``centres`` (one or two) × the
    aspects 0, ½, 1 and 1½ of its moments' ``rho_m`` (each once, capped at
    RHO_MAX) × 8 orientations from ``theta_m`` by π/8 (one for a circle), in that
    order; the entries past a start's candidates repeat its first. One size
    whatever the starts, so that each start's products are its own."""
    n = len(starts)
    theta = np.array([s.theta_m for s in starts])
    rho_m = np.array([s.rho_m for s in starts])
    centres = np.array([(s.centres * 2)[:2] for s in starts]).reshape(n, 2, 2)
    rho = np.stack([np.zeros(n), 0.5 * rho_m, rho_m, np.minimum(1.5 * rho_m, RHO_MAX)], axis=1)
    k = np.arange(8)
    # Candidate (centre c, aspect r, orientation k) where the centre, the aspect
    # (not that of the one before it) and the orientation (only k = 0 for ρ = 0) are.
    take = np.ones((n, 2, 4, 8), bool)
    take[:, 1] = np.array([len(s.centres) > 1 for s in starts])[:, None, None]
    take[:, :, 1:] &= (rho[:, 1:] != rho[:, :-1])[:, None, :, None]
    take &= (k > 0)[None, None, None, :] <= (rho != 0.0)[:, None, :, None]
    full = np.empty((n, 2, 4, 8, 4))
    full[..., 0] = centres[:, :, None, None, 0]
    full[..., 1] = centres[:, :, None, None, 1]
    full[..., 2] = rho[:, None, :, None]
    full[..., 3] = theta[:, None, None, None] + k * math.pi / 8
    take, full = take.reshape(n, -1), full.reshape(n, -1, 4)
    order = np.argsort(~take, axis=1, kind="stable")[:, :GRID_SIZE]
    params = np.take_along_axis(full, order[:, :, None], axis=1)
    valid = np.arange(GRID_SIZE) < np.count_nonzero(take, axis=1)[:, None]
    params[~valid] = np.broadcast_to(params[:, :1], params.shape)[~valid]
    return params, valid


def grid_best(batch: Batch):
    """The best :func:`grid` candidate ``(cx, cy, ρ, θ)`` of each start (the first
    of the best) and its t²."""
    params, valid = grid(batch.starts)
    t2 = batch.t2(params, valid=valid)
    k = np.argmax(t2, axis=1)
    rows = np.arange(batch.n)
    return params[rows, k], t2[rows, k]


def pattern_search(batch: Batch, best, best_t2, active) -> None:
    """The pattern search of every start at once, in place on ``best`` (n × 4) and
    ``best_t2``: each round the 8 :data:`MOVES` of each start still searching
    (centre, ρ, θ by ± its steps) on its kept points; a better move is taken (the
    first of the best), else the start's steps are halved, until its centre step
    falls under STEP_TOLERANCE or MAX_ITERATIONS rounds have run; ``active`` (in
    place) marks the starts that search.

    Every :data:`VERIFY_ROUNDS` rounds and at the end each start's best is checked
    over all its window's points: a start whose kept points let it move where a
    point left out binds goes back to its last checked best, with its steps
    halved and its kept points chosen afresh there."""
    steps = np.column_stack(
        [0.5 * batch.r0, 0.5 * batch.r0, np.full(batch.n, 0.25), np.full(batch.n, 0.2)]
    )
    checked, checked_t2 = best.copy(), best_t2.copy()
    batch.kept(best, best_t2, active)
    live = LiveStarts(batch, active, best, best_t2, steps)
    for round_ in range(1, MAX_ITERATIONS + 1):
        if not live.active.any():
            break
        if 2 * int(np.count_nonzero(live.active)) <= live.m:
            live.store(best, best_t2, steps, active)
            live = LiveStarts(batch, active, best, best_t2, steps)
        live.round()
        if round_ % VERIFY_ROUNDS == 0 or not live.active.any() or round_ == MAX_ITERATIONS:
            live.store(best, best_t2, steps, active)
            _verify(batch, best, best_t2, steps, active, checked, checked_t2, round_)
            live = LiveStarts(batch, active, best, best_t2, steps)
    best[:], best_t2[:] = checked, checked_t2


def _verify(batch: Batch, best, best_t2, steps, active, checked, checked_t2, round_: int):
    """The check of :func:`pattern_search`, in place. A start that has not moved
    since its last check keeps its checked t²; the first check takes every
    start's, each from its own row (the grid's value came from a block of rows)."""
    moved = np.any(best != checked, axis=1) | (round_ <= VERIFY_ROUNDS)
    true = best_t2.copy()
    if moved.any():
        true[moved] = batch.t2(best[:, None, :], which=moved)[:, 0]
    off = true < best_t2 * (1.0 - 1e-9)
    good = ~off
    checked[good], checked_t2[good] = best[good], true[good]
    best_t2[good] = true[good]
    if off.any():
        best[off], best_t2[off] = checked[off], checked_t2[off]
        steps[off] *= 0.5
        active[off] = steps[off, 0] >= STEP_TOLERANCE
        batch.kept(best, best_t2, off)


class LiveStarts:
    """The starts a run of rounds computes (those ``active``), as compact copies of
    their state: ``m`` of them. A start that stops during the run is still
    computed, but no longer moved; :meth:`store` writes the state back."""

    def __init__(self, batch: Batch, active, best, best_t2, steps) -> None:
        idx = np.flatnonzero(active)
        self.batch, self.idx, self.m = batch, idx, idx.size
        self.best, self.t2, self.steps = best[idx], best_t2[idx], steps[idx]
        self.active = active[idx]
        self.x0, self.y0 = batch.x0[idx, None], batch.y0[idx, None]
        self.phi = batch.phi if idx.size == batch.n else batch.phi[idx]
        self.trial = np.empty((self.m, len(MOVES), 4))
        self.rows = np.empty((self.m, len(MOVES), 6))
        self.product = np.empty((self.m, len(MOVES), self.phi.shape[2]))
        self.forms = np.empty((self.m, len(MOVES)))
        self.rank = np.arange(self.m)
        self.where = batch.centre_lookup(idx)

    def store(self, best, best_t2, steps, active) -> None:
        """Write the live starts' state into the batch's arrays."""
        idx = self.idx
        best[idx], best_t2[idx], steps[idx], active[idx] = (
            self.best,
            self.t2,
            self.steps,
            self.active,
        )

    def round(self) -> None:
        """One round of :func:`pattern_search` for the live starts."""
        trial = np.multiply(MOVES[None, :, :], self.steps[:, None, :], out=self.trial)
        trial += self.best[:, None, :]
        rows = weight_rows(trial, self.x0, self.y0, out=self.rows)
        np.matmul(rows, self.phi, out=self.product)
        t2 = self.product.min(axis=2, out=self.forms)
        self.batch.admissible_at(trial, t2, self.where)
        k = np.argmax(t2, axis=1)
        top = t2[self.rank, k]
        better = top > self.t2 * (1.0 + 1e-9)
        better &= self.active
        self.best[better] = trial[better, k[better]]
        self.t2[better] = top[better]
        down = self.active & ~better
        self.steps[down] *= 0.5
        down &= self.steps[:, 0] < STEP_TOLERANCE
        self.active[down] = False
