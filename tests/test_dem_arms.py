"""The arms experiment: its stages on a 120-grain bed, and the statistics that judge it."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import dem_reference as dem
from analysis import dem_arms
from dem_reference._arms import _ArmGraph, arm_material
from drft import ParameterError


@pytest.fixture(scope="module")
def tiny_arms(tmp_path_factory):
    root = tmp_path_factory.mktemp("arms-cache")
    out = tmp_path_factory.mktemp("arms-out") / "arms"
    bed = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
    plan = dem.ArmPlan(
        bed=bed,
        numerics=dem.Numerics(ranks=1),
        locations=(0.3, 0.7),
        cells=(("A0", "moon", 0.0), ("A1", "moon", 0.0), ("A2", "moon", 0.0), ("A4", "moon", 0.0)),
        t_max=0.4,
    )
    failures = dem.run_arms(plan, root=root, log=lambda s: None)
    prov = dem.export_arms(plan, root=root, out=out)
    return plan, root, out, failures, prov


def test_arm_laws_restore_one_constant_at_a_time():
    plan = dem.ARM_PLAN
    paper = plan.bed.material
    g = 1.625
    a0 = arm_material(plan, dem.ARMS["A0"], g)
    a1 = arm_material(plan, dem.ARMS["A1"], g)
    a2 = arm_material(plan, dem.ARMS["A2"], g)
    assert a0.youngs_modulus == pytest.approx(paper.youngs_modulus * g / 9.81, rel=1e-15)
    assert a0.eta_n0 == pytest.approx(paper.eta_n0 * math.sqrt(g / 9.81), rel=1e-15)
    assert (a1.youngs_modulus, a1.eta_n0) == (paper.youngs_modulus, a0.eta_n0)
    assert (a2.youngs_modulus, a2.eta_n0) == (a0.youngs_modulus, paper.eta_n0)
    # At Earth every arm is the paper's law: the Earth member is shared.
    for arm in dem.ARMS.values():
        assert arm_material(plan, arm, 9.81) == paper


def test_arm_plan_rejects_bad_cells():
    with pytest.raises(ParameterError, match="cells"):
        dem.ArmPlan(cells=(("A9", "moon", 0.0),))
    with pytest.raises(ParameterError, match="earth"):
        dem.ArmPlan(cells=(("A0", "earth", 0.0),))


def test_paper_protocol_beds_follow_the_papers_schedule():
    r = _ArmGraph(dem.ARM_PLAN)
    call, _ = r.member_bed(dem.ARMS["A4"], "bennu", 0.0)
    assert call.fn is dem.ramp_gravity
    assert call.kwargs["relax_s"] == 70.0
    assert [s for _, s in call.kwargs["segments"]] == [1.0, 10.0]
    assert call.kwargs["scale_material"] is False
    call3, _ = r.member_bed(dem.ARMS["A3"], "moon", 0.1)
    assert call3.kwargs["scale_material"] is True and call3.kwargs["relax_s"] == 1.0
    # A1 relaxes the mapped bed under its stiffer law; A2 (same elastic law) does not need to.
    assert r.member_bed(dem.ARMS["A1"], "moon", 0.0)[0].fn is dem.relax_bed
    assert r.member_bed(dem.ARMS["A2"], "moon", 0.0)[0].fn is dem.similar_bed


@pytest.mark.dem
@pytest.mark.slow
def test_arms_run_export_and_the_null_arm_collapses(tiny_arms):
    plan, root, out, failures, prov = tiny_arms
    assert failures == []
    assert prov["missing"] == []
    runs = pd.read_csv(out / "arm_runs.csv")
    assert len(runs) == len(plan.locations) * (1 + len(plan.cells))
    json.loads((out / "provenance.json").read_text())  # strict JSON
    # Another cache lacks these runs: exporting from it would drop them.
    with pytest.raises(dem.DemError, match="would drop"):
        dem.export_arms(plan, root=out.parent / "empty-cache", out=out)
    traj = pd.read_csv(out / "arm_trajectories.csv")
    obs = dem_arms.arm_observables(runs, traj)
    assert set(obs["arm"]) == {"earth", "A0", "A1", "A2", "A4"}
    # Diagnostics are exact counts and energies: the impact breaks contacts and dissipates.
    assert (obs["bonds_broken"] > 0).all()
    assert ((obs["dissipated"] > 0) & (obs["dissipated"] < 1.5)).all()
    assert (obs["force_peak"] > 1).all()
    diffs = dem_arms.paired_differences(obs)
    depth = diffs[diffs["observable"] == "depth"].set_index("arm")
    # A0 is the null control: the same equations in scaled variables, round-off only.
    assert abs(depth.loc["A0", "mean_difference"]) < 1e-6
    # A1 and A4 change the contact law between gravities: their twins differ.
    assert abs(depth.loc["A1", "mean_difference"]) > 1e-4
    assert abs(depth.loc["A4", "mean_difference"]) > 1e-4
    cells = dem_arms.cell_summary(obs)
    assert (cells["n"] == len(plan.locations)).all()
    fr = cells[[f"frac_{o}" for o in dem_arms.OUTCOMES]].sum(axis=1)
    np.testing.assert_allclose(fr, 1.0)
    # The report's section: bands over the ensemble, DRFT beside it, a verdict.
    study = dem_arms.arms_study({"arm_runs": runs, "arm_trajectories": traj})
    assert set(study["bands"]["arm"]) == {"earth", "A0", "A1", "A2", "A4"}
    assert (study["bands"]["n"] == len(plan.locations)).all()
    assert set(study["model"]["coefficients"]) == {"paper default"}
    assert study["verdict"][0].startswith("No Bond-matched cell")


def test_wilson_interval_matches_the_closed_form():
    lo, hi = dem_arms.wilson_interval(0, 8)
    assert lo == 0.0
    z = stats.norm.ppf(0.975)
    assert hi == pytest.approx(z**2 / (8 + z**2), rel=1e-12)
    lo, hi = dem_arms.wilson_interval(4, 8)
    assert lo + hi == pytest.approx(1.0)


def test_t_interval_and_sign_flip_test():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    m, lo, hi = dem_arms.t_interval(v)
    half = stats.t.ppf(0.975, 3) * v.std(ddof=1) / 2
    assert (m, lo, hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    # All eight differences positive: only the all-plus and all-minus patterns are as extreme.
    assert dem_arms._sign_flip_p(np.ones(8)) == pytest.approx(2 / 256)
    d = np.array([0.3, -0.1, 0.2, 0.5, -0.4])
    brute = np.mean(
        [abs(np.mean(np.array(s) * d)) >= abs(d.mean()) - 1e-15 for s in itertools.product((1, -1), repeat=5)]
    )
    assert dem_arms._sign_flip_p(d) == pytest.approx(brute)


def _synthetic_obs(effect_e: float, effect_eta: float, n: int = 8, seed: int = 1) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    locs = np.linspace(0.05, 0.925, n)
    base = rng.normal(1.0, 0.3, n)
    for k, loc in enumerate(locs):
        rows.append({"arm": "earth", "gravity": "earth", "location": loc, "depth": base[k]})
    for arm, (pe, pt) in dem_arms.FACTORIAL.items():
        noise = rng.normal(0.0, 0.05, n)
        for k, loc in enumerate(locs):
            rows.append(
                {
                    "arm": arm,
                    "gravity": "moon",
                    "location": loc,
                    "depth": base[k] + effect_e * pe + effect_eta * pt + noise[k],
                }
            )
    df = pd.DataFrame(rows)
    df["bennu_gamma_s"] = 0.0
    df["outcome"] = "full-stop"
    for col in dem_arms.OBSERVABLES:
        if col != "depth":
            df[col] = 0.0
    return df


def test_factorial_anova_partitions_the_variance_and_finds_the_factor():
    obs = _synthetic_obs(effect_e=0.5, effect_eta=0.0)
    an = dem_arms.factorial_anova(obs)
    d = an[an["observable"] == "depth"].set_index("factor")
    assert d.loc["E", "p"] < 1e-6
    assert d.loc["eta", "p"] > 1e-3
    # Balanced design: the sums of squares add up to the total.
    pairs = dem_arms._pairs(obs)
    diff = (pairs["depth"] - pairs["depth_earth"]).to_numpy()
    total = float(np.sum((diff - diff.mean()) ** 2))
    assert d["ss"].sum() == pytest.approx(total, rel=1e-10)
    # The one-factor F of the E main effect equals scipy's one-way ANOVA when eta has no effect
    # and no interaction: same numerator, so compare the sums of squares.
    e_groups = [
        pairs.loc[pairs["arm"].isin(a), "depth"] - pairs.loc[pairs["arm"].isin(a), "depth_earth"]
        for a in (("A0", "A2"), ("A1", "A12"))
    ]
    grand = diff.mean()
    ss_between = sum(len(gp) * (gp.mean() - grand) ** 2 for gp in e_groups)
    assert d.loc["E", "ss"] == pytest.approx(ss_between, rel=1e-10)
    verdict = dem_arms.arms_verdict(dem_arms.paired_differences(obs), an)
    assert any("E carries it" in line for line in verdict)


def _diff_rows(p: dict) -> pd.DataFrame:
    rows = []
    for (arm, gb), pval in p.items():
        for obs in ("depth", "runout"):
            rows.append(
                {"arm": arm, "gravity": "moon", "bennu_gamma_s": gb, "observable": obs, "p_sign_flip": pval}
            )
    return pd.DataFrame(rows)


def test_paper_verdict_reads_the_arms():
    v = dem_arms.paper_verdict(_diff_rows({("A4", 0.1): 0.004, ("A4", 0.0): 0.6, ("A0", 0.1): 0.7}))
    assert "supported in part" in v
    v = dem_arms.paper_verdict(_diff_rows({("A4", 0.1): 0.3, ("A4", 0.0): 0.6, ("A0", 0.1): 0.7}))
    assert v.startswith("Paper's explanation") and "not supported" in v
    v = dem_arms.paper_verdict(_diff_rows({("A4", 0.1): 0.004, ("A4", 0.0): 0.004}))
    assert "not specific to cohesion" in v
    assert "not computed" in dem_arms.paper_verdict(_diff_rows({("A0", 0.1): 0.5}))
    # Bonferroni over depth and run-out: p = 0.04 is not enough for either.
    assert "not supported" in dem_arms.paper_verdict(_diff_rows({("A4", 0.1): 0.04, ("A4", 0.0): 0.6}))
