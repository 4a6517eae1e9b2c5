"""Figures and the video of a run, drawn from its log (never recomputed).

Needs matplotlib (``pip install "conic-planner[plots]"``) for the figures.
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
    """``trajectory.png``: the hosts' and the threat's paths in 3-D (world −Y up)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from conic_planner.plotting.overlay import CONE_COLORS, set_equal_3d

    threat = _columns(result.log, "threat_x", "threat_y", "threat_z")
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for k, (label, host, good) in enumerate(_hosts(result)):
        color = CONE_COLORS[k % len(CONE_COLORS)]
        ax.plot(*host.T, color=color, label=label)
        ax.scatter(*host[good].T, color=color, s=6, marker="o", alpha=0.5)
    ax.plot(*threat.T, color="k", label="threat (dots: steps with good background)")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_zlabel("Z [m]")
    ax.legend(loc="upper left", fontsize=8)
    set_equal_3d(ax)
    ax.invert_yaxis()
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
