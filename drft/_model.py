"""Parameter modules of the DRFT model: the impactor, the medium and solver settings."""

from __future__ import annotations

import math
from collections.abc import Callable

import equinox as eqx

from ._alpha import li2013_plate_drag_generic
from ._errors import ParameterError, _as_float, check_positive, check_range
from ._paper import PAPER_ALPHA_X
from ._presets import GRAIN_DENSITY, IMPACTOR_RADIUS, PACKING_FRACTION
from ._state import DISC_INERTIA

__all__ = [
    "Impactor",
    "Medium",
    "SolverSettings",
    "PAPER_ALPHA_X",
    "default_zeta",
    "ALPHA_MODELS",
    "MEDIUM_FORMS",
]

ALPHA_MODELS = ("li2013", "normal")

#: The `Medium` fields of the optional model forms (None: the paper's model), in the order
#: of their groups in `drft.FORM_GROUPS`.
MEDIUM_FORMS = ("pull_off", "surface_rise", "drag_depth", "static_weakening")


def default_zeta(alpha_model: str) -> float:
    """zeta [N/m^3, at Earth gravity] giving a vertical plate the paper's alpha_x = 1.12 N/cm^3.

    For `li2013` that is 1.12e6 / alpha_x_generic(pi/2, 0); for `normal` (traction zeta |z|
    along -n) it is 1.12e6 itself.
    """
    if alpha_model == "li2013":
        return PAPER_ALPHA_X / li2013_plate_drag_generic()
    if alpha_model == "normal":
        return PAPER_ALPHA_X
    raise ParameterError("alpha_model", alpha_model, f"one of {ALPHA_MODELS} or a callable (with zeta)")


def _disc_area(radius: float) -> float:
    """pi radius^2 [m^2] of a checked radius, refused by name where it overflows."""
    try:
        area = math.pi * radius**2
    except OverflowError:
        area = math.inf
    if not math.isfinite(area):
        raise ParameterError("radius", radius, "> 0 m with a finite disc area pi radius^2")
    return area


class Impactor(eqx.Module):
    """The rigid disc.

    Its mass is given by `density` or by `mass` (which, when given, overrides `density`),
    its moment of inertia about the centre by `gyration` or by `inertia` (which, when given,
    overrides `gyration`); by default a uniform disc, I = m a^2 / 2. Both are independent
    of the grains' density.

    Arguments:
        radius: a [m] (default 7.58 mm).
        density: [kg/m^3]; mass per unit length m = density pi a^2.
        mass: mass per unit out-of-plane length m [kg/m]; None: from `density`.
        inertia: moment of inertia per unit length about the centre I [kg m^2/m], in
            (0, m a^2] (a body inside radius a; a thin ring is the upper bound); None:
            from `gyration`.
        gyration: I / (m a^2) [-], in (0, 1]; None: 1/2 (a uniform disc).

    Attributes:
        radius [m], density [kg/m^3] (derived from `mass` when that was given),
        gyration [-] (derived from `inertia` when that was given); half_width [m] = radius,
        mass [kg/m], inertia [kg m^2/m] (properties).
    """

    radius: float = IMPACTOR_RADIUS
    density: float = GRAIN_DENSITY
    gyration: float = DISC_INERTIA

    def __init__(
        self,
        radius: float = IMPACTOR_RADIUS,
        density: float = GRAIN_DENSITY,
        mass: float | None = None,
        inertia: float | None = None,
        gyration: float | None = None,
    ):
        self.radius = radius
        self.density = density
        self.gyration = DISC_INERTIA if gyration is None else gyration
        if mass is None and inertia is None:
            return
        # mass and inertia are converted here, so they are checked here (by their own names).
        a = check_positive("radius", radius, "m")
        area = _disc_area(a)
        if mass is not None:
            m = check_positive("mass", mass, "kg/m")
            self.density = m / area
            if not (math.isfinite(self.density) and self.density > 0):
                accepted = f"> 0 kg/m with a finite density mass / (pi radius^2) (radius {a:g} m)"
                raise ParameterError("mass", mass, accepted)
        if inertia is not None:
            m = check_positive("density", self.density, "kg/m^3") * area
            ring = m * a**2
            accepted = f"> 0 and <= mass radius^2 = {ring:.6g} kg m^2/m (a thin ring)"
            # The ratio of the user's I to their own m a^2 may round a ring to 1 + 1 ulp.
            ratio = _as_float("inertia", inertia, accepted) / ring
            if not (ratio > 0 and ratio <= 1.0 + 1e-12):
                raise ParameterError("inertia", inertia, accepted)
            self.gyration = min(ratio, 1.0)

    def __check_init__(self):
        radius = check_positive("radius", self.radius, "m")
        density = check_positive("density", self.density, "kg/m^3")
        check_range("gyration", self.gyration, 0.0, 1.0, lo_open=True)
        area = _disc_area(radius)
        if not math.isfinite(density * area):
            raise ParameterError(
                "density",
                self.density,
                f"> 0 kg/m^3 with a finite mass per length density pi radius^2 (radius {radius:g} m)",
            )

    @property
    def half_width(self) -> float:
        """Half-width h [m], the length unit of Fr and Bo_c: the radius (as for `drft.Disc`)."""
        return self.radius

    @property
    def mass(self) -> float:
        """Mass per unit out-of-plane length m [kg/m]."""
        return self.density * math.pi * self.radius**2

    @property
    def inertia(self) -> float:
        """Moment of inertia per unit length about the centre, I = gyration m a^2 [kg m^2/m]."""
        return self.gyration * self.mass * self.radius**2


