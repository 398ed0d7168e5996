"""Panels of notebook 02 (reward shaping): the two-goal reward of the PPS paper (Figure 2), Eq. 9
of the path-following paper as the regions of its Figure 1, and a short training run that shows
what the rotation penalty R_rotation is for.

Each ``*_panel`` is a thin :func:`pathrl.widgets.panel` over a plain function here that returns
numbers and a matplotlib figure; the tests call the plain functions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure

from pathrl._checks import check_int, check_positive, check_real
from pathrl.envs.double_integrator import DEFAULT_LIMITS, dynamics
from pathrl.envs.rewards import ALPHA, G1, G2, heading_to, path_following_reward, two_goal_reward
from pathrl.widgets import panel
from pathrl.widgets.bellman_panels import show


# ----------------------------------------------------------------------------- PPS Figure 2
@dataclass
class TwoGoalResult:
    """The two-goal reward of Table 1 (PPS paper) for goals at ``g1`` and ``g2`` (positions, at zero
    velocity) worth ``w1`` and ``w2``: the reward at the start (0, 0), the peaks, and which goal the
    reward's slope at the start points to (``local_goal``)."""

    g1: float
    g2: float
    reward_at_start: float
    peak_g1: float
    peak_g2: float
    local_goal: str
    figure: Figure

    @property
    def best_goal(self) -> str:
        """The goal with the higher peak reward."""
        return "G1" if self.peak_g1 > self.peak_g2 else "G2"

    def summary(self) -> str:
        return (f"r(0, 0) = {self.reward_at_start:.5f}; peaks: G1 {self.peak_g1:.3f}, G2 {self.peak_g2:.3f}; "
                f"the slope at the start points to {self.local_goal}, the best goal is {self.best_goal}")


def two_goal_map(g1: float = G1[0], g2: float = G2[0], w1: float = 1.0, w2: float = 2.0,
                 n_x: int = 401, n_v: int = 101) -> TwoGoalResult:
    """The reward heatmap of the PPS paper's Figure 2 over the state box, with the marginal
    reward plots above (reward against x) and to the right (reward against xdot): the mean over
    the other axis, and the slice through the start (0, 0)."""
    lim = DEFAULT_LIMITS
    g1 = check_real("g1", g1, low=-lim.x_max, high=lim.x_max)
    g2 = check_real("g2", g2, low=-lim.x_max, high=lim.x_max)
    w1, w2 = check_positive("w1", w1), check_positive("w2", w2)
    n_x, n_v = check_int("n_x", n_x, low=3), check_int("n_v", n_v, low=3)
    goals = dict(g1=(g1, 0.0), g2=(g2, 0.0), w1=w1, w2=w2)
    xs = np.linspace(-lim.x_max, lim.x_max, n_x)
    vs = np.linspace(-lim.v_max, lim.v_max, n_v)
    X, V = np.meshgrid(xs, vs, indexing="ij")
    R = two_goal_reward(np.stack([X, V], axis=-1), **goals)
    start = np.zeros(2)
    r0 = float(two_goal_reward(start, **goals))
    term1 = w1 * (1.0 - np.tanh(np.linalg.norm(start - goals["g1"])))
    term2 = w2 * (1.0 - np.tanh(np.linalg.norm(start - goals["g2"])))

    fig = Figure(figsize=(8, 5.5), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=(4, 1), height_ratios=(1, 3))
    ax = fig.add_subplot(gs[1, 0])
    top = fig.add_subplot(gs[0, 0], sharex=ax)
    right = fig.add_subplot(gs[1, 1], sharey=ax)
    im = ax.imshow(R.T, origin="lower", extent=(xs[0], xs[-1], vs[0], vs[-1]), aspect="auto", cmap="magma")
    fig.colorbar(im, ax=right, label="reward")
    ax.plot(0, 0, "ws", mec="k", label="start (0, 0)")
    ax.plot(g1, 0, "o", color="tab:orange", mec="k", label=f"G1 (worth {w1:g})")
    ax.plot(g2, 0, "*", ms=12, color="tab:green", mec="k", label=f"G2 (worth {w2:g})")
    ax.set(xlabel="position x", ylabel="velocity xdot")
    ax.legend(loc="lower left", fontsize=8)
    j0, i0 = np.argmin(np.abs(vs)), np.argmin(np.abs(xs))
    top.plot(xs, R.mean(axis=1), label="mean over xdot")
    top.plot(xs, R[:, j0], "--", label="at xdot = 0")
    top.set(ylabel="reward", title="two-goal reward (PPS paper, Table 1 and Figure 2)")
    top.legend(fontsize=7)
    right.plot(R.mean(axis=0), vs, label="mean over x")
    right.plot(R[i0, :], vs, "--", label="at x = 0")
    right.set(xlabel="reward")
    right.legend(fontsize=7)
    return TwoGoalResult(g1, g2, r0, float(w1), float(w2), "G1" if term1 >= term2 else "G2", fig)


