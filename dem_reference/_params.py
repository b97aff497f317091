"""Typed parameter sets of the DEM, with the time-step rules and stable hashes.

Every stage of the pipeline is keyed by the SHA-256 of the JSON of its parameters (and of
its parent's key), so an unchanged stage is never recomputed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field

from drft._errors import ParameterError, check_positive, check_range
from drft._presets import IMPACTOR_RADIUS, PAPER_MATERIAL, GrainMaterial

__all__ = [
    "BedSpec",
    "Numerics",
    "ImpactSpec",
    "PlateSpec",
    "TensileSpec",
    "burns_time_step",
    "hertz_collision_time",
    "time_step",
    "stable_hash",
]


@dataclass(frozen=True)
class BedSpec:
    """A periodic 2D bed of polydisperse discs on a frictional floor.

    Attributes:
        n_grains: number of grains [-].
        width: periodic bed width [m].
        r_min, r_max: grain radius range, uniform [m] (paper: 0.96 to 1.44 mm).
        seed: random seed of the grain sizes and initial positions.
        fixed_layer: grains whose centre lies below this height are frozen after settling
            (the paper's fixed bottom rows) [m].
        box_height: minimum height of the simulation box; it grows to keep ejecta [m].
        ke_ratio: settling stops when the mean kinetic energy per grain falls below
            ke_ratio * m_mean g r_mean [-].
        prep_damping: extra viscous damping rate while settling and switching cohesion on,
            removed before any measurement [1/s].
        material: grain material (paper Eq. 1 and Table grain_mat_prop).
    """

    n_grains: int = 1200
    width: float = 0.16
    r_min: float = 0.96e-3
    r_max: float = 1.44e-3
    seed: int = 20261214
    fixed_layer: float = 3.6e-3
    box_height: float = 0.30
    ke_ratio: float = 1e-5
    prep_damping: float = 100.0
    material: GrainMaterial = field(default_factory=lambda: PAPER_MATERIAL)

    def __post_init__(self) -> None:
        if not (isinstance(self.n_grains, int) and self.n_grains >= 2):
            raise ParameterError("n_grains", self.n_grains, "integer >= 2")
        check_positive("width", self.width, "m")
        check_positive("r_min", self.r_min, "m")
        check_range("r_max", self.r_max, self.r_min, math.inf, hi_open=True, unit="m")
        check_positive("box_height", self.box_height, "m")
        check_positive("ke_ratio", self.ke_ratio)
        check_range("prep_damping", self.prep_damping, 0, math.inf, hi_open=True, unit="1/s")
        if self.width < 4 * self.r_max:
            raise ParameterError("width", self.width, f">= 4 r_max = {4 * self.r_max:g} m")

    @property
    def r_mean(self) -> float:
        """Mean grain radius [m]."""
        return 0.5 * (self.r_min + self.r_max)

    def disc_mass(self, r: float) -> float:
        """Mass of a grain of radius r with LAMMPS's 2D `density/disc` [kg per m]."""
        return self.material.density * math.pi * r**2


@dataclass(frozen=True)
class Numerics:
    """Numerical settings of a DEM run.

    Attributes:
        steps_per_collision: time step = Hertz collision time of the smallest grain pair at
            the run's reference speed over this number [-].
        max_kick: largest velocity the DMT pull-off may give the lightest grain in one
            step [m/s]; with extreme cohesion this, not the elastic time, sets the step
            (notes section 5: 1 us blew a 15,640 J/m^2 bed up, 0.2 us did not).
        dt_max: upper bound on the time step [s].
        ranks: MPI ranks (`processors * 1 1`).
        skin: neighbour-list skin [m].
    """

    steps_per_collision: float = 50.0
    max_kick: float = 3e-3
    dt_max: float = 5e-6
    ranks: int = 1
    skin: float = 0.4e-3

    def __post_init__(self) -> None:
        check_positive("steps_per_collision", self.steps_per_collision)
        check_positive("max_kick", self.max_kick, "m/s")
        check_positive("dt_max", self.dt_max, "s")
        if not (isinstance(self.ranks, int) and self.ranks >= 1):
            raise ParameterError("ranks", self.ranks, "integer >= 1")
        check_positive("skin", self.skin, "m")


@dataclass(frozen=True)
class ImpactSpec:
    """One impact of the disc into a prepared bed.

    Attributes:
        speed: impact speed the disc would have after the paper's free fall [m/s].
        angle_deg: impact angle from the horizontal [deg].
        location: x of the disc centre at release, as a fraction of the bed width [-].
        release_gap: height of the disc's lowest point above the local surface at
            release [m]; the velocity is that after a free fall from `drop_height`.
        drop_height: the paper's release height above the surface [m].
        radius: impactor radius a [m].
        output_interval: dimensionless output interval, in units of sqrt(a/g) [-].
        t_max: longest run, in units of sqrt(a/g) [-].
        rest_speed: the run stops when the disc is slower than rest_speed sqrt(g a) [-].
        escape_height: the run stops when the disc's lowest point is this many radii
            above the surface and rising [-].
    """

    speed: float
    angle_deg: float
    location: float = 0.3
    release_gap: float = 0.5e-3
    drop_height: float = 0.02
    radius: float = IMPACTOR_RADIUS
    output_interval: float = 0.01
    t_max: float = 5.0
    rest_speed: float = 0.02
    escape_height: float = 1.0

    def __post_init__(self) -> None:
        check_positive("speed", self.speed, "m/s")
        check_range("angle_deg", self.angle_deg, 0, 90, lo_open=True, unit="deg")
        check_range("location", self.location, 0, 1, lo_open=True, hi_open=True)
        check_range("release_gap", self.release_gap, 0, self.drop_height, lo_open=True, unit="m")
        check_positive("radius", self.radius, "m")
        check_positive("output_interval", self.output_interval)
        check_positive("t_max", self.t_max)


@dataclass(frozen=True)
class PlateSpec:
    """Constant-speed drag of a vertical plate (paper's plate-drag test).

    Attributes:
        speed: plate speed along +x [m/s].
        height: plate height (paper 25 mm) [m].
        top_depth: depth of the plate's top edge below the local surface [m].
        distance: distance dragged [m].
        x0: starting x of the plate, fraction of the bed width [-].
        particle_radius: radius of the discs that make the plate [m].
        samples: number of output rows [-].
    """

    speed: float
    height: float = 0.025
    top_depth: float = 2e-3
    distance: float = 0.01
    x0: float = 0.3
    particle_radius: float = 0.5e-3
    samples: int = 200

    def __post_init__(self) -> None:
        check_positive("speed", self.speed, "m/s")
        check_positive("height", self.height, "m")
        check_range("top_depth", self.top_depth, 0, math.inf, hi_open=True, unit="m")
        check_positive("distance", self.distance, "m")


@dataclass(frozen=True)
class TensileSpec:
    """Tensile test: the top layer pulled up at constant speed, the bottom fixed.

    The DMT pull-off acts only while grains overlap, so a bond fails within a fraction of
    a micrometre once its contact has unloaded; under Earth gravity the column's elastic
    compression (about 1 um per contact, ~20 um over the layer) must be pulled out first.
    The test pulls 200 um and samples every 10 steps, or the peak is averaged away.

    Attributes:
        speed: pulling speed [m/s] (paper 0.3 mm/s). Faster pulling is not harmless: the
            mass-velocity damping eta_n0 m_eff v_n adds about 1.5e-2 N per contact at
            5 mm/s, more than the pull-off 4 pi gamma_s R at gamma_s = 0.1 J/m^2 (7.5e-4 N).
        layer: thickness of the pulled top layer (paper 38 mm) [m]; capped at half the
            bed depth.
        distance: pulling distance [m].
        samples: most output rows; with fewer steps than this every step is written.
    """

    speed: float = 3e-4
    layer: float = 0.038
    distance: float = 2e-4
    samples: int = 40000

    def __post_init__(self) -> None:
        check_positive("speed", self.speed, "m/s")
        check_positive("layer", self.layer, "m")
        check_positive("distance", self.distance, "m")


def burns_time_step(r: float, material: GrainMaterial = PAPER_MATERIAL) -> float:
    """Burns et al. (2019) critical step dt = (pi r / beta) sqrt(rho / G) [s] (paper Eq. timestep).

    About 1.04 us for r = 0.96 mm, not the 3.668 ms the paper prints (notes section 4 item 2).
    """
    beta = 0.8766 + 0.163 * material.poisson
    return math.pi * r / beta * math.sqrt(material.density / material.shear_modulus)


def hertz_collision_time(m_eff: float, r_eff: float, speed: float, e_eff: float) -> float:
    """Duration of an elastic Hertz collision, F = 4/3 E_eff sqrt(R_eff) delta^1.5 [s].

    Arguments:
        m_eff: reduced mass [kg] (per metre in 2D). r_eff: reduced radius [m].
        speed: normal approach speed [m/s]. e_eff: effective modulus [Pa].
    """
    k = 4.0 / 3.0 * e_eff * math.sqrt(r_eff)
    delta_max = (5.0 * m_eff * speed**2 / (4.0 * k)) ** 0.4
    return 2.9432 * delta_max / speed


def time_step(bed: BedSpec, numerics: Numerics, v_ref: float, gamma_s: float) -> float:
    """The run's time step [s]: elastic collisions, cohesive kicks, and `dt_max`.

    Arguments:
        v_ref: the largest relative speed expected in the run [m/s].
        gamma_s: surface energy density of the run [J/m^2].
    """
    r = bed.r_min
    m = bed.disc_mass(r)
    t_c = hertz_collision_time(0.5 * m, 0.5 * r, v_ref, bed.material.effective_modulus)
    dt = min(t_c / numerics.steps_per_collision, numerics.dt_max)
    if gamma_s > 0:
        pull_off = 4.0 * math.pi * gamma_s * 0.5 * r
        dt = min(dt, m * numerics.max_kick / pull_off)
    return dt


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def as_record(obj) -> dict:
    """A JSON-ready dict of a parameter dataclass (nested ones included)."""
    return _plain(obj)


def stable_hash(record: dict) -> str:
    """SHA-256 (first 16 hex digits) of a record's canonical JSON."""
    text = json.dumps(_plain(record), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
