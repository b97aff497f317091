"""Held-out skill: the hold-outs' design, the scores' definitions, the paper's groups."""

import math

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
import drft
from analysis import skill
from analysis.calibration import EnsembleTargets


@pytest.fixture(scope="module")
def members():
    import dem_reference as dem

    return skill.skill_members(dem.load_reference(dem.DATA_DIR))


def test_members_are_the_maps_and_the_arms_earth_and_paper_moon(members):
    maps = members[members["source"] == "map"]
    arms = members[members["source"] == "arms main"]
    # 24 cells x 3 release points x Earth and Moon, less the runs that failed their audit
    # (never members: the Earth map's fast impacts rerun at deck 6 overlap > 0.1 r_min).
    runs = dem.load_reference(dem.DATA_DIR)["map_runs"]
    assert len(runs) == 144 and len(maps) == int((~dem.audit_failed(runs)).sum()) < 144
    assert set(maps["run_id"]) == set(runs.loc[~dem.audit_failed(runs), "run_id"])
    assert set(arms["gravity"]) == {"earth", "moon"} and len(arms) == 32
    assert set(np.isfinite(arms["bond_dem"])) == {True, False}


def test_locations_hold_out_other_release_points_of_the_same_cells(members):
    held = skill.holdout_mask(members, "locations")
    maps = members["source"] == "map"
    assert set(members.loc[maps & held, "location"]) == {0.55}
    assert set(members.loc[maps & ~held, "location"]) == {0.3, 0.8}
    arms = members[~maps]
    # Half of the arms' eight release points, the same ones at both gravities and Bond numbers.
    assert len(set(arms.loc[held[~maps], "location"])) == 4
    for _, grp in members.assign(held=held).groupby(["source", "froude_key", "angle_deg", "bond_dem"]):
        assert grp["held"].any() and not grp["held"].all()


def test_cells_hold_out_a_checkerboard_of_the_maps(members):
    held = skill.holdout_mask(members, "cells")
    m = members.assign(held=held)[members["source"] == "map"]
    per_cell = m.groupby(["froude_key", "angle_deg"])["held"].agg(["all", "any"])
    assert (per_cell["all"] == per_cell["any"]).all()  # a cell is held out whole
    assert int(per_cell["all"].sum()) == 12
    grid = per_cell["all"].unstack().to_numpy()
    # Neighbours along Froude number or angle are always in opposite parts.
    assert np.all(grid[1:] != grid[:-1]) and np.all(grid[:, 1:] != grid[:, :-1])


def test_moon_from_earth_holds_out_every_moon_impact(members):
    held = skill.holdout_mask(members, "moon-from-earth")
    np.testing.assert_array_equal(held, (members["gravity"] == "moon").to_numpy())
    with pytest.raises(drft.ParameterError, match=r"^holdout = 'bennu'"):
        skill.holdout_mask(members, "bennu")


def test_paper_groups_are_bond_scaled():
    assert float(skill.paper_coefficients(math.inf).k_coh) == 0.0
    bo = 9.3665423e-05
    k = skill.paper_coefficients(bo)
    from analysis.compare import drft_cohesion

    imp = drft.Impactor()
    for g in (9.81, 1.62):
        c = drft_cohesion(bo, g)
        assert float(k.k_coh) == pytest.approx(c / (math.pi * imp.density * g * imp.radius), rel=1e-12)


def _cell(n_members=3, n=5, spread=0.1):
    rng = np.random.default_rng(1)
    base = np.stack([np.linspace(0, 1, n), np.ones(n)], axis=1)
    mem = base[None] + spread * rng.standard_normal((n_members, n, 2))
    tg = EnsembleTargets(
        t=jnp.linspace(0.0, 2.0, n),
        y0=jnp.zeros((1, drft.N_STATE)),
        members=jnp.asarray(mem[None]),
        weights=jnp.ones((1, n_members)),
        n_pre=2,
        names=("c",),
        run_ids=(tuple(f"r{i}" for i in range(n_members)),),
        releases=(tuple(f"s@{i}" for i in range(n_members)),),
    )
    frame = pd.DataFrame(
        {
            "run_id": [f"r{i}" for i in range(n_members)],
            "source": "map",
            "source_kind": "map",
            "gravity": "earth",
            "froude_key": 3.0,
            "angle_deg": 30.0,
            "bond_dem": np.inf,
            "location": [0.1 * i for i in range(n_members)],
            "outcome": ["full-stop", "full-stop", "roll-out"][:n_members],
        }
    )
    return tg, frame, mem


def test_score_of_the_ensemble_mean_is_zero_distance_and_full_coverage():
    tg, frame, mem = _cell()
    mean = mem.mean(axis=0)[None]
    s = skill.score(frame, tg, np.array(["full-stop"], dtype=object), mean)
    assert s["rms_a"] == pytest.approx(0.0, abs=1e-12)
    assert s["band_coverage"] == 1.0
    # The majority outcome is what a deterministic model can best do: agreement = ceiling = 2/3.
    assert s["outcome_agreement"] == pytest.approx(2 / 3) and s["ceiling"] == pytest.approx(2 / 3)
    # Pairs within the cell: (fs, fs) agree, the two (fs, ro) pairs do not.
    assert s["dem_reproducibility"] == pytest.approx(1 / 3) and s["reproducibility"] == "location vs location"


def test_score_of_a_shifted_trajectory_is_its_distance_and_leaves_the_band():
    tg, frame, mem = _cell()
    shift = 10.0
    xz = mem.mean(axis=0)[None] + shift
    s = skill.score(frame, tg, np.array(["roll-out"], dtype=object), xz)
    assert s["rms_a"] == pytest.approx(shift * math.sqrt(2), rel=1e-12)
    assert s["band_coverage"] == 0.0
    assert s["outcome_agreement"] == pytest.approx(1 / 3)


