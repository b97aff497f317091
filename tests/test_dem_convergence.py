"""Convergence of the DEM judged against the A0 chaos floor, on constructed tables."""

import pandas as pd
import pytest

from analysis.dem_convergence import convergence_markdown, convergence_summary, step_convergence


def _row(series, arm, gravity, loc, depth, outcome="full-stop"):
    return {
        "series": series,
        "arm": arm,
        "gravity": gravity,
        "bennu_gamma_s": 0.0,
        "location": loc,
        "depth": depth,
        "exit_speed": 0.1,
        "runout": 5.0,
        "distance": 5.0,
        "contact_fraction": 0.9,
        "outcome": outcome,
    }


def _rows():
    locs = (0.05, 0.3, 0.55, 0.8)
    rows = []
    for k, loc in enumerate(locs):
        rows.append(_row("main", "earth", "earth", loc, 0.5))
        # The A0 twins differ from Earth by up to 0.2 a (chaos), one outcome changed.
        rows.append(_row("main", "A0", "moon", loc, 0.5 + 0.05 * k, "roll-out" if k == 3 else "full-stop"))
        rows.append(_row("main", "A4", "moon", loc, 0.6))
        # Halving the step moves the Earth members by 0.1 a (within) and the A4 member by 0.3 a (not).
        rows.append(_row("dt2", "earth", "earth", loc, 0.5 - 0.1 * (k % 2)))
        rows.append(_row("dt2", "A4", "moon", loc, 0.6 + (0.3 if k == 0 else 0.0)))
    return pd.DataFrame(rows)


def test_differences_are_judged_against_the_twins_spread():
    table = step_convergence(_rows())
    depth = table[table["observable"] == "depth"].set_index("arm")
    assert depth.loc["earth", "floor"] == pytest.approx(0.15)
    assert depth.loc["earth", "max_abs_difference"] == pytest.approx(0.1)
    assert depth.loc["earth", "within_floor"]
    assert depth.loc["A4", "max_abs_difference"] == pytest.approx(0.3)
    assert not depth.loc["A4", "within_floor"]
    assert depth.loc["A4", "n"] == 4 and depth.loc["A4", "floor_n"] == 4
    out = table[table["observable"] == "outcome_changed"].set_index("arm")
    assert out.loc["earth", "floor"] == pytest.approx(0.25) and out.loc["earth", "within_floor"]


def _cell(series, arm, gravity, depths, distances, outcomes, failed=()):
    """Four release points of one cell: depth [a], distance [a], outcome, audit failed."""
    return [
        {
            **_row(series, arm, gravity, loc, d, o),
            "distance": x,
            "failed": k in failed,
        }
        for k, (loc, d, x, o) in enumerate(
            zip((0.05, 0.3, 0.55, 0.8), depths, distances, outcomes, strict=True)
        )
    ]


FS = ("full-stop",) * 4


