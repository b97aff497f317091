"""Why the DEM does not collapse: statistics of the arms experiment (`drft dem arms`).

Every arm (`dem_reference.ARMS`) runs the same release points at Earth and at another
gravity from the same bed, so each impact has a twin: the paired difference
d = X(g) - X(Earth) of a scaled observable X is the arm's between-gravity effect, and the
spread of X across release points at one gravity is the scatter it must beat.

- `arm_observables`: per impact, the depth-aware outcome and scaled observables.
- `cell_summary`: per cell (arm, gravity, Bond case), means with 95 % t intervals and
  outcome fractions with Wilson intervals.
- `paired_differences`: per arm, the mean paired difference with its 95 % interval, a
  paired t test and an exact sign-flip test, against the Earth spread.
- `factorial_anova`: the 2 x 2 design (E, eta_n0) = (scaled, paper) of arms A0, A1, A2,
  A12: a two-way analysis of variance of the paired differences, so the report can say
  which factor carries the non-collapse and how sure it is.
- `arms_verdict`: the plain statements drawn from those tables.
- `null_divergence`: how fast the null control's twins part (round-off grown by the
  dynamics), the floor under every between-gravity claim.

Every table is per series (`dem_reference.ARM_PLANS`: the main bed and its replications);
pairs never cross series, and `POOLS` tests the two bed seeds together.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd

# The classifier's outcomes ("unresolved": the run ended undecided).
from drft import OUTCOMES

#: Scaled observables of one impact, with their units (table column -> unit).
OBSERVABLES = {
    "depth": "a (deepest point of the disc's bottom below the surface)",
    "exit_speed": "sqrt(g a) (disc speed at the end of the run)",
    "runout": "a (x travelled after first contact)",
    "contact_fraction": "- (fraction of the time after first contact spent touching grains)",
}

#: Diagnostics, scaled (column -> unit).
DIAGNOSTICS = {
    "bonds_broken": "- (grain-grain contacts at release absent at the end)",
    "bonds_formed": "- (grain-grain contacts at the end absent at release)",
    "force_peak": "m_disc g (largest contact force on the disc over every step)",
    "overlap_bound": "r_mean (Hertz overlap of one disc-grain contact carrying the peak force: an upper bound)",
    "dissipated": "- (mechanical energy lost over the run / disc kinetic energy at release)",
    "bed_ke": "m g r_mean (bed kinetic energy per grain before the impact)",
}

#: The 2 x 2 design: arm -> (paper E, paper eta_n0).
FACTORIAL = {"A0": (False, False), "A1": (True, False), "A2": (False, True), "A12": (True, True)}


def arm_observables(runs: pd.DataFrame, traj: pd.DataFrame) -> pd.DataFrame:
    """Per impact of the arms export: outcome and scaled observables (`OBSERVABLES`,
    `DIAGNOSTICS`), with `series` (the bed: `main`, or a replication such as `seed2`,
    `L2r`), `arm`, `gravity`, `bennu_gamma_s` [J/m^2], `location` [-].

    The Earth member shared by every arm has `arm` "earth". Trajectory rows are the DEM's
    fixed output interval (0.01 sqrt(a/g)); the contact fraction counts an interval as in
    contact when any step of it touched grains.
    """
    from dem_reference import impact_outcome

    if runs.empty:
        return pd.DataFrame()
    by_run = dict(tuple(traj.groupby("run_id")))
    rows = []
    for _, r in runs.iterrows():
        t = by_run[r["run_id"]]
        a, g = float(r["radius"]), float(r["g"])
        z, x = t["z"].to_numpy(), t["x"].to_numpy()
        tt = t["t"].to_numpy()
        touching = t["contacts"].to_numpy() > 0
        first = np.flatnonzero(touching)
        if len(first):
            k = first[0]
            dt = np.diff(tt[k:])
            frac = float(np.sum(dt * touching[k + 1 :]) / max(tt[-1] - tt[k], 1e-300))
            runout = float(x[-1] - x[k]) / a
        else:
            frac, runout = 0.0, math.nan
        m_disc = float(r["disc_mass"])
        r_mean = float(r["r_mean_over_a"]) * a
        # At release: the DEM keeps the paper's 2 cm free fall, 20 % more than (1/2) m v^2 here.
        ke_disc = 0.5 * m_disc * (float(r["u0"]) ** 2 + float(r["w0"]) ** 2)
        rows.append(
            {
                "run_id": r["run_id"],
                "series": r.get("series", "main"),
                "arm": r["arm"],
                "gravity": r["gravity"],
                "bennu_gamma_s": float(r["bennu_gamma_s"]),
                "location": float(r["location"]),
                "outcome": impact_outcome(t, a, g),
                "depth": float(max(0.0, np.max(a - z))) / a,
                "exit_speed": float(math.hypot(t["u"].iloc[-1], t["w"].iloc[-1])) / math.sqrt(g * a),
                "runout": runout,
                "contact_fraction": frac,
                "bonds_broken": int(r["contacts_broken"]),
                "bonds_formed": int(r["contacts_formed"]),
                "force_peak": float(r["disc_force_peak"]) / (m_disc * g),
                "overlap_bound": _hertz_overlap(
                    float(r["disc_force_peak"]), float(r["youngs_modulus"]), a, r_mean
                )
                / r_mean,
                "dissipated": float(r["energy_dissipated"]) / ke_disc,
                "bed_ke": float(r["bed_ke_ratio"]),
                "bed_at_rest": bool(r["bed_at_rest"]),
                "pi_e": float(r["pi_e"]),
                "pi_eta": float(r["pi_eta"]),
            }
        )
    return pd.DataFrame(rows)


def _hertz_overlap(force: float, youngs_modulus: float, a: float, r: float) -> float:
    """Overlap [m] of one Hertz contact between the disc (radius a) and a grain of radius
    r that carries `force` [N]: F = (4/3) E* sqrt(R) delta^(3/2), E* = E / (2 (1 - nu^2))."""
    from drft._presets import PAPER_MATERIAL

    e_star = youngs_modulus / (2 * (1 - PAPER_MATERIAL.poisson**2))
    r_eff = a * r / (a + r)
    return (3 * force / (4 * e_star * math.sqrt(r_eff))) ** (2 / 3)


def t_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided `level` Student-t interval of `values` (NaN dropped)."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    m = float(v.mean())
    if len(v) < 2:
        return m, math.nan, math.nan
    h = float(stats.t.ppf(0.5 + level / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return m, m - h, m + h


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n."""
    from scipy import stats

    if n == 0:
        return math.nan, math.nan
    zq = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    centre = (p + zq**2 / (2 * n)) / (1 + zq**2 / n)
    half = zq * math.sqrt(p * (1 - p) / n + zq**2 / (4 * n**2)) / (1 + zq**2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def cell_summary(obs: pd.DataFrame) -> pd.DataFrame:
    """Per cell (series, arm, gravity, bennu_gamma_s): n, mean and 95 % interval of every
    observable and diagnostic, and outcome fractions with Wilson intervals."""
    rows = []
    for (series, arm, gravity, gb), c in _with_series(obs).groupby(CELL, sort=False):
        row = {"series": series, "arm": arm, "gravity": gravity, "bennu_gamma_s": gb, "n": len(c)}
        for col in (*OBSERVABLES, *DIAGNOSTICS):
            m, lo, hi = t_interval(c[col].to_numpy())
            row |= {col: m, f"{col}_lo": lo, f"{col}_hi": hi}
        for o in OUTCOMES:
            k = int((c["outcome"] == o).sum())
            lo, hi = wilson_interval(k, len(c))
            row |= {f"frac_{o}": k / len(c), f"frac_{o}_lo": lo, f"frac_{o}_hi": hi}
        row["beds_at_rest"] = float(c["bed_at_rest"].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def _sign_flip_p(d: np.ndarray) -> float:
    """Exact two-sided sign-flip (paired permutation) p-value of mean(d) = 0."""
    d = d[np.isfinite(d)]
    n = len(d)
    if n == 0:
        return math.nan
    observed = abs(d.mean())
    if n <= 16:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=n)))
    else:  # more than 65,536 patterns: a fixed random sample of them
        signs = np.random.default_rng(0).choice((1.0, -1.0), size=(65536, n))
    means = np.abs((signs * d).mean(axis=1))
    return float(np.mean(means >= observed - 1e-12 * max(observed, 1e-300)))


