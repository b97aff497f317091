"""A long impact checkpoints from its first run, and a stage whose process stopped (killed,
machine stopped) continues from its newest checkpoint when it is asked for again.

The threshold (`CHECKPOINT_FROM_STEPS`) is set to one step here, so that the tiny bed's
impact checkpoints from its start; the process running it is killed with SIGKILL (its
LAMMPS then ends on the SIGTERM its parent's death sends it, `_engine._die_with_parent`)."""

import contextlib
import fcntl
import math
import os
import pickle
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
from dem_reference import _cache, _impact
from dem_reference._audit_deck import _audit_stride
from dem_reference._export import release_deck

SPEC = dem.ImpactSpec(speed=0.3, angle_deg=30.0, location=0.3, t_max=3.0)
REPO = Path(__file__).resolve().parents[1]
#: LAMMPS's message for a NaN position (as `run_deck` words it), the crash that is resumed.
NAN = "LAMMPS run in.lammps failed (exit 1): ERROR on proc 0: Non-numeric atom coords - simulation unstable"
#: The child process: the impact with checkpoints from its first step, from this worktree.
CHILD = (
    "import pickle, sys\n"
    "from dem_reference import _impact\n"
    "_impact.CHECKPOINT_FROM_STEPS = 1\n"
    "args, kw = pickle.load(open(sys.argv[1], 'rb'))\n"
    "_impact.run_impact(*args, **kw)\n"
)


def _deck_steps(text: str) -> int:
    return int(re.findall(r"^run (\d+)", text, re.M)[-1])


def test_only_bennu_class_impacts_of_the_bundle_checkpoint_from_their_start():
    # The bundle's impact decks as they ran from the release: every Earth and Moon deck
    # (and every Bennu deck at the scaled stiffness) is below the threshold even at half
    # its time step, so keeps its deck; the Bennu impact at the paper's stiffness, whose
    # bundled deck is the checkpointed rerun, is above it: the deck a first run now gets.
    runs = pd.concat(
        [pd.read_csv(dem.DATA_DIR / "impact_runs.csv"), pd.read_csv(dem.DATA_DIR / "arms" / "arm_runs.csv")]
    ).drop_duplicates("run_id")
    g = dict(zip(runs["run_id"], runs["g"], strict=True))
    decks = {p.stem: p.read_text() for p in (dem.DATA_DIR / "decks").glob("impact-*.lammps")}
    assert len(decks) >= 30
    above = {name for name, text in decks.items() if _deck_steps(text) >= _impact.CHECKPOINT_FROM_STEPS}
    checkpointed = {name for name, text in decks.items() if "\nrestart " in text}
    # Only Bennu-class decks checkpoint; the one above the threshold that does not ran
    # before impacts checkpointed from their start (one attempt to its end) and keeps it.
    assert checkpointed <= above and above - checkpointed == {"impact-71cb27d5a03efcb2"}
    for bennu in above:
        assert g[bennu] < 1e-3 and _deck_steps(decks[bennu]) > 2 * _impact.CHECKPOINT_FROM_STEPS
    below = [_deck_steps(t) for n, t in decks.items() if n not in above]
    assert 2 * max(below) < _impact.CHECKPOINT_FROM_STEPS


@pytest.fixture(scope="module")
def tiny_earth(seeded_cache, tiny_earth_bed):
    return tiny_earth_bed[0], tiny_earth_bed[2]


@pytest.fixture(scope="module")
def straight(tiny_earth, seeded_cache, tmp_path_factory):
    """The impact checkpointed from its start, run without a stop: (its stage, its decks)."""
    bed, earth = tiny_earth
    root = seeded_cache(tmp_path_factory.mktemp("straight"))
    decks = []
    real = _cache.run_deck

    def recording(deck, **kw):
        decks.append(deck.read_text())
        real(deck, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_impact, "CHECKPOINT_FROM_STEPS", 1)
        mp.setattr(_cache, "run_deck", recording)
        return dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root), decks


