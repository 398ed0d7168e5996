# Source of notebooks/01_bellman.ipynb; build with `.venv/bin/python scripts/build_notebooks.py 01_bellman`.

# %% [markdown]
# # 01 · Bellman equations and the two-goal trap
#
# **What this notebook teaches.** What the return $G_t$ is and what discounting does to it, what the
# action value $q_\pi$ and the Bellman expectation and optimality equations say, and how dynamic
# programming (value iteration) solves them when we have a model. We solve the PPS paper's double
# integrator exactly on a grid and watch the optimal policy switch from the near goal $G_1$ to the far
# goal $G_2$ as the discount factor $\gamma$ grows: the local optimum that deep RL falls into, seen
# from dynamic programming.
#
# **Paper sections.** *Reinforcement Learning for Path Following*, Section I.B (Eqs. 4-8).
# *How does explicit exploration influence Deep Reinforcement Learning?* (the PPS paper),
# Table 1 (the environment), Section 3 and Figure 3 (the local optimum, 100-step returns).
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
from pathrl import bellman
from pathrl.analysis.figures import save_figure
from pathrl.config import budget, mode_label
from pathrl.widgets import bellman_panels as bp

# the budgets (papermill's `parameters` cell: `papermill -p NAME VALUE`); PATHRL_QUICK=1 gives the tests' budget
n_x, n_v = budget(201, 81), budget(101, 51)  # the value-iteration grid
n_gammas = budget(40, 12)  # the sweep over gamma
xtol = budget(1e-4, 1e-3)  # the bisection's tolerance
fine_n_x = budget(1601, 401)  # the finite-horizon grid
td_episodes, q_episodes = budget(400, 100), budget(1500, 200)  # TD(0) and Q-learning
print(mode_label())

# %% [markdown]
# ## 1. Returns and discounting (Eq. 5)
#
# An agent collects rewards $R_{t+1}, R_{t+2}, \dots$. Its **return** from time $t$ is the discounted sum
#
# $$G_t = \sum_{k=0}^{T} \gamma^k R_{t+k+1} \qquad (5)$$
#
# with discount factor $\gamma \in [0, 1]$. A reward $k$ steps ahead counts $\gamma^k$ as much as one now;
# roughly, the agent looks $1/(1-\gamma)$ steps ahead. Which end of the range is allowed depends on $T$:
#
# - an episode that may go on for ever (a *continuing* task, $T = \infty$) needs $\gamma < 1$: then
#   $|G_t| \le R_{\max}/(1-\gamma)$ stays finite, and value iteration below converges, each backup shrinking the error by $\gamma$;
# - an *episodic* task with a finite horizon $T$ may take $\gamma = 1$: the sum has finitely many terms. The PPS paper scores
#   its policies this way, by the undiscounted return of 100-step episodes (section 5).
#
# The same sum obeys the recursion $G_t = R_{t+1} + \gamma G_{t+1}$, the seed of every Bellman equation below.

# %%
# NBVAL_CHECK_OUTPUT
rewards = [1.0, 1.0, 1.0, 1.0]
for gamma in (0.0, 0.5, 0.9, 1.0):
    print(f"gamma = {gamma}: G_0 = {bellman.discounted_return(rewards, gamma):.4f}")
print("G_t for every t, gamma = 0.9:", np.round(bellman.returns_to_go(rewards, 0.9), 4))

