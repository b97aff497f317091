"""Held-out skill: how far DRFT can be trusted where no DEM was run.

DRFT is fitted on a training part of the bundled DEM impacts (`analysis.calibration`,
ensembles of impacts per cell) and scored on the rest, in three hold-outs:

- `locations`: the other release points of every cell (map cells: 0.3 and 0.8 of the
  bed width train, 0.55 is held out; arms: every other one of the eight points);
- `cells`: the other (Froude number, angle) cells of the DEM maps (a checkerboard);
- `moon-from-earth`: every Moon impact predicted from an Earth fit, the Froude/Bond
  scaling claim itself.

Each row of `skill_table` scores one model on one part (`split`: train / held-out) at
one DEM Bond number: the fraction of impacts whose DEM outcome DRFT gives, the rms
distance between the DRFT centre and the DEM ensemble-mean centre over the first
`SKILL_WINDOW` after contact, and the fraction of that time DRFT lies in the ensemble's
95 % band; beside them the ceiling a deterministic model can reach on those impacts
(each cell's majority outcome) and the DEM's own reproducibility.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

import drft

from . import calibration as cal
from .tables import PROB_OUTCOMES

__all__ = [
    "SKILL_COLUMNS",
    "SKILL_UNITS",
    "FIT_COLUMNS",
    "FIT_UNITS",
    "HOLDOUTS",
    "SKILL_WINDOW",
    "FIT_ITERATIONS",
    "skill_members",
    "holdout_mask",
    "paper_coefficients",
    "predict",
    "score",
    "fit_models",
    "fit_dem",
    "skill_table",
    "skill_study",
    "REPRODUCE_MODELS",
    "write_skill",
    "skill_section",
    "PROB_COLUMNS",
    "PROB_UNITS",
    "draw_coefficients",
    "prob_map",
]

#: Time after contact [sqrt(a/g)] over which `rms_a` and `band_coverage` are measured.
SKILL_WINDOW = 2.0

#: Two-sided 95 % normal quantile: the DEM band is the ensemble mean +- this many standard
#: deviations of its members (x and z separately).
BAND_Z = 1.959963984540054

HOLDOUTS = ("locations", "cells", "moon-from-earth")

#: Levenberg-Marquardt iterations of each fit (a fit stops as soon as it converges): the
#: paper's groups converge in about 35 on the bundle, the deep-weak form's five in 70-110 at
#: Bo = inf (its k_alpha and k_weak trade along a ridge: a disc in motion feels only
#: k_alpha exp(-k_weak |v|)). Written k_lam (1 + q d), the deep-drag form's k_lam and q
#: traded the same way (only k_lam q was determined); k_lam + k_deep d makes each a group.
FIT_ITERATIONS = 250

#: The arms whose impacts are skill targets: the main series' Earth member and the paper's
#: Moon (A4: the paper's E, damping and gravity protocol), at both of its Bond numbers.
SKILL_ARMS = ("earth", "A4")

SKILL_COLUMNS = [
    "holdout",
    "split",
    "model",
    "bond_dem",
    "n_impacts",
    "outcome_agreement",
    "rms_a",
    "band_coverage",
    "ceiling",
    "dem_reproducibility",
    "reproducibility",
]

SKILL_UNITS = {
    "holdout": "- (what is held out: locations, cells, moon-from-earth)",
    "split": "- (train: impacts the fit saw; held-out: the rest)",
    "model": "- (paper: the paper's default coefficients; fit: calibrated on the train split; "
    "pull-off, surface-rise, deep-drag, weak-static: the model forms, calibrated alike; deep-weak: "
    "deep-drag and weak-static together; deep-drag-static, deep-weak-static: those with the paper's k_alpha; "
    "deep-pull: deep-drag at Bo = inf with pull-off in cohesive beds)",
    "bond_dem": "- (DEM Bond number rho g a^2 / gamma_s; inf when cohesionless)",
    "n_impacts": "- (DEM impacts scored)",
    "outcome_agreement": "- (fraction of impacts whose DEM outcome DRFT gives)",
    "rms_a": "a (rms distance DRFT centre - DEM ensemble-mean centre, first 2 sqrt(a/g) after contact)",
    "band_coverage": "- (fraction of that time the DRFT centre is in the DEM ensemble's 95 % band)",
    "ceiling": "- (agreement of each cell's majority outcome: the best a deterministic model can do)",
    "dem_reproducibility": "- (fraction of DEM impact pairs with equal outcomes, see reproducibility)",
    "reproducibility": "- (pairs compared: location vs location in a cell, or earth vs moon at one release point)",
}

FIT_COLUMNS = [
    "holdout",
    "model",
    "bond_dem",
    "converged",
    "iterations",
    "k_alpha",
    "k_alpha_err",
    "k_lam",
    "k_lam_err",
    "k_coh",
    "k_coh_err",
    "k_pull",
    "k_pull_err",
    "k_rise",
    "k_rise_err",
    "k_deep",
    "k_deep_err",
    "k_weak",
    "k_weak_err",
    "rms",
    "n_ensembles",
    "n_impacts",
    "ensembles",
]

FIT_UNITS = {
    "holdout": "- (the hold-out whose train split was fitted)",
    "model": "- (fit: k_alpha, k_lam free at Bo = inf; k_coh free at finite Bo; a model form adds its group)",
    "bond_dem": "- (DEM Bond number; inf when cohesionless)",
    "converged": "- (False: the fit stopped unconverged and its numbers are not reported)",
    "iterations": "- (Levenberg-Marquardt iterations)",
    "k_alpha": "- (zeta / (pi rho_imp g_E))",
    "k_alpha_err": "- (standard error, Jacobian covariance)",
    "k_lam": "- (lambda rho_c / (pi rho_imp))",
    "k_lam_err": "- (standard error, Jacobian covariance)",
    "k_coh": "- (c / (pi rho_imp g a))",
    "k_coh_err": "- (standard error, Jacobian covariance; 0 when held fixed)",
    "k_pull": "- (pull-off stress / (pi rho_imp g a); models pull-off, deep-pull, NaN for the others)",
    "k_pull_err": "- (standard error, Jacobian covariance; 0 when held fixed)",
    "k_rise": "- (chi, free-surface rise per depth and |v|^2 / (2 g a); model surface-rise, NaN for the others)",
    "k_rise_err": "- (standard error, Jacobian covariance; 0 when held fixed)",
    "k_deep": "- (lambda_d rho_c / (pi rho_imp), inertial group gained per depth / a; models deep-drag, "
    "deep-drag-static, deep-weak, deep-weak-static, deep-pull, NaN for the others)",
    "k_deep_err": "- (standard error, Jacobian covariance; 0 when held fixed)",
    "k_weak": "- (b, rate weakening of the quasi-static traction, exp(-b |v| / sqrt(g a)); models "
    "weak-static, deep-weak, deep-weak-static, NaN for the others)",
    "k_weak_err": "- (standard error, Jacobian covariance; 0 when held fixed)",
    "rms": "a (objective's rms residual per coordinate)",
    "n_ensembles": "- (cells fitted)",
    "n_impacts": "- (DEM impacts fitted)",
    "ensembles": "- (the fitted ensembles, ';'-separated)",
}


def skill_members(ref: dict) -> pd.DataFrame:
    """The DEM impacts skill is measured on (`calibration.dem_members` rows): the bundled
    maps (source `map`) and the arms' main series, Earth and the paper's Moon
    (`SKILL_ARMS`, source `arms main`); impacts whose audit failed are left out.

    Raises:
        drft.ParameterError: the reference has no map and no arms impacts.
    """
    parts = []
    runs = ref.get("map_runs", pd.DataFrame())
    if len(runs):
        parts.append(cal.dem_members(runs, ref["map_trajectories"], source="map"))
    arms = ref.get("arm_runs", pd.DataFrame())
    if len(arms):
        main = arms[(arms["series"] == "main") & arms["arm"].isin(SKILL_ARMS)]
        if len(main):
            parts.append(cal.dem_members(main, ref["arm_trajectories"], source="arms main"))
    parts = [p for p in parts if len(p)]
    if not parts:
        raise drft.ParameterError("ref", "no map or arms impacts", "a DEM reference with maps or arms")
    return cal.cells(pd.concat(parts, ignore_index=True))


def holdout_mask(members: pd.DataFrame, holdout: str) -> np.ndarray:
    """Which impacts are held out (True) in `holdout` (`HOLDOUTS`), fixed by the design.

    Raises:
        drft.ParameterError: an unknown hold-out.
    """
    if holdout not in HOLDOUTS:
        raise drft.ParameterError("holdout", holdout, f"one of {HOLDOUTS}")
    out = np.zeros(len(members), dtype=bool)
    if holdout == "moon-from-earth":
        return (members["gravity"] != "earth").to_numpy()
    for _, grp in members.groupby("source", sort=False):
        if holdout == "locations":
            locs = sorted(grp["location"].unique())
            # Every other release point; with three points the middle one.
            odd = {loc for i, loc in enumerate(locs) if i % 2 == 1}
            out[grp.index.to_numpy()] = grp["location"].isin(odd).to_numpy()
        else:
            frs = {f: i for i, f in enumerate(sorted(grp["froude_key"].unique()))}
            angs = {a: i for i, a in enumerate(sorted(grp["angle_deg"].unique()))}
            parity = [
                (frs[f] + angs[a]) % 2 for f, a in zip(grp["froude_key"], grp["angle_deg"], strict=True)
            ]
            out[grp.index.to_numpy()] = np.asarray(parity) == 1
    return out


def paper_coefficients(bond_dem: float) -> drft.Coefficients:
    """The paper's default groups at a DEM Bond number: the default medium, cohesion the
    paper's tensile fit at that Bond number (`compare.drft_cohesion`, Bond-scaled, so
    k_coh is one number at every gravity)."""
    from .compare import drft_cohesion

    g = drft.EARTH_GRAVITY
    return drft.coefficients(drft.Impactor(), drft.Medium(cohesion=drft_cohesion(bond_dem, g)), g)


def _targets(members: pd.DataFrame, t_split: float, horizon: float) -> cal.EnsembleTargets:
    return cal.ensemble_targets(members, t_split=t_split, horizon=horizon)


@eqx.filter_jit
def _positions_jit(log_k, targets, forms):
    return cal.positions(log_k, targets, settings=cal.ENSEMBLE_SETTINGS, forms=forms)


#: Rows every prediction batch is padded to (one compilation for every set of cells).
_BATCH = 32


def _positions(log_k, targets, forms=()):
    return _positions_jit(log_k, cal._anonymous(targets), tuple(forms))


def predict(targets: cal.EnsembleTargets, k: drft.Coefficients) -> tuple[np.ndarray, np.ndarray]:
    """DRFT for each ensemble at groups `k`: the outcome of the full run from contact
    (the drft solver and classifier, `drft.simulate_batch`) and the centre positions on
    the targets' grid [a] (`calibration.positions`).

    Returns:
        (outcomes (E,), positions (E, N, 2)).
    """
    e = len(targets.names)
    y0 = np.asarray(targets.y0)
    pad = (-e) % _BATCH
    y0 = np.concatenate([y0, np.repeat(y0[:1], pad, axis=0)])
    # Every group of k (the model forms' too), one row per ensemble and padding.
    kk = jax.tree_util.tree_map(lambda q: np.full(e + pad, float(q)), k)
    batch = drft.simulate_batch(y0, kk, stop_when_decided=True, samples=False, chunk=_BATCH)
    status = [drft.STATUS[int(s)] for s in batch.status]
    outcomes = np.array(
        [drft.classify_observed(batch.obs[i], status[i], batch.final[i]) for i in range(e)], dtype=object
    )
    names = ("k_alpha", "k_lam", "k_coh", *k.forms)
    with np.errstate(divide="ignore"):
        log_k = jnp.log(jnp.array([float(getattr(k, n)) for n in names]))
    return outcomes, np.asarray(_positions(log_k, targets, k.forms))


def _pair_agreement(members: pd.DataFrame, by: Sequence[str]) -> tuple[float, int]:
    """Fraction of pairs of impacts within groups `by` whose outcomes agree, and the pairs."""
    same = pairs = 0
    for _, grp in members.groupby(list(by), sort=False):
        outs = list(grp["outcome"])
        for i in range(len(outs)):
            for j in range(i + 1, len(outs)):
                pairs += 1
                same += outs[i] == outs[j]
    return (same / pairs if pairs else float("nan")), pairs


def score(
    members: pd.DataFrame,
    targets: cal.EnsembleTargets,
    outcomes: np.ndarray,
    xz: np.ndarray,
    *,
    all_members: pd.DataFrame | None = None,
    earth_vs_moon: bool = False,
) -> dict:
    """Skill of one prediction (`predict` on `targets`, built from `members`).

    Arguments:
        members: the scored impacts (`skill_members` rows).
        targets: their ensembles on a grid from contact to `SKILL_WINDOW`.
        outcomes, xz: `predict`'s outcomes and positions for `targets`.
        all_members: every impact (for the Earth twins of Moon impacts); default `members`.
        earth_vs_moon: report the DEM's reproducibility as Earth against Moon at the same
            release point and cell (else location against location within a cell).

    Returns:
        n_impacts, outcome_agreement, rms_a [a], band_coverage, ceiling,
        dem_reproducibility and reproducibility (its kind), as in `SKILL_UNITS`.
    """
    by_id = {rid: i for i, ids in enumerate(targets.run_ids) for rid in ids}
    pred = np.array([outcomes[by_id[r]] for r in members["run_id"]], dtype=object)
    agree = float(np.mean(pred == members["outcome"].to_numpy(dtype=object)))
    ceiling = sum(grp["outcome"].value_counts().iloc[0] for _, grp in members.groupby(list(cal.CELL))) / len(
        members
    )
    mem = np.asarray(targets.members)
    valid = np.isfinite(mem[..., 0])
    n_have = valid.sum(axis=1)  # (E, N)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.nanmean(np.where(valid[..., None], mem, np.nan), axis=1)
        sd = np.nanstd(np.where(valid[..., None], mem, np.nan), axis=1, ddof=1)
    have = n_have >= 1
    d2 = np.sum((xz - mean) ** 2, axis=-1)
    rms = float(np.sqrt(np.mean(d2[have]))) if np.any(have) else float("nan")
    band = n_have >= 2
    inside = np.all(np.abs(xz - mean) <= BAND_Z * sd, axis=-1)
    coverage = float(np.mean(inside[band])) if np.any(band) else float("nan")
    if earth_vs_moon:
        pool = members if all_members is None else all_members
        twins = pool[pool["run_id"].isin(members["run_id"]) | (pool["gravity"] == "earth")]
        keyed = twins[
            twins.set_index(["source", *cal.CELL, "location"]).index.isin(
                members.set_index(["source", *cal.CELL, "location"]).index
            )
        ]
        repro, _ = _pair_agreement(keyed, ["source", *cal.CELL, "location"])
        kind = "earth vs moon"
    else:
        repro, _ = _pair_agreement(members, ["source", *cal.CELL, "gravity"])
        kind = "location vs location"
    return {
        "n_impacts": len(members),
        "outcome_agreement": agree,
        "rms_a": rms,
        "band_coverage": coverage,
        "ceiling": float(ceiling),
        "dem_reproducibility": repro,
        "reproducibility": kind,
    }


def fit_models(
    train: pd.DataFrame,
    *,
    t_split: dict[float, float],
    pad: dict[float, tuple[int, int]] | None = None,
    horizon: float = cal.FIT_HORIZON,
    max_iterations: int = FIT_ITERATIONS,
    tol: float = 1e-5,
    log: Callable[[str], None] = print,
    model: str = "fit",
    base: dict | None = None,
) -> list[dict]:
    """The calibrated model on a training set, one fit per DEM Bond number.

    At Bo = inf k_alpha and k_lam are fitted with k_coh = 0; at a finite Bo only k_coh,
    with k_alpha and k_lam from the cohesionless fit (the grains' friction is the same;
    cohesion adds one group), starting from the paper's cohesion at that Bo. A model form
    (`model`, a key of `MODEL_FORMS`) adds its group where it acts: the pull-off stress
    k_pull beside k_coh at a finite Bo (it is 0 in a cohesionless bed); the surface rise
    k_rise, the drag's depth slope k_deep or the bearing's rate weakening k_weak beside
    k_alpha and k_lam at Bo = inf (then kept at the finite Bo); `MODEL_HELD` names paper groups a model keeps at the paper's value.

    `pad`: per Bond number, the (ensembles, members) the targets are padded to
    (`calibration.pad_targets`: fits of one size share one compilation). `base`: a
    converged Bo = inf fit of this model to reuse instead of fitting it again.

    Returns:
        One dict per Bond number: `calibrate`'s result plus bond_dem, n_ensembles,
        n_impacts, `ensembles` (the fitted cells, ';'-separated) and `model`.

    Raises:
        drft.ParameterError: an unknown `model`.
    """
    if model not in MODEL_FORMS:
        raise drft.ParameterError("model", model, f"one of {tuple(MODEL_FORMS)}")
    form = MODEL_FORMS[model]
    fits = []
    for bo in sorted(train["bond_dem"].unique(), key=lambda b: (math.isfinite(b), b)):
        part = train[train["bond_dem"] == bo]
        tg = _targets(part, t_split[bo], horizon)
        fit_tg = cal.pad_targets(tg, *pad[bo]) if pad and bo in pad else tg
        p = paper_coefficients(bo)
        if math.isinf(bo):
            if base is not None and base.get("model") == model and base["converged"]:
                fits.append(base)
                continue
            # No cohesion, so no pull-off: k_pull is held at 0 here.
            forms = {n: (0.0 if n == "k_pull" else v) for n, v in form.items()}
            k0 = drft.Coefficients(p.k_alpha, p.k_lam, p.k_coh, **forms)
            fixed = ("k_coh", *(n for n in forms if n == "k_pull"), *MODEL_HELD.get(model, ()))
        else:
            if base is None or not base["converged"]:
                log(f"  Bo {bo:.3g}: no converged cohesionless fit to start from; not fitted")
                continue
            # The start of k_pull is a multiple of the paper's cohesion at this Bo.
            forms = {n: (v * float(p.k_coh) if n == "k_pull" else base[n]) for n, v in form.items()}
            k0 = drft.Coefficients(base["k_alpha"], base["k_lam"], float(p.k_coh), **forms)
            fixed = ("k_alpha", "k_lam", *(n for n in forms if n != "k_pull"))
        log(f"  fitting {model} Bo {bo:.3g}: {len(tg.names)} ensembles, {len(part)} impacts")
        f = cal.calibrate(
            fit_tg, k0, fixed=fixed, max_iterations=max_iterations, tol=tol, settings=cal.ENSEMBLE_SETTINGS
        )
        f |= {
            "bond_dem": float(bo),
            "n_ensembles": len(tg.names),
            "n_impacts": len(part),
            "ensembles": ";".join(tg.names),
            "model": model,
        }
        if math.isinf(bo):
            base = f
        fits.append(f)
    return fits


#: The calibrated models of the skill table (`model` column): `fit`, the paper's three
#: groups; each model form with the start of the group it adds (`drft.Medium.pull_off`:
#: k_pull a multiple of the paper's k_coh; `drft.Medium.surface_rise`: chi;
#: `drft.Medium.drag_depth`: k_deep, about the paper's k_lam doubled two radii down;
#: `drft.Medium.static_weakening`: b, the bearing e-folded at |v| = sqrt(g a)).
MODEL_FORMS = {
    "fit": {},
    "pull-off": {"k_pull": 1.0},
    "surface-rise": {"k_rise": 0.5},
    "deep-drag": {"k_deep": 0.1},
    "deep-drag-static": {"k_deep": 0.1},
    "weak-static": {"k_weak": 1.0},
    "deep-weak": {"k_deep": 0.1, "k_weak": 1.0},
    "deep-weak-static": {"k_deep": 0.1, "k_weak": 1.0},
    # The two forms that each beat the paper where they act: the depth slope at Bo = inf
    # (k_pull held at 0 there), the pull-off stress in the cohesive cells.
    "deep-pull": {"k_deep": 0.1, "k_pull": 1.0},
}

#: Paper groups a model holds at the paper's value. `deep-drag-static`: the quasi-static
#: stiffness k_alpha, the bearing of a disc at rest, which the plate-drag data fix
#: independently of impacts; fitted freely beside q (the bundle's locations train split) it
#: falls 150-fold, the fits' 3 sqrt(a/g) never seeing the disc at rest, which then comes to
#: rest buried, 2 a deeper than the paper's.
#: `deep-weak-static`: the same bearing at rest, weakened in motion by k_weak; with k_alpha
#: free (deep-weak) the two trade along a ridge (log correlation 0.998 on the locations
#: train split: a moving disc feels only k_alpha exp(-k_weak |v|)), which holding the
#: static bearing at its plate-drag value removes.
MODEL_HELD = {"deep-drag-static": ("k_alpha",), "deep-weak-static": ("k_alpha",)}

#: The form groups that act only in a cohesive bed (their model reuses `fit`'s Bo = inf fit).
_COHESIVE_GROUPS = ("k_pull",)


def _fit_rows(hold: str, fits: list[dict]) -> list[dict]:
    """`fit_models` results as `FIT_COLUMNS` rows; an unconverged fit keeps no numbers."""
    out = []
    for f in fits:
        row = {"holdout": hold, "model": f.get("model", "fit")} | {
            c: f.get(c, np.nan) for c in FIT_COLUMNS if c not in ("holdout", "model")
        }
        if not f["converged"]:
            row |= {n: np.nan for n in FIT_COLUMNS if n.startswith("k_") or n == "rms"}
        out.append(row)
    return out


def fit_dem(
    ref: dict,
    *,
    holdout: str | None = None,
    max_iterations: int = FIT_ITERATIONS,
    log: Callable[[str], None] = print,
) -> pd.DataFrame:
    """DRFT calibrated on the bundled DEM ensembles (`skill_members`), one row per DEM Bond
    number (`FIT_COLUMNS`; `holdout` `none` when every impact is fitted).

    Arguments:
        ref: `dem_reference.load_reference(...)`.
        holdout: fit only the train split of this hold-out (`HOLDOUTS`); None: all impacts.
        max_iterations: of each fit, >= 1.

    Raises:
        drft.ParameterError: unknown hold-out; no DEM impacts; `max_iterations` < 1.
    """
    members = skill_members(ref)
    if holdout is not None:
        members = members[~holdout_mask(members, holdout)]
    t_split = {
        bo: cal.divergence_time(ref["impact_runs"], ref["impact_trajectories"], bo)
        for bo in members["bond_dem"].unique()
    }
    fits = fit_models(members, t_split=t_split, max_iterations=max_iterations, log=log)
    return pd.DataFrame(_fit_rows(holdout or "none", fits), columns=FIT_COLUMNS)


def skill_table(
    ref: dict,
    *,
    holdouts: Sequence[str] = HOLDOUTS,
    members: pd.DataFrame | None = None,
    max_iterations: int = FIT_ITERATIONS,
    n_draws: int = 32,
    models: Sequence[str] = ("fit",),
    log: Callable[[str], None] = print,
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """`drft_skill.csv` and its fits: every hold-out, the paper's default and the calibrated
    model, scored on the train and the held-out impacts at each DEM Bond number.

    Arguments:
        ref: `dem_reference.load_reference(...)` (maps, arms and the null control).
        holdouts: among `HOLDOUTS`.
        members: the impacts (default `skill_members(ref)`; a test passes fewer).
        max_iterations: of each fit.

        n_draws: parameter draws of the probabilistic maps (0: none).
        models: the calibrated models (keys of `MODEL_FORMS`: `fit` and the model forms),
            each fitted on the train split and scored like `fit`.

    Returns:
        (skill, fits, prob): tables with `SKILL_COLUMNS`, `FIT_COLUMNS` and `PROB_COLUMNS`
        (outcome probabilities of every held-out cell: the paper's and the fitted groups,
        and `n_draws` draws from the fit's covariance, `prob_map`; no draws for a fit with a group
        the data do not identify, `MAX_LOG_SD`). A fit that did not
        converge keeps its row in `fits` (converged False, no coefficients) and its model
        is not scored.
    """
    members = skill_members(ref) if members is None else members.reset_index(drop=True)
    t_split = {
        bo: cal.divergence_time(ref["impact_runs"], ref["impact_trajectories"], bo)
        for bo in members["bond_dem"].unique()
    }
    sizes = {
        bo: (len(c := cal.cells(grp).groupby(list(cal.CELL))), int(c.size().max()))
        for bo, grp in members.groupby("bond_dem")
    }
    rows, fit_rows, probs = [], [], []
    for hold in holdouts:
        mask = holdout_mask(members, hold)
        log(f"skill: hold out {hold} ({int(mask.sum())} of {len(members)} impacts)")
        train = members[~mask]
        paper = {bo: paper_coefficients(bo) for bo in members["bond_dem"].unique()}
        fitted, fit_dicts, base = {}, {}, None
        for name in models:
            # A model form that only acts in cohesive beds reuses `fit`'s Bo = inf fit.
            reuse = base if set(MODEL_FORMS.get(name, {})) <= set(_COHESIVE_GROUPS) else None
            if reuse is not None:
                reuse = reuse | {"model": name}
            fits = fit_models(
                train,
                t_split=t_split,
                pad=sizes,
                max_iterations=max_iterations,
                log=log,
                model=name,
                base=reuse,
            )
            fit_rows += _fit_rows(hold, fits)
            for f in fits:
                if math.isinf(f["bond_dem"]) and name == "fit":
                    base = f
                if f["converged"]:
                    forms = {n: f[n] for n in f["groups"][3:]}
                    fitted[name, f["bond_dem"]] = drft.Coefficients(
                        f["k_alpha"], f["k_lam"], f["k_coh"], **forms
                    )
                    fit_dicts[name, f["bond_dem"]] = f
        for split, part in (("train", train), ("held-out", members[mask])):
            for bo, grp in part.groupby("bond_dem", sort=True):
                tg = _targets(grp, t_split[bo], SKILL_WINDOW)
                for name, k in (("paper", paper[bo]), *((m, fitted.get((m, bo))) for m in models)):
                    if k is None:
                        continue
                    outs, xz = predict(tg, k)
                    s = score(
                        grp,
                        tg,
                        outs,
                        xz,
                        all_members=members,
                        earth_vs_moon=hold == "moon-from-earth" and split == "held-out",
                    )
                    rows.append({"holdout": hold, "split": split, "model": name, "bond_dem": float(bo)} | s)
                if split == "held-out" and n_draws:
                    log(f"  probabilities: {hold} held-out Bo {bo:.3g}")
                    probs.append(prob_map(grp, paper[bo], holdout=hold, model="paper"))
                    for m in models:
                        if (m, bo) in fit_dicts:
                            probs.append(prob_map(grp, fitted[m, bo], holdout=hold, model=m))
                            try:
                                draws = draw_coefficients(fit_dicts[m, bo], n_draws, seed=0)
                            except drft.ParameterError as exc:
                                log(f"  {hold} {m} Bo {bo:.3g}: no draws ({exc})")
                                continue
                            probs.append(prob_map(grp, draws, holdout=hold, model=f"{m}-draws"))
    prob = pd.concat(probs, ignore_index=True) if probs else pd.DataFrame(columns=PROB_COLUMNS)
    return (
        pd.DataFrame(rows, columns=SKILL_COLUMNS),
        pd.DataFrame(fit_rows, columns=FIT_COLUMNS),
        prob,
    )


PROB_COLUMNS = [
    "holdout",
    "model",
    "froude",
    "angle_deg",
    "bond_dem",
    "n_dem",
    "n_draws",
    *(f"p_{o}" for o in PROB_OUTCOMES),
    *(f"f_{o}" for o in PROB_OUTCOMES),
    "brier",
]

PROB_UNITS = {
    "holdout": "- (the hold-out whose held-out cells are scored)",
    "model": "- (paper, fit: one trajectory per cell; fit-draws: groups drawn from the fit's covariance)",
    "froude": "- (v / sqrt(g a))",
    "angle_deg": "deg",
    "bond_dem": "- (DEM Bond number; inf when cohesionless)",
    "n_dem": "- (DEM impacts in the cell)",
    "n_draws": "- (DRFT parameter draws)",
    **{f"p_{o}": f"- (DRFT probability of {o})" for o in PROB_OUTCOMES},
    **{f"f_{o}": f"- (DEM fraction of {o})" for o in PROB_OUTCOMES},
    "brier": "- (sum over outcomes of (p - f)^2; 0 is perfect, 2 the worst)",
}


#: The largest log standard deviation of a fitted group whose draws mean something (a
#: factor of 100 at one sigma). Beyond it the data do not identify the group (a ridge
#: such as k_alpha against k_weak, or a cohesion fitted to 0): its draws would span
#: decades, overflow, and score a spread the fit never resolved.
MAX_LOG_SD = math.log(100.0)


def draw_coefficients(fit: dict, n: int, *, seed: int = 0) -> drft.Coefficients:
    """`n` groups drawn from a fit's uncertainty: log k normal with the fit's `cov_log`
    (`calibration.calibrate`), centred on the fitted k; fixed entries stay as fitted.

    Raises:
        drft.ParameterError: n not an integer >= 1; the fit has no finite covariance, or
            a group's log standard deviation above `MAX_LOG_SD` (not identified).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise drft.ParameterError("n", n, "an integer >= 1")
    names = tuple(fit.get("groups", ("k_alpha", "k_lam", "k_coh")))
    cov = np.asarray(fit.get("cov_log", np.full((len(names),) * 2, np.nan)), dtype=float)
    if not np.all(np.isfinite(cov)):
        raise drft.ParameterError("fit", "no finite cov_log", "a converged calibrate() result")
    sd = np.sqrt(np.diag(cov))
    if np.any(sd > MAX_LOG_SD):
        i = int(np.argmax(sd))
        raise drft.ParameterError(
            "fit",
            f"log standard deviation of {names[i]} {sd[i]:.3g}",
            f"<= {MAX_LOG_SD:.3g} (a factor of 100 at one sigma) for every group: this one is not identified",
        )
    k = np.array([fit[nm] for nm in names], dtype=float)
    rng = np.random.default_rng(seed)
    z = rng.multivariate_normal(np.zeros(len(names)), cov, size=n, method="eigh")
    draws = k[None] * np.exp(z)
    # The model forms' groups (after the paper's three) are drawn alike.
    return drft.Coefficients(
        *(draws[:, i] for i in range(3)), **{nm: draws[:, 3 + i] for i, nm in enumerate(names[3:])}
    )


