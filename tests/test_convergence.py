"""Outcome convergence: default settings (stopping when decided) against tighter, full runs."""

import numpy as np
import pytest

import drft

#: Earth speeds of the subset: 2.0 m/s is Fr 7.3, 4.5 m/s is Fr 16.5 (the cases whose outcome
#: used to depend on the output sampling: 16.5 / 50 deg and 7.3 / 20 deg at every gravity).
SPEEDS = (2.0, 4.5, 6.5)
ANGLES = (20.0, 35.0, 50.0, 65.0)


@pytest.mark.slow
def test_outcomes_converge_on_a_fixed_subset():
    cohesions = [drft.tensile_strength_fit(g) for g in drft.PAPER_GAMMA_S]
    rep = drft.sweep_convergence(cohesions=cohesions, speeds_earth=SPEEDS, angles_deg=ANGLES)
    for row in rep["differing"]:
        print(row)
    assert rep["cases"] == 3 * 4 * len(SPEEDS) * len(ANGLES)
    assert rep["agreement"] >= 0.999
    # Stopping when decided changes no outcome of the same settings run to the end.
    full = drft.sweep(cohesions=cohesions, speeds_earth=SPEEDS, angles_deg=ANGLES, stop_when_decided=False)
    np.testing.assert_array_equal(rep["result"].outcome, full.outcome)
    assert (rep["result"].status == "decided").mean() > 0.8
    # ... nor the observables it has integrated through.
    np.testing.assert_allclose(rep["result"].x_contact, full.x_contact, rtol=1e-12)
    np.testing.assert_allclose(rep["result"].max_depth, full.max_depth, rtol=1e-9)
    assert set(full.outcome) <= set(drft.OUTCOMES) and "unresolved" not in set(full.outcome)
