"""Why the DEM does not collapse: one-factor-at-a-time arms with impact ensembles.

Every arm starts each gravity's member from the *same* Earth bed (the reference's settled
bed, and its Bond-matched cohesive version) and changes one thing at a time against the
similarity-preserving null control (docs/dem.md, "Similarity: the groups"):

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

`ARM_PLANS` holds the main series and its replications (`ArmPlan.name`): a second bed seed,
L = 2 r_mean, and the stiffness arms with E reached in steps (`relax_bed(stiffen_chunks)`)
so the stiffened bed keeps its packing. Statistics pair impacts only within a series.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from drft._errors import ParameterError
from drft._presets import GRAVITY, speed_from_froude

from ._graph import StageCall, pin_deck, run_calls
from ._params import QUASI_STATIC_FROUDE, BedSpec, ImpactSpec, Numerics, PlateSpec, check_ranks
from ._pipeline import (
    add_cohesion,
    ramp_gravity,
    relax_bed,
    run_impact,
    run_plate,
    settle_bed,
    similar_bed,
    similar_material,
)

__all__ = [
    "Arm",
    "ARMS",
    "ArmPlan",
    "ARM_PLAN",
    "ARM_PLAN_SEED",
    "ARM_PLAN_LENGTH",
    "ARM_PLAN_STIFFEN",
    "ARM_PLAN_DT2",
    "ARM_PLAN_DT2K",
    "ARM_PLAN_PLATES",
    "ARM_PLAN_LENGTH_FIXED",
    "BUNDLED_DECK",
    "ARM_PLAN_BIG",
    "ARM_PLAN_BENNU",
    "ARM_PLANS",
    "arm_tasks",
    "run_arms",
    "ARMS_DIR",
]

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
        numerics: time-step rules.
        ranks: MPI ranks of each LAMMPS run (1: two runs at once on a 2-core box); how
            the stages run, not what they compute (`StageCall.ranks`).
        froude, angle_deg: the disagreement case (paper Fig. DEM_traj).
        bennu_gamma_s: Bond cases as gamma_s on Bennu [J/m^2]; 0 is Bo = inf.
        locations: release points, fractions of the bed width (the ensemble).
        cells: (arm, gravity, bennu gamma_s) to run at the gravity besides the Earth
            member, in computing order.
        t_max: impact run length [sqrt(a/g)].
        name: the series this plan is (a word; `main` is the bundled plan, others are
            replications on another bed: a seed, another L). Labels and exported rows
            carry it; statistics pair impacts only within a series.
        relax_length: None: the arms start from the poured bed (L = `bed.length`); a
            length [m]: from the poured bed re-equilibrated at this L (`relax_bed`, the
            reference's L variant), so only L differs from the main series.
        plates: plate-drag series in an arm's bed: (arm, gravity, bennu gamma_s, top
            depths [m], plate Froude numbers v / sqrt(g h) [-]), every depth at every
            Froude number (`PlateSpec` defaults otherwise), for DRFT with alpha and
            lambda measured in the very bed the impacts start from.
        plate_height: plate height h of those series [m] (the reference's 10 mm).
        stiffen_chunks: 0: an arm with the paper's E switches the mapped bed to it at once
            before relaxing (the main series); n > 0: in n geometric steps
            (`relax_bed(stiffen_chunks=n)`), so the bed keeps its packing; its impacts
            then use the bed whether or not it passed the rest criterion.
        impact_numerics: None: impacts run with `numerics`, as the beds; otherwise these
            (a time-step convergence series: the same beds, impacts at dt / 2).
        bed_size: None: the reference bed; (grains, width [m]): a bed of that size poured
            with the same protocol (a domain-size series).
        deck: None: this code's deck version; a number: the series was computed with that
            earlier deck version (`dem_reference._decks.DECK_VERSION`), and its stages are
            only looked up, never computed (deck 5 froze the fixed layer with its spin).
    """

    bed: BedSpec = field(default_factory=BedSpec)
    numerics: Numerics = field(default_factory=Numerics)
    ranks: int = 1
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
    name: str = "main"
    relax_length: float | None = None
    plates: tuple[tuple[str, str, float, tuple[float, ...], tuple[float, ...]], ...] = ()
    plate_height: float = 0.01
    stiffen_chunks: int = 0
    impact_numerics: Numerics | None = None
    bed_size: tuple[int, float] | None = None
    deck: int | None = None

    def __post_init__(self) -> None:
        if not self.name or " " in self.name:
            raise ParameterError("name", self.name, "a non-empty word (no spaces)")
        check_ranks(self.ranks)
        if not (isinstance(self.stiffen_chunks, int) and self.stiffen_chunks >= 0):
            raise ParameterError("stiffen_chunks", self.stiffen_chunks, "an integer >= 0")
        if not self.plate_height > 0:
            raise ParameterError("plate_height", self.plate_height, "> 0 m")
        if self.bed_size is not None and not (
            isinstance(self.bed_size, tuple)
            and len(self.bed_size) == 2
            and self.bed_size[0] > 0
            and self.bed_size[1] > 0
        ):
            raise ParameterError("bed_size", self.bed_size, "None or (grains > 0, width > 0 m)")
        if self.relax_length is not None and not self.relax_length > 0:
            raise ParameterError("relax_length", self.relax_length, "None or > 0 m")
        for arm, gravity, gb, depths, frs in self.plates:
            if arm not in ARMS or gravity not in GRAVITY or gb < 0 or not depths or not frs:
                raise ParameterError(
                    "plates",
                    (arm, gravity, gb, depths, frs),
                    f"(arm in {sorted(ARMS)}, gravity, bennu gamma_s >= 0, top depths, plate Froude numbers)",
                )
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


