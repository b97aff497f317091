"""Quasi-static resistive coefficients alpha(beta, gamma): the generic RFT shape and friends.

Conventions (checked against hand-worked cases in tests/test_alpha.py): the element moves
with a non-negative horizontal velocity component (motion towards -x is mirrored); beta is
the angle of the element's surface from the horizontal and gamma the angle of its velocity
below the horizontal, both in [-pi/2, pi/2]. The resistive stress per unit depth is
(-alpha_x, +alpha_z): a vertical plate dragged along +x feels a force towards -x when
alpha_x > 0, a horizontal plate pushed down feels an upward force when alpha_z > 0.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["LI2013_COEFFICIENTS", "li2013_generic", "li2013_plate_drag_generic"]

#: Li, Zhang & Goldman (2013) generic coefficients: (m, n) -> value. A, B give alpha_z
#: (cos, sin terms); C, D give alpha_x (cos, sin terms). Zero entries are omitted.
LI2013_COEFFICIENTS: dict[str, dict[tuple[int, int], float]] = {
    "A": {(0, 0): 0.206, (1, 0): 0.169},
    "B": {(1, 1): 0.212, (0, 1): 0.358, (-1, 1): 0.055},
    "C": {(1, 1): -0.124, (0, 1): 0.253, (-1, 1): 0.007},
    "D": {(1, 0): 0.088},
}


def _series(beta, gamma, cos_coeffs, sin_coeffs):
    out = jnp.zeros(
        jnp.broadcast_shapes(jnp.shape(beta), jnp.shape(gamma)), dtype=jnp.result_type(beta, float)
    )
    for (m, n), value in cos_coeffs.items():
        out = out + value * jnp.cos(2 * m * beta + n * gamma)
    for (m, n), value in sin_coeffs.items():
        out = out + value * jnp.sin(2 * m * beta + n * gamma)
    return out


def li2013_generic(beta, gamma):
    """The generic (dimensionless) alpha_x, alpha_z of Li, Zhang & Goldman 2013.

    alpha_z = sum A_mn cos(2 pi (m beta/pi + n gamma/(2 pi))) + B_mn sin(...), alpha_x the
    same with C_mn (cos) and D_mn (sin); m in {-1, 0, 1}, n in {0, 1}.
    A medium is zeta times this shape; alpha_z_generic(0, pi/2) = 1.

    Arguments:
        beta: surface angle from the horizontal [rad], in [-pi/2, pi/2].
        gamma: velocity angle below the horizontal [rad], in [-pi/2, pi/2].

    Returns:
        (alpha_x, alpha_z), dimensionless, broadcast over the inputs.
    """
    c = LI2013_COEFFICIENTS
    return _series(beta, gamma, c["C"], c["D"]), _series(beta, gamma, c["A"], c["B"])


def li2013_plate_drag_generic() -> float:
    """alpha_x_generic(pi/2, 0): horizontal drag of a vertical plate in the generic shape [-]."""
    ax, _ = li2013_generic(np.pi / 2, 0.0)
    return float(ax)
