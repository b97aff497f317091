"""Differentiable calibration: gradients through diffrax, and recovery of known coefficients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import drft
from analysis.calibration import TargetTrajectory, calibrate, residuals


def _simulated_target(med, n=40):
    """The first `n` samples of drft.simulate's 35 deg, 3 m/s impact into `med` from contact,
    as a fit target, with the coefficients that made it."""
    tr = drft.simulate(
        speed=3.0,
        angle_deg=35.0,
        medium=med,
        start="contact",
        settings=drft.SolverSettings(n_save=401, t_max=20),
    )
    tg = TargetTrajectory.from_table(
        tr.t[:n], tr.state[:n, 0], tr.state[:n, 1], tr.state[:n, 3], tr.state[:n, 4], radius=tr.radius, g=tr.g
    )
    return tg, drft.coefficients(drft.Impactor(), med, tr.g)


@pytest.fixture(scope="module")
def target():
    return _simulated_target(drft.Medium(cohesion=20.0))


@pytest.mark.slow
def test_gradient_matches_finite_differences(target):
    tg, k = target
    short = TargetTrajectory(tg.t[:12], tg.xz[:12], tg.y0)
    p = jnp.log(jnp.array([k.k_alpha, k.k_lam, k.k_coh])) + 0.1

    # Jitted once: six finite-difference evaluations op by op cost 2.5 s each.
    @jax.jit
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


def _constructed_target():
    """A short target in contact with the surface (the checks before a fit and a failed
    solve need a target, not a simulated one) and the default cohesive coefficients."""
    t = np.linspace(0.0, 0.01, 5)
    tg = TargetTrajectory.from_table(
        t, 2.0 * t, np.full(5, 0.00758), np.full(5, 2.0), np.full(5, -1.0), radius=0.00758, g=9.81
    )
    return tg, drft.coefficients(drft.Impactor(), drft.Medium(cohesion=20.0), 9.81)


def test_calibrate_rejects_bad_fixed_and_zero_start():
    tg, k = _constructed_target()
    with pytest.raises(drft.ParameterError, match="fixed = 'k_beta'"):
        calibrate([tg], k, fixed=("k_beta",))
    with pytest.raises(drft.ParameterError, match="k0.k_coh = 0.0"):
        calibrate([tg], drft.Coefficients(k.k_alpha, k.k_lam, 0.0))


@pytest.mark.slow  # compiles the fit's solve (5 CPU-seconds)
def test_failed_solve_gives_the_failed_position_not_an_error():
    from analysis.calibration import FAILED_POSITION, positions

    tg, k = _constructed_target()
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


@pytest.mark.slow  # simulates two targets and compiles the fit's solve (15 CPU-seconds)
def test_calibration_integrates_drfts_own_vector_field(target):
    """One vector field: the fit's positions at the true k are drft.simulate's trajectory."""
    from analysis.calibration import positions

    tg, k = target
    p = jnp.log(jnp.array([k.k_alpha, k.k_lam, k.k_coh]))
    settings = drft.SolverSettings(rtol=1e-10, atol=1e-12)
    xz = positions(p, tg, settings=settings)
    # The target is drft.simulate at rtol 1e-6: agreement to its accuracy, not to the fit's.
    assert float(jnp.max(jnp.abs(xz - tg.xz))) < 1e-4
    # Cohesionless: the fit's field at log k_coh = -inf is drft.simulate's at cohesion 0 (the
    # case a fit with k_coh held at 0 integrates; same shapes, so the compiled solve is reused).
    dry, k0 = _simulated_target(drft.Medium(), n=len(tg.t))
    xz = positions(jnp.log(jnp.array([k0.k_alpha, k0.k_lam, 0.0])), dry, settings=settings)
    assert float(jnp.max(jnp.abs(xz - dry.xz))) < 1e-4


def test_max_steps_is_a_deprecated_alias_of_max_iterations(target):
    # The alias sets the iteration limit: max_steps=0 is refused as max_iterations = 0,
    # before any solve (no compiled loop needed).
    tg, k = target
    with pytest.warns(DeprecationWarning, match="max_iterations"):
        with pytest.raises(drft.ParameterError, match=r"^max_iterations = 0 is invalid"):
            calibrate([tg], k, max_steps=0)


# ---------------------------------------------------------------- input checks (issue 23)


@pytest.mark.parametrize("g", [0.0, -9.81, float("nan"), float("inf")])
def test_to_si_refuses_a_gravity_that_is_not_positive_and_finite(g):
    from analysis.calibration import to_si

    with pytest.raises(drft.ParameterError, match=r"^g = "):
        to_si(1.0, 1.0, 0.0, g=g)


@pytest.mark.parametrize("name", ["k_alpha", "k_lam", "k_coh"])
@pytest.mark.parametrize("bad", [float("nan"), -1.0, float("inf")])
def test_to_si_refuses_coefficients_that_are_not_finite_and_non_negative(name, bad):
    from analysis.calibration import to_si

    k = {"k_alpha": 1.0, "k_lam": 1.0, "k_coh": 0.0} | {name: bad}
    with pytest.raises(drft.ParameterError, match=rf"^{name} = "):
        to_si(**k, g=9.81)
    with pytest.raises(drft.ParameterError, match=r"^critical_density = "):
        to_si(1.0, 1.0, 0.0, g=9.81, critical_density=0.0)


def _tiny_target():
    t = np.linspace(0.0, 0.01, 4)
    return TargetTrajectory.from_table(t, t, 0.0076 + 0 * t, 1 + 0 * t, -1 + 0 * t, radius=0.00758, g=9.81)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"tol": -1.0}, r"^tol = -1\.0"),
        ({"tol": float("nan")}, r"^tol = nan"),
        ({"max_iterations": -1}, r"^max_iterations = -1"),
        ({"max_iterations": 0}, r"^max_iterations = 0"),
        ({"max_iterations": 2.5}, r"^max_iterations = 2\.5"),
    ],
)
def test_calibrate_refuses_bad_optimiser_settings_before_solving(kw, match):
    k = drft.coefficients(drft.Impactor(), drft.Medium(), 9.81)
    with pytest.raises(drft.ParameterError, match=match):
        calibrate([_tiny_target()], k, fixed=("k_coh",), **kw)


def test_calibrate_refuses_empty_and_wrong_targets():
    k = drft.coefficients(drft.Impactor(), drft.Medium(), 9.81)
    with pytest.raises(drft.ParameterError, match=r"^targets = '\[\]'"):
        calibrate([], k)
    with pytest.raises(drft.ParameterError, match=r"^targets = 'TargetTrajectory'"):
        calibrate(_tiny_target(), k)
    with pytest.raises(drft.ParameterError, match=r"^targets\[1\] = 'dict'"):
        calibrate([_tiny_target(), {}], k)
    with pytest.raises(drft.ParameterError, match=r"^k0 = 'tuple'"):
        calibrate([_tiny_target()], (1.0, 1.0, 0.0))


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"radius": 0.0}, r"^radius = 0\.0"),
        ({"radius": float("nan")}, r"^radius = nan"),
        ({"g": -1.0}, r"^g = -1\.0"),
        ({"x": [0.0, float("nan"), 0.0]}, r"^x = 'nan at row 1'"),
        ({"w": [0.0, 1.0]}, r"^w = '2 values'.*3 values, as many as t"),
        ({"t": []}, r"^t = 'shape \(0,\)'"),
        ({"t": [0.0, 0.0, 0.0]}, r"^t = '3 samples'.*increasing"),
        ({"u": "abc"}, r"^u = "),
    ],
)
def test_from_table_refuses_nan_rows_zero_radius_and_mismatched_columns(change, match):
    cols = {"t": [0.0, 0.1, 0.2], "x": [0.0, 0.1, 0.2], "z": [0.01] * 3, "u": [1.0] * 3, "w": [-1.0] * 3}
    kw = {"radius": 0.00758, "g": 9.81}
    for k, v in change.items():
        (kw if k in kw else cols)[k] = v
    with pytest.raises(drft.ParameterError, match=match):
        TargetTrajectory.from_table(cols["t"], cols["x"], cols["z"], cols["u"], cols["w"], **kw)


def test_traction_from_bond_refuses_a_bond_number_whose_traction_overflows():
    with pytest.raises(drft.ParameterError, match=r"^bond = 1e-320 .*finite traction"):
        drft.traction_from_bond(1e-320, 9.81)
    # The smallest accepted Bond number still gives a finite traction: the bound is exact.
    assert np.isfinite(drft.traction_from_bond(1e-300, 9.81))


# ---------------------------------------------------------------- ensembles


def _ensembles(members, *, n_pre, weights=None):
    from analysis.calibration import EnsembleTargets

    members = np.asarray(members, dtype=float)
    e, m, n, _ = members.shape
    return EnsembleTargets(
        t=jnp.linspace(0.0, 1.0, n),
        y0=jnp.zeros((e, drft.N_STATE)),
        members=jnp.asarray(members),
        weights=jnp.ones((e, m)) if weights is None else jnp.asarray(weights, dtype=float),
        n_pre=n_pre,
        names=tuple(f"e{i}" for i in range(e)),
        run_ids=tuple(tuple(f"r{i}{j}" for j in range(m)) for i in range(e)),
        releases=tuple(tuple(f"s@{j}" for j in range(m)) for i in range(e)),
    )


def test_ensemble_residuals_compare_members_before_the_split_and_the_mean_after():
    """Members at DRFT +- delta: before the divergence time each contributes delta (the
    spread is a real miss); after it only the mean counts, which DRFT matches exactly."""
    from analysis.calibration import _ensemble_residuals

    _ensemble_residuals = jax.jit(_ensemble_residuals)
    n, n_pre, delta = 10, 4, 0.3
    p = np.stack([np.linspace(0, 2, n), np.linspace(1, 0.5, n)], axis=1)[None]  # (1, N, 2)
    mem = np.stack([p[0] + delta, p[0] - delta])[None]  # (1, 2, N, 2)
    r = np.asarray(_ensemble_residuals(jnp.asarray(p), _ensembles(mem, n_pre=n_pre)))
    # Mean square distance over the N samples: delta^2 (x and z) at the n_pre early ones.
    assert float(np.sum(r**2)) == pytest.approx(2 * delta**2 * n_pre / n, rel=1e-12)
    # Shifting DRFT by s after the split costs s^2 per coordinate there, from the mean.
    s = 0.1
    q = p.copy()
    q[0, n_pre:] += s
    r = np.asarray(_ensemble_residuals(jnp.asarray(q), _ensembles(mem, n_pre=n_pre)))
    assert float(np.sum(r**2)) == pytest.approx(
        (2 * delta**2 * n_pre + 2 * s**2 * (n - n_pre)) / n, rel=1e-12
    )


def test_ensemble_residuals_ignore_ended_members_and_zero_weights():
    from analysis.calibration import _ensemble_residuals

    _ensemble_residuals = jax.jit(_ensemble_residuals)
    n = 6
    p = np.zeros((1, n, 2))
    one = np.full((1, 1, n, 2), 0.2)
    ended = np.full((1, n, 2), np.nan)  # a member whose record ends before the grid starts
    two = np.concatenate([one, ended[:, None]], axis=1)
    other = np.concatenate([one, np.full((1, 1, n, 2), 5.0)], axis=1)
    want = np.asarray(_ensemble_residuals(jnp.asarray(p), _ensembles(one, n_pre=3)))
    got_nan = np.asarray(_ensemble_residuals(jnp.asarray(p), _ensembles(two, n_pre=3)))
    got_w0 = np.asarray(_ensemble_residuals(jnp.asarray(p), _ensembles(other, n_pre=3, weights=[[1.0, 0.0]])))
    assert np.all(np.isfinite(got_nan))
    assert float(np.sum(got_nan**2)) == pytest.approx(float(np.sum(want**2)), rel=1e-12)
    assert float(np.sum(got_w0**2)) == pytest.approx(float(np.sum(want**2)), rel=1e-12)


def test_contact_time_is_the_ballistic_fall_to_the_surface():
    from analysis.calibration import _contact

    for z0, w0 in ((1.2, -0.5), (1.05, -3.0), (1.0, -1.0)):
        t = _contact(z0, w0)
        assert z0 + w0 * t - 0.5 * t * t == pytest.approx(1.0, abs=1e-12)
        assert t >= 0


def _synthetic_members(n_members=3, t_end=2.0):
    import pandas as pd

    rows = []
    for g_name, g in (("earth", 9.81), ("moon", 1.62)):
        for j in range(n_members):
            tau = np.arange(-0.1, t_end + 1e-9, 0.01)
            tau = tau if j else tau[tau <= 1.05]  # the first member's record ends at 1.05
            rows.append(
                {
                    "run_id": f"{g_name}{j}",
                    "source": "map",
                    "gravity": g_name,
                    "g": g,
                    "froude": 3.0,
                    "angle_deg": 30.0,
                    "bond_dem": np.inf,
                    "location": 0.3 + 0.25 * j,
                    "outcome": "full-stop",
                    "u_c": 2.0 + 0.1 * j,
                    "w_c": -1.0,
                    "tau": tau,
                    "x_a": 2.0 * tau + j,
                    "z_a": 1.0 - 0.1 * tau,
                }
            )
    return pd.DataFrame(rows)


def test_ensemble_targets_pool_gravities_of_one_cell_on_one_grid():
    from analysis.calibration import ensemble_targets

    tg = ensemble_targets(_synthetic_members(), t_split=0.5, horizon=1.5, spacing=0.25)
    assert tg.names == ("map Fr 3 30 deg Bo inf (earth,moon, 6 impacts)",)
    np.testing.assert_allclose(tg.t, np.arange(0, 1.5 + 1e-9, 0.25))
    assert tg.n_pre == 3  # 0, 0.25, 0.5
    assert tg.n_impacts == 6
    # One DRFT start for the cell: the members' mean velocity at contact, on the surface.
    np.testing.assert_allclose(tg.y0[0, [1, 3, 4]], [1.0, 2.1, -1.0])
    mem = np.asarray(tg.members)[0]
    # Members interpolated exactly (linear data); the short record is NaN after it ends.
    np.testing.assert_allclose(mem[1, :, 0], 2.0 * np.asarray(tg.t) + 1.0)
    first = mem[0, :, 0]
    t = np.asarray(tg.t)
    assert np.all(np.isfinite(first[t <= 1.0])) and np.all(np.isnan(first[t > 1.05]))


def test_ensemble_targets_refuse_empty_members_and_bad_grids():
    import pandas as pd

    from analysis.calibration import ensemble_targets

    with pytest.raises(drft.ParameterError, match=r"^members = 'an empty table'"):
        ensemble_targets(pd.DataFrame(), t_split=1.0)
    with pytest.raises(drft.ParameterError, match=r"^t_split = -1"):
        ensemble_targets(_synthetic_members(), t_split=-1.0)
    with pytest.raises(drft.ParameterError, match=r"^spacing = 0"):
        ensemble_targets(_synthetic_members(), t_split=1.0, spacing=0.0)


def test_divergence_time_is_when_the_null_controls_twins_part():
    """Against the exported table itself: the first time the running difference passes
    the tolerance, less the Earth member's ballistic fall to contact."""
    import pandas as pd

    import dem_reference as dem
    from analysis.calibration import _contact, divergence_time

    ref = dem.load_reference(dem.DATA_DIR)
    runs, traj = ref["impact_runs"], ref["impact_trajectories"]
    table = pd.read_csv(dem.DATA_DIR / "control_divergence.csv")
    free = table[table["bond_dem"].isna()]
    t_div = free.loc[free["max_difference"] > 0.05, "t_scaled"].min()
    earth = runs[
        (runs["arm"] == "null-control") & (runs["gravity"] == "earth") & (runs["gamma_s"] == 0)
    ].iloc[0]
    t = traj[traj["run_id"] == earth["run_id"]]
    a, g = earth["radius"], earth["g"]
    t_c = _contact(t["z"].iloc[0] / a, t["w"].iloc[0] / np.sqrt(g * a))
    got = divergence_time(runs, traj, np.inf)
    assert got == pytest.approx(t_div - t_c, abs=1e-6)
    # The cohesive twins never part within the record: the record's end, a lower bound.
    coh = table[table["bond_dem"].notna()]
    assert coh["max_difference"].max() < 0.05
    bo = float(coh["bond_dem"].iloc[0])
    assert divergence_time(runs, traj, bo) > got
    with pytest.raises(drft.ParameterError, match=r"^bond_dem = 123\.0"):
        divergence_time(runs, traj, 123.0)


