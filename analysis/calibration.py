"""Differentiable calibration: DRFT coefficients fitted to impact trajectories by gradient.

Two kinds of target. `TargetTrajectory` is one trajectory (a DRFT run, or one DEM impact:
past tau ~ 1 a single cohesionless DEM impact is not reproducible, see the null control,
so one run is a poor target). `EnsembleTargets` is what the DEM can reproduce: sets of
DEM impacts of one cell (Froude number, angle, DEM Bond number; release points and
gravities pooled), compared member by member up to the time the null control's twins
part (`divergence_time`) and through their ensemble mean after it. `calibrate` fits
either, returns each fitted group with its uncertainty (Jacobian covariance), and
`bootstrap` resamples the release points. A fit that stops unconverged says so
(`converged` False): `fit_table` never reports its numbers.

The dimensionless groups k = (k_alpha, k_lam, k_coh) (see `drft.Coefficients`) are fitted
in log form to the disc-centre positions of one or more trajectories, with
`optimistix.LevenbergMarquardt`; the Jacobian comes from forward-mode `jax` through the
diffrax solve (three parameters); `jax.grad` (reverse mode, `RecursiveCheckpointAdjoint`)
works through the same function. Trajectories at several gravities fitted with
one shared k are exactly the Bond-scaled hypothesis: if DRFT with Bond-scaled cohesion
described the DEM, one k would fit all gravities as well as one k per gravity.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pandas as pd

import drft
from drft._errors import check_positive, check_range
from drft._solver import DT0, vector_field

__all__ = [
    "EnsembleTargets",
    "bootstrap",
    "CALIBRATION_SETTINGS",
    "ENSEMBLE_SETTINGS",
    "DIVERGENCE_TOLERANCE",
    "FIT_HORIZON",
    "FIT_SPACING",
    "CELL",
    "cells",
    "divergence_time",
    "dem_members",
    "ensemble_targets",
    "pad_targets",
    "FAILED_POSITION",
    "TargetTrajectory",
    "positions",
    "residuals",
    "calibrate",
    "to_si",
]


def _column(name: str, values, n: int | None = None) -> np.ndarray:
    """A 1-D float column, finite, with `n` entries when given (ParameterError naming it)."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise drft.ParameterError(name, type(values).__name__, "a 1-D sequence of numbers") from None
    if arr.ndim != 1 or len(arr) == 0:
        raise drft.ParameterError(name, f"shape {arr.shape}", "a non-empty 1-D sequence of numbers")
    if n is not None and len(arr) != n:
        raise drft.ParameterError(name, f"{len(arr)} values", f"{n} values, as many as t")
    bad = np.flatnonzero(~np.isfinite(arr))
    if len(bad):
        raise drft.ParameterError(name, f"{arr[bad[0]]} at row {int(bad[0])}", "finite numbers in every row")
    return arr


class TargetTrajectory(eqx.Module):
    """A trajectory to fit, dimensionless (time / sqrt(a/g), lengths and positions / a).

    Attributes:
        t: sample times [sqrt(a/g)], t[0] = 0 at the state `y0`.
        xz: (N, 2) centre positions [a] (x relative to the first sample, z above the surface).
        y0: initial state (x, z, phi, u, w, omega, work, wetted), dimensionless.
    """

    t: jax.Array
    xz: jax.Array
    y0: jax.Array

    @staticmethod
    def from_table(t, x, z, u, w, *, radius: float, g: float, omega=None) -> TargetTrajectory:
        """From SI columns (s, m, m/s, rad/s), e.g. a DEM `trajectory.csv`.

        Arguments:
            t, x, z, u, w: time [s], centre position [m] (z above the surface) and
                velocity [m/s], one entry per sample (at least two, increasing times).
            radius: disc radius a [m], > 0. g: gravity [m/s^2], > 0.
            omega: spin [rad/s] (only its first sample is used); None: 0.

        Raises:
            ParameterError: radius or g not finite and > 0; a column empty, not 1-D, of
                another length than `t`, or with a non-finite row; times not increasing.
        """
        radius = check_positive("radius", radius, "m")
        g = check_positive("g", g, "m/s^2")
        tu, vu = math.sqrt(radius / g), math.sqrt(g * radius)
        # Plain arrays first: a pandas column's [0] would be a label, not the first sample.
        t = _column("t", t)
        x, z, u, w = (_column(n, c, len(t)) for n, c in (("x", x), ("z", z), ("u", u), ("w", w)))
        if len(t) < 2 or not np.all(np.diff(t) > 0):
            raise drft.ParameterError("t", f"{len(t)} samples", "at least 2 samples at increasing times [s]")
        t = (t - t[0]) / tu
        x = (x - x[0]) / radius
        z = z / radius
        om = 0.0 if omega is None else float(_column("omega", omega, len(t))[0]) * tu
        y0 = np.array([0.0, z[0], 0.0, u[0] / vu, w[0] / vu, om, 0.0, 0.0])
        return TargetTrajectory(jnp.asarray(t), jnp.asarray(np.column_stack([x, z])), jnp.asarray(y0))


