# Source of notebooks/03_ppo_ddpg.ipynb; build with `.venv/bin/python scripts/build_notebooks.py 03_ppo_ddpg`.

# %% [markdown]
# # 03 · PPO-clip and DDPG on the path-following robot
#
# **What this notebook teaches.** The two deep-RL algorithms of the path-following paper, each from its
# update rule, and what they rest on: the policy-gradient theorem, advantages and generalized advantage estimation
# (GAE), with the difference between an episode that *terminates* and one cut by a time limit. PPO (Proximal Policy Optimisation) improves a *stochastic* policy but clips the probability ratio,
# so that one update cannot move the policy far: we plot its clipped objective $L^{CLIP}$ against the ratio, for
# a good and a bad action, and move $\epsilon$. DDPG (Deep Deterministic Policy Gradient) learns a
# *deterministic* actor with a critic, off-policy from a replay buffer, and keeps slowly moving target networks:
# we compute its critic targets and soft update on a real replay batch and check them against
# Stable-Baselines3 (SB3). Then both are trained on `UnicyclePath-v0` and their reward curves put side by side,
# as in the paper's Figure 3.
#
# **Paper sections.** *Reinforcement Learning for Path Following*, Section I.C (policy gradients, Eqs. 7-8),
# Section III.A (DDPG), Section III.B (PPO, Eqs. 15-17), Section IV.A-B (the networks, Figure 3). The original
# papers: Schulman et al. 2017, *Proximal Policy Optimization Algorithms* (Eq. 7 and Figure 1), Schulman et al.
# 2016, *High-Dimensional Continuous Control Using Generalized Advantage Estimation* (Eqs. 1-16), and Lillicrap
# et al. 2016, *Continuous control with deep reinforcement learning* (Algorithm 1).
#
# **References.** The PPS paper: J. J. Hollenstein, E. Renaudo, M. Saveriano and J. Piater (University of
# Innsbruck), *How does explicit exploration influence Deep Reinforcement Learning?*; its extended version is
# *Improving the Exploration of Deep Reinforcement Learning in Continuous Domains using Planning for Policy
# Search* (Hollenstein et al., preprint, 2020). The path-following paper: *Reinforcement Learning for Path
# Following*, a report by Juraj, Kwot Sin and Wilson (first names only, in its acknowledgements). Neither copy
# names a venue or an identifier: find them by title. The README's References section says more.

# %% tags=["parameters"]
%matplotlib inline
import numpy as np
from IPython.display import Markdown, display
from pathrl.analysis.figures import save_figure
from pathrl.config import budget, mode_label
from pathrl.experiments import path_following as pf
from pathrl.experiments import path_following_ablations as ab
from pathrl.rl import objectives
from pathrl.rl.advantages import gae
from pathrl.widgets import ppo_panels as pp

# the budgets (papermill's `parameters` cell: `papermill -p NAME VALUE`); PATHRL_QUICK=1 gives the tests' budget
ddpg_steps = budget(2000, 500)  # DDPG's steps before one update is inspected
live = dict(steps_per_epoch=budget(400, 100), epochs=budget(25, 25), warmup_epochs=pf.WARMUP_EPOCHS,
            n_eval_random=budget(5, 3), n_eval_star=budget(2, 2), n_epoch_eval=1,
            epoch_eval_steps=budget(None, 100), ppo_n_steps=budget(None, 256))  # the live run (quick: shorter evaluations and rollouts)
print(mode_label())

