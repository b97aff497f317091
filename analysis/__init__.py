"""analysis: tables, files, figures and the `drft` command line on top of `drft`.

The numerics stay in `drft/`; this layer turns them into DataFrames, CSV/JSON files written
whole-or-nothing, matplotlib figures (functions take `ax=None` and return the figure) and
the command line.

Importing `analysis` (or `analysis.cli`) loads neither drft, jax nor pandas: the public
names below are resolved on first use, so the command line pays only for what a
subcommand needs.
"""

from __future__ import annotations

import importlib

#: Public name -> submodule that defines it.
_LAZY = {
    name: "tables"
    for name in ("SWEEP_UNITS", "TRAJECTORY_UNITS", "run_sweep", "summary", "sweep_frame", "trajectory_frame")
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    """Resolve a public name from its submodule on first access (PEP 562)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
