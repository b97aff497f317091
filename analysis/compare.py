"""DRFT against the DEM reference: the paper's disagreement case (Fig. DEM_traj)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import drft
from dem_reference import impact_outcome

__all__ = ["dem_impacts", "drft_counterparts", "divergence", "comparison_figure"]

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
        rows.append({"run_id": r["run_id"], "gravity": r["gravity"], "bond": float(r["bond"]), "cohesion": c,
                     "outcome": tr.outcome, "scaled": pd.DataFrame({"tau": tr.t / tu, "x_a": tr.state[:, 0] / a,
                                                                    "z_a": tr.state[:, 1] / a})})
    return pd.DataFrame(rows)


def divergence(cases: pd.DataFrame) -> pd.DataFrame:
    """Largest distance [a] between the scaled trajectories of different gravities, per Bond number.

    Compared on the common dimensionless time range; `cases` rows carry `bond`, `gravity`
    and a `scaled` table (tau, x_a, z_a).
    """
    out = []
    for bond, grp in cases.groupby("bond"):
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
        out.append({"bond": bond, "gravities": ",".join(grp["gravity"]), "max_divergence_a": worst})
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
