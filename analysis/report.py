"""`report.md` of a computed and judged study: one function per section.

Each section function writes its figures and the CSV behind each (with units) into the
report folder and returns its Markdown lines; `render_report` joins them in order and
embeds every figure a paragraph names right after that paragraph. Nothing here computes
a result: the numbers come from the `Study` (`analysis.study`) and the claims
(`analysis.claims`).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pandas as pd

import dem_reference as dem
import drft

from . import compare, dem_report, figures, separation
from ._io import save_figure, write_csv, write_json, write_text
from ._paper import CONTOUR_ANGLE, CONTOUR_COHESIONS_EARTH, CONTOUR_FROUDE, PAPER_CRITICAL_ANGLE
from .claims import GOOD_FIT_RMS, JOINT_FIT_TOLERANCE, calibration_verdicts
from .dem_maps import CELL_UNITS, fraction_maps
from .pad import pad_section
from .skill import skill_section
from .study import CONTOUR_UNITS, Study, _bond_text
from .tables import PUBLISHED_LINES_UNITS, SEPARATION_FITS_UNITS, SWEEP_UNITS

__all__ = [
    "render_report",
    "md_table",
    "title_section",
    "claims_section",
    "scaling_section",
    "contours_section",
    "maps_section",
    "dem_section",
    "dem_maps_section",
    "pad_section",
    "plate_section",
    "tensile_section",
    "inconsistencies_section",
    "arms_section",
]


def md_table(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    """`df` as a Markdown table, floats formatted with `floatfmt`."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = [format(v, floatfmt) if isinstance(v, (float, np.floating)) else str(v) for v in r]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


_PLATE_UNITS = {
    "speed": "m/s",
    "depth": "m",
    "stress_x": "Pa",
    "stress_x_err": "Pa",
    "stress_z": "Pa",
    "stress_z_err": "Pa",
    "rho_v2": "Pa",
    "lambda_run": "-",
}


def render_report(study: Study, claims: pd.DataFrame, out: Path, *, fmt: str = "png") -> Path:
    """Write the figures, the CSV behind each and `report.md` of a computed and judged study.

    Arguments:
        study: `analysis.study.compute_study`'s tables.
        claims: `analysis.claims.judge_study(study)`.
        out: the report folder (created if missing).
        fmt: the figures' format (png, pdf or svg).

    Returns:
        The path of `report.md` (written last).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    obs = study.arms.get("obs") if study.arms else None
    md = title_section(study)
    md += dem_report.findings_section(claims, study.ref, obs)
    md += claims_section(claims, out)
    md += dem_report.audit_section(study.ref, out)
    md += scaling_section(study, out)
    md += contours_section(study, out, fmt)
    md += maps_section(study, out, fmt)
    md += dem_section(study, out, fmt)
    md += dem_maps_section(study, out, fmt)
    md += skill_section(study, out, fmt)
    md += pad_section(study, out, fmt)
    md += plate_section(study, out, fmt)
    md += tensile_section(study, out, fmt)
    md += inconsistencies_section(study)
    md += arms_section(study, out, fmt)
    md += dem_report.convergence_section(obs, out, study.ref.get("impact_runs"))
    md += ["", f"Compute time: {study.wall_s:.0f} s."]
    return write_text(out / "report.md", "\n".join(_embed_figures(md, out, fmt)) + "\n")


def title_section(study: Study) -> list[str]:
    """The title and the run's mode and date."""
    return [
        "# drft reproduce: the paper's claims against what this project measures",
        "",
        f"Mode: {'quick' if study.quick else 'full'}. Generated {time.strftime('%Y-%m-%d %H:%M:%S')}. "
        "Figures and the CSV behind each are in this folder. Units: SI unless a column says otherwise.",
    ]


def claims_section(claims: pd.DataFrame, out: Path) -> list[str]:
    """Every claim with its verdict (`claims.csv`)."""
    write_csv(out / "claims.csv", claims)
    return ["", "## Claims and verdicts", "", md_table(claims)]


def scaling_section(study: Study, out: Path) -> list[str]:
    """Section 1: DRFT collapses under Froude and Bond scaling, symbolically and numerically (`scaling.json`)."""
    rep = study.scaling
    write_json(out / "scaling.json", rep)
    md = [
        "",
        "## 1. DRFT collapses under Froude and Bond scaling",
        "",
        "Paper: with t* = t sqrt(g/g*) and c* scaled, Eqs. cohorigeom and cohstareomreturned coincide.",
        "",
        f"- Symbolic residual of the g* equation, c* = c g*/g: **{rep['symbolic_residual']}**; per-element "
        f"(Fx, Fz, torque): {rep['element_residual']}.",
        f"- With c left unscaled: `{rep['symbolic_residual_unscaled']}`; with the paper's wording c* = c g/g* "
        f"(docs/model.md): `{rep['symbolic_residual_paper_text']}`.",
        f"- Numerically (Fr {rep['froude']:g}, {rep['angle_deg']:g} deg, c = {rep['cohesion_earth']:g} Pa on Earth): "
        f"max deviation {rep['max_deviation']:.2e} a Bond-scaled, outcomes {rep['outcomes']}; "
        f"unscaled {rep['max_deviation_unscaled']:.3g} a, outcomes {rep['outcomes_unscaled']}.",
    ]
    if "body_residual" in rep:  # a scaling.json from before the any-shape derivation lacks it
        md.insert(
            -1,
            "- Any rigid body (outline, alpha(beta, gamma) and cohesion profile arbitrary; docs/shapes.md), "
            f"scaled with its half-width a, sqrt(a/g), m g, at equal Fr and c a / (m g): {rep['body_residual']}.",
        )
    return md


