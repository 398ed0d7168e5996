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
lines of a cell are dropped. Notebooks are executed with nbclient in the ``notebooks/`` folder,
in quick mode (``PATHRL_QUICK=1``) unless ``--full`` is given, since the outputs that nbval
checks must match a quick-mode run.

    .venv/bin/python scripts/build_notebooks.py                 # build and execute all
    .venv/bin/python scripts/build_notebooks.py 01_bellman      # one notebook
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


def kernel_env(quick: bool) -> dict:
    """The kernel's environment: this one, with quick mode on or off, one thread, and without a
    forced matplotlib backend (so figures are stored inline)."""
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)
    env["OMP_NUM_THREADS"] = "1"
    if quick:
        env["PATHRL_QUICK"] = "1"
    else:
        env.pop("PATHRL_QUICK", None)
    return env


def execute(nb: nbformat.NotebookNode, cwd: Path = NOTEBOOKS, quick: bool = True, timeout: int = 900,
            verbose: bool = False):
    """Run every cell of ``nb`` in a fresh kernel (in ``cwd``) with nbclient; returns ``nb``
    with outputs. Raises ``nbclient.exceptions.CellExecutionError`` on the first failing cell.

    The kernel talks over IPC sockets in a private temporary folder, not TCP ports: on a shared
    machine, kernels started at the same moment by other runs could pick the same free ports
    and cross their messages. Output widgets are not captured (``widget_registry={}``): nbclient's
    capture of the output of ``ipywidgets.interactive`` panels sometimes stalled a cell until the
    timeout and then failed with an AssertionError in ``remove_output_hook``; uncaptured, a panel's
    first output is stored as the cell's own output, which static viewers show too. ``verbose``
    prints each cell's index and seconds as it completes (to find a slow or stuck cell)."""
    from nbclient import NotebookClient
    from traitlets.config import Config

    started = {}

    def on_start(cell, cell_index):
        started[cell_index] = time.perf_counter()

    def on_executed(cell, cell_index, execute_reply):
        if cell.cell_type == "code":
            print(f"  cell {cell_index:2d}: {time.perf_counter() - started[cell_index]:6.1f} s", flush=True)

    hooks = dict(on_cell_start=on_start, on_cell_executed=on_executed) if verbose else {}
    with tempfile.TemporaryDirectory(prefix="pathrl-kernel-") as tmp:
        config = Config()
        config.KernelManager.transport = "ipc"
        config.KernelManager.ip = os.path.join(tmp, "kernel")
        client = NotebookClient(nb, timeout=timeout, kernel_name="python3", config=config, widget_registry={},
                                resources={"metadata": {"path": str(cwd)}}, **hooks)
        client.execute(env=kernel_env(quick))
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
    ap.add_argument("--full", action="store_true", help="execute in full mode (default: quick mode, as nbval)")
    ap.add_argument("--check", action="store_true", help="only check that each .ipynb has its source's cells")
    ap.add_argument("--timeout", type=int, default=900, help="seconds per cell")
    ap.add_argument("-v", "--verbose", action="store_true", help="print each cell's run time")
    args = ap.parse_args(argv)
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
            print(f"executing {target.name} ({'full' if args.full else 'quick'} mode) ...", flush=True)
            execute(nb, quick=not args.full, timeout=args.timeout, verbose=args.verbose)
            print(f"  {time.perf_counter() - t0:.1f} s")
        nbformat.validate(nb)
        nbformat.write(nb, target)
        print(f"wrote {target.relative_to(ROOT)} ({len(nb.cells)} cells)")
    return status


if __name__ == "__main__":
    sys.exit(main())
