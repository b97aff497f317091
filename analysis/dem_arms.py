"""Does the DEM collapse across gravity? The arms experiment (`drft dem arms`), judged as a referee would.

Every arm (`dem_reference.ARMS`) runs the same release points at Earth and at another
gravity from the same bed, so each impact has a twin: the paired difference
d = X(g) - X(Earth) of a scaled observable X is the arm's between-gravity effect. The arms
also share the Earth member, so two arms are compared release point by release point
(A_k - A0 at each point: the Earth member cancels), never as independent samples.

- `arm_observables`: per impact, the outcome (`failed` for a run whose audit failed), its
  margin to the classifier's thresholds, and observables every run has whatever its
  outcome (`OBSERVABLES`: depth, distance at a fixed scaled time, exit speed, contact
  fraction with the surface).
- `cell_summary`: per cell (series, arm, gravity, Bond case), means with 95 % t intervals
  and outcome fractions with Wilson intervals, over the audited runs (excluded ones
  counted, with the check they failed).
- `paired_differences`: per cell and observable, the mean paired difference with its
  interval, sign-flip and t p-values, the equivalence test (TOST) against `MARGINS`.
- `arm_contrasts`: per-release-point contrasts between arms (A_k - A0; the 2 x 2 design's
  E, eta_n0 and interaction effects).
- `outcome_tests`: each arm's outcome changes against the null arm's (Fisher exact).
- `verdict_tests`, `findings`: every test the verdict reads, in two named families
  (`FAMILIES`), with raw, Holm- and Benjamini-Hochberg-adjusted p side by side; each
  cell's finding (`differs`, `equivalent`, `not resolved`).
- `flip_counts`, `verdict_flips`: how many outcomes flip when each threshold moves by
  +-`FLIP_STEP`, and which findings change with them.
- `paper_verdict`, `collapse_claims`, `arms_verdict`: the plain statements (the headline
  rows of `claims.csv` are `collapse_claims`, the first lines of the verdict the same text).
- `arms_statistics`: all of the above from the per-impact table; `arms_study`: that, the
  DEM bands and DRFT beside them, for the report.
- `null_divergence`: how fast the null control's twins part (the chaos floor).

Tables are per series (`dem_reference.ARM_PLANS`: the main bed and its replications);
pairs never cross series, `POOLS` tests the two bed seeds together, and a cell whose runs
are another series' own (the `Eramp` series reuses the main series' A0, A2 and Earth
runs) is marked `same_runs_as` and tested once. The generic statistics are
`analysis.stats`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from dem_reference import AUDIT_COLUMNS, release_energy
from drft import OUTCOMES, OutcomeThresholds

from .stats import (
    benjamini_hochberg,
    fisher_exact,
    holm,
    paired_test,
    sign_flip_floor,
    t_interval,
    tost,
    wilson_interval,
)

#: Level of every test and of the family-wise error rate (Holm).
ALPHA = 0.05
#: Scaled time after first contact at which the distance travelled is read [sqrt(a/g)]:
#: the runs last 5 sqrt(a/g) from release and touch within 0.12 of it, so a run that
#: goes the whole length is measured there; one that stopped earlier (at rest, or on
#: escape) is carried on as `arm_observables` says, so every run has a value.
DISTANCE_TAU = 4.0
#: Equivalence margins, fixed before looking at the differences: a between-gravity
#: difference inside +-margin is "no difference" for the verdict.
#: Depth [a]: a tenth of the disc radius, half a grain radius (0.13-0.19 a), the
#: roughness of the bed surface.
DEPTH_MARGIN = 0.1
#: Distance [a]: a quarter of the classifier's crater length (4 a), half a disc
#: diameter: two discs closer than that have left (or stayed in) the same crater.
DISTANCE_MARGIN = 1.0
#: Exit speed [sqrt(g a)]: 0.25, 4.5 % of the impact speed (Fr 5.5), five times the
#: classifier's rest speed (0.05): below it a stop stays a stop and a flight a flight.
EXIT_SPEED_MARGIN = 0.25
#: Observable -> equivalence margin: the observables the verdict tests.
MARGINS = {"depth": DEPTH_MARGIN, "distance": DISTANCE_MARGIN, "exit_speed": EXIT_SPEED_MARGIN}
#: Their units.
UNITS = {"depth": "a", "distance": "a", "exit_speed": "sqrt(g a)"}

#: Scaled observables of one impact, defined for every run whatever its outcome (column -> unit).
OBSERVABLES = {
    "depth": "a (deepest point of the disc's bottom below the surface over the run)",
    "distance": (
        f"a (horizontal distance from the first-contact point at tau = {DISTANCE_TAU:g} sqrt(a/g) after "
        "first contact; distance_basis says how a run that ended earlier was carried on)"
    ),
    "exit_speed": "sqrt(g a) (disc speed at the end of the run: at rest, on escape or at 5 sqrt(a/g))",
    "contact_fraction": (
        f"- (fraction of the {DISTANCE_TAU:g} sqrt(a/g) after first contact spent touching the surface, "
        "as the classifier counts contact: dem_reference.surface_contact)"
    ),
}

#: Diagnostics, scaled (column -> unit).
DIAGNOSTICS = {
    "runout": "a (x travelled from first contact to the end of the run: cut where the run stops, not comparable across outcomes)",
    "bonds_broken": "- (grain-grain contacts at release absent at the end)",
    "bonds_formed": "- (grain-grain contacts at the end absent at release)",
    "force_peak": "m_disc g (largest contact force on the disc over every step)",
    "overlap_bound": "r_mean (Hertz overlap of one disc-grain contact carrying the peak force: an upper bound)",
    "dissipated": "- (mechanical energy lost over the run / disc kinetic energy at release)",
    "bed_ke": "m g r_mean (bed kinetic energy per grain before the impact)",
}
#: The 2 x 2 design: arm -> (paper E, paper eta_n0).
FACTORIAL = {"A0": (False, False), "A1": (True, False), "A2": (False, True), "A12": (True, True)}

#: Relative moves of one classifier threshold searched for an outcome's margin (each sign).
MARGIN_STEPS = (0.02, 0.05, 0.1, 0.2, 0.5)
#: The move of each threshold whose outcome flips the report counts (+-10 %).
FLIP_STEP = 0.1

#: Test families, each corrected on its own (Holm; Benjamini-Hochberg shown): `headline`,
#: the tests the paper's claim is judged by (the paper's arm A4 in every series and the
#: null arm at the Bond-matched case); `arms`, every other test the verdict reads.
FAMILIES = {
    "headline": "the paper's arm (A4, every series) and the null arm at the Bond-matched case",
    "arms": "every other test the verdict reads (the other arms, contrasts between arms)",
}

#: The series of `dem_reference.ARM_PLANS` (and the pool), in words.
SERIES_TEXT = {
    "main": "main bed",
    "seed2": "second bed seed",
    "L2r": "L = 2 r_mean (deck 5: fixed layer spinning)",
    "L2r6": "L = 2 r_mean, fixed layer at rest (deck 6)",
    "Eramp": "paper's E reached in 20 steps",
    "main+seed2": "both seeds pooled",
    "bennu": "the paper's arm at Bennu",
    "dt2": "time step halved where the collision sets it (deck 5, main beds)",
    "dt2k": "time step halved whichever rule sets it (deck 6, the n16 beds)",
    "big": "the paper's 6900-grain bed",
    "n16": "16 release points, fixed layer at rest (deck 6)",
    "plates6": "the plate drags again at deck 6, audited",
}

#: Cells of the experiment: (series, arm, gravity, Bennu gamma_s).
CELL = ["series", "arm", "gravity", "bennu_gamma_s"]

#: Replications pooled for the paired tests: the two bed seeds at L = 1 m.
POOLS = {"main+seed2": ("main", "seed2")}


def _with_series(df: pd.DataFrame) -> pd.DataFrame:
    # Tables from before the replications have one series, the main bed.
    return df if "series" in df.columns else df.assign(series="main")


def experiment_label(
    arm: str, gravity: str | None = None, bennu_gamma_s: float | None = None, series: str = "main"
) -> str:
    """A row's experiment in words: the arm and what it varies (`dem_reference.ARMS`), the
    gravity, the Bond case and the series, e.g. "A4 [everything (the paper)], moon,
    Bond-matched (Bennu gamma_s 0.1 J/m^2), main bed"."""
    from dem_reference import ARMS

    if arm == "earth":
        what = "Earth member (the paper's law, shared by every arm)"
    elif arm in ARMS:
        what = f"{arm} [{ARMS[arm].varies}]"
    else:
        what = arm
    parts = [what]
    if gravity is not None and arm != "earth":
        parts.append(gravity)
    if bennu_gamma_s is not None:
        parts.append(_bond_text(bennu_gamma_s))
    parts.append(SERIES_TEXT.get(series, series))
    return ", ".join(parts)


def contrast_label(contrast: str, gravity: str, bennu_gamma_s: float, series: str = "main") -> str:
    """A contrast row's experiment in words, e.g. "E (A1, A12 against A0, A2), moon, Bo = inf, main bed"."""
    what = {
        "E": "E (A1, A12 against A0, A2)",
        "eta_n0": "eta_n0 (A2, A12 against A0, A1)",
        "E x eta_n0": "E x eta_n0 interaction",
    }.get(contrast, contrast)
    return f"{what}, {gravity}, {_bond_text(bennu_gamma_s)}, {SERIES_TEXT.get(series, series)}"


def _bond_text(gb: float) -> str:
    return "Bo = inf" if gb == 0 else f"Bond-matched (Bennu gamma_s {gb:g} J/m^2)"


def audit_failed(runs: pd.DataFrame) -> pd.Series:
    """True where a run's audit failed (`dem_reference.audit_failed`; a table without the
    `audit` column predates the audit: every run unaudited, none failed)."""
    from dem_reference import audit_failed as failed

    return failed(runs)


