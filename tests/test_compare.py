"""DEM-against-DRFT map comparison: agreement and collapse fractions on hand-made tables."""

import pandas as pd

from analysis.compare import map_agreement, map_comparison_figure


def _frame(gravity, g, outcomes):
    rows = [
        {
            "gravity": gravity,
            "g": g,
            "froude": fr,
            "angle_deg": ang,
            "speed": fr * 0.1,
            "gamma_s": 0.0,
            "cohesion": 0.0,
            "bond_c": float("inf"),
            "outcome": o,
        }
        for (fr, ang), o in outcomes.items()
    ]
    return pd.DataFrame(rows)


GRID = [(5.0, 20.0), (5.0, 60.0), (10.0, 20.0), (10.0, 60.0)]


def _on_grid(outcomes):
    return dict(zip(GRID, outcomes, strict=True))


def test_agreement_and_collapse_fractions_are_exact():
    dem = pd.concat(
        [
            _frame("earth", 9.81, _on_grid(["roll-out", "full-stop", "ricochet", "full-stop"])),
            _frame("moon", 1.62, _on_grid(["roll-out", "roll-out", "ricochet", "full-stop"])),
        ]
    )
    model = pd.concat(
        [
            _frame(g, gv, _on_grid(["roll-out", "full-stop", "roll-out", "full-stop"]))
            for g, gv in (("earth", 9.81), ("moon", 1.62))
        ]
    )
    a = map_agreement(dem, model).set_index(["comparison", "gravity"])["agreement"]
    assert a["DEM vs DRFT", "earth"] == 0.75
    assert a["DEM vs DRFT", "moon"] == 0.5
    assert a["collapse DEM", "earth vs moon"] == 0.75
    assert a["collapse DRFT", "earth vs moon"] == 1.0


def test_missing_dem_cases_are_not_counted():
    dem = _frame("earth", 9.81, {GRID[0]: "roll-out"})
    model = _frame("earth", 9.81, _on_grid(["roll-out"] * 4))
    a = map_agreement(dem, model)
    assert a.loc[0, "cases"] == 1 and a.loc[0, "agreement"] == 1.0


def test_side_by_side_figure_has_a_column_per_model():
    dem = _frame("earth", 9.81, {GRID[0]: "roll-out"})
    model = _frame("earth", 9.81, _on_grid(["roll-out", "full-stop", "ricochet", "full-stop"]))
    fig = map_comparison_figure(dem, model)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["earth, case = DEM Bo_c=inf", "earth, case = DRFT Bo_c=inf"]


def test_cases_of_different_bond_numbers_are_never_compared():
    cohesive = _frame("moon", 1.62, _on_grid(["full-stop"] * 4)).assign(bond_c=1e-4)
    dem = pd.concat([_frame("earth", 9.81, _on_grid(["roll-out"] * 4)), cohesive])
    a = map_agreement(dem, dem)
    # The two Bond numbers are separate rows, and no gravity pair shares one: no collapse rows.
    assert not (a["comparison"] == "collapse DEM").any()
    assert sorted(a.loc[a["comparison"] == "DEM vs DRFT", "bond_c"]) == [1e-4, float("inf")]
    assert (a["agreement"] == 1.0).all()


def test_older_sweep_tables_with_bond_are_read_as_bond_c():
    dem = _frame("earth", 9.81, _on_grid(["roll-out"] * 4)).rename(columns={"bond_c": "bond"})
    a = map_agreement(dem, dem)
    assert list(a.columns) == ["comparison", "gravity", "bond_c", "cases", "agreement"]
    assert a.loc[0, "bond_c"] == float("inf") and a.loc[0, "agreement"] == 1.0


def test_dem_map_frame_names_both_bond_numbers():
    import dem_reference as dem
    from analysis.compare import dem_map_frame

    ref = dem.load_reference(dem.DATA_DIR)
    m = dem_map_frame(ref)
    assert "bond" not in m.columns and {"bond_c", "bond_dem"} <= set(m.columns)
    cohesionless = m["gamma_s"] == 0
    assert (m.loc[cohesionless, "bond_dem"] == float("inf")).all() and (
        m.loc[cohesionless, "bond_c"] == float("inf")
    ).all()
    assert "bond_dem" in ref["impact_runs"].columns and "bond" not in ref["impact_runs"].columns
