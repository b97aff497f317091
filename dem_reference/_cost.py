"""What a plan still costs: the core-hours of the stages the cache lacks.

The cost model is measured, not assumed: core-seconds per grain-step from every impact the
bundle (and the cache) records (wall time x MPI ranks over steps run x grains), and for
each kind of bed stage the number of grain times t_g = sqrt(r_mean / g) it ran before its
rest criterion let it stop. A missing stage is priced at its own time step: an impact by
its planned length t_max sqrt(a/g) times the fraction measured impacts run before their
rest or escape event, a bed stage by the grain times its kind measured (at its own gravity
where a stage of that kind ran there, else the kind's median over every gravity), the paper's
fixed-seconds ramps by their schedule. A rigid pad's impact is priced as an impact whose
atoms are the grains and the pad's member discs.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Collection, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from drft._presets import GRAVITY

from ._cache import Stage, StageMissing, _read_stage_record, cache_root, lookup_only
from ._engine import DemError
from ._graph import StageCall, run_serial
from ._params import time_step
from ._pipeline import impact_time_step

__all__ = ["GrainStepCost", "measure_cost", "missing_labels", "price_missing", "price_tasks"]

DATA_DIR = Path(__file__).resolve().parent / "data"

#: The bundled tables that record wall times, with the MPI ranks their plans ran with.
_BUNDLED = {
    "beds.csv": 2,
    "impact_runs.csv": 2,
    "maps/map_runs.csv": 2,
    "arms/arm_beds.csv": 1,
    "arms/arm_runs.csv": 1,
}

#: Stage kinds that compute nothing (a similarity map of a bed): priced at zero.
_FREE = ("similar",)


class GrainStepCost:
    """The measured cost model.

    Attributes:
        per_grain_step: median core-seconds per grain per step of the measured impacts [s].
        impact_fraction: median fraction of its planned length an impact runs [-].
        bed_grain_times: per bed kind, the median number of grain times a stage of that
            kind ran [t_g].
        n_impacts: how many impacts the model rests on.
        bed_grain_times_at_g: the same per (bed kind, gravity to 4 digits), used where a
            stage of that kind ran at that gravity: a stage at the paper's stiffness under
            Bennu's gravity runs far fewer grain times than the kind's median (a cohesive
            Bennu bed came to rest in 8 min where the kind's median priced 2 core-hours).
    """

    def __init__(
        self,
        per_grain_step: float,
        impact_fraction: float,
        bed_grain_times: dict,
        n_impacts: int,
        bed_grain_times_at_g: dict | None = None,
    ):
        self.per_grain_step = per_grain_step
        self.impact_fraction = impact_fraction
        self.bed_grain_times = bed_grain_times
        self.n_impacts = n_impacts
        self.bed_grain_times_at_g = bed_grain_times_at_g or {}


def _read(data_dir: Path, name: str) -> pd.DataFrame:
    path = data_dir / name
    try:
        return pd.read_csv(path)
    except (OSError, ValueError):
        return pd.DataFrame()


def measure_cost(data_dir: Path = DATA_DIR, root: Path | None = None) -> GrainStepCost:
    """The cost model from the bundled tables in `data_dir` and the impacts in the cache.

    Impacts: core-seconds wall_s x ranks / ((t_end / dt) x (grains + 1)); the fraction
    t_end / (planned length). Beds: grain times run, wall_s x ranks / (cost x grains) x
    dt / t_g, per stage kind.
    """
    costs, fractions = [], []
    for name in ("impact_runs.csv", "maps/map_runs.csv", "arms/arm_runs.csv"):
        df = _read(data_dir, name)
        if df.empty or not {"wall_s", "t_end", "dt", "t_unit"} <= set(df.columns):
            continue
        steps = df["t_end"] / df["dt"]
        costs += list(df["wall_s"] * _BUNDLED[name] / (steps * 1201))
        fractions += list(df["t_end"] / (5.0 * df["t_unit"]))
    root = Path(root) if root is not None else cache_root()
    for done in root.glob("impact-*/stage.json") if root.is_dir() else []:
        info = _read_stage_record(done)
        if info and info.get("steps_run") and info.get("steps"):
            costs.append(
                info["wall_s"]
                * info.get("ranks", 1)
                / (info["steps_run"] * (info["bed"]["n_grains"] + info.get("pad", {}).get("members", 1)))
            )
            fractions.append(min(1.0, info["steps_run"] / info["steps"]))
    costs = [c for c in costs if math.isfinite(c) and c > 0]
    per = float(np.median(costs)) if costs else 1.0 / 3e6
    frac = float(np.clip(np.median(fractions), 0.0, 1.0)) if fractions else 1.0
    grain_times: dict[str, list[float]] = {}
    at_g: dict[tuple[str, str], list[float]] = {}
    for name in ("beds.csv", "arms/arm_beds.csv"):
        df = _read(data_dir, name)
        if df.empty or not {"stage", "wall_s", "g"} <= set(df.columns):
            continue
        for r in df.itertuples():
            dt = getattr(r, "dt", None)
            if dt is None or not math.isfinite(dt):
                dt_over_t = getattr(r, "dt_over_t", math.nan)
                dt = dt_over_t * math.sqrt(0.00758 / r.g)
            if r.stage in _FREE or not (dt > 0):
                continue
            steps_run = r.wall_s * _BUNDLED[name] / (per * 1200)
            n_tg = steps_run * dt / math.sqrt(1.2e-3 / r.g)
            grain_times.setdefault(r.stage, []).append(n_tg)
            at_g.setdefault((r.stage, _g_key(r.g)), []).append(n_tg)
    beds = {k: float(np.median(v)) for k, v in grain_times.items()}
    beds_g = {k: float(np.median(v)) for k, v in at_g.items()}
    return GrainStepCost(per, frac, beds, len(costs), beds_g)


def _g_key(g: float) -> str:
    """A gravity to 4 digits: the key of a bed kind's measured grain times at that gravity."""
    return f"{g:.4g}"


def _stage_g(call: StageCall) -> tuple[float, float]:
    """(g [m/s^2], gamma_s [J/m^2]) a call's stage runs at, from its chain."""
    g, gamma_s = GRAVITY["earth"], 0.0
    for c in call.chain():
        gamma_s = float(c.kwargs.get("gamma_s", gamma_s))
        if "segments" in c.kwargs:  # the paper's ramp keeps the Bond number
            g_new = float(c.kwargs["segments"][-1][0])
        else:
            g_new = float(c.kwargs.get("g", g))
        if c.fn.__name__ in ("similar_bed", "ramp_gravity"):
            gamma_s *= g_new / g
        g = g_new
    return g, gamma_s


def _price(call: StageCall, model: GrainStepCost) -> tuple[float, str]:
    """Predicted core-seconds of one missing stage, and what the price rests on."""
    kind = call.fn.__name__
    bed, numerics = call.args[0], call.args[1]
    g, gamma_s = _stage_g(call)
    grains = bed.n_grains + 1
    if kind == "similar_bed":
        return 0.0, "a map, no dynamics"
    if kind == "run_impact":
        spec = call.args[2]
        steps = spec.t_max * math.sqrt(spec.radius / g) / impact_time_step(bed, numerics, spec, g, gamma_s)
        shape = call.kwargs.get("shape")
        if shape is not None:
            # A rigid pad is its members: each costs what a grain costs (their pairs with
            # grains are in the neighbour lists, their pairs with each other are not).
            atoms = bed.n_grains + len(shape.members(spec.radius))
            basis = f"impact cost model, {atoms - bed.n_grains} pad members as grains"
            return steps * model.impact_fraction * atoms * model.per_grain_step, basis
        return steps * model.impact_fraction * grains * model.per_grain_step, "impact cost model"
    dt = time_step(bed, numerics, math.sqrt(g * bed.r_mean), gamma_s, g)
    t_g = bed.grain_time(g)
    if kind == "ramp_gravity":
        seconds = (
            sum(s for _, s in call.kwargs["segments"]) + call.kwargs["relax_s"] + bed.protocol.hold * t_g
        )
        return seconds / dt * grains * model.per_grain_step, "the paper's schedule"
    stage_kind = {
        "settle_bed": "settle",
        "change_gravity": "gravity",
        "add_cohesion": "cohesion",
        "relax_bed": "relax",
    }.get(kind)
    if (stage_kind, _g_key(g)) in model.bed_grain_times_at_g:
        n_tg = model.bed_grain_times_at_g[(stage_kind, _g_key(g))]
        basis = f"{n_tg:.3g} t_g measured for {stage_kind} at g = {_g_key(g)} m/s^2"
        return n_tg * t_g / dt * grains * model.per_grain_step, basis
    if stage_kind in model.bed_grain_times:
        n_tg = model.bed_grain_times[stage_kind]
        return n_tg * t_g / dt * grains * model.per_grain_step, f"{n_tg:.3g} t_g measured for {stage_kind}"
    if kind in ("run_plate", "run_tensile"):
        spec = call.args[2]
        dt = time_step(bed, numerics, max(spec.speed, math.sqrt(g * bed.r_mean)), gamma_s, g)
        length = (spec.travel if kind == "run_plate" else spec.distance) / spec.speed
        return length / dt * grains * model.per_grain_step, "planned length"
    return math.nan, "not priced"


def price_tasks(
    tasks: Sequence[tuple[str, StageCall]],
    *,
    root: Path | None = None,
    data_dir: Path = DATA_DIR,
    bundled: Collection[str] = (),
) -> pd.DataFrame:
    """What computing `tasks` would take, task by task, in their order.

    Each missing stage is priced once, with the first task that needs it (a bed shared by
    many impacts is counted with the first).

    `bundled`: node ids (`StageCall.node_id`) of the tasks whose runs the bundle already
    holds (computed in an earlier session; a fresh machine's cache lacks them): they are
    not priced, and say so.

    Returns:
        One row per task: `label`, `cached` (the task's own stage is complete), `bundled`
        (its run is in the bundled tables), `stages`
        (missing stages priced with this task), `core_hours` [h], `cumulative_core_hours`
        [h], `basis` (what the price of its own stage rests on).
    """
    with tempfile.TemporaryDirectory(prefix="drft-states-") as states:
        return _price_tasks(tasks, root, measure_cost(data_dir, root), bundled, Path(states))


def _price_tasks(
    tasks: Sequence[tuple[str, StageCall]], root: Path | None, model, bundled: Collection[str], states: Path
) -> pd.DataFrame:
    memo: dict = {}
    seen: set[str] = set()
    rows = []
    total = 0.0
    for label, call in tasks:
        secs, n, basis = 0.0, 0, "cached"
        if call.node_id in bundled:
            rows.append(
                {
                    "label": label,
                    "cached": False,
                    "bundled": True,
                    "stages": 0,
                    "core_hours": 0.0,
                    "cumulative_core_hours": total / 3600,
                    "basis": "bundled",
                }
            )
            continue
        for c in call.chain():
            if c.node_id in seen:
                continue
            seen.add(c.node_id)
            try:
                # A bed whose state is bundled would be restored, not computed: free.
                with lookup_only(bundled_states=states):
                    run_serial(c, memo, root)
                continue
            except (StageMissing, DemError):
                pass
            s, basis = _price(c, model)
            secs += s
            n += 1
        total += secs
        rows.append(
            {
                "label": label,
                "cached": isinstance(memo.get(call.node_id), Stage),
                "bundled": False,
                "stages": n,
                "core_hours": secs / 3600,
                "cumulative_core_hours": total / 3600,
                "basis": basis,
            }
        )
    return pd.DataFrame(rows)


def _split_missing(entry: str) -> tuple[str, str]:
    """(label, why) of an export's `missing` entry, `label` or `label (why)` (why: '' for
    the first)."""
    label, _, why = entry.partition(" (")
    return label, why[:-1] if why.endswith(")") else why


def missing_labels(provenance: dict) -> list[str]:
    """The task labels an export lists as missing, without their reasons (an entry is
    `label` or `label (why)`: a damaged stage, or a run that failed with its error)."""
    return [_split_missing(e)[0] for e in provenance.get("missing", []) if isinstance(e, str)]


def price_missing(tasks: Sequence[tuple[str, StageCall]], provenance: dict) -> pd.DataFrame:
    """What a fresh machine would spend on the tasks an export lists as missing.

    Every stage they need is priced (none is cached on a fresh machine; a bed shared by
    several missing tasks is counted once, with the first), by the cost model measured on
    the bundle. The tables the bundle holds are not priced.

    Returns:
        `price_tasks`' table for the missing tasks, in plan order, with `why` (the export's
        reason: empty when the task was never run, `<stage> failed: <error>` for a run
        that stopped, or a damaged stage).
    """
    reasons = dict(_split_missing(e) for e in provenance.get("missing", []) if isinstance(e, str))
    todo = [(label, call) for label, call in tasks if label in reasons]
    if not todo:
        return pd.DataFrame(
            columns=[
                "label",
                "cached",
                "bundled",
                "stages",
                "core_hours",
                "cumulative_core_hours",
                "basis",
                "why",
            ]
        )
    with tempfile.TemporaryDirectory(prefix="drft-price-") as empty:
        table = price_tasks(todo, root=Path(empty))
    table["why"] = [reasons[label] for label in table["label"]]
    return table
