"""Run experiment jobs in parallel processes, resumably.

Every (method, setting, seed) run is one :class:`Job`. :func:`run_jobs` runs the jobs that have
no result yet in this process, in ``n_jobs`` joblib processes, or on a Dask cluster
(``dask.distributed`` futures: a ``LocalCluster`` or a scheduler's address, e.g. one started by
``dask-jobqueue`` on SLURM; README). Each job's result, arrays included, comes back to the client,
which shows a progress bar and writes it atomically as soon as it arrives, so workers need no
shared filesystem, an interrupted reproduction loses nothing finished, and a rerun skips every
finished job.

A job's function is named by ``"module:function"``, is called as ``fn(**kwargs)``, and returns a
dict. Values that are NumPy arrays go to ``<name>.npz``, the rest to ``<name>.json``; the json is
written last, so its presence marks the job finished. Each result also records the code that
made it (:func:`code_version`: the git commit, and whether ``pathrl/`` had uncommitted changes).
"""

from __future__ import annotations

import importlib
import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pathrl._checks import check_int


@dataclass(frozen=True)
class Job:
    """One run: ``name`` (a file stem, unique in the output folder), ``fn`` as
    ``"module:function"``, and its keyword arguments (JSON-serialisable)."""

    name: str
    fn: str
    kwargs: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.name or any(c in self.name for c in "/\\") or self.name.startswith("."):
            raise ValueError(f"Job name must be a plain file stem, got {self.name!r}")
        if ":" not in self.fn:
            raise ValueError(f"Job fn must be 'module:function', got {self.fn!r}")


def _atomic_write(path: Path, write) -> None:
    """Write through a temporary file in the same folder, then rename over ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _to_jsonable(value):
    if isinstance(value, dict):
        return {str(k): _to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def save_result(out_dir: Path, name: str, result: dict) -> None:
    """Write a job's result: arrays to ``name.npz`` first, then the rest to ``name.json``."""
    out_dir = Path(out_dir)
    arrays = {k: v for k, v in result.items() if isinstance(v, np.ndarray)}
    rest = {k: v for k, v in result.items() if not isinstance(v, np.ndarray)}
    if arrays:
        _atomic_write(out_dir / f"{name}.npz", lambda fh: np.savez_compressed(fh, **arrays))
    rest["arrays"] = sorted(arrays)
    text = json.dumps(_to_jsonable(rest), indent=1, sort_keys=True).encode()
    _atomic_write(out_dir / f"{name}.json", lambda fh: fh.write(text))


def load_result(out_dir: Path, name: str) -> dict | None:
    """A finished job's result (json values and npz arrays), or None if it is not finished."""
    out_dir = Path(out_dir)
    try:
        result = json.loads((out_dir / f"{name}.json").read_text())
        if result.get("arrays"):
            with np.load(out_dir / f"{name}.npz") as data:
                result.update({k: data[k] for k in result["arrays"]})
    except (OSError, ValueError, KeyError):
        return None
    return result


def _git(*args: str) -> str | None:
    """The stripped output of ``git args`` in the checkout holding ``pathrl``, or None (no git,
    not a checkout, or an error)."""
    import subprocess

    from pathrl.resources import checkout

    root = checkout()
    if root is None:  # installed from a wheel
        return None
    try:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


_CODE_VERSION: dict | None = None


