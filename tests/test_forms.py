"""Issue 20 item 3: the model forms (pull-off on detachment, rising free surface, deepening
inertial drag, rate-weakened bearing) as options.

The paper's model is the default and runs exactly as before the forms existed (bit for
bit, hashed); each form is checked against a closed form of its own physics, and reaches
the batch solver and the sweep.
"""

from __future__ import annotations

import hashlib
import math

import jax
import numpy as np
import pytest

import drft
from drft._solver import tractions
from drft._sweep import _draw_factors

DISC = drft.Impactor()


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return h.hexdigest()[:16]


def _k(**forms) -> drft.Coefficients:
    return drft.Coefficients(np.float64(0.8), np.float64(0.3), np.float64(0.05), **forms)


def _states(n=96, seed=5):
    rng = np.random.default_rng(seed)
    y = np.zeros((n, drft.N_STATE))
    y[:, drft.STATE.z] = rng.uniform(-0.5, 1.3, n)
    y[:, drft.STATE.u] = rng.uniform(-2.0, 3.0, n)
    y[:, drft.STATE.w] = rng.uniform(-3.0, 2.0, n)
    y[:, drft.STATE.omega] = rng.uniform(-2.0, 2.0, n)
    return y


@jax.jit
def _tractions(y, k):
    return jax.vmap(lambda r: jax.numpy.stack(tractions(r, k, "li2013", 8, 0.0)))(y)


def _forces(y, k):
    """(fx, fz, torque, power, wet) of `tractions` at each state (rows); one compilation
    per form and batch shape."""
    return np.asarray(_tractions(jax.numpy.asarray(y), k), dtype=float)


def test_default_medium_is_the_papers_model():
    k = drft.coefficients(DISC, drft.Medium(cohesion=3.0), 9.81)
    assert k.k_pull is None and k.k_rise is None and k.k_deep is None and k.forms == ()
    k = drft.coefficients(DISC, drft.Medium(cohesion=3.0, pull_off=0.5, surface_rise=2.0), 9.81)
    assert k.forms == ("k_pull", "k_rise")
    assert float(k.k_pull) == pytest.approx(0.5 * float(k.k_coh), rel=1e-15)
    assert float(k.k_rise) == 2.0
    k = drft.coefficients(DISC, drft.Medium(drag_depth=0.7), 1.62)
    # The depth slope is a shape factor of its own, scaled like lambda (k_lam = lam rho_c /
    # (pi rho_imp), lam 0.9): not a multiple of k_lam, so the two are separate groups.
    assert k.forms == ("k_deep",) and float(k.k_deep) == pytest.approx(0.7 / 0.9 * float(k.k_lam), rel=1e-15)
    # One number at every gravity (a dimensionless group).
    assert float(drft.coefficients(DISC, drft.Medium(drag_depth=0.7), 9.81).k_deep) == float(k.k_deep)
    k = drft.coefficients(DISC, drft.Medium(drag_depth=0.7, lam=0.1), 9.81)
    assert float(k.k_deep) == pytest.approx(7.0 * float(k.k_lam), rel=1e-15)
    k = drft.coefficients(DISC, drft.Medium(static_weakening=2.5), 1.62)
    assert k.forms == ("k_weak",) and float(k.k_weak) == 2.5
    assert float(drft.coefficients(DISC, drft.Medium(static_weakening=2.5), 9.81).k_weak) == 2.5


@pytest.mark.slow
def test_default_trajectory_and_sweep_are_bit_identical_to_before_the_forms():
    # Digests of the paper's model computed on the commit before the forms existed (the
    # same script on both trees): any change to the default arithmetic changes them.
    tr = drft.simulate(speed=2.0, angle_deg=30.0, medium=drft.Medium(cohesion=5.0))
    assert _digest(tr.t, tr.state, tr.force, tr.work) == "e120342704f589ba"
    sw = drft.sweep(
        gravities=("earth", "moon"),
        cohesions=(0.0, 5.0),
        speeds_earth=(1.0, 3.0, 6.0),
        angles_deg=(10.0, 40.0, 80.0),
    )
    assert _digest(sw.t_end, sw.max_depth, sw.x_final, sw.z_final, sw.n_steps) == "cb6560cbef856f00"


