"""conic_planner: plan where a camera-carrying multirotor should fly so that a small
dark target stands out against bright background.

Implements Marquis & Woolsey, "Use of Dynamic Pose to Enhance Passive Visual
Tracking": each bright image region (an ellipse, eq. (4)) defines an elliptic cone
of host positions (eq. (12)); the weighted cost of eq. (8) is minimised over each
cone as an exact second-order-cone program, solved to global optimality by
Clarabel, and the cheapest cone is selected.

``import conic_planner`` loads NumPy and Clarabel only. OpenCV is loaded with the
first use of detection, and cvxpy when the first :class:`Planner` is built (its
models are checked then) or :class:`ConeModel` is used.
"""

from importlib import import_module

from conic_planner.exceptions import (
    CameraError,
    ConicPlannerError,
    EllipseError,
    GeometryError,
    ImageError,
    InputError,
    ModelError,
    WeightsError,
)
from conic_planner.fixtures import paper, scenarios
from conic_planner.geometry.camera import Camera
from conic_planner.geometry.cone import ConeBatch, EllipticCone
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.model.costs import (
    CostTerms,
    References,
    Weights,
    cost_terms,
    proximity_cost,
    rate_cost,
    rate_term_present,
    robustness_cost,
    transverse_speed,
    visibility_cost,
)
from conic_planner.model.flight import FlightCost
from conic_planner.model.uncertainty import ApexUncertainty
from conic_planner.planning.planner import DEFAULT_MIN_STANDOFF, Planner
from conic_planner.planning.results import (
    ConePlan,
    HorizonPlan,
    HorizonResult,
    PlanResult,
    select_best,
)
from conic_planner.socp.solvers import ConeSolver, SolveOutcome
from conic_planner.tracking.control import MPCPlan, TrackingMPC
from conic_planner.tracking.estimation import FilterUpdate, ThreatFilter, measurement_from_pixel

__version__ = "0.1.0"

#: Public names whose modules load heavy dependencies, imported on first use.
_LAZY = {
    "ConeModel": "model.cvxpy_models",
    "detect_ellipses": "detection",
    "score_map": "detection",
    "clutter_penalized_intensity": "detection.visibility",
}


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'conic_planner' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "DEFAULT_MIN_STANDOFF",
    "ApexUncertainty",
    "Camera",
    "CameraError",
    "ConeBatch",
    "ConeModel",
    "ConePlan",
    "ConeSolver",
    "ConicPlannerError",
    "CostTerms",
    "Ellipse",
    "EllipseError",
    "EllipticCone",
    "FilterUpdate",
    "FlightCost",
    "GeometryError",
    "HorizonPlan",
    "HorizonResult",
    "ImageError",
    "InputError",
    "MPCPlan",
    "ModelError",
    "PlanResult",
    "Planner",
    "References",
    "SolveOutcome",
    "ThreatFilter",
    "TrackingMPC",
    "Weights",
    "WeightsError",
    "__version__",
    "clutter_penalized_intensity",
    "cost_terms",
    "detect_ellipses",
    "measurement_from_pixel",
    "paper",
    "proximity_cost",
    "rate_cost",
    "rate_term_present",
    "robustness_cost",
    "scenarios",
    "score_map",
    "select_best",
    "transverse_speed",
    "visibility_cost",
]
