"""One exporter of the DEM's bundled tables: the reference, the behaviour maps, the arms, the pad.

An export turns the stages the cache holds into compact tables, each CSV with its
`<file>.units.json`, and a `provenance.json`. It computes nothing and never writes to the
cache (stages are looked up with the hashes the plans compute them with, and verified).

The target folder (`out`) must be empty, new, or a previous export of the same kind: the
kind and every file it wrote (rows and sha256) are in its `provenance.json` (an export made
before checksums is recognised by its command and checked for consistency instead). An
export writes only its own files there: the maps and arms folders inside the reference's,
and any other file, are left alone. A damaged target (a table changed, emptied, deleted or
unreadable since its export) is refused unless `replace`.

An export adds to what the target holds: every row of the target whose stage the cache
lacks is kept as it is (the bundle carries runs computed elsewhere), a run the cache holds
is taken from the cache, and new runs are added. `replace=True` keeps only the cache's
runs; the previous files it drops or changes are first copied to a backup folder beside
the target. The provenance lists which rows came from the cache and which were carried.

Files are written whole and as a set (`drft._files.write_files`): an export that fails
leaves the target as it was, with no temporary file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
import typing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from drft._errors import ParameterError
from drft._files import write_files
from drft._presets import GRAIN_DENSITY, GRAVITY, IMPACTOR_RADIUS, GrainMaterial, froude, gravity_name

from ._audit import AUDIT_COLUMNS, AUDIT_UNITS, audit_frame, audit_record
from ._cache import Stage, StageMissing, cache_root, file_sha256, lookup_only
from ._engine import DemError, lammps_version
from ._graph import run_serial
from ._impact import _run_decks, resumed_from
from ._params import BedSpec, Protocol, as_record, similarity_groups

__all__ = [
    "export_reference",
    "export_map",
    "export_arms",
    "export_pad",
    "check_export_target",
    "verify_export",
    "impact_record",
    "plate_row",
    "tensile_row",
    "stage_groups",
    "audit_fields",
    "bed_row",
    "arm_row",
    "arm_bed_row",
    "pad_row",
    "control_divergence",
    "EXPORT_KINDS",
    "UNITS",
]

#: Provenance format of the exports written here (1: before kinds and checksums).
EXPORT_FORMAT = 2

#: Stage kinds that are beds (exported to beds.csv).
BED_KINDS = ("settle", "gravity", "cohesion", "similar", "relax", "ramp")


@dataclass(frozen=True)
class _Table:
    """A table of an export: `key` names the columns that identify a row (row tables);
    a record table has `runs`, the row table whose runs its rows belong to (by run_id)."""

    name: str
    key: tuple[str, ...] = ()
    runs: str | None = None
    float_format: str = "%.9g"
    audit: str | None = None  # the kind of row `audit_frame` audits (row tables)
    units: tuple[tuple[str, str], ...] = ()  # this table's own units of shared column names


#: The tables of each kind of export, in writing order.
EXPORT_TABLES: dict[str, tuple[_Table, ...]] = {
    "reference": (
        _Table("beds", ("bed_id",), audit="bed"),
        _Table("impact_runs", ("run_id",), audit="impact"),
        _Table("impact_trajectories", runs="impact_runs"),
        _Table("plate_runs", ("run_id",), audit="plate"),
        _Table("plate_records", runs="plate_runs"),
        _Table("tensile_runs", ("run_id",), audit="tensile"),
        _Table("tensile_records", runs="tensile_runs"),
        _Table("control_divergence"),  # derived from the impacts (`control_divergence`)
    ),
    "maps": (
        _Table("map_runs", ("run_id",), audit="impact"),
        _Table("map_trajectories", runs="map_runs", float_format="%.7g"),
    ),
    "arms": (
        # A stage two series share has a row in each (its trajectory is stored once).
        _Table("arm_runs", ("series", "run_id"), audit="impact"),
        _Table("arm_beds", ("bed_id",), audit="bed"),
        _Table("arm_trajectories", runs="arm_runs", float_format="%.7g"),
        _Table("arm_plate_runs", ("series", "run_id"), audit="plate"),
        _Table("arm_plate_records", runs="arm_plate_runs"),
    ),
    "pad": (
        _Table("pad_runs", ("run_id",), audit="impact"),
        _Table(
            "pad_trajectories",
            runs="pad_runs",
            float_format="%.7g",
            units=(
                ("x", "m (the pad's centre of mass, unwrapped)"),
                ("z", "m (the pad's centre of mass above the local surface)"),
                ("phi", "rad (the pad's rotation, counter-clockwise; 0 flat at release)"),
                ("contacts", "- (member-grain contacts of the pad, interval mean)"),
                ("fx", "N (contact force on the pad, interval mean)"),
                ("fz", "N (contact force on the pad, interval mean)"),
            ),
        ),
    ),
}
EXPORT_KINDS = tuple(EXPORT_TABLES)
#: The command that made an export before kinds were recorded, by kind.
_LEGACY_COMMANDS = {
    "reference": ("drft dem reference", "drft dem control"),
    "maps": ("drft dem map",),
    "arms": ("drft dem arms",),
    "pad": ("drft dem pad",),
}

BED_UNITS = (
    "SI: m, s, kg, N, J; discs of out-of-plane length L (column `length`), masses rho pi r^2 L, "
    "point-contact forces in N"
)
OUT_OF_PLANE_NOTE = (
    "LAMMPS 2D discs carry point-contact forces: every disc is a rod of length L. `density/disc 2600` alone "
    "(what the paper's decks imply) is L = 1 m; the paper's tensile normalisation implies L = 2 r_mean and its "
    "plate area 10 mm. Pi_E = E*/(rho g L) and the grain Bond number depend on L."
)

#: Unit of every column of the exported tables (written to each CSV's `.units.json`).
UNITS: dict[str, str] = {
    # identities and labels
    "run_id": "- (<stage kind>-<stage key>)",
    "deck": "- (version of the LAMMPS decks that ran the stage: dem_reference._decks.DECK_VERSION)",
    "bed_id": "- (stage key of the bed)",
    "stage": "- (stage kind)",
    "parent": "- (stage key of the parent bed)",
    "gravity": "- (gravity name)",
    "arm": "- (kind of run)",
    "series": "- (arms series)",
    "protocol": "- (tensile protocol: paper or unloaded)",
    "seed": "- (bed seed)",
    "impactor_cohesion": "- (disc-grain cohesion on)",
    "at_rest": "- (passed the rest criterion)",
    "bed_at_rest": "- (the bed passed the rest criterion)",
    "steady": "- (in the steady window)",
    # gravity, cohesion and groups
    "g": "m/s^2",
    "gamma_s": "J/m^2",
    "bennu_gamma_s": "J/m^2 (gamma_s on Bennu with the run's Bond number)",
    "bond_dem": "- (rho g a^2 / gamma_s; empty when gamma_s = 0)",
    "pi_e": "- (E* / (rho g L))",
    "pi_eta": "- (eta_n0 sqrt(a/g))",
    "adhesion_elastic": "- (gamma_s / (E* r_mean/2))",
    "length": "m (out-of-plane L)",
    "length_over_a": "-",
    "r_mean_over_a": "-",
    "dt_over_t": "- (dt / sqrt(a/g))",
    "youngs_modulus": "Pa",
    "eta_n0": "1/s",
    # the impact
    "speed": "m/s",
    "speed_earth": "m/s (Earth speed of the map cell)",
    "froude": "-",
    "angle_deg": "deg",
    "radius": "m",
    "location": "- (fraction of bed width)",
    "disc_mass": "kg",
    "surface_height": "m",
    "release_x": "m",
    "release_z": "m",
    "u0": "m/s",
    "w0": "m/s",
    "t_end": "s",
    "t_unit": "s (sqrt(a/g))",
    "bed_ke_fraction": "- (bed KE / impactor KE)",
    "bed_ke_ratio": "m g r_mean (bed KE per grain)",
    "bed_rest_rms": "sqrt(g r_mean)",
    "contacts_start": "- (grain-grain contacts at release)",
    "contacts_end": "- (grain-grain contacts at the end)",
    "contacts_broken": "-",
    "contacts_formed": "-",
    "disc_force_peak": "N",
    "energy_start": "J",
    "energy_dissipated": "J",
    # the pad (`PadShape`; its row's `radius` is its half-width a)
    "pad_width": "m (w = 2a)",
    "pad_thickness": "m (h)",
    "pad_mass": "kg (rho L w h, the rigid body's)",
    "pad_inertia": "kg m^2 (m (w^2 + h^2) / 12 about the centre, the rigid body's)",
    "pad_mass_integrated": "kg (2 KE / v^2 of the body as LAMMPS integrates it)",
    "pad_inertia_integrated": "kg m^2 (2 E_rot / omega^2 of the body as LAMMPS integrates it)",
    "pad_omega_max": "rad/s (largest |omega| of the run)",
    "pad_members": "- (member discs of the clump)",
    "pad_member_radius": "m",
    "pad_member_spacing": "m (between neighbouring members of a row)",
    "pad_corner_radius": "m (the clump's corners are rounded to the member radius)",
    "pad_scallop_depth": "m (of the faces between neighbouring members)",
    "pad_corner_area": "m^2 (rectangle area missing at the four corners)",
    "pad_area": "m^2 (w h)",
    "pad_clump_strain": "- (largest |d/d0 - 1| of the distance between the first and last member)",
    # beds
    "n_grains": "-",
    "packing_fraction": "-",
    "surface_roughness": "m",
    "bed_depth": "m",
    "ke_per_grain": "J",
    "ke_ratio": "- (m g r_mean)",
    "rest_rms_max": "sqrt(g r_mean)",
    "rest_limit": "sqrt(g r_mean)",
    # numerics
    "dt": "s",
    "steps": "-",
    "rows": "- (record rows of the stage)",
    "wall_s": "s",
    "resumed": "- (times the run was restarted: after a Non-numeric atom coords crash, its rerun with checkpoints or a resume from one; after its process stopped, a resume from one)",
    # trajectories
    "t": "s",
    "x": "m",
    "z": "m (disc centre above the local surface)",
    "phi": "rad",
    "u": "m/s",
    "w": "m/s",
    "omega": "rad/s",
    "contacts": "- (grains touching the disc, interval mean)",
    "fx": "N",
    "fz": "N",
    # plates
    "height": "m",
    "top_depth": "m",
    "distance": "m",
    "ramp": "- (plate heights)",
    "plate_froude": "- (v / sqrt(g h))",
    "steady_rows": "-",
    "displacement": "m",
    "depth_top": "m",
    "depth_bottom": "m",
    "depth_centroid": "m",
    "stress_x": "Pa",
    "stress_z": "Pa",
    # tensile tests
    "unload": "t_g (sqrt(r_mean/g))",
    "layer": "m",
    "peak_force": "N",
    "peak_stress": "Pa",
    "peak_stress_paper": "Pa (force / (W 2 r_mean))",
    "peak_displacement": "m",
    "initial_force": "N",
    "final_force": "N",
    "contacts_loaded": "-",
    "contacts_unloaded": "-",
    "force": "N",
    "stress": "Pa",
    "stress_paper": "Pa (force / (W 2 r_mean))",
    # the null control's divergence
    "t_scaled": "sqrt(a/g)",
    "max_difference": "a",
    **AUDIT_UNITS,
}
#: Units of the columns of impact_runs.csv, beds.csv and map_runs.csv (in provenance.json;
#: each table's `.units.json` is complete).
COLUMN_UNITS = {
    k: UNITS[k]
    for k in (
        "g",
        "gamma_s",
        "bond_dem",
        "pi_e",
        "pi_eta",
        "adhesion_elastic",
        "length",
        "length_over_a",
        "r_mean_over_a",
        "dt_over_t",
        "speed",
        "froude",
        "angle_deg",
        "radius",
        "surface_height",
        "release_x",
        "release_z",
        "u0",
        "w0",
        "dt",
        "t_end",
        "t_unit",
        "bed_ke_fraction",
        "bed_rest_rms",
        "rest_rms_max",
        "rest_limit",
        "wall_s",
        "resumed",
        "location",
        "packing_fraction",
        "bed_depth",
        "ke_per_grain",
        "ke_ratio",
        "youngs_modulus",
        "eta_n0",
    )
}


# ------------------------------------------------------------------------- row builders


def release_deck(folder: Path) -> Path:
    """The deck of a stage folder that ran from its start: `in.lammps`, or for an impact
    continued from a checkpoint (after a crash or a stop; its earlier runs kept in
    `attempt-<n>/`), the last deck that ran from the release (a resume reads checkpoints
    a finished stage no longer has): the checkpointed rerun after a crash of a first run
    without checkpoints, the first run of an impact checkpointed from its start."""
    from_release = [d for d in _run_decks(folder) if resumed_from(d) is None]
    return from_release[-1] if from_release else folder / "in.lammps"


def classifier_version() -> str:
    """The version string of the outcome classifier that labels exported runs."""
    import drft

    return str(getattr(drft, "CLASSIFIER_VERSION", "drft.classify"))


def machine_record(command: str) -> dict:
    """Where and how an export was made: command, LAMMPS and Python versions, platform, date."""
    try:
        version = lammps_version()
    except (DemError, OSError):  # an export computes nothing: it needs no LAMMPS to run
        version = None
    return {
        "command": command,
        "lammps_version": version,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def stage_groups(st: Stage, radius: float = IMPACTOR_RADIUS) -> dict:
    """The similarity groups (`similarity_groups`) of a stage, from its own record."""
    b = dict(st.info["bed"])
    bed = BedSpec(**{**b, "material": GrainMaterial(**b["material"]), "protocol": Protocol(**b["protocol"])})
    groups = similarity_groups(bed, st.g, st.gamma_s, radius, st.info.get("dt"))
    return {**groups, "youngs_modulus": bed.material.youngs_modulus, "eta_n0": bed.material.eta_n0}


def audit_fields(info: dict, row: dict, kind: str) -> dict:
    """The audit columns (`dem_reference.AUDIT_COLUMNS`) of a run or bed row: the stage's
    own audit record (`info["audit"]`) where it has one, else the audit of what the row
    recorded (`dem_reference.audit_frame`; a stage from before the audit is judged on its
    energy at release and at the end where it has them, else `unaudited`).

    Arguments:
        info: the stage record.
        row: the row built from it.
        kind: `impact`, `bed`, `plate` or `tensile`.
    """
    rec = info.get("audit")
    if isinstance(rec, dict) and isinstance(rec.get("audit"), str):
        rec = audit_record(rec)
        return {k: rec.get(k) for k in AUDIT_COLUMNS}
    return _audit_of(row, kind)


def _audit_of(row: dict, kind: str) -> dict:
    audited = audit_frame(pd.DataFrame([{k: v for k, v in row.items() if k not in AUDIT_COLUMNS}]), kind)
    return {k: _plain(audited[k].iloc[0]) for k in AUDIT_COLUMNS}


def _plain(v):
    v = v.item() if isinstance(v, np.generic) else v
    return None if isinstance(v, float) and not math.isfinite(v) else v


def impact_record(st: Stage) -> dict:
    """One row of `impact_runs.csv` (and of `map_runs.csv`, `arm_runs.csv`) for an impact stage (SI)."""
    i, spec = st.info, st.info["impact"]
    row = {
        "run_id": f"impact-{st.key}",
        "bed_id": i["parent"],
        "gravity": gravity_name(st.g),
        "g": st.g,
        "gamma_s": st.gamma_s,
        "location": spec["location"],
        "speed": spec["speed"],
        "froude": froude(spec["speed"], st.g),
        "angle_deg": spec["angle_deg"],
        "radius": spec["radius"],
        "impactor_cohesion": spec["impactor_cohesion"],
        **stage_groups(st, spec["radius"]),
        "surface_height": i["surface_height"],
        "release_x": i["release_x"],
        "release_z": i["release_z"],
        "u0": i["u0"],
        "w0": i["w0"],
        "dt": i["dt"],
        "rows": i["rows"],
        "t_end": i["t_end"],
        "t_unit": i["t_unit"],
        "bed_ke_fraction": i["bed_ke_fraction"],
        "bed_rest_rms": i["bed_rest_rms"],
        "wall_s": i["wall_s"],
        "deck": i["deck_version"],
        # Restarts: after a crash on LAMMPS's Mindlin singularity (`_impact.RESUMABLE_ERROR`)
        # the checkpointed rerun or a resume from a checkpoint, after a stopped process
        # (`interrupted_at`) a resume; each counts one.
        "resumed": max(0, int(i.get("attempts", 1)) - 1),
    }
    return {**row, **audit_fields(i, row, "impact")}


class _Damaged(Exception):
    """A stage's files or record do not hold what the exporter reads (the reason)."""


