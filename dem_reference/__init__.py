"""dem_reference: a small LAMMPS DEM of the paper's system, and its bundled dataset.

Decks are generated from typed parameters; every stage (bed, gravity change, cohesion,
impact, plate drag, tensile test) is a checkpoint in a cache outside the work tree. The
bundled tables live in `dem_reference/data/`; `drft dem reference` regenerates them.
"""

from ._engine import DemError, lammps_version, load_lammps, run_deck
from ._maps import MAP_DIR, MAP_PLANS, MapPlan, export_map, run_map
from ._params import (
    BedSpec,
    ImpactSpec,
    Numerics,
    PlateSpec,
    Protocol,
    TensileSpec,
    burns_time_step,
    hertz_collision_time,
    similarity_groups,
    stable_hash,
    time_step,
)
from ._pipeline import (
    Stage,
    add_cohesion,
    cache_root,
    change_gravity,
    local_surface,
    run_impact,
    run_plate,
    run_tensile,
    settle_bed,
    similar_bed,
    similar_material,
    surface_profile,
)
from ._reference import DATA_DIR, REFERENCE_PLAN, ReferencePlan, export_reference, run_reference
from ._summary import SURFACE_CONTACT_HEIGHT, impact_outcome, load_reference, reference_summary

__all__ = [
    "BedSpec",
    "DATA_DIR",
    "DemError",
    "ImpactSpec",
    "MAP_DIR",
    "MAP_PLANS",
    "MapPlan",
    "Numerics",
    "PlateSpec",
    "Protocol",
    "REFERENCE_PLAN",
    "SURFACE_CONTACT_HEIGHT",
    "ReferencePlan",
    "Stage",
    "TensileSpec",
    "add_cohesion",
    "burns_time_step",
    "cache_root",
    "change_gravity",
    "export_map",
    "export_reference",
    "hertz_collision_time",
    "impact_outcome",
    "load_reference",
    "reference_summary",
    "lammps_version",
    "load_lammps",
    "local_surface",
    "run_deck",
    "run_impact",
    "run_plate",
    "run_map",
    "run_reference",
    "run_tensile",
    "settle_bed",
    "similar_bed",
    "similarity_groups",
    "stable_hash",
    "similar_material",
    "surface_profile",
    "time_step",
]
