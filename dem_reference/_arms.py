"""Why the DEM does not collapse: one-factor-at-a-time arms with impact ensembles.

Every arm starts each gravity's member from the *same* Earth bed (the reference's settled
bed, and its Bond-matched cohesive version) and changes one thing at a time against the
similarity-preserving null control (`dem_similarity.md`):

| arm | E | eta_n0 | bed at gravity g | what varies between gravities |
|---|---|---|---|---|
| A0 | proportional to g | proportional to sqrt(g) | similarity map | nothing (null control) |
| A1 | paper | proportional to sqrt(g) | map, relaxed under the law | stiffness Pi_E |
| A2 | proportional to g | paper | similarity map | damping Pi_eta |
| A12 | paper | paper | map, relaxed under the law | Pi_E and Pi_eta (2x2 design) |
| A3 | proportional to g | proportional to sqrt(g) | the paper's ramps and relaxation | bed history |
| A4 | paper | paper | the paper's ramps and relaxation | everything (the paper) |

Every arm shares the Earth member (at Earth, all six laws are the paper's), so an arm is
its Earth ensemble and its ensemble at another gravity, impact by impact at the same
release points: the paired differences are the between-gravity effect. Each member is at
Bo = inf and at the Bond-matched case. Impacts start from the bed's data file at every
gravity and in every arm (the handover that keeps the null control scale-free), record the
exact diagnostics of `run_impact`, and a bed prepared on the paper's fixed schedule is used
whether or not it passed the rest criterion (its rest record goes with each impact).
"""

from __future__ import annotations

import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd

from drft._errors import ParameterError
from drft._presets import GRAVITY, speed_from_froude

from ._engine import DemError, lammps_version
from ._graph import StageCall, run_calls, run_serial
from ._params import BedSpec, ImpactSpec, Numerics, as_record
from ._pipeline import (
    Stage,
    StageMissing,
    add_cohesion,
    cache_root,
    lookup_only,
    ramp_gravity,
    relax_bed,
    run_impact,
    settle_bed,
    similar_bed,
    similar_material,
)

__all__ = ["Arm", "ARMS", "ArmPlan", "ARM_PLAN", "arm_tasks", "run_arms", "export_arms", "ARMS_DIR"]

ARMS_DIR = Path(__file__).resolve().parent / "data" / "arms"


@dataclass(frozen=True)
class Arm:
    """One arm: which constants stay the paper's and how the bed reaches gravity g.

    Attributes:
        name: short name (A0 ... A4, A12).
        paper_e: E stays the paper's 64 GPa (else proportional to g).
        paper_eta: eta_n0 stays the paper's 500 1/s (else proportional to sqrt(g)).
        paper_protocol: the bed reaches g on the paper's schedule (`ramp_gravity`:
            1 s ramp to the Moon, then 10 s to Bennu, relaxed 1 s or 70 s) instead of the
            exact similarity map of the Earth bed.
        varies: what differs between gravities, in words.
    """

    name: str
    paper_e: bool
    paper_eta: bool
    paper_protocol: bool
    varies: str


ARMS: dict[str, Arm] = {
    a.name: a
    for a in (
        Arm("A0", False, False, False, "nothing (null control)"),
        Arm("A1", True, False, False, "stiffness Pi_E"),
        Arm("A2", False, True, False, "damping Pi_eta"),
        Arm("A12", True, True, False, "Pi_E and Pi_eta"),
        Arm("A3", False, False, True, "bed history (the paper's ramps and relaxation)"),
        Arm("A4", True, True, True, "everything (the paper)"),
    )
}

#: The paper's gravity schedule (section 2): (gravity, ramp duration [s]) from Earth, and
#: the relaxation after it [s].
PAPER_SCHEDULE: dict[str, tuple[tuple[tuple[str, float], ...], float]] = {
    "moon": ((("moon", 1.0),), 1.0),
    "bennu": ((("moon", 1.0), ("bennu", 10.0)), 70.0),
}


def _locations(n: int) -> tuple[float, ...]:
    # Half the spacing of the paper's three points (0.3, 0.55, 0.8 of the width), which
    # are members: 0.05 + k / 8.
    return tuple(round(0.05 + k / 8, 10) for k in range(n))


