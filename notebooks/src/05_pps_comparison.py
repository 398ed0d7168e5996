# Source of notebooks/05_pps_comparison.ipynb; build with `.venv/bin/python scripts/build_notebooks.py 05_pps_comparison`.

# %% [markdown]
# # 05 · Planning for Policy Search: explicit exploration against deep RL
#
# **What this notebook teaches.** Why reward-driven deep RL explores badly, and what explicit exploration
# buys. Planning for Policy Search (PPS) explores the double integrator with a kinodynamic planner, an
# LQR-RRT whose branches are grown by a quadratic program, and lets SAC learn from *every* transition of the
# tree. We watch the tree grow over the reward landscape, measure its state-space coverage, and compare PPS
# with PPO, DDPG and SAC (with and without exploring starts) on the paper's two measures: the coverage of
# Table 2 and the returns of Figure 3, against the optimal return from notebook 01.
#
# **Paper sections.** *How does explicit exploration influence Deep Reinforcement Learning?* (the PPS paper):
# Section 2 and Figure 1 (PPS: LQR-RRT with QP steering, SAC on the tree's data), Section 3 with Table 1 (the
# environment), Figure 2 (the reward), Table 2 (coverage) and Figure 3 (returns), and Section 4. The LQR-RRT
# is Perez et al.'s (the paper's reference [5]).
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
from pathrl.analysis.coverage import coverage, n_bins
from pathrl.analysis.figures import save_figure
from pathrl.bellman import optimal_return
from pathrl.config import budget, mode_label, single_thread
from pathrl.experiments import exploration_runs
from pathrl.experiments.exploration import PAPER_COVERAGE, method_label
from pathrl.planning.random_exploration import random_action_states
from pathrl.rl import sac_target
from pathrl.widgets import pps_panels as pp

single_thread()

# the budgets (papermill's `parameters` cell: `papermill -p NAME VALUE`); PATHRL_QUICK=1 gives the tests' budget
max_steps = budget(100_000, 2_000)  # the LQR-RRT's env steps
live_steps = budget(3_000, 300)  # env steps per run of the live reproduction
print(mode_label())

# %% [markdown]
# ## 1. The LQR-RRT: exploration that ignores the reward
#
# The environment (Table 1) is the double integrator $X = (x, \dot x)$, $\dot X = AX + Bu$, $u \in [-1, 1]$, in the box
# $x \in [-10, 10]$, $\dot x \in [-2.5, 2.5]$, starting at $(0, 0)$, with the reward
# $\max\big(1 - \tanh\|X - G_1\|,\; 2(1 - \tanh\|X - G_2\|)\big)$: the near goal $G_1 = (-2.5, 0)$ is worth 1, the far goal
# $G_2 = (6, 0)$ worth 2. An agent that follows the reward's slope from the start finds $G_1$, the local optimum.
#
# The planner does not look at the reward at all. Each iteration of the LQR-RRT:
#
# 1. samples a state $x_\text{rand}$ uniformly in the box;
# 2. picks the tree node nearest to it in LQR cost-to-go, $x_\text{near} = \arg\min_{x \in \mathcal T} (x_\text{rand} - x)^\top S\,(x_\text{rand} - x)$,
#    where $S$ solves the discrete Riccati equation $S = Q + A_d^\top S A_d - A_d^\top S B_d (R + B_d^\top S B_d)^{-1} B_d^\top S A_d$
#    with weights scaled to the state box ($Q = \mathrm{diag}(1/10^2, 1/2.5^2)$);
# 3. steers from $x_\text{near}$ toward $x_\text{rand}$ with a finite-horizon QP over $H = 10$ steps of $\Delta t = 0.1$,
#    $\min_w \sum_{k=1}^{H} \|L(x_k - x_\text{rand})\|^2 + \rho\|w\|^2$ subject to $x_{k+1} = A_d x_k + B_d w_k$ and $|w_k| \le 1$
#    (with a soft state box);
# 4. runs the controls through the environment's own dynamics: every step is a transition $(s, a, r, s')$ of the dataset
#    $\mathcal D$, and every state reached becomes a node.
#
# PPS then puts all of $\mathcal D$ into SAC's replay buffer and trains SAC offline (Section 2). First we grow a seeded tree;
# `pp.grown_tree` keeps it in memory, so the widget below only slices it.

