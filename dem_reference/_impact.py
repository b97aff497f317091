"""The impact stage of the DEM pipeline: a disc (or a rigid flat pad) released into a bed
at rest, and its diagnostics.

`run_impact` builds the deck (release above the local surface, the closed-run audit of
`_audit_deck`, the per-step impactor force), runs it and reads the trajectory, the audit and
the contact diagnostics into the stage's record. `shape=PadShape(...)` replaces the disc by
a clump of discs moved as one rigid body; everything else (bed, release, stop rules, audit,
outputs) is the disc's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import _decks as D
from ._audit_deck import (
    Rigid,
    _audit_after,
    _audit_before,
    _audit_checkpoint,
    _audit_read,
    _audit_stride,
    _audit_trim,
    _checkpoint_maxima,
    _contact_pairs,
    _running_max,
    _trim_table,
)
from ._beds import _bed_grains, _bed_record, _from_restart, local_surface
from ._cache import Progress, Stage, _kept_attempts, _stage, current_ranks
from ._engine import DemError, run_deck
from ._params import (
    BedSpec,
    ImpactSpec,
    Numerics,
    PadShape,
    time_step,
)

__all__ = ["DIAGNOSTICS_VERSION", "bed_at_rest", "release_velocity", "impact_time_step", "run_impact"]


def _clear_release_height(
    grains: pd.DataFrame, width: float, x0: float, y0: float, a: float, gap: float
) -> float:
    """Raise a release height until the disc is at least `gap` from every grain [m]."""
    dx = np.abs((grains["x"].to_numpy() - x0 + 0.5 * width) % width - 0.5 * width)
    reach = a + grains["radius"].to_numpy() + gap
    near = dx < reach
    if not near.any():
        return y0
    need = grains["y"].to_numpy()[near] + np.sqrt(reach[near] ** 2 - dx[near] ** 2)
    return float(max(y0, need.max()))


def bed_at_rest(parent: Stage) -> None:
    """Refuse a bed that failed the protocol's rest criterion, naming both numbers.

    Raises:
        DemError: the bed's rms grain speed over its hold window exceeds the limit.
    """
    i = parent.info
    if "rest_rms_max" not in i:
        raise DemError(f"bed {parent.key} has no rest record (made by an older pipeline); impact refused")
    if not i["rest_rms_max"] <= i["rest_limit"]:
        raise DemError(
            f"bed {parent.key} is not at rest: rms grain speed {i['rest_rms_max']:.3g} sqrt(g r_mean) over "
            f"its {i['rest_window']:g} t_g hold window, limit {i['rest_limit']:.3g}; impact refused"
        )


def release_velocity(spec: ImpactSpec, g: float) -> tuple[float, float]:
    """The disc's velocity (u, w) [m/s] at release, `spec.release_gap` above the surface:
    (v cos theta, -v sin theta) after the free fall from `spec.drop_height`."""
    theta = math.radians(spec.angle_deg)
    w_top = -spec.speed * math.sin(theta)
    fall = spec.drop_height - spec.release_gap
    return spec.speed * math.cos(theta), -math.sqrt(w_top**2 + 2 * g * fall)


def impact_time_step(bed: BedSpec, numerics: Numerics, spec: ImpactSpec, g: float, gamma_s: float) -> float:
    """The time step of an impact [s] (`time_step` at the disc's largest speed)."""
    u0, w0 = release_velocity(spec, g)
    return time_step(bed, numerics, max(spec.speed, abs(w0)), gamma_s, g)


def run_impact(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    spec: ImpactSpec,
    *,
    keep_history: bool = True,
    require_rest: bool = True,
    diagnostics: bool = False,
    root: Path | None = None,
    progress: Progress | None = None,
    shape: PadShape | None = None,
) -> Stage:
    """Drop the disc into the parent bed and record its trajectory.

    `keep_history=False` starts from the bed's data file, without tangential contact
    history (the null control's scale-free handover; see `_from_restart`).
    `require_rest=False` accepts a bed that failed the rest criterion (the paper's own
    fixed-time preparation, arms A3 and A4); its rest record goes with the impact.
    `diagnostics=True` also records, exactly (not from sampled output): the grain-grain
    contacts present at release and at the end (`contacts_start.txt`, `contacts_end.txt`:
    ids and distance; bonds formed and broken follow), the largest contact force on the
    disc over every step, and the mechanical energy (kinetic with disc inertia, plus
    gravitational) of everything that moves at release and at the end, whose difference
    is the energy dissipated by contact damping and friction together.

    The disc (radius a, length L, mass rho pi a^2 L) is released with its lowest point
    `spec.release_gap` above the local surface, with the velocity it would have after
    falling freely from `spec.drop_height` with initial velocity (v cos theta,
    -v sin theta); a Bennu run thus skips the 3.7 s flight.

    Output `trajectory.csv`, SI, one row per output interval: `t` (s, from release), `x`
    (unwrapped disc centre, m), `z` (centre height above the local surface, m), `phi`
    (rotation, counter-clockwise, rad), `u`, `w` (m/s), `omega` (rad/s, counter-clockwise),
    `contacts` (grains touching the disc, averaged over every step of the interval),
    `fx`, `fz` (contact force on the disc averaged over the interval, N).

    `shape=PadShape(...)`: a flat pad of half-width a = `spec.radius` instead of the disc
    (`PadShape`: its members, mass and inertia), released flat (phi = 0) with its bottom
    face `spec.release_gap` above the surface and every member that far from every grain;
    one `fix rigid single` body whose mass, centre and inertia are the rectangle's
    (`infile`), members excluded from each other's neighbour lists. The trajectory is the
    body's centre of mass and rotation in the same columns (`contacts` counts member-grain
    contacts; a grain touching two members counts twice); the run stops when the centre is
    `bounding_radius + escape_height a` above the surface and rising, or slower than the
    disc's rest speed. The audit's energy is the body's (`ke/rigid`, `erotate/rigid`, its
    weight) with the grains'. The record adds `pad`: mass and inertia given and as LAMMPS
    integrates them (from the body's kinetic energies at the output steps), the outline's
    deviations from the rectangle (`PadShape.outline`) and `clump_strain`, the largest
    relative change of the distance between the first and last member over the run.

    A run that stops with `Non-numeric atom coords` (`RESUMABLE_ERROR`: LAMMPS's Mindlin
    law dividing by the zero stiffness of a new contact whose overlap rounds to 0.0) is run
    again in the same stage from the release, with a checkpoint every `CHECKPOINT_OUTPUTS`
    output intervals; on a further such crash it continues from the newest checkpoint
    (at most `MAX_RESUMES` times; a disc only, a pad is not resumed), its outputs trimmed
    to the checkpoint's step and appended to. An impact of at least
    `CHECKPOINT_FROM_STEPS` steps (Bennu at the paper's stiffness) writes those checkpoints
    from its first run (the deck a shorter impact reruns with), so a crash continues from
    the newest one directly; a shorter impact's first deck, and a pad's, is the same as
    without this. A run whose process stopped (killed, machine stopped, Ctrl-C) continues
    from its newest checkpoint when the stage is asked for again (`_stage`'s `resume`);
    without one, or when its deck is not the one this code writes, it starts again. The
    record adds `attempts`, `attempt_errors`, `resumed_at` (the steps of the checkpoints
    the run continued from after a crash) and `interrupted_at` (those it continued from
    after a stop); the earlier runs' decks and logs are kept in `attempt-<n>/`.

    Raises:
        DemError: the bed failed the rest criterion (`bed_at_rest`), or the LAMMPS run
            failed (after a crash on the Mindlin singularity: the last run's error, when
            the resumes are spent or no checkpoint is left to start from).
    """
    g = parent.g
    gamma_s = parent.gamma_s
    a = spec.radius
    if require_rest:
        bed_at_rest(parent)
    mass = bed.disc_mass(a) if shape is None else shape.mass(bed, a)
    disc_ke = 0.5 * mass * spec.speed**2
    bed_ke = parent.info["ke_per_grain"] * parent.info["n_grains"]
    u0, w0 = release_velocity(spec, g)
    grains = _bed_grains(parent)
    x0 = spec.location * bed.width
    surface = local_surface(grains, bed.width, x0 + 2 * a, 3 * a, 2 * bed.r_max)
    if shape is None:
        y0 = _clear_release_height(grains, bed.width, x0, surface + a + spec.release_gap, a, spec.release_gap)
        escape = a * (1 + spec.escape_height)
    else:
        y0 = _pad_release_height(grains, bed.width, x0, surface, shape, a, spec.release_gap)
        escape = shape.bounding_radius(a) + a * spec.escape_height
    t_unit = math.sqrt(a / g)
    dt = impact_time_step(bed, numerics, spec, g, gamma_s)
    every = D.steps(spec.output_interval * t_unit, dt)
    total = D.steps(spec.t_max * t_unit, dt)
    n_disc = int(grains["id"].max()) + 1
    # Earliest stop: after the disc could have reached the surface, plus half a time unit.
    min_steps = D.steps(0.5 * t_unit + spec.release_gap / abs(w0), dt)

    rigid = None if shape is None else Rigid("pad", "rig", mass)
    members = 1 if shape is None else len(shape.members(a))

    def deck(checkpoint: int | None = None, resume: _Resume | None = None) -> str:
        """The impact's deck. `checkpoint`: write a restart every that many steps
        (`restart K ck.a ck.b`) and the audit's largest force at those steps. `resume`: the
        run continued from a checkpoint to the same end step, its outputs appended."""
        if resume is None:
            head = _from_restart(
                parent,
                bed,
                numerics,
                gamma_s,
                multi=True,
                impactor_cohesion=spec.impactor_cohesion,
                keep_history=keep_history,
            )
        else:
            # Everything a restart does not keep (neighbour and communication settings,
            # the contact law, fixes, computes, variables) is set again as in the first run;
            # the floor's contact history comes back with its fix's id.
            head = "\n".join(
                [
                    D.header(current_ranks()),
                    f"read_restart {resume.file}",
                    D.interactions(
                        bed, numerics, gamma_s, multi=True, impactor_cohesion=spec.impactor_cohesion
                    ),
                ]
            )
        again = resume is not None
        mode = "append" if again else "file"
        return "\n".join(
            [
                "# drft DEM stage: impact"
                + ("" if shape is None else " (rigid pad)")
                + ("" if resume is None else f"{_RESUMED} {resume.step} from {resume.file}"),
                head,
                *(
                    _disc_lines(bed, a, x0, y0, u0, w0, n_disc, g, dt, surface, resume=again)
                    if shape is None
                    else _pad_lines(shape, bed, a, x0, y0, u0, w0, n_disc, g, dt, surface)
                ),
                f"fix avg all ave/time 1 {every} {every} v_nc v_fxd v_fyd v_om {mode} avg.txt",
                f'fix snap all print {every} "$(step) $(time:%.9e) ${{xu}} ${{yd}} ${{ud}} ${{wd}} ${{om}}" '
                f"{mode} snap.txt screen no",
                "variable spd equal sqrt(v_ud^2+v_wd^2)",
                f"variable stop equal (step>{min_steps})*((v_spd<{D.fmt(spec.rest_speed * math.sqrt(g * a))})"
                f"+(v_yd>{D.fmt(escape)})*(v_wd>0))",
                f"fix halt all halt {every} v_stop > 0.5 error continue message no",
                *_audit_before(g, every, _audit_stride(numerics), rigid, resume=again),
                *(_diagnostics_before(g, n_disc, rigid) if diagnostics else []),
                *(_pad_rigidity_before(n_disc, members, every) if shape is not None else []),
                *(
                    []
                    if checkpoint is None
                    else [
                        f"restart {checkpoint} {_CHECKPOINTS[0]} {_CHECKPOINTS[1]}",
                        *_audit_checkpoint(checkpoint, maxima, None if resume is None else resume.maxima),
                    ]
                ),
                D.thermo(every * 10),
                f"run {total}" + (" upto" if again else ""),
                *_audit_after(rigid, None if resume is None else resume.maxima[0]),
                *(
                    _diagnostics_after(rigid, None if resume is None else resume.maxima[1])
                    if diagnostics
                    else []
                ),
            ]
        )

    # A checkpoint every few outputs, on a step where the audit has a force sample; the
    # running maxima a resume carries on (the audit's grain force, the diagnostics' disc force).
    checkpoint = math.lcm(CHECKPOINT_OUTPUTS * every, _audit_stride(numerics))
    maxima = ("gfmaxv", "fdiscv") if diagnostics else ("gfmaxv",)
    # A run this long checkpoints from its first attempt: a stop or a crash costs at most
    # `CHECKPOINT_OUTPUTS` outputs, not the run. Read here, at call time, from the step
    # count alone: the same stage always gets the same deck.
    # A pad is never resumed (`from_checkpoint`): its first deck stays the one it had.
    from_start = shape is None and total >= CHECKPOINT_FROM_STEPS
    resumed_at: list[int] = []
    continued: list[int] = []  # every checkpoint a run here continued from (crash or stop)

    def build(path: Path) -> tuple[str, int]:
        if shape is not None:
            (path / "pad.rigid").write_text(_pad_infile(shape, bed, a, x0, y0, u0, w0))
        return deck(checkpoint if from_start else None), total

    def trim(path: Path, last: float) -> None:
        """Every per-output file, whole and in step order up to step `last`."""
        _trim_table(path / "snap.txt", last)
        _trim_table(path / "avg.txt", last)
        _audit_trim(path, last)

    def from_checkpoint(path: Path, used: set[int]) -> tuple[str, int] | None:
        """The deck continuing from the newest checkpoint in `path` that no run started
        from (`used`) and whose running maxima were recorded, with its step; the outputs
        trimmed to that step. None: no such checkpoint, or a pad (its rigid body, whose
        infile holds the release's centre and velocity, is not set up from a restart)."""
        if shape is not None:
            return None
        used = set(used)
        while (start := _newest_checkpoint(path, used)) is not None:
            step, file = start
            try:
                prior = _checkpoint_maxima(path, step)
            except KeyError:
                used.add(step)  # stopped between the restart file and its maxima
                continue
            trim(path, step)
            return deck(checkpoint, _Resume(file, step, prior)), step
        return None

    def resume(path: Path) -> tuple[str, int, int] | None:
        """The deck continuing the run a stopped process left in `path` (`_stage`'s
        `resume`), its step count and the checkpoint's step; None without a checkpoint.
        The resumes that process made (its decks say where they started) count as this
        process's: in the record, and against `MAX_RESUMES` and reuse."""
        runs = _run_decks(path)
        released = [d for d in runs if resumed_from(d) is None]
        # Only a run of this very deck (the checkpointed one from the release): a folder
        # left by other code under the same key (a generator changed without a deck
        # version bump) or by a run without checkpoints starts again.
        if not released or not _same_deck(released[-1].read_text(), deck(checkpoint)):
            return None
        starts = [s for d in runs if (s := resumed_from(d)) is not None]
        crashes = list(starts)
        for s in _kept_attempts(path)[1]:  # the steps resumed from after a stop
            if s in crashes:
                crashes.remove(s)
        # Any checkpoint, the one the stopped run started from too: it was stopped, not
        # crashed (a crash further on comes again and is resumed from another).
        found = from_checkpoint(path, set())
        if found is None:
            return None  # the stage starts again: nothing of that process's counts
        resumed_at[:] = crashes
        continued[:] = [*starts, found[1]]
        return found[0], total, found[1]

    def rerun(path: Path, error: DemError, attempt: int) -> str | None:
        """The next deck after failed run `attempt` (`_stage`'s `rerun`): None unless the
        run crashed on the Mindlin singularity (`RESUMABLE_ERROR`)."""
        if not _resumable(error):
            return None
        if attempt == 1 and not from_start:
            # Run again from the release with checkpoints: writing them reneighbours on
            # their steps, a perturbation at the level of rounding (measured: enough to
            # pass the step a Bennu run crashed at).
            for f in path.iterdir():
                if f.is_file():
                    f.unlink()
            build(path)
            return deck(checkpoint)
        if len(resumed_at) >= MAX_RESUMES:
            return None
        # Never a checkpoint a run here started from: resumed at the same step on one
        # rank, the run is the same and crashes again.
        found = from_checkpoint(path, set(continued))
        if found is None:
            return None
        resumed_at.append(found[1])
        continued.append(found[1])
        return found[0]

    def finish(path: Path) -> dict:
        if continued:
            trim(path, math.inf)  # the step a resumed run wrote again (its checkpoint's) once
        extra = _diagnostics_read(path, grains) if diagnostics else {}
        radius = a if shape is None else shape.member_radius(a)
        audit = _audit_read(
            path, grains, bed, gamma_s, 0.5 * mass * (u0**2 + w0**2), radius, members, spec.impactor_cohesion
        )
        if shape is not None:
            extra["pad"] = _pad_read(path, shape, bed, a)
        snap = np.loadtxt(path / "snap.txt", ndmin=2, comments="#")
        avg = np.loadtxt(path / "avg.txt", ndmin=2, comments="#")
        s = pd.DataFrame(snap, columns=["step", "t", "x", "z", "u", "w", "omega"])
        av = pd.DataFrame(avg, columns=["step", "contacts", "fx", "fz", "omega_mean"])
        row0 = pd.DataFrame(
            [{"step": 0, "t": 0.0, "x": x0, "z": y0 - surface, "u": u0, "w": w0, "omega": 0.0}]
        )
        s = pd.concat([row0, s[s["step"] > 0]], ignore_index=True)
        traj = s.merge(av, on="step", how="left").fillna(
            {"contacts": 0.0, "fx": 0.0, "fz": 0.0, "omega_mean": 0.0}
        )
        # phi from the interval means of omega: the exact sum of omega dt over the steps.
        dts = np.diff(traj["t"].to_numpy(), prepend=0.0)
        traj["phi"] = np.cumsum(traj["omega_mean"].to_numpy() * dts)
        traj = traj[["t", "x", "z", "phi", "u", "w", "omega", "contacts", "fx", "fz"]]
        if not np.isfinite(traj.to_numpy()).all():
            raise DemError("impact trajectory contains non-finite values")
        traj.to_csv(path / "trajectory.csv", index=False, float_format="%.9g")
        # Last: a process stopped before here leaves its checkpoints to continue from.
        for name in _CHECKPOINTS:
            (path / name).unlink(missing_ok=True)
        return {
            "dt": dt,
            "surface_height": surface,
            "release_x": x0,
            "release_z": y0 - surface,
            "u0": u0,
            "w0": w0,
            "t_unit": t_unit,
            "rows": int(len(traj)),
            "t_end": float(traj["t"].iloc[-1]),
            "bed_ke_fraction": bed_ke / disc_ke,
            "bed_rest_rms": parent.info["rest_rms_max"],
            "bed_at_rest": bool(parent.info.get("at_rest", False)),
            # Bed kinetic energy per grain before the impact [m g r_mean].
            "bed_ke_ratio": parent.info["ke_per_grain"] / (bed.disc_mass(bed.r_mean) * g * bed.r_mean),
            **extra,
            "audit": audit,
            # Steps of the checkpoints the run was resumed from after a crash (`rerun`).
            "resumed_at": list(resumed_at),
        }

    record = {
        **_bed_record(bed, numerics),
        "parent": parent.key,
        "g": g,
        "gamma_s": gamma_s,
        "impact": spec,
        "keep_history": keep_history,
    }
    # Non-default options only, so that the keys of existing stages stay valid.
    if not require_rest:
        record["require_rest"] = False
    if shape is not None:
        record["shape"] = shape
    if diagnostics:
        record["diagnostics"] = DIAGNOSTICS_VERSION
    return _stage("impact", record, build, finish, root, progress, rerun=rerun, resume=resume)


#: Version of the impact diagnostics (in the key of impacts that record them).
DIAGNOSTICS_VERSION = 1

#: The crash an impact is rerun after: a NaN position, as LAMMPS's Mindlin law makes of a
#: new contact whose overlap rounds to 0.0 (it divides by the contact's stiffness 8 G_eff a,
#: zero there). A rounding event: a run perturbed at the level of rounding passes it.
RESUMABLE_ERROR = "Non-numeric atom coords"

#: The most times a crashed impact is resumed from a checkpoint (after one rerun with
#: checkpoints from the release); a further crash fails the stage with its error.
MAX_RESUMES = 3

#: Output intervals between checkpoints of a checkpointed impact.
CHECKPOINT_OUTPUTS = 10

#: Impacts of at least this many steps write checkpoints from their first run, so that a
#: stopped session (its processes killed) or a crash loses at most `CHECKPOINT_OUTPUTS`
#: outputs: Bennu at the paper's stiffness (10.3e6 steps, about an hour on one core;
#: twice that at half the step). Every Earth and Moon impact of the bundle is below it
#: (at most 1.97e6 steps, 3.9e6 at half its step) and keeps the deck it had; of the
#: reference plan and the arms, 18 impacts are above it (16 Bennu ones at 10.3e6 steps, and
#: the cohesive (Bo 9.37e-5) Earth and Moon `L 0.0024` runs at 2.4e8, not computed), none of
#: them a pad. A Bennu-class stage computed before this rule (the bundle's Bennu Bo = inf
#: impact at 0.55, one attempt to its end) keeps the deck it ran, without checkpoints.
CHECKPOINT_FROM_STEPS = 5_000_000

#: The checkpoint files a rerun impact alternates between (`restart N a b`).
_CHECKPOINTS = ("ck.a", "ck.b")


#: What the first line of a resumed impact's deck says, before the step it starts from.
_RESUMED = ", resumed at step"


def resumed_from(deck: Path) -> int | None:
    """The checkpoint step an impact deck continues from (its first line), or None for a
    deck that runs from the release (or is unreadable)."""
    try:
        with open(deck) as f:
            first = f.readline()
    except OSError:
        return None
    _, found, rest = first.partition(_RESUMED)
    return int(rest.split()[0]) if found else None


def _run_decks(path: Path) -> list[Path]:
    """The decks run in a stage folder, in order: `attempt-1/`, `attempt-2/`, ..., then
    `in.lammps`."""
    kept = sorted(path.glob("attempt-*/in.lammps"), key=lambda p: int(p.parent.name.split("-")[1]))
    return [d for d in [*kept, path / "in.lammps"] if d.is_file()]


def _same_deck(a: str, b: str) -> bool:
    """Whether two impact decks are the same run: equal but for the MPI layout
    (`processors`, how many ranks ran it) and where the parent's restart lies (a cache
    moved or mounted elsewhere)."""

    def lines(text: str) -> list[str]:
        return [ln for ln in text.splitlines() if not ln.startswith(("processors ", "read_restart "))]

    return lines(a) == lines(b)


def _resumable(error: DemError) -> bool:
    return RESUMABLE_ERROR in str(error)


@dataclass(frozen=True)
class _Resume:
    """Where a resumed impact starts: its checkpoint `file` (in the stage folder), the
    `step` it holds, and the running maxima before it (`_audit_checkpoint`: the largest
    grain force [N], then with diagnostics the largest disc force [N])."""

    file: str
    step: int
    maxima: tuple[float, ...]


def _newest_checkpoint(path: Path, used: set[int]) -> tuple[int, str] | None:
    """The newest checkpoint in `path` that LAMMPS reads whole and that no resume started
    from (a run on one rank is deterministic: resuming at the same step crashes again),
    as (its step, its file name); None if there is none."""
    found = []
    for name in _CHECKPOINTS:
        if not (path / name).is_file():
            continue
        probe = path / f"probe-{name}.lammps"
        # The centre of mass and its velocity too: a checkpoint written after a NaN
        # appeared, before LAMMPS stopped on it, reads whole but cannot be resumed.
        probe.write_text(
            f"read_restart {name}\n"
            f'print "$(step) $(xcm(all,x)) $(xcm(all,y)) $(vcm(all,x)) $(vcm(all,y))" '
            f"file probe-{name}.step screen no\n"
        )
        try:
            run_deck(probe)
            first, *rest = (path / f"probe-{name}.step").read_text().split()
            step = int(first)
            if len(rest) != 4 or not all(math.isfinite(float(v)) for v in rest):
                continue
        except (DemError, OSError, ValueError, IndexError):
            continue
        finally:
            for f in path.glob(f"probe-{name}.*"):
                f.unlink()
        if step not in used:
            found.append((step, name))
    return max(found, default=None)


def _disc_lines(
    bed: BedSpec,
    a: float,
    x0: float,
    y0: float,
    u0: float,
    w0: float,
    n_disc: int,
    g: float,
    dt: float,
    surface: float,
    *,
    resume: bool = False,
) -> list[str]:
    """The disc and its outputs: the variables `xu`, `yd`, `ud`, `wd`, `om`, `nc`, `fxd`,
    `fyd` that the impact's output and stop rule read. `resume=True`: the lines of a run
    continued from a checkpoint, whose disc (size, mass, motion, groups) the restart holds."""
    create = [f"create_atoms 2 single {D.fmt(x0)} {D.fmt(y0)} 0 units box"]
    shape = [
        f"set group disc diameter {D.fmt(2 * a)}",
        f"set group disc density/disc {D.fmt(bed.areal_density)}",
        f"velocity disc set {D.fmt(u0)} {D.fmt(w0)} 0 units box",
    ]
    return [
        *([] if resume else create),
        "group disc type 2",
        # Division by zero (a LAMMPS error) if create_atoms skipped the point.
        "variable ndisc equal 1/(count(disc)==1)",
        'print "impactor count check ${ndisc}"',
        *([] if resume else shape),
        "group moving union mobile disc",
        f"fix grav moving gravity {D.fmt(g)} vector 0 -1 0",
        "fix nve moving nve/sphere disc",
        "fix twod all enforce2d",
        f"timestep {D.fmt(dt)}",
        D.kinetic_energy_vars("mobile"),
        "compute cn all contact/atom",
        "compute unw all property/atom xu omegaz",
        "compute dxu disc reduce sum c_unw[1] c_unw[2]",
        "compute dnc disc reduce sum c_cn",
        "variable xu equal c_dxu[1]",
        f"variable yd equal y[{n_disc}]-{D.fmt(surface)}",
        f"variable ud equal vx[{n_disc}]",
        f"variable wd equal vy[{n_disc}]",
        "variable om equal c_dxu[2]",
        "variable nc equal c_dnc",
        f"variable md equal mass[{n_disc}]",
        f"variable fxd equal fx[{n_disc}]",
        f"variable fyd equal fy[{n_disc}]+v_md*{D.fmt(g)}",
    ]


def _pad_release_height(
    grains: pd.DataFrame, width: float, x0: float, surface: float, shape: PadShape, a: float, gap: float
) -> float:
    """The pad's centre height at release [m]: its bottom face `gap` above the surface,
    raised until every member is at least `gap` from every grain."""
    r = shape.member_radius(a)
    y0 = surface + shape.half_thickness(a) + gap
    for dx, dy in shape.members(a):
        y0 = max(y0, _clear_release_height(grains, width, x0 + dx, y0 + dy, r, gap) - dy)
    return y0


def _pad_infile(shape: PadShape, bed: BedSpec, a: float, x0: float, y0: float, u0: float, w0: float) -> str:
    """`fix rigid` infile of the pad: the rectangle's mass, centre, inertia tensor (izz the
    in-plane moment; ixx, iyy those of a plate of the bed's length L, never used in 2D),
    velocity and no spin."""
    m = shape.mass(bed, a)
    w, h, length = 2 * a, shape.thickness * a, bed.length
    ixx = m * (h * h + length * length) / 12
    iyy = m * (w * w + length * length) / 12
    izz = shape.inertia(bed, a)
    values = [m, x0, y0, 0.0, ixx, iyy, izz, 0.0, 0.0, 0.0, u0, w0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0]
    return (
        "# drft rigid pad: ID masstotal xcm ycm zcm ixx iyy izz ixy ixz iyz vxcm vycm vzcm lx ly lz ixcm iycm izcm\n1\n1 "
        + " ".join(D.fmt(v) if isinstance(v, float) else str(v) for v in values)
        + "\n"
    )


def _pad_lines(
    shape: PadShape,
    bed: BedSpec,
    a: float,
    x0: float,
    y0: float,
    u0: float,
    w0: float,
    n_disc: int,
    g: float,
    dt: float,
    surface: float,
) -> list[str]:
    """The rigid pad and its outputs, under the disc's variable names (`_disc_lines`): the
    body's centre of mass, its velocity and spin, and the sum of the members' forces."""
    members = shape.members(a)
    n = len(members)
    m = shape.mass(bed, a)
    return [
        *(f"create_atoms 2 single {D.fmt(x0 + dx)} {D.fmt(y0 + dy)} 0 units box" for dx, dy in members),
        "group pad type 2",
        f"variable npad equal 1/(count(pad)=={n})",
        'print "impactor count check ${npad}"',
        f"set group pad diameter {D.fmt(2 * shape.member_radius(a))}",
        # Equal member masses, symmetric about the centre: the members' centre of mass is
        # the body's, and gravity on them exerts no torque about it.
        f"set group pad mass {D.fmt(m / n)}",
        f"velocity pad set {D.fmt(u0)} {D.fmt(w0)} 0 units box",
        "group moving union mobile pad",
        f"fix grav moving gravity {D.fmt(g)} vector 0 -1 0",
        "fix nve mobile nve/sphere disc",
        # Members never touch each other: their pairs are not in the neighbour lists (so
        # not in the pair forces, the contact counts or the audit's pair lists).
        "neigh_modify exclude type 2 2",
        "fix rig pad rigid single infile pad.rigid",
        # After the rigid fix: enforce2d also constrains the bodies of the fixes before it.
        "fix twod all enforce2d",
        f"timestep {D.fmt(dt)}",
        D.kinetic_energy_vars("mobile"),
        "compute cn all contact/atom",
        "compute unw all property/atom xu omegaz",
        "compute dnc pad reduce sum c_cn",
        "compute fpad pad reduce sum fx fy",
        # Group functions read unwrapped positions: the body's centre across the periodic x.
        "variable xu equal xcm(pad,x)",
        f"variable yd equal xcm(pad,y)-{D.fmt(surface)}",
        "variable ud equal vcm(pad,x)",
        "variable wd equal vcm(pad,y)",
        "variable om equal omega(pad,z)",
        "variable nc equal c_dnc",
        "variable fxd equal c_fpad[1]",
        f"variable fyd equal c_fpad[2]+{D.fmt(m * g)}",
    ]


def _pad_rigidity_before(n_disc: int, members: int, every: int) -> list[str]:
    """Deck lines that record, at every output step, the distance between the first and
    the last member (their unwrapped centres) and the body's kinetic energies."""
    last = n_disc + members - 1
    return [
        f"group m_first id {n_disc}",
        f"group m_last id {last}",
        "compute pu all property/atom xu yu",
        "compute pfirst m_first reduce sum c_pu[1] c_pu[2]",
        "compute plast m_last reduce sum c_pu[1] c_pu[2]",
        "variable dmem equal sqrt((c_plast[1]-c_pfirst[1])^2+(c_plast[2]-c_pfirst[2])^2)",
        f'fix rigidity all print {every} "$(step) $(v_dmem:%.17g) $(c_kerig:%.17g) $(c_erotrig:%.17g) '
        '$(v_ud:%.17g) $(v_wd:%.17g) $(v_om:%.17g)" file rigidity.txt screen no',
    ]


def _pad_read(path: Path, shape: PadShape, bed: BedSpec, a: float) -> dict:
    """The pad's record: mass and inertia given and integrated, outline, rigidity."""
    rec = np.loadtxt(path / "rigidity.txt", ndmin=2, comments="#")
    members = shape.members(a)
    d0 = float(np.hypot(*(members[-1] - members[0])))
    d, ke, erot, u, w, om = (rec[:, k] for k in range(1, 7))
    speed2 = u * u + w * w
    k = int(np.argmax(speed2))
    j = int(np.argmax(np.abs(om)))
    return {
        "members": len(members),
        "member_radius": shape.member_radius(a),
        "mass": shape.mass(bed, a),
        "inertia": shape.inertia(bed, a),
        # What LAMMPS integrates: 2 KE / v^2 and 2 E_rot / omega^2 where each is largest.
        "mass_integrated": float(2 * ke[k] / speed2[k]) if speed2[k] > 0 else None,
        "inertia_integrated": float(2 * erot[j] / om[j] ** 2) if om[j] != 0 else None,
        "omega_max": float(abs(om[j])),
        "member_distance": d0,
        "clump_strain": float(np.max(np.abs(d / d0 - 1))) if len(d) else 0.0,
        **shape.outline(a),
    }


def _diagnostics_before(g: float, n_disc: int, rigid: Rigid | None = None) -> list[str]:
    """Deck lines before the impact run, after the audit's (`_audit_before`: the contact
    lists and the energy at release): the per-step impactor force recorded in full (its
    maximum is exact, not sampled; a rigid pad's is the sum over its members)."""
    if rigid is not None:
        return ["variable fdisc equal sqrt(v_fxd^2+v_fyd^2)", "fix fdiscv all vector 1 v_fdisc"]
    return [
        f"variable fdisc equal sqrt(fx[{n_disc}]^2+(fy[{n_disc}]+mass[{n_disc}]*{D.fmt(g)})^2)",
        "fix fdiscv all vector 1 v_fdisc",
    ]


def _diagnostics_after(rigid: Rigid | None = None, prior: float | None = None) -> list[str]:
    """The energy at the end and the largest disc force of the run (`prior`: the largest
    before the checkpoint a resumed run started from) [J, N]."""
    mech = "c_mech" if rigid is None else rigid.energy
    return [
        f'print "$({mech}:%.17g) $({_running_max(prior, "fdiscv")}:%.17g)" file energy_end.txt screen no',
    ]


def _diagnostics_read(path: Path, grains: pd.DataFrame) -> dict:
    ids = set(grains["id"].astype(int))
    before = _contact_pairs(path / "contacts_start.txt", ids)
    after = _contact_pairs(path / "contacts_end.txt", ids)
    e0 = float((path / "energy_start.txt").read_text().split()[0])
    e1, f_peak = (float(x) for x in (path / "energy_end.txt").read_text().split()[:2])
    return {
        "contacts_start": len(before),
        "contacts_end": len(after),
        "contacts_broken": len(before - after),
        "contacts_formed": len(after - before),
        "disc_force_peak": f_peak,
        "energy_start": e0,
        "energy_dissipated": e0 - e1,
    }
