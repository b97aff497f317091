"""The deck lines a DEM stage's audit needs, and the readers of the files they write.

A closed run (an impact) records the grain contacts and the mechanical energy at release,
the energy at every output step and the largest grain-grain force; a driven run (plate
drag, tensile pull) records the contacts and the largest force only. `_audit` judges what
these readers return.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import _decks as D
from ._audit import TANGENTIAL_BASIS, contact_energy, energy_gain, hertz_overlap_bound, judge
from ._params import (
    BedSpec,
    Numerics,
)


def _energy_vars(g: float, rigid: Rigid | None = None) -> list[str]:
    if rigid is None:
        return [
            f"variable mech_atom atom v_ke_atom+mass*{D.fmt(g)}*y",
            "compute mech moving reduce sum v_mech_atom",
        ]
    # A rigid clump's members move with the body: their per-atom energies (disc inertia
    # about each member) are not the body's, whose mass and inertia `fix rigid` takes from
    # its infile. The grains are summed per atom, the body by `ke/rigid`, `erotate/rigid`
    # and its weight at its centre of mass.
    return [
        f"variable mech_atom atom v_ke_atom+mass*{D.fmt(g)}*y",
        "compute mechg mobile reduce sum v_mech_atom",
        f"compute kerig {rigid.group} ke/rigid {rigid.fix}",
        f"compute erotrig {rigid.group} erotate/rigid {rigid.fix}",
        f"variable mech equal c_mechg+c_kerig+c_erotrig+{D.fmt(rigid.mass * g)}*xcm({rigid.group},y)",
    ]


@dataclass(frozen=True)
class Rigid:
    """A rigid impactor in a deck: its group, its `fix rigid` and its mass [kg]."""

    group: str
    fix: str
    mass: float

    @property
    def energy(self) -> str:
        return "v_mech"


def _mech(rigid: Rigid | None) -> str:
    """The deck's name of the total mechanical energy."""
    return "c_mech" if rigid is None else rigid.energy