@dataclass(frozen=True)
class ArmPlan:
    """The arms experiment.

    Attributes:
        bed: the reference bed (L = `bed.length`); every arm starts from its Earth bed.
        numerics: time-step rules and MPI ranks (1: two runs at once on a 2-core box).
        froude, angle_deg: the disagreement case (paper Fig. DEM_traj).
        bennu_gamma_s: Bond cases as gamma_s on Bennu [J/m^2]; 0 is Bo = inf.
        locations: release points, fractions of the bed width (the ensemble).
        cells: (arm, gravity, bennu gamma_s) to run at the gravity besides the Earth
            member, in computing order.
        t_max: impact run length [sqrt(a/g)].
    """

    bed: BedSpec = field(default_factory=BedSpec)
    numerics: Numerics = field(default_factory=lambda: Numerics(ranks=1))
    froude: float = 5.50
    angle_deg: float = 20.0
    locations: tuple[float, ...] = _locations(8)
    cells: tuple[tuple[str, str, float], ...] = (
        ("A0", "moon", 0.0),
        ("A4", "moon", 0.0),
        ("A0", "moon", 0.1),
        ("A4", "moon", 0.1),
        ("A1", "moon", 0.0),
        ("A2", "moon", 0.0),
        ("A12", "moon", 0.0),
        ("A3", "moon", 0.0),
        ("A2", "bennu", 0.0),
        ("A3", "bennu", 0.0),
        ("A0", "bennu", 0.0),
        ("A1", "moon", 0.1),
        ("A2", "moon", 0.1),
        ("A12", "moon", 0.1),
        ("A3", "moon", 0.1),
    )
    t_max: float = 5.0

    def __post_init__(self) -> None:
        if len(self.locations) < 1:
            raise ParameterError("locations", self.locations, "at least one release point")
        for arm, gravity, gb in self.cells:
            if arm not in ARMS:
                raise ParameterError("cells", arm, f"arms {sorted(ARMS)}")
            if gravity not in GRAVITY or gravity == "earth":
                raise ParameterError(
                    "cells", gravity, "a gravity other than earth (earth is every arm's member)"
                )
            if gb < 0:
                raise ParameterError("cells", gb, "bennu gamma_s >= 0 J/m^2")

    def gamma_s(self, gravity: str, bennu_gamma: float) -> float:
        """gamma_s at `gravity` with the Bond number of `bennu_gamma` on Bennu [J/m^2]."""
        return bennu_gamma * GRAVITY[gravity] / GRAVITY["bennu"]


ARM_PLAN = ArmPlan()


def arm_material(plan: ArmPlan, arm: Arm, g: float):
    """The contact law of `arm` at gravity g [m/s^2]."""
    paper = plan.bed.material
    scaled = similar_material(paper, GRAVITY["earth"], g)
    return replace(
        scaled,
        youngs_modulus=paper.youngs_modulus if arm.paper_e else scaled.youngs_modulus,
        eta_n0=paper.eta_n0 if arm.paper_eta else scaled.eta_n0,
    )


class _ArmGraph:
    def __init__(self, plan: ArmPlan):
        self.plan = plan
        self._beds: dict[tuple, StageCall] = {}

    def earth(self, bennu_gamma: float) -> StageCall:
        """The Earth bed all arms start from (the reference's, shared cache stages)."""
        key = ("earth", bennu_gamma)
        if key not in self._beds:
            p = self.plan
            call = StageCall(settle_bed, None, (p.bed, p.numerics), {"g": GRAVITY["earth"]})
            if bennu_gamma > 0:
                call = StageCall(
                    add_cohesion, call, (p.bed, p.numerics), {"gamma_s": p.gamma_s("earth", bennu_gamma)}
                )
            self._beds[key] = call
        return self._beds[key]

    def member_bed(self, arm: Arm, gravity: str, bennu_gamma: float) -> tuple[StageCall, BedSpec]:
        p, g = self.plan, GRAVITY[gravity]
        spec = replace(p.bed, material=arm_material(p, arm, g))
        key = (arm.paper_e, arm.paper_eta, arm.paper_protocol, gravity, bennu_gamma)
        if key not in self._beds:
            earth = self.earth(bennu_gamma)
            if gravity == "earth":
                call = StageCall(similar_bed, earth, (spec, p.numerics), {"g": g})
            elif arm.paper_protocol:
                segments, relax = PAPER_SCHEDULE[gravity]
                call = StageCall(
                    ramp_gravity,
                    earth,
                    (spec, p.numerics),
                    {
                        "segments": tuple((GRAVITY[name], s) for name, s in segments),
                        "relax_s": relax,
                        "scale_material": not arm.paper_e,
                    },
                )
            else:
                call = StageCall(similar_bed, earth, (spec, p.numerics), {"g": g})
                if arm.paper_e:  # a stiffer law than similarity: relax the mapped bed under it
                    call = StageCall(relax_bed, call, (spec, p.numerics))
            self._beds[key] = call
        return self._beds[key], spec

    def impact(self, arm: Arm, gravity: str, bennu_gamma: float, loc: float) -> StageCall:
        p = self.plan
        bed, spec = self.member_bed(arm, gravity, bennu_gamma)
        imp = ImpactSpec(
            speed=speed_from_froude(p.froude, GRAVITY[gravity]),
            angle_deg=p.angle_deg,
            location=loc,
            t_max=p.t_max,
        )
        kw = {"keep_history": False, "diagnostics": True}
        if arm.paper_protocol:
            kw["require_rest"] = False
        return StageCall(run_impact, bed, (spec, p.numerics, imp), kw)