# %% [markdown]
# ## 2. Action values and the Bellman equations (Eqs. 4-8)
#
# The action value of a policy $\pi$ is the expected return after taking action $a$ in state $s$:
#
# $$q_\pi(s,a) = \mathbb{E}_\pi[G_t \mid S_t = s, A_t = a] \qquad (4)$$
#
# and the state value averages it over the policy's actions: $V_\pi(s) = \sum_a \pi(a|s)\, q_\pi(s,a)$ (Eq. 8).
# With deterministic dynamics $s' = f(s,a)$ and reward $R(s,a)$, the recursion of $G_t$ turns Eq. 4 into the
# **Bellman expectation equation** $q_\pi(s,a) = R(s,a) + \gamma V_\pi(s')$. The best achievable values,
#
# $$q_*(s,a) = \max_\pi q_\pi(s,a) \qquad (6)$$
#
# satisfy the **Bellman optimality equation** $q_*(s,a) = R(s,a) + \gamma \max_{a'} q_*(s',a')$, i.e.
# $V_*(s) = \max_a [R(s,a) + \gamma V_*(s')]$. One application of its right-hand side is a *Bellman backup*.
# Here it is on a three-state chain: action 0 stays, action 1 moves right, arriving in state 2 pays 1.
# The optimality backup (with its $\max$) computes $V_*$; the expectation backup of a policy (with its average over
# $\pi$, Eq. 8) computes that policy's $V_\pi$. Both, repeated from $V = 0$, for the policy that picks each action
# with probability 1/2:

# %%
# NBVAL_CHECK_OUTPUT
next_state = np.array([[0, 1], [1, 2], [2, 2]])
reward = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
uniform = np.full((3, 2), 0.5)
v_star, v_pi = np.zeros(3), np.zeros(3)
for sweep in range(200):
    _, v_star = bellman.bellman_backup(v_star, next_state, reward, gamma=0.9)  # max over a: V*
    _, v_pi = bellman.bellman_expectation(v_pi, next_state, reward, 0.9, uniform)  # average over pi: V_pi
    if sweep < 3:
        print(f"after backup {sweep + 1}: V* ~ {np.round(v_star, 4)}, V_uniform ~ {np.round(v_pi, 4)}")
print(f"after 200 backups:  V*  = {np.round(v_star, 4)}, V_uniform = {np.round(v_pi, 4)}")

# %% [markdown]
# $V_*(2) = 1/(1-0.9) = 10$: stay in state 2 and collect 1 for ever. The uniform policy wastes half its moves, so
# $V_\pi \le V_*$ in every state: no policy beats the optimal one, which is what Eq. 6's $\max_\pi$ says.
#
# Repeating the backup until $V$ stops changing is **value iteration**; it converges because each backup
# shrinks the error by a factor $\gamma$. The path-following paper notes that a model lets us "solve the
# Bellman equations optimally using dynamic programming", but that continuous states make the tables
# infinite. For a two-dimensional state we can still put a grid over it.
#
# ## 3. Value iteration on the discretised double integrator
#
# The PPS paper's double integrator (Table 1): state $X = (x, \dot x)$ in $[-10, 10] \times [-2.5, 2.5]$, force
# $u \in [-1, 1]$, $\Delta t = 0.1$, reward $\max(1 - \tanh\|X - G_1\|,\; 2(1 - \tanh\|X - G_2\|))$ with
# $G_1 = (-2.5, 0)$ near the start and worth 1, $G_2 = (6, 0)$ far and worth 2. We take a grid of states, three
# forces $\{-1, 0, 1\}$, step every grid node with the environment's own dynamics, and spread each next state
# over the three grid nodes of the triangle around it (barycentric interpolation): a slow state moves less
# than one cell per step, and rounding it to the nearest node would freeze it.

# %%
mdp = bellman.discretise(n_x=n_x, n_v=n_v, actions=3)
print(f"{mdp.n_states} states x {mdp.n_actions} actions, interpolation: {mdp.interpolation}")
result = bp.gamma_policy(mdp, gamma=0.99)
print(result.summary())
save_figure(result.figure, "01_value_iteration")
result.figure

# %% [markdown]
# Left, $V_*$: high around $G_2$, and along the band of states that brake into it. Right, the greedy policy
# $\pi_*(s) = \arg\max_a [R(s,a) + \gamma V_*(s')]$: a bang-bang switching curve, as optimal control
# predicts for a double integrator. The black line is the greedy policy run from $(0, 0)$ through the true
# (continuous) dynamics.
#
# ## 4. Near goal or far goal? The discount decides
#
# From $(0, 0)$, $G_1$ is about 32 steps away and $G_2$ about 49. Two reward streams, one per goal: the
# greedy policies for $\gamma = 0.9$ and $\gamma = 0.99$. Move $\gamma$ and watch which return (Eq. 5) is larger.