# %% [markdown]
# ## 1. The policy-gradient theorem, advantages and GAE
#
# The path-following paper writes the objective of a parameterised policy as $G(\theta) = \sum_s d_{\pi_\theta}(s) V_{\pi_\theta}(s)$
# (Eq. 7), with $V_\pi = \sum_a \pi(a|s,\theta) Q_\pi(s,a)$ (Eq. 8). Its gradient does not need the gradient of the state
# distribution $d_\pi$: the **policy-gradient theorem** (Sutton & Barto, Eq. 13.5; Schulman et al. 2016, Eq. 1) gives
#
# $$\nabla_\theta G(\theta) = \mathbb{E}_{\pi_\theta}\Big[\sum_t \nabla_\theta \log \pi_\theta(a_t \mid s_t)\; \Psi_t\Big],$$
#
# where $\Psi_t$ can be the return $G_t$ from step $t$ (REINFORCE), $G_t - b(s_t)$ for any baseline $b$, or the **advantage**
# $A_\pi(s_t, a_t) = Q_\pi(s_t, a_t) - V_\pi(s_t)$: how much better $a_t$ was than the policy's average. A baseline changes
# nothing in expectation, since $\mathbb{E}_{a \sim \pi}[\nabla_\theta \log \pi_\theta(a|s)] = \nabla_\theta \sum_a \pi_\theta(a|s) = 0$, but it
# removes most of the noise. PPO's surrogate $r_t(\theta)\hat A_t$ (below) has exactly this gradient at $\theta = \theta_{old}$.
#
# A critic $V$ estimates the advantage. The one-step TD residual $\delta_t = r_t + \gamma V(s_{t+1}) - V(s_t)$ is cheap and
# quiet but wrong wherever $V$ is wrong; the return $G_t - V(s_t)$ is unbiased but noisy. **GAE** (Schulman et al. 2016, Eq. 16)
# mixes them with a weight $\lambda$:
#
# $$\hat A_t = \sum_{l \ge 0} (\gamma\lambda)^l\, \delta_{t+l}, \qquad \text{computed backwards as } \hat A_t = \delta_t + \gamma\lambda\,\hat A_{t+1},$$
#
# $\lambda = 0$ giving $\delta_t$ and $\lambda = 1$ giving $G_t - V(s_t)$; SB3's PPO uses $\lambda = 0.95$. An episode can end in two
# ways, and they need different targets. If it **terminates** (the task is over: the robot left the field), there is no future:
# $\delta_t = r_t - V(s_t)$. If it is **truncated** by a time limit (the robot could have gone on), the future is still worth
# $V(s_{t+1})$, so $\delta_t$ bootstraps from it. In both cases the sum stops there. One episode of the path-following robot, earning
# 10 per step for its 400-step limit, with a critic that has learned the value of going on for ever, $10/(1-\gamma) = 1000$:

# %%
# NBVAL_CHECK_OUTPUT
steps = 400
rewards, values = np.full(steps, 10.0), np.full(steps, 1000.0)
end = np.arange(steps) == steps - 1
for label, terminated, truncated in (("truncated (correct)", np.zeros(steps, bool), end),
                                     ("counted as terminated", end, np.zeros(steps, bool))):
    adv, ret = gae(rewards, values, terminated, truncated, last_value=1000.0, gamma=0.99, lam=0.95)
    print(f"{label:22}: A_0 = {adv[0]:8.2f}, A_380 = {adv[380]:8.2f}, A_399 = {adv[399]:8.2f}; critic target at 399: {ret[399]:7.1f}")

# %% [markdown]
# Counted as terminated, the time limit tells the critic that the last state is worth 10 instead of 1000, and the advantages of
# the last few dozen actions turn strongly negative for nothing the actions did: they decay back by $(\gamma\lambda)^k$. Gymnasium
# reports the two cases apart (`terminated`, `truncated`), and SB3's PPO bootstraps a truncated episode from its last observation
# (`TimeLimit.truncated`). How $\lambda$ trades the critic's error against the noise of the sampled future, on Sutton & Barto's random
# walk with a critic that has learned only part of the true values (move both sliders: with a perfect critic $\lambda = 0$ is best,
# with a poor one a large $\lambda$ is):

# %%
study = pp.gae_study(lam=0.95, critic_scale=0.5)
print(study.summary())
save_figure(study.figure, "03_gae_lambda")
display(study.figure)
pp.gae_panel(lam=0.95, critic_scale=0.5)