def test_forms_at_zero_are_the_papers_tractions_exactly():
    y = _states()
    base = _forces(y, _k())
    assert np.array_equal(_forces(y, _k(k_pull=np.float64(0.0), k_rise=np.float64(0.0))), base)
    # A zero slope adds exactly 0 to k_lam, but XLA fuses the longer expression differently
    # (a few ulp); the default (k_deep None) runs the paper's expression itself.
    np.testing.assert_allclose(_forces(y, _k(k_deep=np.float64(0.0))), base, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(_forces(y, _k(k_weak=np.float64(0.0))), base, rtol=1e-14, atol=1e-16)


@pytest.mark.slow
def test_zero_weakening_and_zero_depth_slope_are_the_papers_trajectory_bit_for_bit():
    # b = 0 and a zero slope are no form at all: the paper's groups and arithmetic, so the
    # trajectory is the paper's to the last bit (the form's own expression at 0 differs by
    # a few ulp under XLA, grown by the adaptive steps to ~1e-4 m: see the test above).
    for name in ("static_weakening", "drag_depth"):
        k = drft.coefficients(DISC, drft.Medium(cohesion=5.0, **{name: 0.0}), 9.81)
        assert k.forms == ()
    kw = {"speed": 2.0, "angle_deg": 30.0}
    paper = drft.simulate(**kw, medium=drft.Medium(cohesion=5.0))
    zero = drft.simulate(**kw, medium=drft.Medium(cohesion=5.0, static_weakening=0.0, drag_depth=0.0))
    assert _digest(zero.t, zero.state, zero.force, zero.work) == _digest(
        paper.t, paper.state, paper.force, paper.work
    )
    assert zero.outcome == paper.outcome


def test_forms_are_refused_for_other_shapes():
    for name in drft.MEDIUM_FORMS:
        with pytest.raises(drft.ParameterError, match=f"{name} = 0.5 is invalid; accepted: None"):
            drft.coefficients(drft.Ellipse(a=0.01, b=0.005), drft.Medium(**{name: 0.5}), 9.81)


def test_deep_drag_of_a_sinking_disc_is_the_depth_weighted_inertial_integral():
    # Straight down at speed |w|, no spin: the wetted leading arc is the submerged arc
    # (sin s < -z) within the lower half, the element's inertial pressure k_lam (w sin s)^2
    # grows by k_deep (w sin s)^2 depth, depth = -(z + sin s), along -n: the extra force is
    # dFz = -int dp sin(s) ds = k_deep w^2 int sin(s)^3 (z + sin s) ds (whatever k_lam is),
    # by adaptive quadrature (scipy) here.
    from scipy.integrate import quad

    w, q, zs = -1.7, 0.6, (0.3, -0.2, 0.9)
    # The rows of `_states()` (one compiled shape with the other tests), the first three replaced.
    y = _states()
    y[: len(zs)] = 0.0
    y[: len(zs), drft.STATE.z], y[: len(zs), drft.STATE.w] = zs, w
    diff = _forces(y, _k(k_deep=np.float64(q))) - _forces(y, _k())
    x, wts = np.polynomial.legendre.leggauss(8)
    for z, (fx, fz, torque, power, wet) in zip(zs, diff, strict=False):
        half = min(math.acos(z), math.pi / 2)  # the leading half-circle is the lower half
        lo, hi = -math.pi / 2 - half, -math.pi / 2 + half
        ref, _ = quad(lambda s, z=z: math.sin(s) ** 3 * (z + math.sin(s)), lo, hi, epsabs=1e-14, epsrel=1e-13)
        dfz = q * w * w * ref
        assert dfz > 0  # it resists the sinking
        # The solver integrates the arc by the 8-node Gauss-Legendre rule (~1e-6 of the exact
        # integral here): to round-off the rule's own value, to its error the exact one.
        s = lo + 0.5 * (x + 1.0) * (hi - lo)
        rule = q * w * w * 0.5 * (hi - lo) * np.sum(wts * np.sin(s) ** 3 * (z + np.sin(s)))
        assert fz == pytest.approx(rule, rel=1e-12)
        assert fz == pytest.approx(dfz, rel=3e-6)
        assert fx == pytest.approx(0.0, abs=1e-13)
        assert torque == pytest.approx(0.0, abs=1e-13)  # normal tractions: no torque
        assert power == pytest.approx(fz * w, rel=1e-12)  # power = force . velocity (no spin)
        assert wet == 0.0  # the wetted arc does not depend on the drag


def test_deep_drag_only_takes_energy_and_is_nothing_at_the_surface():
    y = _states()
    d = _forces(y, _k(k_deep=np.float64(0.5))) - _forces(y, _k())
    # The extra pressure is along -n on elements with n.v >= 0 at the centre's velocity;
    # with spin an element's own velocity differs, so the power is checked without spin.
    no_spin = y.copy()
    no_spin[:, drft.STATE.omega] = 0.0
    d0 = _forces(no_spin, _k(k_deep=np.float64(0.5))) - _forces(no_spin, _k())
    assert np.all(d0[:, 3] <= 1e-15) and np.any(d0[:, 3] < -1e-3)
    out = y[:, drft.STATE.z] >= 1.0
    assert out.any() and np.all(d[out] == 0.0)


def test_weakened_bearing_is_the_papers_quasi_static_traction_times_exp_of_the_speed():
    # Without spin every element moves at the centre's speed |v|, so the weakened
    # quasi-static part is the paper's times exp(-b |v|): the inertial and cohesive parts
    # (the tractions at k_alpha = 0) and the wetted arc are unchanged; force, torque and
    # power are linear in the traction, so all of them scale alike.
    b = 0.7
    y = _states()
    y[:, drft.STATE.omega] = 0.0
    paper = _forces(y, _k())
    no_bearing = _forces(y, drft.Coefficients(np.float64(0.0), np.float64(0.3), np.float64(0.05)))
    got = _forces(y, _k(k_weak=np.float64(b)))
    speed = np.hypot(y[:, drft.STATE.u], y[:, drft.STATE.w])
    want = no_bearing + np.exp(-b * speed)[:, None] * (paper - no_bearing)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    assert np.array_equal(got[:, 4], paper[:, 4])
    wet = paper[:, 4] > 0
    assert np.all(np.abs(got[wet, 1] - no_bearing[wet, 1]) < np.abs(paper[wet, 1] - no_bearing[wet, 1]))
    # At rest (no element moves) the bearing is the paper's: the yield is recovered.
    y[:, [drft.STATE.u, drft.STATE.w]] = 0.0
    np.testing.assert_allclose(_forces(y, _k(k_weak=np.float64(b))), _forces(y, _k()), rtol=1e-14, atol=1e-16)


def test_weakened_bearing_is_continuous_in_the_speed_and_the_full_yield_at_rest():
    # With spin each element moves at its own speed; as every velocity shrinks by eps the
    # weakened traction tends to the bearing at rest (the paper's: exp(0) = 1) linearly,
    # no jump where an element stops, and its derivatives at rest are finite (the speed's
    # square root has none at 0: the double `where`).
    b = 1.3
    y = _states()
    vel = [drft.STATE.u, drft.STATE.w, drft.STATE.omega]
    gaps = []
    for eps in (1e-3, 1e-4, 1e-5):
        ye = y.copy()
        ye[:, vel] *= eps
        gaps.append(np.max(np.abs(_forces(ye, _k(k_weak=np.float64(b))) - _forces(ye, _k()))))
    # -b eps sum |v_e| q_e to first order: a tenth for each tenth of the speeds
    assert gaps[0] > 0
    assert gaps[1] == pytest.approx(gaps[0] / 10, rel=0.02)
    assert gaps[2] == pytest.approx(gaps[0] / 100, rel=0.02)
    rest = y.copy()
    rest[:, vel] = 0.0
    k = _k(k_weak=np.float64(b))
    jac = jax.vmap(jax.jacfwd(lambda r: jax.numpy.stack(tractions(r, k, "li2013", 8, 0.0))))(rest)
    assert np.all(np.isfinite(np.asarray(jac)))
    # and along the weakening itself: b -> 0 tends to the paper's traction, linearly
    d = [np.max(np.abs(_forces(y, _k(k_weak=np.float64(b))) - _forces(y, _k()))) for b in (1e-3, 1e-6)]
    assert d[0] > 0 and d[1] == pytest.approx(d[0] / 1000, rel=0.01)


def test_pull_off_on_a_rising_disc_is_the_stress_times_the_chord():
    # Moving straight up: the submerged arc is all trailing (n.v < 0) while the centre is
    # above the surface, and the pull-off integrates to (0, -2 k_pull sin(h)), h = acos(z)
    # the submerged half-angle; with the centre below the surface the leading (upper)
    # part is submerged too and keeps the paper's tractions, which are subtracted.
    w, k_pull = 0.7, 0.25
    zs = np.array([0.0, 0.3, -0.4])
    y = np.zeros((3, drft.N_STATE))
    y[:, drft.STATE.z], y[:, drft.STATE.w] = zs, w
    diff = _forces(y, _k(k_pull=np.float64(k_pull))) - _forces(y, _k())
    for z, (fx, fz, torque, power, wet) in zip(zs, diff, strict=True):
        trailing = min(math.acos(z), 0.5 * math.pi)  # the trailing half-circle is the lower half
        dfz = -2.0 * k_pull * math.sin(trailing)
        assert fx == pytest.approx(0.0, abs=1e-13)
        assert fz == pytest.approx(dfz, rel=1e-12)
        assert torque == 0.0  # radial traction: no torque
        assert power == pytest.approx(dfz * w, rel=1e-12)  # power = force . velocity (no spin)
        assert wet == 0.0  # the wetted length is the leading arc's


def test_pull_off_only_takes_energy_and_vanishes_out_of_the_bed():
    y = _states()
    d = _forces(y, _k(k_pull=np.float64(0.3))) - _forces(y, _k())
    assert np.all(d[:, 3] <= 1e-15)  # the receding elements' n.v < 0: dissipative, any spin
    assert np.any(d[:, 3] < -1e-3)
    out = y[:, drft.STATE.z] >= 1.0
    assert out.any() and np.all(d[out] == 0.0)


def test_rising_surface_is_the_papers_model_at_the_effective_depth():
    y = _states()
    chi = 0.8
    got = _forces(y, _k(k_rise=np.float64(chi)))
    z, u, w = y[:, drft.STATE.z], y[:, drft.STATE.u], y[:, drft.STATE.w]
    shifted = y.copy()
    shifted[:, drft.STATE.z] = z - chi * 0.5 * (u * u + w * w) * np.maximum(1.0 - z, 0.0)
    np.testing.assert_allclose(got, _forces(shifted, _k()), rtol=1e-13, atol=1e-13)
    # Nothing acts before contact, however fast the disc.
    fast = y.copy()
    fast[:, drft.STATE.z] = np.maximum(fast[:, drft.STATE.z], 1.0) + 1e-9
    fast[:, drft.STATE.w] = -30.0
    assert np.all(_forces(fast, _k(k_rise=np.float64(chi))) == 0.0)


@pytest.mark.slow
def test_rising_surface_holds_the_disc_shallower():
    kw = {"speed": 2.0, "angle_deg": 40.0, "stop_when_decided": False}
    paper = drft.simulate(**kw)
    risen = drft.simulate(**kw, medium=drft.Medium(surface_rise=2.0))
    depth = lambda tr: -np.min(tr.state[:, 1] - DISC.radius)  # noqa: E731
    assert 0 < depth(risen) < depth(paper)


@pytest.mark.slow
def test_forms_reach_the_sweep():
    kw = {
        "gravities": ("earth",),
        "cohesions": (0.0, 20.0),
        "speeds_earth": (1.0, 4.0),
        "angles_deg": (20.0, 60.0),
    }
    paper = drft.sweep(**kw)
    pulled = drft.sweep(**kw, medium=drft.Medium(pull_off=3.0))
    dry = paper.cohesion == 0
    # The pull-off is a multiple of c: exactly nothing in the dry bed, a change in the cohesive one.
    assert np.array_equal(pulled.t_end[dry], paper.t_end[dry])
    assert np.array_equal(pulled.max_depth[dry], paper.max_depth[dry])
    assert not np.array_equal(pulled.t_end[~dry], paper.t_end[~dry])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pull_off": -0.1}, "pull_off = -0.1 is invalid; accepted: [0, inf)"),
        ({"surface_rise": math.nan}, "surface_rise = nan is invalid"),
        ({"surface_rise": "1"}, "surface_rise = '1' is invalid"),
        ({"drag_depth": -0.5}, "drag_depth = -0.5 is invalid; accepted: [0, inf)"),
        ({"drag_depth": math.inf}, "drag_depth = inf is invalid; accepted: [0, inf)"),
        ({"drag_depth": True}, "drag_depth = True is invalid"),
        ({"static_weakening": -1.0}, "static_weakening = -1.0 is invalid; accepted: [0, inf)"),
        ({"static_weakening": math.nan}, "static_weakening = nan is invalid; accepted: [0, inf)"),
        ({"static_weakening": "2"}, "static_weakening = '2' is invalid"),
    ],
)
def test_bad_form_parameters_are_refused_by_name(kwargs, message):
    with pytest.raises(drft.ParameterError) as err:
        drft.Medium(**kwargs)
    assert message in str(err.value)


