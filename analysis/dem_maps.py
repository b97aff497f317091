"""The paper's map protocol applied to DEM impacts: per-cell outcome fractions over the
impact locations, the behaviour map shaded by fraction, and the separation lines fitted to
the DEM maps (what the paper fitted).

The paper's behaviour maps (Fig. behavemap) show, per (gravity, gamma_s, speed, angle),
"an average of the behavior of the impactor from three different initial locations". Here a
cell's colour mixes the paper's colours (black full-stop, red roll-out, white ricochet, grey
unresolved) in proportion to its fractions, and its `outcome` is the majority outcome
among its resolved impacts (used for boundary points and fits).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.colors import to_rgb

from drft import OUTCOMES, ParameterError

from .figures import OUTCOME_COLOURS
from .separation import fit_separation

__all__ = [
    "CELL_KEYS",
    "CELL_UNITS",
    "cell_fractions",
    "cell_colours",
    "fraction_maps",
    "dem_separation_fits",
]

#: Columns that name one cell of a map.
CELL_KEYS = ("gravity", "g", "gamma_s", "speed", "angle_deg")

#: Units of the columns of `cell_fractions`.
CELL_UNITS = {
    "gravity": "",
    "g": "m/s^2",
    "gamma_s": "J/m^2",
    "speed": "m/s",
    "angle_deg": "deg",
    "froude": "-",
    "n": "- (impacts in the cell)",
    **{f"f_{o.replace('-', '_')}": "- (fraction of the cell's impacts)" for o in OUTCOMES},
    "outcome": "majority of the resolved impacts (ties: ricochet > roll-out > full-stop)",
}

# Majority ties are broken towards the outcome of higher energy, the order of the paper's
# separation lines (ricochet above roll-out above full-stop).
_TIE_ORDER = ("ricochet", "roll-out", "full-stop")


def cell_fractions(frame: pd.DataFrame) -> pd.DataFrame:
    """Outcome fractions per map cell over its impacts (one per initial location).

    Arguments:
        frame: impacts in the sweep schema (`analysis.compare.dem_map_frame`): columns
            `gravity`, `g`, `gamma_s`, `speed`, `angle_deg`, `froude`, `outcome`.

    Returns:
        One row per cell (`CELL_UNITS`): the cell keys, `froude`, `n`, the fraction of each
        outcome `f_full_stop`, `f_roll_out`, `f_ricochet`, `f_unresolved`, and `outcome`
        (majority of the resolved impacts; `unresolved` if none is resolved).

    Raises:
        ParameterError: an empty frame, a missing column, or an unknown outcome.
    """
    need = [*CELL_KEYS, "froude", "outcome"]
    if frame is None or len(frame) == 0:
        raise ParameterError("frame", "empty", "a table of DEM impacts with columns " + ", ".join(need))
    missing = [c for c in need if c not in frame.columns]
    if missing:
        raise ParameterError("frame", f"missing columns {missing}", "columns " + ", ".join(need))
    bad = sorted(set(frame["outcome"]) - set(OUTCOMES))
    if bad:
        raise ParameterError("outcome", bad[0], f"one of {OUTCOMES}")
    rows = []
    for key, cell in frame.groupby(list(CELL_KEYS), sort=True):
        counts = cell["outcome"].value_counts()
        n = int(len(cell))
        row = dict(zip(CELL_KEYS, key, strict=True))
        row["froude"] = float(cell["froude"].mean())
        row["n"] = n
        for o in OUTCOMES:
            row[f"f_{o.replace('-', '_')}"] = float(counts.get(o, 0)) / n
        resolved = [(int(counts.get(o, 0)), -_TIE_ORDER.index(o), o) for o in _TIE_ORDER if counts.get(o, 0)]
        row["outcome"] = max(resolved)[2] if resolved else "unresolved"
        rows.append(row)
    return pd.DataFrame(rows)


def cell_colours(cells: pd.DataFrame) -> np.ndarray:
    """RGB colour of each cell [0, 1]: the paper's outcome colours mixed by fraction."""
    rgb = np.zeros((len(cells), 3))
    for o in OUTCOMES:
        rgb += cells[f"f_{o.replace('-', '_')}"].to_numpy()[:, None] * np.asarray(to_rgb(OUTCOME_COLOURS[o]))
    return np.clip(rgb, 0.0, 1.0)


