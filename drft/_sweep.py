"""The paper's behaviour-map grid, for any set of gravities and cohesions, in one call."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import equinox as eqx
import numpy as np

from ._errors import ParameterError, check_range
from ._model import Impactor, Medium, SolverSettings
from ._outcome import OutcomeThresholds
from ._presets import EARTH_GRAVITY, froude_scaled_speed, resolve_gravity
from ._simulate import BatchResult, _to_si, classify_drft, drft_contact, simulate_batch
from ._solver import STATUS, Coefficients, coefficients, initial_state

__all__ = ["PAPER_SPEEDS", "PAPER_ANGLES", "SweepResult", "sweep"]

#: Earth impact speeds of the paper's maps [m/s]: 1.0 to 7.0 in steps of 0.5.
PAPER_SPEEDS: tuple[float, ...] = tuple(1.0 + 0.5 * i for i in range(13))
#: Impact angles of the paper's maps [deg]: 20 to 70 in steps of 5.
PAPER_ANGLES: tuple[float, ...] = tuple(20.0 + 5.0 * i for i in range(11))


class SweepResult(eqx.Module):
    """One row per case, arrays in SI.

    Attributes:
        g [m/s^2], speed [m/s], froude [-], angle_deg [deg], cohesion [Pa], outcome,
        status, t_end [s], max_depth [m], x_final [m], z_final [m], x_contact [m] (centre
        at the first sample in contact), n_steps; and `batch`,
        the dimensionless trajectories.
    """

    g: np.ndarray
    speed: np.ndarray
    froude: np.ndarray
    angle_deg: np.ndarray
    cohesion: np.ndarray
    outcome: np.ndarray
    status: np.ndarray
    t_end: np.ndarray
    max_depth: np.ndarray
    x_final: np.ndarray
    z_final: np.ndarray
    x_contact: np.ndarray
    n_steps: np.ndarray
    radius: float
    batch: BatchResult


def sweep(
    gravities: Sequence[str | float] = ("earth", "moon", "bennu"),
    cohesions: Sequence[float] = (0.0,),
    *,
    cohesion_scaling: str = "none",
    speeds_earth: Sequence[float] = PAPER_SPEEDS,
    angles_deg: Sequence[float] = PAPER_ANGLES,
    impactor: Impactor = Impactor(),
    medium: Medium = Medium(),
    settings: SolverSettings = SolverSettings(),
    thresholds: OutcomeThresholds = OutcomeThresholds(),
    start: str = "release",
    chunk: int = 128,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Every (gravity, cohesion, speed, angle) of the grid.

    Speeds are the Earth speeds Froude-scaled, v* = v sqrt(g*/g_E). Cohesions [Pa] are
    used as given at every gravity (`cohesion_scaling='none'`, like the paper's DEM beds,
    which share gamma_s), or are Earth values Bond-scaled, c* = c g*/g_E (`'bond'`).
    `medium.cohesion` is ignored: the cohesions come from `cohesions`.
    """
    if cohesion_scaling not in ("none", "bond"):
        raise ParameterError("cohesion_scaling", cohesion_scaling, "'none' or 'bond'")
    gs = [resolve_gravity(g) for g in gravities]
    cs = [check_range("cohesion", c, 0.0, math.inf, hi_open=True, unit="Pa") for c in cohesions]
    if not gs or not cs or not len(speeds_earth) or not len(angles_deg):
        raise ParameterError("grid", (len(gs), len(cs), len(speeds_earth), len(angles_deg)), "non-empty axes")
    rows = []
    for g in gs:
        for c in cs:
            c_here = c * g / EARTH_GRAVITY if cohesion_scaling == "bond" else c
            for v in speeds_earth:
                for ang in angles_deg:
                    rows.append((g, froude_scaled_speed(v, g), ang, c_here))
    arr = np.array(rows)
    y0 = np.stack([initial_state(impactor, g, v, ang, start=start) for g, v, ang, _ in rows])
    ks = [coefficients(impactor, eqx.tree_at(lambda m: m.cohesion, medium, c), g) for g, _, _, c in rows]
    k = Coefficients(
        np.array([float(q.k_alpha) for q in ks]),
        np.array([float(q.k_lam) for q in ks]),
        np.array([float(q.k_coh) for q in ks]),
    )
    order = np.lexsort((np.hypot(y0[:, 3], y0[:, 4]), np.asarray(k.k_coh)))
    batch = simulate_batch(y0, k, alpha_model=medium.alpha_model, settings=settings, chunk=chunk,
                           order=order, progress=progress)
    a = impactor.radius
    n = len(rows)
    out = {key: np.empty(n) for key in ("t_end", "max_depth", "x_final", "z_final", "x_contact")}
    outcome = np.empty(n, dtype=object)
    status = np.empty(n, dtype=object)
    for i, (g, *_rest) in enumerate(rows):
        t, state, _, wetted = _to_si(batch.ts[i], batch.ys[i], a, g)
        status[i] = STATUS[int(batch.status[i])]
        outcome[i] = classify_drft(t, state, wetted, a, g, status[i], thresholds)
        out["t_end"][i] = t[-1]
        out["max_depth"][i] = max(0.0, float(np.max(a - state[:, 1])))
        out["x_final"][i], out["z_final"][i] = state[-1, 0], state[-1, 1]
        touched = drft_contact(state, wetted, a)
        out["x_contact"][i] = state[int(np.argmax(touched)), 0] if touched.any() else np.nan
    return SweepResult(
        g=arr[:, 0], speed=arr[:, 1], froude=arr[:, 1] / np.sqrt(arr[:, 0] * a), angle_deg=arr[:, 2],
        cohesion=arr[:, 3], outcome=outcome, status=status, n_steps=batch.n_steps, radius=a, batch=batch, **out,
    )