def prob_map(members: pd.DataFrame, k: drft.Coefficients, *, holdout: str, model: str) -> pd.DataFrame:
    """Outcome probabilities per cell over parameter draws, against the DEM's fractions.

    Every draw of `k` (arrays of shape (D,), or scalars: one draw) runs every cell of
    `members` (one vmapped batch, `drft.simulate_batch`, from the cell's state at contact);
    `brier` is the multi-category Brier score sum_o (p_o - f_o)^2 of the cell.

    Returns:
        One row per cell (`PROB_COLUMNS`).
    """
    tg = cal.ensemble_targets(members, t_split=0.0, horizon=2 * cal.FIT_SPACING)
    flat = jax.tree_util.tree_map(lambda q: np.atleast_1d(np.asarray(q, dtype=float)), k)
    d = max(len(q) for q in jax.tree_util.tree_leaves(flat))
    e = len(tg.names)
    y0 = np.repeat(np.asarray(tg.y0), d, axis=0)
    kk = jax.tree_util.tree_map(lambda q: np.tile(np.broadcast_to(q, (d,)), e), flat)
    batch = drft.simulate_batch(y0, kk, stop_when_decided=True, samples=False, chunk=_BATCH)
    outs = np.array(
        [
            drft.classify_observed(batch.obs[i], drft.STATUS[int(batch.status[i])], batch.final[i])
            for i in range(len(y0))
        ],
        dtype=object,
    ).reshape(e, d)
    by_id = {rid: i for i, ids in enumerate(tg.run_ids) for rid in ids}
    cell_of = np.array([by_id[r] for r in members["run_id"]])
    rows = []
    for i in range(e):
        dem_out = members["outcome"].to_numpy(dtype=object)[cell_of == i]
        first = members[cell_of == i].iloc[0]
        p = {o: float(np.mean(outs[i] == o)) for o in PROB_OUTCOMES}
        f = {o: float(np.mean(dem_out == o)) for o in PROB_OUTCOMES}
        rows.append(
            {
                "holdout": holdout,
                "model": model,
                "froude": float(first["froude"]),
                "angle_deg": float(first["angle_deg"]),
                "bond_dem": float(first["bond_dem"]),
                "n_dem": len(dem_out),
                "n_draws": d,
            }
            | {f"p_{o}": p[o] for o in PROB_OUTCOMES}
            | {f"f_{o}": f[o] for o in PROB_OUTCOMES}
            | {"brier": sum((p[o] - f[o]) ** 2 for o in PROB_OUTCOMES)}
        )
    return pd.DataFrame(rows, columns=PROB_COLUMNS)


