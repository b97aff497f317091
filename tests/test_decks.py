"""The committed decks are what the deck generator writes today.

`dem_reference/data/decks/` holds the LAMMPS input of every bundled stage, named
`<kind>-<key>.lammps`, where the key hashes the stage's parameters and the deck version
(`dem_reference.BUNDLED_DECK` for the bundle; later versions' changes are listed in
`DECK_CHANGES` and allowed).
Here the bed stages of the reference plan (settle, gravity change, cohesion, similarity
map; 14 of the 53 decks) are generated again, without running LAMMPS, and compared line
by line with the committed ones: a change to a deck that does not bump `DECK_VERSION`
(stages cached under the old key would silently mean something else) fails here, and so
does a bundle exported from other code. Impacts, plates and tensile tests read their bed's
grains to place the disc and the layer, which the bundle does not carry: they are left out.
"""

import re
import sys
from pathlib import Path

import pytest

import dem_reference as dem
import drft
from dem_reference import _engine, _params

DECKS = dem.DATA_DIR / "decks"
#: Bed stages: they need their parent's folder name, gravity and gamma_s, nothing it wrote.
BED_STAGES = ("settle_bed", "change_gravity", "add_cohesion", "similar_bed", "relax_bed")
_TMP = re.compile(r"^\.(?P<name>[a-z]+-[0-9a-f]{16})\.tmp-")


class _Deck(Exception):
    """Raised in place of running LAMMPS: the stage's name, record and deck."""

    def __init__(self, name: str, record: dict, text: str):
        super().__init__(name)
        self.name, self.record, self.text = name, record, text


@pytest.fixture
def capture(monkeypatch):
    """Stage functions write their deck and stop before LAMMPS: `run_deck` raises `_Deck`
    with the stage's record (the argument of the last `stable_hash` call that gave the
    stage's key). Patched wherever dem_reference bound them, whichever module runs stages."""
    hashed: dict[str, dict] = {}
    real_hash, real_run = _params.stable_hash, _engine.run_deck

    def stable_hash(record):
        key = real_hash(record)
        hashed[key] = record
        return key

    def run_deck(deck, *args, **kwargs):
        deck = Path(deck)
        name = _TMP.match(deck.parent.name)["name"]
        raise _Deck(name, hashed[name.split("-", 1)[1]], deck.read_text())

    for module in [
        m for n, m in sys.modules.items() if n == "dem_reference" or n.startswith("dem_reference.")
    ]:
        for attr, real, fake in (("stable_hash", real_hash, stable_hash), ("run_deck", real_run, run_deck)):
            if getattr(module, attr, None) is real:
                monkeypatch.setattr(module, attr, fake)
    return _Deck


def _lines(deck: str) -> list[str]:
    """A deck's lines without the MPI layout (`processors`: how many ranks ran the stage, which
    changes speed, not results, and is kept out of the key) and blank lines."""
    return [ln for ln in deck.splitlines() if ln.strip() and not ln.startswith("processors ")]


def _cache_roots() -> list[Path]:
    """The stage caches the bundle was computed in, as its decks name them (one per session
    that exported stages: decks carry their parents' paths)."""
    roots = set()
    for deck in sorted(DECKS.glob("*.lammps")):
        for m in re.finditer(
            r"^read_restart (\S+)/[a-z]+-[0-9a-f]{16}/bed\.restart$", deck.read_text(), re.M
        ):
            roots.add(m[1])
    assert roots, "no committed deck reads a parent's restart"
    return [Path(r) for r in sorted(roots)]


def _bed_decks(capture, tmp_path, version: int | None = None, cache: Path | None = None) -> dict[str, str]:
    """Every bed stage of the reference plan, generated as deck `version` (default the
    bundle's, `BUNDLED_DECK`) computed in `cache` would have it: {kind-key: deck}."""
    version = dem.BUNDLED_DECK if version is None else version
    cache = _cache_roots()[0] if cache is None else cache
    stages: dict[str, dem.Stage] = {}
    decks: dict[str, str] = {}
    for _, task in dem.plan_tasks(dem.REFERENCE_PLAN):
        for call in task.chain():
            if call.fn.__name__ not in BED_STAGES or call.node_id in stages:
                continue
            args = call.args if call.parent is None else (stages[call.parent.node_id], *call.args)
            try:
                stage = call.fn(*args, **call.kwargs, root=tmp_path)
            except capture as deck:
                # A stage computed by deck `version`: the same record under that version is
                # its key (and the parent path its children's decks read).
                kind = deck.name.split("-", 1)[0]
                record = {**deck.record, "deck_version": version}
                key = _params.stable_hash(record)
                stage = dem.Stage(kind, key, cache / f"{kind}-{key}", record)
                decks[f"{kind}-{key}"] = deck.text
            stages[call.node_id] = stage  # add_cohesion at gamma_s = 0 is its parent
    return decks


#: Lines each deck version since the bundle's added to the bed decks, with the reason.
DECK_CHANGES = {
    # Deck 6: the fixed layer is frozen without spin (a frozen grain kept its spin and
    # wedged its neighbours; tests/test_dem_fixed_layer.py).
    6: ("set group base omega 0 0 0",),
}


def _today(lines: list[str], version: int | None = None) -> list[str]:
    """A generated deck without the lines the decks gained after `version` (default the
    bundle's)."""
    version = dem.BUNDLED_DECK if version is None else version
    added = {ln for v, new in DECK_CHANGES.items() if v > version for ln in new}
    return [ln for ln in lines if ln not in added]


def test_the_deck_changes_since_the_bundle_are_listed():
    from dem_reference._decks import DECK_VERSION

    assert set(DECK_CHANGES) == set(range(dem.BUNDLED_DECK + 1, DECK_VERSION + 1))