@dataclass
class TwoGoalChoice:
    """Which goal the optimal policy from (0, 0) reaches, by value iteration on a coarse grid of the
    double integrator with this reward, for each of ``gammas``: ``goals`` and ``values`` (V*(0, 0))."""

    g1: float
    g2: float
    w2: float
    gammas: tuple
    goals: list
    values: list

    def summary(self) -> str:
        parts = ", ".join(f"gamma {g:g}: {goal or 'no goal'} (V* = {v:.2f})" for g, goal, v in zip(self.gammas, self.goals, self.values))
        return f"the optimal policy from (0, 0), by value iteration: {parts}"


def two_goal_choice(g1: float = G1[0], g2: float = G2[0], w2: float = 2.0, gammas=(0.9, 0.97, 0.99),
                    n_x: int = 41, n_v: int = 21) -> TwoGoalChoice:
    """The consequence of a reward for the agent: solve the double integrator with the two-goal reward
    (goals at ``g1`` and ``g2``, worth 1 and ``w2``) by value iteration for each of ``gammas``, and follow
    the greedy policy from (0, 0) through the true dynamics for 300 steps to see where it ends
    (:func:`pathrl.bellman.goal_of`, goals at the moved positions)."""
    from pathrl import bellman

    lim = DEFAULT_LIMITS
    g1 = check_real("g1", g1, low=-lim.x_max, high=lim.x_max)
    g2 = check_real("g2", g2, low=-lim.x_max, high=lim.x_max)
    w2 = check_positive("w2", w2)
    goals = dict(g1=(g1, 0.0), g2=(g2, 0.0), w1=1.0, w2=w2)
    mdp = bellman.discretise(n_x, n_v, 3, reward=lambda states: two_goal_reward(states, **goals))
    names, values = [], []
    for gamma in gammas:
        vi = bellman.value_iteration(mdp, gamma)
        s = np.zeros(2)
        for _ in range(300):
            nxt = dynamics(np.broadcast_to(s, (mdp.n_actions, 2)), mdp.actions, mdp.dt, mdp.limits)
            q = two_goal_reward(nxt, **goals) + gamma * mdp.interpolate(vi.values, nxt)  # the greedy lookahead
            s = nxt[int(np.argmax(q))]
        near = {"G1": np.linalg.norm(s - goals["g1"]), "G2": np.linalg.norm(s - goals["g2"])}
        best = min(near, key=near.get)
        names.append(best if near[best] <= 0.5 else None)
        values.append(float(mdp.interpolate(vi.values, (0.0, 0.0))))
    return TwoGoalChoice(g1, g2, w2, tuple(gammas), names, values)


def two_goal_panel():
    """Sliders for the goal positions and G2's worth over :func:`two_goal_map`, and their consequence:
    where the optimal policy goes (:func:`two_goal_choice`)."""
    import ipywidgets as w

    def update(g1, g2, w2):
        show(two_goal_map(g1=g1, g2=g2, w2=w2))
        print(two_goal_choice(g1, g2, w2).summary())

    opts = dict(continuous_update=False, readout_format=".1f")
    return panel(update, g1=w.FloatSlider(value=G1[0], min=-10, max=0, step=0.5, description="G1 at x", **opts),
                 g2=w.FloatSlider(value=G2[0], min=0, max=10, step=0.5, description="G2 at x", **opts),
                 w2=w.FloatSlider(value=2.0, min=0.5, max=4.0, step=0.1, description="G2 worth", **opts))