def _first_deck(earth, bed, root, monkeypatch) -> str:
    """The first deck the impact gets, LAMMPS not run."""
    seen = []

    def stop(deck, **kw):
        seen.append(deck.read_text())
        raise dem.DemError("LAMMPS run in.lammps failed (exit 1): ERROR: not run here")

    monkeypatch.setattr(_cache, "run_deck", stop)
    with pytest.raises(dem.DemError, match="not run here"):
        dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    monkeypatch.undo()
    return seen[0]


#: Where in the uninterrupted run's steps the child is killed.
KILL_AT = 0.8


def _snap_step(snap: Path) -> int:
    """The step of the last whole row of a running impact's `snap.txt` (-1: none yet)."""
    try:
        rows = snap.read_text().split("\n")[:-1]  # the last piece may be half written
    except OSError:
        return -1
    return int(rows[-1].split()[0]) if rows else -1


def _free(lock: Path, timeout: float = 30.0) -> None:
    """Wait until no process holds `lock` (LAMMPS outlives its killed parent briefly)."""
    end = time.time() + timeout
    fd = os.open(lock, os.O_RDWR)
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except BlockingIOError:
                assert time.time() < end, f"{lock} still held"
                time.sleep(0.05)
    finally:
        os.close(fd)


@pytest.mark.dem
@pytest.mark.slow
def test_a_long_impact_checkpoints_from_its_first_run_and_a_short_one_keeps_its_deck(
    tiny_earth, straight, seeded_cache, tmp_path, monkeypatch
):
    bed, earth = tiny_earth
    imp, decks = straight
    root = seeded_cache(tmp_path / "cache")
    plain = _first_deck(earth, bed, root, monkeypatch)
    # Below the threshold the deck has no checkpoints; above it, its first deck is that
    # deck with the checkpoints added (the deck a crashed short impact is rerun with).
    assert _deck_steps(plain) == imp.info["steps"] < _impact.CHECKPOINT_FROM_STEPS
    assert "\nrestart " not in plain and "ck_maxima" not in plain
    (first,) = decks
    assert [
        ln for ln in first.splitlines() if not ln.startswith(("restart ", "fix ckmax "))
    ] == plain.splitlines()
    assert "\nrestart " in first and "ck.a ck.b" in first
    info = imp.info
    assert info["attempts"] == 1 and info["attempt_errors"] == [] and info["interrupted_at"] == []
    assert info["audit"]["audit"] == "ok" and release_deck(imp.path).read_text() == first
    assert not (imp.path / "ck.a").exists() and not (imp.path / ".lock").exists()


