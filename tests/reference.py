"""An independent model of the paper's geometry, for the tests (not conftest).

These helpers re-derive eqs. (4)–(7) and (12) with plain NumPy, without calling
conic_planner's geometry, so that tests compare the package against an
independent implementation.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np

from conic_planner import Camera, Ellipse
from conic_planner.fixtures.scenarios import Scenario
from conic_planner.geometry.cone import ConeGeometry
from conic_planner.model.uncertainty import robust_bound


def intrinsic_matrix(cam: Camera) -> np.ndarray:
    """K of eq. (6), written out again."""
    return np.array(
        [[cam.f * cam.sx, cam.f * cam.skew, cam.ox], [0.0, cam.f * cam.sy, cam.oy], [0, 0, 1.0]]
    )


def world_point_of_pixel(cam: Camera, lam: float, px: np.ndarray) -> np.ndarray:
    """Invert eq. (6) for pixels ``px`` (n, 2) on the plane at depth λ."""
    K = intrinsic_matrix(cam)
    h = np.column_stack([px, np.ones(len(px))])
    Xc = lam * np.linalg.solve(K, h.T).T  # camera coordinates, z = λ
    return cam.position + Xc @ cam.R  # Rᵀ Xc, row-wise


def pixel_of_world_point(cam: Camera, X: np.ndarray) -> np.ndarray:
    """Eq. (6) forward: world points (n, 3) to pixels (n, 2)."""
    Xc = (X - cam.position) @ cam.R.T
    h = Xc @ intrinsic_matrix(cam).T
    return h[:, :2] / h[:, 2:3]


def ellipse_A(e: Ellipse) -> np.ndarray:
    """A = (R(γ)ᵀ P R(γ))^{1/2} of eq. (5), via an eigendecomposition."""
    g = np.deg2rad(e.gamma_deg)
    R = np.array([[np.cos(g), -np.sin(g)], [np.sin(g), np.cos(g)]])
    S = R.T @ np.diag([e.a**2, e.b**2]) @ R
    w, V = np.linalg.eigh(S)
    return V @ np.diag(np.sqrt(w)) @ V.T


def ellipse_level(e: Ellipse, px: np.ndarray) -> np.ndarray:
    """The quadratic form of eq. (4) (≤ 1 inside)."""
    g = np.deg2rad(e.gamma_deg)
    R = np.array([[np.cos(g), -np.sin(g)], [np.sin(g), np.cos(g)]])
    M = R.T @ np.diag([1 / e.a**2, 1 / e.b**2]) @ R
    d = px - np.array([e.xc, e.yc])
    return np.einsum("ni,ij,nj->n", d, M, d)


def parametric_points(s: Scenario, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Eq. (12): X̂t + v (X_ell(u) − X̂t), X_ell the world point of pixel x_c + A u."""
    px = np.array([s.ellipse.xc, s.ellipse.yc]) + u @ ellipse_A(s.ellipse).T
    X_ell = world_point_of_pixel(s.camera, s.background_range, px)
    return s.apex + v[:, None] * (X_ell - s.apex)