#: The bundled series (main, seed2, L2r, Eramp, and the dt2 convergence series) were computed
#: with deck 5, whose fixed layer kept the spin it had when frozen; they are looked up as
#: they are. New series (and the L2r rerun, `L2r6`) run with this code's deck.
BUNDLED_DECK = 5

ARM_PLAN = ArmPlan(
    deck=BUNDLED_DECK,
    # alpha and lambda in the paper's Moon bed (A4, Bo = inf), as the reference measures
    # them in the Earth bed every arm starts from: three depths quasi-static, three faster
    # runs at the middle depth.
    plates=(
        ("A4", "moon", 0.0, (2e-3, 7e-3, 12e-3), (QUASI_STATIC_FROUDE,)),
        ("A4", "moon", 0.0, (7e-3,), (0.5, 1.0, 1.5)),
    ),
)

#: Replications of the decisive cells at Bo = inf: a second bed seed (A0 and A4), and the
#: paper's arm and the null at L = 2 r_mean (the tensile normalisation's L), from the main
#: bed re-equilibrated at that L. The Bond-matched case is not replicated: at L = 2 r_mean it
#: needs dt = 0.6 ns (2.4e8 steps an impact), on a second seed ~3 core-hours of beds.
ARM_PLAN_SEED = replace(
    ARM_PLAN,
    name="seed2",
    bed=replace(ARM_PLAN.bed, seed=20261215),
    cells=(("A0", "moon", 0.0), ("A4", "moon", 0.0)),
    plates=(),
)
ARM_PLAN_LENGTH = replace(
    ARM_PLAN,
    name="L2r",
    relax_length=2 * ARM_PLAN.bed.r_mean,
    cells=(("A4", "moon", 0.0), ("A0", "moon", 0.0)),
    plates=(),
)
#: The 2 x 2 design again with the paper's E reached in 20 steps (A1, A12; A0 and A2 are
#: the main series' own stages, shared), so the stiffness arms keep the bed's packing.
ARM_PLAN_STIFFEN = replace(
    ARM_PLAN,
    name="Eramp",
    stiffen_chunks=20,
    cells=tuple((arm, "moon", gb) for gb in (0.1, 0.0) for arm in ("A1", "A12", "A0", "A2")),
    plates=(),
)
#: Time-step convergence (the audit's third check): the main series' beds, impacts at half
#: the step (`steps_per_collision` 100 instead of 50) at half of its release points, in the
#: regimes that are affordable here (Earth, the Moon with the scaled and the paper's law,
#: Bennu with the scaled law; Bo = inf and Bond-matched). Paired against the main series.
ARM_PLAN_DT2 = replace(
    ARM_PLAN,
    name="dt2",
    locations=ARM_PLAN.locations[::2],
    cells=(
        ("A0", "moon", 0.0),
        ("A4", "moon", 0.0),
        ("A0", "bennu", 0.0),
        ("A0", "moon", 0.1),
        ("A4", "moon", 0.1),
    ),
    plates=(),
    impact_numerics=replace(ARM_PLAN.numerics, steps_per_collision=2 * ARM_PLAN.numerics.steps_per_collision),
)
#: Time-step convergence where cohesion sets the step. In a Bond-matched bed the step is the
#: cohesive kick's (`Numerics.max_kick`), not the elastic collision's, so `dt2` (which halves
#: the elastic rule only) ran its Bond-matched cells at the main series' own step: reruns,
#: not a test. This series halves both rules, so the step is half the main series' whichever
#: sets it, at four of the `n16` series' release points and on its beds (deck 6: deck-5
#: stages are looked up, never computed), so it is paired against `n16`. It holds the
#: paper's arm at the Moon, Bo = inf, too: two of `dt2`'s four there failed the audit (deck 5).
ARM_PLAN_DT2K = replace(
    ARM_PLAN_DT2,
    name="dt2k",
    cells=(("A0", "moon", 0.1), ("A4", "moon", 0.1), ("A4", "moon", 0.0)),
    deck=None,
    impact_numerics=replace(
        ARM_PLAN.numerics,
        steps_per_collision=2 * ARM_PLAN.numerics.steps_per_collision,
        max_kick=ARM_PLAN.numerics.max_kick / 2,
    ),
)
#: The paper's own arm at Bennu (Fig. DEM_traj's Bennu member, as an ensemble): the paper's
#: law and its 10 s ramp and 70 s relaxation, Bo = inf then Bond-matched. Pi_E is 1.5e5 times
#: Earth's: about 1 core-hour an impact here (`drft dem arms --series bennu --plan`).
ARM_PLAN_BENNU = replace(
    ARM_PLAN, name="bennu", cells=(("A4", "bennu", 0.0), ("A4", "bennu", 0.1)), plates=(), deck=None
)
#: Domain size: the paper's 6900 grains (5.75 times the
#: reference bed: the same aspect, 2.4 times the width and depth), the paper's arm and the null
#: control at the Moon, Bo = inf.
ARM_PLAN_BIG = replace(
    ARM_PLAN,
    name="big",
    bed_size=(6900, round(math.sqrt(6900 / ARM_PLAN.bed.n_grains) * ARM_PLAN.bed.width, 6)),
    cells=(("A0", "moon", 0.0), ("A4", "moon", 0.0)),
    plates=(),
    deck=None,
)
#: The L = 2 r_mean series again with the fixed layer frozen at rest (deck 6): the bundled
#: `L2r` series' A4 Moon cell gained energy when the data-file hand-over released the force
#: a spinning fixed grain had wedged into its neighbour (`tests/test_dem_fixed_layer.py`).
ARM_PLAN_LENGTH_FIXED = replace(ARM_PLAN_LENGTH, name="L2r6", deck=None)
#: Every series of the arms experiment, in computing order.
#: The cells the verdict rests on, grown to 16 release points at this code's deck: the null
#: (A0) and the paper's arm (A4) at the Moon, Bo = inf then Bond-matched, on the reference
#: bed. The points are 0.05 + k / 16, so half of them are the main series' eight.
ARM_PLAN_N16 = replace(
    ARM_PLAN,
    name="n16",
    locations=tuple(round(0.05 + k / 16, 10) for k in range(16)),
    cells=(("A0", "moon", 0.0), ("A4", "moon", 0.0), ("A0", "moon", 0.1), ("A4", "moon", 0.1)),
    plates=(),
    deck=None,
)

