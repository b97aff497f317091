"""An impact that crashes on LAMMPS's Mindlin singularity is rerun with checkpoints and
resumed from the newest one: the crash is injected around the real runs (`run_deck`)."""

import math

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
from dem_reference import _cache, _impact
from dem_reference._audit_deck import _audit_stride
from dem_reference._export import release_deck

#: LAMMPS's message for a NaN position (as `run_deck` words it), the crash that is resumed.
NAN = "LAMMPS run in.lammps failed (exit 1): ERROR on proc 0: Non-numeric atom coords - simulation unstable"
SPEC = dem.ImpactSpec(speed=0.3, angle_deg=30.0, location=0.3, t_max=3.0)


@pytest.fixture(scope="module")
def tiny_earth(seeded_cache, tiny_earth_bed):
    return tiny_earth_bed[0], tiny_earth_bed[2]


def _steps(path):
    return np.loadtxt(path, ndmin=2, comments="#")[:, 0].astype(int)


@pytest.mark.dem
@pytest.mark.slow
@pytest.mark.parametrize("opts", [{}, {"keep_history": False, "diagnostics": True}], ids=["plain", "arms"])
def test_a_crashed_impact_is_resumed_with_its_trajectory_and_audit_whole(
    tiny_earth, seeded_cache, tmp_path, monkeypatch, opts
):
    bed, earth = tiny_earth
    root = seeded_cache(tmp_path / "cache")
    real = _cache.run_deck
    decks, straight = [], {}

    def crashing(deck, **kw):
        decks.append(deck.read_text())
        real(deck, **kw)
        if len(decks) == 2:  # the rerun with checkpoints went to the end: keep its outputs
            snap = np.loadtxt(deck.parent / "snap.txt", ndmin=2)
            straight["snap"] = snap
            straight["force"] = float((deck.parent / "audit_end.txt").read_text().split()[1])
            if opts:
                straight["disc"] = float((deck.parent / "energy_end.txt").read_text().split()[1])
            # The newest checkpoint cut short (as by a crash while it was written): the
            # resume starts from the one before, a longer stretch to compare.
            every = int(np.diff(np.unique(snap[:, 0]))[0])
            k = math.lcm(_impact.CHECKPOINT_OUTPUTS * every, _audit_stride(dem.Numerics()))
            count = int(snap[-1, 0]) // k
            newest = deck.parent / ("ck.a" if count % 2 else "ck.b")
            newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
            straight["start"] = (count - 1) * k
        if len(decks) <= 2:
            raise dem.DemError(NAN)

    monkeypatch.setattr(_cache, "run_deck", crashing)
    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root, **opts)
    first, again, resumed = decks
    assert "\nrestart " not in first and "\nrestart " in again and "ck.a ck.b" in again
    # The rerun is the first run with its checkpoints (and their force record) added.
    assert [
        ln for ln in again.splitlines() if not ln.startswith(("restart ", "fix ckmax "))
    ] == first.splitlines()
    # The resume reads the checkpoint, creates nothing, records no second release state
    # and runs to the first run's end step.
    assert "read_restart ck." in resumed and "create_atoms" not in resumed
    assert "contacts_start" not in resumed and "reset_timestep" not in resumed
    end = int(first.split("\nrun ")[-1].split()[0])
    assert f"\nrun {end} upto\n" in resumed
    info = imp.info
    assert info["attempts"] == 3 and len(info["attempt_errors"]) == 2
    assert all("Non-numeric atom coords" in e for e in info["attempt_errors"])
    (step,) = info["resumed_at"]
    assert step == straight["start"] > 0
    assert (imp.path / "attempt-1" / "in.lammps").read_text() == first
    # The deck the bundle keeps is the one that ran from the release (the checkpointed
    # rerun), not the resume, which reads checkpoints the finished stage no longer has.
    assert release_deck(imp.path).read_text() == again
    assert not (imp.path / "ck.a").exists() and not (imp.path / "ck.b").exists()

    # The outputs are whole and in step order: one row per output interval, the
    # checkpoint's step once, the time continuous across the resume.
    snap = np.loadtxt(imp.path / "snap.txt", ndmin=2)
    every = int(snap[1, 0] - snap[0, 0])
    assert (np.diff(snap[:, 0]) == every).all() and snap[0, 0] < step < snap[-1, 0]
    assert step % (_impact.CHECKPOINT_OUTPUTS * every) == 0
    # The restart keeps the time: t = step dt on both sides (to the 10 digits printed).
    assert snap[:, 1] == pytest.approx(snap[:, 0] * info["dt"], rel=1e-9, abs=1e-15)
    traj = pd.read_csv(imp.path / "trajectory.csv")
    assert len(traj) == len(snap) == info["rows"]  # snap.txt opens with step 0
    for name in ("avg.txt", "energy.txt"):
        steps = _steps(imp.path / name)
        assert (np.diff(steps) == every).all() and steps[-1] == snap[-1, 0], name

    # Up to the checkpoint the rows are the straight run's. After it the resumed run starts
    # within rounding of it (measured 4e-13 m, 6e-11 a, one output on) and the difference
    # grows as contacts make and break (measured 1e-8 to 1e-5 a a dozen outputs on): the
    # restart's reneighbouring is a perturbation at the level of rounding.
    ref = straight["snap"]
    ref = ref[np.unique(ref[:, 0], return_index=True)[1]]  # the first run prints step 0 twice
    n = int(np.searchsorted(snap[:, 0], step, side="right"))
    assert np.array_equal(snap[:n], ref[:n])
    m = min(len(snap), len(ref))
    assert m - n >= _impact.CHECKPOINT_OUTPUTS
    dev = np.abs(snap[n:m, 2:4] - ref[n:m, 2:4]).max(axis=1) / SPEC.radius
    assert dev[0] < 1e-9 and dev.max() < 1e-3

    # The audit passes with the energy sampled at every output step across the resume.
    audit = info["audit"]
    assert audit["audit"] == "ok" and audit["energy_gain"] < 1e-5
    total = np.loadtxt(imp.path / "energy_total.txt")
    assert np.array_equal(total[:, 0].astype(int), _steps(imp.path / "energy.txt"))
    assert (total[:, 0] > step).any() and (total[:, 0] < step).any()
    # The largest forces are the whole run's: the impact's peak comes before the
    # checkpoint, so the resumed run alone would miss it.
    f_max = float((imp.path / "audit_end.txt").read_text().split()[1])
    assert f_max == pytest.approx(straight["force"], rel=1e-9)
    if opts:
        assert info["disc_force_peak"] == pytest.approx(straight["disc"], rel=1e-9)
        assert info["contacts_start"] > 0 and np.isfinite(info["energy_dissipated"])


