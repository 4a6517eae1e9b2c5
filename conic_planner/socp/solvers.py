"""The one home of Clarabel: its settings, its statuses, and the solvers that keep
their factorisation from one solve to the next.

Every SOCP of the planner reaches Clarabel here, as the standard form

.. math::

    \\min_x\\; q^T x \\quad \\text{s.t.}\\quad b - A x \\in \\mathcal{K}

built by :mod:`conic_planner.socp.program` (any model) or :mod:`conic_planner.socp.rows`
(the two hot paths). :class:`ConeSolver` keeps one solver per row layout and
updates its data in place from one cone to the next; :class:`HorizonSolver` does
the same for a horizon; :class:`RowSolvers` holds one solver per sparsity pattern
of a :class:`~conic_planner.socp.program.Program`; :func:`solve_once` solves one
problem with a fresh solver. :func:`outcome_of` turns Clarabel's status into the
planner's (``optimal``, ``inaccurate``, ``infeasible``, ``numerical_error``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.socp.program import ConeRows, Program
from conic_planner.socp.rows import CONE_LAYOUTS, horizon_layout
from conic_planner.validation import as_bool, is_numeric

__all__ = [
    "CLARABEL_STATUS",
    "RECIPROCAL_RESCALE",
    "ConeSolver",
    "HorizonSolver",
    "RowSolvers",
    "SolveOutcome",
    "SolverSet",
    "clarabel_settings",
    "clarabel_status",
    "largest",
    "outcome_of",
    "reciprocal_scales",
    "solve_once",
    "solve_program",
    "solve_rescaled",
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

    def __len__(self) -> int:
        """How many solvers are set up: one per layout solved so far."""
        return len(self._solvers)

    def solve(self, rows: ConeRows, q: ArrayLike):
        """Clarabel's solution of ``min qᵀx`` s.t. ``rows`` (raises what Clarabel
        raises; a solver that raised is dropped and set up again next time)."""
        if not isinstance(rows, ConeRows):
            raise InputError(f"rows must be a ConeRows, got {type(rows).__name__}")
        q = np.asarray(q, dtype=float) if is_numeric(q) else None
        if q is None or q.shape != (rows.n,) or not np.isfinite(q).all():
            raise InputError(f"q must be {rows.n} finite numbers (one per variable)")
        return self._solve(rows, q)

    def _solve(self, rows: ConeRows, q: NDArray[np.float64]):
        """:meth:`solve` of rows and a q built by this package (not checked again)."""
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


#: A robust reciprocal ``ψ ≥ 1/(t − ε)`` (:func:`~conic_planner.socp.program.cone_program`)
#: above this at the optimum is solved again with ψ's column scaled by its value.
#: Such a ψ marks an optimum near the apex while ``Y`` is scaled to the host's
#: distance: ψ of order 10² beside Y of order 10⁻² leaves the hyperbolic SOC badly
#: scaled, and Clarabel reports Solved at a cost 10⁻⁶ relative above the optimum.
RECIPROCAL_RESCALE = 100.0


def reciprocal_scales(program: Program, x) -> dict[int, float]:
    """``{column: ψ_k}`` of the steps whose reciprocal ψ_k in solution ``x`` exceeds
    :data:`RECIPROCAL_RESCALE` (empty when the program has none)."""
    if "reciprocal" not in program.names or x is None:
        return {}
    scales = {}
    for k in range(program.steps):
        j = program.column(k, "reciprocal")
        value = float(x[j])
        if math.isfinite(value) and value > RECIPROCAL_RESCALE:
            scales[j] = value
    return scales


def largest(q: NDArray[np.float64]) -> float:
    """``max |q_j|``, the objective's divisor, or 1 for a feasibility problem (q = 0)."""
    return max(map(abs, q.tolist())) or 1.0


def clarabel_status(sol) -> tuple[str, str]:
    """The planner's status name of a Clarabel solution (:data:`CLARABEL_STATUS`)
    and why there is no solution ("" when optimal)."""
    status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
    return status, "" if status == "optimal" else f"Clarabel status {sol.status}"


def solve_rescaled(program: Program, solve) -> tuple:
    """``program`` through ``solve(rows, q)`` (Clarabel's solution of ``min qᵀx``
    s.t. ``rows``; it may raise), its objective divided by its largest
    coefficient; an optimum whose robust reciprocal ψ exceeds
    :data:`RECIPROCAL_RESCALE` is solved once more in variables rescaled by ψ.
    Returns ``(solution, divisor, scales)``: the rescaled solution when that one
    is solved, with the ``scales`` that :meth:`Program.unscale
    <conic_planner.socp.program.Program.unscale>` takes its point back by; else
    the first, with no scales."""
    scale = largest(program.q)
    sol = solve(program.rows, program.q / scale)
    scales = reciprocal_scales(program, sol.x) if str(sol.status) == "Solved" else {}
    if scales:
        rescaled = program.rescaled(scales)
        top = largest(rescaled.q)
        again = solve(rescaled.rows, rescaled.q / top)
        if str(again.status) == "Solved":
            return again, top, scales
    return sol, scale, {}


