"""Further `drft` subcommands (scaling, maps, DEM), registered by `analysis.cli`."""

from __future__ import annotations

import argparse

__all__ = ["FailedComputation", "HANDLERS", "add_commands"]


class FailedComputation(RuntimeError):
    """A computation failed (a LAMMPS error, say); the CLI exits 1 with this message."""


HANDLERS: dict = {}


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the subcommands of this module to the `drft` parser."""