def stage_table(st: Stage, name: str) -> pd.DataFrame:
    """A stage's record table (`trajectory.csv`, `plate.csv`, `tensile.csv`), checked
    against the row count of its record.

    Raises:
        _Damaged: the file is missing, unreadable, or has another number of rows.
    """
    try:
        t = pd.read_csv(st.path / name)
    except FileNotFoundError:
        raise _Damaged(f"{name} missing") from None
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        raise _Damaged(f"{name} unreadable") from None
    if "rows" in st.info and len(t) != st.info["rows"]:
        raise _Damaged(f"{name} has {len(t)} rows, its record {st.info['rows']}")
    return t


def _run_table(st: Stage, name: str) -> tuple[dict, pd.DataFrame]:
    """The columns every run row starts with, and the stage's record `name` with `run_id`."""
    run_id = f"{st.kind}-{st.key}"
    t = stage_table(st, name)
    t.insert(0, "run_id", run_id)
    head = {
        "run_id": run_id,
        "bed_id": st.info["parent"],
        "gravity": gravity_name(st.g),
        "g": st.g,
        "gamma_s": st.gamma_s,
    }
    return head, t


def plate_row(st: Stage) -> tuple[dict, pd.DataFrame]:
    """A plate stage's row of `plate_runs.csv` and its record (`plate.csv` with `run_id`)."""
    i = st.info
    head, t = _run_table(st, "plate.csv")
    spec = i["plate"]
    row = {
        **head,
        "speed": spec["speed"],
        "height": spec["height"],
        "top_depth": spec["top_depth"],
        "distance": float(t["displacement"].iloc[-1]),
        "ramp": spec["ramp"],
        "plate_froude": i["plate_froude"],
        "length": i["bed"]["length"],
        "steady_rows": i["steady_rows"],
        "dt": i["dt"],
        "rows": i["rows"],
        "wall_s": i["wall_s"],
        "deck": i["deck_version"],
    }
    return {**row, **audit_fields(i, row, "plate")}, t


