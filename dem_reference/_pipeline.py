"""The DEM pipeline: checkpointed stages from a loose bed to impacts, plates and tensile tests.

Each stage lives in `<cache>/<kind>-<key>/`, where the key hashes the stage's parameters,
its parent's key and `DECK_VERSION`. A stage is built in a temporary folder and renamed into
place only when complete, so a folder that exists is whole; an interrupted pipeline resumes
at the first stage that does not exist. The cache root is `$DRFT_DEM_CACHE` or
`~/.cache/drft/dem` (outside the work tree, so a later session can find it).
"""

from __future__ import annotations

import contextlib
import contextvars
import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import _decks as D
from ._engine import DemError, run_deck
from ._params import (
    BedSpec,
    ImpactSpec,
    Numerics,
    PlateSpec,
    TensileSpec,
    as_record,
    stable_hash,
    time_step,
)

__all__ = [
    "Stage",
    "StageMissing",
    "lookup_only",
    "cache_root",
    "settle_bed",
    "change_gravity",
    "add_cohesion",
    "run_impact",
    "run_plate",
    "run_tensile",
    "surface_profile",
    "local_surface",
]

Progress = Callable[[str, int, int], None]

_LOOKUP_ONLY = contextvars.ContextVar("drft_dem_lookup_only", default=False)


class StageMissing(LookupError):
    """A stage is not in the cache and `lookup_only` forbids computing it."""


@contextlib.contextmanager
def lookup_only():
    """Within this block stages are only looked up in the cache, never computed."""
    token = _LOOKUP_ONLY.set(True)
    try:
        yield
    finally:
        _LOOKUP_ONLY.reset(token)


