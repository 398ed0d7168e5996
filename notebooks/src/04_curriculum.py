# Source of notebooks/04_curriculum.ipynb; build with `.venv/bin/python scripts/build_notebooks.py 04_curriculum`.

# %% [markdown]
# # 04 · Curriculum learning, and the robot against a classical tracker
#
# **What this notebook teaches.** What a curriculum is in RL: start on an easy task, then make it harder. The
# path-following paper first trains its robot on one fixed straight path for $n = 15$ epochs, then on random
# polylines with sharp turns. We train DDPG with and without that warm-up, watch the learned robot drive random
# and star-shaped paths beside a classical pure-pursuit tracker, and then take the controller's place ourselves
# in the second formulation of the problem, `UnicyclePID-v0`, where the action is the gains of a PID path
# controller.
#
# **Paper sections.** *Reinforcement Learning for Path Following*, Section III.C (curriculum learning),
# Section II.B (the two environments; Eqs. 10-14), Section IV.B-C (Figure 3, and the paths of Figures 4 and 5).
# Pure pursuit: Coulter, *Implementation of the Pure Pursuit Path Tracking Algorithm* (CMU-RI-TR-92-01, 1992).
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
from IPython.display import HTML, Markdown, display
from pathrl.analysis.figures import save_figure
from pathrl.analysis.path_animation import animate_episodes
from pathrl.config import budget, mode_label
from pathrl.control.pid import DEFAULT_GAINS
from pathrl.experiments import path_following as pf
from pathrl.experiments import path_following_ablations as ab
from pathrl.experiments import saved_runs
from pathrl.widgets import curriculum_panels as cp
from pathrl.widgets import ppo_panels as pp

# the budgets (papermill's `parameters` cell: `papermill -p NAME VALUE`); PATHRL_QUICK=1 gives the tests' budget
live = dict(steps_per_epoch=budget(400, 100), epochs=budget(25, 25), warmup_epochs=pf.WARMUP_EPOCHS,
            n_eval_random=budget(5, 3), n_eval_star=budget(3, 2), n_epoch_eval=1,
            epoch_eval_steps=budget(None, 100))  # the live runs (quick: each epoch's evaluation cut at 100 steps)
print(mode_label())

# %% [markdown]
# ## 1. The curriculum
#
# "We perform curriculum learning by having the agent first learn to follow a fixed path for some $n$ epochs, before
# we change the paths to be composed of randomly generated lines" (Section III.C). The robot starts anywhere in the
# $10 \times 10$ m field, drives to the beginning of the path, and follows it; it only ever sees the next point to
# follow, a lookahead ahead of its progress, in its own frame (Eqs. 10-11). The three kinds of path:

# %%
fig = cp.paths_figure(np.random.default_rng(0))
save_figure(fig, "04_paths")
fig

# %% [markdown]
# On the line, every episode asks the same thing: reach one point, then drive straight. The random polylines turn
# by 60 to 150 degrees at every vertex; the star (only for evaluation) has ten short sides, with a sharp corner
# between each two.
#
# In code the curriculum is an SB3 callback, `pathrl.rl.curriculum.PathCurriculum`: the training env starts on
# `"line"`, and once `warmup_epochs * steps_per_epoch` environment steps are done the callback switches every
# env's path sampler to `"random"` (the episode running at that moment finishes on its line). With
# `warmup_epochs=0` it sets random polylines from the start: training without a curriculum. We train DDPG both ways
# with the same seed, briefly (quick mode: 100 steps per epoch; otherwise 400):

# %%
runs = {}
for curriculum in (True, False):
    runs[curriculum] = r = pf.train_run("ddpg", "path", curriculum, seed=0, progress=True, **live)
    print(f"{pf.Config('ddpg', 'path', curriculum).label}: {r['train_steps']} steps in {r['train_seconds']:.0f} s; "
          f"evaluation: path covered {r['metrics_random']['completion']:.2f} (random), "
          f"{r['metrics_star']['completion']:.2f} (star)")

