"""The planner in a loop: the camera passed per call, the host defaulting to the
camera, the minimum stand-off, and the magnitudes it is documented to handle."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import DEFAULT_MIN_STANDOFF, InputError, Planner, paper
from conic_planner.fixtures.scenarios import host_past_threat, random_rotation, random_scenario


@pytest.mark.parametrize("seed", range(20))
def test_camera_per_call_equals_a_fresh_planner(seed):
    rng = np.random.default_rng(800 + seed)
    shared = Planner(paper.CAMERA, 1000.0, (0.4, 0.2, 0.2, 0.2))
    s = random_scenario(rng, n_ellipses=3)
    per_call = shared.plan(*s.plan_args(), camera=s.camera, background_range=s.background_range)
    fresh = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2)).plan(*s.plan_args())
    assert per_call.best_index == fresh.best_index
    for a, b in zip(per_call.cones, fresh.cones, strict=True):
        assert a.status == b.status and a.inside == b.inside
        np.testing.assert_array_equal(a.cone.soc_matrix, b.cone.soc_matrix)  # same cone
        if a.found:
            # Solver iterates differ within Clarabel's 1e-8 tolerance after
            # update(); J agrees to 1e-7, X to √ of that (J is flat at its minimum).
            assert a.cost == pytest.approx(b.cost, abs=1e-7)
            scale = 1.0 + np.linalg.norm(b.position - b.cone.apex)
            np.testing.assert_allclose(a.position, b.position, atol=1e-3 * scale)


def test_host_defaults_to_the_camera_position():
    rng = np.random.default_rng(3)
    s = random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range)
    default = planner.plan(s.ellipses, None, s.threat, s.threat_velocity, s.dt)
    explicit = planner.plan(s.ellipses, s.camera.position, s.threat, s.threat_velocity, s.dt)
    for a, b in zip(default.cones, explicit.cones, strict=True):
        assert a.status == b.status
        if a.found:
            assert a.cost == pytest.approx(b.cost, abs=1e-7)
            assert a.terms.proximity == pytest.approx(
                np.linalg.norm(a.position - s.camera.position) / planner.refs.d_ref, rel=1e-9
            )


@pytest.mark.parametrize("seed", range(40))
def test_hosts_past_the_threat_keep_the_standoff(seed):
    rng = np.random.default_rng(900 + seed)
    s = host_past_threat(random_scenario(rng, n_ellipses=2), rng)
    sigma = rng.choice([DEFAULT_MIN_STANDOFF, 1.0, 20.0])
    planner = Planner(s.camera, s.background_range, min_standoff=sigma)
    result = planner.plan(*s.plan_args())
    assert result.status == "optimal"
    for plan in result.cones:
        assert plan.status in ("optimal", "unbounded", "outside_rate_domain"), plan.message
        if not plan.found:
            continue
        assert plan.verified
        # Independently: σ in front of the apex along the optical axis, hence at
        # least σ from it; never the apex (a collision).
        # (1e-12: the round-off of one subtraction and dot product in metres.)
        ahead = float(s.camera.R[2] @ (s.apex - plan.position))
        assert ahead >= sigma * (1 - 1e-12)
        assert np.linalg.norm(plan.position - s.apex) >= sigma * (1 - 1e-12)


def test_a_host_at_the_threat_is_planned_away_from_it():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    apex = np.array([0.0, 0.0, 52.0])
    result = planner.plan(paper.SCENES["B"], apex, paper.THREAT, [0, 0, 2], 1.0)
    for plan in result.cones:
        assert plan.found and plan.inside  # the apex belongs to every cone
        assert np.linalg.norm(plan.position - apex) >= DEFAULT_MIN_STANDOFF * (1 - 1e-12)


def scaled(s, k):
    """The scenario with every length multiplied by k (speeds too, but capped at
    10⁴ m/s by stretching ΔT instead): the same geometry at another scale."""
    cam = s.camera.with_pose(position=s.camera.position * k)
    v = s.threat_velocity * k
    f = max(1.0, float(np.abs(v).max()) / 1e4)
    threat = cam.position + (s.threat - s.camera.position) * k
    host = cam.position + (s.host - s.camera.position) * k
    return cam, s.background_range * k, host, threat, v / f, s.dt * f


@pytest.mark.parametrize("k", [1e-2, 1.0, 1e2, 1e3, 4e3])
def test_every_documented_scale_gives_verified_plans(k):
    # Tested ranges (docs, Concepts): λ up to 10⁷ m, coordinates up to 10⁷ m, speeds up
    # to 10⁴ m/s; hosts within λ of the threat.
    for seed in range(40):
        rng = np.random.default_rng(1300 + seed)
        s = random_scenario(rng, n_ellipses=2)
        cam, lam, host, threat, v, dt = scaled(s, k)
        planner = Planner(cam, lam, min_standoff=DEFAULT_MIN_STANDOFF * k)
        for plan in planner.plan(s.ellipses, host, threat, v, dt).cones:
            assert plan.status in ("optimal", "unbounded"), (seed, plan.status, plan.message)
            assert not plan.found or plan.verified


@pytest.mark.parametrize("seed", range(30))
def test_hosts_up_to_lambda_away_are_planned(seed):
    rng = np.random.default_rng(1500 + seed)
    s = random_scenario(rng)
    d = rng.normal(size=3)
    host = s.apex + d / np.linalg.norm(d) * rng.uniform(0.1, 0.9) * s.background_range
    planner = Planner(s.camera, s.background_range)
    for plan in planner.plan(s.ellipses, host, s.threat, s.threat_velocity, s.dt).cones:
        assert plan.status in ("optimal", "unbounded", "outside_rate_domain")
        assert not plan.found or plan.verified


def test_magnitudes_outside_the_documented_range_are_refused():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    E = paper.SCENES["B"]
    with pytest.raises(InputError, match=r"host must have components of magnitude ≤ 1e\+07"):
        planner.plan(E, [1e9, 0, 0], paper.THREAT, [0, 0, 2], 1.0)
    with pytest.raises(InputError, match=r"threat_velocity must have components"):
        planner.plan(E, paper.HOST, paper.THREAT, [0, 1e308, 0], 1.0)
    with pytest.raises(InputError, match=r"background_range must lie in"):
        Planner(paper.CAMERA, 1e300)
    with pytest.raises(InputError, match=r"pixel focal length f·sx must lie in"):
        type(paper.CAMERA)(1e-300, 1e-300, 50, 128, 128)
    with pytest.raises(InputError, match=r"position must have components"):
        paper.CAMERA.with_pose(R=random_rotation(np.random.default_rng(0)), position=[0, 0, 1e8])


def test_a_planner_without_a_camera_plans_with_the_calls_camera():
    # Planner(None, None) with camera and λ passed on every call gives the plans of
    # a Planner that holds them; a call that passes neither gets the package's error.
    from conic_planner import CameraError, GeometryError, paper

    held = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    bare = Planner()
    args = (paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
    want = held.plan(*args)
    got = bare.plan(*args, camera=paper.CAMERA, background_range=paper.BACKGROUND_RANGE)
    assert got.best_index == want.best_index
    np.testing.assert_array_equal(got.best.position, want.best.position)
    with pytest.raises(CameraError, match="no camera"):
        bare.plan(*args, background_range=paper.BACKGROUND_RANGE)
    with pytest.raises(GeometryError, match="no background_range"):
        bare.plan(*args, camera=paper.CAMERA)
    with pytest.raises(GeometryError, match="no background_range"):
        bare.plan(*args, camera=paper.CAMERA, background_ranges=np.zeros((256, 256)))
