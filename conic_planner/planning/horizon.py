"""Keeping the perspective over time: one SOCP per cone over a horizon (§III.E, §V).

The paper plans one position ΔT ahead; §V asks for "an actual trajectory" that
respects the host's limits. :meth:`Planner.plan_horizon` plans ``steps`` positions
``X_1 … X_N``, one per ΔT, for each background region: step k has the apex
``X̂t,k = Xt + k ΔT vt`` and the cone ``cone_k`` of the same region (the same world
ellipse) seen through it. Per cone it solves

.. math::

    \\min\\; &\\frac1N \\sum_{k=1}^N \\Big[\\frac{w_1}{d_{ref}} \\|X_k - X_{k-1}\\|
        + w_2 J_{robust,k}(X_k) + w_3 J_{rate,k}(X_k) + w_4 J_{vis}\\Big]
        + \\frac{w_e}{d_{ref}} \\sum_{k=1}^N s_k \\\\
    \\text{s.t.}\\; &\\|X_k - X_{k-1}\\| \\le v_{max} ΔT, \\quad
        \\|H_k (X_k - \\hat X_{t,k})\\| \\le -n^T (X_k - \\hat X_{t,k}) + s_k, \\quad
        s_k \\ge 0, \\quad n^T (X_k - \\hat X_{t,k}) \\le -σ,

with ``X_0`` the host, every term normalised as eq. (13), ``J_rate,k`` eq. (11)
with ``Xt + (k−1) ΔT vt`` as the current threat (so that step 1 is
:meth:`Planner.plan`'s term) and φ from the current optical axis, and the cone
membership softened by a slack ``s_k`` [m] priced by ``entry_weight`` (w_e): the
plan enters its cone as soon as the speed limit allows and stays in it. The
stand-off stays hard.

The problem is written in Clarabel's standard form (centred on the host, lengths
scaled by ``L``), like the single-cone model of :mod:`conic_planner.socp.solvers`, and
under the planner's options (the flight cost, the cross-section clearance, an
uncertain apex) like :func:`conic_planner.planning.extended.solve_extended`;
:func:`horizon_problem` writes the same problem in cvxpy, which checks it (DCP)
the first time each structure is solved and which the tests solve as the
reference.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError, ModelError
from conic_planner.geometry.cone import ConeBatch, EllipticCone
from conic_planner.model.costs import References, Weights

__all__ = ["DEFAULT_ENTRY_WEIGHT", "HorizonPlan", "HorizonResult", "horizon_problem"]

#: Default price w_e of the cone slack (per d_ref of slack, like proximity's w1):
#: far above the other terms' gradients (w1 ≤ 1, and robustness and rate change by
#: well under 1 per d_ref along a cone), so that no plan stays out of its cone to
#: save cost elsewhere.
DEFAULT_ENTRY_WEIGHT = 100.0


@dataclass(frozen=True)
class HorizonPlan:
    """The horizon plan for one background region.

    Attributes:
        index: 0-based position of the ellipse in the input list.
        status: ``"optimal"``, ``"unbounded"``, or a failure (as :class:`ConePlan`).
        positions: (steps, 3) X_1 … X_N [m], one per ΔT (None unless optimal).
        cost: The objective above at the positions, evaluated in NumPy.
        entry_step: The first step k (1-based) whose position lies in its cone
            (``cone_k.margin ≥ −margin_tolerance``), or None if none does.
        slacks: (steps,) s_k [m], how far each position is from its cone (0 inside).
        cones: cone_1 … cone_N of this region (eq. (12), apex X̂t,k).
        dt: ΔT [s].
        threat: Xt [m] and ``threat_velocity`` vt [m/s], for :meth:`reference`.
        host: X_0 [m].
        clarabel_time: Time inside Clarabel [s]; ``iterations`` its iterations.
        message: Why there is no plan ("" when optimal).
    """

    index: int
    status: str
    cones: tuple[EllipticCone, ...] = field(repr=False)
    dt: float
    threat: NDArray[np.float64] = field(repr=False)
    threat_velocity: NDArray[np.float64] = field(repr=False)
    host: NDArray[np.float64] = field(repr=False)
    positions: NDArray[np.float64] | None = None
    cost: float | None = None
    entry_step: int | None = None
    slacks: NDArray[np.float64] | None = None
    clarabel_time: float = 0.0
    iterations: int = 0
    message: str = ""

    @property
    def found(self) -> bool:
        """True when the region has a plan (``status == "optimal"``)."""
        return self.status == "optimal"

    def reference(
        self,
        times: ArrayLike,
        threat: ArrayLike | None = None,
        threat_velocity: ArrayLike | None = None,
        elapsed: float = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(positions, velocities)`` (n, 3) of the plan at ``times`` [s], counted
        from ``elapsed`` seconds after the plan was made (default 0: from then).

        Within the horizon the plan is followed piecewise linearly through
        ``X_0 = host, X_1, …, X_N`` at ``0, ΔT, …, NΔT`` after planning (the
        velocity is each segment's); beyond it the last position's cone
        coordinates (u*, v*) are kept while the apex moves with the threat, as
        :meth:`ConePlan.reference`.

        With ``threat`` and ``threat_velocity`` (a newer estimate of the threat's
        position [m] and velocity [m/s], holding at ``elapsed``, e.g. the filter's
        at this step), every step is re-anchored on it, as
        :meth:`ConePlan.reference` re-anchors its one position: ``X_k`` keeps its
        background point ``X_ell(u_k)`` and ``v_k`` (eq. (7)) in ``cone_k`` while
        its apex becomes ``threat + (kΔT − elapsed) · threat_velocity``, the new
        estimate's prediction for that step. ``X_0`` stays the host.
        """
        from conic_planner.validation import as_in_range

        if not self.found:
            raise InputError(f"this horizon plan has no positions (status {self.status!r})")
        t = _times(times)
        elapsed = as_in_range("elapsed", elapsed, 0.0, np.inf, InputError, " s (since planning)")
        held = _newer_estimate(threat, threat_velocity)
        tau = t + elapsed  # since planning
        N = len(self.positions)
        knots = np.arange(N + 1) * self.dt
        if held is None:
            path = np.vstack([self.host, self.positions])
        else:
            x_ell, v = self._coordinates
            apex = held[0][None, :] + (knots[1:] - elapsed)[:, None] * held[1][None, :]
            path = np.vstack([self.host, apex + v[:, None] * (x_ell - apex)])
        pos = np.empty((len(t), 3))
        vel = np.empty((len(t), 3))
        within = tau <= knots[-1]
        seg = np.clip(np.searchsorted(knots, tau[within], side="right") - 1, 0, N - 1)
        frac = (tau[within] - knots[seg]) / self.dt
        pos[within] = path[seg] + frac[:, None] * (path[seg + 1] - path[seg])
        vel[within] = (path[seg + 1] - path[seg]) / self.dt
        if np.any(~within):
            if held is None:
                p, w = _cone_reference(
                    self.cones[-1],
                    self.positions[-1],
                    self.threat,
                    self.threat_velocity,
                    tau[~within],
                )
            else:
                x_ell, v = self._coordinates
                p, w = _held_reference(x_ell[-1], v[-1], *held, tau[~within] - elapsed)
            pos[~within], vel[~within] = p, w
        return pos, vel

    @cached_property
    def _coordinates(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(X_ell(u_k), v_k)`` of every step's position in its cone, eq. (7):
        (steps, 3) and (steps,)."""
        pairs = [_background_point(c, x) for c, x in zip(self.cones, self.positions, strict=True)]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@dataclass(frozen=True)
class HorizonResult:
    """Every region's horizon plan and the cheapest.

    Attributes:
        plans: One :class:`HorizonPlan` per ellipse, in input order.
        best_index: Index of the cheapest optimal plan, or None.
        status: ``"optimal"``, ``"no_ellipses"`` or ``"no_usable_cone"``.
        message: Why there is no best plan ("" when there is one).
        wall_time: Wall time of the call [s].
    """

    plans: tuple[HorizonPlan, ...]
    best_index: int | None
    status: str
    message: str
    wall_time: float

    @property
    def best(self) -> HorizonPlan | None:
        """The selected plan, or None."""
        return None if self.best_index is None else self.plans[self.best_index]


def _times(times) -> NDArray[np.float64]:
    """``times`` [s] as a finite 1-D array ≥ 0, or :class:`InputError`."""
    from conic_planner.validation import as_points

    if type(times) is np.ndarray and times.ndim == 1 and times.dtype.kind == "f":
        t = times.astype(float)  # the loop's case: one finite, non-negative check
        if np.isfinite(t).all() and not (t < 0).any():
            return t
    if isinstance(times, str | bytes) or times is None:
        raise InputError(f"times must be numbers of seconds ≥ 0, got {times!r}")
    try:
        arr = np.atleast_1d(np.asarray(times))
    except (TypeError, ValueError) as exn:
        raise InputError(f"times must be numbers of seconds ≥ 0, got {times!r}") from exn
    if arr.ndim != 1:
        raise InputError(f"times must be a number or a 1-D sequence, got shape {arr.shape}")
    t = as_points("times", arr[:, None], 1).ravel()
    if np.any(t < 0):
        raise InputError("times must be ≥ 0 s (measured from now)")
    return t


def _newer_estimate(threat, threat_velocity):
    """``(threat, threat_velocity)`` validated (3-vectors [m], [m/s]) for a plan's
    ``reference`` to re-anchor on, or None when neither is given (the plan's own
    estimate); :class:`InputError` for one without the other."""
    from conic_planner.validation import MAX_COORDINATE, as_vector

    if threat is None and threat_velocity is None:
        return None
    if threat is None or threat_velocity is None:
        raise InputError(
            "give both threat and threat_velocity (a newer estimate of the threat), "
            "or neither (the plan's own)"
        )
    return (
        as_vector("threat", threat, 3, InputError, MAX_COORDINATE),
        as_vector("threat_velocity", threat_velocity, 3, InputError, 1e4),
    )


def _cone_reference(cone, position, threat, velocity, t):
    """Eq. (7)'s coordinates (u*, v*) of ``position`` in ``cone`` kept while the apex
    moves as ``Xt + t vt`` (:func:`_held_reference`)."""
    return _held_reference(*_background_point(cone, position), threat, velocity, t)


def _background_point(cone, position) -> tuple[NDArray[np.float64], float]:
    """``(X_ell(u*), v*)``: eq. (7)'s coordinates of ``position`` in ``cone``, with
    u* as the point of the background plane it puts behind the apex."""
    u, v = cone.coordinates(position)
    return cone.center + cone.directrix @ u, float(v)


def _held_reference(x_ell, v, threat, velocity, t):
    """``r(t) = X̂t(t) + v (x_ell − X̂t(t))`` with ``X̂t(t) = threat + t velocity``, and
    ``ṙ = (1 − v) velocity`` (n, 3 each): the background point ``x_ell`` held
    behind a threat moving at constant velocity (trusted arrays)."""
    pos = threat[None, :] + t[:, None] * velocity[None, :]
    pos += v * (x_ell[None, :] - pos)
    vel = np.empty_like(pos)
    vel[:] = (1.0 - v) * velocity
    return pos, vel


# -- the standard form ------------------------------------------------------------------


def _layout(steps: int, with_rate: bool):
    """Variable and row offsets: per step k the variables ``(Y_k, t_k, s_k[, r_k,
    ρ_k])`` and the rows (speed ≥ 0, slack ≥ 0, stand-off ≥ 0 | move SOC 4 | cone
    SOC 3 | [threat SOC 4 | hyperbolic SOC 3])."""
    nb = 7 if with_rate else 5
    nonneg = 3 * steps
    socs = [4, 3] + ([4, 3] if with_rate else [])
    per_soc = sum(socs)
    return nb, nonneg, socs, per_soc


def _assemble(
    steps,
    with_rate,
    apexes,
    cones,
    host,
    threat,
    velocity,
    dt,
    speed,
    max_speed,
    weights,
    refs,
    min_standoff,
    entry_weight,
    L,
    H=None,
):
    """Dense ``(q, A, b, constant)`` of the standard form (inputs trusted); the
    objective is ``qᵀx + constant``. Every step's block is filled at once. ``H``:
    the cones' SOC matrices stacked (N, 2, 3), if the caller has them."""
    nb, nonneg, _, per_soc = _layout(steps, with_rate)
    N = steps
    n_vec = cones[0].normal
    lam = cones[0].background_range
    radius = cones[0].equivalent_radius
    vis = (refs.I_ref - cones[0].intensity) / refs.I_ref
    if H is None:
        H = np.array([c.soc_matrix for c in cones])  # (N, 2, 3)
    D = np.array([c.plane_distance for c in cones])  # (N,)
    Ak = (np.asarray(apexes) - host) / L  # the apexes, scaled (N, 3)
    nA = Ak @ n_vec
    I3 = np.eye(3)
    # Per step k, the variables (Y_k, t_k, s_k[, r_k, ρ_k]) and the rows of _layout.
    nn = np.zeros((N, 3, nb))
    nn[:, 0, 3] = 1.0  # t_k ≤ v_max ΔT / L
    nn[:, 1, 4] = -1.0  # s_k ≥ 0
    nn[:, 2, 0:3] = n_vec  # nᵀ(Y_k − A_k) ≤ −σ/L
    so = np.zeros((N, per_soc, nb))
    so[:, 0, 3] = -1.0  # ‖Y_k − Y_{k−1}‖ ≤ t_k
    so[:, 1:4, 0:3] = -I3
    so[:, 4, 0:3], so[:, 4, 4] = n_vec, -1.0  # ‖H_k (Y_k − A_k)‖ ≤ −nᵀ(Y_k − A_k) + s_k
    so[:, 5:7, 0:3] = -H
    b_nn = np.column_stack([np.full(N, max_speed * dt / L), np.zeros(N), nA - min_standoff / L])
    b_so = np.zeros((N, per_soc))
    b_so[:, 4] = nA
    b_so[:, 5:7] = -np.einsum("kij,kj->ki", H, Ak)
    q = np.zeros((N, nb))
    q[:, 3] = weights.proximity / refs.d_ref * L / N
    q[:, 4] = entry_weight / refs.d_ref * L
    g = weights.robustness * radius / (refs.r_ref * D) * L / N  # (N,)
    q[:, 0:3] = g[:, None] * n_vec
    constant = float(np.sum(weights.robustness - g * nA + weights.visibility * vis) / N)
    if with_rate:
        kappa = L / lam
        # Xt + (k−1)ΔT vt for the 1-based step k, scaled.
        B = (threat + dt * np.arange(N)[:, None] * velocity - host) / L
        so[:, 7, 5] = -1.0  # ‖Y_k − B_k‖ ≤ r_k
        so[:, 8:11, 0:3] = -I3
        so[:, 11, 5], so[:, 11, 6] = kappa, -1.0  # ρ_k (1 − κ r_k) ≥ 1
        so[:, 13, 5], so[:, 13, 6] = -kappa, -1.0
        b_so[:, 8:11] = -B
        b_so[:, 11:14] = (1.0, 2.0, -1.0)
        q[:, 6] = weights.rate * speed / refs.v_ref / N
    m, n = nonneg + per_soc * N, nb * N
    A = np.zeros((m, n))
    k = np.arange(N)
    A[:nonneg].reshape(N, 3, N, nb)[k, :, k, :] = nn
    blocks = A[nonneg:].reshape(N, per_soc, N, nb)
    blocks[k, :, k, :] = so
    blocks[k[1:], 1:4, k[:-1], 0:3] = I3  # + Y_{k−1} in the move of step k
    b = np.concatenate([b_nn.ravel(), b_so.ravel()])
    return q.ravel(), A, b, constant


class HorizonSolver:
    """One Clarabel solver for the horizon SOCP of a given structure (steps, rate
    term), set up once and updated in place. Not thread-safe.

    Its default settings are the planner's with iterative refinement off: on this
    larger problem refinement costs a third of Clarabel's time, and the tests
    (tests/test_horizon.py) hold the same bounds without it.
    """

    def __init__(self, steps: int, with_rate: bool, settings=None):
        from conic_planner.socp.solvers import clarabel_settings

        self.steps, self.with_rate = steps, with_rate
        if settings is None:
            settings = clarabel_settings(iterative_refinement_enable=False)
        self.settings = settings
        nb, nonneg, _, per_soc = _layout(steps, with_rate)
        self.shape = (nonneg + per_soc * steps, nb * steps)
        self._mask = None
        self._solver = None

    def solve(self, q, A, b):
        import clarabel
        import scipy.sparse as sp

        from conic_planner.socp.solvers import CLARABEL_STATUS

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
                _, nonneg, socs, _ = _layout(self.steps, self.with_rate)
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
        status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
        x = np.array(sol.x) if status == "optimal" else None
        return status, x, int(sol.iterations), elapsed, "" if x is not None else str(sol.status)


_CHECKED: set[tuple[int, bool]] = set()


def check_horizon_model(steps: int, with_rate: bool) -> None:
    """Check the cvxpy form of the horizon problem (:func:`horizon_problem`) for DCP
    once per structure, on unit data; :class:`~conic_planner.ModelError` if not."""
    key = (steps, with_rate)
    if key in _CHECKED:
        return
    problem = horizon_problem(
        _unit_cones(steps),
        np.zeros(3),
        np.array([0.0, 0.0, 10.0]),
        np.array([1.0, 0.0, 0.0]) if with_rate else np.zeros(3),
        1.0,
        1.0,
        10.0,
        Weights(0.25, 0.25, 0.25, 0.25),
        References(),
        1.0,
        DEFAULT_ENTRY_WEIGHT,
    )[0]
    if not problem.is_dcp():
        raise ModelError("internal error: the horizon model is not DCP; please report this bug")
    _CHECKED.add(key)


def _unit_cones(steps):
    from conic_planner.geometry.camera import Camera
    from conic_planner.geometry.ellipse import Ellipse

    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0)
    e = Ellipse(128, 128, 20, 10, 0, 255)
    return [
        ConeBatch.build(cam, [e], 100.0, [0.0, 0.0, 10.0 + 0.1 * k]).cones[0]
        for k in range(1, steps + 1)
    ]