def threshold_names() -> tuple[str, ...]:
    """The classifier thresholds the robustness check moves: the numeric fields of
    `drft.OutcomeThresholds` and `impact_outcome`'s `surface_contact_height`."""
    fields = dataclasses.fields(OutcomeThresholds)
    return (*(f.name for f in fields if isinstance(f.default, float)), "surface_contact_height")


def _flip_column(name: str, sign: int) -> str:
    return f"outcome_{name}_{'plus' if sign > 0 else 'minus'}{round(FLIP_STEP * 100)}"


def outcome_sensitivity(
    traj: pd.DataFrame,
    radius: float,
    g: float,
    *,
    thresholds: OutcomeThresholds = OutcomeThresholds(),
    steps: tuple[float, ...] = MARGIN_STEPS,
) -> dict:
    """One DEM trajectory's outcome (`dem_reference.impact_outcome`) and how far it is from
    the classifier's thresholds.

    Each threshold of `threshold_names` is moved alone by the relative `steps` (both signs,
    smallest first) and the trajectory re-classified by the one classifier.

    Returns:
        {"outcome", "margin": the smallest relative move [-] of one threshold that changes
        the outcome (inf: none up to the largest step), "margin_threshold": which move
        ("crater_length +5%"; "" if none), and `_flip_column(name, sign)` -> the outcome
        with that threshold moved by +-`FLIP_STEP`}. A move that makes the thresholds
        inconsistent (a surface tolerance above the airborne height) is skipped.
    """
    from dem_reference import SURFACE_CONTACT_HEIGHT, impact_outcome
    from drft import ParameterError

    base_values = {**dataclasses.asdict(thresholds), "surface_contact_height": SURFACE_CONTACT_HEIGHT}

    def outcome(name: str | None = None, factor: float = 1.0) -> str | None:
        th, sch = thresholds, SURFACE_CONTACT_HEIGHT
        if name == "surface_contact_height":
            sch = SURFACE_CONTACT_HEIGHT * factor
        elif name is not None:
            try:
                th = dataclasses.replace(thresholds, **{name: base_values[name] * factor})
            except ParameterError:
                return None
        return impact_outcome(traj, radius, g, thresholds=th, surface_contact_height=sch)

    base = outcome()
    out = {"outcome": base, "margin": math.inf, "margin_threshold": ""}
    for name in threshold_names():
        for sign in (1, -1):
            found = False
            for step in sorted(set(steps) | {FLIP_STEP}):
                o = outcome(name, 1 + sign * step)
                if step == FLIP_STEP:
                    out[_flip_column(name, sign)] = base if o is None else o
                if o is not None and o != base and not found:
                    found = True
                    if step < out["margin"]:
                        out["margin"] = step
                        out["margin_threshold"] = f"{name} {'+' if sign > 0 else '-'}{step * 100:g}%"
                if found and step >= FLIP_STEP:
                    break
    return out


def _run_observables(t: pd.DataFrame, r: pd.Series) -> dict:
    """The scaled observables and diagnostics of one run (`OBSERVABLES`, `DIAGNOSTICS`)."""
    from dem_reference import ImpactSpec, surface_contact

    a, g = float(r["radius"]), float(r["g"])
    tu, vu = math.sqrt(a / g), math.sqrt(g * a)
    tt, x, z = t["t"].to_numpy(float), t["x"].to_numpy(float), t["z"].to_numpy(float)
    u, w = t["u"].to_numpy(float), t["w"].to_numpy(float)
    touch = surface_contact(t, a)
    first = np.flatnonzero(touch)
    out = {
        "depth": float(max(0.0, np.max(a - z))) / a,
        "exit_speed": float(math.hypot(u[-1], w[-1])) / vu,
        "distance": math.nan,
        "distance_basis": "no contact",
        "contact_fraction": math.nan,
        "runout": math.nan,
    }
    if len(first):
        k = int(first[0])
        t_c, target = tt[k], tt[k] + DISTANCE_TAU * tu
        bottom, escape = z[-1] - a, ImpactSpec.__dataclass_fields__["escape_height"].default
        flight = False
        if tt[-1] >= target:
            x_target, basis = float(np.interp(target, tt, x)), "recorded"
        elif bottom >= escape * a * (1 - 1e-6) and w[-1] > 0:
            # The run stopped on escape: in flight the horizontal velocity is constant.
            flight = True
            x_target = float(x[-1] + u[-1] * (target - tt[-1]))
            landing = tt[-1] + (w[-1] + math.sqrt(w[-1] ** 2 + 2 * g * bottom)) / g
            basis = "flight (ballistic)" if landing >= target else "flight past its landing (ballistic)"
        else:
            # The run stopped at rest (speed below the impact's rest speed): it stays.
            x_target, basis = float(x[-1]), "at rest (held)"
        # Each row's contact flag covers the interval since the previous row.
        lo = np.clip(np.r_[tt[0], tt[:-1]], t_c, target)
        hi = np.clip(tt, t_c, target)
        touching = float(np.sum((hi - lo) * touch))
        if tt[-1] < target and not flight and touch[-1]:
            touching += target - tt[-1]  # at rest on the bed
        out |= {
            "distance": (x_target - x[k]) / a,
            "distance_basis": basis,
            "contact_fraction": touching / (target - t_c),
            "runout": float(x[-1] - x[k]) / a,
        }
    m_disc = float(r["disc_mass"])
    r_mean = float(r["r_mean_over_a"]) * a
    # At release: the DEM keeps the paper's 2 cm free fall, 20 % more than (1/2) m v^2 here.
    ke_disc = release_energy(r)
    return out | {
        "bonds_broken": int(r["contacts_broken"]),
        "bonds_formed": int(r["contacts_formed"]),
        "force_peak": float(r["disc_force_peak"]) / (m_disc * g),
        "overlap_bound": _hertz_overlap(float(r["disc_force_peak"]), float(r["youngs_modulus"]), a, r_mean)
        / r_mean,
        "dissipated": float(r["energy_dissipated"]) / ke_disc,
        "bed_ke": float(r["bed_ke_ratio"]),
    }


def arm_observables(runs: pd.DataFrame, traj: pd.DataFrame, *, sensitivity: bool = True) -> pd.DataFrame:
    """Per impact of the arms export: outcome, its threshold margin and the scaled
    observables (`OBSERVABLES`, `DIAGNOSTICS`), with `series` (the bed: `main`, or a
    replication such as `seed2`, `L2r`), `arm`, `gravity`, `bennu_gamma_s` [J/m^2],
    `location` [-], the time step `dt` [s], the out-of-plane length `length` [m], the grains'
    `youngs_modulus` [Pa], the audit record (`dem_reference.AUDIT_COLUMNS`,
    where the export has it) and:

    - `failed`: the run's audit failed (`audit_failed`); its `outcome` is `failed`, and it
      enters no statistic and no outcome count;
    - `margin` [-], `margin_threshold` and the outcome with each threshold moved by
      +-`FLIP_STEP` (`outcome_sensitivity`; skipped with `sensitivity=False`);
    - `shared_with`: the series whose cell holds exactly these runs already (the `Eramp`
      series reuses the main series' A0, A2 and Earth runs), else empty.

    The Earth member shared by every arm has `arm` "earth". Trajectory rows are the DEM's
    fixed output interval (0.01 sqrt(a/g)); each run is computed once, whichever series
    lists it. `distance` of a run that stopped before its reading time: a disc at rest
    stays where it stopped; one that escaped flies on at its horizontal speed (exact until
    it would land: `distance_basis` says when it lands earlier).
    """
    if runs.empty:
        return pd.DataFrame()
    runs = _with_series(runs)
    by_run = dict(tuple(traj.groupby("run_id")))
    failed = audit_failed(runs)
    cache: dict[str, dict] = {}
    rows = []
    for idx, r in runs.iterrows():
        rid = r["run_id"]
        if rid not in cache:
            t = by_run[rid]
            res = _run_observables(t, r)
            if failed[idx]:
                res |= {"outcome": "failed", "margin": math.nan, "margin_threshold": ""}
                if sensitivity:
                    res |= {_flip_column(n, s): "failed" for n in threshold_names() for s in (1, -1)}
            elif sensitivity:
                res |= outcome_sensitivity(t, float(r["radius"]), float(r["g"]))
            else:
                from dem_reference import impact_outcome

                res["outcome"] = impact_outcome(t, float(r["radius"]), float(r["g"]))
            cache[rid] = res
        rows.append(
            {
                "run_id": rid,
                "series": r["series"],
                "arm": r["arm"],
                "gravity": r["gravity"],
                "bennu_gamma_s": float(r["bennu_gamma_s"]),
                "location": float(r["location"]),
                "failed": bool(failed[idx]),
                **{c: r[c] for c in AUDIT_COLUMNS if c in r.index},
                **cache[rid],
                "bed_at_rest": bool(r["bed_at_rest"]),
                "pi_e": float(r["pi_e"]),
                "pi_eta": float(r["pi_eta"]),
                "dt": float(r["dt"]) if "dt" in r.index else math.nan,
                "length": float(r["length"]) if "length" in r.index else math.nan,
                "youngs_modulus": float(r["youngs_modulus"]) if "youngs_modulus" in r.index else math.nan,
            }
        )
    obs = pd.DataFrame(rows)
    obs["shared_with"] = _shared_cells(obs)
    return obs


def _hertz_overlap(force: float, youngs_modulus: float, a: float, r: float) -> float:
    """Overlap [m] of one Hertz contact between the disc (radius a) and a grain of radius
    r that carries `force` [N]: F = (4/3) E* sqrt(R) delta^(3/2), E* = E / (2 (1 - nu^2))."""
    from drft._presets import PAPER_MATERIAL

    e_star = youngs_modulus / (2 * (1 - PAPER_MATERIAL.poisson**2))
    r_eff = a * r / (a + r)
    return (3 * force / (4 * e_star * math.sqrt(r_eff))) ** (2 / 3)


