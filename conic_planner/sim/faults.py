"""Injected faults: a real loop's imperfections (§V), seeded.

:class:`Faults` says how often each fault strikes, per host and step:

- ``drop`` (probability): the frame is lost; no image, no detection, no
  measurement; the filter predicts.
- ``outlier`` (probability): the threat measurement jumps by 10σ of its own
  covariance in a random direction (the filter's chi-square gate should reject it).
- ``delay`` (whole steps K): the pipeline sees the frame, camera pose and
  measurement of K steps ago (the first K steps see nothing).
- ``miss`` (probability): each detected region is dropped.

``Faults.parse("drop=0.2,outlier=0.05,delay=2,miss=0.1")`` reads the CLI's form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from conic_planner.exceptions import InputError
from conic_planner.validation import as_in_range, as_int

__all__ = ["OUTLIER_SIGMAS", "Faults"]

#: How far an outlier jumps, in standard deviations of the measurement.
OUTLIER_SIGMAS = 10.0


@dataclass(frozen=True)
class Faults:
    """Fault rates (see the module docstring); all zero by default (no faults).

    Args:
        drop: Probability that a frame is lost, in [0, 1].
        outlier: Probability that the measurement is a 10σ outlier, in [0, 1].
        delay: Frames of latency K, a whole number in [0, 100].
        miss: Probability that each detected region is missed, in [0, 1].
    """

    drop: float = 0.0
    outlier: float = 0.0
    delay: int = 0
    miss: float = 0.0

    def __post_init__(self) -> None:
        for name in ("drop", "outlier", "miss"):
            object.__setattr__(self, name, as_in_range(f"faults.{name}", getattr(self, name), 0, 1))
        delay = as_int("faults.delay", self.delay, 0)
        if delay > 100:
            raise InputError(f"faults.delay must be at most 100 steps, got {delay}")
        object.__setattr__(self, "delay", delay)

    @property
    def any(self) -> bool:
        """Whether any fault is switched on."""
        return bool(self.drop or self.outlier or self.delay or self.miss)

    @classmethod
    def parse(cls, text: str | None) -> Faults:
        """``"drop=P,outlier=P,delay=K,miss=P"`` (any subset, any order) as Faults."""
        if text is None or text == "":
            return cls()
        if not isinstance(text, str):
            raise InputError(f"faults must be text like 'drop=0.2,delay=2', got {text!r}")
        values: dict = {}
        for item in text.split(","):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in ("drop", "outlier", "delay", "miss"):
                raise InputError(
                    f"faults: expected drop=P, outlier=P, delay=K or miss=P, got {item!r}"
                )
            try:
                values[key] = int(value) if key == "delay" else float(value)
            except ValueError as exn:
                raise InputError(f"faults: {key} must be a number, got {value!r}") from exn
        return cls(**values)

    @classmethod
    def coerce(cls, value) -> Faults:
        """None, a Faults, a dict of rates or the CLI's text, as Faults."""
        if value is None:
            return cls()
        if isinstance(value, Faults):
            return value
        if isinstance(value, str):
            return cls.parse(value)
        if isinstance(value, dict):
            return cls(**value)
        raise InputError(f"faults must be a Faults, a dict or text, got {type(value).__name__}")

    def outlier_jump(self, rng: np.random.Generator, R: np.ndarray) -> np.ndarray:
        """A jump of :data:`OUTLIER_SIGMAS` σ of covariance ``R`` in a random direction."""
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        return OUTLIER_SIGMAS * np.linalg.cholesky(R) @ u