#: The main series' plate drags (alpha and lambda in the paper's Moon bed, A4, Bo = inf) again
#: at this code's deck, with the stage audit: the main series is pinned to deck 5, whose
#: plates predate the audit (`unaudited`), on the bed the `n16` series' A4 Moon impacts use.
ARM_PLAN_PLATES = replace(ARM_PLAN, name="plates6", cells=(), deck=None)

ARM_PLANS: tuple[ArmPlan, ...] = (
    ARM_PLAN,
    ARM_PLAN_SEED,
    ARM_PLAN_LENGTH,
    ARM_PLAN_STIFFEN,
    ARM_PLAN_DT2,
    ARM_PLAN_DT2K,
    ARM_PLAN_LENGTH_FIXED,
    ARM_PLAN_BIG,
    ARM_PLAN_BENNU,
    ARM_PLAN_N16,
    ARM_PLAN_PLATES,
)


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

    def _call(self, fn, parent: StageCall | None, args: tuple, kwargs: dict | None = None) -> StageCall:
        """A stage of this plan, run with the plan's ranks."""
        return StageCall(fn, parent, args, kwargs or {}, ranks=self.plan.ranks)

    @property
    def spec(self) -> BedSpec:
        """The bed of every member (the poured bed, at `relax_length` when set)."""
        p = self.plan
        bed = p.bed if p.bed_size is None else replace(p.bed, n_grains=p.bed_size[0], width=p.bed_size[1])
        return bed if p.relax_length is None else replace(bed, length=p.relax_length)

    def earth(self, bennu_gamma: float) -> StageCall:
        """The Earth bed all arms start from (the reference's, shared cache stages)."""
        key = ("earth", bennu_gamma)
        if key not in self._beds:
            p = self.plan
            poured = (
                p.bed if p.bed_size is None else replace(p.bed, n_grains=p.bed_size[0], width=p.bed_size[1])
            )
            call = self._call(settle_bed, None, (poured, p.numerics), {"g": GRAVITY["earth"]})
            if p.relax_length is not None:
                # The reference's L variant: same grains and packing, new masses.
                call = self._call(relax_bed, call, (self.spec, p.numerics))
            if bennu_gamma > 0:
                call = self._call(
                    add_cohesion, call, (self.spec, p.numerics), {"gamma_s": p.gamma_s("earth", bennu_gamma)}
                )
            self._beds[key] = call
        return self._beds[key]

    def member_bed(self, arm: Arm, gravity: str, bennu_gamma: float) -> tuple[StageCall, BedSpec]:
        p, g = self.plan, GRAVITY[gravity]
        spec = replace(self.spec, material=arm_material(p, arm, g))
        key = (arm.paper_e, arm.paper_eta, arm.paper_protocol, gravity, bennu_gamma)
        if key not in self._beds:
            earth = self.earth(bennu_gamma)
            if gravity == "earth":
                call = self._call(similar_bed, earth, (spec, p.numerics), {"g": g})
            elif arm.paper_protocol:
                segments, relax = PAPER_SCHEDULE[gravity]
                call = self._call(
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
                call = self._call(similar_bed, earth, (spec, p.numerics), {"g": g})
                if arm.paper_e:  # a stiffer law than similarity: relax the mapped bed under it
                    # The mapped bed holds the overlaps of the similarity law at g (A0's).
                    kw = (
                        {"stiffen_chunks": p.stiffen_chunks, "soft_material": arm_material(p, ARMS["A0"], g)}
                        if p.stiffen_chunks
                        else {}
                    )
                    call = self._call(relax_bed, call, (spec, p.numerics), kw)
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
        # The paper's beds have no rest criterion; a stiffened cohesive bed keeps its
        # packing but rings above it (measured: rms 3.6e-3 sqrt(g r_mean) against 2.5e-3
        # after 4 rounds). Both are used as they are, their rest record with each impact.
        stiffened = p.stiffen_chunks > 0 and arm.paper_e and not arm.paper_protocol and gravity != "earth"
        if arm.paper_protocol or stiffened:
            kw["require_rest"] = False
        return self._call(run_impact, bed, (spec, p.impact_numerics or p.numerics, imp), kw)

    def plate(self, arm: Arm, gravity: str, bennu_gamma: float, depth: float, froude: float) -> StageCall:
        p = self.plan
        bed, spec = self.member_bed(arm, gravity, bennu_gamma)
        h = p.plate_height
        plate = PlateSpec(speed=froude * math.sqrt(GRAVITY[gravity] * h), height=h, top_depth=depth)
        return self._call(run_plate, bed, (spec, p.numerics, plate))


def _tasks(plan: ArmPlan) -> Iterator[tuple[str, StageCall]]:
    r = _ArmGraph(plan)
    gammas = sorted({gb for _, _, gb in plan.cells})
    tail = "" if plan.name == "main" else f" series {plan.name}"
    # The Earth member of every arm first, then each cell's ensemble in the plan's order,
    # then the plate series.
    for gb in gammas:
        for loc in plan.locations:
            yield f"arm earth earth bennu-gamma {gb} loc {loc}{tail}", r.impact(ARMS["A0"], "earth", gb, loc)
    for arm, gravity, gb in plan.cells:
        for loc in plan.locations:
            yield (
                f"arm {arm} {gravity} bennu-gamma {gb} loc {loc}{tail}",
                r.impact(ARMS[arm], gravity, gb, loc),
            )
    for arm, gravity, gb, depths, frs in plan.plates:
        for d in depths:
            for fr in frs:
                yield (
                    f"plate {arm} {gravity} bennu-gamma {gb} depth {d:g} Fr {fr:g}{tail}",
                    r.plate(ARMS[arm], gravity, gb, d, fr),
                )


def _plans(plans: ArmPlan | Sequence[ArmPlan]) -> tuple[ArmPlan, ...]:
    plans = (plans,) if isinstance(plans, ArmPlan) else tuple(plans)
    names = [p.name for p in plans]
    if len(set(names)) != len(names):
        raise ParameterError("plans", names, "series with distinct names")
    return plans


def arm_tasks(
    plans: ArmPlan | Sequence[ArmPlan] = ARM_PLANS,
    only: tuple[str, ...] | None = None,
    series: tuple[str, ...] | None = None,
) -> list[tuple[str, StageCall]]:
    """The plans' labelled `StageCall`s in computing order (`only`: label prefixes such as
    `("arm earth", "arm A0 moon")`; `series`: plan names).

    Raises:
        ParameterError: two plans share a name, or `series` names none of them.
    """
    plans = _plans(plans)
    if series:
        unknown = sorted(set(series) - {p.name for p in plans})
        if unknown:
            raise ParameterError("series", unknown, f"series of the plan: {[p.name for p in plans]}")
        plans = tuple(p for p in plans if p.name in series)
    calls = [(label, pin_deck(c, p.deck, memo)) for p in plans for memo in [{}] for label, c in _tasks(p)]
    if only:
        calls = [(label, c) for label, c in calls if label.startswith(tuple(only))]
    return calls


def parse_label(label: str) -> dict:
    """(series, arm, gravity, bennu_gamma, location) of an impact task's label."""
    w = label.split()
    series = w[w.index("series") + 1] if "series" in w else "main"
    return {
        "series": series,
        "arm": w[1],
        "gravity": w[2],
        "bennu_gamma_s": float(w[4]),
        "location": float(w[6]),
    }


def run_arms(
    plans: ArmPlan | Sequence[ArmPlan] = ARM_PLANS,
    *,
    root: Path | None = None,
    client=None,
    only: tuple[str, ...] | None = None,
    series: tuple[str, ...] | None = None,
    log: Callable[[str], None] = print,
) -> list[str]:
    """Compute every stage of `plans` not in the cache; return the failures (resumable)."""
    return run_calls(arm_tasks(plans, only, series), root=root, client=client, log=log)