class EnsembleTargets(eqx.Module):
    """Sets of DEM impacts to fit, one per cell, on one dimensionless time grid after contact.

    Each ensemble's members are impacts that DRFT cannot tell apart (same Froude number,
    angle and DEM Bond number; other release points, other gravities): DRFT gives them
    one trajectory, from the ensemble's mean state at first contact. The objective
    (`residuals`) compares it with every member up to the null control's divergence time
    (the first `n_pre` samples) and with the ensemble's mean centre after it, where single
    impacts are no longer reproducible. Build it with `ensemble_targets`.

    Attributes:
        t: (N,) times after contact [sqrt(a/g)], shared by every ensemble.
        y0: (E, N_STATE) initial states at contact (dimensionless).
        members: (E, M, N, 2) centre positions [a] (x from the contact point, z above the
            surface); NaN after a member's record ends and for padding.
        weights: (E, M) member weights [-] (1, 0 for padding; a bootstrap resample's counts).
        n_pre: samples compared member by member (t <= the divergence time).
        names: (E,) each ensemble's label (source, gravities, Froude number, angle, Bond).
        run_ids: (E,) each ensemble's member run ids.
        releases: (E,) each member's release point (`location`, fraction of bed width).
    """

    t: jax.Array
    y0: jax.Array
    members: jax.Array
    weights: jax.Array
    n_pre: int = eqx.field(static=True)
    names: tuple = eqx.field(static=True)
    run_ids: tuple = eqx.field(static=True)
    releases: tuple = eqx.field(static=True)

    def __check_init__(self):
        e = len(self.names)
        if e == 0:
            raise drft.ParameterError("targets", "no ensembles", "at least one ensemble of DEM impacts")
        shapes = (self.y0.shape, self.members.shape[:1], self.weights.shape[:1], (len(self.run_ids),))
        if any(sh[0] != e for sh in shapes):
            raise drft.ParameterError("targets", f"shapes {shapes}", f"{e} ensembles in every field")

    @property
    def n_impacts(self) -> int:
        """Members with a non-zero weight (a bootstrap resample counts distinct members)."""
        return int(np.sum(np.asarray(self.weights) > 0))

    def reweighted(self, weights) -> EnsembleTargets:
        """The same ensembles with other member weights (E, M) [-] (a resample)."""
        return eqx.tree_at(lambda e: e.weights, self, jnp.asarray(weights, dtype=float))


#: Position [a] put in place of every sample of a solve that failed (max_steps): far from any
#: target, so a least-squares step into such a region is rejected rather than crashing the fit.
FAILED_POSITION = 1e3


#: Solver settings of the fits: the drft vector field and solver, tighter than the sweeps'
#: defaults (the residuals are compared at 1e-5 a) and with room for long targets.
CALIBRATION_SETTINGS = drft.SolverSettings(rtol=1e-7, atol=1e-9, max_steps=20000)

#: Solver settings of ensemble fits: the sweeps' tolerances (the DEM members scatter by
#: 1e-2 a and more, so 1e-7 buys nothing) with room for long targets.
ENSEMBLE_SETTINGS = drft.SolverSettings(max_steps=20000)


def _coefficients(log_k, forms: tuple[str, ...]) -> drft.Coefficients:
    """k = exp(log_k): the paper's three groups, then those of the model forms `forms`."""
    k = jnp.exp(log_k)
    return drft.Coefficients(k[0], k[1], k[2], **{n: k[3 + i] for i, n in enumerate(forms)})


def _solve(log_k, t, y0, alpha_model, settings: drft.SolverSettings, forward: bool, forms=()) -> jax.Array:
    """DRFT centre positions (N, 2) [a] at times `t` from `y0`, k = exp(log_k) (`forms`:
    the model forms whose groups follow the paper's three in log_k).

    The solve ends at rest as drft's solver does (speed below `settings.stop_speed` with the
    disc submerged: past it the tractions only chatter around zero speed); the disc then
    stays where it stopped.
    """
    k = _coefficients(log_k, tuple(forms))

    def field(t, y, args):
        return vector_field(y, k, alpha_model, settings.n_gauss, settings.cohesion_depth)

    def at_rest(t, y, args, **_):
        return (y[drft.STATE.u] ** 2 + y[drft.STATE.w] ** 2 < settings.stop_speed**2) & (
            y[drft.STATE.z] < 1.0
        )

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        t[0],
        t[-1],
        DT0,
        y0,
        saveat=diffrax.SaveAt(ts=t),
        stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol),
        max_steps=settings.max_steps,
        adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
        event=diffrax.Event(at_rest),
        throw=False,
    )
    ok = (sol.result == diffrax.RESULTS.successful) | (sol.result == diffrax.RESULTS.event_occurred)
    # Samples after the rest event are not saved (inf): the disc stays at its last saved
    # place (it was moving slower than the rest speed, within one sample of stopping).
    xz = sol.ys[:, :2]
    saved = jnp.isfinite(xz[:, 0])
    last = jax.lax.cummax(jnp.where(saved, jnp.arange(t.shape[0]), 0))
    return jnp.where(ok, xz[last], FAILED_POSITION)


