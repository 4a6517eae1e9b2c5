"""Pixel-centre counts of many ellipses at once, each over its own region's ROI.

The detector checks every ellipse it returns against the pixels it covers: the
share of its pixel centres that pass the threshold (:meth:`Cover.shares`), the
bisection that shrinks an ellipse until ``fraction`` of them pass
(:func:`shrink_all`), and the mean score of the passing pixels inside it
(:func:`intensities`). Here each is one vectorised pass over all the ellipses of
a frame, row by row of their bounding boxes: in each row the pixel centres inside
an ellipse are one run, whose ends come in closed form and are then settled by
:meth:`Ellipse.pixels_inside <conic_planner.Ellipse.pixels_inside>`'s own test
(:func:`~conic_planner.geometry.ellipse.quadratic_level`) at the pixels about
them, and the passing pixels of a run are a difference of the ROIs' running
count (the one-dimensional integral image). With the same boxes
(:func:`~conic_planner.geometry.ellipse.pixel_boxes`), the counts are those of a
loop over the ellipses, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.ellipse import Ellipse, pixel_boxes, quadratic_level

__all__ = [
    "GATHER_SHARE",
    "SHRINK_STEPS",
    "SHRINK_TOLERANCE",
    "Cover",
    "RoiStack",
    "intensities",
    "params",
    "pass_fraction",
    "shrink_all",
]

#: Most bisection steps of :func:`shrink_all`, and the width [pixels] of the
#: bracket on the shrink δ at which it stops.
SHRINK_STEPS = 12
SHRINK_TOLERANCE = 0.01

#: :attr:`Cover.n_pass` counts the pixels where they are when they are fewer than
#: this share of the stack's, and makes the stack's running count otherwise (one
#: pass over the whole stack, kept for the next covers).
GATHER_SHARE = 0.25


class RoiStack:
    """The ROIs of a frame's regions, laid end to end: each one's passing pixels
    (``masks``, bool) and, optionally, its scores (``scores``, float32), both of
    the ROI's shape."""

    def __init__(
        self,
        masks: Sequence[NDArray[np.bool_]],
        scores: Sequence[NDArray[np.float32]] | None = None,
    ) -> None:
        self.shapes = [m.shape for m in masks]
        self.shape_array = np.array(self.shapes, dtype=np.intp).reshape(-1, 2)
        self.widths = self.shape_array[:, 1]
        self.offsets = np.cumsum([0] + [m.size for m in masks[:-1]], dtype=np.intp)
        self.mask = _flat(masks, bool)
        self.score = None if scores is None else _flat(scores, np.float32)
        self._prefix: NDArray[np.int32] | None = None

    def cover(self, ellipses: Sequence[Ellipse], rois: Sequence[int], grow: float = 0.0) -> Cover:
        """The pixel centres inside each of ``ellipses`` (semi-axes grown by
        ``grow`` pixels; ellipse k in the coordinates of ROI ``rois[k]``)."""
        xc, yc, a, b, gamma = params(ellipses)
        return self.cover_arrays(xc, yc, a + grow, b + grow, gamma, rois)

    def cover_arrays(self, xc, yc, a, b, gamma_deg, rois) -> Cover:
        """:meth:`cover` of the ellipses of parameter arrays ``xc, yc, a, b,
        gamma_deg`` [pixels, degrees], row by row of each one's box
        (:func:`~conic_planner.geometry.ellipse.pixel_boxes`)."""
        rois = np.asarray(rois, dtype=np.intp)
        K = len(rois)
        box, form = pixel_boxes(xc, yc, a, b, gamma_deg, self.shape_array[rois])
        rows = np.where(
            (box[:, 1] < box[:, 0]) | (box[:, 3] < box[:, 2]), 0, box[:, 3] - box[:, 2] + 1
        )
        ids = np.repeat(np.arange(K), rows)
        first = np.concatenate([[0], np.cumsum(rows)])
        j = box[ids, 2] + (np.arange(first[-1]) - first[ids])
        p, q, r = form[ids].T
        x0 = np.asarray(xc, float)[ids]
        i0, i1 = box[ids, 0], box[ids, 1]
        dy = j - np.asarray(yc, float)[ids]
        # The row's real interval of p dx² + 2q dx dy + r dy² ≤ 1, then the exact
        # test (quadratic_level, as pixels_inside takes it) at the pixels about
        # each end: the interval's rounding is far below a pixel.
        root = np.sqrt(np.maximum(p - (p * r - q * q) * dy * dy, 0.0))
        lo = np.clip(np.ceil(x0 + (-q * dy - root) / p), i0, i1).astype(np.intp)
        hi = np.clip(np.floor(x0 + (-q * dy + root) / p), i0, i1).astype(np.intp)
        steps = np.array([-1, 0, 1])
        near_lo, near_hi = lo[:, None] + steps, hi[:, None] - steps
        ok_lo = self._inside(near_lo, i0, i1, p, q, r, x0, dy)
        ok_hi = self._inside(near_hi, i0, i1, p, q, r, x0, dy)
        found = ok_lo.any(axis=1) & ok_hi.any(axis=1)
        left = near_lo[np.arange(len(lo)), np.argmax(ok_lo, axis=1)]
        right = near_hi[np.arange(len(hi)), np.argmax(ok_hi, axis=1)]
        count = np.where(found, np.maximum(right - left + 1, 0), 0)
        base = self.offsets[rois[ids]] + j * self.widths[rois[ids]]
        return Cover(self, first, base + left, count, ids)

    @staticmethod
    def _inside(cols, i0, i1, p, q, r, xc, dy):
        """Whether the pixel centres ``cols`` (rows × candidates) of each row lie in
        its ellipse and its box."""
        level = quadratic_level(p[:, None], q[:, None], r[:, None], cols - xc[:, None], dy[:, None])
        return (level <= 1.0) & (cols >= i0[:, None]) & (cols <= i1[:, None])

    @property
    def has_prefix(self) -> bool:
        """Whether :attr:`prefix` is at hand (it costs a pass over the stack)."""
        return self._prefix is not None

    @property
    def prefix(self) -> NDArray[np.int32]:
        """The running count of passing pixels over the stack (a leading 0): the
        passing pixels of a run of one row are a difference of two entries."""
        if self._prefix is None:
            # (uint8 into int32: numpy's bool-to-intp running sum is 14x slower)
            counts = np.cumsum(self.mask.view(np.uint8), dtype=np.int32)
            self._prefix = np.concatenate([np.zeros(1, np.int32), counts])
        return self._prefix


