"""Figures (matplotlib, imported on first use): ellipses over a frame, cones in 3-D,
and a closed-loop run's trajectory and frames."""