# %%
tree = pp.grown_tree(max_steps, seed=0, progress=True)
print(f"{len(tree)} transitions (s, a, r, s'), {len(tree.nodes)} nodes; actions in [-1, 1], "
      f"rewards in [{tree.rewards.min():.3f}, {tree.rewards.max():.3f}]")

# %% [markdown]
# ## 2. Coverage (Section 3, Table 2)
#
# The paper measures exploration by coverage: split the state box into $B \times B$ equal bins and count the non-empty ones,
#
# $$\text{coverage} = 100\% \cdot \frac{\#\{\text{bins holding a state}\}}{B^2}, \qquad B = \Big\lfloor \sqrt{N/5} \Big\rfloor,$$
#
# so that $N$ samples would put 5 in each bin on average ($B = 141$ for the paper's $N = 10^5$). The same rule at every budget:
# the seeded tree after a few budgets, and an agent acting uniformly at random in 100-step episodes for $10^5$ steps, the
# no-learning version of what the deep-RL agents explore.

# %%
# NBVAL_CHECK_OUTPUT
for n in (500, 1_000, 2_000):
    print(f"LQR-RRT, seed 0, {n:>6} steps, {n_bins(n):>3}x{n_bins(n)} bins: coverage {coverage(tree.next_states[:n]):.2f}%")
for es in (False, True):
    states = random_action_states(100_000, seed=0, exploring_starts=es)
    print(f"random actions{' + ES' if es else '     '}, 100000 steps, {n_bins(100_000)}x{n_bins(100_000)} bins: "
          f"coverage {coverage(states):.2f}%")

# %% [markdown]
# Acting at random from $(0, 0)$ covers about what the paper's deep-RL agents covered without exploring starts
# (15.5-20.8%): random forces on a double integrator mostly cancel, so the state diffuses slowly around the start. With
# exploring starts it covers more than the paper's agents with them (59-61%), which leave the uniform starts to gather at
# the goals.
#
# ## 3. The tree growing (Figure 2)
#
# The tree over the reward heatmap of Figure 2, with the reward's marginals, and (right) the coverage against the budget for the
# tree and for random actions, with the paper's Table 2 at $N = 10^5$. From the one start $(0, 0)$, the QP steering drives the
# state into the fast corners of the box that random forces almost never reach; only exploring starts, which reset the system
# anywhere in the box, let random actions keep up. Below the figure, move the slider to see the tree at any budget, and pick
# another seed (its tree is grown once, then sliced; live in JupyterLab).

# %%
cov, fig = pp.rrt_snapshot(max_steps, seed=0, max_steps=max_steps)
print(f"coverage after {max_steps} steps: {cov:.1f}% (the paper's PPS after 1e5 steps: {PAPER_COVERAGE[('pps', False)]}%)")
save_figure(fig, "05_rrt_tree")
display(fig)
pp.rrt_panel(max_steps, seed=0)

# %% [markdown]
# ## 4. The committed full reproduction
#
# `pathrl reproduce exploration` reruns the paper: DDPG, PPO and SAC (100-step episodes, $10^5$ env steps) without and with
# exploring starts (ES), and PPS (an LQR-RRT of $10^5$ steps, then $3 \times 10^5$ SAC gradient steps on its data, three per
# transition: a budget chosen and tested in section 6, where the paper gives none).
# The agents have the settings of the code the paper ran, Stable Baselines 2, each with its source line (`pathrl/rl/agents.py`),
# including two that no SB3 constructor argument holds: SB2 stored a time-limit end as a terminal state, and its DDPG saw the
# observation clipped to $\pm 5$ (`pathrl.experiments.exploration.SB2_JOB_SETTINGS`). The notebook loads the committed runs of
# this paper configuration, `results/exploration-fused/`: the paper's 11 seeds and 11 more, 22 a method, the online runs on the
# fused JAX backend (SB3's updates compiled into one loop; `results/exploration/backends.md` checks it against SB3), PPS on sbx.
# (`results/exploration/` keeps the first reproduction, with SB3's handling of time limits.) Here is what is there, and our
# coverage beside the paper's Table 2 (ours: mean ± standard deviation over the runs, [number of runs]), then the occupancy heatmap
# of each method: the visits of all its runs summed over the bins of the coverage (empty bins are white). Compare where the deep-RL
# agents without exploring starts go with where the tree goes.
#
# Our exploring-starts cells are 5-12 points above the paper's. What is an exploring start? The paper says only that "the initial
# state of the double integrator is sampled uniformly", and a state is a position *and* a velocity. We draw both, uniform over the box.
# The ablation `es_at_rest`, printed last, reads it the other way: a uniform position with the robot at rest, for all three agents
# (11 seeds a side; each line: the median return, then the coverage, each against our reading, with the 95% interval of the
# change). Starting at rest, the agents cover 18-27 points less, and the paper's 59-61% lies between the two readings for all
# three. So an exploring-starts cell measures the velocity range of the starts as much as the agent, and the paper does not give
# that range. A table of coverages is only comparable with another when the protocol behind it is fully written down.

