"""DataFrames of DRFT results: trajectories and sweeps, with their column units."""

from __future__ import annotations

import numpy as np
import pandas as pd

import drft

from ._io import Column, Schema, validate_frame

__all__ = [
    "TRAJECTORY_UNITS",
    "FORCE_UNITS",
    "SWEEP_UNITS",
    "SWEEP_SCHEMA",
    "SEPARATION_FITS_UNITS",
    "PUBLISHED_LINES_UNITS",
    "trajectory_frame",
    "sweep_frame",
    "DRAWS_UNITS",
    "draws_frame",
    "run_sweep",
    "summary",
    "map_table",
    "panel_order",
]

TRAJECTORY_UNITS = {"t": "s", "x": "m", "z": "m", "phi": "rad", "u": "m/s", "w": "m/s", "omega": "rad/s"}
#: The optional force-history columns of a trajectory table (`trajectory_frame(forces=True)`).
FORCE_UNITS = {"fx": "N/m (force of the medium on the disc, per out-of-plane length)", "fz": "N/m"}

#: Units of the case columns that open a sweep's and a draws run's table.
_CASE_UNITS = {
    "g": "m/s^2",
    "gravity": "",
    "speed": "m/s",
    "froude": "-",
    "angle_deg": "deg",
    "cohesion": "Pa",
}

SWEEP_UNITS = {
    **_CASE_UNITS,
    "gamma_s": "J/m^2 (paper tensile fit sigma(gamma_s) = cohesion)",
    "bond_c": "- (traction Bond number rho g a / c; inf: no cohesion)",
    "outcome": "",
    "status": "",
    "t_end": "s",
    "max_depth": "m",
    "x_final": "m",
    "z_final": "m",
    "runout": "m (centre x from first contact to rest, or to the last take-off of an escape; NaN: not known)",
    "ending": "- (bed, escape-speed, escape-height or bouncing)",
    "n_landings": "- (flights followed to their landing)",
    "sensitive": "- (1: a 1e-6 relative change of speed or angle changes outcome or run-out; empty: not checked)",
    "peak_force": "N/m (peak resultant force of the medium on the disc)",
    "peak_decel": "g of the body (peak force over m g)",
    "peak_decel_earth": "Earth g (peak force over m g_E)",
    "impulse_x": "N s/m (impulse of the medium on the disc)",
    "impulse_z": "N s/m",
    "envelope": "- (empty: inside drft.VALIDITY_ENVELOPE; else how the case lies outside it)",
    "n_steps": "-",
}


#: Columns of `analysis.separation.separation_fits`: lines theta^2 = A - B / pi5^2, theta in rad.
SEPARATION_FITS_UNITS = {
    "gravity": "",
    "gamma_s": "J/m^2",
    "line": "",
    "A": "rad^2",
    "B": "rad^2",
    "A_err": "rad^2",
    "B_err": "rad^2",
    "n_points": "-",
    "rms": "rad^2 (rms residual in theta^2)",
    "c_g": "- (pi5 = rho v^2 a / (rho g a^2 + c_g gamma_s))",
    "c_g_err": "-",
    "note": "(empty: fitted; else why the line has no fit)",
}

#: Columns of `analysis.separation.published_lines`: the paper's lines on a map's grid.
PUBLISHED_LINES_UNITS = {
    "g": "m/s^2",
    "gamma_s": "J/m^2",
    **{f"{c}_{line}": "rad^2" for line in ("rc", "ro") for c in ("A", "B")},
    "pi5_min": "-",
    "pi5_max": "-",
    **{
        f"fraction_{k}_{line}": "- (fraction of the speeds)"
        for k in ("real", "in_map")
        for line in ("rc", "ro")
    },
}


def _sweep_column(name: str, kind: str = "number", **kw) -> Column:
    unit = SWEEP_UNITS[name].split(" ")[0]
    return Column(name, kind, unit="" if unit in ("", "-") else unit, **kw)


_OPTIONAL = {"required": False}