# ----------------------------------------------------------------------------- path-following Fig. 1
@dataclass
class Eq9Result:
    """Eq. 9 over the target's position in the robot's frame: the reward with the target straight
    ahead and straight behind at distance 1, the largest reward on the map, and the share of the
    map where the reward is positive."""

    alpha: float
    ahead: float
    behind: float
    max_reward: float
    positive_share: float
    figure: Figure

    def summary(self) -> str:
        return (f"alpha = {self.alpha:g}: R(target 1 m ahead) = {self.ahead:.3f}, R(1 m behind) = {self.behind:.3f}, "
                f"max = {self.max_reward:.3f}, positive on {100 * self.positive_share:.1f}% of the map")


def eq9_map(alpha: float = ALPHA, direction: bool = True, distance: bool = True, rotation: bool = True,
            omega: float = 0.0, extent: float = 2.0, n: int = 301) -> Eq9Result:
    """R_total of Eq. 9 over the target position ``(x, y)`` in the robot's frame (Eq. 11; the
    robot at the origin facing +x) with its zero contour, as the regions of Figure 1 of the
    path-following paper, and each term against the heading theta at distance 1. The flags
    switch the terms on and off; ``omega`` is the robot's rotational velocity (R_rotation)."""
    alpha = check_positive("alpha", alpha)
    omega = check_real("omega", omega)
    extent = check_positive("extent", extent)
    n = check_int("n", n, low=11)
    flags = dict(direction=bool(direction), distance=bool(distance), rotation=bool(rotation))
    c = np.linspace(-extent, extent, n)
    X, Y = np.meshgrid(c, c, indexing="xy")
    rel = np.stack([X, Y], axis=-1)
    R = path_following_reward(heading_to(rel), np.hypot(X, Y), omega, alpha, **flags)
    ahead = float(path_following_reward(0.0, 1.0, omega, alpha, **flags))
    behind = float(path_following_reward(np.pi, 1.0, omega, alpha, **flags))

    fig = Figure(figsize=(11, 4.4), layout="constrained")
    ax, ax2 = fig.subplots(1, 2, width_ratios=(1, 1.2))
    lo, hi = float(R.min()), float(R.max())
    norm = TwoSlopeNorm(0.0, min(lo, -1e-9), max(hi, 1e-9)) if lo < 0 < hi else None
    im = ax.imshow(R, origin="lower", extent=(-extent, extent, -extent, extent), cmap="RdYlGn", norm=norm)
    fig.colorbar(im, ax=ax, label="R_total")
    if lo < 0 < hi:
        ax.contour(X, Y, R, levels=[0.0], colors="k", linewidths=1.5)
    for s in (1, -1):
        ax.plot([0, extent], [0, s * extent], ":", color="tab:green", lw=1)
    ax.annotate("", xy=(0.4, 0), xytext=(0, 0), arrowprops=dict(arrowstyle="-|>", color="k", lw=2))
    ax.plot(0, 0, "ko")
    on = [k for k, v in flags.items() if v] or ["none"]
    ax.set(xlabel="target x in the robot's frame (ahead)", ylabel="target y (left)",
           title=f"Eq. 9, terms: {', '.join(on)}; black: R = 0")
    th = np.linspace(-np.pi, np.pi, 721)
    th_p = np.minimum(2 * np.abs(th), np.pi)
    terms = {
        "R_direction": (np.pi - 2 * th_p, flags["direction"]),
        "R_distance (d = 1)": (min(1.0, alpha) * np.cos(th_p), flags["distance"]),
        "R_rotation": (np.full_like(th, -abs(omega)), flags["rotation"]),
    }
    for name, (vals, used) in terms.items():
        ax2.plot(th, vals, ls="-" if used else ":", label=name + ("" if used else " (off)"))
    ax2.plot(th, path_following_reward(th, 1.0, omega, alpha, **flags), "k", lw=2, label="R_total (d = 1)")
    ax2.axhline(0, color="gray", lw=0.6)
    for s in (-1, 1):
        ax2.axvline(s * np.pi / 4, color="tab:green", ls=":", lw=1)
    ax2.set(xlabel=r"heading to the target $\theta$ (rad)", ylabel="reward", title="the terms of Eq. 9")
    ax2.legend(fontsize=8, loc="lower center")
    return Eq9Result(alpha, ahead, behind, hi, float(np.mean(R > 0)), fig)


