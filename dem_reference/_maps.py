"""DEM behaviour maps: a grid of impacts (speed x angle) into one bed per gravity.

The same beds as the reference (same stage hashes, so a cache that holds the reference
reuses its beds); speeds are Earth speeds, Froude-scaled to each gravity exactly as the
DRFT sweep does, so a DEM map and a DRFT map share their grid and table schema.
`export_map` (in `_export`) writes `maps/` inside the bundled data folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from drft._errors import ParameterError
from drft._presets import GRAVITY, PAPER_GAMMA_S, froude_scaled_speed
from drft._sweep import PAPER_ANGLES, PAPER_SPEEDS

from ._cache import StageMissing, _read_stage_record, cache_root, lookup_only
from ._engine import DemError
from ._graph import StageCall, run_calls, run_serial
from ._impact import impact_time_step, run_impact
from ._params import ImpactSpec
from ._reference import DATA_DIR, REFERENCE_PLAN, ReferencePlan, _Graph

__all__ = [
    "MapPlan",
    "MAP_PLANS",
    "PAPER_MAP_PLANS",
    "run_map",
    "map_calls",
    "plan_map",
    "measured_cost",
    "MAP_DIR",
]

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
        gamma_s: gamma_s used as is at every gravity [J/m^2] (the paper's maps share their
            beds' gamma_s between gravities); None: `bennu_gamma_s` Bond-scaled.
        locations: release x of the disc, fractions of the bed width [-]; each cell of the
            map is an impact at every location (the paper averages three).
        t_max: impact run length [sqrt(a/g)], the same at every gravity (None: the
            reference plan's).
        keep_every: bundle every n-th trajectory sample (the stage keeps them all).
    """

    reference: ReferencePlan = REFERENCE_PLAN
    gravities: tuple[str, ...] = ("earth", "moon", "bennu")
    bennu_gamma_s: float = 0.0
    speeds_earth: tuple[float, ...] = PAPER_SPEEDS
    angles_deg: tuple[float, ...] = PAPER_ANGLES
    gamma_s: float | None = None
    locations: tuple[float, ...] = (0.3, 0.55, 0.8)
    t_max: float | None = None
    keep_every: int = 2

    def __post_init__(self) -> None:
        for name in self.gravities:
            if name not in GRAVITY:
                raise ParameterError("gravities", name, f"names from {sorted(GRAVITY)}")
        if not self.speeds_earth or not self.angles_deg:
            raise ParameterError("speeds_earth/angles_deg", "empty", "at least one speed and one angle")
        if not self.locations or not all(0 < x < 1 for x in self.locations):
            raise ParameterError(
                "locations", self.locations, "one or more fractions of the bed width in (0, 1)"
            )
        if self.gamma_s is not None and not (
            isinstance(self.gamma_s, (int, float))
            and not isinstance(self.gamma_s, bool)
            and 0 <= self.gamma_s < math.inf
        ):
            raise ParameterError("gamma_s", self.gamma_s, "[0, inf) J/m^2 (finite), or None")
        if self.keep_every < 1:
            raise ParameterError("keep_every", self.keep_every, "an integer >= 1")

    def cases(self) -> Iterator[tuple[str, float, float, float]]:
        """(gravity, Earth speed [m/s], angle [deg], location [-]) in computing order:
        location, gravity, angle, speed (a first pass over the map at one location is
        useful before the others)."""
        for loc in self.locations:
            for gravity in self.gravities:
                for angle in self.angles_deg:
                    for v in self.speeds_earth:
                        yield gravity, v, angle, loc

    def gamma_at(self, gravity: str) -> float:
        """gamma_s of the map's bed at `gravity` [J/m^2]."""
        if self.gamma_s is not None:
            return self.gamma_s
        return self.reference.gamma_s(gravity, self.bennu_gamma_s)


#: The bundled maps, cohesionless, every cell at the paper's three impact locations, Earth
#: and Moon on a 4 x 6 sub-grid of the paper's speeds and angles (144 impacts, about 70
#: minutes of 2 cores; a Moon impact costs 4 to 8 Earth ones);
#: `plan_map(PAPER_MAP_PLANS)` gives the cost of the full maps.
MAP_PLANS: tuple[MapPlan, ...] = (
    MapPlan(
        gravities=("earth",),
        gamma_s=0.0,
        speeds_earth=(1.0, 2.5, 4.5, 6.5),
        angles_deg=(20.0, 30.0, 40.0, 50.0, 60.0, 70.0),
        locations=(0.3, 0.55, 0.8),
    ),
    MapPlan(
        gravities=("moon",),
        gamma_s=0.0,
        speeds_earth=(1.0, 2.5, 4.5, 6.5),
        angles_deg=(20.0, 30.0, 40.0, 50.0, 60.0, 70.0),
        locations=(0.3, 0.55, 0.8),
    ),
)


def _impact_call(
    plan: MapPlan, r: _Graph, gravity: str, v_earth: float, angle: float, loc: float
) -> StageCall:
    g = GRAVITY[gravity]
    spec = ImpactSpec(
        speed=froude_scaled_speed(v_earth, g),
        angle_deg=angle,
        location=loc,
        t_max=plan.reference.t_max if plan.t_max is None else plan.t_max,
    )
    bed = r.bed(gravity, plan.gamma_at(gravity))
    return StageCall(
        run_impact, bed, (plan.reference.bed, plan.reference.numerics, spec), ranks=plan.reference.ranks
    )


def _label(plan: MapPlan, gravity: str, v: float, angle: float, loc: float) -> str:
    return (
        f"map {gravity} gamma_s {plan.gamma_at(gravity):g} v_earth {v:g} m/s angle {angle:g} deg loc {loc:g}"
    )


