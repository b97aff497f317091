"""Bundled bed states: a finished bed restored into a cache that lacks it, never recomputed,
and used only if it passes the check a cached stage passes."""

import io
import tarfile

import pytest

import dem_reference as dem
from dem_reference import _states
from dem_reference._cache import StageMissing, lookup_only
from drft import ParameterError

pytestmark = [pytest.mark.dem, pytest.mark.bundled_states]


def _no_lammps(*args, **kwargs):
    raise AssertionError("a bundled state was recomputed")


def test_a_bundled_bed_is_restored_whole_and_checked(tiny_earth_bed, tmp_path, monkeypatch):
    bed, num, stage = tiny_earth_bed
    states = tmp_path / "states"
    archive = dem.bundle_state(stage.path, states)
    assert archive.name == f"{stage.path.name}.tar.gz" and dem.bundled_states(states) == [stage.path.name]
    # Packing is deterministic: the same stage gives the same bytes.
    first = archive.read_bytes()
    assert dem.bundle_state(stage.path, states).read_bytes() == first

    monkeypatch.setattr(_states, "STATES_DIR", states)
    monkeypatch.setattr("dem_reference._cache.run_deck", _no_lammps)
    root = tmp_path / "fresh-cache"
    got = dem.settle_bed(bed, num, g=9.81, root=root)
    assert got.path == root / stage.path.name and got.info == stage.info
    for name in stage.info["files"]:
        assert (got.path / name).read_bytes() == (stage.path / name).read_bytes()
    # Nothing of the unpacking is left beside it.
    assert sorted(p.name for p in root.iterdir()) == [stage.path.name]
    # A look-up (an export) restores nothing and leaves the cache as it is; a plan's pricing
    # restores the bed into a folder of its own (a run would restore it; what follows reads
    # its files), never into the cache.
    other, aside = tmp_path / "export-cache", tmp_path / "pricing"
    with lookup_only(), pytest.raises(StageMissing):
        dem.settle_bed(bed, num, g=9.81, root=other)
    with lookup_only(bundled_states=aside):
        found = dem.settle_bed(bed, num, g=9.81, root=other)
    assert found.info == stage.info and found.path == aside / stage.path.name and not other.exists()
    monkeypatch.setattr(_states, "STATES_DIR", tmp_path / "no-states")
    with lookup_only(bundled_states=tmp_path / "pricing-2"), pytest.raises(StageMissing):
        dem.settle_bed(bed, num, g=9.81, root=other)


def test_a_damaged_state_is_discarded(tiny_earth_bed, tmp_path):
    bed, num, stage = tiny_earth_bed
    states = tmp_path / "states"
    archive = dem.bundle_state(stage.path, states)
    with tarfile.open(archive, "r:gz") as tar:
        members = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    members["bed.data"] = members["bed.data"].replace(b"Atoms", b"Atomz", 1)
    with tarfile.open(archive, "w:gz") as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    record = {k: stage.info[k] for k in stage.info["hashed"]}
    root = tmp_path / "cache"
    root.mkdir()
    assert _states.restore_state(stage.kind, stage.key, root, record, states) is None
    assert list(root.iterdir()) == []


def test_only_sound_bed_stages_are_bundled(tiny_earth_bed, tmp_path):
    stage = tiny_earth_bed[2]
    fake = tmp_path / f"impact-{stage.key}"
    fake.mkdir()
    with pytest.raises(ParameterError, match="stage"):
        dem.bundle_state(fake, tmp_path)
    missing = tmp_path / f"relax-{stage.key}"
    with pytest.raises(ParameterError, match="finished stage folder"):
        dem.bundle_state(missing, tmp_path)


def test_the_command_bundles_named_beds_and_refuses_anything_else(tiny_earth_bed, tmp_path, capsys):
    from analysis.cli import main

    stage = tiny_earth_bed[2]
    out = tmp_path / "states"
    argv = ["dem", "bundle-beds", stage.path.name, "--cache", str(stage.path.parent), "--out", str(out)]
    assert main(argv) == 0
    assert dem.bundled_states(out) == [stage.path.name]
    assert f"bundled {stage.path.name}" in capsys.readouterr().out
    bad = f"impact-{stage.key}"
    assert main([*argv[:2], bad, *argv[3:]]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "stage" in err and bad in err and "settle" in err


def test_the_bundled_states_are_sound(tmp_path):
    """Every state bundled with the package restores whole and passes the stage check (its
    parameters hash to its key, its seal, every file's sha256), so a fresh cache can use it."""
    from dem_reference._cache import check_stage

    names = dem.bundled_states()
    assert names and all(n.split("-", 1)[0] in _states.BED_KINDS for n in names)
    for name in names:
        kind, key = name.split("-", 1)
        info, problem = check_stage_from_archive(name, tmp_path)
        assert problem is None, (name, problem)
        got, record = _states.restore_state(
            kind, key, tmp_path / "cache", {k: info[k] for k in info["hashed"]}
        )
        assert got == tmp_path / "cache" / name and record == info
        assert check_stage(got)[1] is None


def check_stage_from_archive(name, tmp_path):
    from dem_reference._cache import check_stage

    folder = tmp_path / "unpacked" / name
    folder.mkdir(parents=True)
    with tarfile.open(_states.STATES_DIR / f"{name}.tar.gz", "r:gz") as tar:
        for m in tar.getmembers():
            assert m.isfile() and "/" not in m.name
            (folder / m.name).write_bytes(tar.extractfile(m).read())
    return check_stage(folder)
