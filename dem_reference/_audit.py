"""The audit every DEM stage passes before it is evidence: energy, bed integrity, overlaps.

A DEM run is a numerical experiment that can fail without an error: a time step too long
for a contact, a mass that changes at a hand-over, a neighbour list that misses a
collision. Such a run still writes a trajectory and gets an outcome. The audit reads
what every stage records and says whether the run can be counted:

- **energy**: with a fixed floor and conservative gravity, the total mechanical energy of
  an impact (grains and disc; translation, rotation, gravity) can only fall (contact
  damping, friction). It is sampled at every output step; its largest rise over the run
  (`energy_gain`, in units of the disc's kinetic energy at release) must stay below
  `AuditThresholds.energy_gain_max`.
- **contacts**: a disc striking the surface breaks grain contacts near its crater only;
  `contacts_kept` (grain-grain contacts at the end over those at the start) below
  `AuditThresholds.contacts_kept_min` means the bed came apart.
- **overlap**: the largest grain-grain overlap over r_min (`overlap_max`); beyond
  `AuditThresholds.overlap_max_limit` the step misses collisions and the Hertz law leaves
  its small-strain range.
- **lost**: no grain may leave the box.

Driven stages (plate drag, tensile tests) do work on the bed, so their energy may rise:
they are audited on contacts lost to nothing but the drive (not checked), overlaps and
lost grains. Beds are audited on their final state (overlaps from the dump, grains kept,
contacts kept from the parent bed) and their rest record.

Runs exported before the audit existed carry what they recorded: `audit_basis` says which
(`sampled-tangential`, `sampled`, `start-end`, `rest`, `driven`, `none`); a run with no
record at all is `unaudited`, which is not a failure but is not evidence of soundness
either. `sampled` runs (before 22 December 2026) booked the contacts' normal springs but
not their tangential (Mindlin) springs; `sampled-tangential` runs book both.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from drft._errors import ParameterError

__all__ = [
    "AUDIT_COLUMNS",
    "AUDIT_UNITS",
    "TANGENTIAL_BASIS",
    "AuditThresholds",
    "audit_failed",
    "audit_frame",
    "audit_overview",
    "audit_record",
    "contact_energy",
    "energy_gain",
    "grain_contacts",
    "hertz_overlap_bound",
    "judge",
    "release_energy",
]

#: Audit values that are not failures.
PASSING = ("ok", "unaudited")

#: The basis of an impact audited at every output step with every contact spring booked
#: (normal and tangential); `sampled`: the same without the tangential springs.
TANGENTIAL_BASIS = "sampled-tangential"

#: The audit's columns in every exported runs table, in order.
AUDIT_COLUMNS = ("audit", "audit_basis", "energy_gain", "contacts_kept", "overlap_max", "overlap_bound")

#: Units of the audit columns.
AUDIT_UNITS = {
    "audit": "- (ok, unaudited, or the first failed check: lost, energy, contacts, overlap)",
    "audit_basis": "- (sampled-tangential, sampled, start-end, rest, driven, none: what the audit could read)",
    "energy_gain": "- (largest rise of the total mechanical energy / disc kinetic energy at release)",
    "contacts_kept": "- (grain-grain contacts at the end / at the start)",
    "overlap_max": "r_min (largest grain-grain overlap over the smallest grain radius, exact at every output step)",
    "overlap_bound": "r_min (Hertz bound of the largest overlap from the largest grain force, sampled every few steps; not judged)",
}


@dataclass(frozen=True)
class AuditThresholds:
    """Where a DEM stage stops being evidence.

    Attributes:
        energy_gain_max: largest allowed rise of the total mechanical energy, in units of
            the disc's kinetic energy at release [-]. With a fixed floor and conservative
            gravity the energy can only fall; what may rise is the small elastic energy of
            the bed's contacts returned to motion and round-off. 1 % of the disc's energy
            is far above both (sound impacts here rise by < 1e-3) and far below the
            broken L = 2 r_mean Moon cell (+8 release energies).
        contacts_kept_min: least fraction of the grain-grain contacts present at release
            that an impact may keep at its end [-]. A disc hitting the surface breaks
            contacts near its crater: sound impacts here keep 42 % or more (cohesive beds,
            whose bonds the disc tears), the broken cell 7-12 %.
        overlap_max_limit: largest allowed grain-grain overlap over r_min [-]. Hertz
            impacts here reach a few per cent; at 10 % the step misses collisions and the
            law has left its small-strain range.
    """

    energy_gain_max: float = 0.01
    contacts_kept_min: float = 0.25
    overlap_max_limit: float = 0.1

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("energy_gain_max", 0.0, math.inf),
            ("contacts_kept_min", 0.0, 1.0),
            ("overlap_max_limit", 0.0, math.inf),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo < v <= hi):
                raise ParameterError(name, v, f"a number in ({lo}, {hi}]")


def energy_gain(energy: np.ndarray, release_energy: float) -> float:
    """Largest rise of a sampled energy over its run, over `release_energy` [-].

    The rise is measured from the lowest value reached *before* it, so a run that loses
    energy and then gains some back is caught even if it ends below its start.

    Arguments:
        energy: total mechanical energy at every output step [J], in time order.
        release_energy: the disc's kinetic energy at release [J], > 0.

    Returns:
        max over t of (E(t) - min over s <= t of E(s)) / release_energy, >= 0.

    Raises:
        ParameterError: `release_energy` not > 0, or `energy` empty or not finite.
    """
    e = np.asarray(energy, dtype=float).ravel()
    if not (isinstance(release_energy, (int, float)) and release_energy > 0):
        raise ParameterError("release_energy", release_energy, "> 0 J")
    if e.size == 0 or not np.all(np.isfinite(e)):
        raise ParameterError("energy", "empty or non-finite", "a finite energy series [J]")
    return float(np.max(e - np.minimum.accumulate(e)) / release_energy)


def grain_contacts(grains: pd.DataFrame, width: float) -> tuple[set[tuple[int, int]], float]:
    """Grain-grain contacts of a bed snapshot and its largest overlap over r_min.

    Arguments:
        grains: one row per grain with `id`, `radius`, `x`, `y` [m] (a `bed.dump`).
        width: the periodic box width in x [m].

    Returns:
        (the set of touching id pairs (i < j), the largest overlap r_i + r_j - d over the
        smallest radius, 0 when nothing touches).
    """
    pos = np.column_stack([np.mod(grains["x"].to_numpy(), width), grains["y"].to_numpy()])
    r = grains["radius"].to_numpy()
    ids = grains["id"].to_numpy().astype(int)
    n = len(pos)
    # Periodic in x only: the images one width to each side stand beside the grains.
    images = np.concatenate([pos, pos + [width, 0.0], pos - [width, 0.0]])
    tree = cKDTree(images)
    pairs = tree.query_pairs(2 * float(r.max()), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    keep = (i < n) | (j < n)
    i, j = i[keep] % n, j[keep] % n
    d = np.hypot(*(images[pairs[keep, 0]] - images[pairs[keep, 1]]).T)
    overlap = r[i] + r[j] - d
    touch = (overlap > 0) & (i != j)
    found = {(min(a, b), max(a, b)) for a, b in zip(ids[i[touch]], ids[j[touch]], strict=True)}
    worst = float(overlap[touch].max() / r.min()) if np.any(touch) else 0.0
    return found, worst


def judge(
    *,
    basis: str,
    energy_gain: float | None = None,
    contacts_kept: float | None = None,
    overlap_max: float | None = None,
    overlap_bound: float | None = None,
    lost: int = 0,
    check_energy: bool = True,
    check_contacts: bool = True,
    thresholds: AuditThresholds = AuditThresholds(),
) -> dict:
    """The audit columns of one stage from what it recorded (None: not recorded).

    Checks run in the order lost grains, energy, contacts, overlap; `audit` names the
    first that fails, `ok` when all recorded checks pass, `unaudited` when nothing was
    recorded.
    """

    def num(v):
        return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else float(v)

    eg, ck, ov = num(energy_gain), num(contacts_kept), num(overlap_max)
    if lost > 0:
        verdict = "lost"
    elif check_energy and eg is not None and eg > thresholds.energy_gain_max:
        verdict = "energy"
    elif check_contacts and ck is not None and ck < thresholds.contacts_kept_min:
        verdict = "contacts"
    elif ov is not None and ov > thresholds.overlap_max_limit:
        verdict = "overlap"
    elif basis == "none" or (eg is None and ck is None and ov is None and lost == 0 and basis != "rest"):
        verdict = "unaudited"
    else:
        verdict = "ok"
    out = {"audit": verdict, "audit_basis": basis, "energy_gain": eg, "contacts_kept": ck, "overlap_max": ov}
    if overlap_bound is not None:
        # Informational: a bound above the limit is no proof of an overlap above it.
        out["overlap_bound"] = num(overlap_bound)
    return out


def release_energy(row: Mapping) -> float:
    """The disc's kinetic energy at release [J] of a run-table row (`disc_mass` [kg], `u0`,
    `w0` [m/s]; the disc is released without spin)."""
    return 0.5 * float(row["disc_mass"]) * (float(row["u0"]) ** 2 + float(row["w0"]) ** 2)


def _row_audit(row: Mapping, kind: str, thresholds: AuditThresholds) -> dict:
    """The audit of a bundled row that predates the audit, from the columns it has."""
    has = {k for k, v in row.items() if v is not None and not (isinstance(v, float) and math.isnan(v))}
    if kind == "impact":
        if {"energy_start", "energy_dissipated", "disc_mass", "u0", "w0"} <= has:
            gain = max(0.0, -float(row["energy_dissipated"])) / release_energy(row)
            kept = (
                float(row["contacts_end"]) / float(row["contacts_start"])
                if {"contacts_start", "contacts_end"} <= has and float(row["contacts_start"]) > 0
                else None
            )
            return judge(basis="start-end", energy_gain=gain, contacts_kept=kept, thresholds=thresholds)
        return judge(basis="none", thresholds=thresholds)
    if kind == "bed":
        if "at_rest" in has:
            return judge(basis="rest", thresholds=thresholds)
        return judge(basis="none", thresholds=thresholds)
    return judge(basis="none", thresholds=thresholds)


def audit_record(audit: Mapping) -> dict:
    """A stage record's audit as it is judged now.

    Stages finished before the exact overlap existed (17 December 2026) recorded the Hertz
    bound under `overlap_max`; it is moved to `overlap_bound` (not judged) and the verdict
    re-derived from the rest of the record.
    """
    rec = dict(audit)
    if rec.get("audit_basis") in ("sampled", TANGENTIAL_BASIS, "driven") and "overlap_bound" not in rec:
        bound = rec.pop("overlap_max", None)
        driven = rec["audit_basis"] == "driven"
        rec = judge(
            basis=rec["audit_basis"],
            energy_gain=rec.get("energy_gain"),
            contacts_kept=rec.get("contacts_kept"),
            overlap_bound=bound,
            check_energy=not driven,
            check_contacts=not driven,
        )
    return rec


def audit_frame(df: pd.DataFrame, kind: str, thresholds: AuditThresholds = AuditThresholds()) -> pd.DataFrame:
    """`df` with the audit columns, filled from what each row recorded where it has none.

    Rows that already carry an `audit` keep it; the others are audited from their
    columns: impacts with `energy_start`, `energy_dissipated` and the contact counts on a
    `start-end` basis (the energy at release and at the end: a net gain is caught, a
    transient one is not), beds with a rest record on its basis, everything else
    `unaudited`.

    Arguments:
        df: a runs table (`impact_runs`, `map_runs`, `arm_runs`, `plate_runs`,
            `tensile_runs`, `arm_plate_runs`) or a bed table.
        kind: `impact`, `bed`, `plate` or `tensile`.

    Raises:
        ParameterError: `kind` unknown.
    """
    if kind not in ("impact", "bed", "plate", "tensile"):
        raise ParameterError("kind", kind, "impact, bed, plate or tensile")
    out = df.copy()
    rows = []
    for rec in out.to_dict("records"):
        done = rec.get("audit")
        if isinstance(done, str) and done:
            rows.append({k: rec.get(k) for k in AUDIT_COLUMNS})
        else:
            rows.append(_row_audit(rec, kind, thresholds))
    audit = pd.DataFrame(rows, columns=list(AUDIT_COLUMNS), index=out.index)
    for col in AUDIT_COLUMNS:
        out[col] = audit[col]
    return out


def audit_failed(frame: pd.DataFrame) -> pd.Series:
    """True for the rows whose audit failed (`audit` present and not `ok` or `unaudited`).

    A table without an `audit` column predates the audit: nothing in it is marked failed.
    """
    if "audit" not in frame.columns:
        return pd.Series(False, index=frame.index)
    return ~frame["audit"].fillna("unaudited").isin(PASSING)


def hertz_overlap_bound(force_max: float, e_star: float, r_min: float, r_max: float, gamma_s: float) -> float:
    """An upper bound of the largest grain-grain overlap from the largest contact force,
    over r_min [-].

    A Hertz-DMT contact of effective radius R carries F = (4/3) E* R^(1/2) delta^(3/2) -
    4 pi gamma_s R. The elastic part of any pair's force is at most `force_max` plus the
    largest pull-off (R = r_max / 2), and a given elastic force overlaps most at the
    smallest R (r_min / 2): the overlap of every pair is at most
    (3 (F_max + 4 pi gamma_s r_max / 2) / (4 E* (r_min / 2)^(1/2)))^(2/3).

    Arguments:
        force_max: the largest normal force between two grains over the run [N].
        e_star: effective modulus of two grains [Pa].
        r_min, r_max: smallest and largest grain radius [m].
        gamma_s: surface energy density [J/m^2].
    """
    elastic = max(0.0, float(force_max)) + 4.0 * math.pi * gamma_s * 0.5 * r_max
    delta = (3.0 * elastic / (4.0 * e_star * math.sqrt(0.5 * r_min))) ** (2.0 / 3.0)
    return delta / r_min


def contact_energy(
    path,
    radii: Mapping[int, float],
    e_star: float,
    gamma_s: float,
    overlaps: dict[int, float] | None = None,
    impactor: Collection[int] | None = None,
    g_eff: float | None = None,
    impactor_gamma_s: float | None = None,
) -> dict[int, float]:
    """The energy held in the contacts of each snapshot of a LAMMPS local dump [J].

    Per touching pair (overlap delta = r_i + r_j - d > 0, effective radius R), the Hertz
    energy (8/15) E* R^(1/2) delta^(5/2) and the DMT term -4 pi gamma_s R delta, whose
    derivatives are paper Eq. 1's elastic and cohesive forces; and, where the dump has a
    fifth column (the tangential force magnitude F_t, `pair/local p4`) and `g_eff` is
    given, the Mindlin spring's F_t^2 / (2 k_t) with k_t = 8 G_eff a, a = (R delta)^(1/2).
    F_t includes the tangential damping force, so that term is exact only where the
    contact is not slipping fast; it is what makes the total smooth: in a cohesive Earth
    bed the tangential springs hold up to a third of the disc's release energy, and
    without them the sampled total jitters by 1-2 % of it (measured on a Bo = 4.68e-5
    impact: largest rise 0.023 without, 0.0015 with). The floor's contacts are left out:
    the frozen bottom layer keeps the moving grains off the floor.

    Arguments:
        path: a `dump local` (or `write_dump local`) file with columns id_i, id_j,
            distance [m], optionally the normal force [N] and F_t [N]; one block per
            timestep.
        radii: grain and disc radius by atom id [m].
        e_star: effective modulus of two grains [Pa].
        gamma_s: surface energy density [J/m^2].
        g_eff: the grains' `GrainMaterial.tangential_modulus` [Pa]; None leaves the
            tangential springs out.

        overlaps: if given, filled with timestep -> the largest overlap of two atoms that
            are both grains (ids in `radii` other than the impactor's) [m].
        impactor: the impactor's atom ids (a rigid clump's members); None: the largest
            id in `radii`, the disc.
        impactor_gamma_s: the surface energy density of the impactor-grain pairs [J/m^2];
            None: `gamma_s` (0 for the cohesionless-impactor control, whose deck gives
            those pairs Hertz without adhesion: booking DMT on them would show a spurious
            rise as the disc leaves the bed).

    Returns:
        timestep -> energy [J].
    """
    out: dict[int, float] = {}
    ids = np.array(sorted(radii))
    rad = np.zeros(int(ids.max()) + 1)
    rad[ids] = [radii[i] for i in ids]
    lines = Path(path).read_text().splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("ITEM: TIMESTEP"):
            step = int(lines[k + 1])
            n = int(lines[k + 3])
            start = k + 9  # TIMESTEP, NUMBER OF ENTRIES, BOX BOUNDS (3 lines), ENTRIES
            rows = lines[start : start + n]
            k = start + n
            if not rows:
                out[step] = 0.0
                if overlaps is not None:
                    overlaps[step] = 0.0
                continue
            a = np.array([r.split() for r in rows], dtype=float)
            i, j, d = a[:, 0].astype(int), a[:, 1].astype(int), a[:, 2]
            ri, rj = rad[i], rad[j]
            delta = ri + rj - d
            touch = delta > 0
            r_eff = ri[touch] * rj[touch] / (ri[touch] + rj[touch])
            dl = delta[touch]
            body = np.array([int(ids.max())] if impactor is None else sorted(impactor))
            grain = ~np.isin(i[touch], body) & ~np.isin(j[touch], body)
            gamma = np.where(grain, gamma_s, gamma_s if impactor_gamma_s is None else impactor_gamma_s)
            u = (8.0 / 15.0) * e_star * np.sqrt(r_eff) * dl**2.5 - 4.0 * math.pi * gamma * r_eff * dl
            if g_eff is not None and a.shape[1] >= 5:
                u = u + a[touch, 4] ** 2 / (16.0 * g_eff * np.sqrt(r_eff * dl))
            # `newton off` lists a pair on both processors' sides at most once each:
            # count each (i, j) once.
            key = np.minimum(i[touch], j[touch]) * (len(rad) + 1) + np.maximum(i[touch], j[touch])
            _, first = np.unique(key, return_index=True)
            out[step] = float(u[first].sum())
            if overlaps is not None:
                overlaps[step] = float(dl[grain].max()) if np.any(grain) else 0.0
        else:
            k += 1
    return out


def _deck_counts(df: pd.DataFrame) -> str:
    if "deck" not in df:
        return f"unrecorded {len(df)}"
    decks = pd.to_numeric(df["deck"], errors="coerce")
    parts = [f"deck {int(k)} {v}" for k, v in decks.value_counts().sort_index().items()]
    if decks.isna().any():
        parts.append(f"unrecorded {int(decks.isna().sum())}")
    return ", ".join(parts)


def audit_overview(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per runs table: how many runs passed, were not audited or failed, on what
    basis, and the worst values among the runs that count.

    Arguments:
        tables: name -> runs table (e.g. `load_reference(...)`'s `impact_runs`, `map_runs`,
            `arm_runs`, `plate_runs`, `tensile_runs`, `arm_plate_runs`).

    Returns:
        Columns `table`, `runs`, `ok`, `unaudited`, `failed`, `basis` (counts of
        `audit_basis`, as text), `decks` (runs per deck version, as text: `deck 5 144`;
        `unrecorded` for rows without a `deck` column), `energy_gain_max` [disc release energies],
        `contacts_kept_min` [-], `overlap_max` [r_min] (over the runs not failed; null when
        none recorded it).
    """
    rows = []
    for name, df in tables.items():
        if df is None or not len(df):
            continue
        df = audit_frame(df, "impact") if "audit" not in df else df
        bad = audit_failed(df)
        sound = df[~bad]

        def worst(col, fn, frame=sound):
            v = (
                pd.to_numeric(frame[col], errors="coerce").dropna()
                if col in frame
                else pd.Series(dtype=float)
            )
            return float(fn(v)) if len(v) else None

        rows.append(
            {
                "table": name,
                "runs": int(len(df)),
                "ok": int((df["audit"] == "ok").sum()),
                "unaudited": int((df["audit"] == "unaudited").sum()),
                "failed": int(bad.sum()),
                "basis": ", ".join(f"{k} {v}" for k, v in df["audit_basis"].value_counts().items()),
                "decks": _deck_counts(df),
                "energy_gain_max": worst("energy_gain", np.max),
                "contacts_kept_min": worst("contacts_kept", np.min),
                "overlap_max": worst("overlap_max", np.max),
            }
        )
    return pd.DataFrame(rows)
