"""The batch engine (imdnet.batch): local processes and dask.distributed give the same dataset, a worker killed
mid-build loses nothing once the build is run again, and without dask the executor is refused in one line."""

import multiprocessing
import os
import subprocess
import sys
import textwrap
import time

import pytest

from imdnet.batch import WORKER_LOST, Outcome, check_executor, run_jobs
from imdnet.data import build_dataset
from imdnet.errors import ImdnetError
from sphparam.io import save_mesh

from .conftest import blob

#: a worker preload (dask's ``distributed.worker.preload``): the worker that starts building shape b3 first
#: SIGKILLs itself, as the kernel's OOM killer or a preempted node would
_KILLER = """
import os
import signal
from pathlib import Path

MARKER = Path({marker!r})


def dask_setup(worker):
    import imdnet.data.build as build

    real = build.build_shape

    def build_shape(path, out_file, *args, **kwargs):
        if Path(path).stem == "b3" and not MARKER.exists():
            MARKER.touch()
            os.kill(os.getpid(), signal.SIGKILL)
        return real(path, out_file, *args, **kwargs)

    build.build_shape = build_shape
"""


def _files(folder):
    """Every file under ``folder`` (hidden ones included) with its bytes."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def six_shapes(tmp_path_factory):
    src = tmp_path_factory.mktemp("six") / "src"
    src.mkdir()
    for k in range(6):
        save_mesh(src / f"b{k}.ply", *blob(k, level=2))
    return src


def test_dask_builds_the_same_files_and_a_killed_worker_loses_nothing(six_shapes, tmp_path, monkeypatch):
    pytest.importorskip("dask.distributed")  # before dask.config.set, which would forget the defaults it loads
    import dask

    import imdnet.batch

    monkeypatch.setattr(imdnet.batch, "_IN_FLIGHT", 2)  # tasks submitted as others finish

    ref = tmp_path / "ref"
    assert {r["status"] for r in build_dataset([six_shapes], ref, r=3)} == {"built"}
    marker = tmp_path / "killed"
    killer = tmp_path / "killer.py"
    killer.write_text(_KILLER.format(marker=str(marker)))
    out = tmp_path / "dask"
    seen = []
    # allowed-failures 0: a task whose worker dies is not retried by dask, so the build reports it (with the
    # default, 3, dask itself runs it again on another worker)
    with dask.config.set({"distributed.worker.preload": [str(killer)], "distributed.scheduler.allowed-failures": 0}):
        rows = build_dataset([six_shapes], out, r=3, executor="dask", workers=2,
                             progress=lambda done, total, row: seen.append((done, total, row["name"])))
    assert marker.exists()  # the worker really was killed
    assert [d for d, _, _ in seen] == list(range(1, 7)) and {t for _, t, _ in seen} == {6}
    failed = {r["name"]: r["reason"] for r in rows if r["status"] == "failed"}
    assert "b3" in failed and all(reason.endswith(WORKER_LOST) for reason in failed.values()), failed
    built = [r["name"] for r in rows if r["status"] == "built"]
    assert len(built) + len(failed) == 6 and len(built) >= 2
    for name in built:  # the same bytes as the local executor's
        assert (out / f"{name}.npz").read_bytes() == (ref / f"{name}.npz").read_bytes()
    # running it again (the preload no longer kills), on a running cluster named by its scheduler's address, builds
    # exactly the lost shapes: the same dataset as the local executor's
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        rows = build_dataset([six_shapes], out, r=3, executor="dask", scheduler=cluster.scheduler_address)
    assert {r["name"]: r["status"] for r in rows} == {n: "built" if n in failed else "skipped" for n in
                                                      (f"b{k}" for k in range(6))}
    assert _files(out) == _files(ref)  # every shape file and the manifest byte-identical; no temporary file


def _square_or_die(k):
    """A job: ``k * k`` after a moment; job 3 kills its process halfway (as the OOM killer would)."""
    time.sleep(0.1)
    if k == 3:
        os._exit(9)
    time.sleep(0.1)
    return k * k


def _workers():
    return [c for c in multiprocessing.active_children() if c.name == "imdnet-batch-worker"]


def test_a_dead_local_worker_loses_its_own_job_only():
    """8 jobs on 2 processes: the one whose process dies is lost, the other running one and those queued finish."""
    outcomes = list(run_jobs(_square_or_die, range(8), workers=2, start_method="fork"))
    assert sorted(outcomes, key=lambda o: o.index) == [Outcome(3, lost=WORKER_LOST) if k == 3 else Outcome(k, k * k)
                                                       for k in range(8)]
    outcomes = list(run_jobs(os._exit, [3, 3], workers=2, start_method="fork"))
    assert sorted(o.index for o in outcomes) == [0, 1] and {o.lost for o in outcomes} == {WORKER_LOST}
    assert sorted(run_jobs(abs, [-1, 2, -3], workers=2, start_method="fork"), key=lambda o: o.index) == \
        [Outcome(0, 1), Outcome(1, 2), Outcome(2, 3)]
    assert list(run_jobs(abs, [-4])) == [Outcome(0, 4)]  # in this process
    assert not _workers()


def test_a_failing_or_stopped_local_run_ends_its_own_processes_only():
    other = multiprocessing.get_context("fork").Process(target=time.sleep, args=(60,))  # not the pool's
    other.start()
    try:
        with pytest.raises(ValueError, match="invalid literal") as info:
            list(run_jobs(int, ["1", "x", "2", "3"], workers=2, start_method="fork"))
        assert "Traceback" in str(info.value.__cause__)  # the worker's traceback
        assert not _workers() and other.is_alive()
        outcomes = run_jobs(time.sleep, [0, 30, 30], workers=2, start_method="fork")
        assert next(outcomes).index == 0
        outcomes.close()  # the caller stops (as Ctrl-C does): the running 30 s jobs end now
        assert not _workers() and other.is_alive()
    finally:
        other.terminate()
        other.join()


def test_a_scheduler_lost_mid_run_is_one_error_naming_it():
    pytest.importorskip("dask.distributed")
    import dask
    from dask.distributed import LocalCluster

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):  # the client's reconnection gives up soon
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None)
        address, seen = cluster.scheduler_address, []
        with pytest.raises(ImdnetError, match=f"scheduler {address}: connection lost or jobs cancelled while they "
                                              r"ran \(scheduler-connection-lost\); run the command again"):
            for outcome in run_jobs(time.sleep, [0, 1, 1], executor="dask", scheduler=address):
                seen.append(outcome)
                cluster.close()  # the scheduler goes away while the other jobs run or wait
    assert seen == [Outcome(0, None)]


@pytest.mark.parametrize("kwargs, message", [
    ({"executor": "spark"}, "executor must be one of local, dask, got 'spark'"),
    ({"executor": "local", "workers": 0}, "workers must be an integer >= 1, got 0"),
    ({"executor": "local", "scheduler": "tcp://h:8786"}, "scheduler applies to executor 'dask' only"),
    ({"executor": "dask", "workers": 2, "scheduler": "tcp://h:8786"}, "the cluster of a scheduler has its own"),
])
def test_bad_executor_options_are_refused(kwargs, message):
    with pytest.raises(ImdnetError, match=message):
        check_executor(**kwargs)


def test_without_dask_the_executor_is_refused_in_one_line(six_shapes, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)  # `import dask` now fails as if it were not installed
    with pytest.raises(ImdnetError) as info:
        check_executor("dask")
    assert str(info.value) == ("executor 'dask' needs dask.distributed, which is not installed: "
                               "pip install 'imdnet[cluster]'")
    with pytest.raises(ImdnetError, match=r"imdnet\[cluster\]"):
        build_dataset([six_shapes], tmp_path / "data", r=3, executor="dask")
    assert not (tmp_path / "data").exists()  # refused before any work
    assert build_dataset([six_shapes / "b0.ply"], tmp_path / "data", r=3)[0]["status"] == "built"  # local: works


def test_nothing_imports_dask_until_it_is_asked_for():
    code = textwrap.dedent("""
        import sys
        import imdnet.batch, imdnet.data, imdnet.data.build, imdnet.data.shards, imdnet.data.samples
        import imd_cli.app, imd_cli.dataset, imd_cli.denoise
        assert not [m for m in sys.modules if m.split(".")[0] in ("dask", "distributed")], "dask imported"
        print("ok")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr
