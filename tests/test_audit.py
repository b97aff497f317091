"""The DEM audit: energy rises, bed integrity, overlaps, and the bundled runs' verdicts."""

import numpy as np
import pandas as pd
import pytest

import dem_reference as dem
from dem_reference._audit import grain_contacts, judge
from drft import GrainMaterial, ParameterError


def test_energy_gain_is_the_largest_rise_from_an_earlier_minimum():
    # Falls from 10 to 4, rises to 7, falls to 1: the largest rise is 3 (from 4 to 7),
    # although the run ends 9 below its start.
    e = np.array([10.0, 8.0, 4.0, 5.0, 7.0, 3.0, 1.0])
    assert dem.energy_gain(e, 2.0) == pytest.approx(1.5)
    assert dem.energy_gain(np.linspace(5, 1, 20), 1.0) == 0.0


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_energy_gain_refuses_a_release_energy_that_is_not_positive(bad):
    with pytest.raises(ParameterError, match="release_energy"):
        dem.energy_gain(np.ones(3), bad)


def test_grain_contacts_finds_overlaps_across_the_periodic_edge():
    # Three grains of radius 1 in a box 10 wide: (0, 0) and (1.5, 0) overlap by 0.5; the
    # third, at x = 9.6, is 0.4 from the first across the edge (overlap 1.6) and 1.9 from
    # the second (overlap 0.1).
    grains = pd.DataFrame({"id": [1, 2, 3], "radius": [1.0] * 3, "x": [0.0, 1.5, 9.6], "y": [0.0, 0.0, 0.0]})
    pairs, worst = grain_contacts(grains, 10.0)
    assert pairs == {(1, 2), (1, 3), (2, 3)}
    assert worst == pytest.approx(1.6)


def test_judge_names_the_first_failed_check():
    assert judge(basis="sampled", energy_gain=0.5, contacts_kept=0.1)["audit"] == "energy"
    assert judge(basis="sampled", energy_gain=1e-4, contacts_kept=0.1)["audit"] == "contacts"
    assert judge(basis="sampled", energy_gain=1e-4, contacts_kept=0.9, overlap_max=0.2)["audit"] == "overlap"
    assert judge(basis="sampled", energy_gain=1e-4, lost=1)["audit"] == "lost"
    assert judge(basis="sampled", energy_gain=1e-4, contacts_kept=0.9, overlap_max=0.02)["audit"] == "ok"
    # A driven stage may gain energy and lose contacts: neither is checked.
    driven = judge(
        basis="driven", energy_gain=3.0, contacts_kept=0.1, check_energy=False, check_contacts=False
    )
    assert driven["audit"] == "ok"
    assert judge(basis="none")["audit"] == "unaudited"


@pytest.mark.parametrize(
    "field,value", [("energy_gain_max", 0.0), ("contacts_kept_min", 1.5), ("overlap_max_limit", -1)]
)
def test_thresholds_are_checked(field, value):
    with pytest.raises(ParameterError, match=field):
        dem.AuditThresholds(**{field: value})


def test_bundled_runs_carry_the_audit_and_the_broken_cell_fails():
    arms = pd.read_csv(dem.ARMS_DIR / "arm_runs.csv")
    for col in dem.AUDIT_COLUMNS:
        assert col in arms.columns
    failed = arms[dem.audit_failed(arms)]
    # The L = 2 r_mean Moon A4 cell (deck 5) gains ~7 release energies and keeps ~7-12 % of
    # its contacts: all 8 of its runs fail. Besides it only the deck-5 dt2 reruns of the
    # paper's ramped Moon beds fail, on a sampled energy rise of 1 to 3 % (the same defect).
    cells = set(zip(failed["series"], failed["arm"], failed["gravity"], strict=True))
    # The L2r cell (the spinning fixed layer of deck 5), dt2's A4 at the Moon, and Earth
    # members at the Bond-matched case under deck 6 (gamma_s 15,646 J/m^2: the step is at the
    # edge of the energy allowance; n16's members, shared by the bennu series' Earth cell).
    assert cells <= {
        ("L2r", "A4", "moon"),
        ("dt2", "A4", "moon"),
        ("n16", "earth", "earth"),
        ("bennu", "earth", "earth"),
        # The null control at the Moon is the Earth member's similarity image: its
        # Bond-matched members gain what Earth's do (0.0096 at 0.3 in both).
        ("n16", "A0", "moon"),
    }
    cohesive = failed[failed["arm"].isin(["earth", "A0"])]
    assert cohesive["audit"].isin(["energy", "overlap"]).all() and (cohesive["bennu_gamma_s"] > 0).all()

    l2r = failed[failed["series"] == "L2r"]
    assert len(l2r) == 8
    assert (l2r["energy_gain"] > 5).all() and (l2r["contacts_kept"] < 0.15).all()
    dt2 = failed[failed["series"] == "dt2"]
    assert (dt2["audit"] == "energy").all() and (dt2["audit_basis"] == "sampled").all()
    sound = arms[~dem.audit_failed(arms)]
    assert (sound["energy_gain"] <= dem.AuditThresholds().energy_gain_max).all()
    assert (sound["contacts_kept"] >= 0.25).all()


