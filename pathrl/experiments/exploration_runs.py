"""The runs of ``pathrl reproduce exploration`` (the PPS paper's Table 2 and Figure 3), read back.

:func:`pathrl.experiments.exploration.reproduce` writes one ``<job>.json`` (+ ``.npz``) per
finished run and the tables only when every run is done. The full reproduction (11 seeds x 7
methods x 1e5 steps) runs for hours, so :func:`load_comparison` reads whatever runs have finished,
and :class:`Comparison` says what is there. :func:`run_live` runs a small reproduction now, in a
temporary folder, and reads it back the same way. Nothing here trains except :func:`run_live`.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from pathrl._checks import check_int
from pathrl.experiments.exploration import reproduce
from pathrl.experiments.exploration_report import summarize
from pathrl.experiments.runner import load_result
from pathrl.resources import checkout, missing_results, results_dir

#: The json files of a reproduction folder that are not runs.
_NOT_RUNS = ("summary", "sessions")
#: The committed paper configuration, under the results folder: SB2's settings
#: (``exploration.SB2_JOB_SETTINGS``), the online runs on the fused backend (``pathrl.rl.fused``),
#: 22 seeds, with its ablations. ``results/exploration`` keeps the first reproduction (SB3's
#: handling of time limits), which the tables of earlier sessions cite.
PAPER_CONFIGURATION = "exploration-fused"


@dataclass
class Comparison:
    """The finished runs of an exploration reproduction found in ``folder``: ``results`` maps each
    job name (e.g. ``"sac-es-s03"``) to its result, ``rows`` is
    :func:`pathrl.experiments.exploration_report.summarize` of them (one row per method, in Table 2's
    order), ``planned`` the number of runs the reproduction plans (``None`` if unknown). ``folder``
    names where they are, relative to the repository when inside it."""

    folder: str
    results: dict
    planned: int | None = None
    rows: list = field(init=False)

    def __post_init__(self):
        self.rows = summarize(self.results)

    @property
    def steps(self) -> list[int]:
        """The env-step budgets of the runs (one value when the folder holds one reproduction)."""
        return sorted({int(r["steps"]) for r in self.results.values()})

    def row(self, algo: str, exploring_starts: bool = False) -> dict | None:
        """The summary row of ``(algo, exploring_starts)``, or None if it has no finished run."""
        for r in self.rows:
            if r["algo"] == algo and r["exploring_starts"] == exploring_starts:
                return r
        return None

    def status(self) -> str:
        """What is there: how many runs of how many, at which budget, and per method."""
        if not self.results:
            return (missing_results(self.folder, "finished runs", "pathrl reproduce exploration --jobs 2")
                    + " (resumable; the paper's 11 seeds x 7 methods x 1e5 steps take many CPU-hours)")
        done = f"{len(self.results)} of {self.planned} runs" if self.planned else f"{len(self.results)} runs"
        if self.planned and len(self.results) > self.planned:  # runs added since the tables were written
            done = (f"{len(self.results)} runs finished ({self.planned} planned when its tables were last written; "
                    "`pathrl reproduce exploration --report-only` rewrites them)")
        else:
            done += " finished"
        per = ", ".join(f"{r['method']} {r['runs']}" for r in self.rows)
        steps = " / ".join(f"{s:,}" for s in self.steps)
        return f"{self.folder}: {done}, {steps} env steps each; runs per method: {per}"


def _planned(folder: Path) -> int | None:
    """Runs the reproduction in ``folder`` plans, from its summary.json (None if there is none)."""
    try:
        return int(json.loads((folder / "summary.json").read_text())["total_jobs"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def load_comparison(folder=None, planned: int | None = None) -> Comparison:
    """Every finished run in ``folder`` (default :func:`pathrl.resources.results_dir`; each ``<job>.json`` with its
    ``.npz``, as :func:`pathrl.experiments.runner.save_result` writes them), as a :class:`Comparison`.

    A missing or empty folder gives a Comparison with no runs (its ``status()`` says so), and an
    unfinished or unreadable run is skipped, so a reproduction still running can be looked at.
    ``planned`` defaults to the ``total_jobs`` of the folder's summary.json, if any.
    """
    folder = Path(results_dir("exploration") if folder is None else folder)
    results = {}
    if folder.is_dir():
        for path in sorted(folder.glob("*.json")):
            if path.stem in _NOT_RUNS:
                continue
            result = load_result(folder, path.stem)
            if isinstance(result, dict) and "algo" in result and "occupancy" in result:
                results[path.stem] = result
    if planned is None:
        planned = _planned(folder)
    return Comparison(_shown(folder), results, planned)


def load_paper_configuration() -> Comparison:
    """:func:`load_comparison` of the committed paper configuration (:data:`PAPER_CONFIGURATION`)."""
    from pathrl.resources import results_root

    return load_comparison(results_root() / PAPER_CONFIGURATION)


def ablation_summary(name: str, folder=None) -> str:
    """A few lines on the committed ablation ``name`` of the paper configuration (its
    ``summary.json``, written by ``pathrl reproduce exploration --ablation NAME``): each variant's
    median against its control's, with the interval of the difference, its coverage over the state box
    against its control's, with the interval of that change, and the leads, if any."""
    import math

    from pathrl.analysis.path_metrics import MIN_RUNS_FOR_MEAN_INTERVAL
    from pathrl.experiments.exploration_ablation_report import MIN_RUNS_FOR_INTERVAL, format_difference
    from pathrl.resources import results_root

    folder = Path(folder) if folder is not None else results_root() / PAPER_CONFIGURATION / "ablations" / name
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return missing_results(_shown(folder), f"results of the ablation {name}",
                               f"pathrl reproduce exploration --ablation {name}")

    def num(x):
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1f}"

    def interval(r, min_runs=MIN_RUNS_FOR_INTERVAL):
        return format_difference(r.get("difference"), r.get("low"), r.get("high"), min_runs)

    def coverage(r):
        if r.get("coverage_box") is None or r.get("control_coverage_box") is None:
            return ""
        if r.get("grid"):  # another grid than its control's: no change to give
            return (f"; coverage {num(r['coverage_box'])}% on a grid of {'/'.join(map(str, r['grid']))} bins, not "
                    f"comparable with its control's")
        change = {k: r.get(f"coverage_{k}") for k in ("difference", "low", "high")}
        return (f"; coverage {num(r['coverage_box'])}% against {num(r['control_coverage_box'])}%: "
                f"{interval(change, MIN_RUNS_FOR_MEAN_INTERVAL)}")

    seeds = summary.get("seeds")
    lines = [f"ablation {name}, {seeds} seed{'' if seeds == 1 else 's'} ({_shown(folder)}):"]
    for r in summary.get("rows", []):
        lines.append(f"  {r['variant']}: median {num(r.get('median'))} over {r.get('runs')} runs against "
                     f"{r['control']} {num(r.get('control_median'))}: {interval(r)}{coverage(r)}")
    for r in summary.get("leads", []):
        lines.append(f"  lead of {r['variant']} over {r['over']} ({num(r.get('other_median'))}): {interval(r)}, "
                     f"{r['verdict']}")
    return "\n".join(lines)


def _shown(folder: Path) -> str:
    """``folder`` as a reader should see it: relative to the repository (``results/exploration``)
    when it is inside it, so tables and figure titles do not carry one machine's absolute path."""
    root = checkout()
    try:
        return str(folder.resolve().relative_to(root)) if root is not None else str(folder)
    except ValueError:
        return str(folder)


def run_live(seeds: int = 1, steps: int = 300, methods=None, progress: bool = True) -> Comparison:
    """A small reproduction, run now: :func:`pathrl.experiments.exploration.reproduce` with ``seeds``
    seeds of ``steps`` env steps for ``methods`` (default: the paper's seven), in one process, in
    a temporary folder that is read back (:func:`load_comparison`) and deleted."""
    seeds = check_int("seeds", seeds, low=1)
    steps = check_int("steps", steps, low=100)
    with tempfile.TemporaryDirectory(prefix="pathrl-live-") as out:
        summary = reproduce(seeds=seeds, steps=steps, jobs=1, out=out, methods=methods, progress=progress)
        comp = load_comparison(out, planned=summary["total_jobs"])
    comp.folder = f"live run ({seeds} seed{'s' if seeds > 1 else ''} x {steps} steps)"
    return comp
