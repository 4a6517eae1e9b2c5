"""conic_planner: plan where a camera-carrying multirotor should fly so that a small
dark target stands out against bright background.

Implements Marquis & Woolsey, "Use of Dynamic Pose to Enhance Passive Visual
Tracking": each bright image region (an ellipse, eq. (4)) defines an elliptic cone
of host positions (eq. (12)); the weighted cost of eq. (8) is minimised over each
cone as an exact second-order-cone program, solved to global optimality by
Clarabel, and the cheapest cone is selected.
"""

from . import paper
from .camera import Camera
from .cone import EllipticCone
from .costs import (
    CostTerms,
    References,
    Weights,
    cost_terms,
    proximity_cost,
    rate_cost,
    rate_speed,
    robustness_cost,
    visibility_cost,
)
from .detection import detect_ellipses, score_map
from .ellipse import Ellipse
from .exceptions import (
    CameraError,
    ConicPlannerError,
    EllipseError,
    GeometryError,
    ImageError,
    InputError,
    ModelError,
    WeightsError,
)
from .metrics import clutter_penalized_intensity
from .model import ConeModel
from .planner import ConePlan, Planner, PlanResult
from .solver import CompiledConeModel, SolveOutcome

__version__ = "0.1.0"

__all__ = [
    "Camera",
    "CameraError",
    "CompiledConeModel",
    "ConeModel",
    "ConePlan",
    "ConicPlannerError",
    "CostTerms",
    "Ellipse",
    "EllipseError",
    "EllipticCone",
    "GeometryError",
    "ImageError",
    "InputError",
    "ModelError",
    "PlanResult",
    "Planner",
    "References",
    "SolveOutcome",
    "Weights",
    "WeightsError",
    "__version__",
    "clutter_penalized_intensity",
    "cost_terms",
    "detect_ellipses",
    "paper",
    "proximity_cost",
    "rate_cost",
    "rate_speed",
    "robustness_cost",
    "score_map",
    "visibility_cost",
]