@dataclass
class UTurn:
    """The consequence of Eq. 9 for the exit trap: a robot whose target is ``distance`` m straight
    behind it turns round at full rate and drives to it. ``rewards`` per step; ``cost`` is the sum
    of the rewards before the first positive one (the price of the turn), ``returns`` the whole
    manoeuvre's return, undiscounted and discounted at ``gamma``, against the 0 that leaving the
    field earns when it ends the episode without penalty (``on_leave="terminate"``)."""

    rewards: np.ndarray
    negative_steps: int
    cost: float
    total: float
    discounted: float
    gamma: float

    @property
    def leaving_pays(self) -> bool:
        """True when ending the episode (return 0) beats the turn, discounted: the exit trap's incentive."""
        return self.discounted < 0.0

    def summary(self) -> str:
        verdict = ("an agent that does not yet expect to earn anything after the target (early in training) is better "
                   "off leaving the field, which ends the episode at 0: the exit trap" if self.leaving_pays
                   else "even the manoeuvre alone beats leaving the field (0): no exit trap from this reward")
        return (f"a target 1 m behind: the turn costs {-self.cost:.1f} over {self.negative_steps} steps of negative "
                f"reward; the {len(self.rewards)} steps to the target earn {self.total:.1f} ({self.discounted:.1f} "
                f"discounted at gamma = {self.gamma:g}), so {verdict}")


def u_turn(alpha: float = ALPHA, direction: bool = True, distance: bool = True, rotation: bool = True,
           behind: float = 1.0, gamma: float = 0.99, dt: float = 0.1, turn_rate: float = 2.0,
           speeds=(0.2, 1.0), reach: float = 0.2, max_steps: int = 100) -> UTurn:
    """A scripted U-turn scored by Eq. 9 (with the flags of :func:`eq9_map`): the robot (the
    unicycle of Eqs. 1-3, ``UnicyclePath-v0``'s default ``dt``, speed range and rotational limit
    ``turn_rate``) starts facing away from a target ``behind`` m behind it, turns at full rate at
    the slowest speed until the target is within 45 degrees of ahead, then drives to it at full
    speed, steering towards it, until it is within ``reach`` m (or ``max_steps``)."""
    from pathrl.envs._path_env import to_robot_frame, unicycle_step

    alpha = check_positive("alpha", alpha)
    behind = check_positive("behind", behind)
    gamma = check_real("gamma", gamma, low=0.0, high=1.0)
    max_steps = check_int("max_steps", max_steps, low=1)
    flags = dict(direction=bool(direction), distance=bool(distance), rotation=bool(rotation))
    pose, target = np.zeros(3), np.array([-behind, 0.0])
    rewards, turning = [], True
    for _ in range(max_steps):
        rel = to_robot_frame(pose, target)
        theta = float(heading_to(rel))
        turning = turning and abs(theta) > np.pi / 4
        omega = turn_rate if turning else float(np.clip(theta / dt, -turn_rate, turn_rate))
        pose = unicycle_step(pose, speeds[0] if turning else speeds[1], omega, dt)
        rel = to_robot_frame(pose, target)
        d = float(np.hypot(*rel))
        rewards.append(float(path_following_reward(heading_to(rel), d, omega, alpha, **flags)))
        if d < reach:
            break
    r = np.array(rewards)
    positive = np.flatnonzero(r > 0)
    first = int(positive[0]) if positive.size else r.size
    return UTurn(r, first, float(r[:first].sum()), float(r.sum()), float(np.sum(gamma ** np.arange(r.size) * r)), gamma)