# %%
streams = bp.goal_streams(mdp, gammas=(0.9, 0.99))  # value iteration, then the greedy policy from (0, 0)
discount = bp.discount_plot(0.9, streams)
print(discount.summary())
save_figure(discount.figure, "01_discounting")
display(discount.figure)
bp.discount_panel(streams)

# %% [markdown]
# Now the real test: for each $\gamma$, solve the whole MDP by value iteration and follow the greedy policy
# from $(0, 0)$. A sweep over $\gamma$, then bisection between the last $\gamma$ that goes to $G_1$ and the
# first that goes to $G_2$, finds where the optimal policy switches goal. Below the figure, a widget re-solves
# the MDP for any $\gamma$ and draws its policy (live in JupyterLab): move it across the switch.

# %%
study = bp.switch_study(mdp, gammas=1 - np.geomspace(0.5, 0.01, n_gammas), xtol=xtol, progress=True)  # denser near 1
print(study.summary())
save_figure(study.figure, "01_gamma_sweep")
display(study.figure)
bp.gamma_panel(mdp, gamma=0.95)

# %% [markdown]
# Below the switch, the optimal policy *is* the local optimum: with a short horizon, $G_1$'s value beats
# $G_2$'s. A deep-RL agent that learns with $\gamma = 0.99$ (the Stable Baselines default the PPS paper used) is
# above the switch, so $G_2$ is optimal for it; when it still ends at $G_1$, exploration is to blame, not the
# objective. That is the PPS paper's point.
#
# ## 5. The 100-step optimum: the ceiling of the PPS box plots
#
# The PPS paper evaluates policies by their undiscounted return over 100-step episodes from $(0, 0)$ (Figure 3).
# The best possible such return comes from finite-horizon dynamic programming: $V_{100} = 0$ and
# $V_t(s) = \max_a [R(s,a) + V_{t+1}(s')]$, backwards to $t = 0$. The grid must be fine in $x$, since interpolation
# smears the sharp reward peaks; we check the DP value against the DP policy run through the environment.

# %%
fine = bellman.discretise(n_x=fine_n_x, n_v=51, actions=5)
fh = bellman.finite_horizon_dp(fine, horizon=100)
dp_value, env_return, fig = bp.finite_horizon_figure(fh)
print(f"DP value {dp_value:.2f}, the DP policy earns {env_return:.2f} in the env ({100 * (env_return / dp_value - 1):+.1f}%)")
save_figure(fig, "01_finite_horizon")
fig

# %% [markdown]
# ## 6. Learning without the model: TD(0) and Q-learning
#
# Value iteration reads the whole model at every backup. An agent usually has only its experience, one transition
# $(S_t, A_t, R_{t+1}, S_{t+1})$ at a time. **Temporal-difference** learning replaces the expected backup by a sampled
# one and moves the estimate a step $\alpha$ towards it (Sutton & Barto, *Reinforcement Learning: An Introduction*,
# 2nd ed., Eqs. 6.2 and 6.5):
#
# $$\delta_t = R_{t+1} + \gamma V(S_{t+1}) - V(S_t), \qquad V(S_t) \leftarrow V(S_t) + \alpha\,\delta_t \qquad \text{(TD(0))}$$
#
# TD(0) *evaluates* the policy that generates the data: its fixed point is $V_\pi$. **Q-learning** learns the
# optimal action values instead, by putting the $\max$ of the optimality equation into the target (Eq. 6.8):
#
# $$Q(S_t, A_t) \leftarrow Q(S_t, A_t) + \alpha\,\big[R_{t+1} + \gamma \max_a Q(S_{t+1}, a) - Q(S_t, A_t)\big]$$
#
# whatever the agent does next: it is *off-policy*, and may act $\epsilon$-greedily (a random action with probability
# $\epsilon$) while it learns the greedy policy's values. If an episode *terminates* at $S_{t+1}$, the target is $R_{t+1}$
# alone; the double integrator never terminates, and its 100-step episodes end by a *time limit*, which is no end of the
# task: the update still bootstraps from $S_{t+1}$.
#
# The learners here run on exactly the MDP that value iteration solved, on a coarse 41 x 21 grid: from node $s$ under
# force $a$, the next node is drawn among the three barycentric nodes with their weights as probabilities
# (`pathrl.td.sample_next`). So the answers can be compared with the exact ones. One update by hand, then TD(0) on the
# greedy policy of value iteration, against its exact $V_\pi$:

