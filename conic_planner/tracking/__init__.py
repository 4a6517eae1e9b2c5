"""Tracking: the threat's filter (a constant-velocity Kalman filter, §V), the MPC that
tracks a plan's reference, and the barrier that keeps several hosts apart."""