def horizon_problem(
    cones,
    host,
    threat,
    threat_velocity,
    dt,
    max_speed_dt,
    background_range,
    weights,
    refs,
    min_standoff,
    entry_weight,
    options=None,
):
    """The horizon SOCP of one region written in cvxpy, constants and all:
    ``(problem, X, s)`` with ``X`` (steps, 3) the positions and ``s`` the slacks.

    ``max_speed_dt`` is ``v_max ΔT`` [m]. The reference route of
    :meth:`Planner.plan_horizon` (the tests solve it and compare), and the form
    cvxpy checks for DCP. With ``options``
    (:class:`~conic_planner.planning.extended.ExtendedOptions`) each step's move is priced
    by the flight cost, its robustness is the cross-section clearance, and with an
    uncertain apex each step must also meet the robust condition, softened by the
    same slack: ``(margin_k(X_k) + s_k)/D_k ≥ R_k (t_k + 1 + ε_k) + R_k ε_k (1 + ε_k)/(t_k − ε_k)``
    (``t_k > ε_k`` hard); :meth:`Planner.plan_horizon` solves the same model in
    Clarabel's standard form (:func:`_extended_rows`).
    """
    import cvxpy as cp

    N = len(cones)
    X = cp.Variable((N, 3), name="X")
    s = cp.Variable(N, nonneg=True, name="slack")
    prev = [host] + [X[k - 1] for k in range(1, N)]
    moves = [cp.norm(X[k] - prev[k], 2) for k in range(N)]
    speed = float(np.linalg.norm(np.cross(cones[0].normal, threat_velocity)))
    lam = background_range
    terms = []
    cons = [s >= 0]
    fc = None if options is None else options.flight_cost
    if fc is not None and fc.isotropic:
        fc = None
    unc = None if options is None else options.uncertainty
    cross = options is not None and options.robustness == "cross_section"
    for k, c in enumerate(cones):
        y = X[k] - c.apex
        cons += [
            moves[k] <= max_speed_dt,
            cp.norm(c.soc_matrix @ y, 2) <= -(c.normal @ y) + s[k],
            c.normal @ y <= -min_standoff,
        ]
        v = (c.normal @ y) / c.plane_distance
        distance = moves[k]
        if fc is not None:
            up = np.asarray(fc.up)
            move = X[k] - prev[k]
            z = cp.Variable(name=f"z{k}")  # the vertical epigraph
            cons += [z >= fc.climb * (up @ move), z >= -fc.descend * (up @ move)]
            lateral = fc.lateral * (np.eye(3) - np.outer(up, up)) @ move
            distance = cp.norm(cp.hstack([lateral, cp.reshape(z, (1,), order="C")]))
        if cross or unc is not None:
            from conic_planner.planning.extended import ConeGeometry, robust_bound

            geometry = ConeGeometry.of(c)
            margin = -(c.normal @ y) - cp.norm(c.soc_matrix @ y)  # the cone's margin [m]
        if cross:
            robust = (refs.r_ref - geometry.b_min * margin / geometry.D) / refs.r_ref
        else:
            robust = (refs.r_ref + c.equivalent_radius * v) / refs.r_ref
        if unc is not None:
            R, eps = robust_bound(geometry, unc, c.normal)
            t = -v
            rhs = R * (t + 1.0 + eps)
            if eps > 0.0:
                rhs = rhs + R * eps * (1.0 + eps) * cp.inv_pos(t - eps)
            cons.append((margin + s[k]) / geometry.D >= rhs)
        term = (
            weights.proximity / refs.d_ref * distance
            + weights.robustness * robust
            + weights.visibility * (refs.I_ref - c.intensity) / refs.I_ref
        )
        if weights.rate * speed > 0:
            current = threat + k * dt * threat_velocity
            ratio = cp.inv_pos(1 - cp.norm(X[k] - current, 2) / lam)
            term = term + weights.rate * speed / refs.v_ref * ratio
        terms.append(term)
    objective = sum(terms) / N + entry_weight / refs.d_ref * cp.sum(s)
    return cp.Problem(cp.Minimize(objective), cons), X, s


