"""Issue 20 item 4: the sweep over parameter draws is the sweep of each drawn medium.

`drft.sweep_draws` runs every (case, draw) row in one refilling batch; each row's outcome
must be the one its own solve gives, whatever rows share the batch with it.
"""

from __future__ import annotations

import numpy as np
import pytest

import drft

GRID = {
    "gravities": ("earth", "moon"),
    "cohesions": (0.0, 300.0),
    "speeds_earth": (1.0, 2.5, 4.5),
    "angles_deg": (20.0, 45.0, 70.0),
}


@pytest.mark.slow  # compiles the refilling solver (14 CPU-seconds)
def test_each_draw_is_the_solve_of_its_own_groups_alone():
    """Reference: every draw run by itself (its 36 rows alone in the batch), each row's
    groups from its own `drft.coefficients` call times the draw's factors, classified
    row by row; the probabilities are its outcome counts over the draws, exactly."""
    spread = {"zeta": 0.2, "lam": 0.2, "cohesion": 0.3}
    res = drft.sweep_draws(4, spread=spread, seed=3, **GRID)
    disc, medium, thr = drft.Impactor(), drft.Medium(), drft.OutcomeThresholds()
    rows = list(zip(res.g, res.speed, res.angle_deg, res.cohesion, strict=True))
    y0 = np.stack([drft.initial_state(disc, g, v, ang) for g, v, ang, _ in rows])
    k = [drft.coefficients(disc, drft.Medium(cohesion=c), g) for g, _, _, c in rows]
    counts = np.zeros_like(res.probability)
    for f in res.factors:
        kd = drft.Coefficients(
            *(np.array([getattr(q, n) for q in k]) * f[i] for i, n in enumerate(res.groups))
        )
        b = drft.simulate_batch(y0, kd, thresholds=thr, stop_when_decided=True, samples=False, chunk=32)
        for j in range(len(rows)):
            status = drft.STATUS[int(b.status[j])]
            if status != drft.Status.FAILED.label:
                o = drft.classify_observed(b.obs[j], status, b.final[j], thr, disc.gyration)
                counts[j, drft.OUTCOMES.index(o)] += 1
    assert medium.alpha_model == "li2013"  # the reference's solver is the draws' own
    np.testing.assert_array_equal(res.probability, counts / res.n_draws)
    # The grid is one whose outcomes the spread moves: the comparison is not vacuous.
    assert np.any(np.max(res.probability, axis=1) < 1.0)
