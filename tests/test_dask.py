"""DEM stages as Dask tasks: same results as serial, dead workers, concurrent requests."""

import os

import pandas as pd
import pytest

import dem_reference as dem
from dem_reference._graph import StageCall, jobqueue_cluster, run_dask, run_serial

pytestmark = [pytest.mark.dem, pytest.mark.slow]

distributed = pytest.importorskip("distributed")

BED = dem.BedSpec(n_grains=120, width=0.04, fixed_layer=2.5e-3)
NUM = dem.Numerics()


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _plan():
    ref = dem.ReferencePlan(bed=BED, numerics=NUM, ranks=1)
    return dem.MapPlan(
        reference=ref,
        gravities=("earth",),
        speeds_earth=(1.5,),
        angles_deg=(30.0, 60.0),
        t_max=0.4,
        keep_every=1,
    )


def test_map_through_dask_equals_serial(client, tmp_path, seeded_cache):
    from dem_reference._maps import map_calls

    calls = map_calls([_plan()])
    # The serial run starts from the session's settled bed; Dask settles its own (once).
    serial_root, dask_root = seeded_cache(tmp_path / "serial"), tmp_path / "dask"
    memo: dict = {}
    serial = {label: run_serial(call, memo, serial_root) for label, call in calls}
    stages, failures = run_dask(calls, client, root=dask_root, log=lambda s: None)
    assert failures == [] and set(stages) == set(serial)
    for label, st in stages.items():
        assert st.key == serial[label].key  # content-addressed: same inputs, same stage
        pd.testing.assert_frame_equal(
            pd.read_csv(st.path / "trajectory.csv"), pd.read_csv(serial[label].path / "trajectory.csv")
        )
    # The shared bed ran once: one settle stage, no temporary folders left.
    assert len(list(dask_root.glob("settle-*"))) == 1
    assert not [p for p in dask_root.iterdir() if p.name.startswith(".")]
    # Again: every stage is read from the cache here, none becomes a Dask task (cached
    # tasks would teach Dask that these stages take milliseconds).
    lines: list[str] = []
    again, failures = run_dask(calls, client, root=dask_root, log=lines.append)
    assert failures == [] and {k: v.key for k, v in again.items()} == {k: v.key for k, v in stages.items()}
    assert len(lines) == 1 and lines[0].endswith(" stages found in the cache; 0 to compute")
    assert int(lines[0].split()[0]) >= len(calls)


def test_every_stage_function_has_a_dask_duration_guess():
    from dem_reference._arms import arm_tasks
    from dem_reference._graph import STAGE_FUNCTIONS
    from dem_reference._maps import map_calls

    calls = [*dem.plan_tasks(), *arm_tasks(), *map_calls([_plan()])]
    assert {c.fn.__name__ for _, call in calls for c in call.chain()} <= set(STAGE_FUNCTIONS)


def test_a_killed_worker_is_rescheduled(client, tmp_path):
    marker = tmp_path / "killed-once"
    root = tmp_path / "cache"

    def settle_or_die(*args, **kwargs):
        try:
            distributed.get_worker()
        except ValueError:  # the client's cache lookup before submitting: not a task
            return dem.settle_bed(*args, **kwargs)
        if not marker.exists():
            marker.write_text("x")
            os._exit(1)  # the worker process dies mid-task
        return dem.settle_bed(*args, **kwargs)

    settle_or_die.__name__ = "settle_bed"
    call = StageCall(settle_or_die, None, (BED, NUM), {"g": 9.81})
    stages, failures = run_dask([("bed", call)], client, root=root, log=lambda s: None)
    assert marker.exists() and failures == []
    assert (stages["bed"].path / "stage.json").exists()


def test_two_requests_for_one_stage_leave_one_complete_stage(client, tmp_path):
    # The stage is never run twice at once: a request while the other runs it is refused
    # (its build folder locked), one after it finds the stage.
    root = tmp_path / "cache"
    a = StageCall(dem.settle_bed, None, (BED, NUM), {"g": 9.81})
    futures = [client.submit(run_serial, a, {}, root, key=f"twin-{i}", pure=False) for i in range(2)]
    distributed.wait(futures)
    done = [f.result() for f in futures if f.status == "finished"]
    refused = [f.exception() for f in futures if f.status == "error"]
    assert done and len({s.key for s in done}) == 1
    for e in refused:
        assert isinstance(e, dem.DemError) and "being computed by another process" in str(e)
        assert f".settle-{done[0].key}.tmp-run" in str(e)
    assert [p.name for p in root.iterdir()] == [f"settle-{done[0].key}"]


# dask-jobqueue's local scheduler leaves a socket for the garbage collector: not ours.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_jobqueue_clusters_write_the_batch_options():
    pytest.importorskip("dask_jobqueue")
    cluster = jobqueue_cluster(
        "slurm", queue="compute", cores=16, memory="32GB", walltime="02:00:00", ranks=2
    )
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH -p compute" in script and "#SBATCH -t 02:00:00" in script
    # 16 cores for the job, 8 single-threaded workers: each LAMMPS run has its 2 MPI ranks.
    assert "--cpus-per-task=16" in script and "--nworkers 8" in script and "--nthreads 1" in script


def test_unknown_scheduler_is_a_parameter_error():
    import drft
    from dem_reference._graph import make_client

    with pytest.raises(drft.ParameterError, match="scheduler = 'sge'"):
        make_client("sge")
    with pytest.raises(drft.ParameterError, match="cores/memory/walltime"):
        make_client("slurm", cores=4)
