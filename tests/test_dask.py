"""The runner on a real distributed engine: a ``distributed.LocalCluster`` of 2 worker processes,
each in a working folder of its own, with no access to the client's output folder. The results
come back to the client, which writes them; an interrupted run keeps what finished and resumes."""

import json
import os
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed")


def _own_folder(dask_worker):
    """Move a worker into a fresh folder of its own, and take its means of writing a result away
    (run on every worker by ``client.run``): a worker that tried to write one would fail its job."""
    import tempfile

    from pathrl.experiments import runner

    def refused(*args, **kwargs):
        raise PermissionError("a worker must not write results: the client writes them")

    runner.save_result = runner._atomic_write = refused
    folder = tempfile.mkdtemp(prefix="worker-", dir=dask_worker.local_directory)
    os.chdir(folder)
    return os.getcwd()


def test_quick_reproduction_on_a_local_cluster_interrupted_and_resumed(tmp_path, monkeypatch):
    from pathrl.experiments.exploration import make_jobs, reproduce
    from pathrl.experiments.runner import run_jobs

    client_dir = tmp_path / "client"
    client_dir.mkdir()
    monkeypatch.chdir(client_dir)  # "runs" below is relative: only the client's folder has it
    methods, seeds, steps = [("ppo", False)], 3, 200  # the cheapest runs: the cluster is what is tested
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  local_directory=str(tmp_path / "workers")) as cluster, \
            distributed.Client(cluster) as client:
        folders = client.run(_own_folder)
        assert len(set(folders.values())) == 2 and str(client_dir) not in folders.values()
        assert set(client.run(os.getpid).values()).isdisjoint({os.getpid()})  # other processes

        class Interrupt(Exception):
            pass

        def stop(name, result):
            raise Interrupt(name)

        jobs = make_jobs(range(seeds), steps, methods, backend="sb3")
        with pytest.raises(Interrupt):  # as a Ctrl-C after the first result lands
            run_jobs(jobs, "runs", scheduler=client, progress=False, on_result=stop)
        first = {p.stem: p.stat().st_mtime_ns for p in Path("runs").glob("ppo-s0?.json")}
        assert len(first) == 1
        name = next(iter(first))
        assert json.loads(Path(f"runs/{name}.json").read_text())["arrays"]  # the arrays came back too
        assert Path(f"runs/{name}.npz").exists()

        summary = reproduce(seeds=seeds, steps=steps, methods=methods, out="runs", backend="sb3",
                            scheduler=cluster.scheduler_address, progress=False)
    assert summary["finished_jobs"] == seeds
    after = {p.stem: p.stat().st_mtime_ns for p in Path("runs").glob("ppo-s0?.json")}
    assert len(after) == seeds and after[name] == first[name], "a finished job was redone"
    session = json.loads(Path("runs/sessions.json").read_text())[-1]
    assert session["jobs_run"] == seeds - 1 and "--scheduler" in session["command"]
    for folder in folders.values():  # the workers wrote nothing where they ran
        assert not (Path(folder) / "runs").exists()


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    from pathrl.experiments import runner
    from pathrl.experiments.runner import Job, run_jobs

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT", 2)
    with pytest.raises(ValueError, match="no Dask scheduler answered"):
        run_jobs([Job("a", "m:f")], tmp_path, scheduler="tcp://127.0.0.1:9", progress=False)
