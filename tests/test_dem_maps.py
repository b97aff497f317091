"""The paper's map protocol on DEM impacts: fractions per cell, shading, separation fits."""

import math

import numpy as np
import pandas as pd
import pytest

import drft
from analysis.dem_maps import cell_colours, cell_fractions, dem_separation_fits, fraction_maps
from analysis.separation import pi5


def _impacts(outcomes_per_cell):
    rows = []
    for (speed, angle), outs in outcomes_per_cell.items():
        for o in outs:
            rows.append(
                {
                    "gravity": "earth",
                    "g": 9.81,
                    "gamma_s": 0.0,
                    "speed": speed,
                    "angle_deg": angle,
                    "froude": speed / math.sqrt(9.81 * drft.IMPACTOR_RADIUS),
                    "outcome": o,
                }
            )
    return pd.DataFrame(rows)


def test_fractions_majority_and_colours():
    cells = cell_fractions(
        _impacts(
            {
                (1.0, 20.0): ["full-stop", "full-stop", "full-stop"],
                (2.0, 20.0): ["roll-out", "ricochet", "unresolved"],
                (3.0, 20.0): ["roll-out", "roll-out", "ricochet"],
            }
        )
    )
    assert list(cells["n"]) == [3, 3, 3]
    fr = cells[[c for c in cells.columns if c.startswith("f_")]].sum(axis=1)
    np.testing.assert_allclose(fr, 1.0)
    # Ties go to the higher-energy outcome; unresolved impacts do not vote.
    assert list(cells["outcome"]) == ["full-stop", "ricochet", "roll-out"]
    rgb = cell_colours(cells)
    np.testing.assert_allclose(rgb[0], [0, 0, 0])
    # one third each of red, white and grey 0.6
    np.testing.assert_allclose(rgb[1], [(1 + 1 + 0.6) / 3, (0 + 1 + 0.6) / 3, (0 + 1 + 0.6) / 3])
    fig = fraction_maps(cells)
    assert len(fig.axes) == 1


def test_refuses_empty_and_unknown_outcomes():
    with pytest.raises(drft.ParameterError, match="frame = 'empty'"):
        cell_fractions(pd.DataFrame())
    with pytest.raises(drft.ParameterError, match="outcome = 'banana'"):
        cell_fractions(_impacts({(1.0, 20.0): ["banana"]}))


def test_separation_fit_recovers_a_line_from_three_location_cells():
    # A synthetic map whose majority outcome follows theta^2 = A - B / pi5^2 (rc line),
    # with one of the three locations of each cell flipped: the majority keeps the line.
    A, B = 0.9, 40.0
    speeds = np.linspace(1.0, 7.0, 13)
    angles = np.arange(20.0, 71.0, 5.0)
    cells = {}
    for v in speeds:
        th = math.degrees(math.sqrt(max(A - B / pi5(v, 9.81, 0.0) ** 2, 0.0)))
        for ang in angles:
            o = "ricochet" if ang < th else "roll-out"
            flip = "roll-out" if o == "ricochet" else "ricochet"
            cells[(v, ang)] = [o, o, flip]
    fits = dem_separation_fits(cell_fractions(_impacts(cells))).set_index("line")
    assert fits.loc["rc", "error"] == ""
    assert fits.loc["rc", "A"] == pytest.approx(A, rel=0.1)
