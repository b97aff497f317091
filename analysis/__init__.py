"""analysis: tables, files, figures and the `drft` command line on top of `drft`.

The numerics stay in `drft/`; this layer turns them into DataFrames, CSV/JSON files written
whole-or-nothing, matplotlib figures (functions take `ax=None` and return the figure) and
the command line.
"""

import os as _os

# Equinox's runtime checks otherwise compile to host callbacks, and JAX does not write
# programs with host callbacks to its persistent compilation cache (which the CLI uses so a
# second `drft simulate` starts fast). drft's solver checks diffrax's result codes itself
# (throw=False), so NaN-on-error loses nothing. Must be set before equinox is imported.
_os.environ.setdefault("EQX_ON_ERROR", "nan")

from .tables import SWEEP_UNITS, TRAJECTORY_UNITS, run_sweep, summary, sweep_frame, trajectory_frame

__all__ = ["SWEEP_UNITS", "TRAJECTORY_UNITS", "run_sweep", "summary", "sweep_frame", "trajectory_frame"]
