"""The DRFT equations of motion of a disc in a granular half-space, integrated with diffrax.

Everything here is dimensionless: lengths over the impactor radius a, time over sqrt(a/g),
speeds over sqrt(g a), forces per length over m g. Earth, Moon and Bennu are then one
problem when the Froude number and the cohesion group agree, and the tolerances mean the
same at every gravity.

The resisting part of the perimeter is the wetted leading arc: the elements below the free
surface (z + sin s < 0) whose outward normal n = (cos s, sin s) has n.v > 0. For a disc it
is the intersection of the submerged arc, centred on the lowest point with half-width
acos(z), and the leading half-circle centred on the direction of motion; both ends move
continuously with the state. The tractions are integrated over it by Gauss-Legendre
quadrature (at most two pieces, handled as two fixed intervals of which one may be empty),
so no element ever switches on or off and adaptive steps do not chatter.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._alpha import LI2013_COEFFICIENTS
from ._errors import ParameterError, check_positive, check_range
from ._model import MEDIUM_FORMS, Impactor, Medium, SolverSettings
from ._observe import DECIDED, observe_step
from ._presets import EARTH_GRAVITY
from ._state import DISC_INERTIA, N_STATE, OMEGA, PHI, STATUS, WETTED, WORK, Status, U, W, X, Z, status_code
from ._wetted import bottom_height

__all__ = [
    "Coefficients",
    "FORM_GROUPS",
    "STATUS",
    "coefficients",
    "initial_state",
    "tractions",
    "vector_field",
    "make_solver",
    "make_pool_solver",
    "evaluate_dense",
]

#: First trial step of every solve [sqrt(a/g)] (the PID controller adapts it at once).
DT0 = 0.01


class Coefficients(eqx.Module):
    """The dimensionless groups of one trajectory (arrays, so they can be vmapped).

    The last four are the optional model forms (`Medium.pull_off`, `Medium.surface_rise`,
    `Medium.drag_depth`, `Medium.static_weakening`); None (the default) is the paper's
    model, which then runs exactly as without them.

    Attributes:
        k_alpha: zeta / (pi rho_imp g_E): quasi-static stiffness, gravity-independent
            because alpha is proportional to g.
        k_lam: lambda rho_c / (pi rho_imp): inertial drag.
        k_coh: c / (pi rho_imp g a) = 1 / (pi Bo_c), Bo_c = rho_imp g a / c: cohesion.
        k_pull: sigma_p / (pi rho_imp g a), sigma_p the pull-off stress on submerged
            elements leaving the grains (n.v < 0); None: no pull-off.
        k_rise: chi [-], the rise of the effective free surface per unit of lowest-point
            depth and of kinetic energy |v|^2 / 2 [g a]; None: the free surface stays at z = 0.
        k_deep: lambda_d rho_c / (pi rho_imp) [-], the inertial group gained per radius of
            depth: an element at depth d [a] feels (k_lam + k_deep d) (v.n)^2; None: lambda
            is depth-independent.
        k_weak: b [-], the rate weakening of the quasi-static traction: alpha |z| times
            exp(-b |v_e|), |v_e| the element's speed [sqrt(g a)]; None: no weakening.
    """

    k_alpha: jax.Array
    k_lam: jax.Array
    k_coh: jax.Array
    k_pull: jax.Array | None = None
    k_rise: jax.Array | None = None
    k_deep: jax.Array | None = None
    k_weak: jax.Array | None = None

    @property
    def forms(self) -> tuple[str, ...]:
        """Names of the model forms present (`FORM_GROUPS` order); () for the paper's model."""
        return tuple(n for n in FORM_GROUPS if getattr(self, n) is not None)


#: The optional groups of the model forms, in `Coefficients` order.
FORM_GROUPS = ("k_pull", "k_rise", "k_deep", "k_weak")


