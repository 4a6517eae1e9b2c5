"""The one description of the cone SOCP (conic_planner.socp.program): the two
vectorised fast paths of conic_planner.socp.rows give its rows entry for entry on
random poses, its options add the rows the formulas ask for, and its pieces
(Program, ConeRows, length_scale) do what they say."""

from __future__ import annotations

import clarabel
import numpy as np
import pytest

from conic_planner import ApexUncertainty, GeometryError, InputError, Planner
from conic_planner.fixtures.scenarios import random_scenario
from conic_planner.geometry.cone import ConeBatch
from conic_planner.geometry.kernels import cross_speed
from conic_planner.model.costs import rate_term_present
from conic_planner.model.options import ExtendedOptions
from conic_planner.planning.horizon import DEFAULT_ENTRY_WEIGHT, horizon_program
from conic_planner.socp.program import (
    LENGTH_FLOOR,
    VARIABLES,
    ConeRows,
    Program,
    cone_program,
    length_scale,
)
from conic_planner.socp.rows import CONE_LAYOUTS, cone_problem_data, horizon_rows


def scene(seed, sigma=0.0):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng, n_ellipses=1)
    w = rng.dirichlet([1, 1, 1, 1])
    planner = Planner(s.camera, s.background_range, (w[0] + 0.3, w[1], w[2] + 0.1, w[3]))
    return rng, s, planner, sigma