def positions(
    log_k: jax.Array,
    target: TargetTrajectory | EnsembleTargets,
    alpha_model="li2013",
    settings: drft.SolverSettings = CALIBRATION_SETTINGS,
    forward: bool = False,
    forms: tuple[str, ...] = (),
) -> jax.Array:
    """DRFT centre positions [a] at the target's times for k = exp(log_k); no events.

    log_k holds log k_alpha, log k_lam, log k_coh, then the logs of the groups of the model
    forms named in `forms` (`drft.FORM_GROUPS` names, e.g. `("k_pull",)`), in that order.

    The equations of motion are drft's own (`drft.vector_field`), integrated as the drft
    solver does (Tsit5, PID controller, first trial step `drft._solver.DT0`) with
    `settings` (n_gauss, cohesion_depth, rtol, atol and `max_steps`, the ODE step limit).

    Differentiable: reverse mode (`jax.grad`) by default; `forward=True` switches diffrax to
    forward mode, cheaper for Jacobians with three parameters. A solve that runs out of
    `settings.max_steps` (the optimiser may probe extreme k) returns `FAILED_POSITION`
    everywhere instead of raising.

    Returns:
        (N, 2) for a `TargetTrajectory`; (E, N, 2), one trajectory per ensemble (vmapped),
        for `EnsembleTargets`.
    """
    if isinstance(target, EnsembleTargets):
        return jax.vmap(lambda y: _solve(log_k, target.t, y, alpha_model, settings, forward, forms))(
            target.y0
        )
    return _solve(log_k, target.t, target.y0, alpha_model, settings, forward, forms)


_positions_jit = eqx.filter_jit(positions)


def _ensemble_residuals(xz: jax.Array, tg: EnsembleTargets) -> jax.Array:
    """Residuals [a] of DRFT positions (E, N, 2) against the ensembles.

    Before the divergence time each member counts with weight w_m / sum(w) (the residual
    sqrt(w_m / W) (p - x_m)); after it the weighted ensemble mean counts once. Each
    ensemble is normalised by the square root of its samples with data, and the whole by
    sqrt(E): the sum of squares is the ensembles' mean of their time-mean square distance.
    """
    mem = tg.members
    valid = jnp.isfinite(mem[..., 0])  # (E, M, N)
    filled = jnp.where(valid[..., None], mem, 0.0)
    w = tg.weights[:, :, None] * valid.astype(mem.dtype)  # (E, M, N)
    total = jnp.sum(w, axis=1)  # (E, N)
    has = total > 0
    safe = jnp.where(has, total, 1.0)
    pre = jnp.arange(tg.t.shape[0]) < tg.n_pre  # (N,)
    d = xz[:, None] - filled  # (E, M, N, 2)
    r_pre = jnp.sqrt(w / safe[:, None])[..., None] * d * pre.astype(mem.dtype)[None, None, :, None]
    mean = jnp.sum(w[..., None] * filled, axis=1) / safe[..., None]  # (E, N, 2)
    r_post = jnp.where((has & ~pre[None, :])[..., None], xz - mean, 0.0)
    n_e = jnp.maximum(jnp.sum(has, axis=1), 1)  # (E,)
    scale = 1.0 / jnp.sqrt((n_e * xz.shape[0]).astype(mem.dtype))
    return jnp.concatenate(
        [(r_pre * scale[:, None, None, None]).ravel(), (r_post * scale[:, None, None]).ravel()]
    )


def residuals(log_k, targets: Sequence[TargetTrajectory] | EnsembleTargets, **kw) -> jax.Array:
    """Stacked position residuals [a]: of each trajectory normalised by sqrt(samples), or
    of `EnsembleTargets` (members before the divergence time, ensemble means after)."""
    if isinstance(targets, EnsembleTargets):
        return _ensemble_residuals(positions(log_k, targets, **kw), targets)
    return jnp.concatenate(
        [((positions(log_k, tg, **kw) - tg.xz) / math.sqrt(tg.t.shape[0])).ravel() for tg in targets]
    )


_NAMES = ("k_alpha", "k_lam", "k_coh")


def _check_targets(targets) -> None:
    if isinstance(targets, EnsembleTargets):
        return
    if isinstance(targets, TargetTrajectory) or not isinstance(targets, Sequence) or isinstance(targets, str):
        raise drft.ParameterError(
            "targets", type(targets).__name__, "a sequence of TargetTrajectory, or EnsembleTargets"
        )
    if not len(targets):
        raise drft.ParameterError("targets", "[]", "at least one TargetTrajectory")
    for i, tg in enumerate(targets):
        if not isinstance(tg, TargetTrajectory):
            raise drft.ParameterError(f"targets[{i}]", type(tg).__name__, "a TargetTrajectory")


