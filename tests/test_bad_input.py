"""Every public function refuses bad input with the package's own exception.

For each public callable, a valid call is written out; hypothesis then replaces one
argument at a time by a generated bad value (non-finite numbers, wrong types,
wrong shapes, absurd magnitudes) and the call must raise
:class:`conic_planner.InputError` (a ``ValueError``): never a raw numpy, scipy,
OpenCV or Python exception, never a silent result. The valid call itself is run
first, so that a broken fixture cannot make the test pass vacuously.
"""

from __future__ import annotations

import clarabel
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import conic_planner as cp
from conic_planner import (
    Camera,
    ConeBatch,
    EllipticCone,
    InputError,
    Planner,
    References,
    Weights,
    paper,
    scenarios,
)
from conic_planner.detection import prepare_image, score_map, visibility
from conic_planner.fixtures.baselines import axis_start, plan_nlp, solve_cone_nlp
from conic_planner.fixtures.synthetic import ellipse_coverage, render_ellipses
from conic_planner.model.cvxpy_models import ConeModel, solve_with_cvxpy
from conic_planner.model.uncertainty import robust_margin
from conic_planner.plotting.overlay import cone_surface, overlay_ellipses
from conic_planner.sim import (
    coverage_window,
    gaussian_noise,
    noise_seed,
    preset,
    render,
    render_async,
    sensor_noise,
    sphere_conic,
    sphere_coverage,
    wall_homography,
)
from conic_planner.sim.render import sphere_box, wall_depth
from conic_planner.socp.solvers import ConeRows, ConeSolver, RowSolvers, clarabel_settings