@pytest.mark.dem
@pytest.mark.slow
def test_a_crash_of_another_kind_is_not_retried(tiny_earth, seeded_cache, tmp_path, monkeypatch):
    bed, earth = tiny_earth
    root = seeded_cache(tmp_path / "cache")
    decks = []

    def lost(deck, **kw):
        decks.append(deck.read_text())
        raise dem.DemError(
            "LAMMPS run in.lammps failed (exit 1): ERROR: Lost atoms: original 121 current 120"
        )

    monkeypatch.setattr(_cache, "run_deck", lost)
    with pytest.raises(dem.DemError, match="Lost atoms"):
        dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    assert len(decks) == 1
    (failed,) = root.glob(".impact-*.failed")
    assert (failed / "in.lammps").read_text() == decks[0] and not (failed / "attempt-1").exists()


@pytest.mark.dem
@pytest.mark.slow
def test_too_many_crashes_fail_the_stage_with_the_last_error(tiny_earth, seeded_cache, tmp_path, monkeypatch):
    bed, earth = tiny_earth
    root = seeded_cache(tmp_path / "cache")
    real = _cache.run_deck
    decks = []

    def crashing(deck, **kw):
        decks.append(deck.read_text())
        if len(decks) > 1:  # the first run's outputs are not needed here
            real(deck, **kw)
        raise dem.DemError(f"{NAN} (attempt {len(decks)})")

    monkeypatch.setattr(_cache, "run_deck", crashing)
    monkeypatch.setattr(_impact, "MAX_RESUMES", 1)
    with pytest.raises(dem.DemError, match=r"attempt 3\)"):
        dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    assert len(decks) == 3 and "read_restart ck." in decks[2]
    (failed,) = root.glob(".impact-*.failed")
    assert not list(root.glob("impact-*"))  # no stage stored
    assert (failed / "attempt-1" / "in.lammps").read_text() == decks[0]