@pytest.mark.dem
@pytest.mark.slow
def test_a_killed_impact_continues_from_its_newest_checkpoint(
    tiny_earth, straight, seeded_cache, tmp_path, monkeypatch
):
    bed, earth = tiny_earth
    ref_stage, _ = straight
    monkeypatch.setattr(_cache, "_BUSY_WAIT_S", 0.0)  # the frozen LAMMPS cannot end: no wait
    root = seeded_cache(tmp_path / "cache")
    args = tmp_path / "args.pkl"
    args.write_bytes(pickle.dumps(((earth, bed, dem.Numerics(), SPEC), {"root": root})))
    # Its own process group: the child and its LAMMPS are frozen together.
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(args)], cwd=REPO, start_new_session=True)
    build = root / f".impact-{ref_stage.key}.tmp-run"
    try:
        # Killed late in the run, after several checkpoints: what follows the newest whole
        # one is compared with the uninterrupted run over a stretch shorter than the
        # impact's chaos horizon (resumed during the impact, rounding-level differences
        # grow to 1e-3 a within about 40 outputs and saturate at a few 0.01 a: measured).
        late = KILL_AT * ref_stage.info["steps_run"]
        end = time.time() + 120
        while _snap_step(build / "snap.txt") < late:
            assert child.poll() is None, "the child ended before it was killed"
            assert time.time() < end
            time.sleep(0.01)
        # Frozen there (SIGSTOP: however slow this process is, the run cannot end first),
        # its LAMMPS holds the folder: the stage is not run a second time.
        os.killpg(child.pid, signal.SIGSTOP)
        with pytest.raises(dem.DemError, match=r"being computed by another process .*\.tmp-run"):
            dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
        # The stage's process killed outright: its LAMMPS, which inherited the lock, still
        # holds the folder until the signal its parent's death sent it ends it too.
        child.kill()
        assert child.wait() == -signal.SIGKILL
        with pytest.raises(dem.DemError, match="being computed by another process"):
            dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
        os.killpg(child.pid, signal.SIGCONT)
        _free(build / ".lock")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(child.pid, signal.SIGKILL)
        child.wait()
    assert not (root / f"impact-{ref_stage.key}").exists() and build.is_dir()
    reached = _cache._last_step(build / "in.log")
    # An export or summary (lookup only) lists it as unfinished, where it got to.
    with _cache.lookup_only(), pytest.raises(_cache.StageMissing) as missing:
        dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    assert missing.value.reason.startswith(
        f"unfinished: running or stopped at step {reached} in {build.name}"
    )

    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    info = imp.info
    (step,) = info["interrupted_at"]
    every = int(round(SPEC.output_interval * info["t_unit"] / info["dt"]))
    k = math.lcm(_impact.CHECKPOINT_OUTPUTS * every, _audit_stride(dem.Numerics()))
    assert step > 0 and step % k == 0 and step <= reached < info["steps_run"]
    # One restart, counted as the crash resumes are; the stopped run kept as attempt 1.
    assert info["attempts"] == 2 and info["resumed_at"] == []
    # The wall time counts the stopped run's (its deck written to its log's last write).
    assert info["wall_s"] > _cache._run_seconds(imp.path / "attempt-1") > 0
    assert info["attempt_errors"] == [
        f"interrupted at step {reached} (its process stopped); continued from step {step}"
    ]
    resumed = (imp.path / "in.lammps").read_text()
    assert f"resumed at step {step} from ck." in resumed and "create_atoms" not in resumed
    assert release_deck(imp.path) == imp.path / "attempt-1" / "in.lammps"
    assert release_deck(imp.path).read_text() == (ref_stage.path / "in.lammps").read_text()
    assert not list(root.glob(".impact-*")) and not (imp.path / ".lock").exists()

    # The trajectory is whole and continuous: one row per output, the time t = step dt
    # across the resume; up to the checkpoint the uninterrupted run's exactly, after it
    # within rounding at first and well within 1e-3 a to the end.
    snap = np.loadtxt(imp.path / "snap.txt", ndmin=2)
    ref = np.loadtxt(ref_stage.path / "snap.txt", ndmin=2)
    ref = ref[np.unique(ref[:, 0], return_index=True)[1]]
    assert (np.diff(snap[:, 0]) == every).all() and snap[0, 0] < step < snap[-1, 0]
    assert snap[:, 1] == pytest.approx(snap[:, 0] * info["dt"], rel=1e-9, abs=1e-15)
    n = int(np.searchsorted(snap[:, 0], step, side="right"))
    assert np.array_equal(snap[:n], ref[:n])
    m = min(len(snap), len(ref))
    assert m - n >= _impact.CHECKPOINT_OUTPUTS
    dev = np.abs(snap[n:m, 2:4] - ref[n:m, 2:4]).max(axis=1) / SPEC.radius
    assert dev[0] < 1e-9 and dev.max() < 1e-3
    traj = pd.read_csv(imp.path / "trajectory.csv")
    assert len(traj) == len(snap) == info["rows"]
    # The audit passes on the energy sampled at every output across the stop.
    assert info["audit"]["audit"] == "ok" and info["audit"]["energy_gain"] < 1e-5
    total = np.loadtxt(imp.path / "energy_total.txt")
    assert (np.diff(total[:, 0]) == every).all() and total[-1, 0] == snap[-1, 0]
    assert float((imp.path / "audit_end.txt").read_text().split()[1]) == pytest.approx(
        float((ref_stage.path / "audit_end.txt").read_text().split()[1]), rel=1e-9
    )