def test_dem_members_start_at_contact_on_the_surface():
    import dem_reference as dem
    from analysis.calibration import dem_members

    ref = dem.load_reference(dem.DATA_DIR)
    runs = ref["map_runs"].iloc[:4]
    mem = dem_members(runs, ref["map_trajectories"], source="map")
    assert list(mem["run_id"]) == list(runs["run_id"])
    for _, r in mem.iterrows():
        z0 = np.interp(0.0, r["tau"], r["z_a"])
        x0 = np.interp(0.0, r["tau"], r["x_a"])
        # At the computed contact the lowest point is on the surface, within the DEM's
        # one-output-step reach of contact forces (0.02 sqrt(a/g) at |w| < 2.5 sqrt(g a)).
        assert z0 == pytest.approx(1.0, abs=0.05)
        assert x0 == pytest.approx(0.0, abs=0.1)
        assert r["w_c"] < 0
    with pytest.raises(drft.ParameterError, match=r"^runs = 'an empty table'"):
        dem_members(runs.iloc[:0], ref["map_trajectories"], source="map")


@pytest.mark.slow
def test_ensemble_fit_recovers_the_groups_of_a_drft_ensemble():
    """Members are cohesionless DRFT at known groups, +- a symmetric offset: the mean is
    DRFT itself, so the fit with the cohesion held at zero returns the groups, with a
    finite standard error from the member spread."""
    from analysis.calibration import EnsembleTargets, positions

    k = drft.coefficients(drft.Impactor(), drft.Medium(), 9.81)
    t = jnp.linspace(0.0, 1.0, 11)
    y0 = jnp.array([[0.0, 1.0, 0.0, 3.0, -1.5, 0.0, 0.0, 0.0]])
    log_true = jnp.log(jnp.array([k.k_alpha, k.k_lam, 0.0]))
    shell = EnsembleTargets(
        t, y0, jnp.zeros((1, 1, 11, 2)), jnp.ones((1, 1)), 11, ("e",), (("r",),), (("s",),)
    )
    p = np.asarray(positions(log_true, shell))[0]
    mem = np.stack([p + 0.02, p - 0.02])[None]
    tg = EnsembleTargets(
        t, y0, jnp.asarray(mem), jnp.ones((1, 2)), 5, ("e",), (("a", "b"),), (("s@0", "s@1"),)
    )
    k0 = drft.Coefficients(k.k_alpha * 1.3, k.k_lam * 0.8, 0.0)
    fit = calibrate(tg, k0, fixed=("k_coh",), max_iterations=40)
    assert fit["converged"]
    assert fit["k_alpha"] == pytest.approx(float(k.k_alpha), rel=1e-3)
    assert fit["k_lam"] == pytest.approx(float(k.k_lam), rel=1e-3)
    assert 0 < fit["k_alpha_err"] < 0.5 * fit["k_alpha"]
    # A cohesionless ensemble with the cohesion held at zero: zero it stays, without error.
    assert fit["k_coh"] == 0.0 and fit["k_coh_err"] == 0.0
    unconverged = calibrate(tg, k0, fixed=("k_coh",), max_iterations=1)
    assert not unconverged["converged"]


