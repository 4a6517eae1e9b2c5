"""The rows of each cone's SOCP in Clarabel's standard form, ``min qᵀx`` s.t.
``b − A x ∈ K``, written out: the paper's single-cone model, the same model under
the planner's options (:class:`ConeRows`, assembled row by row), and the horizon
of N stacked cones with the rows that couple them.

Lengths are scaled by L (``X = X̂t + L·Y`` for one cone, ``X = Xh + L·Y`` over a
horizon), so that the data stay of order one whatever the magnitudes of the
scene. The variables and rows of each model are listed where it is built.
"""

from __future__ import annotations

import math

import clarabel
import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.cone import ConeBatch, ConeGeometry
from conic_planner.model.costs import References, Weights, rate_term_present
from conic_planner.model.uncertainty import robust_bound

__all__ = [
    "CONE_LAYOUTS",
    "ConeRows",
    "cone_layout",
    "cone_problem_data",
    "extended_horizon_rows",
    "horizon_layout",
    "horizon_rows",
]


def cone_problem_data(
    batch: ConeBatch,
    k: int,
    host: tuple[float, float, float],
    threat: tuple[float, float, float],
    transverse_speed: float,
    weights: Weights,
    refs: References,
    min_standoff: float,
    with_rate: bool,
    length: float | None = None,
) -> tuple[list[float], list[float], list[float], float, float, float]:
    """Clarabel's data for cone ``k`` of ``batch`` (the rows of
    :mod:`conic_planner.socp.solvers`): ``(q, A_data, b, L, scale,
    offset)``, with ``A_data`` the non-zeros of A in CSC order (the module
    docstring's rows), L the length of ``X = X̂t + L·Y``, ``scale`` what q was
    divided by and ``offset`` the model's constant ``w2 + w4 (I_ref − I)/I_ref``.

    Written in scalar arithmetic: the problem has at most 15 rows and 6 columns.
    Inputs are trusted (validated by the planner). ``length`` replaces
    ``‖Xh − X̂t‖`` in ``L = max(‖Xh − X̂t‖, σ, 10⁻³ D)``.
    """
    a0, a1, a2 = batch.apex
    n0, n1, n2 = batch.normal
    D = batch.plane_distance
    h00, h01, h02, h10, h11, h12 = batch.soc_rows[k]
    y0, y1, y2 = host[0] - a0, host[1] - a1, host[2] - a2
    if length is None:
        length = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    L = max(length, min_standoff, 1e-3 * D)
    inv = 1.0 / L
    g = weights.robustness * batch.equivalent_radii[k] * L / (refs.r_ref * D)
    q = [g * n0, g * n1, g * n2, weights.proximity / refs.d_ref * L]
    b = [-min_standoff * inv, 0.0, -y0 * inv, -y1 * inv, -y2 * inv, 0.0, 0.0, 0.0]
    if with_rate:
        kappa = L / batch.background_range
        A = [
            *(n0, -1.0, n0, -h00, -h10, -1.0),
            *(n1, -1.0, n1, -h01, -h11, -1.0),
            *(n2, -1.0, n2, -h02, -h12, -1.0),
            -1.0,
            *(-1.0, kappa, -kappa),
            *(-1.0, -1.0),
        ]
        b += [
            0.0,
            (a0 - threat[0]) * inv,
            (a1 - threat[1]) * inv,
            (a2 - threat[2]) * inv,
            1.0,
            2.0,
            -1.0,
        ]
        q += [0.0, weights.rate * transverse_speed / refs.v_ref]
    else:
        A = [
            *(n0, -1.0, n0, -h00, -h10),
            *(n1, -1.0, n1, -h01, -h11),
            *(n2, -1.0, n2, -h02, -h12),
            -1.0,
        ]
    scale = max(abs(v) for v in q) or 1.0  # 0: only w4, a feasibility problem
    q = [v / scale for v in q]
    offset = weights.robustness + weights.visibility * (
        (refs.I_ref - batch.intensities[k]) / refs.I_ref
    )
    return q, A, b, L, scale, offset


def cone_layout(with_rate: bool):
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


CONE_LAYOUTS = {flag: cone_layout(flag) for flag in (False, True)}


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


def horizon_layout(steps: int, with_rate: bool):
    """Variable and row offsets: per step k the variables ``(Y_k, t_k, s_k[, r_k,
    ρ_k])`` and the rows (speed ≥ 0, slack ≥ 0, stand-off ≥ 0 | move SOC 4 | cone
    SOC 3 | [threat SOC 4 | hyperbolic SOC 3])."""
    nb = 7 if with_rate else 5
    nonneg = 3 * steps
    socs = [4, 3] + ([4, 3] if with_rate else [])
    per_soc = sum(socs)
    return nb, nonneg, socs, per_soc


def horizon_rows(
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
    nb, nonneg, _, per_soc = horizon_layout(steps, with_rate)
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
    # Per step k, the variables (Y_k, t_k, s_k[, r_k, ρ_k]) and the rows of horizon_layout.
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


def extended_horizon_rows(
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