def test_the_summary_judges_each_cell_on_depth_distance_and_outcomes_against_its_floor():
    """One row per cell with step_convergence's numbers side by side; a cell is within its
    floor only when depth, distance and outcomes all are; failed runs are counted, never
    compared; a planned cell without runs is listed as not computed."""
    rows = [
        *_cell("main", "earth", "earth", (0.5,) * 4, (5.0,) * 4, FS),
        # The twins: depth up to 0.2 a, distance up to 1 a apart, 1 of 4 outcomes changed.
        *_cell("main", "A0", "moon", (0.5, 0.7, 0.5, 0.5), (5.0, 6.0, 5.0, 5.0), ("roll-out", *FS[1:])),
        *_cell("main", "A4", "moon", (0.6,) * 4, (5.0,) * 4, FS),
        *_cell("main", "A0", "bennu", (0.6,) * 4, (5.0,) * 4, FS),
        # Within on all three (one failed run not compared).
        *_cell("dt2", "earth", "earth", (0.45, 0.5, 0.6, 0.5), (5.5,) * 4, FS, failed=(3,)),
        # Depth within, distance 1.5 a off: not within.
        *_cell("dt2", "A4", "moon", (0.6,) * 4, (5.0, 6.5, 5.0, 5.0), FS),
        # Depth and distance within, 2 of 4 outcomes changed against the twins' 1 of 4.
        *_cell("dt2", "A0", "bennu", (0.6,) * 4, (5.0,) * 4, ("roll-out", "roll-out", *FS[2:])),
    ]
    obs = pd.DataFrame(rows)
    planned = {"dt2": [("earth", "earth", 0.0), ("A0", "moon", 0.0)]}
    summary = convergence_summary(obs, planned).set_index("arm")
    # Earth first, then by Bond case, gravity and arm.
    assert list(zip(summary.index, summary["gravity"], strict=True)) == [
        ("earth", "earth"),
        ("A0", "bennu"),
        ("A0", "moon"),
        ("A4", "moon"),
    ]
    assert set(summary["series"]) == {"dt2"} and len(summary) == 4
    earth = summary.loc["earth"]
    assert earth["n"] == 3 and earth["failed"] == 1 and earth["floor_basis"] == "twins"
    assert earth["depth"] == pytest.approx(0.1) and earth["depth_floor"] == pytest.approx(0.2)
    assert earth["distance_mean"] == pytest.approx(0.5) and earth["distance_floor"] == pytest.approx(1.0)
    assert earth["changed"] == 0 and earth["changed_floor"] == pytest.approx(0.25) and earth["within"]
    a4 = summary.loc["A4"]
    assert a4["depth"] == 0.0 and a4["distance"] == pytest.approx(1.5) and not a4["within"]
    by_gravity = summary.reset_index().set_index(["arm", "gravity"])
    bennu = by_gravity.loc[("A0", "bennu")]
    assert bennu["changed"] == 2 and bennu["depth"] <= bennu["depth_floor"] and not bennu["within"]
    unrun = by_gravity.loc[("A0", "moon")]
    assert unrun["n"] == 0 and not unrun["within"]
    text = convergence_markdown(obs, planned)
    lines = text.splitlines()
    assert len(lines) == 2 + 4 + 2
    assert (
        "| dt2 (main) | earth | earth | inf | - | 3 (1) | +0.02, 0.10 (0.20) | +0.50, 0.50 (1.00) | 0 of 3 (0.25) |"
        in text
    )
    assert "| dt2 (main) | A0 | moon | inf | | 0 (0) | not computed |" in text
    assert lines[-1] == (
        "1 of 3 computed cells lie within their floor in depth, distance and outcomes; outcomes changed by the "
        "step or the bed: dt2 A0 bennu inf 2 of 4; 1 runs failed their audit; not computed: dt2 A0 moon inf."
    )
    # Without a convergence series or a plan, nothing to summarise.
    assert convergence_summary(obs[obs["series"] == "main"]).empty


def test_a_new_pour_is_judged_against_another_pour():
    """`big` (a new, bigger bed) is judged against seed2 (another pour of the main bed's
    size) where seed2 has the cell, else against the twins; a series whose cells lack their
    main pair summarises without error."""
    rows = [
        *_cell("main", "earth", "earth", (0.5,) * 4, (5.0,) * 4, FS),
        *_cell("main", "A0", "moon", (0.55,) * 4, (5.0,) * 4, FS),
        *_cell("seed2", "earth", "earth", (0.9, 0.5, 0.5, 0.5), (8.0, 5.0, 5.0, 5.0), ("roll-out", *FS[1:])),
        *_cell("big", "earth", "earth", (0.8, 0.5, 0.5, 0.5), (7.0, 5.0, 5.0, 5.0), FS),
        *_cell("big", "A0", "moon", (0.8, 0.5, 0.5, 0.5), (7.0, 5.0, 5.0, 5.0), FS),
    ]
    summary = convergence_summary(pd.DataFrame(rows)).set_index("arm")
    earth, moon = summary.loc["earth"], summary.loc["A0"]
    assert earth["floor_basis"] == "seed2" and earth["depth_floor"] == pytest.approx(0.4)
    assert earth["distance_floor"] == pytest.approx(3.0) and earth["changed_floor"] == pytest.approx(0.25)
    assert earth["within"]
    # seed2 has no A0 Moon member: the twins (A0 Moon against Earth, 0.05 a) judge it.
    assert (
        moon["floor_basis"] == "twins" and moon["depth_floor"] == pytest.approx(0.05) and not moon["within"]
    )
    # Only the convergence series, no main: every cell listed, none compared.
    alone = convergence_summary(pd.DataFrame(rows[-8:]))
    assert (alone["n"] == 0).all() and len(alone) == 2


