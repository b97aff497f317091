"""The paper's behaviour-map grid, for any set of gravities and cohesions, in one call."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import numpy as np

from ._envelope import outside_envelope
from ._errors import ParameterError, check_positive, check_range
from ._flight import (
    MAX_LANDINGS,
    SENSITIVITY_STEP,
    differs,
    flight_ending,
    landing_state,
    runout,
    shift_times,
)
from ._model import MEDIUM_FORMS, Impactor, Medium, SolverSettings
from ._observe import B_EXIT, F_PEAK, N_FL, T_C, T_DEC, T_EXIT, X_C, Z_MIN
from ._outcome import OUTCOMES, OutcomeThresholds, classify_observed, outcome_margins
from ._paper import PAPER_ANGLES, PAPER_SPEEDS
from ._presets import EARTH_GRAVITY, froude_scaled_speed, resolve_gravity, speed_from_froude
from ._shapes import resolve_body
from ._simulate import BatchResult, simulate_batch
from ._solver import coefficients, initial_state
from ._state import STATUS, Status, U, W, X, Z
from ._wetted import bottom_height

__all__ = [
    "PAPER_SPEEDS",
    "PAPER_ANGLES",
    "SweepResult",
    "sweep",
    "sweep_convergence",
    "DrawsResult",
    "SPREAD_PARAMETERS",
    "sweep_draws",
]


class SweepResult(eqx.Module):
    """One row per case, arrays in SI.

    Attributes:
        g [m/s^2], speed [m/s], froude [-], angle_deg [deg], cohesion [Pa], outcome,
        status (`decided` when the sweep stopped the trajectory once its outcome was
        certain), t_end [s] (where the integration stopped, flights followed included),
        max_depth [m] (exact, over the integrated part), x_final [m], z_final [m] (where
        the integration stopped: the final rest position only for full-length runs),
        t_contact [s], x_contact [m] (first contact, from the continuous solution), t_exit
        [s], bottom_exit [m] (crater exit and the lowest point's height there), t_decided
        [s], n_flights, margin [a] (smallest distance of a decisive quantity to a
        threshold, `drft.outcome_margins`), n_steps;
        runout [m] (`drft.Trajectory.runout`; NaN where not known, as for a trajectory
        stopped once decided), ending (`drft.Trajectory.ending`), n_landings,
        sensitive (1.0 / 0.0 where checked, NaN where not: `sensitivity`),
        peak_force [N/m], peak_deceleration [g of the body], peak_deceleration_earth
        [Earth g], impulse_x, impulse_z [N s/m] (`drft.Trajectory.impulse`),
        envelope ('' inside `drft.VALIDITY_ENVELOPE`, else how the case lies outside);
        and `batch`, the dimensionless first contact phase of each trajectory and its
        latched observables (at the end of the last phase).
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
    t_contact: np.ndarray
    t_exit: np.ndarray
    bottom_exit: np.ndarray
    t_decided: np.ndarray
    n_flights: np.ndarray
    margin: np.ndarray
    n_steps: np.ndarray
    radius: float
    batch: BatchResult
    runout: np.ndarray
    ending: np.ndarray
    n_landings: np.ndarray
    sensitive: np.ndarray
    peak_force: np.ndarray
    peak_deceleration: np.ndarray
    peak_deceleration_earth: np.ndarray
    impulse_x: np.ndarray
    impulse_z: np.ndarray
    envelope: np.ndarray


def _queue_order(y0: np.ndarray, k_coh: np.ndarray) -> np.ndarray:
    """Queue order of the refilling batch solver: the longest trajectories first.

    Only the final drain of the queue leaves slots idle, so what matters is that its last
    rows are short. The step counts of the paper's grid vary little (most 80-240), the
    strongest trend being cohesion (a cohesive low-gravity bed takes the most steps): rows
    by decreasing k_coh, then decreasing speed.
    """
    return np.lexsort((-np.hypot(y0[:, U], y0[:, W]), -np.asarray(k_coh)))


def _row_coefficients(body, medium: Medium, gs: Sequence[float], cs: Sequence[float]):
    """`Coefficients` of every group present (the model forms' too) as (n,) arrays, row i
    at gravity gs[i] [m/s^2] with cohesion cs[i] [Pa] (`medium.cohesion` replaced).

    The groups depend on (gravity, cohesion) only, so `coefficients` runs once per distinct
    pair: a sweep over draws repeats the grid's few pairs over thousands of rows.
    """
    pairs = {}
    for g, c in zip(gs, cs, strict=True):
        if (g, c) not in pairs:
            pairs[g, c] = coefficients(body, dataclasses.replace(medium, cohesion=c), g)
    return jax.tree_util.tree_map(
        lambda *q: np.array(q, dtype=float), *(pairs[g, c] for g, c in zip(gs, cs, strict=True))
    )


def _follow_batch(run, y0, k, v_esc, apex, geometry=None):
    """`run(y0, k, obs0)` -> BatchResult, its flights followed to their landing
    (`drft._flight`); returns the first BatchResult and per-row t_end, y_end, status codes,
    steps, obs, ending and landings (all rows in input order, dimensionless)."""
    first = run(y0, k, None)
    b = len(y0)
    t_end = np.nanmax(first.ts, axis=1)
    y_end, status, steps, obs = (
        first.final.copy(),
        first.status.copy(),
        first.n_steps.copy(),
        first.obs.copy(),
    )
    ending = np.full(b, "bed", dtype=object)
    landings = np.zeros(b, dtype=int)
    pending = status == int(Status.ESCAPE)
    while pending.any():
        idx = np.nonzero(pending)[0]
        verdict = flight_ending(y_end[idx], v_esc[idx], apex, geometry)
        gone = verdict != ""
        ending[idx[gone]] = verdict[gone]
        left = idx[~gone]
        ending[left[landings[left] >= MAX_LANDINGS]] = "bouncing"
        go = left[landings[left] < MAX_LANDINGS]
        if len(go) == 0:
            break
        y_land, tau = landing_state(y_end[go], geometry)
        t0 = t_end[go] + tau
        kk = jax.tree_util.tree_map(lambda q, go=go: np.asarray(q)[go], k)
        part = run(y_land, kk, shift_times(obs[go], -t0))
        t_end[go] = t0 + np.nanmax(part.ts, axis=1)
        y_end[go], status[go] = part.final, part.status
        steps[go] += part.n_steps
        obs[go] = shift_times(part.obs, t0)
        landings[go] += 1
        pending = np.zeros(b, dtype=bool)
        pending[go] = status[go] == int(Status.ESCAPE)
    return first, t_end, y_end, status, steps, obs, ending, landings


def sweep(
    gravities: Sequence[str | float] = ("earth", "moon", "bennu"),
    cohesions: Sequence[float] = (0.0,),
    *,
    cohesion_scaling: str = "none",
    speeds: Sequence[float] | None = None,
    speeds_earth: Sequence[float] | None = None,
    angles_deg: Sequence[float] = PAPER_ANGLES,
    froudes: Sequence[float] | None = None,
    impactor: Impactor = Impactor(),
    medium: Medium = Medium(),
    settings: SolverSettings = SolverSettings(),
    thresholds: OutcomeThresholds = OutcomeThresholds(),
    start: str = "release",
    chunk: int = 32,
    stop_when_decided: bool = True,
    samples: bool = False,
    progress: Callable[[int, int], None] | None = None,
    escape_speed: float | None = None,
    escape_apex: float | None = None,
    sensitivity: bool = False,
    shape=None,
) -> SweepResult:
    """Every (gravity, cohesion, speed, angle) of the grid.

    Speeds are given in one of three ways (at most one): `speeds`, impact speeds [m/s] used
    as given at every gravity; `speeds_earth`, Earth speeds [m/s] Froude-scaled to each
    gravity, v* = v sqrt(g*/g_E) (the paper's convention); or `froudes`, Froude numbers
    (the same at every gravity). None of them: the paper's Earth speeds, Froude-scaled.
    Cohesions [Pa] are used as given at every gravity (`cohesion_scaling='none'`, like the
    paper's DEM beds, which share gamma_s), or are Earth values Bond-scaled, c* = c g*/g_E
    (`'bond'`). `medium.cohesion` is ignored: the cohesions come from `cohesions`.

    `stop_when_decided` (default) ends each trajectory as soon as its outcome is certain
    (`drft._observe`): the outcomes are those of full-length runs, but `x_final`,
    `z_final` and `t_end` are where the integration stopped and the run-out is NaN. False
    runs every trajectory to rest or t_max, its flights followed to their landing
    (`escape_speed` [m/s], `escape_apex` [m]: as for `simulate`), so the run-out is known.
    `sensitivity` also runs every case with its speed and its angle changed by 1e-6
    (relative), three times the work, and fills `sensitive` (`simulate`). `samples` keeps
    the samples of each trajectory's first contact phase in `batch` (`simulate_batch`);
    by default only the initial and terminal states are kept. `shape`: as for `simulate`
    (None: the disc `impactor`; an ellipse's or polygon's geometry is compiled once for
    the whole grid, its half-width the `radius` and the length unit of Froude numbers).

    Raises:
        ParameterError: an argument of the wrong type (a string or a scalar where a
            sequence is expected, a dict for a module) or out of range, named.
    """
    from ._checks import check_callable, check_sequence, check_simulate_args

    check_simulate_args(impactor, medium, settings, thresholds, stop_when_decided, sensitivity, samples)
    check_callable("progress", progress)
    impactor, shape = resolve_body(impactor, shape)
    body = impactor if shape is None else shape
    geometry = None if shape is None else shape.geometry
    if cohesion_scaling not in ("none", "bond"):
        raise ParameterError("cohesion_scaling", cohesion_scaling, "'none' or 'bond'")
    given = [
        n
        for n, v in (("speeds", speeds), ("speeds_earth", speeds_earth), ("froudes", froudes))
        if v is not None
    ]
    if len(given) > 1:
        raise ParameterError("/".join(given), "all given", "at most one of speeds, speeds_earth, froudes")
    gs = [resolve_gravity(g) for g in check_sequence("gravities", gravities)]
    cs = [
        check_range("cohesion", c, 0.0, math.inf, hi_open=True, unit="Pa")
        for c in check_sequence("cohesions", cohesions)
    ]
    angles_deg = check_sequence("angles_deg", angles_deg)
    for ang in angles_deg:
        check_range("angle_deg", ang, 0.0, 90.0, lo_open=True, unit="deg")
    if speeds is not None:
        speeds = [check_positive("speeds", v, "m/s") for v in check_sequence("speeds", speeds)]
    elif froudes is not None:
        froudes = [
            check_range("froude", f, 0.0, math.inf, lo_open=True, hi_open=True)
            for f in check_sequence("froudes", froudes)
        ]
    else:
        speeds_earth = PAPER_SPEEDS if speeds_earth is None else check_sequence("speeds_earth", speeds_earth)
    rows = []
    for g in gs:
        for c in cs:
            c_here = c * g / EARTH_GRAVITY if cohesion_scaling == "bond" else c
            if speeds is not None:
                here = list(speeds)
            elif froudes is None:
                here = [froude_scaled_speed(v, g) for v in speeds_earth]
            else:
                here = [speed_from_froude(f, g, body.half_width) for f in froudes]
            for v in here:
                for ang in angles_deg:
                    rows.append((g, v, float(ang), c_here))
    arr = np.array(rows)
    n = len(rows)
    y0 = np.stack([initial_state(body, g, v, ang, start=start) for g, v, ang, _ in rows])
    k = _row_coefficients(body, medium, [r[0] for r in rows], [r[3] for r in rows])
    a = body.half_width
    g_arr = arr[:, 0]
    vu = np.sqrt(g_arr * a)
    if sensitivity:  # the perturbed copies run in the same batch
        d = SENSITIVITY_STEP
        up = arr[:, 2] * (1 + d)
        ang_p = np.where(up <= 90.0, up, arr[:, 2] * (1 - d))
        y_s = np.stack([initial_state(body, g, v * (1 + d), ang, start=start) for g, v, ang, _ in rows])
        y_a = np.stack(
            [initial_state(body, g, v, ang_p[i], start=start) for i, (g, v, _, _) in enumerate(rows)]
        )
        y0 = np.concatenate([y0, y_s, y_a])
        k = jax.tree_util.tree_map(lambda q: np.tile(q, 3), k)
    m = len(y0)
    v_esc = np.full(m, math.inf)
    if escape_speed is not None:
        v_esc = check_positive("escape_speed", escape_speed, "m/s") / np.tile(vu, m // n)
    apex = math.inf if escape_apex is None else check_positive("escape_apex", escape_apex, "m") / a

    def run(y, kk, o0):
        order = (
            _queue_order(y, np.asarray(kk.k_coh))
            if not samples
            else np.lexsort((np.hypot(y[:, U], y[:, W]), np.asarray(kk.k_coh)))
        )
        return simulate_batch(
            y,
            kk,
            alpha_model=medium.alpha_model,
            settings=settings,
            thresholds=thresholds,
            stop_when_decided=stop_when_decided,
            samples=samples,
            chunk=chunk,
            order=order,
            progress=progress if o0 is None else None,
            obs0=o0,
            gyration=body.gyration,
            geometry=geometry,
        )

    first, t_end, y_end, status_c, steps, obs, ending, landings = _follow_batch(
        run, y0, k, v_esc, apex, geometry
    )
    status = np.array([STATUS[int(q)] for q in status_c], dtype=object)
    bottoms = [None] * m if geometry is None else list(bottom_height(y_end, geometry, np))
    outcome = np.array(
        [
            classify_observed(obs[i], status[i], y_end[i], thresholds, body.gyration, bottoms[i])
            for i in range(m)
        ],
        dtype=object,
    )
    run_out = np.array([runout(obs[i], y_end[i], status[i], ending[i], geometry) for i in range(m)])
    sensitive = np.full(n, np.nan)
    if sensitivity:
        sensitive = np.array(
            [
                float(
                    any(
                        differs(outcome[i], ending[i], run_out[i], outcome[j], ending[j], run_out[j])
                        for j in (i + n, i + 2 * n)
                    )
                )
                for i in range(n)
            ]
        )
        sensitive[status[:n] == Status.FAILED.label] = np.nan
    sl = slice(0, n)
    first = BatchResult(
        *(np.asarray(q)[sl] for q in (first.ts, first.ys, first.status, first.n_steps, first.obs))
    )
    t_end, y_end, status, steps, obs = t_end[sl], y_end[sl], status[sl], steps[sl], obs[sl]
    outcome, run_out, ending, landings = outcome[sl], run_out[sl], ending[sl], landings[sl]
    tu = np.sqrt(a / g_arr)
    gyr = body.gyration
    margin = np.array(
        [outcome_margins(obs[i], y_end[i], thresholds, gyr, bottoms[i])["margin"] for i in range(n)]
    )
    mass = body.mass
    dv_x = (y_end[:, U] - y0[sl, U]) * vu
    dv_z = (y_end[:, W] - y0[sl, W]) * vu
    f_peak = obs[:, F_PEAK]
    envelope = np.array(
        [
            "; ".join(
                outside_envelope(froude=v / math.sqrt(g * a), angle_deg=ang, cohesion=c, g=g, impactor=body)
            )
            for g, v, ang, c in rows
        ],
        dtype=object,
    )
    return SweepResult(
        g=g_arr,
        speed=arr[:, 1],
        froude=arr[:, 1] / vu,
        angle_deg=arr[:, 2],
        cohesion=arr[:, 3],
        outcome=outcome,
        status=status,
        n_steps=steps,
        radius=a,
        batch=first,
        t_end=t_end * tu,
        max_depth=np.maximum(0.0, (1.0 - obs[:, Z_MIN]) * a),
        x_final=y_end[:, X] * a,
        z_final=y_end[:, Z] * a,
        x_contact=obs[:, X_C] * a,
        t_contact=obs[:, T_C] * tu,
        t_exit=obs[:, T_EXIT] * tu,
        bottom_exit=obs[:, B_EXIT] * a,
        t_decided=obs[:, T_DEC] * tu,
        n_flights=obs[:, N_FL].astype(int),
        margin=margin,
        runout=run_out * a,
        ending=ending,
        n_landings=landings,
        sensitive=sensitive,
        peak_force=f_peak * mass * g_arr,
        peak_deceleration=f_peak,
        peak_deceleration_earth=f_peak * g_arr / EARTH_GRAVITY,
        impulse_x=mass * dv_x,
        impulse_z=mass * (dv_z + g_arr * t_end * tu),
        envelope=envelope,
    )


def sweep_convergence(
    *args, factor: float = 10.0, settings: SolverSettings = SolverSettings(), **kwargs
) -> dict:
    """Outcomes of `sweep` with `settings` (stopping when decided) against a reference
    with `factor` times tighter tolerances run to the trajectories' ends.

    Arguments:
        args, kwargs: passed to `sweep` (grid, media, thresholds).
        factor: tolerance ratio of the reference (rtol and atol divided by it).

    Returns:
        dict with `cases`, `agreement` (fraction of equal outcomes), `differing` (one dict
        per differing case: gravity g, froude, angle_deg, cohesion, both outcomes and the
        reference's margin to the nearest threshold [a]), and both `SweepResult`s.
    """
    check_range("factor", factor, 1.0, math.inf, hi_open=True)
    fast = sweep(*args, settings=settings, **kwargs)
    tight = dataclasses.replace(settings, rtol=settings.rtol / factor, atol=settings.atol / factor)
    ref = sweep(*args, settings=tight, **{**kwargs, "stop_when_decided": False})
    diff = np.nonzero(fast.outcome != ref.outcome)[0]
    rows = [
        {
            "g": float(ref.g[i]),
            "froude": float(ref.froude[i]),
            "angle_deg": float(ref.angle_deg[i]),
            "cohesion": float(ref.cohesion[i]),
            "outcome": str(fast.outcome[i]),
            "reference": str(ref.outcome[i]),
            "margin": float(ref.margin[i]),
            "margin_default": float(fast.margin[i]),
        }
        for i in diff
    ]
    return {
        "cases": len(ref.g),
        "agreement": 1.0 - len(diff) / len(ref.g),
        "differing": rows,
        "result": fast,
        "reference": ref,
    }


#: `Medium` parameters a user's soil uncertainty may spread (`sweep_draws`), and the
#: groups (`Coefficients`) that a factor on each multiplies: the groups are linear in them.
SPREAD_PARAMETERS = {
    "zeta": ("k_alpha",),
    "lam": ("k_lam",),
    "packing": ("k_lam", "k_deep"),
    "grain_density": ("k_lam", "k_deep"),
    "cohesion": ("k_coh", "k_pull"),
    "pull_off": ("k_pull",),
    "surface_rise": ("k_rise",),
    "drag_depth": ("k_deep",),
    "static_weakening": ("k_weak",),
}


class DrawsResult(eqx.Module):
    """Outcome probabilities of every case of a sweep over parameter draws (`sweep_draws`).

    Attributes:
        g [m/s^2], speed [m/s], froude [-], angle_deg [deg], cohesion [Pa]: the grid, one
        entry per case (as `SweepResult`); outcome: the nominal medium's outcome;
        probability: (n, len(OUTCOMES)) fraction of the draws giving each of
        `drft.OUTCOMES` [-]; failed: (n,) fraction of the draws whose solve failed [-];
        factors: (D, 3 + forms) the multiplicative factor of each group in each draw [-],
        columns `groups`; n_draws: D.
    """

    g: np.ndarray
    speed: np.ndarray
    froude: np.ndarray
    angle_deg: np.ndarray
    cohesion: np.ndarray
    outcome: np.ndarray
    probability: np.ndarray
    failed: np.ndarray
    factors: np.ndarray
    groups: tuple = eqx.field(static=True)
    n_draws: int = eqx.field(static=True)


def _draw_factors(n_draws, spread, factors, medium: Medium, groups: tuple, seed) -> np.ndarray:
    """(D, len(groups)) factors: log-normal exp(rel z) per spread parameter, times `factors`."""
    out = np.ones((n_draws, len(groups)))
    rng = np.random.default_rng(seed)
    for name, rel in spread.items():
        if name not in SPREAD_PARAMETERS:
            raise ParameterError("medium_spread", name, f"parameters among {tuple(SPREAD_PARAMETERS)}")
        if isinstance(rel, bool) or not isinstance(rel, int | float) or not (math.isfinite(rel) and rel >= 0):
            raise ParameterError("medium_spread", f"{name}={rel}", "a relative spread REL >= 0 (finite)")
        hit = [groups.index(q) for q in SPREAD_PARAMETERS[name] if q in groups]
        if name in MEDIUM_FORMS and not hit:
            raise ParameterError(
                "medium_spread",
                f"{name}={rel}",
                f"{name} spread only with a medium whose {name} is above 0 (at 0 the form is off: "
                f"the paper's model, nothing to spread; this medium's {name}: {getattr(medium, name)})",
            )
        f = np.exp(rel * rng.standard_normal(n_draws))
        if name == "packing" and np.max(f) * medium.packing >= 1.0:
            raise ParameterError(
                "medium_spread",
                f"packing={rel}",
                f"a spread whose draws keep packing < 1 (one drew {np.max(f) * medium.packing:.4g})",
            )
        out[:, hit] *= f[:, None]
    if factors is not None:
        arr = np.asarray(factors, dtype=float)
        if arr.shape != (n_draws, 3) or not np.all(np.isfinite(arr) & (arr > 0)):
            raise ParameterError(
                "factors", f"shape {arr.shape}", f"({n_draws}, 3) finite factors > 0 of k_alpha, k_lam, k_coh"
            )
        out[:, :3] *= arr
    return out


def sweep_draws(
    n_draws: int,
    *,
    spread: dict[str, float] | None = None,
    factors: np.ndarray | None = None,
    seed: int = 0,
    chunk: int = 32,
    **kwargs,
) -> DrawsResult:
    """Outcome probabilities of a sweep's cases over draws of the medium's parameters.

    The grid is `sweep(**kwargs)`'s (run once with the nominal medium, stopped once
    decided, which also gives each case's state at release); then every case runs once
    per draw, all in one vmapped batch of the refilling solver (`simulate_batch`), each
    trajectory stopped once its outcome is certain. A draw multiplies each spread
    parameter p by exp(rel z), z standard normal (log-normal, relative spread `rel`), and
    so the groups linear in it (`SPREAD_PARAMETERS`); `factors` (e.g. drawn from a fit's
    covariance) multiply k_alpha, k_lam, k_coh on top.

    Arguments:
        n_draws: D, an integer >= 1.
        spread: {parameter: rel} [-], parameters among `SPREAD_PARAMETERS`, rel >= 0.
        factors: (D, 3) positive factors of (k_alpha, k_lam, k_coh), or None.
        seed: of the draws (numpy `default_rng`), an integer >= 0.
        chunk: slots of the refilling solver.
        **kwargs: `sweep`'s grid, impactor, medium, settings, thresholds, start
            (`stop_when_decided`, `samples`, `sensitivity` are set here).

    Returns:
        `DrawsResult`.

    Raises:
        ParameterError: n_draws not an integer >= 1; an unknown spread parameter, a
            negative or non-finite spread, a packing spread that draws packing >= 1, a
            form's spread without the form; bad `factors`; `seed` not an integer >= 0;
            any `sweep` argument error.
    """
    if isinstance(n_draws, bool) or not isinstance(n_draws, int) or n_draws < 1:
        raise ParameterError("n_draws", n_draws, "an integer >= 1")
    # numpy raises its own ValueError for a negative seed and accepts a bool.
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError("seed", seed, "an integer >= 0")
    for fixed in ("stop_when_decided", "samples", "sensitivity"):
        if fixed in kwargs:
            raise ParameterError(fixed, kwargs[fixed], "not an argument of sweep_draws (set by it)")
    if kwargs.get("shape") is not None:
        raise ParameterError("shape", kwargs["shape"], "None: sweep_draws runs the disc")
    impactor = kwargs.get("impactor", Impactor())
    medium = kwargs.get("medium", Medium())
    settings = kwargs.get("settings", SolverSettings())
    thresholds = kwargs.get("thresholds", OutcomeThresholds())
    from ._checks import check_type

    check_type("impactor", impactor, Impactor, "drft.Impactor")
    check_type("medium", medium, Medium, "drft.Medium")
    spread = {} if spread is None else dict(spread)
    # The draws are checked before anything is integrated.
    forms = coefficients(impactor, medium, EARTH_GRAVITY).forms
    groups = ("k_alpha", "k_lam", "k_coh", *forms)
    f = _draw_factors(n_draws, spread, factors, medium, groups, seed)
    nominal = sweep(**kwargs, chunk=chunk, stop_when_decided=True, sensitivity=False)
    n = len(nominal.outcome)
    y0 = nominal.batch.ys[:, 0]
    k = _row_coefficients(impactor, medium, nominal.g.tolist(), nominal.cohesion.tolist())
    # Rows draw-major: draw d of case j is row d n + j.
    kk = eqx.tree_at(
        lambda q: [getattr(q, name) for name in groups],
        k,
        [np.repeat(f[:, i], n) * np.tile(getattr(k, name), n_draws) for i, name in enumerate(groups)],
    )
    ys = np.tile(y0, (n_draws, 1))
    batch = simulate_batch(
        ys,
        kk,
        alpha_model=medium.alpha_model,
        settings=settings,
        thresholds=thresholds,
        stop_when_decided=True,
        samples=False,
        chunk=chunk,
        order=_queue_order(ys, kk.k_coh),
        gyration=impactor.gyration,
    )
    final = batch.final
    labels = np.array(
        [
            classify_observed(
                batch.obs[i], STATUS[int(batch.status[i])], final[i], thresholds, impactor.gyration
            )
            for i in range(len(ys))
        ],
        dtype=object,
    ).reshape(n_draws, n)
    status = np.array([STATUS[int(s)] for s in batch.status], dtype=object).reshape(n_draws, n)
    prob = np.stack(
        [np.mean((labels == o) & (status != Status.FAILED.label), axis=0) for o in OUTCOMES], axis=1
    )
    return DrawsResult(
        g=nominal.g,
        speed=nominal.speed,
        froude=nominal.froude,
        angle_deg=nominal.angle_deg,
        cohesion=nominal.cohesion,
        outcome=nominal.outcome,
        probability=prob,
        failed=np.mean(status == Status.FAILED.label, axis=0),
        factors=f,
        groups=groups,
        n_draws=n_draws,
    )