def _audit_stride(numerics: Numerics) -> int:
    # A collision lasts at least `steps_per_collision` steps: five samples of the largest
    # grain force per collision catch its peak to within a few per cent.
    return max(1, int(numerics.steps_per_collision // 10))


#: The pair lists an audit dumps (ids, distance, normal force and tangential force
#: magnitude, `p4` of `pair granular`, of every pair in the cutoff) and the largest
#: grain-grain force it samples (ids of the computes the lines below read).
_PAIR_COMPUTES = (
    "compute pdist all pair/local dist force p4",
    "compute pids all property/local patom1 patom2",
)


_GRAIN_FORCE = (
    "group grains type 1",
    "compute gforce grains pair/local force",
    "compute gfmax grains reduce max c_gforce inputs local",
    "variable gfmax equal c_gfmax",
)


def _contacts_dump(name: str) -> str:
    return (
        f"write_dump all local {name} c_pids[1] c_pids[2] c_pdist[1] c_pdist[2] c_pdist[3] "
        "modify format float %.17g"
    )


def _audit_before(
    g: float, every: int, stride: int, rigid: Rigid | None = None, *, resume: bool = False
) -> list[str]:
    """Deck lines before a closed run (an impact): what its audit reads.

    The grain-grain contact list and the total mechanical energy of everything that moves
    at release (`contacts_start.txt`, `energy_start.txt`, with the atom count), the same
    energy at every output step (`energy.txt`), and the largest grain-grain normal force
    every `stride` steps (its maximum bounds the overlaps, `hertz_overlap_bound`).
    `rigid`: the impactor is a rigid clump (its energy is the body's, `_energy_vars`).
    `resume=True`: the lines of a run continued from a checkpoint (`read_restart`): the
    same computes and outputs, the outputs appended to the files the run before wrote
    (trimmed to the checkpoint's step by `_audit_trim`), no second record at release.
    """
    mech = _mech(rigid)
    start = [
        "run 0 post no",
        _contacts_dump("contacts_start.txt"),
        f'print "$({mech}:%.17g) $(count(all))" file energy_start.txt screen no',
    ]
    mode = "append" if resume else "file"
    return [
        *_PAIR_COMPUTES,
        *_energy_vars(g, rigid),
        *_GRAIN_FORCE,
        *([] if resume else start),
        f"fix energy all ave/time {every} 1 {every} {mech} {mode} energy.txt format ' %.17g'",
        # Every pair within the cutoff with its distance and tangential force, at the same
        # steps: the elastic, cohesive and tangential-spring energy held in the contacts
        # (`contact_energy`), which the motion trades with the mechanical energy while the
        # disc loads the bed. Without the tangential spring, a cohesive Earth bed's total
        # jitters by 1-2 % of the disc's energy between samples (0.35 of it is stored there).
        f"dump pairs all local {every} pairs.dump c_pids[1] c_pids[2] c_pdist[1] c_pdist[2] c_pdist[3]",
        "dump_modify pairs format float %.17g" + (" append yes" if resume else ""),
        f"fix gfmaxv all vector {stride} v_gfmax",
    ]


def _running_max(prior: float | None, vector: str = "gfmaxv") -> str:
    """The deck's expression of the largest value a `fix vector` (`vector`) sampled over
    the whole run: its own samples and, in a run continued from a checkpoint, the largest
    before it (`prior`, read from `_CHECKPOINT_MAXIMA`). The audit's is the largest
    grain-grain force [N] (`gfmaxv`)."""
    own = f"max(f_{vector})"
    return own if prior is None else f"ternary({own}>{D.fmt(prior)},{own},{D.fmt(prior)})"


#: Written at each checkpoint step of a checkpointed impact: the step and the running
#: maxima (`_running_max`) a run resumed there starts from.
_CHECKPOINT_MAXIMA = "ck_maxima.txt"


def _audit_checkpoint(
    checkpoint: int, vectors: tuple[str, ...] = ("gfmaxv",), priors: tuple[float, ...] | None = None
) -> list[str]:
    """Deck line of a checkpointed closed run: the running maxima of `vectors` (the audit's
    largest grain force first) at each checkpoint step, a multiple of every vector's
    sampling interval (so each has a sample there)."""
    values = " ".join(
        f"$({_running_max(None if priors is None else priors[k], v)}:%.17g)" for k, v in enumerate(vectors)
    )
    return [f'fix ckmax all print {checkpoint} "$(step) {values}" append {_CHECKPOINT_MAXIMA} screen no']


def _audit_after(rigid: Rigid | None = None, prior: float | None = None) -> list[str]:
    return [
        _contacts_dump("contacts_end.txt"),
        f'print "$({_mech(rigid)}:%.17g) $({_running_max(prior)}:%.17g) $(count(all))" file audit_end.txt screen no',
    ]


def _trim_table(path: Path, last: float) -> None:
    """Keep a LAMMPS table (`fix print`, `fix ave/time`: a step first on every data row,
    `#` comments) whole and in step order up to step `last`: its header, then the data rows
    whose step is at most `last` and above every row before it (a run resumed at a step
    writes that step again; the first sample is kept)."""
    if not path.exists():
        return
    out, top = [], -1
    for line in path.read_text().splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            if top < 0:
                out.append(line)
            continue
        step = int(float(words[0]))
        if top < step <= last:
            out.append(line)
            top = step
    _replace_text(path, "".join(f"{ln}\n" for ln in out))


def _replace_text(path: Path, text: str) -> None:
    """Write `path` whole or not at all (a temporary file renamed over it): a process
    stopped while trimming its outputs leaves them as they were, never half written."""
    tmp = path.with_name(f".{path.name}.trim")
    tmp.write_text(text)
    os.replace(tmp, path)


def _trim_dump(path: Path, last: float) -> None:
    """`_trim_table` for a dump (blocks that open with `ITEM: TIMESTEP` and the step)."""
    if not path.exists():
        return
    lines = path.read_text().splitlines()
    heads = [i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")] + [len(lines)]
    out, top = [], -1
    for i, j in zip(heads[:-1], heads[1:], strict=True):
        step = int(lines[i + 1])
        if top < step <= last:
            out.extend(lines[i:j])
            top = step
    _replace_text(path, "".join(f"{ln}\n" for ln in out))


def _audit_trim(path: Path, last: float) -> None:
    """The audit's per-output files of a closed run, trimmed to step `last` (`_trim_table`)."""
    _trim_table(path / "energy.txt", last)
    _trim_table(path / _CHECKPOINT_MAXIMA, last)
    _trim_dump(path / "pairs.dump", last)


def _checkpoint_maxima(path: Path, step: int) -> tuple[float, ...]:
    """The running maxima at checkpoint `step` (`_audit_checkpoint`), in its order.

    Raises:
        KeyError: no record at that step.
    """
    table = np.loadtxt(path / _CHECKPOINT_MAXIMA, ndmin=2, comments="#")
    rows = table[table[:, 0].astype(int) == step]
    if not len(rows):
        raise KeyError(step)
    return tuple(float(v) for v in rows[-1, 1:])


def _driven_audit_before(stride: int) -> list[str]:
    """Deck lines before a driven run (plate drag, tensile pull): the grain contact list and
    atom count at its start and the largest grain-grain force every `stride` steps. The
    drive does work on the bed, so its energy is not audited."""
    return [
        *_PAIR_COMPUTES,
        *_GRAIN_FORCE,
        "run 0 post no",
        _contacts_dump("contacts_start.txt"),
        'print "0 $(count(all))" file energy_start.txt screen no',
        f"fix gfmaxv all vector {stride} v_gfmax",
    ]


def _driven_audit_after() -> list[str]:
    return [
        _contacts_dump("contacts_end.txt"),
        'print "0 $(max(f_gfmaxv):%.17g) $(count(all))" file audit_end.txt screen no',
    ]


def _driven_audit_read(path: Path, grain_ids: set[int], bed: BedSpec, gamma_s: float) -> dict:
    """The audit of a plate or tensile stage (`judge`, basis `driven`: overlaps and lost
    grains checked; contacts recorded, not checked, since the drive breaks them)."""
    before = _contact_pairs(path / "contacts_start.txt", grain_ids)
    after = _contact_pairs(path / "contacts_end.txt", grain_ids)
    n0 = float((path / "energy_start.txt").read_text().split()[1])
    _, f_max, n1 = (float(x) for x in (path / "audit_end.txt").read_text().split()[:3])
    bound = hertz_overlap_bound(f_max, bed.material.effective_modulus, bed.r_min, bed.r_max, gamma_s)
    return judge(
        basis="driven",
        contacts_kept=len(after) / len(before) if before else None,
        overlap_bound=bound,
        lost=int(round(n0 - n1)),
        check_energy=False,
        check_contacts=False,
    )


def _audit_read(
    path: Path,
    grains: pd.DataFrame,
    bed: BedSpec,
    gamma_s: float,
    release_energy: float,
    disc_radius: float,
    members: int = 1,
    impactor_cohesion: bool = True,
) -> dict:
    """The audit of an impact (`dem_reference._audit.judge`, basis `TANGENTIAL_BASIS`); the
    impactor is the `members` atoms after the grains, each of radius `disc_radius`;
    `impactor_cohesion=False`: its pairs with the grains carry no DMT term (the
    cohesionless-impactor control's deck)."""
    ids = set(grains["id"].astype(int))
    before = _contact_pairs(path / "contacts_start.txt", ids)
    after = _contact_pairs(path / "contacts_end.txt", ids)
    e0, n0 = (float(x) for x in (path / "energy_start.txt").read_text().split()[:2])
    e1, f_max, n1 = (float(x) for x in (path / "audit_end.txt").read_text().split()[:3])
    series = np.loadtxt(path / "energy.txt", ndmin=2, comments="#")
    radii = dict(zip(grains["id"].astype(int), grains["radius"], strict=True))
    first = int(grains["id"].max()) + 1
    impactor = range(first, first + members)
    radii.update(dict.fromkeys(impactor, disc_radius))
    deepest: dict[int, float] = {}
    g_eff = bed.material.tangential_modulus
    body = {
        "impactor": None if members == 1 else impactor,
        "impactor_gamma_s": gamma_s if impactor_cohesion else 0.0,
    }
    held = contact_energy(
        path / "pairs.dump", radii, bed.material.effective_modulus, gamma_s, deepest, g_eff=g_eff, **body
    )
    (path / "pairs.dump").unlink()  # tens of MB for a full bed; its sums are kept
    steps = series[:, 0].astype(int) if len(series) else np.zeros(0, int)
    u = np.array([held.get(int(k), 0.0) for k in steps])
    e_star = bed.material.effective_modulus
    u0 = contact_energy(path / "contacts_start.txt", radii, e_star, gamma_s, g_eff=g_eff, **body)
    u1 = contact_energy(path / "contacts_end.txt", radii, e_star, gamma_s, g_eff=g_eff, **body)
    np.savetxt(path / "energy_total.txt", np.column_stack([steps, series[:, 1] + u]) if len(series) else [])
    energy = np.concatenate(
        [
            [e0 + next(iter(u0.values()), 0.0)],
            series[:, 1] + u if len(series) else [],
            [e1 + next(iter(u1.values()), 0.0)],
        ]
    )
    bound = hertz_overlap_bound(f_max, bed.material.effective_modulus, bed.r_min, bed.r_max, gamma_s)
    # A run whose dumps carry each contact's tangential force books its springs.
    entries = next(
        ln for ln in (path / "contacts_start.txt").read_text().splitlines() if ln.startswith("ITEM: ENTRIES")
    )
    return judge(
        basis=TANGENTIAL_BASIS if len(entries.split()) >= 7 else "sampled",  # ITEM: ENTRIES + 5 columns
        overlap_bound=bound,
        energy_gain=energy_gain(energy, release_energy),
        contacts_kept=len(after) / len(before) if before else None,
        overlap_max=max(deepest.values(), default=0.0) / bed.r_min,
        lost=int(round(n0 - n1)),
    )


def _contact_pairs(path: Path, grains: set[int]) -> set[tuple[int, int]]:
    """Grain-grain pairs in contact in a `write_dump local` file of ids, distance and
    normal force (the pair list also holds neighbours within the cutoff that do not
    touch; a contact is a pair with a non-zero force, attractive or repulsive)."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ENTRIES")) + 1
    pairs = set()
    for line in lines[start:]:
        if not line.strip():
            continue
        i, j, _, f = line.split()[:4]  # deck-6 runs since 22 December add F_t
        i, j = int(float(i)), int(float(j))
        if float(f) != 0.0 and i in grains and j in grains:
            pairs.add((min(i, j), max(i, j)))
    return pairs