def numpy_horizon_cost(
    positions, slacks, cones, host, threat, threat_velocity, dt, weights, refs, entry_weight
) -> float:
    """The horizon objective at ``positions`` (NumPy): the plan's reported cost,
    each step's terms by the planner's own scalar evaluation of eq. (13)."""
    from conic_planner.geometry.kernels import cost_term_values, cross_speed
    from conic_planner.model.costs import present_terms, total_of

    N = len(cones)
    speed = cross_speed(cones[0].normal, threat_velocity)
    apexes = np.array([c.apex for c in cones])
    axial = ((positions - apexes) @ cones[0].normal) / np.array([c.plane_distance for c in cones])
    X = positions.tolist()
    prev = [host.tolist(), *X[:-1]]
    current = (threat + dt * np.arange(N)[:, None] * threat_velocity).tolist()
    present = present_terms(weights)  # the weights taken apart once, not per step
    total = 0.0
    for k, c in enumerate(cones):
        terms = cost_term_values(
            X[k],
            prev[k],
            current[k],
            float(axial[k]),
            c.equivalent_radius,
            c.intensity,
            c.background_range,
            speed,
            refs,
        )
        total += total_of(present, terms)
    return total / N + entry_weight / refs.d_ref * float(np.sum(slacks))


def solve_horizon(
    planner,
    regions,
    host,
    threat,
    velocity,
    dt,
    steps,
    max_speed,
    entry_weight,
    t_start,
    options=None,
) -> HorizonResult:
    """Every region's horizon SOCP (see the module docstring); inputs validated by
    :meth:`Planner.plan_horizon`. ``regions[i]`` holds region i's cones of steps
    1 … N, or ``(status, message)`` for a region without a plan."""
    from conic_planner.geometry.kernels import cross_speed
    from conic_planner.model.costs import rate_term_present
    from conic_planner.planning.results import select_best_of

    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    plans = []
    speed = with_rate = None
    for i, cones in enumerate(regions):
        if isinstance(cones[0], str):
            status, message = cones
            plans.append(_no_plan(i, status, message, dt, threat, velocity, host))
            continue
        if speed is None:
            speed = cross_speed(cones[0].normal, velocity)  # ‖vt‖ sin φ, the current axis
            with_rate = rate_term_present(weights, speed)
            check_horizon_model(steps, with_rate)
        if options is not None and not options.default:
            plan = _solve_extended_horizon(
                planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
            )
            plans.append(plan)
            continue
        apexes = [c.apex for c in cones]
        apexes_arr = np.array(apexes)
        soc_stack = np.array([c.soc_matrix for c in cones])  # (N, 2, 3)
        L = max(float(np.linalg.norm(host - apexes[0])), sigma, 1.0)
        q, A, b, _ = _assemble(
            steps,
            with_rate,
            apexes,
            cones,
            host,
            threat,
            velocity,
            dt,
            speed,
            max_speed,
            weights,
            refs,
            sigma,
            entry_weight,
            L,
            soc_stack,
        )
        scale = float(np.max(np.abs(q))) or 1.0
        solver = planner._horizon_solver(steps, with_rate)
        status, x, iterations, elapsed, why = solver.solve(q / scale, A, b)
        common = dict(
            cones=cones,
            dt=dt,
            threat=threat,
            threat_velocity=velocity,
            host=host,
            clarabel_time=elapsed,
            iterations=iterations,
        )
        if x is None:
            message = f"no plan for this region: Clarabel status {why or status}"
            plans.append(HorizonPlan(i, status, message=message, **common))
            continue
        nb = _layout(steps, with_rate)[0]
        Y = x.reshape(steps, nb)
        positions = host + L * Y[:, 0:3]
        Ys = positions - apexes_arr
        # EllipticCone.margin of every step at once: −nᵀY − ‖H Y‖.
        margins = -(Ys @ cones[0].normal) - np.linalg.norm(
            np.einsum("kij,kj->ki", soc_stack, Ys), axis=1
        )
        slacks = np.maximum(-margins, 0.0)
        inside = margins >= -1e-7 * (1.0 + np.linalg.norm(Ys, axis=1))  # margin_tolerance
        slacks[inside] = 0.0
        cost = numpy_horizon_cost(
            positions, slacks, cones, host, threat, velocity, dt, weights, refs, entry_weight
        )
        if not np.isfinite(cost):
            plans.append(
                HorizonPlan(i, "numerical_error", message="the cost is not finite", **common)
            )
            continue
        positions.setflags(write=False)
        entry = int(np.argmax(inside)) + 1 if inside.any() else None
        plans.append(
            HorizonPlan(
                i,
                "optimal",
                positions=positions,
                cost=cost,
                entry_step=entry,
                slacks=slacks,
                **common,
            )
        )
    best_index, status, message = select_best_of(plans)
    return HorizonResult(tuple(plans), best_index, status, message, time.perf_counter() - t_start)