# %%
full = exploration_runs.load_paper_configuration()
print(full.status())
display(pp.coverage_table(full))
fig = pp.occupancy_figure(full)
save_figure(fig, "05_occupancy_committed")
display(fig)
print(exploration_runs.ablation_summary("es_at_rest"))

# %% [markdown]
# ## 5. Returns, and their ceiling (Figure 3)
#
# Each run's score is the mean undiscounted return of 10 deterministic 100-step evaluation episodes from $(0, 0)$, taken at the end of
# training, 10 learning episodes apart (for PPS, at checkpoints as far apart in gradient steps). The ceiling is the best possible
# 100-step return from $(0, 0)$, found by finite-horizon dynamic programming in notebook 01:
# $V_{100} = 0$, $V_t(s) = \max_a [R(s, a) + V_{t+1}(s')]$, on a fine grid.
#
# The box plots of the run scores with the ceiling, and where each run ends: a run "reaches G2" when at least half of its evaluation
# episodes end within 0.5 of $G_2$. In the table, "settled by episode" is when a run's learning returns levelled off (the median over
# its runs; a run of $10^5$ env steps has 1000 training episodes; an agent that has settled at a goal stops exploring), "short of goal" how far from its
# goal an evaluation episode ends, and "sd within a run" how much a run's 10 evaluation returns differ from each other, that is how
# much its score depends on where its training stopped. Then the paper's claims, checked on these runs (the same table is `results/exploration-fused/claims.md`);
# where ours differ from the paper's, `results/exploration-fused/NOTES.md` says where and why, with the ablations that test it. A median of a few
# runs is itself a noisy number, so each median claim also gives the difference of the two medians with a 95% bootstrap interval
# (`pathrl.analysis.evaluation.median_difference_interval`: resample each method's runs, recompute the difference, many times). When
# the interval includes 0, another draw of seeds could reverse the claim. Every run, seed by seed: `results/exploration-fused/runs.md`.

# %%
# NBVAL_CHECK_OUTPUT
ceiling = optimal_return(start=(0.0, 0.0), horizon=100)
print(f"optimal 100-step return from (0, 0): {ceiling:.2f}; sitting at G1 for all 100 steps would earn at most 100")

# %%
import pandas as pd

fig = pp.returns_figure(full, ceiling)
save_figure(fig, "05_returns_committed")
display(pp.returns_table(full, ceiling))
print(pp.verdict(full))
with pd.option_context("display.max_colwidth", None):  # the paper's claims, in full
    display(pp.claims_table(full))
fig

# %% [markdown]
# ## 6. SAC, the learner inside PPS
#
# PPS hands the tree to Soft Actor-Critic (SAC; Haarnoja et al. 2018, the paper's reference [1]). SAC maximises reward *plus
# entropy*, $\sum_t \mathbb{E}[r_t + \alpha\,\mathcal H(\pi(\cdot \mid s_t))]$, so its values are *soft*: the soft Bellman equation is
#
# $$Q(s, a) = r + \gamma\, \mathbb{E}_{s'}\big[V(s')\big], \qquad V(s') = \mathbb{E}_{a' \sim \pi}\big[Q(s', a') - \alpha \log \pi(a' \mid s')\big],$$
#
# and each critic regresses on a sample of it, with two target critics and the smaller of their two values against
# overestimation (Haarnoja et al. 2018b, Algorithm 1; SB3's `SAC.train`):
#
# $$y = r + \gamma\,(1 - d)\,\big(\min(Q'_1(s', a'), Q'_2(s', a')) - \alpha \log \pi(a' \mid s')\big), \qquad a' \sim \pi(\cdot \mid s').$$
#
# $-\log\pi(a'|s')$ is a one-sample estimate of the entropy, so an uncertain policy earns a bonus of $\alpha$ per nat. The
# **temperature** $\alpha$ sets the price of certainty; SB3 (and the PPS paper's Stable Baselines) tune it automatically towards a
# target entropy $\bar H = -\dim \mathcal A = -1$ by minimising $J(\alpha) = \mathbb{E}[-\alpha(\log\pi(a|s) + \bar H)]$ (Eq. 18 of
# Haarnoja et al. 2018b): $\alpha$ grows while the entropy is below the target and shrinks while it is above. Two transitions:

