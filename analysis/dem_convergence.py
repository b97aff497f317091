"""Is the DEM converged? Time step and domain, judged against the chaos floor.

A cohesionless impact is chaotic: the null control's twins (arm A0, the same scaled
equations at two gravities) part from round-off by tau ~ 1. Halving the time step or
enlarging the bed changes round-off, so a rerun can never agree exactly; it is converged
when its differences from the reference run are no larger than the A0 twins' differences
in the same regime (gravity, Bond case). `step_convergence` pairs each impact of a
convergence series (`dem_reference.ARM_PLANS`: `dt2` and `dt2k`, impacts at dt / 2 on the beds of the series
they rerun; `big`, the paper's 6900-grain bed) with the reference series' impact at the same
release point (`REFERENCE_SERIES`) and compares the paired differences with that floor,
observable by observable. A step series' cell whose step was not halved is listed as such,
never as converged.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .dem_arms import OBSERVABLES

__all__ = [
    "CONVERGENCE_SERIES",
    "FLOOR_SERIES",
    "MIN_STEP_PAIRS",
    "REFERENCE_SERIES",
    "ROUNDOFF_FLOOR",
    "STEP_RATIO_MAX",
    "STEP_SERIES",
    "convergence_markdown",
    "convergence_summary",
    "planned_cells",
    "step_convergence",
    "step_coverage",
]

#: Convergence series of the arms experiment and what they vary, in words.
CONVERGENCE_SERIES = {
    "dt2": "time step halved where the elastic collision sets it (impacts at dt / 2 on the main series' beds)",
    "dt2k": "time step halved whichever rule sets it (the Bond-matched cells and A4 Moon, on the n16 series' beds)",
    "big": "the paper's 6900-grain bed (2.4 times the width and depth)",
}

#: The series each convergence series reruns, impact for impact: `dt2k` runs at this code's
#: deck (deck-5 stages are looked up, never computed), so it reruns the deck-6 `n16` series.
REFERENCE_SERIES = {"dt2": "main", "dt2k": "n16", "big": "main"}

#: What a convergence series' differences are judged against. A series on the reference beds
#: (dt2, dt2k) against the chaos floor of the A0 twins; a series on a bed poured anew (big)
#: against another pour of the main bed's size (seed2 against main), since a new pour moves
#: every impact whatever its size: None is the twins.
FLOOR_SERIES: dict[str, str | None] = {"dt2": None, "dt2k": None, "big": "seed2"}

#: Series that halve the time step, and the largest step ratio (series over reference,
#: median over the cell's pairs) that still counts as a step test [-]. A Bond-matched
#: step is the cohesive kick's (`dem_reference.Numerics.max_kick`), which `dt2` leaves as
#: it is: its Bond-matched cells ran at ratio 1, reruns that test nothing.
STEP_SERIES = ("dt2", "dt2k")
STEP_RATIO_MAX = 0.75

_COMPARED = ("depth", "distance")

_KEY = ["arm", "gravity", "bennu_gamma_s", "location"]


def _floor(main: pd.DataFrame, gravity: str, gb: float, col: str) -> tuple[float, int]:
    """The chaos floor of a regime: the largest |A0(g) - Earth| of the main series over its
    release points, at `gravity` (the Moon's twins for an Earth regime) and Bond case `gb`.
    """
    twin = "moon" if gravity == "earth" else gravity
    a0 = main[(main["arm"] == "A0") & (main["gravity"] == twin) & np.isclose(main["bennu_gamma_s"], gb)]
    earth = main[(main["arm"] == "earth") & np.isclose(main["bennu_gamma_s"], gb)]
    pairs = a0.merge(earth, on="location", suffixes=("", "_earth"))
    d = (pairs[col] - pairs[f"{col}_earth"]).to_numpy(dtype=float)
    d = d[np.isfinite(d)]
    return (float(np.max(np.abs(d))) if len(d) else math.nan), int(len(d))


def step_convergence(obs: pd.DataFrame, series: str = "dt2", reference: str | None = None) -> pd.DataFrame:
    """Paired differences of a convergence series against the reference series, per cell
    and observable, beside the regime's chaos floor.

    Arguments:
        obs: per-impact observables of the arms (`analysis.dem_arms.arm_observables`,
            with `series`; failed runs removed).
        series: the convergence series (`CONVERGENCE_SERIES`).
        reference: the series it reruns (default `REFERENCE_SERIES`, else `main`).

    Returns:
        One row per (arm, gravity, bennu_gamma_s [J/m^2], observable): `n` (pairs),
        `mean_difference`, `max_abs_difference` (in the observable's unit, `OBSERVABLES`),
        `floor` (the largest |A0 - Earth| of the regime in the reference series) with
        `floor_n`, `within_floor` (max |difference| <= floor), and for the observable
        `outcome_changed` the number of release points whose outcome differs (mean: the
        fraction) against the A0 twins' fraction as the floor; on every row `dt_ratio`, the
        median over the pairs of the series' time step over the reference's [-] (NaN
        without a `dt` column).
    """
    reference = reference or REFERENCE_SERIES.get(series, "main")
    obs = obs if "series" in obs.columns else obs.assign(series="main")
    conv, main = obs[obs["series"] == series], obs[obs["series"] == reference]
    pairs = conv.merge(main, on=_KEY, suffixes=("", "_ref"))
    rows = []
    for (arm, gravity, gb), c in pairs.groupby(["arm", "gravity", "bennu_gamma_s"], sort=False):
        ratio = float(np.median(c["dt"] / c["dt_ref"])) if "dt" in c.columns else math.nan
        for col in [k for k in OBSERVABLES if k in c.columns]:
            d = (c[col] - c[f"{col}_ref"]).to_numpy(dtype=float)
            d = d[np.isfinite(d)]
            floor, n_floor = _floor(main, gravity, gb, col)
            worst = float(np.max(np.abs(d))) if len(d) else math.nan
            rows.append(
                {
                    "arm": arm,
                    "gravity": gravity,
                    "bennu_gamma_s": gb,
                    "observable": col,
                    "n": int(len(d)),
                    "mean_difference": float(np.mean(d)) if len(d) else math.nan,
                    "max_abs_difference": worst,
                    "floor": floor,
                    "floor_n": n_floor,
                    "within_floor": bool(worst <= floor)
                    if math.isfinite(worst) and math.isfinite(floor)
                    else False,
                    "dt_ratio": ratio,
                }
            )
        changed = int((c["outcome"] != c["outcome_ref"]).sum())
        twin = "moon" if gravity == "earth" else gravity
        a0 = main[(main["arm"] == "A0") & (main["gravity"] == twin) & np.isclose(main["bennu_gamma_s"], gb)]
        earth = main[(main["arm"] == "earth") & np.isclose(main["bennu_gamma_s"], gb)]
        tw = a0.merge(earth, on="location", suffixes=("", "_earth"))
        floor = float((tw["outcome"] != tw["outcome_earth"]).mean()) if len(tw) else math.nan
        rows.append(
            {
                "arm": arm,
                "gravity": gravity,
                "bennu_gamma_s": gb,
                "observable": "outcome_changed",
                "n": int(len(c)),
                "mean_difference": changed / len(c),
                "max_abs_difference": float(changed),
                "floor": floor,
                "floor_n": int(len(tw)),
                "within_floor": bool(changed / len(c) <= floor + 1e-12) if math.isfinite(floor) else False,
                "dt_ratio": ratio,
            }
        )
    return pd.DataFrame(rows)


#: A floor below this [a] in depth and distance is the twins agreeing to round-off (the
#: Bond-matched cases), not a chaos floor.
ROUNDOFF_FLOOR = 1e-2

#: Pairs a regime needs for its time-step test to count (the issue's "at least 4 release points").
MIN_STEP_PAIRS = 4


def _regime(frame: pd.DataFrame) -> pd.DataFrame:
    """Each run's regime: `L` [m], `gravity`, `cohesion` (cohesionless or cohesive) and `law`
    (the paper's E, the grains' Young's modulus at Earth, or a scaled E)."""
    from drft._presets import PAPER_MATERIAL

    if "bennu_gamma_s" in frame:
        cohesive = frame["bennu_gamma_s"].to_numpy(dtype=float) > 0
    else:
        cohesive = np.isfinite(frame["bond_dem"].to_numpy(dtype=float))
    paper = np.isclose(
        frame["youngs_modulus"].to_numpy(dtype=float), PAPER_MATERIAL.youngs_modulus, rtol=1e-6
    )
    return pd.DataFrame(
        {
            "L": frame["length"].to_numpy(dtype=float),
            "gravity": frame["gravity"].to_numpy(),
            "cohesion": np.where(cohesive, "cohesive", "cohesionless"),
            "law": np.where(paper, "paper E", "scaled E"),
        },
        index=frame.index,
    )


def step_coverage(obs: pd.DataFrame, reference_runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """Every regime of the bundle (L, gravity, cohesion, contact law; `_regime`) with its
    sound runs and whether a time-step test covers it: a cell of a `STEP_SERIES` in that
    regime whose step was halved (`step_tested`) with at least `MIN_STEP_PAIRS` sound pairs.

    Arguments:
        obs: per-impact observables of the arms, with `length` [m], `youngs_modulus` [Pa],
            `dt` [s] and `failed`.
        reference_runs: the reference's impact runs table (`impact_runs`), whose regimes count
            too (Fig. DEM_traj's Bennu runs at the paper's E, ...); failed runs left out.

    Returns:
        One row per regime: `L` [m], `gravity`, `cohesion`, `law`, `runs` (sound runs of the
        bundle in it), `step_pairs` (most sound pairs of a step-tested cell in it) and
        `step_tested` (`step_pairs` >= `MIN_STEP_PAIRS`).
    """
    from dem_reference import audit_failed

    parts = []
    if len(obs) and {"length", "youngs_modulus"} <= set(obs.columns):
        sound = obs[~_failed(obs)]
        parts.append(_regime(sound))
    if reference_runs is not None and len(reference_runs):
        parts.append(_regime(reference_runs[~audit_failed(reference_runs)]))
    if not parts:
        return pd.DataFrame(columns=["L", "gravity", "cohesion", "law", "runs", "step_pairs", "step_tested"])
    all_runs = pd.concat(parts, ignore_index=True)
    table = (
        all_runs.groupby(["L", "gravity", "cohesion", "law"], sort=True).size().rename("runs").reset_index()
    )
    tested: dict[tuple, int] = {}
    summary = convergence_summary(obs) if len(obs) else pd.DataFrame()
    for r in summary.itertuples(index=False) if len(summary) else []:
        if r.series not in STEP_SERIES or not r.step_tested or r.n == 0:
            continue
        cell = obs[(obs["series"] == r.series) & _is(obs, (r.arm, r.gravity, r.bennu_gamma_s))]
        for k in {tuple(x) for x in _regime(cell).itertuples(index=False)}:
            tested[k] = max(tested.get(k, 0), int(r.n))
    table["step_pairs"] = [
        tested.get(tuple(k), 0) for k in table[["L", "gravity", "cohesion", "law"]].itertuples(index=False)
    ]
    table["step_tested"] = table["step_pairs"] >= MIN_STEP_PAIRS
    return table


def planned_cells() -> dict[str, list[tuple[str, str, float]]]:
    """The cells each convergence series' plan holds (`dem_reference.ARM_PLANS`): its Earth
    member per Bond case, then its cells, as (arm, gravity, bennu_gamma_s [J/m^2])."""
    import dem_reference as dem

    out = {}
    for p in dem.ARM_PLANS:
        if p.name in CONVERGENCE_SERIES:
            gammas = sorted({c[2] for c in p.cells})
            out[p.name] = [("earth", "earth", gb) for gb in gammas] + [tuple(c) for c in p.cells]
    return out


def _failed(obs: pd.DataFrame) -> pd.Series:
    return obs["failed"].astype(bool) if "failed" in obs.columns else pd.Series(False, index=obs.index)


def convergence_summary(
    obs: pd.DataFrame, planned: dict[str, list[tuple[str, str, float]]] | None = None
) -> pd.DataFrame:
    """Every convergence series that `obs` holds (and every planned cell it lacks), one row
    per cell: the paired differences in depth and distance and the outcomes changed, each
    beside its floor (`FLOOR_SERIES`: the A0 twins, or another pour of the main bed's size).

    Arguments:
        obs: per-impact observables of the arms (`analysis.dem_arms.arm_observables`), with
            `failed`: failed runs are counted per cell, never compared.
        planned: per series, the (arm, gravity, bennu_gamma_s [J/m^2]) cells its plan holds;
            a planned cell without a sound pair gets a row with `n` 0.

    Returns:
        One row per (series, arm, gravity, bennu_gamma_s [J/m^2]): `n` (sound pairs),
        `failed` (the series' runs of the cell that failed their audit), per observable of
        depth and distance [a] `<obs>_mean` (mean of series - main), `<obs>` (largest
        |series - main|) and `<obs>_floor` (the floor's largest |difference|), `changed`
        (release points whose outcome differs) and `changed_floor` (the floor's fraction of
        changed outcomes [-]), `floor_basis` (`twins` or the floor series' name), `floor_n`
        (pairs behind the floor), `dt_ratio` (the series' step over the reference's, median
        [-]), `step_tested` (False for a cell of a `STEP_SERIES` whose ratio is above
        `STEP_RATIO_MAX`: its step was not halved), `within` (depth, distance and outcomes all
        within their floor, and the step tested; False for a cell not computed). "main" above
        is the series' `REFERENCE_SERIES`.
    """
    obs = obs if "series" in obs.columns else obs.assign(series="main")
    bad = _failed(obs)
    sound = obs[~bad]
    key = ["arm", "gravity", "bennu_gamma_s"]
    rows = []
    for series in CONVERGENCE_SERIES:
        here = obs[obs["series"] == series]
        cells = {tuple(k) for k in here[key].itertuples(index=False)} | set((planned or {}).get(series, ()))
        if not cells:
            continue
        long = step_convergence(sound, series=series)
        basis = FLOOR_SERIES.get(series)
        pour = step_convergence(sound, series=basis) if basis else pd.DataFrame()
        for cell in sorted(cells, key=lambda c: (c[0] != "earth", c[2], c[1], c[0])):
            row = {"series": series, **dict(zip(key, cell, strict=True))}
            row["failed"] = int((bad & (obs["series"] == series) & _is(obs, cell)).sum())
            mine = long[_is(long, cell)] if len(long) else long
            ref = pour[_is(pour, cell)] if len(pour) else pour
            use_pour = len(ref) > 0
            floor_src = ref if use_pour else mine
            row["floor_basis"] = basis if use_pour else "twins"
            by = mine.set_index("observable") if len(mine) else pd.DataFrame()
            fl = floor_src.set_index("observable") if len(floor_src) else pd.DataFrame()
            row["n"] = int(by.loc["outcome_changed", "n"]) if "outcome_changed" in by.index else 0
            row["dt_ratio"] = (
                float(by["dt_ratio"].iloc[0]) if "dt_ratio" in by.columns and len(by) else math.nan
            )
            # A ratio unknown (no dt column) is not held against the cell; 1 is.
            row["step_tested"] = not (series in STEP_SERIES and row["dt_ratio"] > STEP_RATIO_MAX)
            within = row["n"] > 0 and row["step_tested"]
            for col in _COMPARED:
                have = col in by.index
                row[f"{col}_mean"] = by.loc[col, "mean_difference"] if have else math.nan
                row[col] = by.loc[col, "max_abs_difference"] if have else math.nan
                f = col in fl.index
                row[f"{col}_floor"] = (
                    fl.loc[col, "max_abs_difference" if use_pour else "floor"] if f else math.nan
                )
                within = within and bool(row[col] <= row[f"{col}_floor"])
            have = "outcome_changed" in by.index
            row["changed"] = int(by.loc["outcome_changed", "max_abs_difference"]) if have else 0
            f = "outcome_changed" in fl.index
            row["changed_floor"] = (
                fl.loc["outcome_changed", "mean_difference" if use_pour else "floor"] if f else math.nan
            )
            row["floor_n"] = int(fl.loc["outcome_changed", "n" if use_pour else "floor_n"]) if f else 0
            within = within and bool(row["changed"] / max(row["n"], 1) <= row["changed_floor"] + 1e-12)
            row["within"] = within
            rows.append(row)
    return pd.DataFrame(rows)


def _is(frame: pd.DataFrame, cell: tuple[str, str, float]) -> pd.Series:
    arm, gravity, gb = cell
    return (frame["arm"] == arm) & (frame["gravity"] == gravity) & np.isclose(frame["bennu_gamma_s"], gb)


def _num(x: float, signed: bool = False) -> str:
    """A difference in a for the table: two decimals, small values in exponent form."""
    if not math.isfinite(x):
        return "-"
    if x != 0 and abs(x) < 0.005:
        return f"{x:+.1e}" if signed else f"{x:.1e}"
    return f"{x:+.2f}" if signed else f"{x:.2f}"


def convergence_markdown(
    obs: pd.DataFrame,
    planned: dict[str, list[tuple[str, str, float]]] | None = None,
    reference_runs: pd.DataFrame | None = None,
) -> str:
    """`convergence_summary` as a Markdown table and one generated sentence that reads it:
    per observable the mean of series - main, then the largest |difference| with its floor
    in brackets, in disc radii a; outcomes as changed of n with the floor's fraction."""
    table = convergence_summary(obs, planned)
    head = (
        "| series (vs) | arm | gravity | Bo (Bennu gamma_s [J/m^2]) | dt / dt_ref | n (failed) "
        "| depth [a]: mean, max (floor) | distance [a]: mean, max (floor) | outcomes changed (floor fraction) "
        "| floor: basis, n | within |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in table.itertuples(index=False):
        bond = "inf" if r.bennu_gamma_s == 0 else f"matched ({r.bennu_gamma_s:g})"
        name = f"{r.series} ({REFERENCE_SERIES.get(r.series, 'main')})"
        if r.n == 0:
            lines.append(
                f"| {name} | {r.arm} | {r.gravity} | {bond} | | 0 ({r.failed}) | not computed | | | | |"
            )
            continue
        verdict = ("yes" if r.within else "no") if r.step_tested else "no test: step not halved"
        lines.append(
            f"| {name} | {r.arm} | {r.gravity} | {bond} | {_num(r.dt_ratio)} | {r.n} ({r.failed}) | "
            f"{_num(r.depth_mean, True)}, {_num(r.depth)} ({_num(r.depth_floor)}) | "
            f"{_num(r.distance_mean, True)}, {_num(r.distance)} ({_num(r.distance_floor)}) | "
            f"{r.changed} of {r.n} ({_num(r.changed_floor)}) | {r.floor_basis}, {r.floor_n} | {verdict} |"
        )
    done = table[table["n"] > 0]
    missing = table[table["n"] == 0]
    tests = done[done["step_tested"]]
    sentence = (
        f"{int(tests['within'].sum())} of {len(tests)} computed cells lie within their floor in depth, distance "
        "and outcomes"
    )
    if len(tests):
        # Bond-matched twins are one computation in scaled units: they agree to round-off, so
        # their floor holds no chaos and any change of the step exceeds it.
        exact = tests[(tests["depth_floor"] < ROUNDOFF_FLOOR) & (tests["distance_floor"] < ROUNDOFF_FLOOR)]
        if len(exact):
            sentence += (
                f"; in {len(exact)} of them the twins agree to round-off (floor below {ROUNDOFF_FLOOR:g} a), so the "
                "floor holds no chaos and their numbers are the step's effect itself: depth up to "
                f"{_num(float(exact['depth'].max()))} a, distance up to {_num(float(exact['distance'].max()))} a"
            )
    flipped = tests[tests["changed"] > 0] if len(tests) else tests
    if len(flipped):
        sentence += "; outcomes changed by the step or the bed: " + ", ".join(
            f"{r.series} {r.arm} {r.gravity} {'inf' if r.bennu_gamma_s == 0 else 'matched'} {r.changed} of {r.n}"
            for r in flipped.itertuples()
        )
    sentence += f"; {int(done['failed'].sum())} runs failed their audit"
    if len(tests) < len(done):
        untested = done[~done["step_tested"]]
        sentence += (
            f"; {len(untested)} cells of "
            + ", ".join(sorted(set(untested["series"])))
            + " ran at the reference step (dt / dt_ref above "
            f"{STEP_RATIO_MAX:g}: cohesion's kick, not the collision, sets a Bond-matched step) and test nothing"
        )
    if len(missing):
        sentence += "; not computed: " + ", ".join(
            f"{r.series} {r.arm} {r.gravity} {'inf' if r.bennu_gamma_s == 0 else 'matched'}"
            for r in missing.itertuples()
        )
    cover = step_coverage(obs, reference_runs)
    if len(cover):
        bare = cover[~cover["step_tested"]]
        sentence += (
            f". Time step tested (a halved step, at least {MIN_STEP_PAIRS} sound pairs) in "
            f"{int(cover['step_tested'].sum())} of the bundle's {len(cover)} regimes (L, gravity, cohesion, law)"
        )
        if len(bare):
            sentence += "; untested: " + ", ".join(
                f"L {r.L:g} m {r.gravity} {r.cohesion} {r.law} ({r.runs} runs)" for r in bare.itertuples()
            )
    return "\n".join([*lines, "", sentence + "."])