def contours_section(study: Study, out: Path, fmt: str) -> list[str]:
    """Section 2: the trajectory contours of the paper's Fig. matlab_implementation."""
    save_figure(figures.trajectory_contours(study.contours), out / f"trajectory_contours.{fmt}", dpi=130)
    write_csv(out / "trajectory_contours.csv", study.contours, CONTOUR_UNITS)
    oc = study.contours.groupby(["cohesion_earth", "gravity"])["outcome"].first().unstack()
    md = [
        "",
        "## 2. Matching DRFT trajectories across gravity (Fig. matlab_implementation)",
        "",
        f"Angle {CONTOUR_ANGLE:g} deg, Fr {CONTOUR_FROUDE:g}, c = "
        + " and ".join(f"{c:g}" for c in CONTOUR_COHESIONS_EARTH)
        + " Pa on Earth, Bond-scaled: the three gravities overlap in scaled "
        f"coordinates (`trajectory_contours.{fmt}`). Outcomes:",
        "",
        md_table(oc.reset_index()),
    ]
    return md


def maps_section(study: Study, out: Path, fmt: str) -> list[str]:
    """Section 3: the DRFT behaviour maps, their separation lines and critical angles."""
    df, fits, lines, crit = study.maps, study.fits, study.lines, study.critical
    write_csv(out / "behaviour_maps.csv", df, SWEEP_UNITS)
    save_figure(figures.behaviour_maps(df, fits=fits), out / f"behaviour_maps.{fmt}", dpi=130)
    write_csv(out / "separation_fits.csv", fits, SEPARATION_FITS_UNITS)
    write_csv(out / "published_lines.csv", lines, PUBLISHED_LINES_UNITS)
    write_csv(out / "critical_angles.csv", crit, {"gamma_s": "J/m^2", "critical_angle_deg": "deg"})
    counts = df.groupby(["gravity", "gamma_s"])["outcome"].value_counts().unstack(fill_value=0).reset_index()
    md = [
        "",
        "## 3. Behaviour maps, separation lines, critical angle",
        "",
        "DRFT maps (cohesion c = sigma(gamma_s) by the paper's tensile fit; the paper's own behaviour maps, Fig. "
        "behavemap, are DEM maps, which section 4 compares below) in the paper's colours with the "
        f"published lines and lines fitted to each map (`behaviour_maps.{fmt}`). Outcome counts:",
        "",
        md_table(counts),
        "",
        f"Paper: critical angle about {PAPER_CRITICAL_ANGLE:g} deg on Earth and Moon for all cohesions. DRFT:",
        "",
        md_table(crit),
        "",
        "Published lines on these grids (docs/model.md: pi5 = Fr^2 when gamma_s = 0; c_g gamma_s >> rho g a^2): "
        "fraction of the grid's speeds where each line has a real angle:",
        "",
        md_table(lines[["g", "gamma_s", "pi5_min", "pi5_max", "fraction_real_rc", "fraction_real_ro"]]),
    ]
    if len(fits):
        md += [
            "",
            "Fitted theta^2 = A - B/pi5^2 (c_g = 1e5 held):",
            "",
            md_table(
                fits[
                    [
                        c
                        for c in (
                            "gravity",
                            "gamma_s",
                            "line",
                            "A",
                            "A_err",
                            "B",
                            "B_err",
                            "n_points",
                            "note",
                        )
                        if c in fits
                    ]
                ]
            ),
        ]
    return md


