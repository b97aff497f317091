"""The study behind `drft reproduce`: simulations, sweeps and fits, measured and not yet judged.

`compute_study` runs everything the report needs and returns a `Study` of tables; the
claims (`analysis.claims`) judge it and the report (`analysis.report`) draws and writes it.

Bond numbers are named once each: `bond_dem` is the DEM's rho g a^2 / gamma_s (DEM run
tables, the disagreement case, the calibration), `bond_c` the DRFT traction's rho g a / c
(behaviour maps, the DEM maps' comparison); inf means cohesionless.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

import dem_reference as dem
import drft
from drft._errors import check_range

from ._paper import CONTOUR_ANGLE, CONTOUR_COHESIONS_EARTH, CONTOUR_FROUDE
from .dem_maps import cell_fractions, dem_separation_fits
from .separation import published_lines, separation_fits
from .skill import skill_study
from .tables import run_sweep, sweep_frame

__all__ = [
    "Study",
    "critical_angles",
    "compute_study",
    "CONTOUR_UNITS",
    "contour_trajectories",
    "depth_runout_sweep",
    "plate_calibration",
]

#: Units of `contour_trajectories`' table.
CONTOUR_UNITS = {
    "froude": "-",
    "angle_deg": "deg",
    "cohesion_earth": "Pa",
    "gravity": "",
    "t_scaled": "sqrt(a/g)",
    "x_scaled": "a",
    "z_scaled": "a",
    "phi": "rad",
    "outcome": "",
}


def critical_angles(
    df: pd.DataFrame, *, by: tuple[str, ...] = ("gravity", "gamma_s"), per_speed: bool = False
) -> pd.DataFrame:
    """Per map (rows grouped `by`; and per Froude number if `per_speed`): the lowest angle
    [deg] from which every case up to the top angle is a full-stop; NaN if the top angle is not."""
    keys = list(by) + (["froude"] if per_speed else [])
    if per_speed:  # DEM tables store Fr to 9 digits: equal Froude numbers must group together
        df = df.assign(froude=df["froude"].round(4))
    rows = []
    for key, m in df.groupby(keys):
        angles = np.sort(m["angle_deg"].unique())
        crit = np.nan
        for a in angles[::-1]:
            if (m.loc[m["angle_deg"] >= a, "outcome"] == "full-stop").all():
                crit = a
            else:
                break
        rows.append({**dict(zip(keys, key, strict=True)), "critical_angle_deg": crit})
    return pd.DataFrame(rows)


@dataclass
class Study:
    """Everything `compute_study` measured (tables; nothing judged or drawn yet).

    Attributes:
        quick: the reduced study. scaling: `scaling.scaling_report()`. contours: the
        trajectory-contour table. maps, fits, lines, critical: the DRFT behaviour maps,
        their fitted and published separation lines, critical angles. ref: the DEM
        reference (`load_reference`). dem, drft: the disagreement-case runs (DEM, with
        each run's experiment `arm`, `failed` outcomes and outcome margins; DRFT
        counterparts; empty without DEM impacts). divergence: the largest distance
        between gravities within each experiment. dem_map, drft_map, agreement,
        map_critical: the DEM maps against DRFT on their grid (empty without maps).
        dem_cells, dem_line_fits: the paper's map protocol on the DEM maps (outcome fractions
        per cell over its impact locations, `analysis.dem_maps`) and the separation lines
        fitted to their majority outcomes. arms: the arms experiment
        (`dem_arms.arms_study`; empty without a bundled arms export).
        plate_fits: {label: `fit_plate` result}. alpha_lambda: the paper's table against
        ours. tensile: DEM tensile tests. calibration: per-experiment, per-gravity and
        joint fits (empty when quick or without DEM impacts). skill: the held-out skill
        (`analysis.skill.skill_table`'s tables; () when quick). wall_s: compute time [s].
    """

    quick: bool
    scaling: dict
    contours: pd.DataFrame
    maps: pd.DataFrame
    fits: pd.DataFrame
    lines: pd.DataFrame
    critical: pd.DataFrame
    ref: dict
    dem: pd.DataFrame
    drft: pd.DataFrame
    divergence: pd.DataFrame
    dem_map: pd.DataFrame
    drft_map: pd.DataFrame
    agreement: pd.DataFrame
    map_critical: pd.DataFrame
    plate_fits: dict
    alpha_lambda: pd.DataFrame
    tensile: pd.DataFrame
    calibration: pd.DataFrame = field(default_factory=pd.DataFrame)
    dem_cells: pd.DataFrame = field(default_factory=pd.DataFrame)
    dem_line_fits: pd.DataFrame = field(default_factory=pd.DataFrame)
    arms: dict = field(default_factory=dict)
    skill: tuple = ()
    wall_s: float = 0.0


def _bond_text(frame: pd.DataFrame, column: str) -> pd.DataFrame:
    """`column` as text to 4 digits: equal Bond numbers of different gravities group together."""
    return frame.assign(**{column: [f"{b:.4g}" for b in frame[column]]})


def plate_calibration(ref: dict) -> tuple[pd.DataFrame, dict]:
    """alpha and lambda fitted to every plate series of the bundle (`fitting.fit_plate`):
    the reference's (the Earth bed every arm starts from) and each arm series' own (the
    paper's Moon bed, A4), one fit per (series, arm, gravity, gamma_s), never pooled across
    series; drags whose audit failed (`dem_reference.audit_failed`) enter no fit.

    Returns:
        (the calibration table: `gravity` (the bed, with its arm and series where not the
        reference's, e.g. "moon (A4 bed)", "moon (A4 bed, plates6)"), `gamma_s` [J/m^2],
        `alpha_x_N_cm3`, `alpha_z_N_cm3` [N/cm^3] and errors, `c_x_Pa` [Pa], `lambda` [-],
        `zeta_li2013_N_m3` [N/m^3], `runs`; the fits by "<gravity>, gamma_s = <g> J/m^2",
        each with its `bed_id`).
    """
    from . import fitting

    rows, plate_fits = [], {}
    # The reference's plate series (the Earth bed every arm starts from) and the arms' own
    # (in the paper's Moon bed, A4).
    series = [(ref["plate_runs"], ref["plate_records"], ref["beds"], "")]
    apr = ref.get("arm_plate_runs", pd.DataFrame())
    if len(apr):
        apr = apr if "series" in apr else apr.assign(series="main")
        for (name, arm), runs in apr.groupby(["series", "arm"], sort=False):
            # Each plate series is its own fit: `main` (deck 5, before the audit) and
            # `plates6` (the same drags at deck 6, audited) are never pooled.
            tag = f" ({arm} bed)" if name == "main" else f" ({arm} bed, {name})"
            series.append((runs, ref["arm_plate_records"], ref["arm_beds"], tag))
    for pr, rec, beds, tag in series:
        # A drag whose audit failed is no evidence: it enters no fit.
        pr = pr[~dem.audit_failed(pr)] if len(pr) else pr
        for (grav, gs), runs in pr.groupby(["gravity", "gamma_s"]) if len(pr) else []:
            bed = beds[beds["bed_id"] == runs["bed_id"].iloc[0]] if len(beds) else beds
            packing = float(bed["packing_fraction"].iloc[0]) if len(bed) else drft.PACKING_FRACTION
            f = fitting.fit_plate(runs, rec, rho_c=packing * drft.GRAIN_DENSITY)
            f["bed_id"] = runs["bed_id"].iloc[0]
            plate_fits[f"{grav}{tag}, gamma_s = {gs:g} J/m^2"] = f
            rows.append(
                {
                    "gravity": f"{grav}{tag}",
                    "gamma_s": float(gs),
                    "alpha_x_N_cm3": f["alpha_x"] / 1e6,
                    "alpha_x_err": f["alpha_x_err"] / 1e6,
                    "alpha_z_N_cm3": f["alpha_z"] / 1e6,
                    "alpha_z_err": f["alpha_z_err"] / 1e6,
                    "c_x_Pa": f.get("c_x", 0.0),
                    "c_x_err": f.get("c_x_err", 0.0),
                    "alpha_method": f.get("alpha_method", ""),
                    "lambda": f["lambda"],
                    "lambda_err": f["lambda_err"],
                    "zeta_li2013_N_m3": f["zeta_li2013"],
                    "runs": len(runs),
                }
            )
    table = pd.DataFrame(
        rows,
        columns=[
            "gravity",
            "gamma_s",
            "alpha_x_N_cm3",
            "alpha_x_err",
            "alpha_z_N_cm3",
            "alpha_z_err",
            "c_x_Pa",
            "c_x_err",
            "alpha_method",
            "lambda",
            "lambda_err",
            "zeta_li2013_N_m3",
            "runs",
        ],
    )
    return table, plate_fits


def compute_study(
    *, quick: bool = False, data_dir: Path | None = None, log: Callable[[str], None] = print
) -> Study:
    """Run the study's simulations, sweeps and fits; judge and draw nothing.

    `quick`: behaviour maps at Earth and Bennu with gamma_s 0 and 0.2 only, no
    differentiable calibration. The full study: 3 gravities x the paper's gamma_s and the
    calibration of DRFT against the DEM disagreement case.

    Raises:
        drft.ParameterError: `data_dir` is not a readable DEM reference folder.
    """
    from . import compare, dem_arms, fitting, scaling

    t0 = time.time()
    ref = dem.load_reference(data_dir or dem.DATA_DIR)
    log("scaling: symbolic residuals and numerical collapse")
    rep = scaling.scaling_report()
    log("trajectory contours")
    contours = contour_trajectories()
    gravities = ["earth", "bennu"] if quick else ["earth", "moon", "bennu"]
    gammas = [0.0, 0.2] if quick else list(drft.PAPER_GAMMA_S)
    log(f"behaviour maps: {len(gravities)} gravities x {len(gammas)} cohesions")
    maps = compare._with_bond_c(run_sweep(gravities, [drft.tensile_strength_fit(g) for g in gammas]))
    fits, lines, crit = separation_fits(maps), published_lines(maps), critical_angles(maps)

    d = compare.dem_impacts(ref)
    m = div = cal = pd.DataFrame()
    if len(d):
        log("DEM against DRFT")
        d = _reference_outcomes(d, ref["impact_trajectories"])
        m = compare.drft_counterparts(d).assign(arm=d["arm"].to_numpy())
        div = _divergence_by_experiment(d, m)
        if not quick:
            cal = _calibrate(d, ref["impact_trajectories"], log)

    dmap = compare.dem_map_frame(ref)
    mmap = agree = mcrit = cells = line_fits = pd.DataFrame()
    if len(dmap):
        log(f"DEM maps against DRFT ({len(dmap)} DEM impacts)")
        cells = cell_fractions(dmap)
        line_fits = dem_separation_fits(cells)
        mmap = compare.drft_map_like(dmap)
        agree = compare.map_agreement(dmap, mmap)
        mcrit = critical_angles(_bond_text(dmap, "bond_c"), by=("gravity", "bond_c"), per_speed=True).merge(
            critical_angles(_bond_text(mmap, "bond_c"), by=("gravity", "bond_c"), per_speed=True),
            on=["gravity", "bond_c", "froude"],
            suffixes=("_dem", "_drft"),
        )

    ours, plate_fits = plate_calibration(ref)
    paper = fitting.PAPER_ALPHA_LAMBDA.rename(
        columns={"alpha_x_N_cm3": "paper_alpha_x", "alpha_z_N_cm3": "paper_alpha_z", "lambda": "paper_lambda"}
    )
    tt = (
        fitting.tensile_table(ref["tensile_runs"])
        if len(ref["tensile_runs"])
        else pd.DataFrame(
            columns=["gravity", "gamma_s", "sigma_dem", "sigma_paper_fit", "sigma_paper_listed"]
        )
    )
    skill = skill_study(ref, quick=quick, log=log)
    arms = {}
    if len(ref.get("arm_runs", [])):
        log(f"arms experiment ({len(ref['arm_runs'])} DEM impacts)")
        arms = dem_arms.arms_study(ref, plate_fits=plate_fits, calibration=cal)
    return Study(
        quick=quick,
        arms=arms,
        scaling=rep,
        contours=contours,
        maps=maps,
        fits=fits,
        lines=lines,
        critical=crit,
        ref=ref,
        dem=d,
        drft=m,
        divergence=div,
        dem_map=dmap,
        drft_map=mmap,
        agreement=agree,
        map_critical=mcrit,
        plate_fits=plate_fits,
        alpha_lambda=paper.merge(ours, on=["gravity", "gamma_s"], how="outer", sort=False),
        tensile=tt,
        calibration=cal,
        skill=skill,
        dem_cells=cells,
        dem_line_fits=line_fits,
        wall_s=time.time() - t0,
    )


def _reference_outcomes(d: pd.DataFrame, traj: pd.DataFrame) -> pd.DataFrame:
    """The reference's impacts (`compare.dem_impacts`) with their experiment (`arm`, the
    kind of impact: `compare.EXPERIMENTS`; `paper` where an older export has none), the
    outcome `failed` where the run's audit failed, and each outcome's margin to the
    classifier's thresholds (`dem_arms.outcome_sensitivity`: `margin` [-], the smallest
    relative move of one threshold that changes it, and `margin_threshold`)."""
    from . import dem_arms

    d = d.copy()
    if "arm" not in d.columns:
        d["arm"] = "paper"
    failed = dem_arms.audit_failed(d)
    margins, which = [], []
    for i, r in d.iterrows():
        if failed[i]:
            margins.append(math.nan)
            which.append("")
            continue
        sens = dem_arms.outcome_sensitivity(
            traj[traj["run_id"] == r["run_id"]], float(r["radius"]), float(r["g"])
        )
        margins.append(sens["margin"])
        which.append(sens["margin_threshold"])
    d.loc[failed, "outcome"] = "failed"
    d["margin"] = margins
    d["margin_threshold"] = which
    return d


def _divergence_by_experiment(d: pd.DataFrame, m: pd.DataFrame) -> pd.DataFrame:
    """Largest distance [a] between the scaled trajectories of different gravities, DEM
    and DRFT (`compare.divergence`), per experiment (never across two), Bond number and
    release point; runs whose audit failed are left out, as are experiments run at one
    gravity only."""
    from . import compare

    out = []
    ok = (d["outcome"] != "failed").to_numpy()
    for kind in dict.fromkeys(d["arm"]):
        sel = ok & (d["arm"] == kind).to_numpy()
        if d.loc[sel, "gravity"].nunique() < 2:
            continue
        j = compare.divergence(d[sel]).merge(
            compare.divergence(m[sel]).drop(columns="gravities"),
            on=["location", "bond_dem"],
            suffixes=("_dem", "_drft"),
        )
        j = j[j["gravities"].str.contains(",")]
        out.append(j.assign(experiment=compare.EXPERIMENTS.get(kind, kind))[["experiment", *j.columns]])
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()


def _calibrate(d: pd.DataFrame, traj: pd.DataFrame, log) -> pd.DataFrame:
    """Per-gravity and joint calibrations of DRFT against the DEM disagreement case, per
    experiment of the reference (the paper's law, the null control, ...: fits never mix
    two), one row per fit with the `experiment`, the fitted `run_id` (joint: all of them)."""
    from .calibration import TargetTrajectory, calibrate, to_si
    from .compare import drft_cohesion

    log("differentiable calibration against the DEM")
    d = d[d["location"] == d["location"].min()]  # one impact per (gravity, Bond): the disagreement case
    d = d[d["outcome"] != "failed"]
    rows = []
    for (kind, bond), grp in d.groupby(["arm", "bond_dem"], sort=False):
        targets = []
        for _, r in grp.iterrows():
            t = traj[traj["run_id"] == r["run_id"]]
            targets.append(
                (
                    r["gravity"],
                    r["run_id"],
                    float(r["g"]),
                    TargetTrajectory.from_table(
                        t["t"].to_numpy(),
                        t["x"].to_numpy(),
                        t["z"].to_numpy(),
                        t["u"].to_numpy(),
                        t["w"].to_numpy(),
                        radius=float(r["radius"]),
                        g=float(r["g"]),
                    ),
                )
            )
        cohesionless = math.isinf(bond)
        # Start from the default medium with the Bennu-scale cohesion (the DEM-to-DRFT mapping
        # `compare.drft_cohesion` at Bennu); a cohesionless bed keeps c = 0.
        c = drft_cohesion(bond, drft.GRAVITY["bennu"])
        k0 = drft.coefficients(drft.Impactor(), drft.Medium(cohesion=c), drft.GRAVITY["bennu"])
        fixed = ("k_coh",) if cohesionless else ()
        head = {"experiment": kind}
        for name, rid, g, tg in targets:
            log(f"  calibrating {kind} Bo {bond:.3g} {name}")
            f = calibrate([tg], k0, fixed=fixed, max_iterations=60, tol=1e-4)
            rows.append(
                head
                | {"bond_dem": bond, "fit": name, "run_id": rid}
                | f
                | to_si(f["k_alpha"], f["k_lam"], f["k_coh"], g=g)
            )
        if len(targets) > 1:
            log(f"  calibrating {kind} Bo {bond:.3g} jointly")
            f = calibrate([tg for *_, tg in targets], k0, fixed=fixed, max_iterations=60, tol=1e-4)
            rows.append(
                head
                | {
                    "bond_dem": bond,
                    "fit": "joint",
                    "run_id": ",".join(rid for _, rid, _, _ in targets),
                    **f,
                    **to_si(f["k_alpha"], f["k_lam"], f["k_coh"], g=drft.EARTH_GRAVITY),
                }
            )
    return pd.DataFrame(rows)


def contour_trajectories(
    froude: float = CONTOUR_FROUDE,
    angle_deg: float = CONTOUR_ANGLE,
    cohesions_earth: Sequence[float] = CONTOUR_COHESIONS_EARTH,
    gravities: Sequence[str | float] = ("earth", "moon", "bennu"),
    *,
    settings: drft.SolverSettings = drft.SolverSettings(n_save=801),
    impactor: drft.Impactor = drft.Impactor(),
    shape=None,
) -> pd.DataFrame:
    """The trajectories of the paper's Figure matlab_implementation, in scaled coordinates.

    One trajectory per Earth cohesion (Bond-scaled to each gravity, c* = c g*/g_E) and
    gravity, at `froude` and `angle_deg`, of the disc `impactor` or of `shape` (a
    `drft.Ellipse` / `drft.Polygon`; lengths then over its half-width, as in
    `drft.simulate`). Everything is checked before the first run.

    Returns:
        Rows (froude, angle_deg, cohesion_earth, gravity, t_scaled, x_scaled, z_scaled,
        phi, outcome); units `CONTOUR_UNITS`.

    Raises:
        drft.ParameterError: froude not > 0, angle_deg outside (0, 90], a cohesion < 0, an
            unknown gravity, no cohesions or no gravities.
    """
    gs = [drft.resolve_gravity(name) for name in gravities]
    cohesions = [
        check_range("cohesion_earth", c, 0.0, math.inf, hi_open=True, unit="Pa") for c in cohesions_earth
    ]
    angle_deg = check_range("angle_deg", angle_deg, 0.0, 90.0, lo_open=True, unit="deg")
    a = (impactor if shape is None else shape).half_width
    speeds = [drft.speed_from_froude(froude, g, a) for g in gs]  # checks froude
    if not gs or not cohesions:
        raise drft.ParameterError("gravities" if not gs else "cohesions_earth", [], "at least one value")
    rows = []
    for c_e in cohesions:
        for name, g, v in zip(gravities, gs, speeds, strict=True):
            tr = drft.simulate(
                gravity=g,
                speed=v,
                angle_deg=angle_deg,
                medium=drft.Medium(cohesion=c_e * g / drft.EARTH_GRAVITY),
                settings=settings,
                impactor=impactor,
                shape=shape,
            )
            rows.append(
                pd.DataFrame(
                    {
                        "froude": float(froude),
                        "angle_deg": angle_deg,
                        "cohesion_earth": c_e,
                        "gravity": name if isinstance(name, str) else drft.gravity_name(g),
                        "t_scaled": tr.t / math.sqrt(a / g),
                        "x_scaled": tr.state[:, drft.STATE.x] / a,
                        "z_scaled": tr.state[:, drft.STATE.z] / a,
                        "phi": tr.state[:, drft.STATE.phi],
                        "outcome": tr.outcome,
                    }
                )
            )
    return pd.concat(rows, ignore_index=True)


def depth_runout_sweep(
    gravities: Sequence[str | float] = ("earth",),
    cohesions: Sequence[float] = CONTOUR_COHESIONS_EARTH,
    **sweep_kw,
) -> pd.DataFrame:
    """The sweep behind `depth_runout_maps`: the paper's grid run to the end (depth and run-out are final values).

    Arguments:
        gravities, cohesions [Pa]: as `drft.sweep`; **sweep_kw: more `drft.sweep` arguments
            (`progress` callback, `speeds_earth`, ...).

    Returns:
        The sweep table (sweep schema).
    """
    return sweep_frame(drft.sweep(list(gravities), list(cohesions), stop_when_decided=False, **sweep_kw))
