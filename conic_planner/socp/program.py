"""The cone SOCP as one description: named variables, affine rows in cones, a
linear objective. Every model the planner solves is written here once.

A :class:`Program` is Clarabel's standard form ``min qᵀx + constant`` s.t.
``b − A x ∈ K``, kept as labelled blocks of rows, each row the affine function
``k + cᵀx`` of the variables (``b = k``, ``A = −c``). :func:`cone_program` builds
it for one cone or for a horizon of N cones, with every option of
:class:`~conic_planner.Planner` an addition to the paper's rows;
:class:`~conic_planner.socp.solvers.RowSolvers` and
:func:`~conic_planner.socp.solvers.solve_once` hand it to Clarabel, and
:func:`~conic_planner.model.cvxpy_models.program_problem` writes the same rows in
cvxpy, which checks them (DCP). The two hand-vectorised builders of
:mod:`conic_planner.socp.rows` (the paper's model per cone, the horizon without
options) are this description's rows for those cases, entry for entry (a test
compares them).

**Lengths.** Positions are ``X_k = O + L·Y_k``, with O the origin (the apex for
one cone, the host for a horizon) and one scaling rule for every model,
``L = max(‖Xh − X̂t‖, σ, 10⁻³ D)`` (:func:`length_scale`; X̂t and D of the first
step), so that the data stay of order one whatever the scene's magnitudes.

**Variables** of step k, as the model needs them (:data:`VARIABLES`): ``Y_k``;
the move's epigraph ``t_k ≥ ‖Y_k − Y_{k−1}‖`` (``Y_0`` the host), which is the
proximity of eq. (9) and, over a horizon, the speed limit ``t_k ≤ v_max ΔT/L``;
the cone's slack ``s_k/L`` (a horizon's softened cone); the flight cost's
distance τ_k and vertical epigraph z_k; the cone's norm ``m_k ≥ ‖H(Y_k − A_k)‖``
(cross-section robustness, uncertain apex); the rate's ``r_k ≥ ‖Y_k − B_k‖``
and ``ρ_k ≥ 1/(1 − κ r_k)`` (eq. (11), κ = L/λ); the robust condition's
reciprocal ``ψ_k ≥ 1/(t_k − ε_k)``.

**Rows**: every step's non-negative rows first, in one cone (speed limit, slack,
stand-off ``nᵀ(Y_k − A_k) ≤ −σ/L``, the flight cost's vertical rows, the margin
with m, the robust condition), then an on-axis zero cone (§III.E's host inside),
then per step the move's SOC, the flight SOC, the cone's SOC (eq. (12), softened
by the slack), the rate's two SOCs and the reciprocal's SOC.

**Objective**: ``(1/N) Σ_k J_k`` of eq. (13), plus ``w_e/d_ref Σ s_k`` over a
horizon; on the axis, the distance alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import clarabel
import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import ConeGeometry, EllipticCone
from conic_planner.geometry.kernels import dot3
from conic_planner.model.costs import References, Weights
from conic_planner.model.options import ExtendedOptions
from conic_planner.model.uncertainty import ROBUST_SAFETY, robust_bound

__all__ = [
    "LENGTH_FLOOR",
    "VARIABLES",
    "ConeRows",
    "Program",
    "cone_program",
    "length_scale",
]

#: The floor of the length scale L, as a share of the apex's distance D to the
#: background plane: ``L = max(‖Xh − X̂t‖, σ, LENGTH_FLOOR·D)``.
LENGTH_FLOOR = 1e-3

#: Each variable of a step, in the order they are laid out, and what it is.
VARIABLES = {
    "y0": "Y = (X − O)/L, first coordinate",
    "y1": "Y, second coordinate",
    "y2": "Y, third coordinate",
    "move": "t ≥ ‖Y_k − Y_{k−1}‖, the move's length over L (eq. (9))",
    "slack": "s/L ≥ 0, how far the cone is softened (horizon only)",
    "flight": "τ ≥ the flight cost's distance over L",
    "vertical": "z ≥ the flight cost's vertical move over L",
    "cone_norm": "m ≥ ‖H(Y − A)‖ (cross-section robustness, uncertain apex)",
    "threat_distance": "r ≥ ‖Y − B‖, the distance to the threat over L (eq. (11))",
    "rate_ratio": "ρ ≥ 1/(1 − κ r) = λ/(λ − ‖X − Xt‖) (eq. (11))",
    "reciprocal": "ψ ≥ 1/(t − ε), the robust condition's reciprocal",
}

NN, SOC, ZERO = clarabel.NonnegativeConeT, clarabel.SecondOrderConeT, clarabel.ZeroConeT


def length_scale(host, apex, min_standoff: float, plane_distance: float) -> float:
    """L [m] of ``X = O + L·Y``: ``max(‖Xh − X̂t‖, σ, 10⁻³ D)`` (:data:`LENGTH_FLOOR`)."""
    y0, y1, y2 = host[0] - apex[0], host[1] - apex[1], host[2] - apex[2]
    reach = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    return max(reach, min_standoff, LENGTH_FLOOR * plane_distance)


class ConeRows:
    """Clarabel's ``b − A x ∈ K`` assembled one block of rows at a time. Each row is
    ``(c, k)``, the affine function ``k + cᵀx`` with ``c`` a dict ``{column:
    coefficient}``; each block lies in one cone and carries a label."""

    def __init__(self, nvar: int) -> None:
        self.n = nvar
        self.c: list[dict[int, float]] = []
        self.b: list[float] = []
        self.cones: list = []
        self.layout: list[tuple[str, int]] = []  # (kind, size) of each block
        self.labels: list[str] = []

    def add(self, kind, rows: list[tuple[dict[int, float], float]], label: str = "") -> None:
        """Append ``rows`` (each ``(c, k)``, ``c`` a dict ``{column: coefficient}``
        or a sequence of :attr:`n` numbers), which lie in one cone of ``kind``
        (e.g. ``clarabel.SecondOrderConeT``) of their count."""
        cs = [c if type(c) is dict else self.sparse(c) for c, _ in rows]
        self.c += cs
        self.b += [float(k) for _, k in rows]
        self.cones.append(kind(len(rows)))
        self.layout.append((kind.__name__, len(rows)))
        self.labels.append(label)

    def sparse(self, c) -> dict[int, float]:
        """A dense row of :attr:`n` numbers as ``{column: coefficient}``."""
        dense = np.asarray(c, dtype=float)
        if dense.shape != (self.n,):
            raise InputError(f"a row's c must have {self.n} entries, got {dense.shape}")
        return {j: v for j, v in enumerate(dense.tolist()) if v != 0.0}

    def scaled(self, scales: dict[int, float]) -> ConeRows:
        """These rows in the variables ``x̂`` with ``x_j = s_j x̂_j`` for each column
        ``j`` of ``scales`` (each coefficient of column j times s_j); the cones and
        labels are shared."""
        out = ConeRows(self.n)
        out.c = [{j: v * scales.get(j, 1.0) for j, v in c.items()} for c in self.c]
        out.b = list(self.b)
        out.cones, out.layout, out.labels = self.cones, self.layout, self.labels
        return out

    def matrix(self) -> NDArray[np.float64]:
        """A (m × n, dense): row i is −cᵢ."""
        return self.column_major().reshape(self.n, len(self.c)).T

    def column_major(self) -> NDArray[np.float64]:
        """Every entry of A, zeros included, in column-major (CSC) order."""
        m = len(self.c)
        flat = [0.0] * (m * self.n)
        for i, row in enumerate(self.c):
            for j, v in row.items():
                flat[j * m + i] -= v
        return np.array(flat, dtype=float)

    def dense_data(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A_data, b)``: every entry of A in column-major (CSC) order, zeros
        included, so that models of one :attr:`layout` share A's pattern."""
        return self.column_major(), np.array(self.b, dtype=float)

    def blocks(self):
        """``(label, kind, first row, size)`` of each block, in order."""
        start = 0
        for label, (kind, size) in zip(self.labels, self.layout, strict=True):
            yield label, kind, start, size
            start += size