def dem_section(study: Study, out: Path, fmt: str) -> list[str]:
    """Section 4: DEM against DRFT in the paper's disagreement case, with Fig. DEM_traj and the calibration."""
    md = [
        "",
        "## 4. DEM against DRFT in the paper's disagreement case (Fig. DEM_traj)",
        "",
        f"Every outcome in this report, DEM and DRFT alike, is from drft's classifier `{drft.CLASSIFIER_VERSION}` "
        "(DEM runs re-classified from their bundled trajectories; DRFT from the continuous solution).",
        "",
    ]
    d, m = study.dem, study.drft
    if len(d):
        save_figure(compare.comparison_figure(d, m), out / f"dem_vs_drft.{fmt}", dpi=130)
        table = _reference_table(d, m)
        write_csv(
            out / "dem_vs_drft_outcomes.csv",
            table,
            {
                "bond_dem": "- (rho g a^2 / gamma_s; inf: cohesionless)",
                "gamma_s": "J/m^2",
                "location": "- (fraction of the bed width)",
                "margin": "- (smallest relative move of one classifier threshold that changes the DEM outcome)",
                "drft_cohesion_Pa": "Pa",
            },
        )
        write_csv(
            out / "divergence.csv",
            study.divergence,
            {
                "bond_dem": "- (rho g a^2 / gamma_s)",
                "max_divergence_a_dem": "a",
                "max_divergence_a_drft": "a",
            },
        )
        scaled = pd.concat(
            [
                pd.concat(
                    [
                        r["scaled"].assign(
                            model=model,
                            experiment=compare.EXPERIMENTS.get(r["arm"], r["arm"]),
                            gravity=r["gravity"],
                            bond_dem=r["bond_dem"],
                        )
                        for _, r in frame.iterrows()
                    ]
                )
                for model, frame in (("dem", d), ("drft", m))
            ]
        )
        write_csv(
            out / "dem_vs_drft.csv",
            scaled,
            {"tau": "sqrt(a/g)", "x_a": "a", "z_a": "a", "bond_dem": "- (rho g a^2 / gamma_s)"},
        )
        n_failed = int((d["outcome"] == "failed").sum())
        md += [
            "Paper: cohesionless full-stop at all gravities; at Bo = 9.37e-5 ricochet on Earth and Moon, "
            "roll-out on Bennu. This project's bundled DEM reference (see `drft dem summary`), one impact per "
            "gravity and experiment, and DRFT with the same Froude and Bond numbers. Each row names its "
            "experiment: the paper's law; the null control (every group scaled with g, the similarity that must "
            "collapse); the cohesionless impactor (a bed with cohesion, a disc without); the L variant (the "
            "paper's law at L = 2 r_mean). `margin`: the smallest relative move of one classifier threshold "
            f"(+-2 % to 50 %) that changes the DEM outcome, and which (`dem_vs_drft.{fmt}`: one panel per "
            "experiment and Bond number):",
            "",
            md_table(table),
            "",
            "Largest distance between the scaled trajectories of different gravities [a], within one experiment "
            "(DEM against DRFT"
            + (f"; {n_failed} runs whose audit failed left out" if n_failed else "")
            + "). One impact per gravity cannot tell a between-gravity difference from the scatter of release "
            "points (the null control's twins part from round-off within about one sqrt(a/g)): whether the DEM "
            "collapses is judged from the ensembles of section 8, in `claims.csv`:",
            "",
            md_table(study.divergence) if len(study.divergence) else "(no experiment at two gravities)",
        ]
        md += dem_report.dem_traj_section(study.ref, out, fmt)
        md += dem_report.missing_section(study.ref, out)
        if len(study.calibration):
            md += _calibration_section(study.calibration, out)
    else:
        md += ["The bundled reference has no impacts yet (`drft dem reference` computes them)."]
    return md


def plate_section(study: Study, out: Path, fmt: str) -> list[str]:
    """Section 5: alpha and lambda from plate drag next to the paper's Table alpha_lambda."""
    table = study.alpha_lambda
    write_csv(
        out / "alpha_lambda.csv",
        table,
        {
            "alpha_x_N_cm3": "N/cm^3",
            "alpha_z_N_cm3": "N/cm^3",
            "alpha_x_err": "N/cm^3",
            "alpha_z_err": "N/cm^3",
            "paper_alpha_x": "N/cm^3",
            "paper_alpha_z": "N/cm^3",
            "zeta_li2013_N_m3": "N/m^3",
            "c_x_Pa": "Pa",
            "c_x_err": "Pa",
        },
    )
    if study.plate_fits:
        fig = figures.plate_fits(study.plate_fits)
        save_figure(fig, out / f"plate_fits.{fmt}", dpi=130)
        write_csv(out / "plate_fits.csv", fig.table, _PLATE_UNITS)
    md = [
        "",
        "## 5. alpha and lambda from plate drag (Table alpha_lambda)",
        "",
        "Plate drag with a ramped start and a steady window (from one plate height after the ramp), the plate "
        "10 mm high, stress F/(h L): alpha_x is the slope of the steady stress over the centroid depth of "
        "quasi-static runs (plate Froude number v/sqrt(g h) <= 0.05) at three depths, with an intercept; lambda "
        "is (F/A - alpha z - intercept)/(rho_c v^2) of faster runs at the middle depth "
        f"(`plate_fits.{fmt}`, `plate_fits.csv`), next to the paper's table (empty where the plate runs "
        "are not yet bundled). The paper's Bennu 'quasi-static' run was at plate Froude number 0.41, so its "
        "Bennu alpha is not a quasi-static measurement:",
        "",
        md_table(table),
    ]
    return md


