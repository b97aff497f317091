"""The bundled reference: which beds, impacts, plates and tensile tests, and their export.

`run_reference` computes (or finds in the cache) every stage of the plan, in an order that
makes partial results useful: beds, the Earth and Moon disagreement-case impacts, the key
Bennu impact, tensile tests, Earth plates, the other Bennu impacts, Bennu plates, then
extra impactor locations. `export_reference` turns whatever
stages exist into the compact tables under `dem_reference/data/`, written whole (temporary
folder, then rename), with a provenance record.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from drft._presets import (
    GRAIN_DENSITY,
    GRAVITY,
    IMPACTOR_RADIUS,
    bond,
    froude,
    gravity_name,
    speed_from_froude,
)

from ._engine import DemError, lammps_version
from ._params import BedSpec, ImpactSpec, Numerics, PlateSpec, TensileSpec, as_record
from ._pipeline import (
    Stage,
    StageMissing,
    add_cohesion,
    cache_root,
    change_gravity,
    lookup_only,
    run_impact,
    run_plate,
    run_tensile,
    settle_bed,
)

__all__ = ["ReferencePlan", "REFERENCE_PLAN", "run_reference", "export_reference", "DATA_DIR"]

DATA_DIR = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True)
class ReferencePlan:
    """What the bundled reference contains.

    Attributes:
        bed: the bed (about 1200 grains, 160 mm wide, ~40 mm deep).
        numerics: time-step rules and MPI ranks.
        bennu_gamma_s: gamma_s on Bennu of the cohesive disagreement cases [J/m^2]; the same
            Bond numbers set gamma_s on Earth and the Moon (gamma_s proportional to g).
        froude, angle_deg: the disagreement case (paper Fig. DEM_traj).
        locations: impactor release x, fractions of the bed width; the first is run for
            every case before the others.
        moon_ramp, bennu_ramp: gravity ramp durations Earth->Moon, Moon->Bennu [s] (paper 1 s
            and 10 s; shorter here, the beds then relax to a kinetic-energy threshold).
        plate_earth, plate_bennu: (gamma_s [J/m^2], speeds [m/s], distance [m]) per series.
        tensile: (gravity name, gamma_s [J/m^2]) of the tensile tests.
        t_max: longest impact run per gravity, in sqrt(a/g) (Bennu is capped lower: its
            time unit is 11 s, 2.2e6 steps of 5 us, about 10 to 30 minutes of 2 cores each).
    """

    bed: BedSpec = field(default_factory=BedSpec)
    numerics: Numerics = field(default_factory=lambda: Numerics(ranks=2))
    bennu_gamma_s: tuple[float, ...] = (0.1, 0.2)
    froude: float = 5.50
    angle_deg: float = 20.0
    locations: tuple[float, ...] = (0.3, 0.55, 0.8)
    moon_ramp: float = 0.25
    bennu_ramp: float = 2.0
    plates: tuple[tuple[str, float, tuple[float, ...], float], ...] = (
        ("earth", 0.0, (0.02, 0.2, 0.5, 1.0), 0.01),
        ("earth", 1.0, (0.02, 0.2, 0.5, 1.0), 0.01),
        ("bennu", 0.0, (0.51e-3, 2.53e-3, 25.3e-3), 0.003),
        ("bennu", 0.2, (0.51e-3, 2.53e-3, 25.3e-3), 0.003),
    )
    t_max: tuple[tuple[str, float], ...] = (("earth", 5.0), ("moon", 5.0), ("bennu", 3.0))
    tensile: tuple[tuple[str, float], ...] = (
        ("earth", 0.0),  # cohesionless control: the noise floor of the protocol
        ("earth", 0.1),
        ("earth", 1.0),
        ("earth", 10.0),
        ("earth", 100.0),
        ("bennu", 0.1),
        ("bennu", 0.2),
    )

    def gamma_s(self, gravity: str, bennu_gamma: float) -> float:
        """gamma_s at `gravity` with the Bond number of `bennu_gamma` on Bennu [J/m^2]."""
        return bennu_gamma * GRAVITY[gravity] / GRAVITY["bennu"]


REFERENCE_PLAN = ReferencePlan()

Progress = Callable[[str, int, int], None]


class _Runner:
    def __init__(self, plan: ReferencePlan, root: Path | None, progress: Progress | None):
        self.plan, self.root, self.progress = plan, root, progress
        self._beds: dict[tuple[str, float], Stage] = {}

    def base(self, gravity: str) -> Stage:
        key = (gravity, 0.0)
        if key not in self._beds:
            p, kw = self.plan, {"root": self.root, "progress": self.progress}
            if gravity == "earth":
                st = settle_bed(p.bed, p.numerics, g=GRAVITY["earth"], **kw)
            elif gravity == "moon":
                st = change_gravity(self.base("earth"), p.bed, p.numerics, g=GRAVITY["moon"], ramp_time=p.moon_ramp, **kw)
            else:
                st = change_gravity(self.base("moon"), p.bed, p.numerics, g=GRAVITY["bennu"], ramp_time=p.bennu_ramp, **kw)
            self._beds[key] = st
        return self._beds[key]

    def bed(self, gravity: str, gamma_s: float) -> Stage:
        key = (gravity, gamma_s)
        if key not in self._beds:
            self._beds[key] = add_cohesion(
                self.base(gravity), self.plan.bed, self.plan.numerics, gamma_s=gamma_s,
                root=self.root, progress=self.progress,
            )
        return self._beds[key]


def _tasks(plan: ReferencePlan, r: _Runner) -> Iterator[tuple[str, Callable[[], Stage]]]:
    cases = (0.0, *plan.bennu_gamma_s)

    def impact(gravity: str, bennu_gamma: float, loc: float) -> Callable[[], Stage]:
        def go() -> Stage:
            g = GRAVITY[gravity]
            gs = plan.gamma_s(gravity, bennu_gamma)
            spec = ImpactSpec(speed=speed_from_froude(plan.froude, g), angle_deg=plan.angle_deg, location=loc,
                              t_max=dict(plan.t_max)[gravity])
            return run_impact(r.bed(gravity, gs), plan.bed, plan.numerics, spec, root=r.root, progress=r.progress)
        return go

    for gravity in ("earth", "moon", "bennu"):
        yield f"bed {gravity}", lambda gravity=gravity: r.base(gravity)
    loc0 = plan.locations[0]
    for gravity in ("earth", "moon"):
        for gb in cases:
            yield f"impact {gravity} bennu-gamma {gb} loc {loc0}", impact(gravity, gb, loc0)

    def tensile(gravity: str, gs: float) -> Callable[[], Stage]:
        def go() -> Stage:
            return run_tensile(r.bed(gravity, gs), plan.bed, plan.numerics, TensileSpec(), root=r.root,
                               progress=r.progress)
        return go

    def plate(gravity: str, gs: float, v: float, dist: float) -> Callable[[], Stage]:
        def go() -> Stage:
            spec = PlateSpec(speed=v, distance=dist)
            return run_plate(r.bed(gravity, gs), plan.bed, plan.numerics, spec, root=r.root, progress=r.progress)
        return go

    # Bennu impacts cost tens of minutes each: the key case first, then the cheap tensile tests
    # and Earth plates, then the other Bennu impacts, then the (slow) Bennu plates.
    first, *rest_gammas = plan.bennu_gamma_s
    yield f"impact bennu gamma {first} loc {loc0}", impact("bennu", first, loc0)
    for gravity, gs in plan.tensile:
        yield f"tensile {gravity} gamma {gs}", tensile(gravity, gs)
    plates = [(gravity, gs, v, dist) for gravity, gs, speeds, dist in plan.plates for v in speeds]
    for gravity, gs, v, dist in plates:
        if gravity != "bennu":
            yield f"plate {gravity} gamma {gs} v {v}", plate(gravity, gs, v, dist)
    for gb in (0.0, *rest_gammas):
        yield f"impact bennu gamma {gb} loc {loc0}", impact("bennu", gb, loc0)
    for gravity, gs, v, dist in plates:
        if gravity == "bennu":
            yield f"plate {gravity} gamma {gs} v {v}", plate(gravity, gs, v, dist)
    for loc in plan.locations[1:]:
        for gravity in ("earth", "moon", "bennu"):
            for gb in cases:
                yield f"impact {gravity} bennu-gamma {gb} loc {loc}", impact(gravity, gb, loc)


def run_reference(
    plan: ReferencePlan = REFERENCE_PLAN,
    *,
    root: Path | None = None,
    progress: Progress | None = None,
    log: Callable[[str], None] = print,
    keep_going: bool = True,
) -> list[str]:
    """Compute every stage of `plan` that is not in the cache; return the failures.

    Resumable: completed stages are found by their hashes and skipped.
    """
    r = _Runner(plan, root, progress)
    failures = []
    for label, task in _tasks(plan, r):
        t0 = time.time()
        try:
            st = task()
        except DemError as exc:
            failures.append(f"{label}: {exc}")
            log(f"FAILED {label}: {exc}")
            if not keep_going:
                raise
            continue
        log(f"done {label} [{st.kind} {st.key}] in {time.time() - t0:.0f} s (stage wall {st.info['wall_s']:.0f} s)")
    return failures


def export_reference(
    plan: ReferencePlan = REFERENCE_PLAN,
    *,
    root: Path | None = None,
    out: Path = DATA_DIR,
    command: str = "drft dem reference",
    replace: bool = False,
) -> dict:
    """Write the tables of every completed stage of `plan` to `out`; return the provenance.

    Stages not yet computed are listed under `missing` in `provenance.json`. Nothing is
    computed here: stages are looked up in the cache with the same hashes `run_reference`
    uses, so a stage is found only if it is complete. A `maps/` folder in `out` is kept.

    Raises:
        DemError: `out` already holds runs that the cache does not (a fresh machine, another
            cache folder) and `replace` is False: exporting would lose them.
    """
    root = Path(root) if root is not None else cache_root()
    stages: list[Stage] = []
    missing: list[str] = []
    r = _Runner(plan, root, None)
    with lookup_only():
        for label, task in _tasks(plan, r):
            try:
                stages.append(task())
            except StageMissing:
                missing.append(label)
            except DemError as exc:  # refused before any run (a plate too deep, a bed not at rest)
                missing.append(f"{label} ({exc})")

    out = Path(out)
    if not replace:
        kept = {f"{s.kind}-{s.key}" for s in stages}
        bundled: set[str] = set()
        for name in ("impact_runs", "plate_runs", "tensile_runs"):
            try:
                bundled |= set(pd.read_csv(out / f"{name}.csv")["run_id"])
            except (FileNotFoundError, pd.errors.EmptyDataError, KeyError):
                pass
        lost = sorted(bundled - kept)
        if lost:
            raise DemError(
                f"export to {out} would drop {len(lost)} bundled runs that the cache {root} does not hold "
                f"(e.g. {lost[0]}); compute them first (`drft dem reference`) or export with replace=True "
                "(`--replace`)"
            )
    tmp = out.parent / f".{out.name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "decks").mkdir(parents=True)
    if (out / "maps").is_dir():  # the DEM maps are exported on their own (`export_map`): keep them
        shutil.copytree(out / "maps", tmp / "maps")
    beds = {}
    for st in list(r._beds.values()):
        beds[st.key] = st
    bed_rows = []
    for st in beds.values():
        i = st.info
        bed_rows.append({
            "bed_id": st.key, "stage": st.kind, "gravity": gravity_name(st.g), "g": st.g,
            "gamma_s": st.gamma_s, "bond": bond(st.gamma_s, st.g), "n_grains": i["n_grains"],
            "packing_fraction": i["packing_fraction"], "surface_height": i["surface_height"],
            "surface_roughness": i["surface_roughness"], "ke_per_grain": i["ke_per_grain"],
            "ke_ratio": i["ke_ratio_final"], "dt": i["dt"], "wall_s": i["wall_s"],
        })
        shutil.copy(st.path / "in.lammps", tmp / "decks" / f"{st.kind}-{st.key}.lammps")
    impacts, traj, plates, plate_rows, tens, tens_rows = [], [], [], [], [], []
    for st in stages:
        i = st.info
        if st.kind == "impact":
            t = pd.read_csv(st.path / "trajectory.csv")
            t.insert(0, "run_id", f"impact-{st.key}")
            traj.append(t)
            impacts.append(impact_record(st))
        elif st.kind == "plate":
            run_id = f"plate-{st.key}"
            t = pd.read_csv(st.path / "plate.csv")
            t.insert(0, "run_id", run_id)
            plates.append(t)
            spec = i["plate"]
            plate_rows.append({"run_id": run_id, "bed_id": i["parent"], "gravity": gravity_name(st.g), "g": st.g,
                               "gamma_s": st.gamma_s, "speed": spec["speed"], "height": spec["height"],
                               "top_depth": spec["top_depth"], "distance": spec["distance"], "dt": i["dt"],
                               "rows": i["rows"], "wall_s": i["wall_s"]})
        elif st.kind == "tensile":
            run_id = f"tensile-{st.key}"
            t = pd.read_csv(st.path / "tensile.csv")
            t.insert(0, "run_id", run_id)
            # The stage keeps every sample (the peak comes from them); bundle at most ~1000.
            tens.append(t.iloc[:: max(1, len(t) // 1000)])
            spec = i["tensile"]
            tens_rows.append({"run_id": run_id, "bed_id": i["parent"], "gravity": gravity_name(st.g), "g": st.g,
                              "gamma_s": st.gamma_s, "speed": spec["speed"], "layer": i["layer"],
                              "peak_force": i["peak_force"], "peak_stress": i["peak_stress"],
                              "initial_force": float(t["force"].iloc[0]), "final_force": float(t["force"].iloc[-1]),
                              "dt": i["dt"],
                              "rows": i["rows"], "wall_s": i["wall_s"]})
        shutil.copy(st.path / "in.lammps", tmp / "decks" / f"{st.kind}-{st.key}.lammps")

    def write(name: str, frames: list | pd.DataFrame) -> None:
        df = frames if isinstance(frames, pd.DataFrame) else (pd.concat(frames, ignore_index=True) if frames else pd.DataFrame())
        df.to_csv(tmp / name, index=False, float_format="%.9g")

    write("beds.csv", pd.DataFrame(bed_rows))
    write("impact_runs.csv", pd.DataFrame(impacts))
    write("impact_trajectories.csv", traj)
    write("plate_runs.csv", pd.DataFrame(plate_rows))
    write("plate_records.csv", plates)
    write("tensile_runs.csv", pd.DataFrame(tens_rows))
    write("tensile_records.csv", tens)
    provenance = {
        **machine_record(command),
        "plan": as_record(plan),
        "wall_s_total": sum(s.info["wall_s"] for s in [*beds.values(), *stages]),
        "stages": {s.key: {"kind": s.kind, "wall_s": s.info["wall_s"], "date": s.info.get("date")}
                   for s in [*beds.values(), *stages]},
        "missing": missing,
        "constants": {"impactor_radius": IMPACTOR_RADIUS, "density": GRAIN_DENSITY, "gravity": GRAVITY},
        "units": "SI: m, s, kg, N; 2D LAMMPS forces and masses are per metre out of plane",
    }
    (tmp / "provenance.json").write_text(json.dumps(provenance, indent=2, default=str))
    swap_folder(tmp, out)
    return provenance


def impact_record(st: Stage) -> dict:
    """One row of `impact_runs.csv` (and of the maps' `map_runs.csv`) for an impact stage (SI)."""
    i, spec = st.info, st.info["impact"]
    return {
        "run_id": f"impact-{st.key}", "bed_id": i["parent"], "gravity": gravity_name(st.g), "g": st.g,
        "gamma_s": st.gamma_s, "bond": bond(st.gamma_s, st.g), "location": spec["location"],
        "speed": spec["speed"], "froude": froude(spec["speed"], st.g), "angle_deg": spec["angle_deg"],
        "radius": spec["radius"], "surface_height": i["surface_height"], "release_x": i["release_x"],
        "release_z": i["release_z"], "u0": i["u0"], "w0": i["w0"], "dt": i["dt"], "rows": i["rows"],
        "t_end": i["t_end"], "t_unit": i["t_unit"], "bed_ke_fraction": i["bed_ke_fraction"],
        "wall_s": i["wall_s"],
    }


def machine_record(command: str) -> dict:
    """Where and how an export was made: command, LAMMPS and Python versions, platform, date."""
    return {"command": command, "lammps_version": lammps_version(), "python": sys.version.split()[0],
            "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def swap_folder(tmp: Path, out: Path) -> None:
    """Put the finished folder `tmp` in place of `out`, which is never left half written."""
    old = out.parent / f".{out.name}.old{os.getpid()}"
    if out.exists():
        out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)


