"""Pixel-centre counts of many ellipses at once (conic_planner.detection.pixels),
against an independently written count: each pixel centre rotated into the
ellipse's axes, ``(u/a)² + (v/b)² ≤ 1``."""

import math

import numpy as np
import pytest

from conic_planner import Ellipse
from conic_planner.detection.pixels import (
    SHRINK_STEPS,
    SHRINK_TOLERANCE,
    RoiStack,
    intensities,
    shrink_all,
)


def inside_mask(e: Ellipse, shape, grow=0.0):
    """Every pixel centre of an (H, W) array: inside ``e`` (semi-axes + grow)?"""
    H, W = shape
    y, x = np.mgrid[0:H, 0:W].astype(float)
    g = math.radians(e.gamma_deg)
    # The a axis points along (cos γ, −sin γ) (the Ellipse docstring).
    u = (x - e.xc) * math.cos(g) - (y - e.yc) * math.sin(g)
    v = (x - e.xc) * math.sin(g) + (y - e.yc) * math.cos(g)
    a, b = e.a + grow, e.b + grow
    if a <= 0 or b <= 0:
        return np.zeros(shape, bool)
    return (u / a) ** 2 + (v / b) ** 2 <= 1.0


def share(e, mask):
    inside = inside_mask(e, mask.shape)
    n = int(inside.sum())
    return int((inside & mask).sum()) / n if n else 0.0


def random_case(rng, k):
    """k ROIs of random shapes and masks (blobs of passing pixels), one random
    ellipse in each (some reaching past the ROI's edge), scores in 0–255."""
    masks, scores, ellipses = [], [], []
    for _ in range(k):
        H, W = rng.integers(3, 40, size=2)
        y, x = np.mgrid[0:H, 0:W]
        cx, cy = rng.uniform(0, W), rng.uniform(0, H)
        blob = (x - cx) ** 2 / rng.uniform(4, 200) + (y - cy) ** 2 / rng.uniform(4, 200) <= 1.0
        masks.append(blob ^ (rng.random((H, W)) < 0.1))
        scores.append(rng.uniform(0, 255, (H, W)).astype(np.float32))
        a = rng.uniform(0.6, 15)
        ellipses.append(
            Ellipse(
                rng.uniform(-3, W + 3),
                rng.uniform(-3, H + 3),
                a,
                rng.uniform(0.5, a),
                rng.uniform(-90, 90),
                0.0,
            )
        )
    return masks, scores, ellipses


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("grow", [0.0, -1.0, 0.7])
def test_cover_counts_every_ellipses_pixel_centres_in_its_own_roi(seed, grow):
    """n and n_pass per ellipse equal the independent count, whatever ROI each
    ellipse is in and whether its box reaches past the ROI's edge."""
    rng = np.random.default_rng(seed)
    masks, scores, ellipses = random_case(rng, 12)
    rois = list(rng.permutation(12))  # ellipse k is tested in ROI rois[k]
    stack = RoiStack(masks, scores)
    H, W = masks[0].shape
    small = Ellipse(W / 2, H / 2, 1.5, 1.0, 30.0, 0.0)  # a few pixels of a large stack
    few = stack.cover([small], [0], grow)
    assert few.n_pass[0] == (inside_mask(small, (H, W), grow) & masks[0]).sum()
    assert not stack.has_prefix  # counted where they are
    assert stack.prefix[-1] == sum(m.sum() for m in masks)  # the running count, used below
    cover = stack.cover(ellipses, rois, grow)
    for k, (e, roi) in enumerate(zip(ellipses, rois, strict=True)):
        inside = inside_mask(e, masks[roi].shape, grow)
        assert cover.n[k] == inside.sum()
        assert cover.n_pass[k] == (inside & masks[roi]).sum()


def test_cover_of_a_batch_is_the_cover_of_each_ellipse_alone():
    """Counting ellipses together changes none of their counts or shares."""
    rng = np.random.default_rng(7)
    masks, scores, ellipses = random_case(rng, 20)
    stack = RoiStack(masks, scores)
    rois = list(range(20))
    together = stack.cover(ellipses, rois).shares()
    alone = [stack.cover([e], [k]).shares()[0] for k, e in enumerate(ellipses)]
    assert together.tolist() == alone


def test_no_ellipse_and_no_roi_give_empty_counts():
    assert RoiStack([]).cover([], []).shares().shape == (0,)
    stack = RoiStack([np.ones((4, 4), bool)])
    off = Ellipse(50.0, 50.0, 2.0, 1.0, 0.0, 0.0)  # wholly outside the ROI
    cover = stack.cover([off], [0])
    assert cover.n.tolist() == [0] and cover.shares().tolist() == [0.0]