def code_version() -> dict:
    """Which code made a result: ``pathrl``'s version and, in a git checkout, the commit and
    whether ``pathrl/`` had uncommitted changes (``None`` outside git). Saved with every result,
    since a rerun skips finished jobs whatever code made them.

    Read once per process, at its first call (:func:`_run_one` calls it before a job starts), so
    it names the code the process loaded, even if commits land while the job runs."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import pathrl

        info = {"pathrl": pathrl.__version__, "commit": None, "dirty": None}
        commit = _git("rev-parse", "HEAD")
        if commit is not None:
            status = _git("status", "--porcelain", "--untracked-files=no", "--", "pathrl")
            info["commit"] = commit
            info["dirty"] = bool(status) if status is not None else None
        _CODE_VERSION = info
    return dict(_CODE_VERSION)


def code_provenance(results: dict) -> list[dict]:
    """Which code made the finished ``results`` (``{name: result or None}``): one row per
    (commit, dirty) with its number of jobs, and whether that commit's ``pathrl/`` is the one
    checked out now (``same_as_now``: None when unknown, e.g. no record, no git, or uncommitted
    changes on either side; ``changed``: the ``pathrl/`` files that differ when it is False).
    Rows are sorted by number of jobs, most first."""
    counts: dict[tuple, int] = {}
    for r in results.values():
        if r is not None:
            code = r.get("code") or {}
            key = (code.get("commit"), code.get("dirty"))
            counts[key] = counts.get(key, 0) + 1
    now_dirty = _git("status", "--porcelain", "--untracked-files=no", "--", "pathrl")
    now_tree = _git("rev-parse", "HEAD:pathrl") if now_dirty == "" else None
    rows = []
    for (commit, dirty), n in sorted(counts.items(), key=lambda kv: (-kv[1], str(kv[0]))):
        same, changed = None, []
        if commit is not None and dirty is False and now_tree is not None:
            tree = _git("rev-parse", f"{commit}:pathrl")
            same = None if tree is None else tree == now_tree
            if same is False:
                changed = (_git("diff", "--name-only", commit, "HEAD", "--", "pathrl") or "").split()
        rows.append({"commit": commit, "dirty": dirty, "jobs": n, "same_as_now": same, "changed": changed})
    return rows


def _run_job(job: Job) -> tuple[str, dict]:
    """Worker: run one job on one thread and return ``(name, result)``. It touches no disk: the
    result, arrays included, goes back to the client, which writes it (:func:`run_jobs`)."""
    from pathrl.config import single_thread

    single_thread()
    code = code_version()
    module, fn_name = job.fn.split(":")
    fn = getattr(importlib.import_module(module), fn_name)
    t0 = time.perf_counter()
    result = fn(**job.kwargs)
    if not isinstance(result, dict):
        raise TypeError(f"job {job.name!r}: {job.fn} must return a dict, got {type(result).__name__}")
    result = dict(result)
    result.setdefault("job", {"name": job.name, "fn": job.fn, "kwargs": job.kwargs})
    result.setdefault("wall_seconds", time.perf_counter() - t0)
    result.setdefault("code", code)
    return job.name, result


def _results_local(todo: list[Job], n_jobs: int):
    """``(name, result)`` as each job finishes: in this process, or in ``n_jobs`` joblib processes."""
    if n_jobs == 1 or len(todo) <= 1:
        for job in todo:
            yield _run_job(job)
        return
    from joblib import Parallel, delayed

    yield from Parallel(n_jobs=n_jobs, return_as="generator_unordered")(delayed(_run_job)(job) for job in todo)


#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 30


def _results_dask(todo: list[Job], scheduler, n_jobs: int):
    """``(name, result)`` as each job finishes on a Dask cluster (``dask.distributed`` futures).

    ``scheduler`` is a scheduler's address (``"tcp://host:8786"``), a ``distributed.Client``, or
    ``"local"``: a ``LocalCluster`` of ``n_jobs`` single-threaded worker processes, closed at the
    end. Jobs not finished when the caller stops (an interrupt, an error) are cancelled. A client
    made here (for ``"local"`` or an address) is closed at the end; one passed in is left open."""
    from distributed import Client, LocalCluster, as_completed

    cluster = client = None
    own_client = not isinstance(scheduler, Client)
    if scheduler == "local":
        cluster = LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    elif isinstance(scheduler, str):
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as e:
            raise ValueError(f"scheduler {scheduler!r}: no Dask scheduler answered there ({e})") from None
    elif isinstance(scheduler, Client):
        client = scheduler
    else:
        raise ValueError(f"scheduler must be 'local', an address such as 'tcp://host:8786', or a "
                         f"distributed.Client, got {scheduler!r}")
    futures = [client.submit(_run_job, job, key=f"pathrl-{job.name}-{os.getpid()}-{time.time_ns()}", pure=False)
               for job in todo]
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.cancel([f for f in futures if not f.done()])
        if own_client:
            client.close()
        if cluster is not None:
            cluster.close()


def run_jobs(jobs: list[Job], out_dir, n_jobs: int = 1, progress: bool = True, desc: str = "jobs",
             finished: dict | None = None, scheduler=None, on_result=None) -> dict:
    """Run the unfinished ``jobs``; return ``{name: result}`` for all.

    Finished jobs (a readable result in ``out_dir``) are skipped. ``n_jobs=1`` runs in this
    process, which is what tests and notebooks in quick mode use; more run in ``n_jobs`` joblib
    processes, or, with ``scheduler`` (:func:`_results_dask`: ``"local"``, an address, or a
    ``distributed.Client``), on a Dask cluster. Either way each job's result comes back to this
    process, which writes it atomically as soon as it arrives (:func:`save_result`), so the
    workers need no access to ``out_dir`` and an interrupted run keeps every finished job.
    ``on_result(name, result)``, if given, is called after each write. ``finished``, if given, is
    ``{name: result or None}`` for every job, as already loaded from ``out_dir`` by the caller:
    it is used instead of reading each result file again.
    """
    n_jobs = check_int("n_jobs", n_jobs, low=1, high=256)
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise ValueError("jobs must have unique names")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if finished is None:
        finished = {name: load_result(out, name) for name in names}
    elif missing := [name for name in names if name not in finished]:
        raise ValueError(f"finished must hold every job's result or None; missing: {', '.join(missing[:5])}")
    todo = [j for j in jobs if finished[j.name] is None]
    from tqdm.auto import tqdm

    results = dict(finished)
    stream = _results_local(todo, n_jobs) if scheduler is None else _results_dask(todo, scheduler, n_jobs)
    with tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=desc, disable=not progress) as bar:
        for name, result in stream:
            save_result(out, name, result)
            results[name] = load_result(out, name)  # as a rerun will read it (json types, npz arrays)
            bar.update(1)
            if on_result is not None:
                on_result(name, results[name])
    return {name: results[name] for name in names}