def tensile_row(st: Stage) -> tuple[dict, pd.DataFrame]:
    """A tensile stage's row of `tensile_runs.csv` and its full record (`tensile.csv`)."""
    i = st.info
    head, t = _run_table(st, "tensile.csv")
    spec = i["tensile"]
    row = {
        **head,
        "speed": spec["speed"],
        "protocol": "unloaded" if spec.get("unload", 0.0) > 0 else "paper",
        "unload": spec.get("unload", 0.0),
        "layer": i["layer"],
        # No tensile peak is stored as "nan" (strict JSON): NaN in the table.
        "peak_force": float(i["peak_force"]),
        "peak_stress": float(i["peak_stress"]),
        "peak_stress_paper": float(i.get("peak_stress_paper", "nan")),
        "peak_displacement": float(i.get("peak_displacement", "nan")),
        "length": i["bed"]["length"],
        "initial_force": float(t["force"].iloc[0]),
        "final_force": float(t["force"].iloc[-1]),
        **{k: i.get(k, math.nan) for k in ("contacts_loaded", "contacts_unloaded", "contacts_end")},
        "dt": i["dt"],
        "rows": i["rows"],
        "wall_s": i["wall_s"],
        "deck": i["deck_version"],
    }
    return {**row, **audit_fields(i, row, "tensile")}, t


def bed_row(st: Stage) -> dict:
    """A bed stage's row of the reference's `beds.csv`."""
    i = st.info
    row = {
        "bed_id": st.key,
        "stage": st.kind,
        "parent": i.get("parent", ""),
        "gravity": gravity_name(st.g),
        "g": st.g,
        "gamma_s": st.gamma_s,
        "n_grains": i["n_grains"],
        "packing_fraction": i["packing_fraction"],
        "surface_height": i["surface_height"],
        "surface_roughness": i["surface_roughness"],
        "bed_depth": i["bed_depth"],
        "ke_per_grain": i["ke_per_grain"],
        "ke_ratio": i["ke_ratio_final"],
        "rest_rms_max": i["rest_rms_max"],
        "rest_limit": i["rest_limit"],
        "at_rest": i["at_rest"],
        **stage_groups(st),
        "dt": i["dt"],
        "steps": i["steps"],
        "wall_s": i["wall_s"],
        "deck": i["deck_version"],
    }
    return {**row, **audit_fields(i, row, "bed")}


def arm_bed_row(st: Stage) -> dict:
    """A bed stage's row of the arms' `arm_beds.csv`."""
    i = st.info
    row = {
        "bed_id": st.key,
        "stage": st.kind,
        "parent": i.get("parent", ""),
        "g": st.g,
        "gamma_s": st.gamma_s,
        "packing_fraction": i["packing_fraction"],
        "ke_ratio": i["ke_ratio_final"],
        "rest_rms_max": i["rest_rms_max"],
        "rest_limit": i["rest_limit"],
        "at_rest": i["at_rest"],
        **stage_groups(st),
        "wall_s": i["wall_s"],
        "deck": i["deck_version"],
    }
    return {**row, **audit_fields(i, row, "bed")}


#: Diagnostics of an arms impact copied into its row.
_ARM_DIAGNOSTICS = (
    "contacts_start",
    "contacts_end",
    "contacts_broken",
    "contacts_formed",
    "disc_force_peak",
    "energy_start",
    "energy_dissipated",
)


def arm_row(st: Stage, label: str) -> dict:
    """An arms impact's row of `arm_runs.csv` (its series, arm, gravity and Bond case from
    the task's label)."""
    from ._arms import parse_label

    i = st.info
    rec = {k: v for k, v in impact_record(st).items() if k not in AUDIT_COLUMNS}
    row = {
        **parse_label(label),
        **rec,
        "seed": i["bed"]["seed"],
        "disc_mass": math.pi
        * i["impact"]["radius"] ** 2
        * i["bed"]["length"]
        * i["bed"]["material"]["density"],
        "bed_at_rest": i["bed_at_rest"],
        "bed_ke_ratio": i["bed_ke_ratio"],
        **{k: i[k] for k in _ARM_DIAGNOSTICS},
    }
    return {**row, **audit_fields(i, row, "impact")}


#: The pad's record fields copied into its row (as `pad_<field>`).
_PAD_FIELDS = (
    "mass",
    "inertia",
    "mass_integrated",
    "inertia_integrated",
    "omega_max",
    "members",
    "member_radius",
    "member_spacing",
    "corner_radius",
    "scallop_depth",
    "corner_area",
    "area",
    "clump_strain",
)


def pad_row(st: Stage, label: str) -> dict:
    """A pad impact's row of `pad_runs.csv`: the disc impact's columns (`impact_record`;
    `radius` is the pad's half-width a), its series, the pad's geometry, mass and inertia
    (given and integrated), the clump's rigidity, the impact diagnostics and the audit."""
    from ._pad import parse_pad_label

    i = st.info
    rec = {k: v for k, v in impact_record(st).items() if k not in AUDIT_COLUMNS}
    a, shape = i["impact"]["radius"], i["shape"]
    row = {
        **rec,
        "series": parse_pad_label(label)["series"],
        "seed": i["bed"]["seed"],
        "pad_width": 2 * a,
        "pad_thickness": shape["thickness"] * a,
        **{f"pad_{k}": i["pad"][k] for k in _PAD_FIELDS},
        "bed_at_rest": i["bed_at_rest"],
        "bed_ke_ratio": i["bed_ke_ratio"],
        **{k: i[k] for k in _ARM_DIAGNOSTICS},
    }
    return {**row, **audit_fields(i, row, "impact")}


def control_divergence(runs: pd.DataFrame, traj: pd.DataFrame, every: float = 0.05) -> pd.DataFrame:
    """Growth of the null control's difference: for each member and Bond number, the largest
    |scaled position difference| from the Earth member up to each time.

    Arguments:
        runs: the impacts (`impact_runs.csv`: `run_id`, `arm`, `gravity`, `g`, `radius`,
            `bond_dem`); the members are the rows of arm `null-control`.
        traj: their trajectories (`impact_trajectories.csv`: `run_id`, `t`, `x`, `z`).
        every: sampling of the output [sqrt(a/g)].

    Returns:
        Columns `gravity`, `bond_dem` (empty when cohesionless), `t_scaled` [sqrt(a/g)],
        `max_difference` [a] (x and z of the disc centre, running maximum).
    """
    columns = ["gravity", "bond_dem", "t_scaled", "max_difference"]
    if not len(runs) or "arm" not in runs or not len(traj):
        return pd.DataFrame(columns=columns)
    members = runs[runs["arm"] == "null-control"]
    by_run = {rid: t for rid, t in traj.groupby("run_id", sort=False)}

    def scaled(r) -> pd.DataFrame:
        t = by_run[r["run_id"]]
        a, g = float(r["radius"]), float(r["g"])
        t_unit = math.sqrt(a / g)  # as the impact computes it
        return pd.DataFrame(
            {
                "t": t["t"].astype(float).to_numpy() / t_unit,
                "x": t["x"].astype(float).to_numpy() / a,
                "z": t["z"].astype(float).to_numpy() / a,
            }
        )

    by_bond: dict[float, dict[str, object]] = {}
    for _, r in members.iterrows():
        if r["run_id"] not in by_run:
            continue
        b = pd.to_numeric(pd.Series([r["bond_dem"]]), errors="coerce").iloc[0]
        bond = math.inf if not np.isfinite(b) else float(b)
        # Twins are members computed by one deck version: a member of another deck starts
        # from another bed, and its difference from Earth is not the control's.
        deck = str(r["deck"]) if "deck" in r.index else ""
        by_bond.setdefault((round(bond, 12), deck), {})[r["gravity"]] = r
    rows = []
    for (bond_value, _), group in by_bond.items():
        if "earth" not in group:
            continue
        ref = scaled(group["earth"])
        for name, r in group.items():
            if name == "earth":
                continue
            other = scaled(r)
            n = min(len(ref), len(other))
            diff = np.maximum.accumulate(
                np.maximum(
                    np.abs(other["x"][:n].to_numpy() - ref["x"][:n].to_numpy()),
                    np.abs(other["z"][:n].to_numpy() - ref["z"][:n].to_numpy()),
                )
            )
            step = max(1, int(round(every / max(float(ref["t"].iloc[1] - ref["t"].iloc[0]), 1e-12))))
            for k in range(0, n, step):
                rows.append(
                    {
                        "gravity": name,
                        "bond_dem": bond_value if math.isfinite(bond_value) else None,
                        "t_scaled": float(ref["t"].iloc[k]),
                        "max_difference": float(diff[k]),
                    }
                )
    return pd.DataFrame(rows, columns=columns)