# %%
# NBVAL_CHECK_OUTPUT
y = sac_target.soft_q_target(reward=[1.0, 1.0], next_q1=[50.0, 50.0], next_q2=[48.0, 48.0], next_logp=[-1.5, 2.0],
                             terminated=[False, False], gamma=0.99, alpha=0.1)
print("y =", np.round(y, 4), "(the second next action is near-certain, log pi = 2: it pays for its certainty)")
print("terminated:", sac_target.soft_q_target(1.0, 50.0, 48.0, -1.5, True, 0.99, 0.1), "(only the reward)")
print("gradient on log alpha, entropy 1.5 against the target -1:", sac_target.temperature_gradient([-1.5], -1.0))

# %% [markdown]
# The gradient is positive, so $\log\alpha$ decreases: the policy is more random than the target asks, and the entropy bonus is
# cut. The loop in full, on a one-step problem with reward $-a^2$ whose soft-optimal policy for each $\alpha$ is a Gaussian of
# variance $\alpha/2$: the temperature settles where the policy's entropy meets the target (move the step size and the target):

# %%
tt = pp.temperature_tuning(lr=0.05, target_entropy=-1.0)
print(tt.summary())
save_figure(tt.figure, "05_temperature")
display(tt.figure)
pp.temperature_panel()

# %% [markdown]
# ### Why an offline critic may be undertrained
#
# With as many gradient steps as online SAC makes in $10^5$ env steps (99,900), the first budget we gave it, PPS reached $G_2$ in
# about half its runs and earned hardly more than SAC sitting at $G_1$ (median 54.3 against 50.1). Why? Part of the answer is
# where its episodes end: short of $G_2$. The other part is what offline training does to SAC's critic. PPS learns from a fixed dataset and never acts, so
# nothing corrects the critic's errors: its soft $Q$ is fitted by bootstrapping on the target $y$ above, on transitions the
# current policy may never take, and $a'$ is the *current* policy's action at $s'$, which the tree may never have tried. Its
# values must travel back from $G_2$, tens of steps away, one bootstrap at a time. A probe measured in `DESIGN.md` (PPS on sbx at the paper's settings, return from $(0, 0)$ at
# three checkpoints) moved with the budget: for seed 0, $10^5$ gradient steps gave 64-77 and $10^6$ gave 101-102, all at $G_2$;
# for seed 2, 63-87 at $10^5$ but 51-55 at $4 \times 10^5$: more steps help on average, but not monotonically.
# `python -m pathrl.experiments.pps_trace --seed 2` reruns the reproduction's PPS job of seed 2 (the same tree, seed and gradient
# steps) and probes, every 2500 gradient steps, the critic at $s_0 = (0, 0)$, the policy's action there and one evaluation
# episode. Here is the committed trace, beside the optimal discounted value $V^*(s_0)$ by value iteration (notebook 01):

# %%
from pathrl.experiments import pps_trace

trace = pps_trace.load_trace(2)
if trace is None:
    print("no committed trace: run `python -m pathrl.experiments.pps_trace --seed 2` (about 8 minutes)")
else:
    fig = pps_trace.plot_trace(trace)
    save_figure(fig, "05_pps_trace")
    display(fig)

