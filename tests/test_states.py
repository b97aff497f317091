"""Bundled bed states: a finished bed restored into a cache that lacks it, never recomputed,
and used only if it passes the check a cached stage passes."""

import io
import tarfile

import pytest

import dem_reference as dem
from dem_reference import _states
from dem_reference._cache import StageMissing, lookup_only
from drft import ParameterError

pytestmark = pytest.mark.dem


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
    # finds the bed from its bundled record (a run would restore it), writing nothing.
    other = tmp_path / "export-cache"
    with lookup_only(), pytest.raises(StageMissing):
        dem.settle_bed(bed, num, g=9.81, root=other)
    with lookup_only(bundled_states=True):
        assert dem.settle_bed(bed, num, g=9.81, root=other).info == stage.info
    assert not other.exists()
    monkeypatch.setattr(_states, "STATES_DIR", tmp_path / "no-states")
    with lookup_only(bundled_states=True), pytest.raises(StageMissing):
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
    # A plan reads only the record, which is intact here; a record edited by hand breaks
    # its seal and is refused there too.
    assert _states.peek_state(stage.kind, stage.key, record, states) == stage.info
    edited = members["stage.json"].replace(b'"wall_s": ', b'"wall_s": 1', 1)
    assert edited != members["stage.json"]
    broken = tmp_path / "broken"
    broken.mkdir()
    with tarfile.open(broken / archive.name, "w:gz") as tar:
        info = tarfile.TarInfo("stage.json")
        info.size = len(edited)
        tar.addfile(info, io.BytesIO(edited))
    assert _states.peek_state(stage.kind, stage.key, record, broken) is None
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
