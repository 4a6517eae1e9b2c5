"""Pixel-centre counts of many ellipses at once, each over its own region's ROI.

The detector checks every ellipse it returns against the pixels it covers: the
share of its pixel centres that pass the threshold (:func:`pass_shares`), the
bisection that shrinks an ellipse until ``fraction`` of them pass
(:func:`shrink_all`), and the mean score of the passing pixels inside it
(:func:`intensities`). Here each is one vectorised pass over all the ellipses of
a frame: the pixel centres of every ellipse's bounding box are laid end to end
(box after box, each in raster order), tested with
:func:`~conic_planner.geometry.ellipse.quadratic_level` and counted per ellipse.
The test is :meth:`Ellipse.pixels_inside <conic_planner.Ellipse.pixels_inside>`'s
own, with the same box and the same rounding, so that the counts are the ones a
loop over the ellipses would give, bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.ellipse import Ellipse, quadratic_level

__all__ = ["SHRINK_STEPS", "SHRINK_TOLERANCE", "Cover", "RoiStack", "intensities", "shrink_all"]

#: Most bisection steps of :func:`shrink_all`, and the width [pixels] of the
#: bracket on the shrink δ at which it stops.
SHRINK_STEPS = 12
SHRINK_TOLERANCE = 0.01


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
        self.widths = np.array([s[1] for s in self.shapes], dtype=np.intp)
        self.offsets = np.cumsum([0] + [m.size for m in masks[:-1]], dtype=np.intp)
        self.mask = _flat(masks, bool)
        self.score = None if scores is None else _flat(scores, np.float32)

    def cover(self, ellipses: Sequence[Ellipse], rois: Sequence[int], grow: float = 0.0) -> Cover:
        """The pixel centres inside each of ``ellipses`` (semi-axes grown by
        ``grow`` pixels; ellipse k in the coordinates of ROI ``rois[k]``)."""
        K = len(ellipses)
        box = np.zeros((K, 4), dtype=np.intp)
        form = np.zeros((K, 5))
        for k, (e, roi) in enumerate(zip(ellipses, rois, strict=True)):
            i0, i1, j0, j1 = e.pixel_box(self.shapes[roi], grow)
            box[k] = i0, i1, j0, j1
            if i1 >= i0 and j1 >= j0:
                form[k] = (*e.quadratic_form(grow), e.xc, e.yc)
        w = box[:, 1] - box[:, 0] + 1
        sizes = w * (box[:, 3] - box[:, 2] + 1)
        starts = np.concatenate([[0], np.cumsum(sizes)])
        ids = np.repeat(np.arange(K), sizes)
        t = np.arange(starts[-1]) - starts[ids]
        wk = w[ids]
        col = box[ids, 0] + t % wk
        row = box[ids, 2] + t // wk
        f = form[ids]
        inside = quadratic_level(f[:, 0], f[:, 1], f[:, 2], col - f[:, 3], row - f[:, 4]) <= 1.0
        roi = np.asarray(rois, dtype=np.intp)[ids]
        index = self.offsets[roi] + row * self.widths[roi] + col
        passed = inside & self.mask[index]
        return Cover(self, ids, starts, index, inside, passed)


class Cover:
    """What :meth:`RoiStack.cover` found: per ellipse k, its pixel centres
    ``starts[k]:starts[k + 1]`` of the stacked boxes, their flat ``index`` into
    the stack, whether each is ``inside`` and whether it also ``passed``."""

    def __init__(self, stack: RoiStack, ids, starts, index, inside, passed) -> None:
        self.stack, self.starts, self.index = stack, starts, index
        self.inside, self.passed = inside, passed
        K = len(starts) - 1
        self.n = np.bincount(ids[inside], minlength=K)
        self.n_pass = np.bincount(ids[passed], minlength=K)

    def shares(self) -> NDArray[np.float64]:
        """Share of each ellipse's pixel centres that pass (0 where none is inside)."""
        return np.divide(
            self.n_pass, self.n, out=np.zeros(len(self.n)), where=self.n > 0, casting="unsafe"
        )

    def mean_passing(self, k: int) -> float | None:
        """The mean score of ellipse k's passing pixels, in raster order (None when
        none passes)."""
        if not self.n_pass[k]:
            return None
        part = slice(self.starts[k], self.starts[k + 1])
        return float(np.mean(self.stack.score[self.index[part][self.passed[part]]]))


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
    out = list(zip(ellipses, stack.cover(ellipses, rois).shares().tolist(), strict=True))
    todo = [k for k, (_, share) in enumerate(out) if share < fraction]
    if not todo:
        return out
    lo = dict.fromkeys(todo, 0.0)
    hi = {k: 0.5 * ellipses[k].b for k in todo}
    trials = [ellipses[k].shrunk(hi[k]) for k in todo]
    shares = stack.cover(trials, [rois[k] for k in todo]).shares().tolist()
    for k, e, share in zip(todo, trials, shares, strict=True):
        out[k] = (e, share)
    todo = [k for k, share in zip(todo, shares, strict=True) if share >= fraction]
    for _ in range(SHRINK_STEPS):
        if not todo:
            break
        mids = {k: 0.5 * (lo[k] + hi[k]) for k in todo}
        trials = [ellipses[k].shrunk(mids[k]) for k in todo]
        shares = stack.cover(trials, [rois[k] for k in todo]).shares().tolist()
        for k, e, share in zip(todo, trials, shares, strict=True):
            if share >= fraction:
                hi[k], out[k] = mids[k], (e, share)
            else:
                lo[k] = mids[k]
        todo = [k for k in todo if hi[k] - lo[k] >= SHRINK_TOLERANCE]
    return out


def intensities(stack: RoiStack, ellipses: Sequence[Ellipse], rois: Sequence[int]) -> list[float]:
    """For each ellipse, the mean score of the passing pixels at least 1 px inside
    it; of all its passing pixels where none is that far inside (or it is too
    small to shrink by 1 px); the score at its centre pixel if none passes."""
    out: list[float | None] = [None] * len(ellipses)
    for grow in (-1.0, 0.0):
        todo = [k for k, e in enumerate(ellipses) if out[k] is None and min(e.a, e.b) + grow > 0.0]
        if todo:
            cover = stack.cover([ellipses[k] for k in todo], [rois[k] for k in todo], grow)
            for i, k in enumerate(todo):
                out[k] = cover.mean_passing(i)
    for k, e in enumerate(ellipses):
        if out[k] is None:
            H, W = stack.shapes[rois[k]]
            j = min(max(round(e.yc), 0), H - 1)
            i = min(max(round(e.xc), 0), W - 1)
            out[k] = float(stack.score[stack.offsets[rois[k]] + j * W + i])
    return out


def _flat(arrays, dtype) -> NDArray:
    """``arrays`` raveled end to end (one array's own view where it is contiguous)."""
    if len(arrays) == 1:
        return np.asarray(arrays[0], dtype=dtype).ravel()
    parts = [np.asarray(a, dtype=dtype).ravel() for a in arrays]
    return np.concatenate([*parts, np.zeros(0, dtype)])
