"""The control law that enforces the perspective: a tracking MPC solved by OSQP
(with Clarabel where OSQP stalls).

The planner gives a host position that keeps the threat in front of bright
background (eq. (12)); :meth:`ConePlan.reference` turns it into a moving reference
that keeps the plan's cone coordinates while the threat moves. :class:`TrackingMPC`
turns that reference into accelerations for the host, a double integrator with
speed and acceleration limits (§V: "tie the optimal position to a trajectory …
that considers the flight modes of the aircraft").

Model, per step of ΔT [s] (positions p [m], velocities v [m/s], accelerations a
[m/s²], world frame):

.. math::

    p_{k+1} = p_k + ΔT v_k + \\tfrac{ΔT^2}{2} a_k, \\qquad v_{k+1} = v_k + ΔT a_k.

The QP, over the accelerations and the states (the sparse form: each
constraint touches a few variables, which is what OSQP's sparse factorisation
wants):

.. math::

    \\min \\sum_{k=1}^{N} \\big[w_p \\|p_k - r_k\\|^2 + w_v \\|v_k - \\dot r_k\\|^2\\big]
        + \\sum_{k=0}^{N-1} w_a \\big[\\|a_k\\|^2 + (c - 1)(u^T a_k)^2\\big]

subject to ``|v_{k,i}| ≤ v_max`` (k = 1..N), ``|a_{k,i}| ≤ a_max``, and optionally
``uᵀ p_k ≥ h_min`` (u the world up direction, c the climb weight: climbing costs c
times a lateral acceleration, the paper's flight-mode cost) and ``‖v_k‖₂ ≤ v_max``
through an inscribed polytope. Only the vectors ``q, l, u`` of the QP depend on the
state and the reference, so one ``osqp.OSQP`` is set up per controller and each
call updates them and solves warm-started; where OSQP's ADMM stalls (at its
iteration limit), Clarabel solves that QP. A start the limits cannot hold (faster
than ``v_max``) is not an error: see :meth:`TrackingMPC.solve`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.socp.solvers import clarabel_settings, solve_once
from conic_planner.validation import (
    MAX_ACCEL,
    MAX_COORDINATE,
    MAX_DT,
    MAX_HOST_SPEED,
    MIN_DT,
    as_bool,
    as_in_range,
    as_int,
    as_points,
    as_positive,
    as_vector,
)

__all__ = ["IPM_SETTINGS", "OSQP_SETTINGS", "MPCPlan", "TrackingMPC", "speed_polytope"]

#: OSQP's settings for the tracking QP: tolerances of 10⁻⁷ (absolute and
#: relative), solution polishing on (it makes the active set exact), warm starts,
#: and at most 300 iterations, about as long as Clarabel's whole solve; past that
#: OSQP's ADMM can stall for thousands
#: (a host far from its reference: nearly every speed and acceleration bound
#: active, a degenerate QP), so :data:`IPM_SETTINGS`' Clarabel solves it instead
#: (see :meth:`TrackingMPC.solve`).
OSQP_SETTINGS = {
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "polishing": True,
    "warm_starting": True,
    "max_iter": 300,
    "verbose": False,
}

#: Clarabel's tolerances when it takes over a QP from OSQP: an absolute gap of
#: 10⁻¹⁰ and a relative one of 10⁻¹². The QP's objective is flat in the
#: accelerations (w_a = 0.01) and large where the reference is far (10³–10⁴), so
#: Clarabel's default 10⁻⁸ relative gap leaves accelerations up to 2·10⁻² m/s² off
#: the optimum; at these they are within 2·10⁻⁵ m/s² of a 10⁻¹⁰ OSQP solve, for
#: about 10 % more time.
IPM_SETTINGS = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-12,
    "tol_feas": 1e-10,
    "tol_ktratio": 1e-8,
}

_OSQP_STATUS = {
    "solved": "optimal",
    "solved inaccurate": "inaccurate",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "unbounded",
    "dual infeasible inaccurate": "unbounded",
    "maximum iterations reached": "max_iterations",
    "run time limit reached": "time_limit",
}


def speed_polytope() -> tuple[NDArray[np.float64], float]:
    """``(D, h)``: 26 unit directions (the faces, edges and corners of a cube) and
    the offset ``h`` such that ``{v : D v ≤ h·v_max}`` lies inside the ball
    ``‖v‖ ≤ v_max``.

    A polytope ``{v : dⱼᵀ v ≤ h}`` with unit normals dⱼ whose largest angular gap to
    any direction is α has its vertices at most ``h / cos α`` from the origin, so
    ``h = cos α`` inscribes it. For these 26 directions the deepest gap lies where a
    face, an edge and a corner normal, (0, 0, 1), (0, −1, 1)/√2 and (1, −1, 1)/√3,
    are equally far: ``cos α = 1/√(9 − 2√6 − 2√2) = 0.8865`` (α = 27.6°). The
    constraint is therefore conservative by at most 11.4 % of the speed limit: the
    polytope contains the ball of radius 0.8865 v_max and lies inside that of v_max.
    """
    dirs = [
        np.array([i, j, k], float)
        for i in (-1, 0, 1)
        for j in (-1, 0, 1)
        for k in (-1, 0, 1)
        if (i, j, k) != (0, 0, 0)
    ]
    D = np.array([d / np.linalg.norm(d) for d in dirs])
    return D, _POLYTOPE_OFFSET


# cos of the largest angle from any unit vector to its nearest direction of the 26
# (see speed_polytope): the point (√3 − √2, 1 − √2, 1)·c equidistant from a face,
# an edge and a corner normal.
_POLYTOPE_OFFSET = 1.0 / (9.0 - 2.0 * 6.0**0.5 - 2.0 * 2.0**0.5) ** 0.5


@dataclass(frozen=True)
class MPCPlan:
    """One solve of :class:`TrackingMPC`.

    Attributes:
        status: ``"optimal"``; ``"relaxed_start"`` when the start could not meet
            the limits (a speed above ``max_speed``, or below ``min_altitude``)
            and the bounds were relaxed to what the acceleration limit can reach
            (see :meth:`TrackingMPC.solve`); otherwise the failure of OSQP or,
            where it took over, Clarabel (``"infeasible"``, ``"inaccurate"``,
            ``"max_iterations"``, ``"numerical_error"``, …).
        positions: (N+1, 3) p₀ … p_N [m] (None unless solved).
        velocities: (N+1, 3) v₀ … v_N [m/s].
        accelerations: (N, 3) a₀ … a_{N−1} [m/s²].
        cost: The QP's objective (the sum above) at the solution.
        solve_time: Wall time of the solvers' updates and solves [s].
        iterations: OSQP's iterations, plus Clarabel's when it took over.
        message: Detail for relaxed or failed solves ("" otherwise).
        solver: ``"osqp"``, or ``"clarabel"`` when OSQP reached its iteration
            limit and Clarabel solved the QP (:meth:`TrackingMPC.solve`).
    """

    status: str
    positions: NDArray[np.float64] | None = None
    velocities: NDArray[np.float64] | None = None
    accelerations: NDArray[np.float64] | None = None
    cost: float | None = None
    solve_time: float = 0.0
    iterations: int = 0
    message: str = ""
    solver: str = "osqp"

    @property
    def found(self) -> bool:
        """Whether there are accelerations to apply (optimal or relaxed start)."""
        return self.accelerations is not None

    @property
    def first_accel(self) -> NDArray[np.float64] | None:
        """a₀, the acceleration to apply now [m/s²] (receding horizon)."""
        return None if self.accelerations is None else self.accelerations[0].copy()


class TrackingMPC:
    """The tracking QP of :mod:`conic_planner.tracking.control`, set up once, solved by OSQP
    (Clarabel where OSQP reaches its iteration limit, :meth:`solve`).

    Args:
        dt: ΔT, the step [s], > 0.
        horizon: N, the number of steps, 1 to 1000.
        max_speed: Per-axis speed limit [m/s], > 0.
        max_accel: Per-axis acceleration limit [m/s²], > 0.
        position_weight: w_p [1/m²], ≥ 0.
        velocity_weight: w_v [s²/m²], ≥ 0.
        accel_weight: w_a [s⁴/m²], > 0 (it regularises the QP).
        climb_weight: c ≥ 0: a vertical acceleration costs c times a lateral one
            (the paper's flight-mode cost, §V); 1 is isotropic.
        up: World up direction (default world −Y, image-up for ``R = I``).
        min_altitude: Optional floor on ``uᵀ p_k`` [m] (u the unit up direction).
        speed_norm: Also enforce ``‖v_k‖₂ ≤ max_speed`` through the inscribed
            polytope of :func:`speed_polytope` (at most 11.4 % conservative).

    The variables are ``z = (a₀ … a_{N−1}, v₁ … v_N, p₁ … p_N)`` (9N numbers); the
    QP is ``½ zᵀ P z + qᵀ z`` subject to ``l ≤ A z ≤ u``, the dynamics as its first
    6N rows (equalities). :attr:`P` and :attr:`A` are fixed (scipy CSC matrices).
    """

    def __init__(
        self,
        dt: float,
        horizon: int,
        max_speed: float,
        max_accel: float,
        position_weight: float = 1.0,
        velocity_weight: float = 0.1,
        accel_weight: float = 0.01,
        climb_weight: float = 1.0,
        up: ArrayLike = (0.0, -1.0, 0.0),
        min_altitude: float | None = None,
        speed_norm: bool = False,
    ) -> None:
        self.dt = as_in_range("dt", dt, MIN_DT, MAX_DT, InputError, " s")
        self.horizon = N = as_int("horizon", horizon, 1)
        if N > 1000:
            raise InputError(f"horizon must be at most 1000 steps, got {N}")
        self.max_speed = as_positive("max_speed", max_speed, InputError, MAX_HOST_SPEED)
        self.max_accel = as_positive("max_accel", max_accel, InputError, MAX_ACCEL)
        self.position_weight = as_in_range("position_weight", position_weight, 0.0, 1e9)
        self.velocity_weight = as_in_range("velocity_weight", velocity_weight, 0.0, 1e9)
        self.accel_weight = as_positive("accel_weight", accel_weight, InputError, 1e9)
        self.climb_weight = as_in_range("climb_weight", climb_weight, 0.0, 1e9)
        up = as_vector("up", up)
        if not np.any(up):
            raise InputError("up must be a non-zero direction")
        self.up = up / np.linalg.norm(up)
        self.min_altitude = (
            None
            if min_altitude is None
            else as_in_range("min_altitude", min_altitude, -MAX_COORDINATE, MAX_COORDINATE)
        )
        self.speed_norm = as_bool("speed_norm", speed_norm)
        self._D, self._h = speed_polytope()
        self.P, self.A = self._matrices()
        self._solver = None
        self._ipm = None  # Clarabel's form of the QP (see _interior_point), made once
        self._bounds_for = None  # the bounds of the QP as given (see _bounds)

    def _matrices(self):
        """The QP's fixed ``P`` and ``A`` (scipy CSC): the weights, then the dynamics,
        the velocity and acceleration boxes, the altitude floor and the speed polytope."""
        import scipy.sparse as sp

        N, T = self.horizon, self.dt
        n3 = 3 * N
        I3 = sp.identity(3, format="csc")
        W = np.eye(3) + (self.climb_weight - 1.0) * np.outer(self.up, self.up)
        P = sp.block_diag(
            [
                2.0 * self.accel_weight * sp.kron(sp.identity(N), sp.csc_matrix(W)),
                2.0 * self.velocity_weight * sp.identity(n3),
                2.0 * self.position_weight * sp.identity(n3),
            ],
            format="csc",
        )
        shift = sp.kron(sp.eye(N, k=-1), I3)  # row k picks step k − 1
        eye = sp.identity(n3)
        Z = sp.csc_matrix((n3, n3))
        # v_k − v_{k−1} − ΔT a_{k−1} = 0 and p_k − p_{k−1} − ΔT v_{k−1} − ½ΔT² a_{k−1} = 0
        # (v₀, p₀ enter through the right-hand side of the first step).
        rows = [
            sp.hstack([-T * eye, eye - shift, Z]),
            sp.hstack([-0.5 * T * T * eye, -T * shift, eye - shift]),
            sp.hstack([Z, eye, Z]),  # the velocity box
            sp.hstack([eye, Z, Z]),  # the acceleration box
        ]
        if self.min_altitude is not None:
            rows.append(
                sp.hstack(
                    [
                        sp.csc_matrix((N, n3)),
                        sp.csc_matrix((N, n3)),
                        sp.kron(sp.identity(N), sp.csc_matrix(self.up[None, :])),
                    ]
                )
            )
        if self.speed_norm:
            rows.append(
                sp.hstack(
                    [
                        sp.csc_matrix((26 * N, n3)),
                        sp.kron(sp.identity(N), sp.csc_matrix(self._D)),
                        sp.csc_matrix((26 * N, n3)),
                    ]
                )
            )
        return P, sp.vstack(rows, format="csc")

    # -- the QP ---------------------------------------------------------------------

    def _check(self, position, velocity, reference_positions, reference_velocities):
        p0 = as_vector("position", position, 3, InputError, MAX_COORDINATE)
        v0 = as_vector("velocity", velocity, 3, InputError, MAX_HOST_SPEED)
        N = self.horizon
        r = as_points("reference_positions", reference_positions, 3)
        if r.shape != (N, 3):
            raise InputError(
                f"reference_positions must have shape ({N}, 3) (one per step k = 1..N), "
                f"got {r.shape}"
            )
        if reference_velocities is None:
            rd = np.zeros((N, 3))
        else:
            rd = as_points("reference_velocities", reference_velocities, 3)
            if rd.shape != (N, 3):
                raise InputError(f"reference_velocities must have shape ({N}, 3), got {rd.shape}")
        return p0, v0, r, rd

    def qp(
        self,
        position: ArrayLike,
        velocity: ArrayLike,
        reference_positions: ArrayLike,
        reference_velocities: ArrayLike | None = None,
    ):
        """``(P, q, A, l, u, constant)``: the QP ``½ zᵀPz + qᵀz + constant``,
        ``l ≤ A z ≤ u`` for this state and reference, with the limits as given (no
        relaxation). See :meth:`solve` for the arguments."""
        p0, v0, r, rd = self._check(position, velocity, reference_positions, reference_velocities)
        q, lo, hi, constant, _ = self._vectors(p0, v0, r, rd, relax=False)
        return self.P, q, self.A, lo, hi, constant

    def _vectors(self, p0, v0, r, rd, relax: bool):
        N, T, n3 = self.horizon, self.dt, 3 * self.horizon
        q = np.empty(3 * n3)
        q[:n3] = 0.0
        np.multiply(-2.0 * self.velocity_weight, rd.ravel(), out=q[n3 : 2 * n3])
        np.multiply(-2.0 * self.position_weight, r.ravel(), out=q[2 * n3 :])
        constant = float(
            self.velocity_weight * (rd * rd).sum() + self.position_weight * (r * r).sum()
        )
        # The bounds as given: fixed but for the first step's dynamics rows.
        lo, hi = (b.copy() for b in self._bounds())
        lo[0:3] = hi[0:3] = v0
        lo[n3 : n3 + 3] = hi[n3 : n3 + 3] = p0 + T * v0
        if not relax:
            return q, lo, hi, constant, ""
        # Relaxed to the braking trajectory's values (rows: dynamics 2 × 3N, velocity
        # 3N, acceleration 3N, then the floor N and the speed polytope 26N if any).
        v_brake, p_brake, reasons = self._braking(p0, v0)
        vmax = np.maximum(self.max_speed, np.abs(v_brake) * (1 + 1e-9) + 1e-9).ravel()
        lo[2 * n3 : 3 * n3], hi[2 * n3 : 3 * n3] = -vmax, vmax
        row = 4 * n3
        if self.min_altitude is not None:
            height = p_brake @ self.up
            lo[row : row + N] = np.minimum(self.min_altitude, height - 1e-9 * (1 + np.abs(height)))
            row += N
        if self.speed_norm:
            bound = np.maximum(self._h * self.max_speed, v_brake @ self._D.T * (1 + 1e-9) + 1e-9)
            hi[row : row + 26 * N] = bound.ravel()
        return q, lo, hi, constant, "; ".join(reasons)

    def _bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(l, u)`` of the QP with the limits as given and a zero start, read-only,
        kept while the limits stay the same (the dynamics rows of the first step
        take the state)."""
        key = (self.horizon, self.max_speed, self.max_accel, self.min_altitude, self.speed_norm)
        if self._bounds_for is None or self._bounds_for[0] != key:
            N, n3 = self.horizon, 3 * self.horizon
            zero = np.zeros(n3)
            vmax = np.full(n3, self.max_speed)
            lo = [zero, zero, -vmax, np.full(n3, -self.max_accel)]
            hi = [zero, zero, vmax, np.full(n3, self.max_accel)]
            if self.min_altitude is not None:
                lo.append(np.full(N, self.min_altitude))
                hi.append(np.full(N, np.inf))
            if self.speed_norm:
                lo.append(np.full(26 * N, -np.inf))
                hi.append(np.full(26 * N, self._h * self.max_speed))
            bounds = (np.concatenate(lo), np.concatenate(hi))
            for b in bounds:
                b.setflags(write=False)
            self._bounds_for = (key, bounds)
        return self._bounds_for[1]

    def _braking(self, p0, v0):
        """``(v, p, reasons)``: the velocities and positions (N, 3) of the braking
        trajectory, and why the limits were relaxed.

        Used only when the QP with the limits as given is infeasible. Braking:
        each axis moves its velocity, as fast as ``max_accel`` allows, towards
        ``s = v₀ · min(1, ρ v_max/‖v₀‖)`` (ρ = 1, or the polytope's 0.8865 with
        ``speed_norm``), the largest admissible velocity in v₀'s direction, and
        then holds it. The bounds are relaxed to that trajectory's values, so it
        satisfies all of them and the relaxed QP is feasible; where its path lies
        below ``min_altitude``, the floor follows the path.
        """
        N, T = self.horizon, self.dt
        limit = self.max_speed * (self._h if self.speed_norm else 1.0)
        speed = float(np.linalg.norm(v0))
        target = v0 * min(1.0, limit / speed) if speed > 0 else v0
        v, p = v0.copy(), p0.copy()
        vs, ps = np.empty((N, 3)), np.empty((N, 3))
        for k in range(N):
            a = np.clip((target - v) / T, -self.max_accel, self.max_accel)
            p = p + T * v + 0.5 * T * T * a
            v = v + T * a
            vs[k], ps[k] = v, p
        reasons = ["the limits cannot all hold from this start"]
        if np.any(np.abs(v0) > self.max_speed) or (
            self.speed_norm and np.any(self._D @ v0 > self._h * self.max_speed)
        ):
            reasons.append(
                f"its velocity {np.round(v0, 3).tolist()} m/s exceeds the speed limit "
                f"{self.max_speed:g} m/s: the bounds follow a braking trajectory "
                f"(a_max = {self.max_accel:g} m/s²) until the limit holds"
            )
        if self.min_altitude is not None and np.any(ps @ self.up < self.min_altitude):
            reasons.append(
                f"below min_altitude {self.min_altitude:g} m the floor follows the braking path"
            )
        return vs, ps, reasons

    def problem(
        self,
        position: ArrayLike,
        velocity: ArrayLike,
        reference_positions: ArrayLike,
        reference_velocities: ArrayLike | None = None,
    ):
        """The same QP as a ``qpsolvers.Problem`` (the dynamics as ``A_eq z = b``,
        the limits as ``G z ≤ h``): the reference route,
        ``qpsolvers.solve_problem(problem, solver="osqp")``."""
        import qpsolvers
        import scipy.sparse as sp

        P, q, A, lo, hi, _ = self.qp(position, velocity, reference_positions, reference_velocities)
        n_eq = 6 * self.horizon
        ineq = A[n_eq:]
        G = sp.vstack([ineq, -ineq], format="csc")
        h = np.concatenate([hi[n_eq:], -lo[n_eq:]])
        keep = np.isfinite(h)
        return qpsolvers.Problem(P, q, G[keep], h[keep], A[:n_eq], lo[:n_eq])

    # -- the fast path --------------------------------------------------------------

    def solve(
        self,
        position: ArrayLike,
        velocity: ArrayLike,
        reference_positions: ArrayLike,
        reference_velocities: ArrayLike | None = None,
    ) -> MPCPlan:
        """Accelerations that track the reference from the current state.

        Args:
            position: p₀, the host's position now [m].
            velocity: v₀, its velocity now [m/s].
            reference_positions: (N, 3) r₁ … r_N [m], one per step k = 1..N.
            reference_velocities: (N, 3) ṙ₁ … ṙ_N [m/s] (default zero).

        Returns:
            An :class:`MPCPlan`. A start from which the limits cannot all hold
            (OSQP finds the QP infeasible: faster than ``max_speed`` by more than
            ``max_accel`` can shed, or falling below ``min_altitude``) is not an
            error: the QP is solved again with the bounds relaxed to a braking
            trajectory's values (see :meth:`_braking`), and the status is
            ``"relaxed_start"``. Other failures are statuses.

        OSQP solves the QP, warm-started from the last call. Where it reaches its
        iteration limit (``OSQP_SETTINGS["max_iter"]``) Clarabel, an interior-point
        method, whose iterations do not depend on the QP's conditioning, solves it
        from scratch to :data:`IPM_SETTINGS` (``plan.solver == "clarabel"``); so
        does it where OSQP stops "solved inaccurate" (its tolerances met only 10×
        looser, which it checks when it stops at that limit).
        """
        p0, v0, r, rd = self._check(position, velocity, reference_positions, reference_velocities)
        plan = self._solve(p0, v0, r, rd, relax=False)
        if plan.status == "infeasible":
            again = self._solve(p0, v0, r, rd, relax=True)
            plan = replace(again, solve_time=again.solve_time + plan.solve_time)
        return plan

    def _solve(self, p0, v0, r, rd, relax: bool) -> MPCPlan:
        q, lo, hi, constant, reasons = self._vectors(p0, v0, r, rd, relax)
        t0 = time.perf_counter()
        try:
            if self._solver is None:
                import osqp

                self._solver = osqp.OSQP()
                self._solver.setup(self.P, q, self.A, lo, hi, **OSQP_SETTINGS)
            else:
                self._solver.update(q=q, l=lo, u=hi)
            res = self._solver.solve(raise_error=False)  # failures are statuses
        except Exception as exn:  # reported in the status, never raised
            self._solver = None
            return MPCPlan(
                "solver_error",
                solve_time=time.perf_counter() - t0,
                message=f"OSQP raised {type(exn).__name__}: {exn}",
            )
        status = _OSQP_STATUS.get(str(res.info.status), "solver_error")
        x, iterations, solver = res.x, int(res.info.iter), "osqp"
        detail = f"OSQP status {res.info.status}"
        if status in ("max_iterations", "inaccurate"):
            x, status, detail, more = self._interior_point(q, lo, hi)
            iterations, solver = iterations + more, "clarabel"
        elapsed = time.perf_counter() - t0
        if status != "optimal" or x is None or not np.isfinite(x).all():
            return MPCPlan(
                status if status != "optimal" else "numerical_error",
                solve_time=elapsed,
                iterations=iterations,
                message=detail + (f"; {reasons}" if reasons else ""),
                solver=solver,
            )
        N = self.horizon
        z = np.asarray(x, dtype=float)
        acc = z[: 3 * N].reshape(N, 3).copy()
        vel, pos = np.empty((N + 1, 3)), np.empty((N + 1, 3))
        vel[0], vel[1:] = v0, z[3 * N : 6 * N].reshape(N, 3)
        pos[0], pos[1:] = p0, z[6 * N :].reshape(N, 3)
        cost = float(0.5 * z @ (self.P @ z) + q @ z + constant)
        for arr in (pos, vel, acc):
            arr.setflags(write=False)
        return MPCPlan(
            "relaxed_start" if relax else "optimal",
            pos,
            vel,
            acc,
            cost,
            elapsed,
            iterations,
            reasons,
            solver,
        )

    def _interior_point(self, q, lo, hi):
        """``(x, status, detail, iterations)``: the QP solved by Clarabel to
        :data:`IPM_SETTINGS`: the dynamics ``A_eq z = b`` in Clarabel's zero cone,
        the finite bounds of the other rows as ``A_i z ≤ u_i`` and ``−A_i z ≤ −l_i``
        in its nonnegative cone. Failures are statuses."""
        import clarabel
        import scipy.sparse as sp

        n_eq = 6 * self.horizon
        upper, lower = np.isfinite(hi[n_eq:]), np.isfinite(lo[n_eq:])
        key = (upper.tobytes(), lower.tobytes())  # which bounds are finite: fixed in practice
        if self._ipm is None or self._ipm[0] != key:
            ineq = self.A[n_eq:]
            A = sp.vstack([self.A[:n_eq], ineq[upper], -ineq[lower]], format="csc")
            self._ipm = (key, sp.triu(self.P, format="csc"), A)
        _, P, A = self._ipm
        b = np.concatenate([lo[:n_eq], hi[n_eq:][upper], -lo[n_eq:][lower]])
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(A.shape[0] - n_eq)]
        sol, status, message, _ = solve_once(q, A, b, cones, clarabel_settings(**IPM_SETTINGS), P)
        if sol is None:
            return None, status, message, 0
        detail = (
            f"OSQP stopped at its limit of {OSQP_SETTINGS['max_iter']} iterations; "
            f"Clarabel status {sol.status}"
        )
        return np.asarray(sol.x, dtype=float), status, detail, int(sol.iterations)
