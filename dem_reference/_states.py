"""Bundled bed states: finished bed stages shipped with the package, restored into a cache
that lacks them instead of being recomputed.

A bed at the paper's stiffness at Bennu relaxes for about 31 million steps (half an hour to
an hour on one core here) before any impact can start from it, and a stage cache does not
survive a fresh machine. Such beds are bundled whole: `STATES_DIR/<kind>-<key>.tar.gz` holds the
stage's folder as the cache keeps it (the LAMMPS restart and data files, the deck, the log
and `stage.json` with its parameters, checksums and seal). When a stage is missing from the
cache, `_cache._stage` restores its bundled state, if there is one, and uses it only if it
passes `check_stage` as a computed stage must (its parameters hash to the key, the seal,
every file's sha256); a state that fails is discarded and the stage is computed.

Only beds are bundled (`BED_KINDS`): impacts, plates and tensile tests are evidence, and
their bundle is the exported tables.
"""

from __future__ import annotations

import gzip
import io
import os
import shutil
import tarfile
import uuid
from pathlib import Path

from drft._errors import ParameterError

__all__ = ["BED_KINDS", "STATES_DIR", "bundle_state", "bundled_states", "restore_state"]

#: Where the bundled states are (`<kind>-<key>.tar.gz`).
STATES_DIR = Path(__file__).parent / "data" / "states"

#: The stage kinds a state may be bundled for: the beds.
BED_KINDS = ("settle", "gravity", "cohesion", "similar", "relax", "ramp")

_SUFFIX = ".tar.gz"
_LOCK = ".lock"


def bundled_states(states: Path | None = None) -> list[str]:
    """The stages (`<kind>-<key>`) whose states are bundled in `states` (default
    `STATES_DIR`), sorted."""
    folder = Path(states) if states is not None else STATES_DIR
    if not folder.is_dir():
        return []
    return sorted(p.name.removesuffix(_SUFFIX) for p in folder.glob(f"*{_SUFFIX}"))


def bundle_state(folder: Path, states: Path | None = None) -> Path:
    """Bundle the finished bed stage in `folder` (a cache folder `<kind>-<key>`, checked
    with `check_stage`) as `<states>/<kind>-<key>.tar.gz`, written whole or not at all.

    Arguments:
        folder: the stage's folder in a stage cache.
        states: where the states go (default `STATES_DIR`).

    Returns:
        The archive's path.

    Raises:
        ParameterError: `folder` is not a finished, sound stage of a bed kind (`BED_KINDS`).
    """
    from ._cache import check_stage

    folder = Path(folder)
    kind = folder.name.split("-", 1)[0]
    if kind not in BED_KINDS:
        raise ParameterError(
            "stage", folder.name, f"a bed stage folder <kind>-<key>, kind one of {BED_KINDS}"
        )
    if not folder.is_dir():
        raise ParameterError("stage", str(folder), "a finished stage folder in the cache")
    info, problem = check_stage(folder)
    if problem is not None or info is None or "files" not in info:
        raise ParameterError(
            "stage", str(folder), f"a sound stage with checksummed files ({problem or 'unsealed'})"
        )
    out = Path(states) if states is not None else STATES_DIR
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"{folder.name}{_SUFFIX}"
    tmp = out / f".{folder.name}.{uuid.uuid4().hex[:8]}.tmp"
    try:
        # Files in name order with fixed metadata and a gzip header without a time stamp,
        # so one stage always packs to the same bytes.
        with open(tmp, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as gz:
            with tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar:
                for name in ["stage.json", *sorted(info["files"])]:
                    data = (folder / name).read_bytes()
                    member = tarfile.TarInfo(name)
                    member.size, member.mtime, member.mode = len(data), 0, 0o644
                    tar.addfile(member, io.BytesIO(data))
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def restore_state(
    kind: str, key: str, root: Path, record: dict, states: Path | None = None
) -> tuple[Path, dict] | None:
    """Restore the bundled state of stage `<kind>-<key>` into the cache `root`, if one is
    bundled and it passes `check_stage` against `record` (the parameters the caller hashes).

    The archive is unpacked into a private folder of `root` (made if missing; flat files
    only: no paths, links or devices) and renamed into place once checked, so the cache
    never holds a part of it. Returns (the stage's folder, its checked record), or None: no
    state bundled, the state failed its check (it is then discarded, and the caller computes
    the stage), or the cache cannot be written (the caller's own write then says why).
    """
    from ._cache import check_stage

    archive = (Path(states) if states is not None else STATES_DIR) / f"{kind}-{key}{_SUFFIX}"
    if not archive.is_file():
        return None
    root = Path(root)
    final = root / f"{kind}-{key}"
    if final.is_dir():
        # Restored before (a plan prices many tasks from one bed) or by another process.
        info, problem = check_stage(final, record)
        return (final, info) if problem is None else None
    work = root / f".{kind}-{key}.restore-{uuid.uuid4().hex[:8]}"
    folder = work / f"{kind}-{key}"
    try:
        folder.mkdir(parents=True)
        with tarfile.open(archive, "r:gz") as tar:
            for member in tar.getmembers():
                name = member.name
                if not member.isfile() or "/" in name or "\\" in name or name in ("", ".", "..", _LOCK):
                    return None
                src = tar.extractfile(member)
                if src is None:
                    return None
                (folder / name).write_bytes(src.read())
        info, problem = check_stage(folder, record)
        if problem is not None or info is None:
            return None
        try:
            folder.rename(final)
        except OSError:
            # Another process put the stage in place meanwhile: theirs counts, if sound.
            info, problem = check_stage(final, record)
            return (final, info) if problem is None else None
        return final, info
    except (OSError, tarfile.TarError, EOFError):
        return None
    finally:
        shutil.rmtree(work, ignore_errors=True)