# %%
# NBVAL_CHECK_OUTPUT
for curriculum, r in runs.items():
    print(f"curriculum={curriculum}: paths switched to random polylines after {r['switch_step'] // live['steps_per_epoch']} epochs")

# %%
fig = pp.reward_curves_figure(
    {"DDPG on UnicyclePath-v0, seed 0": {"curriculum": runs[True]["epoch_reward_per_step"][None],
                                         "no curriculum": runs[False]["epoch_reward_per_step"][None]}},
    warmup_epochs=pf.WARMUP_EPOCHS, lookahead=pf.ENV_KWARGS["lookahead"],
    title=f"live run: {live['epochs']} epochs of {live['steps_per_epoch']} steps")
save_figure(fig, "04_curriculum_live")
fig

# %% [markdown]
# During the warm-up the curriculum run earns more per step than the run on random paths: the line is an easier
# task. That alone says nothing about the curriculum's use: what counts is how the agent does *after* the switch,
# and on paths it never trained on. One short seed cannot tell; the committed full runs (`pathrl reproduce
# path-following`: 40 epochs of 1000 steps, 3 seeds per configuration, PPO and DDPG) can. The top row is the
# training episodes (the paper's Figure 3), the bottom row the deterministic policy evaluated at the end of each
# epoch (on the line during the warm-up, then on random polylines); the tables evaluate the final policies:

# %%
configs = [pf.Config(algo, "path", curriculum) for algo in ("ppo", "ddpg") for curriculum in (True, False)]
full = saved_runs.find_configs(configs)
print("committed:", "; ".join(f"{c.label}: {len(rs)} seeds" for c, rs in full.items())
      or "nothing yet (run `pathrl reproduce path-following`)")
if full:
    curves = {}
    for key, what in (("epoch_reward_per_step", "training episodes"), ("epoch_det_reward_per_step", "deterministic")):
        for c, rs in full.items():
            panel = curves.setdefault(f"{c.algo.upper()}, {what}", {})
            panel["curriculum" if c.curriculum else "no curriculum"] = np.stack([r[key] for r in rs])
    fig = pp.reward_curves_figure(curves, warmup_epochs=pf.WARMUP_EPOCHS, lookahead=pf.ENV_KWARGS["lookahead"],
                                  title="committed full runs (results/path_following)", ncols=2)
    save_figure(fig, "04_curriculum_full")
    display(fig, Markdown(pp.metrics_markdown(saved_runs.results_of(full, ["path"]), list(full))))

# %% [markdown]
# The paper claims the curriculum "still allows the algorithms to converge, particularly for DDPG which is more
# brittle to converge". In the committed runs (3 seeds of 4e4 steps each) it matters for DDPG. With the curriculum,
# DDPG's deterministic policy earns about 9 per step by epoch 5, keeps it after the switch to random polylines, and
# every seed finishes every random and star evaluation path. Without it, DDPG learns more slowly and its seeds
# spread widely (the band): one seed finishes only 70% of the random paths. PPO learns neither way in this budget
# (its reward per step stays near or below zero, and it finishes no path; notebook 03 gives it five times the steps).
# So here the curriculum speeds up and steadies the algorithm that learns; it does not rescue one that does not.
# Read the spread too: with 3 seeds, a difference smaller than the band is not shown by these runs.
#
# So the course's second round ran the curriculum again as an ablation (`pathrl reproduce path-following --ablation
# curriculum`): the paper's settings this time (Spinning Up's PPO and DDPG, 15 warm-up epochs of 4000 steps, then 35
# epochs on random polylines, the field's edge a wall), 10 seeds per cell, and the difference with its 95% bootstrap
# interval. Without the curriculum the agent trains on random polylines from the first step. The figure and tables
# below are read from its committed runs; nothing is trained here.