def tensile_section(study: Study, out: Path, fmt: str) -> list[str]:
    """Section 6: the bulk tensile strength sigma(gamma_s), the paper's fit and the DEM tensile tests."""
    tt = study.tensile
    listed = _paper_sigma()
    write_csv(
        out / "sigma_gamma.csv",
        tt,
        {
            "gamma_s": "J/m^2",
            "speeds": "m/s",
            "sigma_dem": "Pa",
            "sigma_dem_err": "Pa",
            "sigma_dem_paper": "Pa",
            "sigma_paper_fit": "Pa",
            "sigma_paper_listed": "Pa",
            "sigma_control": "Pa",
        },
    )
    save_figure(figures.sigma_gamma(tt), out / f"sigma_gamma.{fmt}", dpi=130)
    md = [
        "",
        "## 6. Bulk tensile strength sigma(gamma_s)",
        "",
        "Paper fit log10 sigma = 1.4354 log10 gamma_s + 1.4303 against its listed values (docs/model.md):",
        "",
        md_table(listed),
        "",
        "DEM tensile tests of the bundled reference (pull ramped up; `sigma_dem` = peak F/(W L), the physical "
        "stress, `sigma_dem_paper` = peak F/(W 2 r_mean), the paper's normalisation; runs at two speeds joined, "
        "`sigma_dem_err` half their range; `sigma_control` the cohesionless control of the same protocol, the "
        "floor a cohesive value must stand above). Two protocols: `paper`, the top layer pulled against "
        "gravity as the paper states, and `unloaded`, gravity first ramped to zero over 2 t_g (damped, then the "
        "bed quenched), so that the pull meets the bonds alone. At L = 1 m a grain weighs 15 times the "
        "gamma_s = 1 J/m^2 pull-off: under gravity the record is the unloading of the column's weight and "
        "never turns tensile below ~10 J/m^2; the unloaded test measures what the bonds hold:",
        "",
        md_table(tt) if len(tt) else "(none bundled yet)",
        "",
        f"The same on log axes (`sigma_gamma.{fmt}`): the paper's fit and listed values, the DEM tests in both "
        "normalisations (a test with no tensile peak has no point).",
    ]
    return md


def _paper_sigma() -> pd.DataFrame:
    """The paper's listed sigma(gamma_s) [Pa] next to its own fit at the same gamma_s [J/m^2]."""
    return pd.DataFrame(
        {
            "gamma_s": drft.PAPER_GAMMA_S,
            "sigma_listed": drft.PAPER_SIGMA_LISTED,
            "sigma_fit": [drft.tensile_strength_fit(g) for g in drft.PAPER_GAMMA_S],
        }
    )


def inconsistencies_section(study: Study) -> list[str]:
    """Section 7: where the paper contradicts itself, each item computed."""
    rep = study.scaling
    listed = _paper_sigma()
    md = [
        "",
        "## 7. Where the paper contradicts itself (docs/model.md), as computed here",
        "",
        "| item | the paper | computed |",
        "|---|---|---|",
        "| 1 sigma | 0, 0.0133, 0.1319, 26.93 Pa | fit: "
        + ", ".join(f"{v:.4g}" for v in listed["sigma_fit"])
        + " Pa |",
        f"| 2 time step | 3.668 ms | Burns: {dem.burns_time_step(0.96e-3) * 1e6:.3f} us for r = 0.96 mm |",
        f"| 3 pi5, gamma_s = 0 | reduces to Fr | {float(separation.pi5(1.5, 9.81, 0.0)):.4g} = Fr^2 at 1.5 m/s "
        f"(Fr = {drft.froude(1.5, 9.81):.4g}) |",
        f"| 4 c_g gamma_s | comparable to rho g a^2 | 1e5 x 0.1 = 1e4 J/m^2 against {drft.GRAIN_DENSITY * 9.81 * drft.IMPACTOR_RADIUS**2:.3g} "
        f"(Earth), {drft.GRAIN_DENSITY * 6.27e-5 * drft.IMPACTOR_RADIUS**2:.3g} (Bennu) J/m^2 |",
        f"| 5 c* | scaled with g/g* | residual with c g/g*: `{rep['symbolic_residual_paper_text']}`; with c g*/g: 0 |",
        "| 6 restitution | 0.66 | " + _restitution_text() + " |",
        "| 7 bed | 6900 grains, 133 r x 70 r | 6900 discs of 1.2 mm fill ~200 r at 133 r wide |",
    ]
    return md


def _embed_figures(md: list[str], out: Path, fmt: str) -> list[str]:
    """Each figure a paragraph names (`` `name.fmt` ``) embedded right after that paragraph,
    once: a reader sees the figure beside the table it draws."""
    pattern = re.compile(r"`([\w.-]+\." + re.escape(fmt) + r")`")
    shown = set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", "\n".join(md)))
    result = []
    for line in md:
        result.append(line)
        for name in pattern.findall(line):
            if name not in shown and (out / name).is_file():
                shown.add(name)
                result += ["", f"![{name}]({name})"]
    return result


