"""The solver path: each cone's SOCP in Clarabel's standard form, written out.

The model of :mod:`conic_planner.model.cvxpy_models` (checked by cvxpy) is written here
directly as Clarabel's

.. math::

    \\min_x\\; q^T x \\quad \\text{s.t.}\\quad b - A x \\in \\mathcal{K},

in coordinates centred on the apex and scaled by a length L,
``X = X̂t + L·Y`` (L = max(‖Xh − X̂t‖, σ, 10⁻³ D)), so that the data stay of
order one whatever the magnitudes of the scene. The variables are
``x = (Y, t[, r, ρ])``:

==========  =====  =======================================================
rows        cone   meaning
==========  =====  =======================================================
0           ≥ 0    stand-off: ``nᵀY ≤ −σ/L``
1–4         SOC 4  proximity epigraph ``‖Y − Yh‖ ≤ t`` (eq. (9))
5–7         SOC 3  cone membership ``‖H Y‖ ≤ −nᵀY`` (eq. (12))
8–11        SOC 4  ``‖Y − Yt‖ ≤ r`` (rate term only)
12–14       SOC 3  ``ρ (1 − (L/λ) r) ≥ 1`` (rate term only, eq. (11))
==========  =====  =======================================================

That is 8 rows × 4 columns without the rate term and 15 × 6 with it, the
smallest form of the model (cvxpy's own compilation of the same problem has
22 × 10). The objective is ``(w1 L/d_ref) t + (w2 √(ab) L/r_ref) cᵀY +
(w3 ‖vt‖ sin φ / v_ref) ρ`` plus the constant ``w2 + w4 (I_ref − I)/I_ref``,
divided by its largest coefficient. Each :class:`ConeSolver` keeps one Clarabel
solver and updates its data in place from one cone to the next.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.validation import as_bool, is_numeric

__all__ = [
    "CLARABEL_STATUS",
    "ConeRows",
    "ConeSolver",
    "RowSolvers",
    "SolveOutcome",
    "clarabel_settings",
    "outcome_of",
]

#: Clarabel's status names mapped onto conic_planner's statuses.
CLARABEL_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "inaccurate",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "MaxIterations": "max_iterations",
    "MaxTime": "time_limit",
    "NumericalError": "numerical_error",
    "InsufficientProgress": "insufficient_progress",
}


def clarabel_settings(**overrides: object) -> clarabel.DefaultSettings:
    """Clarabel settings used by the planner: quiet, presolve off and explicit zeros
    kept (so that the solver's data may be updated in place), and any ``overrides``.

    Clarabel's tolerances are left at their defaults (10⁻⁸ relative gap and
    feasibility); the certificates of :class:`~conic_planner.ConePlan` rely on them.
    """
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.input_sparse_dropzeros = False  # keep A's pattern fixed for update()
    for key, value in overrides.items():
        if not hasattr(settings, key):
            raise InputError(f"unknown Clarabel setting {key!r}")
        try:
            setattr(settings, key, value)
        except (TypeError, ValueError, OverflowError) as exn:
            raise InputError(f"Clarabel setting {key} cannot be {value!r}: {exn}") from exn
    return settings


@dataclass(frozen=True)
class SolveOutcome:
    """What one SOCP solve returned.

    Attributes:
        status: ``"optimal"``, ``"unbounded"``, or a named failure (see
            :data:`CLARABEL_STATUS`, plus ``"solver_error"``).
        X: Optimal host position [m] when ``status == "optimal"``, else None.
        objective: Primal objective (the normalised J of eq. (8)), or None.
        dual_objective: Dual objective reported by the solver, or None.
        primal_residual: Clarabel's primal residual, or None.
        dual_residual: Clarabel's dual residual, or None.
        iterations: Interior-point iterations.
        clarabel_time: Time spent inside Clarabel [s]: its set-up or ``update()``
            and ``solve()``, measured around the calls. (After ``update()``
            Clarabel's own ``solve_time`` also counts earlier work,
            oxfordcontrol/Clarabel.rs#233, so it is not used.)
        message: Human-readable detail for failures ("" when optimal).
    """

    status: str
    X: NDArray[np.float64] | None = None
    objective: float | None = None
    dual_objective: float | None = None
    primal_residual: float | None = None
    dual_residual: float | None = None
    iterations: int = 0
    clarabel_time: float = 0.0
    message: str = ""

    @property
    def duality_gap(self) -> float | None:
        """``|primal − dual|`` objective gap, or None when not solved."""
        if self.objective is None or self.dual_objective is None:
            return None
        return abs(self.objective - self.dual_objective)

    @classmethod
    def failure(cls, status: str, message: str, **fields) -> SolveOutcome:
        """A solve without a solution, with its status and why."""
        return cls(status, message=message, **fields)


# -- the standard form ----------------------------------------------------------------


def _layout(with_rate: bool):
    """``(m, n, rows, cols, cones)``: the size, the fixed non-zero pattern of A in
    CSC order and Clarabel's cones, for the model with or without the rate term."""
    n, m = (6, 15) if with_rate else (4, 8)
    mask = np.zeros((m, n), bool)
    mask[0, 0:3] = True  # stand-off
    mask[1, 3] = True  # t
    mask[2:5, 0:3] = np.eye(3, dtype=bool)  # Y − Yh
    mask[5, 0:3] = True  # −nᵀY
    mask[6:8, 0:3] = True  # H Y
    cones = [
        clarabel.NonnegativeConeT(1),
        clarabel.SecondOrderConeT(4),
        clarabel.SecondOrderConeT(3),
    ]
    if with_rate:
        mask[8, 4] = True  # r
        mask[9:12, 0:3] = np.eye(3, dtype=bool)  # Y − Yt
        mask[12, 4:6] = True  # ρ + 1 − κ r
        mask[14, 4:6] = True  # ρ − 1 + κ r
        cones += [clarabel.SecondOrderConeT(4), clarabel.SecondOrderConeT(3)]
    cols, rows = np.nonzero(mask.T)  # column-major: CSC order
    return m, n, rows, cols, cones


_LAYOUTS = {flag: _layout(flag) for flag in (False, True)}


class ConeRows:
    """Clarabel's ``b − A x ∈ K`` assembled one cone at a time, dense: for the
    models whose rows depend on their options (:func:`conic_planner.planning.extended.
    solve_extended`, the horizon under options). Each row is given as ``(c, k)``,
    the affine function ``k + cᵀx``."""

    def __init__(self, nvar: int) -> None:
        self.n = nvar
        self.c: list = []  # each row's c (an array or a list of n floats)
        self.b: list[float] = []
        self.cones: list = []
        self.layout: list[tuple[str, int]] = []  # (kind, size) of each cone

    def add(self, kind, rows: list[tuple[np.ndarray, float]]) -> None:
        """Append ``rows`` (each ``(c, k)``: ``k + cᵀx``, c an array or a list of
        :attr:`n` floats), which lie in one cone of ``kind`` (e.g.
        ``clarabel.SecondOrderConeT``) of their count."""
        for c, k in rows:
            self.c.append(c)
            self.b.append(k)
        self.cones.append(kind(len(rows)))
        self.layout.append((kind.__name__, len(rows)))

    def matrix(self) -> NDArray[np.float64]:
        """A (m × n, dense): row i is −cᵢ."""
        return np.negative(np.array(self.c, dtype=float))

    def dense_data(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A_data, b)``: every entry of A in column-major (CSC) order, zeros
        included, so that models of one :attr:`layout` share A's pattern."""
        return self.matrix().ravel(order="F"), np.array(self.b, dtype=float)


class RowSolvers:
    """Clarabel solvers of :class:`ConeRows` models, one per layout (variable count
    and cones), each set up on first use and then updated in place
    (``update(q=, A=, b=)``): A is stored dense, so its pattern depends on the
    layout alone. A loop that plans the same options every frame then builds no
    solver after its first frames. Not thread-safe: each
    :class:`~conic_planner.Planner` has its own.

    Args:
        settings: Clarabel settings (default :func:`clarabel_settings`, which keep
            explicit zeros, as the fixed pattern needs).
    """

    def __init__(self, settings: clarabel.DefaultSettings | None = None) -> None:
        if settings is not None and not isinstance(settings, clarabel.DefaultSettings):
            raise InputError(
                "settings must be clarabel.DefaultSettings (see conic_planner.socp.solvers."
                f"clarabel_settings), got {type(settings).__name__}"
            )
        self.settings = settings if settings is not None else clarabel_settings()
        self._solvers: dict = {}

    def solve(self, rows: ConeRows, q: ArrayLike):
        """Clarabel's solution of ``min qᵀx`` s.t. ``rows`` (raises what Clarabel
        raises; a solver that raised is dropped and set up again next time)."""
        if not isinstance(rows, ConeRows):
            raise InputError(f"rows must be a ConeRows, got {type(rows).__name__}")
        q = np.asarray(q, dtype=float) if is_numeric(q) else None
        if q is None or q.shape != (rows.n,) or not np.isfinite(q).all():
            raise InputError(f"q must be {rows.n} finite numbers (one per variable)")
        key = (rows.n, tuple(rows.layout))
        A_data, b = rows.dense_data()
        solver = self._solvers.get(key)
        try:
            if solver is None:
                import scipy.sparse as sp

                m, n = len(b), rows.n
                A = sp.csc_matrix(
                    (A_data, np.tile(np.arange(m), n), np.arange(0, m * n + 1, m)), shape=(m, n)
                )
                solver = clarabel.DefaultSolver(
                    sp.csc_matrix((n, n)), q, A, b, rows.cones, self.settings
                )
                self._solvers[key] = solver
            else:
                solver.update(q=q, A=A_data, b=b)
            return solver.solve()
        except Exception:
            self._solvers.pop(key, None)
            raise


class ConeSolver:
    """One Clarabel solver for the cone SOCP of :mod:`conic_planner.socp.solvers`.

    Set up on the first :meth:`solve`, then updated in place (``update(q=, A=,
    b=)``: the sparsity pattern is fixed). Not thread-safe: give each thread its
    own (each :class:`~conic_planner.Planner` has its own two).

    Args:
        with_rate: Whether the model has the rate term of eq. (11).
        settings: Clarabel settings (default :func:`clarabel_settings`).
    """

    def __init__(self, with_rate: bool, settings: clarabel.DefaultSettings | None = None):
        self.with_rate = as_bool("with_rate", with_rate)
        if settings is not None and not isinstance(settings, clarabel.DefaultSettings):
            raise InputError(
                "settings must be clarabel.DefaultSettings (see conic_planner.socp.solvers."
                f"clarabel_settings), got {type(settings).__name__}"
            )
        self.settings = settings if settings is not None else clarabel_settings()
        m, n, rows, cols, cones = _LAYOUTS[self.with_rate]
        self.shape = (m, n)
        self._rows, self._cols, self._cones = rows, cols, cones
        self._solver = None

    def solve(
        self,
        q: list[float],
        A_data: list[float],
        b: list[float],
        apex: tuple[float, float, float],
        length: float = 1.0,
        scale: float = 1.0,
        offset: float = 0.0,
    ) -> SolveOutcome:
        """Solve one cone's SOCP (data from :func:`cone_problem_data`): the host
        position is ``X̂t + length·Y`` and J is ``scale·(qᵀx) + offset``. Failures
        are statuses, not raises."""
        m, n = self.shape
        q, A_data, b = (
            np.array(q, dtype=float),
            np.array(A_data, dtype=float),
            np.array(b, dtype=float),
        )
        if q.shape != (n,) or A_data.shape != (len(self._rows),) or b.shape != (m,):
            raise InputError(
                f"the cone SOCP takes q ({n},), A_data ({len(self._rows)},) and b ({m},); got "
                f"{q.shape}, {A_data.shape} and {b.shape}"
            )
        t0 = time.perf_counter()
        try:
            if self._solver is None:
                import scipy.sparse as sp  # only when the first solver is set up

                A = sp.csc_matrix((A_data, (self._rows, self._cols)), shape=(m, n))
                self._solver = clarabel.DefaultSolver(
                    sp.csc_matrix((n, n)), q, A, b, self._cones, self.settings
                )
            else:
                self._solver.update(q=q, A=A_data, b=b)
            sol = self._solver.solve()
        except Exception as exn:  # reported in the status, never raised
            self._solver = None
            return SolveOutcome.failure(
                "solver_error",
                f"Clarabel raised {type(exn).__name__}: {exn}",
                clarabel_time=time.perf_counter() - t0,
            )
        return outcome_of(sol, time.perf_counter() - t0, apex, length, scale, offset)


def outcome_of(
    sol, elapsed: float, apex, length: float, scale: float, offset: float, infeasible: str = ""
) -> SolveOutcome:
    """The :class:`SolveOutcome` of a Clarabel solution whose first three variables
    are ``Y`` with ``X = apex + length·Y`` and whose objective is ``(J − offset)/scale``;
    ``infeasible`` replaces the message of an infeasible status."""
    status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
    if status != "optimal":
        message = infeasible if status == "infeasible" and infeasible else ""
        return SolveOutcome.failure(
            status,
            message or f"Clarabel status {sol.status}",
            iterations=int(sol.iterations),
            clarabel_time=elapsed,
        )
    y0, y1, y2 = sol.x[:3]
    X = (apex[0] + length * y0, apex[1] + length * y1, apex[2] + length * y2)
    if not all(math.isfinite(c) for c in X):
        return SolveOutcome.failure(
            "numerical_error", "Clarabel returned a non-finite point", clarabel_time=elapsed
        )
    return SolveOutcome(
        status=status,
        X=np.array(X),
        objective=sol.obj_val * scale + offset,
        dual_objective=sol.obj_val_dual * scale + offset,
        primal_residual=sol.r_prim,
        dual_residual=sol.r_dual,
        iterations=sol.iterations,
        clarabel_time=elapsed,
    )
