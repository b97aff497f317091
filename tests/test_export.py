"""The DEM exporter and the stage cache, on a cache made without LAMMPS.

`fake_lammps` stands in for LAMMPS: the pipeline functions build their real records and
decks, and the stand-in writes the output files a deck would (a bed dump on a grid, a short
trajectory, a plate or tensile record), which the stages' own `finish` then reads. The
cache, the keys, the checksums and the exports are the real ones.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
import drft
from analysis.cli import main
from dem_reference import _cache
from dem_reference._export import AUDIT_COLUMNS, UNITS, audit_fields

BED = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
NUM = dem.Numerics()


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module", autouse=True)
def _bundle_unchanged():
    """The bundled data is byte for byte the same after every test here."""
    before = _digest(dem.DATA_DIR)
    yield
    assert _digest(dem.DATA_DIR) == before


def _local_dump(step: int, rows: list[str]) -> str:
    """A LAMMPS `dump local` snapshot (ids, distance, normal and tangential force per row)."""
    box = ["ITEM: BOX BOUNDS pp pp pp", "0 0.04", "0 0.3", "-1e-3 1e-3"]
    head = [
        "ITEM: TIMESTEP",
        str(step),
        "ITEM: NUMBER OF ENTRIES",
        str(len(rows)),
        *box,
        "ITEM: ENTRIES c1 c2 c3 c4 c5",
    ]
    return "\n".join([*head, *rows]) + "\n"


def _fake_outputs(deck: Path, salt: float) -> None:
    """The files LAMMPS would write for `deck` (SI, plausible, deterministic): a sound run
    (no energy gain, contacts kept, small overlaps) that passes the audit."""
    text = deck.read_text()
    head = text.splitlines()[0]
    folder = deck.parent
    h = int(hashlib.sha256(text.encode()).hexdigest()[:8], 16) / 16**8  # a number per deck
    (folder / "in.log").write_text("Step Temp\n100 0\n")
    touching = [f"{i} {i + 1} {2 * BED.r_max * 0.999:.17g} 0.5 0.1" for i in range(1, 40)]
    if "contacts_start.txt" in text:  # the audit's (and the arms diagnostics') records
        (folder / "contacts_start.txt").write_text(_local_dump(0, touching))
        (folder / "contacts_end.txt").write_text(_local_dump(400, touching[:-5]))
        mech = "0" if "driven" in text or "plate drag" in head or "tensile" in head else "1.0"
        (folder / "energy_start.txt").write_text(f"{mech} 500\n")
        (folder / "audit_end.txt").write_text(f"{0.9 if mech == '1.0' else 0} 0.01 500\n")
        if "energy.txt" in text:
            (folder / "energy.txt").write_text(
                "# step mech\n" + "".join(f"{k} {1.0 - k * 1e-4}\n" for k in range(10, 410, 10))
            )
            (folder / "pairs.dump").write_text(
                "".join(_local_dump(k, touching[:3]) for k in range(10, 410, 10))
            )
        if "energy_end.txt" in text:
            (folder / "energy_end.txt").write_text("0.4 2.5\n")
    if "impact" in head:
        steps = np.arange(1, 41)
        t = steps * 1e-3
        x = 0.01 + (1 + salt) * 0.5 * t
        z = 0.012 - 0.1 * t + 0.5 * t**2 + 1e-4 * h
        snap = np.column_stack([steps * 10, t, x, z, 0.5 + 0 * t, -0.1 + t, 0 * t])
        np.savetxt(folder / "snap.txt", snap, header="step t x z u w om")
        avg = np.column_stack([steps * 10, (t > 0.01) * 2.0, -0.01 + 0 * t, 0.02 + 0 * t, 0 * t])
        np.savetxt(folder / "avg.txt", avg, header="step nc fx fy om")
    elif "plate drag" in head:
        steps = np.arange(1, 41) * 50
        np.savetxt(
            folder / "plate.txt", np.column_stack([steps, -0.3 + 0 * steps, 0.1 + 0 * steps, steps * 1e-5])
        )
    elif "tensile" in head:
        steps = np.arange(1, 41) * 50
        force = np.where(steps < 1000, -0.01 + steps * 1e-5, -0.02)
        np.savetxt(folder / "tensile.txt", np.column_stack([steps, -force]))
        (folder / "contacts.txt").write_text("300\n280\n150\n")
    else:  # a bed: grains on a grid, touching, up to 50 mm
        r = BED.r_max
        xs = np.arange(r, BED.width - r, 2 * r)
        ys = np.arange(r, 0.05, 2 * r)
        gx, gy = np.meshgrid(xs, ys)
        n = gx.size
        rows = [
            f"{i + 1} 1 {r * (1 - 1e-4 * h)} 1e-5 {x} {y} 0 0"
            for i, (x, y) in enumerate(zip(gx.ravel(), gy.ravel(), strict=True))
        ]
        dump = [
            "ITEM: TIMESTEP",
            "0",
            "ITEM: NUMBER OF ATOMS",
            str(n),
            "ITEM: ATOMS id type radius mass x y vx vy",
        ]
        (folder / "bed.dump").write_text("\n".join([*dump, *rows]) + "\n")
        (folder / "hold.txt").write_text("# step vrms\n0 1e-6\n10 1e-6\n")
        (folder / "ke.txt").write_text("1e-15\n")
        (folder / "bed.data").write_text("fake data file\n")
        (folder / "bed.restart").write_bytes(b"\0fake restart" + bytes([int(255 * h)]))


@pytest.fixture
def fake_lammps(monkeypatch):
    """LAMMPS replaced by `_fake_outputs`; `state["salt"]` changes the trajectories made."""
    state = {"salt": 0.0, "runs": 0}

    def run_deck(deck, *, ranks=1, progress=None, poll_s=1.0, keep_fds=()):
        state["runs"] += 1
        _fake_outputs(Path(deck), state["salt"])

    monkeypatch.setattr(_cache, "run_deck", run_deck)
    return state


def _map_plan(angles=(30.0, 60.0)) -> dem.MapPlan:
    return dem.MapPlan(
        reference=dem.ReferencePlan(bed=BED, numerics=NUM, ranks=1),
        gravities=("earth",),
        speeds_earth=(1.5,),
        angles_deg=angles,
        locations=(0.3,),
        t_max=0.6,
        keep_every=1,
    )


def _cache_with(root: Path, plans) -> None:
    assert dem.run_map(plans, root=root, log=lambda s: None) == []


# ----------------------------------------------------------------------------- merging


def test_export_adds_the_cache_to_the_bundle_and_keeps_what_it_lacks(fake_lammps, tmp_path):
    first, second = tmp_path / "cache-a", tmp_path / "cache-b"
    out = tmp_path / "maps"
    _cache_with(first, [_map_plan((30.0, 60.0))])
    prov = dem.export_map([_map_plan((30.0, 60.0))], root=first, out=out)
    assert prov["missing"] == [] and len(prov["rows"]["map_runs"]["cache"]) == 2
    old = pd.read_csv(out / "map_runs.csv", dtype=str, keep_default_na=False)
    old_lines = (out / "map_runs.csv").read_text().splitlines()
    # Another machine's cache: the 60-degree impact again, and a new one at 45 degrees; its
    # 60-degree trajectory differs, so the run it shares with the bundle comes from it.
    fake_lammps["salt"] = 0.5
    plan = _map_plan((45.0, 60.0, 30.0))
    _cache_with(second, [_map_plan((45.0, 60.0))])
    prov = dem.export_map([plan], root=second, out=out)
    runs = pd.read_csv(out / "map_runs.csv")
    r30, r60 = old["run_id"]
    assert sorted(runs["angle_deg"]) == [30.0, 45.0, 60.0]
    assert prov["rows"]["map_runs"]["carried"] == [r30]
    assert set(prov["rows"]["map_runs"]["cache"]) == set(runs["run_id"]) - {r30}
    # The carried row is the bundle's line as it was; the shared one is the cache's.
    lines = (out / "map_runs.csv").read_text().splitlines()
    assert lines[0] == old_lines[0] and old_lines[1] in lines
    traj = pd.read_csv(out / "map_trajectories.csv")
    new60 = pd.read_csv(second / r60 / "trajectory.csv")
    np.testing.assert_allclose(traj.loc[traj["run_id"] == r60, "x"], new60["x"], rtol=1e-6)
    assert set(traj["run_id"]) == set(runs["run_id"])
    # The 30-degree task is the bundle's (carried), so nothing of the plan is missing.
    assert prov["missing"] == [] and len(prov["tasks"]) == 3
    assert prov["carried_from"][0]["command"] == "drft dem map"
    assert dem.verify_export(out, "maps") == []
    # replace: only the cache's runs, the previous files in a backup beside the folder.
    prov = dem.export_map([plan], root=second, out=out, replace=True)
    assert set(pd.read_csv(out / "map_runs.csv")["run_id"]) == set(prov["rows"]["map_runs"]["cache"])
    assert prov["replaced"]["dropped"] == {"map_runs": [r30]}
    backup = Path(prov["replaced"]["backup"])
    assert backup.parent == tmp_path and r30 in set(pd.read_csv(backup / "map_runs.csv")["run_id"])
    assert any(m.startswith("map earth gamma_s 0 v_earth 1.5 m/s angle 30 deg") for m in prov["missing"])


def _exported(fake_lammps, tmp_path, name="maps"):
    """A cache of the two-impact map plan and its export in `tmp_path / name`."""
    root = tmp_path / "cache"
    _cache_with(root, [_map_plan()])
    out = tmp_path / name
    dem.export_map([_map_plan()], root=root, out=out)
    return root, out


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if ".tmp" in p.name or p.name.endswith(".old"))


# ----------------------------------------------------------------------------- the target


def test_export_writes_only_its_files_and_refuses_other_folders(fake_lammps, tmp_path, capsys):
    root, out = _exported(fake_lammps, tmp_path)
    (out / "notes.txt").write_text("a user's file")
    dem.export_map([_map_plan()], root=root, out=out)
    assert (out / "notes.txt").read_text() == "a user's file"
    # A folder with other files and no export's provenance: refused, untouched.
    other = tmp_path / "other"
    other.mkdir()
    (other / "thesis.tex").write_text("x")
    with pytest.raises(drft.ParameterError, match=r"out = .*other.*no provenance.json"):
        dem.export_map([_map_plan()], root=root, out=other)
    assert [p.name for p in other.iterdir()] == ["thesis.tex"]
    # Another kind's export: the reference is not written into the maps folder, nor the
    # maps into the reference's or an arms folder.
    with pytest.raises(drft.ParameterError, match="this is a maps export"):
        dem.export_reference(dem.ReferencePlan(bed=BED, numerics=NUM, ranks=1), root=root, out=out)
    with pytest.raises(drft.ParameterError, match="this is a maps export"):
        dem.export_arms(dem.ArmPlan(bed=BED, numerics=NUM), root=root, out=out)
    # From the command line: one line, exit 2, nothing computed or written.
    before = _digest(other)
    assert main(["dem", "map", "--export-only", "--cache", str(root), "--out", str(other)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drft: error: --out = ") and len(err.strip().splitlines()) == 1
    assert _digest(other) == before and _leftovers(tmp_path) == []


def test_export_never_touches_the_cache(fake_lammps, tmp_path, monkeypatch):
    monkeypatch.setenv("DRFT_DEM_CACHE", str(tmp_path / "default-cache"))
    root, out = _exported(fake_lammps, tmp_path)
    before = _digest(root)
    for target, why in (
        (root, "outside the DEM stage cache"),
        (root / "inside", "outside the DEM stage cache"),
        (next(root.iterdir()), "outside the DEM stage cache"),
        (tmp_path, "does not contain the DEM stage cache"),
    ):
        with pytest.raises(drft.ParameterError, match=why):
            dem.export_map([_map_plan()], root=root, out=target)
    # Through a link to the cache, and the default cache ($DRFT_DEM_CACHE) too.
    (tmp_path / "link").symlink_to(root)
    with pytest.raises(drft.ParameterError, match="outside the DEM stage cache"):
        dem.export_map([_map_plan()], root=root, out=tmp_path / "link")
    with pytest.raises(drft.ParameterError, match="outside the DEM stage cache"):
        dem.export_map([_map_plan()], root=tmp_path / "elsewhere", out=tmp_path / "default-cache" / "x")
    assert _digest(root) == before and not (root / "inside").exists()


def test_export_into_the_current_folder_and_through_a_link(fake_lammps, tmp_path, monkeypatch):
    root = tmp_path / "cache"
    _cache_with(root, [_map_plan()])
    here = tmp_path / "here"
    here.mkdir()
    monkeypatch.chdir(here)
    prov = dem.export_map([_map_plan()], root=root, out=Path("."))
    assert sorted(p.name for p in here.iterdir()) == sorted([*prov["files"], "provenance.json"])
    # A link to an export: the files go to the folder it names; the link stays a link.
    real = tmp_path / "real"
    dem.export_map([_map_plan()], root=root, out=real)
    (tmp_path / "alias").symlink_to(real)
    dem.export_map([_map_plan()], root=root, out=tmp_path / "alias")
    assert (tmp_path / "alias").is_symlink() and dem.verify_export(real, "maps") == []
    (tmp_path / "dangling").symlink_to(tmp_path / "nothing")
    with pytest.raises(drft.ParameterError, match="symbolic link to nothing"):
        dem.export_map([_map_plan()], root=root, out=tmp_path / "dangling")
    # A table of the export that is a link is not replaced by a file.
    (real / "map_runs.csv").rename(real / "moved.csv")
    (real / "map_runs.csv").symlink_to(real / "moved.csv")
    with pytest.raises(drft.ParameterError, match="map_runs.csv"):
        dem.export_map([_map_plan()], root=root, out=real, replace=True)
    assert (real / "map_runs.csv").is_symlink()
    with pytest.raises(drft.ParameterError, match="existing file"):
        dem.export_map([_map_plan()], root=root, out=real / "moved.csv")
    assert _leftovers(tmp_path) == [] and not list(tmp_path.glob("*.old*"))


@pytest.mark.parametrize("damage", ["emptied", "header only", "deleted", "renamed ids", "binary", "edited"])
def test_a_damaged_export_is_refused_by_its_content(fake_lammps, tmp_path, capsys, damage):
    root, out = _exported(fake_lammps, tmp_path)
    f = out / "map_runs.csv"
    text = f.read_text()
    if damage == "emptied":
        f.write_text("")
    elif damage == "header only":
        f.write_text(text.splitlines()[0] + "\n")
    elif damage == "deleted":
        f.unlink()
    elif damage == "renamed ids":
        f.write_text(text.replace("impact-", "impact-0"))
    elif damage == "binary":
        f.write_bytes(bytes(range(256)) * 4)
    else:
        f.write_text(text.replace("earth", "mars", 1))
    before = _digest(out)
    with pytest.raises(
        drft.ParameterError, match=r"damaged: map_runs.csv (deleted|changed since its export)"
    ):
        dem.export_map([_map_plan()], root=root, out=out)
    assert main(["dem", "map", "--export-only", "--cache", str(root), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "--replace" in err
    assert _digest(out) == before
    # With replace: exported over, the damaged file kept in the backup.
    prov = dem.export_map([_map_plan()], root=root, out=out, replace=True)
    assert prov["replaced"]["damaged"] and dem.verify_export(out, "maps") == []
    backup = Path(prov["replaced"]["backup"])
    if damage != "deleted":
        assert hashlib.sha256((backup / "map_runs.csv").read_bytes()).hexdigest() == before["map_runs.csv"]


def _as_older(folder: Path) -> None:
    """The export in `folder` as exports were written before kinds and checksums."""
    prov = json.loads((folder / "provenance.json").read_text())
    for k in ("kind", "format", "files", "tasks", "rows", "cache_damaged", "unverified", "carried_from"):
        prov.pop(k, None)
    (folder / "provenance.json").write_text(json.dumps(prov, indent=2))


@pytest.mark.parametrize(
    "damage", ["emptied", "deleted", "renamed ids", "binary", "trajectories of another run"]
)
def test_a_damaged_export_from_before_checksums_is_refused(tmp_path, damage):
    """The bundle's own maps, as exported before provenance recorded checksums."""
    out = tmp_path / "maps"
    shutil.copytree(dem.MAP_DIR, out)
    _as_older(out)
    assert dem.verify_export(out, "maps") == []
    f = out / "map_runs.csv"
    if damage == "emptied":
        f.write_text("")
    elif damage == "deleted":
        f.unlink()
    elif damage == "renamed ids":
        f.write_text(f.read_text().replace("impact-", "impact-0", 1))
    elif damage == "binary":
        f.write_bytes(b"\x89PNG\r\n\x1a\n\0\0")
    else:
        runs = pd.read_csv(f)
        traj = pd.read_csv(out / "map_trajectories.csv")
        traj = traj[traj["run_id"] != runs["run_id"].iloc[0]]
        traj.to_csv(out / "map_trajectories.csv", index=False)
    problems = dem.verify_export(out, "maps")
    assert problems, damage
    with pytest.raises(drft.ParameterError, match="damaged: map_"):
        dem.export_map(root=tmp_path / "empty-cache", out=out)