# %% [markdown]
# ## 2. From the trust region to the clipped objective (Eqs. 15-17)
#
# A policy-gradient method raises the probability of actions with a positive advantage $\hat A_t$ (better than
# the policy's average) and lowers it for a negative one. Written with the probability ratio between the new
# policy $\pi_\theta$ and the policy $\pi_{\theta_{old}}$ that collected the data,
#
# $$r_t(\theta) = \frac{\pi_\theta(a_t \mid s_t)}{\pi_{\theta_{old}}(a_t \mid s_t)} \qquad (17)$$
#
# TRPO maximises the surrogate $r_t \hat A_t$ with a penalty on how far the new policy moves:
#
# $$\max_\theta\ \hat{\mathbb{E}}_t\left[r_t(\theta)\,\hat A_t - \beta\, \mathrm{KL}[\pi_{\theta_{old}}(\cdot|s_t), \pi_\theta(\cdot|s_t)]\right] \qquad (15)$$
#
# PPO-clip drops the KL term and instead removes the incentive to push $r_t$ out of $[1-\epsilon, 1+\epsilon]$:
#
# $$L^{CLIP}(\theta) = \hat{\mathbb{E}}_t\left[\min\big(r_t(\theta)\hat A_t,\ \mathrm{clip}(r_t(\theta), 1-\epsilon, 1+\epsilon)\,\hat A_t\big)\right] \qquad (16)$$
#
# with $\epsilon = 0.2$ in the paper (and SB3's default `clip_range`). Networks give log-probabilities, so the
# ratio is $\exp(\log\pi_\theta - \log\pi_{\theta_{old}})$. Four samples, two good actions and two bad ones:

# %%
# NBVAL_CHECK_OUTPUT
logp_old = np.log([0.50, 0.50, 0.40, 0.40])
logp_new = np.log([0.70, 0.55, 0.20, 0.38])
advantage = np.array([1.0, 1.0, -1.0, -1.0])
ratio = objectives.probability_ratio(logp_new, logp_old)
print("r_t            :", np.round(ratio, 3))
print("r_t A_t        :", np.round(ratio * advantage, 3))
print("L^CLIP per t   :", np.round(objectives.ppo_clip_objective(ratio, advantage, 0.2), 3))
print(f"loss -L^CLIP   : {objectives.ppo_clip_loss(logp_new, logp_old, advantage, 0.2):.4f}")

# %% [markdown]
# The first sample's ratio 1.4 is past $1+\epsilon$: its term is capped at $1.2 \hat A_t$, and its gradient is zero,
# so the update stops pushing that action's probability up. The third sample (a bad action whose probability
# already halved, $r_t = 0.5 < 1-\epsilon$) is capped at $0.8 \hat A_t$ the same way. The two others are inside the
# clip range and count in full. The whole picture, per sample, against the ratio (Schulman et al.'s Figure 1):

# %%
clip = pp.clip_objective(epsilon=0.2)
print(clip.summary())
save_figure(clip.figure, "03_clip_objective")
display(clip.figure)
pp.clip_panel(epsilon=0.2)

# %% [markdown]
# The $\min$ makes the objective *pessimistic*: clipping only ever removes improvement, never a loss. When the
# ratio has moved the wrong way (left panel, $r_t < 1$ for a good action; right panel, $r_t > 1$ for a bad one),
# the unclipped term is kept, so the update can still undo a bad step. Move $\epsilon$ (above): at $\epsilon = 0$ each
# update may barely change the policy; a large $\epsilon$ brings back the unconstrained surrogate. Under the objective, the panel
# shows what that does to a learner (`pp.clip_learning`): 60 PPO learners on a noisy three-armed bandit, each update 10 epochs
# of gradient ascent on one batch of 16 samples, as PPO reuses a batch, with your $\epsilon$ and without the clip, on the same random
# numbers. At $\epsilon = 0.2$ an update moves the policy about a fifth as far (in KL) as without the clip, and fewer runs settle on
# a worse arm (0% against 10% of the 60); at $\epsilon = 0$ the policy barely moves and learning is slow.
#
# ## 3. DDPG's actor-critic update
#
# DDPG learns a deterministic actor $\mu_\phi(s)$ and a critic $Q_w(s, a)$ from transitions $(s, a, r, s')$
# replayed from a buffer, so it can reuse old experience (off-policy). Each update (Lillicrap et al., Algorithm 1):
#
# 1. **Critic**: regress $Q_w(s,a)$ onto the target $y = r + \gamma\,(1 - d)\,Q_{w'}(s', \mu_{\phi'}(s'))$ by least
#    squares, where $d = 1$ only if the episode *terminated* at $s'$ (a time-limit end keeps its bootstrap);
#    this is the sampled Bellman expectation equation of notebook 01 for the actor's policy.
# 2. **Actor**: climb the critic, maximise $\hat{\mathbb{E}}_s[Q_w(s, \mu_\phi(s))]$ (the deterministic policy
#    gradient: $\nabla_\phi Q_w(s, \mu_\phi(s)) = \nabla_a Q_w(s, a)\,\nabla_\phi \mu_\phi(s)$).
# 3. **Targets**: move the target networks $w', \phi'$ a little towards the learned ones,
#    $\theta' \leftarrow \tau\theta + (1-\tau)\theta'$, so the regression target of step 1 changes slowly.
#
# The policy is deterministic, so exploration comes from noise added to its actions (Gaussian, standard deviation
# 0.1 in the policy's $[-1, 1]$ action scale; see `pathrl.rl.agents`). The target and the soft update on three transitions and a two-parameter "network":

