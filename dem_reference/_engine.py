"""Loading LAMMPS from the PyPI wheels and running decks in a worker process.

`liblammps.so` from the `lammps` wheel finds `libmpi.so.12` from the `mpich` wheel only if
that library is loaded first (measured with this LAMMPS build), so every entry point goes through
`load_lammps`. Decks run in a child process (`python .../dem_reference/_worker.py`), optionally
under the wheel's `mpirun`: a LAMMPS error then cannot take the calling Python down, and
its message comes back as a `DemError`. The worker is started by its path, not as
`-m dem_reference._worker`: that would import the package, and with it JAX and pandas, in
every LAMMPS run (3 CPU-seconds each, measured; the 120-grain test beds' stages take less).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import importlib.metadata
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["DemError", "load_lammps", "lammps_version", "run_deck"]

_LOADED = False

#: The worker script a deck runs in (`run_deck`); it imports this module alone.
WORKER = Path(__file__).resolve().with_name("_worker.py")


class DemError(RuntimeError):
    """A LAMMPS run failed; the message carries LAMMPS's own error text."""


def _mpich_library() -> str:
    try:
        files = importlib.metadata.files("mpich") or []
    except importlib.metadata.PackageNotFoundError:
        raise DemError("the DEM needs the PyPI wheels 'lammps' and 'mpich': pip install '.[dem]'") from None
    for f in files:
        if str(f).endswith("libmpi.so.12"):
            return str(f.locate())
    raise DemError("the mpich wheel has no libmpi.so.12")


def load_lammps():
    """Return the `lammps.lammps` class, loading the MPI library it needs first."""
    global _LOADED
    if not _LOADED:
        ctypes.CDLL(_mpich_library(), mode=ctypes.RTLD_GLOBAL)
        _LOADED = True
    try:
        from lammps import lammps
    except ImportError:
        raise DemError("the DEM needs the PyPI wheels 'lammps' and 'mpich': pip install '.[dem]'") from None
    return lammps


def lammps_version() -> str:
    """The installed LAMMPS version (wheel version and library date)."""
    lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return f"{importlib.metadata.version('lammps')} ({lmp.version()})"
    finally:
        lmp.close()


def _mpirun() -> str:
    here = Path(sys.executable).parent / "mpirun"
    found = str(here) if here.exists() else shutil.which("mpirun")
    if not found:
        raise DemError("ranks > 1 needs the mpich wheel's mpirun on PATH")
    return found


def _prctl():
    """libc's `prctl`, resolved in the parent (None off Linux): the child between fork and
    exec must not load libraries, since another thread may hold the loader's lock."""
    global _PRCTL
    if _PRCTL is None and sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            _PRCTL = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    return _PRCTL


_PRCTL = None


def _die_with_parent(parent: int | None = None) -> None:
    """In the child before exec: on Linux, ask for SIGTERM when the parent dies. A parent
    killed outright (SIGKILL, SIGTERM: no Python exception, so no `terminate` below) would
    otherwise leave LAMMPS running an orphan stage nobody will store (measured: a 12-minute
    bed relaxation burning a core after its Dask driver was killed), holding its stage's
    build lock (`_cache`). `parent`: the parent's pid; a parent that died before the
    request (no signal comes then) ends the child here."""
    if _PRCTL is not None:
        _PRCTL(1, 15)  # PR_SET_PDEATHSIG, SIGTERM
        if parent is not None and os.getppid() != parent:
            os._exit(1)


_STEP_LINE = re.compile(r"^\s*(\d+)\s")


def run_deck(
    deck: Path,
    *,
    ranks: int = 1,
    progress: Callable[[int], None] | None = None,
    poll_s: float = 1.0,
    keep_fds: tuple[int, ...] = (),
) -> None:
    """Run a LAMMPS input file in a worker process, in the deck's folder.

    Arguments:
        deck: the input file; its log goes to `deck.with_suffix('.log')`.
        ranks: MPI ranks (the deck itself sets `processors * 1 1`).
        progress: called with the latest thermo step read from the log.
        poll_s: how often the log is read for progress [s].
        keep_fds: file descriptors the worker inherits (a stage's build lock, `_cache`:
            held by LAMMPS too, it is released only when the last of them stops).

    Raises:
        DemError: LAMMPS stopped with an error; the message is LAMMPS's.
    """
    if ranks < 1:
        raise DemError(f"ranks = {ranks!r} is invalid; accepted: integer >= 1")
    deck = Path(deck).resolve()
    log = deck.with_suffix(".log")
    cmd = [sys.executable, str(WORKER), str(deck), str(log)]
    if ranks > 1:
        cmd = [_mpirun(), "-np", str(ranks), *cmd]
    env = dict(os.environ)
    # Keep BLAS/OpenMP threads off the cores the MPI ranks use.
    env.setdefault("OMP_NUM_THREADS", "1")
    err_path = deck.with_suffix(".stderr")
    with open(err_path, "w") as err:
        _prctl()
        proc = subprocess.Popen(
            cmd,
            cwd=deck.parent,
            stdout=subprocess.DEVNULL,
            stderr=err,
            env=env,
            preexec_fn=functools.partial(_die_with_parent, os.getpid()),
            pass_fds=keep_fds,
        )
        try:
            while True:
                # Waiting (not sleeping) returns as the run ends: a sleep would add half a
                # poll to every stage, seconds over the many short stages of a test bed.
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(poll_s)
                if proc.returncode is not None:
                    break
                if progress is not None and log.exists():
                    step = _last_step(log)
                    if step is not None:
                        progress(step)
        except BaseException:
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
    if proc.returncode != 0:
        message = err_path.read_text(errors="replace").strip()
        lammps_lines = [ln for ln in message.splitlines() if "ERROR" in ln]
        text = lammps_lines[0] if lammps_lines else (message.splitlines() or ["?"])[-1]
        raise DemError(f"LAMMPS run {deck.name} failed (exit {proc.returncode}): {text}")


def _last_step(log: Path) -> int | None:
    try:
        with open(log, "rb") as fh:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 4096))
            tail = fh.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(tail):
        m = _STEP_LINE.match(line)
        if m:
            return int(m.group(1))
    return None