class Cover:
    """What :meth:`RoiStack.cover` found: per row of ellipse k (rows
    ``first[k]:first[k + 1]``), the flat index ``start`` in the stack of its first
    pixel centre inside and how many follow (``count``); ``n`` per ellipse, and
    :attr:`n_pass` (from the stack's running count, on first use)."""

    def __init__(self, stack: RoiStack, first, start, count, ids) -> None:
        self.stack, self.first, self.start, self.count, self.ids = stack, first, start, count, ids
        self.n = np.bincount(ids, weights=count, minlength=len(first) - 1).astype(np.intp)
        self._n_pass: NDArray[np.intp] | None = None

    @property
    def n_pass(self) -> NDArray[np.intp]:
        """How many of each ellipse's pixel centres inside pass."""
        if self._n_pass is None:
            K = len(self.first) - 1
            if self.stack.has_prefix or self.count.sum() > GATHER_SHARE * self.stack.mask.size:
                prefix = self.stack.prefix
                passing = prefix[self.start + self.count] - prefix[self.start]
                n_pass = np.bincount(self.ids, weights=passing, minlength=K)
            else:  # a few pixels of a large stack: count them where they are
                index, owner = self.pixels()
                n_pass = np.bincount(owner, weights=self.stack.mask[index], minlength=K)
            self._n_pass = n_pass.astype(np.intp)
        return self._n_pass

    def pixels(self, part: slice = slice(None)) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """The flat stack index of every pixel centre inside, in raster order of
        each ellipse, and the ellipse each belongs to (of the rows ``part``)."""
        start, count = self.start[part], self.count[part]
        runs = np.concatenate([[0], np.cumsum(count)])
        index = np.repeat(start - runs[:-1], count) + np.arange(runs[-1])
        return index, np.repeat(self.ids[part], count)

    def shares(self) -> NDArray[np.float64]:
        """Share of each ellipse's pixel centres that pass (0 where none is inside)."""
        return np.divide(
            self.n_pass, self.n, out=np.zeros(len(self.n)), where=self.n > 0, casting="unsafe"
        )

    def mean_passing(self) -> NDArray[np.float64]:
        """The mean score of each ellipse's passing pixels (NaN where none passes),
        summed in float64 over all the ellipses at once."""
        index, owner = self.pixels()
        passing = self.stack.mask[index]
        index, owner = index[passing], owner[passing]
        K = len(self.first) - 1
        total = np.bincount(owner, weights=self.stack.score[index], minlength=K)
        count = np.bincount(owner, minlength=K)
        return np.divide(total, count, out=np.full(K, np.nan), where=count > 0)