def _fit_residuals(p, args):
    log_start, idx, targets, kw = args
    return residuals(log_start.at[jnp.asarray(idx)].set(p), targets, forward=True, **kw)


_fit_residuals_jit = eqx.filter_jit(_fit_residuals)
_fit_jacobian = eqx.filter_jit(jax.jacfwd(_fit_residuals))


def _anonymous(targets):
    """`targets` without their labels (static fields, part of a compilation's key)."""
    if not isinstance(targets, EnsembleTargets):
        return list(targets)
    e = len(targets.names)
    return EnsembleTargets(
        t=targets.t,
        y0=targets.y0,
        members=targets.members,
        weights=targets.weights,
        n_pre=targets.n_pre,
        names=("",) * e,
        run_ids=((),) * e,
        releases=((),) * e,
    )


def _all_solved(log_k, targets, kw) -> bool:
    """Every target's solve completes at `log_k` (none is `FAILED_POSITION`)."""
    tgs = [_anonymous(targets)] if isinstance(targets, EnsembleTargets) else list(targets)
    return all(bool(jnp.all(_positions_jit(log_k, tg, **kw) != FAILED_POSITION)) for tg in tgs)


def pad_targets(targets: EnsembleTargets, n_ensembles: int, n_members: int) -> EnsembleTargets:
    """`targets` padded with zero-weight ensembles and members to (n_ensembles, n_members),
    so fits of different sets share one compilation; the residuals are unchanged (padding
    has no data) and padded ensembles are solved from the first ensemble's start.

    Raises:
        ParameterError: a size smaller than the targets'.
    """
    e, m = targets.weights.shape
    if n_ensembles < e or n_members < m:
        raise drft.ParameterError("n_ensembles, n_members", (n_ensembles, n_members), f">= {(e, m)}")
    mem = np.full((n_ensembles, n_members, *targets.members.shape[2:]), np.nan)
    mem[:e, :m] = np.asarray(targets.members)
    w = np.zeros((n_ensembles, n_members))
    w[:e, :m] = np.asarray(targets.weights)
    y0 = np.concatenate(
        [np.asarray(targets.y0), np.repeat(np.asarray(targets.y0)[:1], n_ensembles - e, axis=0)]
    )
    pad = n_ensembles - e
    return EnsembleTargets(
        t=targets.t,
        y0=jnp.asarray(y0),
        members=jnp.asarray(mem),
        weights=jnp.asarray(w),
        n_pre=targets.n_pre,
        names=(*targets.names, *("(padding)",) * pad),
        run_ids=(*targets.run_ids, *((),) * pad),
        releases=(*(r + ("",) * (n_members - len(r)) for r in targets.releases), *(("",) * n_members,) * pad),
    )