# ------------------------------------------------------------------------- what the cache holds


@dataclass
class _Fresh:
    """What an export found in the cache."""

    rows: dict[str, list[dict]] = field(default_factory=dict)
    records: dict[str, dict[str, pd.DataFrame]] = field(default_factory=dict)
    decks: dict[str, Path] = field(default_factory=dict)
    tasks: dict[str, tuple[str, str]] = field(default_factory=dict)  # label -> (table, row id)
    missing: list[tuple[str, str | None]] = field(default_factory=list)  # (label, reason)
    stages: dict[str, Stage] = field(default_factory=dict)  # the stages behind the rows, by key

    @property
    def unverified(self) -> list[str]:
        """The stages read without checksums (written before the cache recorded them)."""
        return sorted(f"{s.kind}-{s.key}" for s in self.stages.values() if not s.verified)

    def add_row(self, table: str, row: dict) -> None:
        # The audit columns last, as in every bundled table.
        row = {
            **{k: v for k, v in row.items() if k not in AUDIT_COLUMNS},
            **{k: row[k] for k in AUDIT_COLUMNS if k in row},
        }
        self.rows.setdefault(table, []).append(row)

    def add_record(self, table: str, run_id: str, frame: pd.DataFrame) -> None:
        self.records.setdefault(table, {}).setdefault(run_id, frame)

    def found(self, st: Stage) -> None:
        self.stages[st.key] = st


def _lookup(call, memo: dict, root: Path, label: str, fresh: _Fresh) -> Stage | None:
    """The stage of `call` from the cache, or None with `label` listed as missing (why)."""
    try:
        return run_serial(call, memo, root)
    except StageMissing as exc:
        fresh.missing.append((label, None if exc.reason is None else f"{exc.name} {exc.reason}"))
    except DemError as exc:  # refused before any run (a plate too deep, a bed not at rest)
        fresh.missing.append((label, str(exc)))
    return None


def _build(fresh: _Fresh, label: str, st: Stage, make) -> bool:
    """Run `make()` (which reads the stage); a stage whose record or files do not hold what
    it reads is listed as missing (damaged) instead."""
    try:
        make()
    except _Damaged as exc:
        fresh.missing.append((label, f"{st.kind}-{st.key} damaged: {exc}"))
        return False
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        fresh.missing.append((label, f"{st.kind}-{st.key} damaged: stage.json ({type(exc).__name__}: {exc})"))
        return False
    fresh.found(st)
    return True