@pytest.mark.dem
@pytest.mark.slow
def test_a_stopped_folder_without_a_checkpoint_is_set_aside_and_the_stage_built_again(
    tiny_earth, straight, seeded_cache, tmp_path, monkeypatch
):
    bed, earth = tiny_earth
    ref_stage, _ = straight
    root = seeded_cache(tmp_path / "cache")
    build = root / f".impact-{ref_stage.key}.tmp-run"
    build.mkdir()
    (build / ".lock").touch()
    (build / "in.lammps").write_text((ref_stage.path / "in.lammps").read_text())
    (build / "in.log").write_text("stopped before its first checkpoint\n")
    (build / "snap.txt").write_text("0 0 0 0 0 0 0\n")
    monkeypatch.setattr(_impact, "CHECKPOINT_FROM_STEPS", 1)
    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    assert imp.info["attempts"] == 1 and imp.info["interrupted_at"] == []
    (aside,) = root.glob(f".impact-{ref_stage.key}.stopped-*")
    assert (aside / "in.log").read_text() == "stopped before its first checkpoint\n"
    # Built from scratch: the uninterrupted run's trajectory, exactly (one rank is deterministic).
    assert (imp.path / "trajectory.csv").read_bytes() == (ref_stage.path / "trajectory.csv").read_bytes()


@pytest.mark.dem
@pytest.mark.slow
def test_a_ctrl_c_keeps_the_folder_to_continue(tiny_earth, straight, seeded_cache, tmp_path, monkeypatch):
    # A run that crashed, was resumed, and was stopped by Ctrl-C (the command line's SIGTERM
    # is a KeyboardInterrupt too): LAMMPS is stopped and the build folder left as it is,
    # not as a failed stage; the next call continues it, and its record counts both.
    bed, earth = tiny_earth
    ref_stage, (first,) = straight
    root = seeded_cache(tmp_path / "cache")
    real = _cache.run_deck
    steps = ref_stage.info["steps_run"]
    stops = [(0.4 * steps, dem.DemError(NAN)), (0.8 * steps, KeyboardInterrupt())]

    def stopped(deck, **kw):
        late, error = stops.pop(0)

        def stop(_step):
            if _snap_step(deck.parent / "snap.txt") >= late:
                raise error

        real(deck, **{**kw, "progress": stop, "poll_s": 0.01})

    monkeypatch.setattr(_impact, "CHECKPOINT_FROM_STEPS", 1)
    monkeypatch.setattr(_cache, "run_deck", stopped)
    with pytest.raises(KeyboardInterrupt):
        dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    build = root / f".impact-{ref_stage.key}.tmp-run"
    assert build.is_dir() and not list(root.glob(".impact-*.failed"))
    _free(build / ".lock", timeout=0.0)  # no live LAMMPS holds it
    monkeypatch.setattr(_cache, "run_deck", real)
    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    info = imp.info
    (crash,) = info["resumed_at"]
    (stop,) = info["interrupted_at"]
    # Each the newest checkpoint when its run stopped (polled every 10 ms, a few hundred steps).
    assert 0 < crash < 0.5 * steps < stop < info["steps_run"]
    assert info["attempts"] == 3 and info["audit"]["audit"] == "ok"
    assert "Non-numeric atom coords" in info["attempt_errors"][0]
    assert info["attempt_errors"][1].endswith(f"continued from step {stop}")
    assert release_deck(imp.path).read_text() == first
    assert not list(root.glob(".impact-*"))


@pytest.mark.dem
@pytest.mark.slow
def test_a_crash_of_an_impact_checkpointed_from_its_start_resumes_without_a_rerun(
    tiny_earth, straight, seeded_cache, tmp_path, monkeypatch
):
    # The Mindlin crash of a Bennu-class run: no second run from the release (the deck
    # would be the same and crash at the same step), a resume from the newest checkpoint.
    bed, earth = tiny_earth
    ref_stage, (first,) = straight
    root = seeded_cache(tmp_path / "cache")
    real = _cache.run_deck
    decks = []

    def crashing(deck, **kw):
        decks.append(deck.read_text())
        real(deck, **kw)
        if len(decks) == 1:
            raise dem.DemError(NAN)

    monkeypatch.setattr(_impact, "CHECKPOINT_FROM_STEPS", 1)
    monkeypatch.setattr(_cache, "run_deck", crashing)
    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    assert decks[0] == first and len(decks) == 2
    (step,) = imp.info["resumed_at"]
    assert f"resumed at step {step} from ck." in decks[1] and "read_restart ck." in decks[1]
    assert imp.info["attempts"] == 2 and imp.info["interrupted_at"] == []
    assert release_deck(imp.path).read_text() == first and imp.info["audit"]["audit"] == "ok"


