"""The stage cache: content-addressed checkpoints of the DEM pipeline that verify themselves.

Each stage lives in `<cache>/<kind>-<key>/`, where the key hashes the stage's parameters,
its parent's key and `DECK_VERSION`. A stage is built in `.<kind>-<key>.tmp-run/` and
renamed into place only when complete, so a folder that exists was whole when written; an
interrupted pipeline resumes at the first stage that does not exist. The process building a
stage holds an `fcntl.flock` on the build folder's `.lock` (LAMMPS inherits it): the lock
dies with the last of them, so a build folder whose lock can be taken was left by a process
that stopped (killed, machine stopped, Ctrl-C). Asked for again, such a stage continues
there when its kind can (`resume=`: an impact from its newest checkpoint), else the folder
is set aside and the stage built from scratch; a build folder whose lock is still held
after `_BUSY_WAIT_S` is another process's run of the same stage, and the stage is refused
(`DemError`). The cache root is
`$DRFT_DEM_CACHE` or `~/.cache/drft/dem` (outside the work tree, so a later session can find
it).

`stage.json` holds the stage's record: the hashed parameters (their names under `hashed`),
the results, the sha256 of every file of the folder when the stage finished (`files`) and a
`seal` (the sha256 of the rest of the record). Every read checks that the parameters hash
to the folder's key, the seal and every file's checksum; a stage failing a check is
missing (`StageMissing` with the reason, under `lookup_only`) or set aside and redone.
Stages written before checksums existed have no `files` and no `seal`: their parameters
are still checked against the key, and they are read as `verified = False`.
"""

from __future__ import annotations

import contextlib
import contextvars
import fcntl
import hashlib
import json
import math
import os
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import _decks as D
from ._engine import DemError, _last_step, run_deck
from ._params import as_record, check_ranks, stable_hash
from ._states import BED_KINDS, restore_state

__all__ = [
    "Stage",
    "StageMissing",
    "lookup_only",
    "mpi_ranks",
    "current_ranks",
    "cache_root",
    "check_stage",
    "file_sha256",
]

Progress = Callable[[str, int, int], None]

#: `rerun(folder, error, attempt)`: the deck to run after failed run `attempt` (1, 2, ...)
#: of a stage, or None to fail it (`_stage`).
Rerun = Callable[[Path, DemError, int], "str | None"]

#: `resume(folder)`: (the deck that continues the run a stopped process left in `folder`,
#: the run's total steps, the step it continues from, the outputs there already trimmed to
#: it), or None when nothing there can be continued (`_stage`).
Resume = Callable[[Path], "tuple[str, int, int] | None"]

#: The lock file of a build folder (`_claim`), never part of a finished stage.
_LOCK = ".lock"

#: Written into each kept `attempt-<n>/` folder: why that run stopped and, for a run a
#: stopped process left, the step the next run continued from (strict JSON).
_STOPPED = "stopped.json"

_LOOKUP_ONLY = contextvars.ContextVar("drft_dem_lookup_only", default=False)
#: Under `lookup_only(bundled_states=...)`: the folder bundled beds are restored into
#: instead of the cache (None: they are not restored).
_PRICING_STATES: contextvars.ContextVar[Path | None] = contextvars.ContextVar(
    "drft_dem_pricing_states", default=None
)


def _failed_reason(folder: Path) -> str | None:
    """Why a stage that was run and failed did not finish (its kept folder's first error
    line), or None when it was never run: an export lists a crashed run as failed, with
    its error, not as merely missing."""
    if not folder.is_dir():
        return None
    try:
        lines = [ln.strip() for ln in (folder / "in.stderr").read_text(errors="replace").splitlines()]
    except OSError:
        lines = []
    error = next((ln for ln in lines if "ERROR" in ln), lines[-1] if lines else "no error output")
    return f"failed: {error[:200]}"


def _unfinished_reason(build: Path) -> str | None:
    """Where a stage being built, or left by a process that stopped, has got to (None: no
    build folder). A lookup does not take the folder's lock, so it cannot tell the two."""
    if not build.is_dir():
        return None
    step = _last_step(build / "in.log")
    at = "before its first step" if step is None else f"at step {step}"
    return f"unfinished: running or stopped {at} in {build.name} (the command that started it continues it)"


