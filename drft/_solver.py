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

import math
from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._alpha import LI2013_COEFFICIENTS
from ._errors import ParameterError, check_positive, check_range
from ._model import Impactor, Medium, SolverSettings
from ._presets import EARTH_GRAVITY

__all__ = [
    "Coefficients",
    "STATUS",
    "coefficients",
    "initial_state",
    "tractions",
    "make_solver",
]

#: Terminal status codes of a trajectory.
STATUS = {0: "rest", 1: "escape", 2: "t_max", 3: "max_steps"}


class Coefficients(eqx.Module):
    """The dimensionless groups of one trajectory (arrays, so they can be vmapped).

    Attributes:
        k_alpha: zeta / (pi rho_imp g_E): quasi-static stiffness, gravity-independent
            because alpha is proportional to g.
        k_lam: lambda rho_c / (pi rho_imp): inertial drag.
        k_coh: c / (pi rho_imp g a) = 1 / (pi Bo_c), Bo_c = rho_imp g a / c: cohesion.
    """

    k_alpha: jax.Array
    k_lam: jax.Array
    k_coh: jax.Array


def coefficients(impactor: Impactor, medium: Medium, g: float) -> Coefficients:
    """Dimensionless groups for an impactor, a medium and gravity g [m/s^2]."""
    check_positive("gravity", g, "m/s^2")
    rho = impactor.density
    return Coefficients(
        k_alpha=jnp.asarray(medium.zeta_value / (math.pi * rho * EARTH_GRAVITY)),
        k_lam=jnp.asarray(medium.lam * medium.critical_density / (math.pi * rho)),
        k_coh=jnp.asarray(medium.cohesion / (math.pi * rho * g * impactor.radius)),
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
    check_positive("speed", speed, "m/s")
    check_range("angle_deg", angle_deg, 0.0, 90.0, lo_open=True, unit="deg")
    check_range("drop_height", drop_height, 0.0, math.inf, hi_open=True, unit="m")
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
    return np.array([0.0, z / a, 0.0, u / v_unit, w / v_unit, 0.0, 0.0, 0.0])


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


def tractions(y, k: Coefficients, alpha_model: str | Callable, n_gauss: int, cohesion_depth: float = 0.0):
    """Net dimensionless force (Fx, Fz), torque, traction power and wetted length on the disc.

    Arguments:
        cohesion_depth: depth over which the cohesive traction ramps up linearly from 0 to
            c [a]; 0 is the paper's step H(-z). A constant traction on a circle gives a
            force growing as sqrt(depth) at first touch, an infinitely stiff onset that
            makes explicit solvers crawl; the ramp makes it Lipschitz (tests show the
            trajectories converge as it goes to 0).

    Returns:
        (fx, fz, torque, power, wet): forces over m g, torque over m g a (counter-clockwise
        positive), power over m g sqrt(g a) (negative: the medium takes energy), length of
        the wetted leading arc over a.
    """
    nodes, weights = (jnp.asarray(v) for v in np.polynomial.legendre.leggauss(n_gauss))
    _, z, _, u, w, om = (y[i] for i in range(6))
    s, wts = _wetted_leading_arc(z, u, w, nodes, weights)
    cs, sn = jnp.cos(s), jnp.sin(s)
    depth = jnp.maximum(-(z + sn), 0.0)
    vx = u - om * sn
    vz = w + om * cs
    vn = jnp.maximum(u * cs + w * sn, 0.0)
    if alpha_model == "normal":
        qx, qz = -k.k_alpha * depth * cs, -k.k_alpha * depth * sn
    else:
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
            beta = jnp.mod(s + jnp.pi, jnp.pi) - 0.5 * jnp.pi
            ax, az = alpha_model(mirror * beta, jnp.arctan2(sin_g, cos_g))
        qx, qz = -mirror * k.k_alpha * depth * ax, k.k_alpha * depth * az
    coh = k.k_coh if cohesion_depth == 0 else k.k_coh * jnp.minimum(depth / cohesion_depth, 1.0)
    normal = k.k_lam * vn * vn + coh
    fx_el = qx - normal * cs
    fz_el = qz - normal * sn
    fx = jnp.sum(wts * fx_el)
    fz = jnp.sum(wts * fz_el)
    torque = jnp.sum(wts * (cs * fz_el - sn * fx_el))
    power = jnp.sum(wts * (fx_el * vx + fz_el * vz))
    return fx, fz, torque, power, jnp.sum(wts)


def make_solver(alpha_model: str | Callable, settings: SolverSettings):
    """A jitted `solve(y0, k) -> (ts, ys, status, n_steps)` for one dimensionless trajectory.

    `ts` has n_save + 1 entries: the saved times up to the end, the terminal time, then NaN
    padding (`ys`, shape (n_save + 1, 8), alike); vmap it for batches.
    """
    n_gauss = settings.n_gauss
    h_c = settings.cohesion_depth

    def field(t, y, k):
        fx, fz, torque, power, wet = tractions(y, k, alpha_model, n_gauss, h_c)
        return jnp.stack([y[3], y[4], y[5], fx, fz - 1.0, 2.0 * torque, power, wet])

    def at_rest(t, y, k, **_):
        return (y[3] ** 2 + y[4] ** 2 < settings.rest_speed**2) & (y[1] < 1.0)

    def escaped(t, y, k, **_):
        return (y[1] - 1.0 > settings.escape_height) & (y[4] > 0)

    ts = jnp.linspace(0.0, settings.t_max, settings.n_save)
    term = diffrax.ODETerm(field)
    solver = diffrax.Tsit5()
    controller = diffrax.PIDController(rtol=settings.rtol, atol=settings.atol)
    event = diffrax.Event((at_rest, escaped))

    @jax.jit
    def solve(y0, k):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            0.0,
            settings.t_max,
            0.01,
            y0,
            args=k,
            saveat=diffrax.SaveAt(ts=ts, t1=True),
            stepsize_controller=controller,
            event=event,
            max_steps=settings.max_steps,
            throw=False,
        )
        rest, esc = sol.event_mask
        failed = sol.result == diffrax.RESULTS.max_steps_reached
        status = jnp.where(failed, 3, jnp.where(rest, 0, jnp.where(esc, 1, 2)))
        # diffrax puts the terminal state right after the last saved time and pads with
        # inf; keep that layout (it is exact at the end) with NaN padding.
        finite = jnp.isfinite(sol.ts)
        return (
            jnp.where(finite, sol.ts, jnp.nan),
            jnp.where(finite[:, None], sol.ys, jnp.nan),
            status,
            sol.stats["num_steps"],
        )

    return solve
