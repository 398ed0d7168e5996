#!/usr/bin/env python
"""Build the course notebooks from their Python sources and execute them to store outputs.

Each notebook ``notebooks/NN_name.ipynb`` is written from ``notebooks/src/NN_name.py``, a plain
Python file in the "percent" cell format (the one jupytext, VS Code and Spyder read)::

    # %% [markdown]
    # # A title
    # Markdown, each line behind "# ". LaTeX as usual: $G_t = \\sum_k \\gamma^k R_{t+k+1}$.

    # %%
    # NBVAL_CHECK_OUTPUT
    print(round(x, 6))          # a code cell; the comment above makes nbval compare its output

    # %% tags=["hide-input"]
    ...                         # optional cell tags, as a JSON list

Lines before the first ``# %%`` are ignored (use them for a note on the source). Trailing blank
lines of a cell are dropped.

**What the stored notebooks hold (the rule).** A student reads the committed notebooks and
figures without running them, so what they show must be true:

1. Notebooks are executed in **full mode** (the budgets of ``pathrl.config.budget``'s first
   argument, or committed full results from ``results/``), and the notebook's metadata records it
   (``metadata.pathrl.mode``). ``--quick`` runs a notebook in the tests' budget to try it out and
   writes nothing; ``--quick --write`` stores those outputs, labelled: the parameters cell prints
   "budgets: quick (the tests' budget ...)" and ``tests/test_notebooks.py`` checks that the label
   agrees with ``metadata.pathrl.mode``. Figures of a quick run never reach ``notebooks/figures/``.
2. The cells marked ``# NBVAL_CHECK_OUTPUT`` print numbers that do not depend on the budget
   (closed forms, seeded prefixes, committed results), so ``scripts/test``'s nbval run in quick
   mode (``--nbval-lax``: only marked cells are compared) passes against the full-mode outputs.
   Every other cell may differ between the stored full run and a quick run.
3. Figures: ``pathrl.analysis.figures.save_figure`` writes into ``PATHRL_FIGURE_DIR``, which only
   this script sets (to ``notebooks/figures/``, the committed PNGs). Any other run (JupyterLab,
   nbconvert, papermill, nbval, from any folder) writes into the ignored ``workspace/figures/``,
   so running a notebook never changes a tracked file.
4. A cell that runs longer than ``--timeout`` seconds fails the build at once, naming the
   notebook, the cell's index and its first line (nbval's ``--nbval-cell-timeout`` does the same
   in the tests).

Notebooks are executed with nbclient in the ``notebooks/`` folder:

    .venv/bin/python scripts/build_notebooks.py                 # build and execute all (full mode)
    .venv/bin/python scripts/build_notebooks.py 01_bellman      # one notebook
    .venv/bin/python scripts/build_notebooks.py --quick 05_pps_comparison -v   # try it quickly, write nothing
    .venv/bin/python scripts/build_notebooks.py --quick --write 01_bellman      # store quick outputs, labelled
    .venv/bin/python scripts/build_notebooks.py --no-execute    # write cells only
    .venv/bin/python scripts/build_notebooks.py --check         # are the .ipynb cells in sync?

This script does not import pathrl; ``benchmarks/notebooks.py`` reuses :func:`execute`.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
SOURCES = NOTEBOOKS / "src"
FIGURES = NOTEBOOKS / "figures"
#: Seconds a cell may run before the build fails, naming it: full mode, quick mode.
CELL_TIMEOUT = {"full": 1800, "quick": 600}
MARKER = re.compile(r"^# %%(?P<kind> \[markdown\])?(?:\s+tags=(?P<tags>\[.*\]))?\s*$")
KERNELSPEC = {"name": "python3", "display_name": "Python 3 (ipykernel)", "language": "python"}


def parse(text: str) -> list[dict]:
    """The cells of a percent-format source: a list of ``{"kind", "source", "tags"}``."""
    cells: list[dict] = []
    current: dict | None = None
    for lineno, line in enumerate(text.splitlines(), start=1):
        if line.startswith("# %%"):
            m = MARKER.match(line)
            if m is None:
                raise ValueError(f"line {lineno}: bad cell marker {line!r} (use '# %%' or '# %% [markdown]')")
            tags = json.loads(m["tags"]) if m["tags"] else []
            current = {"kind": "markdown" if m["kind"] else "code", "lines": [], "tags": tags}
            cells.append(current)
        elif current is not None:
            current["lines"].append(line)
    out = []
    for c in cells:
        lines = c["lines"]
        while lines and not lines[-1].strip():
            lines.pop()
        while lines and not lines[0].strip():
            lines.pop(0)
        if c["kind"] == "markdown":
            bad = [ln for ln in lines if ln and not ln.startswith("#")]
            if bad:
                raise ValueError(f"markdown lines must start with '#', got {bad[0]!r}")
            lines = [ln[2:] if ln.startswith("# ") else ln[1:] for ln in lines]
        out.append({"kind": c["kind"], "source": "\n".join(lines), "tags": c["tags"]})
    if not out:
        raise ValueError("no cells found (cells start with '# %%')")
    return out


def build(source: Path) -> nbformat.NotebookNode:
    """A new (unexecuted) notebook from the percent-format file ``source``."""
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = dict(KERNELSPEC)
    nb.metadata["language_info"] = {"name": "python"}
    for c in parse(Path(source).read_text()):
        make = nbformat.v4.new_markdown_cell if c["kind"] == "markdown" else nbformat.v4.new_code_cell
        cell = make(c["source"])
        if c["tags"]:
            cell.metadata["tags"] = c["tags"]
        nb.cells.append(cell)
    # stable cell ids, so a rebuild without changes gives the same file
    for k, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{k:02d}"
    return nb


def kernel_env(quick: bool, figure_dir: Path | None = None) -> dict:
    """The kernel's environment: this one, with quick mode on or off, one thread, without a
    forced matplotlib backend (so figures are stored inline), and ``PATHRL_FIGURE_DIR`` set to
    ``figure_dir`` (or removed, so figures go to the ignored ``workspace/figures/``)."""
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)
    env["OMP_NUM_THREADS"] = "1"
    env.pop("PATHRL_FIGURE_DIR", None)
    if figure_dir is not None:
        env["PATHRL_FIGURE_DIR"] = str(figure_dir)
    if quick:
        env["PATHRL_QUICK"] = "1"
    else:
        env.pop("PATHRL_QUICK", None)
    return env


class CellFailed(RuntimeError):
    """A cell of a notebook failed or ran over its timeout; the message names the cell."""


def execute(nb: nbformat.NotebookNode, cwd: Path = NOTEBOOKS, quick: bool = True, timeout: int | None = None,
            verbose: bool = False, figure_dir: Path | None = None, name: str = "notebook"):
    """Run every cell of ``nb`` in a fresh kernel (in ``cwd``) with nbclient; returns ``nb``
    with outputs. Raises :class:`CellFailed` on the first cell that fails or runs over
    ``timeout`` seconds (default :data:`CELL_TIMEOUT` of the mode), naming ``name``, the cell's
    index and its first line. ``figure_dir`` becomes the kernel's ``PATHRL_FIGURE_DIR``.

    The kernel talks over IPC sockets in a private temporary folder, not TCP ports: on a shared
    machine, kernels started at the same moment by other runs could pick the same free ports
    and cross their messages. Output widgets are not captured (``widget_registry={}``): nbclient's
    capture of the output of ``ipywidgets.interactive`` panels sometimes stalled a cell until the
    timeout and then failed with an AssertionError in ``remove_output_hook``; uncaptured, a panel's
    first output is stored as the cell's own output, which static viewers show too. ``verbose``
    prints each cell's index and seconds as it completes (to find a slow or stuck cell)."""
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError
    from traitlets.config import Config

    timeout = CELL_TIMEOUT["quick" if quick else "full"] if timeout is None else timeout
    started = {}
    current = {"index": None}

    def on_start(cell, cell_index):
        started[cell_index] = time.perf_counter()
        current["index"] = cell_index

    def on_executed(cell, cell_index, execute_reply):
        if verbose and cell.cell_type == "code":
            print(f"  cell {cell_index:2d}: {time.perf_counter() - started[cell_index]:6.1f} s", flush=True)

    with tempfile.TemporaryDirectory(prefix="pathrl-kernel-") as tmp:
        config = Config()
        config.KernelManager.transport = "ipc"
        config.KernelManager.ip = os.path.join(tmp, "kernel")
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", config=config, widget_registry={},
                                resources={"metadata": {"path": str(cwd)}}, on_cell_start=on_start,
                                on_cell_executed=on_executed)
        try:
            client.execute(env=kernel_env(quick, figure_dir))
        except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
            k = current["index"]
            first = nb.cells[k].source.strip().splitlines()[0] if k is not None and nb.cells[k].source.strip() else ""
            what = f"ran over {timeout} s" if isinstance(exc, CellTimeoutError) else f"failed ({type(exc).__name__})"
            raise CellFailed(f"{name}: cell {k} ({first[:70]!r}) {what}\n{exc}") from None
    nb.metadata["pathrl"] = {"mode": "quick" if quick else "full"}
    return nb