def _stopped_at(earth, bed, root, monkeypatch, stops) -> Path:
    """The build folder a run left when stopped by `stops` ([(fraction of the run's steps,
    exception)], one per run): the last a KeyboardInterrupt, as a Ctrl-C."""
    real = _cache.run_deck
    stops = list(stops)

    def stopped(deck, **kw):
        late, error = stops.pop(0)

        def stop(_step):
            if _snap_step(deck.parent / "snap.txt") >= late:
                raise error

        real(deck, **{**kw, "progress": stop, "poll_s": 0.01})

    with monkeypatch.context() as mp:
        mp.setattr(_cache, "run_deck", stopped)
        with pytest.raises(KeyboardInterrupt):
            dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    (build,) = root.glob(".impact-*.tmp-run")
    return build


@pytest.mark.dem
@pytest.mark.slow
@pytest.mark.parametrize("left", ["checkpoints-gone", "other-deck"])
def test_a_stopped_folder_that_cannot_be_continued_starts_again_with_nothing_of_it_counted(
    left, tiny_earth, straight, seeded_cache, tmp_path, monkeypatch
):
    # "checkpoints-gone": the stopped process had crashed and resumed, then its checkpoints
    # are lost; "other-deck": the stopped run's deck is not the one this code writes (a
    # generator changed under the same key). Either way the stage starts again from the
    # release, and the record has none of the stopped process's crash resumes.
    bed, earth = tiny_earth
    ref_stage, _ = straight
    root = seeded_cache(tmp_path / "cache")
    monkeypatch.setattr(_impact, "CHECKPOINT_FROM_STEPS", 1)
    steps = ref_stage.info["steps_run"]
    if left == "checkpoints-gone":
        build = _stopped_at(
            earth,
            bed,
            root,
            monkeypatch,
            [(0.3 * steps, dem.DemError(NAN)), (0.6 * steps, KeyboardInterrupt())],
        )
        assert (build / "attempt-1").is_dir() and (build / "ck.a").exists()
        for name in ("ck.a", "ck.b"):
            (build / name).unlink(missing_ok=True)
    else:
        build = _stopped_at(earth, bed, root, monkeypatch, [(0.6 * steps, KeyboardInterrupt())])
        deck = build / "in.lammps"
        deck.write_text(deck.read_text().replace("\nrun ", "\n# another generator\nrun ", 1))
    imp = dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root)
    info = imp.info
    assert info["attempts"] == 1 and info["resumed_at"] == [] and info["interrupted_at"] == []
    assert info["attempt_errors"] == [] and not (imp.path / "attempt-1").exists()
    (aside,) = root.glob(f".impact-{ref_stage.key}.stopped-*")
    assert (aside / "in.lammps").exists()
    assert (imp.path / "trajectory.csv").read_bytes() == (ref_stage.path / "trajectory.csv").read_bytes()


@pytest.mark.dem
def test_a_pad_keeps_its_deck_above_the_threshold(tiny_earth, seeded_cache, tmp_path, monkeypatch):
    # A pad is never resumed from a checkpoint (its body is set up from its release
    # infile): checkpoints from its first run would change its deck for nothing.
    bed, earth = tiny_earth
    root = seeded_cache(tmp_path / "cache")
    decks = []

    def stop(deck, **kw):
        decks.append(deck.read_text())
        raise dem.DemError("LAMMPS run in.lammps failed (exit 1): ERROR: not run here")

    monkeypatch.setattr(_cache, "run_deck", stop)
    for threshold in (10**12, 1):
        monkeypatch.setattr(_impact, "CHECKPOINT_FROM_STEPS", threshold)
        with pytest.raises(dem.DemError, match="not run here"):
            dem.run_impact(earth, bed, dem.Numerics(), SPEC, root=root, shape=dem.PadShape())
    assert decks[0] == decks[1] and "\nrestart " not in decks[0]


