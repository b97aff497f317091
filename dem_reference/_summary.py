"""Reading the bundled reference, and the outcome of each DEM impact by drft's classifier."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from drft._outcome import OutcomeThresholds, classify

__all__ = ["SURFACE_CONTACT_HEIGHT", "load_reference", "impact_outcome", "reference_summary"]

_TABLES = ("beds", "impact_runs", "impact_trajectories", "plate_runs", "plate_records", "tensile_runs",
           "tensile_records")


def load_reference(data_dir: Path) -> dict:
    """The bundled tables as DataFrames (empty ones for tables with no rows) plus provenance;
    the DEM maps under `map_runs`, `map_trajectories`, `map_provenance`."""
    data_dir = Path(data_dir)
    out = {}
    for name in _TABLES:
        path = data_dir / f"{name}.csv"
        try:
            out[name] = pd.read_csv(path)
        except (FileNotFoundError, pd.errors.EmptyDataError):
            out[name] = pd.DataFrame()
    prov = data_dir / "provenance.json"
    out["provenance"] = json.loads(prov.read_text()) if prov.exists() else {}
    # DEM behaviour maps (`drft dem map`), exported on their own into maps/.
    for name in ("map_runs", "map_trajectories"):
        try:
            out[name] = pd.read_csv(data_dir / "maps" / f"{name}.csv")
        except (FileNotFoundError, pd.errors.EmptyDataError):
            out[name] = pd.DataFrame()
    mprov = data_dir / "maps" / "provenance.json"
    out["map_provenance"] = json.loads(mprov.read_text()) if mprov.exists() else {}
    return out


#: Highest position of the disc's lowest point [m] at which a grain contact can still be
#: with the bed (one largest grain diameter, 2 x 1.44 mm); above it the disc only touches
#: grains it carries (extreme cohesion glues grains to it) or ejecta.
SURFACE_CONTACT_HEIGHT = 2.88e-3


def impact_outcome(traj: pd.DataFrame, radius: float, g: float,
                   thresholds: OutcomeThresholds = OutcomeThresholds(),
                   surface_contact_height: float = SURFACE_CONTACT_HEIGHT) -> str:
    """Outcome of one DEM trajectory (columns as in `trajectory.csv`) by the shared classifier.

    Contact with the surface: a non-zero contact count averaged over the output interval
    while the disc's lowest point is below `surface_contact_height` [m]; heights are above
    the local surface measured before the impact.
    """
    bottom = traj["z"].to_numpy() - radius
    contact = (traj["contacts"].to_numpy() > 0) & (bottom < surface_contact_height)
    return classify(
        traj["x"].to_numpy(), bottom, contact,
        traj["u"].to_numpy(), traj["w"].to_numpy(), radius=radius, g=g, t=traj["t"].to_numpy(),
        thresholds=thresholds,
    )


def reference_summary(data_dir: Path, restitution_speeds=(0.01, 0.1, 1.0)) -> dict:
    """What the bundled reference holds: impacts with outcomes, beds, plates, tensile tests.

    Returns a JSON-ready dict. Restitution is measured afresh (two-grain LAMMPS runs,
    about a second) unless `restitution_speeds` is empty.
    """
    ref = load_reference(data_dir)
    runs, traj = ref["impact_runs"], ref["impact_trajectories"]
    impacts = []
    for _, r in runs.iterrows():
        t = traj[traj["run_id"] == r["run_id"]]
        impacts.append({
            "run_id": r["run_id"], "gravity": r["gravity"], "g": float(r["g"]), "bond": float(r["bond"]),
            "gamma_s": float(r["gamma_s"]), "location": float(r["location"]), "froude": float(r["froude"]),
            "angle_deg": float(r["angle_deg"]), "outcome": impact_outcome(t, float(r["radius"]), float(r["g"])),
            "rows": int(len(t)), "t_end": float(r["t_end"]),
            "max_depth": float(max(0.0, np.max(r["radius"] - t["z"]))), "wall_s": float(r["wall_s"]),
        })
    beds = [
        {k: (float(v) if isinstance(v, (int, float, np.floating, np.integer)) else v) for k, v in row.items()}
        for row in ref["beds"][["bed_id", "gravity", "g", "gamma_s", "n_grains", "packing_fraction",
                                "surface_height"]].to_dict("records")
    ] if len(ref["beds"]) else []
    restitution = {}
    if restitution_speeds:
        from ._contact import measure_restitution

        restitution = {f"{v:g}": measure_restitution(v) for v in restitution_speeds}
    prov = ref["provenance"]
    return {
        "impacts": impacts,
        "beds": beds,
        "plates": int(len(ref["plate_runs"])),
        "tensile_tests": int(len(ref["tensile_runs"])),
        "map_impacts": int(len(ref["map_runs"])),
        "map_missing": ref["map_provenance"].get("missing", []),
        "restitution": restitution,
        "restitution_paper": 0.66,
        "missing": prov.get("missing", []),
        "lammps_version": prov.get("lammps_version"),
        "date": prov.get("date"),
        "wall_s_total": prov.get("wall_s_total"),
    }