def cache_root() -> Path:
    """Folder of the stage checkpoints: `$DRFT_DEM_CACHE` or `~/.cache/drft/dem`."""
    env = os.environ.get("DRFT_DEM_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "drft" / "dem"


@dataclass(frozen=True)
class Stage:
    """A completed pipeline stage.

    Attributes:
        kind: `settle`, `gravity`, `cohesion`, `impact`, `plate` or `tensile`.
        key: hash of the stage's inputs.
        path: its folder (deck, log, restart, tables, `stage.json`).
        info: the stage record: parameters, parent, results, wall time.
    """

    kind: str
    key: str
    path: Path
    info: dict

    @property
    def data(self) -> Path:
        """The bed as a LAMMPS data file (positions, velocities; no contact history)."""
        return self.path / "bed.data"

    @property
    def g(self) -> float:
        return float(self.info["g"])

    @property
    def gamma_s(self) -> float:
        return float(self.info.get("gamma_s", 0.0))


def _stage(
    kind: str,
    record: dict,
    build: Callable[[Path], tuple[str, int]],
    finish: Callable[[Path], dict],
    numerics: Numerics,
    root: Path | None,
    progress: Progress | None,
) -> Stage:
    root = Path(root) if root is not None else cache_root()
    record = {**as_record(record), "deck_version": D.DECK_VERSION}
    key = stable_hash(record)
    final = root / f"{kind}-{key}"
    done = final / "stage.json"
    if done.exists():
        return Stage(kind, key, final, json.loads(done.read_text()))
    if _LOOKUP_ONLY.get():
        raise StageMissing(f"{kind}-{key}")
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".{kind}-{key}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    deck_text, total = build(tmp)
    deck = tmp / "in.lammps"
    deck.write_text(deck_text)
    label = f"{kind} {key[:6]}"
    t0 = time.time()
    try:
        run_deck(
            deck,
            ranks=numerics.ranks,
            total_steps=total,
            progress=(lambda s: progress(label, s, total)) if progress else None,
        )
        results = finish(tmp)
    except BaseException:
        # Keep the failed folder for inspection under a name that never looks complete.
        failed = root / f".{kind}-{key}.failed"
        shutil.rmtree(failed, ignore_errors=True)
        tmp.rename(failed)
        raise
    info = {**record, "kind": kind, "key": key, "wall_s": time.time() - t0, **results}
    info["date"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    (tmp / "stage.json").write_text(json.dumps(info, indent=2, default=str))
    if final.exists():  # a concurrent run finished the same stage first
        shutil.rmtree(tmp)
    else:
        tmp.rename(final)
    if progress:
        progress(label, total, total)
    return Stage(kind, key, final, info)


# ----------------------------------------------------------------------------- beds


def read_dump(path: Path) -> pd.DataFrame:
    """A `write_dump ... custom id type radius x y vx vy` file as a DataFrame (SI)."""
    lines = path.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS"))
    cols = lines[start].split()[2:]
    data = np.loadtxt(lines[start + 1 :], ndmin=2)
    return pd.DataFrame(data, columns=cols).sort_values("id").reset_index(drop=True)


def surface_profile(grains: pd.DataFrame, width: float, bin_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Top envelope of the bed: bin centres [m] and the highest grain top in each bin [m]."""
    nbins = max(1, int(width // bin_width))
    edges = np.linspace(0.0, width, nbins + 1)
    x = np.mod(grains["x"].to_numpy(), width)
    top = grains["y"].to_numpy() + grains["radius"].to_numpy()
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nbins - 1)
    height = np.full(nbins, np.nan)
    np.fmax.at(height, idx, top)
    return 0.5 * (edges[1:] + edges[:-1]), height


def local_surface(
    grains: pd.DataFrame, width: float, x0: float, half_window: float, bin_width: float
) -> float:
    """Local surface height near x0 [m]: the median of the top envelope within the window.

    The median of bin maxima is the height below which nearly all surface grains of the
    window sit; a single grain standing proud does not move it (notes section 5).
    """
    xc, h = surface_profile(grains, width, bin_width)
    d = np.abs((xc - x0 + 0.5 * width) % width - 0.5 * width)
    sel = (d <= half_window) & np.isfinite(h)
    return float(np.median(h[sel] if sel.any() else h[np.isfinite(h)]))


def _bed_results(path: Path, bed: BedSpec, g: float, ke_log: str = "ke.txt") -> dict:
    grains = read_dump(path / "bed.dump")
    grains = grains[grains["type"] == 1]
    xc, h = surface_profile(grains, bed.width, 2 * bed.r_max)
    surface = float(np.nanmedian(h))
    lo = bed.fixed_layer + 2 * bed.r_max
    hi = surface - 2 * bed.r_max
    y = grains["y"].to_numpy()
    sel = (y > lo) & (y < hi)
    packing = float(np.sum(np.pi * grains["radius"].to_numpy()[sel] ** 2) / (bed.width * (hi - lo)))
    ke = float(np.loadtxt(path / ke_log, ndmin=1)[-1]) if (path / ke_log).exists() else math.nan
    m = bed.disc_mass(bed.r_mean)
    return {
        "n_grains": int(len(grains)),
        "surface_height": surface,
        "surface_roughness": float(np.nanstd(h)),
        "packing_fraction": packing,
        "ke_per_grain": ke,
        "ke_ratio_final": ke / (m * g * bed.r_mean),
    }


def _ke_threshold(bed: BedSpec, g: float) -> float:
    return bed.ke_ratio * bed.disc_mass(bed.r_mean) * g * bed.r_mean


def _damping_fix(bed: BedSpec, group: str) -> str:
    """Extra preparation damping of translation and rotation at rate `bed.prep_damping`.

    Translation alone is not enough: without rolling resistance, grains keep spinning
    after cohesion comes in (seen on Bennu: rotational energy 700 times the
    translational, about 10 % of the impactor's), so rotation is damped too.
    """
    m = bed.disc_mass(bed.r_mean)
    b = bed.prep_damping * m  # drag [kg/s per m]: rate = b / m
    b_rot = bed.prep_damping * 0.5 * m * bed.r_mean**2  # rate = b_rot / I
    return f"fix visc {group} viscous {b:.6g}\nfix viscrot {group} viscous/sphere {b_rot:.6g}"


def _grav_time(bed: BedSpec, g: float) -> float:
    return math.sqrt(bed.r_mean / g)


def _finish_bed_lines(out: str = "bed") -> str:
    return "\n".join(
        [
            'print "${keg}" file ke.txt screen no',
            f"write_data {out}.data nocoeff",
            f"write_dump all custom {out}.dump id type radius mass x y vx vy modify sort id",
        ]
    )


def settle_bed(
    bed: BedSpec,
    numerics: Numerics,
    *,
    g: float,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Insert the grains, settle them under gravity `g` [m/s^2], freeze the bottom layer.

    Settling runs with the extra damping `bed.prep_damping` until the mean kinetic energy
    per grain is below `bed.ke_ratio m g r`, then the damping is removed and the bed relaxes
    again to the same threshold.
    """
    v_ref = math.sqrt(2 * g * bed.n_grains * (2.1 * bed.r_max) ** 2 / bed.width)
    dt = time_step(bed, numerics, v_ref, 0.0)
    t_g = _grav_time(bed, g)
    thr = _ke_threshold(bed, g)
    max_steps = D.steps(200 * t_g, dt)
    relax_steps = D.steps(40 * t_g, dt)

    def build(path: Path) -> tuple[str, int]:
        data, _ = D.grains_data(bed)
        (path / "grains.data").write_text(data)
        deck = "\n".join(
            [
                "# drft DEM stage: settle",
                D.header(numerics),
                "atom_style sphere",
                "boundary p fm p",
                "newton off",
                "read_data grains.data",
                f"set type 1 density/disc {D.fmt(bed.material.density)}",
                D.interactions(bed, numerics, 0.0, multi=False),
                f"fix grav all gravity {D.fmt(g)} vector 0 -1 0",
                _damping_fix(bed, "all"),
                "fix nve all nve/sphere disc",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
                D.kinetic_energy_vars("all"),
                D.thermo(2000),
                D.settle_until("damped", thr, D.steps(5 * t_g, dt), max_steps),
                # Freeze the bottom rows (the paper's fixed boundary layer).
                f"variable isbase atom y<{D.fmt(bed.fixed_layer)}",
                "group base variable isbase",
                "group mobile subtract all base",
                "velocity base set 0 0 0",
                "unfix nve",
                "unfix twod",
                "unfix visc",
                "unfix viscrot",
                "unfix grav",
                f"fix grav mobile gravity {D.fmt(g)} vector 0 -1 0",
                "fix nve mobile nve/sphere disc",
                "fix twod all enforce2d",
                "uncompute ket",
                "uncompute ker",
                "variable keg delete",
                D.kinetic_energy_vars("mobile"),
                D.settle_until("free", thr, D.steps(2 * t_g, dt), relax_steps),
                _finish_bed_lines(),
            ]
        )
        return deck, max_steps + relax_steps

    def finish(path: Path) -> dict:
        return {**_bed_results(path, bed, g), "dt": dt}

    record = {"bed": bed, "numerics": _numerics_key(numerics), "g": g}
    return _stage("settle", record, build, finish, numerics, root, progress)


def _numerics_key(numerics: Numerics) -> dict:
    # Ranks change speed, not results (beyond round-off): keep them out of the key.
    rec = as_record(numerics)
    rec.pop("ranks")
    return rec


def _from_restart(parent: Stage, bed: BedSpec, numerics: Numerics, gamma_s: float, multi: bool) -> str:
    """Read the parent's bed; define `base` (frozen bottom) and `mobile` (the rest).

    Stages hand over positions and velocities through data files: tangential contact
    history starts afresh in every stage (a restart file would keep it but forbids adding
    the impactor or a plate).
    """
    return "\n".join(
        [
            D.header(numerics),
            "atom_style sphere",
            "boundary p fm p",
            "newton off",
            "atom_modify map array",
            f"read_data {parent.data}",
            f"set type 1 density/disc {D.fmt(bed.material.density)}",
            f"variable isbase atom (y<{D.fmt(bed.fixed_layer)})*(type==1)",
            "group base variable isbase",
            "group grains type 1",
            "group mobile subtract grains base",
            D.interactions(bed, numerics, gamma_s, multi=multi),
            "reset_timestep 0 time 0.0",
        ]
    )


def change_gravity(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    *,
    g: float,
    ramp_time: float,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Ramp gravity linearly from the parent's to `g` [m/s^2] over `ramp_time` [s], then relax.

    The relaxation runs with the extra preparation damping until the kinetic-energy
    threshold at the new gravity, then without it for 2 sqrt(r/g) (at most 0.25 s).
    """
    g0 = parent.g
    gamma_s = parent.gamma_s
    v_ref = math.sqrt(g0 * bed.r_mean)
    dt = time_step(bed, numerics, max(v_ref, 1e-3), gamma_s)
    t_g = _grav_time(bed, g)
    ramp = D.steps(ramp_time, dt)
    relax = D.steps(min(60 * t_g, 5.0), dt)
    free = D.steps(min(2 * t_g, 0.25), dt)
    thr = _ke_threshold(bed, g)

    def build(path: Path) -> tuple[str, int]:
        deck = "\n".join(
            [
                "# drft DEM stage: gravity ramp",
                _from_restart(parent, bed, numerics, gamma_s, multi=False),
                f"variable gnow equal {D.fmt(g0)}+({D.fmt(g - g0)})*((step<{ramp})*step/{ramp}+(step>={ramp}))",
                "fix grav mobile gravity v_gnow vector 0 -1 0",
                "fix nve mobile nve/sphere disc",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
                D.kinetic_energy_vars("mobile"),
                D.thermo(2000),
                f"run {ramp}",
                "unfix grav",
                f"fix grav mobile gravity {D.fmt(g)} vector 0 -1 0",
                _damping_fix(bed, "mobile"),
                D.settle_until("damped", thr, 0, relax),
                "unfix visc",
                "unfix viscrot",
                f"run {free}",
                _finish_bed_lines(),
            ]
        )
        return deck, ramp + relax + free

    def finish(path: Path) -> dict:
        return {**_bed_results(path, bed, g), "dt": dt}

    record = {"parent": parent.key, "g": g, "g_from": g0, "ramp_time": ramp_time, "gamma_s": gamma_s,
              "numerics": _numerics_key(numerics)}
    return _stage("gravity", record, build, finish, numerics, root, progress)


def add_cohesion(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    *,
    gamma_s: float,
    levels: int = 10,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Switch cohesion on gradually, in `levels` steps up to `gamma_s` [J/m^2], then relax.

    Cohesion comes in with the extra preparation damping on (the collapse of the contacts
    releases energy the paper's weak damping barely removes), the bed relaxes to the
    kinetic-energy threshold, the damping is removed and the bed relaxes undamped for
    2 sqrt(r/g), at most 0.25 s (notes section 5). The floor stays cohesionless.
    """
    g = parent.g
    if gamma_s == 0:
        return parent
    dt = time_step(bed, numerics, max(math.sqrt(g * bed.r_mean), 1e-3), gamma_s)
    m = bed.disc_mass(bed.r_mean)
    pull = 4 * math.pi * gamma_s * 0.5 * bed.r_mean
    t_coh = math.sqrt(bed.r_mean * m / max(pull, m * g))
    level_steps = D.steps(2 * t_coh, dt)
    t_g = _grav_time(bed, g)
    relax = D.steps(min(max(20 * t_g, 200 * t_coh), 5.0), dt)
    free = D.steps(min(2 * t_g, 0.25), dt)
    thr = _ke_threshold(bed, g)

    def build(path: Path) -> tuple[str, int]:
        ramp = []
        for k in range(1, levels + 1):
            model = D.contact_model(bed, gamma_s * k / levels)
            ramp += [f"pair_coeff * * {model}", f"run {level_steps}"]
        deck = "\n".join(
            [
                "# drft DEM stage: cohesion switched on",
                _from_restart(parent, bed, numerics, 0.0, multi=False),
                f"fix grav mobile gravity {D.fmt(g)} vector 0 -1 0",
                _damping_fix(bed, "mobile"),
                "fix nve mobile nve/sphere disc",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
                D.kinetic_energy_vars("mobile"),
                D.thermo(2000),
                *ramp,
                D.settle_until("damped", thr, 0, relax),
                "unfix visc",
                "unfix viscrot",
                f"run {free}",
                _finish_bed_lines(),
            ]
        )
        return deck, levels * level_steps + relax + free

    def finish(path: Path) -> dict:
        return {**_bed_results(path, bed, g), "dt": dt}

    record = {"parent": parent.key, "g": g, "gamma_s": gamma_s, "levels": levels,
              "numerics": _numerics_key(numerics)}
    return _stage("cohesion", record, build, finish, numerics, root, progress)


# ------------------------------------------------------------------------- impacts


def _bed_grains(parent: Stage) -> pd.DataFrame:
    grains = read_dump(parent.path / "bed.dump")
    return grains[grains["type"] == 1]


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


def run_impact(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    spec: ImpactSpec,
    *,
    ke_limit: float = 0.02,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Drop the disc into the parent bed and record its trajectory.

    The disc is released with its lowest point `spec.release_gap` above the local surface,
    with the velocity it would have after falling freely from `spec.drop_height` with
    initial velocity (v cos theta, -v sin theta); a Bennu run thus skips the 3.7 s flight.

    Output `trajectory.csv`, SI, one row per output interval: `t` (s, from release), `x`
    (unwrapped disc centre, m), `z` (centre height above the local surface, m), `phi`
    (rotation, counter-clockwise, rad), `u`, `w` (m/s), `omega` (rad/s, counter-clockwise),
    `contacts` (grains touching the disc, averaged over every step of the interval),
    `fx`, `fz` (contact force on the disc averaged over the interval, N per m).

    Raises:
        DemError: the bed's kinetic energy is above `ke_limit` times the impactor's, or
            the LAMMPS run failed.
    """
    g = parent.g
    gamma_s = parent.gamma_s
    a = spec.radius
    disc_ke = 0.5 * bed.disc_mass(a) * spec.speed**2
    bed_ke = parent.info["ke_per_grain"] * parent.info["n_grains"]
    if not bed_ke < ke_limit * disc_ke:
        raise DemError(
            f"bed {parent.key} is not at rest: its kinetic energy {bed_ke:.3g} J/m is "
            f"{bed_ke / disc_ke:.3g} of the impactor's (limit {ke_limit:g}); impact refused"
        )
    theta = math.radians(spec.angle_deg)
    u0 = spec.speed * math.cos(theta)
    w_top = -spec.speed * math.sin(theta)
    fall = spec.drop_height - spec.release_gap
    w0 = -math.sqrt(w_top**2 + 2 * g * fall)
    grains = _bed_grains(parent)
    x0 = spec.location * bed.width
    surface = local_surface(grains, bed.width, x0 + 2 * a, 3 * a, 2 * bed.r_max)
    y0 = _clear_release_height(grains, bed.width, x0, surface + a + spec.release_gap, a, spec.release_gap)
    t_unit = math.sqrt(a / g)
    v_ref = max(spec.speed, abs(w0))
    dt = time_step(bed, numerics, v_ref, gamma_s)
    every = D.steps(spec.output_interval * t_unit, dt)
    total = D.steps(spec.t_max * t_unit, dt)
    n_disc = int(grains["id"].max()) + 1
    # Earliest stop: after the disc could have reached the surface, plus half a time unit.
    min_steps = D.steps(0.5 * t_unit + spec.release_gap / abs(w0), dt)

    def build(path: Path) -> tuple[str, int]:
        deck = "\n".join(
            [
                "# drft DEM stage: impact",
                _from_restart(parent, bed, numerics, gamma_s, multi=True),
                f"create_atoms 2 single {D.fmt(x0)} {D.fmt(y0)} 0 units box",
                "group disc type 2",
                # Division by zero (a LAMMPS error) if create_atoms skipped the point.
                "variable ndisc equal 1/(count(disc)==1)",
                'print "impactor count check ${ndisc}"',
                f"set group disc diameter {D.fmt(2 * a)}",
                f"set group disc density/disc {D.fmt(bed.material.density)}",
                f"velocity disc set {D.fmt(u0)} {D.fmt(w0)} 0 units box",
                "group moving union mobile disc",
                f"fix grav moving gravity {D.fmt(g)} vector 0 -1 0",
                "fix nve moving nve/sphere disc",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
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
                f"fix avg all ave/time 1 {every} {every} v_nc v_fxd v_fyd v_om file avg.txt",
                f'fix snap all print {every} "$(step) $(time:%.9e) ${{xu}} ${{yd}} ${{ud}} ${{wd}} ${{om}}" '
                "file snap.txt screen no",
                "variable spd equal sqrt(v_ud^2+v_wd^2)",
                f"variable stop equal (step>{min_steps})*((v_spd<{D.fmt(spec.rest_speed * math.sqrt(g * a))})"
                f"+(v_yd>{D.fmt(a * (1 + spec.escape_height))})*(v_wd>0))",
                f"fix halt all halt {every} v_stop > 0.5 error continue message no",
                D.thermo(every * 10),
                f"run {total}",
            ]
        )
        return deck, total

    def finish(path: Path) -> dict:
        snap = np.loadtxt(path / "snap.txt", ndmin=2, comments="#")
        avg = np.loadtxt(path / "avg.txt", ndmin=2, comments="#")
        s = pd.DataFrame(snap, columns=["step", "t", "x", "z", "u", "w", "omega"])
        av = pd.DataFrame(avg, columns=["step", "contacts", "fx", "fz", "omega_mean"])
        row0 = pd.DataFrame(
            [{"step": 0, "t": 0.0, "x": x0, "z": y0 - surface, "u": u0, "w": w0, "omega": 0.0}]
        )
        s = pd.concat([row0, s[s["step"] > 0]], ignore_index=True)
        traj = s.merge(av, on="step", how="left").fillna({"contacts": 0.0, "fx": 0.0, "fz": 0.0, "omega_mean": 0.0})
        # phi from the interval means of omega: the exact sum of omega dt over the steps.
        dts = np.diff(traj["t"].to_numpy(), prepend=0.0)
        traj["phi"] = np.cumsum(traj["omega_mean"].to_numpy() * dts)
        traj = traj[["t", "x", "z", "phi", "u", "w", "omega", "contacts", "fx", "fz"]]
        if not np.isfinite(traj.to_numpy()).all():
            raise DemError("impact trajectory contains non-finite values")
        traj.to_csv(path / "trajectory.csv", index=False, float_format="%.9g")
        return {"dt": dt, "surface_height": surface, "release_x": x0, "release_z": y0 - surface,
                "u0": u0, "w0": w0, "t_unit": t_unit, "rows": int(len(traj)),
                "t_end": float(traj["t"].iloc[-1]), "bed_ke_fraction": bed_ke / disc_ke}

    record = {"parent": parent.key, "g": g, "gamma_s": gamma_s, "impact": spec,
              "numerics": _numerics_key(numerics)}
    return _stage("impact", record, build, finish, numerics, root, progress)


# -------------------------------------------------------------------- plate, tensile


def run_plate(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    spec: PlateSpec,
    *,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Drag a vertical plate at constant speed through the parent bed.

    The grains overlapping the plate are removed and replaced by a column of discs of
    radius `spec.particle_radius` moved with `fix move`. Output `plate.csv`: `t` (s),
    `displacement` (m), `depth_top`, `depth_bottom`, `depth_centroid` (m below the local
    surface), `fx`, `fz` (contact force on the plate averaged over the interval, N per m).
    """
    g = parent.g
    gamma_s = parent.gamma_s
    grains = _bed_grains(parent)
    x0 = spec.x0 * bed.width
    surface = local_surface(grains, bed.width, x0, 0.02, 2 * bed.r_max)
    top = surface - spec.top_depth
    bottom = top - spec.height
    if bottom < bed.fixed_layer + 2 * bed.r_max:
        raise DemError(
            f"plate bottom at {bottom:.4g} m is below the mobile bed (bed too shallow for "
            f"height {spec.height:g} m at top depth {spec.top_depth:g} m)"
        )
    rp = spec.particle_radius
    n_p = int(math.ceil(spec.height / rp)) + 1
    ys = np.linspace(bottom, top, n_p)
    dt = time_step(bed, numerics, max(spec.speed, math.sqrt(g * bed.r_mean)), gamma_s)
    duration = spec.distance / spec.speed
    total = D.steps(duration, dt)
    every = max(1, total // spec.samples)
    clear = bed.r_max + rp

    def build(path: Path) -> tuple[str, int]:
        create = [f"create_atoms 3 single {D.fmt(x0)} {D.fmt(y)} 0 units box" for y in ys]
        deck = "\n".join(
            [
                "# drft DEM stage: plate drag",
                _from_restart(parent, bed, numerics, gamma_s, multi=False),
                f"region hole block {D.fmt(x0 - clear)} {D.fmt(x0 + clear)} "
                f"{D.fmt(bottom - clear)} {D.fmt(top + clear)} -1 1 units box",
                "delete_atoms region hole",
                *create,
                "group plate type 3",
                f"set group plate diameter {D.fmt(2 * rp)}",
                f"set group plate density/disc {D.fmt(bed.material.density)}",
                "group mobile subtract mobile plate",
                f"fix grav mobile gravity {D.fmt(g)} vector 0 -1 0",
                "fix nve mobile nve/sphere disc",
                f"fix mv plate move linear {D.fmt(spec.speed)} 0 0",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
                D.kinetic_energy_vars("mobile"),
                "compute pf plate reduce sum fx fy",
                f"fix avg all ave/time 1 {every} {every} c_pf[1] c_pf[2] file plate.txt",
                D.thermo(every * 10),
                f"run {total}",
            ]
        )
        return deck, total

    def finish(path: Path) -> dict:
        raw = np.loadtxt(path / "plate.txt", ndmin=2, comments="#")
        t = raw[:, 0] * dt
        table = pd.DataFrame(
            {
                "t": t,
                "displacement": spec.speed * t,
                "depth_top": spec.top_depth,
                "depth_bottom": spec.top_depth + spec.height,
                "depth_centroid": spec.top_depth + 0.5 * spec.height,
                "fx": raw[:, 1],
                "fz": raw[:, 2],
            }
        )
        table.to_csv(path / "plate.csv", index=False, float_format="%.9g")
        return {"dt": dt, "surface_height": surface, "rows": int(len(table))}

    record = {"parent": parent.key, "g": g, "gamma_s": gamma_s, "plate": spec,
              "numerics": _numerics_key(numerics)}
    return _stage("plate", record, build, finish, numerics, root, progress)


def run_tensile(
    parent: Stage,
    bed: BedSpec,
    numerics: Numerics,
    spec: TensileSpec,
    *,
    root: Path | None = None,
    progress: Progress | None = None,
) -> Stage:
    """Pull the top layer of the parent bed up at constant speed, the bottom fixed.

    Gravity acts only on the grains between the layers, so the recorded force on the pulled
    layer is already net of its weight. Output `tensile.csv`: `t` (s), `displacement` (m),
    `force` (downward pull of the bed on the layer, averaged over the interval, N per m),
    `stress` (force over bed width times the nominal grain diameter 2 r_mean, Pa; the
    paper's normalisation).
    """
    g = parent.g
    gamma_s = parent.gamma_s
    surface = parent.info["surface_height"]
    depth = surface - bed.fixed_layer
    layer = min(spec.layer, 0.5 * depth)
    cut = surface - layer
    dt = time_step(bed, numerics, max(spec.speed, math.sqrt(g * bed.r_mean)), gamma_s)
    total = D.steps(spec.distance / spec.speed, dt)
    every = max(1, total // spec.samples)

    def build(path: Path) -> tuple[str, int]:
        deck = "\n".join(
            [
                "# drft DEM stage: tensile test",
                _from_restart(parent, bed, numerics, gamma_s, multi=False),
                f"variable istop atom y>{D.fmt(cut)}",
                "group top variable istop",
                "group top intersect top mobile",
                "group middle subtract mobile top",
                f"fix grav middle gravity {D.fmt(g)} vector 0 -1 0",
                "fix nve middle nve/sphere disc",
                f"fix mv top move linear 0 {D.fmt(spec.speed)} 0",
                "fix twod all enforce2d",
                f"timestep {dt:.6e}",
                D.kinetic_energy_vars("middle"),
                "compute tf top reduce sum fy",
                f"fix avg all ave/time 1 {every} {every} c_tf file tensile.txt",
                D.thermo(every * 10),
                f"run {total}",
            ]
        )
        return deck, total

    def finish(path: Path) -> dict:
        raw = np.loadtxt(path / "tensile.txt", ndmin=2, comments="#")
        t = raw[:, 0] * dt
        force = -raw[:, 1]
        table = pd.DataFrame(
            {"t": t, "displacement": spec.speed * t, "force": force,
             "stress": force / (bed.width * 2 * bed.r_mean)}
        )
        table.to_csv(path / "tensile.csv", index=False, float_format="%.9g")
        return {"dt": dt, "layer": layer, "rows": int(len(table)),
                "peak_force": float(table["force"].max()), "peak_stress": float(table["stress"].max())}

    record = {"parent": parent.key, "g": g, "gamma_s": gamma_s, "tensile": spec,
              "numerics": _numerics_key(numerics)}
    return _stage("tensile", record, build, finish, numerics, root, progress)