def shrink_all(
    stack: RoiStack, ellipses: Sequence[Ellipse], rois: Sequence[int], fraction: float
) -> list[tuple[Ellipse, float]]:
    """Each ellipse with both semi-axes reduced by the smallest common δ (found
    by bisection to :data:`SHRINK_TOLERANCE` px, at most :data:`SHRINK_STEPS`
    steps; δ ≤ ½ b) such that ``fraction`` of its pixel centres pass, and that
    share; all the ellipses that still need a step take it together.

    An ellipse that already passes is returned as it is; one that does not pass
    even at δ = ½ b is returned at that δ with its (lower) share, for the caller
    to drop.
    """
    rois = np.asarray(rois, dtype=np.intp)
    xc, yc, a, b, gamma = params(ellipses)
    share = stack.cover_arrays(xc, yc, a, b, gamma, rois).shares()
    delta = np.zeros(len(rois))
    todo = np.flatnonzero(share < fraction)
    lo, hi = np.zeros(len(rois)), 0.5 * b
    for step in range(SHRINK_STEPS + 1):
        if not todo.size:
            break
        # First δ = ½ b (the most allowed), then the bisection's midpoints.
        mid = hi[todo] if step == 0 else 0.5 * (lo[todo] + hi[todo])
        got = stack.cover_arrays(
            xc[todo], yc[todo], a[todo] - mid, b[todo] - mid, gamma[todo], rois[todo]
        ).shares()
        passes = got >= fraction
        if step == 0:  # kept there whether or not it passes; bisected only if it does
            delta[todo], share[todo] = mid, got
            todo = todo[passes]
            continue
        won = todo[passes]
        hi[won], delta[won], share[won] = mid[passes], mid[passes], got[passes]
        lo[todo[~passes]] = mid[~passes]
        todo = todo[hi[todo] - lo[todo] >= SHRINK_TOLERANCE]
    return [
        (e if d == 0.0 else e.shrunk(d), v)
        for e, d, v in zip(ellipses, delta.tolist(), share.tolist(), strict=True)
    ]


def params(ellipses: Sequence[Ellipse]) -> tuple[NDArray[np.float64], ...]:
    """``(xc, yc, a, b, gamma_deg)`` of ``ellipses``, as arrays."""
    values = np.array([(e.xc, e.yc, e.a, e.b, e.gamma_deg) for e in ellipses], float)
    return tuple(values.reshape(-1, 5).T)


def pass_fraction(e: Ellipse, mask: NDArray[np.bool_]) -> float:
    """Share of the pixels whose centres lie in ``e`` that pass (``mask``), 0 when
    no centre does: :meth:`Cover.shares` of one ellipse on one array."""
    return float(RoiStack([mask]).cover([e], [0]).shares()[0])


def intensities(stack: RoiStack, ellipses: Sequence[Ellipse], rois: Sequence[int]) -> list[float]:
    """For each ellipse, the mean score of the passing pixels at least 1 px inside
    it; of all its passing pixels where none is that far inside (or it is too
    small to shrink by 1 px); the score at its centre pixel if none passes."""
    out = np.full(len(ellipses), np.nan)
    for grow in (-1.0, 0.0):
        todo = [
            k for k, e in enumerate(ellipses) if np.isnan(out[k]) and min(e.a, e.b) + grow > 0.0
        ]
        if todo:
            cover = stack.cover([ellipses[k] for k in todo], [rois[k] for k in todo], grow)
            out[todo] = cover.mean_passing()
    for k, e in enumerate(ellipses):
        if np.isnan(out[k]):
            H, W = stack.shapes[rois[k]]
            j = min(max(round(e.yc), 0), H - 1)
            i = min(max(round(e.xc), 0), W - 1)
            out[k] = stack.score[stack.offsets[rois[k]] + j * W + i]
    return out.tolist()


def _flat(arrays, dtype) -> NDArray:
    """``arrays`` raveled end to end (one array's own view where it is contiguous)."""
    if len(arrays) == 1:
        return np.asarray(arrays[0], dtype=dtype).ravel()
    parts = [np.asarray(a, dtype=dtype).ravel() for a in arrays]
    return np.concatenate([*parts, np.zeros(0, dtype)])