def test_bed_decks_are_the_generators(capture, tmp_path):
    from dem_reference._decks import DECK_VERSION

    # What each deck version since the bundle's, computed in each cache the bundle names,
    # generates today: {kind-key: [(version, deck), ...]}.
    generated: dict[str, list[tuple[int, str]]] = {}
    for version in range(dem.BUNDLED_DECK, DECK_VERSION + 1):
        for k, cache in enumerate(_cache_roots()):
            for name, text in _bed_decks(capture, tmp_path / f"{version}-{k}", version, cache).items():
                generated.setdefault(name, []).append((version, text))
    bundled_beds = {
        p.stem
        for p in DECKS.glob("*.lammps")
        if p.stem.split("-")[0] in {"settle", "gravity", "cohesion", "similar"}
    }
    # Every committed bed deck is found again under the key the generator gives it today.
    assert bundled_beds <= set(generated), (
        f"not generated under today's keys: {sorted(bundled_beds - set(generated))}"
    )
    assert len(bundled_beds) >= 14
    for name in sorted(bundled_beds):
        want = _lines((DECKS / f"{name}.lammps").read_text())
        candidates = [_today(_lines(text), version) for version, text in generated[name]]
        if want in candidates:
            continue
        got = candidates[0]
        diff = [(i + 1, w, g) for i, (w, g) in enumerate(zip(want, got, strict=False)) if w != g]
        raise AssertionError(
            f"{name}: the generator writes another deck under the same key (bump DECK_VERSION and "
            f"re-export, or restore the generator); first difference, line {diff[0] if diff else len(want)}"
        )


def test_a_changed_deck_is_caught(capture, tmp_path, monkeypatch):
    # The comparison can fail: a one-digit change to the contact law shows in every deck.
    from dem_reference import _decks

    real = _decks.fmt
    monkeypatch.setattr(_decks, "fmt", lambda x: real(x * 1.0000001) if x == 0.84 else real(x))
    decks = _bed_decks(capture, tmp_path)
    settle = next(n for n in decks if n.startswith("settle-"))
    assert _lines((DECKS / f"{settle}.lammps").read_text()) != _today(_lines(decks[settle]))


def test_plan_node_ids_are_the_committed_ones():
    """Every task of the reference plan, the arms and the pad keeps its node id (`StageCall.node_id`:
    its Dask key, and what `drft dem ... --plan` matches against the bundle), as committed in
    tests/data/node_ids.json when the MPI ranks left `Numerics`. A node id hashes its whole
    chain, so equal task ids mean equal ids of every stage they start from."""
    import json

    from dem_reference._arms import arm_tasks

    want = json.loads((Path(__file__).parent / "data" / "node_ids.json").read_text())
    got = {
        "reference": {label: call.node_id for label, call in dem.plan_tasks(dem.REFERENCE_PLAN)},
        "arms": {label: call.node_id for label, call in arm_tasks()},
        "pad": {label: call.node_id for label, call in dem.pad_tasks()},
    }
    for plan in ("reference", "arms", "pad"):
        assert got[plan].keys() == want[plan].keys()
        changed = [label for label in want[plan] if got[plan][label] != want[plan][label]]
        assert changed == [], f"{plan}: {len(changed)} node ids changed, e.g. {changed[:3]}"


def test_pinning_a_stream_of_calls_keeps_each_calls_own_arguments():
    """`pin_deck` over calls that are freed once pinned (as `arm_tasks` pins a generator's):
    each pinned call is its own call at the pinned deck, whatever addresses the allocator
    hands out. Keyed by `id(call)`, a call born at a freed call's address got that call's
    pinned copy: on CI one plate drag carried its sibling's speed."""
    from dem_reference._graph import StageCall, pin_deck

    def stage(x):
        return x

    parent = StageCall(stage, None, (0.0,), {})
    memo: dict = {}
    # One call at a time, none kept: CPython reuses the freed address at once.
    pinned = [pin_deck(StageCall(stage, parent, (float(i),), {}), 5, memo).args for i in range(50)]
    assert pinned == [(float(i),) for i in range(50)]
    first = pin_deck(StageCall(stage, parent, (1.0,), {}), 5, memo)
    assert first.deck == 5 and first.parent.deck == 5 and first.parent is pin_deck(parent, 5, memo)


def test_a_plans_ranks_reach_its_decks_and_stay_out_of_the_stage_keys(capture, tmp_path):
    """The plan's `ranks` (not `Numerics`) set how its stages run: the executor gives them
    to LAMMPS (the deck's MPI layout), and a stage is the same stage on any count."""
    import dataclasses

    from dem_reference._graph import execute
    from dem_reference._reference import _Graph

    decks = {}
    for ranks in (1, 2, 4):
        call = _Graph(dataclasses.replace(dem.REFERENCE_PLAN, ranks=ranks)).base("earth")
        assert call.ranks == ranks
        with pytest.raises(capture) as deck:
            execute(call, None, root=tmp_path)
        decks[ranks] = deck.value
    assert len({d.name for d in decks.values()}) == 1  # one stage key
    assert "processors * 1 1" not in decks[1].text.splitlines()
    assert "processors * 1 1" in decks[2].text.splitlines() and decks[2].text == decks[4].text
    assert _lines(decks[1].text) == _lines(decks[2].text)
    # A stage function called outside an executor runs with one rank.
    with pytest.raises(capture) as direct:
        dem.settle_bed(dem.REFERENCE_PLAN.bed, dem.REFERENCE_PLAN.numerics, g=9.81, root=tmp_path)
    assert direct.value.text == decks[1].text
    with pytest.raises(drft.ParameterError, match="ranks = 0"):
        dataclasses.replace(dem.REFERENCE_PLAN, ranks=0)
