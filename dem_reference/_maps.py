"""DEM behaviour maps: a grid of impacts (speed x angle) into one bed per gravity.

The same beds as the reference (same stage hashes, so a cache that holds the reference
reuses its beds); speeds are Earth speeds, Froude-scaled to each gravity exactly as the
DRFT sweep does, so a DEM map and a DRFT map share their grid and table schema.
`export_map` writes `maps/` inside the bundled data folder, whole or not at all.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from drft._errors import ParameterError
from drft._presets import GRAVITY, froude_scaled_speed

from ._engine import DemError
from ._params import ImpactSpec, as_record
from ._pipeline import Stage, StageMissing, cache_root, lookup_only, run_impact
from ._reference import (
    COLUMN_UNITS,
    DATA_DIR,
    REFERENCE_PLAN,
    ReferencePlan,
    _Runner,
    classifier_version,
    guard_bundled,
    impact_record,
    machine_record,
    swap_folder,
)

__all__ = ["MapPlan", "MAP_PLANS", "run_map", "export_map", "MAP_DIR"]

MAP_DIR = DATA_DIR / "maps"


@dataclass(frozen=True)
class MapPlan:
    """A DEM behaviour map.

    Attributes:
        reference: the reference plan whose beds (and numerics) the map uses.
        gravities: gravity names, in the order they are computed.
        bennu_gamma_s: gamma_s on Bennu setting the Bond number [J/m^2] (0: cohesionless);
            gamma_s at the other gravities is scaled with g, as in the reference.
        speeds_earth: Earth impact speeds [m/s]; v* = v sqrt(g*/g_E) elsewhere (equal Fr).
        angles_deg: impact angles from the horizontal [deg].
        location: release x as a fraction of the bed width [-].
        t_max: impact run length [sqrt(a/g)], the same at every gravity (None: the
            reference plan's).
        keep_every: bundle every n-th trajectory sample (the stage keeps them all).
    """

    reference: ReferencePlan = REFERENCE_PLAN
    gravities: tuple[str, ...] = ("earth", "moon")
    bennu_gamma_s: float = 0.0
    speeds_earth: tuple[float, ...] = (1.0, 2.0, 3.0, 4.5, 6.0)
    angles_deg: tuple[float, ...] = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0)
    location: float = 0.3
    t_max: float | None = None
    keep_every: int = 2

    def __post_init__(self) -> None:
        for name in self.gravities:
            if name not in GRAVITY:
                raise ParameterError("gravities", name, f"names from {sorted(GRAVITY)}")
        if not self.speeds_earth or not self.angles_deg:
            raise ParameterError("speeds_earth/angles_deg", "empty", "at least one speed and one angle")
        if self.keep_every < 1:
            raise ParameterError("keep_every", self.keep_every, "an integer >= 1")

    def cases(self) -> Iterator[tuple[str, float, float]]:
        """(gravity, Earth speed [m/s], angle [deg]) in computing order: gravity, angle, speed."""
        for gravity in self.gravities:
            for angle in self.angles_deg:
                for v in self.speeds_earth:
                    yield gravity, v, angle


#: The bundled maps: cohesionless at Earth and Moon on a 5 x 6 grid, then a cheaper 3 x 3
#: grid at Bo = 9.37e-5 (gamma_s 0.1 J/m^2 on Bennu; cohesive Earth steps are 7x shorter)
#: at Earth, Moon and Bennu (Bennu impacts take 10 to 15 minutes each on 2 cores).
MAP_PLANS: tuple[MapPlan, ...] = (
    MapPlan(),
    MapPlan(gravities=("earth", "moon", "bennu"), bennu_gamma_s=0.1, speeds_earth=(1.0, 2.0, 4.5),
            angles_deg=(20.0, 40.0, 60.0)),
)


def _impact_task(plan: MapPlan, r: _Runner, gravity: str, v_earth: float, angle: float) -> Callable[[], Stage]:
    def go() -> Stage:
        g = GRAVITY[gravity]
        spec = ImpactSpec(speed=froude_scaled_speed(v_earth, g), angle_deg=angle, location=plan.location,
                          t_max=plan.reference.t_max if plan.t_max is None else plan.t_max)
        bed = r.bed(gravity, plan.reference.gamma_s(gravity, plan.bennu_gamma_s))
        return run_impact(bed, plan.reference.bed, plan.reference.numerics, spec, root=r.root, progress=r.progress)
    return go


def _all_cases(plans: Sequence[MapPlan]) -> list[tuple[MapPlan, str, float, float]]:
    return [(p, *case) for p in plans for case in p.cases()]


def run_map(plans: Sequence[MapPlan] = MAP_PLANS, *, root: Path | None = None,
            progress: Callable[[str, int, int], None] | None = None,
            log: Callable[[str], None] = print) -> list[str]:
    """Compute every impact of the maps not yet in the cache; return the failures.

    Resumable: finished impacts (and beds) are found by their hashes. A failed impact is
    listed, not turned into an outcome.
    """
    runners: dict[int, _Runner] = {}
    failures = []
    cases = _all_cases(plans)
    for i, (plan, gravity, v, angle) in enumerate(cases, 1):
        r = runners.setdefault(id(plan.reference), _Runner(plan.reference, root, progress))
        label = f"map {gravity} bennu-gamma {plan.bennu_gamma_s:g} v_earth {v:g} m/s angle {angle:g} deg"
        t0 = time.time()
        try:
            st = _impact_task(plan, r, gravity, v, angle)()
        except DemError as exc:
            failures.append(f"{label}: {exc}")
            log(f"FAILED {label}: {exc}")
            continue
        log(f"[{i}/{len(cases)}] done {label} [{st.key}] in {time.time() - t0:.0f} s")
    return failures


def export_map(plans: Sequence[MapPlan] = MAP_PLANS, *, root: Path | None = None, out: Path = MAP_DIR,
               command: str = "drft dem map", replace: bool = False) -> dict:
    """Write the maps' completed impacts to `out` (`map_runs.csv`, `map_trajectories.csv`,
    `provenance.json`); nothing is computed. Returns the provenance (with `missing`).

    Raises:
        DemError: `out` already holds map runs that the cache does not (a fresh machine, an
            empty cache) and `replace` is False: exporting would lose them.
    """
    root = Path(root) if root is not None else cache_root()
    runners: dict[int, _Runner] = {}
    runs, traj, missing, walls = [], [], [], {}
    with lookup_only():
        for plan, gravity, v, angle in _all_cases(plans):
            r = runners.setdefault(id(plan.reference), _Runner(plan.reference, root, None))
            try:
                st = _impact_task(plan, r, gravity, v, angle)()
            except (StageMissing, DemError) as exc:  # DemError: refused before any run (bed not at rest)
                label = f"{gravity} bennu-gamma {plan.bennu_gamma_s:g} v_earth {v:g} angle {angle:g}"
                missing.append(label if isinstance(exc, StageMissing) else f"{label} ({exc})")
                continue
            row = {**impact_record(st), "speed_earth": v}
            t = pd.read_csv(st.path / "trajectory.csv").iloc[:: plan.keep_every]
            t.insert(0, "run_id", row["run_id"])
            traj.append(t)
            walls[st.key] = row["wall_s"]
            runs.append(row)
    out = Path(out)
    if not replace:
        guard_bundled(out, ["map_runs"], {r["run_id"] for r in runs}, root)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    pd.DataFrame(runs).to_csv(tmp / "map_runs.csv", index=False, float_format="%.9g")
    (pd.concat(traj, ignore_index=True) if traj else pd.DataFrame()).to_csv(
        tmp / "map_trajectories.csv", index=False, float_format="%.7g")
    provenance = {
        **machine_record(command), "plans": [as_record(p) for p in plans], "wall_s_total": sum(walls.values()),
        "missing": missing, "units": "SI: m, s; trajectories every keep_every-th sample of the stage",
        "classifier": classifier_version(), "columns": COLUMN_UNITS,
    }
    (tmp / "provenance.json").write_text(json.dumps(provenance, indent=2, default=str))
    swap_folder(tmp, out)
    return provenance