CAM = paper.CAMERA
E = paper.SCENES["B"]
PLANNER = Planner(CAM, 1000.0)
CONE = PLANNER.cones(E, paper.THREAT, [0, -5, 2], 1.0)[0]
IMG = paper.scene_image("B")
HOST, THREAT, VT = [0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [0.0, -5.0, 2.0]

NAN, INF = float("nan"), float("inf")
#: Bad for every argument below: none of them takes these.
GENERIC = [NAN, INF, -INF, None, "1", b"1", object(), {"a": 1}, 1j, [NAN, 0, 0], [[1, 2, 3, 4]] * 5]
bad = st.sampled_from(GENERIC)

# name -> (callable, valid positional args, valid keyword args, extra bad values
# per argument for those that take numbers with a domain)
WALL = preset("scene-b")
ROWS = ConeRows(2)  # min qᵀx over x ≥ (1, 1): x₀ ≥ 1, x₁ ≥ 1
ROWS.add(clarabel.NonnegativeConeT, [(np.array([1.0, 0.0]), -1.0), (np.array([0.0, 1.0]), -1.0)])
FILTER = cp.ThreatFilter(1.0, 0.5, 2.0)
FILTER.update([0.0, 0.0, 50.0])
MPC = cp.TrackingMPC(0.1, 5, 5.0, 2.0)
REF = np.zeros((5, 3))
PLAN = PLANNER.plan(E, HOST, THREAT, VT, 1.0).best
HORIZON = PLANNER.plan_horizon(E, THREAT, VT, 0.5, 3, 8.0, host=HOST).best

CASES = {
    "Camera": (Camera, (1.0, 50.0, 50.0, 128.0, 128.0), {}, {0: [0.0, -1.0, 1e-300], 1: [0.0]}),
    "Camera.with_pose": (
        CAM.with_pose,
        (),
        {"R": np.eye(3), "position": [0, 0, 0]},
        {"R": [2 * np.eye(3)], "position": [[1e9, 0, 0]]},
    ),
    "Camera.to_camera": (CAM.to_camera, ([1.0, 2.0, 3.0],), {}, {0: [[1, 2]]}),
    "Camera.depth": (CAM.depth, ([1.0, 2.0, 3.0],), {}, {}),
    "Camera.project": (CAM.project, ([1.0, 2.0, 50.0],), {}, {0: [[1, 2], [0, 0, -5]]}),
    "Camera.backproject": (
        CAM.backproject,
        ([10.0, 20.0], 100.0),
        {},
        {0: [[1, 2, 3]], 1: [0.0, -5.0, 1e300]},
    ),
    "Camera.plane_map": (CAM.plane_map, (100.0,), {}, {0: [0.0, -1.0]}),
    "Ellipse": (cp.Ellipse, (100, 100, 20, 10, 0, 255), {}, {2: [0.0, -1.0, 1e300], 0: [1e300]}),
    "Ellipse.from_shape": (
        cp.Ellipse.from_shape,
        ([0, 0], [[4, 0], [0, 1]]),
        {},
        {1: [[[1, 0], [0, -1]], [[1, 2], [3, 4]]]},
    ),
    "Ellipse.level": (E[0].level, ([[1, 2]],), {}, {0: [[1, 2, 3]]}),
    "Ellipse.contains": (E[0].contains, ([[1, 2]],), {}, {0: [[1, 2, 3]]}),
    "Ellipse.point": (E[0].point, ([0.5, 0.5],), {}, {0: [[1, 2, 3]]}),
    "Ellipse.boundary": (E[0].boundary, (16,), {}, {0: [0, -3, 2.5]}),
    "Ellipse.pixels_inside": (
        E[0].pixels_inside,
        ((256, 256),),
        {"grow": 1.0},
        {0: [(1, 2, 3), (-1, 5)]},
    ),
    "Ellipse.extents": (E[0].extents, (0.5,), {}, {0: [-100.0]}),
    "Ellipse.shrunk": (E[0].shrunk, (1.0,), {}, {0: [1e9]}),
    "EllipticCone.from_ellipse": (
        EllipticCone.from_ellipse,
        (CAM, E[0], 1000.0, [0, 0, 52]),
        {},
        {2: [0.0, 1e300], 3: [[0, 0, -5]]},
    ),
    "ConeBatch.build": (ConeBatch.build, (CAM, E, 1000.0, [0, 0, 52]), {}, {1: [E[0]]}),
    "EllipticCone.margin": (CONE.margin, ([0.0, 0.0, 0.0],), {}, {0: [[0, 0]]}),
    "EllipticCone.contains": (CONE.contains, ([0.0, 0.0, 0.0],), {}, {0: [[0, 0]]}),
    "EllipticCone.point": (CONE.point, ([0.1, 0.2], -0.1), {}, {0: [[1, 2, 3]]}),
    "EllipticCone.coordinates": (CONE.coordinates, ([1.0, 2.0, 3.0],), {}, {}),
    "EllipticCone.axial_parameter": (CONE.axial_parameter, ([1.0, 2.0, 3.0],), {}, {}),
    "EllipticCone.nearest_axis_point": (
        CONE.nearest_axis_point,
        ([1.0, 2.0, 3.0], 5.0),
        {},
        {1: [-1.0]},
    ),
    "Weights.coerce": (
        Weights.coerce,
        ((0.25, 0.25, 0.25, 0.25),),
        {},
        {0: [(1, 1, 1), (-1, 1, 1, 1)]},
    ),
    "References": (References, (50.0,), {}, {0: [0.0, -1.0]}),
    "cost_terms": (cp.cost_terms, ([1, 2, -20], CONE, HOST, THREAT, VT), {}, {1: ["cone"]}),
    "proximity_cost": (cp.proximity_cost, ([1, 2, 3], [0, 0, 0]), {}, {}),
    "robustness_cost": (cp.robustness_cost, (-0.1, 5.0), {}, {1: [0.0, -1.0]}),
    "rate_cost": (cp.rate_cost, ([1, 2, 3], [0, 0, 50], 2.0, 1000.0), {}, {3: [0.0]}),
    "transverse_speed": (
        cp.transverse_speed,
        ([0, 0, 1], [1, 2, 3]),
        {},
        {0: [[0, 0, 0]], 1: [[1e9, 0, 0]]},
    ),
    "visibility_cost": (cp.visibility_cost, (255.0,), {}, {}),
    "rate_term_present": (
        cp.rate_term_present,
        (Weights(0.25, 0.25, 0.25, 0.25), 2.0),
        {},
        {1: [-1.0]},
    ),
    "Planner": (
        Planner,
        (CAM, 1000.0),
        {"weights": (0.25,) * 4, "min_standoff": 5.0},
        {1: [0.0, 1e300], "min_standoff": [-1.0]},
    ),
    "Planner.plan": (
        PLANNER.plan,
        (E, HOST, THREAT, VT, 1.0),
        {"background_range": 1000.0},
        {
            1: [[1e9, 0, 0]],
            2: [[0, 0, -50]],
            3: [[1e300, 0, 0]],
            4: [-1.0, 1e9],
            0: [E[0], [E[0], "e"]],
            "background_range": [0.0],
            "camera": ["cam"],
        },
    ),
    "Planner.cones": (PLANNER.cones, (E, THREAT, VT, 1.0), {}, {}),
    "Planner.predict_threat": (PLANNER.predict_threat, (THREAT, VT, 1.0), {}, {}),
    "Planner.model": (PLANNER.model, (CONE, HOST, THREAT, VT), {}, {0: [None, "cone"]}),
    "Planner.evaluate": (PLANNER.evaluate, ([1, 2, -20], CONE, HOST, THREAT, VT), {}, {}),
    "Planner.axis_plan": (PLANNER.axis_plan, (0, CONE, HOST, THREAT, VT), {}, {}),
    "ConeModel": (ConeModel, (True,), {}, {0: [1, "yes"]}),
    "ConeSolver": (ConeSolver, (True,), {}, {0: [1]}),
    "clarabel_settings": (clarabel_settings, (), {"max_iter": 50}, {"max_iter": [-1]}),
    "solve_with_cvxpy": (solve_with_cvxpy, (PLANNER.model(CONE, HOST, THREAT, VT),), {}, {}),
    "select_best": (cp.select_best, ([],), {}, {0: [[1, 2]]}),
    "detect_ellipses": (
        cp.detect_ellipses,
        (IMG,),
        {
            "threshold": 128.0,
            "min_area": 25.0,
            "min_axis": 1.0,
            "max_regions": 3,
            "inscribed_fraction": 0.99,
            "canny_low": 50.0,
            "canny_high": 150.0,
            "method": "moments",
            "color_order": "rgb",
            "strict_inscribed": False,
        },
        {
            "min_area": [-1.0],
            "min_axis": [0.0, -1.0],
            "max_regions": [0, 2.5],
            "inscribed_fraction": [0.0, 1.5],
            "canny_low": [-1.0],
            "method": ["sobel"],
            "color_order": ["rbg"],
            "strict_inscribed": [1, "no"],
            0: [
                np.zeros((0, 3)),
                np.zeros((4, 4, 2)),
                np.full((4, 4), 2.0),
                np.zeros((4, 4), np.int64),
            ],
        },
    ),
    "score_map": (score_map, (IMG,), {}, {"metric": [5]}),
    "prepare_image": (prepare_image, (IMG,), {}, {}),
    "grayscale": (visibility.grayscale, (IMG.astype(np.float32),), {}, {}),
    "clutter_penalized_intensity": (
        visibility.clutter_penalized_intensity,
        (IMG.astype(np.float32),),
        {"window": 9, "weight": 1.0},
        {"window": [4, 1, 2.5], "weight": [-1.0]},
    ),
    "ellipse_coverage": (ellipse_coverage, ((64, 64), E[1]), {}, {0: [(0, 5), (5,)], 1: ["e"]}),
    "render_ellipses": (
        render_ellipses,
        ((64, 64), E),
        {"background": 0.0},
        {0: [(0, 5)], "background": [np.zeros((3, 3))]},
    ),
    "scene_image": (paper.scene_image, ("B",), {"size": 64}, {0: ["D", ["B"]], "size": [8, 2.5]}),
    "scene_ellipses": (paper.scene_ellipses, ("B",), {}, {}),
    "random_scenario": (
        scenarios.random_scenario,
        (np.random.default_rng(0),),
        {"n_ellipses": 2},
        {0: [0, np.random.RandomState(0)], "n_ellipses": [0]},
    ),
    "random_camera": (scenarios.random_camera, (np.random.default_rng(0),), {}, {}),
    "axis_start": (axis_start, (CONE, HOST), {}, {}),
    "solve_cone_nlp": (
        solve_cone_nlp,
        (PLANNER, CONE, HOST, THREAT, VT),
        {"starts": 1},
        {"starts": [0, 1.5], 0: ["planner"], 1: ["cone"]},
    ),
    "plan_nlp": (plan_nlp, (PLANNER, E, HOST, THREAT, VT, 1.0), {}, {}),
    "overlay_ellipses": (overlay_ellipses, (IMG, E), {}, {}),
    "Camera.looking_at": (
        CAM.looking_at,
        ([1.0, 2.0, 50.0],),
        {"up": [0, -1, 0], "position": [0.0, 0.0, 0.0]},
        {"up": [[0, 0, 0]], 0: [[0, 0, 0], [1e9, 0, 0]], "position": [[1e9, 0, 0], [1, 2]]},
    ),
    "gaussian_noise": (
        gaussian_noise,
        ((4, 5), 2.0),
        {"rng": np.random.default_rng(0)},
        {0: [(4, -1), (2.5,), 7], 1: [-1.0], "rng": [np.random.RandomState(0), 3]},
    ),
    "sensor_noise": (
        sensor_noise,
        (IMG, 2.0),
        {"rng": np.random.default_rng(0), "seed": 5},
        {
            0: [IMG.astype(float), [[1, 2]]],
            1: [-1.0],
            "rng": [np.random.RandomState(0)],
            "seed": [-1, 2**31, 1.5, "x"],
        },
    ),
    "noise_seed": (noise_seed, (np.random.default_rng(0),), {}, {0: [3, None]}),
    "render_async": (
        render_async,
        (CAM, WALL, THREAT, 1.5),
        {"size": (32, 24), "noise_std": 2.0, "seed": 7, "supersample": 2, "thread": True},
        {
            0: ["camera"],
            1: [IMG],
            3: [0.0, -1.0],
            "size": [(0, 5), (5,)],
            "noise_std": [-1.0],
            "seed": [-1, 2**31],
            "supersample": [0, 1.5],
            "threat_level": [-1.0, 256.0],
            "thread": ["yes", 2],
        },
    ),
    "RowSolvers": (RowSolvers, (), {"settings": clarabel_settings()}, {"settings": [3]}),
    "RowSolvers.solve": (
        RowSolvers().solve,
        (ROWS, [1.0, 0.0]),
        {},
        {0: ["rows"], 1: [[1.0], [1.0, 2.0, 3.0], [1.0, np.inf]]},
    ),
    # The closed loop's renderer.
    "render": (
        render,
        (CAM, WALL, THREAT, 1.5),
        {"size": (32, 24), "noise_std": 2.0, "rng": np.random.default_rng(0), "supersample": 2},
        {
            0: ["camera"],
            1: [IMG],
            3: [0.0, -1.0],
            "size": [(0, 5), (5,), (2.5, 4)],
            "noise_std": [-1.0],
            "supersample": [0, 1.5],
            "threat_level": [-1.0, 256.0],
        },
    ),
    "wall_homography": (wall_homography, (CAM, WALL), {}, {0: ["camera"], 1: [IMG]}),
    "wall_depth": (wall_depth, (CAM, WALL, (32, 24)), {}, {2: [(0, 5), (5,)]}),
    "sphere_conic": (sphere_conic, (CAM, THREAT, 1.5), {}, {1: [[1e9, 0, 0]], 2: [0.0, -1.0]}),
    "sphere_box": (
        sphere_box,
        (CAM, THREAT, 1.5, (32, 24)),
        {"margin": 2},
        {3: [(0, 5)], "margin": [-1, 1.5]},
    ),
    "sphere_coverage": (sphere_coverage, (CAM, THREAT, 1.5, (32, 24)), {}, {3: [(-1, 5)]}),
    "coverage_window": (
        coverage_window,
        (CAM, THREAT, 1.5, (32, 24), slice(2, 10), slice(0, 32)),
        {},
        {
            4: [slice(-1, 5), slice(5, 2), slice(0, 25), slice(0, 8, 2), slice(None, 4), 3],
            5: [slice(0, 33), slice(1.0, 4), slice(True, 4)],
        },
    ),
    "ThreatFilter": (
        cp.ThreatFilter,
        (1.0, 0.5, 2.0),
        {"gate": 0.99},
        {0: [0.0, -1.0], "gate": [0.0, 1.0, 2.0]},
    ),
    "ThreatFilter.update": (
        FILTER.update,
        ([0.0, 0.1, 50.0],),
        {"R": np.eye(3)},
        {"R": [-np.eye(3), np.eye(2), [[1, 2, 0], [0, 1, 0], [0, 0, 1]]]},
    ),
    "ThreatFilter.predict": (FILTER.predict, (0.1,), {}, {0: [-1.0, 1e9]}),
    "ThreatFilter.predicted": (FILTER.predicted, (0.5,), {}, {0: [-1.0]}),
    "measurement_from_pixel": (
        cp.measurement_from_pixel,
        (CAM, [120.0, 130.0], 50.0, 0.5, 1.0),
        {},
        {2: [0.0, -1.0], 3: [0.0, [1, 2, 3]], 4: [0.0]},
    ),
    "TrackingMPC": (
        cp.TrackingMPC,
        (0.1, 5, 5.0, 2.0),
        {"climb_weight": 2.0, "min_altitude": -1.0, "speed_norm": True},
        {0: [0.0, -1.0], 1: [0, 2.5, 5000], 2: [0.0], "speed_norm": [1]},
    ),
    "TrackingMPC.solve": (
        MPC.solve,
        ([0, 0, 0], [0, 0, 0], REF),
        {},
        {2: [np.zeros((4, 3)), np.zeros((5, 2))]},
    ),
    "Planner.plan_horizon": (
        PLANNER.plan_horizon,
        (E, THREAT, VT, 0.5, 3, 8.0),
        {"host": HOST},
        {3: [0.0, -1.0], 4: [0, 2.5, 500], 5: [0.0, -2.0]},
    ),
    "ConePlan.reference": (
        PLAN.reference,
        ([0.0, 0.5],),
        {},
        # Arrays too: a float array takes a fast path, which must refuse the same.
        {0: [[-1.0], [[1, 2], [3, 4]], np.array([0.0, -1.0]), np.array([np.nan, 0.5])]},
    ),
    "HorizonPlan.reference": (HORIZON.reference, ([0.0, 0.5],), {}, {0: [[-1.0]]}),
    "ConePlan.reference (estimate)": (PLAN.reference, ([0.0, 0.5], THREAT, VT), {}, {}),
    "HorizonPlan.reference (estimate)": (
        HORIZON.reference,
        ([0.0, 0.5], THREAT, VT),
        {"elapsed": 0.3},
        {"elapsed": [-1.0, -1e-9]},
    ),
    "cone_surface": (cone_surface, (CONE,), {"n_u": 8}, {"n_u": [1]}),
    # The planner's options.
    "Planner (options)": (
        Planner,
        (CAM, 1000.0),
        {"robustness": "cross_section", "flight_cost": (1.0, 3.0, 0.5)},
        {"robustness": ["eccentric", 1.0], "flight_cost": [(1, 2), (1, -1, 1), (0, 0, 0)]},
    ),
    "Planner.plan (options)": (
        PLANNER.plan,
        (E, HOST, THREAT, VT, 1.0),
        {"background_ranges": [900.0, 1100.0], "threat_covariance": np.eye(3), "confidence": 0.9},
        {
            "background_ranges": [[900.0], np.ones((2, 2, 2)), [900.0, -1.0]],
            "threat_covariance": [np.eye(2), -np.eye(3), np.arange(9.0).reshape(3, 3)],
            "confidence": [0.0, 1.0, 1.5],
        },
    ),
    "FlightCost": (cp.FlightCost, (1.0, 3.0, 0.5), {"up": (0, 0, 1)}, {0: [-1.0, 1e9]}),
    "FlightCost.distance": (cp.FlightCost().distance, ([1.0, 2.0, 3.0],), {}, {0: [[1, 2]]}),
    "ApexUncertainty": (
        cp.ApexUncertainty,
        (np.eye(3),),
        {"confidence": 0.95},
        {0: [-np.eye(3), np.eye(2)], "confidence": [0.0, 1.0]},
    ),
    "robust_margin": (
        robust_margin,
        ([0.0, 0.0, 0.0], CONE, cp.ApexUncertainty(np.eye(3))),
        {},
        {0: [[0, 0]]},
    ),
    "solve_cone_nlp (robust)": (
        solve_cone_nlp,
        (PLANNER, CONE, HOST, THREAT, VT),
        {"threat_covariance": np.eye(3), "starts": 1},
        {"threat_covariance": [-np.eye(3)]},
    ),
}


#: Generic values that an argument legitimately takes (None for a default, a 5 x 4
#: list for an image).
ACCEPTS = {
    ("Camera.looking_at", "position"): [None],
    ("gaussian_noise", "rng"): [None],
    ("sensor_noise", "rng"): [None],
    ("sensor_noise", "seed"): [None],
    ("render_async", "seed"): [None],
    ("render", "rng"): [None],
    ("RowSolvers", "settings"): [None],
    ("Camera.with_pose", "R"): [None],
    ("Camera.with_pose", "position"): [None],
    ("Planner.plan", 1): [None],
    ("Planner.plan", "background_range"): [None],
    ("Planner.plan (options)", 1): [None],
    ("Planner.plan (options)", "background_ranges"): [None],
    ("Planner.plan (options)", "threat_covariance"): [None],
    ("Planner (options)", "flight_cost"): [None],
    ("Planner (options)", 0): [None],  # a planner whose calls pass the camera
    ("Planner (options)", 1): [None],  # and λ
    ("Planner", 0): [None],
    ("Planner", 1): [None],
    ("solve_cone_nlp (robust)", "threat_covariance"): [None],
    ("Planner.plan_horizon", "host"): [None],
    ("ThreatFilter", "gate"): [None],
    ("TrackingMPC", "min_altitude"): [None],
    ("ThreatFilter.update", 0): [None],
    ("ThreatFilter.update", "R"): [None],
    ("detect_ellipses", "max_regions"): [None],
    ("grayscale", 0): [GENERIC[-1]],
    ("clutter_penalized_intensity", 0): [GENERIC[-1]],
}


def bad_values(name, which):
    _, _, _, extra = CASES[name]
    ok = ACCEPTS.get((name, which), [])
    return [v for v in GENERIC if not any(v is a for a in ok)] + extra.get(which, [])


def arguments(name):
    _, args, kwargs, extra = CASES[name]
    return [*range(len(args)), *kwargs], extra


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_valid_call_works(name):
    fn, args, kwargs, _ = CASES[name]
    fn(*args, **kwargs)


def call_with(name, which, value):
    fn, args, kwargs, _ = CASES[name]
    args, kwargs = list(args), dict(kwargs)
    if isinstance(which, int):
        args[which] = value
    else:
        kwargs[which] = value
    return fn(*args, **kwargs)


@pytest.mark.parametrize("name", sorted(CASES))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_bad_values_raise_the_packages_error(name, data):
    which_all, _ = arguments(name)
    if not which_all:
        pytest.skip("no arguments")
    which = data.draw(st.sampled_from(which_all), label="argument")
    value = data.draw(st.sampled_from(bad_values(name, which)), label="value")
    with pytest.raises(InputError):
        call_with(name, which, value)


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_domain_values_each_raise(name):
    # The per-argument domain violations, every one of them (not a sample).
    _, extra = arguments(name)
    for which, values in extra.items():
        for value in values:
            with pytest.raises(InputError):
                call_with(name, which, value)