def test_a_failed_run_is_never_an_outcome():
    traj = pd.DataFrame(
        {
            "t": [0.0, 0.1, 0.2],
            "x": [0.0, 0.001, 0.002],
            "z": [0.01, 0.008, 0.008],
            "u": [0.0] * 3,
            "w": [0.0] * 3,
            "omega": [0.0] * 3,
            "contacts": [0.0, 3.0, 3.0],
        }
    )
    assert dem.impact_outcome(traj, 0.00758, 9.81, audit="energy") == "failed"
    assert dem.impact_outcome(traj, 0.00758, 9.81, audit="ok") != "failed"
    assert not dem.audit_failed(pd.DataFrame({"x": [1]})).any()


def _local_dump(path, step: int, rows: list[tuple]) -> None:
    body = "\n".join(" ".join(f"{v:.17g}" for v in r) for r in rows)
    path.write_text(
        f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ENTRIES\n{len(rows)}\nITEM: BOX BOUNDS pp ff pp\n"
        f"0 1\n0 1\n0 1\nITEM: ENTRIES c_pids[1] c_pids[2] c_pdist[1] c_pdist[2] c_pdist[3]\n{body}\n"
    )


def test_contact_energy_books_the_mindlin_spring_as_half_k_xi_squared(tmp_path):
    # One pair of equal grains (R = r/2) at overlap delta, its tangential spring stretched
    # by xi: Mindlin's stiffness is 8 G_eff a with a = (R delta)^(1/2) (LAMMPS's
    # `tangential mindlin NULL`), so F_t = k_t xi and the spring holds k_t xi^2 / 2 on top
    # of the Hertz energy (8/15) E* R^(1/2) delta^(5/2) and the DMT term -4 pi gamma R delta.
    mat = GrainMaterial()
    r, delta, xi, gamma = 1e-3, 2e-6, 3e-7, 0.5
    big_r = r / 2
    k_t = 8 * mat.tangential_modulus * np.sqrt(big_r * delta)
    dump = tmp_path / "pairs.dump"
    _local_dump(dump, 7, [(1, 2, 2 * r - delta, 0.0, k_t * xi)])
    radii = {1: r, 2: r, 3: 0.0075}
    e_star = mat.effective_modulus
    normal = (8 / 15) * e_star * np.sqrt(big_r) * delta**2.5 - 4 * np.pi * gamma * big_r * delta
    assert dem.contact_energy(dump, radii, e_star, gamma)[7] == pytest.approx(normal, rel=1e-12)
    both = dem.contact_energy(dump, radii, e_star, gamma, g_eff=mat.tangential_modulus)[7]
    assert both == pytest.approx(normal + 0.5 * k_t * xi**2, rel=1e-12)
    # G_eff of identical grains: 1 / G_eff = 2 (2 - nu) / G, G = E / (2 (1 + nu)).
    assert mat.tangential_modulus == pytest.approx(mat.shear_modulus / (2 * (2 - mat.poisson)), rel=1e-14)
    # A file without the F_t column (runs before it was dumped) books the normal springs.
    _local_dump(dump, 7, [(1, 2, 2 * r - delta, 0.0)])
    assert dem.contact_energy(dump, radii, e_star, gamma, g_eff=mat.tangential_modulus)[7] == pytest.approx(
        normal, rel=1e-12
    )


def test_contact_energy_books_no_adhesion_on_a_cohesionless_impactor(tmp_path):
    # The cohesionless-impactor control gives the disc-grain pairs Hertz without DMT: the
    # audit books -4 pi gamma R delta on the grain pairs only. The disc (id 3, the largest)
    # touches grain 2 at the same overlap as the grain pair 1-2.
    mat = GrainMaterial()
    r, a, delta, gamma = 1e-3, 7.5e-3, 2e-6, 0.5
    dump = tmp_path / "pairs.dump"
    _local_dump(dump, 3, [(1, 2, 2 * r - delta, 0.0), (2, 3, r + a - delta, 0.0)])
    radii = {1: r, 2: r, 3: a}
    e_star = mat.effective_modulus

    def hertz(big_r):
        return (8 / 15) * e_star * np.sqrt(big_r) * delta**2.5

    def dmt(big_r):
        return 4 * np.pi * gamma * big_r * delta

    grains, disc = r / 2, r * a / (r + a)
    both = hertz(grains) - dmt(grains) + hertz(disc) - dmt(disc)
    assert dem.contact_energy(dump, radii, e_star, gamma)[3] == pytest.approx(both, rel=1e-12)
    without = dem.contact_energy(dump, radii, e_star, gamma, impactor_gamma_s=0.0)[3]
    assert without == pytest.approx(both + dmt(disc), rel=1e-12)