# %% [markdown]
# The critic climbs slowly and stays far below $V^*(s_0)$; the policy heads for $G_1$, then for $G_2$, and then a jump in the
# critic turns it round: it drives into the left wall and ends near the start. Online SAC meets the same errors with fresh data
# from its own policy.
#
# Is the budget the problem? The ablation `pps_budget` (`pathrl reproduce exploration --ablation pps_budget`) trains one PPS run
# per seed, on the reproduction's tree of that seed, for $10^6$ gradient steps, ten times the paper's, and probes it every 1000 steps:
# one deterministic episode from $(0, 0)$ and the critic's $Q(s_0, \pi(s_0))$; every $10^4$ steps it also runs the policy for 1000
# steps and sums its discounted rewards, the value the critic *should* hold for that policy (a Monte-Carlo return). Each budget is
# scored as Figure 3 scores a run (10 evaluations, here 1000 gradient steps apart), and so is the stop of a budget rule that ends
# training once $Q(s_0)$ changes by less than 1% over $10^4$ steps (`pathrl.rl.pps.critic_settled_step`). Two things to read off:
# does the score rise with the budget (then PPS's $10^5$ steps leave it undertrained), and does the critic's line meet its dots
# (then the critic knows what its policy earns)?
#
# Choosing a budget by looking at scores is a selection, and a selection flatters itself: the best of three budgets on 11 seeds
# is partly the luck of those seeds. So the runs come in two groups. On seeds 0-10 a budget of $3 \times 10^5$ was the one whose lead
# over SAC had an interval excluding 0; seeds 11-32 were run afterwards, to test that choice on seeds that chose nothing (a held-out
# test, as a validation set is in supervised learning: seeds 11-21 first and, when 11 seeds did not settle it, 22-32). The summary
# gives each group apart. The budget passed that test, so the paper configuration took it: the PPS runs of sections 4 and 5 are
# trained for $3 \times 10^5$ gradient steps, and this ablation compares itself with PPS at the old 99,900.
#
# How SB2 stored a time-limit end matters as much. An episode of the double integrator never terminates: it is cut after 100
# steps. SB2 had one `done` flag, so it stored that cut as a terminal state, and its critics learned that the value after step 100
# is 0, which is false: the state at the cut has a future. SB3 keeps `truncated` apart and bootstraps there,
# $y = r + \gamma V(s')$. The ablation `timeout_terminal` makes that one change for each online method (11 seeds a side; the first summary after the budget's).
#
# The ablation `pps_ft_bootstrap` puts the two findings together in one PPS variant, on seeds 11-21 that chose neither: $3 \times 10^5$
# offline gradient steps on the tree, then $10^5$ online steps of fine-tuning that bootstrap at the time limit. It is compared with
# PPS, with the online methods, and with online SAC bootstrapped for $2 \times 10^5$ steps, the same env interaction (its summary
# is the one named `pps_ft_bootstrap` below). Its training returns were still rising at the end, so `pps_ft_long` triples the fine-tuning ($3 \times 10^5$ online
# steps) against online SAC bootstrapped for the same $4 \times 10^5$ env steps (`pps_ft_long`).
#
# The median of `pps_ft_long` stops short of the 105 we aimed for, and its training returns have levelled off. Three more changes
# were tried, each fixed before its run:
# - `pps_ft_b256` gives SAC SB3's batch of 256 instead of SB2's 64, which a four-seed pilot on online SAC + ES favoured. It was
#   stopped after three seeds, for time.
# - `pps_ft_tree` starts every fine-tuning episode at a state of the tree instead of at $(0, 0)$. A simulator can be reset to any
#   state the planner steered it from, which a real robot cannot. It runs on the fused backend, beside its fused twin fine-tuned
#   from $(0, 0)$, and was stopped after seven seeds.
# - `pps_ft_net256` gives SAC $[256, 256]$ networks instead of $[64, 64]$, offline and online. It is the one change whose
#   gain to the offline PPS held (the ablation `net_size`: +16.6 [+3.2, +31.4] over 11 seeds), so capacity and fine-tuning are
#   put together. Each of its 11 runs took 24-42 minutes, against about 7 at $[64, 64]$. (An ablation gives no lead an
#   interval below 6 runs a side: the widest interval $n$ runs give for a median, $[\min, \max]$, misses it with probability
#   $2^{1-n}$, more than 5% for $n \le 5$. So the three seeds of `pps_ft_b256` give no interval.)
#
# Each is shown beside online SAC + ES, bootstrapped for the same $4 \times 10^5$ env steps, the strongest online reference (the
# last three summaries).

# %%
from pathrl.analysis import pps_budget

sweep = pps_budget.budget_study(ceiling=ceiling)  # reads the committed runs (the folder is printed); trains nothing
print(sweep.summary())
if sweep.figure is not None:
    save_figure(sweep.figure, "05_pps_budget")
    display(sweep.figure)
print(exploration_runs.ablation_summary("timeout_terminal"))
print(exploration_runs.ablation_summary("pps_ft_bootstrap"))
print(exploration_runs.ablation_summary("pps_ft_long"))
print(exploration_runs.ablation_summary("pps_ft_b256"))
print(exploration_runs.ablation_summary("pps_ft_tree"))
print(exploration_runs.ablation_summary("pps_ft_net256"))