def coefficients(impactor: Impactor, medium: Medium, g: float) -> Coefficients:
    """Dimensionless groups for an impactor (or a `drft.Ellipse` / `drft.Polygon`: then with
    its half-width h and mass m, k_alpha = zeta h^2 / (m g_E), k_lam = lambda rho_c h^2 / m,
    k_coh = c h / (m g), which are the disc's for m = rho pi h^2), a medium and gravity g [m/s^2]."""
    check_positive("gravity", g, "m/s^2")
    if not isinstance(impactor, Impactor):
        # The model forms live in the disc's tractions; other shapes have their own.
        for name in MEDIUM_FORMS:
            if getattr(medium, name) is not None:
                raise ParameterError(
                    name, getattr(medium, name), "None (the model forms are the disc's) for this shape"
                )
        h, m = impactor.half_width, impactor.mass
        return Coefficients(
            k_alpha=jnp.asarray(medium.zeta_value * h * h / (m * EARTH_GRAVITY)),
            k_lam=jnp.asarray(medium.lam * medium.critical_density * h * h / m),
            k_coh=jnp.asarray(medium.cohesion * h / (m * g)),
        )
    rho = impactor.density
    k_coh = medium.cohesion / (math.pi * rho * g * impactor.radius)
    return Coefficients(
        k_alpha=jnp.asarray(medium.zeta_value / (math.pi * rho * EARTH_GRAVITY)),
        k_lam=jnp.asarray(medium.lam * medium.critical_density / (math.pi * rho)),
        k_coh=jnp.asarray(k_coh),
        k_pull=None if medium.pull_off is None else jnp.asarray(medium.pull_off * k_coh),
        k_rise=None if medium.surface_rise is None else jnp.asarray(float(medium.surface_rise)),
        # A zero depth slope or weakening is the paper's model itself (no group): its
        # arithmetic, not the form's at 0, which XLA fuses differently (a few ulp per
        # traction, grown by the adaptive steps to ~1e-4 m along a trajectory).
        k_deep=None
        if not medium.drag_depth
        else jnp.asarray(medium.drag_depth * medium.critical_density / (math.pi * rho)),
        k_weak=None if not medium.static_weakening else jnp.asarray(float(medium.static_weakening)),
    )


def initial_state(
    impactor: Impactor,
    g: float,
    speed: float,
    angle_deg: float,
    *,
    start: str = "release",
    drop_height: float = 0.02,
) -> np.ndarray:
    """Dimensionless initial state (x, z, phi, u, w, omega, work, wetted).

    `impactor` may be a `drft.Ellipse` or `drft.Polygon` (phi = 0, lengths over its
    half-width, its lowest point placed as the disc's).

    `work` integrates the traction power (energy over m g a), `wetted` the wetted leading
    arc length over time; an increase of `wetted` between two samples means contact in
    between, however short.

    Arguments:
        speed: impact speed v [m/s]; velocity (v cos theta, -v sin theta) at release.
        angle_deg: theta from the horizontal [deg], in (0, 90].
        start: `release` (lowest point `drop_height` above the surface) or `contact`
            (lowest point on the surface, with the velocity after that free fall).
        drop_height: release height of the lowest point [m].
    """
    # Compute with the checked values: the checks refuse bools and strings and return floats.
    speed = check_positive("speed", speed, "m/s")
    angle_deg = check_range("angle_deg", angle_deg, 0.0, 90.0, lo_open=True, unit="deg")
    drop_height = check_range("drop_height", drop_height, 0.0, math.inf, hi_open=True, unit="m")
    g = check_positive("gravity", g, "m/s^2")
    if not isinstance(impactor, Impactor):  # a shape: its lowest point, as the disc's
        y0 = initial_state(
            Impactor(radius=impactor.half_width), g, speed, angle_deg, start=start, drop_height=drop_height
        )
        y0[Z] += -float(impactor.geometry.offset(0.0, np)) - 1.0
        return y0
    a = impactor.radius
    v_unit = math.sqrt(g * a)
    th = math.radians(angle_deg)
    u = speed * math.cos(th)
    w = -speed * math.sin(th)
    if start == "release":
        z = a + drop_height
    elif start == "contact":
        z = a
        w = -math.sqrt(w * w + 2.0 * g * drop_height)
    else:
        raise ParameterError("start", start, "'release' or 'contact'")
    y0 = np.zeros(N_STATE)
    y0[Z], y0[U], y0[W] = z / a, u / v_unit, w / v_unit
    return y0


def _wetted_leading_arc(z, u, w, nodes, weights):
    """Quadrature nodes s [rad] and weights on the wetted leading arc (2 x n each).

    In the leading half-circle's own coordinate t = s - (psi - pi/2), in [0, pi], the
    submerged arc is centre +- half with centre in [0, 2 pi); its copy shifted by -2 pi can
    reach into [0, pi] as well, the copy shifted by +2 pi never can. So at most two pieces.
    """
    # Double `where` keeps reverse-mode gradients finite when the disc is out of the medium
    # (arccos has an infinite slope at +-1).
    inside = jnp.abs(z) < 1.0
    half = jnp.where(inside, jnp.arccos(jnp.where(inside, z, 0.0)), jnp.where(z >= 1.0, 0.0, jnp.pi))
    # Direction of motion; at exactly zero speed any direction will do (rest is an event).
    speed2 = u * u + w * w
    safe = speed2 > 0
    psi = jnp.arctan2(jnp.where(safe, w, -1.0), jnp.where(safe, u, 0.0))
    lo = psi - 0.5 * jnp.pi
    centre = jnp.mod(-0.5 * jnp.pi - lo, 2 * jnp.pi)
    shifts = jnp.array([-2 * jnp.pi, 0.0])
    a = jnp.clip(centre + shifts - half, 0.0, jnp.pi)
    b = jnp.clip(centre + shifts + half, 0.0, jnp.pi)
    length = jnp.maximum(b - a, 0.0)
    s = lo + a[:, None] + 0.5 * (nodes[None, :] + 1.0) * length[:, None]
    wts = 0.5 * weights[None, :] * length[:, None]
    return s, wts