# %%
# NBVAL_CHECK_OUTPUT
reward = np.array([1.0, 2.0, 0.5])
next_q = np.array([10.0, 10.0, 10.0])
terminated = np.array([False, True, False])  # the second ended the episode; the third hit the time limit
print("y =", objectives.ddpg_target(reward, next_q, terminated, gamma=0.99))
target = {"w": np.array([0.0, 0.0]), "b": np.array([1.0])}
online = {"w": np.array([1.0, -2.0]), "b": np.array([0.0])}
for step in range(1, 4):
    target = objectives.soft_update(target, online, tau=0.1)
    print(f"after {step} soft updates: w' = {np.round(target['w'], 4)}, b' = {np.round(target['b'], 4)}")

# %% [markdown]
# After $k$ soft updates the target has covered $1 - (1-\tau)^k$ of the way to a fixed online network, so it trails
# the online network by about $1/\tau$ updates. SB3's DDPG uses $\tau = 0.005$ (200 updates), as does Spinning Up's
# (`polyak=0.995`), which the path-following authors used; Stable Baselines 2, used by the PPS paper, had
# $\tau = 0.001$. What a slow target costs shows in a learning curve: Q-iteration on notebook 01's coarse double integrator,
# each update regressing $Q$ halfway onto $r + \gamma \max_a Q'(s', a)$ and then soft-updating $Q'$, with the exact value of the
# greedy policy at $(0, 0)$ after each update. In a table nothing can diverge, so the target network only slows learning (by about
# $1/\tau$); with a neural network, which generalises from the states it is fitted on to others, the slowly moving target is what
# keeps the regression from chasing itself (Lillicrap et al., Section 3). Move $\tau$ (the second plot shows how the target trails a
# parameter that jumps):

# %%
tn = pp.target_network_study(tau=0.05)
print(tn.summary())
save_figure(tn.figure, "03_target_network")
display(tn.figure)
pp.target_network_panel(tau=0.05)

# %% [markdown]
# Now the same update on real data. We train SB3's DDPG briefly on the fixed line, draw a batch from its replay
# buffer, evaluate its networks, and compute $y$ with `objectives.ddpg_target`; then we apply
# `objectives.soft_update` to the critic's parameters and compare it with SB3's own `polyak_update`.

# %%
import gymnasium as gym
from pathrl.rl.agents import make_agent
from pathrl.rl.callbacks import ProgressBar

env = gym.make("pathrl/UnicyclePath-v0", path="line", **pf.ENV_KWARGS)
ddpg = make_agent("ddpg", env, preset="path_following", seed=0)
ddpg.learn(ddpg_steps, callback=ProgressBar())
update = pp.ddpg_update_on_replay(ddpg, np.random.default_rng(0), batch_size=256)
print(update.summary())

