"""Differentiable calibration: gradients through diffrax, and recovery of known coefficients."""

import jax
import jax.numpy as jnp
import pytest

import drft
from analysis.calibration import TargetTrajectory, calibrate, residuals


@pytest.fixture(scope="module")
def target():
    imp, med = drft.Impactor(), drft.Medium(cohesion=20.0)
    tr = drft.simulate(
        speed=3.0,
        angle_deg=35.0,
        medium=med,
        start="contact",
        settings=drft.SolverSettings(n_save=401, t_max=20),
    )
    n = 40
    tg = TargetTrajectory.from_table(
        tr.t[:n], tr.state[:n, 0], tr.state[:n, 1], tr.state[:n, 3], tr.state[:n, 4], radius=tr.radius, g=tr.g
    )
    return tg, drft.coefficients(imp, med, tr.g)


@pytest.mark.slow
def test_gradient_matches_finite_differences(target):
    tg, k = target
    short = TargetTrajectory(tg.t[:12], tg.xz[:12], tg.y0)
    p = jnp.log(jnp.array([k.k_alpha, k.k_lam, k.k_coh])) + 0.1

    def loss(q):
        return jnp.sum(
            residuals(q, [short], settings=drft.SolverSettings(rtol=1e-12, atol=1e-14, max_steps=20000)) ** 2
        )

    grad = jax.grad(loss)(p)
    eps = 1e-5
    for i, e in enumerate(jnp.eye(3)):
        fd = (loss(p + eps * e) - loss(p - eps * e)) / (2 * eps)
        assert float(grad[i]) == pytest.approx(float(fd), rel=1e-4)


@pytest.mark.slow
def test_recovers_known_coefficients(target):
    tg, k = target
    k0 = drft.Coefficients(k.k_alpha * 1.5, k.k_lam * 0.6, k.k_coh * 2)
    fit = calibrate([tg], k0, max_iterations=80)  # converges in 48 (rms 3e-7 a)
    assert fit["converged"]
    assert fit["k_alpha"] == pytest.approx(float(k.k_alpha), rel=1e-3)
    assert fit["k_lam"] == pytest.approx(float(k.k_lam), rel=1e-3)
    assert fit["k_coh"] == pytest.approx(float(k.k_coh), rel=2e-2)
    assert fit["rms"] < 1e-5


def test_to_si_inverts_coefficients():
    from analysis.calibration import to_si

    imp, med = drft.Impactor(), drft.Medium(cohesion=37.0, zeta=2.0e6, lam=0.8)
    for g in (9.81, 1.62, 6.27e-5):
        k = drft.coefficients(imp, med, g)
        si = to_si(float(k.k_alpha), float(k.k_lam), float(k.k_coh), g=g)
        assert si["zeta_earth"] == pytest.approx(2.0e6, rel=1e-12)
        assert si["lambda"] == pytest.approx(0.8, rel=1e-12)
        assert si["cohesion"] == pytest.approx(37.0, rel=1e-12)
        assert si["alpha_x"] == pytest.approx(2.0e6 * g / 9.81 * drft.li2013_plate_drag_generic(), rel=1e-12)


def test_calibrate_rejects_bad_fixed_and_zero_start(target):
    tg, k = target
    with pytest.raises(drft.ParameterError, match="fixed = 'k_beta'"):
        calibrate([tg], k, fixed=("k_beta",))
    with pytest.raises(drft.ParameterError, match="k0.k_coh = 0.0"):
        calibrate([tg], drft.Coefficients(k.k_alpha, k.k_lam, 0.0))


@pytest.mark.slow
def test_fixed_zero_cohesion_recovers_a_cohesionless_trajectory():
    imp, med = drft.Impactor(), drft.Medium()
    tr = drft.simulate(
        speed=3.0,
        angle_deg=35.0,
        medium=med,
        start="contact",
        settings=drft.SolverSettings(n_save=401, t_max=20),
    )
    n = 40
    tg = TargetTrajectory.from_table(
        tr.t[:n], tr.state[:n, 0], tr.state[:n, 1], tr.state[:n, 3], tr.state[:n, 4], radius=tr.radius, g=tr.g
    )
    k = drft.coefficients(imp, med, tr.g)
    fit = calibrate(
        [tg], drft.Coefficients(k.k_alpha * 1.4, k.k_lam * 0.7, 0.0), fixed=("k_coh",), max_iterations=40
    )
    assert fit["converged"] and fit["k_coh"] == 0.0
    assert fit["k_alpha"] == pytest.approx(float(k.k_alpha), rel=1e-3)
    assert fit["k_lam"] == pytest.approx(float(k.k_lam), rel=1e-3)


def test_failed_solve_gives_the_failed_position_not_an_error(target):
    from analysis.calibration import FAILED_POSITION, positions

    tg, k = target
    p = jnp.log(jnp.array([k.k_alpha, k.k_lam, k.k_coh]))
    xz = positions(p, tg, settings=drft.SolverSettings(max_steps=3))
    assert bool(jnp.all(xz == FAILED_POSITION))


def test_from_table_takes_pandas_columns_with_any_index():
    import numpy as np
    import pandas as pd

    t = pd.DataFrame(
        {
            "t": [1.0, 1.1, 1.2],
            "x": [0.5, 0.6, 0.7],
            "z": [0.01, 0.008, 0.007],
            "u": [1.0, 0.9, 0.8],
            "w": [-0.5, -0.4, -0.3],
        },
        index=[40, 41, 42],
    )
    tg = TargetTrajectory.from_table(t.t, t.x, t.z, t.u, t.w, radius=0.01, g=9.81)
    np.testing.assert_allclose(tg.t, (t.t.to_numpy() - 1.0) / np.sqrt(0.01 / 9.81))
    np.testing.assert_allclose(tg.xz[:, 0], (t.x.to_numpy() - 0.5) / 0.01)
    assert float(tg.y0[3]) == pytest.approx(1.0 / np.sqrt(9.81 * 0.01))


def test_calibration_integrates_drfts_own_vector_field(target):
    """One vector field: the fit's positions at the true k are drft.simulate's trajectory."""
    from analysis.calibration import positions

    tg, k = target
    p = jnp.log(jnp.array([k.k_alpha, k.k_lam, k.k_coh]))
    xz = positions(p, tg, settings=drft.SolverSettings(rtol=1e-10, atol=1e-12))
    # The target is drft.simulate at rtol 1e-6: agreement to its accuracy, not to the fit's.
    assert float(jnp.max(jnp.abs(xz - tg.xz))) < 1e-4


def test_max_steps_is_a_deprecated_alias_of_max_iterations(target):
    tg, k = target
    with pytest.warns(DeprecationWarning, match="max_iterations"):
        fit = calibrate([tg], k, max_steps=1)
    assert fit["iterations"] <= 1
