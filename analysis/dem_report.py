"""Report sections on the DEM evidence itself: its audit, its convergence, Fig. DEM_traj.

Each function writes its tables (with units) and figure into the report folder and returns
the report's Markdown lines, figures embedded beside their tables.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

import dem_reference as dem

from ._io import save_figure, write_csv
from .dem_convergence import (
    CONVERGENCE_SERIES,
    FLOOR_SERIES,
    REFERENCE_SERIES,
    STEP_RATIO_MAX,
    STEP_SERIES,
    convergence_markdown,
    planned_cells,
    step_convergence,
)
from .dem_figure import (
    EXPERIMENT_TEXT,
    dem_traj_cells,
    dem_traj_figure,
    dem_traj_table,
    reference_experiments_figure,
)

__all__ = [
    "audit_section",
    "convergence_section",
    "dem_traj_section",
    "findings_section",
    "missing_cost_table",
    "missing_section",
]

_RUN_TABLES = ("impact_runs", "map_runs", "arm_runs", "plate_runs", "tensile_runs", "arm_plate_runs")


def _md(df: pd.DataFrame) -> str:
    from .report import md_table  # not at the top: report imports this module

    return md_table(df)


def audit_section(ref: dict, out: Path) -> list[str]:
    """The audit of every bundled DEM run (`dem_reference.audit_overview`), the failed ones
    named, and what the fixed-layer defect of deck 5 means for the bundle."""
    table = dem.audit_overview({k: ref.get(k) for k in _RUN_TABLES})
    write_csv(
        out / "dem_audit.csv",
        table,
        {
            "energy_gain_max": "disc release energies",
            "contacts_kept_min": "-",
            "overlap_max": "r_min",
        },
    )
    failed = []
    for name in _RUN_TABLES:
        df = ref.get(name)
        if df is not None and len(df):
            bad = df[dem.audit_failed(df)]
            for r in bad.itertuples():
                failed.append(
                    {
                        "table": name,
                        "run_id": r.run_id,
                        "series": getattr(r, "series", ""),
                        "arm": getattr(r, "arm", ""),
                        "gravity": r.gravity,
                        "location": r.location,
                        "audit": r.audit,
                        "energy_gain": r.energy_gain,
                        "contacts_kept": r.contacts_kept,
                    }
                )
    failed = pd.DataFrame(failed)
    write_csv(
        out / "dem_audit_failed.csv", failed, {"energy_gain": "disc release energies", "contacts_kept": "-"}
    )
    th = dem.AuditThresholds()
    md = [
        "",
        "## 0. Is each DEM run evidence? The audit",
        "",
        "Every DEM run is audited before it counts (`dem_reference.AuditThresholds`): the total mechanical "
        "plus contact energy may not rise by more than "
        f"{th.energy_gain_max:g} of the disc's release energy (sampled at every output step; runs exported "
        "before the audit have their energy at release and at the end only, `start-end`), the bed must keep "
        f"{th.contacts_kept_min:g} of its grain contacts, grain overlaps stay below {th.overlap_max_limit:g} "
        "r_min, no grain is lost. A run that fails is `failed` wherever outcomes are counted and enters no "
        "statistic. `unaudited`: exported before the audit with no energy record (neither passed nor failed).",
        "",
        _md(table),
    ]
    if len(failed):
        md += ["", f"Failed runs ({len(failed)}):", "", _md(failed)]
    md += [
        "",
        "Why the L = 2 r_mean Moon A4 runs gained energy (found and fixed, deck 6): when the bed's bottom layer "
        "was frozen, its grains kept the spin they had (`velocity set 0` zeroes translation only). A frozen "
        "grain is never integrated, but the contact law still uses its spin: each acted as a roller that "
        "dragged a free neighbour into the gap between two frozen grains and loaded that contact for as long "
        "as the bed was held, friction holding the load. A restart hand-over keeps the friction; the arms' "
        "data-file hand-over clears it, and the wedged grains fly out before the disc arrives. The stored "
        "energy depends on E and the spin, not on L, so it is ~8 release energies at L = 2 r_mean and ~2 % at "
        "L = 1 m. Every bundled run was computed by deck 5 and carries this defect. Deck 6 freezes the layer "
        "without spin (`tests/test_dem_fixed_layer.py`); the `L2r6` series reruns the broken cell with it.",
        "",
        "Why cohesive Earth impacts seemed to gain 1-2 % of the disc's energy (found 22 December 2026): the "
        "audit's total booked the contacts' normal springs (Hertz and DMT) but not their tangential (Mindlin) "
        "springs. Cohesion loads the contacts, so in a cohesive Earth bed (the softest bed relative to its "
        "weight, Pi_E smallest) those springs hold up to a third of the disc's release energy and trade it "
        "with the motion between samples: the booked total jittered by more than the 1 % threshold, and the "
        "jitter grew with gamma_s. Impacts since then dump each contact's tangential force and book "
        f"F_t^2 / (2 k_t), k_t = 8 G_eff a (`{dem.TANGENTIAL_BASIS}`); the failed runs were rerun with "
        "it (the same key and dynamics, the deck adding only output columns; LAMMPS on one rank is "
        "deterministic, so the trajectory is bit for bit the first run's). "
        "The tables below give each cell's largest rise by basis.",
    ]
    every_step = ("sampled", dem.TANGENTIAL_BASIS)
    parts = []
    arms = ref.get("arm_runs")
    if arms is not None and "audit_basis" in arms:
        a = arms[arms["audit_basis"].isin(every_step)].copy()
        a["bond"] = ["Bo = inf" if gb == 0 else "Bond-matched" for gb in a["bennu_gamma_s"]]
        parts.append(a)
    imp = ref.get("impact_runs")
    if imp is not None and "audit_basis" in imp:
        r = imp[imp["audit_basis"].isin(every_step)].copy()
        r["series"] = "reference"
        r["bond"] = ["Bo = inf" if not (b > 0) else f"Bo = {b:.3g}" for b in r["bond_dem"].fillna(0.0)]
        parts.append(r)
    sampled = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    if len(sampled):
        rise = (
            sampled.groupby(["series", "arm", "gravity", "bond", "audit_basis"])["energy_gain"]
            .agg(["count", "min", "max"])
            .reset_index()
            .rename(columns={"count": "runs", "min": "energy_gain_min", "max": "energy_gain_max"})
        )
        write_csv(
            out / "dem_audit_sampled.csv",
            rise,
            {"energy_gain_min": "disc release energies", "energy_gain_max": "disc release energies"},
        )
        md += [
            "",
            "Runs audited at every output step (`sampled`: the contacts' normal springs booked; "
            f"`{dem.TANGENTIAL_BASIS}`: their tangential springs too; the deck-5 `dt2` reruns measure what the "
            "bundle's deck did, the `L2r6` runs are deck 6): the largest energy rise per cell, in disc release "
            "energies:",
            "",
            _md(rise),
        ]
        d5 = (
            sampled[(sampled["series"] == "dt2") & (sampled["deck"] == 5)]
            if "deck" in sampled
            else sampled.iloc[:0]
        )
        if len(d5):
            over = d5[d5["energy_gain"] > th.energy_gain_max]
            md += [
                "",
                f"What a `start-end` audit cannot see: the deck-5 `dt2` reruns, audited at every step, rise by up to "
                f"{d5['energy_gain'].max():.3f} release energies, {len(over)} of {len(d5)} above the threshold (in "
                + (", ".join(sorted({f"{r.arm} {r.gravity}" for r in over.itertuples()})) or "no cell")
                + "), while their own end is below their start. The deck-5 series audited `start-end` (main, "
                "seed2, Eramp) may carry such rises unseen; the claims rest on the largest ensemble of the "
                "paper's setup, the deck-6 `n16` cells where they exist (section 8).",
            ]
    return md


def convergence_section(
    obs: pd.DataFrame, out: Path, reference_runs: pd.DataFrame | None = None
) -> list[str]:
    """The time-step (and, when computed, domain) convergence tables of the arms, and which
    regimes of the bundle (the arms and `reference_runs`, the reference's impacts) a
    time-step test covers."""
    md = ["", "## 9. Numerical convergence: time step and domain", ""]
    if obs is None or obs.empty or "series" not in obs:
        return md + ["No arms observables."]
    sound = obs[~obs.get("failed", pd.Series(False, index=obs.index)).astype(bool)]
    if obs["series"].isin(list(CONVERGENCE_SERIES)).any():
        md += [
            "Every convergence series in one table (the README's), each planned cell with its runs that failed "
            "their audit: per cell the mean of series - main, the largest |difference| with its floor in "
            'brackets, and the outcomes changed beside the floor\'s fraction ("main" is the series each reruns, '
            "in brackets after its name). `dt2` reruns the main beds at the collision's step halved; in a "
            "Bond-matched bed the cohesive kick sets the step, so its Bond-matched cells ran at the main step "
            "(dt / dt_ref 1) and test nothing: `dt2k` halves both rules there, on the `n16` beds (deck 6) "
            "against the `n16` runs. Both are judged against the chaos floor of the A0 twins; `big` is a new "
            "pour, so it is judged against "
            f"another pour of the main bed's size (`{FLOOR_SERIES['big']}` against main), which moves every "
            "impact whatever the bed's size. The tables after it give every observable against the twins.",
            "",
            convergence_markdown(obs, planned_cells(), reference_runs),
            "",
        ]
    for series, text in CONVERGENCE_SERIES.items():
        if not (sound["series"] == series).any():
            md += [
                f"- `{series}` ({text}): not computed (`drft dem arms --series {series} --plan` prices it)."
            ]
            continue
        table = step_convergence(sound, series=series)
        write_csv(
            out / f"convergence_{series}.csv",
            table,
            {
                "bennu_gamma_s": "J/m^2",
                "mean_difference": "unit of the observable (dem_arms.OBSERVABLES)",
                "max_abs_difference": "unit of the observable",
                "floor": "unit of the observable (largest |A0 - Earth| of the regime)",
                "dt_ratio": "- (the series' time step over the reference's, median over the pairs)",
            },
        )
        n_ok = int(table["within_floor"].sum())
        ref_series = REFERENCE_SERIES.get(series, "main")
        md += [
            f"`{series}`: {text}. Paired against the `{ref_series}` series at the same release points; each "
            f"difference is judged against the regime's chaos floor, the largest |A0 - Earth| of `{ref_series}` (the null "
            "control's twins, which solve the same scaled equations): a rerun with a smaller step cannot agree "
            f"better than chaos allows. {n_ok} of {len(table)} rows lie within the floor.",
            "",
            _md(table),
            "",
        ]
    return md


def dem_traj_section(ref: dict, out: Path, fmt: str = "png") -> list[str]:
    """The paper's Fig. DEM_traj: all 27 impacts with what the bundle holds, the figure, and
    the reference's other experiments in their own figure."""
    cells = dem_traj_cells(ref)
    write_csv(
        out / "dem_traj_cells.csv",
        cells,
        {
            "bond_dem": "- (rho g a^2 / gamma_s; inf: cohesionless)",
            "location": "- (fraction of the bed width)",
        },
    )
    save_figure(dem_traj_figure(ref), out / f"dem_traj.{fmt}", dpi=130)
    save_figure(reference_experiments_figure(ref), out / f"dem_reference_experiments.{fmt}", dpi=130)
    per_cell = dem_traj_table(cells)
    n = int((cells["outcome"] != "missing").sum())
    return [
        "",
        "### Fig. DEM_traj, cell by cell",
        "",
        f"The paper's figure holds 27 impacts (3 gravities x 3 Bond numbers x 3 locations); the bundle has {n}. "
        "Per cell, the paper's stated outcome beside the bundle's outcome at each location and their majority "
        "(`dem_traj_cells.csv` lists every impact, `missing` where not computed):",
        "",
        _md(per_cell),
        "",
        f"![Fig. DEM_traj from the bundle](dem_traj.{fmt})",
        "",
        "The reference's other experiments at the same case, each in its own panel ("
        + ", ".join(v for k, v in EXPERIMENT_TEXT.items() if k != "paper")
        + "):",
        "",
        f"![The reference's other experiments](dem_reference_experiments.{fmt})",
    ]


#: A task label less its location: the group a missing run belongs to.
_LOCATION = re.compile(r" loc \S+")


def missing_cost_table(ref: dict) -> pd.DataFrame:
    """What the bundle lacks of its plans (the reference, the arms, the pad), grouped by
    experiment, and what computing it would take on a fresh machine.

    Returns:
        One row per group (a task label less its release point): `plan`, `group`,
        `missing` (tasks), `failed` (of them, runs that ran and stopped: never outcomes),
        `core_hours` [h] (`dem_reference.price_missing`: the measured cost model, every stage
        they need, beds shared within a plan counted once).
    """
    plans = {
        "reference": (dem.plan_tasks(dem.REFERENCE_PLAN), ref.get("provenance", {})),
        "arms": (dem.arm_tasks(), ref.get("arm_provenance", {})),
        "pad": (dem.pad_tasks(dem.PAD_PLAN), ref.get("pad_provenance", {})),
    }
    rows = []
    for plan, (tasks, prov) in plans.items():
        priced = dem.price_missing(tasks, prov)
        if not len(priced):
            continue
        priced["group"] = [_LOCATION.sub("", label) for label in priced["label"]]
        priced["failed"] = priced["why"].str.contains(" failed: ", regex=False)
        for group, grp in priced.groupby("group", sort=False):
            rows.append(
                {
                    "plan": plan,
                    "group": group,
                    "missing": len(grp),
                    "failed": int(grp["failed"].sum()),
                    "core_hours": float(grp["core_hours"].sum()),
                }
            )
    return pd.DataFrame(rows, columns=["plan", "group", "missing", "failed", "core_hours"])


def missing_section(ref: dict, out: Path) -> list[str]:
    """What the bundle lacks, by experiment, with its core-hours (`missing_cost_table`),
    and the runs that ran and failed with their errors."""
    table = missing_cost_table(ref)
    write_csv(
        out / "dem_missing.csv",
        table,
        {"missing": "tasks", "failed": "tasks (ran and stopped)", "core_hours": "h (core-hours, cost model)"},
    )
    if not len(table):
        return [
            "",
            "### Not yet computed",
            "",
            "Nothing: every task of the plans is bundled.",
            *_resumed_lines(ref),
        ]
    failed = [
        m
        for key in ("provenance", "arm_provenance", "pad_provenance")
        for m in ref.get(key, {}).get("missing", [])
        if isinstance(m, str) and " failed: " in m
    ]
    shown = table.assign(core_hours=table["core_hours"].map(lambda v: f"{v:.2f}"))
    md = [
        "",
        "### Not yet computed, and what it costs",
        "",
        f"{int(table['missing'].sum())} tasks of the plans are not in the bundle, "
        f"{table['core_hours'].sum():.1f} core-hours on a fresh machine by the cost model measured on the "
        "bundled runs (`drft dem reference --plan`, `drft dem arms --plan` list them task by task; "
        "`dem_missing.csv`):",
        "",
        _md(shown),
    ]
    if failed:
        md += ["", "Runs that ran and failed (listed as failed, never as outcomes):", ""]
        md += [f"- {m}" for m in failed]
    restarted = _resumed_lines(ref)
    if restarted or any("Non-numeric atom coords" in m and "bennu" in m for m in failed):
        md += ["", _MINDLIN_SINGULARITY]
    return md + restarted


def _resumed_lines(ref: dict) -> list[str]:
    resumed = resumed_runs(ref)
    if not len(resumed):
        return []
    return [
        "",
        "Runs restarted after a `Non-numeric atom coords` crash (the stage reruns itself with checkpoints, "
        "then resumes from the newest on a further crash) or after their process stopped (resumed from the "
        "newest checkpoint; record `interrupted_at`); column `resumed` of the runs tables counts the "
        "restarts:",
        "",
        *(f"- {r.table} {r.run_id}: {r.resumed} restart(s)" for r in resumed.itertuples()),
    ]


def resumed_runs(ref: dict) -> pd.DataFrame:
    """The bundled runs that were resumed from a checkpoint (`resumed` > 0 in the runs
    tables; a table exported before the column has none): table, run_id, resumed."""
    rows = [
        {"table": name, "run_id": r["run_id"], "resumed": int(r["resumed"])}
        for name in _RUN_TABLES
        if isinstance(ref.get(name), pd.DataFrame) and "resumed" in ref[name].columns
        for r in ref[name].to_dict("records")
        if pd.to_numeric(r["resumed"], errors="coerce") > 0
    ]
    return pd.DataFrame(rows, columns=["table", "run_id", "resumed"])


#: Why a Bennu impact at the paper's stiffness stops with `Non-numeric atom coords`
#: (diagnosed on the crashed run by dumping every pair every 20 steps before the crash).
_MINDLIN_SINGULARITY = (
    "Why the Bennu impact at the paper's stiffness crashed (`Non-numeric atom coords`, diagnosed 22 December "
    "2026): at Bennu's gravity the paper's E gives grain overlaps of about 1e-10 m, 1e-7 of a grain radius "
    "(about 900 and 2900 times less than at the Moon and the Earth), so the first overlap of a new contact "
    "can round to exactly 0.0 in double precision. LAMMPS's Mindlin law (`tangential mindlin`) caps a "
    "slipping contact's force by dividing by its tangential stiffness 8 G_eff a, which is 0 at zero contact "
    "radius: the contact's force becomes NaN and the run stops. In the crashed run this happened at step "
    "4,199,940 (t = 22.4 s, the disc rolling on the surface), between grains 931 and 982, whose distance "
    "equalled their radius sum to the last digit; the energy had fallen monotonically until then. It is the "
    "implementation's singularity, not a time-step error: half the step makes such events more likely (the "
    "approach per step is smaller against the same rounding). What removes it: the force-history variant "
    "(`tangential mindlin/force`, no division) with the Bennu bed relaxed under it (a hand-over from "
    "`mindlin` would read stored displacements as forces), first checked against `mindlin` at the Earth "
    "within the null control's chaos floor; or resuming a crashed run from a checkpoint (a perturbation at "
    "the level of rounding, which the null control shows the outcome statistics do not depend on). The pipeline "
    "does the latter: an impact that stops with `Non-numeric atom coords` is rerun in the same stage with "
    "checkpoints, then resumed from the newest one on a further crash (a few times at most); the runs tables "
    "count its resumes (`resumed`)."
)


def findings_section(claims: pd.DataFrame, ref: dict, obs: pd.DataFrame | None) -> list[str]:
    """The report's opening: what the study finds, each verdict in a line with its limits,
    read off the claims table and the DEM's audit, coverage and convergence (nothing here
    is typed in by hand)."""
    md = ["", "## What this finds", ""]
    for r in claims.itertuples():
        md.append(f"- **{r.claim}**: {r.verdict}.")
    table = dem.audit_overview({k: ref.get(k) for k in _RUN_TABLES})
    if len(table):
        runs, failed, unaudited = (
            int(table["runs"].sum()),
            int(table["failed"].sum()),
            int(table["unaudited"].sum()),
        )
        md.append(
            f"- **DEM evidence**: {runs} bundled DEM runs; {failed} failed their audit and count nowhere; "
            f"{unaudited} predate the audit (no energy record). By the version of the decks that ran them "
            "(deck 5's frozen bottom layer kept its spin, section 0): "
            + "; ".join(f"{r.table} {r.decks}" for r in table.itertuples())
            + "."
        )
    cells = dem_traj_cells(ref)
    n = int((cells["outcome"] != "missing").sum())
    md.append(f"- **Fig. DEM_traj**: {n} of its 27 impacts are in the bundle (section 4 lists the rest).")
    if obs is not None and len(obs) and "series" in obs and obs["series"].isin(STEP_SERIES).any():
        sound = obs[~obs.get("failed", pd.Series(False, index=obs.index)).astype(bool)]
        parts = [step_convergence(sound, series=s).assign(series=s) for s in STEP_SERIES]
        conv = pd.concat([c for c in parts if len(c)], ignore_index=True)
        # A cell whose step was not halved (a dt2 Bond-matched cell) tests nothing.
        untested = conv[conv["dt_ratio"] > STEP_RATIO_MAX] if "dt_ratio" in conv else conv.iloc[:0]
        conv = conv.drop(untested.index)
        bad = conv[~conv["within_floor"].astype(bool)]
        where = sorted(
            {
                f"{r.series} {r.arm} {r.gravity}{' Bond-matched' if r.bennu_gamma_s > 0 else ''}"
                for r in bad.itertuples()
            }
        )
        skipped = {f"{r.series} {r.arm} {r.gravity}" for r in untested.itertuples()}
        md.append(
            f"- **Time step**: halving it keeps {int(conv['within_floor'].sum())} of {len(conv)} compared "
            f"quantities within the chaos floor (section 9); outside it: {', '.join(where) or 'none'}"
            + (
                f"; {len(skipped)} cells ran at the reference step and are no test (section 9)."
                if skipped
                else "."
            )
        )
    return md
