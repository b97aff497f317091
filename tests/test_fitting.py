"""alpha / lambda from plate records and sigma tables: recovery of known coefficients."""

import numpy as np
import pandas as pd
import pytest

import drft
from analysis.fitting import PAPER_ALPHA_LAMBDA, fit_plate, steady_mean, tensile_table


def _synthetic(alpha_x, alpha_z, lam, rho_c, speeds, depth=0.0145, height=0.025, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    runs, recs = [], []
    for i, v in enumerate(speeds):
        rid = f"p{i}"
        runs.append({"run_id": rid, "speed": v, "height": height})
        n = 200
        sx = alpha_x * depth + lam * rho_c * v**2
        fx = -sx * height * (1 + noise * rng.standard_normal(n))
        fz = alpha_z * depth * height * (1 + noise * rng.standard_normal(n))
        recs.append(pd.DataFrame({"run_id": rid, "depth_centroid": depth, "fx": fx, "fz": fz}))
    return pd.DataFrame(runs), pd.concat(recs)


def test_recovers_alpha_and_lambda_exactly_without_noise():
    runs, recs = _synthetic(1.12e6, -4.75e4, 0.92, 2132.0, [0.02, 0.2, 0.5, 1.0])
    fit = fit_plate(runs, recs, rho_c=2132.0, qs_speed=0.02)
    # The quasi-static run carries lambda rho v^2 too; at 2 cm/s it is 4e-5 of alpha z.
    assert fit["alpha_x"] == pytest.approx(1.12e6 + 0.92 * 2132 * 0.02**2 / 0.0145, rel=1e-12)
    assert fit["alpha_z"] == pytest.approx(-4.75e4, rel=1e-12)
    assert fit["lambda"] == pytest.approx(0.92, rel=1e-3)
    assert fit["zeta_li2013"] == pytest.approx(fit["alpha_x"] / 0.370, rel=1e-12)


def test_noise_gives_honest_errors():
    runs, recs = _synthetic(2.0e5, 1e4, 0.7, 2000.0, [0.01, 0.3, 0.6, 1.2], noise=0.05, seed=3)
    fit = fit_plate(runs, recs, rho_c=2000.0)
    assert abs(fit["alpha_x"] - 2.0e5) < 4 * fit["alpha_x_err"] + 1e-9
    assert abs(fit["lambda"] - 0.7) < 4 * fit["lambda_err"]
    assert fit["lambda_err"] > 0


def test_steady_mean_needs_data():
    with pytest.raises(drft.ParameterError, match="record length"):
        steady_mean(np.ones(5))


def test_tensile_table_puts_paper_values_beside():
    t = tensile_table(
        pd.DataFrame({"gravity": ["earth", "earth"], "gamma_s": [0.1, 1.0], "peak_stress": [3.0, 40.0]})
    )
    assert t["sigma_paper_fit"].iloc[0] == pytest.approx(0.988, rel=1e-3)
    assert t["sigma_paper_listed"].iloc[0] == 0.0133
    assert t["sigma_paper_fit"].iloc[1] == pytest.approx(26.93, rel=1e-3)
    assert len(PAPER_ALPHA_LAMBDA) == 4


def test_tensile_table_keeps_protocols_apart_with_their_control():
    rows = [
        # protocol, gamma_s, speed, peak_stress [Pa], peak_force, initial_force, final_force [N]
        ("unloaded", 0.0, 3e-5, 0.005, 8e-4, -1.6, 0.0),
        ("unloaded", 0.0, 1e-4, 0.009, 1.4e-3, -1.6, 0.0),
        ("unloaded", 1.0, 3e-5, 1.00, 0.16, -1.5, 0.001),
        ("unloaded", 1.0, 1e-4, 1.20, 0.19, -1.5, 0.05),
        ("paper", 1.0, 3e-5, np.nan, np.nan, -64.0, -18.0),
    ]
    df = pd.DataFrame(
        rows,
        columns=["protocol", "gamma_s", "speed", "peak_stress", "peak_force", "initial_force", "final_force"],
    ).assign(gravity="earth")
    t = tensile_table(df).set_index(["protocol", "gamma_s"])
    u = t.loc[("unloaded", 1.0)]
    assert u["sigma_dem"] == pytest.approx(1.1) and u["sigma_dem_err"] == pytest.approx(0.1)
    assert u["speed_independent"]  # half-range 0.1 / 1.1 = 9 % of the mean, within 10 %
    assert u["sigma_control"] == pytest.approx(0.007)
    # The second run ends at 0.05 N of a 0.19 N peak: not separated, the peak a lower bound.
    assert not u["separated"]
    assert t.loc[("unloaded", 0.0), "separated"]
    # Under gravity the cohesive run never turned tensile, and it has no control here.
    p = t.loc[("paper", 1.0)]
    assert p["tensile"] == 0 and np.isnan(p["sigma_dem"]) and np.isnan(p["sigma_control"])


def test_plate_figure_line_goes_through_noise_free_runs():
    from analysis.figures import plate_fits

    runs, recs = _synthetic(2e5, 1e4, 0.9, 2000.0, [0.02, 0.5, 1.0])
    fit = fit_plate(runs, recs, rho_c=2000.0)
    fig = plate_fits({"synthetic": fit})
    assert len(fig.table) == 3 and set(fig.table["series"]) == {"synthetic"}
    x, y = fig.axes[0].get_lines()[-1].get_data()
    np.testing.assert_allclose(np.interp(fig.table["rho_v2"], x, y), fig.table["stress_x"], rtol=1e-3)


def test_noise_free_zero_stress_gives_zero_alpha_not_nan():
    # alpha_z = 0 exactly: the weights' floor must not underflow to 1 / 0.
    runs, recs = _synthetic(2e5, 0.0, 0.9, 2000.0, [0.02, 0.5, 1.0])
    fit = fit_plate(runs, recs, rho_c=2000.0)
    assert fit["alpha_z"] == 0.0 and np.isfinite(fit["alpha_z_err"])


def test_a_run_without_records_is_named():
    runs, recs = _synthetic(2e5, 1e4, 0.9, 2000.0, [0.02, 0.5, 1.0])
    with pytest.raises(drft.ParameterError, match="no rows for run_id 'p1'"):
        fit_plate(runs, recs[recs["run_id"] != "p1"], rho_c=2000.0)
    short = pd.concat([recs[recs["run_id"] != "p2"], recs[recs["run_id"] == "p2"].head(5)])
    with pytest.raises(drft.ParameterError, match="records of run_id 'p2' = 4"):
        fit_plate(runs, short, rho_c=2000.0)


def _depth_series(alpha, c0, lam, rho_c, depths, fast_speeds, g=9.81, height=0.01):
    """Steady records of a ramped protocol: quasi-static runs at several depths, fast runs
    at the middle depth, with a start-up transient that the `steady` flag excludes."""
    runs, recs = [], []
    v_qs = 0.05 * np.sqrt(g * height)
    series = [(d, v_qs) for d in depths] + [(depths[len(depths) // 2], v) for v in fast_speeds]
    for i, (d, v) in enumerate(series):
        rid = f"r{i}"
        runs.append(
            {
                "run_id": rid,
                "speed": v,
                "height": height,
                "plate_froude": v / np.sqrt(g * height),
                "length": 0.5,
            }
        )
        n = 120
        steady = np.arange(n) >= 40
        sx = np.where(steady, c0 + alpha * d + lam * rho_c * v**2, 50 * (c0 + alpha * d + 1.0))
        recs.append(
            pd.DataFrame(
                {
                    "run_id": rid,
                    "depth_centroid": d,
                    "fx": -sx * height * 0.5,
                    "fz": 0.0,
                    "stress_x": sx,
                    "stress_z": 0.0,
                    "steady": steady,
                }
            )
        )
    return pd.DataFrame(runs), pd.concat(recs)


def test_alpha_is_the_depth_slope_with_an_intercept_and_the_transient_is_excluded():
    runs, recs = _depth_series(2.0e5, 350.0, 0.8, 2000.0, [0.007, 0.012, 0.017], [0.16, 0.31, 0.47])
    fit = fit_plate(runs, recs, rho_c=2000.0)
    assert fit["alpha_method"] == "depth slope"
    # The quasi-static runs carry lambda rho v^2 = 0.8 * 2000 * 0.0157^2 = 0.39 Pa at every depth:
    # it goes into the intercept, not the slope.
    v_qs = 0.05 * np.sqrt(9.81 * 0.01)
    assert fit["alpha_x"] == pytest.approx(2.0e5, rel=1e-9)
    assert fit["c_x"] == pytest.approx(350.0 + 0.8 * 2000 * v_qs**2, rel=1e-9)
    assert fit["lambda"] == pytest.approx(0.8 * (1 - v_qs**2 / 0.16**2), rel=0.2)
    assert fit["qs_speed"] == pytest.approx(v_qs)


def test_plate_figure_line_carries_the_depth_fits_intercept():
    # Runs at three depths with a 350 Pa intercept: the line at the runs' mean depth (the
    # middle one) must pass through the middle-depth runs, not 350 Pa below them.
    from analysis.figures import plate_fits

    runs, recs = _depth_series(2.0e5, 350.0, 0.8, 2000.0, [0.007, 0.012, 0.017], [0.16, 0.31, 0.47])
    fig = plate_fits({"depth series": fit_plate(runs, recs, rho_c=2000.0)})
    mid = fig.table[np.isclose(fig.table["depth"], 0.012)]
    assert len(mid) == 4 and fig.table["depth"].mean() == pytest.approx(0.012)
    x, y = fig.axes[0].get_lines()[-1].get_data()
    np.testing.assert_allclose(np.interp(mid["rho_v2"], x, y), mid["stress_x"], rtol=1e-3)


def test_no_quasi_static_run_is_refused():
    runs, recs = _depth_series(2.0e5, 0.0, 0.8, 2000.0, [0.007, 0.012], [0.3])
    runs["plate_froude"] = runs["plate_froude"] + 0.1
    with pytest.raises(drft.ParameterError, match="quasi-static"):
        fit_plate(runs, recs, rho_c=2000.0)


def test_tensile_table_joins_speeds_and_refuses_a_compressive_peak():
    runs = pd.DataFrame(
        {
            "gravity": ["earth"] * 4,
            "gamma_s": [0.0, 0.0, 1.0, 1.0],
            "speed": [3e-5, 1e-4, 3e-5, 1e-4],
            # The cohesionless control never turns tensile: no peak (NaN), never a negative one.
            "peak_stress": [np.nan, np.nan, 40.0, 44.0],
            "initial_force": [-1.0] * 4,
            "final_force": [0.0, 0.0, 0.01, 0.02],
        }
    )
    t = tensile_table(runs).set_index("gamma_s")
    assert t.loc[0.0, "tensile"] == 0 and np.isnan(t.loc[0.0, "sigma_dem"])
    assert t.loc[1.0, "sigma_dem"] == pytest.approx(42.0)
    assert t.loc[1.0, "sigma_dem_err"] == pytest.approx(2.0)
    assert bool(t.loc[1.0, "speed_independent"]) is True
    assert t.loc[1.0, "runs"] == 2


def test_the_calibration_fits_each_plate_series_apart_and_skips_failed_drags():
    """From the bundled arm plates: a second series of the same drags is its own row (never
    pooled with the first), and a drag whose audit failed enters no fit."""
    import dem_reference as dem
    from analysis.study import plate_calibration

    ref = dem.load_reference(dem.DATA_DIR)
    base, fits = plate_calibration(ref)
    moon = base.set_index("gravity").loc["moon (A4 bed)"]
    assert moon["runs"] == len(ref["arm_plate_runs"]) == 6
    assert fits["moon (A4 bed), gamma_s = 0 J/m^2"]["bed_id"] == ref["arm_plate_runs"]["bed_id"].iloc[0]

    apr = ref["arm_plate_runs"]
    again = apr.assign(series="plates6", run_id=apr["run_id"] + "-6")
    again.loc[again.index[-1], "audit"] = "overlap"
    recs = ref["arm_plate_records"]
    recs6 = recs.assign(run_id=recs["run_id"] + "-6")
    both = {**ref, "arm_plate_runs": pd.concat([apr, again]), "arm_plate_records": pd.concat([recs, recs6])}
    table, _ = plate_calibration(both)
    by = table.set_index("gravity")
    assert by.loc["moon (A4 bed)", "runs"] == 6 and by.loc["moon (A4 bed, plates6)", "runs"] == 5
    # The same drags give the same alpha; the fast drag left out moves lambda only.
    assert by.loc["moon (A4 bed, plates6)", "alpha_x_N_cm3"] == pytest.approx(moon["alpha_x_N_cm3"], rel=1e-9)