def _shared_cells(obs: pd.DataFrame) -> pd.Series:
    """Per row, the earlier series whose cell (same arm, gravity, Bond case) holds exactly
    the same runs; empty where the cell's runs are its own."""
    first: dict[tuple, str] = {}
    out = pd.Series("", index=obs.index, dtype=object)
    for (series, arm, gravity, gb), c in obs.groupby(CELL, sort=False):
        key = (arm, gravity, gb, frozenset(c["run_id"]))
        if key in first and first[key] != series:
            out[c.index] = first[key]
        else:
            first.setdefault(key, series)
    return out


def _excluded_text(c: pd.DataFrame) -> str:
    """How many rows of `c` failed their audit, by check ("" when none)."""
    bad = c[c["failed"]] if "failed" in c else c.iloc[:0]
    if bad.empty:
        return ""
    checks = bad["audit"].value_counts() if "audit" in bad else pd.Series({"failed": len(bad)})
    return f"{len(bad)} failed audit (" + ", ".join(f"{k} {v}" for k, v in checks.items()) + ")"


def _usable(obs: pd.DataFrame) -> pd.DataFrame:
    return obs[~obs["failed"]] if "failed" in obs else obs


def cell_summary(obs: pd.DataFrame) -> pd.DataFrame:
    """Per cell (series, arm, gravity, bennu_gamma_s): `n` audited runs (`n_failed`
    excluded, `excluded` says why), the mean and 95 % interval of every observable and
    diagnostic, outcome fractions with Wilson intervals, and `shared_with` (the series
    whose cell these runs are: not a replication)."""
    rows = []
    obs = _with_series(obs)
    for (series, arm, gravity, gb), c in obs.groupby(CELL, sort=False):
        ok = _usable(c)
        row = {
            "series": series,
            "arm": arm,
            "gravity": gravity,
            "bennu_gamma_s": gb,
            "experiment": experiment_label(arm, gravity, gb, series),
            "n": len(ok),
            "n_failed": len(c) - len(ok),
            "excluded": _excluded_text(c),
            "shared_with": c["shared_with"].iloc[0] if "shared_with" in c else "",
        }
        for col in (*OBSERVABLES, *DIAGNOSTICS):
            m, lo, hi = t_interval(ok[col].to_numpy()) if len(ok) else (math.nan,) * 3
            row |= {col: m, f"{col}_lo": lo, f"{col}_hi": hi}
        for o in OUTCOMES:
            k = int((ok["outcome"] == o).sum())
            lo, hi = wilson_interval(k, len(ok))
            row |= {f"frac_{o}": k / len(ok) if len(ok) else math.nan, f"frac_{o}_lo": lo, f"frac_{o}_hi": hi}
        if "margin" in ok:
            row["margin_min"] = float(ok["margin"].min()) if len(ok) else math.nan
        row["beds_at_rest"] = float(ok["bed_at_rest"].mean()) if len(ok) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _pairs(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Each non-Earth impact with its Earth twin (same series, Bond case and release
    point), `usable` where neither failed its audit; with `pool`, also the pairs of
    several series under one name (a cell is pooled only where every pooled series has it)."""
    obs = _with_series(obs)
    if "failed" not in obs:
        obs = obs.assign(failed=False)
    earth = obs[obs["arm"] == "earth"]
    other = obs[obs["arm"] != "earth"]
    pairs = other.merge(earth, on=["series", "bennu_gamma_s", "location"], suffixes=("", "_earth"))
    pairs["usable"] = ~pairs["failed"].astype(bool) & ~pairs["failed_earth"].astype(bool)
    pooled = []
    for name, members in (pool or {}).items():
        sel = pairs[pairs["series"].isin(members)]
        for _, c in sel.groupby(["arm", "gravity", "bennu_gamma_s"], sort=False):
            if set(c["series"]) == set(members):
                pooled.append(c.assign(series=name))
    return pd.concat([pairs, *pooled], ignore_index=True) if pooled else pairs


def _runs_key(c: pd.DataFrame) -> frozenset:
    cols = [k for k in c.columns if k == "run_id" or k.startswith("run_id_")]
    return frozenset(np.concatenate([c[k].to_numpy() for k in cols])) if cols else frozenset()


def _same_runs(rows: list[dict], keys: list[tuple]) -> None:
    """Mark each row whose key (what is tested, on which runs) an earlier row of another
    series already has: `same_runs_as` = that series."""
    first: dict[tuple, str] = {}
    for row, key in zip(rows, keys, strict=True):
        if key in first and first[key] != row["series"]:
            row["same_runs_as"] = first[key]
        else:
            first.setdefault(key, row["series"])
            row["same_runs_as"] = ""


def paired_differences(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Per series, arm, gravity, Bond case and observable: over the usable pairs (both
    twins audited), the mean paired difference d = X(g) - X(Earth) with its 95 % t
    interval, the paired t-test and exact sign-flip p-values, the equivalence test (TOST,
    `p_tost` with its 90 % interval, against `MARGINS`; NaN for the observables without a
    margin), the Earth spread (standard deviation across release points) and their ratio;
    for the outcome, the fraction of release points whose outcome changed (Wilson
    interval). `n_excluded` / `excluded`: pairs left out and why; `same_runs_as`: another
    series already tests exactly these runs. `pool` (default `POOLS`): series whose pairs
    are also tested together, under the pool's name."""
    pairs = _pairs(obs, POOLS if pool is None else pool)
    rows, keys = [], []
    for (series, arm, gravity, gb), c in pairs.groupby(CELL, sort=False):
        u = c[c["usable"]]
        # Why pairs are missing: either twin's failed audit (an Earth run counts per pair).
        twins = [c[["failed", "audit"]] if "audit" in c else c[["failed"]]]
        earth_cols = ["failed_earth", "audit_earth"] if "audit_earth" in c else ["failed_earth"]
        twins.append(c[earth_cols].set_axis([k.removesuffix("_earth") for k in earth_cols], axis=1))
        excluded = _excluded_text(pd.concat(twins, ignore_index=True))
        head = {
            "series": series,
            "arm": arm,
            "gravity": gravity,
            "bennu_gamma_s": gb,
            "experiment": experiment_label(arm, gravity, gb, series),
            "n_excluded": int(len(c) - len(u)),
            "excluded": excluded,
        }
        key = _runs_key(u[["run_id", "run_id_earth"]])
        for col in OBSERVABLES:
            d = (u[col] - u[f"{col}_earth"]).to_numpy(dtype=float)
            test = paired_test(d)
            earth = u[f"{col}_earth"].to_numpy(dtype=float)
            earth_sd = float(np.nanstd(earth, ddof=1)) if np.isfinite(earth).sum() > 1 else math.nan
            eq = tost(d, MARGINS[col], ALPHA) if col in MARGINS else {}
            rows.append(
                head
                | {
                    "observable": col,
                    "n": test["n"],
                    "mean_difference": test["mean"],
                    "ci_lo": test["ci_lo"],
                    "ci_hi": test["ci_hi"],
                    "p_t": test["p_t"],
                    "p_sign_flip": test["p_sign_flip"],
                    "margin": MARGINS.get(col, math.nan),
                    "p_tost": eq.get("p", math.nan),
                    "tost_lo": eq.get("ci_lo", math.nan),
                    "tost_hi": eq.get("ci_hi", math.nan),
                    "earth_spread": earth_sd,
                    "difference_over_spread": abs(test["mean"]) / earth_sd if earth_sd > 0 else math.nan,
                }
            )
            keys.append((arm, gravity, gb, col, key))
        changed = int((u["outcome"] != u["outcome_earth"]).sum())
        lo, hi = wilson_interval(changed, len(u))
        rows.append(
            head
            | {
                "observable": "outcome_changed",
                "n": int(len(u)),
                "mean_difference": changed / len(u) if len(u) else math.nan,
                "ci_lo": lo,
                "ci_hi": hi,
                **dict.fromkeys(("p_t", "p_sign_flip", "margin", "p_tost", "tost_lo", "tost_hi"), math.nan),
                "earth_spread": math.nan,
                "difference_over_spread": math.nan,
            }
        )
        keys.append((arm, gravity, gb, "outcome_changed", key))
    _same_runs(rows, keys)
    return pd.DataFrame(rows)


def _contrast_weights(arms: set[str]) -> dict[str, dict[str, float]]:
    """Per-release-point contrasts available among `arms` (name -> arm weights on the
    paired differences d_arm = X_arm(g) - X(Earth); the weights sum to 0, so the Earth
    member cancels): every arm against the null (`A_k - A0`), and where the 2 x 2 design
    is complete the main effects as the mean of the two simple effects (E: (A1 - A0 +
    A12 - A2) / 2; eta_n0: (A2 - A0 + A12 - A1) / 2) and the interaction as the
    difference of the two E effects ((A12 - A2) - (A1 - A0))."""
    out = {f"{arm} - A0": {arm: 1.0, "A0": -1.0} for arm in sorted(arms - {"A0", "earth"}) if "A0" in arms}
    if set(FACTORIAL) <= arms:
        out["E"] = {"A1": 0.5, "A12": 0.5, "A0": -0.5, "A2": -0.5}
        out["eta_n0"] = {"A2": 0.5, "A12": 0.5, "A0": -0.5, "A1": -0.5}
        out["E x eta_n0"] = {"A12": 1.0, "A2": -1.0, "A1": -1.0, "A0": 1.0}
    return out


def arm_contrasts(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Per-release-point contrasts between arms (`_contrast_weights`), per series,
    gravity, Bond case and observable: at each release point the weighted sum of the arms'
    paired differences (the arms share the Earth member and the release points, so this
    is a within-point comparison, not one of independent samples), then over the points
    the mean with its 95 % interval, t and sign-flip p, and the TOST against `MARGINS`.

    A point enters a contrast only where every arm in it has a usable pair there.
    `same_runs_as`: another series already tests exactly these runs. `pool`: as in
    `paired_differences`."""
    pairs = _pairs(obs, POOLS if pool is None else pool)
    pairs = pairs[pairs["usable"]]
    rows, keys = [], []
    for (series, gravity, gb), c in pairs.groupby(["series", "gravity", "bennu_gamma_s"], sort=False):
        by_arm = dict(tuple(c.groupby("arm", sort=False)))
        for name, weights in _contrast_weights(set(by_arm) | {"earth"}).items():
            members = [by_arm[a].set_index(_point_index(by_arm[a])) for a in weights]
            common = members[0].index
            for m in members[1:]:
                common = common.intersection(m.index)
            if len(common) == 0:
                continue
            key = frozenset().union(*(_runs_key(m.loc[common, ["run_id", "run_id_earth"]]) for m in members))
            for col in OBSERVABLES:
                d = sum(
                    w * (m.loc[common, col] - m.loc[common, f"{col}_earth"]).to_numpy(float)
                    for w, m in zip(weights.values(), members, strict=True)
                )
                test = paired_test(d)
                eq = tost(d, MARGINS[col], ALPHA) if col in MARGINS else {}
                rows.append(
                    {
                        "series": series,
                        "contrast": name,
                        "gravity": gravity,
                        "bennu_gamma_s": gb,
                        "observable": col,
                        "n": test["n"],
                        "mean": test["mean"],
                        "ci_lo": test["ci_lo"],
                        "ci_hi": test["ci_hi"],
                        "p_t": test["p_t"],
                        "p_sign_flip": test["p_sign_flip"],
                        "margin": MARGINS.get(col, math.nan),
                        "p_tost": eq.get("p", math.nan),
                        "tost_lo": eq.get("ci_lo", math.nan),
                        "tost_hi": eq.get("ci_hi", math.nan),
                    }
                )
                keys.append((name, gravity, gb, col, key))
    _same_runs(rows, keys)
    return pd.DataFrame(rows)


def _point_index(c: pd.DataFrame) -> pd.MultiIndex:
    # A pool holds each member series' release points: a point is (its series, location).
    src = c["run_id_earth"].to_numpy()
    return pd.MultiIndex.from_arrays([src, c["location"].to_numpy()], names=["earth_run", "location"])


def outcome_tests(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Each arm's outcome changes (release points whose outcome differs from the Earth
    twin's, over the usable pairs) against the null arm's in the same series, gravity and
    Bond case: counts, fractions with 95 % Wilson intervals, and Fisher's exact two-sided
    p. `same_runs_as` as in `paired_differences`."""
    # Only what is counted: the flips' outcome columns and the observables would be carried
    # through every merge and group (`verdict_flips` calls this once per threshold move).
    keep = ("series", "arm", "gravity", "bennu_gamma_s", "location", "run_id", "failed", "outcome")
    obs = obs[[c for c in keep if c in obs.columns]]
    pairs = _pairs(obs, POOLS if pool is None else pool)
    pairs = pairs[pairs["usable"]]
    rows, keys = [], []
    for (series, gravity, gb), c in pairs.groupby(["series", "gravity", "bennu_gamma_s"], sort=False):
        null = c[c["arm"] == "A0"]
        if null.empty:
            continue
        k0, n0 = int((null["outcome"] != null["outcome_earth"]).sum()), len(null)
        for arm, a in c[c["arm"] != "A0"].groupby("arm", sort=False):
            k, n = int((a["outcome"] != a["outcome_earth"]).sum()), len(a)
            lo, hi = wilson_interval(k, n)
            lo0, hi0 = wilson_interval(k0, n0)
            rows.append(
                {
                    "series": series,
                    "arm": arm,
                    "gravity": gravity,
                    "bennu_gamma_s": gb,
                    "n": n,
                    "changed": k,
                    "frac": k / n,
                    "frac_lo": lo,
                    "frac_hi": hi,
                    "null_n": n0,
                    "null_changed": k0,
                    "null_frac": k0 / n0,
                    "null_lo": lo0,
                    "null_hi": hi0,
                    "p_fisher": fisher_exact(k, n, k0, n0),
                }
            )
            keys.append(
                (arm, gravity, gb, _runs_key(a[["run_id", "run_id_earth"]]) | _runs_key(null[["run_id"]]))
            )
    _same_runs(rows, keys)
    return pd.DataFrame(rows)


def _family(kind: str, subject: str, gb: float) -> str:
    """The test family of a test (`FAMILIES`)."""
    if kind in ("cell", "outcomes") and subject == "A4":
        return "headline"
    if kind == "cell" and subject == "A0" and gb > 0:
        return "headline"
    return "arms"


def verdict_tests(
    diffs: pd.DataFrame, contrasts: pd.DataFrame, outcomes: pd.DataFrame, alpha: float = ALPHA
) -> pd.DataFrame:
    """Every test the verdict reads, one row each, with its family (`FAMILIES`) and raw,
    Holm- and Benjamini-Hochberg-adjusted p side by side.

    Tests: per cell (`kind` "cell", subject the arm) and per contrast ("contrast",
    subject its name), for each observable of `MARGINS`, the difference (exact
    sign-flip, two-sided; estimate and 95 % interval) and the equivalence within the
    margin (TOST; its 90 % interval); per arm cell with a null arm ("outcomes"), the
    outcome changes against the null's (Fisher exact; estimate the difference of the two
    fractions). A test that repeats another series' test on the same runs
    (`same_runs_as`) and one with no p-value are in no family (adjusted p NaN). The series
    that check the numerics (`analysis.dem_convergence.CONVERGENCE_SERIES`: the time step
    halved, the paper's bed size) are judged there, against the chaos floor, and are not
    tested here.

    `family_size` is the number of tests corrected together; `holm_floor_reached` says
    whether the smallest p the sign-flip test can give at that n (2 / 2^n) is below
    Holm's first threshold alpha / family_size, i.e. whether a difference could have
    survived the correction at all.
    """
    from .dem_convergence import CONVERGENCE_SERIES

    rows = []
    checks = set(CONVERGENCE_SERIES)
    for kind, frame, subject in (("cell", diffs, "arm"), ("contrast", contrasts, "contrast")):
        sel = (
            frame[frame["observable"].isin(MARGINS) & ~frame["series"].isin(checks)] if len(frame) else frame
        )
        for _, r in sel.iterrows():
            base = {
                "kind": kind,
                "series": r["series"],
                "subject": r[subject],
                "gravity": r["gravity"],
                "bennu_gamma_s": r["bennu_gamma_s"],
                "observable": r["observable"],
                "n": int(r["n"]),
                "estimate": r["mean_difference" if kind == "cell" else "mean"],
                "same_runs_as": r["same_runs_as"],
            }
            diff = {"test": "difference (sign-flip)", "interval": "95 %", "p": r["p_sign_flip"]}
            rows.append(base | diff | {"ci_lo": r["ci_lo"], "ci_hi": r["ci_hi"]})
            equiv = {"test": f"equivalence (TOST +-{r['margin']:g})", "interval": "90 %", "p": r["p_tost"]}
            rows.append(base | equiv | {"ci_lo": r["tost_lo"], "ci_hi": r["tost_hi"]})
    for _, r in outcomes[~outcomes["series"].isin(checks)].iterrows() if len(outcomes) else []:
        rows.append(
            {
                "kind": "outcomes",
                "series": r["series"],
                "subject": r["arm"],
                "gravity": r["gravity"],
                "bennu_gamma_s": r["bennu_gamma_s"],
                "observable": "outcome_changed",
                "n": int(r["n"]),
                "estimate": r["frac"] - r["null_frac"],
                "same_runs_as": r["same_runs_as"],
                "test": "outcomes vs A0 (Fisher)",
                "ci_lo": math.nan,
                "ci_hi": math.nan,
                "interval": "",
                "p": r["p_fisher"],
            }
        )
    tests = pd.DataFrame(rows)
    if tests.empty:
        return tests
    family = [_family(*k) for k in zip(tests["kind"], tests["subject"], tests["bennu_gamma_s"], strict=True)]
    tests.insert(0, "family", family)
    tests["p_holm"] = math.nan
    tests["p_bh"] = math.nan
    tests["family_size"] = 0
    for idx in tests.groupby("family").groups.values():
        sub = tests.loc[idx]
        member = (sub["same_runs_as"] == "") & np.isfinite(sub["p"].astype(float))
        ids = sub.index[member]
        tests.loc[ids, "p_holm"] = holm(sub.loc[ids, "p"].to_numpy(float))
        tests.loc[ids, "p_bh"] = benjamini_hochberg(sub.loc[ids, "p"].to_numpy(float))
        tests.loc[sub.index, "family_size"] = int(len(ids))
    sizes = tests["family_size"].clip(lower=1)
    tests["holm_floor_reached"] = [
        (sign_flip_floor(n) < alpha / m) if t.startswith("difference") else True
        for n, m, t in zip(tests["n"], sizes, tests["test"], strict=True)
    ]
    return tests


def findings(tests: pd.DataFrame, alpha: float = ALPHA) -> pd.DataFrame:
    """One row per tested quantity (cell or contrast and observable; or an arm's outcome
    changes): the estimate with its 95 % interval, the difference and equivalence p-values
    (raw, Holm and Benjamini-Hochberg) and the `finding`: `differs` (Holm-adjusted difference p < alpha; for
    outcomes, more or fewer changes than the null arm), `equivalent` (Holm-adjusted TOST
    p < alpha: inside the margin), `not resolved` (neither), or `same runs as <series>`."""
    if tests.empty:
        return pd.DataFrame()
    key = ["family", "kind", "series", "subject", "gravity", "bennu_gamma_s", "observable"]
    is_eq = tests["test"].str.startswith("equivalence")
    cols = [
        *key,
        "n",
        "estimate",
        "ci_lo",
        "ci_hi",
        "p",
        "p_holm",
        "p_bh",
        "holm_floor_reached",
        "same_runs_as",
    ]
    diff = tests.loc[~is_eq, cols]
    diff = diff.rename(
        columns={"p": "p_difference", "p_holm": "p_difference_holm", "p_bh": "p_difference_bh"}
    )
    eq = tests.loc[is_eq, [*key, "p", "p_holm", "p_bh"]].rename(
        columns={"p": "p_equivalence", "p_holm": "p_equivalence_holm", "p_bh": "p_equivalence_bh"}
    )
    out = diff.merge(eq, on=key, how="left", sort=False)
    out["margin"] = out["observable"].map(MARGINS).astype(float)
    finding = np.where(
        out["p_difference_holm"] < alpha,
        "differs",
        np.where(out["p_equivalence_holm"] < alpha, "equivalent", "not resolved"),
    ).astype(object)
    shared = out["same_runs_as"] != ""
    finding[shared.to_numpy()] = ("same runs as " + out.loc[shared, "same_runs_as"]).to_numpy()
    out["finding"] = finding
    return out.drop(columns="same_runs_as").reset_index(drop=True)


def _state(found: pd.DataFrame, arm: str, gravity: str, gb: float, series: str) -> str | None:
    """A cell's overall finding: `differs` (any observable or its outcomes), `equivalent`
    (every observable of `MARGINS`), `not resolved`, or None (not computed or all excluded)."""
    if found.empty:
        return None
    c = found[
        (found["series"] == series)
        & (found["subject"] == arm)
        & (found["gravity"] == gravity)
        & (found["bennu_gamma_s"] == gb)
        & found["kind"].isin(["cell", "outcomes"])
    ]
    c = c[c["n"] > 0]
    if c.empty:
        return None
    if (c["finding"] == "differs").any():
        return "differs"
    cell = c[c["kind"] == "cell"]
    if set(cell.loc[cell["finding"] == "equivalent", "observable"]) >= set(MARGINS):
        return "equivalent"
    return "not resolved"


def _fp(p: float) -> str:
    return "-" if not np.isfinite(p) else f"{p:.2g}"


def _fx(x: float) -> str:
    """A signed estimate to two significant digits (a null arm's differences are 1e-4 a)."""
    return "-" if not np.isfinite(x) else f"{x:+.2g}"


def _fci(r) -> str:
    return f"{_fx(r.estimate)} [{_fx(r.ci_lo)}, {_fx(r.ci_hi)}]"


def _cell_text(found: pd.DataFrame, arm: str, gravity: str, gb: float, series: str) -> str:
    """The numbers behind one cell's finding, for the verdict and the claims table."""
    c = found[
        (found["series"] == series)
        & (found["subject"] == arm)
        & (found["gravity"] == gravity)
        & (found["bennu_gamma_s"] == gb)
    ]
    parts = []
    for r in c[c["kind"] == "cell"].itertuples():
        parts.append(
            f"{r.observable.replace('_', ' ')} {_fci(r)} {UNITS[r.observable]} (difference p {_fp(r.p_difference)}, "
            f"Holm {_fp(r.p_difference_holm)}; within +-{r.margin:g}: TOST p {_fp(r.p_equivalence)}, "
            f"Holm {_fp(r.p_equivalence_holm)}; {r.finding})"
        )
    n = int(c["n"].max()) if len(c) else 0
    return f"n = {n}: " + "; ".join(parts) if parts else "not computed"


def _outcome_text(
    outcomes: pd.DataFrame, found: pd.DataFrame, arm: str, gravity: str, gb: float, series: str
) -> str:
    if outcomes.empty:
        return ""
    o = outcomes[
        (outcomes["series"] == series)
        & (outcomes["arm"] == arm)
        & (outcomes["gravity"] == gravity)
        & (outcomes["bennu_gamma_s"] == gb)
    ]
    if o.empty:
        return ""
    r = o.iloc[0]
    f = found[
        (found["kind"] == "outcomes")
        & (found["series"] == series)
        & (found["subject"] == arm)
        & (found["gravity"] == gravity)
        & (found["bennu_gamma_s"] == gb)
    ]
    holm_p = f["p_difference_holm"].iloc[0] if len(f) else math.nan
    return (
        f"outcomes changed {r['changed']} of {r['n']} [{r['frac_lo']:.2f}, {r['frac_hi']:.2f}] against the null "
        f"arm's {r['null_changed']} of {r['null_n']} [{r['null_lo']:.2f}, {r['null_hi']:.2f}] "
        f"(Fisher p {_fp(r['p_fisher'])}, Holm {_fp(holm_p)})"
    )


#: Series that replicate the paper's setup itself (the reference bed at L = 1 m, the step of
#: the main series) and may carry the claims, in order of preference on a tie; the others
#: change one thing on purpose (L, E's schedule, the step, the bed's size) and never do.
CLAIM_SERIES = (*POOLS, "main", "n16", "seed2")


def _claim_series(found: pd.DataFrame, arm: str, gravity: str, gb: float) -> str:
    """The series of `CLAIM_SERIES` whose cell has the most usable pairs ("main" when none
    has the cell): a claim rests on the largest ensemble of the paper's setup."""
    best, most = "main", 0
    for name in CLAIM_SERIES:
        if _state(found, arm, gravity, gb, name) is None:
            continue
        c = found[
            (found["series"] == name)
            & (found["subject"] == arm)
            & (found["gravity"] == gravity)
            & (found["bennu_gamma_s"] == gb)
        ]
        n = int(c["n"].max()) if len(c) else 0
        if n > most:
            best, most = name, n
    return best


def _claim_states(arms: dict, gravity: str) -> dict | None:
    """The findings the two claims rest on (`collapse_claims`), each from its cell's largest
    ensemble of the paper's setup (`_claim_series`); None without a Bond-matched cell."""
    found = arms.get("findings", pd.DataFrame())
    coh = sorted(g for g in found["bennu_gamma_s"].unique() if g > 0) if len(found) else []
    if not coh:
        return None
    gb = coh[0]
    wet = _claim_series(found, "A4", gravity, gb)
    dry = _claim_series(found, "A4", gravity, 0.0)
    null = _claim_series(found, "A0", gravity, gb)
    tests = arms.get("tests", pd.DataFrame())
    head = tests[tests["family"] == "headline"] if len(tests) else tests
    size = int(head["family_size"].max()) if len(head) else 0
    n = found.loc[(found["subject"] == "A4") & (found["bennu_gamma_s"] == gb) & (found["series"] == wet), "n"]
    return {
        "gb": gb,
        "wet": wet,
        "dry": dry,
        "null": null,
        "a4c": _state(found, "A4", gravity, gb, wet),
        "a4d": _state(found, "A4", gravity, 0.0, dry),
        "a0c": _state(found, "A0", gravity, gb, null),
        "size": size,
        "n": int(n.max()) if len(n) else 0,
    }


def collapse_claims(arms: dict, gravity: str = "moon") -> list[dict]:
    """The two claims of the paper that the arms judge, as rows of `claims.csv` (`claim`,
    `paper`, `measured`, `verdict`: agrees, disagrees, not resolved or not measured).

    `arms` holds `findings`, `outcomes` and `tests` (`arms_study`).

    - "the DEM does not collapse across gravity": the paper's arm (A4) at the Bond-matched
      case, `gravity` against Earth (its largest ensemble of the paper's setup,
      `CLAIM_SERIES`): agrees when a difference or an outcome
      change beyond the null's survives Holm, disagrees when every observable is
      equivalent within its margin, else not resolved.
    - "the non-collapse comes from cohesion": it needs the Bond-matched A4 to differ while
      A4 at Bo = inf (its largest ensemble: both seeds pooled where bundled) and the null arm at the
      Bond-matched case are equivalent; disagrees when A4 differs at Bo = inf too or is
      equivalent at the Bond-matched case; else not resolved.
    """
    first = "the DEM does not collapse across gravity"
    second = "the non-collapse comes from cohesion"
    paper1 = "Bond-matched DEM trajectories differ between gravities (Fig. DEM_traj: one impact per gravity)"
    paper2 = "cohesion is why the Bond-scaled DEM differs between gravities"
    st = _claim_states(arms, gravity)
    if st is None:
        none = "no Bond-matched arm bundled"
        return [
            {"claim": first, "paper": paper1, "measured": none, "verdict": "not measured"},
            {"claim": second, "paper": paper2, "measured": none, "verdict": "not measured"},
        ]
    found, outcomes = arms["findings"], arms.get("outcomes", pd.DataFrame())
    gb, dry, size, n = st["gb"], st["dry"], st["size"], st["n"]
    note = f" Holm over the {size} tests of the headline family ({FAMILIES['headline']})"
    if n and sign_flip_floor(n) >= ALPHA / max(size, 1):
        note += (
            f"; at n = {n} the exact sign-flip p cannot go below {sign_flip_floor(n):.2g}, above Holm's first "
            f"threshold {ALPHA:g} / {size} = {ALPHA / max(size, 1):.2g}, so no difference at this n can survive: "
            "only equivalence, or a larger ensemble, can resolve the cell"
        )
    wet, null = st["wet"], st["null"]
    measured1 = (
        f"A4 (the paper's setup), {gravity} against Earth, {_bond_text(gb)}, {SERIES_TEXT.get(wet, wet)}, "
    )
    measured1 += _cell_text(found, "A4", gravity, gb, wet)
    out_text = _outcome_text(outcomes, found, "A4", gravity, gb, wet)
    measured1 += ("; " + out_text if out_text else "") + "." + note + "."
    verdict1 = {"differs": "agrees", "equivalent": "disagrees", "not resolved": "not resolved"}.get(
        st["a4c"], "not measured"
    )
    measured2 = (
        f"A4 {_bond_text(gb)}: {st['a4c'] or 'not computed'}; A4 Bo = inf ({SERIES_TEXT.get(dry, dry)}): "
        f"{st['a4d'] or 'not computed'} ({_cell_text(found, 'A4', gravity, 0.0, dry)}); A0 {_bond_text(gb)}: "
        f"{st['a0c'] or 'not computed'} ({SERIES_TEXT.get(null, null)}: {_cell_text(found, 'A0', gravity, gb, null)})."
    )
    if st["a4c"] is None:
        verdict2 = "not measured"
    elif st["a4d"] == "differs" or st["a4c"] == "equivalent":
        verdict2 = "disagrees"
    elif st["a4c"] == "differs" and st["a4d"] == "equivalent" and st["a0c"] == "equivalent":
        verdict2 = "agrees"
    else:
        verdict2 = "not resolved"
    return [
        {"claim": first, "paper": paper1, "measured": measured1, "verdict": verdict1},
        {"claim": second, "paper": paper2, "measured": measured2, "verdict": verdict2},
    ]


def paper_verdict(arms: dict, gravity: str = "moon") -> str:
    """A plain verdict on the paper's explanation ("Bond-scaled DEM trajectories do not
    collapse across gravity because of cohesion"), from the same findings as
    `collapse_claims` (the paper's arm A4 with and without cohesion, the null arm A0 with
    cohesion, at `gravity`)."""
    st = _claim_states(arms, gravity)
    if st is None:
        return "No Bond-matched cell yet: the paper's explanation cannot be tested."
    a4c, a4d, a0c = st["a4c"], st["a4d"], st["a0c"]
    head = (
        f"Paper's explanation (non-collapse from cohesion), {gravity} against Earth, {_bond_text(st['gb'])}: "
    )
    if a4c is None:
        return head + "the paper's arm is not computed (or every run of it failed its audit): no verdict."
    if a4c == "equivalent":
        return head + (
            "not supported: with the paper's own setup every observable is equivalent between the gravities "
            "within its margin (" + ", ".join(f"{k} +-{v:g}" for k, v in MARGINS.items()) + ")."
        )
    if a4c == "not resolved":
        return head + (
            "not resolved: with the paper's own setup neither a between-gravity difference nor equivalence "
            "within the margins survives the correction"
            + ("" if a4d is None else f" (without cohesion: {a4d})")
            + "; one impact per gravity (the paper's figure) cannot separate a difference from the scatter."
        )
    if a4d == "differs":
        return (
            head
            + "not specific to cohesion: the paper's setup differs between gravities without cohesion too."
        )
    if a4d == "equivalent" and a0c == "equivalent":
        return head + (
            "supported in part: the paper's setup differs with cohesion and not without, and the null arm at "
            "the same Bond number collapses, so the cause is cohesion acting through the groups the paper does "
            "not scale (Pi_E, Pi_eta, the preparation), not cohesion as such."
        )
    if a0c == "differs":
        return head + (
            "the null arm (every group scaled) already differs with cohesion: chaos or a hidden dimensional constant."
        )
    return head + (
        f"the paper's setup differs with cohesion; without cohesion it is {a4d or 'not computed'} and the null "
        f"arm with cohesion {a0c or 'not computed'}, so whether cohesion causes it is not resolved."
    )


def flip_counts(obs: pd.DataFrame) -> pd.DataFrame:
    """How many outcomes flip when each classifier threshold moves by +-`FLIP_STEP`: per
    threshold and sign, over the distinct audited runs (a run listed by two series counts
    once), the number of runs whose outcome changes and the changes (from -> to, count)."""
    ok = _usable(obs).drop_duplicates("run_id")
    rows = []
    for name in threshold_names():
        for sign in (1, -1):
            col = _flip_column(name, sign)
            if col not in ok:
                continue
            moved = ok[ok[col] != ok["outcome"]]
            changes = (moved["outcome"] + " -> " + moved[col]).value_counts()
            rows.append(
                {
                    "threshold": name,
                    "move": f"{'+' if sign > 0 else '-'}{FLIP_STEP * 100:g}%",
                    "runs": len(ok),
                    "flips": len(moved),
                    "changes": ", ".join(f"{k} {v}" for k, v in changes.items()),
                }
            )
    return pd.DataFrame(rows)


def verdict_flips(
    obs: pd.DataFrame, diffs: pd.DataFrame, contrasts: pd.DataFrame, alpha: float = ALPHA
) -> pd.DataFrame:
    """Which findings change when each classifier threshold moves by +-`FLIP_STEP`: the
    outcome tests are recomputed with the moved outcomes, every family re-corrected, and
    each finding (and the two claims) compared with the unmoved one. One row per move:
    `changed` (the findings that change, "" if none) and the claims' verdicts."""

    def judged(frame: pd.DataFrame) -> tuple[pd.DataFrame, list[dict]]:
        out = outcome_tests(frame)
        tests = verdict_tests(diffs, contrasts, out, alpha)
        found = findings(tests, alpha)
        return found, collapse_claims({"findings": found, "outcomes": out, "tests": tests})

    base_found, base_claims = judged(obs)
    key = ["kind", "series", "subject", "gravity", "bennu_gamma_s", "observable"]
    rows = []
    for name in threshold_names():
        for sign in (1, -1):
            col = _flip_column(name, sign)
            if col not in obs:
                continue
            found, claims = judged(obs.assign(outcome=obs[col]))
            cmp = base_found.merge(found, on=key, suffixes=("", "_moved"))
            diff = cmp[cmp["finding"] != cmp["finding_moved"]]
            rows.append(
                {
                    "threshold": name,
                    "move": f"{'+' if sign > 0 else '-'}{FLIP_STEP * 100:g}%",
                    "changed": "; ".join(
                        f"{r.subject} {r.gravity} {_bond_text(r.bennu_gamma_s)} [{r.series}] {r.observable}: "
                        f"{r.finding} -> {r.finding_moved}"
                        for r in diff.itertuples()
                    ),
                    "claims": ", ".join(c["verdict"] for c in claims),
                    "claims_changed": [c["verdict"] for c in claims] != [c["verdict"] for c in base_claims],
                }
            )
    return pd.DataFrame(rows)


def arms_verdict(arms: dict, alpha: float = ALPHA) -> list[str]:
    """Plain statements from an `arms_study` (its `findings`, `tests`, `outcomes`,
    `flips`, `verdict_flips`, `cells`): the two headline claims (`collapse_claims`, the
    same text as `claims.csv`), the families and what their correction allows at this n,
    one line per cell (the observables of `MARGINS`, and outcome changes against the null
    arm), the contrasts between arms, the outcomes' robustness to the thresholds, and the
    runs excluded or shared."""
    found, tests = arms.get("findings", pd.DataFrame()), arms.get("tests", pd.DataFrame())
    if found.empty:
        return ["No arm has both members computed yet."]
    out = [paper_verdict(arms)]
    for c in collapse_claims(arms):
        out.append(f'Claim "{c["claim"]}" (claims.csv): {c["verdict"]}. {c["measured"]}')
    for fam, text in FAMILIES.items():
        t = tests[(tests["family"] == fam) & (tests["family_size"] > 0)]
        if t.empty:
            continue
        m = int(t["family_size"].iloc[0])
        diff = t[t["test"].str.startswith("difference") & np.isfinite(t["p_holm"].astype(float))]
        unreachable = diff[~diff["holm_floor_reached"]]
        line = (
            f"Family `{fam}` ({text}): {m} tests, Holm-corrected together (Benjamini-Hochberg beside it in "
            f"arm_tests.csv); Holm's first threshold is {alpha:g} / {m} = {alpha / m:.2g}."
        )
        if len(unreachable):
            ns = sorted(set(unreachable["n"]))
            line += (
                f" {len(unreachable)} of its {len(diff)} difference tests have n = "
                + ", ".join(str(n) for n in ns)
                + ", where the exact sign-flip p cannot go below "
                + ", ".join(f"{sign_flip_floor(n):.2g}" for n in ns)
                + ": no difference there can survive the correction by design; those cells need more release points."
            )
        out.append(line)
    cells = found[found["kind"] == "cell"]
    for (series, arm, gravity, gb), c in cells.groupby(
        ["series", "subject", "gravity", "bennu_gamma_s"], sort=False
    ):
        label = experiment_label(arm, gravity, gb, series)
        if c["finding"].str.startswith("same runs").all():
            out.append(f"{label}: {c['finding'].iloc[0]} (not a replication; tested once, there).")
            continue
        if (c["n"] == 0).all():
            continue
        parts = [
            f"{r.observable.replace('_', ' ')} {_fci(r)} {UNITS[r.observable]} (p {_fp(r.p_difference)}, "
            f"Holm {_fp(r.p_difference_holm)}; TOST +-{r.margin:g} Holm {_fp(r.p_equivalence_holm)}): {r.finding}"
            for r in c.itertuples()
        ]
        line = f"{label} against Earth, n = {int(c['n'].max())}: " + "; ".join(parts)
        o = _outcome_text(arms.get("outcomes", pd.DataFrame()), found, arm, gravity, gb, series)
        out.append(line + ("; " + o if o else "") + ".")
    con = found[found["kind"] == "contrast"]
    for (series, gravity, gb), c in con.groupby(["series", "gravity", "bennu_gamma_s"], sort=False):
        c = c[~c["finding"].str.startswith("same runs")]
        if c.empty:
            continue
        parts = []
        for name, k in c.groupby("subject", sort=False):
            parts.append(
                f"{name}: "
                + ", ".join(
                    f"{r.observable.replace('_', ' ')} {_fci(r)} (p {_fp(r.p_difference)}, Holm "
                    f"{_fp(r.p_difference_holm)}: {r.finding})"
                    for r in k.itertuples()
                )
            )
        out.append(
            f"Per-release-point contrasts, {gravity}, {_bond_text(gb)}, {SERIES_TEXT.get(series, series)} "
            f"(n = {int(c['n'].max())}): " + "; ".join(parts) + "."
        )
    out += _robustness_lines(arms)
    out += _exclusion_lines(arms.get("cells", pd.DataFrame()))
    return out


def _robustness_lines(arms: dict) -> list[str]:
    flips, vf = arms.get("flips", pd.DataFrame()), arms.get("verdict_flips", pd.DataFrame())
    if flips.empty:
        return []
    runs = int(flips["runs"].iloc[0])
    worst = flips.sort_values("flips", ascending=False).iloc[0]
    if flips["flips"].any():
        line = (
            f"Outcome robustness: with each classifier threshold moved by +-{FLIP_STEP * 100:g} % "
            f"(arm_flips.csv), of {runs} audited runs "
            + ", ".join(f"{r.threshold} {r.move} flips {r.flips}" for r in flips.itertuples() if r.flips)
            + f" (most: {worst['threshold']} {worst['move']}, {worst['flips']})"
        )
    else:
        line = (
            f"Outcome robustness: no outcome of the {runs} audited runs flips when any classifier threshold "
            f"moves by +-{FLIP_STEP * 100:g} %"
        )
    if len(vf) and (vf["changed"] != "").any():
        moved = vf[vf["changed"] != ""]
        line += (
            "; the findings depend on them: "
            + "; ".join(f"{r.threshold} {r.move}: {r.changed}" for r in moved.itertuples())
            + (
                " (the headline claims change too)"
                if moved["claims_changed"].any()
                else " (the headline claims do not change)"
            )
            + "."
        )
    else:
        line += "; no finding of this verdict changes with them."
    return [line]


def _exclusion_lines(cells: pd.DataFrame) -> list[str]:
    out = []
    if cells.empty:
        return out
    bad = cells[cells["n_failed"] > 0]
    if len(bad):
        out.append(
            "Excluded from every statistic and outcome count (audit failed: dem_reference.audit_failed): "
            + "; ".join(f"{r.experiment}: {r.excluded}" for r in bad.itertuples())
            + "."
        )
    shared = cells[cells["shared_with"] != ""]
    if len(shared):
        out.append(
            "Not replications: "
            + "; ".join(f"{r.experiment} are the {r.shared_with} series' runs" for r in shared.itertuples())
            + " (the same run_id, byte-identical rows); they are counted and tested once, under that series."
        )
    return out


def divergence_verdict(div: pd.DataFrame, threshold: float = 1e-2) -> list[str]:
    """One statement per series and Bond case on how fast the null control's twins part
    (`null_divergence`): the median tau at which they are `threshold` a apart."""
    out = []
    col = f"tau_{threshold:g}"
    if div.empty or col not in div:
        return out
    for (series, gb), c in _with_series(div).groupby(["series", "bennu_gamma_s"], sort=False):
        bo = "Bo = inf" if gb == 0 else f"Bennu gamma_s {gb:g} J/m^2"
        bo += "" if series == "main" else f", {SERIES_TEXT.get(series, series)}"
        parted = c[col].notna()
        text = (
            f"Null control ({bo}): twins that run the same scaled equations part from round-off to "
            f"{threshold:g} a in {int(parted.sum())} of {len(c)} pairs"
        )
        if parted.any():
            text += f", at a median tau = {float(c.loc[parted, col].median()):.2f} sqrt(a/g) from release"
        if parted.mean() >= 0.5:
            text += (
                "; beyond that one impact is not reproducible even at one gravity, so single trajectories "
                "cannot carry a between-gravity claim."
            )
        else:
            text += (
                f"; the others stay within {threshold:g} a over the whole run (largest separation "
                f"{float(c.loc[~parted, 'max_separation'].max()):.2g} a): here the bed does not amplify "
                "round-off to the scale of the trajectory."
            )
        out.append(text)
    return out


def arms_figure(diffs: pd.DataFrame, *, observable: str = "depth", ax=None):
    """Mean paired difference X(g) - X(Earth) per cell with its 95 % interval, one colour
    per Bond case, each tick labelled by its experiment (arm and what it varies, gravity,
    series); the shaded band is +-1 Earth spread, the dotted lines the equivalence margin
    where the observable has one. Cells that repeat another series' runs are left out.
    Returns the figure."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(9, 4.6))
    else:
        fig = ax.figure
    sel = diffs[(diffs["observable"] == observable) & (diffs["n"] > 0)]
    if "same_runs_as" in sel:
        sel = sel[sel["same_runs_as"] == ""]
    cases = sorted(sel["bennu_gamma_s"].unique())

    def label(r) -> str:
        return experiment_label(r.arm, r.gravity, None, r.series)

    labels = list(dict.fromkeys(label(r) for r in sel.itertuples()))
    xpos = {lab: i for i, lab in enumerate(labels)}
    for j, gb in enumerate(cases):
        c = sel[sel["bennu_gamma_s"] == gb]
        x = np.array([xpos[label(r)] for r in c.itertuples()]) + (j - (len(cases) - 1) / 2) * 0.2
        y = c["mean_difference"].to_numpy()
        err = np.vstack([y - c["ci_lo"].to_numpy(), c["ci_hi"].to_numpy() - y])
        ax.errorbar(x, y, yerr=err, fmt="o", capsize=3, label=_bond_text(gb))
        spread = float(np.nanmedian(c["earth_spread"]))
        if np.isfinite(spread):
            ax.axhspan(-spread, spread, alpha=0.08, color=f"C{j}")
    if observable in MARGINS:
        for s in (-1, 1):
            ax.axhline(s * MARGINS[observable], color="k", ls=":", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(labels)), labels, rotation=35, ha="right", fontsize=7)
    unit = OBSERVABLES.get(observable, DIAGNOSTICS.get(observable, "-")).split(" ")[0]
    ax.set_ylabel(f"{observable}(g) - {observable}(Earth) [{unit}]")
    ax.set_title(
        "Between-gravity difference per experiment\n(95 % interval; band: Earth spread; dotted: equivalence margin)",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def null_divergence(
    runs: pd.DataFrame, traj: pd.DataFrame, thresholds: tuple[float, ...] = (1e-6, 1e-2)
) -> pd.DataFrame:
    """How fast the null control's twins part: per A0 pair (series, gravity, Bond case,
    release point), the largest scaled separation max(|dz|, |d(x - x0)|) / a over the run
    and the time tau = t / sqrt(a/g) from release at which it first exceeds each threshold
    (NaN: never). The twins run the same scaled equations (docs/dem.md, "Similarity: the groups"), so their
    separation is round-off grown by the granular dynamics; it bounds how far one impact
    can be compared with another at all. Both members write rows at the same scaled times
    (0.01 sqrt(a/g)), so the crossing is resolved to that interval."""
    runs = _with_series(runs)
    runs = runs[~audit_failed(runs)]  # a failed run enters no statistic
    by_run = dict(tuple(traj.groupby("run_id")))
    earth = runs[runs["arm"] == "earth"]
    rows, seen = [], set()
    for _, r in runs[runs["arm"] == "A0"].iterrows():
        twin = earth[
            (earth["series"] == r["series"])
            & (earth["bennu_gamma_s"] == r["bennu_gamma_s"])
            & (earth["location"] == r["location"])
        ]
        if twin.empty:
            continue
        e = twin.iloc[0]
        if (r["run_id"], e["run_id"]) in seen:  # a pair two series share (Eramp's A0 is main's)
            continue
        seen.add((r["run_id"], e["run_id"]))
        a = float(r["radius"])
        te, tg = by_run[e["run_id"]], by_run[r["run_id"]]
        n = min(len(te), len(tg))
        dz = np.abs(te["z"].to_numpy()[:n] - tg["z"].to_numpy()[:n]) / a
        xe, xg = te["x"].to_numpy()[:n], tg["x"].to_numpy()[:n]
        dx = np.abs((xe - xe[0]) - (xg - xg[0])) / a
        sep = np.maximum(dz, dx)
        tau = te["t"].to_numpy()[:n] / math.sqrt(a / float(e["g"]))
        row = {
            "series": r["series"],
            "gravity": r["gravity"],
            "bennu_gamma_s": float(r["bennu_gamma_s"]),
            "location": float(r["location"]),
            "max_separation": float(sep.max()),
        }
        for th in thresholds:
            over = np.flatnonzero(sep > th)
            row[f"tau_{th:g}"] = float(tau[over[0]]) if len(over) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _scaled_after_contact(t: pd.DataFrame, a: float, g: float) -> pd.DataFrame:
    """tau from first contact [sqrt(a/g)], x from first contact and z [a] of one DEM run."""
    touch = np.flatnonzero(t["contacts"].to_numpy() > 0)
    k = int(touch[0]) if len(touch) else 0
    tu = math.sqrt(a / g)
    return pd.DataFrame(
        {
            "tau": (t["t"].to_numpy()[k:] - t["t"].iloc[k]) / tu,
            "x_a": (t["x"].to_numpy()[k:] - t["x"].iloc[k]) / a,
            "z_a": t["z"].to_numpy()[k:] / a,
        }
    )


def dem_bands(runs: pd.DataFrame, traj: pd.DataFrame, tau_max: float = 4.0, n: int = 201) -> pd.DataFrame:
    """Ensemble band of the scaled depth z/a against tau (from first contact) per cell
    (series, arm, gravity, Bond case):
    mean, 95 % t interval, min and max over the audited release points (a run that ended
    early holds its last value, the disc at rest or gone; a run whose audit failed is left
    out)."""
    grid = np.linspace(0.0, tau_max, n)
    by_run = dict(tuple(traj.groupby("run_id")))
    runs = _with_series(runs)
    runs = runs[~audit_failed(runs)]  # a failed run enters no band
    rows = []
    for (series, arm, gravity, gb), c in runs.groupby(CELL, sort=False):
        curves = []
        for _, r in c.iterrows():
            s = _scaled_after_contact(by_run[r["run_id"]], float(r["radius"]), float(r["g"]))
            curves.append(np.interp(grid, s["tau"], s["z_a"]))
        z = np.array(curves)
        for j, tau in enumerate(grid):
            m, lo, hi = t_interval(z[:, j])
            rows.append(
                {
                    "series": series,
                    "arm": arm,
                    "gravity": gravity,
                    "bennu_gamma_s": gb,
                    "tau": tau,
                    "z_mean": m,
                    "z_lo": lo,
                    "z_hi": hi,
                    "z_min": float(z[:, j].min()),
                    "z_max": float(z[:, j].max()),
                    "n": len(z),
                }
            )
    return pd.DataFrame(rows)


def drft_three_ways(
    cells: pd.DataFrame,
    *,
    plate_media: dict | None = None,
    calibrated: dict | None = None,
    froude: float = 5.5,
    angle_deg: float = 20.0,
) -> pd.DataFrame:
    """DRFT at each (gravity, bennu_gamma_s) of `cells`: with the paper's default
    coefficients, with alpha and lambda measured by plate drag in the arms' beds
    (`plate_media`: {gravity: `drft.Medium`}; a gravity with a plate series of its own
    uses it, "plate drag, same bed"; another uses the Earth bed's, alpha scaled with g as
    DRFT does, "plate drag, Earth bed"), and with the gradient-calibrated coefficients
    (`calibrated`: {(gravity, bennu_gamma_s): Medium}).
    The cohesion of a Bond-matched cell is the paper's tensile fit at its Bennu gamma_s,
    scaled with g (`compare.drft_cohesion`). Rows: coefficients, gravity, bennu_gamma_s,
    tau (from contact) [sqrt(a/g)], x_a, z_a [a], outcome."""
    import dataclasses

    import drft

    from .compare import drft_cohesion

    rows = []
    for (gravity, gb), _ in cells.groupby(["gravity", "bennu_gamma_s"], sort=False):
        g = drft.GRAVITY[gravity]
        c = 0.0 if gb == 0 else drft_cohesion(drft.bond(gb, drft.GRAVITY["bennu"]), g)
        media = {"paper default": drft.Medium(cohesion=c)}
        plates = plate_media or {}
        if gravity in plates:
            media["plate drag, same bed"] = dataclasses.replace(plates[gravity], cohesion=c)
        elif "earth" in plates:
            media["plate drag, Earth bed"] = dataclasses.replace(plates["earth"], cohesion=c)
        if calibrated and (gravity, gb) in calibrated:
            media["gradient-calibrated"] = calibrated[(gravity, gb)]
        for name, medium in media.items():
            tr = drft.simulate(
                gravity=g,
                speed=drft.speed_from_froude(froude, g),
                angle_deg=angle_deg,
                medium=medium,
                start="contact",
                settings=drft.SolverSettings(n_save=401, t_max=10.0),
            )
            a, tu = tr.radius, math.sqrt(tr.radius / g)
            x0 = tr.state[0, drft.STATE.x]
            for ti, x, z in zip(tr.t, tr.state[:, drft.STATE.x], tr.state[:, drft.STATE.z], strict=True):
                rows.append(
                    {
                        "coefficients": name,
                        "gravity": gravity,
                        "bennu_gamma_s": gb,
                        "tau": float(ti / tu),
                        "x_a": float((x - x0) / a),
                        "z_a": float(z / a),
                        "outcome": tr.outcome,
                    }
                )
    return pd.DataFrame(rows)


def arms_drft_figure(
    bands: pd.DataFrame, model: pd.DataFrame, *, arm: str = "A4", series: str = "main", axes=None
):
    """DEM ensemble band (mean, 95 % interval, min-max) of z/a against tau for the Earth
    member and `arm`'s other gravities in `series`, with the DRFT curves of
    `drft_three_ways`. One panel per (gravity, Bond case). Returns the figure."""
    import matplotlib.pyplot as plt

    sel = bands[bands["arm"].isin(["earth", arm]) & (bands["series"] == series)]
    keys = list(dict.fromkeys(zip(sel["gravity"], sel["bennu_gamma_s"], strict=True)))
    if axes is None:
        fig, axes = plt.subplots(1, max(1, len(keys)), figsize=(4.2 * max(1, len(keys)), 3.4), squeeze=False)
        axes = axes[0]
    else:
        fig = np.atleast_1d(axes)[0].figure
    for ax, (gravity, gb) in zip(np.atleast_1d(axes), keys, strict=False):
        b = sel[(sel["gravity"] == gravity) & (sel["bennu_gamma_s"] == gb)]
        ax.fill_between(
            b["tau"], b["z_min"], b["z_max"], color="0.85", label=f"DEM min-max (n={b['n'].iloc[0]})"
        )
        ax.fill_between(b["tau"], b["z_lo"], b["z_hi"], color="0.55", alpha=0.6, label="DEM 95 % interval")
        ax.plot(b["tau"], b["z_mean"], "k-", lw=1.2, label="DEM mean")
        m = model[(model["gravity"] == gravity) & (model["bennu_gamma_s"] == gb)]
        for k, (name, c) in enumerate(m.groupby("coefficients", sort=False)):
            c = c[c["tau"] <= b["tau"].max()]
            ax.plot(c["tau"], c["z_a"], ls=("--", "-.", ":")[k % 3], color=f"C{k}", label=f"DRFT {name}")
        ax.set_title(f"{experiment_label(arm, gravity, gb, series)}\nand the Earth member", fontsize=8)
        ax.set_xlabel("tau = t / sqrt(a/g) from contact [-]")
        ax.set_ylabel("z / a (centre above the surface) [-]")
    np.atleast_1d(axes)[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def plate_medium(fit: dict, g: float, packing: float):
    """The DRFT `Medium` whose alpha and lambda are a plate-drag fit's (`fitting.fit_plate`
    at gravity g [m/s^2], in a bed of this packing fraction): zeta = alpha_x at Earth over
    li2013's vertical-plate shape, so DRFT's alpha = zeta (g / 9.81) x shape reproduces it."""
    import drft

    zeta = fit["alpha_x"] / (g / drft.EARTH_GRAVITY * drft.li2013_plate_drag_generic())
    return drft.Medium(packing=packing, lam=float(fit["lambda"]), zeta=float(zeta))


def arms_study(ref: dict, *, plate_fits: dict | None = None, calibration: pd.DataFrame | None = None) -> dict:
    """Everything the report's section "why the DEM does not collapse" shows, from the
    bundled arms export (`ref["arm_runs"]`, `ref["arm_trajectories"]`): observables (with
    outcome margins), cell summaries, paired differences, contrasts between arms, outcome
    tests, every verdict test with its family correction (`tests`), the findings, the
    threshold flips and the findings they change, the headline claims (`claims`, the rows
    `claims.judge_study` puts in claims.csv), the verdict, the DEM bands and DRFT three
    ways (paper default; alpha, lambda from the plate series of `plate_fits` in the Earth
    bed, key "earth, gamma_s = 0 J/m^2", and in the A4 Moon bed, key "moon (A4 bed),
    gamma_s = 0 J/m^2", each fit with its `bed_id`; the per-gravity gradient calibration
    of `calibration` of the paper's law at Bo = inf).
    Empty dict when nothing is bundled."""
    import drft

    runs, traj = ref.get("arm_runs", pd.DataFrame()), ref.get("arm_trajectories", pd.DataFrame())
    if runs.empty:
        return {}
    stats_ = arms_statistics(arm_observables(runs, traj))
    bands = dem_bands(runs, traj)
    divergence = null_divergence(runs, traj)
    # alpha and lambda measured in the arms' own beds: the Earth bed every arm starts from
    # (the reference's plate series) and the paper's Moon bed (A4, the arms' plate series).
    media = {}
    beds = pd.concat(
        [ref.get("beds", pd.DataFrame()), ref.get("arm_beds", pd.DataFrame())], ignore_index=True
    )
    for gravity, key in (("earth", "earth, gamma_s = 0 J/m^2"), ("moon", "moon (A4 bed), gamma_s = 0 J/m^2")):
        fit = (plate_fits or {}).get(key)
        if fit is None or not np.isfinite(fit["lambda"]):
            continue
        bed = beds[beds["bed_id"] == fit.get("bed_id")] if len(beds) and "bed_id" in beds else beds.iloc[:0]
        packing = float(bed["packing_fraction"].iloc[0]) if len(bed) else drft.PACKING_FRACTION
        media[gravity] = plate_medium(fit, drft.GRAVITY[gravity], packing)
    calibrated = {}
    if calibration is not None and len(calibration):
        cal = calibration[np.isinf(calibration["bond_dem"])]
        if "experiment" in cal:  # the paper's law, not the null control or the L variant
            cal = cal[cal["experiment"] == "paper"]
        for _, r in cal.iterrows():
            if r["fit"] in drft.GRAVITY:
                calibrated[(r["fit"], 0.0)] = drft.Medium(lam=float(r["lambda"]), zeta=float(r["zeta_earth"]))
    series = _with_series(runs)["series"]
    sel = runs[runs["arm"].isin(["earth", "A4"]) & (series == "main") & ~audit_failed(runs)]
    model = drft_three_ways(sel, plate_media=media, calibrated=calibrated)
    return stats_ | {
        "verdict": stats_["verdict"] + divergence_verdict(divergence),
        "divergence": divergence,
        "bands": bands,
        "model": model,
        "plate_media": media,
        "beds": ref.get("arm_beds", pd.DataFrame()),
        "missing": ref.get("arm_provenance", {}).get("missing", []),
    }


def arms_statistics(obs: pd.DataFrame) -> dict:
    """Every statistic of the verdict from the per-impact table (`arm_observables`):
    `obs`, `cells`, `diffs`, `contrasts`, `outcomes`, `tests`, `findings`, `flips`,
    `verdict_flips`, the headline `claims` (`collapse_claims`) and the `verdict` lines
    (`arms_verdict`)."""
    diffs = paired_differences(obs)
    contrasts = arm_contrasts(obs)
    outcomes = outcome_tests(obs)
    tests = verdict_tests(diffs, contrasts, outcomes)
    out = {
        "obs": obs,
        "cells": cell_summary(obs),
        "diffs": diffs,
        "contrasts": contrasts,
        "outcomes": outcomes,
        "tests": tests,
        "findings": findings(tests),
        "flips": flip_counts(obs),
        "verdict_flips": verdict_flips(obs, diffs, contrasts),
    }
    out["claims"] = collapse_claims(out)
    out["verdict"] = arms_verdict(out)
    return out