@pytest.fixture(scope="module")
def tiny_earth(tmp_path_factory, seeded_cache, tiny_earth_bed):
    root = seeded_cache(tmp_path_factory.mktemp("audit-cache"))
    bed = tiny_earth_bed[0]
    earth = dem.settle_bed(bed, dem.Numerics(), g=9.81, root=root)
    return root, bed, earth


@pytest.mark.dem
@pytest.mark.slow
def test_a_sound_impact_passes_its_audit_with_energy_conserved(tiny_earth):
    root, bed, earth = tiny_earth
    spec = dem.ImpactSpec(speed=0.3, angle_deg=30.0, location=0.3, t_max=3.0)
    imp = dem.run_impact(earth, bed, dem.Numerics(), spec, root=root)
    a = imp.info["audit"]
    assert a["audit"] == "ok" and a["audit_basis"] == dem.TANGENTIAL_BASIS
    # Mechanical plus contact energy never rises by more than round-off: the disc's
    # energy goes into damping and friction, and the elastic energy the disc loads into
    # the bed's contacts, normal and tangential springs, is counted (without it the rise
    # is ~1e-2 release energies).
    assert a["energy_gain"] < 1e-5
    assert a["contacts_kept"] >= 0.25
    # The exact largest grain overlap at the output steps, below the force bound.
    assert 0 < a["overlap_max"] <= a["overlap_bound"] < 0.1
    total = np.loadtxt(imp.path / "energy_total.txt")
    assert abs(len(total) - imp.info["rows"]) <= 1  # a sample at every output step
    # The bed it fell on passed its own audit: at rest, overlaps of a per mille.
    assert earth.info["audit"]["audit"] == "ok" and earth.info["audit"]["overlap_max"] < 0.01


@pytest.mark.dem
@pytest.mark.slow
@pytest.mark.parametrize("steps_per_collision", [3.1, 3.0, 2.5])
def test_an_unstable_time_step_never_passes_as_evidence(tiny_earth, steps_per_collision):
    # A step of about a third of the collision time (50 is the default): the explicit
    # integration goes unstable, either flinging grains out of the box (LAMMPS stops:
    # the stage fails) or pumping energy into the bed (the audit fails it). It never
    # comes back as a sound run.
    root, bed, earth = tiny_earth
    numerics = dem.Numerics(steps_per_collision=steps_per_collision, dt_max=5e-2)
    spec = dem.ImpactSpec(speed=0.3, angle_deg=30.0, location=0.3, t_max=0.6)
    try:
        imp = dem.run_impact(earth, bed, numerics, spec, root=root)
    except dem.DemError as exc:
        assert "Lost atoms" in str(exc)
    else:
        assert imp.info["audit"]["audit"] in ("energy", "overlap", "lost")
        assert imp.info["audit"]["energy_gain"] > 0.01 or imp.info["audit"]["overlap_max"] > 0.1


@pytest.mark.dem
@pytest.mark.slow
def test_driven_and_bed_stages_record_their_audit(tiny_earth):
    root, bed, earth = tiny_earth
    num = dem.Numerics()
    moon = dem.change_gravity(earth, bed, num, g=1.625, root=root)
    a = moon.info["audit"]
    assert a["audit"] == "ok" and a["audit_basis"] == "rest"
    assert 0.5 < a["contacts_kept"] <= 1.5  # a gravity change keeps the bed's contact network
    plate = dem.run_plate(earth, bed, num, dem.PlateSpec(speed=0.2, height=0.004, samples=40), root=root)
    p = plate.info["audit"]
    # The plate does work on the bed: energy is not judged, overlaps and grains are.
    assert p["audit_basis"] == "driven" and p["energy_gain"] is None and p["audit"] == "ok"
    assert 0 < p["overlap_bound"] < 0.1


def test_audit_overview_counts_every_run_once():
    ref = dem.load_reference(dem.DATA_DIR)
    names = ["impact_runs", "map_runs", "arm_runs", "plate_runs", "tensile_runs", "arm_plate_runs"]
    table = dem.audit_overview({k: ref[k] for k in names}).set_index("table")
    assert (table["ok"] + table["unaudited"] + table["failed"] == table["runs"]).all()
    assert table.loc["arm_runs", "failed"] == int(dem.audit_failed(ref["arm_runs"]).sum()) >= 8
    # The worst values are over the runs that count: the failed cell's ~7 % is excluded.
    assert table.loc["arm_runs", "contacts_kept_min"] >= 0.25


def test_a_record_with_only_the_force_bound_is_judged_without_it():
    old = {
        "audit": "overlap",
        "audit_basis": "sampled",
        "energy_gain": 0.004,
        "contacts_kept": 1.0,
        "overlap_max": 0.105,
    }
    rec = dem.audit_record(old)
    assert rec["audit"] == "ok" and rec["overlap_max"] is None and rec["overlap_bound"] == 0.105
    assert dem.audit_record({**old, "energy_gain": 0.02})["audit"] == "energy"
