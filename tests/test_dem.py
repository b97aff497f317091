"""The DEM: contact law against paper Eq. 1, and tiny end-to-end runs of every pipeline path."""

import json
import math

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
import drft
from dem_reference._contact import lammps_normal_force, measure_restitution, paper_normal_force

pytestmark = pytest.mark.dem


@pytest.mark.parametrize("gamma_s", [0.0, 0.2, 15640.0])
@pytest.mark.parametrize("overlap", [1e-7, 3e-6, 2e-5])
@pytest.mark.parametrize("speed", [0.0, 0.01, 1.5])
def test_two_grain_normal_force_is_paper_eq1(gamma_s, overlap, speed):
    got = lammps_normal_force(0.96e-3, 1.44e-3, overlap, speed, gamma_s)
    want = paper_normal_force(0.96e-3, 1.44e-3, overlap, speed, gamma_s)
    assert got == pytest.approx(want, rel=1e-9)


def test_restitution_is_not_the_tables_066():
    e = measure_restitution(1.0)
    assert 0.9 < e < 1.0  # notes section 4 item 6: eta_n0 = 500 1/s is far too weak for 0.66


def test_burns_time_step_is_about_a_microsecond():
    assert dem.burns_time_step(0.96e-3) == pytest.approx(1.04e-6, rel=0.01)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    bed = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
    num = dem.Numerics(ranks=1)
    earth = dem.settle_bed(bed, num, g=9.81, root=root)
    return root, bed, num, earth


def test_bed_settles_with_packing_and_surface(tiny):
    root, bed, num, earth = tiny
    i = earth.info
    assert i["n_grains"] == 120
    assert 0.6 < i["packing_fraction"] < 0.9
    assert i["ke_ratio_final"] < 10 * bed.ke_ratio
    assert (earth.path / "in.lammps").read_text().startswith("# drft DEM stage: settle")
    # A completed stage is found again, not recomputed.
    again = dem.settle_bed(bed, num, g=9.81, root=root)
    assert again.key == earth.key and again.info["date"] == i["date"]


def test_gravity_cohesion_impact_plate_tensile(tiny):
    root, bed, num, earth = tiny
    moon = dem.change_gravity(earth, bed, num, g=1.625, ramp_time=0.02, root=root)
    assert moon.g == 1.625 and moon.info["g_from"] == 9.81
    coh = dem.add_cohesion(earth, bed, num, gamma_s=1.0, root=root)
    assert coh.gamma_s == 1.0
    spec = dem.ImpactSpec(speed=1.5, angle_deg=30.0, location=0.3, t_max=0.6)
    imp = dem.run_impact(earth, bed, num, spec, root=root)
    traj = pd.read_csv(imp.path / "trajectory.csv")
    assert list(traj.columns) == ["t", "x", "z", "phi", "u", "w", "omega", "contacts", "fx", "fz"]
    assert traj["t"].iloc[0] == 0 and traj["u"].iloc[0] == pytest.approx(1.5 * math.cos(math.radians(30)))
    # Released just above the surface with the velocity of the paper's 2 cm free fall.
    w_expected = -math.sqrt((1.5 * math.sin(math.radians(30))) ** 2 + 2 * 9.81 * (0.02 - spec.release_gap))
    assert traj["w"].iloc[0] == pytest.approx(w_expected, rel=1e-9)
    assert traj["z"].iloc[0] >= spec.radius + spec.release_gap - 1e-12
    assert traj["contacts"].max() > 0
    plate = dem.run_plate(earth, bed, num, dem.PlateSpec(speed=0.2, height=0.01, distance=0.002, samples=20),
                          root=root)
    p = pd.read_csv(plate.path / "plate.csv")
    assert (p["fx"].mean()) < 0  # the bed resists the plate's +x motion
    ten = dem.run_tensile(coh, bed, num, dem.TensileSpec(speed=0.01, distance=5e-6), root=root)
    t = pd.read_csv(ten.path / "tensile.csv")
    # Cohesion holds the layer: the bed pulls it down (positive resistance) before the bonds fail.
    assert ten.info["peak_force"] > 0 and t["force"].iloc[0] < ten.info["peak_force"]


def test_lammps_error_becomes_dem_error_and_no_stage_looks_complete(tiny, tmp_path):
    root, bed, num, earth = tiny
    deck = tmp_path / "bad.lammps"
    deck.write_text("units si\nthis_is_not_a_command 1 2 3\n")
    with pytest.raises(dem.DemError, match="Unknown command"):
        dem.run_deck(deck)
    # A plate too deep for the bed fails before LAMMPS, and leaves no stage folder.
    with pytest.raises(dem.DemError, match="below the mobile bed"):
        dem.run_plate(earth, bed, num, dem.PlateSpec(speed=0.1, height=0.2), root=root)
    assert all((p / "stage.json").exists() for p in root.iterdir() if not p.name.startswith("."))


