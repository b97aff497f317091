"""analysis: tables, files, figures and the `drft` command line on top of `drft`.

The numerics stay in `drft/`; this layer turns them into DataFrames, CSV/JSON files written
whole-or-nothing, matplotlib figures (functions take `ax=None` and return the figure) and
the command line.
"""


from .tables import SWEEP_UNITS, TRAJECTORY_UNITS, run_sweep, summary, sweep_frame, trajectory_frame

__all__ = ["SWEEP_UNITS", "TRAJECTORY_UNITS", "run_sweep", "summary", "sweep_frame", "trajectory_frame"]