# %%
cur_fig, cur_lines = ab.committed_curriculum()  # the committed runs, at their full budget in every mode
if cur_fig is None:
    print("no committed curriculum runs (run `pathrl reproduce path-following --ablation curriculum --jobs 2`)")
else:
    save_figure(cur_fig, "04_curriculum_10_seeds")
    display(cur_fig, Markdown("\n".join(cur_lines)))

# %% [markdown]
# At the paper's budget the curriculum makes no measurable difference. With it and without it, DDPG finishes every
# random polyline and every star of its evaluation at all 10 seeds, and PPO 97% against 99% of the random ones
# (difference -0.02, interval [-0.05, 0.00]). On random polylines after the switch (epochs 16-50, the same epochs for
# both), the training reward per step differs by +0.05 [-0.99, +1.08] for DDPG and -0.32 [-1.49, +0.85] for PPO:
# every interval includes 0. The three-seed difference above came from a budget five times smaller, and had no
# interval. Given $2 \times 10^5$ steps, both algorithms learn random polylines from scratch, so an easier first
# task has nothing left to rescue. A curriculum pays when the hard task cannot be learned directly in the budget. Whether that is the
# case depends on the budget and the task, and only runs with enough seeds can tell. Here, the paper's "still allows
# the algorithms to converge" holds: the curriculum does not hurt. It does not help either.
#
# ## 2. The learned robot beside pure pursuit
#
# Pure pursuit steers on the circular arc through the same target point the agent sees: with the point at
# $(x, y)$ in the robot's frame, the curvature is $\kappa = 2y / (x^2 + y^2)$ and $\omega = u\kappa$, slowing down
# when the point is off to the side (`pathrl.control.pursuit`). It needs no training. On the evaluation paths
# (the same seeds, so the same paths and start poses, for every method):

# %%
# NBVAL_CHECK_OUTPUT
pursuit = pf.classical_run("path", n_eval_random=5, n_eval_star=3)  # no training: the same in every mode
for kind in ("random", "star"):
    m = pursuit[f"metrics_{kind}"]
    print(f"pure pursuit, {kind:6s}: completion rate {m['completion_rate']:.2f}, mean CTE {m['mean_cte']:.3f} m, "
          f"time to finish {m['time_to_finish']:.1f} s, reward per step {m['reward_per_step']:.2f}")

# %% [markdown]
# The animation shows the first random-polyline episode and the first star episode of DDPG trained with the
# curriculum (the committed full run of seed 0 when there is one, else the live run above) beside pure pursuit
# on the same path from the same start. The red arrow is the robot and its heading; the grey line the path, which
# starts at the black triangle.

# %%
committed = saved_runs.find_runs("ddpg", "path", True)
rl = committed[0] if committed else runs[True]
where = f"seed 0, {rl['train_steps']} steps" + ("" if committed else ", live")
anim = animate_episodes(cp.comparison_episodes(rl, pursuit, f"DDPG ({where})", "pure pursuit"), frames=120, ncols=2)
html = anim.to_html()  # SVG panels and a few lines of JavaScript: a few kB, no external URL
save_figure(anim.figure, "04_episodes")
HTML(html)

# %% [markdown]
# DDPG follows the path about as closely as pure pursuit (committed evaluation on 20 random polylines: a mean
# cross-track error of 0.030 m against 0.034 m) but takes about three times as long (57 s against 18 s), and yet it
# earns about twice the reward per step (10.4 against 5.4). Eq. 9 pays for every step spent facing a close target and
# nothing for progress, so a slow robot that hugs its target maximises the return; pure pursuit was built to follow
# the path, not to maximise Eq. 9. The agent optimises the reward we wrote, which is not quite the task we meant.