class StageMissing(LookupError):
    """A stage is not in the cache (or fails its checks) and `lookup_only` forbids computing it.

    Attributes:
        name: the stage folder's name, `<kind>-<key>`.
        reason: None when the folder does not exist, else why it does not count (`damaged:
            trajectory.csv checksum`, `damaged: stage.json parameters do not hash to the key`).
    """

    def __init__(self, name: str, reason: str | None = None):
        self.name = name
        self.reason = reason
        super().__init__(name if reason is None else f"{name} ({reason})")


_DECK = contextvars.ContextVar("drft_dem_deck", default=None)


@contextlib.contextmanager
def pinned_deck(version: int | None):
    """Within this block stages are keyed with deck `version` (None: this code's
    `DECK_VERSION`). A stage of an earlier deck can only be found in the cache, never
    computed: this code writes its own deck, which is not that version's."""
    token = _DECK.set(version)
    try:
        yield
    finally:
        _DECK.reset(token)


_RANKS = contextvars.ContextVar("drft_dem_ranks", default=1)


@contextlib.contextmanager
def mpi_ranks(ranks: int):
    """Within this block LAMMPS runs every stage with `ranks` MPI ranks (the deck's
    `processors * 1 1`). How a stage runs, not what it computes: never part of its key.
    The executors set it from the call (`StageCall.ranks`, the plan's `ranks`); a stage
    function called outside one runs with one rank.

    Raises:
        drft.ParameterError: `ranks` not an integer >= 1.
    """
    token = _RANKS.set(check_ranks(ranks))
    try:
        yield
    finally:
        _RANKS.reset(token)


def current_ranks() -> int:
    """The MPI ranks stages run with here (`mpi_ranks`; 1 outside it)."""
    return _RANKS.get()


@contextlib.contextmanager
def lookup_only(*, bundled_states: Path | None = None):
    """Within this block stages are only looked up in the cache, never computed, and the
    cache is left as it is. `bundled_states` (a plan's pricing: a folder of its own): a bed
    the cache lacks but whose state is bundled (`_states`) is restored there and found, since
    a run would restore it rather than compute it (the stages after it read its files)."""
    token = _LOOKUP_ONLY.set(True)
    pricing = _PRICING_STATES.set(bundled_states)
    try:
        yield
    finally:
        _PRICING_STATES.reset(pricing)
        _LOOKUP_ONLY.reset(token)