GRID = {"gravities": ("earth",), "cohesions": (0.0,), "speeds_earth": (1.0, 4.5), "angles_deg": (20.0, 60.0)}


@pytest.mark.slow
def test_draws_without_spread_are_the_nominal_outcome_and_spread_only_moves_its_groups():
    res = drft.sweep_draws(3, **GRID)
    assert res.n_draws == 3 and res.groups == ("k_alpha", "k_lam", "k_coh")
    assert np.all(res.factors == 1.0)
    # Every draw is the nominal medium: probability 1 of the nominal outcome, 0 failed.
    idx = [drft.OUTCOMES.index(o) for o in res.outcome]
    assert np.array_equal(res.probability[np.arange(len(idx)), idx], np.ones(len(idx)))
    assert np.all(res.probability.sum(axis=1) == 1.0) and np.all(res.failed == 0.0)
    spread = drft.sweep_draws(8, spread={"zeta": 0.3, "cohesion": 0.5}, seed=4, **GRID)
    f = spread.factors
    assert np.all(f[:, 1] == 1.0)  # lam, packing, grain density not spread: k_lam fixed
    assert np.all(f[:, 0] != 1.0) and np.all(f[:, 2] != 1.0)
    # The factors are the draws' own (their statistics: the test below).
    groups = ("k_alpha", "k_lam", "k_coh")
    assert np.array_equal(f, _draw_factors(8, {"zeta": 0.3, "cohesion": 0.5}, None, drft.Medium(), groups, 4))
    assert np.allclose(spread.probability.sum(axis=1) + spread.failed, 1.0)