def test_busy_bed_refuses_impact(tiny):
    root, bed, num, earth = tiny
    busy = dem.Stage(earth.kind, earth.key, earth.path, {**earth.info, "ke_per_grain": 1.0})
    with pytest.raises(dem.DemError, match="not at rest"):
        dem.run_impact(busy, bed, num, dem.ImpactSpec(speed=1.0, angle_deg=30.0), root=root)


def test_bundled_reference_tables_are_consistent():
    data = dem.DATA_DIR
    prov = json.loads((data / "provenance.json").read_text())
    assert prov["command"].startswith("drft dem reference")
    runs = pd.read_csv(data / "impact_runs.csv")
    traj = pd.read_csv(data / "impact_trajectories.csv")
    assert set(runs["run_id"]) == set(traj["run_id"])
    counts = traj.groupby("run_id").size()
    np.testing.assert_array_equal(counts.loc[runs["run_id"]].to_numpy(), runs["rows"].to_numpy())
    beds = pd.read_csv(data / "beds.csv")
    assert ((beds["packing_fraction"] > 0.6) & (beds["packing_fraction"] < 0.95)).all()


def test_lookup_only_finds_cached_stages_and_never_computes(tiny):
    from dem_reference._pipeline import StageMissing, lookup_only

    root, bed, num, earth = tiny
    with lookup_only():
        assert dem.settle_bed(bed, num, g=9.81, root=root).key == earth.key
        with pytest.raises(StageMissing):
            dem.settle_bed(bed, num, g=1.625, root=root)
    assert not any(p.name.startswith(".settle") and "tmp" in p.name for p in root.iterdir())


def _tiny_map_plan(bed, num, **kw):
    ref = dem.ReferencePlan(bed=bed, numerics=num)
    return dem.MapPlan(reference=ref, gravities=("earth",), speeds_earth=(1.5,), angles_deg=(30.0, 60.0),
                       t_max=(("earth", 0.6),), keep_every=1, **kw)


def test_map_runs_resumes_and_exports_in_the_sweep_schema(tiny, tmp_path):
    from analysis.compare import dem_map_frame
    from analysis.tables import SWEEP_UNITS

    root, bed, num, earth = tiny
    plan = _tiny_map_plan(bed, num)
    assert dem.run_map([plan], root=root, log=lambda s: None) == []
    prov = dem.export_map([plan], root=root, out=tmp_path / "maps")
    assert prov["missing"] == [] and prov["command"] == "drft dem map"
    ref = dem.load_reference(tmp_path)
    assert len(ref["map_runs"]) == 2 and set(ref["map_runs"]["bed_id"]) == {earth.key}
    frame = dem_map_frame(ref)
    assert set(SWEEP_UNITS) <= set(frame.columns)
    assert sorted(frame["angle_deg"]) == [30.0, 60.0]
    # 0.6 sqrt(a/g) is shorter than the classifier's rest window: no rest can be claimed.
    assert set(frame["outcome"]) <= {"ricochet", "unresolved"}
    assert frame["froude"].to_numpy() == pytest.approx(1.5 / math.sqrt(9.81 * dem.ImpactSpec(1, 30).radius))
    # Resumable: a second run finds both impacts and computes nothing.
    dates = sorted(p.stat().st_mtime for p in root.glob("impact-*/stage.json"))
    assert dem.run_map([plan], root=root, log=lambda s: None) == []
    assert sorted(p.stat().st_mtime for p in root.glob("impact-*/stage.json")) == dates


def test_map_plan_rejects_bad_input():
    with pytest.raises(drft.ParameterError, match="gravities = 'mars'"):
        dem.MapPlan(gravities=("mars",))
    with pytest.raises(drft.ParameterError, match="keep_every = 0"):
        dem.MapPlan(keep_every=0)


def test_export_reference_refuses_to_drop_bundled_runs_and_keeps_maps(tiny, tmp_path):
    root, bed, num, earth = tiny
    plan = dem.ReferencePlan(bed=bed, numerics=num, tensile=())
    out = tmp_path / "data"
    out.mkdir()
    pd.DataFrame({"run_id": ["impact-0123456789abcdef"]}).to_csv(out / "impact_runs.csv", index=False)
    (out / "maps").mkdir()
    (out / "maps" / "map_runs.csv").write_text("run_id\nimpact-x\n")
    with pytest.raises(dem.DemError, match="would drop 1 bundled runs"):
        dem.export_reference(plan, root=root, out=out)
    assert (out / "impact_runs.csv").read_text().startswith("run_id")  # untouched
    prov = dem.export_reference(plan, root=root, out=out, replace=True)
    assert "impact earth bennu-gamma 0.0 loc 0.3" in prov["missing"]
    # The tiny bed is too shallow for the plan's plates: listed with the reason, not fatal.
    assert any(m.startswith("plate earth") and "below the mobile bed" in m for m in prov["missing"])
    assert (out / "maps" / "map_runs.csv").read_text() == "run_id\nimpact-x\n"
    assert earth.key in set(pd.read_csv(out / "beds.csv")["bed_id"])
