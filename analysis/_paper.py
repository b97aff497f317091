"""Light constants of the paper's figures, importable without matplotlib, scipy or sympy
(the command line builds its parser from them)."""

from __future__ import annotations

__all__ = [
    "CONTOUR_FROUDE",
    "CONTOUR_ANGLE",
    "CONTOUR_COHESIONS_EARTH",
    "COLLAPSE_FROUDE",
    "COLLAPSE_ANGLE",
    "COLLAPSE_COHESION_EARTH",
]

#: The paper's Figure matlab_implementation: Froude number, angle [deg] and Earth cohesions [Pa].
CONTOUR_FROUDE: float = 25.7
CONTOUR_ANGLE: float = 40.0
CONTOUR_COHESIONS_EARTH: tuple[float, ...] = (0.0, 1000.0)

#: The numerical collapse check (`analysis.scaling.numerical_collapse`): Froude number,
#: angle [deg] and Earth cohesive traction [Pa].
COLLAPSE_FROUDE: float = 8.0
COLLAPSE_ANGLE: float = 40.0
COLLAPSE_COHESION_EARTH: float = 300.0