def solve_program(program: Program, solvers: RowSolvers, infeasible: str = "") -> SolveOutcome:
    """One cone's :class:`~conic_planner.socp.program.Program` through ``solvers``
    (one Clarabel solver per layout, updated in place), its objective divided by
    its largest coefficient; ``infeasible`` replaces the message of an infeasible
    status. An optimum with a large robust reciprocal is solved once more in
    rescaled variables (:func:`solve_rescaled`). Failures are statuses, never
    raises."""
    t0 = time.perf_counter()
    try:
        sol, scale, _ = solve_rescaled(program, solvers._solve)
    except Exception as exn:  # reported in the status, never raised
        return SolveOutcome.failure(
            "solver_error",
            f"Clarabel raised {type(exn).__name__}: {exn}",
            clarabel_time=time.perf_counter() - t0,
        )
    elapsed = time.perf_counter() - t0
    return outcome_of(sol, elapsed, program.origin, program.L, scale, program.constant, infeasible)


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
        m, n, rows, cols, cones = CONE_LAYOUTS[self.with_rate]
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
    status, why = clarabel_status(sol)
    if status != "optimal":
        return SolveOutcome.failure(
            status,
            infeasible if status == "infeasible" and infeasible else why,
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


class HorizonSolver:
    """One Clarabel solver for the horizon SOCP of a given structure (steps, rate
    term), set up once and updated in place. Not thread-safe.

    Its default settings are the planner's with iterative refinement off: on this
    larger problem refinement costs a third of Clarabel's time, and the tests
    (tests/test_horizon.py) hold the same bounds without it.
    """

    def __init__(self, steps: int, with_rate: bool, settings=None):
        self.steps, self.with_rate = steps, with_rate
        if settings is None:
            settings = clarabel_settings(iterative_refinement_enable=False)
        self.settings = settings
        nb, nonneg, _, per_soc = horizon_layout(steps, with_rate)
        self.shape = (nonneg + per_soc * steps, nb * steps)
        self._mask = None
        self._solver = None

    def solve(self, q, A, b):
        import clarabel
        import scipy.sparse as sp

        m, n = self.shape
        if self._mask is None or np.any(A[~self._mask]):
            # A new non-zero (the first call, or a zero of the data that was not
            # structural): widen the pattern and set Clarabel up again.
            self._mask = (A != 0.0) | (self._mask if self._mask is not None else False)
            self._cols, self._rows = np.nonzero(self._mask.T)
            self._solver = None
        rows, cols = self._rows, self._cols
        data = A[rows, cols]
        t0 = time.perf_counter()
        try:
            if self._solver is None:
                _, nonneg, socs, _ = horizon_layout(self.steps, self.with_rate)
                cones = [clarabel.NonnegativeConeT(nonneg)]
                cones += [clarabel.SecondOrderConeT(d) for _ in range(self.steps) for d in socs]
                Asp = sp.csc_matrix((data, (rows, cols)), shape=(m, n))
                self._solver = clarabel.DefaultSolver(
                    sp.csc_matrix((n, n)), q, Asp, b, cones, self.settings
                )
            else:
                self._solver.update(q=q, A=data, b=b)
            sol = self._solver.solve()
        except Exception as exn:  # reported, never raised
            self._solver = None
            return "solver_error", None, 0, time.perf_counter() - t0, f"Clarabel raised {exn}"
        elapsed = time.perf_counter() - t0
        status, _ = clarabel_status(sol)
        x = np.array(sol.x) if status == "optimal" else None
        return status, x, int(sol.iterations), elapsed, "" if x is not None else str(sol.status)


class SolverSet:
    """Every Clarabel solver of one :class:`~conic_planner.Planner`, each set up on
    first use and then updated in place: the paper's cone SOCP with and without
    the rate term (:class:`ConeSolver`), the models under options
    (:class:`RowSolvers`, one per layout) and the horizon SOCPs
    (:class:`HorizonSolver`, one per number of steps and rate term). Not
    thread-safe.

    Args:
        settings: Clarabel settings for every solver (default
            :func:`clarabel_settings`; the horizon's default turns iterative
            refinement off, see :class:`HorizonSolver`).
    """

    def __init__(self, settings: clarabel.DefaultSettings | None = None) -> None:
        self.cone = {flag: ConeSolver(flag, settings) for flag in (False, True)}
        self.settings = self.cone[False].settings
        self.rows = RowSolvers(self.settings)
        self._given = settings
        self._horizon: dict[tuple[int, bool], HorizonSolver] = {}

    def horizon(self, steps: int, with_rate: bool) -> HorizonSolver:
        """The horizon solver of ``steps`` steps, with or without the rate term."""
        key = (steps, with_rate)
        if key not in self._horizon:
            self._horizon[key] = HorizonSolver(steps, with_rate, self._given)
        return self._horizon[key]


def solve_once(q, A, b, cones, settings: clarabel.DefaultSettings, P=None):
    """``min ½ xᵀP x + qᵀx`` s.t. ``b − A x ∈ cones`` through a Clarabel solver set
    up for this problem alone (models whose rows change shape from call to call).

    ``A`` is dense or sparse; ``P`` (upper triangle, sparse; None for a linear
    objective) is the quadratic term of a QP such as the MPC's.

    Returns ``(solution, status, message, seconds)``: Clarabel's solution (None if it
    raised), the planner's status name, why there is no solution ("" when
    optimal) and the time inside Clarabel. Failures are statuses, never raises.
    """
    import scipy.sparse as sp  # only when a solver is set up

    n = len(q)
    P = sp.csc_matrix((n, n)) if P is None else sp.csc_matrix(P)
    t0 = time.perf_counter()
    try:
        solver = clarabel.DefaultSolver(P, q, sp.csc_matrix(A), b, cones, settings)
        sol = solver.solve()
    except Exception as exn:  # reported, never raised
        return (
            None,
            "solver_error",
            f"Clarabel raised {type(exn).__name__}: {exn}",
            time.perf_counter() - t0,
        )
    status, message = clarabel_status(sol)
    return sol, status, message, time.perf_counter() - t0