def _li2013_trig(cos_2b, sin_2b, cos_g, sin_g):
    """`li2013_generic` from cos/sin of 2 beta and gamma (angle-addition identities)."""
    c = LI2013_COEFFICIENTS

    def term(m, n):
        # cos and sin of 2 m beta + n gamma, m in {-1, 0, 1}, n in {0, 1}
        cb, sb = (1.0, 0.0) if m == 0 else (cos_2b, m * sin_2b)
        cg, sg = (1.0, 0.0) if n == 0 else (cos_g, sin_g)
        return cb * cg - sb * sg, sb * cg + cb * sg

    def series(cos_coeffs, sin_coeffs):
        out = 0.0
        for (m, n), v in cos_coeffs.items():
            out = out + v * term(m, n)[0]
        for (m, n), v in sin_coeffs.items():
            out = out + v * term(m, n)[1]
        return out

    return series(c["C"], c["D"]), series(c["A"], c["B"])


def quasi_static_traction(cs, sn, vx, vz, depth, k: Coefficients, alpha_model: str | Callable, s=None):
    """The quasi-static traction alpha(beta, gamma) |z| (x and z, over m g / a) on elements
    of outward normal (cos s, sin s) = (cs, sn) moving at (vx, vz): the one home of the
    alpha law, for the disc (`tractions`) and every other shape (`drft._wetted`).

    Arguments:
        depth: below the free surface [a], >= 0; s: the normal's angle [rad] where the
            caller has it (a callable alpha model reads beta from it), else from (cs, sn).
    """
    if alpha_model == "normal":
        return -k.k_alpha * depth * cs, -k.k_alpha * depth * sn
    # Mirror motion towards -x; beta = s + pi/2 (mod pi), gamma = angle of v below the
    # horizontal, both from cos/sin without inverse trigonometry.
    mirror = jnp.where(vx < 0, -1.0, 1.0)
    v2 = vx * vx + vz * vz
    vmag = jnp.sqrt(jnp.where(v2 > 0, v2, 1.0))
    cos_g, sin_g = jnp.abs(vx) / vmag, -vz / vmag
    cos_2b, sin_2b = -(cs * cs - sn * sn), -mirror * 2.0 * sn * cs
    if alpha_model == "li2013":
        ax, az = _li2013_trig(cos_2b, sin_2b, cos_g, sin_g)
    else:
        angle = jnp.arctan2(sn, cs) if s is None else s
        beta = jnp.mod(angle + jnp.pi, jnp.pi) - 0.5 * jnp.pi
        ax, az = alpha_model(mirror * beta, jnp.arctan2(sin_g, cos_g))
    return -mirror * k.k_alpha * depth * ax, k.k_alpha * depth * az