def test_the_reports_section_leads_with_the_summary_only_when_a_series_exists(tmp_path):
    """Report section 9: the summary table (the README's) first when a convergence series is
    in the bundle, with every planned cell; with none, each series is named as not computed."""
    from analysis.dem_report import convergence_section

    rows = [
        *_cell("main", "earth", "earth", (0.5,) * 4, (5.0,) * 4, FS),
        *_cell("main", "A0", "moon", (0.5, 0.7, 0.5, 0.5), (5.0, 6.0, 5.0, 5.0), FS),
        *_cell("dt2", "earth", "earth", (0.45, 0.5, 0.6, 0.5), (5.5,) * 4, FS),
    ]
    obs = pd.DataFrame(rows)
    md = "\n".join(convergence_section(obs, tmp_path))
    assert "| dt2 (main) | earth | earth | inf | - | 4 (0) |" in md
    assert "not computed: " in md and (tmp_path / "convergence_dt2.csv").is_file()
    assert md.index("| series (vs) | arm |") < md.index("| arm | gravity | bennu_gamma_s | observable |")
    only_main = "\n".join(convergence_section(obs[obs["series"] == "main"], tmp_path))
    assert "| series (vs) | arm |" not in only_main
    assert "`dt2` (time step halved" in only_main and "not computed" in only_main


def test_a_step_series_cell_whose_step_was_not_halved_tests_nothing():
    """The time step of each pair is read from the runs: a `dt2` cell run at the reference's
    own step (a Bond-matched cell, whose step the cohesive kick sets) is listed as no test,
    never as converged, however small its differences; `dt2k` is paired against `n16`, whose
    twins give its floor."""

    def cell(series, arm, gravity, depths, dt, gb=0.1):
        return [
            {**r, "bennu_gamma_s": gb, "dt": dt} for r in _cell(series, arm, gravity, depths, (5.0,) * 4, FS)
        ]

    rows = [
        *cell("main", "earth", "earth", (0.5,) * 4, 2e-7),
        *cell("main", "A0", "moon", (0.5, 0.52, 0.5, 0.5), 6e-7),
        *cell("dt2", "earth", "earth", (0.5,) * 4, 2e-7),
        *cell("n16", "earth", "earth", (0.6,) * 4, 2e-7),
        *cell("n16", "A0", "moon", (0.6, 0.9, 0.6, 0.6), 6e-7),
        *cell("dt2k", "earth", "earth", (0.7, 0.6, 0.6, 0.6), 1e-7),
    ]
    summary = convergence_summary(pd.DataFrame(rows)).set_index("series")
    same = summary.loc["dt2"]
    assert same["dt_ratio"] == pytest.approx(1.0) and not same["step_tested"] and not same["within"]
    assert same["depth"] == 0.0 and same["depth_floor"] == pytest.approx(0.02)
    half = summary.loc["dt2k"]
    assert half["dt_ratio"] == pytest.approx(0.5) and half["step_tested"]
    # Against n16 (0.6 a everywhere), with n16's twins (0.3 a apart) as the floor.
    assert (
        half["depth"] == pytest.approx(0.1) and half["depth_floor"] == pytest.approx(0.3) and half["within"]
    )
    text = convergence_markdown(pd.DataFrame(rows))
    assert "| dt2 (main) | earth | earth | matched (0.1) | 1.00 | 4 (0) |" in text
    assert text.splitlines()[-1] == (
        "1 of 1 computed cells lie within their floor in depth, distance and outcomes; 0 runs failed their "
        "audit; 1 cells of dt2 ran at the reference step (dt / dt_ref above 0.75: cohesion's kick, not the "
        "collision, sets a Bond-matched step) and test nothing."
    )
    assert text.count("| no test: step not halved |") == 1


