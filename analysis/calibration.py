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
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import drft
from drft._solver import tractions

__all__ = ["TargetTrajectory", "positions", "residuals", "calibrate"]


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
        t = (np.asarray(t) - t[0]) / tu
        x = (np.asarray(x) - x[0]) / radius
        z = np.asarray(z) / radius
        om = 0.0 if omega is None else float(np.asarray(omega)[0]) * tu
        y0 = np.array([0.0, z[0], 0.0, float(u[0]) / vu, float(w[0]) / vu, om, 0.0, 0.0])
        return TargetTrajectory(jnp.asarray(t), jnp.asarray(np.column_stack([x, z])), jnp.asarray(y0))


def positions(log_k: jax.Array, target: TargetTrajectory, alpha_model="li2013", n_gauss: int = 8,
              cohesion_depth: float = 1e-2, max_steps: int = 20000, rtol: float = 1e-7,
              atol: float = 1e-9, forward: bool = False) -> jax.Array:
    """DRFT centre positions (N, 2) at the target's times for k = exp(log_k); no events.

    Differentiable: reverse mode (`jax.grad`) by default; `forward=True` switches diffrax to
    forward mode, cheaper for Jacobians with three parameters.
    """
    k = drft.Coefficients(*jnp.exp(log_k))

    def field(t, y, args):
        fx, fz, torque, power, wet = tractions(y, k, alpha_model, n_gauss, cohesion_depth)
        return jnp.stack([y[3], y[4], y[5], fx, fz - 1.0, 2.0 * torque, power, wet])

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field), diffrax.Tsit5(), target.t[0], target.t[-1], 0.01, target.y0,
        saveat=diffrax.SaveAt(ts=target.t), stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps, adjoint=diffrax.ForwardMode() if forward else diffrax.RecursiveCheckpointAdjoint(),
    )
    return sol.ys[:, :2]


def residuals(log_k, targets: Sequence[TargetTrajectory], **kw) -> jax.Array:
    """Stacked position residuals [a] of all targets, normalised by sqrt(samples)."""
    return jnp.concatenate([
        ((positions(log_k, tg, **kw) - tg.xz) / math.sqrt(tg.t.shape[0])).ravel() for tg in targets
    ])


def calibrate(targets: Sequence[TargetTrajectory], k0: drft.Coefficients, *, max_steps: int = 60,
              tol: float = 1e-6, **kw) -> dict:
    """Fit one k to all `targets` (Levenberg-Marquardt, forward-mode Jacobian).

    Returns:
        dict with k_alpha, k_lam, k_coh, the rms residual [a], and whether it converged.
    """
    p0 = jnp.log(jnp.array([k0.k_alpha, k0.k_lam, k0.k_coh], dtype=float))
    solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    sol = optx.least_squares(lambda p, _: residuals(p, targets, forward=True, **kw), solver, p0,
                             max_steps=max_steps, throw=False, options={"jac": "fwd"})
    r = residuals(sol.value, targets, **kw)
    k = np.exp(np.asarray(sol.value))
    # r holds (x, z) per sample over sqrt(samples): sum r^2 / (2 per target) is the mean square.
    return {"k_alpha": float(k[0]), "k_lam": float(k[1]), "k_coh": float(k[2]),
            "rms": float(jnp.sqrt(jnp.sum(r**2) / (2 * len(targets)))),
            "converged": bool(sol.result == optx.RESULTS.successful), "steps": int(sol.stats["num_steps"])}