def _release_ensemble(truth, forms):
    """One DRFT ensemble at the groups `truth`: three members, one per release point, at
    DRFT's displacement scaled by 1.03, 1 and 0.97 (their mean is DRFT itself)."""
    from analysis.calibration import ENSEMBLE_SETTINGS, EnsembleTargets, positions

    y0 = np.zeros((1, drft.N_STATE))
    y0[0, drft.STATE.z], y0[0, drft.STATE.u], y0[0, drft.STATE.w] = 1.0, 3.0, -2.0
    t = jnp.linspace(0.0, 2.5, 26)
    shell = EnsembleTargets(
        t, jnp.asarray(y0), jnp.zeros((1, 1, len(t), 2)), jnp.ones((1, 1)), 1, ("e",), (("r",),), (("s",),)
    )
    p = np.asarray(positions(jnp.log(jnp.asarray(truth)), shell, settings=ENSEMBLE_SETTINGS, forms=forms))[0]
    mem = np.stack([p + c * (p - p[0]) for c in (0.03, 0.0, -0.03)])[None]
    releases = (("s@0", "s@1", "s@2"),)
    return EnsembleTargets(
        t, jnp.asarray(y0), jnp.asarray(mem), jnp.ones((1, 3)), 6, ("e",), (("a", "b", "c"),), releases
    )