def test_spread_factors_are_log_normal_with_the_relative_spread():
    groups = ("k_alpha", "k_lam", "k_coh")
    f = _draw_factors(4000, {"zeta": 0.3, "cohesion": 0.5}, None, drft.Medium(), groups, 4)
    assert np.all(f[:, 1] == 1.0)
    # log f ~ N(0, rel^2): standard error of the std ~ rel / sqrt(2 D) ~ 1 %.
    assert np.std(np.log(f[:, 0])) == pytest.approx(0.3, rel=0.05)
    assert np.std(np.log(f[:, 2])) == pytest.approx(0.5, rel=0.05)
    assert abs(np.mean(np.log(f[:, 0]))) < 4 * 0.3 / np.sqrt(4000)
    # Independent parameters draw independent factors.
    assert abs(np.corrcoef(np.log(f[:, 0]), np.log(f[:, 2]))[0, 1]) < 0.1


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"spread": {"friction": 0.1}}, "medium_spread = 'friction' is invalid; accepted: parameters among"),
        (
            {"spread": {"zeta": -0.1}},
            "medium_spread = 'zeta=-0.1' is invalid; accepted: a relative spread REL >= 0",
        ),
        ({"spread": {"pull_off": 0.1}}, "pull_off spread only with a medium whose pull_off is above 0"),
        (
            # Set, but at 0: the form is off, so the message must not say it is unset.
            {"spread": {"drag_depth": 0.1}, "medium": drft.Medium(drag_depth=0.0)},
            "drag_depth spread only with a medium whose drag_depth is above 0 (at 0 the form is off",
        ),
        ({"spread": {"packing": 2.0}}, "a spread whose draws keep packing < 1"),
        (
            {"factors": np.ones((2, 3))},
            "factors = 'shape (2, 3)' is invalid; accepted: (4, 3) finite factors > 0",
        ),
        ({"seed": -1}, "seed = -1 is invalid; accepted: an integer >= 0"),
        ({"seed": True}, "seed = True is invalid; accepted: an integer >= 0"),
        ({"seed": 1.5}, "seed = 1.5 is invalid; accepted: an integer >= 0"),
    ],
)
def test_bad_draws_are_refused_before_any_integration(kwargs, message):
    with pytest.raises(drft.ParameterError) as err:
        drft.sweep_draws(4, **kwargs, **GRID)
    assert message in str(err.value)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--draws", "4", "--medium-spread", "zeta"],
            "--medium-spread = 'zeta' is invalid; accepted: PARAM=REL",
        ),
        (["--draws", "4", "--medium-spread", "soil=0.1"], "--medium-spread = 'soil' is invalid"),
        (
            ["--medium-spread", "zeta=0.1"],
            "--medium-spread = 'zeta=0.1' is invalid; accepted: only with --draws",
        ),
        (["--draws", "0"], "--draws = 0 is invalid; accepted: an integer >= 1"),
        (["--draws", "4", "--seed", "-3"], "--seed = -3 is invalid; accepted: an integer >= 0"),
        (
            ["--draws", "4", "--shape", "ellipse:0.03,0.02", "--earth-speeds", "1.0", "--angles", "20"],
            "--shape = Ellipse(a=0.03, b=0.02, mass=",  # refused by sweep_draws: it runs the disc
        ),
        (["--pull-off", "-1"], "--pull-off = -1.0 is invalid; accepted: [0, inf)"),
        (["--drag-depth", "-2"], "--drag-depth = -2.0 is invalid; accepted: [0, inf)"),
        (["--static-weakening", "-0.5"], "--static-weakening = -0.5 is invalid; accepted: [0, inf)"),
        (
            ["--draws", "4", "--medium-spread", "static_weakening=0.1"],
            "static_weakening spread only with a medium whose static_weakening is above 0",
        ),
        (
            ["--draws", "4", "--medium-spread", "drag_depth=0.1"],
            "drag_depth spread only with a medium whose drag_depth is above 0",
        ),
    ],
)
def test_cli_bad_draws_are_one_line_exit_2(flags, message, capsys, tmp_path):
    from analysis.cli import main

    code = main(["sweep", "--gravity", "earth", "--out", str(tmp_path / "p_prob.csv"), *flags])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "p_prob.csv").exists()