def calibrate(
    targets: Sequence[TargetTrajectory] | EnsembleTargets,
    k0: drft.Coefficients,
    *,
    fixed: Sequence[str] = (),
    max_iterations: int = 60,
    tol: float = 1e-6,
    max_steps: int | None = None,
    **kw,
) -> dict:
    """Fit one k to all `targets` (Levenberg-Marquardt, forward-mode Jacobian).

    Arguments:
        targets: trajectories fitted together with one shared k (at several gravities this
            is the Bond-scaled hypothesis), or `EnsembleTargets` (sets of DEM impacts).
        k0: the start; entries named in `fixed` keep their k0 value (which may be 0, e.g.
            `k_coh` for a cohesionless bed), the others must be > 0 (fitted in log form).
            The groups of the model forms k0 carries (`k0.forms`: k_pull, k_rise, k_deep) are
            fitted with the paper's three.
        fixed: names among k_alpha, k_lam, k_coh (and k0's form groups) held at k0.
        max_iterations: optimiser (Levenberg-Marquardt) iterations, >= 1; `converged` is
            False if they run out. The ODE's step limit is `settings.max_steps` (in `kw`).
        tol: relative and absolute tolerance of the optimiser, finite and > 0.
        max_steps: deprecated name of `max_iterations` (it shadowed the ODE's step limit).
        **kw: passed to `positions` (alpha_model, settings).

    Returns:
        dict with k_alpha, k_lam, k_coh [-]; their standard errors `k_alpha_err`, ... [-]
        (0 for fixed entries; NaN when not converged) from the Jacobian covariance at the optimum,
        s^2 (J^T J)^-1 in log k with s^2 = sum r^2 / (n - p): it treats the samples as
        independent, so it is a lower bound for autocorrelated trajectories (`bootstrap`
        resamples release points instead); the rms position residual [a] (per coordinate;
        NaN if the fitted k gives a failed solve), `converged`, `solved`, `iterations`
        (optimiser iterations; also under the old key `steps`), `n_residuals`, `cov_log`
        (p x p covariance of log k [-], zero rows for fixed entries) and `groups` (the p
        names, in `cov_log` order); the form groups' values and errors under their names.

    Raises:
        ParameterError: `targets` empty or not targets; a name in `fixed` is unknown; a
            fitted entry of k0 is not > 0; `max_iterations` not an integer >= 1; `tol`
            not finite and > 0.
    """
    if max_steps is not None:
        warnings.warn(
            "calibrate(max_steps=...) is deprecated: it counts optimiser iterations, use max_iterations "
            "(the ODE's step limit is settings.max_steps)",
            DeprecationWarning,
            stacklevel=2,
        )
        max_iterations = max_steps
    _check_targets(targets)
    if (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, int | np.integer)
        or max_iterations < 1
    ):
        raise drft.ParameterError("max_iterations", max_iterations, "an integer >= 1")
    tol = check_range("tol", tol, 0.0, math.inf, lo_open=True, hi_open=True)
    if not isinstance(k0, drft.Coefficients):
        raise drft.ParameterError("k0", type(k0).__name__, "a drft.Coefficients")
    if isinstance(fixed, str):
        fixed = (fixed,)
    # The model forms present in k0 are fitted (or fixed) like the paper's three groups.
    names = _NAMES + k0.forms
    kw = dict(kw, forms=k0.forms)
    for name in fixed:
        if name not in names:
            raise drft.ParameterError("fixed", name, f"names among {names}")
    start = np.array([float(getattr(k0, n)) for n in names])
    free = np.array([n not in fixed for n in names])
    for n, v, f in zip(names, start, free, strict=True):
        if f and not (v > 0 and math.isfinite(v)):
            raise drft.ParameterError(
                f"k0.{n}", float(v), "finite and > 0 when fitted (fitted in log form); or name it in fixed"
            )
        if not f and not (v >= 0 and math.isfinite(v)):
            raise drft.ParameterError(f"k0.{n}", float(v), "finite and >= 0")
    with np.errstate(divide="ignore"):  # log(0) = -inf for a fixed zero: exp gives 0 back
        log_start = jnp.asarray(np.log(start))
    idx = tuple(int(i) for i in np.flatnonzero(free))
    # The optimiser's function is one module-level object and the targets travel as its
    # arguments (their labels stripped), so fits of equal shapes share one compilation.
    args = (log_start, idx, _anonymous(targets), dict(kw))
    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(
        _fit_residuals,
        solver,
        log_start[jnp.asarray(idx)],
        args=args,
        max_steps=int(max_iterations),
        throw=False,
        options={"jac": "fwd"},
    )
    log_k = log_start.at[jnp.asarray(idx)].set(sol.value)
    k = np.exp(np.asarray(log_k))
    r = np.asarray(_fit_residuals_jit(sol.value, args))
    # The fitted k must give a solve that completes for every target: a fit that ends on a
    # failed solve is reported as failed, not as a residual (FAILED_POSITION is 1e3 a away).
    solved = _all_solved(log_k, targets, kw)
    # Sum of squares over (x, z): the mean square distance the objective weights; per coordinate.
    rms = math.sqrt(float(np.sum(r**2)) / (2 * (1 if isinstance(targets, EnsembleTargets) else len(targets))))
    err = np.zeros(len(names))
    cov_log = np.zeros((len(names), len(names)))
    idx = np.asarray(idx, dtype=int)
    converged = bool(sol.result == optx.RESULTS.successful) and solved
    # Standard errors only for a converged fit: an unconverged one is never reported.
    if converged:
        jac = np.asarray(_fit_jacobian(sol.value, args))
        n_res, n_par = int(np.sum(np.any(jac != 0, axis=1) | (r != 0))), len(idx)
        s2 = float(np.sum(r**2)) / max(n_res - n_par, 1)
        cov = s2 * np.linalg.pinv(jac.T @ jac)
        err[idx] = k[idx] * np.sqrt(np.clip(np.diag(cov), 0.0, None))
        cov_log[np.ix_(idx, idx)] = cov
    else:
        rms = rms if solved else float("nan")
        err[:] = np.nan
        cov_log[:] = np.nan
    out = {n: float(v) for n, v in zip(names, k, strict=True)}
    out |= {f"{n}_err": float(e) for n, e in zip(names, err, strict=True)}
    return out | {
        "rms": rms,
        "converged": converged,
        "solved": solved,
        "iterations": int(sol.stats["num_steps"]),
        "steps": int(sol.stats["num_steps"]),
        "n_residuals": int(r.size),
        "cov_log": cov_log,
        "groups": names,
    }


