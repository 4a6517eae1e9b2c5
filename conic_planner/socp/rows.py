"""The two hot paths of the planner, written out and vectorised: the rows of
:func:`~conic_planner.socp.program.cone_program` for the paper's model of one cone
(scalar arithmetic, at most 15 rows and 6 columns, every cone of every frame) and
for the horizon without options (every step's block at once).

They are that description's rows entry for entry, in its order of variables and
rows and with its length scale (:func:`~conic_planner.socp.program.length_scale`);
tests/test_rows.py compares them on random poses, so the fast paths cannot drift
from the one model.

The paper's model of one cone (:func:`cone_problem_data`) is written in
coordinates centred on the apex and scaled by a length L,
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
divided by its largest coefficient.
"""

from __future__ import annotations

import math

import clarabel
import numpy as np

from conic_planner.geometry.cone import ConeBatch
from conic_planner.model.costs import References, Weights
from conic_planner.socp.program import LENGTH_FLOOR

__all__ = [
    "CONE_LAYOUTS",
    "cone_layout",
    "cone_problem_data",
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
    L = max(length, min_standoff, LENGTH_FLOOR * D)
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
    constant = weights.robustness + weights.visibility * vis - float(np.sum(g * nA))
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
