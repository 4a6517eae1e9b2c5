"""The run's figures (``conic_planner.plotting.loop``): written, and drawn from the log."""

from __future__ import annotations

import cv2
import numpy as np

from conic_planner.plotting.loop import timeline_figure, trajectory_figure
from conic_planner.sim import SimConfig, simulate


def test_the_figures_are_written_for_one_host_and_a_team(tmp_path):
    for hosts, policy in ((1, "cone"), (2, "team")):
        run = simulate(SimConfig(steps=12, hosts=hosts, policy=policy), render_thread=False)
        for figure in (trajectory_figure, timeline_figure):
            path = tmp_path / f"{figure.__name__}{hosts}.png"
            figure(run, path)
            image = cv2.imread(str(path))
            assert image is not None and image.shape[0] > 200 and image.shape[1] > 400
            assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20  # drawn, not blank


def test_the_trajectory_draws_the_wall_behind_the_threat(tmp_path):
    # The left panel shows the wall's texture: a run on a white wall and one on a
    # black wall give left panels whose mean levels differ by most of the range.
    from conic_planner.sim import Background

    means = []
    for level in (255.0, 0.0):
        wall = Background(np.full((64, 64), level, np.float32), 1280.0, (0.0, 0.0), 1000.0)
        run = simulate(
            SimConfig(steps=5, scenario=None, background=wall, policy="hover"),
            render_thread=False,
        )
        path = tmp_path / f"t{int(level)}.png"
        trajectory_figure(run, path)
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).astype(float)
        h, w = image.shape
        means.append(image[h // 4 : 3 * h // 4, w // 12 : w // 3].mean())
    assert means[0] - means[1] > 150
