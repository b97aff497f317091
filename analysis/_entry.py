"""Entry point of the `drft` command: the process-wide settings, then `analysis.cli.main`.

The command line runs drft's solvers from cached, exported executables, so a second
`drft simulate` skips tracing and compiling. Two settings make that possible and must be
made before equinox (and so drft) is imported, which is why they live here and not in the
library: a notebook that imports drft keeps equinox's default runtime checks and traces
its solvers as usual.

- `EQX_ON_ERROR=nan`: equinox's runtime error checks (`eqx.error_if`) return NaN instead of
  raising through a host callback; an executable with host callbacks can neither be
  exported nor persistently cached. No outcome is lost to it: drft turns any non-finite
  number in a solution into status `failed` (`drft.simulate`, the sweeps), which is
  reported as unresolved, never as an outcome, and the command line exits 1.
- `DRFT_EXPORT_CACHE`: the folder of the exported solvers (`drft._simulate._exported`);
  default `~/.cache/drft/export`. The JAX persistent compilation cache (`DRFT_JAX_CACHE`,
  set up by `analysis.cli`) keeps their compiled code.

Both are defaults only: values already in the environment win.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["main"]


def main() -> int:
    """Set the command line's process-wide defaults and run `analysis.cli.main` (its exit code)."""
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    os.environ.setdefault("DRFT_EXPORT_CACHE", str(Path.home() / ".cache" / "drft" / "export"))
    from analysis.cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