@dataclass
class Program:
    """One SOCP of the planner in standard form (module docstring).

    Attributes:
        names: The variables of one step (keys of :data:`VARIABLES`).
        steps: N, the number of stacked steps (1 for one cone).
        rows: The constraint rows, by block.
        q: The objective's coefficients (not scaled).
        constant: The objective's constant: J = qᵀx + constant.
        origin: O [m] of ``X_k = O + L·Y_k``.
        L: The length scale [m] (:func:`length_scale`).
        horizon: Whether the steps are a horizon's (a speed limit, a softened
            cone, the origin at the host) rather than one cone's.
    """

    names: tuple[str, ...]
    steps: int
    rows: ConeRows
    q: NDArray[np.float64]
    constant: float
    origin: NDArray[np.float64]
    L: float
    horizon: bool = False

    @property
    def width(self) -> int:
        """Variables per step."""
        return len(self.names)

    def column(self, k: int, name: str) -> int:
        """The column of variable ``name`` of step ``k`` (0-based)."""
        return k * self.width + self.names.index(name)

    def rescaled(self, scales: dict[int, float]) -> Program:
        """This program in the variables ``x̂`` with ``x_j = s_j x̂_j`` for each column
        ``j`` of ``scales`` (rows and objective; the positions' columns must keep
        scale 1). A solution ``x̂`` maps back by :meth:`unscale`."""
        if any(j % self.width < 3 for j in scales):
            raise InputError("rescaled: the position columns Y keep their scale")
        q = self.q.copy()
        for j, s in scales.items():
            q[j] *= s
        return replace(self, rows=self.rows.scaled(scales), q=q)

    @staticmethod
    def unscale(x, scales: dict[int, float]) -> NDArray[np.float64]:
        """``x`` from a solution ``x̂`` of :meth:`rescaled` (``x_j = s_j x̂_j``)."""
        x = np.array(x, dtype=float)
        for j, s in scales.items():
            x[j] *= s
        return x

    def positions(self, x) -> NDArray[np.float64]:
        """The positions X_k [m] (N × 3) of a solution ``x``."""
        Y = np.asarray(x, float).reshape(self.steps, self.width)[:, 0:3]
        return self.origin + self.L * Y

    def objective(self, x) -> float:
        """J = qᵀx + constant at ``x``."""
        return float(self.q @ np.asarray(x, float)) + self.constant

    def __str__(self) -> str:
        lines = [
            f"Program: {self.steps} step(s) of {self.width} variables "
            f"({', '.join(self.names)}), {len(self.rows.b)} rows, L = {self.L:.6g} m"
        ]
        for label, kind, start, size in self.rows.blocks():
            lines.append(f"  rows {start}-{start + size - 1}: {kind} ({size})  {label}")
        return "\n".join(lines)


