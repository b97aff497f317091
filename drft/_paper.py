"""The paper's constants, in one place: gravities, the disc and bed, the maps' grid,
cohesions, the tensile fit, the plate coefficients and the grain material.

Everything here is what the paper (Yeo et al., the DRFT-with-cohesion study drft
reproduces) states; the rest of drft uses these as defaults and `analysis` compares
against them. Names carry `PAPER_` where a value is only the paper's choice; the
defaults that drft keeps under their own names (`drft.GRAVITY`, `drft.IMPACTOR_RADIUS`,
...) are these same objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._errors import check_positive, check_range

__all__ = [
    "PAPER_GRAVITY",
    "PAPER_IMPACTOR_RADIUS",
    "PAPER_GRAIN_DENSITY",
    "PAPER_PACKING_FRACTION",
    "PAPER_ALPHA_X",
    "PAPER_SPEEDS",
    "PAPER_ANGLES",
    "PAPER_GAMMA_S",
    "PAPER_SIGMA_LISTED",
    "PAPER_TENSILE_FIT",
    "PAPER_ALPHA_LAMBDA",
    "GrainMaterial",
    "PAPER_MATERIAL",
]

#: Gravities of the paper's Table gravity [m/s^2].
PAPER_GRAVITY: dict[str, float] = {"earth": 9.81, "moon": 1.625, "bennu": 6.27e-5}
#: Impactor disc radius a [m].
PAPER_IMPACTOR_RADIUS: float = 7.58e-3
#: Grain (and impactor) material density [kg/m^3].
PAPER_GRAIN_DENSITY: float = 2600.0
#: Packing fraction used for the critical density rho_c = phi rho_grain [-].
PAPER_PACKING_FRACTION: float = 0.82
#: The Earth, cohesionless alpha_x of a vertical plate (Table alpha_lambda) [N/m^3].
PAPER_ALPHA_X: float = 1.12e6
#: Earth impact speeds of the behaviour maps [m/s]: 1.0 to 7.0 in steps of 0.5.
PAPER_SPEEDS: tuple[float, ...] = tuple(1.0 + 0.5 * i for i in range(13))
#: Impact angles of the behaviour maps [deg]: 20 to 70 in steps of 5.
PAPER_ANGLES: tuple[float, ...] = tuple(20.0 + 5.0 * i for i in range(11))
#: Surface energy densities of the DEM beds [J/m^2].
PAPER_GAMMA_S: tuple[float, ...] = (0.0, 0.1, 0.2, 1.0)
#: Tensile strengths listed for PAPER_GAMMA_S [Pa]; they disagree with the paper's own fit
#: (`PAPER_TENSILE_FIT`) except at 1.0 J/m^2.
PAPER_SIGMA_LISTED: tuple[float, ...] = (0.0, 0.0133, 0.1319, 26.9339)
#: The tensile fit log10 sigma [Pa] = slope log10 gamma_s [J/m^2] + intercept.
PAPER_TENSILE_FIT: dict[str, float] = {"slope": 1.4354, "intercept": 1.4303}
#: Table alpha_lambda: (gravity, gamma_s [J/m^2], alpha_x [N/cm^3], alpha_z [N/cm^3],
#: lambda [-]), alpha as printed.
PAPER_ALPHA_LAMBDA: tuple[tuple[str, float, float, float, float], ...] = (
    ("earth", 0.0, 1.12, -4.75e-2, 0.92),
    ("earth", 1.0, 1.10, -3.09e-2, 0.96),
    ("bennu", 0.0, 1.70e-5, -3.23e-4, 0.71),
    ("bennu", 0.2, 9.20e-5, -2.30e-2, 0.73),
)


@dataclass(frozen=True)
class GrainMaterial:
    """Grain material of the paper's Table grain_mat_prop and its Eq. 1 (defaults: the paper's).

    Attributes:
        youngs_modulus: E [Pa].
        poisson: Poisson ratio nu [-].
        density: grain density [kg/m^3].
        friction: Coulomb friction coefficient [-].
        eta_n0: mass-velocity normal damping coefficient [1/s].
        restitution_nominal: restitution the paper's table lists [-]; the contact law with
            eta_n0 = 500 1/s does not give it.
    """

    youngs_modulus: float = 64e9
    poisson: float = 0.2
    density: float = PAPER_GRAIN_DENSITY
    friction: float = 0.84
    eta_n0: float = 500.0
    restitution_nominal: float = 0.66

    def __post_init__(self) -> None:
        check_positive("youngs_modulus", self.youngs_modulus, "Pa")
        check_range("poisson", self.poisson, -1.0, 0.5, lo_open=True, hi_open=True)
        check_positive("density", self.density, "kg/m^3")
        check_range("friction", self.friction, 0.0, 1e4)
        check_range("eta_n0", self.eta_n0, 0.0, math.inf, hi_open=True, unit="1/s")

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson))

    @property
    def effective_modulus(self) -> float:
        """E_eff of two grains of this material, ((1-nu^2)/E * 2)^-1 [Pa]."""
        return 1.0 / (2.0 * (1.0 - self.poisson**2) / self.youngs_modulus)

    @property
    def tangential_modulus(self) -> float:
        """G_eff of two grains of this material, (2 (2 - nu)(1 + nu) / E * 2)^-1 [Pa]: the
        Mindlin tangential stiffness of a contact of radius a is 8 G_eff a (LAMMPS's
        `tangential mindlin NULL`)."""
        return 1.0 / (4.0 * (2.0 - self.poisson) * (1.0 + self.poisson) / self.youngs_modulus)


#: The paper's grain material.
PAPER_MATERIAL = GrainMaterial()
