"""The cone SOCP in cvxpy, built from the one description of the model.

:func:`program_problem` writes a :class:`~conic_planner.socp.program.Program`'s rows
(the paper's model of eqs. (8)–(13) for one cone, the model under the planner's
options, a horizon of N cones) as a cvxpy problem in the host position X [m]:
each block of rows ``k + cᵀx`` becomes a non-negative, zero or second-order cone
constraint, the objective ``qᵀx + constant`` is J of eq. (13). cvxpy checks it
(DCP) and solves it through its own compilation, so the planner's standard form
and cvxpy's are two solves of one set of rows; the tests compare both with
models written independently from the paper's formulas.

:class:`ConeModel` is the same rows for the paper's model with the data as cvxpy
parameters (DPP): built once, updated per cone. The rate term of eq. (11) is in
the model only where ``w3 ‖vt‖ sin φ > 0``
(:func:`~conic_planner.model.costs.rate_term_present`), so its domain
``‖X − Xt‖ < λ`` does not constrain the solution otherwise.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from conic_planner.exceptions import InputError, ModelError, WeightsError
from conic_planner.geometry.camera import Camera
from conic_planner.geometry.cone import ConeBatch, EllipticCone
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.model.costs import References, Weights, transverse_speed
from conic_planner.socp.program import Program, cone_program
from conic_planner.socp.solvers import SolveOutcome
from conic_planner.validation import as_bool, as_in_range, as_vector

__all__ = ["ConeModel", "check_models", "program_problem", "solve_with_cvxpy"]


def in_host_position(program: Program):
    """Each block of ``program``'s rows in the positions X [m] rather than the
    scaled Y: ``(label, kind, C_X, C_aux, k)`` with the block's rows
    ``C_X vec(X) + C_aux aux + k`` (vec row by row), and the objective
    ``(q_X, q_aux, constant)`` alike. With ``Y = (X − O)/L``, ``c_Yᵀ Y =
    (c_Y/L)ᵀ X − c_Yᵀ O/L``."""
    w, N, L = program.width, program.steps, program.L
    C = -program.rows.matrix()
    b = np.array(program.rows.b, float)
    y_cols = np.array([k * w + i for k in range(N) for i in range(3)])
    aux_cols = np.array([k * w + j for k in range(N) for j in range(3, w)], dtype=int)
    origin = np.tile(program.origin, N)
    blocks = []
    for label, kind, start, size in program.rows.blocks():
        Cb = C[start : start + size]
        CX = Cb[:, y_cols] / L
        blocks.append((label, kind, CX, Cb[:, aux_cols], b[start : start + size] - CX @ origin))
    qX = program.q[y_cols] / L
    objective = (qX, program.q[aux_cols], program.constant - float(qX @ origin))
    return blocks, objective


def constrain(kind: str, expr) -> cp.Constraint:
    """The cvxpy constraint that ``expr`` lies in a cone of ``kind``."""
    if kind == "NonnegativeConeT":
        return expr >= 0
    if kind == "ZeroConeT":
        return expr == 0
    return cp.SOC(expr[0], expr[1:])


def variables(program: Program):
    """``(X, aux)``: the positions X [m] (3, or N × 3 over a horizon) named ``"X"``
    and the other variables of every step, named as in
    :data:`~conic_planner.socp.program.VARIABLES` (``_k`` appended over a horizon,
    k from 0)."""
    N = program.steps
    X = cp.Variable((N, 3) if program.horizon else 3, name="X")
    aux = [
        cp.Variable(name=f"{name}_{k}" if program.horizon else name)
        for k in range(N)
        for name in program.names[3:]
    ]
    return X, aux


def program_problem(program: Program) -> cp.Problem:
    """``program`` as a cvxpy problem in X [m] (module docstring), checked DCP; its
    value is J. The positions are the variable named ``"X"``."""
    X, aux = variables(program)
    x = cp.reshape(X, (3 * program.steps,), order="C")
    a = cp.hstack(aux) if aux else None
    blocks, (qX, qa, constant) = in_host_position(program)
    cons = []
    for _, kind, CX, Ca, k in blocks:
        expr = CX @ x + k
        if a is not None and np.any(Ca):
            expr = expr + Ca @ a
        cons.append(constrain(kind, expr))
    objective = qX @ x + constant
    if a is not None:
        objective = objective + qa @ a
    problem = cp.Problem(cp.Minimize(objective), cons)
    if not problem.is_dcp():
        raise ModelError("internal error: the cone model is not DCP; please report this bug")
    return problem


class ConeModel:
    """The paper's model of one cone (with or without the rate term) as a
    parametrised cvxpy problem, DPP: :func:`program_problem`'s rows with the data
    as parameters.

    Build it, then call :meth:`update` with a cone's data. The problem is exposed
    as :attr:`problem` so that it can be printed, inspected and solved directly.

    Args:
        with_rate: Whether the model includes the rate term of eq. (11).

    Raises:
        ModelError: if the problem is not DCP under DPP (a bug in conic_planner).
    """

    def __init__(self, with_rate: bool) -> None:
        self.with_rate = as_bool("with_rate", with_rate)
        template = unit_program(self.with_rate)
        self.X, aux = variables(template)
        a = cp.hstack(aux)
        blocks, (_, qa, _) = in_host_position(template)
        p: dict[str, cp.Parameter] = {}
        constraints = []
        for i, (_, kind, _, _, k) in enumerate(blocks):
            m = len(k)
            p[f"A_X{i}"] = cp.Parameter((m, 3), name=f"A_X{i}")
            p[f"A_aux{i}"] = cp.Parameter((m, len(qa)), name=f"A_aux{i}")
            p[f"b{i}"] = cp.Parameter(m, name=f"b{i}")
            expr = p[f"A_X{i}"] @ self.X + p[f"A_aux{i}"] @ a + p[f"b{i}"]
            constraints.append(constrain(kind, expr))
        p["q_X"] = cp.Parameter(3, name="q_X")
        p["q_aux"] = cp.Parameter(len(qa), name="q_aux")
        p["constant"] = cp.Parameter(name="constant")
        objective = p["q_X"] @ self.X + p["q_aux"] @ a + p["constant"]
        self.parameters = p
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dcp(dpp=True):
            raise ModelError(
                "internal error: the cone model is not DCP under DPP; "
                "please report this as a bug in conic_planner"
            )

    def values(
        self,
        cone: EllipticCone,
        host: np.ndarray,
        threat: np.ndarray,
        threat_velocity: np.ndarray,
        weights: Weights,
        refs: References,
        min_standoff: float = 0.0,
    ) -> dict[str, np.ndarray | float]:
        """The parameter values for ``cone``, keyed like :attr:`parameters`."""
        if not isinstance(cone, EllipticCone):
            raise InputError(
                f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}"
            )
        if not isinstance(weights, Weights) or not isinstance(refs, References):
            raise WeightsError("weights and refs must be a conic_planner Weights and References")
        host = as_vector("host", host)
        threat = as_vector("threat", threat)
        threat_velocity = as_vector("threat_velocity", threat_velocity)
        min_standoff = as_in_range("min_standoff", min_standoff, 0.0, np.inf, InputError, " m")
        program = cone_program(
            [cone],
            host,
            threat,
            threat_velocity,
            weights,
            refs,
            min_standoff,
            speed=transverse_speed(cone.normal, threat_velocity),
            with_rate=self.with_rate,
        )
        blocks, (qX, qa, constant) = in_host_position(program)
        values: dict[str, np.ndarray | float] = {}
        for i, (_, _, CX, Ca, k) in enumerate(blocks):
            values[f"A_X{i}"], values[f"A_aux{i}"], values[f"b{i}"] = CX, Ca, k
        values |= {"q_X": qX, "q_aux": qa, "constant": constant}
        return values

    def update(
        self,
        cone: EllipticCone,
        host: np.ndarray,
        threat: np.ndarray,
        threat_velocity: np.ndarray,
        weights: Weights,
        refs: References,
        min_standoff: float = 0.0,
    ) -> None:
        """Set the cvxpy parameters for ``cone`` (see :meth:`values`)."""
        values = self.values(cone, host, threat, threat_velocity, weights, refs, min_standoff)
        for name, value in values.items():
            self.parameters[name].value = value


def unit_program(with_rate: bool, steps: int = 1, options=None) -> Program:
    """A program of the paper's layout on unit data (a cone seen straight on): the
    template of :class:`ConeModel` and of the DCP checks."""
    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0)
    e = Ellipse(128, 128, 20, 10, 0, 255)
    cones = [
        ConeBatch.build(cam, [e], 100.0, [0.0, 0.0, 10.0 + 0.1 * k]).cones[0]
        for k in range(1, steps + 1)
    ]
    horizon = steps > 1
    return cone_program(
        cones,
        np.zeros(3),
        np.array([0.0, 0.0, 10.0]),
        np.array([1.0, 0.0, 0.0]),
        Weights(0.25, 0.25, 0.25, 0.25),
        References(),
        1.0,
        options,
        speed=1.0,
        with_rate=with_rate,
        dt=1.0 if horizon else 0.0,
        max_step=10.0 if horizon else None,
        entry_weight=100.0 if horizon else None,
    )


_CHECKED = False


def check_models() -> None:
    """Build both models once per process and check them (``is_dcp(dpp=True)``).

    :class:`~conic_planner.Planner` calls this when it is built; it raises
    :class:`~conic_planner.ModelError` if a model fails its check.
    """
    global _CHECKED
    if not _CHECKED:
        ConeModel(False)
        ConeModel(True)
        _CHECKED = True


#: cvxpy's statuses mapped onto conic_planner's statuses.
_CVXPY_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "inaccurate",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "unbounded",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "user_limit": "max_iterations",
    "solver_error": "solver_error",
}


def solve_with_cvxpy(problem: cp.Problem) -> SolveOutcome:
    """Solve a problem of :meth:`Planner.model` with ``Problem.solve`` (Clarabel):
    the reference route, which the tests compare with the planner's own.

    The host position is the problem's variable named ``"X"``.
    """
    if not isinstance(problem, cp.Problem):
        raise InputError(f"problem must be a cvxpy.Problem, got {type(problem).__name__}")
    X = next((v for v in problem.variables() if v.name() == "X"), None)
    if X is None:
        raise InputError("problem has no variable named 'X': pass one of Planner.model()'s")
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exn:
        return SolveOutcome.failure("solver_error", f"cvxpy raised SolverError: {exn}")
    status = _CVXPY_STATUS.get(problem.status, "solver_error")
    if status != "optimal":
        return SolveOutcome.failure(status, f"cvxpy status {problem.status}")
    stats = problem.solver_stats
    return SolveOutcome(
        status=status,
        X=np.array(X.value),
        objective=float(problem.value),
        iterations=int(stats.num_iters or 0),
        clarabel_time=float(stats.solve_time or 0.0),
    )
