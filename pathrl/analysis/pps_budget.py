"""PPS's critic against its gradient budget: the score and the critic's Q(s0) of the ablation
``pps_budget`` plotted against the offline gradient steps (notebook 05, section 6).

The PPS paper (Section 2) trains SAC offline on the LQR-RRT's transitions for as many gradient
steps as online SAC makes; the ablation
(:func:`pathrl.experiments.exploration_ablations.run_pps_budget`) trains one run per seed to
1e6 steps and probes it along the way. Each run's file ``pps_budget-sNN.json`` holds a ``trace``
of rows ``{"step", "return", "goal", "q_s0", "ent_coef"}`` (plus ``"mc_return"``, the Monte-Carlo
discounted return of the policy from s0, every ``mc_every`` steps), its Figure-3 ``scores`` at
each budget and the budget rule's stop (``rule_step``, ``rule_score``). This module only reads
and draws them; it trains nothing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pathrl.experiments.exploration_ablations import BUDGET_CHOSEN_ON as SELECTED_ON
from pathrl.resources import missing_results, results_dir, results_root

#: The ablation's folder under the results folder.
SUBDIR = "exploration/ablations/pps_budget"
#: The command that makes the runs (the ablation's default: 5 seeds of the reproduction's 1e5-step tree).
COMMAND = "pathrl reproduce exploration --ablation pps_budget --seeds 5"
_RUN = re.compile(r"^pps_budget-s(\d+)\.json$")
_GOAL_MARKERS = {"G1": ("o", "G1"), "G2": ("*", "G2"), "none": ("x", "neither goal")}


#: Where the paper configuration's rerun (issue 16) keeps its ablations until it replaces
#: ``results/exploration``; the budget runs were made there, against its controls.
RERUN_SUBDIR = "exploration-r2/ablations/pps_budget"
#: The paper configuration's (``pathrl.experiments.exploration_runs.PAPER_CONFIGURATION``), 22 seeds.
PAPER_SUBDIR = "exploration-fused/ablations/pps_budget"


def budget_folder(folder=None) -> Path:
    """``folder``, or the paper configuration's ablation (:data:`PAPER_SUBDIR`), or, while that holds
    no runs, the committed results' ``results/exploration/ablations/pps_budget``, or the first rerun's
    (:data:`RERUN_SUBDIR`)."""
    if folder is not None:
        return Path(folder)
    for candidate in (results_root() / PAPER_SUBDIR, results_dir(SUBDIR), results_root() / RERUN_SUBDIR):
        if _has_runs(candidate):
            return candidate
    return results_dir(SUBDIR)


def _has_runs(folder: Path) -> bool:
    return folder.is_dir() and any(_RUN.match(p.name) for p in folder.iterdir())


def load_budget_runs(folder=None) -> list[dict]:
    """The finished runs ``pps_budget-sNN.json`` in ``folder`` (default :func:`budget_folder`),
    read with the runner's loader (:func:`pathrl.experiments.runner.load_result`), by seed. An
    empty list when there are none (the controls the ablation writes beside them are skipped)."""
    from pathrl.experiments.runner import load_result

    folder = budget_folder(folder)
    if not folder.is_dir():
        return []
    names = sorted(p.stem for p in folder.iterdir() if _RUN.match(p.name))
    runs = [load_result(folder, n) for n in names]
    runs = [r for r in runs if r is not None and r.get("trace")]
    return sorted(runs, key=lambda r: r["seed"])


@dataclass
class BudgetStudy:
    """The ablation's ``runs`` (possibly none), where they were read (``folder``) and their figure
    (None without runs)."""

    runs: list
    folder: Path
    figure: Figure | None

    @property
    def budgets(self) -> list[int]:
        return sorted({int(b) for r in self.runs for b in r["scores"]})

    def score_at(self, budget: int) -> list[float]:
        """Each run's Figure-3 score (mean of its evaluations ending at ``budget``), by seed."""
        return [float(r["scores"][str(budget)]["score"]) for r in self.runs if str(budget) in r["scores"]]

    def summary(self) -> str:
        if not self.runs:
            return (missing_results(_shown(self.folder), "runs of the ablation pps_budget (PPS's critic against its gradient "
                                    "budget)", COMMAND) + "; this cell draws them once they are committed")
        seeds = _seed_span([r["seed"] for r in self.runs])
        lines = [f"{len(self.runs)} run(s) of PPS (seeds {seeds}), trained offline to {max(self.budgets):,} gradient "
                 f"steps on trees of {self.runs[0]['steps']:,} transitions ({self.runs[0].get('backend', '?')}), "
                 f"in {_shown(self.folder)}:"]
        lines += self._rows(self.runs, rule=True)
        chosen = [r for r in self.runs if r["seed"] in SELECTED_ON]
        held = [r for r in self.runs if r["seed"] not in SELECTED_ON]
        if chosen and held:  # the budget of 3e5 was read off some seeds: the others test it
            lines.append(f"seeds {_seed_span([r['seed'] for r in chosen])}, where the budget of 300,000 was chosen:")
            lines += self._rows(chosen)
            lines.append(f"held-out seeds {_seed_span([r['seed'] for r in held])}, the test of that choice:")
            lines += self._rows(held)
        return "\n".join(lines)

    def _rows(self, runs, rule: bool = False) -> list[str]:
        out = []
        for b in self.budgets:
            picks = [r["scores"][str(b)] for r in runs if str(b) in r["scores"]]
            if picks:
                out.append("  " + _row(f"{b:,} steps", picks))
        if rule:
            stops = ", ".join(f"{r['rule_step']:,}" for r in runs)
            out.append("  " + _row(f"the budget rule's stop ({stops})", [r["rule_score"] for r in runs]))
        return out