def _no_plan(i, status, message, dt, threat, velocity, host) -> HorizonPlan:
    return HorizonPlan(
        i,
        status,
        cones=(),
        dt=dt,
        threat=threat,
        threat_velocity=velocity,
        host=host,
        message=message,
    )


_CHECKED_EXTENDED: set[tuple] = set()


def _check_extended_model(key, cones, host, threat, velocity, dt, max_speed, planner, options):
    """Check :func:`horizon_problem` with ``options`` for DCP once per structure
    ``key`` (the steps and the variables :func:`_extended_rows` laid out), on this
    call's data; :class:`~conic_planner.ModelError` if not."""
    if key in _CHECKED_EXTENDED:
        return
    problem = horizon_problem(
        cones,
        host,
        threat,
        velocity,
        dt,
        max_speed * dt,
        cones[0].background_range,
        planner.weights,
        planner.refs,
        planner.min_standoff,
        DEFAULT_ENTRY_WEIGHT,
        options,
    )[0]
    if not problem.is_dcp():
        raise ModelError("internal error: the horizon model is not DCP; please report this bug")
    _CHECKED_EXTENDED.add(key)


def _extended_rows(
    cones, host, threat, velocity, dt, max_speed, weights, refs, sigma, entry_weight, options
):
    """:func:`horizon_problem`'s model under ``options`` in Clarabel's standard form
    (inputs trusted): ``(q, A, b, cones, L, names)`` with ``b − A x ∈ cones``, the
    objective ``qᵀx`` up to a constant, and per step k the variables ``names``
    ``(Y_k, t_k, σ_k[, τ_k, z_k][, m_k][, r_k, ρ_k][, ψ_k])`` in lengths scaled by
    ``L`` (``X_k = host + L Y_k``): the move's epigraph t_k, the slack σ_k = s_k/L,
    the flight distance's τ_k and vertical z_k, the cone's epigraph m_k ≥
    ``‖H_k(Y_k − A_k)‖``, the rate's r_k and ρ_k, the robust condition's
    reciprocal ψ_k ≥ 1/(t_k − ε_k). A message instead, when a step's confidence
    ellipsoid reaches the background plane (ε_k ≥ 1: no cone holds every apex)."""
    import clarabel

    from conic_planner.model.costs import rate_term_present
    from conic_planner.planning.extended import ConeGeometry, robust_bound
    from conic_planner.socp.solvers import ConeRows

    N = len(cones)
    n_vec = cones[0].normal
    lam = cones[0].background_range
    speed = float(np.linalg.norm(np.cross(n_vec, velocity)))
    rate = rate_term_present(weights, speed)
    fc = options.flight_cost
    flight = fc is not None and not fc.isotropic
    cross = options.robustness == "cross_section"
    unc = options.uncertainty
    geo = [ConeGeometry.of(c) for c in cones]
    bounds = [robust_bound(g, unc, n_vec) for g in geo] if unc is not None else None
    if bounds is not None and any(eps >= 1.0 for _, eps in bounds):
        return (
            "the threat's confidence ellipsoid reaches the background plane at some "
            "step: no cone holds every apex"
        )
    names = ["y0", "y1", "y2", "t", "slack"]
    if flight:
        names += ["tau", "z"]
    if cross or unc is not None:
        names.append("m")
    if rate:
        names += ["r", "rho"]
    if bounds is not None and any(eps > 0.0 for _, eps in bounds):
        names.append("psi")
    col = {name: j for j, name in enumerate(names)}
    nv = len(names)
    L = max(float(np.linalg.norm(host - cones[0].apex)), sigma, 1.0)
    nx = N * nv
    rows = ConeRows(nx)  # each row (c, k): k + cᵀx
    NN, SOC = clarabel.NonnegativeConeT, clarabel.SecondOrderConeT

    def var(k: int, name: str, value: float = 1.0) -> np.ndarray:
        c = np.zeros(nx)
        c[k * nv + col[name]] = value
        return c

    def on_y(k: int, vec) -> np.ndarray:
        c = np.zeros(nx)
        c[k * nv : k * nv + 3] = vec
        return c

    zero = np.zeros(nx)
    I3 = np.eye(3)
    q = np.zeros(nx)
    for k, c in enumerate(cones):
        g = geo[k]
        A_k = (c.apex - host) / L
        nA = float(n_vec @ A_k)
        H = c.soc_matrix
        gl = L / g.D  # t = −(L/D) nᵀ(Y − A)

        # The move Y_k − Y_{k−1} (Y_0 = 0: the host), as rows of (c, k).
        def move(i: int, k=k) -> tuple[np.ndarray, float]:
            row = on_y(k, I3[i])
            if k > 0:
                row = row - on_y(k - 1, I3[i])
            return row, 0.0

        nonneg = [
            (-var(k, "t"), max_speed * dt / L),  # t_k ≤ v_max ΔT / L
            (var(k, "slack"), 0.0),  # σ_k ≥ 0
            (on_y(k, -n_vec), nA - sigma / L),  # nᵀ(Y_k − A_k) ≤ −σ/L
        ]
        rows.add(SOC, [(var(k, "t"), 0.0)] + [move(i) for i in range(3)])
        distance = "t"
        if flight:
            up = np.asarray(fc.up)
            rise = sum((up[i] * move(i)[0] for i in range(3)), zero)
            nonneg.append((var(k, "z") - fc.climb * rise, 0.0))
            nonneg.append((var(k, "z") + fc.descend * rise, 0.0))
            P = fc.lateral * (I3 - np.outer(up, up))
            lateral = [(sum((P[j, i] * move(i)[0] for i in range(3)), zero), 0.0) for j in range(3)]
            rows.add(SOC, [(var(k, "tau"), 0.0), *lateral, (var(k, "z"), 0.0)])
            distance = "tau"
        # The cone, softened by the slack: ‖H(Y − A)‖ ≤ −nᵀ(Y − A) + σ, through
        # m ≥ ‖H(Y − A)‖ when the margin −nᵀ(Y − A) − m enters elsewhere.
        soc_rows = [(on_y(k, H[j]), -float(H[j] @ A_k)) for j in range(2)]
        if "m" in col:
            rows.add(SOC, [(var(k, "m"), 0.0), *soc_rows])
            nonneg.append((on_y(k, -n_vec) - var(k, "m") + var(k, "slack"), nA))
        else:
            rows.add(SOC, [(on_y(k, -n_vec) + var(k, "slack"), nA), *soc_rows])
        if bounds is not None:
            # (margin + s)/D ≥ R (t + 1 + ε) + R ε (1 + ε) ψ, all over L/D:
            # gl(−nᵀ(Y − A) − m + σ) − R (t + 1 + ε) − R ε (1 + ε) ψ ≥ 0.
            R, eps = bounds[k]
            t_row, t_const = on_y(k, -gl * n_vec), gl * nA
            row = gl * (on_y(k, -n_vec) - var(k, "m") + var(k, "slack")) - R * t_row
            const = gl * nA - R * (t_const + 1.0 + eps)
            if "psi" in col:
                row = row - R * eps * (1.0 + eps) * var(k, "psi")
                # ψ (t − ε) ≥ 1: (ψ + t − ε, 2, ψ − t + ε) ∈ SOC; t > ε hard.
                rows.add(
                    SOC,
                    [
                        (var(k, "psi") + t_row, t_const - eps),
                        (zero, 2.0),
                        (var(k, "psi") - t_row, eps - t_const),
                    ],
                )
            nonneg.append((row, const))
        if rate:
            B_k = (threat + k * dt * velocity - host) / L  # Xt + (k−1)ΔT vt, step k = 1..N
            kappa = L / lam
            rows.add(
                SOC, [(var(k, "r"), 0.0)] + [(on_y(k, I3[i]), -float(B_k[i])) for i in range(3)]
            )
            rows.add(
                SOC,
                [
                    (var(k, "rho") - kappa * var(k, "r"), 1.0),
                    (zero, 2.0),
                    (var(k, "rho") + kappa * var(k, "r"), -1.0),
                ],
            )
            q[k * nv + col["rho"]] = weights.rate * speed / refs.v_ref / N
        rows.add(NN, nonneg)
        # The objective: (1/N) Σ terms + w_e/d_ref Σ s_k.
        q[k * nv + col[distance]] += weights.proximity / refs.d_ref * L / N
        q[k * nv + col["slack"]] += entry_weight / refs.d_ref * L
        if cross:
            w = weights.robustness * g.b_min / refs.r_ref / N  # −w·margin/D
            q += -w * gl * (on_y(k, -n_vec) - var(k, "m"))
        else:
            q[k * nv : k * nv + 3] += (
                weights.robustness * c.equivalent_radius / refs.r_ref / N * gl * n_vec
            )
    return q, rows.matrix(), np.array(rows.b), rows.cones, L, tuple(names)