def eq9_panel():
    """Sliders for alpha and omega and a check box per term, over :func:`eq9_map`, and their
    consequence for the exit trap: what a U-turn towards a target behind earns under that reward
    against leaving the field (:func:`u_turn`)."""
    import ipywidgets as w

    def update(alpha, omega, direction, distance, rotation):
        show(eq9_map(alpha, direction, distance, rotation, omega))
        print(u_turn(alpha, direction, distance, rotation).summary())

    return panel(
        update,
        alpha=w.FloatSlider(value=ALPHA, min=0.5, max=20.0, step=0.5, continuous_update=False, description="alpha"),
        omega=w.FloatSlider(value=0.0, min=-2.0, max=2.0, step=0.1, continuous_update=False, description="omega"),
        direction=w.Checkbox(value=True, description="R_direction"),
        distance=w.Checkbox(value=True, description="R_distance"),
        rotation=w.Checkbox(value=True, description="R_rotation"),
    )


# ----------------------------------------------------------------------------- why R_rotation
@dataclass
class RotationStudy:
    """PPO trained on ``UnicyclePath-v0`` with and without R_rotation, evaluated on the same
    episodes. ``rows[name]`` has ``mean_abs_omega`` (rad/s over all steps), ``completion`` (mean
    share of the path done), ``finished`` (share of episodes that reached the end) and ``return``
    (under the full Eq. 9), averaged over the ``seeds``; ``per_seed[name]`` lists them per seed;
    ``trajectories[name]`` is the first seed's first evaluation episode (poses)."""

    steps: int
    seeds: list
    rows: dict
    per_seed: dict = field(repr=False)
    trajectories: dict = field(repr=False)
    paths: list = field(repr=False)
    figure: Figure = field(repr=False)

    def table(self, per_seed: bool = True) -> str:
        """The metrics as a text table: the mean over seeds, then (``per_seed``) each seed."""
        lines = [f"{'reward':<26}{'seed':>6}{'mean |omega|':>14}{'completion':>12}{'finished':>10}{'return':>10}"]

        def line(name, seed, r):
            return (f"{name:<26}{seed:>6}{r['mean_abs_omega']:>14.3f}{r['completion']:>12.3f}"
                    f"{r['finished']:>10.2f}{r['return']:>10.1f}")

        for name, r in self.rows.items():
            lines.append(line(name, "mean", r))
            if per_seed and len(self.seeds) > 1:
                lines += [line("", s, m) for s, m in zip(self.seeds, self.per_seed[name])]
        return "\n".join(lines)

    def summary(self) -> str:
        return f"PPO, {self.steps} steps per run, seeds {self.seeds}\n" + self.table()


ROTATION_RUNS = {"Eq. 9 (with R_rotation)": True, "without R_rotation": False}


def evaluate_path_policy(model, env, episodes: int, seed: int = 1000):
    """Run ``model`` deterministically for ``episodes`` episodes of the path-following ``env``
    (seeded ``seed, seed + 1, ...``). Returns the metrics of :class:`RotationStudy` and the poses
    and path of the first episode."""
    episodes = check_int("episodes", episodes, low=1)
    omegas, completion, finished, returns = [], [], [], []
    first = None
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, info = env.step(action)
            omegas.append(abs(info["omega"]))
            total += r
            done = terminated or truncated
        completion.append(info["completion"])
        finished.append(info["finished"])
        returns.append(total)
        if first is None:
            first = (np.asarray(env.trajectory), env.path)
    metrics = dict(mean_abs_omega=float(np.mean(omegas)), completion=float(np.mean(completion)),
                   finished=float(np.mean(finished)), **{"return": float(np.mean(returns))})
    return metrics, first