def tractions(y, k: Coefficients, alpha_model: str | Callable, n_gauss: int, cohesion_depth: float = 0.0):
    """Net dimensionless force (Fx, Fz), torque, traction power and wetted length on the disc.

    The paper's model (`k.k_pull`, `k.k_rise`, `k.k_deep` and `k.k_weak` None): the
    quasi-static traction alpha |z|, the inertial pressure k_lam (v.n)^2 and the cohesive
    pressure k_coh on the wetted leading arc. Four optional model forms (`Coefficients`,
    set from `Medium`):

    - pull-off (`k_pull`): the submerged elements leaving the grains (n.v < 0, the wetted
      trailing arc, two more fixed quadrature pieces whose ends move continuously) are held
      by a tensile stress k_pull along +n, the grains' resistance to detachment that the
      paper's DEM tensile test measures; the leading-arc cohesion only resists motion into
      the bed. The traction is radial, so it exerts no torque.
    - rising free surface (`k_rise`): depths are measured from an effective free surface at
      height chi p |v|^2 / 2 [a] above z = 0 (p = max(1 - z, 0) the lowest point's depth [a],
      |v|^2 / 2 [g a] the disc's kinetic energy per unit mass): the heap that a fast
      intruder pushes up ahead of itself wets more of the disc and deepens every element.
      The structural correction of Agarwal et al. (2021, Sci. Adv. 7, eabe0631; their text
      was not at hand, so the form here is this description: a surface that moves with the
      disc's speed); it vanishes before contact (p = 0), so nothing acts in flight.
    - deepening inertial drag (`k_deep`): the inertial pressure of an element at depth d [a]
      is (k_lam + k_deep d) (v.n)^2, a surface drag and a slope of its own (written as
      k_lam (1 + q d), the bundle's fits only determined k_lam q: k_lam fell to 1e-4 - 7e-3
      while q rose to 7e2 - 1e5 along the ridge). What motivates a depth and not a rate dependence: against
      the bundled DEM the paper's DRFT is too shallow at low Froude number and too deep at
      high (-0.5 a at Fr 3.7, +0.8 a at Fr 23.8), so no single lambda fits both ends; a
      drag rising faster than v^2 (a rate exponent) is not what granular impact data show
      (the inertial term is v^2 from low speeds, Katsuragi & Durian 2007, Nat. Phys. 3,
      420), while the fast impacts are the deep ones. Impact data show a depth-dependent
      v^2 drag (Clark & Behringer 2013, EPL 101, 64001, arXiv:1210.6692), and constant-speed
      intrusion a velocity dependence that crosses over to a depth dependence, the two not
      additive (Roth, Han & Jaeger 2021, arXiv:1910.10358; Roth et al., arXiv:1910.03173: the
      depth term follows the mass of flowing grains): the deeper the disc, the more grains
      it sets moving. The slope adds nothing at the surface, so the first touch is the
      paper's for the same lambda. (Those papers' abstracts were read, not their text.)
    - rate-weakened bearing (`k_weak`): the quasi-static traction of an element moving at
      speed |v_e| [sqrt(g a)] (its own velocity, spin included) is multiplied by
      exp(-b |v_e|), b = k_weak: the full yield of the grains at rest, less of it while the
      element shears them. Dense granular friction weakens with the shear rate in the
      quasi-static regime (Kuwano, Ando & Hatano 2013, Geophys. Res. Lett. 40, 1295,
      arXiv:1106.0101, experiments; DeGiuli & Wyart 2017, PNAS 114, 9284, arXiv:1704.00740:
      velocity weakening from the flow's own mechanical noise; abstracts read, not their
      text), and an impact agitates the bed it enters; those measured drops are tens of per
      cent, so an exponential in the speed is this model's phenomenology, not theirs. The
      speed scale is sqrt(g a) / b, so the Froude collapse holds; the bearing at rest (and
      hence where a disc comes to rest) is the paper's alpha.

    Arguments:
        cohesion_depth: depth over which the cohesive traction ramps up linearly from 0 to
            c [a]; 0 is the paper's step H(-z). A constant traction on a circle gives a
            force growing as sqrt(depth) at first touch, an infinitely stiff onset that
            makes explicit solvers crawl; the ramp makes it Lipschitz (tests show the
            trajectories converge as it goes to 0). The pull-off stress ramps alike.

    Returns:
        (fx, fz, torque, power, wet): forces over m g, torque over m g a (counter-clockwise
        positive), power over m g sqrt(g a) (negative: the medium takes energy), length of
        the wetted leading arc over a.
    """
    nodes, weights = (jnp.asarray(v) for v in np.polynomial.legendre.leggauss(n_gauss))
    z, u, w, om = y[Z], y[U], y[W], y[OMEGA]
    if k.k_rise is not None:
        # Centre height above the effective free surface, which rises with the speed.
        z = z - k.k_rise * 0.5 * (u * u + w * w) * jnp.maximum(1.0 - z, 0.0)
    s, wts = _wetted_leading_arc(z, u, w, nodes, weights)
    cs, sn = jnp.cos(s), jnp.sin(s)
    depth = jnp.maximum(-(z + sn), 0.0)
    vx = u - om * sn
    vz = w + om * cs
    vn = jnp.maximum(u * cs + w * sn, 0.0)
    qx, qz = quasi_static_traction(cs, sn, vx, vz, depth, k, alpha_model, s)
    if k.k_weak is not None:
        # Double `where`: a finite gradient of the element's speed at rest.
        v2 = vx * vx + vz * vz
        speed = jnp.where(v2 > 0, jnp.sqrt(jnp.where(v2 > 0, v2, 1.0)), 0.0)
        weak = jnp.exp(-k.k_weak * speed)
        qx, qz = qx * weak, qz * weak

    def ramp(d):
        return 1.0 if cohesion_depth == 0 else jnp.minimum(d / cohesion_depth, 1.0)

    coh = k.k_coh if cohesion_depth == 0 else k.k_coh * ramp(depth)
    if k.k_deep is None:
        inertial = k.k_lam * vn * vn
    else:
        inertial = (k.k_lam + k.k_deep * depth) * vn * vn
    normal = inertial + coh
    fx_el = qx - normal * cs
    fz_el = qz - normal * sn
    fx = jnp.sum(wts * fx_el)
    fz = jnp.sum(wts * fz_el)
    torque = jnp.sum(wts * (cs * fz_el - sn * fx_el))
    power = jnp.sum(wts * (fx_el * vx + fz_el * vz))
    if k.k_pull is not None:
        # The wetted trailing arc is the wetted leading arc of the reversed motion.
        s_t, w_t = _wetted_leading_arc(z, -u, -w, nodes, weights)
        ct, st = jnp.cos(s_t), jnp.sin(s_t)
        pull = k.k_pull * ramp(jnp.maximum(-(z + st), 0.0))
        fx = fx + jnp.sum(w_t * pull * ct)
        fz = fz + jnp.sum(w_t * pull * st)
        power = power + jnp.sum(w_t * pull * (ct * (u - om * st) + st * (w + om * ct)))
    return fx, fz, torque, power, jnp.sum(wts)


