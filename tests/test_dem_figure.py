"""Fig. DEM_traj from the bundle: every one of its 27 impacts listed, never silently missing."""

import math

import pytest

import dem_reference as dem
import drft
from analysis._paper import DEM_TRAJ_OUTCOMES
from analysis.dem_figure import dem_traj_cells, dem_traj_figure, reference_experiments_figure


@pytest.fixture(scope="module")
def ref():
    return dem.load_reference(dem.DATA_DIR)


def test_all_27_impacts_are_listed_with_the_papers_statement(ref):
    cells = dem_traj_cells(ref)
    assert len(cells) == 27
    assert set(cells["gravity"]) == {"earth", "moon", "bennu"}
    assert cells.groupby(["gravity", "bond_dem"]).size().eq(3).all()
    for r in cells.itertuples():
        assert r.paper_outcome == (DEM_TRAJ_OUTCOMES[(r.gravity, r.bond_dem)] or "")
        # An impact is either in the bundle with an outcome or named missing.
        assert (r.run_id == "") == (r.outcome == "missing")
    # The majority counts only computed, audited locations.
    for (_, _), grp in cells.groupby(["gravity", "bond_dem"]):
        sound = grp[~grp["outcome"].isin(["missing", "failed"])]
        assert (grp["n_locations"] == len(sound)).all()
        if len(sound) == 0:
            assert (grp["majority"] == "missing").all()
        else:
            # A tie between the most common outcomes (Bennu Bo = inf: one roll-out, one
            # full-stop) has no majority.
            counts = sound["outcome"].value_counts()
            tie = len(counts) > 1 and counts.iloc[0] == counts.iloc[1]
            assert grp["majority"].iloc[0] == ("split" if tie else counts.index[0])


def test_a_failed_run_is_failed_in_the_figure_not_an_outcome(ref):
    runs = ref["impact_runs"].copy()
    first = runs.index[
        (runs["arm"] == "paper")
        & (runs["gravity"] == "earth")
        & ~runs["bond_dem"].map(math.isfinite)
        & (runs["location"] == 0.3)
    ][0]

    def cell(cells):
        return cells[
            (cells["gravity"] == "earth") & (cells["bond_dem"] == math.inf) & (cells["location"] == 0.3)
        ]

    before = cell(dem_traj_cells(ref))
    runs.loc[first, "audit"] = "energy"
    row = cell(dem_traj_cells({**ref, "impact_runs": runs}))
    assert before["outcome"].item() not in ("failed", "missing") and row["outcome"].item() == "failed"
    # A failed run is not one of the cell's sound locations.
    assert row["n_locations"].item() == before["n_locations"].item() - 1


def test_figures_draw(ref):
    import matplotlib.pyplot as plt

    fig = dem_traj_figure(ref)
    assert len(fig.axes) == 3 and "Bo = inf" in fig.axes[0].get_title()
    assert any("not in the bundle" in ax.get_title() for ax in fig.axes)
    other = reference_experiments_figure(ref)
    titles = [ax.get_title() for ax in other.axes]
    assert "null control (exact similarity)" in titles
    plt.close(fig)
    plt.close(other)


def test_report_embeds_each_named_figure_once(tmp_path):
    from analysis.report import _embed_figures

    (tmp_path / "a.png").write_bytes(b"png")
    md = ["Text (`a.png`, `missing.png`).", "Again `a.png`.", "![shown](b.png) `b.png`"]
    (tmp_path / "b.png").write_bytes(b"png")
    got = _embed_figures(md, tmp_path, "png")
    assert got.count("![a.png](a.png)") == 1 and got.index("![a.png](a.png)") == 2
    assert not any("missing.png)" in line for line in got)  # only figures that exist
    assert not any(line == "![b.png](b.png)" for line in got)  # already shown


def test_a_run_that_crashed_is_listed_failed_with_its_error(tmp_path):
    """A stage LAMMPS stopped (its folder kept as `.<kind>-<key>.failed`) is missing with
    the error, so an export says failed and why, not merely not computed."""
    from dem_reference._cache import StageMissing, lookup_only

    bed = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
    with lookup_only(), pytest.raises(StageMissing) as never_run:
        dem.settle_bed(bed, dem.Numerics(), g=9.81, root=tmp_path)
    assert never_run.value.reason is None
    kept = tmp_path / f".{never_run.value.name}.failed"
    kept.mkdir()
    (kept / "in.stderr").write_text(
        "step 10\nERROR on proc 0: Non-numeric atom coords - simulation unstable\n"
    )
    with lookup_only(), pytest.raises(StageMissing) as crashed:
        dem.settle_bed(bed, dem.Numerics(), g=9.81, root=tmp_path)
    assert crashed.value.reason == "failed: ERROR on proc 0: Non-numeric atom coords - simulation unstable"


def test_a_crashed_reference_impact_is_failed_in_the_figure(ref):
    """The export's `label (stage failed: error)` marks that cell's location failed (audit
    `crashed`), never an outcome; the Bond-matched labels carry Bennu's gamma_s."""
    missing = [
        "impact bennu bennu-gamma 0.1 loc 0.55 (impact-0123 failed: ERROR on proc 0: lost atoms)",
        "impact bennu bennu-gamma 0.2 loc 0.8",  # never run: stays missing
    ]
    # As if that impact had crashed before it was ever exported (the bundle may hold it now).
    runs = ref["impact_runs"]
    crashed = (runs["gravity"] == "bennu") & (runs["gamma_s"] == 0.1) & (runs["location"] == 0.55)
    ref = {**ref, "impact_runs": runs[~crashed]}
    cells = dem_traj_cells({**ref, "provenance": {**ref["provenance"], "missing": missing}})
    hit = cells[(cells["gravity"] == "bennu") & (cells["location"] == 0.55)].set_index("bond_dem")
    assert hit.loc[9.37e-5, ["outcome", "audit", "run_id"]].tolist() == ["failed", "crashed", "impact-0123"]
    # The other Bond number's impact at 0.55 is untouched by that failure.
    plain = dem_traj_cells(ref)
    plain = plain[(plain["gravity"] == "bennu") & (plain["location"] == 0.55)].set_index("bond_dem")
    assert (
        hit.loc[math.inf, ["outcome", "audit"]].tolist() == plain.loc[math.inf, ["outcome", "audit"]].tolist()
    )
    assert hit.loc[math.inf, "audit"] != "crashed"
    assert (
        cells.loc[
            (cells["gravity"] == "bennu") & (cells["location"] == 0.8) & (cells["bond_dem"] == 4.68e-5),
            "outcome",
        ].item()
        == "missing"
    )