def test_the_step_series_halve_the_step_they_are_meant_to():
    """From the plans themselves: `dt2k` runs every Bond-matched impact at exactly half its
    reference's step, while `dt2` halves the Bo = inf step only (the cohesive kick sets the
    Bond-matched one), as its bundled runs record."""
    import dem_reference as dem
    from analysis.dem_convergence import REFERENCE_SERIES, STEP_SERIES
    from dem_reference._cost import _stage_g
    from dem_reference._impact import impact_time_step

    def steps(series):
        out = {}
        for label, call in dem.arm_tasks(series=(series,)):
            if call.fn.__name__ != "run_impact":
                continue
            g, gamma_s = _stage_g(call)
            bed, numerics, spec = call.args[:3]
            key = label.removesuffix(f" series {series}")
            out[key] = impact_time_step(bed, numerics, spec, g, gamma_s)
        return out

    for series in STEP_SERIES:
        mine, ref = steps(series), steps(REFERENCE_SERIES[series])
        assert mine and set(mine) <= set(ref)
        for label, dt in mine.items():
            cohesive = "bennu-gamma 0.0 " not in label
            want = 1.0 if (series == "dt2" and cohesive) else 0.5
            assert dt / ref[label] == pytest.approx(want, rel=1e-12), (series, label)
    runs = dem.load_reference(dem.DATA_DIR)["arm_runs"]
    dt2 = runs[runs["series"] == "dt2"].merge(
        runs[runs["series"] == "main"],
        on=["arm", "gravity", "bennu_gamma_s", "location"],
        suffixes=("", "_main"),
    )
    ratio = dt2["dt"] / dt2["dt_main"]
    assert ratio[dt2["bennu_gamma_s"] > 0].to_numpy() == pytest.approx(1.0)
    assert ratio[dt2["bennu_gamma_s"] == 0].to_numpy() == pytest.approx(0.5)


def test_the_regimes_a_step_test_covers():
    """A regime (L, gravity, cohesion, law) counts as step-tested only through a cell whose
    step was halved with at least MIN_STEP_PAIRS sound pairs; the reference's runs add their
    regimes (untested unless an arms cell covers them)."""
    from analysis.dem_convergence import MIN_STEP_PAIRS, step_coverage

    def cell(series, arm, gravity, dt, gb, e=6.4e10, failed=()):
        return [
            {**r, "bennu_gamma_s": gb, "dt": dt, "length": 1.0, "youngs_modulus": e}
            for r in _cell(series, arm, gravity, (0.5,) * 4, (5.0,) * 4, FS, failed=failed)
        ]

    rows = [
        *cell("main", "earth", "earth", 2e-6, 0.0),
        *cell("main", "A0", "moon", 4e-6, 0.0, e=1e10),
        *cell("main", "earth", "earth", 2e-7, 0.1),
        *cell("main", "A0", "moon", 6e-7, 0.1, e=1e10),
        # Halved at Bo = inf (4 sound pairs), not halved in the cohesive Earth cell.
        *cell("dt2", "earth", "earth", 1e-6, 0.0),
        *cell("dt2", "earth", "earth", 2e-7, 0.1),
        # Halved, but one of four failed: 3 pairs are too few.
        *cell("dt2", "A0", "moon", 2e-6, 0.0, e=1e10, failed=(0,)),
    ]
    ref = pd.DataFrame(
        {
            "gravity": ["bennu"],
            "bond_dem": [9.4e-5],
            "youngs_modulus": [6.4e10],
            "length": [1.0],
            "audit": ["ok"],
        }
    )
    cover = step_coverage(pd.DataFrame(rows), ref).set_index(["gravity", "cohesion", "law"])
    assert MIN_STEP_PAIRS == 4
    assert cover.loc[("earth", "cohesionless", "paper E"), "step_tested"]
    assert cover.loc[("earth", "cohesionless", "paper E"), "step_pairs"] == 4
    assert not cover.loc[("earth", "cohesive", "paper E"), "step_tested"]
    moon = cover.loc[("moon", "cohesionless", "scaled E")]
    assert moon["step_pairs"] == 3 and not moon["step_tested"] and moon["runs"] == 7
    assert cover.loc[("bennu", "cohesive", "paper E"), "runs"] == 1
    assert len(cover) == 5 and int(cover["step_tested"].sum()) == 1


