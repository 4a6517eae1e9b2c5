"""The solver path: each cone's SOCP solved by Clarabel, without per-call cvxpy cost.

cvxpy builds and checks each :class:`~conic_planner.model.ConeModel` once. Because
the model is DPP, its Clarabel data ``(q, A, b)`` is an affine function of the
parameter vector θ. :class:`CompiledConeModel` recovers that affine map once, from
cvxpy's own compiled data (``Problem.get_problem_data``), and then solves each cone
by one matrix–vector product and one call of Clarabel's ``update`` and ``solve``.
:meth:`CompiledConeModel.solve_cvxpy` is the reference route through
``Problem.solve``; the tests check that both agree.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .cone import EllipticCone
from .costs import References, Weights
from .exceptions import ModelError
from .model import ConeModel

__all__ = ["CompiledConeModel", "SolveOutcome", "clarabel_settings"]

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

#: cvxpy's statuses mapped onto conic_planner's statuses.
CVXPY_STATUS = {
    cp.OPTIMAL: "optimal",
    cp.OPTIMAL_INACCURATE: "inaccurate",
    cp.UNBOUNDED: "unbounded",
    cp.UNBOUNDED_INACCURATE: "unbounded",
    cp.INFEASIBLE: "infeasible",
    cp.INFEASIBLE_INACCURATE: "infeasible",
    cp.USER_LIMIT: "max_iterations",
    cp.SOLVER_ERROR: "solver_error",
}


def clarabel_settings(**overrides: object) -> clarabel.DefaultSettings:
    """Clarabel settings used by the planner: quiet, presolve off and explicit zeros
    kept (so that the solver's data may be updated in place), and any ``overrides``."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.input_sparse_dropzeros = False  # keep A's pattern fixed for update()
    for key, value in overrides.items():
        if not hasattr(settings, key):
            raise ModelError(f"unknown Clarabel setting {key!r}")
        setattr(settings, key, value)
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
        solver_time: Time spent inside Clarabel [s]: its ``update()`` (or set-up, on
            the first call) and ``solve()``, measured around the calls. After
            ``update()`` Clarabel's own ``solve_time`` also counts earlier work
            (oxfordcontrol/Clarabel.rs#233), so it is not used.
        message: Human-readable detail for failures ("" when optimal).
    """

    status: str
    X: NDArray[np.float64] | None
    objective: float | None
    dual_objective: float | None
    primal_residual: float | None
    dual_residual: float | None
    iterations: int
    solver_time: float
    message: str = ""

    @property
    def duality_gap(self) -> float | None:
        """``|primal − dual|`` objective gap, or None when not solved."""
        if self.objective is None or self.dual_objective is None:
            return None
        return abs(self.objective - self.dual_objective)


def _cones_from_dims(dims) -> list:
    cones = []
    if dims.zero:
        cones.append(clarabel.ZeroConeT(dims.zero))
    if dims.nonneg:
        cones.append(clarabel.NonnegativeConeT(dims.nonneg))
    cones.extend(clarabel.SecondOrderConeT(k) for k in dims.soc)
    if dims.exp or dims.psd or getattr(dims, "p3d", None) or getattr(dims, "pnd", None):
        raise ModelError(
            "internal error: the cone model compiled to cones other than zero, "
            "non-negative and second-order; please report this as a bug"
        )
    return cones


class CompiledConeModel:
    """A :class:`ConeModel` compiled once to Clarabel's standard form.

    Args:
        model: The cvxpy model to compile.
        settings: Clarabel settings (default :func:`clarabel_settings`).
    """

    def __init__(self, model: ConeModel, settings: clarabel.DefaultSettings | None = None):
        self.model = model
        self.settings = settings if settings is not None else clarabel_settings()
        by_id = {p.id: name for name, p in model.parameters.items()}
        self._params = list(model.problem.parameters())
        self._names = [by_id[p.id] for p in self._params]
        # A valid base point θ0 (positive parameters must stay positive).
        self._base = [
            np.ones(p.shape) if p.attributes.get("pos") else np.zeros(p.shape) for p in self._params
        ]
        self._sizes = [int(np.prod(p.shape, dtype=int)) for p in self._params]
        f0, dims, x_cols = self._probe(self._base)
        columns = []
        for k, p in enumerate(self._params):
            for j in range(self._sizes[k]):
                values = [b.copy() for b in self._base]
                flat = values[k].reshape(-1, order="F")
                flat[j] += 1.0
                values[k] = flat.reshape(p.shape, order="F")
                columns.append(self._probe(values)[0] - f0)
        self._linear = np.column_stack(columns)
        theta0 = np.concatenate([b.reshape(-1, order="F") for b in self._base])
        self._constant = f0 - self._linear @ theta0
        n, m = self._n, self._m
        # Fixed sparsity pattern of A: every entry that any θ can make non-zero.
        mask = (np.abs(self._linear[n : n + m * n]).sum(axis=1) > 0) | (
            self._constant[n : n + m * n] != 0
        )
        pattern = mask.reshape((m, n), order="F")
        cols, rows = np.nonzero(pattern.T)  # sorted by column, then row: CSC order
        self._A_index = n + rows + cols * m  # F-order position in the probe vector
        self._A = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(m, n))
        self._x_cols = x_cols
        offsets = np.cumsum([0, *self._sizes])
        self._slices = [
            (name, slice(int(a), int(b)))
            for name, a, b in zip(self._names, offsets[:-1], offsets[1:], strict=True)
        ]
        self._theta = np.empty(int(offsets[-1]))
        self._cones = _cones_from_dims(dims)
        self._P = sp.csc_matrix((n, n))
        self._solver: clarabel.DefaultSolver | None = None

    def _probe(self, values: list[np.ndarray]):
        for p, val in zip(self._params, values, strict=True):
            p.value = val
        data, _chain, _inv = self.model.problem.get_problem_data(cp.CLARABEL)
        A = data["A"].toarray()
        self._m, self._n = A.shape
        x_cols = data["param_prob"].var_id_to_col[self.model.X.id]
        f = np.concatenate([data["c"], A.reshape(-1, order="F"), data["b"]])
        return f, data["dims"], x_cols

    def _data(self, values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clarabel's ``q``, the non-zeros of ``A`` (CSC order) and ``b`` for ``values``."""
        theta = self._theta
        for name, sl in self._slices:
            theta[sl] = np.ravel(values[name], order="F")
        f = self._constant + self._linear @ theta
        return f[: self._n], f[self._A_index], f[self._n + self._m * self._n :]

    def solve(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        weights: Weights,
        refs: References,
        speed: float | None = None,
    ) -> SolveOutcome:
        """Solve this cone's SOCP through Clarabel directly (the fast path).

        ``speed`` is ``‖vt‖ sin φ`` (:func:`~conic_planner.costs.rate_speed`) when the
        caller has it already; it is the same for every cone of one plan.
        """
        values = self.model.values(cone, host, threat, threat_velocity, weights, refs, speed)
        q, A_data, b = self._data(values)
        t0 = time.perf_counter()
        try:
            if self._solver is None:
                A = self._A.copy()
                A.data = A_data
                self._solver = clarabel.DefaultSolver(self._P, q, A, b, self._cones, self.settings)
            else:
                self._solver.update(q=q, A=A_data, b=b)
            sol = self._solver.solve()
            solve_wall = time.perf_counter() - t0
        except Exception as exn:  # reported in the status, never raised
            self._solver = None
            return SolveOutcome(
                "solver_error",
                None,
                None,
                None,
                None,
                None,
                0,
                0.0,
                f"Clarabel raised {type(exn).__name__}: {exn}",
            )
        status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
        solved = status == "optimal"
        X = np.array(sol.x[self._x_cols : self._x_cols + 3]) if solved else None
        if solved and not np.all(np.isfinite(X)):
            status, X, solved = "numerical_error", None, False
        # cvxpy moves the model's one constant, the "offset" parameter, out of
        # Clarabel's objective; add it back.
        offset = float(values["offset"])
        return SolveOutcome(
            status=status,
            X=X,
            objective=float(sol.obj_val) + offset if solved else None,
            dual_objective=float(sol.obj_val_dual) + offset if solved else None,
            primal_residual=float(sol.r_prim) if solved else None,
            dual_residual=float(sol.r_dual) if solved else None,
            iterations=int(sol.iterations),
            solver_time=solve_wall,
            message="" if solved else f"Clarabel status {sol.status}",
        )

    def solve_cvxpy(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        weights: Weights,
        refs: References,
    ) -> SolveOutcome:
        """Solve the same SOCP through ``cvxpy.Problem.solve`` (reference route)."""
        self.model.update(cone, host, threat, threat_velocity, weights, refs)
        problem = self.model.problem
        try:
            problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exn:
            return SolveOutcome(
                "solver_error",
                None,
                None,
                None,
                None,
                None,
                0,
                0.0,
                f"cvxpy raised SolverError: {exn}",
            )
        status = CVXPY_STATUS.get(problem.status, "solver_error")
        solved = status == "optimal"
        stats = problem.solver_stats
        return SolveOutcome(
            status=status,
            X=np.array(self.model.X.value) if solved else None,
            objective=float(problem.value) if solved else None,
            dual_objective=None,
            primal_residual=None,
            dual_residual=None,
            iterations=int(stats.num_iters or 0),
            solver_time=float(stats.solve_time or 0.0),
            message="" if solved else f"cvxpy status {problem.status}",
        )
