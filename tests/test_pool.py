"""The refilling batch solver (sweeps without samples) against the chunked diffrax solve, and
non-finite solutions reported as `failed`, never as an outcome."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import drft
from drft._observe import initial_observations
from drft._simulate import simulate_batch, solver_for
from drft._solver import make_pool_solver


def _cases():
    imp = drft.Impactor()
    rows = [
        (g, v, a, c)
        for g in (9.81, 6.27e-5)
        for c in (0.0, 2.67)
        for v, a in ((2.0, 20.0), (4.5, 50.0), (6.5, 65.0))
    ]
    y0 = np.stack([drft.initial_state(imp, g, drft.froude_scaled_speed(v, g), a) for g, v, a, _ in rows])
    ks = [drft.coefficients(imp, drft.Medium(cohesion=c), g) for g, _, _, c in rows]
    k = drft.Coefficients(
        *(np.array([float(getattr(q, n)) for q in ks]) for n in ("k_alpha", "k_lam", "k_coh"))
    )
    return y0, k


@pytest.mark.slow
def test_pool_equals_the_chunked_diffrax_solve_step_for_step():
    y0, k = _cases()
    s, thr = drft.SolverSettings(), drft.OutcomeThresholds()
    o0 = np.stack([initial_observations(y) for y in y0])
    thr_a = jnp.asarray(thr.as_array())
    ref = solver_for("li2013", s, False, True, False)(jnp.asarray(y0), jnp.asarray(o0), k, thr_a)
    # Width 4 < 12 rows: slots are refilled; 4 padding rows are never integrated.
    pool = make_pool_solver("li2013", s, stop_when_decided=True, width=4)
    pad = np.concatenate([np.arange(12), np.zeros(4, int)])
    kk = drft.Coefficients(*(jnp.asarray(np.asarray(q)[pad]) for q in (k.k_alpha, k.k_lam, k.k_coh)))
    t_end, y_end, status, steps, obs = pool(
        jnp.asarray(y0[pad]), jnp.asarray(o0[pad]), kk, thr_a, jnp.asarray(12, jnp.int32)
    )
    np.testing.assert_array_equal(np.asarray(steps)[:12], np.asarray(ref[3]))
    np.testing.assert_array_equal(np.asarray(status)[:12], np.asarray(ref[2]))
    np.testing.assert_allclose(np.asarray(t_end)[:12], np.asarray(ref[0])[:, -1], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(y_end)[:12], np.asarray(ref[1])[:, -1], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(obs)[:12], np.asarray(ref[4]), rtol=1e-10, atol=1e-12)
    assert np.all(np.asarray(steps)[12:] == 0) and np.all(np.isnan(np.asarray(t_end)[12:]))
    # The batch API returns rows in input order whatever the queue order.
    batch = simulate_batch(y0, k, stop_when_decided=True, samples=False, chunk=4, order=np.arange(12)[::-1])
    np.testing.assert_array_equal(batch.n_steps, np.asarray(ref[3]))


def _nan_alpha(beta, gamma):
    """An alpha model that breaks down in the medium (NaN tractions)."""
    return jnp.nan * beta, jnp.nan * gamma


def test_a_nan_solution_is_failed_and_unresolved_in_simulate():
    tr = drft.simulate(
        speed=2.0,
        angle_deg=30.0,
        medium=drft.Medium(alpha_model=_nan_alpha, zeta=1e6),
        settings=drft.SolverSettings(max_steps=200),
    )
    assert tr.status in ("failed", "max_steps") and tr.outcome == "unresolved"


def test_a_nan_solution_is_failed_and_unresolved_in_sweeps():
    imp = drft.Impactor()
    y0 = np.stack([drft.initial_state(imp, 9.81, 2.0, 30.0)] * 3)
    k = drft.coefficients(imp, drft.Medium(), 9.81)
    batch = simulate_batch(
        y0,
        k,
        alpha_model=_nan_alpha,
        settings=drft.SolverSettings(max_steps=200),
        stop_when_decided=True,
        samples=False,
    )
    for s, o in zip(batch.status, batch.obs, strict=True):
        assert drft.STATUS[int(s)] in ("failed", "max_steps")
        assert drft.classify_observed(o, drft.STATUS[int(s)], batch.final[0]) == "unresolved"


def test_nan_anywhere_in_the_rows_fails_the_trajectory(monkeypatch):
    """What equinox's checks become under EQX_ON_ERROR=nan: NaN in the result, status failed."""
    import drft._simulate as sim

    real = sim.solver_for

    def poisoned(*a, **kw):
        solve = real(*a, **kw)
        if not kw.get("rows"):
            return solve

        def wrapped(*args):
            t_end, y_end, status, n, obs, ys = solve(*args)
            return t_end, y_end, status, n, obs, ys.at[5, 0].set(jnp.nan)

        return wrapped

    monkeypatch.setattr(sim, "solver_for", poisoned)
    tr = drft.simulate(speed=2.0, angle_deg=30.0)
    assert tr.status == "failed" and tr.outcome == "unresolved"
    jax.clear_caches()
