# Source of notebooks/02_reward_shaping.ipynb; build with `.venv/bin/python scripts/build_notebooks.py 02_reward_shaping`.

# %% [markdown]
# # 02 · Reward shaping: two goals, and the terms of Eq. 9
#
# **What this notebook teaches.** A reward function is a design decision. We read the two rewards of the
# course as pictures: the two-goal reward of the PPS paper, whose shape makes the near goal a trap, and the
# path-following reward of Eq. 9, whose three terms each encode one wish (face the target, get close to it,
# do not spin). Widgets move the goals, change $\alpha$ and switch terms on and off; a short training run
# then measures what the rotation penalty does to a learned policy.
#
# **Paper sections.** The PPS paper (*How does explicit exploration influence Deep Reinforcement Learning?*):
# Table 1 and Figure 2, Section 3. *Reinforcement Learning for Path Following*: Section II.A (Eq. 9 and
# Figure 1), Section II.B (the environment, Eq. 11) and Section IV.A (the network).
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
from pathrl.analysis.figures import save_figure
from pathrl.config import budget, mode_label
from pathrl.envs.rewards import G1, G2, reward_terms, two_goal_reward
from pathrl.widgets import reward_panels as rp

# the budgets (papermill's `parameters` cell: `papermill -p NAME VALUE`); PATHRL_QUICK=1 gives the tests' budget
rotation_steps = budget(25_000, 2_048)  # PPO steps per run of the rotation study
rotation_seeds = budget((0, 1), (0,))
print(mode_label())

# %% [markdown]
# ## 1. The two-goal reward (PPS paper, Table 1)
#
# $$r(X) = \max\big(1 - \tanh\|X - G_1\|,\; 2\,(1 - \tanh\|X - G_2\|)\big), \qquad G_1 = (-2.5, 0),\; G_2 = (6, 0)$$
#
# The norm runs over position *and* velocity, so the reward peaks only when the mass rests on a goal.
# $G_2$ is worth twice as much, but from the start $(0, 0)$ it is 6 away against 2.5 for $G_1$, and
# $1 - \tanh d$ decays fast: near the start only $G_1$'s slope can be felt.

# %%
# NBVAL_CHECK_OUTPUT
for name, state in [("start (0, 0)", (0.0, 0.0)), ("G1", G1), ("G2", G2), ("G1, moving at 1", (-2.5, 1.0)),
                    ("x = 1.75 (midway)", (1.75, 0.0))]:
    print(f"r at {name:<18} = {float(two_goal_reward(state)):.6f}")

# %%
fig2 = rp.two_goal_map()
print(fig2.summary())
save_figure(fig2.figure, "02_two_goal_reward")
fig2.figure

# %% [markdown]
# This is the picture of the PPS paper's Figure 2. The heatmap is the reward over the state box; above it,
# the reward against $x$ (averaged over $\dot x$, and along $\dot x = 0$); to the right, against $\dot x$.
# A learner that climbs the reward it sees from $(0, 0)$ goes left to $G_1$: a local optimum. Move the goals
# and change $G_2$'s worth: when does the slope at the start point to $G_2$? (Notebook 01 showed the other
# half of the story: whether $G_2$ is *optimal* depends on $\gamma$.)

# %%
rp.two_goal_panel()

# %% [markdown]
# ## 2. The path-following reward (Eq. 9)
#
# The robot is told where its next target on the path is, in its own frame (Eq. 11). With $\theta$ the
# heading to the target, $d_{goal}$ its distance and $\omega$ the robot's rotational velocity:
#
# $$R_{total} = R_{direction} + R_{distance} + R_{rotation}, \qquad \theta' = \min(2|\theta|, \pi)$$
# $$R_{direction} = \pi - 2\theta', \qquad R_{distance} = \min\Big(\frac{1}{d_{goal}^2}, \alpha\Big)\cos\theta', \qquad R_{rotation} = -|\omega|$$
#
# Doubling the angle in $\theta'$ makes both the direction and the distance terms positive only when the
# target is within $\pm 45°$ of the heading (the green region of the paper's Figure 1), and the distance
# term saturates at $\alpha = 10$ within $1/\sqrt{\alpha} \approx 0.32$ of the target. The best per-step reward
# is $\alpha + \pi$.

