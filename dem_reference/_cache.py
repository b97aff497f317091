"""The stage cache: content-addressed checkpoints of the DEM pipeline that verify themselves.

Each stage lives in `<cache>/<kind>-<key>/`, where the key hashes the stage's parameters,
its parent's key and `DECK_VERSION`. A stage is built in a temporary folder and renamed into
place only when complete, so a folder that exists was whole when written; an interrupted
pipeline resumes at the first stage that does not exist. The cache root is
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

_LOOKUP_ONLY = contextvars.ContextVar("drft_dem_lookup_only", default=False)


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
def lookup_only():
    """Within this block stages are only looked up in the cache, never computed."""
    token = _LOOKUP_ONLY.set(True)
    try:
        yield
    finally:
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
        if p.is_file() and p.name != "stage.json"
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


def _stage(
    kind: str,
    record: dict,
    build: Callable[[Path], tuple[str, int]],
    finish: Callable[[Path], dict],
    root: Path | None,
    progress: Progress | None,
    rerun: Rerun | None = None,
) -> Stage:
    """Look the stage up in `root`, or build it: `build(folder)` writes its deck's inputs
    and returns (the deck, its step count), LAMMPS runs it, `finish(folder)` reads the
    results. `rerun(folder, error, attempt)`, when given, is asked after a failed run for
    the next deck to run in the same folder (None: the stage fails with that error); the
    failed attempt's deck, log and error output are kept in `attempt-<n>/`, and the record
    says how many runs it took (`attempts`) and why the earlier ones stopped
    (`attempt_errors`)."""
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
    if _LOOKUP_ONLY.get():
        raise StageMissing(f"{kind}-{key}", _failed_reason(root / f".{kind}-{key}.failed"))
    if deck_version != D.DECK_VERSION:
        raise StageMissing(
            f"{kind}-{key}",
            f"deck {deck_version} (an earlier version of the decks; this code writes deck {D.DECK_VERSION})",
        )
    try:
        _make_root(root)
        tmp = Path(tempfile.mkdtemp(prefix=f".{kind}-{key}.tmp-", dir=root))
    except OSError as exc:
        raise DemError(f"cannot write the DEM cache {root}: {exc.strerror or exc}") from None
    deck_text, total = build(tmp)
    deck = tmp / "in.lammps"
    deck.write_text(deck_text)
    label = f"{kind} {key[:6]}"
    ranks = current_ranks()
    t0 = time.time()
    errors: list[str] = []
    try:
        while True:
            try:
                run_deck(
                    deck,
                    ranks=ranks,
                    progress=(lambda s: progress(label, s, total)) if progress else None,
                )
                break
            except DemError as exc:
                if rerun is None:
                    raise
                errors.append(str(exc))
                kept = tmp / f"attempt-{len(errors)}"
                kept.mkdir()
                for f in (deck, deck.with_suffix(".log"), deck.with_suffix(".stderr")):
                    if f.exists():
                        f.rename(kept / f.name)
                try:
                    deck_text = rerun(tmp, exc, len(errors))
                except (KeyError, ValueError, OSError) as why:
                    # A rerun that cannot be prepared (an unreadable output of the crashed
                    # run) fails the stage as a failed run, not as a traceback.
                    deck_text, exc = None, DemError(f"{exc} (no rerun: {type(why).__name__}: {why})")
                if deck_text is None:
                    # The failed folder shows the last error where `_failed_reason` reads it.
                    for f in list(kept.iterdir()):
                        f.rename(tmp / f.name)
                    kept.rmdir()
                    raise exc from None
                deck.write_text(deck_text)
        results = finish(tmp)
        if rerun is not None:
            results = {**results, "attempts": len(errors) + 1, "attempt_errors": errors}
        info = {
            **record,
            "kind": kind,
            "key": key,
            "wall_s": time.time() - t0,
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
    except BaseException:
        # Keep the failed folder for inspection under a name that never looks complete.
        failed = root / f".{kind}-{key}.failed"
        shutil.rmtree(failed, ignore_errors=True)
        tmp.rename(failed)
        raise
    (tmp / "stage.json").write_text(json.dumps(info, indent=2, allow_nan=False))
    try:
        tmp.rename(final)  # atomic; fails if a concurrent run finished the same stage first
    except OSError:
        info, problem = check_stage(final, record)
        if problem is not None:
            raise DemError(f"cannot store stage {kind}-{key} in {root} ({problem})") from None
        shutil.rmtree(tmp, ignore_errors=True)
    if progress:
        progress(label, total, total)
    return Stage(kind, key, final, info)
