"""The cvxpy form of the one description of the model: DCP/DPP-checked,
independent per call, and, on random poses under every combination of options,
the same optimum through cvxpy's own compilation as through the planner's
standard form (single cones and horizons)."""

from __future__ import annotations

import itertools

import cvxpy as cp
import numpy as np
import pytest
from inputs import WEIGHTS, random_covariance

from conic_planner import ConeModel, FlightCost, GeometryError, Planner, paper
from conic_planner.fixtures.scenarios import host_past_threat, random_scenario
from conic_planner.geometry.kernels import cross_speed
from conic_planner.model.costs import rate_term_present
from conic_planner.model.cvxpy_models import program_problem, solve_with_cvxpy
from conic_planner.model.options import ExtendedOptions
from conic_planner.model.uncertainty import ApexUncertainty
from conic_planner.planning.horizon import DEFAULT_ENTRY_WEIGHT, horizon_program
from conic_planner.socp.program import cone_program
from conic_planner.socp.solvers import RowSolvers, clarabel_settings, solve_once, solve_program

FLIGHT = FlightCost(0.7, 2.5, 0.4, up=(0.1, -1.0, 0.2))
#: Every combination of the options: robustness x flight cost x uncertain apex.
COMBINATIONS = list(itertools.product(["axial", "cross_section"], [False, True], [False, True]))


def test_models_are_dcp_under_dpp():
    for with_rate in (False, True):
        model = ConeModel(with_rate)
        assert model.problem.is_dcp(dpp=True)
        # The non-negative rows, the move and the cone (+ the rate's two SOCs).
        assert len(model.problem.constraints) == (5 if with_rate else 3)


def test_rate_term_is_absent_where_w3_speed_sin_phi_is_zero():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
    cone = planner.cones(paper.SCENES["B"], paper.THREAT, [0, 0, 2], 1.0)[0]
    along_axis = planner.model(cone, paper.HOST, paper.THREAT, [0, 0, 2])
    sideways = planner.model(cone, paper.HOST, paper.THREAT, [0, -5, 2])
    assert "rate_ratio" not in str(along_axis) and "rate_ratio" in str(sideways)
    no_w3 = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.5, 0.5, 0.0, 0.0))
    assert "rate_ratio" not in str(no_w3.model(cone, paper.HOST, paper.THREAT, [0, -5, 2]))


def test_model_returns_an_independent_problem_per_call():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    cones = planner.cones(paper.SCENES["B"], paper.THREAT, [0, -5, 2], 1.0)
    first = planner.model(cones[0], paper.HOST, paper.THREAT, [0, -5, 2])
    before = {p.name(): np.array(p.value, copy=True) for p in first.parameters()}
    second = planner.model(cones[1], paper.HOST, paper.THREAT, [0, -5, 2])
    assert first is not second
    for p in first.parameters():
        np.testing.assert_array_equal(p.value, before[p.name()])  # the first is untouched
    assert not all(
        np.array_equal(p.value, before[p.name()]) for p in second.parameters()
    )  # the second has its own cone's data
    first.solve(solver="CLARABEL")
    second.solve(solver="CLARABEL")
    assert first.value != second.value


def test_parameter_names_match_their_keys():
    model = ConeModel(True)
    for key, parameter in model.parameters.items():
        assert parameter.name() == key


def options_of(s, robustness, flight, uncertain, rng):
    cov = None
    if uncertain:
        depth = float(s.camera.optical_axis @ (s.threat - s.camera.position))
        cov = random_covariance(rng, 0.005 * depth)
    unc = ApexUncertainty(cov) if cov is not None else None
    return ExtendedOptions(robustness, FLIGHT if flight else None, unc)


#: Seed 1 of ("axial", flight, uncertain) holds a pose where the optimum lies 7 m
#: from the apex with the host 530 m away: ψ ≈ 160 beside Y ≈ 10⁻², where Clarabel
#: reported Solved at a J 10⁻⁶ relative above cvxpy's until ψ's column is rescaled
#: (RECIPROCAL_RESCALE).
ONE_CONE_CASES = [(*combo, seed) for combo in COMBINATIONS for seed in range(4)]


