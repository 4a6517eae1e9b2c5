"""Detection speed: ``python benchmarks/bench_detect.py``.

Targets (issue #3), on the project's 2-core machine: median detection ≤ 1 ms on a
256 × 256 frame and ≤ 15 ms on a 1920 × 1080 frame with 4 regions. All timings are
taken in this one run, on the same images, side by side; the paper's Canny route
is timed on the same frames for comparison.
"""

from __future__ import annotations

import numpy as np
from _timing import median_s

from conic_planner import Ellipse, detect_ellipses, paper
from conic_planner.synthetic import render_ellipses


def frames():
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

    def u8(img):
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    return [
        ("256x256, Scene B (2 regions)", paper.scene_image("B"), 1.0, 400),
        ("256x256, 4 regions", u8(render_ellipses((256, 256), four_small, 30.0)), 1.0, 400),
        ("1920x1080, 4 regions", u8(render_ellipses((1080, 1920), four_hd, 30.0)), 15.0, 60),
    ]


def main() -> int:
    print(f"{'frame':<30}{'moments':>11}{'target':>9}{'target/ours':>13}{'canny':>10}")
    ok = True
    for name, img, target, repeat in frames():
        ours = 1e3 * median_s(lambda img=img: detect_ellipses(img), repeat)
        canny = 1e3 * median_s(lambda img=img: detect_ellipses(img, method="canny"), repeat)
        ok &= ours <= target
        print(f"{name:<30}{ours:9.3f}ms{target:7.1f}ms{target / ours:12.2f}x{canny:8.3f}ms")
    print("all targets met" if ok else "a target was missed")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