@pytest.mark.slow
def test_cli_draws_write_probabilities_scored_against_the_dem_maps(tmp_path, capsys):
    import pandas as pd

    from analysis.cli import main

    out = tmp_path / "map_prob.csv"
    args = [
        "sweep",
        "--gravity",
        "earth",
        "--earth-speeds",
        "1.0",
        "6.5",
        "--angles",
        "20",
        "25",
        "--draws",
        "2",
    ]
    assert main([*args, "--medium-spread", "zeta=0.1,lam=0.1", "--out", str(out), "--no-progress"]) == 0
    df = pd.read_csv(out)
    assert len(df) == 4 and set(df["n_draws"]) == {2}
    assert np.allclose(df[[f"p_{o}" for o in drft.OUTCOMES]].sum(axis=1) + df["p_failed"], 1.0)
    # The DEM maps hold (earth, 1.0 and 6.5 m/s, 20 deg) but no 25 deg cell.
    dem = df[df["angle_deg"] == 20.0]
    assert np.all(dem["n_dem"] > 0) and np.all(np.isfinite(dem["brier"]))
    p = dem[["p_full-stop", "p_roll-out", "p_ricochet"]].to_numpy()
    f = dem[["f_full-stop", "f_roll-out", "f_ricochet"]].to_numpy()
    assert np.allclose(dem["brier"], ((p - f) ** 2).sum(axis=1))
    assert np.all(df.loc[df["angle_deg"] == 25.0, "n_dem"] == 0)
    assert df.loc[df["angle_deg"] == 25.0, "brier"].isna().all()
    assert "Brier score against the bundled DEM maps" in capsys.readouterr().out