def inverse_parametric(s: Scenario, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Recover (u, v) of eq. (12) for world points X by ray–plane intersection.

    The line from X through the apex meets the background plane at
    X_ell = X + t (X̂t − X); then v = 1 / (1 − t) and u = A⁻¹ (pixel(X_ell) − x_c).
    """
    n = s.camera.R[2]
    depth_X = (X - s.camera.position) @ n
    depth_apex = (s.apex - s.camera.position) @ n
    with np.errstate(divide="ignore", invalid="ignore"):  # X level with the apex
        t = (s.background_range - depth_X) / (depth_apex - depth_X)
        X_ell = X + t[:, None] * (s.apex - X)
        v = 1.0 / (1.0 - t)
    px = pixel_of_world_point(s.camera, X_ell)
    u = np.linalg.solve(ellipse_A(s.ellipse), (px - [s.ellipse.xc, s.ellipse.yc]).T).T
    return u, v


def sample_disc(rng: np.random.Generator, n: int, radius=(0.0, 1.0)) -> np.ndarray:
    """n points u with radius(‖u‖) drawn uniformly in area between the radii."""
    r = np.sqrt(rng.uniform(radius[0] ** 2, radius[1] ** 2, n))
    t = rng.uniform(0.0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def independent_cone_problem(
    cam: Camera, lam: float, e: Ellipse, host, threat, velocity, dt, weights, sigma, refs
):
    """The cone SOCP of eqs. (8)–(13) written again in cvxpy from the geometry above,
    without conic_planner's cone or model: ``X − X̂t = v (X_ell(0) − X̂t) + M z`` with
    ``‖z‖ ≤ −v`` (the cone of eq. (12) in the world ellipse's own coordinates,
    ``z = v u``) and the stand-off ``nᵀ(X − X̂t) ≤ −σ``. Returns ``(problem, X)``."""
    import cvxpy as cp

    apex = np.asarray(threat, float) + dt * np.asarray(velocity, float)
    n = cam.R[2]
    centre = np.array([e.xc, e.yc])
    A = ellipse_A(e)
    c = world_point_of_pixel(cam, lam, centre[None, :])[0]
    M = (world_point_of_pixel(cam, lam, centre + A.T) - c).T  # (3, 2): pixel axes A e_i
    radius = np.linalg.det(M.T @ M) ** 0.25  # √(ab) in the world
    X, v, z = cp.Variable(3), cp.Variable(), cp.Variable(2)
    cons = [X - apex == v * (c - apex) + M @ z, cp.norm(z) <= -v, n @ (X - apex) <= -sigma]
    w1, w2, w3, w4 = weights
    cost = w1 * cp.norm(X - host) / refs.d_ref + w2 * (refs.r_ref + v * radius) / refs.r_ref
    speed = float(np.linalg.norm(np.cross(n, velocity)))
    if w3 * speed > 0:
        cost = cost + w3 * speed / refs.v_ref * cp.inv_pos(1 - cp.norm(X - threat) / lam)
    cost = cost + w4 * (refs.I_ref - e.intensity) / refs.I_ref
    return cp.Problem(cp.Minimize(cost), cons), X


def texture_behind(wall, origin, through):
    """The wall's texture where the ray from ``origin`` through ``through`` meets
    the plane Z = distance, sampled at the nearest texture pixel (an independent
    reading of Background's geometry: texel (i, j) at X = cx + (i − (W−1)/2)·s)."""
    d = through - origin
    if d[2] == 0:
        return math.nan
    t = (wall.distance - origin[2]) / d[2]
    if t <= 0:
        return math.nan
    P = origin + t * d
    H, W = wall.texture.shape
    s = wall.scale
    i = (P[0] - wall.center[0]) / s + 0.5 * (W - 1)
    j = (P[1] - wall.center[1]) / s + 0.5 * (H - 1)
    if not (0 <= i <= W - 1 and 0 <= j <= H - 1):
        return float(wall.fill)
    return float(wall.texture[round(j), round(i)])


def good_from_log(log, wall, threshold):
    """Independently: where the ray from the host through the threat meets the wall
    (Z = distance), the texture's nearest pixel intensity ≥ threshold."""
    host = np.array([[r["host_x"], r["host_y"], r["host_z"]] for r in log])
    threat = np.array([[r["threat_x"], r["threat_y"], r["threat_z"]] for r in log])
    d = threat - host
    t = (wall.distance - host[:, 2]) / d[:, 2]
    hit = host + t[:, None] * d
    H, W = wall.texture.shape
    s = wall.width / W
    i = (hit[:, 0] - wall.center[0]) / s + (W - 1) / 2
    j = (hit[:, 1] - wall.center[1]) / s + (H - 1) / 2
    ok = (i >= 0) & (i <= W - 1) & (j >= 0) & (j <= H - 1)
    values = np.full(len(log), wall.fill)
    values[ok] = wall.texture[np.rint(j[ok]).astype(int), np.rint(i[ok]).astype(int)]
    return values >= threshold, values


def world_ellipse(cam, lam, e):
    """(p0, M): the world ellipse of pixel ellipse e on the plane at depth λ."""
    A = ellipse_A(e)
    c = np.array([e.xc, e.yc])
    pts = world_point_of_pixel(cam, lam, np.array([c, c + A[:, 0], c + A[:, 1]]))
    return pts[0], np.column_stack([pts[1] - pts[0], pts[2] - pts[0]])


def in_cone_of_apex(cam, lam, e, apex, X):
    """Ray casting: whether the line of sight from X through ``apex`` meets the
    plane at depth λ inside e's world ellipse (X in front of the apex)."""
    n = cam.R[2]
    dX, da = (X - cam.position) @ n, (apex - cam.position) @ n
    if not dX < da:
        return False
    s = (lam - dX) / (da - dX)
    P = X + s * (apex - X)
    return ellipse_level(e, pixel_of_world_point(cam, P[None, :]))[0] <= 1.0


def ray_hits_plane(camera, lam, origin, through):
    """Where the line from ``origin`` through ``through`` meets the plane at depth λ."""
    n = camera.R[2]
    d = through - origin
    t = (lam - n @ (origin - camera.position)) / (n @ d)
    return origin + t * d


def written_horizon_problem(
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
    """The horizon SOCP of one region written again in cvxpy from the formulas of
    conic_planner.planning.horizon's docstring and the options' (not from the
    package's rows), constants and all:
    ``(problem, X, s)`` with ``X`` (steps, 3) the positions and ``s`` the slacks.

    ``max_speed_dt`` is ``v_max ΔT`` [m]. The reference route of
    :meth:`Planner.plan_horizon` (the tests solve it and compare), and the form
    cvxpy checks for DCP. With ``options``
    (:class:`~conic_planner.planning.extended.ExtendedOptions`) each step's move is priced
    by the flight cost, its robustness is the cross-section clearance, and with an
    uncertain apex each step must also meet the robust condition, softened by the
    same slack: ``(margin_k(X_k) + s_k)/D_k ≥ R_k (t_k + 1 + ε_k) + R_k ε_k (1 + ε_k)/(t_k − ε_k)``
    (``t_k > ε_k`` hard); :meth:`Planner.plan_horizon` solves the same model in
    Clarabel's standard form (:func:`~conic_planner.socp.program.cone_program`).
    """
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


def edge_midpoints(region):
    """Independently, by loops: the midpoints between each pixel outside the region
    (or outside the array) and each of its 8 neighbours inside it."""
    H, W = region.shape
    pts = set()
    for j in range(-1, H + 1):
        for i in range(-1, W + 1):
            if 0 <= j < H and 0 <= i < W and region[j, i]:
                continue
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    jj, ii = j + dj, i + di
                    if (dj or di) and 0 <= jj < H and 0 <= ii < W and region[jj, ii]:
                        pts.add((i + 0.5 * di, j + 0.5 * dj))
    return np.array(sorted(pts))
