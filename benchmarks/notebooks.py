"""Full-mode run time of each course notebook, executed headless with nbclient, one line each.

Run (full mode, all notebooks, resumable)::

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/notebooks.py
    .venv/bin/python benchmarks/notebooks.py --only 05_pps_comparison      # one (a stem or its prefix, "05")
    .venv/bin/python benchmarks/notebooks.py --quick --only 02              # quick mode, to try the script out
    .venv/bin/python benchmarks/notebooks.py --rerun                        # time again what is recorded

Target (issues 6 and 18): each notebook <= 300 s in full mode on 2 cores (notebooks load committed
full results where training would take longer). The notebooks run one after the other in fresh
kernels with ``scripts/build_notebooks.py``'s :func:`execute` (the build's cell timeouts, which
name a stuck cell), each from its own temporary working folder with its own ``PATHRL_FIGURE_DIR``,
so nothing in the repository is written.

**Resumable.** Each notebook's time is recorded, as soon as it is measured, in
``workspace/benchmarks/notebooks-<mode>.json`` (ignored by git) with a hash of its cells; a later
run skips the notebooks recorded with the same cells and prints their recorded line (marked
``recorded``), so a long full-mode run that was cut off goes on where it stopped. ``--rerun``
times them again. The load average before and after each notebook is printed beside its time,
since the machine is shared; ``-v`` prints each cell's seconds.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK_DIR = ROOT / "notebooks"
RECORD_DIR = ROOT / "workspace" / "benchmarks"
TARGET_S = 300.0


def _builder():
    spec = importlib.util.spec_from_file_location("build_notebooks", ROOT / "scripts" / "build_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def cells_hash(nb) -> str:
    """A short hash of the notebook's cell types and sources (what a rerun would execute)."""
    h = hashlib.sha256()
    for c in nb.cells:
        h.update(c.cell_type.encode() + b"\0" + c.source.encode() + b"\0")
    return h.hexdigest()[:16]


def time_notebook(path: Path, quick: bool = False, timeout: int | None = None, verbose: bool = False) -> tuple[float, str]:
    """Seconds to execute the notebook at ``path`` in a fresh kernel, and ``"ok"`` or the error
    (which names the cell that failed or ran over ``timeout``)."""
    nb = nbformat.read(path, as_version=4)
    builder = _builder()
    with tempfile.TemporaryDirectory(prefix="pathrl-nb-bench-") as tmp:
        t0 = time.perf_counter()
        try:
            builder.execute(nb, cwd=Path(tmp), quick=quick, timeout=timeout, verbose=verbose,
                            figure_dir=Path(tmp) / "figures", name=path.name)
            status = "ok"
        except Exception as exc:  # report and go on with the next notebook
            lines = str(exc).strip().splitlines()
            status = f"{type(exc).__name__}: {lines[0][:90] if lines else ''}"
        seconds = time.perf_counter() - t0
    return seconds, status


def select(names: list[str], notebook_dir: Path = NOTEBOOK_DIR) -> list[Path]:
    """The notebooks ``notebook_dir/NN_*.ipynb`` whose stem equals or starts with one of ``names``
    (every one if ``names`` is empty), in order. An unknown name is an error naming the choices."""
    every = sorted(notebook_dir.glob("[0-9][0-9]_*.ipynb"))
    if not names:
        return every
    out = []
    for name in names:
        stem = Path(name).stem
        hits = [p for p in every if p.stem == stem] or [p for p in every if p.stem.startswith(stem)]
        if not hits:
            print(f"benchmarks/notebooks.py: --only: no notebook {name!r} "
                  f"(choose from {', '.join(p.stem for p in every)})", file=sys.stderr)
            raise SystemExit(2)
        out += [p for p in hits if p not in out]
    return out


def load_record(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def save_record(path: Path, record: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, indent=1, sort_keys=True))
    tmp.replace(path)  # a run cut off mid-write keeps the previous record


def rerun_command(stem: str, quick: bool) -> str:
    return f"python benchmarks/notebooks.py --only {stem}{' --quick' if quick else ''} --rerun"


def line(stem: str, row: dict, quick: bool) -> str:
    seconds = row["seconds"]
    verdict = "" if seconds <= TARGET_S else "  OVER TARGET"
    load = f"{row['load_before']:.1f} / {row['load_after']:.1f}"
    return (f"{stem:<22}{row['cells']:>6}{seconds:>9.1f} s{seconds / TARGET_S:>8.2f}{load:>14}  {row['status']}{verdict}"
            f"{'  (recorded ' + row['when'] + ')' if row.get('recorded') else ''}   rerun: {rerun_command(stem, quick)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook stems (as --only)")
    ap.add_argument("--only", action="append", default=[], metavar="NAME",
                    help="time only this notebook (a stem such as 01_bellman, or its prefix such as 01); repeatable")
    ap.add_argument("--quick", action="store_true", help="quick mode (the tests' budget) instead of full mode")
    ap.add_argument("--rerun", action="store_true", help="time again the notebooks already recorded")
    ap.add_argument("--record", type=Path, default=None,
                    help="the record file (default: workspace/benchmarks/notebooks-<mode>.json)")
    ap.add_argument("--timeout", type=int, default=None, help="seconds per cell (default: the build's)")
    ap.add_argument("-v", "--verbose", action="store_true", help="print each cell's seconds")
    args = ap.parse_args(argv)
    if args.timeout is not None and args.timeout < 1:
        ap.error(f"--timeout must be a positive number of seconds, got {args.timeout}")
    paths = select(args.names + args.only)
    mode = "quick" if args.quick else "full"
    record_path = args.record or RECORD_DIR / f"notebooks-{mode}.json"
    record = load_record(record_path)
    print(f"notebooks in {mode} mode, {os.cpu_count()} cores, target <= {TARGET_S:.0f} s each; record: {record_path}")
    print(f"{'notebook':<22}{'cells':>6}{'time':>11}{'/target':>8}{'load (1 min)':>14}  status")
    total, over, failed = 0.0, 0, 0
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        digest = cells_hash(nb)
        row = record.get(path.stem)
        if row and row.get("cells_hash") == digest and row.get("status") == "ok" and not args.rerun:
            row = dict(row, recorded=True)
        else:
            load0 = os.getloadavg()[0]
            seconds, status = time_notebook(path, quick=args.quick, timeout=args.timeout, verbose=args.verbose)
            row = {"cells": len(nb.cells), "cells_hash": digest, "seconds": round(seconds, 1), "status": status,
                   "load_before": load0, "load_after": os.getloadavg()[0],
                   "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
            record[path.stem] = row
            save_record(record_path, record)
        total += row["seconds"]
        over += row["seconds"] > TARGET_S
        failed += row["status"] != "ok"
        print(line(path.stem, row, args.quick), flush=True)
    print(f"{'total':<22}{'':>6}{total:>9.1f} s; {len(paths)} notebooks, {over} over the target, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