def test_draws_of_a_form_fit_carry_its_group():
    from analysis.skill import draw_coefficients

    cov = np.diag([0.01, 0.04, 0.0, 0.09])
    fit = {"k_alpha": 0.8, "k_lam": 0.3, "k_coh": 0.0, "k_pull": 0.02, "cov_log": cov}
    fit["groups"] = ("k_alpha", "k_lam", "k_coh", "k_pull")
    k = draw_coefficients(fit, 4000, seed=1)
    assert k.forms == ("k_pull",) and k.k_pull.shape == (4000,)
    assert np.all(k.k_coh == 0.0)
    assert np.std(np.log(k.k_pull / 0.02)) == pytest.approx(0.3, rel=0.05)
    assert np.std(np.log(k.k_lam / 0.3)) == pytest.approx(0.2, rel=0.05)


def test_unknown_model_form_is_refused_by_name():
    import pandas as pd

    from analysis.skill import MODEL_FORMS, fit_models

    assert set(MODEL_FORMS) == {
        "fit",
        "pull-off",
        "surface-rise",
        "deep-drag",
        "deep-drag-static",
        "weak-static",
        "deep-weak",
        "deep-weak-static",
        "deep-pull",
    }
    with pytest.raises(drft.ParameterError, match="model = 'drag' is invalid; accepted: one of"):
        fit_models(pd.DataFrame({"bond_dem": []}), t_split={}, model="drag")


