"""The evaluation protocol of Figure 3 of the PPS paper, the goal each episode ends at, the
optimal-return ceiling, and the box plot of returns.

Figure 3 (Hollenstein et al.): "Box plot of the return distributions (11 independent runs); each
run consists of the mean of 10 evaluation runs. The evaluation runs are performed towards the end
of the training process, equally spaced 10 learning episodes apart."

- :func:`evaluation_schedule` picks the training episodes after which to evaluate.
- :func:`evaluate_episode` runs one deterministic episode from (0, 0) and says which goal it ends
  at (:func:`goal_reached`): G1 (the local optimum), G2 (the global one) or neither.
- :func:`summarize_run` turns a run's evaluations into its score (the mean return), and
  :func:`run_outcome` says where the run ends up.
- :func:`median_difference_interval`: how sure a "beats on median return" claim is, from the
  11 scores per method, by a seeded bootstrap.
- :func:`return_boxplot` draws Figure 3 with a ceiling line: the optimal 100-step return from
  (0, 0), :func:`pathrl.bellman.optimal_return` (finite-horizon DP on a fine grid).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pathrl._checks import check_int, check_positive, check_real
from pathrl.bellman import goal_of
from pathrl.envs.double_integrator import DoubleIntegratorEnv

#: Distance (in the (x, xdot) plane, as the reward measures it) within which an episode's last
#: state counts as "at" a goal. At 0.5 from G2 the reward is 2 (1 - tanh 0.5) = 1.08, more than
#: G1's peak of 1, so an episode "at G2" has found the better goal.
GOAL_RADIUS = 0.5


def goal_reached(state, radius: float = GOAL_RADIUS) -> str:
    """``"G1"``, ``"G2"`` or ``"none"``: the goal within ``radius`` of ``state = (x, xdot)``
    (:func:`pathrl.bellman.goal_of`, with ``"none"`` for neither, so results stay JSON strings)."""
    return goal_of(state, check_positive("radius", radius)) or "none"


def evaluation_schedule(total_episodes: int, n_eval: int = 10, spacing: int = 10) -> list[int]:
    """The training episodes (numbered from 1) after which to evaluate: the last ``n_eval``
    episodes ``spacing`` apart, ending with the last one (Figure 3 of the PPS paper).

    When training is too short for that (quick mode), the spacing shrinks to
    ``total_episodes // n_eval`` (at least 1) and fewer evaluations may fit.
    """
    total = check_int("total_episodes", total_episodes, low=1)
    n_eval = check_int("n_eval", n_eval, low=1)
    spacing = check_int("spacing", spacing, low=1)
    spacing = min(spacing, max(1, total // n_eval))
    return sorted({total - k * spacing for k in range(n_eval) if total - k * spacing >= 1})


def evaluate_episode(model, env: DoubleIntegratorEnv | None = None, deterministic: bool = True) -> dict:
    """One evaluation episode of ``model`` (anything with SB3's ``predict``) from (0, 0).

    ``env`` must start at (0, 0), i.e. have no exploring starts; by default a fresh
    :class:`DoubleIntegratorEnv`. Returns ``{"return", "final_state", "goal"}``: the undiscounted
    return of the 100 steps, the last state, and :func:`goal_reached` of it.
    """
    env = DoubleIntegratorEnv() if env is None else env
    if getattr(env.unwrapped, "exploring_starts", False):
        raise ValueError("evaluate_episode needs an env without exploring starts (it evaluates from (0, 0))")
    obs, _ = env.reset()
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=deterministic)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    final = np.asarray(env.unwrapped.state, dtype=np.float64).copy()
    return {"return": total, "final_state": final.tolist(), "goal": goal_reached(final)}


def summarize_run(evaluations: Sequence[Mapping]) -> dict:
    """A run's Figure 3 score from its evaluation episodes.

    Returns ``score`` (mean return), ``returns``, ``goals`` (one per episode), ``n_g1``/``n_g2``
    (episodes ending at each goal) and ``reaches_g2``: True when at least half of the run's
    evaluation episodes end at G2.
    """
    if not evaluations:
        raise ValueError("evaluations must not be empty")
    returns = [float(e["return"]) for e in evaluations]
    goals = [str(e["goal"]) for e in evaluations]
    n_g2 = goals.count("G2")
    return {
        "score": float(np.mean(returns)),
        "returns": returns,
        "goals": goals,
        "n_g1": goals.count("G1"),
        "n_g2": n_g2,
        "reaches_g2": 2 * n_g2 >= len(goals),
    }


def run_outcome(result: Mapping) -> str:
    """Where a run ends up, from :func:`summarize_run`'s fields: "G2" (it reaches G2: at least half
    of its evaluation episodes end there), else "G1" (at least half end at G1), else "neither"."""
    if result["reaches_g2"]:
        return "G2"
    return "G1" if 2 * result["n_g1"] >= len(result["goals"]) else "neither"


def median_difference_interval(scores, baseline, level: float = 0.95, n_resamples: int = 10_000,
                               seed: int = 0) -> tuple[float, float, float]:
    """The difference of medians ``median(scores) - median(baseline)`` and its percentile
    bootstrap interval at ``level``: each method's runs resampled with replacement, independently,
    ``n_resamples`` times from a generator seeded with ``seed``, so the same scores give the same
    interval. Figure 3 of the PPS paper compares medians of 11 runs by eye; the interval says
    whether a win on the median would survive another draw of the runs. An interval that
    includes 0 does not settle it."""
    level = check_real("level", level, low=0.0, high=1.0, low_open=True, high_open=True)
    n_resamples = check_int("n_resamples", n_resamples, low=100)
    groups = []
    for name, values in (("scores", scores), ("baseline", baseline)):
        a = np.asarray(values, dtype=np.float64).ravel()
        if a.size == 0 or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a non-empty sequence of finite returns, got {values!r}")
        groups.append(a)
    rng = np.random.default_rng(seed)
    a, b = groups
    boot = (np.median(a[rng.integers(0, a.size, (n_resamples, a.size))], axis=1)
            - np.median(b[rng.integers(0, b.size, (n_resamples, b.size))], axis=1))
    low, high = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
    return float(np.median(a) - np.median(b)), float(low), float(high)


def distance_short_of_goal(evaluations: Sequence[Mapping]) -> float | None:
    """How far short of the goal it ends at a run stops: the mean distance (in the (x, xdot) plane,
    as the reward measures it) from the last state of each evaluation episode that ends at G1 or G2
    to that goal; ``None`` if none does. The reward at distance d is w (1 - tanh d), so 0.15 short
    of G2 earns 1.7 a step instead of 2."""
    from pathrl.bellman import GOALS

    gaps = [
        float(np.linalg.norm(np.asarray(e["final_state"], dtype=np.float64) - GOALS[e["goal"]]))
        for e in evaluations
        if e.get("goal") in GOALS
    ]
    return float(np.mean(gaps)) if gaps else None


def settling_episode(episode_returns, window: int = 10, fraction: float = 0.8, final: int = 100) -> int | None:
    """The training episode (numbered from 1) by which a run has settled: the first at which the
    mean of the last ``window`` learning returns reaches ``fraction`` of the mean of the run's
    last ``final`` episodes. An agent that settles early at a goal stops exploring, which is why
    a run's coverage (Table 2 of the PPS paper) says as much about when it settled as about how it
    explored. ``None`` if the run is shorter than ``window`` or its final level is not positive.
    """
    window = check_int("window", window, low=1)
    final = check_int("final", final, low=1)
    fraction = check_positive("fraction", fraction)
    r = np.asarray(episode_returns, dtype=np.float64)
    if r.ndim != 1:
        raise ValueError(f"episode_returns must be one-dimensional, got shape {r.shape}")
    level = r[-final:].mean() if len(r) else 0.0
    if len(r) < window or not level > 0:
        return None
    moving = np.convolve(r, np.ones(window) / window, mode="valid")
    return int(np.argmax(moving >= fraction * level)) + window


def return_boxplot(
    returns: Mapping[str, Sequence[float]],
    ceiling: float | None = None,
    path=None,
    ax=None,
    title: str = "Evaluation returns (Figure 3 of the PPS paper)",
):
    """Box plot of each method's run scores, with the optimal return drawn as a dashed line.

    ``returns`` maps a method's label to its runs' scores (one per run). Saves a PNG to ``path``
    if given. Returns the matplotlib figure.
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if not returns:
        raise ValueError("returns must name at least one method")
    if ax is None:
        fig, ax = plt.subplots(figsize=(1.3 * len(returns) + 2.5, 4.0))
    else:
        fig = ax.figure
    labels = list(returns)
    data = [np.asarray(returns[k], dtype=np.float64) for k in labels]
    ax.boxplot(data, showmeans=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
    for i, d in enumerate(data, start=1):
        ax.scatter(np.full(len(d), i) + 0.12, d, s=10, color="0.3", zorder=3)
    if ceiling is not None:
        ax.axhline(ceiling, color="tab:red", ls="--", lw=1.2, label=f"optimal return {ceiling:.1f}")
        ax.legend(loc="best", fontsize=8)
    ax.set_ylabel("return (mean of the evaluation episodes)")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