def _reference_table(d: pd.DataFrame, m: pd.DataFrame) -> pd.DataFrame:
    """Section 4's table: each reference impact named by its experiment, with its DEM
    outcome (and margin), audit and DRFT counterpart."""
    from .compare import EXPERIMENTS

    cols = {
        "experiment": [EXPERIMENTS.get(k, k) for k in d["arm"]],
        "gravity": d["gravity"],
        "bond_dem": d["bond_dem"],
        "gamma_s": d["gamma_s"],
        "location": d["location"],
        "run_id": d["run_id"],
    }
    if "audit" in d.columns:
        cols["audit"] = d["audit"]
    cols |= {
        "dem_outcome": d["outcome"],
        "margin": d["margin"],
        "margin_threshold": d["margin_threshold"],
        "drft_outcome": m["outcome"].to_numpy(),
        "drft_cohesion_Pa": m["cohesion"].to_numpy(),
        "classifier": drft.CLASSIFIER_VERSION,
    }
    return pd.DataFrame(cols)


def _restitution_text() -> str:
    try:
        from dem_reference._contact import measure_restitution

        return ", ".join(f"{measure_restitution(v):.3f} at {v:g} m/s" for v in (0.01, 0.1, 1.0))
    except dem.DemError as exc:  # LAMMPS missing: say so, do not invent
        return f"not measured ({exc})"


def dem_maps_section(study: Study, out: Path, fmt: str) -> list[str]:
    from . import compare

    md = ["", "### DEM and DRFT behaviour maps", ""]
    dmap, mmap = study.dem_map, study.drft_map
    if dmap.empty:
        return md + ["No DEM map is bundled (`drft dem map` computes one)."]
    write_csv(
        out / "dem_map.csv",
        dmap,
        {
            **SWEEP_UNITS,
            "bond_c": "- (rho g a / c)",
            "bond_dem": "- (rho g a^2 / gamma_s)",
            "speed_earth": "m/s",
        },
    )
    write_csv(out / "drft_map_on_dem_grid.csv", mmap, {**SWEEP_UNITS, "bond_c": "- (rho g a / c)"})
    save_figure(compare.map_comparison_figure(dmap, mmap), out / f"dem_vs_drft_maps.{fmt}", dpi=130)
    write_csv(
        out / "map_agreement.csv",
        study.agreement,
        {"agreement": "- (fraction of cases)", "bond_c": "- (rho g a / c)"},
    )
    write_csv(
        out / "map_critical_angles.csv",
        study.map_critical,
        {"bond_c": "- (rho g a / c)", "critical_angle_deg_dem": "deg", "critical_angle_deg_drft": "deg"},
    )
    missing = study.ref.get("map_provenance", {}).get("missing", [])
    cells = study.dem_cells
    # Counted per cell of the grid for both models (DEM: a cell's majority outcome over its
    # impact locations, as the paper's maps), so that the two columns count the same things.
    keys = ["gravity", "gamma_s", "speed", "angle_deg"]
    dem_cells = cells.merge(dmap[[*keys, "bond_c"]].drop_duplicates(keys), on=keys, how="left")
    counts = (
        _bond_text(pd.concat([dem_cells.assign(model="DEM"), mmap.assign(model="DRFT")]), "bond_c")
        .groupby(["model", "gravity", "bond_c"])["outcome"]
        .value_counts()
        .unstack(fill_value=0)
        .reset_index()
    )
    write_csv(out / "map_cells.csv", cells, CELL_UNITS)
    write_csv(
        out / "dem_separation_fits.csv", study.dem_line_fits, {"A": "rad^2", "B": "rad^2", "rms": "rad^2"}
    )
    save_figure(fraction_maps(cells), out / f"dem_fraction_maps.{fmt}", dpi=130)
    usual = int(cells["n"].mode().iloc[0]) if len(cells) else 0
    md += [
        "Paper: the behaviour maps (Fig. behavemap: 3 gravities x 4 gamma_s, 13 Froude numbers x 11 angles, "
        '"an average of the behavior of the impactor from three different initial locations", packing 0.81) '
        "are DEM maps, and its separation lines are fitted to them; critical angle about 50 deg on Earth and "
        f"the Moon. Here the same protocol on this project's DEM maps: {len(cells)} cells of {usual} impact "
        f"locations each, shaded by outcome fraction in the paper's colours (`dem_fraction_maps.{fmt}`, "
        "`map_cells.csv`), and the separation lines fitted to the cells' majority outcomes "
        "(`dem_separation_fits.csv`):",
        "",
        md_table(study.dem_line_fits),
        "",
        f"The DEM maps (`drft dem map`; the beds above, {len(dmap)} impacts) next to DRFT on "
        f"the same grid (`dem_vs_drft_maps.{fmt}`, tables `dem_map.csv`, `drft_map_on_dem_grid.csv`). "
        "DEM and DRFT share the traction Bond number `bond_c` (not gamma_s, which DRFT reads off the fit). "
        "Outcome counts, per cell of the grid (DEM: the cell's majority outcome over its impact locations, "
        "`unresolved` where none is resolved; DRFT: its one case):",
        "",
        md_table(counts),
        "",
        "Agreement (fraction of cases with the same outcome): DEM against DRFT per gravity, and each model "
        "between gravities at equal Froude number and angle (1 means the model collapses):",
        "",
        md_table(study.agreement),
        "",
        "Critical angle [deg] per Froude number (lowest angle from which every case "
        "up to the top is a full-stop; NaN: the top angle is not a full-stop):",
        "",
        md_table(study.map_critical),
    ]
    if missing:
        md += [
            "",
            f"Map cases not yet computed ({len(missing)}): "
            + "; ".join(missing[:8])
            + (" ..." if len(missing) > 8 else ""),
        ]
    return md