def cache_root() -> Path:
    """Folder of the stage checkpoints: `$DRFT_DEM_CACHE` or `~/.cache/drft/dem`."""
    env = os.environ.get("DRFT_DEM_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "drft" / "dem"


@dataclass(frozen=True)
class Stage:
    """A completed pipeline stage.

    Attributes:
        kind: `settle`, `gravity`, `cohesion`, `similar`, `relax`, `ramp`, `impact`,
            `plate` or `tensile`.
        key: hash of the stage's inputs.
        path: its folder (deck, log, restart, tables, `stage.json`).
        info: the stage record: parameters, parent, results, wall time.
    """

    kind: str
    key: str
    path: Path
    info: dict

    @property
    def data(self) -> Path:
        """The bed as a LAMMPS data file (positions, velocities; no contact history)."""
        return self.path / "bed.data"

    @property
    def g(self) -> float:
        return float(self.info["g"])

    @property
    def gamma_s(self) -> float:
        return float(self.info.get("gamma_s", 0.0))

    @property
    def verified(self) -> bool:
        """Its files were checked against checksums recorded when it finished (False: a
        stage written before checksums existed, its parameters alone checked)."""
        return "files" in self.info and "seal" in self.info


def file_sha256(path: Path) -> str:
    """The sha256 of a file's bytes, in hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _reject_constant(name: str):
    raise ValueError(f"non-finite number {name} in strict JSON")


def _read_stage_record(done: Path) -> dict | None:
    """The stage record, or None when it is truncated, not strict JSON, lacks its keys or
    has a wall time that is not a finite number of seconds."""
    try:
        info = json.loads(done.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except (OSError, UnicodeDecodeError, ValueError):  # JSONDecodeError is a ValueError
        return None
    if not isinstance(info, dict) or not {"kind", "key", "wall_s"} <= set(info):
        return None
    wall = info["wall_s"]
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or not math.isfinite(wall) or wall < 0:
        return None
    return info


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _seal(info: dict) -> str:
    """sha256 of the record without its seal (canonical JSON)."""
    return hashlib.sha256(_canonical({k: v for k, v in info.items() if k != "seal"})).hexdigest()


def check_stage(path: Path, record: dict | None = None) -> tuple[dict | None, str | None]:
    """Read and verify the stage in folder `path` (named `<kind>-<key>`).

    Checks, in order: `stage.json` is a readable record of this folder's kind and key; its
    parameters hash to the key (the parameters are `record`'s keys when given, the ones
    the record lists under `hashed` otherwise; a stage without either cannot be checked
    this way); its seal; every file it lists under `files` exists with its sha256.

    Arguments:
        path: the stage folder.
        record: the parameters the caller expects (as `_stage` hashes them), or None.

    Returns:
        (the record, None) when every check passes, else (the record or None, the reason:
        `damaged: stage.json unreadable`, `damaged: trajectory.csv checksum`, ...).
    """
    info = _read_stage_record(path / "stage.json")
    if info is None:
        return None, "damaged: stage.json unreadable"
    name = f"{info.get('kind')}-{info.get('key')}"
    if name != path.name:
        return info, f"damaged: stage.json is the record of {name}"
    key = info["key"]
    names = list(record) if record is not None else info.get("hashed")
    if names is not None:
        if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
            return info, "damaged: stage.json parameter list"
        if "hashed" in info and sorted(info["hashed"]) != sorted(names):
            return info, "damaged: stage.json parameter list"
        absent = [k for k in names if k not in info]
        if absent:
            return info, f"damaged: stage.json lacks {absent[0]!r}"
        try:
            ok = stable_hash({k: info[k] for k in names}) == key
        except (TypeError, ValueError):
            ok = False
        if not ok:
            return info, "damaged: stage.json parameters do not hash to the key"
    if "seal" in info and info["seal"] != _seal(info):
        return info, "damaged: stage.json seal"
    files = info.get("files")
    if files is not None:
        if not isinstance(files, dict):
            return info, "damaged: stage.json file list"
        for rel, digest in files.items():
            f = path / rel
            if not f.is_file():
                return info, f"damaged: {rel} missing"
            try:
                if file_sha256(f) != digest:
                    return info, f"damaged: {rel} checksum"
            except OSError:
                return info, f"damaged: {rel} unreadable"
    return info, None


def _checksums(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): file_sha256(p)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name not in ("stage.json", _LOCK)
    }


def _sealed(info: dict) -> dict:
    """`info` as it is written (strict JSON), with its seal."""
    plain = json.loads(json.dumps(as_record(info), default=str, allow_nan=False))
    plain.pop("seal", None)
    return {**plain, "seal": _seal(plain)}


def _make_root(root: Path) -> None:
    if not os.environ.get("DRFT_DEM_CACHE") and root == cache_root() and not Path.home().is_dir():
        raise DemError(
            f"no DEM cache folder: the home folder {Path.home()} does not exist; set DRFT_DEM_CACHE or --cache"
        )
    root.mkdir(parents=True, exist_ok=True)


def _busy(kind: str, key: str, folder: Path) -> DemError:
    return DemError(
        f"stage {kind}-{key} is being computed by another process (its build folder {folder} is "
        f"locked, still after {_BUSY_WAIT_S:g} s); a stage runs once at a time: ask again when "
        "it has finished"
    )


#: How long a claim waits for a held build lock before refusing the stage [s]: the
#: LAMMPS of a process that has just died (a Dask worker killed, its task rescheduled at
#: once) holds the lock until its parent-death signal has ended it, a moment later.
_BUSY_WAIT_S = 10.0


def _take_lock(folder: Path, kind: str, key: str) -> int | None:
    """Take the build lock of `folder`, waiting at most `_BUSY_WAIT_S` for a process that
    holds it to end: its file descriptor, or None when the folder is gone (or its lock
    file is no longer this folder's: finished and renamed away meanwhile). A folder
    without a lock file (deleted by hand: no process can own it) gets one, taken here; a
    live process's folder always has its own.

    Raises:
        DemError: a live process holds the lock (it runs this stage now).
    """
    try:
        fd = os.open(folder / _LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return None
    end = time.monotonic() + _BUSY_WAIT_S
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= end:
                    raise
                time.sleep(0.1)
        # Opened just before its owner renamed the finished folder away: a lock on a file
        # that is no longer at this path guards nothing.
        same = os.path.samestat(os.fstat(fd), os.stat(folder / _LOCK))
    except BlockingIOError:
        os.close(fd)
        raise _busy(kind, key, folder) from None
    except OSError:
        same = False
    except BaseException:
        os.close(fd)
        raise
    if not same:
        os.close(fd)
        return None
    return fd


def _claim(root: Path, kind: str, key: str) -> tuple[Path, int, bool]:
    """The build folder of stage `<kind>-<key>` (`.<kind>-<key>.tmp-run`), locked by this
    process: (the folder, its lock's file descriptor, whether a stopped process left it).
    A new one is made under another name with its lock taken, then renamed into place, so
    a build folder never exists without its lock (a rename onto a folder holding one fails).

    Raises:
        DemError: another live process holds the build folder.
        OSError: the cache cannot be written.
    """
    build = root / f".{kind}-{key}.tmp-run"
    if build.is_dir():
        fd = _take_lock(build, kind, key)
        if fd is not None:
            return build, fd, True
    new = Path(tempfile.mkdtemp(prefix=f".{kind}-{key}.new-", dir=root))
    fd = os.open(new / _LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        new.rename(build)
    except OSError:
        os.close(fd)
        shutil.rmtree(new, ignore_errors=True)
        raise _busy(kind, key, build) from None
    return build, fd, False


def _set_aside(folder: Path, why: str) -> Path:
    """Rename a folder that does not count to `<its stage>.<why>-<8 hex>`, kept for inspection."""
    stem = folder.name.rsplit(".", 1)[0]
    aside = folder.with_name(f"{stem}.{why}-{uuid.uuid4().hex[:8]}")
    folder.rename(aside)
    return aside


def _kept_attempts(folder: Path) -> tuple[list[str], list[int]]:
    """Why each run kept in `attempt-<n>/` of a build folder stopped, in order, and the
    steps the runs a stopped process left were continued from (`_STOPPED`)."""
    errors: list[str] = []
    continued: list[int] = []
    n = 1
    while (folder / f"attempt-{n}").is_dir():
        try:
            why = json.loads((folder / f"attempt-{n}" / _STOPPED).read_text())
        except (OSError, ValueError):
            why = {"error": _failed_reason(folder / f"attempt-{n}") or "unknown"}
        errors.append(str(why.get("error")))
        if why.get("continued_from") is not None:
            continued.append(int(why["continued_from"]))
        n += 1
    return errors, continued


def _run_seconds(folder: Path) -> float:
    """The wall time of the runs a stopped process made in build folder `folder` [s]: for
    each run (each `attempt-<n>/` and the last), from its deck's writing to its log's
    last write (the process's own clock is gone with it)."""
    total = 0.0
    for run in [*folder.glob("attempt-*/"), folder]:
        with contextlib.suppress(OSError):
            total += max(0.0, (run / "in.log").stat().st_mtime - (run / "in.lammps").stat().st_mtime)
    return total


def _keep_attempt(folder: Path, deck: Path, number: int, why: dict) -> Path:
    """Move run `number`'s deck, log and error output into `attempt-<number>/` with why it
    stopped (`_STOPPED`)."""
    kept = folder / f"attempt-{number}"
    kept.mkdir()
    for f in (deck, deck.with_suffix(".log"), deck.with_suffix(".stderr")):
        if f.exists():
            f.rename(kept / f.name)
    (kept / _STOPPED).write_text(json.dumps(why, allow_nan=False))
    return kept


def _stage(
    kind: str,
    record: dict,
    build: Callable[[Path], tuple[str, int]],
    finish: Callable[[Path], dict],
    root: Path | None,
    progress: Progress | None,
    rerun: Rerun | None = None,
    resume: Resume | None = None,
) -> Stage:
    """Look the stage up in `root`, or build it: `build(folder)` writes its deck's inputs
    and returns (the deck, its step count), LAMMPS runs it, `finish(folder)` reads the
    results. `rerun(folder, error, attempt)`, when given, is asked after a failed run for
    the next deck to run in the same folder (None: the stage fails with that error); the
    failed attempt's deck, log and error output are kept in `attempt-<n>/`, and the record
    says how many runs it took (`attempts`) and why the earlier ones stopped
    (`attempt_errors`).

    A build folder that a stopped process left (killed, machine stopped, Ctrl-C or SIGTERM:
    its lock free) is continued when `resume(folder)` gives a deck, its step count and the
    step it continues from: the stopped run counts as an attempt (`attempt_errors`: where
    it stopped) and the record lists those steps (`interrupted_at`, with `resume` only);
    `wall_s` adds the stopped runs' time (`_run_seconds`). Otherwise it is set aside
    (`.<kind>-<key>.stopped-<hex>`) and the stage is built from scratch.

    Raises:
        DemError: the run failed; another process is running the same stage (its build
            folder locked); the cache cannot be written.
        StageMissing: under `lookup_only`, or for a stage of an earlier deck version.
    """
    root = Path(root) if root is not None else cache_root()
    deck_version = _DECK.get() or D.DECK_VERSION
    record = {**as_record(record), "deck_version": deck_version}
    key = stable_hash(record)
    final = root / f"{kind}-{key}"
    if final.is_dir():
        info, problem = check_stage(final, record)
        if problem is None:
            return Stage(kind, key, final, info)
        # A damaged stage (a truncated or hand-edited record, a file changed since the
        # stage finished) counts as missing and is redone; the damaged folder is kept aside
        # for inspection. An export (lookup only) leaves the cache as it is.
        if _LOOKUP_ONLY.get():
            raise StageMissing(f"{kind}-{key}", problem)
        aside = root / f".{kind}-{key}.corrupt-{uuid.uuid4().hex[:8]}"
        final.rename(aside)
    # A bed bundled with the package (`_states`) is restored rather than recomputed, once it
    # passes the check a cached stage passes; this holds for earlier deck versions too. A
    # look-up (an export) leaves the cache as it is; a plan's pricing restores the bed into a
    # folder of its own, since the stages after it read its files.
    into = _PRICING_STATES.get() if _LOOKUP_ONLY.get() else root
    if kind in BED_KINDS and into is not None:
        found = restore_state(kind, key, into, record)
        if found is not None:
            return Stage(kind, key, *found)
    if _LOOKUP_ONLY.get():
        raise StageMissing(
            f"{kind}-{key}",
            _unfinished_reason(root / f".{kind}-{key}.tmp-run")
            or _failed_reason(root / f".{kind}-{key}.failed"),
        )
    if deck_version != D.DECK_VERSION:
        raise StageMissing(
            f"{kind}-{key}",
            f"deck {deck_version} (an earlier version of the decks; this code writes deck {D.DECK_VERSION})",
        )
    try:
        _make_root(root)
        tmp, lock, stopped = _claim(root, kind, key)
    except OSError as exc:
        raise DemError(f"cannot write the DEM cache {root}: {exc.strerror or exc}") from None
    if not stopped and final.is_dir():
        # Finished by another process between the look-up above and the claim.
        info, problem = check_stage(final, record)
        if problem is None:
            shutil.rmtree(tmp, ignore_errors=True)
            _unlock(lock)
            return Stage(kind, key, final, info)
    deck = tmp / "in.lammps"
    label = f"{kind} {key[:6]}"
    ranks = current_ranks()
    t0 = time.time()
    errors: list[str] = []
    interrupted: list[int] = []
    before = 0.0  # wall time of the runs a stopped process made here [s]
    try:
        go_on = None
        if stopped:
            errors, interrupted = _kept_attempts(tmp)
            before = _run_seconds(tmp)
            reached = _last_step(deck.with_suffix(".log"))
            if resume is not None:
                try:
                    go_on = resume(tmp)
                except (KeyError, ValueError, IndexError, AttributeError, OSError):
                    go_on = None  # an output the stopped run left unreadable: start again
            if go_on is None:
                # Nothing to continue from: the stage starts again in a fresh folder.
                _set_aside(tmp, "stopped")
                _unlock(lock)
                tmp, lock = None, None  # a failure from here on concerns no folder of ours
                try:
                    tmp, lock, stopped = _claim(root, kind, key)
                except OSError as exc:
                    raise DemError(f"cannot write the DEM cache {root}: {exc.strerror or exc}") from None
                deck = tmp / "in.lammps"
                errors, interrupted, before = [], [], 0.0
        if go_on is None:
            deck_text, total = build(tmp)
        else:
            deck_text, total, step = go_on
            at = "" if reached is None else f" at step {reached}"
            errors.append(f"interrupted{at} (its process stopped); continued from step {step}")
            _keep_attempt(tmp, deck, len(errors), {"error": errors[-1], "continued_from": step})
            interrupted.append(step)
        deck.write_text(deck_text)
        while True:
            try:
                run_deck(
                    deck,
                    ranks=ranks,
                    progress=(lambda s: progress(label, s, total)) if progress else None,
                    keep_fds=(lock,),
                )
                break
            except DemError as exc:
                if rerun is None:
                    raise
                errors.append(str(exc))
                kept = _keep_attempt(tmp, deck, len(errors), {"error": str(exc)})
                try:
                    deck_text = rerun(tmp, exc, len(errors))
                except (KeyError, ValueError, OSError) as why:
                    # A rerun that cannot be prepared (an unreadable output of the crashed
                    # run) fails the stage as a failed run, not as a traceback.
                    deck_text, exc = None, DemError(f"{exc} (no rerun: {type(why).__name__}: {why})")
                if deck_text is None:
                    # The failed folder shows the last error where `_failed_reason` reads it.
                    (kept / _STOPPED).unlink()
                    for f in list(kept.iterdir()):
                        f.rename(tmp / f.name)
                    kept.rmdir()
                    raise exc from None
                deck.write_text(deck_text)
        results = finish(tmp)
        if rerun is not None:
            results = {**results, "attempts": len(errors) + 1, "attempt_errors": errors}
        if resume is not None:
            results = {**results, "interrupted_at": interrupted}
        info = {
            **record,
            "kind": kind,
            "key": key,
            "wall_s": time.time() - t0 + before,
            "steps": total,
            "steps_run": _last_step(tmp / "in.log"),
            "ranks": ranks,
            **results,
        }
        info["date"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        info["hashed"] = sorted(record)
        info["files"] = _checksums(tmp)
        info = _sealed(info)
        if stable_hash({k: info[k] for k in record}) != key:
            clash = sorted(set(results) & set(record))
            raise DemError(f"{kind} stage results overwrite its hashed parameters {clash}")
    except Exception:
        # Keep the failed folder for inspection under a name that never looks complete.
        if tmp is not None and tmp.is_dir():
            failed = root / f".{kind}-{key}.failed"
            shutil.rmtree(failed, ignore_errors=True)
            tmp.rename(failed)
        _unlock(lock)
        raise
    except BaseException:
        # A stop (Ctrl-C, the command line's SIGTERM, SystemExit) is not a failure: the
        # build folder stays for the next call to continue (`run_deck` has stopped LAMMPS).
        _unlock(lock)
        raise
    try:
        (tmp / "stage.json").write_text(json.dumps(info, indent=2, allow_nan=False))
        try:
            tmp.rename(final)  # atomic; fails if a concurrent run finished the same stage first
        except OSError:
            info, problem = check_stage(final, record)
            if problem is not None:
                raise DemError(f"cannot store stage {kind}-{key} in {root} ({problem})") from None
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            # Only now: a build folder without its lock file would be anyone's to set aside.
            (final / _LOCK).unlink(missing_ok=True)
    finally:
        _unlock(lock)
    if progress:
        progress(label, total, total)
    return Stage(kind, key, final, info)


def _unlock(fd: int | None) -> None:
    if fd is not None:
        os.close(fd)