def bootstrap(
    targets: EnsembleTargets,
    k0: drft.Coefficients,
    *,
    n: int = 20,
    seed: int = 0,
    **kw,
) -> dict:
    """Uncertainty of a fit from resampled release points: `n` refits, each with the set of
    release points (`EnsembleTargets.releases`) drawn with replacement (a member's weight
    is its release point's count), started from `k0`.

    The groups are `calibrate`'s: the paper's three, then those of the model forms k0
    carries (`k0.forms`, e.g. k_pull, k_rise), each fitted unless named in `fixed`.

    Arguments:
        targets: the ensembles. k0: start of every refit. n: resamples, >= 2.
        seed: of the resampling (numpy `default_rng`). **kw: passed to `calibrate`
            (fixed, max_iterations, tol, alpha_model, settings).

    Returns:
        dict with, per group, its mean over the converged refits and `<name>_boot` (their
        standard deviation; 0 for a fixed group) [-], `groups` (the names, k_alpha, k_lam,
        k_coh, then `k0.forms`), `n_boot` (refits) and `n_converged`: refits that did not
        converge are left out of the statistics and counted here.

    Raises:
        ParameterError: `targets` not `EnsembleTargets`; `k0` not `drft.Coefficients`;
            `n` not an integer >= 2; any `calibrate` argument error.
    """
    if not isinstance(targets, EnsembleTargets):
        raise drft.ParameterError(
            "targets", type(targets).__name__, "EnsembleTargets (from ensemble_targets)"
        )
    if not isinstance(k0, drft.Coefficients):
        raise drft.ParameterError("k0", type(k0).__name__, "a drft.Coefficients")
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise drft.ParameterError("n", n, "an integer >= 2")
    names = _NAMES + k0.forms
    points = sorted({p for rel in targets.releases for p in rel if p})
    base = np.asarray(targets.weights)
    rng = np.random.default_rng(seed)
    fits = []
    for _ in range(n):
        counts = dict.fromkeys(points, 0)
        for p in rng.choice(len(points), size=len(points), replace=True):
            counts[points[p]] += 1
        w = np.zeros_like(base)
        for e, rel in enumerate(targets.releases):
            for m, p in enumerate(rel):
                w[e, m] = base[e, m] * counts[p] if p else 0.0
        if not np.any(w.sum(axis=1) > 0):
            continue
        f = calibrate(targets.reweighted(w), k0, **kw)
        if f["converged"]:
            fits.append([f[name] for name in names])
    arr = np.array(fits).reshape(-1, len(names))
    out = {"n_boot": n, "n_converged": len(fits), "groups": names}
    for i, name in enumerate(names):
        out[name] = float(arr[:, i].mean()) if len(fits) else float("nan")
        # About the first refit: a fixed group's spread is exactly 0, not rounding noise.
        out[f"{name}_boot"] = float((arr[:, i] - arr[0, i]).std(ddof=1)) if len(fits) > 1 else float("nan")
    return out


def to_si(
    k_alpha: float,
    k_lam: float,
    k_coh: float,
    *,
    g: float,
    impactor: drft.Impactor | None = None,
    critical_density: float | None = None,
) -> dict:
    """Fitted groups back in SI at gravity `g` [m/s^2], inverting `drft.coefficients`.

    Arguments:
        k_alpha, k_lam, k_coh: the dimensionless groups, finite and >= 0.
        g: gravity [m/s^2], finite and > 0.
        impactor: default `drft.Impactor()`. critical_density: rho_c [kg/m^3], finite and
            > 0; default the default medium's.

    Returns:
        dict with `zeta_earth` [N/m^3] (the `Medium.zeta` that reproduces k_alpha),
        `alpha_x` [N/m^3] (a vertical li2013 plate at gravity g), `lambda` [-] and
        `cohesion` [Pa].

    Raises:
        ParameterError: an argument outside the ranges above (named as the argument).
    """
    k_alpha, k_lam, k_coh = (
        check_range(n, v, 0.0, math.inf, hi_open=True)
        for n, v in (("k_alpha", k_alpha), ("k_lam", k_lam), ("k_coh", k_coh))
    )
    g = check_positive("g", g, "m/s^2")
    if impactor is not None and not isinstance(impactor, drft.Impactor):
        raise drft.ParameterError("impactor", type(impactor).__name__, "a drft.Impactor or None")
    imp = impactor or drft.Impactor()
    rho_c = (
        drft.Medium().critical_density
        if critical_density is None
        else check_positive("critical_density", critical_density, "kg/m^3")
    )
    zeta = k_alpha * math.pi * imp.density * drft.EARTH_GRAVITY
    return {
        "zeta_earth": float(zeta),
        "alpha_x": float(zeta * g / drft.EARTH_GRAVITY * drft.li2013_plate_drag_generic()),
        "lambda": float(k_lam * math.pi * imp.density / rho_c),
        "cohesion": float(k_coh * math.pi * imp.density * g * imp.radius),
    }


#: Scaled-position difference [a] at which the null control's twins count as parted
#: (`divergence_time`): a twentieth of the disc radius, well above the DEM's output noise.
DIVERGENCE_TOLERANCE = 0.05

#: Dimensionless time after contact [sqrt(a/g)] that the ensemble fits cover by default.
FIT_HORIZON = 3.0

#: Sample spacing [sqrt(a/g)] of the ensemble fits' common time grid.
FIT_SPACING = 0.05