#: The sweep / behaviour-map table (`drft sweep --out`, DEM maps, `drft map --from-csv`).
#: Required: what a behaviour map needs; the other SWEEP_UNITS columns are checked where present.
SWEEP_SCHEMA = Schema(
    "sweep (behaviour map)",
    (
        _sweep_column("g", lo=0.0, lo_open=True),
        _sweep_column("gravity", "text"),
        _sweep_column("speed", lo=0.0, lo_open=True),
        _sweep_column("froude", lo=0.0, lo_open=True),
        _sweep_column("angle_deg", lo=0.0, hi=90.0, lo_open=True),
        _sweep_column("gamma_s", lo=0.0),
        _sweep_column("outcome", "category", choices=tuple(drft.OUTCOMES)),
        _sweep_column("cohesion", lo=0.0, **_OPTIONAL),
        _sweep_column("bond_c", lo=0.0, lo_open=True, inf_ok=True, **_OPTIONAL),
        _sweep_column("status", "text", **_OPTIONAL),
        _sweep_column("t_end", lo=0.0, **_OPTIONAL),
        _sweep_column("max_depth", **_OPTIONAL),
        _sweep_column("x_final", **_OPTIONAL),
        _sweep_column("z_final", **_OPTIONAL),
        _sweep_column("runout", missing_ok=True, **_OPTIONAL),  # NaN: the disc never touched the bed
        _sweep_column("n_steps", "integer", lo=0.0, **_OPTIONAL),
        _sweep_column("ending", "text", **_OPTIONAL),
        _sweep_column("n_landings", "integer", lo=0.0, **_OPTIONAL),
        _sweep_column("sensitive", missing_ok=True, **_OPTIONAL),
        _sweep_column("peak_force", lo=0.0, **_OPTIONAL),
        _sweep_column("peak_decel", lo=0.0, **_OPTIONAL),
        _sweep_column("peak_decel_earth", lo=0.0, **_OPTIONAL),
        _sweep_column("impulse_x", **_OPTIONAL),
        _sweep_column("impulse_z", **_OPTIONAL),
        _sweep_column("envelope", "text", missing_ok=True, **_OPTIONAL),
    ),
)


def trajectory_frame(traj: drft.Trajectory, *, forces: bool = False) -> pd.DataFrame:
    """A trajectory as a table `t,x,z,phi,u,w,omega` (SI; x, z of the disc centre), and with
    `forces` the force of the medium on the disc `fx,fz` [N/m] (`FORCE_UNITS`)."""
    df = pd.DataFrame(np.column_stack([traj.t, traj.state]), columns=list(TRAJECTORY_UNITS))
    if forces:
        df["fx"], df["fz"] = traj.force[:, 0], traj.force[:, 1]
    return df


def _case_columns(result) -> dict:
    """The case columns every sweep-like result shares: g [m/s^2], its gravity's name, speed
    [m/s], Froude number [-], angle [deg] and cohesion [Pa]."""
    return {
        "g": result.g,
        "gravity": [drft.gravity_name(g) for g in result.g],
        "speed": result.speed,
        "froude": result.froude,
        "angle_deg": result.angle_deg,
        "cohesion": result.cohesion,
    }


def sweep_frame(result: drft.SweepResult) -> pd.DataFrame:
    """One row per case of a sweep (schema shared with DEM maps; units in SWEEP_UNITS)."""
    df = pd.DataFrame(
        {
            **_case_columns(result),
            "gamma_s": [drft.gamma_s_from_tensile_strength(c) for c in result.cohesion],
            "bond_c": [
                drft.traction_bond(c, g, result.radius)
                for c, g in zip(result.cohesion, result.g, strict=True)
            ],
            "outcome": result.outcome.astype(str),
            "status": result.status.astype(str),
            "t_end": result.t_end,
            "max_depth": result.max_depth,
            "x_final": result.x_final,
            "z_final": result.z_final,
            "runout": result.runout,
            "ending": result.ending.astype(str),
            "n_landings": result.n_landings,
            "sensitive": result.sensitive,
            "peak_force": result.peak_force,
            "peak_decel": result.peak_deceleration,
            "peak_decel_earth": result.peak_deceleration_earth,
            "impulse_x": result.impulse_x,
            "impulse_z": result.impulse_z,
            "envelope": result.envelope.astype(str),
            "n_steps": result.n_steps,
        }
    )
    return df


def run_sweep(*args, progress: bool = False, **kwargs) -> pd.DataFrame:
    """`drft.sweep` returned as a DataFrame; `progress=True` shows a progress bar."""
    if progress:
        from tqdm import tqdm

        bars: list = []  # made at the first tick: a sweep refused up front prints no empty bar

        def tick(done: int, total: int) -> None:
            if not bars:
                bars.append(tqdm(total=total, unit="traj", desc="sweep"))
            bars[0].n = done
            bars[0].refresh()

        try:
            return sweep_frame(drft.sweep(*args, progress=tick, **kwargs))
        finally:
            for bar in bars:
                bar.close()
    return sweep_frame(drft.sweep(*args, **kwargs))


def summary(traj: drft.Trajectory) -> dict:
    """Headline numbers of one trajectory (SI): outcome, run-out [m], loads (peak force
    [N/m], peak deceleration in g of the body and Earth g, impulse [N s/m]), final state."""
    x, z, phi, u, w, om = (float(v) for v in traj.final)
    jx, jz = (float(v) for v in traj.impulse)
    return {
        "runout": traj.runout,
        "ending": traj.ending,
        "n_landings": traj.n_landings,
        "sensitive": traj.sensitive,
        "peak_force": traj.peak_force,
        "peak_decel": traj.peak_deceleration,
        "peak_decel_earth": traj.peak_deceleration_earth,
        "t_peak_force": traj.observables.t_peak_force,
        "impulse_x": jx,
        "impulse_z": jz,
        "envelope": list(traj.envelope),
        "outcome": traj.outcome,
        "status": traj.status,
        "t_end": traj.t_end,
        "max_depth": traj.max_depth,
        "x_final": x,
        "z_final": z,
        "phi_final": phi,
        "u_final": u,
        "w_final": w,
        "omega_final": om,
        "n_steps": traj.n_steps,
    }


