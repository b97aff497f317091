"""Coefficients from DEM records: alpha and lambda from plate drag, sigma from tensile tests.

Plate drag after Agarwal et al. (2021): for a plate at constant speed v, the resistive
stress is F/A = alpha |z| + lambda rho_c v^2. alpha comes from quasi-static runs (the slope
of F/A against the centroid depth, through the origin), lambda from faster runs
((F/A - alpha z) / (rho_c v^2), least squares over the runs). In 2D, forces are per metre
out of plane and the plate's area per metre is its height.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

import drft
from drft._errors import check_positive, check_range

from ._io import Column, Schema, validate_frame

__all__ = ["PAPER_ALPHA_LAMBDA", "PLATE_RUNS", "PLATE_RECORDS", "steady_mean", "fit_plate", "tensile_table"]

#: One row per plate run (`dem_reference/data/plate_runs.csv`); `fit_plate` needs run_id, speed, height.
PLATE_RUNS = Schema(
    "plate runs",
    (
        Column("run_id", "text"),
        Column("speed", unit="m/s", lo=0.0, lo_open=True),
        Column("height", unit="m", lo=0.0, lo_open=True),
        Column("bed_id", "text", required=False),
        Column("gravity", "text", required=False),
        Column("g", unit="m/s^2", lo=0.0, lo_open=True, required=False),
        Column("gamma_s", unit="J/m^2", lo=0.0, required=False),
        Column("top_depth", unit="m", lo=0.0, required=False),
        Column("distance", unit="m", lo=0.0, lo_open=True, required=False),
        Column("dt", unit="s", lo=0.0, lo_open=True, required=False),
        Column("rows", "integer", lo=0.0, required=False),
        Column("wall_s", unit="s", lo=0.0, required=False),
    ),
    key="run_id",
    unique=("run_id",),
)

#: Force records of plate runs (`dem_reference/data/plate_records.csv`); forces per metre out of plane.
PLATE_RECORDS = Schema(
    "plate records",
    (
        Column("run_id", "text"),
        Column("depth_centroid", unit="m", lo=0.0, lo_open=True),
        Column("fx", unit="N/m"),
        Column("fz", unit="N/m"),
        Column("t", unit="s", lo=0.0, required=False),
        Column("displacement", unit="m", required=False),
        Column("depth_top", unit="m", required=False),
        Column("depth_bottom", unit="m", required=False),
    ),
    key="run_id",
)

#: Paper Table alpha_lambda (alpha in N/cm^3 as printed).
PAPER_ALPHA_LAMBDA = pd.DataFrame(
    [
        ("earth", 0.0, 1.12, -4.75e-2, 0.92),
        ("earth", 1.0, 1.10, -3.09e-2, 0.96),
        ("bennu", 0.0, 1.70e-5, -3.23e-4, 0.71),
        ("bennu", 0.2, 9.20e-5, -2.30e-2, 0.73),
    ],
    columns=["gravity", "gamma_s", "alpha_x_N_cm3", "alpha_z_N_cm3", "lambda"],
)


def steady_mean(
    values: np.ndarray, skip: float = 0.3, blocks: int = 8, *, name: str = "record length"
) -> tuple[float, float]:
    """Mean of a record after its first `skip` fraction, and its block-averaged standard error.

    Raises:
        drft.ParameterError: (named `name`) fewer than `blocks` samples after the transient.
    """
    v = np.asarray(values, dtype=float)
    v = v[int(len(v) * skip) :]
    if len(v) < blocks:
        raise drft.ParameterError(name, len(v), f">= {blocks} samples after the transient")
    means = np.array([b.mean() for b in np.array_split(v, blocks)])
    return float(v.mean()), float(means.std(ddof=1) / np.sqrt(blocks))


def _through_origin(x: np.ndarray, y: np.ndarray, yerr: np.ndarray) -> tuple[float, float]:
    floor = max(1e-12 * float(np.max(np.abs(y))), 1e-150)  # noise-free records: equal weights
    w = 1.0 / np.maximum(yerr, floor) ** 2
    slope = float(np.sum(w * x * y) / np.sum(w * x * x))
    err = float(np.sqrt(1.0 / np.sum(w * x * x)))
    if len(x) > 1:  # inflate by the scatter when the runs disagree more than their errors say
        chi2 = np.sum(w * (y - slope * x) ** 2) / (len(x) - 1)
        err *= float(np.sqrt(max(chi2, 1.0)))
    return slope, err


def fit_plate(
    runs: pd.DataFrame,
    records: pd.DataFrame,
    *,
    rho_c: float,
    qs_speed: float | None = None,
    skip: float = 0.3,
) -> dict:
    """alpha_x, alpha_z [N/m^3], lambda [-] and zeta (li2013) from one series of plate runs.

    Arguments:
        runs: one row per run (schema `PLATE_RUNS`): `run_id` (unique), `speed` > 0 [m/s],
            `height` > 0 [m]; one bed.
        records: (schema `PLATE_RECORDS`) `run_id`, `depth_centroid` > 0 [m], `fx`, `fz`
            [N per m], all finite; rows for every run.
        rho_c: critical density of the bed [kg/m^3], > 0.
        qs_speed: speeds up to this are quasi-static [m/s] (default: the slowest run); at
            least the slowest run's speed.
        skip: fraction of each record discarded as transient, in [0, 1).

    Returns:
        dict with alpha_x, alpha_z [N/m^3] and their errors, lambda and its error (NaN if
        no run is faster than quasi-static), zeta_li2013 [N/m^3], and per-run stresses.

    Raises:
        drft.ParameterError: a table that does not fit its schema (the row and column are
            named: NaN, inf, a speed or height <= 0, a missing column, no rows), a run
            without records or with too few samples, or rho_c, qs_speed, skip out of range.
    """
    runs = validate_frame(runs, PLATE_RUNS, parameter="runs")
    records = validate_frame(records, PLATE_RECORDS, parameter="records")
    rho_c = check_positive("rho_c", rho_c, "kg/m^3")
    skip = check_range("skip", skip, 0.0, 1.0, hi_open=True)
    slowest = float(runs["speed"].min())
    qs = slowest if qs_speed is None else check_positive("qs_speed", qs_speed, "m/s")
    if qs < slowest:
        raise drft.ParameterError("qs_speed", qs_speed, f">= the slowest run's speed, {slowest:g} m/s")
    by_run = dict(tuple(records.groupby("run_id", sort=False)))
    rows = []
    for _, r in runs.iterrows():
        rec = by_run.get(r["run_id"])
        if rec is None:
            raise drft.ParameterError(
                "records", f"no rows for run_id {r['run_id']!r}", "records for every run in runs"
            )
        name = f"records of run_id {r['run_id']!r}"
        sx, ex = steady_mean(-rec["fx"].to_numpy() / r["height"], skip, name=name)
        sz, ez = steady_mean(rec["fz"].to_numpy() / r["height"], skip, name=name)
        rows.append(
            {
                "run_id": r["run_id"],
                "speed": float(r["speed"]),
                "depth": float(rec["depth_centroid"].iloc[0]),
                "stress_x": sx,
                "stress_x_err": ex,
                "stress_z": sz,
                "stress_z_err": ez,
            }
        )
    per = pd.DataFrame(rows)
    q = per[per["speed"] <= qs]
    ax, ax_err = _through_origin(
        q["depth"].to_numpy(), q["stress_x"].to_numpy(), q["stress_x_err"].to_numpy()
    )
    az, az_err = _through_origin(
        q["depth"].to_numpy(), q["stress_z"].to_numpy(), q["stress_z_err"].to_numpy()
    )
    fast = per[per["speed"] > qs]
    lam, lam_err = float("nan"), float("nan")
    if len(fast):
        excess = fast["stress_x"].to_numpy() - ax * fast["depth"].to_numpy()
        err = np.hypot(fast["stress_x_err"].to_numpy(), ax_err * fast["depth"].to_numpy())
        lam, lam_err = _through_origin(rho_c * fast["speed"].to_numpy() ** 2, excess, err)
    per["lambda_run"] = (per["stress_x"] - ax * per["depth"]) / (rho_c * per["speed"] ** 2)
    return {
        "alpha_x": ax,
        "alpha_x_err": ax_err,
        "alpha_z": az,
        "alpha_z_err": az_err,
        "lambda": lam,
        "lambda_err": lam_err,
        "zeta_li2013": ax / drft.li2013_plate_drag_generic(),
        "rho_c": rho_c,
        "qs_speed": float(qs),
        "runs": per,
    }


def tensile_table(tensile_runs: pd.DataFrame) -> pd.DataFrame:
    """DEM peak tensile stress per gamma_s, next to the paper's fit and its listed values [Pa].

    `separated` says whether the layer came free within the pulled distance (the force at
    the end is within 5 % of zero relative to the initial load, the layer's weight); where it
    did not, the peak is a lower bound.
    """
    listed = dict(zip(drft.PAPER_GAMMA_S, drft.PAPER_SIGMA_LISTED, strict=True))
    rows = []
    for _, r in tensile_runs.iterrows():
        gs = float(r["gamma_s"])
        sep = (
            abs(float(r["final_force"])) <= 0.05 * abs(float(r["initial_force"]))
            if "final_force" in r and "initial_force" in r
            else np.nan
        )
        rows.append(
            {
                "gravity": r["gravity"],
                "gamma_s": gs,
                "sigma_dem": float(r["peak_stress"]),
                "separated": sep,
                "sigma_paper_fit": drft.tensile_strength_fit(gs),
                "sigma_paper_listed": listed.get(gs, np.nan),
            }
        )
    return pd.DataFrame(rows)
