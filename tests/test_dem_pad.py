"""The rigid flat pad of the DEM (issue 24 item 6): its geometry, its plan and cost, and a
tiny-bed impact that conserves the clump's rigidity, integrates the rectangle's mass and
inertia, passes its audit and exports."""

import json
import math

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
from dem_reference._cost import price_tasks
from drft import ParameterError
from drft._presets import GRAVITY, IMPACTOR_RADIUS

A = IMPACTOR_RADIUS


def test_the_clump_fills_the_rectangle_to_its_rounded_corners():
    shape = dem.PadShape()
    r = shape.member_radius(A)
    m = shape.members(A)
    # Its members reach the rectangle's four sides exactly: width 2a, thickness a/2.
    assert m[:, 0].min() - r == pytest.approx(-A, rel=1e-12)
    assert m[:, 0].max() + r == pytest.approx(A, rel=1e-12)
    assert m[:, 1].min() - r == pytest.approx(-A / 4, rel=1e-12)
    assert m[:, 1].max() + r == pytest.approx(A / 4, rel=1e-12)
    # Symmetric about the centre: equal member masses put the centre of mass there.
    assert np.abs(m.mean(axis=0)).max() < 1e-15
    # Neighbours overlap (spacing half a radius): the faces are flat to 3.2 % of r_p.
    out = shape.outline(A)
    assert out["member_spacing"] <= 0.5 * r + 1e-15
    assert out["scallop_depth"] == pytest.approx(r - math.sqrt(r**2 - out["member_spacing"] ** 2 / 4))
    assert out["scallop_depth"] / r < 0.032
    # The corners' rounding takes (4 - pi) r_p^2 from w h: 1.3 % of the area.
    assert out["corner_area"] / out["area"] == pytest.approx((4 - math.pi) / 64, rel=1e-12)


def test_the_pads_mass_and_inertia_are_the_rectangles_at_the_discs_density():
    bed, shape = dem.BedSpec(), dem.PadShape()
    w, h = 2 * A, A / 2
    m = 2600.0 * bed.length * w * h
    assert shape.mass(bed, A) == pytest.approx(m, rel=1e-15)
    assert shape.inertia(bed, A) == pytest.approx(m * (w**2 + h**2) / 12, rel=1e-15)
    # The disc's density: w h = a^2 against pi a^2, so 1/pi of the disc's mass.
    assert shape.mass(bed, A) / bed.disc_mass(A) == pytest.approx(1 / math.pi, rel=1e-12)


@pytest.mark.parametrize(("field", "value"), [("thickness", 0.0), ("rows", 0), ("spacing", 2.0)])
def test_a_pad_shape_out_of_range_names_its_parameter(field, value):
    with pytest.raises(ParameterError, match=field):
        dem.PadShape(**{field: value})


def test_the_pad_plan_is_sixteen_impacts_on_the_references_earth_bed():
    tasks = dem.pad_tasks()
    assert [label for label, _ in tasks][:2] == ["bed earth", "pad earth angle 20 loc 0.05"]
    impacts = [c for label, c in tasks if label.startswith("pad")]
    assert len(impacts) == 16
    bed = tasks[0][1]
    ref = dem.REFERENCE_PLAN
    # The reference's poured bed: same spec and numerics; its own MPI ranks (not in a key).
    assert bed.fn is dem.settle_bed and bed.args[0] == ref.bed
    assert bed.args[1] == ref.numerics and (bed.ranks, ref.ranks) == (1, 2)
    specs = [c.args[2] for c in impacts]
    assert {s.angle_deg for s in specs} == {20.0, 45.0}
    assert sorted({s.location for s in specs}) == list(dem.ARM_PLAN.locations)
    # Fr 5.5 with a the pad's half-width: the disc's speed at Earth.
    v = 5.5 * math.sqrt(GRAVITY["earth"] * A)
    assert all(s.speed == pytest.approx(v, rel=1e-12) and s.radius == A for s in specs)
    assert all(c.parent is bed and c.kwargs["shape"] == dem.PadShape() for c in impacts)


def test_a_pad_impact_costs_its_members_as_grains(tmp_path):
    ((label, pad),) = dem.pad_tasks(only=("pad earth angle 20 loc 0.3",))
    disc = dem.StageCall(pad.fn, pad.parent, pad.args, {"diagnostics": True})
    price = price_tasks([(label, pad), ("disc", disc)], root=tmp_path)["core_hours"]
    bed = price_tasks([("bed", pad.parent)], root=tmp_path)["core_hours"].iloc[0]
    assert bed > 0
    # The same impact on the same bed (priced once, with the first): the pad's price is
    # its atoms' (1200 grains and 58 members) over the disc's (1200 and 1).
    assert (price.iloc[0] - bed) / price.iloc[1] == pytest.approx((1200 + 58) / 1201, rel=1e-12)


@pytest.fixture(scope="module")
def tiny_pad(tmp_path_factory):
    root = tmp_path_factory.mktemp("pad-cache")
    bed = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
    # Fr 1.1 (0.3 m/s), as the disc audit's tiny-bed impact: at Fr 5.5 a 40 mm bed of 120
    # grains is thrown out of its crater (contacts kept < 25 %), not audited as an impact.
    plan = dem.PadPlan(bed=bed, froude=1.1, angles_deg=(30.0,), locations=(0.3,), t_max=2.0, name="tiny")
    assert dem.run_pad(plan, root=root, log=lambda s: None) == []
    (_, bed_call), (_, call) = dem.pad_tasks(plan)
    from dem_reference._graph import run_serial

    imp = run_serial(call, {}, root)
    return root, plan, imp


