"""Figures and the video of a run, drawn from its log (never recomputed).

Needs matplotlib (``pip install "conic-planner[plots]"``) for the figures.
"""

from __future__ import annotations

import numpy as np

__all__ = ["timeline_figure", "trajectory_figure", "write_video"]


def _columns(log, *names):
    return np.array([[r[n] for n in names] for r in log], dtype=float)


def trajectory_figure(result, path) -> None:
    """``trajectory.png``: the host's and the threat's paths in 3-D (world −Y up)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plotting import set_equal_3d

    host = _columns(result.log, "host_x", "host_y", "host_z")
    threat = _columns(result.log, "threat_x", "threat_y", "threat_z")
    good = np.array([r["good"] for r in result.log], bool)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*host.T, color="tab:blue", label="host")
    ax.scatter(*host[good].T, color="tab:green", s=6, label="host, good background")
    ax.plot(*threat.T, color="k", label="threat")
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
    ax.step(t, [r["good"] for r in result.log], where="post", label="good background")
    ax.plot(t, [r["contrast"] for r in result.log], label="Weber contrast")
    planned = [r["t"] for r in result.log if r["planned"]]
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

    from ..plotting import overlay_ellipses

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