def _sources(names: list[str]) -> list[Path]:
    if not names:
        found = sorted(SOURCES.glob("[0-9][0-9]_*.py"))
        if not found:
            raise SystemExit(f"no notebook sources in {SOURCES}")
        return found
    out = []
    for n in names:
        p = SOURCES / f"{Path(n).stem}.py"
        if not p.exists():
            raise SystemExit(f"no source {p} for {n!r}")
        out.append(p)
    return out


def cells_of(nb) -> list[tuple[str, str]]:
    """``(cell_type, source)`` of each cell: what must agree between a source and its notebook."""
    return [(c.cell_type, c.source) for c in nb.cells]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="notebook stems, e.g. 01_bellman (default: all in notebooks/src)")
    ap.add_argument("--no-execute", action="store_true", help="write the cells without running them")
    ap.add_argument("--quick", action="store_true",
                    help="execute in quick mode (the tests' budget) to try a notebook out; writes nothing")
    ap.add_argument("--write", action="store_true",
                    help="with --quick: store the quick outputs in the .ipynb (labelled 'quick (the tests' budget)' by "
                         "its parameters cell and metadata.pathrl.mode; figures still go to a temporary folder, so the "
                         "committed PNGs stay full mode's)")
    ap.add_argument("--check", action="store_true", help="only check that each .ipynb has its source's cells")
    ap.add_argument("--timeout", type=int, default=None,
                    help=f"seconds per cell (default: {CELL_TIMEOUT['full']} full, {CELL_TIMEOUT['quick']} quick)")
    ap.add_argument("-v", "--verbose", action="store_true", help="print each cell's run time")
    args = ap.parse_args(argv)
    if args.write and not args.quick:
        ap.error("--write is for --quick (a full-mode build always writes)")
    status = 0
    for src in _sources(args.names):
        target = NOTEBOOKS / f"{src.stem}.ipynb"
        nb = build(src)
        if args.check:
            ok = target.exists() and cells_of(nbformat.read(target, as_version=4)) == cells_of(nb)
            print(f"{target.name}: {'in sync' if ok else 'OUT OF SYNC with ' + str(src.relative_to(ROOT))}")
            status |= 0 if ok else 1
            continue
        if not args.no_execute:
            t0 = time.perf_counter()
            print(f"executing {target.name} ({'quick' if args.quick else 'full'} mode) ...", flush=True)
            try:
                if args.quick:  # figures of a quick run go to a temporary folder, the notebook nowhere
                    with tempfile.TemporaryDirectory(prefix="pathrl-figures-") as figs:
                        execute(nb, quick=True, timeout=args.timeout, verbose=args.verbose, figure_dir=Path(figs),
                                name=target.name)
                else:
                    execute(nb, quick=False, timeout=args.timeout, verbose=args.verbose, figure_dir=FIGURES,
                            name=target.name)
            except CellFailed as exc:
                print(f"FAILED {exc}", file=sys.stderr)
                return 1
            print(f"  {time.perf_counter() - t0:.1f} s")
            if args.quick and not args.write:
                print(f"  {target.name} ran in quick mode; not written (stored outputs are full mode; --write stores them)")
                continue
        nbformat.validate(nb)
        nbformat.write(nb, target)
        print(f"wrote {target.relative_to(ROOT)} ({len(nb.cells)} cells)")
    return status


if __name__ == "__main__":
    sys.exit(main())