#: Gravities in panel order (Earth top).
_GRAVITY_ORDER = ["earth", "moon", "bennu"]


def panel_order(df: pd.DataFrame, column: str) -> list:
    """The distinct values of `column` in panel order: gravities Earth, Moon, Bennu (others after), else sorted."""
    vals = list(dict.fromkeys(df[column]))
    if column == "gravity":
        return sorted(vals, key=lambda g: _GRAVITY_ORDER.index(g) if g in _GRAVITY_ORDER else 99)
    return sorted(vals)


def map_table(df: pd.DataFrame, parameter: str, cohesion_column: str) -> pd.DataFrame:
    """A behaviour-map table checked against the sweep schema (the columns a map needs).

    Raises:
        drft.ParameterError: an empty table, a missing column (`cohesion_column` included)
            or a bad cell, named with `parameter`.
    """
    names = [c.name for c in SWEEP_SCHEMA.columns]
    need = [
        n for n in ("g", "gravity", "speed", "froude", "angle_deg", "outcome", cohesion_column) if n in names
    ]
    checked = validate_frame(df, SWEEP_SCHEMA.subset(need), parameter=parameter)
    if cohesion_column not in checked.columns:
        raise drft.ParameterError(
            parameter,
            f"no column {cohesion_column!r}",
            f"a map table with the panel column {cohesion_column!r}",
        )
    return checked


#: The outcomes a probability table scores (the Brier score sums over these three).
PROB_OUTCOMES = ("full-stop", "roll-out", "ricochet")

#: Units of `draws_frame` (`drft sweep --draws`).
DRAWS_UNITS = {
    **_CASE_UNITS,
    "outcome": "- (the nominal medium's outcome)",
    "n_draws": "- (parameter draws)",
    **{f"p_{o}": f"- (fraction of the draws giving {o})" for o in drft.OUTCOMES},
    "p_failed": "- (fraction of the draws whose solve failed)",
    "n_dem": "- (bundled DEM impacts in this cell; 0: none)",
    **{f"f_{o}": f"- (DEM fraction of {o}; empty without DEM impacts)" for o in PROB_OUTCOMES},
    "brier": "- (sum over full-stop, roll-out, ricochet of (p - f)^2; empty without DEM impacts)",
}


def _same(a: np.ndarray, b: float) -> np.ndarray:
    """a == b to 1e-6 relative (exactly for 0)."""
    return np.abs(a - b) <= 1e-6 * abs(b)


def draws_frame(result: drft.DrawsResult, dem: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per case of `drft.sweep_draws` (`DRAWS_UNITS`): outcome probabilities over
    the draws and, where `dem` (DEM impacts in the sweep schema, `compare.dem_map_frame`)
    holds impacts of the same gravity, speed, angle and DRFT cohesion (to 1e-6 relative),
    their outcome fractions and the Brier score sum_o (p_o - f_o)^2."""
    df = pd.DataFrame(
        {
            **_case_columns(result),
            "outcome": result.outcome.astype(str),
            "n_draws": result.n_draws,
            **{f"p_{o}": result.probability[:, i] for i, o in enumerate(drft.OUTCOMES)},
            "p_failed": result.failed,
        }
    )
    n_dem = np.zeros(len(df), dtype=int)
    frac = np.full((len(df), len(PROB_OUTCOMES)), np.nan)
    if dem is not None and len(dem):
        d_out = dem["outcome"].to_numpy(dtype=object)
        for i, r in enumerate(df.itertuples(index=False)):
            hit = (
                (dem["gravity"].to_numpy(dtype=object) == r.gravity)
                & _same(dem["speed"].to_numpy(dtype=float), r.speed)
                & _same(dem["angle_deg"].to_numpy(dtype=float), r.angle_deg)
                & _same(dem["cohesion"].to_numpy(dtype=float), r.cohesion)
            )
            n_dem[i] = int(hit.sum())
            if n_dem[i]:
                frac[i] = [np.mean(d_out[hit] == o) for o in PROB_OUTCOMES]
    df["n_dem"] = n_dem
    for j, o in enumerate(PROB_OUTCOMES):
        df[f"f_{o}"] = frac[:, j]
    p = df[[f"p_{o}" for o in PROB_OUTCOMES]].to_numpy()
    df["brier"] = np.sum((p - frac) ** 2, axis=1)
    return df[list(DRAWS_UNITS)]
