"""Shared fixtures. Independent reference models live in ``reference.py``, seeded
scenarios in :mod:`conic_planner.fixtures.scenarios`."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261212)