def _plain_stage(root: Path, runs: list[Path]):
    """A stage of a made-up kind whose 'LAMMPS' (patched `run_deck`) writes one file."""

    def build(path: Path):
        return "# a deck\n", 1

    def finish(path: Path) -> dict:
        runs.append(path)
        return {"out": (path / "out.txt").read_text()}

    return _cache._stage("plain", {"x": 1}, build, finish, root, None)


def test_a_stage_finished_by_another_process_meanwhile_is_taken_not_run_again(tmp_path, monkeypatch):
    runs: list[Path] = []
    monkeypatch.setattr(_cache, "run_deck", lambda deck, **kw: (deck.parent / "out.txt").write_text("1"))
    real = _cache._claim

    def late(root, kind, key):
        # The other process finishes the stage between this one's look-up and its claim.
        monkeypatch.setattr(_cache, "_claim", real)
        _plain_stage(root, runs)
        return real(root, kind, key)

    monkeypatch.setattr(_cache, "_claim", late)
    st = _plain_stage(tmp_path, runs)
    assert len(runs) == 1 and st.info["out"] == "1"
    assert [p.name for p in tmp_path.iterdir()] == [f"plain-{st.key}"]


def test_a_build_folder_is_locked_and_one_without_a_lock_file_is_anyones(tmp_path, monkeypatch):
    monkeypatch.setattr(_cache, "_BUSY_WAIT_S", 0.0)
    build = tmp_path / ".plain-0123456789abcdef.tmp-run"
    folder, fd, stopped = _cache._claim(tmp_path, "plain", "0123456789abcdef")
    try:
        assert folder == build and not stopped and (build / ".lock").exists()
        with pytest.raises(dem.DemError, match=r"being computed by another process .*\.tmp-run.*locked"):
            _cache._claim(tmp_path, "plain", "0123456789abcdef")
    finally:
        os.close(fd)
    # Its process gone, the folder is a stopped one; with its lock file deleted by hand too.
    (build / ".lock").unlink()
    folder, fd, stopped = _cache._claim(tmp_path, "plain", "0123456789abcdef")
    try:
        assert folder == build and stopped and (build / ".lock").exists()
        with pytest.raises(dem.DemError, match="being computed by another process"):
            _cache._claim(tmp_path, "plain", "0123456789abcdef")
    finally:
        os.close(fd)
    assert [p.name for p in tmp_path.iterdir()] == [build.name]


def test_trimming_an_output_is_all_or_nothing(tmp_path, monkeypatch):
    from dem_reference import _audit_deck

    table = tmp_path / "snap.txt"
    table.write_text("# step x\n10 1\n20 2\n30 3\n")

    def stopped(src, dst):
        raise KeyboardInterrupt

    with monkeypatch.context() as mp:
        mp.setattr(_audit_deck.os, "replace", stopped)
        with pytest.raises(KeyboardInterrupt):
            _audit_deck._trim_table(table, 20)
    assert table.read_text() == "# step x\n10 1\n20 2\n30 3\n"  # as it was, not half written
    _audit_deck._trim_table(table, 20)
    assert table.read_text() == "# step x\n10 1\n20 2\n"
    assert [p.name for p in tmp_path.iterdir()] == ["snap.txt"]


def test_a_claim_waits_a_moment_for_a_lock_whose_holder_is_ending(tmp_path, monkeypatch):
    # The LAMMPS of a process just killed holds the lock until its own signal ends it: a
    # request that comes at once (a Dask task rescheduled) continues the folder, not refused.
    import threading

    monkeypatch.setattr(_cache, "_BUSY_WAIT_S", 5.0)
    folder, fd, _ = _cache._claim(tmp_path, "plain", "0123456789abcdef")
    threading.Timer(0.3, os.close, (fd,)).start()
    t0 = time.time()
    again, fd, stopped = _cache._claim(tmp_path, "plain", "0123456789abcdef")
    os.close(fd)
    assert again == folder and stopped and 0.2 < time.time() - t0 < 5.0
