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


@dataclass(frozen=True)
class _AffineMap:
    """Clarabel's data ``f = constant + linear @ θ`` for one model structure.

    ``f`` stacks ``q`` (n), the column-major dense ``A`` (m × n) and ``b`` (m);
    ``slices`` place each named parameter in θ (column-major, like cvxpy).
    """

    linear: np.ndarray
    constant: np.ndarray
    slices: tuple[tuple[str, slice], ...]
    n: int
    m: int
    A_index: np.ndarray  # positions in f of A's non-zeros, in CSC order
    A_pattern: sp.csc_matrix
    x_cols: int
    cones: tuple

    @classmethod
    def probe(cls, model: ConeModel) -> _AffineMap:
        """Recover the map from cvxpy's compiled data (``Problem.get_problem_data``).

        DPP makes the data affine in θ: it is sampled at a valid base point θ0 and at
        θ0 + eᵢ for every scalar parameter entry (positive parameters stay positive).
        """
        by_id = {p.id: name for name, p in model.parameters.items()}
        params = list(model.problem.parameters())
        base = [np.ones(p.shape) if p.attributes.get("pos") else np.zeros(p.shape) for p in params]
        sizes = [int(np.prod(p.shape, dtype=int)) for p in params]

        def sample(values):
            for p, val in zip(params, values, strict=True):
                p.value = val
            data, _chain, _inv = model.problem.get_problem_data(cp.CLARABEL)
            A = data["A"].toarray()
            f = np.concatenate([data["c"], A.reshape(-1, order="F"), data["b"]])
            return f, A.shape, data["dims"], data["param_prob"].var_id_to_col[model.X.id]

        f0, (m, n), dims, x_cols = sample(base)
        columns = []
        for k, p in enumerate(params):
            for j in range(sizes[k]):
                values = [b.copy() for b in base]
                flat = values[k].reshape(-1, order="F")
                flat[j] += 1.0
                values[k] = flat.reshape(p.shape, order="F")
                columns.append(sample(values)[0] - f0)
        linear = np.column_stack(columns)
        theta0 = np.concatenate([b.reshape(-1, order="F") for b in base])
        constant = f0 - linear @ theta0
        # Fixed sparsity pattern of A: every entry that any θ can make non-zero.
        block = slice(n, n + m * n)
        mask = (np.abs(linear[block]).sum(axis=1) > 0) | (constant[block] != 0)
        cols, rows = np.nonzero(mask.reshape((m, n), order="F").T)  # CSC order
        offsets = np.cumsum([0, *sizes])
        return cls(
            linear=linear,
            constant=constant,
            slices=tuple(
                (by_id[p.id], slice(int(a), int(b)))
                for p, a, b in zip(params, offsets[:-1], offsets[1:], strict=True)
            ),
            n=n,
            m=m,
            A_index=n + rows + cols * m,
            A_pattern=sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(m, n)),
            x_cols=int(x_cols),
            cones=tuple(_cones_from_dims(dims)),
        )


#: One affine map per model structure (with and without the rate term), shared by
#: every CompiledConeModel: probing costs tens of milliseconds, and the structure
#: does not depend on the camera, the ellipses or the weights.
_MAPS: dict[bool, _AffineMap] = {}


class CompiledConeModel:
    """A :class:`ConeModel` compiled once to Clarabel's standard form.

    The affine map from parameters to Clarabel's data is derived from cvxpy's
    compiled problem once per process and model structure; each instance keeps
    its own Clarabel solver, updated in place from one solve to the next. An
    instance is not thread-safe.

    Args:
        model: The cvxpy model to compile.
        settings: Clarabel settings (default :func:`clarabel_settings`).
    """

    def __init__(self, model: ConeModel, settings: clarabel.DefaultSettings | None = None):
        self.model = model
        self.settings = settings if settings is not None else clarabel_settings()
        if model.with_rate not in _MAPS:
            _MAPS[model.with_rate] = _AffineMap.probe(model)
        self._map = _MAPS[model.with_rate]
        self._theta = np.empty(self._map.linear.shape[1])
        self._P = sp.csc_matrix((self._map.n, self._map.n))
        self._solver: clarabel.DefaultSolver | None = None

    def _data(self, values: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clarabel's ``q``, the non-zeros of ``A`` (CSC order) and ``b`` for ``values``."""
        mp, theta = self._map, self._theta
        for name, sl in mp.slices:
            theta[sl] = np.ravel(values[name], order="F")
        f = mp.constant + mp.linear @ theta
        return f[: mp.n], f[mp.A_index], f[mp.n + mp.m * mp.n :]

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
                A = self._map.A_pattern.copy()
                A.data = A_data
                self._solver = clarabel.DefaultSolver(
                    self._P, q, A, b, list(self._map.cones), self.settings
                )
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
        k = self._map.x_cols
        X = np.array(sol.x[k : k + 3]) if solved else None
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