def vector_field(
    y,
    k: Coefficients,
    alpha_model: str | Callable,
    n_gauss: int,
    cohesion_depth: float = 0.0,
    gyration: float = DISC_INERTIA,
    geometry=None,
):
    """The equations of motion: d/dt of the dimensionless state (x, z, phi, u, w, omega, work, wetted).

    The one vector field of drft: the solver, sweeps and `analysis.calibration` all use it.
    Gravity is -1 on w (units of g), the disc's moment of inertia is gyration x m a^2 (so
    the angular acceleration is the torque over m g a divided by the gyration: twice it for
    the uniform disc), `work` integrates the traction power and `wetted` the wetted
    leading arc length (`tractions`).

    Arguments:
        y: the state (N_STATE,) (`drft._state`; only its kinematic part is read).
        k: the dimensionless groups; alpha_model, n_gauss, cohesion_depth: see `tractions`.
        gyration: I / (m a^2) [-] (`Impactor.gyration`), a plain float (static, never traced).
        geometry: None (the disc, `tractions`) or a shape's `geometry` (`drft._wetted`:
            its exact wetted-segment tractions; lengths over its half-width), static.

    Returns:
        The (N_STATE,) derivative.
    """
    if geometry is None:
        fx, fz, torque, power, wet = tractions(y, k, alpha_model, n_gauss, cohesion_depth)
    else:
        fx, fz, torque, power, wet = geometry.tractions(y, k, alpha_model, n_gauss, cohesion_depth)
    rate = {
        X: y[U],
        Z: y[W],
        PHI: y[OMEGA],
        U: fx,
        W: fz - 1.0,
        # 1 / gyration is a Python float: the default disc multiplies by exactly 2.0.
        OMEGA: (1.0 / gyration) * torque,
        WORK: power,
        WETTED: wet,
    }
    return jnp.stack([rate[i] for i in range(N_STATE)])


@functools.cache
def _observed_tsit5():
    """The solver class (made on first use: importing diffrax costs ~0.4 s, and a process
    that loads the exported solver never needs it)."""
    import diffrax

    class _ObservedTsit5(diffrax.Tsit5):
        """Tsit5 whose accepted steps also update the latched observables (`drft._observe`).

        The state is a pair (physical state (N_STATE,), latched vector (N_OBS,)); the latched part
        has zero derivative, and its entry in the error estimate is zero (the controller's
        norm ignores it as well). `gyration` (I / m a^2, static) enters the kinetic energy of
        the `trapped` rule.
        """

        gyration: float = eqx.field(default=DISC_INERTIA, static=True)
        geometry: object = eqx.field(default=None, static=True)

        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            y1, y_error, dense_info, solver_state, result = super().step(
                terms, t0, t1, y0, args, solver_state, made_jump
            )
            (p0, o0), (p1, _), (p_err, _) = y0, y1, y_error
            coef, thr = args
            o1 = observe_step(t0, t1, p0, p1, dense_info["k"][0], o0, thr, self.gyration, self.geometry)
            return (p1, o1), (p_err, jnp.zeros_like(o1)), dense_info, solver_state, result

    return _ObservedTsit5