def _tasks(plan: ArmPlan) -> Iterator[tuple[str, StageCall]]:
    r = _ArmGraph(plan)
    gammas = sorted({gb for _, _, gb in plan.cells})
    # The Earth member of every arm first, then each cell's ensemble in the plan's order.
    for gb in gammas:
        for loc in plan.locations:
            yield f"arm earth earth bennu-gamma {gb} loc {loc}", r.impact(ARMS["A0"], "earth", gb, loc)
    for arm, gravity, gb in plan.cells:
        for loc in plan.locations:
            yield f"arm {arm} {gravity} bennu-gamma {gb} loc {loc}", r.impact(ARMS[arm], gravity, gb, loc)


def arm_tasks(plan: ArmPlan = ARM_PLAN, only: tuple[str, ...] | None = None) -> list[tuple[str, StageCall]]:
    """The plan's labelled `StageCall`s in computing order (`only`: label prefixes such as
    `("arm earth", "arm A0 moon")`)."""
    calls = list(_tasks(plan))
    if only:
        calls = [(label, c) for label, c in calls if label.startswith(tuple(only))]
    return calls


def parse_label(label: str) -> dict:
    """(arm, gravity, bennu_gamma, location) of a task label."""
    w = label.split()
    return {"arm": w[1], "gravity": w[2], "bennu_gamma_s": float(w[4]), "location": float(w[6])}


def run_arms(
    plan: ArmPlan = ARM_PLAN,
    *,
    root: Path | None = None,
    client=None,
    only: tuple[str, ...] | None = None,
    log: Callable[[str], None] = print,
) -> list[str]:
    """Compute every stage of `plan` not in the cache; return the failures (resumable)."""
    return run_calls(arm_tasks(plan, only), root=root, client=client, log=log)


def export_arms(
    plan: ArmPlan = ARM_PLAN,
    *,
    root: Path | None = None,
    out: Path = ARMS_DIR,
    command: str = "drft dem arms",
    replace: bool = False,
) -> dict:
    """Write the completed impacts of `plan` to `out` (`arm_runs.csv`, `arm_beds.csv`,
    `arm_trajectories.csv`, `provenance.json`), whole or not at all; return the provenance.

    Nothing is computed; stages not in the cache are listed under `missing`.

    Raises:
        DemError: `out` holds arm runs the cache does not and `replace` is False.
    """
    from ._reference import guard_bundled, impact_record, machine_record, stage_groups, swap_folder

    root = Path(root) if root is not None else cache_root()
    rows, traj, missing, memo = [], [], [], {}
    with lookup_only():
        for label, call in arm_tasks(plan):
            try:
                st = run_serial(call, memo, root)
            except StageMissing:
                missing.append(label)
                continue
            except DemError as exc:
                missing.append(f"{label} ({exc})")
                continue
            i = st.info
            rows.append(
                {
                    **parse_label(label),
                    **impact_record(st),
                    "disc_mass": math.pi
                    * i["impact"]["radius"] ** 2
                    * i["bed"]["length"]
                    * i["bed"]["material"]["density"],
                    "bed_at_rest": i["bed_at_rest"],
                    "bed_ke_ratio": i["bed_ke_ratio"],
                    **{
                        k: i[k]
                        for k in (
                            "contacts_start",
                            "contacts_end",
                            "contacts_broken",
                            "contacts_formed",
                            "disc_force_peak",
                            "energy_start",
                            "energy_dissipated",
                        )
                    },
                }
            )
            t = pd.read_csv(st.path / "trajectory.csv")
            t.insert(0, "run_id", f"impact-{st.key}")
            traj.append(t)
    beds = []
    for st in memo.values():
        if isinstance(st, Stage) and st.kind != "impact":
            i = st.info
            beds.append(
                {
                    "bed_id": st.key,
                    "stage": st.kind,
                    "parent": i.get("parent", ""),
                    "g": st.g,
                    "gamma_s": st.gamma_s,
                    "packing_fraction": i["packing_fraction"],
                    "ke_ratio": i["ke_ratio_final"],
                    "rest_rms_max": i["rest_rms_max"],
                    "rest_limit": i["rest_limit"],
                    "at_rest": i["at_rest"],
                    **stage_groups(st),
                    "wall_s": i["wall_s"],
                }
            )
    out = Path(out)
    if not replace:
        guard_bundled(out, ["arm_runs"], {r["run_id"] for r in rows}, root)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        pd.DataFrame(rows).to_csv(tmp / "arm_runs.csv", index=False, float_format="%.9g")
        pd.DataFrame(beds).to_csv(tmp / "arm_beds.csv", index=False, float_format="%.9g")
        tr = pd.concat(traj, ignore_index=True) if traj else pd.DataFrame()
        tr.to_csv(tmp / "arm_trajectories.csv", index=False, float_format="%.7g")
        prov = {
            "command": command,
            "plan": as_record(plan),
            "arms": {k: as_record(v) for k, v in ARMS.items()},
            "paper_schedule": PAPER_SCHEDULE,
            "impacts": len(rows),
            "missing": missing,
            "lammps": lammps_version(),
            "machine": machine_record(command),
            "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        (tmp / "provenance.json").write_text(json.dumps(prov, indent=2, default=str, allow_nan=False))
        swap_folder(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return prov