def test_the_reports_opening_counts_only_halved_steps():
    """The report's 'Time step' finding compares the cells whose step was halved; a cell run
    at its reference's step is named as no test, never counted as within or outside."""
    from analysis.dem_report import findings_section

    def cell(series, arm, gravity, depths, dt, gb):
        return [
            {**r, "bennu_gamma_s": gb, "dt": dt} for r in _cell(series, arm, gravity, depths, (5.0,) * 4, FS)
        ]

    rows = [
        *cell("main", "earth", "earth", (0.5,) * 4, 2e-6, 0.0),
        *cell("main", "A0", "moon", (0.5, 0.7, 0.5, 0.5), 4e-6, 0.0),
        *cell("main", "earth", "earth", (0.5,) * 4, 2e-7, 0.1),
        *cell("main", "A0", "moon", (0.5,) * 4, 6e-7, 0.1),
        *cell("dt2", "earth", "earth", (0.55,) * 4, 1e-6, 0.0),
        *cell("dt2", "earth", "earth", (0.9,) * 4, 2e-7, 0.1),
    ]
    claims = pd.DataFrame(columns=["claim", "verdict"])
    import dem_reference as dem

    md = "\n".join(findings_section(claims, dem.load_reference(dem.DATA_DIR), pd.DataFrame(rows)))
    line = next(ln for ln in md.splitlines() if ln.startswith("- **Time step**"))
    # Every observable and the outcomes of the one halved cell, all within.
    from analysis.dem_arms import OBSERVABLES

    k = len([c for c in OBSERVABLES if c in rows[0]]) + 1
    assert f"keeps {k} of {k} compared quantities" in line and "outside it: none" in line
    assert "1 cells ran at the reference step and are no test" in line


def test_a_floor_at_round_off_is_named_and_the_step_effect_given():
    """Bond-matched twins agree to round-off (one computation in scaled units): such a floor
    holds no chaos, and the summary says so, giving the step's effect itself."""

    def cell(series, arm, gravity, depths, distances, dt):
        return [
            {**r, "bennu_gamma_s": 0.1, "dt": dt} for r in _cell(series, arm, gravity, depths, distances, FS)
        ]

    rows = [
        *cell("main", "earth", "earth", (0.5,) * 4, (5.0,) * 4, 2e-7),
        *cell("main", "A0", "moon", (0.5,) * 4, (5.0,) * 4, 6e-7),
        *cell("dt2", "earth", "earth", (0.5, 0.6, 0.5, 0.5), (5.0, 5.0, 8.5, 5.0), 1e-7),
    ]
    text = convergence_markdown(pd.DataFrame(rows))
    assert (
        "0 of 1 computed cells lie within their floor in depth, distance and outcomes; in 1 of them the twins "
        "agree to round-off (floor below 0.01 a), so the floor holds no chaos and their numbers are the step's "
        "effect itself: depth up to 0.10 a, distance up to 3.50 a; 0 runs failed their audit" in text
    )
