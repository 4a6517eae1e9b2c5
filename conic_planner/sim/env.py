"""A gymnasium environment of the closed loop: one host, the agent its controller.

``TrackingEnv(config)`` runs :class:`~conic_planner.sim.loop.Loop` one step at a
time, with the agent's action in place of the config's policy:

- **action**: the host's acceleration [m/s²], a ``Box`` of the per-axis limit
  ``±config.max_accel`` (float32; the loop clips it there too);
- **observation**: a dict of the camera ``frame`` (uint8, 256 × 256, noise and
  faults included: zeros when the frame was dropped), ``host_position`` and
  ``host_velocity`` [m, m/s] (the host self-localises, §II.A), and the filter's
  ``threat_position`` and ``threat_velocity`` [m, m/s] (zeros until its first
  measurement);
- **reward**: +1 for a step with good background behind the threat (the
  metric ``good`` of the log, from the world), minus ``effort_weight ·
  ‖a‖² / (3 a_max²)`` (default 0.01: at full acceleration on every axis a step
  costs a hundredth of a good one);
- an episode is ``config.steps`` steps (``truncated`` then; it never terminates
  early); ``info`` holds the step's ``good``, ``faults`` and ``reason`` (the log's
  columns; the whole log is :meth:`TrackingEnv.result`), and
  :attr:`TrackingEnv.observation` the package's own
  :class:`~conic_planner.sim.observation.Observation` of the current step, so that
  the package's policies can drive the environment;
- ``render()`` returns the camera frame as an RGB array.

gymnasium is an optional extra: ``pip install "conic-planner[gym]"``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from conic_planner.exceptions import InputError
from conic_planner.sim.config import IMAGE_SIZE, SimConfig
from conic_planner.sim.loop import Loop
from conic_planner.sim.policies import HoverPolicy
from conic_planner.validation import as_in_range

__all__ = ["TrackingEnv"]


class TrackingEnv(gymnasium.Env):
    """The closed loop as a ``gymnasium.Env`` (see the module docstring).

    Args:
        config: The run (one host); default ``SimConfig()``. ``reset(seed=...)``
            replaces its seed.
        effort_weight: The reward's effort price, ≥ 0.
        render_mode: ``"rgb_array"`` (or None).
    """

    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        config: SimConfig | None = None,
        effort_weight: float = 0.01,
        render_mode: str | None = "rgb_array",
    ) -> None:
        config = SimConfig() if config is None else config
        if not isinstance(config, SimConfig):
            raise InputError(f"config must be a SimConfig, got {type(config).__name__}")
        self.config = config.validated()
        if self.config.hosts != 1:
            raise InputError("TrackingEnv flies one host: config.hosts must be 1")
        if render_mode not in (None, "rgb_array"):
            raise InputError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.effort_weight = as_in_range("effort_weight", effort_weight, 0.0, 1e6)
        a = float(self.config.max_accel)
        self.action_space = spaces.Box(-a, a, shape=(3,), dtype=np.float32)
        W, H = IMAGE_SIZE
        vec = spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "frame": spaces.Box(0, 255, shape=(H, W), dtype=np.uint8),
                "host_position": vec,
                "host_velocity": vec,
                "threat_position": vec,
                "threat_velocity": vec,
            }
        )
        self._loop: Loop | None = None
        self._frame = np.zeros((H, W), np.uint8)
        #: The package's Observation of the current step (None after the last).
        self.observation = None

    def _observation(self):
        (obs,) = self._loop.observe()
        self.observation = obs
        if obs.frame is not None:
            self._frame = obs.frame
        frame = obs.frame if obs.frame is not None else np.zeros_like(self._frame)
        return obs, {
            "frame": frame,
            "host_position": obs.host_position.astype(np.float64),
            "host_velocity": obs.host_velocity.astype(np.float64),
            "threat_position": obs.threat_position.astype(np.float64),
            "threat_velocity": obs.threat_velocity.astype(np.float64),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        config = self.config if seed is None else replace(self.config, seed=int(seed))
        self._loop = Loop(config, policy=HoverPolicy())
        _, observation = self._observation()
        return observation, {}

    def step(self, action):
        if self._loop is None:
            raise InputError("call reset() before step()")
        a = np.asarray(action, dtype=float).reshape(3)
        row = self._loop.step({0: a})
        a_max = self.config.max_accel
        applied = np.array([row["accel_x"], row["accel_y"], row["accel_z"]])
        reward = float(row["good"]) - self.effort_weight * float(applied @ applied) / (
            3.0 * a_max * a_max
        )
        truncated = self._loop.done
        info = {"good": bool(row["good"]), "faults": row["faults"], "reason": row["reason"]}
        if truncated:
            self.observation = None
            observation = {
                "frame": self._frame,
                "host_position": np.array([row["host_x"], row["host_y"], row["host_z"]]),
                "host_velocity": np.array([row["host_vx"], row["host_vy"], row["host_vz"]]),
                "threat_position": np.zeros(3),
                "threat_velocity": np.zeros(3),
            }
        else:
            _, observation = self._observation()
        return observation, reward, False, truncated, info

    def render(self):
        """The last camera frame as an RGB array (H, W, 3), uint8."""
        return np.repeat(self._frame[:, :, None], 3, axis=2)

    def result(self):
        """The episode so far as a :class:`~conic_planner.sim.loop.SimResult`."""
        if self._loop is None:
            raise InputError("call reset() first")
        return self._loop.result()