def _solve_extended_horizon(
    planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
) -> HorizonPlan:
    """One region's horizon under the planner's options: :func:`horizon_problem`'s
    model with ``options``, in Clarabel's standard form (:func:`_extended_rows`; a
    fresh solver per region, since the rows depend on the options and the cones);
    the cost re-evaluated in NumPy. The cvxpy form is checked DCP once per
    structure."""
    import clarabel
    import scipy.sparse as sp

    from conic_planner.model.costs import weighted_total
    from conic_planner.planning.extended import ConeGeometry, extended_terms, robust_margin
    from conic_planner.socp.solvers import CLARABEL_STATUS, clarabel_settings

    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    common = dict(cones=cones, dt=dt, threat=threat, threat_velocity=velocity, host=host)
    built = _extended_rows(
        cones, host, threat, velocity, dt, max_speed, weights, refs, sigma, entry_weight, options
    )
    if isinstance(built, str):
        return HorizonPlan(i, "infeasible", message=f"no plan for this region: {built}", **common)
    q, A, b, kinds, L, names = built
    nv = len(names)
    key = (len(cones), names)
    _check_extended_model(key, cones, host, threat, velocity, dt, max_speed, planner, options)
    scale = float(np.max(np.abs(q))) or 1.0
    n = len(q)
    t0 = time.perf_counter()
    try:
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((n, n)),
            q / scale,
            sp.csc_matrix(A),
            b,
            kinds,
            clarabel_settings(iterative_refinement_enable=False),
        )
        sol = solver.solve()
        status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
        message = "" if status == "optimal" else f"Clarabel status {sol.status}"
    except Exception as exn:  # reported, never raised
        sol, status, message = None, "solver_error", f"Clarabel raised {exn}"
    common |= dict(
        clarabel_time=time.perf_counter() - t0,
        iterations=int(sol.iterations) if sol is not None else 0,
    )
    x = np.array(sol.x) if status == "optimal" else None
    if x is None or not np.all(np.isfinite(x)):
        if status == "optimal":
            status, message = "numerical_error", "Clarabel returned a non-finite point"
        return HorizonPlan(i, status, message=f"no plan for this region: {message}", **common)
    positions = host + L * x.reshape(len(cones), nv)[:, 0:3]
    speed = float(np.linalg.norm(np.cross(cones[0].normal, velocity)))
    prev = np.vstack([host, positions[:-1]])
    slacks = np.zeros(len(cones))
    inside = np.zeros(len(cones), bool)
    total = 0.0
    for k, c in enumerate(cones):
        geometry = ConeGeometry.of(c)
        current = threat + k * dt * velocity
        terms = extended_terms(positions[k], c, prev[k], current, speed, refs, options, geometry)
        total += weighted_total(weights, terms)
        need = max(0.0, -float(c.margin(positions[k])))
        if options.uncertainty is not None:
            need = max(need, -robust_margin(positions[k], c, options.uncertainty, geometry))
        tol = float(c.margin_tolerance(positions[k]))
        inside[k] = need <= tol
        slacks[k] = 0.0 if inside[k] else need
    cost = total / len(cones) + entry_weight / refs.d_ref * float(np.sum(slacks))
    if not np.isfinite(cost):
        return HorizonPlan(i, "numerical_error", message="the cost is not finite", **common)
    positions.setflags(write=False)
    entry = int(np.argmax(inside)) + 1 if inside.any() else None
    return HorizonPlan(
        i, "optimal", positions=positions, cost=cost, entry_step=entry, slacks=slacks, **common
    )