def reference_shrink(e, mask, fraction):
    """The bisection written out for one ellipse on the independent count."""
    if share(e, mask) >= fraction:
        return e, share(e, mask)
    lo, hi = 0.0, 0.5 * e.b
    best = (e.shrunk(hi), share(e.shrunk(hi), mask))
    if best[1] < fraction:
        return best
    for _ in range(SHRINK_STEPS):
        mid = 0.5 * (lo + hi)
        s = share(e.shrunk(mid), mask)
        if s >= fraction:
            hi, best = mid, (e.shrunk(mid), s)
        else:
            lo = mid
        if hi - lo < SHRINK_TOLERANCE:
            break
    return best


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fraction", [0.95, 0.99])
def test_shrink_all_is_the_bisection_of_each_ellipse(seed, fraction):
    """All the ellipses of a frame shrunk together end where each one's own
    bisection ends: those that pass unchanged, the others at the least δ found to
    within SHRINK_TOLERANCE, and those that fail even at δ = ½b returned there."""
    rng = np.random.default_rng(seed)
    masks, scores, ellipses = random_case(rng, 15)
    masks.append(np.ones((20, 20), bool))  # one that passes as it is
    scores.append(np.zeros((20, 20), np.float32))
    ellipses.append(Ellipse(9.5, 10.0, rng.uniform(3, 8), 2.5, rng.uniform(-90, 90), 0.0))
    y, x = np.mgrid[0:20, 0:20]
    masks.append((x - 10.0) ** 2 + (y - 10.0) ** 2 <= 36.0)  # one a shrink makes pass
    scores.append(np.zeros((20, 20), np.float32))
    r = rng.uniform(6.5, 7.5)
    ellipses.append(Ellipse(10.0 + rng.uniform(-0.3, 0.3), 10.0, r, r - 0.2, 0.0, 0.0))
    got = shrink_all(RoiStack(masks, scores), ellipses, list(range(17)), fraction)
    kinds = set()
    for e, mask, (g, passed) in zip(ellipses, masks, got, strict=True):
        want, want_share = reference_shrink(e, mask, fraction)
        assert (g.a, g.b, g.xc, g.yc, g.gamma_deg) == (want.a, want.b, e.xc, e.yc, e.gamma_deg)
        assert passed == want_share
        assert e.b - g.b <= 0.5 * e.b + 1e-12
        kinds.add("same" if g == e else "shrunk" if passed >= fraction else "failed")
    assert kinds == {"same", "shrunk", "failed"}  # the cases cover all three


def test_intensities_are_the_mean_score_of_the_passing_pixels_well_inside():
    """The mean score of the passing pixel centres at least 1 px inside, else of
    all passing ones inside, else the score at the centre pixel."""
    rng = np.random.default_rng(3)
    masks, scores, ellipses = random_case(rng, 25)
    got = intensities(RoiStack(masks, scores), ellipses, list(range(25)))
    for e, mask, score, level in zip(ellipses, masks, scores, got, strict=True):
        want = None
        for grow in (-1.0, 0.0):
            sel = inside_mask(e, mask.shape, grow) & mask
            if want is None and min(e.a, e.b) + grow > 0 and sel.any():
                want = float(np.mean(score[sel]))
        if want is None:
            H, W = mask.shape
            want = float(score[min(max(round(e.yc), 0), H - 1), min(max(round(e.xc), 0), W - 1)])
        assert level == pytest.approx(want, rel=1e-6)  # float32 sums in another order


def test_cover_counts_match_pixels_inside_on_large_and_needle_ellipses():
    """The run ends (closed form, then the exact test about them) give exactly
    pixels_inside's centres, also for ellipses of 200 px, needles 0.3 px wide at
    any angle, and rows that only graze an ellipse."""
    rng = np.random.default_rng(11)
    H, W = 300, 280
    mask = rng.random((H, W)) < 0.7
    stack = RoiStack([mask])
    es = []
    for _ in range(150):
        a = rng.uniform(0.5, 200.0)
        b = rng.choice([rng.uniform(0.3, 1.0), rng.uniform(0.3, a)])
        es.append(Ellipse(*rng.uniform(-20, 300, 2), a, min(a, b), rng.uniform(-90, 90), 0.0))
    es.append(Ellipse(100.0, 100.0, 10.0, 1.0, 0.0, 0.0))  # rows y = 99, 101 touch it at x = 100
    cover = stack.cover(es, [0] * len(es))
    for k, e in enumerate(es):
        box, inside = e.pixels_inside((H, W))
        assert cover.n[k] == np.count_nonzero(inside)
        assert cover.n_pass[k] == np.count_nonzero(inside & mask[box])