def cone_program(
    cones: list[EllipticCone],
    host,
    threat,
    threat_velocity,
    weights: Weights,
    refs: References,
    min_standoff: float,
    options: ExtendedOptions | None = None,
    *,
    speed: float,
    with_rate: bool,
    dt: float = 0.0,
    max_step: float | None = None,
    entry_weight: float | None = None,
    on_axis: bool = False,
) -> Program | str:
    """The SOCP of one cone (``cones`` of one) or of a horizon (N cones, one per
    step), as a :class:`Program`; a message instead when a step's confidence
    ellipsoid reaches the background plane (no cone holds every apex).

    Inputs are trusted (validated by the planner). ``speed`` is ``‖vt‖ sin φ``
    [m/s]; ``max_step`` the speed limit ``v_max ΔT`` [m] of each move and
    ``entry_weight`` w_e, the price of the cone's slack (both a horizon's; None:
    no limit, a hard cone). The threat is at ``threat + k ΔT vt`` at step k
    (0-based). ``on_axis`` holds the point on the cone's axis and prices the
    distance alone (§III.E, one cone).
    """
    horizon = max_step is not None or entry_weight is not None
    build = _Builder(cones, host, weights, refs, min_standoff, options, on_axis, horizon)
    failure = build.bounds()
    if failure:
        return failure
    build.lay_out(with_rate and not on_axis, max_step is not None, entry_weight is not None)
    velocity = np.asarray(threat_velocity, float)
    for k in range(len(cones)):
        build.step(k, np.asarray(threat, float) + k * dt * velocity, max_step)
    build.objective(speed, entry_weight)
    return build.program()