def _contact(z0: float, w0: float) -> float:
    """Ballistic time [sqrt(a/g)] from a release at centre height z0 [a], vertical speed
    w0 [sqrt(g a)], to first contact (lowest point on the surface, z = 1); 0 if touching."""
    drop = max(z0 - 1.0, 0.0)
    return float(w0 + math.sqrt(w0 * w0 + 2.0 * drop))


def divergence_time(
    runs: pd.DataFrame,
    traj: pd.DataFrame,
    bond_dem: float = math.inf,
    *,
    tolerance: float = DIVERGENCE_TOLERANCE,
) -> float:
    """When the null control's twins part [sqrt(a/g) after first contact].

    The null control (`impact_runs` rows of arm `null-control`) repeats one impact at every
    gravity with every dimensionless group equal; its members differ only by the DEM's
    chaos. Its divergence (`dem_reference._export.control_divergence`, the running largest
    scaled distance from the Earth member) first exceeds `tolerance` [a] at this time; it
    is the record's end if the twins never part (a lower bound then).

    Arguments:
        runs, traj: `impact_runs` and `impact_trajectories` of `dem_reference.load_reference`.
        bond_dem: the DEM Bond number (inf: cohesionless).
        tolerance: distance [a], finite and > 0.

    Raises:
        ParameterError: tolerance out of range; no null control at that Bond number.
    """
    from dem_reference._export import control_divergence
    from dem_reference._summary import bond_dem_values

    tolerance = check_range("tolerance", tolerance, 0.0, math.inf, lo_open=True, hi_open=True, unit="a")
    div = control_divergence(runs, traj) if len(runs) else pd.DataFrame()
    ctl = runs[runs["arm"] == "null-control"] if "arm" in runs else runs.iloc[:0]
    if len(ctl):
        ctl = ctl.assign(bond_dem=bond_dem_values(ctl))
    want = math.inf if math.isinf(bond_dem) else float(bond_dem)
    ok = (
        [b == want or (math.isfinite(want) and abs(b / want - 1) < 1e-6) for b in ctl["bond_dem"]]
        if len(ctl)
        else []
    )
    earth = ctl[np.asarray(ok, dtype=bool) & (ctl["gravity"] == "earth")] if len(ctl) else ctl
    if not len(div) or not len(earth):
        raise drft.ParameterError(
            "bond_dem", bond_dem, "a DEM Bond number with a null control in the reference"
        )
    bo = pd.to_numeric(div["bond_dem"], errors="coerce").fillna(math.inf).to_numpy()
    with np.errstate(invalid="ignore"):  # inf / inf where cohesionless rows are compared
        mine = div[(bo == want) | (np.isfinite(bo) & math.isfinite(want) & (np.abs(bo / want - 1) < 1e-6))]
    parted = mine[mine["max_difference"] > tolerance]
    t_div = float(parted["t_scaled"].min()) if len(parted) else float(mine["t_scaled"].max())
    r = earth.iloc[0]
    t = traj[traj["run_id"] == r["run_id"]]
    a, g = float(r["radius"]), float(r["g"])
    t_c = _contact(float(t["z"].iloc[0]) / a, float(t["w"].iloc[0]) / math.sqrt(g * a))
    return t_div - t_c


def dem_members(runs: pd.DataFrame, traj: pd.DataFrame, *, source: str) -> pd.DataFrame:
    """DEM impacts as ensemble members: outcome and scaled trajectory after first contact.

    First contact is where the disc's lowest point reaches the local surface on its
    ballistic fall from the first sample (nothing acts before), so every member of a cell
    starts DRFT from the same state at contact.

    Arguments:
        runs: a DEM run table (`map_runs`, `arm_runs`, `impact_runs`): run_id, gravity, g,
            radius, froude, angle_deg, location, gamma_s or bond_dem, and `audit` where
            exported. traj: their trajectories (run_id, t, x, z, u, w, ... in SI).
        source: label of where the runs come from (e.g. `map`, `arms main`).

    Returns:
        One row per impact whose audit passed: run_id, source, gravity, g [m/s^2],
        froude [-], angle_deg [deg], bond_dem [-] (inf: cohesionless), location [-],
        outcome, u_c and w_c (velocity at contact [sqrt(g a)]) and `tau`, `x_a`, `z_a`
        (arrays: time after contact [sqrt(a/g)], x from the contact point and z above the
        surface [a]).

    Raises:
        ParameterError: `runs` empty or a run without trajectory rows.
    """
    from dem_reference import impact_outcome
    from dem_reference._summary import bond_dem_values

    if not isinstance(runs, pd.DataFrame) or not len(runs):
        raise drft.ParameterError("runs", "an empty table", "DEM impact runs with at least one row")
    by_run = dict(tuple(traj.groupby("run_id", sort=False)))
    bonds = bond_dem_values(runs)
    rows = []
    for (_, r), bo in zip(runs.iterrows(), bonds, strict=True):
        if r["run_id"] not in by_run:
            raise drft.ParameterError("traj", r["run_id"], "trajectory rows for every run")
        t = by_run[r["run_id"]]
        a, g = float(r["radius"]), float(r["g"])
        out = impact_outcome(t, a, g, audit=r.get("audit"))
        if out == "failed":
            continue
        tu, vu = math.sqrt(a / g), math.sqrt(g * a)
        z0, u0, w0 = float(t["z"].iloc[0]) / a, float(t["u"].iloc[0]) / vu, float(t["w"].iloc[0]) / vu
        t_c = _contact(z0, w0)
        rows.append(
            {
                "run_id": r["run_id"],
                "source": source,
                "gravity": r["gravity"],
                "g": g,
                "froude": float(r["froude"]),
                "angle_deg": float(r["angle_deg"]),
                "bond_dem": float(bo),
                "location": float(r["location"]),
                "outcome": out,
                "u_c": u0,
                "w_c": w0 - t_c,
                "tau": t["t"].to_numpy(dtype=float) / tu - t_c,
                "x_a": (t["x"].to_numpy(dtype=float) - float(t["x"].iloc[0])) / a - u0 * t_c,
                "z_a": t["z"].to_numpy(dtype=float) / a,
            }
        )
    return pd.DataFrame(rows)


