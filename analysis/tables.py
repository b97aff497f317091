"""DataFrames of DRFT results: trajectories and sweeps, with their column units."""

from __future__ import annotations

import numpy as np
import pandas as pd

import drft

__all__ = ["TRAJECTORY_UNITS", "SWEEP_UNITS", "trajectory_frame", "sweep_frame", "run_sweep", "summary"]

TRAJECTORY_UNITS = {"t": "s", "x": "m", "z": "m", "phi": "rad", "u": "m/s", "w": "m/s", "omega": "rad/s"}

SWEEP_UNITS = {
    "g": "m/s^2",
    "gravity": "",
    "speed": "m/s",
    "froude": "-",
    "angle_deg": "deg",
    "cohesion": "Pa",
    "gamma_s": "J/m^2 (paper tensile fit sigma(gamma_s) = cohesion)",
    "bond": "- (rho g a / c)",
    "outcome": "",
    "status": "",
    "t_end": "s",
    "max_depth": "m",
    "x_final": "m",
    "z_final": "m",
    "runout": "m (final centre x minus x at first contact)",
    "n_steps": "-",
}


def trajectory_frame(traj: drft.Trajectory) -> pd.DataFrame:
    """A trajectory as a table `t,x,z,phi,u,w,omega` (SI; x, z of the disc centre)."""
    return pd.DataFrame(np.column_stack([traj.t, traj.state]), columns=list(TRAJECTORY_UNITS))


def sweep_frame(result: drft.SweepResult) -> pd.DataFrame:
    """One row per case of a sweep (schema shared with DEM maps; units in SWEEP_UNITS)."""
    df = pd.DataFrame(
        {
            "g": result.g,
            "gravity": [drft.gravity_name(g) for g in result.g],
            "speed": result.speed,
            "froude": result.froude,
            "angle_deg": result.angle_deg,
            "cohesion": result.cohesion,
            "gamma_s": [drft.gamma_s_from_tensile_strength(c) for c in result.cohesion],
            "bond": [drft.traction_bond(c, g, result.radius) for c, g in zip(result.cohesion, result.g, strict=True)],
            "outcome": result.outcome.astype(str),
            "status": result.status.astype(str),
            "t_end": result.t_end,
            "max_depth": result.max_depth,
            "x_final": result.x_final,
            "z_final": result.z_final,
            "runout": result.x_final - result.x_contact,
            "n_steps": result.n_steps,
        }
    )
    return df


def run_sweep(*args, progress: bool = False, **kwargs) -> pd.DataFrame:
    """`drft.sweep` returned as a DataFrame; `progress=True` shows a progress bar."""
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=None, unit="traj", desc="sweep")

        def tick(done: int, total: int) -> None:
            bar.total = total
            bar.n = done
            bar.refresh()

        try:
            return sweep_frame(drft.sweep(*args, progress=tick, **kwargs))
        finally:
            bar.close()
    return sweep_frame(drft.sweep(*args, **kwargs))


def summary(traj: drft.Trajectory) -> dict:
    """Headline numbers of one trajectory (SI)."""
    x, z, phi, u, w, om = (float(v) for v in traj.final)
    return {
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
