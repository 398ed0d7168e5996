"""Panels of notebook 05 (the PPS comparison): the LQR-RRT growing over the reward of Figure 2
with its coverage, the occupancy heatmaps and coverage table of Table 2 beside the paper's, and the
return box plots of Figure 3 with their ceiling, for the committed reproduction and a small live one.

PPS paper (Hollenstein et al., "How does explicit exploration influence Deep Reinforcement
Learning?"): Section 2 (LQR-RRT exploration, SAC trained on every transition of the tree) and
Section 3 (coverage as the percent of non-empty bins, ``sqrt(N/5)`` per dimension; Table 2;
Figure 3, 11 runs per method, each the mean of 10 evaluation returns).

The plain functions here return numbers and ``matplotlib.figure.Figure`` objects (not pyplot, so
nothing is shown twice); :func:`rrt_panel` is a thin :func:`pathrl.widgets.panel` over
:func:`rrt_snapshot`. The tables and figures take a
:class:`pathrl.experiments.exploration_runs.Comparison`: the committed runs
(``load_comparison()``, which takes whatever runs have finished) or a small live run (``run_live``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pathrl._checks import check_int
from pathrl.analysis.coverage import coverage, n_bins
from pathrl.analysis.evaluation import return_boxplot, run_outcome
from pathrl.analysis.plots import plot_occupancy, plot_tree
from pathrl.experiments.exploration import METHODS, PAPER_COVERAGE, method_label
from pathrl.experiments.exploration_report import _grid_points, check_claims
from pathrl.experiments.exploration_runs import Comparison
from pathrl.planning.random_exploration import random_action_states
from pathrl.planning.rrt import TransitionDataset, grow_lqr_rrt
from pathrl.widgets import panel

#: The paper's budget: 1e5 env steps per run (Section 3).
PAPER_STEPS = 100_000
#: The paper's 11 runs per method (Figure 3).
PAPER_SEEDS = 11

# ----------------------------------------------------------------------------- the RRT growing
#: One grown tree per (seed, horizon): the longest asked for so far.
_TREES: dict[tuple[int, int], TransitionDataset] = {}


def grown_tree(n_steps: int, seed: int = 0, horizon: int = 10, progress: bool = False) -> TransitionDataset:
    """The LQR-RRT of ``seed`` after ``n_steps`` env steps (:func:`pathrl.planning.rrt.grow_lqr_rrt`).

    The RRT is deterministic and draws its samples in sequence (batch after batch), so the tree
    after ``n_steps`` is the first ``n_steps`` transitions of any longer tree of the same seed (the
    tests check this). One tree per ``(seed, horizon)`` is kept in memory, the longest asked for so far,
    and every shorter request is a slice of it: a slider over the steps needs no regrowing.
    """
    n_steps = check_int("n_steps", n_steps, low=1)
    seed = check_int("seed", seed, low=0)
    horizon = check_int("horizon", horizon, low=1)
    key = (seed, horizon)
    tree = _TREES.get(key)
    if tree is None or len(tree) < n_steps:
        tree = grow_lqr_rrt(n_steps, seed=seed, horizon=horizon, progress=progress)
        _TREES[key] = tree
    if len(tree) == n_steps:
        return tree
    n = n_steps
    return TransitionDataset(
        states=tree.states[:n], actions=tree.actions[:n], rewards=tree.rewards[:n],
        next_states=tree.next_states[:n], parents=tree.parents[:n], seed=tree.seed, dt=tree.dt,
        horizon=tree.horizon, limits=tree.limits, steering=tree.steering,
    )


def budgets(max_steps: int, points: int = 20, low: int = 100) -> np.ndarray:
    """``points`` env-step budgets from ``low`` to ``max_steps``, evenly spaced on a log scale."""
    max_steps = check_int("max_steps", max_steps, low=1)
    points = check_int("points", points, low=2)
    low = min(check_int("low", low, low=1), max_steps)
    return np.unique(np.geomspace(low, max_steps, points).round().astype(np.int64))


@dataclass
class CoverageCurve:
    """Coverage (percent of non-empty bins, ``n_bins(n)`` per axis; Table 2 of the PPS paper) after
    each budget of ``steps`` env steps: of the LQR-RRT of ``seed``, and of uniformly random actions
    in 100-step episodes from (0, 0) and with exploring starts (the no-learning baseline)."""

    steps: np.ndarray
    rrt: np.ndarray
    random: np.ndarray
    random_es: np.ndarray


@functools.lru_cache(maxsize=8)
def coverage_curve(max_steps: int, seed: int = 0, horizon: int = 10, points: int = 20) -> CoverageCurve:
    """:class:`CoverageCurve` over :func:`budgets` up to ``max_steps``, from the cached tree (and
    cached itself, so a slider redraws without recomputing it; do not modify its arrays)."""
    steps = budgets(max_steps, points)
    tree = grown_tree(int(steps[-1]), seed, horizon)
    rrt = [coverage(tree.next_states[:n]) for n in steps]
    rand = [coverage(random_action_states(int(n), seed)) for n in steps]
    rand_es = [coverage(random_action_states(int(n), seed, exploring_starts=True)) for n in steps]
    return CoverageCurve(steps, np.array(rrt), np.array(rand), np.array(rand_es))


def _draw_curve(ax, curve: CoverageCurve, n_steps: int, cov: float) -> None:
    ax.plot(curve.steps, curve.rrt, color="tab:green", label="LQR-RRT (PPS)")
    ax.plot(curve.steps, curve.random, color="tab:gray", label="random actions")
    ax.plot(curve.steps, curve.random_es, color="tab:gray", ls="--", label="random actions + ES")
    ax.plot(n_steps, cov, "o", color="tab:green", mec="k", zorder=3)
    ax.plot(PAPER_STEPS, PAPER_COVERAGE[("pps", False)], "*", ms=11, color="tab:green", mec="k",
            label="paper: PPS")
    for algo in ("ddpg", "ppo", "sac"):
        ax.plot(PAPER_STEPS, PAPER_COVERAGE[(algo, False)], "v", ms=6, color="tab:blue", mec="k",
                label="paper: DDPG, PPO, SAC" if algo == "ddpg" else None)
        ax.plot(PAPER_STEPS, PAPER_COVERAGE[(algo, True)], "^", ms=6, color="tab:purple", mec="k",
                label="paper: the same + ES" if algo == "ddpg" else None)
    ax.set_xscale("log")
    ax.set_ylim(0, 100)
    ax.set(xlabel="env steps N", ylabel="coverage, % of bins",
           title=r"coverage, $\lfloor\sqrt{N/5}\rfloor^2$ bins")
    ax.legend(fontsize=7, loc="upper left")


def rrt_snapshot(n_steps: int, seed: int = 0, horizon: int = 10, max_steps: int | None = None,
                 curve: bool = True) -> tuple[float, Figure]:
    """The LQR-RRT of ``seed`` after ``n_steps`` env steps, drawn over the reward heatmap as in
    Figure 2 of the PPS paper, and its coverage (Table 2's measure, ``n_bins(n_steps)`` bins per
    axis). Returns ``(coverage, figure)``.

    With ``curve``, a second panel shows the coverage against the budget up to ``max_steps``
    (default ``n_steps``) beside the random-action baseline and the paper's Table 2 figures.
    The tree is grown once per seed and sliced (:func:`grown_tree`).
    """
    n_steps = check_int("n_steps", n_steps, low=1)
    max_steps = n_steps if max_steps is None else check_int("max_steps", max_steps, low=n_steps)
    tree = grown_tree(max_steps, seed, horizon)
    cov = coverage(tree.next_states[:n_steps])
    fig = Figure(figsize=(13.5, 4.6) if curve else (9, 4.6))
    if curve:
        gs = fig.add_gridspec(1, 2, width_ratios=(2.4, 1), wspace=0.32, left=0.06, right=0.98, bottom=0.12)
        ax = fig.add_subplot(gs[0])
        _draw_curve(fig.add_subplot(gs[1]), coverage_curve(max_steps, seed, horizon), n_steps, cov)
    else:
        ax = fig.add_subplot()
    # thinner and fainter edges as the tree fills in, so the reward stays visible under 1e5 of them
    alpha = float(np.clip(30.0 / np.sqrt(n_steps), 0.1, 0.6))
    plot_tree(tree, ax=ax, marginals=True, max_edges=n_steps, linewidth=0.4 if n_steps < 5000 else 0.25,
              alpha=alpha)
    return cov, fig


def rrt_panel(max_steps: int, seed: int = 0, horizon: int = 10, seeds=(0, 1, 2, 3, 4)):
    """A slider over the env steps and a seed menu over :func:`rrt_snapshot`; each seed's tree is
    grown once, to ``max_steps``, and sliced after that."""
    import ipywidgets as w
    from IPython.display import display

    max_steps = check_int("max_steps", max_steps, low=10)
    step = max(1, max_steps // 100)

    def update(n_steps, seed):
        cov, fig = rrt_snapshot(n_steps, seed, horizon, max_steps=max_steps)
        b = n_bins(n_steps)
        print(f"{n_steps} env steps, {b}x{b} bins: coverage {cov:.1f}% "
              f"(the paper's PPS after {PAPER_STEPS:,} steps: {PAPER_COVERAGE[('pps', False)]}%)")
        display(fig)

    slider = w.IntSlider(value=max_steps, min=step, max=max_steps, step=step, continuous_update=False,
                         description="env steps")
    menu = w.Dropdown(options=list(seeds), value=seed, description="seed")
    return panel(update, n_steps=slider, seed=menu)


# ----------------------------------------------------------------------------- tables
def coverage_table(comp: Comparison):
    """Table 2 of the PPS paper with ours beside it: a pandas DataFrame with a row per setting
    (without / with exploring starts) and source (ours: mean +- sd over the runs [runs]; paper),
    and a column per method. Missing cells are "-"."""
    import pandas as pd

    cols = ["ddpg", "ppo", "sac", "pps"] + (["pps_ft"] if comp.row("pps_ft") else [])
    table = {}
    for es, name in ((False, "Non-Ex."), (True, "Ex.")):
        ours, paper = [], []
        for algo in cols:
            r = comp.row(algo, es)
            ours.append("-" if r is None else f"{r['coverage_mean']:.1f}% ± {r['coverage_std']:.1f} [{r['runs']}]")
            p = PAPER_COVERAGE.get((algo, es))
            paper.append("-" if p is None else f"{p:.1f}%")
        table[f"{name} ours"] = ours
        table[f"{name} paper"] = paper
    return pd.DataFrame.from_dict(table, orient="index", columns=[method_label(a) for a in cols])


def returns_table(comp: Comparison, ceiling: float | None = None):
    """Figure 3's numbers per method (a pandas DataFrame): runs, median / mean / min / max of the
    run scores, runs reaching G2 ("k/n"), the median training episode by which the online runs
    settled (:func:`pathrl.analysis.evaluation.settling_episode`), how far short of their goal the
    evaluation episodes end (:func:`pathrl.analysis.evaluation.distance_short_of_goal`), the median
    spread of a run's 10 evaluation returns ("sd within a run"), and the median's share of the
    ``ceiling``."""
    import pandas as pd

    rows = []
    for r in comp.rows:
        row = {"method": r["method"], "runs": r["runs"], "median": round(r["return_median"], 1),
               "mean": round(r["return_mean"], 1), "min": round(r["return_min"], 1),
               "max": round(r["return_max"], 1), "runs reaching G2": f"{r['runs_reaching_g2']}/{r['runs']}",
               "settled by episode": "-" if r.get("settling_episode_median") is None
               else f"{r['settling_episode_median']:.0f}",
               "short of goal": "-" if r.get("short_of_goal_median") is None else f"{r['short_of_goal_median']:.3f}",
               "sd within a run": "-" if r.get("evaluation_sd_median") is None else f"{r['evaluation_sd_median']:.1f}"}
        if ceiling is not None:
            row["median / optimum"] = f"{100 * r['return_median'] / ceiling:.0f}%"
        rows.append(row)
    columns = ["method", "runs", "median", "mean", "min", "max", "runs reaching G2", "settled by episode", "short of goal",
               "sd within a run"]
    return pd.DataFrame(rows, columns=columns + (["median / optimum"] if ceiling is not None else []))


def claims_table(comp: Comparison):
    """The paper's claims checked on ``comp``'s runs (:func:`pathrl.experiments.exploration_report.check_claims`):
    a pandas DataFrame with the claim, whether it holds ("yes", "no", "not settled", "not measured") and what
    was measured."""
    import pandas as pd

    word = {"holds": "yes", "does not hold": "no", "not settled": "not settled", "not measured": "not measured"}
    rows = [{"claim": c["claim"], "holds": word[c["verdict"]], "measured": c["evidence"]} for c in check_claims(comp.rows)]
    return pd.DataFrame(rows, columns=["claim", "holds", "measured"])


# ----------------------------------------------------------------------------- figures
def _empty(fig: Figure, comp: Comparison) -> Figure:
    ax = fig.add_subplot()
    ax.text(0.5, 0.5, f"no finished runs in {comp.folder} yet", ha="center", va="center")
    ax.set_axis_off()
    return fig


def occupancy_figure(comp: Comparison, ncols: int = 4) -> Figure:
    """The occupancy heatmap of each method (the visits of all its runs summed over the bins of
    Table 2's coverage), titled with the mean coverage per run and the paper's figure."""
    ncols = check_int("ncols", ncols, low=1)
    grids: dict[tuple, list] = {}
    for r in comp.results.values():
        grids.setdefault((r["algo"], bool(r["exploring_starts"])), []).append(r)
    order = {m: i for i, m in enumerate(METHODS + [("pps_ft", False)])}
    keys = sorted(grids, key=lambda k: order.get(k, 99))
    nrows = max(1, -(-len(keys) // ncols))
    fig = Figure(figsize=(4.2 * min(ncols, max(1, len(keys))), 3.3 * nrows), layout="constrained")
    if not keys:
        return _empty(fig, comp)
    axes = np.atleast_1d(fig.subplots(nrows, min(ncols, len(keys)), squeeze=False)).ravel()
    for ax, key in zip(axes, keys):
        runs = grids[key]
        total = np.sum([r["occupancy"] for r in runs], axis=0)
        cov = np.mean([r["coverage"] for r in runs])
        paper = PAPER_COVERAGE.get(key)
        title = (f"{method_label(*key)}: {len(runs)} run{'s' if len(runs) > 1 else ''}, {cov:.1f}%"
                 + (f" (paper {paper}%)" if paper is not None else ""))
        plot_occupancy(_grid_points(total), ax=ax, bins=total.shape[0], title=title)
        ax.title.set_fontsize(9)
    for ax in axes[len(keys):]:
        ax.set_axis_off()
    return fig


def returns_figure(comp: Comparison, ceiling: float | None = None) -> Figure:
    """Figure 3 of the PPS paper: the box plot of each method's run scores with the ``ceiling``
    (the optimal 100-step return, :func:`pathrl.bellman.optimal_return`) as a dashed line; beside
    it, how many runs of each method end at G2, at G1 or at neither
    (:func:`pathrl.analysis.evaluation.run_outcome`)."""
    fig = Figure(figsize=(12, 4.6))  # return_boxplot calls tight_layout: no other layout engine
    if not comp.rows:
        return _empty(fig, comp)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(1.6, 1))
    return_boxplot({r["method"]: r["scores"] for r in comp.rows}, ceiling=ceiling, ax=ax1,
                   title=f"evaluation returns, {comp.folder}")
    ax1.legend(loc="upper right", fontsize=8)  # above the boxes, which sit low when runs miss G2
    for label in ax1.get_xticklabels():  # 10+ methods in a half-width panel: slanted, end at their tick
        label.set(rotation=30, ha="right", rotation_mode="anchor", fontsize=9)
    labels = [r["method"] for r in comp.rows]
    by_method: dict[str, list[str]] = {name: [] for name in labels}
    for r in comp.results.values():
        by_method[method_label(r["algo"], bool(r["exploring_starts"]))].append(run_outcome(r))
    left = np.zeros(len(labels))
    for outcome, color in (("G2", "tab:green"), ("G1", "tab:orange"), ("neither", "0.75")):
        counts = np.array([by_method[name].count(outcome) for name in labels])
        ax2.barh(labels, counts, left=left, color=color, label=outcome)
        left += counts
    ax2.invert_yaxis()
    ax2.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax2.set(xlabel="runs", title="where the runs end\n(where most of their evaluation episodes end)")
    ax2.title.set_fontsize(10)
    ax2.legend(fontsize=8, title="runs ending at", title_fontsize=8, loc="upper center",
               bbox_to_anchor=(0.5, -0.14), ncol=3)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- in words
def verdict(comp: Comparison) -> str:
    """The PPS paper's two claims, checked on ``comp``'s runs: PPS covers more of the state space
    than the D-RL methods (Table 2), and its policies reach the far goal G2 more often (Figure 3).
    Says which methods are missing when there are too few runs to compare."""
    pps = comp.row("pps")
    drl = [r for r in (comp.row(a) for a in ("ddpg", "ppo", "sac")) if r is not None]
    es = [r for r in (comp.row(a, True) for a in ("ddpg", "ppo", "sac")) if r is not None]
    if pps is None or not drl:
        missing = ["PPS"] * (pps is None) + ["DDPG, PPO or SAC"] * (not drl)
        return f"{comp.folder}: no finished runs of {' and of '.join(missing)} yet, nothing to compare."

    def g2(r):
        return f"{r['runs_reaching_g2']}/{r['runs']}"

    best = max(drl, key=lambda r: r["coverage_mean"])
    lines = [f"coverage: PPS {pps['coverage_mean']:.1f}%, the best D-RL method from (0, 0) "
             f"{best['coverage_mean']:.1f}% ({best['method']})"]
    if es:
        best_es = max(es, key=lambda r: r["coverage_mean"])
        lines[-1] += f", with exploring starts {best_es['coverage_mean']:.1f}% ({best_es['method']})"
    lines.append(f"returns (median): PPS {pps['return_median']:.1f}, "
                 + ", ".join(f"{r['method']} {r['return_median']:.1f}" for r in drl + es))
    lines.append(f"runs reaching G2: PPS {g2(pps)}, " + ", ".join(f"{r['method']} {g2(r)}" for r in drl + es))
    return "\n".join(lines)


# ----------------------------------------------------------------------------- SAC's temperature, tuned
@dataclass
class TemperatureTuning:
    """Automatic temperature tuning (Haarnoja et al., 2018b, Eq. 18) against a policy that answers
    each ``alpha`` with its soft-optimal spread: ``alphas`` and the policy's ``entropies`` per step,
    the ``target_entropy``, and the temperature at which the entropy equals it, ``alpha_star``."""

    alphas: np.ndarray
    entropies: np.ndarray
    target_entropy: float
    alpha_star: float
    lr: float
    figure: Figure

    def summary(self) -> str:
        return (f"lr = {self.lr:g}, target entropy {self.target_entropy:g}: after {len(self.alphas)} steps alpha = "
                f"{self.alphas[-1]:.4f} (the value that gives the target entropy: {self.alpha_star:.4f}), the policy's "
                f"entropy {self.entropies[-1]:.3f}; the policy's standard deviation is {np.sqrt(self.alphas[-1] / 2):.3f}, "
                f"so it earns E[-a^2] = {-self.alphas[-1] / 2:.4f} per step where the deterministic optimum earns 0: "
                "the reward paid for the target entropy")


def temperature_tuning(lr: float = 0.05, target_entropy: float = -1.0, steps: int = 300, batch: int = 64,
                       log_alpha: float = 0.0, seed: int = 0) -> TemperatureTuning:
    """SAC's temperature loop on a one-step problem with reward ``-a^2``. For a temperature ``alpha`` the
    soft-optimal policy is ``pi(a) ~ exp(-a^2 / alpha)``, a Gaussian with variance ``alpha / 2``; each
    step the policy takes that spread, ``batch`` actions are sampled with their ``log pi``, and
    :func:`pathrl.rl.sac_target.temperature_step` moves ``log alpha`` (plain gradient steps of ``lr``).
    The entropy settles at ``target_entropy`` (SB3's default is ``-dim(A) = -1``), whatever alpha
    started at."""
    from pathrl.rl.sac_target import gaussian_entropy, temperature_step

    rng = np.random.default_rng(seed)
    la = float(log_alpha)
    alphas, ents = [], []
    for _ in range(check_int("steps", steps, low=1)):
        std = np.sqrt(np.exp(la) / 2.0)
        a = rng.normal(0.0, std, size=check_int("batch", batch, low=1))
        logp = -0.5 * (a / std) ** 2 - np.log(std * np.sqrt(2 * np.pi))
        la = temperature_step(la, logp, target_entropy, lr)
        alphas.append(np.exp(la))
        ents.append(gaussian_entropy(std))
    alpha_star = 2.0 * np.exp(2 * target_entropy) / (2 * np.pi * np.e)  # variance exp(2H) / (2 pi e) = alpha / 2
    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(alphas, color="tab:purple", label=r"$\alpha$")
    ax1.axhline(alpha_star, color="k", ls="--", lw=1, label=rf"$\alpha$ giving the target entropy: {alpha_star:.4f}")
    ax1.set_yscale("log")
    ax1.set(xlabel="temperature steps", ylabel=r"temperature $\alpha$", title="automatic temperature tuning")
    ax1.legend(fontsize=8)
    ax2.plot(ents, color="tab:blue", label=r"policy entropy $-\mathbb{E}[\log\pi]$")
    ax2.axhline(target_entropy, color="k", ls="--", lw=1, label=rf"target $\bar H$ = {target_entropy:g}")
    ax2.set(xlabel="temperature steps", ylabel="entropy (nats)", title="what the policy does: its spread")
    ax2.legend(fontsize=8)
    return TemperatureTuning(np.array(alphas), np.array(ents), float(target_entropy), float(alpha_star), float(lr), fig)


def temperature_panel(lr: float = 0.05, target_entropy: float = -1.0):
    """Sliders for the step size and the target entropy over :func:`temperature_tuning`."""
    import ipywidgets as w

    from pathrl.widgets.bellman_panels import show

    return panel(lambda lr, target_entropy: show(temperature_tuning(lr, target_entropy)),
                 lr=w.FloatLogSlider(value=lr, base=10, min=-3, max=-0.5, step=0.25, continuous_update=False,
                                     description="lr"),
                 target_entropy=w.FloatSlider(value=target_entropy, min=-3.0, max=1.0, step=0.25,
                                              continuous_update=False, description="target H"))