def _collect_reference(plan, root: Path) -> _Fresh:
    from ._reference import _Graph, _tasks, arm_of

    fresh, memo = _Fresh(), {}
    with lookup_only():
        tasks = list(_tasks(plan, _Graph(plan)))
        for label, call in tasks:
            st = _lookup(call, memo, root, label, fresh)
            if st is None:
                continue
            run_id = f"{st.kind}-{st.key}"
            deck = f"decks/{st.kind}-{st.key}.lammps"

            def make(st=st, label=label, run_id=run_id, deck=deck):
                if st.kind == "impact":
                    t = stage_table(st, "trajectory.csv")
                    t.insert(0, "run_id", run_id)
                    row = {**impact_record(st), "arm": arm_of(label)}
                    fresh.add_record("impact_trajectories", run_id, t)
                    fresh.add_row("impact_runs", row)
                    fresh.tasks[label] = ("impact_runs", run_id)
                elif st.kind == "plate":
                    row, t = plate_row(st)
                    fresh.add_record("plate_records", run_id, t)
                    fresh.add_row("plate_runs", row)
                    fresh.tasks[label] = ("plate_runs", run_id)
                elif st.kind == "tensile":
                    row, t = tensile_row(st)
                    # The stage keeps every sample (the peak comes from them); bundle at most ~1000.
                    fresh.add_record("tensile_records", run_id, t.iloc[:: max(1, len(t) // 1000)])
                    fresh.add_row("tensile_runs", row)
                    fresh.tasks[label] = ("tensile_runs", run_id)
                else:  # a bed task (`bed earth`): its row comes with the other beds
                    fresh.tasks[label] = ("beds", st.key)
                fresh.decks[deck] = release_deck(st.path)

            _build(fresh, label, st, make)
    for st in memo.values():
        if isinstance(st, Stage) and st.kind in BED_KINDS:
            label = f"bed {st.kind}-{st.key}"
            if _build(fresh, label, st, lambda st=st: fresh.add_row("beds", bed_row(st))):
                fresh.decks[f"decks/{st.kind}-{st.key}.lammps"] = st.path / "in.lammps"
    # A bed task whose bed row could not be built is not present.
    beds = {r["bed_id"] for r in fresh.rows.get("beds", [])}
    for label, (table, rid) in list(fresh.tasks.items()):
        if table == "beds" and rid not in beds:
            del fresh.tasks[label]
            fresh.missing.append((label, f"bed {rid} damaged"))
    return fresh


def _collect_maps(plans, root: Path) -> _Fresh:
    from ._maps import _all_cases, map_calls

    fresh, memo = _Fresh(), {}
    with lookup_only():
        for (plan, _, v, _, _), (label, call) in zip(_all_cases(plans), map_calls(plans), strict=True):
            st = _lookup(call, memo, root, label, fresh)
            if st is None:
                continue

            def make(st=st, plan=plan, v=v, label=label):
                row = {**impact_record(st), "speed_earth": v}
                t = stage_table(st, "trajectory.csv").iloc[:: plan.keep_every]
                t.insert(0, "run_id", row["run_id"])
                fresh.add_record("map_trajectories", row["run_id"], t)
                fresh.add_row("map_runs", row)
                fresh.tasks[label] = ("map_runs", row["run_id"])

            _build(fresh, label, st, make)
    return fresh


def _collect_arms(plans, root: Path) -> _Fresh:
    from ._arms import arm_tasks, parse_label

    fresh, memo = _Fresh(), {}
    with lookup_only():
        for label, call in arm_tasks(plans):
            st = _lookup(call, memo, root, label, fresh)
            if st is None:
                continue
            w = label.split()
            series = w[w.index("series") + 1] if "series" in w else "main"

            def make(st=st, label=label, w=w, series=series):
                run_id = f"{st.kind}-{st.key}"
                if st.kind == "plate":
                    row, t = plate_row(st)
                    row = {"series": series, "arm": w[1], "bennu_gamma_s": float(w[4]), **row}
                    fresh.add_record("arm_plate_records", run_id, t)
                    fresh.add_row("arm_plate_runs", row)
                    fresh.tasks[label] = ("arm_plate_runs", f"{series}/{run_id}")
                else:
                    row = arm_row(st, label)
                    t = stage_table(st, "trajectory.csv")
                    t.insert(0, "run_id", run_id)
                    fresh.add_record("arm_trajectories", run_id, t)  # a shared stage is stored once
                    fresh.add_row("arm_runs", row)
                    fresh.tasks[label] = ("arm_runs", f"{parse_label(label)['series']}/{run_id}")

            _build(fresh, label, st, make)
    for st in memo.values():
        if isinstance(st, Stage) and st.kind not in ("impact", "plate"):
            _build(
                fresh, f"bed {st.kind}-{st.key}", st, lambda st=st: fresh.add_row("arm_beds", arm_bed_row(st))
            )
    return fresh


def _collect_pad(plan, root: Path) -> _Fresh:
    from ._pad import pad_tasks

    fresh, memo = _Fresh(), {}
    with lookup_only():
        for label, call in pad_tasks(plan, only=("pad",)):
            st = _lookup(call, memo, root, label, fresh)
            if st is None:
                continue

            def make(st=st, label=label):
                row = pad_row(st, label)
                t = stage_table(st, "trajectory.csv")
                t.insert(0, "run_id", row["run_id"])
                fresh.add_record("pad_trajectories", row["run_id"], t)
                fresh.add_row("pad_runs", row)
                fresh.tasks[label] = ("pad_runs", row["run_id"])

            _build(fresh, label, st, make)
    return fresh


# ------------------------------------------------------------------------- tables as text


def _text(df: pd.DataFrame, float_format: str) -> pd.DataFrame:
    """`df` as the text an export writes: every cell a string ('' where empty)."""
    if not len(df.columns):
        return pd.DataFrame()
    return pd.read_csv(
        io.StringIO(df.to_csv(index=False, float_format=float_format)), dtype=str, keep_default_na=False
    )


def _csv_bytes(df: pd.DataFrame) -> bytes:
    return df.to_csv(index=False).encode()


def _read_text_table(path: Path) -> pd.DataFrame:
    """A CSV table as text cells.

    Raises:
        _Damaged: the file is empty (0 bytes), binary or not a CSV table.
    """
    data = path.read_bytes()
    if not data:
        raise _Damaged("is empty (0 bytes)")
    if b"\0" in data:
        raise _Damaged("is binary, not a CSV table")
    if not data.strip():
        return pd.DataFrame()
    try:
        return pd.read_csv(io.BytesIO(data), dtype=str, keep_default_na=False, encoding="utf-8")
    except (UnicodeDecodeError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise _Damaged(f"is not a CSV table ({type(exc).__name__})") from None


def _row_ids(df: pd.DataFrame, key: tuple[str, ...]) -> list[str]:
    if not len(df):
        return []
    return df[list(key)].astype(str).agg("/".join, axis=1).tolist()


# ------------------------------------------------------------------------- plans from provenance


def _tuples(v):
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v


def _from_record(cls, rec: dict):
    """The dataclass `cls` rebuilt from its `as_record` (nested dataclasses included)."""
    hints = typing.get_type_hints(cls)
    kw = {}
    for f in dataclasses.fields(cls):
        if f.name in rec:
            t, v = hints[f.name], rec[f.name]
            kw[f.name] = (
                _from_record(t, v) if dataclasses.is_dataclass(t) and isinstance(v, dict) else _tuples(v)
            )
    return cls(**kw)


def _plan_labels(kind: str, prov: dict) -> list[str] | None:
    """The task labels of the plan(s) a provenance records, in computing order (None when
    the record cannot be read back into a plan)."""
    try:
        if kind == "reference":
            from ._reference import ReferencePlan, plan_tasks

            return [label for label, _ in plan_tasks(_from_record(ReferencePlan, prov["plan"]))]
        if kind == "maps":
            from ._maps import MapPlan, map_calls

            return [label for label, _ in map_calls([_from_record(MapPlan, p) for p in prov["plans"]])]
        if kind == "pad":
            from ._pad import PadPlan, pad_tasks

            return [label for label, _ in pad_tasks(_from_record(PadPlan, prov["plan"]), only=("pad",))]
        from ._arms import ArmPlan, arm_tasks

        return [label for label, _ in arm_tasks([_from_record(ArmPlan, p) for p in prov["plans"].values()])]
    except Exception:  # noqa: BLE001 - any record that does not make a plan: labels unknown
        return None


def _label_table(kind: str, label: str) -> str:
    """The row table a task's row goes to."""
    first = label.split()[0]
    if kind == "reference":
        return {"bed": "beds", "plate": "plate_runs", "tensile": "tensile_runs"}.get(first, "impact_runs")
    if kind == "maps":
        return "map_runs"
    if kind == "pad":
        return "pad_runs"
    return "arm_plate_runs" if first == "plate" else "arm_runs"


def _exported_labels(labels: list[str], missing: Iterable) -> list[str]:
    """The labels an export holds: those not listed in its `missing` (`label` or `label (why)`)."""
    gone = [m for m in missing if isinstance(m, str)]
    names = set(gone)
    return [lb for lb in labels if lb not in names and not any(m.startswith(lb + " (") for m in gone)]


def _legacy_tasks(
    kind: str, prov: dict, tables: dict[str, pd.DataFrame]
) -> dict[str, tuple[str, str]] | None:
    """label -> (table, row id) of an export made before tasks were recorded: its plan's
    labels less its missing ones, matched in order to the rows of their table (the export
    wrote them in that order). None when the plan or the counts do not allow it."""
    labels = _plan_labels(kind, prov)
    if labels is None:
        return None
    by_table: dict[str, list[str]] = {}
    for lb in _exported_labels(labels, prov.get("missing", [])):
        by_table.setdefault(_label_table(kind, lb), []).append(lb)
    spec = {t.name: t for t in EXPORT_TABLES[kind]}
    out = {}
    for table, lbs in by_table.items():
        df = tables.get(table, pd.DataFrame())
        if table == "beds":  # the bed task is the poured bed
            df = df[df["stage"] == "settle"] if "stage" in df else df.iloc[:0]
        if any(k not in df for k in spec[table].key) and len(lbs):
            return None
        ids = _row_ids(df, spec[table].key)
        if len(ids) != len(lbs):
            return None
        out.update({lb: (table, rid) for lb, rid in zip(lbs, ids, strict=True)})
    return out


# ------------------------------------------------------------------------- the target


@dataclass
class ExportTarget:
    """A checked export target.

    Attributes:
        path: the folder the files go to (`out` with symbolic links followed).
        kind: `reference`, `maps` or `arms`.
        provenance: the previous export's provenance (None: empty or new folder).
        tables: the previous export's tables as text (empty where absent).
        problems: what is damaged in the previous export (only with `replace`).
    """

    path: Path
    kind: str
    provenance: dict | None = None
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)


def _refuse(out: Path, accepted: str) -> ParameterError:
    return ParameterError("out", str(out), accepted)


def _read_provenance(path: Path) -> dict | None:
    try:
        prov = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return prov if isinstance(prov, dict) else None


def export_kind(prov: dict) -> str | None:
    """The kind of export a provenance record describes (None: not an export's)."""
    kind = prov.get("kind")
    if kind in EXPORT_TABLES:
        return kind
    command = prov.get("command")
    if kind is None and isinstance(command, str):
        for name, prefixes in _LEGACY_COMMANDS.items():
            if command.startswith(prefixes):
                return name
    return None


def _own_files(path: Path, kind: str, prov: dict) -> list[str]:
    """The files (relative to `path`) a previous export of `kind` wrote there."""
    if isinstance(prov.get("files"), dict):
        return [*prov["files"], "provenance.json"]
    names = [f"{t.name}.csv" for t in EXPORT_TABLES[kind]]
    names += [f"{n}.units.json" for n in names]
    if kind == "reference" and (path / "decks").is_dir():
        names += [f"decks/{p.name}" for p in sorted((path / "decks").glob("*.lammps"))]
    return [n for n in [*names, "provenance.json"] if os.path.lexists(path / n)]


def _describe(data: bytes) -> str:
    if not data:
        return "empty (0 bytes)"
    if b"\0" in data:
        return "binary"
    rows = max(0, data.count(b"\n") - 1)
    return f"{rows} rows"


def verify_export(folder: Path, kind: str, *, thorough: bool = True) -> list[str]:
    """What is damaged in a previous export of `kind` in `folder` ([] when intact).

    An export with checksums (`provenance.json` `files`): every file it lists exists with
    its sha256. An older one: every table exists and (`thorough`) is a CSV table with its
    key columns, has as many rows as its plan's tasks less its missing ones, and its
    record tables hold the runs of its run tables.

    Arguments:
        folder: the export's folder.
        kind: `reference`, `maps` or `arms`.
        thorough: False checks an older export's tables only for being there.
    """
    prov = _read_provenance(Path(folder) / "provenance.json") or {}
    if not isinstance(prov.get("files"), dict) and not thorough:
        return [
            f"{t.name}.csv deleted"
            for t in EXPORT_TABLES[kind]
            if not (Path(folder) / f"{t.name}.csv").is_file()
        ]
    return _verify(Path(folder), kind, prov, parse=False)[0]


def _verify(
    path: Path, kind: str, prov: dict, parse: bool = True
) -> tuple[list[str], dict[str, pd.DataFrame]]:
    """The problems of the export in `path`, and (`parse`, or an older export) its tables as text."""
    problems: list[str] = []
    tables: dict[str, pd.DataFrame] = {}
    files = prov.get("files")
    if isinstance(files, dict):
        for rel, entry in files.items():
            f = path / rel
            if os.path.islink(f) or not f.is_file():
                problems.append(f"{rel} deleted")
                continue
            data = f.read_bytes()
            if not isinstance(entry, dict) or file_sha256(f) != entry.get("sha256"):
                rows = entry.get("rows") if isinstance(entry, dict) else None
                recorded = f", provenance.json records {rows} rows" if rows is not None else ""
                problems.append(f"{rel} changed since its export ({_describe(data)}{recorded})")
        for t in EXPORT_TABLES[kind]:
            if f"{t.name}.csv" not in files:
                problems.append(f"{t.name}.csv not in provenance.json")
        if not parse:
            return problems, tables
    for t in EXPORT_TABLES[kind]:
        f = path / f"{t.name}.csv"
        if not f.is_file():
            if not isinstance(files, dict):
                problems.append(f"{t.name}.csv deleted")
            tables[t.name] = pd.DataFrame()
            continue
        try:
            tables[t.name] = _read_text_table(f)
        except _Damaged as exc:
            if not isinstance(files, dict):
                problems.append(f"{t.name}.csv {exc}")
            tables[t.name] = pd.DataFrame()
    if isinstance(files, dict) or problems:
        return problems, tables
    # An export made before checksums: consistency of its tables and its plan (an empty
    # table, a bare newline, has no columns; the row counts below judge it).
    for t in EXPORT_TABLES[kind]:
        df = tables[t.name]
        need = t.key or (("run_id",) if t.runs else ())
        absent = [k for k in need if k not in df.columns]
        if absent and len(df.columns):
            problems.append(f"{t.name}.csv has no {absent[0]} column")
    if problems:
        return problems, tables
    for t in EXPORT_TABLES[kind]:
        if t.runs is None:
            continue
        have = set(tables[t.name]["run_id"]) if len(tables[t.name]) else set()
        runs = set(tables[t.runs]["run_id"]) if len(tables[t.runs]) else set()
        if have != runs:
            odd = sorted(have ^ runs)[0]
            problems.append(f"{t.name}.csv and {t.runs}.csv hold different runs (e.g. {odd})")
    for name, n in _legacy_counts(kind, prov).items():
        df = tables.get(name, pd.DataFrame())
        if len(df) != n:
            problems.append(f"{name}.csv has {len(df)} rows where its provenance.json records {n}")
    if kind == "reference" and isinstance(prov.get("stages"), dict):
        keys = set(prov["stages"])
        for name in ("impact_runs", "plate_runs", "tensile_runs", "beds"):
            df = tables[name]
            ids = df["bed_id" if name == "beds" else "run_id"] if len(df) else []
            odd = [rid for rid in ids if rid.split("-")[-1] not in keys]
            if odd:
                problems.append(f"{name}.csv holds runs its provenance.json does not (e.g. {odd[0]})")
    return problems, tables


def _legacy_counts(kind: str, prov: dict) -> dict[str, int]:
    """The rows an export from before checksums recorded for its tables: the reference its
    stages by kind, the arms its impacts and plates (the maps recorded none)."""
    if kind == "arms":
        return {
            name: prov[k]
            for name, k in (("arm_runs", "impacts"), ("arm_plate_runs", "plates"))
            if isinstance(prov.get(k), int)
        }
    if kind == "reference" and isinstance(prov.get("stages"), dict):
        kinds = [v.get("kind") for v in prov["stages"].values() if isinstance(v, dict)]
        return {f"{k}_runs": kinds.count(k) for k in ("impact", "plate", "tensile")}
    return {}


def check_export_target(
    out: Path, kind: str, *, root: Path | None = None, replace: bool = False
) -> ExportTarget:
    """Check a folder an export of `kind` is to write into, before anything is computed.

    Accepted: a folder that does not exist yet (inside folders that do), an empty folder,
    or a previous export of the same kind that is intact (see `verify_export`; with
    `replace`, a damaged one too). A symbolic link is followed: the files go to the folder
    it names, and the link stays.

    Arguments:
        out: the target folder.
        kind: `reference`, `maps` or `arms`.
        root: the stage cache the export reads (default `cache_root()`).
        replace: the export will keep only the cache's runs.

    Returns:
        The checked target, with the previous export's provenance and tables.

    Raises:
        ParameterError: (`out`) the folder is a file or a dangling link, is the stage cache,
            lies inside it or contains it, holds files but no export's provenance, holds
            another kind of export, an export whose provenance cannot be read, a file of the
            export that is a link or not a regular file, or is damaged (without `replace`).
    """
    if kind not in EXPORT_TABLES:
        raise ParameterError("kind", kind, f"one of {', '.join(EXPORT_TABLES)}")
    given = Path(out)
    try:
        return _check_target(given, kind, root, replace)
    except (OSError, RuntimeError) as exc:  # a name too long, a loop of links, no permission
        raise _refuse(
            given, f"a folder path that can be used ({getattr(exc, 'strerror', None) or exc})"
        ) from None


def _check_target(given: Path, kind: str, root: Path | None, replace: bool) -> ExportTarget:
    if given.is_symlink() and not given.exists():
        raise _refuse(given, "a folder (this is a symbolic link to nothing)")
    path = given.resolve()
    if path.exists() and not path.is_dir():
        raise _refuse(given, "a folder (this is an existing file)")
    caches = {cache_root().resolve()}
    if root is not None:
        caches.add(Path(root).resolve())
    for cache in sorted(caches):
        if path == cache or cache in path.parents:
            raise _refuse(
                given, f"a folder outside the DEM stage cache {cache} (an export never writes there)"
            )
        if path in cache.parents:
            raise _refuse(given, f"a folder that does not contain the DEM stage cache {cache}")
    target = ExportTarget(path, kind)
    try:
        entries = list(path.iterdir()) if path.exists() else []
    except OSError as exc:
        raise _refuse(given, f"a readable folder ({exc.strerror or exc})") from None
    if entries:
        prov_file = path / "provenance.json"
        if not prov_file.is_file():
            raise _refuse(
                given,
                f"an empty folder or a previous {kind} export (this folder holds other files and no provenance.json)",
            )
        prov = _read_provenance(prov_file)
        if prov is None:
            raise _refuse(
                given, f"an empty folder or an intact {kind} export (its provenance.json cannot be read)"
            )
        found = export_kind(prov)
        if found != kind:
            what = f"a {found} export" if found else "not an export's provenance.json"
            raise _refuse(given, f"an empty folder or a previous {kind} export (this is {what})")
        target.provenance = prov
        target.problems, target.tables = _verify(path, kind, prov)
        if target.problems and not replace:
            more = f" and {len(target.problems) - 1} more" if len(target.problems) > 1 else ""
            raise _refuse(
                given,
                f"an intact previous {kind} export (damaged: {target.problems[0]}{more}); restore it, or export "
                "with replace=True (`--replace`, which copies the old files to a backup first)",
            )
    for t in EXPORT_TABLES[kind]:
        for name in (f"{t.name}.csv", f"{t.name}.csv.units.json"):
            _regular_or_absent(given, path / name)
    _regular_or_absent(given, path / "provenance.json")
    if kind == "reference" and (
        os.path.islink(path / "decks") or (path / "decks").exists() and not (path / "decks").is_dir()
    ):
        raise _refuse(given, "a folder whose decks/ is a folder (it is a link or a file)")
    _writable(given, path)
    return target


def _writable(given: Path, path: Path) -> None:
    """Refuse a folder that cannot be written (tried, not asked: `os.access` says yes to root)."""
    base = next(q for q in (path, *path.parents) if q.exists())
    if not base.is_dir():
        raise _refuse(given, f"a folder path inside folders ({base} is a file)")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".drft-probe-", dir=base))
    except OSError as exc:
        raise _refuse(given, f"a folder that can be written ({base}: {exc.strerror or exc})") from None


def _regular_or_absent(given: Path, f: Path) -> None:
    if os.path.islink(f) or (f.exists() and not f.is_file()):
        raise _refuse(
            given, f"a folder whose {f.name} is a regular file or absent (it is a link or not a file)"
        )


# ------------------------------------------------------------------------- merging and writing


@dataclass
class _Merged:
    frame: pd.DataFrame
    cache: list[str]
    carried: list[str]
    dropped: list[str]


def _merge_rows(old: pd.DataFrame, new: pd.DataFrame, table: _Table, replace: bool) -> _Merged:
    """Rows of `old` whose key `new` lacks stay as they are (unless `replace`); the rows of
    `new` replace those with their key and the others are added, in `new`'s order."""
    key = table.key
    new_ids = _row_ids(new, key)
    old_ids = _row_ids(old, key) if len(old) and all(k in old for k in key) else []
    if replace or not old_ids:
        dropped = [i for i in old_ids if i not in set(new_ids)]
        if not len(new.columns) and len(old.columns):  # no rows left: the table keeps its header
            new = old.iloc[:0]
        return _Merged(new, new_ids, [], dropped)
    at = {rid: k for k, rid in enumerate(new_ids)}
    columns = list(old.columns) + [c for c in new.columns if c not in old.columns]
    old_rows = old.reindex(columns=columns, fill_value="")
    new_rows = new.reindex(columns=columns, fill_value="") if len(new) else new
    if "audit" in columns and "audit" not in old.columns and table.audit:
        # The carried rows predate the audit: fill their new audit cells (never their own).
        fill = pd.DataFrame(
            [_text_audit(r, table.audit) for r in old.to_dict("records")], index=old_rows.index
        )
        for c in fill.columns:
            if c not in old.columns:
                old_rows[c] = fill[c]
    parts, carried, used = [], [], set()
    for k, rid in enumerate(old_ids):
        if rid in at:
            parts.append(new_rows.iloc[[at[rid]]])
            used.add(rid)
        else:
            parts.append(old_rows.iloc[[k]])
            carried.append(rid)
    parts += [new_rows.iloc[[j]] for j, rid in enumerate(new_ids) if rid not in used]
    frame = pd.concat(parts, ignore_index=True) if parts else old_rows.iloc[:0]
    return _Merged(frame, new_ids, carried, [])


def _cell_value(v: str):
    """A text cell as the value it stands for: '' None, True/False bools, numbers floats."""
    if v == "":
        return None
    if v in ("True", "False"):
        return v == "True"
    try:
        return float(v)
    except ValueError:
        return v


def _text_audit(row: dict, kind: str) -> dict:
    """The audit cells of a text row that has none (`audit_frame` of its values)."""
    fields = _audit_of({k: _cell_value(v) for k, v in row.items()}, kind)
    return {
        k: "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else str(v)
        for k, v in fields.items()
    }


def _merge_records(
    old: pd.DataFrame, new: dict[str, pd.DataFrame], order: list[str], float_format: str
) -> pd.DataFrame:
    """The records of the runs in `order`: from `new` where it has them, else from `old`."""
    fresh = _text(pd.concat(list(new.values()), ignore_index=True), float_format) if new else pd.DataFrame()
    fresh_groups = dict(iter(fresh.groupby("run_id", sort=False))) if len(fresh) else {}
    old_groups = dict(iter(old.groupby("run_id", sort=False))) if len(old) and "run_id" in old else {}
    columns = list(old.columns) + [c for c in fresh.columns if c not in old.columns]
    parts = []
    for rid in dict.fromkeys(order):
        part = fresh_groups.get(rid, old_groups.get(rid))
        if part is not None:
            parts.append(part)
    if not parts:
        return pd.DataFrame(columns=columns) if columns else pd.DataFrame()
    return pd.concat(parts, ignore_index=True).reindex(columns=columns, fill_value="")


def _units_bytes(df: pd.DataFrame, own: tuple[tuple[str, str], ...] = ()) -> bytes:
    units = {**UNITS, **dict(own)}
    return (json.dumps({c: units.get(c, "") for c in df.columns}, indent=2) + "\n").encode()


def _n_rows(df: pd.DataFrame) -> int:
    return int(len(df))


def _stage_key(rid: str) -> str:
    return rid.rsplit("/", 1)[-1].rsplit("-", 1)[-1]


def _superseded(prev_tasks: dict, fresh_tasks: dict) -> dict[str, set[str]]:
    """Per run table, the previous export's runs of the plan tasks that the cache holds under
    another run id (the same task computed by a later deck version: `deck` column): the
    newer run replaces the older, so that a task has one run in the tables. Beds are kept:
    a carried run may still stand on an earlier bed."""
    out: dict[str, set[str]] = {}
    for label, (table, rid) in fresh_tasks.items():
        if table.endswith("beds"):
            continue
        old = prev_tasks.get(label)
        if isinstance(old, list | tuple) and len(old) == 2 and old[0] == table and old[1] != rid:
            out.setdefault(table, set()).add(old[1])
    return out


#: The deck version of the rows exported before tables had a `deck` column (deck 7): the
#: reference and the maps were computed by deck 5; an arms series by its pinned deck, else 6.
_DECK_BEFORE_COLUMN = {"reference": 5, "maps": 5, "arms": 6, "pad": 6}


def _with_deck(kind: str, prev: dict, old: pd.DataFrame) -> pd.DataFrame:
    """`old` with its `deck` column (`_DECK_BEFORE_COLUMN` for rows from before it), placed
    before the audit columns as `_Fresh.add_row` places it."""
    if not len(old) or "deck" in old.columns or "run_id" not in old.columns and "bed_id" not in old.columns:
        return old
    deck = pd.Series(str(_DECK_BEFORE_COLUMN[kind]), index=old.index)
    if kind == "arms" and "series" in old.columns:
        plans = prev.get("plans") if isinstance(prev.get("plans"), dict) else {}
        pinned = {s: p.get("deck") for s, p in plans.items() if isinstance(p, dict)}
        deck = old["series"].map(lambda s: str(pinned.get(s) or _DECK_BEFORE_COLUMN["arms"]))
    at = next((k for k, c in enumerate(old.columns) if c in AUDIT_COLUMNS), len(old.columns))
    old = old.copy()
    old.insert(at, "deck", deck)
    return old


def _with_resumed(new: pd.DataFrame, old: pd.DataFrame) -> pd.DataFrame:
    """`old` with the `resumed` column of `new`'s runs: 0 for rows exported before it (no
    run was resumed before resumes existed), after `deck` as `impact_record` places it."""
    if not len(old) or "resumed" not in new.columns or "resumed" in old.columns:
        return old
    columns = list(old.columns)
    at = (
        columns.index("deck") + 1
        if "deck" in columns
        else next((k for k, c in enumerate(columns) if c in AUDIT_COLUMNS), len(columns))
    )
    old = old.copy()
    old.insert(at, "resumed", "0")
    return old


def _export(
    kind: str,
    fresh: _Fresh,
    target: ExportTarget,
    *,
    replace: bool,
    provenance: dict,
) -> dict:
    """Merge what the cache holds with the target's export, write it, return the provenance."""
    path, prev = target.path, target.provenance or {}
    specs = {t.name: t for t in EXPORT_TABLES[kind]}
    frames: dict[str, pd.DataFrame] = {}
    merged: dict[str, _Merged] = {}
    prev_tasks = prev.get("tasks") if isinstance(prev.get("tasks"), dict) else None
    if prev_tasks is None and prev and not target.problems:
        prev_tasks = _legacy_tasks(kind, prev, target.tables) or {}
    superseded = _superseded(prev_tasks or {}, fresh.tasks)
    for t in EXPORT_TABLES[kind]:
        if t.key:
            new = _text(pd.DataFrame(fresh.rows.get(t.name, [])), t.float_format)
            old = _with_resumed(new, _with_deck(kind, prev, target.tables.get(t.name, pd.DataFrame())))
            if t.key == ("run_id",) and superseded.get(t.name) and len(old):
                old = old[~old["run_id"].isin(superseded[t.name])].reset_index(drop=True)
            merged[t.name] = _merge_rows(old, new, t, replace)
            frames[t.name] = merged[t.name].frame
    for t in EXPORT_TABLES[kind]:
        if t.runs:
            runs = frames[t.runs]
            order = list(runs["run_id"]) if len(runs) else []
            old = pd.DataFrame() if replace else target.tables.get(t.name, pd.DataFrame())
            frames[t.name] = _merge_records(old, fresh.records.get(t.name, {}), order, t.float_format)
    if kind == "reference":
        div = control_divergence(
            frames["impact_runs"],
            frames["impact_trajectories"] if len(frames["impact_trajectories"]) else pd.DataFrame(),
        )
        frames["control_divergence"] = (
            _text(div, specs["control_divergence"].float_format) if len(div) else div
        )
    # Which plan tasks the export holds: the cache's, and the previous export's that it carries.
    carried_ids = {name: set(m.carried) for name, m in merged.items()}
    carried_tasks = {
        label: (table, rid)
        for label, (table, rid) in (prev_tasks or {}).items()
        if rid in carried_ids.get(table, set()) and label not in fresh.tasks
    }
    tasks = {**carried_tasks, **fresh.tasks}
    missing = [
        label if why is None else f"{label} ({why})" for label, why in fresh.missing if label not in tasks
    ]
    # Damaged stages are named even where the previous export carries their task.
    damaged = [f"{label} ({why})" for label, why in fresh.missing if why is not None and "damaged" in why]
    # Files: tables with their units, decks, then provenance.json.
    contents: dict[str, bytes] = {}
    for t in EXPORT_TABLES[kind]:
        df = frames[t.name]
        contents[f"{t.name}.csv.units.json"] = _units_bytes(df, t.units)
        contents[f"{t.name}.csv"] = _csv_bytes(df)
    remove: list[str] = []
    if kind == "reference":
        old_decks = (
            sorted(
                f"decks/{p.name}"
                for p in (path / "decks").glob("*.lammps")
                if p.is_file() and not p.is_symlink()
            )
            if (path / "decks").is_dir()
            else []
        )
        for name, src in fresh.decks.items():
            contents[name] = src.read_bytes()
        kept_decks = [] if replace else [d for d in old_decks if d not in fresh.decks]
        remove += [d for d in old_decks if d not in fresh.decks and replace]
    else:
        kept_decks = []
    files = {}
    for name, data in contents.items():
        entry = {"sha256": _sha(data)}
        if name.endswith(".csv"):
            entry["rows"] = _n_rows(frames[name[:-4]])
        files[name] = entry
    for name in kept_decks:
        files[name] = {"sha256": file_sha256(path / name)}
    files = dict(sorted(files.items()))
    prev_own = _own_files(path, kind, prev) if prev else []
    remove += [n for n in prev_own if n not in files and n != "provenance.json" and n not in remove]
    dropped = {name: m.dropped for name, m in merged.items() if m.dropped}
    rows = {name: {"cache": m.cache, "carried": m.carried} for name, m in merged.items()}
    stages = {}
    if isinstance(prev.get("stages"), dict):
        carried_keys = {_stage_key(r) for m in merged.values() for r in m.carried}
        stages = {k: v for k, v in prev["stages"].items() if k in carried_keys}
    stages.update(provenance.pop("stages", {}))
    wall = {}
    for name, m in merged.items():
        df = m.frame
        if "wall_s" in df and len(df):
            for rid, w in zip(_row_ids(df, specs[name].key), df["wall_s"], strict=True):
                try:
                    wall[_stage_key(rid)] = float(w)
                except ValueError:
                    pass
    prov = {
        "kind": kind,
        "format": EXPORT_FORMAT,
        **provenance,
        "wall_s_total": float(sum(v for v in wall.values() if math.isfinite(v))),
        "stages": dict(sorted(stages.items())),
        "missing": missing,
        "tasks": {label: list(v) for label, v in tasks.items()},
        "rows": rows,
        "cache_damaged": damaged,
        "unverified": fresh.unverified,
        "files": files,
    }
    if kind == "arms":
        prov["impacts"], prov["plates"] = len(frames["arm_runs"]), len(frames["arm_plate_runs"])
    # Earlier runs of a task that a later deck recomputed, kept in the history of the tables
    # (and of the repository) only: before this export they were this task's run.
    earlier = dict(prev.get("superseded") or {}) if isinstance(prev.get("superseded"), dict) else {}
    for table, ids in superseded.items():
        earlier[table] = sorted(set(earlier.get(table, [])) | ids)
    if earlier:
        prov["superseded"] = earlier
    if any(m.carried for m in merged.values()):
        # The exports whose rows this one carries, the latest first.
        before = prev.get("carried_from") if isinstance(prev.get("carried_from"), list) else []
        latest = {
            k: prev.get(k) for k in ("command", "date", "lammps_version", "lammps") if prev.get(k) is not None
        }
        prov["carried_from"] = [latest, *(e for e in before if e != latest)]
    for name in contents:
        _regular_or_absent(path, path / name)
    backup = None
    if replace and prev and (dropped or remove or target.problems):
        backup = _backup(path, [n for n in prev_own if os.path.lexists(path / n)])
        prov["replaced"] = {
            "backup": str(backup),
            "dropped": dropped,
            "removed": sorted(remove),
            "damaged": target.problems,
        }
    text = json.dumps(as_record(prov), indent=2, default=str, allow_nan=False) + "\n"
    items = [(path / name, _writer(data)) for name, data in contents.items()]
    items.append((path / "provenance.json", _writer(text.encode())))
    try:
        write_files(items, remove=[path / n for n in remove])
    except BaseException as exc:
        if backup is not None:  # nothing was changed: no backup of it either
            shutil.rmtree(backup, ignore_errors=True)
        if isinstance(exc, OSError):
            raise DemError(
                f"cannot write the export to {path}: {exc.strerror or exc}; nothing was changed"
            ) from None
        raise
    return prov


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _writer(data: bytes):
    return lambda p: Path(p).write_bytes(data)


def _backup(path: Path, names: Sequence[str]) -> Path:
    """Copy the previous export's files to a new folder beside `path`; return it."""
    stamp = time.strftime("%Y%m%dT%H%M%S")
    backup = path.parent / f"{path.name}.replaced-{stamp}"
    k = 1
    while backup.exists():
        k += 1
        backup = path.parent / f"{path.name}.replaced-{stamp}-{k}"
    try:
        for name in names:
            dest = backup / name
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path / name, dest)
    except BaseException as exc:
        shutil.rmtree(backup, ignore_errors=True)
        if isinstance(exc, OSError):
            raise DemError(
                f"cannot keep a backup of {path} in {backup}: {exc.strerror or exc}; nothing was changed"
            ) from None
        raise
    return backup


