"""`drft reproduce`: the study from the bundled DEM reference and fresh DRFT computations.

Three steps, each in its own module: `analysis.study.compute_study` runs the simulations,
sweeps and fits and returns a `Study` of tables; `analysis.claims.judge_study` puts each
claim of the paper next to what was measured and gives a verdict;
`analysis.report.render_report` writes the figures, the CSV behind each and `report.md`,
one function per section. `reproduce` does the three in turn.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import drft

from ._io import check_output_path
from .claims import judge_study
from .report import render_report
from .study import compute_study

__all__ = ["reproduce"]


def reproduce(
    out: Path,
    *,
    quick: bool = False,
    fmt: str = "png",
    data_dir: Path | None = None,
    log: Callable[[str], None] = print,
) -> Path:
    """Compute the study, judge it and write the report folder `out`; returns the path of `report.md`.

    `quick` (a few minutes on 2 cores): see `compute_study`. The full run takes 25 to 35
    minutes on 2 cores, most of it the held-out skill's fits (`analysis.skill.REPRODUCE_MODELS`).
    Both compare the bundled DEM maps with DRFT on the same grid.

    Raises:
        drft.ParameterError: `out` cannot be a folder written to (checked first), `fmt`
            unknown, or `data_dir` not a DEM reference.
    """
    out = check_output_path(out, parameter="out", directory=True)
    if fmt not in ("png", "pdf", "svg"):
        raise drft.ParameterError("fmt", fmt, "png, pdf or svg")
    study = compute_study(quick=quick, data_dir=data_dir, log=log)
    return render_report(study, judge_study(study), out, fmt=fmt)
