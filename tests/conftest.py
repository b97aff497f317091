import functools
import sys

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
# Implicit broadcasting between arrays of different rank hides shape bugs: refuse it.
jax.config.update("jax_numpy_rank_promotion", "raise")


def pytest_collection_modifyitems(config, items):
    # Fail loudly rather than run in float32 if something switched x64 off.
    assert jax.config.jax_enable_x64


@functools.cache
def _lammps_missing() -> str | None:
    """Why LAMMPS cannot run here (None where it can): the `lammps` and `mpich` wheels of the
    `dem` extra, loaded and started once, on the first `dem` test that runs."""
    from dem_reference import DemError, lammps_version

    try:
        lammps_version()
    except (DemError, OSError) as exc:  # a wheel missing; a library that will not load
        return f"LAMMPS is not available ({type(exc).__name__}: {exc})"
    return None


#: Whether the running test is marked `dem` (the LAMMPS guard below reads it).
_DEM_TEST = [False]


def _lammps_guard(event: str, args: tuple) -> None:
    """An audit hook: outside `dem` tests, loading LAMMPS (its libraries) or starting a deck
    (the worker process) raises `DemError`, as where LAMMPS is absent. So the fast lane
    never loads LAMMPS, a test that needs it and is not marked `dem` fails, and code that
    reports LAMMPS only where it loads (an export's version, the report's restitution) is
    tested on its no-LAMMPS path."""
    if _DEM_TEST[0]:
        return
    if (
        event == "ctypes.dlopen"
        and args
        and args[0]
        and any(n in str(args[0]) for n in ("liblammps", "libmpi"))
    ):
        from dem_reference._engine import DemError

        raise DemError(f"LAMMPS is kept out of tests not marked dem ({args[0]})")
    if event == "subprocess.Popen" and len(args) > 1 and args[1]:
        if any(str(a).endswith(("dem_reference/_worker.py", "dem_reference._worker")) for a in args[1]):
            from dem_reference._engine import DemError

            raise DemError("LAMMPS decks are kept out of tests not marked dem")


sys.addaudithook(_lammps_guard)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    # Tests marked `dem` need LAMMPS: skip them, one reason each, where it is absent (before
    # their fixtures build any bed); the others may not load it (`_lammps_guard`).
    _DEM_TEST[0] = item.get_closest_marker("dem") is not None
    if _DEM_TEST[0]:
        reason = _lammps_missing()
        if reason is not None:
            pytest.skip(reason)


@pytest.fixture(scope="session")
def tiny_earth_bed(tmp_path_factory):
    """The `dem` tests' bed, 120 grains 40 mm wide over a 2.5 mm fixed layer, settled at
    Earth with one MPI rank, once per session: (its `BedSpec`, `Numerics`, settle `Stage`)."""
    import dem_reference as dem

    bed = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
    num = dem.Numerics()
    return bed, num, dem.settle_bed(bed, num, g=9.81, root=tmp_path_factory.mktemp("tiny-earth"))


@pytest.fixture(scope="session")
def seeded_cache(tiny_earth_bed):
    """`seeded_cache(root)`: a stage cache `root` (made if missing) holding a copy of the
    settled tiny bed's stage; returns `root`. Stages keyed on that bed start from the copy
    as from a settle run there (same folder name, same checksums): a module's stages need
    not settle the bed again (one settle is about a fifth of a module's DEM time)."""
    import shutil
    from pathlib import Path

    stage = tiny_earth_bed[2]

    def seed(root):
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        shutil.copytree(stage.path, root / stage.path.name)
        return root

    return seed


@pytest.fixture(autouse=True)
def _no_bundled_states(request, monkeypatch, tmp_path_factory):
    """A test computes every stage it asks for (its decks, its fake LAMMPS): the bundled bed
    states (`dem_reference._states`), which a run restores instead of computing, are out of
    its reach unless it is marked `bundled_states`."""
    if request.node.get_closest_marker("bundled_states") is not None:
        return
    from dem_reference import _states

    monkeypatch.setattr(_states, "STATES_DIR", tmp_path_factory.getbasetemp() / "no-bundled-states")


@pytest.fixture(autouse=True)
def _x64():
    assert jax.config.jax_enable_x64
    yield


@pytest.fixture
def plate_tables(tmp_path):
    """A factory writing two synthetic plate-drag runs (alpha 2e5 N/m^3 at 14.5 mm, lambda 0.9
    with rho_c 2000) as `runs.csv`, `recs.csv` in `tmp_path`; returns their paths."""
    import numpy as np
    import pandas as pd

    def make():
        runs = pd.DataFrame({"run_id": ["a", "b"], "speed": [0.01, 1.0], "height": [0.025, 0.025]})
        recs = pd.concat(
            [
                pd.DataFrame(
                    {
                        "run_id": rid,
                        "depth_centroid": 0.0145,
                        "fx": -(2e5 * 0.0145 + 0.9 * 2000 * v**2) * 0.025 * np.ones(50),
                        "fz": 1e3 * np.ones(50),
                    }
                )
                for rid, v in (("a", 0.01), ("b", 1.0))
            ]
        )
        runs.to_csv(tmp_path / "runs.csv", index=False)
        recs.to_csv(tmp_path / "recs.csv", index=False)
        return tmp_path / "runs.csv", tmp_path / "recs.csv"

    return make


@pytest.fixture(autouse=True)
def _close_figures():
    # Figures a test leaves open would pile up (matplotlib warns past 20, and warnings are
    # errors here): close them after every test that drew any.
    yield
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close("all")