def _calibration_section(cal: pd.DataFrame, out: Path) -> list[str]:
    write_csv(
        out / "calibration.csv",
        cal,
        {
            "bond_dem": "- (rho g a^2 / gamma_s)",
            "rms": "a",
            "zeta_earth": "N/m^3",
            "alpha_x": "N/m^3 (at the fit's g; joint: Earth)",
            "cohesion": "Pa (at the fit's g; joint: Earth)",
        },
    )
    ver = calibration_verdicts(cal)
    write_csv(
        out / "calibration_verdict.csv",
        ver,
        {
            "bond_dem": "- (rho g a^2 / gamma_s)",
            "rms_worst_single_a": "a",
            "rms_separate_a": "a",
            "rms_joint_a": "a",
        },
    )
    cols = ["experiment", "bond_dem", "fit", "run_id", "k_alpha", "k_lam", "k_coh", "alpha_x", "lambda"]
    show = cal[[c for c in (*cols, "cohesion", "rms", "converged") if c in cal.columns]]
    return [
        "",
        "### Differentiable calibration",
        "",
        "k_alpha, k_lam, k_coh fitted to the DEM centre positions by Levenberg-Marquardt with forward-mode "
        "derivatives through diffrax (k_coh held at 0 for the cohesionless bed), per experiment, per gravity "
        "and jointly over the experiment's gravities (`run_id`: the run each fit is of): one "
        "shared k for all gravities is exactly DRFT with Froude and Bond scaling. alpha_x in N/m^3 at the "
        "fit's gravity (joint: Earth), cohesion in Pa, rms position residual in a; `converged` False means "
        "the optimiser ran out of steps (the fit is then the best found, not a minimum):",
        "",
        md_table(show),
        "",
        f"Paper: no single Bond-scaled parameter set reproduces the DEM at all gravities. Here one set fits "
        f"when the joint rms is at most {JOINT_FIT_TOLERANCE:g} x the rms of separate fits, provided each "
        f"separate fit is within {GOOD_FIT_RMS:g} a:",
        "",
        md_table(ver) if len(ver) else "(a single gravity only: no joint fit)",
    ]


