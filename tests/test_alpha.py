"""Sign conventions of the quasi-static coefficients, by hand-worked cases."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import drft
from drft._solver import _li2013_trig


def test_generic_shape_normalisation_and_plate_cases():
    # Horizontal plate pushed straight down: alpha_z = sum of all A and B terms = 1.
    ax, az = drft.li2013_generic(0.0, math.pi / 2)
    assert float(az) == pytest.approx(1.0, abs=1e-12)
    assert float(ax) == pytest.approx(0.0, abs=1e-12)  # left-right symmetric
    # Vertical plate dragged along +x: C11 cos(pi) + C01 + C-11 cos(-pi) = 0.124 + 0.253 - 0.007.
    ax, az = drft.li2013_generic(math.pi / 2, 0.0)
    assert float(ax) == pytest.approx(0.370, abs=1e-12)
    assert float(az) == pytest.approx(0.206 - 0.169, abs=1e-12)
    # Horizontal plate pulled up: A00 + A10 - (B11 + B01 + B-11) = -0.25 (pulls down).
    _, az = drft.li2013_generic(0.0, -math.pi / 2)
    assert float(az) == pytest.approx(-0.25, abs=1e-12)


def test_default_zeta_reproduces_paper_alpha_x():
    zeta = drft.default_zeta("li2013")
    assert zeta * drft.li2013_plate_drag_generic() == pytest.approx(drft.PAPER_ALPHA_X, rel=1e-12)
    assert drft.default_zeta("normal") == drft.PAPER_ALPHA_X


def test_trig_form_equals_series():
    rng = np.random.default_rng(0)
    s = rng.uniform(-np.pi, np.pi, 500)
    g = rng.uniform(-np.pi / 2, np.pi / 2, 500)
    beta = np.mod(s + np.pi, np.pi) - np.pi / 2
    for mirror in (1.0, -1.0):
        ax, az = drft.li2013_generic(jnp.asarray(mirror * beta), jnp.asarray(g))
        bx, bz = _li2013_trig(-np.cos(2 * s), -mirror * np.sin(2 * s), np.cos(g), np.sin(g))
        np.testing.assert_allclose(np.asarray(ax), bx, atol=1e-14)
        np.testing.assert_allclose(np.asarray(az), bz, atol=1e-14)


@pytest.mark.parametrize("model", ["li2013", "normal"])
def test_drag_opposes_motion_and_mirrors(model):
    k = drft.coefficients(drft.Impactor(), drft.Medium(alpha_model=model), 9.81)
    # Half-buried disc sliding along +x: resisted along -x, pushed up.
    y = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    fx, fz, torque, power, wet = drft.tractions(y, k, model, 16)
    assert float(fx) < 0 and float(power) < 0 and float(wet) > 0
    # The mirror image (moving along -x) has the mirrored force, same lift, opposite torque.
    ym = jnp.array([0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    gx, gz, gtorque, gpower, _ = drft.tractions(ym, k, model, 16)
    assert float(gx) == pytest.approx(-float(fx), rel=1e-12)
    assert float(gz) == pytest.approx(float(fz), rel=1e-12)
    assert float(gtorque) == pytest.approx(-float(torque), rel=1e-12, abs=1e-14)
    assert float(gpower) == pytest.approx(float(power), rel=1e-12)


def test_no_force_above_surface_or_when_receding():
    k = drft.coefficients(drft.Impactor(), drft.Medium(cohesion=100.0), 9.81)
    above = jnp.array([0.0, 1.2, 0.0, 0.3, -1.0, 0.0, 0.0, 0.0])
    assert all(float(v) == 0.0 for v in drft.tractions(above, k, "li2013", 8))
    # Just touching and moving straight up: the wetted part is trailing, nothing resists.
    rising = jnp.array([0.0, 0.9, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    assert float(drft.tractions(rising, k, "li2013", 8)[4]) == 0.0
