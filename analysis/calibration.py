"""Differentiable calibration: DRFT coefficients fitted to impact trajectories by gradient.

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

import drft
from drft._solver import DT0, vector_field

__all__ = [
    "CALIBRATION_SETTINGS",
    "FAILED_POSITION",
    "TargetTrajectory",
    "positions",
    "residuals",
    "calibrate",
    "to_si",
]


class TargetTrajectory(eqx.Module):
    """A trajectory to fit, dimensionless (time / sqrt(a/g), lengths and positions / a).

    Attributes:
        t: sample times, t[0] = 0 at the state `y0`.
        xz: (N, 2) centre positions (x relative to the first sample, z above the surface).
        y0: initial state (x, z, phi, u, w, omega, work, wetted).
    """

    t: jax.Array
    xz: jax.Array
    y0: jax.Array

    @staticmethod
    def from_table(t, x, z, u, w, *, radius: float, g: float, omega=None) -> TargetTrajectory:
        """From SI columns (s, m, m/s, rad/s), e.g. a DEM `trajectory.csv`."""
        tu, vu = math.sqrt(radius / g), math.sqrt(g * radius)
        # Plain arrays first: a pandas column's [0] would be a label, not the first sample.
        t, x, z, u, w = (np.asarray(c, dtype=float) for c in (t, x, z, u, w))
        t = (t - t[0]) / tu
        x = (x - x[0]) / radius
        z = z / radius
        om = 0.0 if omega is None else float(np.asarray(omega, dtype=float)[0]) * tu
        y0 = np.array([0.0, z[0], 0.0, u[0] / vu, w[0] / vu, om, 0.0, 0.0])
        return TargetTrajectory(jnp.asarray(t), jnp.asarray(np.column_stack([x, z])), jnp.asarray(y0))


#: Position [a] put in place of every sample of a solve that failed (max_steps): far from any
#: target, so a least-squares step into such a region is rejected rather than crashing the fit.
FAILED_POSITION = 1e3


#: Solver settings of the fits: the drft vector field and solver, tighter than the sweeps'
#: defaults (the residuals are compared at 1e-5 a) and with room for long targets.
CALIBRATION_SETTINGS = drft.SolverSettings(rtol=1e-7, atol=1e-9, max_steps=20000)


def positions(
    log_k: jax.Array,
    target: TargetTrajectory,
    alpha_model="li2013",
    settings: drft.SolverSettings = CALIBRATION_SETTINGS,
    forward: bool = False,
) -> jax.Array:
    """DRFT centre positions (N, 2) [a] at the target's times for k = exp(log_k); no events.

    The equations of motion are drft's own (`drft.vector_field`), integrated as the drft
    solver does (Tsit5, PID controller, first trial step `drft._solver.DT0`) with
    `settings` (n_gauss, cohesion_depth, rtol, atol and `max_steps`, the ODE step limit).

    Differentiable: reverse mode (`jax.grad`) by default; `forward=True` switches diffrax to
    forward mode, cheaper for Jacobians with three parameters. A solve that runs out of
    `settings.max_steps` (the optimiser may probe extreme k) returns `FAILED_POSITION`
    everywhere instead of raising.
    """
    k = drft.Coefficients(*jnp.exp(log_k))

    def field(t, y, args):
        return vector_field(y, k, alpha_model, settings.n_gauss, settings.cohesion_depth)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        target.t[0],
        target.t[-1],
        DT0,
        target.y0,
        saveat=diffrax.SaveAt(ts=target.t),
        stepsize_controller=diffrax.PIDController(rtol=settings.rtol, atol=settings.atol),
        max_steps=settings.max_steps,
        adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
        throw=False,
    )
    ok = sol.result == diffrax.RESULTS.successful
    return jnp.where(ok, sol.ys[:, :2], FAILED_POSITION)


def residuals(log_k, targets: Sequence[TargetTrajectory], **kw) -> jax.Array:
    """Stacked position residuals [a] of all targets, normalised by sqrt(samples)."""
    return jnp.concatenate(
        [((positions(log_k, tg, **kw) - tg.xz) / math.sqrt(tg.t.shape[0])).ravel() for tg in targets]
    )


_NAMES = ("k_alpha", "k_lam", "k_coh")


def calibrate(
    targets: Sequence[TargetTrajectory],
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
            is the Bond-scaled hypothesis).
        k0: the start; entries named in `fixed` keep their k0 value (which may be 0, e.g.
            `k_coh` for a cohesionless bed), the others must be > 0 (fitted in log form).
        fixed: names among k_alpha, k_lam, k_coh held at k0.
        max_iterations: optimiser (Levenberg-Marquardt) iterations; `converged` is False if
            they run out. The ODE's step limit is `settings.max_steps` (in `kw`).
        tol: relative and absolute tolerance of the optimiser.
        max_steps: deprecated name of `max_iterations` (it shadowed the ODE's step limit).
        **kw: passed to `positions` (alpha_model, settings).

    Returns:
        dict with k_alpha, k_lam, k_coh, the rms position residual [a] (NaN if the fitted k
        gives a failed solve), `converged`, `solved` and `iterations` (optimiser
        iterations; also under the old key `steps`).

    Raises:
        ParameterError: a name in `fixed` is unknown, or a fitted entry of k0 is not > 0.
    """
    if max_steps is not None:
        warnings.warn(
            "calibrate(max_steps=...) is deprecated: it counts optimiser iterations, use max_iterations "
            "(the ODE's step limit is settings.max_steps)",
            DeprecationWarning,
            stacklevel=2,
        )
        max_iterations = max_steps
    for name in fixed:
        if name not in _NAMES:
            raise drft.ParameterError("fixed", name, f"names among {_NAMES}")
    start = np.array([float(getattr(k0, n)) for n in _NAMES])
    free = np.array([n not in fixed for n in _NAMES])
    for n, v, f in zip(_NAMES, start, free, strict=True):
        if f and not v > 0:
            raise drft.ParameterError(
                f"k0.{n}", float(v), "> 0 when fitted (fitted in log form); or name it in fixed"
            )
    with np.errstate(divide="ignore"):  # log(0) = -inf for a fixed zero: exp gives 0 back
        log_start = jnp.asarray(np.log(start))
    idx = jnp.asarray(np.flatnonzero(free))

    def full(p):
        return log_start.at[idx].set(p)

    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(
        lambda p, _: residuals(full(p), targets, forward=True, **kw),
        solver,
        log_start[idx],
        max_steps=max_iterations,
        throw=False,
        options={"jac": "fwd"},
    )
    log_k = full(sol.value)
    k = np.exp(np.asarray(log_k))
    xz = [positions(log_k, tg, **kw) for tg in targets]
    # The fitted k must give a solve that completes for every target: a fit that ends on a
    # failed solve is reported as failed, not as a residual.
    solved = all(bool(jnp.all(p != FAILED_POSITION)) for p in xz)
    # Mean square over the (x, z) samples of each target, averaged over the targets (the
    # weighting `residuals` gives the optimiser).
    ms = [float(jnp.mean(jnp.sum((p - tg.xz) ** 2, axis=1))) for p, tg in zip(xz, targets, strict=True)]
    rms = math.sqrt(sum(ms) / (2 * len(targets))) if solved else float("nan")
    return {
        "k_alpha": float(k[0]),
        "k_lam": float(k[1]),
        "k_coh": float(k[2]),
        "rms": rms,
        "converged": bool(sol.result == optx.RESULTS.successful) and solved,
        "solved": solved,
        "iterations": int(sol.stats["num_steps"]),
        "steps": int(sol.stats["num_steps"]),
    }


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

    Returns:
        dict with `zeta_earth` [N/m^3] (the `Medium.zeta` that reproduces k_alpha),
        `alpha_x` [N/m^3] (a vertical li2013 plate at gravity g), `lambda` [-] and
        `cohesion` [Pa].
    """
    imp = impactor or drft.Impactor()
    rho_c = drft.Medium().critical_density if critical_density is None else critical_density
    zeta = k_alpha * math.pi * imp.density * drft.EARTH_GRAVITY
    return {
        "zeta_earth": float(zeta),
        "alpha_x": float(zeta * g / drft.EARTH_GRAVITY * drft.li2013_plate_drag_generic()),
        "lambda": float(k_lam * math.pi * imp.density / rho_c),
        "cohesion": float(k_coh * math.pi * imp.density * g * imp.radius),
    }
