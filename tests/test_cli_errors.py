"""Every refused input of issue 13 through `main([...])`: exit 2, one line naming the flag, no traceback,
nothing computed; strict JSON from every `--json`; the API checks behind them."""

import json
import math
import shutil

import numpy as np
import pandas as pd
import pytest

import drft
from analysis.cli import main


def strict_json(text: str):
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def refused(argv, capsys, *needles, code=2):
    """Run `main(argv)`: the exit code, and one stderr line holding every needle."""
    assert main([str(a) for a in argv]) == code
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if anything is integrated or swept: inputs must be refused first."""

    def boom(*a, **k):
        raise AssertionError("computed before refusing the input")

    monkeypatch.setattr(drft, "simulate", boom)
    monkeypatch.setattr(drft, "sweep", boom)


# ----------------------------------------------------------------------------- output paths


@pytest.mark.parametrize(
    "cmd",
    [
        ["simulate", "--speed", "1", "--angle", "30", "--out"],
        ["simulate", "--speed", "1", "--angle", "30", "--plot"],
        ["sweep", "--froude", "5", "--angles", "30", "--out"],
    ],
)
def test_output_file_refused_before_computing(cmd, tmp_path, capsys, monkeypatch, no_compute):
    flag = cmd[-1]
    refused([*cmd, tmp_path], capsys, f"{flag} = '{tmp_path}'", "existing folder")
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    refused([*cmd, plain / "t.svg"], capsys, flag, "is a file")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)  # refused by its mode, root included
    refused([*cmd, ro / "t.svg"], capsys, flag, "ro is not writable")
    assert list(ro.iterdir()) == []


def test_plot_format_refused(tmp_path, capsys, no_compute):
    refused(
        ["simulate", "--speed", "1", "--angle", "30", "--plot", tmp_path / "t.bmp"], capsys, "--plot", ".svg"
    )


@pytest.mark.parametrize("cmd", [["map", "--from-csv", "x.csv"], ["contours"], ["reproduce", "--quick"]])
def test_output_folder_refused(cmd, tmp_path, capsys, no_compute):
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    refused([*cmd, "--out", plain], capsys, "--out", "existing file")
    refused([*cmd, "--out", plain / "sub"], capsys, "--out", "is a file")


@pytest.mark.parametrize("sub", ["reference", "map", "control"])
def test_dem_paths_refused(sub, tmp_path, capsys, monkeypatch):
    import dem_reference as dem

    monkeypatch.setattr(dem, "run_reference", lambda *a, **k: pytest.fail("ran"))
    monkeypatch.setattr(dem, "run_map", lambda *a, **k: pytest.fail("ran"))
    plain = tmp_path / "file.txt"
    plain.write_text("x")
    refused(["dem", sub, "--cache", plain], capsys, "--cache", "existing file")
    refused(["dem", sub, "--cache", plain / "c"], capsys, "--cache", "is a file")
    refused(["dem", sub, "--export-only", "--cache", plain], capsys, "--cache", "existing file")
    refused(["dem", sub, "--out", plain], capsys, "--out", "existing file")
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    refused(["dem", sub, "--cache", ro / "c"], capsys, "--cache", "ro is not writable")
    assert list(ro.iterdir()) == []


# ----------------------------------------------------------------------------- input tables


@pytest.mark.parametrize(
    "content, needles",
    [
        ("", ("RUNS", "empty file")),
        ("run_id,velocity,height\na,0.1,0.02\n", ("RUNS", "missing column(s) speed")),
        (b"\x00\x01binary", ("RUNS", "binary")),
        ("run_id,speed,height\na,nan,0.02\n", ("RUNS", "row 1", "'speed'")),
        ("run_id,speed,height\na,0.1,0\n", ("RUNS", "row 1", "'height'")),
        ("run_id,speed,height\n,,\n", ("RUNS", "row 1")),
        (None, ("RUNS", "folder")),
    ],
)
def test_fit_plate_refuses_bad_runs(content, needles, tmp_path, capsys, plate_tables):
    runs, recs = plate_tables()
    if content is None:
        runs = tmp_path / "adir"
        runs.mkdir()
    elif isinstance(content, bytes):
        runs.write_bytes(content)
    else:
        runs.write_text(content)
    refused(["fit", "plate", runs, recs], capsys, *needles)


def test_fit_plate_refuses_bad_records_and_rho_c(tmp_path, capsys, plate_tables):
    runs, recs = plate_tables()
    text = recs.read_text().splitlines()
    recs.write_text("\n".join(text[:1] + [text[1].replace("0.0145", "nan", 1)] + text[2:]) + "\n")
    refused(["fit", "plate", runs, recs], capsys, "RECORDS", "row 1", "'depth_centroid'")
    runs, recs = plate_tables()
    refused(["fit", "plate", runs, recs, "--rho-c", "-1"], capsys, "--rho-c = -1.0")


def test_fit_plate_json_is_strict(tmp_path, capsys, plate_tables):
    runs, recs = plate_tables()
    pd.DataFrame({"run_id": ["a"], "speed": [0.01], "height": [0.025]}).to_csv(runs, index=False)
    assert main(["fit", "plate", str(runs), str(recs), "--json"]) == 0  # one speed: lambda is NaN
    f = strict_json(capsys.readouterr().out)
    assert f["lambda"] is None and f["alpha_x"] > 0


_MAP_HEADER = "g,gravity,speed,froude,angle_deg,gamma_s,outcome"
_MAP_ROW = "9.81,earth,1.0,3.667,30,0,full-stop"


@pytest.mark.parametrize(
    "content, needles",
    [
        (None, ("--from-csv", "an existing CSV file")),
        ("", ("--from-csv", "empty file")),
        (_MAP_HEADER + "\n", ("--from-csv", "a header and no rows")),
        ("g,gravity,speed\n9.81,earth,1\n", ("--from-csv", "missing column(s)", "froude")),
        (b"\x89PNG\x00\x00", ("--from-csv", "binary")),
        (_MAP_HEADER + "\n" + _MAP_ROW + "\n9.81,earth,1.0\n", ("--from-csv", "line 3", "3 fields")),
        (_MAP_HEADER + "\n" + _MAP_ROW.replace("earth", "") + "\n", ("--from-csv", "row 1", "'gravity'")),
        (
            _MAP_HEADER + "\n" + _MAP_ROW.replace("full-stop", "banana") + "\n",
            ("--from-csv", "'banana'", "one of"),
        ),
        (
            _MAP_HEADER + "\n" + _MAP_ROW + "\n" + _MAP_ROW[:14] + "\n",
            ("--from-csv", "line 3"),
        ),  # cut in half
    ],
)
def test_map_from_csv_refused(content, needles, tmp_path, capsys, no_compute):
    path = tmp_path / "map.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    refused(["map", "--from-csv", path, "--out", tmp_path / "m"], capsys, *needles)
    assert not (tmp_path / "m").exists()


# ----------------------------------------------------------------------------- values and flags


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["simulate", "--speed", "1", "--angle", "30", "--radius", "1e308"], "--radius = 1e+308"),
        (
            # --density is the grains' since issue 21: the disc's mass overflows with its own density
            ["simulate", "--speed", "1", "--angle", "30", "--impactor-density", "1e308", "--radius", "1"],
            "--impactor-density = 1e+308",
        ),
        (["simulate", "--froude", "-1", "--angle", "30"], "--froude = -1.0"),
        (["simulate", "--froude", "nan", "--angle", "30"], "--froude = nan"),
        (["simulate", "--speed", "1", "--angle", "30", "--bond", "-1"], "--bond = -1.0"),
        (["simulate", "--speed", "1", "--angle", "30", "--bond", "0"], "--bond = 0.0"),
        (["simulate", "--speed", "1", "--angle", "30", "--lam", "nan"], "--lam = nan"),
        (["simulate", "--speed", "1", "--angle", "30", "--zeta", "-1"], "--zeta = -1.0"),
        (["contours", "--out", "OUT", "--froude", "-1"], "--froude = -1.0"),
        (["contours", "--out", "OUT", "--speeds", "1", "--angles", "100"], "--angles = 100.0"),
        (["contours", "--out", "OUT", "--froude", "5", "--angles", "30", "--bond", "-2"], "--bond = -2.0"),
        (["contours", "--out", "OUT", "--outline-every", "nan"], "--outline-every = nan"),
        (["scaling", "--froude", "nan"], "--froude = nan"),
        (["scaling", "--angle", "0"], "--angle = 0.0"),
        (["scaling", "--cohesion", "-1"], "--cohesion = -1.0"),
        (["map", "--gamma-s", "-1", "--out", "OUT"], "--gamma-s = -1.0 is invalid; accepted: [0, inf) J/m^2"),
        (["dem", "reference", "--scheduler", "mpi"], "--scheduler = 'mpi'"),
        (["dem", "map", "--scheduler", "tcp://nohostport"], "--scheduler = 'tcp://nohostport'"),
        (
            ["dem", "reference", "--scheduler", "slurm", "--cores", "4", "--memory", "8GB"],
            "--walltime = None",
        ),
        (
            ["dem", "reference", "--scheduler", "serial", "--workers", "2"],
            "--workers = 2 is invalid; accepted: only with --scheduler local",
        ),
        (["dem", "control", "--scheduler", "local", "--workers", "0"], "--workers = 0"),
        (["dem", "map", "--scheduler", "local", "--queue", "q"], "--queue = 'q'"),
    ],
)
def test_values_name_the_flag(argv, needle, tmp_path, capsys, no_compute):
    refused([str(a).replace("OUT", str(tmp_path)) for a in argv], capsys, needle)


@pytest.mark.parametrize(
    "argv, needle",
    [
        # mars is a preset since issue 21 (drft.BODIES): an unknown body is refused instead
        (["map", "--gravity", "pluto", "--out", "OUT"], "--gravity = 'pluto'"),
        (["sweep", "--froude", "0", "--angles", "30", "--out", "OUT/s.csv"], "--froude = 0.0"),
        (["sweep", "--speeds", "-2", "--angles", "30", "--out", "OUT/s.csv"], "--speeds = -2.0"),
        (
            ["sweep", "--froude", "5", "--angles", "30", "--cohesion", "-1", "--out", "OUT/s.csv"],
            "--cohesion = -1.0",
        ),
    ],
)
def test_sweep_values_name_the_flag(argv, needle, tmp_path, capsys):
    # drft.sweep checks every case before the first integration (its own contract).
    refused([str(a).replace("OUT", str(tmp_path)) for a in argv], capsys, needle)


def test_dem_summary_refuses_missing_and_corrupt_data(tmp_path, capsys):
    import dem_reference as dem

    refused(["dem", "summary", "--data", tmp_path / "nope"], capsys, f"--data = '{tmp_path / 'nope'}'")
    data = tmp_path / "data"
    shutil.copytree(
        dem.DATA_DIR, data, ignore=shutil.ignore_patterns("*trajectories.csv", "*records.csv", "decks")
    )
    (data / "provenance.json").write_text('{"missing": [1, 2')
    refused(["dem", "summary", "--data", data, "--json"], capsys, "--data", "provenance.json", "invalid JSON")
    (data / "provenance.json").write_text("{}")
    (data / "impact_runs.csv").write_bytes(b"\xff\xfe\x00garbage")
    refused(["dem", "summary", "--data", data], capsys, "--data", "impact_runs.csv")


def test_simulate_huge_speed_json_is_strict_or_fails_cleanly(capsys):
    code = main(["simulate", "--speed", "1e308", "--angle", "30", "--json"])
    captured = capsys.readouterr()
    if code == 0:
        strict_json(captured.out)
    else:
        assert code == 1 and len(captured.err.strip().splitlines()) == 1 and "Traceback" not in captured.err


def test_sweep_interrupt_says_nothing_was_written(tmp_path, capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(drft, "sweep", interrupted)
    assert (
        main(["sweep", "--froude", "5", "--angles", "30", "--out", str(tmp_path / "s.csv"), "--no-progress"])
        == 130
    )
    err = capsys.readouterr().err
    assert "nothing was written" in err and "kept" not in err
    assert not (tmp_path / "s.csv").exists()


# ----------------------------------------------------------------------------- DEM scheduler wiring


class _FakeClient:
    def __init__(self):
        self.closed = False
        self.cluster = None

    def close(self):
        self.closed = True


@pytest.mark.parametrize("sub", ["reference", "map", "control"])
def test_dem_scheduler_builds_passes_and_closes_a_client(sub, tmp_path, capsys, monkeypatch):
    import dem_reference as dem
    from dem_reference import _graph

    made, seen = [], {}

    def make_client(scheduler, **kw):
        made.append((scheduler, kw))
        c = _FakeClient()
        seen["client"] = c
        return c

    def run(plan, **kw):
        seen.update(kw)
        return []

    monkeypatch.setattr(_graph, "make_client", make_client)
    monkeypatch.setattr(dem, "run_reference", lambda plan, only=None, **kw: run(plan, only=only, **kw))
    monkeypatch.setattr(dem, "run_map", run)
    monkeypatch.setattr(dem, "export_reference", lambda *a, **k: {"missing": [], **k})
    monkeypatch.setattr(dem, "export_map", lambda *a, **k: seen.update(export=k) or {"missing": []})
    extra = ["--replace"] if sub == "map" else []
    assert (
        main(
            [
                "dem",
                sub,
                "--scheduler",
                "local",
                "--workers",
                "3",
                "--ranks",
                "1",
                "--cache",
                str(tmp_path / "c"),
                "--out",
                str(tmp_path / "o"),
                *extra,
            ]
        )
        == 0
    )
    assert made == [
        (
            "local",
            {
                "ranks": 1,
                "workers": 3,
                "queue": None,
                "cores": None,
                "memory": None,
                "walltime": None,
                "jobs": 1,
                "log": made[0][1]["log"],
            },
        )
    ]
    assert seen["client"] is seen["client"] and seen["client"].closed
    if sub == "control":
        assert seen["only"] == ("control",)
    if sub == "map":
        assert seen["export"]["replace"] is True
    # serial: no client at all
    made.clear()
    assert (
        main(
            [
                "dem",
                sub,
                "--scheduler",
                "serial",
                "--cache",
                str(tmp_path / "c"),
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 0
    )
    assert made == [] and seen["client"] is None
    capsys.readouterr()


def test_dem_control_runs_the_null_control_only(tmp_path, capsys, monkeypatch):
    import dem_reference as dem

    asked = {}

    def run_reference(plan, **kw):
        asked.update(kw)
        return ["control earth: stopped here"]

    monkeypatch.setattr(dem, "run_reference", run_reference)
    monkeypatch.setattr(dem, "export_reference", lambda plan, **kw: {"missing": []})
    refused(
        ["dem", "control", "--cache", tmp_path / "c", "--out", tmp_path / "o"],
        capsys,
        "1 stages failed",
        code=1,
    )
    assert asked["only"] == ("control",)


def test_dem_map_export_refusal_is_one_line(tmp_path, monkeypatch, capsys):
    import dem_reference as dem

    monkeypatch.setenv("DRFT_DEM_CACHE", str(tmp_path / "empty-cache"))
    maps = tmp_path / "maps"
    shutil.copytree(dem.MAP_DIR, maps, ignore=shutil.ignore_patterns("map_trajectories.csv"))
    # A bundled table deleted: a damaged export, refused before anything is read from the cache.
    refused(
        ["dem", "map", "--export-only", "--out", maps],
        capsys,
        "--out",
        "damaged",
        "map_trajectories.csv",
        "--replace",
    )
    # Nothing was written: the folder holds what was copied, no more.
    assert sorted(p.name for p in maps.iterdir()) == sorted(
        p.name for p in dem.MAP_DIR.iterdir() if p.name != "map_trajectories.csv"
    )


# ----------------------------------------------------------------------------- the API checks


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: drft.froude(1, -9.81), "gravity"),
        (lambda: drft.froude(-1, 9.81), "speed"),
        (lambda: drft.speed_from_froude(math.nan, 9.81), "froude"),
        (lambda: drft.speed_from_froude(1e308, 1e300), "froude"),
        (lambda: drft.bond(-1, 9.81), "gamma_s"),
        (lambda: drft.bond(0.1, 0.0), "gravity"),
        (lambda: drft.gamma_s_from_bond(-math.inf, 9.81), "bond"),
        (lambda: drft.traction_from_bond(math.nan, 9.81), "bond"),
        (lambda: drft.traction_bond(-1.0, 9.81), "cohesion"),
        (lambda: drft.tensile_strength_fit(-1), "gamma_s"),
        (lambda: drft.froude_scaled_speed(True, 9.81), "speed_earth"),
        (lambda: drft.Impactor(radius=1e308), "radius"),
        (lambda: drft.Medium(packing=True), "packing"),
        (lambda: drft.SolverSettings(n_save=True), "n_save"),
        (lambda: drft.simulate(speed="2", angle_deg=30.0), "speed"),
        (lambda: drft.simulate(speed=True, angle_deg=30.0), "speed"),
        (lambda: drft.simulate(speed=1.0, angle_deg=np.array([30.0, 40.0])), "angle_deg"),
    ],
)
def test_api_refuses_with_parameter_error(call, name):
    with pytest.raises(drft.ParameterError) as info:
        call()
    assert info.value.name == name


def test_api_infinite_bond_means_no_cohesion():
    assert drft.bond(0.0, 9.81) == math.inf
    assert drft.traction_from_bond(math.inf, 9.81) == 0.0 == drft.gamma_s_from_bond(np.float64(np.inf), 1.0)
    assert drft.tensile_strength_fit(0) == 0.0


def test_traced_values_ask_for_concrete_numbers():
    import jax
    import jax.numpy as jnp

    with pytest.raises(drft.ParameterError, match="cohesion is a traced JAX value.*Coefficients"):
        jax.jit(lambda c: drft.Medium(cohesion=c).cohesion)(1.0)
    with pytest.raises(drft.ParameterError, match="gravity is a traced JAX value.*Coefficients"):
        jax.vmap(lambda g: drft.coefficients(drft.Impactor(), drft.Medium(), g).k_coh)(jnp.array([1.0, 2.0]))


def test_empty_frames_are_refused():
    from analysis.compare import map_agreement
    from analysis.figures import behaviour_maps
    from analysis.separation import separation_fits

    empty = pd.DataFrame(columns=["g", "gravity", "speed", "froude", "angle_deg", "gamma_s", "outcome"])
    for call in (
        lambda: behaviour_maps(empty),
        lambda: separation_fits(empty),
        lambda: map_agreement(empty, empty),
    ):
        with pytest.raises(drft.ParameterError, match="no rows|empty table"):
            call()


def test_fit_dem_refuses_bad_iterations_and_outputs_before_fitting(tmp_path, capsys, monkeypatch):
    import analysis.skill

    def boom(*a, **k):
        raise AssertionError("fitted before refusing the input")

    monkeypatch.setattr(analysis.skill, "fit_dem", boom)
    refused(["fit", "dem", "--max-iterations", "0"], capsys, "--max-iterations = 0")
    (tmp_path / "ro.csv").write_text("x\n")
    (tmp_path / "ro.csv").chmod(0o444)
    refused(["fit", "dem", "--out", tmp_path / "ro.csv"], capsys, "--out")
    refused(["fit", "dem", "--holdout", "bennu"], capsys, "--holdout")


def test_fit_dem_reports_an_unconverged_fit_without_numbers(capsys, monkeypatch):
    import analysis.skill

    row = dict.fromkeys(analysis.skill.FIT_COLUMNS, float("nan")) | {
        "holdout": "none",
        "model": "fit",
        "bond_dem": math.inf,
        "converged": False,
        "iterations": 40,
        "n_ensembles": 25,
        "n_impacts": 176,
        "ensembles": "x",
    }
    monkeypatch.setattr(analysis.skill, "fit_dem", lambda *a, **k: pd.DataFrame([row]))
    assert main(["fit", "dem"]) == 1
    out = capsys.readouterr().out
    assert "not converged in 40 iterations (no result)" in out and "k_alpha" not in out


def test_fit_dem_forms_refuses_a_missing_folder_and_unknown_models_before_fitting(
    tmp_path, capsys, monkeypatch
):
    import analysis.skill

    def boom(*a, **k):
        raise AssertionError("fitted before refusing the input")

    monkeypatch.setattr(analysis.skill, "skill_table", boom)
    refused(["fit", "dem", "--forms", "deep-drag"], capsys, "--out = None is invalid; accepted: a folder")
    refused(["fit", "dem", "--forms", "rate", "--out", tmp_path], capsys, "--forms")
    (tmp_path / "file").write_text("x\n")
    refused(["fit", "dem", "--forms", "fit", "--out", tmp_path / "file"], capsys, "--out")


def test_fit_dem_forms_writes_the_skill_tables_of_the_named_models(tmp_path, capsys, monkeypatch):
    import analysis.skill
    import dem_reference

    calls = {}

    def table(ref, **kw):
        calls.update(kw)
        sk = pd.DataFrame(
            [
                dict.fromkeys(analysis.skill.SKILL_COLUMNS, 0.5)
                | {"holdout": "cells", "split": s, "model": m, "bond_dem": math.inf, "n_impacts": 7}
                for s in ("train", "held-out")
                for m in ("paper", "deep-drag")
            ],
            columns=analysis.skill.SKILL_COLUMNS,
        )
        fit = dict.fromkeys(analysis.skill.FIT_COLUMNS, float("nan")) | {
            "holdout": "cells",
            "model": "deep-drag",
            "bond_dem": math.inf,
            "converged": False,
            "iterations": 80,
        }
        prob = pd.DataFrame(columns=analysis.skill.PROB_COLUMNS)
        return sk, pd.DataFrame([fit], columns=analysis.skill.FIT_COLUMNS), prob

    monkeypatch.setattr(dem_reference, "load_reference", lambda *a, **k: {})
    monkeypatch.setattr(analysis.skill, "skill_table", table)
    out = tmp_path / "forms"
    code = main(
        ["fit", "dem", "--forms", "deep-drag", "fit", "deep-drag", "--holdout", "cells", "--out", str(out)]
    )
    assert code == 1  # one fit did not converge: said so, and the exit says so
    assert calls["models"] == ("deep-drag", "fit") and calls["holdouts"] == ("cells",)
    text = capsys.readouterr().out
    assert "cells held-out deep-drag Bo inf: agreement 0.50 (ceiling 0.50), rms 0.50 a, 7 impacts" in text
    assert "cells deep-drag Bo inf: not converged in 80 iterations" in text
    for name in ("drft_skill.csv", "drft_skill_fits.csv", "drft_prob.csv"):
        assert (out / name).is_file() and (out / f"{name}.units.json").is_file()
    assert list(pd.read_csv(out / "drft_skill.csv")["model"]) == ["paper", "deep-drag"] * 2