def _paired_field(alpha_model, settings: SolverSettings, gyration: float, geometry=None):
    """The vector field on the pair (physical state, latched vector): the latched part is constant."""
    n_gauss, h_c = settings.n_gauss, settings.cohesion_depth

    def field(t, y, args):
        physical, latched = y
        coef, _ = args
        field_y = vector_field(physical, coef, alpha_model, n_gauss, h_c, gyration, geometry)
        return field_y, jnp.zeros_like(latched)

    return field


def _physical_norm(tree):
    import optimistix as optx

    physical, _ = tree
    return optx.rms_norm(physical)


def make_solver(
    alpha_model: str | Callable,
    settings: SolverSettings,
    *,
    dense: bool = False,
    stop_when_decided: bool = False,
    samples: bool = True,
    gyration: float = DISC_INERTIA,
    geometry=None,
):
    """A jitted solver for one dimensionless trajectory (vmap it for batches).

    `solve(y0, obs0, k, thr)`: `y0` the (N_STATE,) initial state, `obs0` its latched vector
    (`drft._observe.initial_observations`), `k` the `Coefficients`, `thr` the classifier's
    thresholds as an array (crater_length, airborne_height, surface_tolerance, trapped).

    Returns, with `dense=False`: `(ts, ys, status, n_steps, obs)`: `ts` has n_save + 1
    entries, the saved times of linspace(0, t_max, n_save) up to the end, then the terminal
    time, then NaN padding (`ys`, shape (n_save + 1, N_STATE), alike); `obs` the latched vector at
    the end (`samples=False`: no grid, `ts` = (0, t_end), `ys` the initial and terminal
    states). With `dense=True`: `(t_end, y_end, status, n_steps, obs, interpolation)`, the
    last a diffrax dense interpolation of the whole trajectory (evaluate it with
    `evaluate_dense`).

    `stop_when_decided` adds a terminal event as soon as the latched classifier has
    decided the outcome (status `decided`); otherwise trajectories end at rest, escape
    (airborne above `escape_height`, rising, outcome decided), t_max or the step limit.
    `gyration`: the impactor's I / (m a^2) (`Impactor.gyration`), a static float.
    `geometry`: None (the disc) or a shape's `geometry` (`drft.Ellipse(...).geometry`,
    `drft.Polygon(...).geometry`; lengths over its half-width), static: events and
    observables then use the shape's lowest point.
    """
    gyration = _static_gyration(gyration, geometry)
    grid = jnp.linspace(0.0, settings.t_max, settings.n_save)
    import diffrax  # lazily: see `_observed_tsit5`

    term = diffrax.ODETerm(_paired_field(alpha_model, settings, gyration, geometry))
    solver = _observed_tsit5()(gyration=gyration, geometry=geometry)
    controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol, norm=_physical_norm)
    event = diffrax.Event(_events(settings, stop_when_decided, geometry))
    if dense:
        saveat = diffrax.SaveAt(t1=True, dense=True)
    elif not samples:
        saveat = diffrax.SaveAt(t1=True)
    else:
        saveat = diffrax.SaveAt(
            subs=[diffrax.SubSaveAt(ts=grid, fn=lambda t, y, args: y[0]), diffrax.SubSaveAt(t1=True)]
        )

    def _solve(y0, obs0, k, thr):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            0.0,
            settings.t_max,
            DT0,
            (y0, obs0),
            args=(k, thr),
            saveat=saveat,
            stepsize_controller=controller,
            event=event,
            max_steps=settings.max_steps,
            throw=False,
        )
        out_of_steps = sol.result == diffrax.RESULTS.max_steps_reached
        # Any other unsuccessful end (a singular or broken-down step, say) is a failed solve,
        # never an outcome.
        broken_solve = ~diffrax.is_okay(sol.result) & ~out_of_steps
        if dense or not samples:
            t_end, (y_end, obs) = sol.ts[-1], (sol.ys[0][-1], sol.ys[1][-1])
        else:
            (ts, ys), (t_fin, (y_fin, o_fin)) = (sol.ts[0], sol.ys[0]), (sol.ts[1], sol.ys[1])
            t_end, y_end, obs = t_fin[-1], y_fin[-1], o_fin[-1]
        broken = ~jnp.all(jnp.isfinite(y_end)) | broken_solve
        status = _status(broken, out_of_steps, sol.event_mask, stop_when_decided)
        if dense:
            return t_end, y_end, status, sol.stats["num_steps"], obs, sol.interpolation
        if not samples:
            return jnp.stack([0.0, t_end]), jnp.stack([y0, y_end]), status, sol.stats["num_steps"], obs
        # The saved grid up to the end, then the terminal state, then NaN padding.
        finite = jnp.isfinite(ts)
        n = jnp.sum(finite)
        ts_out = jnp.concatenate([jnp.where(finite, ts, jnp.nan), jnp.full(1, jnp.nan)]).at[n].set(t_end)
        ys_out = jnp.concatenate([jnp.where(finite[:, None], ys, jnp.nan), jnp.full((1, N_STATE), jnp.nan)])
        ys_out = ys_out.at[n].set(y_end)
        return ts_out, ys_out, status, sol.stats["num_steps"], obs

    return jax.jit(_solve)


