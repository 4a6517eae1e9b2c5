"""Figures and the video of a run, drawn from its log (never recomputed).

Draws with matplotlib (a dependency of the package, imported here only).
"""

from __future__ import annotations

import numpy as np

__all__ = ["timeline_figure", "trajectory_figure", "write_video"]


def _columns(log, *names):
    return np.array([[r[n] for n in names] for r in log], dtype=float)


def _hosts(result):
    """Per host: ``(label, positions (n, 3), good (n,))`` from the log."""
    n = result.config.hosts
    if n == 1:
        host = _columns(result.log, "host_x", "host_y", "host_z")
        return [("host", host, np.array([r["good"] for r in result.log], bool))]
    return [
        (
            f"host {i}",
            _columns(result.log, f"host{i}_x", f"host{i}_y", f"host{i}_z"),
            np.array([r[f"good{i}"] for r in result.log], bool),
        )
        for i in range(n)
    ]


def trajectory_figure(result, path) -> None:
    """``trajectory.png``, two panels titled with the scenario and the policy.

    Left, the wall behind the scene (its texture, world X and Y [m], world −Y up) with
    the point behind the threat as each host sees it, ``wall.hit(host, threat)``:
    filled where that step had good background, hollow where not. Right, the paths
    in 3-D: each host in its own colour, the threat in black with its good steps
    (any host's) marked by dots on its own path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from conic_planner.plotting.overlay import CONE_COLORS, set_equal_3d

    cfg = result.config
    wall = cfg.wall()
    threat = _columns(result.log, "threat_x", "threat_y", "threat_z")
    hosts = _hosts(result)
    fig = plt.figure(figsize=(13, 6))
    ax_wall = fig.add_subplot(1, 2, 1)
    H, W = wall.texture.shape
    M = wall.texture_to_world()
    x0, y0 = M[0, 2], M[1, 2]
    x1, y1 = x0 + (W - 1) * M[0, 0], y0 + (H - 1) * M[1, 1]
    ax_wall.imshow(wall.texture, cmap="gray", vmin=0, vmax=255, extent=(x0, x1, y1, y0))
    for k, (label, host, good) in enumerate(hosts):
        color = CONE_COLORS[k % len(CONE_COLORS)]
        behind = wall.hit(host, threat)
        ax_wall.plot(*behind[:, :2].T, color=color, lw=0.8, label=f"behind the threat, {label}")
        ax_wall.scatter(*behind[good, :2].T, color=color, s=10, label="good background")
        ax_wall.scatter(
            *behind[~good, :2].T, facecolors="none", edgecolors=color, s=10, label="not good"
        )
    ax_wall.set_xlabel("X [m]")
    ax_wall.set_ylabel("Y [m] (down)")
    ax_wall.set_title(f"the wall at Z = {wall.distance:g} m")
    ax_wall.legend(loc="lower right", fontsize=7)
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    any_good = np.zeros(len(threat), bool)
    for k, (label, host, good) in enumerate(hosts):
        ax.plot(*host.T, color=CONE_COLORS[k % len(CONE_COLORS)], label=label)
        any_good |= good
    ax.plot(*threat.T, color="k", label="threat")
    ax.scatter(*threat[any_good].T, color="k", s=6, label="threat, steps with good background")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")
    ax.legend(loc="upper left", fontsize=8)
    set_equal_3d(ax)
    ax.invert_yaxis()
    ax.set_title("paths")
    where = cfg.scenario if cfg.scenario is not None else "an image wall"
    fig.suptitle(f"{where}, policy {cfg.policy}, {cfg.motion} threat, {cfg.hosts} host(s)")
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def timeline_figure(result, path) -> None:
    """``timeline.png``: good background and contrast over time, re-plans marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = _columns(result.log, "t")[:, 0]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    if result.config.hosts == 1:
        ax.step(t, [r["good"] for r in result.log], where="post", label="good background")
        ax.plot(t, [r["contrast"] for r in result.log], label="Weber contrast")
        planned = [r["t"] for r in result.log if r["planned"]]
    else:
        ax.step(t, [r["covered"] for r in result.log], where="post", label="covered")
        for label, _, good in _hosts(result):
            ax.step(t, good * 0.9, where="post", alpha=0.6, label=f"{label}: good")
        planned = [r["t"] for r in result.log if r["planned0"]]
    ax.plot(planned, np.full(len(planned), -0.1), "|", color="gray", label="re-plan")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("good (0/1), Weber contrast")
    ax.set_ylim(-0.2, 1.1)
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def write_video(result, path, fps: float = 10.0) -> None:
    """``view.mp4``: the camera frames with the detected ellipses (the selected
    cone's in green, the others in red), by ``cv2.VideoWriter``."""
    import cv2

    from conic_planner.plotting.overlay import overlay_ellipses

    if not result.frames:
        raise OSError("the run kept no frames (simulate(..., keep_frames=True))")
    H, W = result.frames[0][0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (W, H))
    if not writer.isOpened():
        raise OSError(f"OpenCV cannot write a video to {path}")
    for frame, ellipses, selected in result.frames:
        out = overlay_ellipses(frame, [e for i, e in enumerate(ellipses) if i != selected])
        if selected is not None and selected < len(ellipses):
            out = overlay_ellipses(out, [ellipses[selected]], color=(0, 200, 0), thickness=2)
        writer.write(out)
    writer.release()