# %% [markdown]
# Our two extensions of PPS are in `pathrl reproduce exploration --extensions`: "PPS, SB3 nets" trains
# the offline critic with SB3's bigger networks and batches, and "PPS + fine-tuning" lets it act and correct itself online
# afterwards (with $10^5$ more env steps, twice the interaction of the others). Each has a control: "SAC, SB3 nets", online
# SAC with the same bigger networks, tells the planner's data from the networks, and "SAC, twice the steps", online SAC for
# $2 \times 10^5$ env steps, tells it from the longer training. Their committed runs are in the tables and the claims above,
# beside the paper's methods; `results/exploration/NOTES.md` has the details.
#
# ## 7. A small version, run live
#
# The same pipeline, now, on a small budget: `reproduce` with one seed of each method (in quick mode a few hundred steps, so the agents
# barely learn; in full mode a few thousand). The coverage already separates the planner from the agents; the returns need the full
# budget.

# %%
live = exploration_runs.run_live(seeds=1, steps=live_steps)
print(live.status())
display(pp.coverage_table(live))
print(pp.verdict(live))
fig = pp.occupancy_figure(live)
save_figure(fig, "05_occupancy_live")
display(fig)
fig = pp.returns_figure(live, ceiling)
save_figure(fig, "05_returns_live")
fig

# %% [markdown]
# ## What to take away
#
# The tree's data are not biased by reward accumulation (Section 4): the planner spreads its samples over the whole box, including the
# far goal $G_2$ and the fast states between the goals, while reward-driven exploration from $(0, 0)$ stays near the start and the goal it
# found first. Exploring starts widen the deep-RL agents' data, but they are impractical, even dangerous, on a real robot; a model and
# a planner give that breadth without resetting the robot anywhere in its state space.
#
# What the committed runs add (section 5's verdict and claims): coverage and *where* a policy goes are PPS's. 21 of its 22 runs end
# at $G_2$, and no run of SAC from $(0, 0)$ does. Given a budget that was chosen on seeds 0-10 and tested on 22 others before it was
# adopted ($3 \times 10^5$ gradient steps, three per transition of the tree), PPS's return beats SAC's, DDPG's and PPO's, each by
# an interval that excludes 0. That holds for the SAC the reproduction runs (SAC v2, SB3's). With the paper's own, SB2's SAC v1, for
# both PPS and online SAC, it does not hold at that budget (the ablation `pps_sb2_sac`: 53.1 against 55.6 on seeds 0-10). Two
# causes shaped the result, each tested on its own.
# - How SB2 stored a time-limit end: as a terminal state, which tells every online critic that the state at step 100 has no
#   future. Bootstrapping there instead raises the medians of PPO and SAC, with and without exploring starts, by 23 to 61 points,
#   so the paper's ordering owes much to it.
# - PPS's SAC is trained offline, on data its policy never collected. At online SAC's count of gradient steps (99,900) it beat
#   SAC only in its estimate. More steps help, up to a point. A rule that stops once the critic's $Q(s_0)$ settles does no better
#   than SAC, because the critic settles while its policy is still wrong. Nothing in a fixed dataset tells the critic where it is
#   wrong.
#
# What does tell it is letting the policy act. PPS with that budget, then online fine-tuning that bootstraps at the time limit,
# reaches $G_2$ in every held-out run and beats online SAC given the same env interaction, by an interval that excludes 0. With
# three times the fine-tuning its median is 104.3: above the paper's best (SAC + ES, 99.7), but 11 below the optimum of 115. Neither
# SB3's batch nor fine-tuning from the tree's states closed that gap, and online SAC with exploring starts, bootstrapped for the
# same env steps, scored as high (105.2 on seven seeds). Capacity closed most of it. With $[256, 256]$ networks, the same fine-tuned
# PPS has a median of 111.1 over its 11 seeds, every run at $G_2$, 4 below the optimum. It is above its $[64, 64]$ self on every
# seed (+6.8 [+4.7, +10.2]), and above online SAC + ES with the same env interaction (+5.9 [+3.2, +7.4]). So the planner's data decide *which* goal the
# learner sees, and they stand in for exploring starts that a real robot cannot have. *How close* the learner gets to the optimum
# is the learner's own work: its budget, its fine-tuning and the size of its networks.
#
# ## Exercises
#
# Continue with [`exercises/05_pps_comparison.ipynb`](../exercises/05_pps_comparison.ipynb): write the coverage measure of Table 2
# yourself, the nearest-node rule of the LQR-RRT, SAC's critic target, and the replay buffer PPS fills from the tree, and predict
# how many of the committed runs reach $G_2$.