def _dimless(tr):
    """Trajectory in impactor units: t / sqrt(a/g), centre / a."""
    return tr.t / math.sqrt(tr.radius / tr.g), tr.state[:, :2] / tr.radius


@pytest.mark.slow
def test_deep_drag_holds_the_disc_shallower_and_keeps_froude_similarity():
    settings = drft.SolverSettings(rtol=1e-10, atol=1e-12, t_max=6.0)
    medium = drft.Medium(drag_depth=1.5)
    curves = []
    for g in (drft.GRAVITY["earth"], drft.GRAVITY["moon"]):
        v = drft.speed_from_froude(8.0, g)
        curves.append(
            _dimless(drft.simulate(gravity=g, speed=v, angle_deg=40.0, medium=medium, settings=settings))
        )
    (t0, y0), (t1, y1) = curves
    n = min(len(t0), len(t1)) - 1  # the terminal sample can differ by a step
    np.testing.assert_allclose(t1[:n], t0[:n], rtol=1e-12)
    np.testing.assert_allclose(y1[:n], y0[:n], atol=1e-8)
    v = drft.speed_from_froude(8.0, drft.GRAVITY["earth"])
    _, paper = _dimless(drft.simulate(speed=v, angle_deg=40.0, settings=settings))
    # Lowest centre height [a]: the deepening drag holds the disc shallower.
    assert 1.0 - np.min(y0[:, 1]) < 1.0 - np.min(paper[:, 1])
    assert np.min(paper[:, 1]) < 1.0  # the paper's disc does go in


@pytest.mark.slow
@pytest.mark.parametrize(
    ("field", "value", "group", "deeper"),
    # A drag that deepens stops every disc at most as deep, some shallower; a weaker
    # bearing lets every disc at least as deep, some deeper.
    [("drag_depth", 1.0, "k_deep", False), ("static_weakening", 2.0, "k_weak", True)],
)
def test_a_form_reaches_the_sweep_and_its_draws(field, value, group, deeper):
    medium = drft.Medium(**{field: value})
    paper = drft.sweep(**GRID)
    swept = drft.sweep(**GRID, medium=medium)
    gain = swept.max_depth - paper.max_depth if deeper else paper.max_depth - swept.max_depth
    assert np.all(gain >= (-1e-12 if deeper else 0.0)) and np.any(gain > 0)
    res = drft.sweep_draws(6, spread={field: 0.5}, seed=2, medium=medium, **GRID)
    assert res.groups == ("k_alpha", "k_lam", "k_coh", group)
    f = res.factors
    assert np.all(f[:, :3] == 1.0) and np.all(f[:, 3] != 1.0)
    assert np.allclose(res.probability.sum(axis=1) + res.failed, 1.0)


@pytest.mark.slow
def test_weakened_bearing_keeps_froude_similarity_and_rests_the_disc_deeper():
    # A slow vertical drop comes to rest: with the bearing weakened while it moves, the
    # disc overshoots the paper's rest depth and stays there (the quasi-static traction only
    # resists motion, it pushes nothing back), at both gravities alike.
    settings = drft.SolverSettings(rtol=1e-10, atol=1e-12, t_max=8.0)
    medium = drft.Medium(static_weakening=1.0)
    curves = []
    for g in (drft.GRAVITY["earth"], drft.GRAVITY["moon"]):
        tr = drft.simulate(
            gravity=g, speed=drft.speed_from_froude(0.5, g), angle_deg=90.0, medium=medium, settings=settings
        )
        assert tr.outcome == "full-stop"
        curves.append(_dimless(tr))
    (t0, y0), (t1, y1) = curves
    n = min(len(t0), len(t1)) - 1  # the terminal sample can differ by a step
    np.testing.assert_allclose(t1[:n], t0[:n], rtol=1e-12)
    np.testing.assert_allclose(y1[:n], y0[:n], atol=1e-8)
    v = drft.speed_from_froude(0.5, drft.GRAVITY["earth"])
    paper = drft.simulate(speed=v, angle_deg=90.0, settings=settings)
    _, yp = _dimless(paper)
    assert paper.outcome == "full-stop"
    # Rest heights of the centre [a]: paper 0.59, weakened 0.19 (b = 1).
    assert y0[-1, 1] < yp[-1, 1] - 0.2 and y0[-1, 1] > 0.0