@pytest.mark.parametrize("seed", range(12))
def test_the_cone_fast_path_is_the_descriptions_rows(seed):
    rng, s, planner, _ = scene(5100 + seed)
    sigma = float(rng.choice([0.0, 3.0]))
    batch = ConeBatch.build(s.camera, s.ellipses, s.background_range, s.apex)
    cone = batch.cones[0]
    speed = cross_speed(cone.normal, s.threat_velocity)
    for with_rate in (False, True):
        q, A_data, b, L, scale, offset = cone_problem_data(
            batch, 0, tuple(s.host), tuple(s.threat), speed, planner.weights, planner.refs,
            sigma, with_rate,
        )  # fmt: skip
        program = cone_program(
            [cone], s.host, s.threat, s.threat_velocity, planner.weights, planner.refs, sigma,
            speed=speed, with_rate=with_rate,
        )  # fmt: skip
        m, n, rows, cols, _ = CONE_LAYOUTS[with_rate]
        A = np.zeros((m, n))
        A[rows, cols] = A_data
        # The same arithmetic in another order: equal to rounding (1e-12 of order-one data).
        np.testing.assert_allclose(A, program.rows.matrix(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(b, program.rows.b, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(q) * scale, program.q, rtol=1e-12, atol=1e-12)
        assert offset == pytest.approx(program.constant, rel=1e-12, abs=1e-12)
        assert L == program.L
        assert [k for k, _ in program.rows.layout] == [
            "NonnegativeConeT",
            *["SecondOrderConeT"] * (4 if with_rate else 2),
        ]


@pytest.mark.parametrize("seed", range(8))
def test_the_horizon_fast_path_is_the_descriptions_rows(seed):
    rng, s, planner, _ = scene(5200 + seed)
    steps, dt, max_speed = int(rng.integers(1, 7)), 0.5, float(rng.uniform(3.0, 12.0))
    try:
        cones = [
            planner.cones(s.ellipses, s.threat, s.threat_velocity, (k + 1) * dt)[0]
            for k in range(steps)
        ]
    except GeometryError:  # the threat leaves the view within the horizon
        pytest.skip("the threat leaves the view")
    speed = cross_speed(cones[0].normal, s.threat_velocity)
    with_rate = rate_term_present(planner.weights, speed)
    program = horizon_program(
        cones, s.host, s.threat, s.threat_velocity, dt, max_speed * dt, planner.weights,
        planner.refs, planner.min_standoff, DEFAULT_ENTRY_WEIGHT,
    )  # fmt: skip
    q, A, b, constant = horizon_rows(
        steps, with_rate, [c.apex for c in cones], cones, s.host, s.threat, s.threat_velocity,
        dt, speed, max_speed, planner.weights, planner.refs, planner.min_standoff,
        DEFAULT_ENTRY_WEIGHT, program.L,
    )  # fmt: skip
    np.testing.assert_allclose(A, program.rows.matrix(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(b, program.rows.b, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q, program.q, rtol=1e-12, atol=1e-12)
    assert constant == pytest.approx(program.constant, rel=1e-12, abs=1e-12)


def test_length_scale_is_one_rule():
    apex = np.zeros(3)
    assert length_scale([3.0, 4.0, 0.0], apex, 1.0, 100.0) == 5.0
    assert length_scale([0.3, 0.4, 0.0], apex, 2.0, 100.0) == 2.0
    assert length_scale([0.0, 0.0, 0.0], apex, 0.0, 100.0) == LENGTH_FLOOR * 100.0


def test_each_option_adds_its_variables_and_rows():
    _, s, planner, _ = scene(5300)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    args = (s.host, s.threat, s.threat_velocity, planner.weights, planner.refs, 0.0)
    cov = 0.01 * np.eye(3)
    layouts = {}
    for name, options in {
        "paper": ExtendedOptions(),
        "cross": ExtendedOptions("cross_section"),
        "robust": ExtendedOptions(uncertainty=ApexUncertainty(cov)),
    }.items():
        program = cone_program([cone], *args, options, speed=1.0, with_rate=True)
        assert set(program.names) <= set(VARIABLES)
        layouts[name] = program
    assert "cone_norm" not in layouts["paper"].names
    assert "cone_norm" in layouts["cross"].names and "reciprocal" not in layouts["cross"].names
    assert {"cone_norm", "reciprocal"} <= set(layouts["robust"].names)
    on_axis = cone_program([cone], *args, speed=1.0, with_rate=True, on_axis=True)
    assert "rate_ratio" not in on_axis.names  # §III.E: the distance alone
    zero = [lay for lay in on_axis.rows.layout if lay[0] == "ZeroConeT"]
    assert zero == [("ZeroConeT", 2)]  # H(Y − A) = 0
    assert "rows" in str(on_axis) and "ZeroConeT" in str(on_axis)


def test_an_ellipsoid_reaching_the_background_is_a_message():
    _, s, planner, _ = scene(5400)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    D = float(cone.plane_distance)
    huge = ApexUncertainty((D) ** 2 * np.eye(3))  # κ√(nᵀΣn) ≫ D
    out = cone_program(
        [cone], s.host, s.threat, s.threat_velocity, planner.weights, planner.refs, 0.0,
        ExtendedOptions(uncertainty=huge), speed=1.0, with_rate=True,
    )  # fmt: skip
    assert isinstance(out, str) and "background plane" in out


def test_cone_rows_assemble_a_dense_standard_form():
    rows = ConeRows(2)
    rows.add(clarabel.NonnegativeConeT, [({0: 1.0}, -1.0), ({1: 2.0}, 0.5)], "x ≥ 1, 2y ≥ −½")
    rows.add(clarabel.SecondOrderConeT, [({0: 1.0, 1: 1.0}, 0.0), ({}, 1.0)], "x + y ≥ 1")
    np.testing.assert_array_equal(rows.matrix(), [[-1, 0], [0, -2], [-1, -1], [0, 0]])
    A_data, b = rows.dense_data()
    np.testing.assert_array_equal(A_data, [-1, 0, -1, 0, 0, -2, -1, 0])  # column-major
    np.testing.assert_array_equal(b, [-1, 0.5, 0, 1])
    assert [(label, start, size) for label, _, start, size in rows.blocks()] == [
        ("x ≥ 1, 2y ≥ −½", 0, 2),
        ("x + y ≥ 1", 2, 2),
    ]


def test_program_positions_and_objective():
    _, s, planner, _ = scene(5500)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    program = cone_program(
        [cone], s.host, s.threat, s.threat_velocity, planner.weights, planner.refs, 0.0,
        speed=0.0, with_rate=False,
    )  # fmt: skip
    x = np.zeros(program.rows.n)
    x[0:3] = (1.0, 2.0, 3.0)
    np.testing.assert_allclose(program.positions(x), [cone.apex + program.L * x[0:3]])
    assert program.objective(x) == pytest.approx(program.q @ x + program.constant)
    assert program.column(0, "move") == 3


def test_a_rescaled_program_is_the_same_problem():
    # x_j = s_j x̂_j on a non-position column: the same optimum and J, through
    # Clarabel, for scales from 10⁻² to 10³ (the solve's own tolerance: 1e-7 of J).
    from conic_planner.socp.solvers import RowSolvers, solve_program

    rng = np.random.default_rng(77)
    s = random_scenario(rng, n_ellipses=1)
    planner = Planner(s.camera, s.background_range, (0.25, 0.25, 0.25, 0.25))
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    program = cone_program(
        [cone],
        s.host,
        s.threat,
        s.threat_velocity,
        planner.weights,
        planner.refs,
        0.0,
        speed=1.0,
        with_rate=True,
    )
    want = solve_program(program, RowSolvers())
    assert want.status == "optimal"
    for name in ("move", "rate_ratio"):
        for scale in (1e-2, 10.0, 1e3):
            scaled = program.rescaled({program.column(0, name): scale})
            got = solve_program(scaled, RowSolvers())
            assert got.status == "optimal"
            assert got.objective == pytest.approx(want.objective, rel=1e-7)
            np.testing.assert_allclose(got.X, want.X, atol=1e-3 * program.L)
    x = np.arange(program.width, dtype=float)
    j = program.column(0, "move")
    assert Program.unscale(x, {j: 4.0})[j] == 4.0 * x[j]
    with pytest.raises(InputError, match="position columns"):
        program.rescaled({0: 2.0})