# %% [markdown]
# ## 3. Choosing the gains yourself: `UnicyclePID-v0`
#
# The paper's second formulation hands the steering to a PID controller and lets the agent choose its gains
# $K = (K_p, K_i, K_d)$ at every step. A point $\epsilon$ ahead of the robot has signed cross-track error $e$; the
# controller mixes the path's normal $V_p$ and tangent $V_f$,
#
# $$V_{final} = -C_K(e)\, V_p + V_f, \qquad C_K(e) = K_p e + K_i \int e\, dt + K_d \frac{de}{dt} \qquad (12)$$
#
# and feedback linearisation turns the point's velocity $(\dot x_p, \dot y_p)$ (along $V_{final}$, at 0.6 m/s) into
# the unicycle's
#
# $$u = \dot x_p \cos\theta + \dot y_p \sin\theta, \qquad \omega = \frac{-\dot x_p \sin\theta + \dot y_p \cos\theta}{\epsilon} \qquad (13, 14)$$
#
# The env's actions are in $[-1, 1]^3$, mapped linearly onto $K_p \in [0, 5]$, $K_i \in [0, 2]$, $K_d \in [0, 1]$;
# `cp.pid_rollout` maps the gains you choose back onto actions and runs one episode with them held fixed:

# %%
# NBVAL_CHECK_OUTPUT
for kp in (0.0, 0.5, 1.0, 2.0, 5.0):
    m, _ = cp.pid_rollout(kp, 0.0, 0.0, path="star", seed=0)
    print(f"K = ({kp:.1f}, 0, 0): finished {m['finished']}, mean CTE {m['mean_cte']:.4f} m, "
          f"max CTE {m['max_cte']:.4f} m, {m['length']} steps")

# %% [markdown]
# With $K_p = 0$ the point only moves along the path's tangent: after each corner it keeps whatever offset it had,
# and the error never shrinks. Any $K_p > 0$ pulls it back, faster the larger $K_p$. The fixed gains of the
# classical baseline, `DEFAULT_GAINS` $= (5, 0, 0.3)$, were chosen on 20 random polylines. Try others (live in
# JupyterLab); the shaded part of the right plot is the drive to the path's start:

# %%
metrics, fig = cp.pid_rollout(*DEFAULT_GAINS, path="star", seed=0)
print(f"K = {DEFAULT_GAINS}: mean CTE {metrics['mean_cte']:.4f} m, time to finish {metrics['time_to_finish']:.1f} s")
save_figure(fig, "04_pid_rollout")
fig

# %%
cp.pid_panel(path="star", seed=0)

# %% [markdown]
# An RL agent on this env has an easier job than on `UnicyclePath-v0` (the controller already steers towards the
# path) but also less freedom: the point moves at a fixed 0.6 m/s, and the agent steers only through how strongly
# the controller reacts to the error. The committed results compare agents choosing gains (PPO with and without
# the curriculum, DDPG with it) against the fixed gains:

# %%
full_pid = saved_runs.find_configs([c for c in pf.CONFIGS if c.env == "pid"])
if full_pid:
    display(Markdown(pp.metrics_markdown(saved_runs.results_of(full_pid, ["pid"]), list(full_pid))))
else:
    print("no committed full results in results/path_following/ yet: run `pathrl reproduce path-following`")

# %% [markdown]
# Every method finishes every path here: the controller does the steering, and the agent only tunes it. The gains
# are not worthless, though. The fixed gains keep the point closest to the path (a mean cross-track error of about
# 0.003 m), PPO's gains come next and DDPG's last; and PPO, which learned nothing on `UnicyclePath-v0` in the same
# budget, reaches the fixed gains' reward per step here. The easier formulation is easier to learn, and a
# classical controller tuned by hand is still hard to beat on it.
#
# ## Exercises
#
# Continue with [`exercises/04_curriculum.ipynb`](../exercises/04_curriculum.ipynb): compute what the robot sees,
# the lookahead targets on a path (Eq. 10) and their coordinates in the robot's frame (Eq. 11), the observation
# that stays the same while the curriculum changes the paths.