def arms_section(study: Study, out: Path, fmt: str) -> list[str]:
    from . import dem_arms

    md = ["", "## 8. Does the DEM collapse across gravity? The arms experiment", ""]
    a = study.arms
    if not a:
        return md + ["No arms experiment is bundled (`drft dem arms` computes it)."]
    gb_unit = {"bennu_gamma_s": "J/m^2"}
    obs_units = {
        **gb_unit,
        "location": "- (fraction of the bed width)",
        **dem_arms.OBSERVABLES,
        **dem_arms.DIAGNOSTICS,
        **dem.AUDIT_UNITS,
        "margin": "- (smallest relative move of one classifier threshold that changes the outcome; inf: none up to 50 %)",
        "pi_e": "- (E* / (rho g L))",
        "pi_eta": "- (eta_n0 sqrt(a/g))",
    }
    diff_units = {
        **gb_unit,
        "mean_difference": "unit of the observable",
        "earth_spread": "same",
        "margin": "same",
    }
    write_csv(out / "arm_impacts.csv", a["obs"], obs_units)
    write_csv(out / "arm_cells.csv", a["cells"], gb_unit)
    write_csv(out / "arm_differences.csv", a["diffs"], diff_units)
    write_csv(out / "arm_contrasts.csv", a["contrasts"], {**gb_unit, "mean": "unit of the observable"})
    write_csv(out / "arm_outcomes.csv", a["outcomes"], gb_unit)
    write_csv(out / "arm_tests.csv", a["tests"], {**gb_unit, "estimate": "unit of the observable"})
    write_csv(out / "arm_findings.csv", a["findings"], {**gb_unit, "estimate": "unit of the observable"})
    write_csv(out / "arm_flips.csv", a["flips"])
    write_csv(out / "arm_verdict_flips.csv", a["verdict_flips"])
    write_csv(out / "arm_bands.csv", a["bands"], {"tau": "sqrt(a/g)", "z_mean": "a"})
    write_csv(out / "arm_drft.csv", a["model"], {"tau": "sqrt(a/g)", "x_a": "a", "z_a": "a"})
    for name in dem_arms.MARGINS:
        save_figure(
            dem_arms.arms_figure(a["diffs"], observable=name), out / f"arm_differences_{name}.{fmt}", dpi=130
        )
    save_figure(dem_arms.arms_drft_figure(a["bands"], a["model"]), out / f"arm_drft.{fmt}", dpi=130)
    cells = a["cells"]
    show = [
        "experiment",
        "n",
        "excluded",
        "shared_with",
        "depth",
        "depth_lo",
        "depth_hi",
        "distance",
        "distance_lo",
        "distance_hi",
        "exit_speed",
        "frac_full-stop",
        "frac_roll-out",
        "frac_ricochet",
        "margin_min",
        "force_peak",
        "bonds_broken",
        "dissipated",
        "bed_ke",
        "beds_at_rest",
    ]
    margins = ", ".join(
        f"{k.replace('_', ' ')} +-{v:g} {dem_arms.UNITS[k]}" for k, v in dem_arms.MARGINS.items()
    )
    md += [
        "Fr 5.5, 20 deg, the same Earth bed for every arm; each arm is an ensemble of release points "
        "at Earth and at another gravity, impact by impact at the same points (`dem_reference.ARMS`: A0 the "
        "null control, A1 E at the paper's value, A2 eta_n0 at the paper's value, A12 both, A3 the paper's "
        "gravity ramps and relaxation, A4 the paper). Every row is named by its experiment: the arm and what it "
        "varies, the gravity, the Bond case and the series (`main` is the bed of every arm; `seed2` replicates "
        "A0 and A4 at Bo = inf on a second bed seed; `L2r` A0 and A4 at L = 2 r_mean (the main bed "
        "re-equilibrated at that L); `Eramp` repeats the 2 x 2 design with the paper's E reached in 20 steps, "
        "and its A0, A2 and Earth cells are the main series' own runs, so they are not replications and are "
        "counted once; `main+seed2` pools the two seeds' pairs).",
        "",
        "Observables every run has whatever its outcome: depth (deepest point), `distance` (horizontal "
        f"distance from first contact at tau = {dem_arms.DISTANCE_TAU:g} sqrt(a/g) after it: a disc that "
        "stopped earlier stays where it stopped, one that escaped flies on at its horizontal speed), exit speed "
        "and the contact fraction with the surface (bed grains only, as the classifier counts contact: a "
        "grain the disc carries above one grain diameter does not count). The run-out to the end of the run "
        "(cut where a ricochet escapes) is a diagnostic only. Runs whose audit failed "
        "(`dem_reference.audit_failed`) enter no statistic and no outcome count; the tables say how many and "
        "why.",
        "",
        "Statistics: paired differences X(g) - X(Earth) per release point with an exact sign-flip test; arms "
        "compared with each other by per-release-point contrasts (A_k - A0 at each point, and the 2 x 2 "
        "design's E, eta_n0 and interaction effects; the Earth member cancels), not as independent samples; "
        f"'no difference' only against margins fixed beforehand ({margins}) by two one-sided t tests (TOST); "
        "outcome changes against the null arm's by Fisher's exact test, with Wilson intervals. Every test the "
        "verdict reads is corrected in its family (Holm; Benjamini-Hochberg beside it): "
        + "; ".join(f"`{k}`, {v}" for k, v in dem_arms.FAMILIES.items())
        + ". Tables: `arm_impacts.csv` (per impact, with its outcome margin and the outcome with each "
        "threshold moved by +-10 %), `arm_cells.csv`, `arm_differences.csv`, `arm_contrasts.csv`, "
        "`arm_outcomes.csv`, `arm_tests.csv` (every test: raw, Holm and BH p), `arm_findings.csv`, "
        "`arm_flips.csv`, `arm_verdict_flips.csv`. A0's spread is the floor: its members run the same scaled "
        "equations, so its differences are round-off amplified by the granular dynamics. Energy dissipated is "
        "the total: `pair/local` of pair granular gives neither the damping force nor the relative velocity, "
        "so the split between normal damping and friction is not measured.",
        "",
        "### Headline (the rows of `claims.csv`)",
        "",
        md_table(pd.DataFrame(a["claims"])),
        "",
        "### Cells",
        "",
        md_table(cells[[c for c in show if c in cells.columns]], ".3g"),
        "",
    ]
    found = a["findings"]
    fcols = [
        "family",
        "experiment",
        "observable",
        "n",
        "estimate",
        "ci_lo",
        "ci_hi",
        "p_difference",
        "p_difference_holm",
        "p_difference_bh",
        "margin",
        "p_equivalence",
        "p_equivalence_holm",
        "finding",
    ]
    if len(found):
        cell_f = found[found["kind"] == "cell"].copy()
        cell_f.insert(
            1,
            "experiment",
            [
                dem_arms.experiment_label(r.subject, r.gravity, r.bennu_gamma_s, r.series)
                for r in cell_f.itertuples()
            ],
        )
        con_f = found[found["kind"] == "contrast"].copy()
        con_f.insert(
            1,
            "experiment",
            [
                dem_arms.contrast_label(r.subject, r.gravity, r.bennu_gamma_s, r.series)
                for r in con_f.itertuples()
            ],
        )
        md += [
            f"Between-gravity differences, per cell (`arm_differences_depth.{fmt}`, `arm_differences_distance.{fmt}`, "
            f"`arm_differences_exit_speed.{fmt}`): estimate with its 95 % interval, the difference test (raw, "
            "Holm, BH) and the equivalence test against the margin (raw, Holm):",
            "",
            md_table(cell_f[[c for c in fcols if c in cell_f.columns]], ".3g"),
            "",
            "Per-release-point contrasts between arms (the weighted sum of the arms' paired differences at each "
            "release point; E = (A1 - A0 + A12 - A2) / 2, eta_n0 = (A2 - A0 + A12 - A1) / 2, "
            "E x eta_n0 = (A12 - A2) - (A1 - A0)):",
            "",
            md_table(con_f[[c for c in fcols if c in con_f.columns]], ".3g"),
            "",
        ]
    oc = a["outcomes"]
    if len(oc):
        oc = oc.assign(
            experiment=[
                dem_arms.experiment_label(r.arm, r.gravity, r.bennu_gamma_s, r.series)
                for r in oc.itertuples()
            ]
        )
        ocols = [
            "experiment",
            "n",
            "changed",
            "frac_lo",
            "frac_hi",
            "null_n",
            "null_changed",
            "null_lo",
            "null_hi",
        ]
        md += [
            "Outcome changes (release points whose outcome differs from the Earth twin's) against the null arm's "
            "in the same series, gravity and Bond case (95 % Wilson intervals; Fisher's exact test, two-sided; "
            "its Holm and BH values with its family in `arm_tests.csv`):",
            "",
            md_table(oc[[*ocols, "p_fisher", "same_runs_as"]], ".3g"),
            "",
        ]
    if len(a["flips"]):
        md += [
            "Outcome robustness: each DEM outcome's margin is in `arm_impacts.csv` (`margin`, "
            "`margin_threshold`); outcomes that flip when each classifier threshold (`drft.OutcomeThresholds`, "
            "and `impact_outcome`'s surface-contact height) moves by +-10 %, over the distinct audited runs, and "
            "the findings those flips change:",
            "",
            md_table(a["flips"]),
            "",
            md_table(a["verdict_flips"]),
            "",
        ]
    div = a.get("divergence", pd.DataFrame())
    if len(div):
        write_csv(
            out / "arm_null_divergence.csv",
            div,
            {
                "bennu_gamma_s": "J/m^2",
                "max_separation": "a",
                **{c: "sqrt(a/g) (from release)" for c in div.columns if c.startswith("tau_")},
            },
        )
        md += [
            "How fast the null control's twins part (`arm_null_divergence.csv`): the largest scaled separation "
            "of each A0 pair and the time from release at which it first exceeds 1e-6 a and 1e-2 a. They run "
            "the same scaled equations, so this is round-off grown by the granular dynamics:",
            "",
            md_table(div, ".3g"),
            "",
        ]
    beds = a.get("beds", pd.DataFrame())
    if len(beds):
        cols = [
            c
            for c in ("stage", "g", "gamma_s", "packing_fraction", "ke_ratio", "at_rest", "audit")
            if c in beds
        ]
        md += [
            "The arms' beds (a bed relaxed under a stiffer cohesive law can dilate: compare its packing "
            "with the Earth bed's before reading an A1 or A12 difference as stiffness alone):",
            "",
            md_table(beds[cols], ".4g"),
            "",
        ]
    md += ["Verdict, from these numbers:", ""] + [f"- {line}" for line in a["verdict"]]
    md += [
        "",
        f"DEM against DRFT (`arm_drft.{fmt}`, `arm_drft.csv`, `arm_bands.csv`): the DEM ensemble band of the "
        "Earth member and of the paper's arm (A4, main bed) with DRFT three ways: the paper's default "
        "coefficients, alpha and lambda measured by plate drag in the same bed (section 5: the Earth bed every "
        "arm starts from, and the paper's Moon bed of A4; where a gravity has no plate series of its own, the "
        "Earth bed's with alpha scaled by g as DRFT does), and the gradient calibration of section 4 of the "
        "paper's law (full study only).",
    ]
    if a["missing"]:
        md += [
            "",
            f"Arm impacts not yet computed ({len(a['missing'])}): "
            + "; ".join(a["missing"][:6])
            + (" ..." if len(a["missing"]) > 6 else ""),
        ]
    return md
