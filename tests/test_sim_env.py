"""The gymnasium environment: gymnasium's own checker, and a cone policy driven
through it flies as :func:`simulate` does."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conic_planner import InputError
from conic_planner.sim import SimConfig, simulate


def test_gymnasium_checker_accepts_the_environment():
    pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from conic_planner.sim import TrackingEnv

    env = TrackingEnv(SimConfig(steps=30))
    check_env(env, skip_render_check=False)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8


def test_cone_policy_through_the_environment_is_simulate():
    pytest.importorskip("gymnasium")
    from conic_planner.sim import TrackingEnv
    from conic_planner.sim.policies import ConePolicy

    cfg = SimConfig(scenario="scene-c", steps=60)
    env = TrackingEnv(cfg)
    env.reset(seed=5)
    policy = ConePolicy(cfg.max_speed, cfg.max_accel, cfg.dt)
    rewards = []
    truncated = False
    while not truncated:
        _, reward, terminated, truncated, _ = env.step(policy.act(env.observation))
        assert not terminated
        rewards.append(reward)
    ref = simulate(replace(cfg, seed=5))
    assert env.result().metrics.good_fraction == ref.metrics.good_fraction
    good = [row["good"] for row in ref.log]
    assert np.all(np.array(rewards) <= np.array(good) + 1e-12)
    assert sum(rewards) >= sum(good) - 0.01 * len(good)


def test_environment_refuses_several_hosts_and_steps_before_reset():
    pytest.importorskip("gymnasium")
    from conic_planner.sim import TrackingEnv

    with pytest.raises(InputError):
        TrackingEnv(SimConfig(hosts=2))
    with pytest.raises(InputError):
        TrackingEnv().step([0.0, 0.0, 0.0])