def _static_gyration(gyration, geometry=None) -> float:
    """I / (m a^2) as a plain float in (0, 1] (it is compiled into the solver, never traced);
    for a shape (`geometry`), I / (m h^2) > 0 (a tall body may exceed 1)."""
    if geometry is not None:
        return check_positive("gyration", gyration)
    return check_range("gyration", gyration, 0.0, 1.0, lo_open=True)


def _events(settings: SolverSettings, stop_when_decided: bool, geometry=None):
    """The terminal conditions (rest, escape[, decided]) on the state pair (y, latched);
    the lowest point (`bottom_height`: z - 1 for the disc) is below the surface at rest."""

    def at_rest(t, y, args, **_):
        p, _ = y
        return (p[U] ** 2 + p[W] ** 2 < settings.stop_speed**2) & (bottom_height(p, geometry) < 0.0)

    def escaped(t, y, args, **_):
        p, obs = y
        return (bottom_height(p, geometry) > settings.escape_height) & (p[W] > 0) & (obs[DECIDED] != 0)

    def decided(t, y, args, **_):
        _, obs = y
        return obs[DECIDED] != 0

    return (at_rest, escaped, decided) if stop_when_decided else (at_rest, escaped)


def _status(broken, out_of_steps, mask, stop_when_decided: bool):
    """The status code (`drft.Status`) from the end of a solve and its event mask (`_events`)."""
    return status_code(broken, out_of_steps, mask[0], mask[1], mask[2] if stop_when_decided else False)


