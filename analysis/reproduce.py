"""`drft reproduce`: the study from the bundled DEM reference and fresh DRFT computations.

Writes a report folder: figures, the CSV behind each, and `report.md`, which puts each claim
of the paper next to what this project measured.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

import dem_reference as dem
import drft

from ._io import save_figure, write_csv, write_json, write_text
from .tables import SWEEP_UNITS, run_sweep

__all__ = ["critical_angles", "reproduce"]


def critical_angles(df: pd.DataFrame, *, by: tuple[str, ...] = ("gravity", "gamma_s"),
                    per_speed: bool = False) -> pd.DataFrame:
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


def _md_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = [format(v, floatfmt) if isinstance(v, (float, np.floating)) else str(v) for v in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def reproduce(out: Path, *, quick: bool = False, fmt: str = "png", data_dir: Path | None = None,
              log: Callable[[str], None] = print) -> Path:
    """Write the report folder `out`; returns the path of `report.md`.

    `quick` (about a minute on 2 cores): behaviour maps at Earth and Bennu with gamma_s 0
    and 0.2 only, no differentiable calibration. The full run (6 to 10 minutes): 3 gravities
    x 4 cohesions and the calibration of DRFT against the DEM disagreement case. Both
    compare the bundled DEM maps with DRFT on the same grid.
    """
    from . import compare, figures, fitting, scaling, separation

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    md: list[str] = ["# drft reproduce: the paper's claims against what this project measures", ""]
    md.append(f"Mode: {'quick' if quick else 'full'}. Generated {time.strftime('%Y-%m-%d %H:%M:%S')}. "
              "Figures and the CSV behind each are in this folder. Units: SI unless a column says otherwise.")

    # 1. Scaling: symbolic and numerical collapse.
    log("scaling: symbolic residuals and numerical collapse")
    rep = scaling.scaling_report()
    write_json(out / "scaling.json", rep)
    md += ["", "## 1. DRFT collapses under Froude and Bond scaling", "",
           "Paper: with t* = t sqrt(g/g*) and c* scaled, Eqs. cohorigeom and cohstareomreturned coincide.", "",
           f"- Symbolic residual of the g* equation, c* = c g*/g: **{rep['symbolic_residual']}**; per-element "
           f"(Fx, Fz, torque): {rep['element_residual']}.",
           f"- With c left unscaled: `{rep['symbolic_residual_unscaled']}`; with the paper's wording c* = c g/g* "
           f"(notes 4.5): `{rep['symbolic_residual_paper_text']}`.",
           f"- Numerically (Fr {rep['froude']:g}, {rep['angle_deg']:g} deg, c = {rep['cohesion_earth']:g} Pa on Earth): "
           f"max deviation {rep['max_deviation']:.2e} a Bond-scaled, outcomes {rep['outcomes']}; "
           f"unscaled {rep['max_deviation_unscaled']:.3g} a, outcomes {rep['outcomes_unscaled']}."]

    # 2. Trajectory contours (paper Fig. matlab_implementation).
    log("trajectory contours")
    fig = figures.trajectory_contours()
    save_figure(fig, out / f"trajectory_contours.{fmt}", dpi=130)
    write_csv(out / "trajectory_contours.csv", fig.table)
    oc = fig.table.groupby(["cohesion_earth", "gravity"])["outcome"].first().unstack()
    md += ["", "## 2. Matching DRFT trajectories across gravity (Fig. matlab_implementation)", "",
           "Angle 40 deg, Fr 25.7, c = 0 and 1000 Pa on Earth, Bond-scaled: the three gravities overlap in scaled "
           f"coordinates (`trajectory_contours.{fmt}`). Outcomes:", "", _md_table(oc.reset_index())]

    # 3. Behaviour maps, separation lines, critical angle.
    gravities = ["earth", "bennu"] if quick else ["earth", "moon", "bennu"]
    gammas = [0.0, 0.2] if quick else list(drft.PAPER_GAMMA_S)
    log(f"behaviour maps: {len(gravities)} gravities x {len(gammas)} cohesions")
    df = run_sweep(gravities, [drft.tensile_strength_fit(g) for g in gammas])
    write_csv(out / "behaviour_maps.csv", df, SWEEP_UNITS)
    fig = figures.behaviour_maps(df)
    save_figure(fig, out / f"behaviour_maps.{fmt}", dpi=130)
    fits = pd.DataFrame(fig.fits)
    write_csv(out / "separation_fits.csv", fits)
    lines = pd.DataFrame([separation.published_lines_on_grid(float(m["g"].iloc[0]), float(gs), m["speed"].unique(),
                                                             m["angle_deg"].unique())
                          for (_, gs), m in df.groupby(["gravity", "gamma_s"])])
    write_csv(out / "published_lines.csv", lines)
    crit = critical_angles(df)
    write_csv(out / "critical_angles.csv", crit, {"gamma_s": "J/m^2", "critical_angle_deg": "deg"})
    counts = df.groupby(["gravity", "gamma_s"])["outcome"].value_counts().unstack(fill_value=0).reset_index()
    md += ["", "## 3. Behaviour maps, separation lines, critical angle", "",
           "DRFT maps (cohesion c = sigma(gamma_s) by the paper's tensile fit) in the paper's colours with the "
           f"published lines and lines fitted to each map (`behaviour_maps.{fmt}`). Outcome counts:", "",
           _md_table(counts), "",
           "Paper: critical angle about 50 deg on Earth and Moon for all cohesions. DRFT:", "", _md_table(crit), "",
           "Published lines on these grids (notes 4.3, 4.4: pi5 = Fr^2 when gamma_s = 0; c_g gamma_s >> rho g a^2): "
           "fraction of the grid's speeds where each line has a real angle:", "",
           _md_table(lines[["g", "gamma_s", "pi5_min", "pi5_max", "fraction_real_rc", "fraction_real_ro"]])]
    if len(fits):
        md += ["", "Fitted theta^2 = A - B/pi5^2 (c_g = 1e5 held):", "",
               _md_table(fits[[c for c in ("gravity", "gamma_s", "line", "A", "A_err", "B", "B_err", "n_points")
                               if c in fits]])]

    # 4. DEM against DRFT in the disagreement case.
    ref = dem.load_reference(data_dir or dem.DATA_DIR)
    d = compare.dem_impacts(ref)
    md += ["", "## 4. DEM does not collapse; DRFT does (Fig. DEM_traj)", "",
           f"Every outcome in this report, DEM and DRFT alike, is from drft's classifier `{drft.CLASSIFIER_VERSION}` "
           "(DEM runs re-classified from their bundled trajectories; DRFT from the continuous solution).", ""]
    if len(d):
        log("DEM against DRFT")
        m = compare.drft_counterparts(d)
        fig = compare.comparison_figure(d, m)
        save_figure(fig, out / f"dem_vs_drft.{fmt}", dpi=130)
        table = pd.DataFrame({"gravity": d["gravity"], "bond": d["bond"], "gamma_s": d["gamma_s"],
                              "location": d["location"], "dem_outcome": d["outcome"],
                              "drft_outcome": m["outcome"].to_numpy(), "drft_cohesion_Pa": m["cohesion"].to_numpy(),
                              "classifier": drft.CLASSIFIER_VERSION})
        write_csv(out / "dem_vs_drft_outcomes.csv", table, {"gamma_s": "J/m^2", "drft_cohesion_Pa": "Pa"})
        div = compare.divergence(d).merge(compare.divergence(m).drop(columns="gravities"), on=["location", "bond"],
                                          suffixes=("_dem", "_drft"))
        write_csv(out / "divergence.csv", div, {"max_divergence_a_dem": "a", "max_divergence_a_drft": "a"})
        scaled = pd.concat([pd.concat([r["scaled"].assign(model=model, gravity=r["gravity"], bond=r["bond"])
                                       for _, r in frame.iterrows()]) for model, frame in (("dem", d), ("drft", m))])
        write_csv(out / "dem_vs_drft.csv", scaled, {"tau": "sqrt(a/g)", "x_a": "a", "z_a": "a"})
        md += ["Paper: cohesionless full-stop at all gravities; at Bo = 9.37e-5 ricochet on Earth and Moon, "
               "roll-out on Bennu. This project's bundled DEM (1200 grains, see `drft dem summary`) and DRFT with "
               "the same Froude and Bond numbers:", "", _md_table(table), "",
               "Largest distance between the scaled trajectories of different gravities [a] (DEM against DRFT):", "",
               _md_table(div)]
        missing = ref["provenance"].get("missing", [])
        if missing:
            md += ["", f"Not yet in the bundled reference ({len(missing)} stages of the plan): "
                   + "; ".join(missing[:12]) + (" ..." if len(missing) > 12 else "")]
        if not quick:
            md += _calibration_section(d, ref["impact_trajectories"], out, log)
    else:
        md += ["The bundled reference has no impacts yet (`drft dem reference` computes them)."]
    md += _map_section(ref, out, fmt, log)

    # 5. alpha / lambda from plate drag.
    md += ["", "## 5. alpha and lambda from plate drag (Table alpha_lambda)", ""]
    pr, rec, beds = ref["plate_runs"], ref["plate_records"], ref["beds"]
    rows, plate_fits = [], {}
    for (grav, gs), runs in (pr.groupby(["gravity", "gamma_s"]) if len(pr) else []):
        bed = beds[beds["bed_id"] == runs["bed_id"].iloc[0]]
        rho_c = float(bed["packing_fraction"].iloc[0]) * drft.GRAIN_DENSITY if len(bed) else drft.GRAIN_DENSITY * 0.82
        f = fitting.fit_plate(runs, rec, rho_c=rho_c)
        plate_fits[f"{grav}, gamma_s = {gs:g} J/m^2"] = f
        rows.append({"gravity": grav, "gamma_s": gs, "alpha_x_N_cm3": f["alpha_x"] / 1e6,
                     "alpha_x_err": f["alpha_x_err"] / 1e6, "alpha_z_N_cm3": f["alpha_z"] / 1e6,
                     "alpha_z_err": f["alpha_z_err"] / 1e6, "lambda": f["lambda"], "lambda_err": f["lambda_err"],
                     "zeta_li2013_N_m3": f["zeta_li2013"], "runs": len(runs)})
    paper = fitting.PAPER_ALPHA_LAMBDA.rename(columns={"alpha_x_N_cm3": "paper_alpha_x", "alpha_z_N_cm3": "paper_alpha_z",
                                                       "lambda": "paper_lambda"})
    ours = pd.DataFrame(rows, columns=["gravity", "gamma_s", "alpha_x_N_cm3", "alpha_x_err", "alpha_z_N_cm3",
                                       "alpha_z_err", "lambda", "lambda_err", "zeta_li2013_N_m3", "runs"])
    table = paper.merge(ours, on=["gravity", "gamma_s"], how="left")
    write_csv(out / "alpha_lambda.csv", table, {"alpha_x_N_cm3": "N/cm^3", "alpha_z_N_cm3": "N/cm^3",
                                                "alpha_x_err": "N/cm^3", "alpha_z_err": "N/cm^3",
                                                "paper_alpha_x": "N/cm^3", "paper_alpha_z": "N/cm^3",
                                                "zeta_li2013_N_m3": "N/m^3"})
    if plate_fits:
        fig = figures.plate_fits(plate_fits)
        save_figure(fig, out / f"plate_fits.{fmt}", dpi=130)
        write_csv(out / "plate_fits.csv", fig.table,
                  {"speed": "m/s", "depth": "m", "stress_x": "Pa", "stress_x_err": "Pa", "stress_z": "Pa",
                   "stress_z_err": "Pa", "rho_v2": "Pa", "lambda_run": "-"})
    md += ["Quasi-static alpha (F/A over centroid depth) and lambda ((F/A - alpha z)/(rho_c v^2)) from the bundled "
           f"plate runs (`plate_fits.{fmt}`, `plate_fits.csv`), next to the paper's table (empty where the plate runs "
           "are not yet bundled):", "", _md_table(table)]

    # 6. sigma(gamma_s).
    tt = fitting.tensile_table(ref["tensile_runs"]) if len(ref["tensile_runs"]) else pd.DataFrame(
        columns=["gravity", "gamma_s", "sigma_dem", "sigma_paper_fit", "sigma_paper_listed"])
    listed = pd.DataFrame({"gamma_s": drft.PAPER_GAMMA_S, "sigma_listed": drft.PAPER_SIGMA_LISTED,
                           "sigma_fit": [drft.tensile_strength_fit(g) for g in drft.PAPER_GAMMA_S]})
    write_csv(out / "sigma_gamma.csv", tt, {"gamma_s": "J/m^2", "sigma_dem": "Pa", "sigma_paper_fit": "Pa",
                                            "sigma_paper_listed": "Pa"})
    _sigma_figure(tt, out / f"sigma_gamma.{fmt}")
    md += ["", "## 6. Bulk tensile strength sigma(gamma_s)", "",
           "Paper fit log10 sigma = 1.4354 log10 gamma_s + 1.4303 against its listed values (notes 4.1):", "",
           _md_table(listed), "", "DEM tensile tests of the bundled reference (peak force over width x 2 r_mean):", "",
           _md_table(tt) if len(tt) else "(none bundled yet)"]

    # 7. The inconsistencies.
    md += ["", "## 7. Where the paper contradicts itself (notes section 4), as computed here", "",
           "| item | the paper | computed |", "|---|---|---|",
           "| 1 sigma | 0, 0.0133, 0.1319, 26.93 Pa | fit: " + ", ".join(f"{v:.4g}" for v in listed["sigma_fit"]) + " Pa |",
           f"| 2 time step | 3.668 ms | Burns: {dem.burns_time_step(0.96e-3) * 1e6:.3f} us for r = 0.96 mm |",
           f"| 3 pi5, gamma_s = 0 | reduces to Fr | {float(separation.pi5(1.5, 9.81, 0.0)):.4g} = Fr^2 at 1.5 m/s "
           f"(Fr = {drft.froude(1.5, 9.81):.4g}) |",
           f"| 4 c_g gamma_s | comparable to rho g a^2 | 1e5 x 0.1 = 1e4 J/m^2 against {drft.GRAIN_DENSITY * 9.81 * drft.IMPACTOR_RADIUS**2:.3g} "
           f"(Earth), {drft.GRAIN_DENSITY * 6.27e-5 * drft.IMPACTOR_RADIUS**2:.3g} (Bennu) J/m^2 |",
           f"| 5 c* | scaled with g/g* | residual with c g/g*: `{rep['symbolic_residual_paper_text']}`; with c g*/g: 0 |",
           "| 6 restitution | 0.66 | " + _restitution_text() + " |",
           "| 7 bed | 6900 grains, 133 r x 70 r | 6900 discs of 1.2 mm fill ~200 r at 133 r wide |"]
    md += ["", f"Wall time: {time.time() - t_start:.0f} s."]
    return write_text(out / "report.md", "\n".join(md) + "\n")


def _restitution_text() -> str:
    try:
        from dem_reference._contact import measure_restitution

        return ", ".join(f"{measure_restitution(v):.3f} at {v:g} m/s" for v in (0.01, 0.1, 1.0))
    except dem.DemError as exc:  # LAMMPS missing: say so, do not invent
        return f"not measured ({exc})"


def _sigma_figure(tt: pd.DataFrame, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    gs = np.logspace(-2, 4, 50)
    ax.loglog(gs, [drft.tensile_strength_fit(g) for g in gs], "k-", label="paper fit")
    ax.loglog(drft.PAPER_GAMMA_S[1:], drft.PAPER_SIGMA_LISTED[1:], "ks", mfc="none", label="paper listed")
    for grav, m in (tt.groupby("gravity") if len(tt) else []):
        ok = m["sigma_dem"] > 0
        ax.loglog(m["gamma_s"][ok], m["sigma_dem"][ok], "o", label=f"DEM {grav}")
    ax.set_xlabel("gamma_s [J/m^2]")
    ax.set_ylabel("sigma [Pa]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)


def _map_section(ref: dict, out: Path, fmt: str, log) -> list[str]:
    from . import compare

    md = ["", "### DEM and DRFT behaviour maps", ""]
    dmap = compare.dem_map_frame(ref)
    if dmap.empty:
        return md + ["No DEM map is bundled (`drft dem map` computes one)."]
    log(f"DEM maps against DRFT ({len(dmap)} DEM impacts)")
    mmap = compare.drft_map_like(dmap)
    write_csv(out / "dem_map.csv", dmap, SWEEP_UNITS)
    write_csv(out / "drft_map_on_dem_grid.csv", mmap, SWEEP_UNITS)
    save_figure(compare.map_comparison_figure(dmap, mmap), out / f"dem_vs_drft_maps.{fmt}", dpi=130)
    agree = compare.map_agreement(dmap, mmap)
    write_csv(out / "map_agreement.csv", agree, {"agreement": "- (fraction of cases)"})
    # DEM and DRFT share the traction Bond number (not gamma_s, which DRFT reads off the fit).
    bo = {"bond": lambda f: [f"{b:.4g}" for b in f["bond"]]}
    crit = critical_angles(dmap.assign(**bo), by=("gravity", "bond"), per_speed=True).merge(
        critical_angles(mmap.assign(**bo), by=("gravity", "bond"), per_speed=True), on=["gravity", "bond", "froude"],
        suffixes=("_dem", "_drft"))
    write_csv(out / "map_critical_angles.csv", crit, {"bond": "- (rho g a / c)", "critical_angle_deg_dem": "deg",
                                                     "critical_angle_deg_drft": "deg"})
    counts = pd.concat([dmap.assign(model="DEM"), mmap.assign(model="DRFT")]).assign(**bo).groupby(
        ["model", "gravity", "bond"])["outcome"].value_counts().unstack(fill_value=0).reset_index()
    missing = ref.get("map_provenance", {}).get("missing", [])
    md += ["Paper: behaviour maps from DRFT only, with a critical angle of about 50 deg on Earth and the Moon; "
           "it never maps the DEM. This project's "
           f"DEM maps (`drft dem map`; the beds above, {len(dmap)} impacts) next to DRFT on "
           f"the same grid (`dem_vs_drft_maps.{fmt}`, tables `dem_map.csv`, `drft_map_on_dem_grid.csv`). "
           "Outcome counts:", "", _md_table(counts), "",
           "Agreement (fraction of cases with the same outcome): DEM against DRFT per gravity, and each model "
           "between gravities at equal Froude number and angle (1 means the model collapses):", "",
           _md_table(agree), "", "Critical angle [deg] per Froude number (lowest angle from which every case up to the top is a "
           "full-stop; NaN: the top angle is not a full-stop):", "", _md_table(crit)]
    if missing:
        md += ["", f"Map cases not yet computed ({len(missing)}): " + "; ".join(missing[:8])
               + (" ..." if len(missing) > 8 else "")]
    return md


#: The Bond-scaled hypothesis passes when one shared k fits all gravities with an rms no
#: larger than this factor times the rms of separate per-gravity fits (which it can never beat).
JOINT_FIT_TOLERANCE = 1.5
#: A per-gravity fit with a larger rms position residual [a] does not describe its DEM run:
#: the joint test is then moot.
GOOD_FIT_RMS = 0.5


def _calibration_section(d: pd.DataFrame, traj: pd.DataFrame, out: Path, log) -> list[str]:
    from .calibration import TargetTrajectory, calibrate, to_si

    log("differentiable calibration against the DEM")
    d = d[d["location"] == d["location"].min()]  # one impact per (gravity, Bond): the disagreement case
    rows, verdicts = [], []
    for bond, grp in d.groupby("bond"):
        targets = []
        for _, r in grp.iterrows():
            t = traj[traj["run_id"] == r["run_id"]]
            targets.append((r["gravity"], float(r["g"]),
                            TargetTrajectory.from_table(t["t"].to_numpy(), t["x"].to_numpy(), t["z"].to_numpy(),
                                                        t["u"].to_numpy(), t["w"].to_numpy(),
                                                        radius=float(r["radius"]), g=float(r["g"]))))
        cohesionless = math.isinf(bond)
        c = 0.0 if cohesionless else drft.tensile_strength_fit(drft.gamma_s_from_bond(bond, drft.GRAVITY["bennu"]))
        # Start from the default medium with the Bennu-scale cohesion; a cohesionless bed keeps c = 0.
        k0 = drft.coefficients(drft.Impactor(), drft.Medium(cohesion=c), drft.GRAVITY["bennu"])
        fixed = ("k_coh",) if cohesionless else ()
        per = []
        for name, g, tg in targets:
            log(f"  calibrating Bo {bond:.3g} {name}")
            f = calibrate([tg], k0, fixed=fixed, max_steps=60, tol=1e-4)
            per.append(f["rms"])
            rows.append({"bond": bond, "fit": name, **f, **to_si(f["k_alpha"], f["k_lam"], f["k_coh"], g=g)})
        if len(targets) > 1:
            log(f"  calibrating Bo {bond:.3g} jointly")
            f = calibrate([tg for _, _, tg in targets], k0, fixed=fixed, max_steps=60, tol=1e-4)
            rows.append({"bond": bond, "fit": "joint", **f,
                         **to_si(f["k_alpha"], f["k_lam"], f["k_coh"], g=drft.EARTH_GRAVITY)})
            separate = float(np.sqrt(np.mean(np.square(per))))
            ratio = f["rms"] / separate
            if not all(np.isfinite(per)) or max(per) > GOOD_FIT_RMS:
                verdict = "DRFT does not fit every gravity even alone"
            elif ratio <= JOINT_FIT_TOLERANCE:
                verdict = "one Bond-scaled set fits all gravities"
            else:
                verdict = "each gravity needs its own set"
            verdicts.append({"bond": bond, "gravities": ",".join(n for n, _, _ in targets),
                             "rms_worst_single_a": max(per), "rms_separate_a": separate, "rms_joint_a": f["rms"],
                             "ratio": ratio, "verdict": verdict})
    cal = pd.DataFrame(rows)
    write_csv(out / "calibration.csv", cal, {"rms": "a", "zeta_earth": "N/m^3", "alpha_x": "N/m^3 (at the fit's g; "
                                             "joint: Earth)", "cohesion": "Pa (at the fit's g; joint: Earth)"})
    ver = pd.DataFrame(verdicts)
    write_csv(out / "calibration_verdict.csv", ver, {"rms_worst_single_a": "a", "rms_separate_a": "a",
                                                     "rms_joint_a": "a"})
    show = cal[["bond", "fit", "k_alpha", "k_lam", "k_coh", "alpha_x", "lambda", "cohesion", "rms", "converged"]]
    return ["", "### Differentiable calibration", "",
            "k_alpha, k_lam, k_coh fitted to the DEM centre positions by Levenberg-Marquardt with forward-mode "
            "derivatives through diffrax (k_coh held at 0 for the cohesionless bed), per gravity and jointly: one "
            "shared k for all gravities is exactly DRFT with Froude and Bond scaling. alpha_x in N/m^3 at the "
            "fit's gravity (joint: Earth), cohesion in Pa, rms position residual in a; `converged` False means "
            "the optimiser ran out of steps (the fit is then the best found, not a minimum):", "",
            _md_table(show), "",
            f"Paper: no single Bond-scaled parameter set reproduces the DEM at all gravities. Here one set fits "
            f"when the joint rms is at most {JOINT_FIT_TOLERANCE:g} x the rms of separate fits, provided each "
            f"separate fit is within {GOOD_FIT_RMS:g} a:", "",
            _md_table(ver) if len(ver) else "(a single gravity only: no joint fit)"]