class Medium(eqx.Module):
    """The granular half-space of the DRFT model.

    Its values are checked when it is built, so they must be concrete numbers: a Medium
    built inside `jax.jit` / `jax.vmap` from traced values is refused with a message
    saying so (`drft._errors.ConcreteValueRequired`, a `ParameterError`). To batch or
    differentiate over the medium, transform over `drft.Coefficients` (from
    `drft.coefficients(impactor, medium, g)` outside the transformation).

    Attributes:
        grain_density: grain material density [kg/m^3].
        packing: packing fraction; rho_c = packing x grain_density [-], in (0, 1).
        lam: lambda, the inertial (dynamic) shape factor [-].
        cohesion: cohesive traction c on leading submerged elements [Pa].
        alpha_model: `li2013`, `normal`, or a callable (beta, gamma) -> (alpha_x, alpha_z)
            giving a dimensionless shape (same conventions as `li2013_generic`).
        zeta: scale of alpha at Earth gravity [N/m^3]; alpha = zeta (g / 9.81) x shape.
            None: `default_zeta(alpha_model)` (required for a callable).
        pull_off: model form "cohesion on detachment": submerged elements leaving the
            grains (n.v < 0) are held by a pull-off stress of `pull_off` x `cohesion` [-],
            >= 0 (`drft.tractions`). None (default): the paper's model, no pull-off.
        surface_rise: model form "rising free surface" (the structural correction after
            Agarwal et al. 2021): depths are measured from an effective free surface
            chi p |v|^2 / (2 g a) above the bed [m], p the lowest point's depth [m], |v|
            the speed [m/s], a the radius (a shape's half-width) [m], chi = this [-],
            >= 0 (`drft.tractions`). None (default): the paper's fixed surface.
        drag_depth: model form "deepening inertial drag": an element at depth d [m] feels the
            inertial traction (lam + drag_depth d / a) rho_c (v.n)^2, a the radius [m]: the
            shape factor gained per radius of depth [-], >= 0 (`drft.tractions`; a slope of
            its own, not a multiple of `lam`, so each is identified by a fit). None
            (default) or 0: the paper's depth-independent lambda (0 runs the paper's
            arithmetic itself, bit for bit).
        static_weakening: model form "rate-weakened bearing": the quasi-static traction
            alpha |z| of an element moving at speed |v_e| [m/s] is multiplied by
            exp(-b |v_e| / sqrt(g a)), b = this [-], >= 0: 1 at rest, falling while the
            element moves through the grains, over the speed scale sqrt(g a) / b
            (`drft.tractions`). None (default) or 0: the paper's rate-independent alpha (0
            runs the paper's arithmetic itself, bit for bit).
    """

    grain_density: float = GRAIN_DENSITY
    packing: float = PACKING_FRACTION
    lam: float = 0.9
    cohesion: float = 0.0
    alpha_model: str | Callable = eqx.field(default="li2013", static=True)
    zeta: float | None = None
    pull_off: float | None = None
    surface_rise: float | None = None
    drag_depth: float | None = None
    static_weakening: float | None = None

    def __check_init__(self):
        check_positive("grain_density", self.grain_density, "kg/m^3")
        check_range("packing", self.packing, 0.0, 1.0, lo_open=True, hi_open=True)
        check_range("lam", self.lam, 0.0, math.inf, hi_open=True)
        check_range("cohesion", self.cohesion, 0.0, math.inf, hi_open=True, unit="Pa")
        if not callable(self.alpha_model) and self.alpha_model not in ALPHA_MODELS:
            raise ParameterError("alpha_model", self.alpha_model, f"one of {ALPHA_MODELS} or a callable")
        if self.zeta is not None:
            check_range("zeta", self.zeta, 0.0, math.inf, hi_open=True, unit="N/m^3")
        elif callable(self.alpha_model):
            raise ParameterError("zeta", None, "a number >= 0 N/m^3 when alpha_model is a callable")
        for name in MEDIUM_FORMS:
            if getattr(self, name) is not None:
                check_range(name, getattr(self, name), 0.0, math.inf, hi_open=True)

    @property
    def critical_density(self) -> float:
        """rho_c = packing x grain density [kg/m^3]."""
        return self.packing * self.grain_density

    @property
    def zeta_value(self) -> float:
        """zeta actually used [N/m^3 at Earth gravity]."""
        return default_zeta(self.alpha_model) if self.zeta is None else float(self.zeta)


