"""DRFT against the DEM reference: the paper's disagreement case (Fig. DEM_traj)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import drft
from dem_reference import SURFACE_CONTACT_HEIGHT, impact_outcome

from .tables import run_sweep

__all__ = [
    "dem_impacts", "drft_counterparts", "divergence", "comparison_figure", "dem_map_frame", "drft_map_like",
    "map_agreement", "map_comparison_figure",
]

_COLOURS = {"earth": "k", "moon": "g", "bennu": "r"}


def dem_impacts(ref: dict) -> pd.DataFrame:
    """DEM impact runs with outcomes (drft's classifier) and scaled trajectories attached."""
    runs = ref["impact_runs"].copy()
    if runs.empty:
        return runs
    traj = ref["impact_trajectories"]
    outs, scaled = [], []
    for _, r in runs.iterrows():
        t = traj[traj["run_id"] == r["run_id"]]
        outs.append(impact_outcome(t, float(r["radius"]), float(r["g"])))
        a, tu = float(r["radius"]), float(r["t_unit"])
        scaled.append(pd.DataFrame({"tau": t["t"].to_numpy() / tu, "x_a": (t["x"].to_numpy() - t["x"].iloc[0]) / a,
                                    "z_a": t["z"].to_numpy() / a}))
    runs["outcome"] = outs
    runs["scaled"] = scaled
    return runs


def _drft_cohesion(bond: float, g: float) -> float:
    """DRFT traction for a DEM Bond number: the paper's tensile fit at Bennu's gamma_s, Bond-scaled."""
    if math.isinf(bond):
        return 0.0
    gb = drft.GRAVITY["bennu"]
    return drft.tensile_strength_fit(drft.gamma_s_from_bond(bond, gb)) * g / gb


def drft_counterparts(dem: pd.DataFrame) -> pd.DataFrame:
    """One DRFT run per DEM run: same g, Froude number and angle, started at first contact
    with the free-fall velocity (as the DEM), cohesion c = sigma(gamma_s at Bennu) g / g_Bennu."""
    rows = []
    for _, r in dem.iterrows():
        g = float(r["g"])
        c = _drft_cohesion(float(r["bond"]), g)
        tr = drft.simulate(gravity=g, speed=float(r["speed"]), angle_deg=float(r["angle_deg"]),
                           medium=drft.Medium(cohesion=c), start="contact",
                           settings=drft.SolverSettings(n_save=801, t_max=max(10.0, float(r["t_end"] / r["t_unit"]))))
        a, tu = tr.radius, math.sqrt(tr.radius / g)
        rows.append({"run_id": r["run_id"], "gravity": r["gravity"], "bond": float(r["bond"]),
                     "location": float(r["location"]), "cohesion": c,
                     "outcome": tr.outcome, "scaled": pd.DataFrame({"tau": tr.t / tu, "x_a": tr.state[:, 0] / a,
                                                                    "z_a": tr.state[:, 1] / a})})
    return pd.DataFrame(rows)


def divergence(cases: pd.DataFrame) -> pd.DataFrame:
    """Largest distance [a] between the scaled trajectories of different gravities, per Bond
    number and impact location (the same bed spot at every gravity).

    Compared on the common dimensionless time range; `cases` rows carry `bond`, `location`,
    `gravity` and a `scaled` table (tau, x_a, z_a).
    """
    out = []
    for (loc, bond), grp in cases.groupby(["location", "bond"]):
        curves = list(grp["scaled"])
        worst = 0.0
        for i in range(len(curves)):
            for j in range(i + 1, len(curves)):
                a, b = curves[i], curves[j]
                end = min(a["tau"].iloc[-1], b["tau"].iloc[-1])
                tau = np.linspace(0, end, 200)
                d = np.hypot(np.interp(tau, a["tau"], a["x_a"]) - np.interp(tau, b["tau"], b["x_a"]),
                             np.interp(tau, a["tau"], a["z_a"]) - np.interp(tau, b["tau"], b["z_a"]))
                worst = max(worst, float(d.max()))
        out.append({"location": loc, "bond": bond, "gravities": ",".join(grp["gravity"]), "max_divergence_a": worst})
    return pd.DataFrame(out)


def comparison_figure(dem: pd.DataFrame, model: pd.DataFrame, *, axes=None):
    """DEM (solid) and DRFT (dashed) trajectories, scaled, one panel per Bond number."""
    bonds = sorted(dem["bond"].unique(), key=lambda b: -b)
    if axes is None:
        fig, axes = plt.subplots(len(bonds), 1, figsize=(8, 2.6 * len(bonds)), squeeze=False)
        axes = axes[:, 0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    for ax, bond in zip(axes, bonds, strict=True):
        for frame, ls, label in ((dem, "-", "DEM"), (model, "--", "DRFT")):
            for _, r in frame[frame["bond"] == bond].iterrows():
                s = r["scaled"]
                ax.plot(s["x_a"], s["z_a"], ls, color=_COLOURS.get(r["gravity"], "0.4"),
                        label=f"{label} {r['gravity']} ({r['outcome']})")
        ax.axhline(1.0, color="0.7", lw=0.6)
        ax.set_title(f"Bo = {bond:.3g}" if np.isfinite(bond) else "Bo = inf (cohesionless)", fontsize=9)
        ax.set_xlabel("(x - x0) / a")
        ax.set_ylabel("z / a (centre above surface)")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def dem_map_frame(ref: dict) -> pd.DataFrame:
    """The bundled DEM map(s) in the DRFT sweep schema (`tables.SWEEP_UNITS`), plus `run_id`
    and `speed_earth` [m/s].

    `cohesion` [Pa] is the DRFT traction paired with the bed, as for the disagreement case
    (`drft_counterparts`): the paper's tensile fit at the Bennu gamma_s of the bed's Bond
    number, scaled with g; `bond` is its traction Bond number (equal across gravities);
    `runout` [m] is measured from the first sample in contact with the surface; `n_steps`
    counts LAMMPS steps.
    """
    runs, traj = ref.get("map_runs", pd.DataFrame()), ref.get("map_trajectories", pd.DataFrame())
    if runs.empty:
        return pd.DataFrame()
    rows = []
    by_run = dict(tuple(traj.groupby("run_id")))
    for _, r in runs.iterrows():
        t = by_run[r["run_id"]]
        a, g = float(r["radius"]), float(r["g"])
        c = _drft_cohesion(float(r["bond"]), g)
        touch = np.flatnonzero((t["contacts"].to_numpy() > 0) & (t["z"].to_numpy() - a < SURFACE_CONTACT_HEIGHT))
        x = t["x"].to_numpy()
        rows.append({
            "g": g, "gravity": r["gravity"], "speed": float(r["speed"]), "froude": float(r["froude"]),
            "angle_deg": float(r["angle_deg"]), "cohesion": c, "gamma_s": float(r["gamma_s"]),
            "bond": drft.traction_bond(c, g, a), "outcome": impact_outcome(t, a, g), "status": "ok",
            "t_end": float(r["t_end"]), "max_depth": float(max(0.0, np.max(a - t["z"].to_numpy()))),
            "x_final": float(x[-1]), "z_final": float(t["z"].iloc[-1]),
            "runout": float(x[-1] - x[touch[0]]) if len(touch) else float("nan"),
            "n_steps": int(round(float(r["t_end"]) / float(r["dt"]))),
            "run_id": r["run_id"], "speed_earth": float(r["speed_earth"]),
        })
    return pd.DataFrame(rows)


def drft_map_like(dem_map: pd.DataFrame, **sweep_kw) -> pd.DataFrame:
    """A DRFT sweep on each DEM map's grid: same gravity, Earth speeds, angles and cohesion."""
    out = []
    for (grav, coh), m in dem_map.groupby(["gravity", "cohesion"], sort=False):
        out.append(run_sweep([float(m["g"].iloc[0])], [float(coh)], speeds_earth=sorted(m["speed_earth"].unique()),
                             angles_deg=sorted(m["angle_deg"].unique()), **sweep_kw).assign(gravity=grav))
    return pd.concat(out, ignore_index=True)


def _keyed(df: pd.DataFrame) -> pd.DataFrame:
    # Equal-Froude, equal-Bond cases of different gravities share these keys.
    with np.errstate(divide="ignore"):
        bo = np.round(np.log10(df["bond"].to_numpy(dtype=float)), 6)
    return df.assign(fr_key=df["froude"].round(6), angle_key=df["angle_deg"].round(6), bo_key=bo)


def map_agreement(dem_map: pd.DataFrame, drft_map: pd.DataFrame) -> pd.DataFrame:
    """How often outcomes agree [-], one row per comparison and Bond number.

    `DEM vs DRFT` rows compare the two models case by case at each gravity; `collapse` rows
    compare two gravities of one model at equal Froude number, angle and Bond number (the
    maps scale cohesion with g), which is 1 if that model collapses under Froude and Bond
    scaling. `bond` is the traction Bond number rho g a / c.
    """
    d, m = _keyed(dem_map), _keyed(drft_map)
    keys = ["fr_key", "angle_key", "bo_key"]
    rows = []
    for (grav, _), dg in d.groupby(["gravity", "bo_key"], sort=False):
        j = dg.merge(m[m["gravity"] == grav], on=keys, suffixes=("_dem", "_drft"))
        rows.append({"comparison": "DEM vs DRFT", "gravity": grav, "bond": float(dg["bond"].iloc[0]), "cases": len(j),
                     "agreement": float((j["outcome_dem"] == j["outcome_drft"]).mean()) if len(j) else np.nan})
    for model, frame in (("DEM", d), ("DRFT", m)):
        for _, fb in frame.groupby("bo_key", sort=False):
            gravs = list(dict.fromkeys(fb["gravity"]))
            for i in range(len(gravs)):
                for k in range(i + 1, len(gravs)):
                    j = fb[fb["gravity"] == gravs[i]].merge(fb[fb["gravity"] == gravs[k]], on=keys)
                    rows.append({"comparison": f"collapse {model}", "gravity": f"{gravs[i]} vs {gravs[k]}",
                                 "bond": float(fb["bond"].iloc[0]), "cases": len(j),
                                 "agreement": float((j["outcome_x"] == j["outcome_y"]).mean()) if len(j) else np.nan})
    return pd.DataFrame(rows)


def map_comparison_figure(dem_map: pd.DataFrame, drft_map: pd.DataFrame, *, axes=None):
    """DEM and DRFT behaviour maps side by side: one row per gravity, one column per model
    and Bond number (`case`)."""
    from .figures import behaviour_maps

    both = pd.concat([dem_map.assign(model="DEM"), drft_map.assign(model="DRFT")], ignore_index=True)
    both = both[both["gravity"].isin(dem_map["gravity"].unique())]
    both["case"] = [f"{m} Bo_c={b:.3g}" for m, b in zip(both["model"], both["bond"], strict=True)]
    return behaviour_maps(both, cohesion_column="case", fitted=False, axes=axes)