def _pairs(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Each non-Earth impact with its Earth twin (same series, Bond case and release
    point); with `pool`, also the pairs of several series under one name (a cell is pooled
    only where every pooled series has it)."""
    obs = _with_series(obs)
    earth = obs[obs["arm"] == "earth"]
    other = obs[obs["arm"] != "earth"]
    pairs = other.merge(earth, on=["series", "bennu_gamma_s", "location"], suffixes=("", "_earth"))
    pooled = []
    for name, members in (pool or {}).items():
        sel = pairs[pairs["series"].isin(members)]
        for _, c in sel.groupby(["arm", "gravity", "bennu_gamma_s"], sort=False):
            if set(c["series"]) == set(members):
                pooled.append(c.assign(series=name))
    return pd.concat([pairs, *pooled], ignore_index=True) if pooled else pairs


#: The series of `dem_reference.ARM_PLANS` (and the pool), in words.
SERIES_TEXT = {
    "main": "main bed",
    "seed2": "second bed seed",
    "L2r": "L = 2 r_mean",
    "Eramp": "paper's E reached in 20 steps",
    "main+seed2": "both seeds pooled",
}


def _with_series(df: pd.DataFrame) -> pd.DataFrame:
    # Tables from before the replications have one series, the main bed.
    return df if "series" in df.columns else df.assign(series="main")


#: Cells of the experiment: (series, arm, gravity, Bennu gamma_s).
CELL = ["series", "arm", "gravity", "bennu_gamma_s"]

#: Replications pooled for the paired tests: the two bed seeds at L = 1 m.
POOLS = {"main+seed2": ("main", "seed2")}


def paired_differences(obs: pd.DataFrame, pool: dict[str, tuple[str, ...]] | None = None) -> pd.DataFrame:
    """Per series, arm, gravity, Bond case and observable: the mean paired difference
    d = X(g) - X(Earth) with its 95 % t interval, the paired t-test and exact sign-flip
    p-values, the Earth spread (sample standard deviation across release points) and
    their ratio; for the outcome, the fraction of release points whose outcome changed
    (Wilson interval). `pool` (default `POOLS`): series whose pairs are also tested
    together, under the pool's name (more pairs, the bed-to-bed scatter included)."""
    from scipy import stats

    pairs = _pairs(obs, POOLS if pool is None else pool)
    rows = []
    for (series, arm, gravity, gb), c in pairs.groupby(CELL, sort=False):
        for col in OBSERVABLES:
            d = (c[col] - c[f"{col}_earth"]).to_numpy(dtype=float)
            d = d[np.isfinite(d)]
            m, lo, hi = t_interval(d)
            earth_sd = (
                float(np.nanstd(c[f"{col}_earth"].to_numpy(dtype=float), ddof=1)) if len(c) > 1 else math.nan
            )
            p_t = float(stats.ttest_1samp(d, 0.0).pvalue) if len(d) > 1 and np.ptp(d) > 0 else math.nan
            rows.append(
                {
                    "series": series,
                    "arm": arm,
                    "gravity": gravity,
                    "bennu_gamma_s": gb,
                    "observable": col,
                    "n": int(len(d)),
                    "mean_difference": m,
                    "ci_lo": lo,
                    "ci_hi": hi,
                    "p_t": p_t,
                    "p_sign_flip": _sign_flip_p(d),
                    "earth_spread": earth_sd,
                    "difference_over_spread": abs(m) / earth_sd if earth_sd > 0 else math.nan,
                }
            )
        changed = int((c["outcome"] != c["outcome_earth"]).sum())
        lo, hi = wilson_interval(changed, len(c))
        rows.append(
            {
                "series": series,
                "arm": arm,
                "gravity": gravity,
                "bennu_gamma_s": gb,
                "observable": "outcome_changed",
                "n": int(len(c)),
                "mean_difference": changed / len(c),
                "ci_lo": lo,
                "ci_hi": hi,
                "p_t": math.nan,
                "p_sign_flip": math.nan,
                "earth_spread": math.nan,
                "difference_over_spread": math.nan,
            }
        )
    return pd.DataFrame(rows)


def factorial_anova(obs: pd.DataFrame) -> pd.DataFrame:
    """Two-way ANOVA of the paired differences over the (E, eta_n0) design of arms A0,
    A1, A2, A12, per gravity, Bond case and observable.

    Per series (the main bed, and `Eramp` with E reached in steps). Rows: factor (`E`, `eta`, `E x eta`,
    `residual`), sum of squares, degrees of freedom,
    F, p and partial eta^2. Computed only where all four cells have the same number
    (>= 2) of pairs (a balanced design, so the sums of squares are unique).
    """
    from scipy import stats

    pairs = _pairs(obs, {})
    pairs = pairs[pairs["arm"].isin(FACTORIAL)]
    rows = []
    for (series, gravity, gb), c in pairs.groupby(["series", "gravity", "bennu_gamma_s"], sort=False):
        for col in OBSERVABLES:
            cells = {}
            for arm in FACTORIAL:
                d = (c.loc[c["arm"] == arm, col] - c.loc[c["arm"] == arm, f"{col}_earth"]).to_numpy(float)
                cells[arm] = d[np.isfinite(d)]
            sizes = {len(v) for v in cells.values()}
            if len(sizes) != 1 or sizes.pop() < 2:
                continue
            n = len(cells["A0"])
            y = np.array([[cells["A0"], cells["A2"]], [cells["A1"], cells["A12"]]])  # [E, eta, rep]
            grand = y.mean()
            m_e = y.mean(axis=(1, 2))
            m_eta = y.mean(axis=(0, 2))
            m_cell = y.mean(axis=2)
            ss_e = 2 * n * float(np.sum((m_e - grand) ** 2))
            ss_eta = 2 * n * float(np.sum((m_eta - grand) ** 2))
            ss_int = n * float(np.sum((m_cell - m_e[:, None] - m_eta[None, :] + grand) ** 2))
            ss_res = float(np.sum((y - m_cell[..., None]) ** 2))
            df_res = 4 * (n - 1)
            ms_res = ss_res / df_res
            for name, ss in (("E", ss_e), ("eta", ss_eta), ("E x eta", ss_int)):
                f = ss / ms_res if ms_res > 0 else math.inf
                rows.append(
                    {
                        "series": series,
                        "gravity": gravity,
                        "bennu_gamma_s": gb,
                        "observable": col,
                        "factor": name,
                        "ss": ss,
                        "df": 1,
                        "F": f,
                        "p": float(stats.f.sf(f, 1, df_res)) if math.isfinite(f) else 0.0,
                        "partial_eta2": ss / (ss + ss_res) if ss + ss_res > 0 else math.nan,
                    }
                )
            rows.append(
                {
                    "series": series,
                    "gravity": gravity,
                    "bennu_gamma_s": gb,
                    "observable": col,
                    "factor": "residual",
                    "ss": ss_res,
                    "df": df_res,
                    "F": math.nan,
                    "p": math.nan,
                    "partial_eta2": math.nan,
                }
            )
    return pd.DataFrame(rows)


def arms_verdict(diffs: pd.DataFrame, anova: pd.DataFrame, alpha: float = 0.05) -> list[str]:
    """Plain statements from `paired_differences` and `factorial_anova` (depth and
    run-out are the observables the paper's trajectories show; a difference counts at
    sign-flip p < alpha / 2, Bonferroni over the two)."""
    out = []
    if diffs.empty:
        return ["No arm has both members computed yet."]
    out.append(paper_verdict(diffs, alpha=alpha))
    diffs, anova = _with_series(diffs), _with_series(anova) if len(anova) else anova
    for (series, gravity, gb), c in diffs.groupby(["series", "gravity", "bennu_gamma_s"], sort=False):
        bo = "Bo = inf" if gb == 0 else f"Bennu gamma_s {gb:g} J/m^2 (Bond-matched)"
        bed = "" if series == "main" else f" [{SERIES_TEXT.get(series, series)}]"
        for obs_name in ("depth", "runout"):
            sel = c[c["observable"] == obs_name]
            parts = []
            for _, r in sel.iterrows():
                if r["n"] < 2:
                    parts.append(f"{r['arm']} {r['mean_difference']:+.2f} a (n = {r['n']}, no interval)")
                    continue
                # The same Bonferroni correction over depth and run-out as `paper_verdict`.
                pv = r["p_sign_flip"]
                sig = (
                    "differs"
                    if pv < alpha / 2
                    else f"suggestive, above the corrected {alpha / 2:g}"
                    if pv < alpha
                    else "no detectable difference"
                )
                parts.append(
                    f"{r['arm']} {r['mean_difference']:+.2f} [{r['ci_lo']:+.2f}, {r['ci_hi']:+.2f}] a "
                    f"(n = {r['n']}, p {r['p_sign_flip']:.2g}, {sig})"
                )
            if parts:
                out.append(f"{gravity} vs Earth, {bo}{bed}, {obs_name}: " + "; ".join(parts) + ".")
        changed = c[c["observable"] == "outcome_changed"]
        if len(changed):
            out.append(
                f"{gravity} vs Earth, {bo}{bed}, outcomes changed: "
                + "; ".join(
                    f"{r['arm']} {round(r['mean_difference'] * r['n'])} of {r['n']}"
                    for _, r in changed.iterrows()
                )
                + "."
            )
    if not anova.empty:
        for (series, gravity, gb, obs_name), c in anova.groupby(
            ["series", "gravity", "bennu_gamma_s", "observable"], sort=False
        ):
            if obs_name not in ("depth", "runout"):
                continue
            eff = c[c["factor"] != "residual"]
            sig = eff[eff["p"] < alpha]
            bo = "Bo = inf" if gb == 0 else f"Bennu gamma_s {gb:g}"
            bo += "" if series == "main" else f" [{SERIES_TEXT.get(series, series)}]"
            if sig.empty:
                out.append(
                    f"{gravity}, {bo}, {obs_name}: neither E nor eta_n0 (nor their interaction) carries a "
                    f"detectable part of the between-gravity difference (all p >= {alpha:g})."
                )
            else:
                out.append(
                    f"{gravity}, {bo}, {obs_name}: "
                    + "; ".join(
                        f"{r['factor']} carries it (F {r['F']:.3g}, p {r['p']:.2g}, partial eta^2 {r['partial_eta2']:.2f})"
                        for _, r in sig.iterrows()
                    )
                    + "."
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


def _differs(
    diffs: pd.DataFrame, arm: str, gb: float, gravity: str, alpha: float, series: str = "main"
) -> bool | None:
    """Whether `arm` shows a between-gravity difference in depth or run-out (sign-flip
    p < alpha, Bonferroni over the two) in `series`; None when the cell is missing."""
    diffs = _with_series(diffs)
    c = diffs[
        (diffs["series"] == series)
        & (diffs["arm"] == arm)
        & (diffs["bennu_gamma_s"] == gb)
        & (diffs["gravity"] == gravity)
        & diffs["observable"].isin(["depth", "runout"])
    ]
    if c.empty or c["p_sign_flip"].isna().all():
        return None
    return bool((c["p_sign_flip"] < alpha / 2).any())


def paper_verdict(diffs: pd.DataFrame, gravity: str = "moon", alpha: float = 0.05) -> str:
    """A plain verdict on the paper's explanation ("Bond-scaled DEM trajectories do not
    collapse across gravity because of cohesion"), from the paired differences of the
    paper's arm (A4) and the null arm (A0) with and without cohesion at `gravity`."""
    coh = sorted(g for g in diffs["bennu_gamma_s"].unique() if g > 0)
    if not coh:
        return "No Bond-matched cell yet: the paper's explanation cannot be tested."
    gb = coh[0]
    a4c, a4d = _differs(diffs, "A4", gb, gravity, alpha), _differs(diffs, "A4", 0.0, gravity, alpha)
    a0c = _differs(diffs, "A0", gb, gravity, alpha)
    if a4c is None:
        return f"The paper's arm at the Bond-matched case ({gravity}) is not computed yet: no verdict."
    head = f"Paper's explanation (non-collapse from cohesion), {gravity} against Earth, Bennu gamma_s {gb:g} J/m^2: "
    if not a4c:
        return head + (
            "not supported at this ensemble size: with the paper's own setup the between-gravity "
            "difference in depth and run-out is within the scatter of the release points"
            + (
                ""
                if a4d is None
                else (", as it is without cohesion" if not a4d else ", while without cohesion it is not")
            )
            + "; one impact per gravity (the paper's figure) cannot separate the two."
        )
    if a4d:
        return (
            head
            + "not specific to cohesion: the paper's setup differs between gravities without cohesion too."
        )
    if a0c is None:
        return (
            head
            + "the paper's setup differs only with cohesion; the null arm at that Bond number is not computed yet."
        )
    if a0c:
        return (
            head
            + "cohesion with every other group scaled (the null arm) already differs: chaos or a hidden dimensional constant."
        )
    return head + (
        "supported in part: the paper's setup differs with cohesion and not without, but the null arm at "
        "the same Bond number collapses, so the cause is cohesion acting through the groups the paper does "
        "not scale (Pi_E, Pi_eta, the preparation), not cohesion as such."
    )


def arms_figure(diffs: pd.DataFrame, *, observable: str = "depth", ax=None):
    """Mean paired difference X(g) - X(Earth) per arm with its 95 % interval, one colour
    per Bond case; the shaded band is +-1 Earth spread. Returns the figure."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 3.6))
    else:
        fig = ax.figure
    sel = diffs[diffs["observable"] == observable]
    cases = sorted(sel["bennu_gamma_s"].unique())

    def label(r) -> str:
        return f"{r.arm} {r.gravity}" + ("" if r.series == "main" else f" ({r.series})")

    labels = list(dict.fromkeys(label(r) for r in sel.itertuples()))
    xpos = {lab: i for i, lab in enumerate(labels)}
    for j, gb in enumerate(cases):
        c = sel[sel["bennu_gamma_s"] == gb]
        x = np.array([xpos[label(r)] for r in c.itertuples()]) + (j - (len(cases) - 1) / 2) * 0.2
        y = c["mean_difference"].to_numpy()
        err = np.vstack([y - c["ci_lo"].to_numpy(), c["ci_hi"].to_numpy() - y])
        name = "Bo = inf" if gb == 0 else f"Bond-matched (Bennu gamma_s {gb:g} J/m^2)"
        ax.errorbar(x, y, yerr=err, fmt="o", capsize=3, label=name)
        spread = float(np.nanmedian(c["earth_spread"]))
        if np.isfinite(spread):
            ax.axhspan(-spread, spread, alpha=0.08, color=f"C{j}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right")
    ax.set_ylabel(f"{observable}(g) - {observable}(Earth) [{OBSERVABLES[observable].split(' ')[0]}]")
    ax.set_title("Between-gravity difference per arm (95 % interval; band: Earth spread)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def null_divergence(
    runs: pd.DataFrame, traj: pd.DataFrame, thresholds: tuple[float, ...] = (1e-6, 1e-2)
) -> pd.DataFrame:
    """How fast the null control's twins part: per A0 pair (series, gravity, Bond case,
    release point), the largest scaled separation max(|dz|, |d(x - x0)|) / a over the run
    and the time tau = t / sqrt(a/g) from release at which it first exceeds each threshold
    (NaN: never). The twins run the same scaled equations (`dem_similarity.md`), so their
    separation is round-off grown by the granular dynamics; it bounds how far one impact
    can be compared with another at all. Both members write rows at the same scaled times
    (0.01 sqrt(a/g)), so the crossing is resolved to that interval."""
    runs = _with_series(runs)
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
    mean, 95 % t interval, min and max over the release points (a run that ended early
    holds its last value, the disc at rest or gone)."""
    grid = np.linspace(0.0, tau_max, n)
    by_run = dict(tuple(traj.groupby("run_id")))
    runs = _with_series(runs)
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
            for ti, (x, z) in zip(tr.t, tr.state[:, :2], strict=True):
                rows.append(
                    {
                        "coefficients": name,
                        "gravity": gravity,
                        "bennu_gamma_s": gb,
                        "tau": float(ti / tu),
                        "x_a": float((x - tr.state[0, 0]) / a),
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
        bo = "Bo = inf" if gb == 0 else f"Bennu gamma_s {gb:g} J/m^2"
        ax.set_title(f"{gravity}, {bo}", fontsize=9)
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
    bundled arms export (`ref["arm_runs"]`, `ref["arm_trajectories"]`): observables, cell
    summaries, paired differences, the factorial analysis, the verdict, the DEM bands and
    DRFT three ways (paper default; alpha, lambda from the plate series of `plate_fits`
    in the Earth bed, key "earth, gamma_s = 0 J/m^2", and in the A4 Moon bed, key
    "moon (A4 bed), gamma_s = 0 J/m^2", each fit with its `bed_id`; the per-gravity
    gradient calibration of `calibration` at Bo = inf).
    Empty dict when nothing is bundled."""
    import drft

    runs, traj = ref.get("arm_runs", pd.DataFrame()), ref.get("arm_trajectories", pd.DataFrame())
    if runs.empty:
        return {}
    obs = arm_observables(runs, traj)
    cells = cell_summary(obs)
    diffs = paired_differences(obs)
    anova = factorial_anova(obs)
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
        for _, r in calibration[np.isinf(calibration["bond_dem"])].iterrows():
            if r["fit"] in drft.GRAVITY:
                calibrated[(r["fit"], 0.0)] = drft.Medium(lam=float(r["lambda"]), zeta=float(r["zeta_earth"]))
    series = runs["series"] if "series" in runs.columns else pd.Series("main", index=runs.index)
    sel = runs[runs["arm"].isin(["earth", "A4"]) & (series == "main")]
    model = drft_three_ways(sel, plate_media=media, calibrated=calibrated)
    return {
        "obs": obs,
        "cells": cells,
        "diffs": diffs,
        "anova": anova,
        "verdict": arms_verdict(diffs, anova) + divergence_verdict(divergence),
        "divergence": divergence,
        "bands": bands,
        "model": model,
        "plate_media": media,
        "beds": ref.get("arm_beds", pd.DataFrame()),
        "missing": ref.get("arm_provenance", {}).get("missing", []),
    }
