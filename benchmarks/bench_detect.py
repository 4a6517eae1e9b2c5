"""Detection speed beside the OpenCV floor: ``python benchmarks/bench_detect.py``.

Every frame is timed in this one run for ``detect_ellipses`` (the moments method)
and, on the same image, for the lean OpenCV floor: ``cv2.threshold`` +
``cv2.findContours`` + ``cv2.moments`` of each contour. Targets, on the
project's 2-core machine:

- uniform noise (0–255, threshold 128): ≤ 10 ms at 256² and ≤ 150 ms at 1920×1080;
- Scene B (256²) ≤ 0.6 ms and 1920×1080 with 4 regions ≤ 5 ms, i.e. within 10×
  and 6× of the floor;
- a cluttered frame with ``max_regions=4`` costs about what its best regions cost;
- every frame of at least three of the shipped photographs (at 256² and at full
  size) within 10× the floor.

The paper's Canny route is timed on the regular frames for comparison. Every
target missed is named on its line and again at the end. A second table says
where each photograph frame's time goes: the share of each part of the moments
method under Python's profiler (labels; the moment fit's screen and the fit; the
distance transform; the inscribed search's setup, grid and pattern-search rounds;
the pixel checks of the returned ellipses). A third sets each photograph frame's
budget (10x its floor) beside the pattern search's rounds (how many, one after
the other, and about what each costs) and the time detection takes without the
inscribed search's setup, grid and rounds.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from _timing import median_s, report, run_benchmark

from conic_planner import Ellipse, detect_ellipses, paper
from conic_planner.fixtures.synthetic import render_ellipses

PHOTOS = Path(__file__).resolve().parents[1] / "tests" / "data" / "photos"
#: Every frame of a photograph (at 256² and full size) within this factor of the floor.
PHOTO_FACTOR = 10.0
#: Photographs all of whose frames must meet PHOTO_FACTOR.
PHOTOS_NEEDED = 3


def u8(img):
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def opencv_floor(img):
    """The least a detector can do: threshold, outer contours, their moments."""
    gray = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    _, mask = cv2.threshold(gray, 127, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return [cv2.moments(c) for c in contours]


def frames():
    rng = np.random.default_rng(0)
    four_hd = [
        Ellipse(400, 300, 150, 90, 20, 240),
        Ellipse(1400, 250, 200, 120, -30, 250),
        Ellipse(500, 800, 120, 100, 60, 220),
        Ellipse(1500, 800, 180, 80, 5, 230),
    ]
    four_small = [
        Ellipse(60, 60, 30, 18, 20, 240),
        Ellipse(190, 60, 40, 22, -30, 250),
        Ellipse(60, 190, 25, 20, 60, 220),
        Ellipse(190, 190, 35, 15, 5, 230),
    ]
    clutter = [
        Ellipse(
            rng.uniform(20, 1900),
            rng.uniform(20, 1060),
            a,
            rng.uniform(3, a),
            rng.uniform(-90, 90),
            230,
        )
        for a in rng.uniform(4, 30, 400)
    ]
    out = [
        # name, image, target [ms], floor factor, kwargs, repeats
        ("256x256, Scene B (2 regions)", paper.scene_image("B"), 0.6, 10.0, {}, 300),
        (
            "256x256, 4 regions",
            u8(render_ellipses((256, 256), four_small, 30.0)),
            None,
            None,
            {},
            300,
        ),
        (
            "1920x1080, 4 regions",
            u8(render_ellipses((1080, 1920), four_hd, 30.0)),
            5.0,
            6.0,
            {},
            40,
        ),
        (
            "256x256, uniform noise",
            rng.integers(0, 256, (256, 256)).astype(np.uint8),
            10.0,
            None,
            {},
            40,
        ),
        (
            "1920x1080, uniform noise",
            rng.integers(0, 256, (1080, 1920)).astype(np.uint8),
            150.0,
            None,
            {},
            5,
        ),
        (
            "1920x1080, 400 regions",
            u8(render_ellipses((1080, 1920), clutter, 20.0)),
            None,
            None,
            {},
            5,
        ),
        ("  the same, max_regions=4", None, None, None, {"max_regions": 4}, 5),
    ]
    for path in sorted(PHOTOS.glob("*.*g")):
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        small = cv2.resize(img, (256, 256), interpolation=cv2.INTER_AREA)
        for frame, repeat in ((small, 20), (img, 5)):
            name = f"photo {path.stem} {frame.shape[1]}x{frame.shape[0]}"
            out.append((name, frame, None, PHOTO_FACTOR, {"color_order": "bgr"}, repeat))
    return out


#: The parts of a frame's detection the profile names: (label, module, function).
#: The inscribed search's setup (starts, windows, edge points) is the rest of
#: ``inscribed_ellipses``.
STAGES = (
    ("labels", "regions.py", "label_regions"),
    ("screen", "regions.py", "may_be_ellipses"),
    ("moment fit", "moments.py", "moment_fits"),
    ("distances", "inscribed.py", "region_distances"),
    ("grid", "rounds.py", "grid_best"),
    ("rounds", "rounds.py", "pattern_search"),
    ("pixel checks", "search.py", "_finish"),
    ("pixel checks", "pixels.py", "intensities"),
)


def stage_shares(img, kwargs, repeat: int) -> tuple[dict[str, float], float]:
    """Each part's share of ``detect_ellipses(img)`` [%] under cProfile (its hooks
    add a little to every call, so a part made of many small calls weighs a little
    more than its wall time), and the pattern search's rounds per call: one
    stacked pass each, run one after the other."""
    import cProfile
    import pstats

    profile = cProfile.Profile()
    profile.enable()
    for _ in range(repeat):
        detect_ellipses(img, **kwargs)
    profile.disable()
    cum: dict[str, float] = {}
    rounds = 0
    for (path, _, func), (_, calls, _, t, _) in pstats.Stats(profile).stats.items():
        cum[f"{Path(path).name}:{func}"] = cum.get(f"{Path(path).name}:{func}", 0.0) + t
        if Path(path).name == "rounds.py" and func == "round":
            rounds += calls
    total = cum.get("__init__.py:detect_ellipses", 0.0)
    shares: dict[str, float] = {}
    for label, module, func in STAGES:
        shares[label] = shares.get(label, 0.0) + cum.get(f"{module}:{func}", 0.0)
    search = cum.get("search.py:inscribed_ellipses", 0.0)
    shares["search setup"] = search - cum.get("rounds.py:grid_best", 0.0)
    shares["search setup"] -= cum.get("rounds.py:pattern_search", 0.0)
    shares["search setup"] -= cum.get("search.py:_finish", 0.0)
    shares["rest"] = total - sum(shares.values())
    return {k: 100.0 * v / total for k, v in shares.items()}, rounds / repeat


def profile_table(photos: list[tuple[str, np.ndarray, float, float]]) -> None:
    """Where each photograph frame's time goes, and its ratio to the floor; then
    each frame's budget (PHOTO_FACTOR times the floor) beside what its pattern
    search's rounds take and what detection takes without the inscribed search's
    setup, grid and rounds (the median time split by the profile's shares)."""
    print("\nWhere the time goes on the photographs (% of detect_ellipses, cProfile):")
    names = list(dict.fromkeys([label for label, _, _ in STAGES] + ["search setup", "rest"]))
    print(f"{'frame':<32}{'x floor':>8}" + "".join(f"{n:>13}" for n in names))
    budget = []
    for name, img, ms, floor in photos:
        shares, rounds = stage_shares(img, {"color_order": "bgr"}, 3)
        print(f"{name:<32}{ms / floor:7.1f}x" + "".join(f"{shares[n]:12.1f}%" for n in names))
        budget.append((name, ms, floor, shares, rounds))
    print(
        f"\nThe budget ({PHOTO_FACTOR:g}x the floor) beside the search's rounds (run one after"
        " the other) and detection without the search's setup, grid and rounds; the median"
        " time split by the profile's shares, which weigh parts of many small calls a little"
        " more than their wall time:"
    )
    print(
        f"{'frame':<32}{'budget':>10}{'detect':>10}{'rounds':>8}{'per round':>11}"
        f"{'in rounds':>11}{'no search':>11}"
    )
    for name, ms, floor, shares, rounds in budget:
        in_rounds = ms * shares["rounds"] / 100.0
        search = shares["rounds"] + shares["grid"] + shares["search setup"]
        no_search = ms * (100.0 - search) / 100.0
        per_round = 1e3 * in_rounds / rounds if rounds else 0.0
        print(
            f"{name:<32}{PHOTO_FACTOR * floor:8.2f}ms{ms:8.2f}ms{rounds:8.0f}{per_round:9.0f}µs"
            f"{in_rounds:9.2f}ms{no_search:9.2f}ms"
        )


def main() -> int:
    print(f"{'frame':<32}{'moments':>11}{'floor':>10}{'x floor':>9}{'canny':>11}  target")
    missed = []
    last = None
    photos: dict[str, bool] = {}
    profiled: list[tuple[str, np.ndarray, float, float]] = []
    for name, img, target, factor, kwargs, repeat in frames():
        img = last if img is None else img
        last = img
        detect_ms = 1e3 * median_s(lambda img=img, kw=kwargs: detect_ellipses(img, **kw), repeat)
        floor = 1e3 * median_s(lambda img=img: opencv_floor(img), repeat)
        canny = ""
        if "noise" not in name and "photo" not in name:
            t = 1e3 * median_s(
                lambda img=img, kw=kwargs: detect_ellipses(img, method="canny", **kw), repeat
            )
            canny = f"{t:8.3f}ms"
        mark = ""
        if name.startswith("photo"):
            ok = detect_ms <= factor * floor
            stem = name.split()[1]
            photos[stem] = photos.get(stem, True) and ok
            mark = f"≤ {factor:g}x floor: " + ("met" if ok else "MISSED")
        elif target is not None:
            ok = detect_ms <= target
            mark = f"≤ {target:g} ms: " + ("met" if ok else f"MISSED: {name}")
            if factor is not None:
                mark += f"; ≤ {factor:g}x floor: " + (
                    "met" if detect_ms <= factor * floor else "MISSED"
                )
                ok &= detect_ms <= factor * floor
            if not ok:
                missed.append(name)
        print(
            f"{name:<32}{detect_ms:9.3f}ms{floor:8.3f}ms"
            f"{detect_ms / floor:8.1f}x{canny:>11}  {mark}"
        )
        if name.startswith("photo"):
            profiled.append((name, img, detect_ms, floor))
    good = sorted(stem for stem, ok in photos.items() if ok)
    print(
        f"photographs with every frame ≤ {PHOTO_FACTOR:g}x the floor: {len(good)} of "
        f"{len(photos)} ({', '.join(good) or 'none'}) (target ≥ {PHOTOS_NEEDED})"
    )
    if len(good) < PHOTOS_NEEDED:
        missed.append(f"photographs ≤ {PHOTO_FACTOR:g}x the floor ({len(good)} < {PHOTOS_NEEDED})")
    profile_table(profiled)
    return report(missed)


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_detect.py", "Detection speed"))