def _stage_entries(fresh_stages: Iterable[Stage]) -> dict:
    return {
        s.key: {"kind": s.kind, "wall_s": s.info["wall_s"], "date": s.info.get("date")} for s in fresh_stages
    }


# ------------------------------------------------------------------------- the three exports


def export_reference(
    plan=None,
    *,
    root: Path | None = None,
    out: Path | None = None,
    command: str = "drft dem reference",
    replace: bool = False,
) -> dict:
    """Write the tables of every completed stage of `plan` to `out`; return the provenance.

    Nothing is computed: stages are looked up in the cache with the hashes `run_reference`
    uses, so a stage is found only if it is complete and passes its checks. The rows of
    `out` whose stages the cache lacks are kept (see the module docstring); plan tasks in
    neither are listed under `missing` (with the reason where a stage is damaged or was
    refused). The `maps/` and `arms/` folders in `out` are left alone.

    Arguments:
        plan: the reference plan (default `REFERENCE_PLAN`).
        root: the stage cache (default `cache_root()`).
        out: the target folder (default the bundled `DATA_DIR`).
        command: recorded in the provenance.
        replace: keep only the cache's runs (the previous files are backed up).

    Raises:
        ParameterError: `out` is not a folder an export may write to (`check_export_target`).
        DemError: the files cannot be written (nothing changed).
    """
    from ._reference import DATA_DIR, REFERENCE_PLAN

    plan = REFERENCE_PLAN if plan is None else plan
    root = Path(root) if root is not None else cache_root()
    target = check_export_target(DATA_DIR if out is None else out, "reference", root=root, replace=replace)
    fresh = _collect_reference(plan, root)
    extra = {
        **machine_record(command),
        "plan": as_record(plan),
        "stages": _stage_entries(fresh.stages.values()),
        "constants": {"impactor_radius": IMPACTOR_RADIUS, "density": GRAIN_DENSITY, "gravity": GRAVITY},
        "units": BED_UNITS,
        "out_of_plane_length": OUT_OF_PLANE_NOTE,
        "classifier": classifier_version(),
        "columns": COLUMN_UNITS,
    }
    return _export("reference", fresh, target, replace=replace, provenance=extra)