def _is_int(value) -> bool:
    """An integer, not a bool (`True` is not 1 step)."""
    return isinstance(value, int) and not isinstance(value, bool)


class SolverSettings(eqx.Module):
    """Numerical settings, all dimensionless (lengths / a, time / sqrt(a/g)).

    Attributes:
        n_gauss: Gauss-Legendre nodes on each wetted leading arc.
        rtol, atol: adaptive step tolerances (Tsit5, PID controller).
        t_max: longest simulated time [sqrt(a/g)].
        max_steps: solver step limit; a trajectory that reaches it is `unresolved`.
        n_save: rows of `simulate`'s output, uniformly over the trajectory's own duration
            (the last the terminal state); batches save this many samples of
            linspace(0, t_max, n_save) (plus the terminal state).
        stop_speed: the solver's rest event: the trajectory ends when the disc's speed falls
            below this [sqrt(g a)] while its lowest point is below the surface (the
            classifier's own "at rest" speed is `OutcomeThresholds.rest_speed`, by
            default 25 times larger: a disc the solver stops is at rest for the classifier).
        escape_height: terminal event when the disc's lowest point is this far above the
            surface [a] and rising.
        cohesion_depth: depth over which the cohesive traction ramps from 0 to c [a]
            (regularisation of the step at the free surface; 0 = the exact step).
    """

    n_gauss: int = eqx.field(default=8, static=True)
    rtol: float = 1e-6
    atol: float = 1e-8
    t_max: float = 40.0
    max_steps: int = eqx.field(default=10000, static=True)
    n_save: int = eqx.field(default=401, static=True)
    stop_speed: float = 2e-3
    escape_height: float = 1.0
    cohesion_depth: float = 1e-2

    def __check_init__(self):
        if not (_is_int(self.n_gauss) and self.n_gauss >= 1):
            raise ParameterError("n_gauss", self.n_gauss, "integer >= 1")
        check_positive("rtol", self.rtol)
        check_positive("atol", self.atol)
        check_positive("t_max", self.t_max)
        if not (_is_int(self.max_steps) and self.max_steps >= 1):
            raise ParameterError("max_steps", self.max_steps, "integer >= 1")
        if not (_is_int(self.n_save) and self.n_save >= 2):
            raise ParameterError("n_save", self.n_save, "integer >= 2")
        check_positive("stop_speed", self.stop_speed)
        check_positive("escape_height", self.escape_height)
        check_range("cohesion_depth", self.cohesion_depth, 0.0, 1.0)
