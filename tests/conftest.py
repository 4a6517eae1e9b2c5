"""Shared fixtures: the seeded generator and the closed-loop runs several test files
read (each simulated once per test process, see ``inputs.py``). Independent
reference models live in ``reference.py``, seeded scenarios in
:mod:`conic_planner.fixtures.scenarios`."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import one_host_runs, two_host_runs


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)


@pytest.fixture
def runs():
    """Scene B under hover, follow and cone, 80 steps."""
    return one_host_runs()


@pytest.fixture
def team_runs():
    """Two hosts under cone ×2 and team, constant and evasive threats, 80 steps."""
    return two_host_runs()