@pytest.mark.slow  # compiles the four-group fit (45 CPU-seconds; 106 s at load 8 on 2 cores)
def test_bootstrap_fits_the_model_form_groups_and_recovers_them_within_its_spread():
    """A pull-off ensemble: k_lam and the form's k_pull are fitted in every refit, both
    land on the truth within their bootstrap spread, fixed groups do not scatter, and the
    fit of the whole ensemble recovers the pull-off stress."""
    from analysis.calibration import ENSEMBLE_SETTINGS, bootstrap

    truth = np.array([0.9, 0.25, 0.08, 0.05])  # k_alpha, k_lam, k_coh, k_pull
    tg = _release_ensemble(truth, ("k_pull",))
    k0 = drft.Coefficients(*(np.float64(v) for v in truth[:3] * (1.0, 1.2, 1.0)), k_pull=np.float64(0.03))
    out = bootstrap(tg, k0, n=6, seed=1, fixed=("k_alpha", "k_coh"), settings=ENSEMBLE_SETTINGS)
    assert out["groups"] == ("k_alpha", "k_lam", "k_coh", "k_pull")
    assert out["n_boot"] == out["n_converged"] == 6
    for name, true in (("k_lam", truth[1]), ("k_pull", truth[3])):
        spread = out[f"{name}_boot"]
        # Resampled release points move the fit (a spread > 0), but not past a quarter of it.
        assert 0.0 < spread < 0.25 * true
        assert abs(out[name] - true) <= 2.0 * spread
    for name, start in (("k_alpha", truth[0]), ("k_coh", truth[2])):
        assert out[name] == pytest.approx(start, rel=1e-12) and out[f"{name}_boot"] == 0.0
    # The whole ensemble (its mean is DRFT, its members symmetric about it): the fit lands on
    # the truth itself, the pull-off stress included (the refits' compiled loop).
    full = calibrate(tg, k0, fixed=("k_alpha", "k_coh"), settings=ENSEMBLE_SETTINGS)
    assert full["converged"] and full["groups"] == out["groups"]
    assert full["k_lam"] == pytest.approx(truth[1], rel=1e-3)
    assert full["k_pull"] == pytest.approx(truth[3], rel=1e-3)


def test_bootstrap_refuses_a_start_that_is_not_coefficients_before_solving():
    from analysis.calibration import bootstrap

    tg = _ensembles(np.zeros((1, 2, 3, 2)), n_pre=1)
    with pytest.raises(drft.ParameterError, match=r"^k0 = 'tuple' is invalid; accepted: a drft.Coefficients"):
        bootstrap(tg, (1.0, 1.0, 0.0))