#: The calibrated models `drft reproduce` scores: the paper's groups refitted, and the
#: model that earns its place by held-out skill: the depth slope of the drag (what beats
#: the paper on every Bo = inf hold-out; the rate weakening beside it adds nothing) with the pull-off stress (the
#: only one that brings the cohesive cells' rms near 0.5 a); docs/model.md has the table.
#: A form costs about 5 minutes over the three hold-outs on 2 cores.
REPRODUCE_MODELS = ("fit", "deep-pull")


def skill_study(ref: dict, *, quick: bool = False, log: Callable[[str], None] = print) -> tuple:
    """`drft reproduce`'s hook: `skill_table(ref, models=REPRODUCE_MODELS)` (three tables), or
    () when `quick` or when the reference bundles neither maps nor arms (nothing to hold out)."""
    if quick or not (len(ref.get("map_runs", ())) or len(ref.get("arm_runs", ()))):
        return ()
    return skill_table(ref, models=REPRODUCE_MODELS, log=log)


def write_skill(skill: pd.DataFrame, fits: pd.DataFrame, prob: pd.DataFrame, out: Path) -> list[Path]:
    """`drft_skill.csv`, `drft_skill_fits.csv` and `drft_prob.csv` (with `.units.json`
    sidecars) in `out`."""
    from ._io import transaction, write_csv

    with transaction():
        return [
            write_csv(Path(out) / "drft_skill.csv", skill, SKILL_UNITS),
            write_csv(Path(out) / "drft_skill_fits.csv", fits, FIT_UNITS),
            write_csv(Path(out) / "drft_prob.csv", prob, PROB_UNITS),
        ]