def make_pool_solver(
    alpha_model: str | Callable,
    settings: SolverSettings,
    *,
    stop_when_decided: bool = False,
    width: int = 64,
    gyration: float = DISC_INERTIA,
    geometry=None,
):
    """A jitted solver for a whole batch of trajectories, without samples (end states only).

    `solve(y0, obs0, k, thr, n)`: `y0` (B, N_STATE) initial states, `obs0` (B, N_OBS) latched
    vectors, `k` `Coefficients` of shape (B,), `thr` as for `make_solver`, `n` how many of
    the B rows are real (the rest is padding, never integrated). Returns `(t_end (B,),
    y_end (B, N_STATE), status (B,), n_steps (B,), obs (B, N_OBS))`, the same as `make_solver`'s
    `samples=False` solver would give each row.

    `width` slots step together (vectorised); whenever a slot's trajectory ends, the slot
    takes the next row of the queue (rows in order), so no slot waits for a slower
    companion except in the final drain: put the longest trajectories first. Each slot
    runs exactly the steps `diffrax.diffeqsolve` runs (same Tsit5 step, PID controller,
    clipping to t_max, events after every step, step limit), so the results equal the
    chunked solver's. `gyration`, `geometry`: as for `make_solver`.
    """
    gyration = _static_gyration(gyration, geometry)
    t1 = settings.t_max
    t1_floor = t1
    for _ in range(100):  # as diffrax: within 100 ULP of t_max is t_max
        t1_floor = float(np.nextafter(t1_floor, -np.inf))

    import diffrax  # lazily: see `_observed_tsit5`

    term = diffrax.ODETerm(_paired_field(alpha_model, settings, gyration, geometry))
    solver = _observed_tsit5()(gyration=gyration, geometry=geometry)
    controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol, norm=_physical_norm)
    conds = _events(settings, stop_when_decided, geometry)
    error_order = solver.error_order(term)

    def one_step(slot, k, thr):
        tprev, tnext, y, fsal, steps = slot
        args = (k, thr)
        y1, y_err, _, fsal1, _ = solver.step(term, tprev, tnext, y, args, fsal, False)
        y_err = jax.tree_util.tree_map(lambda e: jnp.where(jnp.isnan(e), jnp.inf, e), y_err)
        keep, tp, tn, _, _, _ = controller.adapt_step_size(
            tprev, tnext, y, y1, args, y_err, error_order, (jnp.ones(()), jnp.ones(()), False)
        )
        tp = jnp.minimum(tp, t1)
        tn = jnp.where(tn > t1_floor, jnp.where(keep, t1, tp + 0.5 * (t1 - tp)), tn)
        y1 = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), y1, y)
        fsal1 = jax.tree_util.tree_map(lambda a, b: jnp.where(keep, a, b), fsal1, fsal)
        steps = steps + 1
        mask = [c(tp, y1, args) for c in conds]
        had = jnp.zeros((), bool)
        for i, m in enumerate(mask):  # the first condition that holds names the event
            mask[i] = m & ~had
            had = had | m
        p1, o1 = y1
        broken = ~(jnp.all(jnp.isfinite(p1)) & jnp.isfinite(tp) & jnp.isfinite(o1[DECIDED]))
        out_of_steps = steps >= settings.max_steps
        done = had | broken | (tp >= t1) | out_of_steps
        status = _status(broken, out_of_steps & ~had & (tp < t1), mask, stop_when_decided)
        return (tp, tn, y1, fsal1, steps), done, status

    step_all = jax.vmap(one_step, in_axes=(0, 0, None))

    def fresh(rows, y0, obs0, valid):
        """Slot states for queue `rows` (first step of a solve, as `diffeqsolve` starts it)."""
        w = rows.shape[0]
        yy = (y0[rows], obs0[rows])
        fsal = (jnp.ones(w, bool), jax.tree_util.tree_map(jnp.zeros_like, yy))
        return (jnp.zeros(w), jnp.full(w, DT0), yy, fsal, jnp.zeros(w, jnp.int32)), jnp.where(valid, rows, -1)

    def _solve(y0, obs0, k, thr, n):
        b = y0.shape[0]
        w = min(width, b)
        first = jnp.arange(w, dtype=jnp.int32)
        slots, idx = fresh(first, y0, obs0, first < n)
        out = (
            jnp.full(b, jnp.nan),
            jnp.full((b, N_STATE), jnp.nan),
            jnp.full(b, int(Status.FAILED), jnp.int32),
            jnp.zeros(b, jnp.int32),
            jnp.full(obs0.shape, jnp.nan),
        )

        def cond(carry):
            return jnp.any(carry[1] >= 0)

        def body(carry):
            slots, idx, nxt, out = carry
            kk = jax.tree_util.tree_map(lambda a: a[jnp.maximum(idx, 0)], k)
            slots, done, status = step_all(slots, kk, thr)
            done = done & (idx >= 0)
            return jax.lax.cond(jnp.any(done), refill, lambda *a: a[:4], slots, idx, nxt, out, done, status)

        def refill(slots, idx, nxt, out, done, status):
            """Write the finished slots' results, give them the next rows of the queue."""
            tgt = jnp.where(done, idx, b)  # out of range: dropped
            tp, _, (yy, oo), _, steps = slots
            out = (
                out[0].at[tgt].set(tp, mode="drop"),
                out[1].at[tgt].set(yy, mode="drop"),
                out[2].at[tgt].set(status.astype(jnp.int32), mode="drop"),
                out[3].at[tgt].set(steps, mode="drop"),
                out[4].at[tgt].set(oo, mode="drop"),
            )
            rank = jnp.cumsum(done, dtype=jnp.int32) - 1
            rows = jnp.where(done, nxt + rank, 0)
            valid = done & (rows < n)
            new, new_idx = fresh(jnp.minimum(rows, b - 1), y0, obs0, valid)
            slots = jax.tree_util.tree_map(
                lambda a, c: jnp.where(done.reshape((-1,) + (1,) * (a.ndim - 1)), c, a), slots, new
            )
            idx = jnp.where(done, new_idx, idx)
            return slots, idx, nxt + jnp.sum(done, dtype=jnp.int32), out

        _, _, _, out = jax.lax.while_loop(cond, body, (slots, idx, jnp.asarray(w, jnp.int32), out))
        return out

    return jax.jit(_solve)


@jax.jit
def _evaluate(interpolation, ts):
    return jax.vmap(lambda t: interpolation.evaluate(t)[0])(ts)


def evaluate_dense(interpolation, ts) -> np.ndarray:
    """The physical state (len(ts), N_STATE) of a dense solution at times `ts` (dimensionless).

    The times are padded to a power of two (at least 512) so that few shapes compile.
    """
    ts = np.asarray(ts, dtype=float)
    n = len(ts)
    size = max(512, 1 << max(0, (n - 1).bit_length()))
    pad = np.concatenate([ts, np.full(size - n, ts[-1] if n else 0.0)])
    return np.array(_evaluate(interpolation, jnp.asarray(pad)))[:n]