def rotation_penalty_study(steps: int, seeds=(0,), path: str = "line", episodes: int = 5,
                           progress_bar: bool = True, env_kwargs: dict | None = None,
                           agent_kwargs: dict | None = None) -> RotationStudy:
    """Train PPO (``make_agent("ppo", env, preset="path_following")``, Section IV.A of the
    path-following paper) for ``steps`` steps on ``UnicyclePath-v0`` once with Eq. 9 and once with
    ``rotation_penalty=False`` (no R_rotation), for each of ``seeds``, then evaluate every model on
    the same ``episodes`` episodes under the full Eq. 9; ``rows`` average over the seeds and
    ``per_seed`` keeps each. Section II.A: without the penalty "there is a tendency for high
    rotational velocities, causing the robot to circle around in the same place". Pass ``steps``
    through :func:`pathrl.config.budget`. ``env_kwargs`` go to both envs (e.g.
    ``max_episode_steps``), ``agent_kwargs`` to :func:`~pathrl.rl.agents.make_agent` (e.g.
    ``n_steps``: PPO collects at least one rollout of ``n_steps``, 2048, whatever ``steps``)."""
    import gymnasium as gym

    from pathrl.envs.unicycle import UnicyclePathEnv
    from pathrl.rl.agents import make_agent
    from pathrl.rl.callbacks import progress_callbacks

    steps = check_int("steps", steps, low=1)
    seeds = [check_int(f"seeds[{k}]", s, low=0) for k, s in enumerate(seeds)]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    env_kwargs, agent_kwargs = dict(env_kwargs or {}), dict(agent_kwargs or {})
    per_seed, trajectories, paths = {}, {}, []
    for name, penalty in ROTATION_RUNS.items():
        per_seed[name] = []
        for seed in seeds:
            env = gym.make("pathrl/UnicyclePath-v0", path=path, rotation_penalty=penalty, **env_kwargs)
            model = make_agent("ppo", env, preset="path_following", seed=seed, **agent_kwargs)
            model.learn(total_timesteps=steps, callback=progress_callbacks(progress_bar))
            eval_env = UnicyclePathEnv(path=path, **env_kwargs)  # bare, with its own limit
            metrics, (traj, p) = evaluate_path_policy(model, eval_env, episodes)
            per_seed[name].append(metrics)
            if name not in trajectories:
                trajectories[name] = traj
                paths.append(p)
            env.close()
    rows = {name: {k: float(np.mean([m[k] for m in ms])) for k in ms[0]} for name, ms in per_seed.items()}
    return RotationStudy(steps, seeds, rows, per_seed, trajectories, paths, rotation_figure(rows, trajectories, paths[0]))


def rotation_figure(rows: dict, trajectories: dict, path) -> Figure:
    """Bars of mean |omega| and completion per reward, and the first evaluation episode of each."""
    fig = Figure(figsize=(12, 3.8), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3, width_ratios=(1, 1, 1.4))
    names = list(rows)
    colors = ["tab:blue", "tab:red"][: len(names)]
    short = [n.split(" (")[0] for n in names]
    ax1.bar(short, [rows[n]["mean_abs_omega"] for n in names], color=colors)
    ax1.set(ylabel="mean |omega| (rad/s)", title="rotation")
    ax2.bar(short, [rows[n]["completion"] for n in names], color=colors)
    ax2.set(ylabel="path completion", ylim=(0, 1), title="progress along the path")
    for ax in (ax1, ax2):
        ax.tick_params(axis="x", labelsize=8)
    ax3.plot(path.points[:, 0], path.points[:, 1], color="gray", lw=3, label="path")
    for n, c in zip(names, colors):
        t = trajectories[n]
        ax3.plot(t[:, 0], t[:, 1], color=c, lw=1, label=n)
        ax3.plot(t[0, 0], t[0, 1], "o", color=c)
    ax3.set(aspect="equal", xlim=(-5, 5), ylim=(-5, 5), title="first evaluation episode")
    ax3.legend(fontsize=7, loc="lower right")
    return fig