def fraction_maps(cells: pd.DataFrame, ax=None):
    """Behaviour maps shaded by outcome fraction: rows gravity (Earth on top), columns
    gamma_s, x the Froude number, y the angle; each cell a rectangle of its mixed colour,
    its impact count written when it is not the map's usual one.

    Arguments:
        cells: `cell_fractions` output.
        ax: an array of axes with one row per gravity and one column per gamma_s, or None.

    Returns:
        The figure.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    if len(cells) == 0:
        raise ParameterError("cells", "empty", "the output of cell_fractions")
    order = {"earth": 0, "moon": 1, "bennu": 2}
    gravities = sorted(cells["gravity"].unique(), key=lambda s: order.get(s, 9))
    gammas = sorted(cells["gamma_s"].unique())
    if ax is None:
        fig, ax = plt.subplots(
            len(gravities),
            len(gammas),
            figsize=(max(5.0, 3.2 * len(gammas)), 2.6 * len(gravities) + 0.8),
            squeeze=False,
            constrained_layout=True,
        )
    else:
        ax = np.atleast_2d(ax)
        fig = ax.flat[0].figure
    usual = int(cells["n"].mode().iloc[0])
    for i, grav in enumerate(gravities):
        for j, gs in enumerate(gammas):
            a = ax[i, j]
            sub = cells[(cells["gravity"] == grav) & (cells["gamma_s"] == gs)]
            fr_edges = _edges(np.sort(sub["froude"].unique()))
            th_edges = _edges(np.sort(sub["angle_deg"].unique()))
            fr_vals, th_vals = np.sort(sub["froude"].unique()), np.sort(sub["angle_deg"].unique())
            # Cells meet half-way between grid values (the grid need not be uniform), so no
            # white gap between them can be read as a ricochet.
            a.set_facecolor("0.85")
            for (_, r), colour in zip(sub.iterrows(), cell_colours(sub), strict=True):
                i_f, i_t = (
                    int(np.searchsorted(fr_vals, r["froude"])),
                    int(np.searchsorted(th_vals, r["angle_deg"])),
                )
                x0, x1, y0, y1 = fr_edges[i_f], fr_edges[i_f + 1], th_edges[i_t], th_edges[i_t + 1]
                a.add_patch(
                    Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor=colour, edgecolor="0.75", linewidth=0.3)
                )
                if r["n"] != usual:
                    a.text(
                        r["froude"],
                        r["angle_deg"],
                        str(int(r["n"])),
                        ha="center",
                        va="center",
                        fontsize=5,
                        color="0.5",
                    )
            a.set_xlim(fr_edges[0], fr_edges[-1])
            a.set_ylim(th_edges[0], th_edges[-1])
            a.set_title(f"{grav}, gamma_s = {gs:g} J/m^2", fontsize=8)
            if i == len(gravities) - 1:
                a.set_xlabel("Fr = v / sqrt(g a)")
            if j == 0:
                a.set_ylabel("angle [deg]")
    handles = [Patch(facecolor=OUTCOME_COLOURS[o], edgecolor="0.5", label=o) for o in OUTCOMES]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(OUTCOMES), fontsize=7)
    fig.suptitle(
        f"DEM behaviour maps: outcome fractions over {usual} impact location(s) per cell", fontsize=8
    )
    return fig


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges half-way between sorted grid values (one value: +-0.5 around it)."""
    if len(values) == 1:
        return np.array([values[0] - 0.5, values[0] + 0.5])
    mid = 0.5 * (values[1:] + values[:-1])
    return np.concatenate([[values[0] - (mid[0] - values[0])], mid, [values[-1] + (values[-1] - mid[-1])]])


def dem_separation_fits(cells: pd.DataFrame, *, fit_cg: bool = False) -> pd.DataFrame:
    """The paper's separation lines theta^2 = A - B / pi5^2 fitted to the DEM maps' majority
    outcomes, jointly over every (gravity, gamma_s) map, for both lines.

    Returns:
        One row per line (`rc`, `ro`) with the fit's A, B (c_g), errors, point count and rms
        residual [rad^2], or the reason it could not be fitted (`error`).
    """
    out = []
    for line in ("rc", "ro"):
        try:
            out.append({"line": line, **fit_separation(cells, line, fit_cg=fit_cg), "error": ""})
        except ParameterError as exc:  # too few boundary points on a small map: say so
            out.append({"line": line, "error": str(exc)})
    return pd.DataFrame(out)