def test_skill_tables_carry_a_unit_for_every_column():
    assert set(skill.SKILL_UNITS) == set(skill.SKILL_COLUMNS)
    assert set(skill.FIT_UNITS) == set(skill.FIT_COLUMNS)
    assert skill.SKILL_COLUMNS[1:8] == [
        "split",
        "model",
        "bond_dem",
        "n_impacts",
        "outcome_agreement",
        "rms_a",
        "band_coverage",
    ]


def _fit(cov):
    return {"k_alpha": 80.0, "k_lam": 1.3, "k_coh": 0.0, "cov_log": np.asarray(cov, dtype=float)}


def test_draws_follow_the_fits_log_normal_covariance():
    cov = np.zeros((3, 3))
    cov[:2, :2] = [[0.04, 0.01], [0.01, 0.09]]
    k = skill.draw_coefficients(_fit(cov), 4000, seed=3)
    logs = np.log(np.stack([k.k_alpha, k.k_lam]))
    np.testing.assert_allclose(logs.mean(axis=1), np.log([80.0, 1.3]), atol=0.015)
    np.testing.assert_allclose(np.cov(logs), cov[:2, :2], rtol=0.1, atol=2e-3)
    assert np.all(np.asarray(k.k_coh) == 0.0)  # fixed: no variance, exactly as fitted
    same = skill.draw_coefficients(_fit(np.zeros((3, 3))), 5)
    np.testing.assert_array_equal(same.k_alpha, np.full(5, 80.0))


def test_draws_refuse_a_fit_without_covariance_and_bad_counts():
    with pytest.raises(drft.ParameterError, match=r"^fit = 'no finite cov_log'"):
        skill.draw_coefficients(_fit(np.full((3, 3), np.nan)), 4)
    with pytest.raises(drft.ParameterError, match=r"^n = 0"):
        skill.draw_coefficients(_fit(np.zeros((3, 3))), 0)
    # A group the fit does not identify (k_lam +- 1.03 around 6e-9: a log sd of ~1.7e8)
    # has no meaningful draws; at exactly a factor of 100 at one sigma it still has.
    cov = np.zeros((3, 3))
    cov[1, 1] = np.log(100.0) ** 2
    assert np.isfinite(skill.draw_coefficients(_fit(cov), 8).k_lam).all()
    cov[1, 1] = (1.03 / 6e-9) ** 2
    with pytest.raises(
        drft.ParameterError, match=r"^fit = 'log standard deviation of k_lam 1.72e\+08'.*not identified"
    ):
        skill.draw_coefficients(_fit(cov), 8)


@pytest.mark.slow
def test_probabilities_of_one_draw_are_the_deterministic_outcome_and_brier_scores_it(members):
    two = members[(members["source"] == "map") & (members["froude_key"] == members["froude_key"].min())]
    two = two[two["angle_deg"].isin([20.0, 70.0])].reset_index(drop=True)
    k = skill.paper_coefficients(math.inf)
    prob = skill.prob_map(two, k, holdout="x", model="paper")
    tg = skill.cal.ensemble_targets(two, t_split=0.0, horizon=skill.SKILL_WINDOW)
    outs, _ = skill.predict(tg, k)
    assert len(prob) == 2
    for (_, r), o in zip(prob.iterrows(), outs, strict=True):
        p = np.array([r[f"p_{q}"] for q in skill.PROB_OUTCOMES])
        f = np.array([r[f"f_{q}"] for q in skill.PROB_OUTCOMES])
        np.testing.assert_array_equal(p, [float(o == q) for q in skill.PROB_OUTCOMES])
        assert f.sum() == pytest.approx(1.0) and r["n_dem"] == 6
        assert r["brier"] == pytest.approx(float(np.sum((p - f) ** 2)), rel=1e-12)


def test_every_form_has_a_fit_column_with_its_error_and_a_start_above_zero():
    # The forms' groups are fitted in log form: each start must be > 0, and each group
    # must have its columns in drft_skill_fits.csv.
    for name, form in skill.MODEL_FORMS.items():
        for group, start in form.items():
            assert group in drft.FORM_GROUPS and start > 0, name
            assert {group, f"{group}_err"} <= set(skill.FIT_COLUMNS)
    assert set(drft.FORM_GROUPS) == {g for f in skill.MODEL_FORMS.values() for g in f}


def test_skill_section_names_its_models_and_the_forms_command(tmp_path):
    rows = [
        dict.fromkeys(skill.SKILL_COLUMNS, 0.5)
        | {"holdout": "cells", "split": "held-out", "model": m, "bond_dem": math.inf, "reproducibility": "x"}
        for m in ("fit", "paper")
    ]
    fits = pd.DataFrame(columns=skill.FIT_COLUMNS)
    prob = pd.DataFrame(columns=skill.PROB_COLUMNS)

    class Study:
        skill = (pd.DataFrame(rows, columns=skill.SKILL_COLUMNS), fits, prob)

    text = "\n".join(skill.skill_section(Study(), tmp_path))
    assert "Models scored: paper, fit." in text
    forms = "fit pull-off surface-rise deep-drag deep-drag-static weak-static deep-weak deep-weak-static deep-pull"
    assert f"`drft fit dem --forms {forms} --out DIR`" in text
    assert "cells fit: agreement 0.50 (ceiling 0.50), rms 0.50 a" in text
    assert (tmp_path / "drft_skill.csv").is_file()
