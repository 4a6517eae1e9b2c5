"""Draw the README's figures with the project's own plotting code:
``python docs/make_figures.py`` writes ``docs/geometry.png``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from conic_planner import Camera, Ellipse, Planner
from conic_planner.plotting.overlay import plot_geometry


def main() -> None:
    # A camera 15 m to the side, turned to a threat 60 m ahead; the background at
    # λ = 250 m, a narrow field of view, so that the cone and the plane fit one figure.
    camera = Camera(1.0, 300.0, 300.0, 128.0, 128.0, position=[-15.0, 0.0, 0.0])
    camera = camera.looking_at([0.0, 0.0, 60.0])
    threat = [0.0, 0.0, 60.0]
    ellipse = Ellipse(170, 90, 45, 25, 20, 255)
    planner = Planner(camera, 250.0)
    result = planner.plan([ellipse], None, threat, [0, 0, 0], 0.0)
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    plot_geometry(ax, camera, result.cones[0].cone, result.best)
    ax.view_init(elev=25, azim=-125, vertical_axis="y")
    ax.invert_yaxis()  # world −Y is up
    ax.set_title("camera, threat, bright background region and the cone of host positions")
    out = Path(__file__).with_name("geometry.png")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