# %%
# NBVAL_CHECK_OUTPUT
from pathrl import td

print("TD error, R = 1, V(S) = 0.5, V(S') = 2, gamma = 0.9:", td.td_error(0.5, 1.0, 2.0, False, 0.9))
print("the same if the episode terminated at S':        ", td.td_error(0.5, 1.0, 2.0, True, 0.9))
print("Q after one Q-learning update, alpha = 0.5:", td.q_learning_update(np.zeros((2, 2)), 0, 1, 1.0, 1, False, 0.5, 0.9))

# %%
coarse = bellman.discretise(n_x=41, n_v=21, actions=3)
vi_coarse = bellman.value_iteration(coarse, 0.9)
pred = td.td0_prediction(coarse, vi_coarse.policy, gamma=0.9, episodes=td_episodes, alpha=0.1, seed=0)
print(f"TD(0), {pred.checkpoints[-1]} episodes of 100 steps from random starts: RMS error "
      f"{pred.rms_error[0]:.2f} after {pred.checkpoints[0]} episode(s), {pred.rms_error[-1]:.2f} at the end")
fig = bp.td0_figure(pred)
save_figure(fig, "01_td0")
fig

# %% [markdown]
# Now Q-learning, with $\gamma = 0.97$: above the switch of section 4, so value iteration's optimal policy goes to $G_2$. The
# agent starts every episode at $(0, 0)$ and acts $\epsilon$-greedily. After every few episodes we evaluate *exactly* what
# it would earn if it stopped exploring: the value at $(0, 0)$ of the greedy policy of its $Q$, against $V_*(0, 0)$.

# %%
ql = bp.q_learning_plot(coarse, alpha=0.3, epsilon=0.1, exploring_starts=False, episodes=q_episodes, gamma=0.97)
print(ql.summary())
save_figure(ql.figure, "01_q_learning")
ql.figure

# %% [markdown]
# The consequence to look for: Q-learning finds a goal long before it finds the best one. Its first rewards come from $G_1$,
# the nearby goal, its $Q$ grows along the path there, and the greedy policy follows that path; $G_2$'s larger reward is only
# learned from transitions that get there, which an $\epsilon$-greedy walk from $(0, 0)$ rarely makes (right: the visits).
# Value iteration had no such problem, since it backs up every state at once. This is the local optimum of the PPS paper,
# now from the learner's side: the objective prefers $G_2$, and the exploration does not find it. Move the learning rate,
# $\epsilon$, and exploring starts (episodes that start at a random state), and watch the value of the greedy policy and its
# goal (each move retrains for a few seconds):

# %%
bp.q_learning_panel(coarse, episodes=q_episodes, gamma=0.97)

# %% [markdown]
# `bellman.optimal_return()` computes this ceiling on a fine grid (1601 x 51 nodes); notebook 05 draws it
# above the returns of PPO, DDPG, SAC and PPS. Sitting at $G_1$ for all 100 steps would earn at most 100, so
# every run that ends at $G_1$ falls visibly short of it.
#
# ## Exercises
#
# Continue with [`exercises/01_bellman.ipynb`](../exercises/01_bellman.ipynb): write one Bellman optimality backup,
# then value iteration on a small grid world, find its switching $\gamma$, write a Q-learning update, and predict a result
# of this notebook; its checks compare your answers with `pathrl`.
# To go further: measure how the switching $\gamma$ moves with the worth of $G_2$ (`bellman.discretise` takes the
# grid, `two_goal_reward` the weights), or discretise with `interpolation="nearest"` on a coarse grid and see
# value iteration freeze.
