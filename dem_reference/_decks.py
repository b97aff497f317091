"""LAMMPS input decks, generated from the typed parameter sets.

LAMMPS is 2D in the x-y plane: its y is drft's z (up). Every deck is written next to its
outputs so a run can be read and re-run by hand. Units are SI; in 2D LAMMPS gives forces
and masses per metre of out-of-plane length (masses set with `density/disc`).
"""

from __future__ import annotations

import math

import numpy as np

from ._params import BedSpec, Numerics

__all__ = ["DECK_VERSION", "contact_model", "grains_data"]

#: Bumped whenever the generated decks change meaning, so cached stages are redone.
DECK_VERSION = 4


def contact_model(bed: BedSpec, gamma_s: float) -> str:
    """`pair_coeff` model words for paper Eq. 1 (Hertz + DMT + mass-velocity damping)."""
    m = bed.material
    normal = (
        f"dmt {m.youngs_modulus:.10g} {m.eta_n0:.10g} {m.poisson:.10g} {gamma_s:.10g}"
        if gamma_s > 0
        else f"hertz/material {m.youngs_modulus:.10g} {m.eta_n0:.10g} {m.poisson:.10g}"
    )
    return f"{normal} tangential mindlin NULL 1.0 {m.friction:.10g} damping mass_velocity"


def grains_data(bed: BedSpec) -> tuple[str, np.ndarray]:
    """A LAMMPS data file of loosely placed grains above the floor, and their radii [m].

    Grains sit on a jittered square lattice of pitch 2.1 r_max (no overlaps), low enough
    that they settle in a fraction of a second under Earth gravity.
    """
    rng = np.random.default_rng(bed.seed)
    radii = rng.uniform(bed.r_min, bed.r_max, bed.n_grains)
    pitch = 2.1 * bed.r_max
    ncol = max(1, int(bed.width // pitch))
    jitter = 0.5 * (pitch - 2 * bed.r_max)
    lines = []
    for i, r in enumerate(radii):
        row, col = divmod(i, ncol)
        x = (col + 0.5) * (bed.width / ncol) + rng.uniform(-jitter, jitter)
        y = bed.r_max * 1.05 + row * pitch + rng.uniform(-jitter, jitter)
        # 3D density column; `set ... density/disc` fixes the 2D masses afterwards.
        lines.append(f"{i + 1} 1 {2 * r:.9e} {bed.material.density:.6g} {x:.9e} {y:.9e} 0")
    top = bed.r_max * 1.05 + (len(radii) // ncol + 1) * pitch
    height = max(bed.box_height, 1.5 * top)
    text = "\n".join(
        [
            "drft DEM bed: loose grains before settling",
            "",
            f"{bed.n_grains} atoms",
            "3 atom types",
            "",
            f"0 {bed.width:.9e} xlo xhi",
            f"0 {height:.9e} ylo yhi",
            "-5e-3 5e-3 zlo zhi",
            "",
            "Atoms # sphere",
            "",
            *lines,
            "",
        ]
    )
    return text, radii


def header(numerics: Numerics) -> str:
    return "\n".join(
        [
            "units si",
            "dimension 2",
            "processors * 1 1" if numerics.ranks > 1 else "",
        ]
    )


def interactions(bed: BedSpec, numerics: Numerics, gamma_s: float, *, multi: bool) -> str:
    """Pair style, floor, neighbour lists and the 2D integrator (no gravity)."""
    model = contact_model(bed, gamma_s)
    wall = contact_model(bed, 0.0)
    nb = "multi" if multi else "bin"
    comm = "comm_modify mode multi vel yes" if multi else "comm_modify vel yes"
    return "\n".join(
        [
            f"neighbor {numerics.skin:.6g} {nb}",
            "neigh_modify delay 0 every 1 check yes exclude type 3 3",
            comm,
            "pair_style granular",
            f"pair_coeff * * {model}",
            f"fix floor all wall/gran granular {wall} yplane 0.0 NULL",
        ]
    )


def kinetic_energy_vars(group: str) -> str:
    """Mean kinetic energy per grain of `group`, translation + rotation [J per m]."""
    return "\n".join(
        [
            f"compute ket {group} ke",
            f"compute ker {group} erotate/sphere",
            f"variable keg equal (c_ket+c_ker)/count({group})",
        ]
    )


def settle_until(
    name: str, threshold: float, min_steps: int, max_steps: int, check_every: int = 500
) -> str:
    """Run until the mean kinetic energy per grain falls below `threshold` [J per m]."""
    return "\n".join(
        [
            f"variable stop_{name} equal (step>{min_steps})*(v_keg<{threshold:.6e})",
            f"fix halt_{name} all halt {check_every} v_stop_{name} > 0.5 error continue message no",
            f"run {max_steps}",
            f"unfix halt_{name}",
        ]
    )


def thermo(every: int) -> str:
    return f"thermo {every}\nthermo_style custom step time atoms v_keg\nthermo_modify lost error norm no flush yes"


def fmt(x: float) -> str:
    return f"{x:.10g}"


def steps(duration: float, dt: float) -> int:
    return max(1, int(math.ceil(duration / dt)))