def test_missing_tasks_are_priced_once_per_shared_stage_with_their_reason():
    """`price_missing` prices what the export lists as missing, on a fresh machine (every
    stage it needs, a bed shared by two tasks counted once), and keeps each reason."""
    tasks = [
        (label, call)
        for label, call in dem.plan_tasks(dem.REFERENCE_PLAN)
        if label.startswith("impact bennu")
    ]
    a, b = tasks[0][0], tasks[1][0]
    prov = {"missing": [a, f"{b} (impact-0 failed: ERROR on proc 0: lost atoms)", "not a task of this plan"]}
    assert dem.missing_labels(prov) == [a, b, "not a task of this plan"]
    priced = dem.price_missing(tasks, prov)
    assert priced["label"].tolist() == [a, b]
    assert priced["why"].tolist() == ["", "impact-0 failed: ERROR on proc 0: lost atoms"]
    alone = dem.price_missing(tasks, {"missing": [b]})
    # The second task shares the first one's Bennu bed: priced with the first, not again.
    assert priced["core_hours"].iloc[1] < alone["core_hours"].iloc[0]
    assert priced["core_hours"].sum() == pytest.approx(priced["cumulative_core_hours"].iloc[-1])
    assert len(dem.price_missing(tasks, {"missing": []})) == 0


def test_a_bed_stage_is_priced_from_its_own_gravity_where_one_was_measured(tmp_path):
    """A cohesive Bennu bed at the paper's stiffness: priced from the grain times the bundled
    cohesive Bennu bed ran (it came to rest in minutes), not from the kind's median over every
    gravity, which priced it at hours."""
    from dem_reference._cost import _price, measure_cost

    model = measure_cost(root=tmp_path)
    bennu = f"{drft.GRAVITY['bennu']:.4g}"
    assert ("cohesion", bennu) in model.bed_grain_times_at_g
    tasks = dict(dem.plan_tasks(dem.REFERENCE_PLAN))
    bed = tasks["impact bennu bennu-gamma 0.2 loc 0.3"].parent  # its cohesion stage
    assert bed.fn.__name__ == "add_cohesion"
    seconds, basis = _price(bed, model)
    n_tg = model.bed_grain_times_at_g[("cohesion", bennu)]
    assert basis == f"{n_tg:.3g} t_g measured for cohesion at g = {bennu} m/s^2"
    # Without the measurement at Bennu's gravity: the kind's median, several times dearer.
    model.bed_grain_times_at_g = {}
    median, basis = _price(bed, model)
    assert basis.endswith("measured for cohesion") and median > 3 * seconds


def test_a_bennu_crash_is_explained_beside_its_failed_run(ref, tmp_path):
    """The report's 'not yet computed' section lists a crashed run as failed and, for a
    Bennu crash at non-numeric coordinates, says why (the Mindlin law's singularity at zero
    contact radius); a run that crashed otherwise gets no such paragraph."""
    from analysis.dem_report import missing_section

    crash = (
        "impact bennu bennu-gamma 0.0 loc 0.3 (impact-08aa failed: ERROR on proc 0: Non-numeric atom coords)"
    )
    md = "\n".join(
        missing_section({**ref, "provenance": {**ref["provenance"], "missing": [crash]}}, tmp_path)
    )
    assert f"- {crash}" in md and "8 G_eff a" in md and "mindlin/force" in md
    other = crash.replace("Non-numeric atom coords", "Lost atoms")
    unrestarted = ref["impact_runs"].assign(resumed=0)  # the paragraph also explains restarts
    md = "\n".join(
        missing_section(
            {**ref, "impact_runs": unrestarted, "provenance": {**ref["provenance"], "missing": [other]}},
            tmp_path,
        )
    )
    assert f"- {other}" in md and "8 G_eff a" not in md


def test_the_report_lists_the_runs_resumed_after_a_crash(ref, tmp_path):
    from analysis.dem_report import missing_section, resumed_runs

    runs = ref["impact_runs"]
    # In the bundle, the Bennu impact at the paper's stiffness was restarted once (its rerun
    # with checkpoints after the Mindlin singularity); tables exported before the column
    # count 0.
    assert resumed_runs(ref).to_dict("records") == [
        {"table": "impact_runs", "run_id": "impact-08aae07db6fef2b0", "resumed": 1}
    ]
    marked = runs.assign(resumed=[2] + [0] * (len(runs) - 1))
    got = resumed_runs({**ref, "impact_runs": marked})
    assert got.to_dict("records") == [
        {"table": "impact_runs", "run_id": runs["run_id"].iloc[0], "resumed": 2}
    ]
    md = "\n".join(missing_section({**ref, "impact_runs": marked}, tmp_path))
    assert f"- impact_runs {runs['run_id'].iloc[0]}: 2 restart(s)" in md and "8 G_eff a" in md
