"""Panels of notebook 03 (PPO-clip and DDPG): the clipped surrogate objective against the
probability ratio, DDPG's soft target update, and the reward curves of PPO and DDPG side by side.

Each ``*_panel`` is a thin :func:`pathrl.widgets.panel` over a plain function here that returns a
result with numbers and a matplotlib figure; the tests call the plain functions. The formulas
themselves live in :mod:`pathrl.rl.objectives`; this module only evaluates and draws them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from pathrl._checks import check_int, check_real
from pathrl.rl.objectives import ddpg_target, ppo_clip_objective, soft_update
from pathrl.widgets import panel
from pathrl.widgets.bellman_panels import show


# ----------------------------------------------------------------------------- PPO-clip, Eqs. 15-17
@dataclass
class ClipResult:
    """Eq. 16 per sample at ``epsilon`` for ``A = +advantage`` and ``A = -advantage``:
    ``values[(sign, r)]`` at the probe ratios, and where each objective stops depending on the
    ratio (``flat_above`` for A > 0, ``flat_below`` for A < 0)."""

    epsilon: float
    advantage: float
    values: dict
    flat_above: float
    flat_below: float
    figure: Figure

    def summary(self) -> str:
        return (f"epsilon = {self.epsilon:.2f}: for A > 0 the objective is flat (zero gradient) for r > "
                f"{self.flat_above:.2f}; for A < 0 for r < {self.flat_below:.2f}")


def clip_objective(epsilon: float = 0.2, advantage: float = 1.0, r_max: float = 2.0,
                   probes=(0.5, 1.0, 1.5)) -> ClipResult:
    """Eq. 16 of the path-following paper, ``min(r A, clip(r, 1 - eps, 1 + eps) A)``, against the
    ratio ``r`` of Eq. 17 for a positive and a negative advantage (the two panels of Schulman et
    al.'s Figure 1), beside the unclipped surrogate ``r A`` of Eq. 15's policy-gradient objective.

    ``epsilon`` is in [0, 1), ``advantage`` > 0 is the size of ``|A|``, ratios run over [0, ``r_max``].
    """
    eps = check_real("epsilon", epsilon, low=0.0, high=1.0, high_open=True)
    adv = check_real("advantage", advantage, low=0.0, low_open=True)
    r_max = check_real("r_max", r_max, low=1.0 + eps, low_open=True)
    r = np.linspace(0.0, r_max, 401)
    fig = Figure(figsize=(10, 3.6), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    values = {}
    for ax, sign in zip(axes, (+1, -1)):
        a = sign * adv
        obj = ppo_clip_objective(r, a, eps)
        ax.axvspan(1 - eps, 1 + eps, color="tab:blue", alpha=0.08, label=r"$[1-\epsilon, 1+\epsilon]$")
        ax.plot(r, r * a, color="0.5", ls="--", lw=1, label=r"unclipped $r A$")
        ax.plot(r, obj, color="tab:red", lw=2.2, label=r"$L^{CLIP}$ (Eq. 16)")
        flat = r > 1 + eps if sign > 0 else r < 1 - eps
        ax.plot(r[flat], obj[flat], color="k", lw=3, alpha=0.35, label="flat: no gradient")
        ax.plot([1.0], [a], "o", color="tab:red", mec="k")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(1, color="k", lw=0.5, ls=":")
        ax.set(xlabel=r"probability ratio $r_t = \pi_\theta / \pi_{\theta_{old}}$ (Eq. 17)",
               title=f"A = {a:+g}: {'raise' if sign > 0 else 'lower'} this action's probability")
        ax.legend(fontsize=7, loc="upper left" if sign > 0 else "lower left")
        for p in probes:
            values[(sign, float(p))] = float(ppo_clip_objective(p, a, eps))
    axes[0].set_ylabel(r"per-sample objective")
    return ClipResult(eps, adv, values, 1.0 + eps, 1.0 - eps, fig)


def _softmax(logits: np.ndarray) -> np.ndarray:
    e = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _clip_runs(eps: float, arm_means: np.ndarray, runs: int, iterations: int, batch: int, epochs: int, lr: float,
               noise: float, seed: int):
    """``runs`` independent PPO-clip learners on a bandit (softmax policies, vectorised over runs):
    the policies' expected reward after each update (runs, iterations + 1), the KL divergence
    KL(pi_old || pi_new) of each update (runs, iterations) and the final policies (runs, K)."""
    rng = np.random.default_rng(seed)
    k = arm_means.size
    logits, rows = np.zeros((runs, k)), np.arange(runs)[:, None]
    p = _softmax(logits)
    expected, kl = [p @ arm_means], []
    for _ in range(iterations):
        p_old = p
        a = (rng.random((runs, batch))[..., None] > np.cumsum(p_old, axis=1)[:, None, :]).sum(-1).clip(max=k - 1)
        reward = arm_means[a] + noise * rng.normal(size=(runs, batch))
        adv = reward - reward.mean(axis=1, keepdims=True)  # the batch mean as the baseline
        onehot = np.eye(k)[a]
        for _ in range(epochs):  # epochs of full-batch gradient ascent on L^CLIP (Eq. 16)
            p = _softmax(logits)
            ratio = p[rows, a] / p_old[rows, a]
            live = ~(((adv > 0) & (ratio > 1 + eps)) | ((adv < 0) & (ratio < 1 - eps)))  # not in a flat part
            grad = ((adv * ratio * live)[..., None] * (onehot - p[:, None, :])).mean(axis=1)  # d(r A)/d logits
            logits = logits + lr * grad
        p = _softmax(logits)
        expected.append(p @ arm_means)
        kl.append(np.sum(p_old * np.log(p_old / p), axis=1))
    return np.array(expected).T, np.array(kl).T, p


@dataclass
class ClipLearning:
    """What epsilon does to learning: PPO-clip against the unclipped surrogate on a noisy bandit.
    ``curves[name]`` is the mean expected reward of the policy after each update over the runs,
    ``kl[name]`` the mean KL(pi_old || pi_new) of one update, ``wrong[name]`` the share of runs whose
    final policy puts less than half its probability on the best arm."""

    epsilon: float
    arm_means: np.ndarray
    curves: dict
    kl: dict
    wrong: dict
    figure: Figure

    def summary(self) -> str:
        parts = [f"{name}: earns {self.curves[name][-1]:.3f} after {len(self.curves[name]) - 1} updates (best arm "
                 f"{self.arm_means.max():g}), KL {self.kl[name]:.4f} per update, {100 * self.wrong[name]:.0f}% of runs "
                 "end off the best arm" for name in self.curves]
        return "learning on the bandit: " + "; ".join(parts)


def clip_learning(epsilon: float = 0.2, arm_means=(1.0, 0.8, 0.0), runs: int = 60, iterations: int = 30,
                  batch: int = 16, epochs: int = 10, lr: float = 0.5, noise: float = 1.0, seed: int = 0) -> ClipLearning:
    """The consequence of Eq. 16's clip for learning: ``runs`` PPO learners (softmax policy over
    the arms of a bandit with ``arm_means`` and Gaussian reward noise ``noise``; each update samples
    ``batch`` actions, takes the batch mean as baseline and makes ``epochs`` gradient steps of size
    ``lr`` on L^CLIP, as PPO reuses a batch for several epochs) with ``epsilon``, beside the same
    learners without the clip (the surrogate r A of Eq. 15 without its KL term), on the same random
    numbers. Many epochs on one noisy batch let the unclipped surrogate move the policy far on
    noise; the clip bounds each update (Schulman et al. 2017, Section 3). Seeded."""
    eps = check_real("epsilon", epsilon, low=0.0, high=1.0, high_open=True)
    means = np.asarray(arm_means, dtype=np.float64)
    if means.ndim != 1 or means.size < 2 or not np.all(np.isfinite(means)):
        raise ValueError(f"arm_means must be at least two finite numbers, got {arm_means!r}")
    runs, iterations = check_int("runs", runs, low=1), check_int("iterations", iterations, low=1)
    batch, epochs = check_int("batch", batch, low=2), check_int("epochs", epochs, low=1)
    lr, noise = check_real("lr", lr, low=0.0, low_open=True), check_real("noise", noise, low=0.0)
    curves, kls, wrong = {}, {}, {}
    for name, e in ((f"clip, epsilon = {eps:.2f}", eps), ("no clip", np.inf)):
        expected, kl, final = _clip_runs(e, means, runs, iterations, batch, epochs, lr, noise, seed)
        curves[name], kls[name] = expected.mean(axis=0), float(kl.mean())
        wrong[name] = float(np.mean(final[:, int(np.argmax(means))] < 0.5))
        kls[name + " (per update)"] = kl.mean(axis=0)
    fig = Figure(figsize=(10, 3.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    for (name, curve), color in zip(curves.items(), ("tab:red", "0.4")):
        ax1.plot(np.arange(curve.size), curve, color=color, lw=2 if color == "tab:red" else 1.2,
                 label=f"{name} ({100 * wrong[name]:.0f}% of runs end off the best arm)")
        ax2.plot(np.arange(1, curve.size), kls[name + " (per update)"], color=color, label=name)
    ax1.axhline(means.max(), color="k", ls="--", lw=0.8, label=f"best arm ({means.max():g})")
    ax1.set(xlabel=f"updates (each: {batch} samples, {epochs} epochs)", ylabel="expected reward of the policy",
            title=f"PPO on a noisy {means.size}-armed bandit, mean of {runs} runs")
    ax1.legend(fontsize=7, loc="lower right")
    ax2.set_yscale("log")
    ax2.set(xlabel="update", ylabel=r"KL($\pi_{old}$ || $\pi_{new}$)", title="how far one update moves the policy")
    ax2.legend(fontsize=7)
    kls = {k: v for k, v in kls.items() if not k.endswith("(per update)")}
    return ClipLearning(eps, means, curves, kls, wrong, fig)


def clip_panel(epsilon: float = 0.2):
    """An epsilon slider over :func:`clip_objective` (the objective's shape) and its consequence,
    :func:`clip_learning` (how a PPO learner does with that epsilon, against no clip)."""
    import ipywidgets as w

    def update(epsilon):
        show(clip_objective(epsilon))
        show(clip_learning(epsilon))

    slider = w.FloatSlider(value=epsilon, min=0.0, max=0.6, step=0.01, readout_format=".2f",
                           continuous_update=False, description="epsilon")
    return panel(update, epsilon=slider)


# ----------------------------------------------------------------------------- DDPG's soft update
def online_trace(steps: int, period: int = 200) -> np.ndarray:
    """A stand-in for one online (learned) network parameter over ``steps`` gradient steps: a level
    that jumps every ``period`` steps, plus a fast wiggle. Deterministic, so the figures repeat."""
    steps = check_int("steps", steps, low=1)
    period = check_int("period", period, low=1)
    t = np.arange(steps)
    level = np.where((t // period) % 2 == 0, 1.0, -0.5)
    return level + 0.15 * np.sin(2 * np.pi * t / 17.0)


@dataclass
class SoftUpdateResult:
    """The target parameter after soft updates at ``tau`` (Lillicrap et al., 2016, Algorithm 1)
    following :func:`online_trace`; ``lag_63``/``lag_95``: steps for the target to cover 63% /
    95% of a jump of the online parameter, ``ln(1 - f) / ln(1 - tau)``."""

    tau: float
    online: np.ndarray
    target: np.ndarray
    lag_63: float
    lag_95: float
    figure: Figure

    def summary(self) -> str:
        return (f"tau = {self.tau:g}: the target covers 63% of a jump in {self.lag_63:.0f} steps "
                f"(about 1/tau) and 95% in {self.lag_95:.0f}")


def soft_update_plot(tau: float = 0.005, steps: int = 800, period: int = 200) -> SoftUpdateResult:
    """Run ``theta' <- tau theta + (1 - tau) theta'`` (:func:`pathrl.rl.objectives.soft_update`)
    once per step on a parameter that jumps every ``period`` steps, and draw both. ``tau`` in (0, 1]."""
    tau = check_real("tau", tau, low=0.0, high=1.0, low_open=True)
    online = online_trace(steps, period)
    target = np.empty_like(online)
    theta_t = online[0]
    for k, theta in enumerate(online):
        theta_t = float(soft_update(theta_t, theta, tau))
        target[k] = theta_t

    def lag(f):
        return 1.0 if tau == 1.0 else math.log(1.0 - f) / math.log(1.0 - tau)

    fig = Figure(figsize=(8, 3.2), layout="constrained")
    ax = fig.subplots()
    ax.plot(online, color="0.6", lw=1, label=r"online parameter $\theta$ (updated by gradient steps)")
    ax.plot(target, color="tab:red", lw=2, label=rf"target $\theta'$, soft update $\tau$ = {tau:g}")
    ax.set(xlabel="gradient step", ylabel="parameter value",
           title=r"DDPG's target network: $\theta' \leftarrow \tau\theta + (1-\tau)\theta'$")
    ax.set_ylim(-0.9, 1.75)
    ax.legend(fontsize=8, loc="upper center", ncols=2)
    return SoftUpdateResult(tau, online, target, lag(0.63), lag(0.95), fig)


# ----------------------------------------------------------------------------- DDPG's update on real data
@dataclass
class DDPGUpdate:
    """One DDPG update's quantities on a replay batch of an SB3 DDPG ``model``: the critic's
    ``q = Q(s, a)``, its targets ``y`` (:func:`pathrl.rl.objectives.ddpg_target`), the actor's
    objective ``mean Q(s, mu(s))``, and the largest difference between
    :func:`pathrl.rl.objectives.soft_update` and SB3's own ``polyak_update`` over the critic's
    parameters."""

    q: np.ndarray
    y: np.ndarray
    terminated: np.ndarray
    actor_objective: float
    soft_update_gap: float
    tau: float

    @property
    def critic_loss(self) -> float:
        """The critic's regression loss ``mean (Q(s, a) - y)^2``."""
        return float(np.mean((self.q - self.y) ** 2))

    def summary(self) -> str:
        return (f"batch of {len(self.y)}: mean Q(s,a) = {self.q.mean():.2f}, mean target y = {self.y.mean():.2f}, "
                f"critic loss {self.critic_loss:.3f}, actor objective mean Q(s,mu(s)) = {self.actor_objective:.2f}, "
                f"{int(self.terminated.sum())} terminated; soft update (tau = {self.tau:g}) vs SB3's polyak_update: "
                f"max difference {self.soft_update_gap:.1e}")


def ddpg_update_on_replay(model, rng: np.random.Generator, batch_size: int = 64) -> DDPGUpdate:
    """The quantities of one DDPG update (Lillicrap et al., 2016, Algorithm 1) on ``batch_size``
    transitions drawn with ``rng`` from the replay buffer of a trained SB3 DDPG ``model``.

    A transition that ended at the time limit is not terminated (SB3 stores ``timeouts``), so it
    keeps its bootstrap. Nothing in ``model`` changes: the soft update is applied to copies.
    """
    import torch
    from stable_baselines3.common.utils import polyak_update

    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    batch_size = check_int("batch_size", batch_size, low=1)
    buf = model.replay_buffer
    n = buf.buffer_size if buf.full else buf.pos
    if n == 0:
        raise ValueError("the model's replay buffer is empty: train it (model.learn) first")
    i = rng.integers(0, n, size=batch_size)
    obs, act, nxt = buf.observations[i, 0], buf.actions[i, 0], buf.next_observations[i, 0]
    reward = buf.rewards[i, 0].astype(np.float64)
    terminated = (buf.dones[i, 0] * (1 - buf.timeouts[i, 0])).astype(bool)

    def t(a):
        return torch.as_tensor(a, dtype=torch.float32)

    with torch.no_grad():
        next_q = model.critic_target(t(nxt), model.actor_target(t(nxt)))[0].numpy().ravel()
        q = model.critic(t(obs), t(act))[0].numpy().ravel()
        actor_objective = float(model.critic.q1_forward(t(obs), model.actor(t(obs))).mean())
        online = [p.detach().clone() for p in model.critic.parameters()]
        target = [p.detach().clone() for p in model.critic_target.parameters()]
        ours = soft_update([p.numpy() for p in target], [p.numpy() for p in online], model.tau)
        polyak_update(online, target, model.tau)  # SB3's update, in place on the copies
    gap = max(float(np.max(np.abs(a - b.numpy()))) for a, b in zip(ours, target))
    y = ddpg_target(reward, next_q, terminated, model.gamma)
    return DDPGUpdate(q.astype(np.float64), y, terminated, actor_objective, gap, float(model.tau))


# ----------------------------------------------------------------------------- reward curves
def reward_curves_figure(panels: dict, warmup_epochs: int | None = None, lookahead: float | None = None,
                         title: str = "average reward per step of the episodes in each epoch",
                         ncols: int | None = None) -> Figure:
    """Fig. 3 of the path-following paper, one panel per entry of ``panels``
    (``{panel title: {label: array (n_seeds, n_epochs)}}``) in ``ncols`` columns (default: one
    row), with a shared y axis, drawn by :func:`pathrl.analysis.path_metrics.plot_reward_curves`
    (with the ``10 + pi`` peak). Epochs in which no episode ended are NaN: gaps in a curve, with
    each epoch's mean as a dot."""
    from pathrl.analysis.path_metrics import plot_reward_curves

    if not isinstance(panels, dict) or not panels:
        raise ValueError("panels must be a non-empty dict {title: {label: curves}}")
    ncols = len(panels) if ncols is None else check_int("ncols", ncols, low=1)
    nrows = -(-len(panels) // ncols)
    fig = Figure(figsize=(5.5 * ncols, 4.0 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharey=True, squeeze=False).ravel()
    for ax, (name, curves) in zip(axes, panels.items()):
        plot_reward_curves(curves, warmup_epochs, lookahead, ax=ax, title=name)  # NaN epochs: gaps
        for line in ax.get_lines():  # dots too, so that an epoch between two gaps still shows
            if not line.get_label().startswith("_"):
                line.set(marker="o", ms=2.5)
    for k, ax in enumerate(axes):
        if k % ncols:
            ax.set_ylabel("")
        ax.set_visible(k < len(panels))
    fig.suptitle(title, fontsize=10)
    return fig


def metrics_markdown(results: dict, configs) -> str:
    """The evaluation metrics of ``results`` (``{name: job result}`` of
    :mod:`pathrl.experiments.path_following`, training runs and classical trackers) for
    ``configs``, as two markdown tables, random polylines and the star path (mean +- std over
    seeds), by :func:`~pathrl.experiments.path_following.metrics_rows`."""
    from pathrl.experiments.path_following import markdown_table, metrics_rows

    rows = metrics_rows(results, configs)
    if not rows:
        raise ValueError("results hold no run of these configs")
    parts = []
    for kind, what in (("random", "Random polylines"), ("star", "The star path")):
        parts.append(f"**{what}** (evaluation, deterministic policies)\n\n"
                     + markdown_table([r for r in rows if r["paths"] == kind]))
    return "\n\n".join(parts)


@dataclass
class LiveRuns:
    """Short live runs of :func:`pathrl.experiments.path_following.train_run` (``runs``: ``{algo:
    result}``) with the paper's curriculum, and their Figure-3 curves (``figure``)."""

    runs: dict
    figure: Figure

    def summary(self) -> str:
        return "\n".join(
            f"{algo.upper()}: {r['train_steps']} steps, {r['ms_per_step']:.1f} ms of CPU per step; evaluation: "
            f"path covered {r['metrics_random']['completion']:.2f} (random), {r['metrics_star']['completion']:.2f} (star)"
            for algo, r in self.runs.items())


def live_runs(live: dict, algos=("ppo", "ddpg"), seed: int = 0, progress: bool = True) -> LiveRuns:
    """Train each of ``algos`` on ``UnicyclePath-v0`` with the curriculum for the budget ``live``
    (:func:`~pathrl.experiments.path_following.train_run`'s keyword arguments: ``steps_per_epoch``,
    ``epochs``, ...) and draw their epoch reward curves side by side (:func:`reward_curves_figure`)."""
    from pathrl.experiments import path_following as pf

    if not isinstance(live, dict) or "steps_per_epoch" not in live or "epochs" not in live:
        raise ValueError("live must be a dict of train_run's budget, with steps_per_epoch and epochs")
    runs = {algo: pf.train_run(algo, "path", curriculum=True, seed=seed, progress=progress, **live) for algo in algos}
    fig = reward_curves_figure({algo.upper(): {f"curriculum, seed {seed}": r["epoch_reward_per_step"][None]}
                                for algo, r in runs.items()},
                               warmup_epochs=live.get("warmup_epochs", pf.WARMUP_EPOCHS), lookahead=pf.ENV_KWARGS["lookahead"],
                               title=f"live run: {live['epochs']} epochs of {live['steps_per_epoch']} steps")
    return LiveRuns(runs, fig)


@dataclass
class CommittedRuns:
    """The committed full runs of the path-following reproduction (``runs``: ``{config: [result, ...]}``,
    :func:`pathrl.experiments.saved_runs.find_configs`), their curves (``figure``: training episodes and
    the deterministic policy, per configuration) and their evaluation tables (``metrics``, markdown);
    ``figure`` and ``metrics`` are None when nothing is committed."""

    runs: dict
    figure: Figure | None
    metrics: str | None

    def summary(self) -> str:
        return "committed: " + ("; ".join(f"{c.label}: {len(rs)} seeds of {rs[0]['train_steps']} steps"
                                          for c, rs in self.runs.items())
                                or "nothing yet (run `pathrl reproduce path-following`)")


def committed_runs(configs, folder=None) -> CommittedRuns:
    """The committed runs of ``configs`` (:class:`pathrl.experiments.path_following.Config`) in
    ``folder`` (default: the committed results), drawn as the paper's Figure 3 (loaded, not retrained)."""
    from pathrl.experiments import path_following as pf
    from pathrl.experiments import saved_runs

    full = saved_runs.find_configs(configs, folder)
    if not full:
        return CommittedRuns(full, None, None)
    curves = {c.label: {"training episodes": np.stack([r["epoch_reward_per_step"] for r in rs]),
                        "deterministic policy": np.stack([r["epoch_det_reward_per_step"] for r in rs])}
              for c, rs in full.items()}
    fig = reward_curves_figure(curves, warmup_epochs=pf.WARMUP_EPOCHS, lookahead=pf.ENV_KWARGS["lookahead"],
                               title="committed full runs (results/path_following)")
    return CommittedRuns(full, fig, metrics_markdown(saved_runs.results_of(full, ["path"]), list(full)))


# ----------------------------------------------------------------------------- the exit trap, measured
def warmup_exits(runs, warmup_fraction: float = 15 / 40) -> dict:
    """How the warm-up episodes of committed path-following runs ended (``epoch_left_field`` and
    ``epoch_n_episodes`` of :func:`pathrl.experiments.path_following.train_run`): the share of all
    training episodes of the first ``warmup_fraction`` of the epochs (15 of 40, or 75 of 200 for the
    5x runs) that ended by leaving the field, pooled over ``runs``; the mean share of deterministic
    evaluation episodes that did; and the training reward per step over those epochs."""
    warmup_fraction = check_real("warmup_fraction", warmup_fraction, low=0.0, high=1.0, low_open=True)
    if not runs:
        raise ValueError("runs must hold at least one run")
    left = episodes = 0.0
    det, reward = [], []
    for r in runs:
        frac = np.asarray(r["epoch_left_field"], dtype=np.float64)
        n_ep = np.asarray(r["epoch_n_episodes"], dtype=np.float64)
        n = max(1, int(round(len(frac) * warmup_fraction)))
        ok = np.isfinite(frac[:n])
        left += float(np.sum(frac[:n][ok] * n_ep[:n][ok]))
        episodes += float(np.sum(n_ep[:n][ok]))
        det.append(np.nanmean(np.asarray(r["epoch_det_left_field"], dtype=np.float64)[:n]))
        reward.append(np.nanmean(np.asarray(r["epoch_reward_per_step"], dtype=np.float64)[:n]))
    return {"left_field": left / episodes if episodes else float("nan"), "episodes": int(episodes),
            "det_left_field": float(np.mean(det)), "reward_per_step": float(np.mean(reward)), "seeds": len(runs)}


def exits_markdown(full: dict) -> str:
    """:func:`warmup_exits` of each configuration of ``full`` (``{Config: runs}``) as a markdown table."""
    lines = ["| configuration | seeds | warm-up training episodes | left the field | deterministic episodes that left | "
             "training reward per step |", "|---|---|---|---|---|---|"]
    for c, rs in full.items():
        e = warmup_exits(rs)
        lines.append(f"| {c.label} | {e['seeds']} | {e['episodes']} | {100 * e['left_field']:.0f}% | "
                     f"{100 * e['det_left_field']:.0f}% | {e['reward_per_step']:.2f} |")
    return "\n".join(lines)


#: The exit rules of issue 17's ablation, by the tag in its job names, and what each does.
EXIT_RULES = {"terminate": "leaving ends the episode, no penalty (the earlier rule)",
              "penalty": "leaving ends it with -(10 + pi)/(1 - gamma)", "clamp": "the robot is held at the edge"}


def exit_trap_runs(folder=None, gamma_tag: str = "g99") -> dict:
    """The committed runs of the path-following ``exit_trap`` ablation (PPO, Spinning Up settings,
    the line at the field's edge) at one discount (``gamma_tag``, ``"g99"`` for 0.99), by exit rule:
    ``{rule: [runs]}`` for the rules that have finished runs."""
    from pathlib import Path

    from pathrl.experiments.runner import load_result
    from pathrl.resources import results_dir

    folder = Path(results_dir("path-following/ablations/exit_trap") if folder is None else folder)
    runs: dict = {}
    for rule in EXIT_RULES:
        for path in sorted(folder.glob(f"ppo-su-{rule}-{gamma_tag}-line_edge-*.json")):
            r = load_result(folder, path.stem)
            if r is not None:
                runs.setdefault(rule, []).append(r)
    return runs


@dataclass
class ExitRuleCurves:
    """One exit rule's committed warm-up curves: the share of episodes ending by leaving and the
    training reward per step, per epoch, one row per seed."""

    rule: str
    left_field: np.ndarray
    reward_per_step: np.ndarray
    figure: Figure

    def summary(self) -> str:
        n = len(self.left_field)
        return (f"on_leave={self.rule!r} ({EXIT_RULES[self.rule]}), {n} seed{'s' * (n != 1)}: episodes ending by "
                f"leaving {100 * np.nanmean(self.left_field[:, 0]):.0f}% in the first epoch, "
                f"{100 * np.nanmean(self.left_field[:, -1]):.0f}% in the last; training reward per step "
                f"{np.nanmean(self.reward_per_step[:, -1]):.2f} in the last epoch" + (" (one seed: a lead, not a result)" if n == 1 else ""))


def exit_rule_curves(rule: str, runs: dict) -> ExitRuleCurves:
    """The warm-up curves of ``rule`` from :func:`exit_trap_runs`' ``runs``, with the earlier rule
    (terminate) drawn beside it for comparison."""
    if rule not in runs:
        raise ValueError(f"rule must be one of the exit rules with committed runs, {sorted(runs)}, got {rule!r}")

    def stack(rs, key):
        return np.stack([np.asarray(r[key], dtype=np.float64) for r in rs])

    fig = Figure(figsize=(10, 3.2), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    shown = [(rule, "tab:red", 2.0)]
    if rule != "terminate" and "terminate" in runs:
        shown.insert(0, ("terminate", "0.6", 1.0))
    for name, color, lw in shown:
        left, reward = stack(runs[name], "epoch_left_field"), stack(runs[name], "epoch_reward_per_step")
        epochs = np.arange(1, left.shape[1] + 1)
        ax1.plot(epochs, np.nanmean(left, axis=0), color=color, lw=lw, label=f"on_leave={name!r}")
        ax2.plot(epochs, np.nanmean(reward, axis=0), color=color, lw=lw, label=f"on_leave={name!r}")
    ax1.set(xlabel="warm-up epoch (4000 steps)", ylabel="episodes ending by leaving", ylim=(-0.03, 1.03),
            title="how the episodes end")
    ax2.axhline(0.0, color="k", lw=0.6)
    ax2.set(xlabel="warm-up epoch (4000 steps)", ylabel="training reward per step", title="what PPO earns")
    for ax in (ax1, ax2):
        ax.legend(fontsize=8)
    return ExitRuleCurves(rule, stack(runs[rule], "epoch_left_field"), stack(runs[rule], "epoch_reward_per_step"), fig)


def exit_rule_panel(runs: dict | None = None):
    """A toggle over the exit rules with committed runs (:func:`exit_trap_runs`), showing
    :func:`exit_rule_curves`: the runs are precomputed, nothing is trained."""
    import ipywidgets as w

    runs = exit_trap_runs() if runs is None else runs
    if not runs:
        raise ValueError("no committed exit_trap runs: run `pathrl reproduce path-following --ablation exit_trap`")
    return panel(lambda rule: show(exit_rule_curves(rule, runs)),
                 rule=w.ToggleButtons(options=list(runs), value="penalty" if "penalty" in runs else list(runs)[0],
                                      description="on_leave"))


# ----------------------------------------------------------------------------- GAE's lambda, on a random walk
def random_walk_episode(rng: np.random.Generator, n_states: int = 19):
    """One episode of Sutton & Barto's random walk (Example 6.2; Figure 7.2 uses 19 states) under the
    uniform policy: from the middle state, left or right with probability 1/2 each; leaving on the
    right pays +1 and leaving on the left -1, and both *terminate*. Returns ``(states, rewards)``."""
    s, states, rewards = n_states // 2, [], []
    while 0 <= s < n_states:
        states.append(s)
        s += 1 if rng.random() < 0.5 else -1
        rewards.append(1.0 if s == n_states else (-1.0 if s < 0 else 0.0))
    return np.array(states), np.array(rewards)


@dataclass
class GAEStudy:
    """GAE's advantage error against ``lams`` on the random walk, for a critic that has learned only
    ``critic_scale`` of the true values: ``bias`` and ``std`` (root mean over states of the squared
    mean error and of the error variance) and their total ``rms``; ``lam`` is the one marked."""

    lam: float
    critic_scale: float
    lams: np.ndarray
    bias: np.ndarray
    std: np.ndarray
    rms: np.ndarray
    figure: Figure

    @property
    def best_lam(self) -> float:
        return float(self.lams[int(np.argmin(self.rms))])

    def summary(self) -> str:
        k = int(np.argmin(np.abs(self.lams - self.lam)))
        return (f"critic at {self.critic_scale:g} x the true values, lambda = {self.lams[k]:.2f}: advantage error "
                f"{self.rms[k]:.3f} (bias {self.bias[k]:.3f}, noise {self.std[k]:.3f}); the smallest error is at "
                f"lambda = {self.best_lam:.2f}")


def gae_study(lam: float = 0.95, critic_scale: float = 0.5, episodes: int = 300, n_states: int = 9,
              seed: int = 0, lams=None) -> GAEStudy:
    """How far GAE's advantages (:func:`pathrl.rl.advantages.gae`, gamma = 1) are from what they
    estimate on the random walk (:func:`random_walk_episode`), ``Q(s, a) - V_hat(s)`` (the baseline
    ``V_hat`` does not bias the policy gradient, so it is subtracted on both sides), when the critic
    ``V_hat`` is ``critic_scale`` times the true ``V_pi(s) = 2(s + 1)/(n + 1) - 1`` (1 is a perfect
    critic, 0 an untrained one). Over ``episodes`` seeded episodes, per state and action: the bias
    (mean error) and the noise (standard deviation) of the estimate, for each of ``lams``."""
    from pathrl.rl.advantages import gae

    lam = check_real("lam", lam, low=0.0, high=1.0)
    scale = check_real("critic_scale", critic_scale, low=0.0, high=2.0)
    episodes = check_int("episodes", episodes, low=2)
    n = check_int("n_states", n_states, low=3)
    lams = np.union1d(np.linspace(0.0, 1.0, 11), [lam]) if lams is None else np.asarray(lams, dtype=np.float64)
    rng = np.random.default_rng(seed)
    true_v = 2.0 * (np.arange(n) + 1) / (n + 1) - 1.0
    runs = [random_walk_episode(rng, n) for _ in range(episodes)]
    bias, std = np.zeros(lams.size), np.zeros(lams.size)
    for i, la in enumerate(lams):
        errors: dict = {}
        for states, rewards in runs:
            T = len(states)
            term = np.zeros(T, dtype=bool)
            term[-1] = True
            adv, _ = gae(rewards, scale * true_v[states], term, np.zeros(T, dtype=bool), 0.0, 1.0, float(la))
            nxt = np.append(true_v[states[1:]], 0.0)
            err = adv - (rewards + nxt - scale * true_v[states])  # against Q(s, a) minus the same baseline
            for s, a, e in zip(states, np.sign(np.append(np.diff(states), rewards[-1])), err):
                errors.setdefault((int(s), int(a)), []).append(e)
        groups = [np.array(v) for v in errors.values() if len(v) > 1]
        bias[i] = np.sqrt(np.mean([g.mean() ** 2 for g in groups]))
        std[i] = np.sqrt(np.mean([g.var() for g in groups]))
    rms = np.sqrt(bias**2 + std**2)
    fig = Figure(figsize=(7.5, 3.4), layout="constrained")
    ax = fig.subplots()
    ax.plot(lams, bias, label="bias (from the critic's error)")
    ax.plot(lams, std, label="noise (from the sampled future)")
    ax.plot(lams, rms, "k", lw=2, label="total error")
    ax.axvline(lam, color="k", ls="--", lw=0.8)
    ax.set(xlabel=r"GAE's $\lambda$", ylabel="error of the advantage estimate",
           title=f"random walk, critic = {scale:g} x true values, {episodes} episodes")
    ax.legend(fontsize=8)
    return GAEStudy(lam, scale, lams, bias, std, rms, fig)


def gae_panel(lam: float = 0.95, critic_scale: float = 0.5):
    """Sliders for lambda and the critic's quality over :func:`gae_study`."""
    import ipywidgets as w

    return panel(lambda lam, critic_scale: show(gae_study(lam, critic_scale)),
                 lam=w.FloatSlider(value=lam, min=0.0, max=1.0, step=0.05, continuous_update=False, description="lambda"),
                 critic_scale=w.FloatSlider(value=critic_scale, min=0.0, max=1.0, step=0.1, continuous_update=False,
                                            description="critic"))


# ----------------------------------------------------------------------------- what tau costs: a learning curve
@dataclass
class TargetNetworkStudy:
    """Q-iteration with a soft-updated target table on notebook 01's coarse double integrator: the
    exact value at (0, 0) of the greedy policy after each of ``updates``, for ``tau`` and for
    ``tau = 1`` (no target network), and the updates each needs to come within 1% of ``V*(0, 0)``."""

    tau: float
    updates: np.ndarray
    values: np.ndarray
    values_no_target: np.ndarray
    v_star: float
    to_optimal: int | None
    to_optimal_no_target: int | None
    figure: Figure

    def summary(self) -> str:
        def when(k):
            return f"after {k} updates" if k is not None else f"not within {self.updates[-1]} updates"
        return (f"tau = {self.tau:g}: the greedy policy is within 1% of V*(0, 0) = {self.v_star:.2f} {when(self.to_optimal)}; "
                f"without a target network (tau = 1) {when(self.to_optimal_no_target)}")


def _target_curve(mdp, tau, gamma, alpha, updates, marks, v_star):
    from pathrl import td

    q = np.zeros((mdp.n_actions, mdp.n_states))
    q_target = q.copy()
    values, first = [], None
    for k in range(1, updates + 1):
        q += alpha * (mdp.q_values(q_target.max(axis=0), gamma) - q)  # regress Q on the target's backup
        q_target = tau * q + (1.0 - tau) * q_target  # the soft update of DDPG and SAC
        if k in marks:
            values.append(td.exact_value(mdp, q.argmax(axis=0), gamma))
            if first is None and values[-1] >= 0.99 * v_star:
                first = k
    return np.array(values), first


def target_network_study(tau: float = 0.005, gamma: float = 0.97, alpha: float = 0.5, updates: int = 3000,
                         points: int = 40, mdp=None) -> TargetNetworkStudy:
    """What a slow target costs in learning speed. Each update moves ``Q`` a step ``alpha`` towards
    ``R + gamma max_a Q_target(s', a)`` (expected, over every state at once) and then soft-updates
    ``Q_target <- tau Q + (1 - tau) Q_target``. In a table nothing can diverge, so the target network
    only slows learning down; with a neural network, which generalises from one state to others, the
    slowly moving target is what keeps the regression stable (Lillicrap et al., 2016, Section 3)."""
    from pathrl import bellman

    tau = check_real("tau", tau, low=0.0, high=1.0, low_open=True)
    updates = check_int("updates", updates, low=1)
    mdp = bellman.discretise(41, 21, 3) if mdp is None else mdp
    marks = set(np.unique(np.geomspace(1, updates, check_int("points", points, low=2)).round().astype(int)).tolist())
    v_star = float(mdp.interpolate(bellman.value_iteration(mdp, gamma).values, (0.0, 0.0)))
    vals, first = _target_curve(mdp, tau, gamma, alpha, updates, marks, v_star)
    vals1, first1 = _target_curve(mdp, 1.0, gamma, alpha, updates, marks, v_star)
    ks = np.array(sorted(marks))
    fig = Figure(figsize=(7.5, 3.4), layout="constrained")
    ax = fig.subplots()
    ax.plot(ks, vals1, color="0.5", label=r"no target network ($\tau$ = 1)")
    ax.plot(ks, vals, color="tab:red", lw=2, label=rf"soft target, $\tau$ = {tau:g}")
    ax.axhline(v_star, color="k", ls="--", lw=1, label=f"V*(0, 0) = {v_star:.2f}")
    ax.set_xscale("log")
    ax.set(xlabel="updates", ylabel="value at (0, 0) of the greedy policy",
           title=rf"learning with a target network ($\gamma$ = {gamma:g}, $\alpha$ = {alpha:g})")
    ax.legend(fontsize=8, loc="upper left")
    return TargetNetworkStudy(tau, ks, vals, vals1, v_star, first, first1, fig)


def target_network_panel(tau: float = 0.005):
    """A log-scale tau slider over :func:`target_network_study` (the learning curve) and
    :func:`soft_update_plot` (how the target trails)."""
    import ipywidgets as w

    def update(tau):
        show(target_network_study(tau))
        show(soft_update_plot(tau))

    slider = w.FloatLogSlider(value=tau, base=10, min=-3, max=0, step=0.25, readout_format=".4f",
                              continuous_update=False, description="tau")
    return panel(update, tau=slider)