@pytest.mark.parametrize(("robustness", "flight", "uncertain", "seed"), ONE_CONE_CASES)
def test_cvxpy_and_the_standard_form_agree_for_one_cone(robustness, flight, uncertain, seed):
    """One cone's rows solved by Clarabel directly and through cvxpy's compilation
    (program_problem), on random poses (half with the host past the threat and a
    stand-off), under every combination of options."""
    rng = np.random.default_rng(4100 + seed)
    compared = 0
    for attempt in range(6):
        s = random_scenario(rng, n_ellipses=1)
        sigma = 0.0
        if attempt % 2:
            s, sigma = host_past_threat(s, rng), 5.0
        planner = Planner(s.camera, s.background_range, WEIGHTS, min_standoff=sigma)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        options = options_of(s, robustness, flight, uncertain, rng)
        speed = cross_speed(cone.normal, s.threat_velocity)
        args = (s.host, s.threat, s.threat_velocity, planner.weights, planner.refs, sigma, options)
        program = cone_program(
            [cone], *args, speed=speed, with_rate=rate_term_present(planner.weights, speed)
        )
        if isinstance(program, str):
            continue
        direct = solve_program(program, RowSolvers())
        through = solve_with_cvxpy(program_problem(program))
        assert direct.status == through.status or "inaccurate" in (direct.status, through.status)
        if direct.status != "optimal" or through.status != "optimal":
            continue
        # Two compilations of one problem, each to Clarabel's 1e-8 relative gap
        # on an objective of order one: J to 1e-6 of (1 + |J|).
        assert direct.objective == pytest.approx(
            through.objective, abs=1e-6 * (1 + abs(J := through.objective))
        )
        # The positions: J is flat to second order at its minimum, so to √1e-8 of
        # the length scale, with a factor 10 of room.
        np.testing.assert_allclose(direct.X, through.X, atol=1e-3 * program.L)
        assert np.isfinite(J)
        compared += 1
    assert compared >= 2


@pytest.mark.parametrize(("robustness", "flight", "uncertain"), COMBINATIONS)
def test_cvxpy_and_the_standard_form_agree_over_a_horizon(robustness, flight, uncertain):
    """A horizon's rows (N stacked cones and the moves that couple them), solved
    by Clarabel directly and through cvxpy, on random poses under every
    combination of options."""
    rng = np.random.default_rng(4200 + 4 * ["axial", "cross_section"].index(robustness) + flight)
    compared = 0
    while compared < 2:
        s = random_scenario(rng, n_ellipses=1)
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        steps, dt, max_speed = int(rng.integers(2, 6)), 0.5, float(rng.uniform(4.0, 15.0))
        try:
            cones = [
                planner.cones(s.ellipses, s.threat, s.threat_velocity, (k + 1) * dt)[0]
                for k in range(steps)
            ]
        except GeometryError:  # the threat leaves the view within the horizon
            continue
        options = options_of(s, robustness, flight, uncertain, rng)
        program = horizon_program(
            cones,
            s.host,
            s.threat,
            s.threat_velocity,
            dt,
            max_speed * dt,
            planner.weights,
            planner.refs,
            planner.min_standoff,
            DEFAULT_ENTRY_WEIGHT,
            options,
        )
        if isinstance(program, str):
            continue
        rows = program.rows
        settings = clarabel_settings()
        sol, status, _, _ = solve_once(
            program.q, rows.matrix(), np.array(rows.b), rows.cones, settings
        )
        problem = program_problem(program)
        problem.solve(solver=cp.CLARABEL)
        if status != "optimal" or problem.status != "optimal":
            continue
        J = program.objective(sol.x)
        # As for one cone, with the slack's price (100 per d_ref) in the
        # objective: J to 1e-6 of (1 + |J|).
        assert J == pytest.approx(problem.value, abs=1e-6 * (1 + abs(J)))
        X = next(v for v in problem.variables() if v.name() == "X").value
        # A coupled problem whose slack can trade against the moves: positions to
        # 1e-3 of the length scale, the bound of the single cone.
        np.testing.assert_allclose(program.positions(sol.x), X, atol=1e-3 * program.L)
        compared += 1