def test_a_failed_export_leaves_the_target_as_it_was(fake_lammps, tmp_path, monkeypatch):
    root, out = _exported(fake_lammps, tmp_path)
    fake_lammps["salt"] = 1.0
    other = tmp_path / "cache-b"
    _cache_with(other, [_map_plan((45.0,))])
    before = _digest(out)
    from drft import _files

    real = _files.os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 3:  # the third file of the set
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(_files.os, "replace", flaky)
    with pytest.raises(dem.DemError, match="No space left on device; nothing was changed"):
        dem.export_map([_map_plan((45.0,))], root=other, out=out)
    monkeypatch.setattr(_files.os, "replace", real)
    assert _digest(out) == before and _leftovers(tmp_path) == []
    assert dem.verify_export(out, "maps") == []


# ----------------------------------------------------------------------------- the cache


def _impact_stage(root: Path) -> Path:
    return next(p for p in sorted(root.iterdir()) if p.name.startswith("impact-"))


@pytest.mark.parametrize(
    "damage, why",
    [
        ("angle", "stage.json parameters do not hash to the key"),
        ("another record", "stage.json is the record of impact-"),
        ("result", "stage.json seal"),
        ("truncated trajectory", "trajectory.csv checksum"),
        ("deleted trajectory", "trajectory.csv missing"),
    ],
)
def test_a_damaged_stage_is_missing_and_named(fake_lammps, tmp_path, damage, why):
    root = tmp_path / "cache"
    _cache_with(root, [_map_plan()])
    one, two = sorted(p for p in root.iterdir() if p.name.startswith("impact-"))
    record = json.loads((one / "stage.json").read_text())
    if damage == "angle":
        record["impact"]["angle_deg"] = 31.0
        (one / "stage.json").write_text(json.dumps(record))
    elif damage == "another record":
        shutil.copy(two / "stage.json", one / "stage.json")
    elif damage == "result":
        record["t_end"] = 99.0
        (one / "stage.json").write_text(json.dumps(record))
    elif damage == "truncated trajectory":
        text = (one / "trajectory.csv").read_text()
        (one / "trajectory.csv").write_text(text[: len(text) // 2])
    else:
        (one / "trajectory.csv").unlink()
    before = _digest(root)
    prov = dem.export_map([_map_plan()], root=root, out=tmp_path / "maps")
    assert len(prov["missing"]) == 1
    assert prov["missing"][0].endswith(f"({one.name} damaged: {why})") or why in prov["missing"][0]
    assert one.name in prov["missing"][0]
    assert set(pd.read_csv(tmp_path / "maps" / "map_runs.csv")["run_id"]) == {two.name}
    assert _digest(root) == before  # an export reads the cache and never changes it
    # Computing sets the damaged stage aside and redoes it.
    runs = fake_lammps["runs"]
    assert dem.run_map([_map_plan()], root=root, log=lambda s: None) == []
    assert fake_lammps["runs"] == runs + 1
    assert len(list(root.glob(f".{one.name}.corrupt-*"))) == 1
    assert dem.export_map([_map_plan()], root=root, out=tmp_path / "maps")["missing"] == []


def test_a_stage_from_before_checksums_is_read_as_unverified(fake_lammps, tmp_path):
    root = tmp_path / "cache"
    _cache_with(root, [_map_plan()])
    one = _impact_stage(root)
    record = json.loads((one / "stage.json").read_text())
    for k in ("hashed", "files", "seal"):
        record.pop(k)
    (one / "stage.json").write_text(json.dumps(record))
    prov = dem.export_map([_map_plan()], root=root, out=tmp_path / "maps")
    assert prov["missing"] == [] and prov["unverified"] == [one.name]
    # Its parameters are still checked against the key, its trajectory against its rows.
    text = (one / "trajectory.csv").read_text().splitlines()
    (one / "trajectory.csv").write_text("\n".join(text[:-3]) + "\n")
    prov = dem.export_map([_map_plan()], root=root, out=tmp_path / "fresh")
    assert prov["missing"] and f"{one.name} damaged: trajectory.csv has" in prov["missing"][0]
    # Into the previous export, the task is carried from it; the damage is still named.
    prov = dem.export_map([_map_plan()], root=root, out=tmp_path / "maps")
    assert prov["missing"] == [] and prov["rows"]["map_runs"]["carried"] == [one.name]
    assert f"{one.name} damaged: trajectory.csv has" in prov["cache_damaged"][0]
    record["impact"]["speed"] = 2.0
    (one / "stage.json").write_text(json.dumps(record))
    prov = dem.export_map([_map_plan()], root=root, out=tmp_path / "again")
    assert "parameters do not hash to the key" in prov["missing"][0]


def test_a_finished_stage_records_its_parameters_and_checksums(fake_lammps, tmp_path):
    root = tmp_path / "cache"
    _cache_with(root, [_map_plan()])
    for folder in root.iterdir():
        info = json.loads((folder / "stage.json").read_text())
        assert dem.stable_hash({k: info[k] for k in info["hashed"]}) == info["key"]
        assert set(info["files"]) == {p.name for p in folder.iterdir()} - {"stage.json"}
        assert _cache.check_stage(folder) == (info, None)
    # Keys do not depend on the new bookkeeping: the record hashed is what it always was.
    stage = dem.settle_bed(BED, NUM, g=9.81, root=root)
    assert set(stage.info["hashed"]) == {"bed", "numerics", "g", "deck_version"}


# ----------------------------------------------------------------------------- columns


def test_every_exported_column_has_its_unit(fake_lammps, tmp_path):
    root, out = _exported(fake_lammps, tmp_path)
    for csv in out.glob("*.csv"):
        units = json.loads(Path(f"{csv}.units.json").read_text())
        assert list(units) == list(pd.read_csv(csv, nrows=0).columns)
        assert all(units.values()), csv
    # Every column of the bundled tables has a unit for the exports to write.
    for csv in dem.DATA_DIR.rglob("*.csv"):
        assert set(pd.read_csv(csv, nrows=0).columns) <= set(UNITS), csv


def test_audit_columns_come_from_the_stage_or_the_audit_module(fake_lammps, tmp_path):
    own = {
        "audit": "energy",
        "audit_basis": "sampled",
        "energy_gain": 8.0,
        "contacts_kept": 0.1,
        "overlap_max": 0.01,
        "overlap_bound": 0.02,
    }
    assert audit_fields({"audit": own, "g": 9.81}, {"g": 9.81}, "impact") == own
    # A stage from before the audit: judged on its energy at release and at the end
    # (a rise of 2 release energies fails), or unaudited without a record.
    row = {"disc_mass": 2.0, "u0": 1.0, "w0": 0.0, "energy_start": 1.0, "energy_dissipated": -2.0}
    assert audit_fields({}, {**row, "contacts_start": 10, "contacts_end": 9}, "impact")["audit"] == "energy"
    assert audit_fields({}, {"g": 9.81}, "impact")["audit"] == "unaudited"
    root, out = _exported(fake_lammps, tmp_path)
    runs = pd.read_csv(out / "map_runs.csv")
    assert list(runs.columns[-len(AUDIT_COLUMNS) :]) == list(AUDIT_COLUMNS)  # as in the bundle
    assert set(runs["audit"]) == {"ok"} and set(runs["audit_basis"]) == {dem.TANGENTIAL_BASIS}
    # Rows from before the audit carried next to audited ones: their audit is filled from
    # what they recorded (here nothing: unaudited), never left blank (blank is not passing).
    legacy = tmp_path / "legacy"
    shutil.copytree(out, legacy)
    table = pd.read_csv(legacy / "map_runs.csv").drop(columns=list(AUDIT_COLUMNS))
    table.to_csv(legacy / "map_runs.csv", index=False)
    _as_older(legacy)
    assert dem.verify_export(legacy, "maps") == []
    other = tmp_path / "cache-b"
    _cache_with(other, [_map_plan((45.0,))])
    dem.export_map([_map_plan((45.0,))], root=other, out=legacy)
    merged = pd.read_csv(legacy / "map_runs.csv")
    carried = merged[merged["angle_deg"] != 45.0]
    assert (
        len(carried) == 2
        and set(carried["audit"]) == {"unaudited"}
        and set(carried["audit_basis"]) == {"none"}
    )
    assert not dem.audit_failed(merged).any()


def test_the_runs_tables_count_resumes_and_rows_from_before_them_count_none(fake_lammps, tmp_path):
    root, out = _exported(fake_lammps, tmp_path)
    runs = pd.read_csv(out / "map_runs.csv")
    # Fresh runs that never crashed: 0; the column with the run record's, before the audit's.
    assert list(runs["resumed"]) == [0, 0]
    assert list(runs.columns).index("resumed") < list(runs.columns).index(AUDIT_COLUMNS[0])
    assert json.loads((out / "map_runs.csv.units.json").read_text())["resumed"].startswith("- (times")
    # A table exported before the column: its carried rows are 0 (no run was resumed
    # before resumes existed), the new run's its own, in the same place.
    legacy = tmp_path / "legacy"
    shutil.copytree(out, legacy)
    pd.read_csv(legacy / "map_runs.csv").drop(columns=["resumed"]).to_csv(
        legacy / "map_runs.csv", index=False
    )
    _as_older(legacy)
    other = tmp_path / "cache-b"
    _cache_with(other, [_map_plan((45.0,))])
    dem.export_map([_map_plan((45.0,))], root=other, out=legacy)
    merged = pd.read_csv(legacy / "map_runs.csv")
    assert len(merged) == 3 and list(merged["resumed"]) == [0, 0, 0]
    assert list(merged.columns) == list(runs.columns)


# ----------------------------------------------------------------------------- the bundle


def test_the_bundle_is_an_intact_export_and_loads(tmp_path):
    for folder, kind in ((dem.DATA_DIR, "reference"), (dem.MAP_DIR, "maps"), (dem.ARMS_DIR, "arms")):
        assert dem.verify_export(folder, kind) == [], kind
    s = dem.reference_summary(dem.DATA_DIR, restitution_speeds=())
    assert s["impacts"] and s["arm_impacts"] and s["map_impacts"]


def test_an_incomplete_or_damaged_export_is_not_loaded(fake_lammps, tmp_path, monkeypatch):
    data = tmp_path / "data"
    shutil.copytree(dem.DATA_DIR, data, ignore=shutil.ignore_patterns("*trajectories.csv"))
    with pytest.raises(drft.ParameterError, match=r"--data = .*whole DEM reference export \(impact_traj"):
        dem.load_reference(data, parameter="--data")
    # An export with checksums: a table changed since is refused by its content.
    root, out = _exported(fake_lammps, tmp_path, "mine/maps")
    assert len(dem.load_reference(tmp_path / "mine")["map_runs"]) == 2
    (out / "map_trajectories.csv").write_text(
        (out / "map_trajectories.csv").read_text().replace("0.01", "0.02")
    )
    with pytest.raises(drft.ParameterError, match="map_trajectories.csv changed since its export"):
        dem.load_reference(tmp_path / "mine")
    # The bundle must hold all three exports (an install without arms/ is incomplete).
    from dem_reference import _reference

    bundle = tmp_path / "bundle"
    shutil.copytree(dem.DATA_DIR, bundle, ignore=shutil.ignore_patterns("arms"))
    monkeypatch.setattr(_reference, "DATA_DIR", bundle)
    with pytest.raises(drft.ParameterError, match="bundled DEM arms export"):
        dem.load_reference(bundle)


def _reference_plan() -> dem.ReferencePlan:
    return dem.ReferencePlan(
        bed=BED,
        numerics=NUM,
        ranks=1,
        t_max=0.3,
        bennu_gamma_s=(0.1,),
        locations=(0.3,),
        lengths=(),
        control_gravities=("earth", "bennu"),
        impactor_cohesion_control=(),
        plates=(("earth", 0.0, (2e-3,), (0.05,)),),
        tensile=(("earth", 1.0, 1e-4, 0.0),),
    )


def test_reference_export_merges_decks_and_derives_the_control_divergence(fake_lammps, tmp_path):
    plan = _reference_plan()
    root = tmp_path / "cache"
    assert (
        dem.run_reference(plan, root=root, log=lambda s: None, only=("bed", "control", "plate", "tensile"))
        == []
    )
    out = tmp_path / "data"
    prov = dem.export_reference(plan, root=root, out=out)
    runs = pd.read_csv(out / "impact_runs.csv")
    assert set(runs["arm"]) == {"null-control"} and len(pd.read_csv(out / "plate_runs.csv")) == 1
    assert len(pd.read_csv(out / "tensile_runs.csv")) == 1
    decks = sorted(p.name for p in (out / "decks").iterdir())
    assert len(decks) == len(prov["stages"]) and all(f"decks/{d}" in prov["files"] for d in decks)
    div = pd.read_csv(out / "control_divergence.csv")
    # Every member's fake trajectory is the same in scaled units: no divergence at all.
    assert set(div["gravity"]) == {"bennu"} and len(div) > 0
    # The paper's impacts from another cache: added; the controls, plates, tensile tests and
    # decks this cache lacks are carried, and the divergence still comes from the controls.
    other = tmp_path / "cache-b"
    assert dem.run_reference(plan, root=other, log=lambda s: None, only=("impact earth",)) == []
    prov = dem.export_reference(plan, root=other, out=out)
    runs = pd.read_csv(out / "impact_runs.csv")
    assert sorted(runs["arm"]) == ["null-control"] * 4 + ["paper"] * 2
    assert set(decks) <= {p.name for p in (out / "decks").iterdir()}
    assert pd.read_csv(out / "control_divergence.csv").equals(div)
    assert not [m for m in prov["missing"] if m.startswith(("control", "plate", "tensile", "impact earth"))]
    assert {m.split(" loc")[0] for m in prov["missing"]} == {
        "impact moon bennu-gamma 0.0",
        "impact moon bennu-gamma 0.1",
        "impact bennu bennu-gamma 0.0",
        "impact bennu bennu-gamma 0.1",
    }
    assert dem.verify_export(out, "reference") == []


def test_arms_export_keeps_a_row_per_series_and_one_trajectory_per_stage(fake_lammps, tmp_path):
    main_plan = dem.ArmPlan(
        bed=BED, numerics=NUM, locations=(0.3,), cells=(("A0", "moon", 0.0),), t_max=0.4, plates=()
    )
    # A series sharing the main series' stages (as Eramp shares A0 and A2).
    again = dem.ArmPlan(
        bed=BED,
        numerics=NUM,
        locations=(0.3,),
        cells=(("A0", "moon", 0.0),),
        t_max=0.4,
        plates=(),
        name="again",
    )
    root = tmp_path / "cache"
    assert dem.run_arms([main_plan, again], root=root, log=lambda s: None) == []
    out = tmp_path / "arms"
    prov = dem.export_arms([main_plan, again], root=root, out=out)
    runs = pd.read_csv(out / "arm_runs.csv")
    traj = pd.read_csv(out / "arm_trajectories.csv")
    assert len(runs) == 4 and runs["run_id"].nunique() == 2 and set(runs["series"]) == {"main", "again"}
    assert set(traj["run_id"]) == set(runs["run_id"]) and len(traj) == 2 * len(
        pd.read_csv(root / runs["run_id"][0] / "trajectory.csv")
    )
    assert prov["impacts"] == 4 and prov["missing"] == []
    # Exporting one series from an empty cache keeps both (the rows of the other series too).
    prov = dem.export_arms([main_plan], root=tmp_path / "empty", out=out)
    assert len(pd.read_csv(out / "arm_runs.csv")) == 4 and prov["missing"] == []
    assert sorted(prov["rows"]["arm_runs"]["carried"]) == sorted(
        f"{s}/{r}" for s, r in zip(runs["series"], runs["run_id"], strict=True)
    )


def test_write_files_is_all_or_nothing(tmp_path):
    from drft._files import write_files

    (tmp_path / "a.csv").write_text("old a")
    (tmp_path / "b.csv").write_text("old b")
    os_mode = (tmp_path / "b.csv").stat().st_mode

    def interrupted(p):
        raise KeyboardInterrupt

    items = [(tmp_path / "a.csv", lambda p: p.write_text("new a")), (tmp_path / "new" / "c.csv", interrupted)]
    with pytest.raises(KeyboardInterrupt):
        write_files(items, remove=[tmp_path / "b.csv"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.csv"]
    assert (tmp_path / "a.csv").read_text() == "old a" and (tmp_path / "b.csv").read_text() == "old b"
    write_files(items[:1], remove=[tmp_path / "b.csv"])
    assert (
        sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]
        and (tmp_path / "a.csv").read_text() == "new a"
    )
    assert (tmp_path / "a.csv").stat().st_mode == os_mode


def test_no_cache_folder_is_made_in_a_home_that_does_not_exist(fake_lammps, tmp_path, monkeypatch):
    monkeypatch.delenv("DRFT_DEM_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "nobody"))
    with pytest.raises(dem.DemError, match="home folder .*nobody does not exist; set DRFT_DEM_CACHE"):
        dem.settle_bed(BED, NUM, g=9.81)
    assert not (tmp_path / "nobody").exists()


def test_replace_from_the_command_line_says_what_it_dropped(fake_lammps, tmp_path, capsys):
    root, out = _exported(fake_lammps, tmp_path)
    empty = tmp_path / "empty-cache"
    assert main(["dem", "map", "--export-only", "--cache", str(empty), "--out", str(out)]) == 0
    assert "0 rows from the cache, 2 carried over" in capsys.readouterr().out
    assert len(pd.read_csv(out / "map_runs.csv")) == 2
    assert main(["dem", "map", "--export-only", "--replace", "--cache", str(empty), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "--replace: dropped 2 rows the cache lacks" in text and "replaced-" in text
    assert len(pd.read_csv(out / "map_runs.csv")) == 0  # its header kept
    backup = next(tmp_path.glob("maps.replaced-*"))
    assert len(pd.read_csv(backup / "map_runs.csv")) == 2 and not empty.exists()


def test_the_reference_plan_prices_what_neither_cache_nor_bundle_holds(tmp_path, capsys):
    # `--plan` reads stage records through the cache module (a regression of the split).
    assert main(["dem", "reference", "--plan", "--cache", str(tmp_path / "cache")]) == 0
    out = capsys.readouterr().out
    assert "total: " in out and " 0 cached" in out
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("bad", ["/proc/drft/x", "FILE/x", "LONG"])
def test_an_unwritable_target_is_refused_before_anything_runs(tmp_path, capsys, bad):
    (tmp_path / "FILE").write_text("x")
    out = {"FILE/x": str(tmp_path / "FILE" / "x"), "LONG": str(tmp_path / ("x" * 300))}.get(bad, bad)
    assert main(["dem", "map", "--export-only", "--cache", str(tmp_path / "cache"), "--out", out]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("drft: error: --out = ") and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE"]


def test_rows_deleted_from_an_older_arms_export_are_found_by_its_counts(tmp_path):
    out = tmp_path / "arms"
    shutil.copytree(dem.ARMS_DIR, out)
    _as_older(out)
    runs = pd.read_csv(out / "arm_runs.csv", dtype=str, keep_default_na=False)
    gone = runs["run_id"].iloc[-1]
    kept = runs[runs["run_id"] != gone]  # every series' row of that stage
    kept.to_csv(out / "arm_runs.csv", index=False)
    traj = pd.read_csv(out / "arm_trajectories.csv", dtype=str, keep_default_na=False)
    traj[traj["run_id"] != gone].to_csv(out / "arm_trajectories.csv", index=False)
    problems = dem.verify_export(out, "arms")
    assert problems == [f"arm_runs.csv has {len(kept)} rows where its provenance.json records {len(runs)}"]


def test_a_task_recomputed_by_a_later_deck_replaces_its_earlier_run(fake_lammps, tmp_path, monkeypatch):
    from dem_reference import _decks

    plan = _reference_plan()
    out = tmp_path / "data"
    assert dem.run_reference(plan, root=tmp_path / "a", log=lambda s: None, only=("impact earth",)) == []
    dem.export_reference(plan, root=tmp_path / "a", out=out)
    before = pd.read_csv(out / "impact_runs.csv")
    assert len(before) == 2 and set(before["deck"]) == {_decks.DECK_VERSION}
    # The same tasks under the next deck version: new stage keys, so new run ids.
    monkeypatch.setattr(_decks, "DECK_VERSION", _decks.DECK_VERSION + 1)
    assert dem.run_reference(plan, root=tmp_path / "b", log=lambda s: None, only=("impact earth",)) == []
    prov = dem.export_reference(plan, root=tmp_path / "b", out=out)
    after = pd.read_csv(out / "impact_runs.csv")
    # One run per task, the later deck's; the earlier runs are named in the provenance only.
    assert len(after) == 2 and set(after["deck"]) == {_decks.DECK_VERSION}
    assert not set(after["run_id"]) & set(before["run_id"])
    assert prov["superseded"] == {"impact_runs": sorted(before["run_id"])}
    assert set(pd.read_csv(out / "impact_trajectories.csv")["run_id"]) == set(after["run_id"])
    # Both decks' beds stay (a carried run may still stand on an earlier bed).
    assert set(pd.read_csv(out / "beds.csv")["deck"]) == {_decks.DECK_VERSION - 1, _decks.DECK_VERSION}
    assert dem.verify_export(out, "reference") == []