def _fmt(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.2f}"


def skill_section(study, out: Path, fmt: str = "png") -> list[str]:
    """The report's held-out skill section: writes `drft_skill.csv` and `drft_skill_fits.csv`
    and `drft_prob.csv` (from `study.skill`, what `skill_table` returns) and returns its Markdown lines
    (none when the study has no skill table: quick, or no maps or arms bundled)."""
    from .report import md_table as _md_table

    pair = getattr(study, "skill", None)
    if not pair:
        return []
    skill, fits, prob = pair
    write_skill(skill, fits, prob, out)
    brier = (
        prob.groupby(["holdout", "model"], sort=False)["brier"].mean().reset_index() if len(prob) else prob
    )
    held = skill[(skill["split"] == "held-out") & np.isinf(skill["bond_dem"].astype(float))]
    lines = []
    for _, r in held.iterrows():
        lines.append(
            f"{r['holdout']} {r['model']}: agreement {_fmt(r['outcome_agreement'])} "
            f"(ceiling {_fmt(r['ceiling'])}), rms {_fmt(r['rms_a'])} a"
        )
    bad = fits[~fits["converged"].astype(bool)] if len(fits) else fits
    return [
        "",
        "### Held-out skill: how far DRFT can be trusted",
        "",
        "DRFT calibrated on ensembles of DEM impacts (`analysis.calibration`: every impact of a cell, the "
        "release points and gravities pooled, compared impact by impact up to the time the null control's "
        "twins part and through the ensemble mean after it) and scored on impacts the fit did not see: other "
        "release points (`locations`), other (Fr, angle) cells of the maps (`cells`, a checkerboard) and the "
        "Moon from an Earth fit (`moon-from-earth`). `outcome_agreement`: fraction of impacts whose DEM "
        f"outcome DRFT gives; `rms_a` [a]: DRFT centre against the DEM ensemble mean over the first "
        f"{SKILL_WINDOW:g} sqrt(a/g) after contact; `band_coverage`: fraction of that time inside the "
        "ensemble's 95 % band (mean +- 1.96 sd, cells with two or more impacts); `ceiling`: each cell's "
        "majority outcome (the best any deterministic model can do); `dem_reproducibility`: the DEM against "
        "itself (`drft_skill.csv`):",
        "",
        _md_table(skill),
        "",
        "Held out at Bo = inf: " + "; ".join(lines) + "." if lines else "",
        "",
        "Models scored: "
        + ", ".join(sorted(set(skill["model"]), key=list(("paper", *MODEL_FORMS)).index))
        + ". The model forms' own held-out skill (one row per form, split and hold-out, the ceiling "
        "beside it) is `drft fit dem --forms " + " ".join(MODEL_FORMS) + " --out DIR`, which writes "
        "these three tables for every form; `drft reproduce` scores "
        + " and ".join(REPRODUCE_MODELS)
        + " (`analysis.skill.REPRODUCE_MODELS`: the refit and the form that earns its place held out).",
        "",
        "The fits (`drft_skill_fits.csv`; each names its ensembles, standard errors from the Jacobian "
        "covariance"
        + (f"; {len(bad)} fits did not converge and are not reported" if len(bad) else "")
        + "):",
        "",
        _md_table(fits.drop(columns=["ensembles"])) if len(fits) else "(no fit)",
        "",
        "Probabilistic maps of the held-out cells (`drft_prob.csv`): outcome probabilities over "
        "parameter draws from the fit's covariance (`fit-draws`) against the DEM's fractions, by the "
        "multi-category Brier score (mean over cells; the paper's and the fitted groups give one "
        "outcome per cell):",
        "",
        _md_table(brier) if len(brier) else "(no probabilities)",
    ]