def _seed_span(seeds) -> str:
    seeds = sorted(seeds)
    return f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2 else \
        ", ".join(map(str, seeds))


def _shown(folder: Path) -> Path:
    """``folder`` as a reader should see it: relative to the checkout when inside it (a stored
    notebook names ``results/...``, not this machine's path), else as it is."""
    from pathrl.resources import checkout

    repo = checkout()
    try:
        return folder.resolve().relative_to(repo) if repo is not None else folder
    except ValueError:
        return folder


def _row(label: str, picks: list[dict]) -> str:
    scores = [p["score"] for p in picks]
    q = [p["q_s0"] for p in picks if p.get("q_s0") is not None]
    mc = [p["mc_return"] for p in picks if p.get("mc_return") is not None]
    g2 = sum(bool(p["reaches_g2"]) for p in picks)
    text = f"{label}: score median {np.median(scores):.1f} [{min(scores):.1f}-{max(scores):.1f}], {g2}/{len(picks)} at G2"
    if q:
        text += f"; Q(s0) median {np.median(q):.1f}"
    if mc:
        text += f", Monte-Carlo return median {np.median(mc):.1f}"
    return text


def budget_figure(runs: list[dict], ceiling: float | None = None) -> Figure:
    """Two panels over the offline gradient steps (log scale), one colour per seed. Top: each probe's
    evaluation return from (0, 0) (a thin line), marked by the goal its episode ends at, with the
    Figure-3 score at each budget (large dots) and ``ceiling`` (the optimal 100-step return) dashed.
    Bottom: the critic's Q(s0, pi(s0)) (line) against the Monte-Carlo discounted return of the
    same policy from s0 (dots): where they part, the critic is wrong about its own policy. Dotted
    verticals: where the budget rule stops each run."""
    if not runs:
        raise ValueError("runs must hold at least one pps_budget run (load_budget_runs found none)")
    fig = Figure(figsize=(10, 6.4), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, r in enumerate(runs):
        c = f"C{i}"
        tr = r["trace"]
        steps = np.array([t["step"] for t in tr], dtype=float)
        ret = np.array([t["return"] for t in tr], dtype=float)
        ax1.plot(steps, ret, color=c, lw=0.6, alpha=0.6)
        for goal, (marker, _) in _GOAL_MARKERS.items():
            pick = np.array([t["goal"] == goal for t in tr])
            if pick.any():
                ax1.plot(steps[pick], ret[pick], marker, color=c, ms=3 if marker != "*" else 5, ls="none", alpha=0.7)
        budgets = sorted(int(b) for b in r["scores"])
        ax1.plot(budgets, [r["scores"][str(b)]["score"] for b in budgets], "o", color=c, ms=9, mec="k",
                 label=f"seed {r['seed']}: score at each budget")
        ax2.plot(steps, [t["q_s0"] for t in tr], color=c, lw=1.0, label=f"seed {r['seed']}: Q(s0, pi(s0))")
        mc = [(t["step"], t["mc_return"]) for t in tr if t.get("mc_return") is not None]
        if mc:
            ax2.plot(*zip(*mc), "o", color=c, ms=4, mfc="none", label=f"seed {r['seed']}: Monte-Carlo return")
        for ax in (ax1, ax2):
            ax.axvline(r["rule_step"], color=c, ls=":", lw=1)
    for marker, name in _GOAL_MARKERS.values():
        ax1.plot([], [], marker, color="0.4", ls="none", label=f"a probe's episode ends at {name}")
    if ceiling is not None:
        ax1.axhline(ceiling, color="k", ls="--", lw=1, label=f"optimal 100-step return {ceiling:.1f}")
    for b in sorted({int(b) for r in runs for b in r["scores"]}):
        ax2.axvline(b, color="0.85", lw=0.8, zorder=0)
        ax1.axvline(b, color="0.85", lw=0.8, zorder=0)
    ax1.set_xscale("log")
    ax1.set(ylabel="evaluation return from (0, 0)", title="PPS: the score against the offline gradient budget")
    ax2.set(xlabel="SAC gradient steps on the LQR-RRT data (grey: the budgets; dotted: the budget rule's stop)",
            ylabel="value at s0 = (0, 0)", title="the critic's Q(s0) against the return its policy earns (discounted)")
    ax1.legend(fontsize=7, ncol=2, loc="best")
    ax2.legend(fontsize=7, ncol=2, loc="best")
    return fig


def budget_study(folder=None, ceiling: float | None = None) -> BudgetStudy:
    """The committed runs of the ablation (or those in ``folder``) and their :func:`budget_figure`;
    without runs, no figure and a summary saying what is missing and how to make it."""
    folder = budget_folder(folder)
    runs = load_budget_runs(folder)
    return BudgetStudy(runs, folder, budget_figure(runs, ceiling) if runs else None)