def export_map(
    plans=None,
    *,
    root: Path | None = None,
    out: Path | None = None,
    command: str = "drft dem map",
    replace: bool = False,
) -> dict:
    """Write the maps' completed impacts to `out` (`map_runs.csv`, `map_trajectories.csv`,
    `provenance.json`, units); nothing is computed. Returns the provenance (with `missing`).

    Rows of `out` whose impacts the cache lacks are kept unless `replace` (module docstring).

    Raises:
        ParameterError: `out` is not a folder an export may write to (`check_export_target`).
        DemError: the files cannot be written (nothing changed).
    """
    from ._maps import MAP_DIR, MAP_PLANS

    plans = MAP_PLANS if plans is None else plans
    root = Path(root) if root is not None else cache_root()
    target = check_export_target(MAP_DIR if out is None else out, "maps", root=root, replace=replace)
    fresh = _collect_maps(plans, root)
    extra = {
        **machine_record(command),
        "plans": [as_record(p) for p in plans],
        "stages": _stage_entries(fresh.stages.values()),
        "units": "SI: m, s; trajectories every keep_every-th sample of the stage",
        "classifier": classifier_version(),
        "columns": COLUMN_UNITS,
    }
    return _export("maps", fresh, target, replace=replace, provenance=extra)


def export_arms(
    plans=None,
    *,
    root: Path | None = None,
    out: Path | None = None,
    command: str = "drft dem arms",
    replace: bool = False,
) -> dict:
    """Write the completed stages of `plans` to `out` (`arm_runs.csv`, `arm_beds.csv`,
    `arm_trajectories.csv`, `arm_plate_runs.csv`, `arm_plate_records.csv`, units,
    `provenance.json`); return the provenance.

    Nothing is computed; rows of `out` whose stages the cache lacks are kept unless
    `replace` (module docstring); plan tasks in neither are listed under `missing`.

    Raises:
        ParameterError: `out` is not a folder an export may write to (`check_export_target`),
            or two plans share a name.
        DemError: the files cannot be written (nothing changed).
    """
    from ._arms import ARM_PLANS, ARMS, ARMS_DIR, PAPER_SCHEDULE, _plans

    plans = _plans(ARM_PLANS if plans is None else plans)
    root = Path(root) if root is not None else cache_root()
    target = check_export_target(ARMS_DIR if out is None else out, "arms", root=root, replace=replace)
    fresh = _collect_arms(plans, root)
    machine = machine_record(command)
    extra = {
        "command": command,
        "plans": {p.name: as_record(p) for p in plans},
        "arms": {k: as_record(v) for k, v in ARMS.items()},
        "paper_schedule": PAPER_SCHEDULE,
        "stages": _stage_entries(fresh.stages.values()),
        "lammps": machine["lammps_version"],
        "machine": machine,
        "date": machine["date"],
    }
    return _export("arms", fresh, target, replace=replace, provenance=extra)


