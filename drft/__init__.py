"""drft: Dynamic Resistive Force Theory for oblique impacts of discs, ellipses and convex
polygons into granular media.

The public surface of the reduced-order solver. Pure numerics: arrays and small modules in,
arrays and small modules out; files, tables and figures live in `analysis`.

Units are SI everywhere (m, s, kg, Pa, N/m^3); forces are per unit out-of-plane length.
"""

import jax as _jax

# The solver's tolerances (rtol 1e-6, atol 1e-8 on O(1) dimensionless states) and the
# gravity-collapse tests (1e-9) are meaningless in float32: drft computes in float64.
_jax.config.update("jax_enable_x64", True)

from ._alpha import LI2013_COEFFICIENTS, li2013_generic, li2013_plate_drag_generic
from ._envelope import VALIDITY_ENVELOPE, EnvelopeRange
from ._errors import ParameterError
from ._model import ALPHA_MODELS, MEDIUM_FORMS, PAPER_ALPHA_X, Impactor, Medium, SolverSettings, default_zeta
from ._observe import Flight, Observables
from ._outcome import (
    CLASSIFIER_VERSION,
    OUTCOMES,
    OutcomeThresholds,
    classify,
    classify_observed,
    outcome_margins,
)
from ._presets import (
    BODIES,
    EARTH_GRAVITY,
    GRAIN_DENSITY,
    GRAVITY,
    IMPACTOR_RADIUS,
    PACKING_FRACTION,
    PAPER_GAMMA_S,
    PAPER_MATERIAL,
    PAPER_SIGMA_LISTED,
    Body,
    GrainMaterial,
    bond,
    froude,
    froude_scaled_speed,
    gamma_s_from_bond,
    gamma_s_from_tensile_strength,
    gravity_name,
    resolve_gravity,
    speed_from_froude,
    tensile_strength_fit,
    traction_bond,
    traction_from_bond,
)
from ._shapes import Disc, Ellipse, Polygon
from ._simulate import BatchResult, Trajectory, drft_contact, simulate, simulate_batch
from ._soil import medium_from_soil, rft_scale
from ._solver import (
    FORM_GROUPS,
    Coefficients,
    coefficients,
    evaluate_dense,
    initial_state,
    make_solver,
    tractions,
    vector_field,
)
from ._state import N_STATE, STATE, STATUS, StateIndex, Status
from ._sweep import (
    PAPER_ANGLES,
    PAPER_SPEEDS,
    SPREAD_PARAMETERS,
    DrawsResult,
    SweepResult,
    sweep,
    sweep_convergence,
    sweep_draws,
)

__version__ = "0.1.0"

__all__ = [
    "ALPHA_MODELS",
    "MEDIUM_FORMS",
    "BODIES",
    "Body",
    "BatchResult",
    "CLASSIFIER_VERSION",
    "Coefficients",
    "Disc",
    "FORM_GROUPS",
    "EARTH_GRAVITY",
    "Ellipse",
    "EnvelopeRange",
    "Flight",
    "GRAIN_DENSITY",
    "GRAVITY",
    "GrainMaterial",
    "IMPACTOR_RADIUS",
    "Impactor",
    "LI2013_COEFFICIENTS",
    "Medium",
    "OUTCOMES",
    "N_STATE",
    "Observables",
    "OutcomeThresholds",
    "PACKING_FRACTION",
    "PAPER_ALPHA_X",
    "PAPER_ANGLES",
    "PAPER_GAMMA_S",
    "PAPER_MATERIAL",
    "PAPER_SIGMA_LISTED",
    "PAPER_SPEEDS",
    "Polygon",
    "ParameterError",
    "STATE",
    "STATUS",
    "SolverSettings",
    "StateIndex",
    "Status",
    "SweepResult",
    "Trajectory",
    "VALIDITY_ENVELOPE",
    "bond",
    "classify",
    "classify_observed",
    "coefficients",
    "default_zeta",
    "drft_contact",
    "evaluate_dense",
    "froude",
    "froude_scaled_speed",
    "gamma_s_from_bond",
    "gamma_s_from_tensile_strength",
    "gravity_name",
    "initial_state",
    "li2013_generic",
    "li2013_plate_drag_generic",
    "medium_from_soil",
    "rft_scale",
    "make_solver",
    "outcome_margins",
    "resolve_gravity",
    "simulate",
    "simulate_batch",
    "speed_from_froude",
    "sweep",
    "sweep_convergence",
    "sweep_draws",
    "DrawsResult",
    "SPREAD_PARAMETERS",
    "tensile_strength_fit",
    "traction_bond",
    "traction_from_bond",
    "tractions",
    "vector_field",
]
