"""Public entry points: one impact (`simulate`) and batches of impacts (`simulate_batch`)."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from ._model import Impactor, Medium, SolverSettings
from ._outcome import OutcomeThresholds, classify
from ._presets import resolve_gravity
from ._solver import STATUS, Coefficients, coefficients, initial_state, make_solver

__all__ = ["Trajectory", "BatchResult", "simulate", "simulate_batch", "solver_for", "drft_contact", "classify_drft"]


@functools.lru_cache(maxsize=32)
def solver_for(alpha_model: str | Callable, settings: SolverSettings):
    """The jitted single-trajectory solver and its vmapped batch version (cached)."""
    solve = make_solver(alpha_model, settings)
    return solve, jax.jit(jax.vmap(solve))


class Trajectory(eqx.Module):
    """One DRFT trajectory in SI units.

    Attributes:
        t: times [s], from release (or first contact).
        state: (N, 6) array of x [m], z [m] (centre, from the undisturbed surface), phi
            [rad, counter-clockwise], u, w [m/s], omega [rad/s, counter-clockwise].
        work: work done on the disc by the tractions up to each time [J/m] (negative).
        status: `rest`, `escape`, `t_max` or `max_steps` (terminal condition).
        n_steps: solver steps taken.
        radius: impactor radius [m]. g: gravity [m/s^2]. mass: per length [kg/m].
        outcome: `full-stop`, `roll-out`, `ricochet` or `unresolved`.
    """

    t: np.ndarray
    state: np.ndarray
    work: np.ndarray
    status: str
    n_steps: int
    radius: float
    g: float
    mass: float
    outcome: str

    @property
    def t_end(self) -> float:
        """Duration [s]."""
        return float(self.t[-1])

    @property
    def max_depth(self) -> float:
        """Deepest point of the disc below the surface over the trajectory [m] (>= 0)."""
        return float(max(0.0, np.max(self.radius - self.state[:, 1])))

    @property
    def final(self) -> np.ndarray:
        """Final state (x, z, phi, u, w, omega), SI."""
        return self.state[-1]


def _to_si(ts, ys, a: float, g: float):
    n = int(np.sum(np.isfinite(ts)))
    ts, ys = np.asarray(ts)[:n], np.asarray(ys)[:n]
    tu, vu = math.sqrt(a / g), math.sqrt(g * a)
    scale = np.array([a, a, 1.0, vu, vu, 1.0 / tu])
    return ts * tu, ys[:, :6] * scale, ys[:, 6], ys[:, 7]


def drft_contact(state, wetted, radius: float) -> np.ndarray:
    """Contact at each sample: wetted since the previous sample, or lowest point below 0."""
    touched = np.diff(wetted, prepend=wetted[0]) > 0
    return touched | (state[:, 1] - radius < 0)


def classify_drft(t, state, wetted, radius: float, g: float, status: str, thresholds: OutcomeThresholds) -> str:
    """The shared classifier applied to a DRFT trajectory."""
    return classify(
        state[:, 0], state[:, 1] - radius, drft_contact(state, wetted, radius), state[:, 3], state[:, 4],
        radius=radius, g=g, t=t, finished=status != "max_steps", thresholds=thresholds,
    )


def simulate(
    *,
    gravity: str | float = "earth",
    speed: float,
    angle_deg: float,
    impactor: Impactor = Impactor(),
    medium: Medium = Medium(),
    start: str = "release",
    drop_height: float = 0.02,
    settings: SolverSettings = SolverSettings(),
    thresholds: OutcomeThresholds = OutcomeThresholds(),
) -> Trajectory:
    """Integrate one oblique impact of the disc into the medium.

    Arguments:
        gravity: preset name (`earth`, `moon`, `bennu`) or g [m/s^2].
        speed: impact speed [m/s]; angle_deg: impact angle from the horizontal [deg].
        impactor, medium, settings, thresholds: model, numerics and classifier parameters.
        start: `release` (lowest point `drop_height` [m] above the surface) or `contact`.

    Returns:
        The trajectory, with its outcome.

    Raises:
        ParameterError: a parameter is out of range.
    """
    g = resolve_gravity(gravity)
    y0 = initial_state(impactor, g, speed, angle_deg, start=start, drop_height=drop_height)
    k = coefficients(impactor, medium, g)
    solve, _ = solver_for(medium.alpha_model, settings)
    ts, ys, status, n = solve(jnp.asarray(y0), k)
    t, state, work, wetted = _to_si(ts, ys, impactor.radius, g)
    stat = STATUS[int(status)]
    mass = impactor.mass
    return Trajectory(
        t=t, state=state, work=work * mass * g * impactor.radius, status=stat, n_steps=int(n),
        radius=impactor.radius, g=g, mass=mass,
        outcome=classify_drft(t, state, wetted, impactor.radius, g, stat, thresholds),
    )


class BatchResult(eqx.Module):
    """Dimensionless results of a batch (lengths / a, time / sqrt(a/g)), in input order.

    Attributes:
        ts: (B, n_save + 1) times, NaN-padded after each trajectory's end.
        ys: (B, n_save + 1, 8) states (x, z, phi, u, w, omega, work, wetted), NaN-padded.
        status: (B,) terminal status codes (see `drft.STATUS`).
        n_steps: (B,) solver steps.
    """

    ts: np.ndarray
    ys: np.ndarray
    status: np.ndarray
    n_steps: np.ndarray


def simulate_batch(
    y0: np.ndarray,
    k: Coefficients,
    *,
    alpha_model: str | Callable = "li2013",
    settings: SolverSettings = SolverSettings(),
    chunk: int = 128,
    order: Sequence[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Integrate many dimensionless trajectories with jit + vmap, in chunks.

    A vmapped batch runs until its slowest member ends, so trajectories are grouped into
    chunks of similar expected duration: `order` (default: by initial speed, which sets
    the duration) decides who shares a chunk. Every chunk has the same shape, so it
    compiles once.

    Arguments:
        y0: (B, 8) dimensionless initial states (`drft.initial_state`).
        k: `Coefficients` with arrays of shape (B,).
        chunk: trajectories per vmapped call.
        progress: called with (done, total) after each chunk.
    """
    y0 = np.asarray(y0, dtype=float)
    if y0.ndim != 2 or y0.shape[1] != 8:
        raise ParameterError("y0", y0.shape, "an array of shape (B, 8)")
    if not (isinstance(chunk, int) and chunk >= 1):
        raise ParameterError("chunk", chunk, "integer >= 1")
    b = len(y0)
    ka = np.broadcast_to(np.asarray(k.k_alpha, float), (b,))
    kl = np.broadcast_to(np.asarray(k.k_lam, float), (b,))
    kc = np.broadcast_to(np.asarray(k.k_coh, float), (b,))
    if order is None:
        order = np.argsort(np.hypot(y0[:, 3], y0[:, 4]), kind="stable")
    order = np.asarray(order)
    _, batched = solver_for(alpha_model, settings)
    n_out = settings.n_save + 1
    ts = np.full((b, n_out), np.nan)
    ys = np.full((b, n_out, 8), np.nan)
    status = np.zeros(b, dtype=int)
    steps = np.zeros(b, dtype=int)
    size = min(chunk, b)
    for start in range(0, b, size):
        idx = order[start : start + size]
        pad = np.concatenate([idx, np.full(size - len(idx), idx[-1])])
        kk = Coefficients(jnp.asarray(ka[pad]), jnp.asarray(kl[pad]), jnp.asarray(kc[pad]))
        out = batched(jnp.asarray(y0[pad]), kk)
        n = len(idx)
        ts[idx], ys[idx] = np.asarray(out[0])[:n], np.asarray(out[1])[:n]
        status[idx], steps[idx] = np.asarray(out[2])[:n], np.asarray(out[3])[:n]
        if progress is not None:
            progress(min(start + size, b), b)
    return BatchResult(ts=ts, ys=ys, status=status, n_steps=steps)