#: Columns that make a cell: DRFT gives every impact of one cell one trajectory.
CELL = ("source_kind", "froude_key", "angle_deg", "bond_dem")


def cells(members: pd.DataFrame) -> pd.DataFrame:
    """`members` with the cell keys `source_kind` (the source's first word) and `froude_key`
    (the Froude number to 4 digits, equal across gravities)."""
    return members.assign(
        source_kind=[s.split()[0] for s in members["source"]],
        froude_key=[float(f"{f:.4g}") for f in members["froude"]],
    )


def ensemble_targets(
    members: pd.DataFrame,
    *,
    t_split: float,
    horizon: float = FIT_HORIZON,
    spacing: float = FIT_SPACING,
) -> EnsembleTargets:
    """One ensemble per cell (`CELL`) of `members` (`dem_members` rows), on a common grid.

    Arguments:
        members: DEM impacts (`dem_members`), any mix of cells, release points, gravities.
        t_split: divergence time [sqrt(a/g) after contact] (`divergence_time`), >= 0.
        horizon: end of the grid [sqrt(a/g) after contact], > spacing.
        spacing: grid step [sqrt(a/g)], > 0.

    Returns:
        `EnsembleTargets` with members sorted by gravity and release point.

    Raises:
        ParameterError: `members` empty; an argument out of range.
    """
    if not isinstance(members, pd.DataFrame) or not len(members):
        raise drft.ParameterError(
            "members", "an empty table", "DEM impacts (dem_members) with at least one row"
        )
    t_split = check_range("t_split", t_split, 0.0, math.inf, unit="sqrt(a/g)")
    spacing = check_range("spacing", spacing, 0.0, math.inf, lo_open=True, hi_open=True, unit="sqrt(a/g)")
    horizon = check_range("horizon", horizon, spacing, math.inf, lo_open=True, hi_open=True, unit="sqrt(a/g)")
    grid = np.arange(0.0, horizon + 0.5 * spacing, spacing)
    groups = list(cells(members).groupby(list(CELL), sort=True))
    m_max = max(len(gr) for _, gr in groups)
    e = len(groups)
    y0 = np.zeros((e, drft.N_STATE))
    mem = np.full((e, m_max, len(grid), 2), np.nan)
    wts = np.zeros((e, m_max))
    names, ids, rel = [], [], []
    for i, (key, gr) in enumerate(groups):
        gr = gr.sort_values(["gravity", "location"])
        y0[i, drft.STATE.z] = 1.0
        y0[i, drft.STATE.u] = gr["u_c"].mean()
        y0[i, drft.STATE.w] = gr["w_c"].mean()
        for m, (_, r) in enumerate(gr.iterrows()):
            tau = r["tau"]
            inside = grid <= tau[-1]
            mem[i, m, inside, 0] = np.interp(grid[inside], tau, r["x_a"])
            mem[i, m, inside, 1] = np.interp(grid[inside], tau, r["z_a"])
            wts[i, m] = 1.0
        kind, fr, ang, bo = key
        gravs = ",".join(dict.fromkeys(gr["gravity"]))
        names.append(f"{kind} Fr {fr:.4g} {ang:g} deg Bo {bo:.3g} ({gravs}, {len(gr)} impacts)")
        ids.append(tuple(gr["run_id"]))
        rel.append(tuple(f"{s}@{loc:g}" for s, loc in zip(gr["source"], gr["location"], strict=True)))
    return EnsembleTargets(
        t=jnp.asarray(grid),
        y0=jnp.asarray(y0),
        members=jnp.asarray(mem),
        weights=jnp.asarray(wts),
        n_pre=int(np.sum(grid <= t_split + 1e-12)),
        names=tuple(names),
        run_ids=tuple(ids),
        releases=tuple(rel),
    )
