"""Sweeps: many closed-loop runs (scenarios × weights × seeds) on any executor.

``sweep(configs, executor=None)`` runs each :class:`SimConfig` and returns one row
of metrics per config, in order. ``executor`` is any
``concurrent.futures.Executor``: None runs in-process, a ``ProcessPoolExecutor``
uses the cores, and a dask.distributed ``Client.get_executor()`` runs the same
sweep on a cluster (``pip install "conic-planner[distributed]"``). Every run is
seeded by its config, so the results are the same wherever it runs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, replace

from conic_planner.exceptions import InputError
from conic_planner.sim.config import SimConfig
from conic_planner.sim.loop import simulate

__all__ = ["expand", "run_one", "sweep"]


def run_one(config: SimConfig) -> dict:
    """One run's row: its config's scalar fields and its metrics (module-level, so
    that it pickles to worker processes)."""
    result = simulate(config)
    row = {
        key: value
        for key, value in asdict(config).items()
        if key not in ("background",) and not isinstance(value, dict)
    }
    metrics = asdict(result.metrics)
    for t, value in metrics.pop("good_after").items():
        metrics[f"good_after_{t}s"] = value
    row.update(metrics)
    return row


def expand(base: SimConfig, **grid: Iterable) -> list[SimConfig]:
    """The configs of a grid: every combination of the given field values over
    ``base`` (e.g. ``expand(base, scenario=[...], seed=range(5))``)."""
    configs = [base]
    for name, values in grid.items():
        if name not in SimConfig.__dataclass_fields__:
            raise InputError(f"sweep: SimConfig has no field {name!r}")
        configs = [replace(c, **{name: v}) for c in configs for v in values]
    return configs


def sweep(configs: Iterable[SimConfig], executor=None, progress=False) -> list[dict]:
    """Run every config (see the module docstring); rows in the configs' order.

    ``progress`` is True for a tqdm bar, or a function called once after each run.
    """
    configs = list(configs)
    for i, c in enumerate(configs):
        if not isinstance(c, SimConfig):
            raise InputError(f"configs[{i}] must be a SimConfig, got {type(c).__name__}")
        c.validated()
    bar = None
    if progress is True:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(configs), desc="sweep")
        except ImportError:
            bar = None
    rows = []
    results = map(run_one, configs) if executor is None else executor.map(run_one, configs)
    for row in results:
        rows.append(row)
        if bar is not None:
            bar.update(1)
        elif callable(progress):
            progress(len(rows))
    if bar is not None:
        bar.close()
    return rows