# %%
# NBVAL_CHECK_OUTPUT
cases = [(0.0, 1.0, 0.0), (0.0, 0.2, 0.0), (np.pi / 8, 1.0, 0.0), (np.pi / 4, 1.0, 0.0), (np.pi / 2, 1.0, 0.0),
         (np.pi, 1.0, 0.0), (0.0, 1.0, 2.0)]
print(f"{'theta':>7}{'d_goal':>8}{'omega':>7}{'R_dir':>9}{'R_dist':>9}{'R_rot':>8}{'R_total':>9}")
for theta, d, omega in cases:
    terms = [float(t) + 0.0 for t in reward_terms(theta, d, omega)]  # + 0.0 turns -0.0 into 0.0
    print(f"{theta:>7.3f}{d:>8.2f}{omega:>7.1f}" + "".join(f"{t:>9.3f}" for t in terms[:2]) + f"{terms[2]:>8.3f}{sum(terms):>9.3f}")

# %%
eq9 = rp.eq9_map()
print(eq9.summary())
save_figure(eq9.figure, "02_eq9_regions")
eq9.figure

# %% [markdown]
# Left, as in the paper's Figure 1: the reward for each position of the target around the robot (at the
# origin, facing right), with the zero contour in black and the $\pm 45°$ rays dotted. Right, the three
# terms against $\theta$ at $d_{goal} = 1$. Try in the widget: switch off $R_{direction}$ (a far target ahead is
# then worth almost nothing, so there is little pull from afar); set $\omega = 2$ (turning at full rate costs 2
# per step, and shrinks the positive region); make $\alpha$ small (closing in stops paying). Under the map, the panel scores
# what your reward does to a learner (`rp.u_turn`): the robot's target is 1 m behind it, as when a target jumps ahead along
# a path the robot has overshot; it turns round at full rate and drives to the target. Under the full Eq. 9 the turn costs
# about 67 over 14 steps of negative reward, and the 23 steps to the target earn about -6 in all, less than the 0 of leaving
# the field, which ends the episode without penalty. An agent that has not yet learned what it earns after the target does
# better by leaving: the exit trap of notebook 03. Switch off $R_{rotation}$ and the same manoeuvre earns about +29.

# %%
rp.eq9_panel()

# %% [markdown]
# ## 3. Why the rotation penalty?
#
# The paper adds $R_{rotation}$ because "during training there is a tendency for high rotational velocities,
# causing the robot to circle around in the same place and limit exploration". `UnicyclePath-v0` takes
# `rotation_penalty=False` to drop that term. We train PPO with the paper's network (Section IV.A: two hidden
# layers of 64 ReLU units, `preset="path_following"`) on the fixed line path, with and without the term,
# same seeds, and evaluate every policy on the same episodes under the full Eq. 9: mean $|\omega|$ over all
# steps, the share of the path completed, and the share of episodes that finish it. The budget is small (a
# few minutes in full mode; one PPO rollout in quick mode, where the numbers mean nothing).

# %%
study = rp.rotation_penalty_study(steps=rotation_steps, seeds=rotation_seeds, episodes=5)
print(study.summary())
save_figure(study.figure, "02_rotation_penalty")
study.figure

# %% [markdown]
# **Reading the result.** In full mode (25,000 steps per run, seeds 0 and 1) on the course machine we
# measured: mean $|\omega|$ 0.22 rad/s with $R_{rotation}$ against 0.29 without (+30%, both seeds agree), and
# path completion 0.22 with against 0.65 without (seed 0: 0.03 vs 0.53, seed 1: 0.41 vs 0.77). So the
# penalty does what it says, calmer steering, but within so short a budget it also slows the learning of
# the turn towards the path, and neither policy circles in place (0.3 rad/s is far below the 2 rad/s limit).
# The paper reports the circling from its own, longer training (its curriculum ends on random paths); this
# run does not reproduce it. Two seeds and 25,000 steps are a demonstration, not evidence: a proper test
# needs more seeds, longer runs and random paths (`rp.rotation_penalty_study(steps, seeds, path="random")`).
# Quick-mode numbers above mean nothing.
#
# ## Exercises
#
# Continue with [`exercises/02_reward_shaping.ipynb`](../exercises/02_reward_shaping.ipynb): write the two-goal
# reward (Table 1 of the PPS paper) and Eq. 9 yourself; its checks compare them with `pathrl.envs.rewards`.