def export_pad(
    plan=None,
    *,
    root: Path | None = None,
    out: Path | None = None,
    command: str = "drft dem pad",
    replace: bool = False,
) -> dict:
    """Write the pad plan's completed impacts to `out` (`pad_runs.csv` with the audit
    columns, `pad_trajectories.csv`, units, `provenance.json`); return the provenance.

    Nothing is computed; rows of `out` whose stages the cache lacks are kept unless
    `replace` (module docstring); plan tasks in neither are listed under `missing`.

    Raises:
        ParameterError: `out` is not a folder an export may write to (`check_export_target`).
        DemError: the files cannot be written (nothing changed).
    """
    from ._pad import PAD_DIR, PAD_PLAN

    plan = PAD_PLAN if plan is None else plan
    root = Path(root) if root is not None else cache_root()
    target = check_export_target(PAD_DIR if out is None else out, "pad", root=root, replace=replace)
    fresh = _collect_pad(plan, root)
    extra = {
        **machine_record(command),
        "plan": as_record(plan),
        "stages": _stage_entries(fresh.stages.values()),
        "units": "SI: m, s, kg; trajectories of the pad's centre of mass (every sample of the stage)",
        "classifier": classifier_version(),
        "columns": {k: UNITS[k] for k in UNITS if k.startswith("pad_")},
    }
    return _export("pad", fresh, target, replace=replace, provenance=extra)