@pytest.mark.slow
def test_deep_weak_forms_keep_the_froude_and_bond_collapse_with_cohesion():
    # Both forms of `deep-weak` at once in a cohesive bed: Earth and Moon at one Froude
    # number and one cohesion group c / (rho g a) (c Bond-scaled) give one dimensionless
    # trajectory; with the same c [Pa] at both gravities they do not.
    settings = drft.SolverSettings(rtol=1e-10, atol=1e-12, t_max=6.0)
    curves = {}
    for scaled in (True, False):
        for g in (drft.GRAVITY["earth"], drft.GRAVITY["moon"]):
            c = 200.0 * (g / drft.EARTH_GRAVITY if scaled else 1.0)
            medium = drft.Medium(cohesion=c, drag_depth=0.8, static_weakening=1.5)
            tr = drft.simulate(
                gravity=g,
                speed=drft.speed_from_froude(6.0, g),
                angle_deg=35.0,
                medium=medium,
                settings=settings,
            )
            curves[scaled, g] = _dimless(tr)
    dev = {}
    for scaled in (True, False):
        (t0, y0), (t1, y1) = curves[scaled, drft.GRAVITY["earth"]], curves[scaled, drft.GRAVITY["moon"]]
        n = min(len(t0), len(t1)) - 1
        ref = np.column_stack([np.interp(t1[:n], t0, y0[:, j]) for j in range(2)])
        dev[scaled] = float(np.max(np.abs(y1[:n] - ref)))
    assert dev[True] < 1e-6
    assert dev[False] > 0.1


@pytest.mark.slow
def test_calibration_recovers_the_surface_drag_its_depth_slope_and_the_weakening_together():
    # The groups of `deep-weak`, each its own (log) parameter: from their own trajectory the
    # fit recovers the surface drag, the depth slope and the weakening at once. (The fit of
    # the depth slope alone, forms=("k_deep",), is no longer tested on its own: it runs the
    # same groups-and-forms code with one form; the pull-off form's recovery is in
    # test_calibration's bootstrap ensemble.)
    from analysis import calibration as cal

    y0 = np.zeros(drft.N_STATE)
    y0[drft.STATE.z], y0[drft.STATE.u], y0[drft.STATE.w] = 1.0, 6.0, -5.0
    t = np.linspace(0.0, 1.5, 31)
    truth = (0.9, 0.05, 1e-300, 0.6, 0.8)
    forms = ("k_deep", "k_weak")
    base = cal.TargetTrajectory(t=t, xz=np.zeros((len(t), 2)), y0=y0)
    xz = np.asarray(cal.positions(np.log(truth), base, settings=cal.ENSEMBLE_SETTINGS, forms=forms))
    target = cal.TargetTrajectory(t=t, xz=xz, y0=y0)
    start = drft.Coefficients(
        np.float64(0.9), np.float64(0.2), np.float64(0.0), k_deep=np.float64(0.2), k_weak=np.float64(0.3)
    )
    fit = cal.calibrate([target], start, fixed=("k_alpha", "k_coh"), settings=cal.ENSEMBLE_SETTINGS)
    assert fit["converged"] and fit["groups"] == ("k_alpha", "k_lam", "k_coh", "k_deep", "k_weak")
    assert fit["k_lam"] == pytest.approx(0.05, rel=1e-3)
    assert fit["k_deep"] == pytest.approx(0.6, rel=1e-3)
    assert fit["k_weak"] == pytest.approx(0.8, rel=1e-3)
    # Its own trajectory: a residual at round-off, and the fixed groups' log-variances zero.
    assert fit["rms"] < 1e-6 and fit["k_alpha_err"] == 0.0 and fit["k_coh_err"] == 0.0
    assert fit["cov_log"].shape == (5, 5) and np.all(fit["cov_log"][[0, 2]] == 0.0)