@pytest.mark.dem
@pytest.mark.slow
def test_a_tiny_bed_pad_impact_is_rigid_and_passes_its_audit(tiny_pad):
    _, plan, imp = tiny_pad
    a = imp.info["audit"]
    assert a["audit"] == "ok" and a["audit_basis"] == dem.TANGENTIAL_BASIS
    # The body's energy (ke/rigid, erotate/rigid, weight) with the grains' and the contacts':
    # it never rises beyond round-off.
    assert a["energy_gain"] < 1e-5
    assert a["contacts_kept"] >= 0.25 and 0 < a["overlap_max"] < 0.1
    pad = imp.info["pad"]
    # Rigid: the first and last member keep their distance (13.4 mm) to 1e-9.
    assert pad["member_distance"] == pytest.approx(math.hypot(1.75 * A, 0.25 * A), rel=1e-12)
    assert pad["clump_strain"] < 1e-9
    # What LAMMPS integrates is the rectangle (the infile), not the members' union, whose
    # own inertia would be 20 % low: 2 KE / v^2 and 2 E_rot / omega^2 at the run's largest.
    shape, bed = plan.shape, plan.bed
    assert pad["mass_integrated"] == pytest.approx(shape.mass(bed, A), rel=1e-9)
    assert pad["omega_max"] > 1.0  # it turned, so the inertia is measured
    assert pad["inertia_integrated"] == pytest.approx(shape.inertia(bed, A), rel=1e-9)
    traj = pd.read_csv(imp.path / "trajectory.csv")
    # Released flat, without spin, at least the gap above the surface with its bottom face.
    assert traj["phi"].iloc[0] == 0.0 and traj["omega"].iloc[0] == 0.0
    assert traj["z"].iloc[0] >= A / 4 + dem.ImpactSpec(speed=1.0, angle_deg=30.0).release_gap - 1e-12
    assert traj["z"].min() < traj["z"].iloc[0]  # it reached the bed


@pytest.mark.dem
@pytest.mark.slow
def test_the_pad_export_has_the_audit_columns_and_the_trajectory(tiny_pad, tmp_path):
    root, plan, imp = tiny_pad
    out = tmp_path / "pad"
    prov = dem.export_pad(plan, root=root, out=out)
    assert prov["missing"] == [] and prov["kind"] == "pad"
    runs = pd.read_csv(out / "pad_runs.csv")
    assert list(runs.columns[-len(dem.AUDIT_COLUMNS) :]) == list(dem.AUDIT_COLUMNS)
    row = runs.iloc[0]
    assert row["run_id"] == f"impact-{imp.key}" and row["audit"] == "ok" and row["series"] == "tiny"
    assert row["pad_mass"] == pytest.approx(plan.shape.mass(plan.bed, A), rel=1e-8)
    traj = pd.read_csv(out / "pad_trajectories.csv")
    assert len(traj) == imp.info["rows"] and set(traj["run_id"]) == {row["run_id"]}
    units = json.loads((out / "pad_trajectories.csv.units.json").read_text())
    assert "pad's centre of mass" in units["z"]
    # Exported twice: the same files (an export adds nothing it already holds).
    again = dem.export_pad(plan, root=root, out=out)
    assert again["files"] == prov["files"]


def test_drft_dem_pad_plans_and_exports_without_computing(tmp_path, capsys):
    from analysis.cli import main

    cache = tmp_path / "cache"
    cache.mkdir()
    assert main(["dem", "pad", "--plan", "--cache", str(cache)]) == 0
    text = capsys.readouterr().out
    # The bundle holds the 16 pad impacts: only the bed is left to price.
    assert "total: 17 tasks, 0 cached, 16 bundled" in text
    assert text.count(" bundled\n") == 16
    assert not any(cache.iterdir())  # a plan computes and writes nothing
    out = tmp_path / "pad"
    assert main(["dem", "pad", "--export-only", "--cache", str(cache), "--out", str(out)]) == 0
    assert "16 pad impacts missing" in capsys.readouterr().out
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["kind"] == "pad" and len(prov["missing"]) == 16
    # A folder that holds another file is refused in one line, exit 2.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("x")
    assert main(["dem", "pad", "--export-only", "--cache", str(cache), "--out", str(tmp_path / "other")]) == 2
    assert "--out" in capsys.readouterr().err


@pytest.mark.dem
@pytest.mark.slow
def test_a_data_folder_with_a_pad_export_loads_it_and_refuses_it_damaged(tiny_pad, tmp_path):
    root, plan, imp = tiny_pad
    data = tmp_path / "data"
    dem.export_pad(plan, root=root, out=data / "pad")
    ref = dem.load_reference(data)
    assert list(ref["pad_runs"]["run_id"]) == [f"impact-{imp.key}"]
    assert ref["pad_provenance"]["kind"] == "pad"
    runs = data / "pad" / "pad_runs.csv"
    runs.write_text(runs.read_text().replace(",ok,", ",energy,"))
    with pytest.raises(ParameterError, match="pad_runs.csv changed since its export"):
        dem.load_reference(data)


def test_the_pad_plan_does_not_price_what_the_bundle_holds(tmp_path, capsys, monkeypatch):
    from analysis.cli import main

    real = dem.load_reference
    label = "pad earth angle 45 loc 0.8"

    def bundled(data_dir, **kw):
        ref = real(data_dir, **kw)
        return {**ref, "pad_provenance": {"tasks": {label: ["pad_runs", "impact-x"]}}}

    monkeypatch.setattr(dem, "load_reference", bundled)
    assert main(["dem", "pad", "--plan", "--cache", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "17 tasks, 0 cached, 1 bundled" in text
    row = next(line for line in text.splitlines() if line.strip().startswith(label))
    assert "bundled" in row