def map_calls(plans: Sequence[MapPlan] = MAP_PLANS) -> list[tuple[str, StageCall]]:
    """Every impact of the maps as a labelled `StageCall` (beds shared between plans)."""
    graphs: dict[ReferencePlan, _Graph] = {}
    out = []
    for plan, gravity, v, angle, loc in _all_cases(plans):
        r = graphs.setdefault(plan.reference, _Graph(plan.reference))
        out.append((_label(plan, gravity, v, angle, loc), _impact_call(plan, r, gravity, v, angle, loc)))
    return out


def _all_cases(plans: Sequence[MapPlan]) -> list[tuple[MapPlan, str, float, float, float]]:
    return [(p, *case) for p in plans for case in p.cases()]


def run_map(
    plans: Sequence[MapPlan] = MAP_PLANS,
    *,
    root: Path | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    log: Callable[[str], None] = print,
    client=None,
) -> list[str]:
    """Compute every impact of the maps not yet in the cache; return the failures.

    Resumable: finished impacts (and beds) are found by their hashes. A failed impact is
    listed, not turned into an outcome. With a Dask `client` (`make_client`) the impacts
    and their beds run as Dask tasks with their dependencies.
    """
    return run_calls(map_calls(plans), root=root, client=client, progress=progress, log=log)


#: The paper's behaviour maps (Fig. behavemap): 3 gravities x 4 gamma_s (the same at every
#: gravity) x 13 Froude-scaled speeds x 11 angles, each cell at three impact locations:
#: 5,148 impacts.
PAPER_MAP_PLANS: tuple[MapPlan, ...] = tuple(
    MapPlan(
        gravities=("earth", "moon", "bennu"),
        gamma_s=gs,
        speeds_earth=PAPER_SPEEDS,
        angles_deg=PAPER_ANGLES,
        locations=(0.3, 0.55, 0.8),
    )
    for gs in PAPER_GAMMA_S
)

#: Core-seconds per grain per step when the cache holds no measured impact (measured with
#: this LAMMPS build: about 3e6 particle-steps per second on one core).
DEFAULT_GRAIN_STEP_COST = 1.0 / 3e6


def measured_cost(root: Path | None = None) -> tuple[float, float, int]:
    """The cost model fitted to the impacts in the cache: core-seconds per grain-step
    (wall_s x ranks / (steps run x grains), median) and the median fraction of its planned
    steps an impact runs before its rest or escape event; with the number of stages used.
    Falls back to `DEFAULT_GRAIN_STEP_COST` and 1.0 when none has been measured."""
    root = Path(root) if root is not None else cache_root()
    costs, fractions = [], []
    for done in root.glob("impact-*/stage.json"):
        info = _read_stage_record(done)
        try:  # a record with a missing, non-numeric or non-finite field is not a measurement
            wall, run, steps = (float(info[k]) for k in ("wall_s", "steps_run", "steps"))
            ranks, n = float(info.get("ranks", 1)), float(info["bed"]["n_grains"]) + 1
        except (TypeError, KeyError, ValueError, AttributeError):
            continue
        if not all(math.isfinite(x) and x > 0 for x in (wall, ranks, run, steps, n)):
            continue
        costs.append(wall * ranks / (run * n))
        fractions.append(min(1.0, run / steps))
    if not costs:
        return DEFAULT_GRAIN_STEP_COST, 1.0, 0
    return float(np.median(costs)), float(np.median(fractions)), len(costs)


def plan_map(plans: Sequence[MapPlan] = PAPER_MAP_PLANS, *, root: Path | None = None) -> pd.DataFrame:
    """What computing `plans` would take: per gravity and gamma_s, the impacts, how many the
    cache already holds, and the predicted core-hours of the rest from `measured_cost`
    (steps t_max sqrt(a/g) / dt of each impact at its own time step, times grains).

    Columns: `gravity`, `gamma_s` [J/m^2], `impacts`, `cached`, `steps_per_impact` (median
    planned), `core_hours` (to compute what is missing), `cost_model_stages` (how many
    measured impacts the cost model rests on).
    """
    cost, fraction, n_measured = measured_cost(root)
    rows: dict[tuple[str, float], dict] = {}
    memo: dict = {}
    for (plan, gravity, *_), (_, call) in zip(_all_cases(plans), map_calls(plans), strict=True):
        key = (gravity, plan.gamma_at(gravity))
        row = rows.setdefault(
            key,
            {
                "gravity": gravity,
                "gamma_s": key[1],
                "impacts": 0,
                "cached": 0,
                "steps": [],
                "core_seconds": 0.0,
            },
        )
        row["impacts"] += 1
        bed, numerics, spec = call.args
        g = GRAVITY[gravity]
        steps = math.ceil(
            spec.t_max * math.sqrt(spec.radius / g) / impact_time_step(bed, numerics, spec, g, key[1])
        )
        row["steps"].append(steps)
        try:
            with lookup_only():
                run_serial(call, memo, root)
            row["cached"] += 1
        except (StageMissing, DemError):
            row["core_seconds"] += steps * fraction * (bed.n_grains + 1) * cost
    out = [
        {
            "gravity": r["gravity"],
            "gamma_s": r["gamma_s"],
            "impacts": r["impacts"],
            "cached": r["cached"],
            "steps_per_impact": int(np.median(r["steps"])),
            "core_hours": r["core_seconds"] / 3600,
            "cost_model_stages": n_measured,
        }
        for r in rows.values()
    ]
    return pd.DataFrame(out)
