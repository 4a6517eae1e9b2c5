"""The inscribed criterion of :mod:`conic_planner.detection.inscribed`, scored for
many candidate ellipses of many starts at once.

A :class:`Batch` holds the starts of a frame's regions that are searched
together, each with the features of its window's edge points, grouped by their
padded count: every candidate of every start in a group is then one stacked
product of candidate rows (:func:`~conic_planner.detection.inscribed.weight_rows`)
with the group's features, and its t² the least value over the start's points
(:func:`least_forms`). The Python work grows with the passes, not with starts ×
candidates.

Each stacked product is cut into blocks of at most :data:`BLOCK_ROWS` candidates
× :data:`BLOCK_COLUMNS` points per start: OpenBLAS runs a larger one on threads
that then spin.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.detection.inscribed import RHO_MAX, features, weight_rows

__all__ = [
    "BLOCK_COLUMNS",
    "BLOCK_ROWS",
    "FAR_POINT",
    "KEEP_POINTS",
    "Batch",
    "grouped",
    "least_forms",
    "stacked",
]

#: The largest products of candidate rows and edge-point features taken at once.
#: OpenBLAS runs a product on its threads past M·N·K = 2¹⁸ (a matrix–vector one
#: past m·n = 9,216), and they then spin for about 0.1 s, on the core the loop's
#: render thread and its next steps would use: blocks of 32 rows × 1,024 points
#: per region stay under both (a long horizon region has thousands of edge points).
BLOCK_ROWS, BLOCK_COLUMNS = 32, 1024
#: The features of a point no candidate reaches: it pads a start's points to its
#: group's count.
FAR_POINT = features(np.array([1e6]), np.array([1e6]))[:, 0]
#: The pattern search scores at most this many edge points per start, those of
#: least form at its start (:meth:`Batch.kept`).
KEEP_POINTS = 384


def grouped(counts: list[int]) -> list[tuple[NDArray[np.intp], int]]:
    """Indices grouped by their padded count (the next power of 2 of each count):
    ``(indices, padded count)``. A region's padding depends on its own count alone,
    so its products, and so its result, do not depend on the other regions."""
    groups: dict[int, list[int]] = {}
    for i, n in enumerate(counts):
        groups.setdefault(1 << (max(n, 1) - 1).bit_length(), []).append(i)
    return [(np.array(g), size) for size, g in groups.items()]


def stacked(feats: list[NDArray[np.float64]], size: int) -> NDArray[np.float64]:
    """``feats`` (each 6 × P_i, P_i ≤ ``size``) padded with far points to one array
    n × 6 × ``size``."""
    out = np.empty((len(feats), 6, size))
    out[:] = FAR_POINT[None, :, None]
    for i, f in enumerate(feats):
        out[i, :, : f.shape[1]] = f
    return out


def least_forms(rows: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """``min_p rows[g, c] · phi[g, :, p]`` for g regions × c candidates, in blocks
    of at most BLOCK_ROWS × BLOCK_COLUMNS per region."""
    G, C, _ = rows.shape
    out = np.full((G, C), np.inf)
    for i in range(0, C, BLOCK_ROWS):
        part = out[:, i : i + BLOCK_ROWS]
        r = rows[:, i : i + BLOCK_ROWS]
        for j in range(0, phi.shape[2], BLOCK_COLUMNS):
            np.minimum(part, np.matmul(r, phi[:, :, j : j + BLOCK_COLUMNS]).min(axis=2), out=part)
    return out


class Batch:
    """The starts searched together, their window points grouped by count.

    ``starts`` have ``x0, y0`` (the point the features are taken about), ``r0``
    (the radius of their largest disc [pixels]), ``region`` (bool) and
    ``region_u8`` (its uint8 view); ``feats`` are the features (6 × P) of each
    start's window points; a candidate's semi-minor axis must reach ``min_axis``
    [pixels]."""

    def __init__(self, starts, feats: list[NDArray[np.float64]], min_axis: float):
        self.starts, self.feats, self.min_axis = starts, feats, min_axis
        self.n = len(starts)
        self.x0 = np.array([s.x0 for s in starts])
        self.y0 = np.array([s.y0 for s in starts])
        self.r0 = np.array([s.r0 for s in starts])
        masks = [s.region for s in starts]
        self.widths = np.array([m.shape[1] for m in masks])
        self.heights = np.array([m.shape[0] for m in masks])
        # Each region's pixels framed by a ring of False: a candidate's centre
        # pixel, clipped to the ring, is then one lookup whether on the array or off.
        framed = [
            cv2.copyMakeBorder(np.ascontiguousarray(s.region_u8), 1, 1, 1, 1, cv2.BORDER_CONSTANT)
            for s in starts
        ]
        self.offsets = np.cumsum([0] + [f.size for f in framed[:-1]])
        self.flat = np.concatenate([f.ravel() for f in framed]).view(bool)
        self.groups = [
            (g, stacked([feats[i] for i in g], size))
            for g, size in grouped([f.shape[1] for f in feats])
        ]
        self.phi = np.empty((self.n, 6, KEEP_POINTS))  # the kept points (:meth:`kept`)

    def t2(self, params, valid=None, which=None) -> NDArray[np.float64]:
        """t² of candidates ``params`` (n × C × 4, all starts) over each start's
        window points, 0 where not admissible (:meth:`admissible`); with ``which``
        (bool, n), of those starts alone (k × C). Each start's products are its
        own, so a start gets the same bits alone or with the others."""
        out = np.zeros(params.shape[:2])
        for members, phi in self.groups:
            if which is not None:
                sel = which[members]
                if not sel.any():
                    continue
                members, phi = members[sel], phi if sel.all() else phi[sel]
            rows = weight_rows(params[members], self.x0[members, None], self.y0[members, None])
            out[members] = least_forms(rows, phi)
        if which is None:
            return self.admissible(params, out, valid)
        idx = np.flatnonzero(which)
        return self.admissible(
            params[idx], out[idx], None if valid is None else valid[idx], idx=idx
        )

    def admissible(self, params, t2, valid=None, idx=None) -> NDArray[np.float64]:
        """``t2`` with 0 for each candidate whose centre is off its region's pixels
        (the ellipse would sit in a hole) or off the array, whose aspect is past
        ASPECT_MAX, whose semi-minor axis would be under ``min_axis``, or not
        ``valid``; ``idx`` the starts of the rows (default all)."""
        self.admissible_at(
            params, t2, self.centre_lookup(np.arange(self.n) if idx is None else idx)
        )
        if valid is not None:
            t2[~valid] = 0.0
        return t2

    def centre_lookup(self, idx) -> tuple[NDArray[np.intp], ...]:
        """``(W, H, base, stride)`` of the starts ``idx`` (each k × 1), for
        :meth:`admissible_at`: the centre pixel (i, j), each clipped to −1…W or
        −1…H, is ``flat[base + j·stride + i]``."""
        W, H = self.widths[idx, None], self.heights[idx, None]
        return W, H, self.offsets[idx, None] + (W + 3), W + 2

    def admissible_at(self, params, t2, where) -> None:
        """:meth:`admissible` in place, with no ``valid``, for the starts of
        ``where`` (:meth:`centre_lookup`)."""
        W, H, base, stride = where
        np.maximum(t2, 0.0, out=t2)
        ci = np.minimum(np.maximum(np.rint(params[..., 0]), -1), W).astype(np.intp)
        cj = np.minimum(np.maximum(np.rint(params[..., 1]), -1), H).astype(np.intp)
        cj *= stride
        cj += ci
        cj += base
        ok = self.flat[cj]
        rho = np.abs(params[..., 2])
        ok &= rho <= RHO_MAX
        ok &= t2 * np.exp(-2.0 * rho) >= self.min_axis**2
        t2[~ok] = 0.0

    def kept(self, best, best_t2, which) -> None:
        """For the starts ``which``: the points within twice the scale of ``best``
        (the pattern search's moves are a fraction of its size: the points farther
        out cannot bound them before nearer ones do), at most :data:`KEEP_POINTS` of
        them, the least form first, into :attr:`phi` (n × 6 × KEEP_POINTS, padded)."""
        rows = weight_rows(best[:, None, :], self.x0[:, None], self.y0[:, None])[:, 0, :]
        bound = 4.0 * np.maximum(best_t2, self.r0 * self.r0)
        for i in np.flatnonzero(which):
            f = self.feats[i]
            level = rows[i] @ f
            near = np.flatnonzero(level <= bound[i])
            if near.size > KEEP_POINTS:
                near = np.sort(near[np.argpartition(level[near], KEEP_POINTS - 1)[:KEEP_POINTS]])
            self.phi[i] = FAR_POINT[:, None]
            self.phi[i, :, : near.size] = f[:, near]