class _Builder:
    """The rows of :func:`cone_program`, one block at a time."""

    def __init__(self, cones, host, weights, refs, min_standoff, options, on_axis, horizon):
        self.cones = cones
        self.host = np.asarray(host, float)
        self.weights, self.refs, self.sigma = weights, refs, float(min_standoff)
        self.options = options if options is not None else ExtendedOptions()
        self.on_axis = on_axis
        self.geometry = [ConeGeometry.of(c) for c in cones]
        first = cones[0]
        self.horizon = horizon
        self.origin = self.host.copy() if horizon else np.array(first.apex, float)
        self.L = length_scale(self.host, first.apex, self.sigma, self.geometry[0].D)
        # Each step's n, A_k = (apex − O)/L, nᵀA_k, H and H A_k as Python floats
        # (the cone's own, EllipticCone.kernel_data).
        origin, L = self.origin.tolist(), self.L
        data = [c.kernel_data for c in cones]
        self.normal = [n for _, n, _ in data]
        self.H = [[H[:3], H[3:]] for _, _, H in data]
        apexes = [[(a - o) / L for a, o in zip(apex, origin, strict=True)] for apex, _, _ in data]
        self.nA = [dot3(n, A) for n, A in zip(self.normal, apexes, strict=True)]
        self.HA = [[dot3(h, A) for h in H] for H, A in zip(self.H, apexes, strict=True)]
        self.yh = [(h - o) / L for h, o in zip(self.host.tolist(), origin, strict=True)]
        fc = self.options.flight_cost
        self.flight = fc if fc is not None and not fc.isotropic else None
        self.robust = None

    def bounds(self) -> str:
        """The robust condition's ``(R, ε)`` per step; a message if some ε ≥ 1."""
        unc = self.options.uncertainty
        if unc is None:
            return ""
        self.robust = []
        for c, g in zip(self.cones, self.geometry, strict=True):
            R, eps = robust_bound(g, unc, c.normal)
            if eps >= 1.0:
                return (
                    f"the threat's confidence ellipsoid reaches the background plane "
                    f"(ρ_n = {eps * g.D:.3g} m ≥ D = {g.D:.3g} m): no cone holds every apex"
                )
            self.robust.append((R * (1.0 + ROBUST_SAFETY), eps))
        return ""

    def lay_out(self, rate: bool, limited: bool, softened: bool) -> None:
        names = ["y0", "y1", "y2"]
        if limited or self.flight is None:
            names.append("move")
        if softened:
            names.append("slack")
        if self.flight is not None:
            names += ["flight", "vertical"]
        if self.options.robustness == "cross_section" or self.robust is not None:
            names.append("cone_norm")
        if rate:
            names += ["threat_distance", "rate_ratio"]
        if self.robust is not None and any(eps > 0.0 for _, eps in self.robust):
            names.append("reciprocal")
        self.names = tuple(names)
        self.col = {name: j for j, name in enumerate(names)}
        self.width = len(names)
        self.rows = ConeRows(self.width * len(self.cones))
        self.nonneg: list = []
        self.socs: list = []
        self.zero: list = []
        self.q = [0.0] * self.rows.n
        self.constant = 0.0

    # -- rows as dicts {column: coefficient} --------------------------------------

    def var(self, k: int, name: str, value: float = 1.0) -> dict[int, float]:
        return {k * self.width + self.col[name]: value}

    def on_y(self, k: int, vec: list[float], scale: float = 1.0) -> dict[int, float]:
        """``scale·vecᵀY_k`` as a row."""
        base = k * self.width
        return {base + i: scale * v for i, v in enumerate(vec) if v != 0.0}

    def move(self, k: int, vec: list[float]) -> tuple[dict[int, float], float]:
        """``vecᵀ(Y_k − Y_{k−1})`` as a row (``Y_{−1}`` the host)."""
        row = self.on_y(k, vec)
        if k == 0:
            return row, -dot3(vec, self.yh)
        return combine((1.0, row), (-1.0, self.on_y(k - 1, vec))), 0.0

    def unit_moves(self, k: int) -> list[tuple[dict[int, float], float]]:
        """The three rows ``Y_k − Y_{k−1}`` (:meth:`move` of the unit vectors)."""
        base = k * self.width
        if k == 0:
            return [({base + i: 1.0}, -self.yh[i]) for i in range(3)]
        prev = base - self.width
        return [({base + i: 1.0, prev + i: -1.0}, 0.0) for i in range(3)]

    def step(self, k: int, threat, max_step) -> None:
        """Step k's rows: its distance, its cone, its robust condition and rate."""
        c = self.cones[k]
        nA = self.nA[k]
        slack = self.var(k, "slack") if "slack" in self.col else {}
        if max_step is not None:
            self.nonneg.append((self.var(k, "move", -1.0), max_step / self.L))
        if slack:
            self.nonneg.append((slack, 0.0))
        self.nonneg.append((self.on_y(k, self.normal[k], -1.0), nA - self.sigma / self.L))
        block = []
        if "move" in self.col:
            rows = [(self.var(k, "move"), 0.0), *self.unit_moves(k)]
            block.append((SOC, rows, "move ‖Y_k − Y_{k−1}‖ ≤ t_k (eq. (9))"))
        if self.flight is not None:
            block.append(self.flight_rows(k))
        block.append(self.cone_rows(k, nA, slack))
        if self.robust is not None:
            block += self.robust_rows(k, nA, slack)
        if "rate_ratio" in self.col:
            block += self.rate_rows(k, c, threat)
        self.socs += block

    def flight_rows(self, k: int):
        """The flight cost's distance: ``τ ≥ ‖(lateral·P Δ, z)‖`` with
        ``z ≥ climb·upᵀΔ`` and ``z ≥ −descend·upᵀΔ`` (Δ the move)."""
        fc = self.flight
        up = np.asarray(fc.up, float)
        z = self.var(k, "vertical")
        rise, rise_k = self.move(k, up.tolist())
        self.nonneg.append((combine((1.0, z), (-fc.climb, rise)), -fc.climb * rise_k))
        self.nonneg.append((combine((1.0, z), (fc.descend, rise)), fc.descend * rise_k))
        P = fc.lateral * (np.eye(3) - np.outer(up, up))
        rows = [(self.var(k, "flight"), 0.0)] + [self.move(k, P_i) for P_i in P.tolist()]
        return SOC, [*rows, (z, 0.0)], "flight distance (FlightCost)"

    def cone_rows(self, k: int, nA: float, slack):
        """``‖H(Y − A)‖ ≤ −nᵀ(Y − A) + s`` (eq. (12)), through m when the margin
        ``−nᵀ(Y − A) − m`` enters elsewhere; and the on-axis rows ``H(Y − A) = 0``."""
        soc = [(self.on_y(k, H_j), -HA_j) for H_j, HA_j in zip(self.H[k], self.HA[k], strict=True)]
        if self.on_axis:
            self.zero += soc
        head = combine((1.0, self.on_y(k, self.normal[k], -1.0)), (1.0, slack))
        if "cone_norm" in self.col:
            # The robust row implies this margin row. With cross-section robustness
            # it is kept: the objective then prices m, whose optimum on the axis
            # sits at its cone's vertex, where the row keeps Clarabel accurate.
            if self.robust is None or self.options.robustness == "cross_section":
                margin = combine((1.0, head), (-1.0, self.var(k, "cone_norm")))
                self.nonneg.append((margin, nA))
            return SOC, [(self.var(k, "cone_norm"), 0.0), *soc], "cone norm ‖H(Y − A)‖ ≤ m"
        return SOC, [(head, nA), *soc], "cone ‖H(Y − A)‖ ≤ −nᵀ(Y − A) + s (eq. (12))"

    def robust_rows(self, k: int, nA: float, slack):
        """The robust condition over L/D: ``(L/D)(−nᵀ(Y − A) − m + s) − R (t + 1 + ε)
        − R ε (1 + ε) ψ ≥ 0`` with ``t = −(L/D) nᵀ(Y − A)`` and ``ψ (t − ε) ≥ 1``."""
        R, eps = self.robust[k]
        n = self.normal[k]
        gl = self.L / self.geometry[k].D
        t_row, t_const = self.on_y(k, n, -gl), gl * nA
        m = self.var(k, "cone_norm")
        margin = combine((1.0, self.on_y(k, n, -1.0)), (-1.0, m), (1.0, slack))
        row = combine((gl, margin), (-R, t_row))
        const = gl * nA - R * (t_const + 1.0 + eps)
        if "reciprocal" not in self.col:
            self.nonneg.append((row, const))
            return []
        psi = self.var(k, "reciprocal")
        self.nonneg.append((combine((1.0, row), (-R * eps * (1.0 + eps), psi)), const))
        rows = [
            (combine((1.0, psi), (1.0, t_row)), t_const - eps),
            ({}, 2.0),
            (combine((1.0, psi), (-1.0, t_row)), eps - t_const),
        ]
        return [(SOC, rows, "reciprocal ψ (t − ε) ≥ 1 (uncertain apex)")]

    def rate_rows(self, k: int, c, threat):
        """``r ≥ ‖Y − B‖`` and ``ρ (1 − κ r) ≥ 1`` as ``(ρ + 1 − κ r, 2, ρ − 1 + κ r) ∈
        SOC`` (eq. (11), κ = L/λ)."""
        B = ((threat - self.origin) / self.L).tolist()
        r, rho = self.var(k, "threat_distance"), self.var(k, "rate_ratio")
        kappa = self.L / c.background_range
        base = k * self.width
        distance = [(r, 0.0)] + [({base + i: 1.0}, -B[i]) for i in range(3)]
        ratio = [
            (combine((1.0, rho), (-kappa, r)), 1.0),
            ({}, 2.0),
            (combine((1.0, rho), (kappa, r)), -1.0),
        ]
        return [
            (SOC, distance, "threat distance ‖Y − B‖ ≤ r"),
            (SOC, ratio, "rate ratio ρ (1 − κ r) ≥ 1 (eq. (11))"),
        ]

    def objective(self, speed: float, entry_weight: float | None) -> None:
        """``(1/N) Σ J_k`` (eq. (13)) + ``w_e/d_ref Σ s_k``; the distance alone on the axis."""
        N = len(self.cones)
        w, refs, L = self.weights, self.refs, self.L
        distance = "flight" if self.flight is not None else "move"
        q = self.q
        for k, c in enumerate(self.cones):
            if self.on_axis:
                q[self.column(k, distance)] = 1.0
                continue
            nA = self.nA[k]
            gl = L / self.geometry[k].D
            q[self.column(k, distance)] += w.proximity / refs.d_ref * L / N
            if self.options.robustness == "cross_section":
                # −w2 b_min/r_ref · margin/D, margin/D = gl (−nᵀ(Y − A) − m).
                g = w.robustness * self.geometry[k].b_min / refs.r_ref / N * gl
                q[self.column(k, "cone_norm")] += g
            else:
                g = w.robustness * c.equivalent_radius / refs.r_ref / N * gl
            for i, v in enumerate(self.normal[k]):
                q[k * self.width + i] += g * v
            dark = (refs.I_ref - c.intensity) / refs.I_ref
            self.constant += (w.robustness + w.visibility * dark) / N - g * nA
            if "rate_ratio" in self.col:
                q[self.column(k, "rate_ratio")] += w.rate * speed / refs.v_ref / N
            if entry_weight is not None:
                q[self.column(k, "slack")] += entry_weight / refs.d_ref * L

    def column(self, k: int, name: str) -> int:
        return k * self.width + self.col[name]

    def program(self) -> Program:
        self.rows.add(NN, self.nonneg, "non-negative rows (speed, slack, stand-off, …)")
        if self.zero:
            self.rows.add(ZERO, self.zero, "on the axis H(Y − A) = 0 (§III.E)")
        for kind, rows, label in self.socs:
            self.rows.add(kind, rows, label)
        return Program(
            self.names,
            len(self.cones),
            self.rows,
            np.array(self.q, dtype=float),
            self.constant,
            self.origin,
            self.L,
            self.horizon,
        )


def combine(*terms: tuple[float, dict[int, float]]) -> dict[int, float]:
    """``Σ wᵢ rᵢ`` of ``(wᵢ, rᵢ)`` pairs of rows ``{column: coefficient}``."""
    (w0, first), *rest = terms
    out = dict(first) if w0 == 1.0 else {j: w0 * v for j, v in first.items()}
    get = out.get
    for w, row in rest:
        for j, v in row.items():
            out[j] = get(j, 0.0) + w * v
    return out