# %% [markdown]
# The two soft updates agree to float32 rounding: SB3 computes exactly step 3. The critic loss is what step 1
# minimises, and the actor objective is what step 2 raises.
#
# ## 4. PPO and DDPG on `UnicyclePath-v0`
#
# The robot observes the next point to follow in its own frame (Eq. 11) and chooses its forward and rotational
# velocities; the reward is Eq. 9, at most $10 + \pi$ per step (notebook 02). Both agents use the paper's
# networks: two hidden layers of 64 ReLU units and a bounded output (Section IV.A). Training uses the paper's
# curriculum (notebook 04): the fixed line for the first 15 epochs, then random polylines. An *epoch* is a fixed
# number of environment steps, and Figure 3 plots the average reward per step of the episodes that ended in each
# epoch. This live run is small (quick mode: 100 steps per epoch; otherwise 400); the full runs come below.

# %%
live_run = pp.live_runs(live, algos=("ppo", "ddpg"), seed=0)  # trains both, then draws their curves
print(live_run.summary())
save_figure(live_run.figure, "03_reward_curves_live")
live_run.figure

# %% [markdown]
# PPO collects 2048 steps (SB3's `n_steps`) before each update, so a short live run gives it only a few updates;
# DDPG updates after every step but costs several times more per step. Gaps in a curve are epochs in which no
# episode ended. For the paper's comparison we need longer runs and several seeds: `pathrl reproduce
# path-following` trains 40 epochs of 1000 steps for 3 seeds per configuration and commits its results to
# `results/path_following/`. Here they are (loaded, not retrained), with a third configuration: PPO given about
# DDPG's CPU time (5 times the env steps). Each panel shows the training episodes (with exploration, the paper's
# curve) and the deterministic policy evaluated at the end of every epoch:

# %%
configs = [pf.Config("ppo", "path", True), pf.Config("ddpg", "path", True), pf.Config("ppo", "path", True, scale=5)]
committed = pp.committed_runs(configs)  # loaded from results/path_following, not retrained
print(committed.summary())
full = committed.runs
if committed.figure is not None:
    save_figure(committed.figure, "03_reward_curves_full")
    display(committed.figure, Markdown(committed.metrics))

# %% [markdown]
# The dashed line is the per-step peak $10 + \pi$ of Eq. 9: facing the target, closer than $1/\sqrt{10}$, not
# turning. The paper found PPO above DDPG in both phases, converging much faster during the warm-up. Counted in
# environment steps, the committed runs say the opposite: after $4 \times 10^4$ steps DDPG earns about 9 per step and
# finishes every random and star evaluation path, while PPO is still near or below zero and finishes none.
#
# Why? Not because $4 \times 10^4$ steps are too few updates in themselves: look at how PPO's warm-up episodes *end*. The job
# files record, for every epoch, the share of episodes that ended by the robot leaving the field. Below the table, a toggle over
# the environment's exit rule shows issue 17's committed PPO runs under each rule (precomputed: nothing is trained here):

# %%
if full:
    display(Markdown(pp.exits_markdown(full)))
exit_runs = pp.exit_trap_runs()
if exit_runs:
    display(pp.exit_rule_panel(exit_runs))

