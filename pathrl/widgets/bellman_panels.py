"""Panels of notebook 01 (Bellman background): discounting, value iteration over gamma, the
gamma sweep and the finite-horizon ceiling.

Each ``*_panel`` is a thin :func:`pathrl.widgets.panel` over a plain function here that returns
a result with numbers and a matplotlib figure; the tests call the plain functions. Figures are
``matplotlib.figure.Figure`` objects (not pyplot), so nothing is shown twice and nothing leaks;
the notebook displays them and saves them as PNG files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from pathrl import bellman
from pathrl._checks import check_int, check_real
from pathrl.envs.rewards import G1, G2, two_goal_reward
from pathrl.widgets import panel

GOAL_COLORS = {"G1": "tab:orange", "G2": "tab:green", None: "tab:gray"}


def show(result) -> None:
    """Print ``result.summary()`` and display ``result.figure`` (used inside the panels)."""
    from IPython.display import display

    print(result.summary())
    display(result.figure)


def _mark_goals(ax) -> None:
    ax.plot(*G1, marker="o", ms=9, color=GOAL_COLORS["G1"], mec="k", ls="none", label="G1 (worth 1)")
    ax.plot(*G2, marker="*", ms=14, color=GOAL_COLORS["G2"], mec="k", ls="none", label="G2 (worth 2)")


# ----------------------------------------------------------------------------- discounting, Eq. 5
@dataclass
class DiscountResult:
    """The discounted return (Eq. 5) of each reward stream at ``gamma``, and the figure."""

    gamma: float
    returns: dict
    effective_horizon: float
    figure: Figure

    @property
    def best(self) -> str:
        """The name of the stream with the highest discounted return."""
        return max(self.returns, key=self.returns.get)

    def summary(self) -> str:
        parts = ", ".join(f"G({k}) = {v:.3f}" for k, v in self.returns.items())
        return f"gamma = {self.gamma:.3f}: {parts}; best: {self.best}; 1/(1-gamma) = {self.effective_horizon:.1f} steps"


def discount_plot(gamma: float, streams: dict) -> DiscountResult:
    """The reward streams ``{name: rewards}`` against time, the weights ``gamma^k`` of Eq. 5, and
    each stream's discounted return ``G_0`` as a function of gamma with the chosen ``gamma`` marked.
    ``gamma`` is in [0, 1)."""
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    if not isinstance(streams, dict) or not streams:
        raise ValueError("streams must be a non-empty dict {name: rewards}")
    returns = {k: bellman.discounted_return(r, gamma) for k, r in streams.items()}
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    T = max(len(r) for r in streams.values())
    for name, r in streams.items():
        ax1.plot(np.arange(1, len(r) + 1), r, label=f"rewards, {name}")
    ax1b = ax1.twinx()
    ax1b.fill_between(np.arange(1, T + 1), gamma ** np.arange(T), color="tab:blue", alpha=0.12)
    ax1b.set_ylim(0, 1.05)
    ax1b.set_ylabel(r"weight $\gamma^k$", color="tab:blue")
    ax1.set(xlabel="step t", ylabel="reward $R_t$", title=rf"reward streams and $\gamma^k$ ($\gamma$={gamma:.3f})")
    ax1.legend(loc="upper left", fontsize=8)
    gs = np.linspace(0.0, 0.999, 400)
    for name, r in streams.items():
        w = gs[:, None] ** np.arange(len(r))[None, :]
        ax2.plot(gs, w @ np.asarray(r, dtype=np.float64), label=name)
        ax2.plot(gamma, returns[name], "o", color="k", ms=4)
    ax2.axvline(gamma, color="k", lw=0.8, ls="--")
    ax2.set_yscale("log")
    ax2.set(xlabel=r"$\gamma$", ylabel=r"$G_0$ (Eq. 5)", title="discounted return against gamma")
    ax2.legend(fontsize=8)
    return DiscountResult(gamma, returns, 1.0 / (1.0 - gamma), fig)


def goal_streams(mdp, gammas=(0.9, 0.99), start=(0.0, 0.0), steps: int = 300) -> dict:
    """The reward stream of the greedy policy of value iteration on ``mdp`` for each of ``gammas``,
    run from ``start`` for ``steps`` steps of the true dynamics, named by where it ends:
    ``{"gamma 0.9, to G1": rewards, ...}`` (the input of :func:`discount_plot`)."""
    streams = {}
    for gamma in gammas:
        gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
        vi = bellman.value_iteration(mdp, gamma)
        states, _, rewards = mdp.greedy_rollout(vi.values, gamma, start, steps)
        goal = bellman.goal_of(states[-1])
        streams[f"gamma {gamma:g}, {'to ' + goal if goal else 'to neither goal'}"] = rewards
    return streams


def discount_panel(streams: dict, gamma: float = 0.9):
    """A gamma slider over :func:`discount_plot`."""
    import ipywidgets as w

    slider = w.FloatSlider(value=gamma, min=0.0, max=0.995, step=0.005, readout_format=".3f",
                           continuous_update=False, description="gamma")
    return panel(lambda gamma: show(discount_plot(gamma, streams)), gamma=slider)


# ----------------------------------------------------------------------------- value iteration over gamma
@dataclass
class PolicyResult:
    """Value iteration at ``gamma``: the ``goal`` the greedy policy from ``start`` reaches, V*(start),
    the iterations, the greedy ``trajectory`` (steps + 1, 2), and the figure."""

    gamma: float
    goal: str | None
    value: float
    iterations: int
    trajectory: np.ndarray
    figure: Figure

    def summary(self) -> str:
        return (f"gamma = {self.gamma:.3f}: V*(0, 0) = {self.value:.3f} after {self.iterations} sweeps; "
                f"the greedy policy from (0, 0) {bellman.goal_phrase(self.goal)}")


def gamma_policy(mdp, gamma: float, start=(0.0, 0.0), steps: int = 200, solution=None) -> PolicyResult:
    """Solve ``mdp`` (a :class:`pathrl.bellman.DiscreteDoubleIntegrator`) by value iteration at
    ``gamma`` (or use ``solution``, a ValueIterationResult for that gamma) and draw V* and the
    greedy force over the state plane, with the greedy trajectory from ``start``."""
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    steps = check_int("steps", steps, low=1)
    vi = solution if solution is not None else bellman.value_iteration(mdp, gamma)
    traj, _, _ = mdp.greedy_rollout(vi.values, gamma, start, steps)
    goal = bellman.goal_of(traj[-1])
    value = float(mdp.interpolate(vi.values, start))
    fig = Figure(figsize=(11, 3.8), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    ext = (mdp.xs[0], mdp.xs[-1], mdp.vs[0], mdp.vs[-1])
    im = axes[0].imshow(mdp.grid(vi.values).T, origin="lower", extent=ext, aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=axes[0], label="V*")
    forces = mdp.actions[vi.policy]
    im2 = axes[1].imshow(mdp.grid(forces).T, origin="lower", extent=ext, aspect="auto", cmap="coolwarm",
                         vmin=-mdp.limits.u_max, vmax=mdp.limits.u_max)
    fig.colorbar(im2, ax=axes[1], label="greedy force u")
    for ax, title in zip(axes, ("optimal value V*", "greedy policy")):
        ax.plot(traj[:, 0], traj[:, 1], color="w", lw=2)
        ax.plot(traj[:, 0], traj[:, 1], color="k", lw=0.8)
        ax.plot(*traj[0], "ws", mec="k")
        _mark_goals(ax)
        ax.set(xlabel="position x", title=f"{title}, gamma = {gamma:.3f}")
    axes[0].set_ylabel("velocity xdot")
    axes[0].legend(loc="lower left", fontsize=7)
    return PolicyResult(gamma, goal, value, vi.iterations, traj, fig)


def gamma_panel(mdp, gamma: float = 0.95, start=(0.0, 0.0), steps: int = 200):
    """A gamma slider over :func:`gamma_policy` (each move re-solves, warm-started from the last)."""
    import ipywidgets as w

    last = {}

    def update(gamma):
        vi = bellman.value_iteration(mdp, gamma, values=last.get("values"))
        last["values"] = vi.values
        show(gamma_policy(mdp, gamma, start, steps, solution=vi))

    slider = w.FloatSlider(value=gamma, min=0.5, max=0.995, step=0.005, readout_format=".3f",
                           continuous_update=False, description="gamma")
    return panel(update, gamma=slider)


# ----------------------------------------------------------------------------- the sweep
def sweep_figure(sweep, switch: float | None = None) -> Figure:
    """The goal reached and V*(start) against gamma for a :class:`pathrl.bellman.GammaSweep`, with
    the switching gamma (from :func:`pathrl.bellman.switch_gamma`) marked."""
    fig = Figure(figsize=(7, 3.8), layout="constrained")
    ax = fig.subplots()
    horizon = 1.0 / (1.0 - sweep.gammas)
    for goal in ("G1", "G2", None):
        sel = [k for k, g in enumerate(sweep.goals) if g == goal]
        if sel:
            ax.plot(horizon[sel], sweep.values[sel], "o", color=GOAL_COLORS[goal],
                    label=f"greedy policy {bellman.goal_phrase(goal)}")
    ax.plot(horizon, sweep.values, color="k", lw=0.6)
    if switch is not None:
        h = 1.0 / (1.0 - switch)
        ax.axvline(h, color="k", ls="--", lw=1)
        ax.annotate(f"switch: gamma = {switch:.3f}\n(horizon {h:.0f} steps)", (h, np.median(sweep.values)),
                    xytext=(-8, 0), textcoords="offset points", ha="right", fontsize=9)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set(xlabel=r"horizon $1/(1-\gamma)$ (steps)", ylabel=r"$V^*(0, 0)$", title="which goal the optimal policy chooses")
    top = ax.secondary_xaxis("top", functions=(lambda h: 1.0 - 1.0 / np.maximum(h, 1e-9), lambda g: 1.0 / np.maximum(1.0 - g, 1e-9)))
    ticks = [0.5, 0.8, 0.9, 0.95, 0.98, 0.99]
    top.set_xticks(ticks, labels=[f"{t:g}" for t in ticks])
    top.xaxis.set_minor_locator(NullLocator())
    top.set_xlabel(r"$\gamma$")
    ax.legend(fontsize=8, loc="upper left")
    return fig


@dataclass
class SwitchStudy:
    """A :class:`pathrl.bellman.GammaSweep` over ``gammas``, the bracket ``(low, high)`` of its first
    G1 -> G2 change (``None`` if the sweep has none), the ``switch`` gamma found by bisection in it
    (:func:`pathrl.bellman.switch_gamma`, ``None`` without a bracket), and the figure."""

    sweep: object
    bracket: tuple | None
    switch: float | None
    figure: Figure

    def summary(self) -> str:
        if self.bracket is None:
            goals = sorted({bellman.goal_phrase(g) for g in self.sweep.goals})
            return (f"no switch from G1 to G2 between gamma = {self.sweep.gammas[0]:.3f} and "
                    f"{self.sweep.gammas[-1]:.3f}: the greedy policy from (0, 0) {' or '.join(goals)}")
        low, high = self.bracket
        return (f"the greedy policy from (0, 0) goes to G1 for gamma <= {low:.3f} and to G2 for gamma >= {high:.3f}\n"
                f"bisection: the switch is at gamma = {self.switch:.4f}, a horizon 1/(1-gamma) of "
                f"{1 / (1 - self.switch):.0f} steps")


def switch_study(mdp, gammas, xtol: float = 1e-3, start=(0.0, 0.0), progress: bool = False) -> SwitchStudy:
    """Where the optimal policy from ``start`` switches from the near goal G1 to the far goal G2: a
    sweep of value iteration over ``gammas`` (:func:`pathrl.bellman.gamma_sweep`), then bisection to
    ``xtol`` between the last gamma going to G1 and the first going to G2, and :func:`sweep_figure`."""
    sweep = bellman.gamma_sweep(mdp, gammas, start=start, progress=progress)
    bracket = sweep.switch()
    switch = None if bracket is None else bellman.switch_gamma(mdp, *bracket, start=start, xtol=xtol)
    return SwitchStudy(sweep, bracket, switch, sweep_figure(sweep, switch))


# ----------------------------------------------------------------------------- the 100-step ceiling
def finite_horizon_figure(fh, start=(0.0, 0.0)):
    """The DP policy of a :class:`pathrl.bellman.FiniteHorizonResult` run through the env from
    ``start``: its trajectory in the state plane and its rewards. Returns
    ``(dp_value, rollout_return, figure)``."""
    value = fh.value(start)
    ret, states = fh.rollout(start)
    fig = Figure(figsize=(11, 3.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(states[:, 0], states[:, 1], "k.-", ms=3, lw=0.8)
    _mark_goals(ax1)
    ax1.set(xlabel="position x", ylabel="velocity xdot", title=f"{fh.horizon}-step optimal trajectory")
    ax1.legend(fontsize=8)
    r = two_goal_reward(states[1:])
    ax2.plot(np.arange(1, len(r) + 1), np.cumsum(r), label=f"env return {ret:.2f}")
    ax2.axhline(value, color="k", ls="--", lw=1, label=f"DP value {value:.2f}")
    ax2.set(xlabel="step", ylabel="cumulative reward", title="return of the DP policy")
    ax2.legend(fontsize=8)
    return value, ret, fig


# ----------------------------------------------------------------------------- TD(0) and Q-learning
def td0_figure(result) -> Figure:
    """The RMS error of TD(0)'s estimates (a :class:`pathrl.td.TD0Result`) against the exact
    ``V_pi`` over the episodes, and the estimate against the truth state by state."""
    fig = Figure(figsize=(10, 3.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(result.checkpoints, result.rms_error, "o-")
    ax1.set(xlabel="episodes of 100 steps", ylabel=r"RMS error of $V$ (visited states)",
            title=r"TD(0) learns $V_\pi$ from samples", ylim=(0, None))
    vis = result.visited
    ax2.plot(result.true_values[vis], result.values[vis], ".", ms=3, alpha=0.5)
    lim = [min(result.true_values[vis].min(), 0), result.true_values[vis].max()]
    ax2.plot(lim, lim, "k--", lw=0.8, label="estimate = truth")
    ax2.set(xlabel=r"exact $V_\pi(s)$ (policy evaluation)", ylabel=r"TD(0) estimate $V(s)$",
            title="per state, at the end")
    ax2.legend(fontsize=8)
    return fig


@dataclass
class QLearningPlot:
    """A :class:`pathrl.td.QLearningResult` and its figure: the greedy policy's value at (0, 0)
    against V* over training, and where the agent went."""

    result: object
    trajectory: np.ndarray
    figure: Figure

    def summary(self) -> str:
        return self.result.summary()


def q_learning_plot(mdp, alpha: float = 0.3, epsilon: float = 0.1, exploring_starts: bool = False,
                    episodes: int = 1500, gamma: float = 0.97, seed: int = 0) -> QLearningPlot:
    """Run :func:`pathrl.td.q_learning` on ``mdp`` and draw its consequence: left, the exact value at
    (0, 0) of the greedy policy learned so far (coloured by the goal it goes to) against V*; right,
    the states the agent visited (log counts) and the greedy policy's path from (0, 0)."""
    from pathrl import td

    res = td.q_learning(mdp, gamma, episodes=episodes, alpha=alpha, epsilon=epsilon, seed=seed,
                        exploring_starts=exploring_starts)
    traj = td.greedy_rollout(mdp, res.q)
    fig = Figure(figsize=(11, 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    ax1.axhline(res.v_star, color="k", ls="--", lw=1, label=f"V*(0, 0) = {res.v_star:.2f} (value iteration)")
    ax1.plot(res.checkpoints, res.greedy_values, color="k", lw=0.6)
    for goal in ("G1", "G2", None):
        sel = [k for k, g in enumerate(res.goals) if g == goal]
        if sel:
            ax1.plot(res.checkpoints[sel], res.greedy_values[sel], "o", color=GOAL_COLORS[goal],
                     label=f"greedy policy {bellman.goal_phrase(goal)}")
    ax1.set(xlabel="training episodes (100 steps each)", ylabel="value at (0, 0) of the greedy policy",
            title=rf"Q-learning, $\alpha$ = {alpha:g}, $\epsilon$ = {epsilon:g}", ylim=(0, 1.15 * res.v_star))
    ax1.legend(fontsize=7, loc="lower right")
    ext = (mdp.xs[0], mdp.xs[-1], mdp.vs[0], mdp.vs[-1])
    im = ax2.imshow(np.log10(1 + mdp.grid(res.visits)).T, origin="lower", extent=ext, aspect="auto", cmap="Greys")
    fig.colorbar(im, ax=ax2, label="log10(1 + visits)")
    ax2.plot(traj[:, 0], traj[:, 1], color="tab:blue", lw=1.5, label="greedy policy from (0, 0)")
    _mark_goals(ax2)
    ax2.set(xlabel="position x", ylabel="velocity xdot",
            title=f"visited {100 * np.mean(res.visits > 0):.0f}% of the states")
    ax2.legend(fontsize=7, loc="lower left")
    return QLearningPlot(res, traj, fig)


def q_learning_panel(mdp, episodes: int = 1500, gamma: float = 0.97):
    """Sliders for the learning rate and epsilon, and a toggle for exploring starts, over
    :func:`q_learning_plot` (each move retrains, a few seconds)."""
    import ipywidgets as w

    def update(alpha, epsilon, exploring_starts):
        show(q_learning_plot(mdp, alpha, epsilon, exploring_starts, episodes, gamma))

    return panel(
        update,
        alpha=w.FloatSlider(value=0.3, min=0.05, max=1.0, step=0.05, continuous_update=False, description="alpha"),
        epsilon=w.FloatSlider(value=0.1, min=0.0, max=1.0, step=0.05, continuous_update=False, description="epsilon"),
        exploring_starts=w.Checkbox(value=False, description="exploring starts"),
    )
