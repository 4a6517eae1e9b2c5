"""Draw the docs' figures with the project's own code: ``python docs/make_figures.py``
writes ``docs/geometry.png`` and ``docs/frames.png``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from conic_planner import Camera, Ellipse, Planner
from conic_planner.mavlink import W_NED, ned_to_world
from conic_planner.plotting.overlay import plot_geometry


def frames_figure(out: Path) -> None:
    """The vehicle's local NED axes at connect and the planner's world axes they
    map to (``conic_planner.mavlink.ned_to_world``), drawn in one 3-D view with
    north into the page, up drawn up."""
    ned0, start = np.array([10.0, 20.0, -5.0]), np.zeros(3)
    fig = plt.figure(figsize=(7, 5.5))
    ax = fig.add_subplot(projection="3d")
    for k, (name, colour) in enumerate(zip(("north", "east", "down"), "rgb", strict=True)):
        ned = ned0 + 8.0 * np.eye(3)[k]
        w0, w1 = ned_to_world(ned0, ned0, start), ned_to_world(ned, ned0, start)
        ax.quiver(*w0, *(w1 - w0), color=colour, linewidth=2)
        world = "XYZ"[int(np.argmax(np.abs(W_NED @ np.eye(3)[k])))]
        ax.text(*(w1 + 0.6 * (w1 - w0) / 8.0), f"NED {name} → world +{world}", color=colour)
    ax.scatter([0], [0], [0], color="k")
    ax.text(0.5, -1.0, 0.0, "X₀ (the vehicle at connect)")
    ax.set_xlabel("world X [m]")
    ax.set_ylabel("world Y [m]")
    ax.set_zlabel("world Z [m] (toward the wall)")
    ax.view_init(elev=20, azim=-60, vertical_axis="y")
    ax.set_xlim(-10, 10)
    ax.set_ylim(10, -10)  # world −Y is up
    ax.set_zlim(-10, 10)
    ax.set_title("local NED at connect → the planner's world frame: world = X₀ + W (ned − ned₀)")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    print(f"wrote {out}")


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
    frames_figure(Path(__file__).with_name("frames.png"))


if __name__ == "__main__":
    main()