# %% [markdown]
# Almost every warm-up episode of PPO ends by leaving the field; far fewer of DDPG's do. This is the **exit trap**. In these runs
# the fixed line started 1 m from the field's edge (the placement is now `path="line_edge"`; the default line has moved to 2 m
# from the edges). Once the robot reaches its first point the target jumps ahead along the line, behind
# the robot, and Eq. 9 turns negative (the direction term $\pi - 2\theta'$ is $-\pi$ when the target is behind). Leaving the
# field *terminates* the episode with no penalty, so the return after leaving is exactly 0, and that beats the negative
# rewards of a U-turn. Section 1's rule is at work: termination means "no future", and when the future is negative, an
# agent learns to end it. Why PPO falls in more often than DDPG is not settled by these runs (`results/path_following/NOTES.md`).
#
# What is measured and what is not. A probe in `DESIGN.md` (SB3's PPO, 40k steps on the line, 2 seeds) gave leaving a penalty
# of $-(10+\pi)/(1-\gamma)$, the value of earning the peak for ever: leaving fell from 90-100% of the episodes to 20-30%, but PPO
# still earned below 0 per step. So the exit rule is one factor, not the whole answer. The environment now takes the exit rule as
# an argument (`on_leave="terminate"`, `"penalty"` or `"clamp"`), and issue 17's ablation
# (`results/path_following/ablations/exit_trap/`: PPO at Spinning Up's settings and at SB3's defaults, 5 seeds a cell, mean
# [95% interval]) settles the direction. At Spinning Up's settings and $\gamma = 0.99$, 94% [91%, 97%] of the warm-up episodes
# end by leaving under the old rule, and 73% [63%, 84%] still do with the penalty; with `"clamp"` (the edge is a wall and the
# episode goes on) none can, and the line covered in the last warm-up epoch rises from 7% to 65% [32%, 87%]. The penalty makes
# leaving worth nothing, but PPO has to *learn* that from its returns within the warm-up; the clamp takes the choice away.
# A shorter horizon helps SB3's PPO a lot ($\gamma = 0.95$: 83% of the line covered in the last epoch, against 5%) and
# Spinning Up's little (19% against 7%). No cell comes near the paper's peak: the best, SB3's PPO with the clamp and
# $\gamma = 0.95$, earns 8.9 per step deterministically (its last five warm-up epochs) and 7.1 in its best training
# epoch, against $10 + \pi \approx 13.1$.
# The clamp is the exit rule of the ablations' Figure 3 runs (`results/path_following/NOTES.md`): the paper's Figure 3 at its
# own settings (Spinning Up's PPO and DDPG, the paper's networks, epochs of 4000 steps, 15 on the line, then random
# polylines; 5 seeds each, committed by `pathrl reproduce path-following --ablation figure3`, not retrained here):

# %%
fig3, fig3_lines = ab.committed_figure3()  # loaded from results/path_following/ablations/figure3
if fig3 is not None:
    save_figure(fig3, "03_figure3_paper_settings")
    display(fig3, Markdown("\n".join(fig3_lines)))

# %% [markdown]
# Figure 3 is **not reproduced**. With the trap removed, PPO still climbs slowly: its mean warm-up curve peaks at 0.7 per step
# against DDPG's 7.3, and lies at or above DDPG's in 2 of the 15 warm-up epochs. On random polylines DDPG levels off near 10 per
# step by epoch 30; PPO reaches about 7.5 by epoch 50, and both then finish nearly every random path. The paper's order is
# reversed at equal steps, and the ablation above names the factors we can measure: the exit rule (the trap), and Spinning Up's
# update, which earns less Eq. 9 reward in the warm-up than SB3's defaults in 5 of the 6 comparable cells (intervals
# excluding 0). The peak itself is hard to reach in this
# environment: pure pursuit, a hand-written tracker, earns 6.9 per step on the line, because Eq. 9 pays $10 + \pi$ only while the
# robot heads at a target closer than $1/\sqrt{10}$ m, and the approach from the start pose pays less.
#
# Given about DDPG's CPU time, $2 \times 10^5$ steps (third panel), PPO does get out: its deterministic episodes stop leaving
# the field after epochs 53-63, it reaches 6.4-9.2 per step and finishes every path, keeping closer to it than DDPG (mean
# cross-track error 0.008-0.021 m against 0.019-0.043 m). A PPO step costs about 0.6 ms of CPU here and a DDPG step about
# 3.2 ms, so which algorithm is "better" depends on what is scarce: samples (DDPG's replay buffer reuses each one many times)
# or computation (the paper's "computationally more efficient" PPO). Notebook 04 asks what the curriculum contributes.
#
# ## Exercises
#
# Continue with [`exercises/03_ppo_ddpg.ipynb`](../exercises/03_ppo_ddpg.ipynb): write GAE with termination and
# truncation, the PPO-clip loss (Eqs. 16-17), the DDPG critic target and the soft target update yourself, on NumPy arrays,
# and predict how the committed runs' warm-up episodes ended; the checks compare your answers with `pathrl` and `results/`.
