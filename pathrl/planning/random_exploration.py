"""Uniform-random-action exploration of the double integrator: the baselines of Table 2.

The PPS paper (Section 3) compares the coverage of the RRT's data with the data that D-RL
algorithms collect in 10^5 env steps of 100-step episodes from ``(0, 0)``, with and without
*exploring starts* (the initial state drawn uniformly in the state box). Acting uniformly at
random is the no-learning version of that exploration, printed beside the paper's D-RL figures
(15.5-20.8% without exploring starts, 59-61% with them) by ``benchmarks/coverage.py``. Without
exploring starts it lands in the paper's range (about 19%); with them it covers more than the
paper's D-RL agents (about 89%), which leave the uniform starts to gather at the goals.

The episodes run side by side through the env's own vectorised
:func:`~pathrl.envs.double_integrator.dynamics`, which is what
``gymnasium.make("pathrl/DoubleIntegrator-v0")`` steps (the tests check that both give the same
states for the same actions).
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_int
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits, dynamics


def random_action_states(
    n_steps: int,
    seed: int | np.random.Generator = 0,
    exploring_starts: bool = False,
    episode_length: int = 100,
    dt: float = 0.1,
    limits: Limits = DEFAULT_LIMITS,
    return_actions: bool = False,
):
    """States seen by an agent acting uniformly at random for ``n_steps`` env steps.

    Episodes of ``episode_length`` steps start at ``(0, 0)``, or uniformly in the state box with
    ``exploring_starts=True``; actions are uniform in [-1, 1] (force ``u = a u_max``). Returns the
    ``(n_steps, 2)`` observations the agent acted on, episode starts included, in order (episode
    by episode); the last episode is cut short if ``episode_length`` does not divide ``n_steps``.
    Deterministic for a given ``seed`` (an int or a Generator to draw from). With
    ``return_actions``, also returns the ``(n_steps,)`` actions in [-1, 1] taken in those states.
    """
    n_steps = check_int("n_steps", n_steps, low=1)
    episode_length = check_int("episode_length", episode_length, low=1)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(check_int("seed", seed, low=0))
    n_episodes = -(-n_steps // episode_length)
    if exploring_starts:
        x = rng.uniform(limits.state_low, limits.state_high, size=(n_episodes, 2))
    else:
        x = np.zeros((n_episodes, 2))
    actions = rng.uniform(-1.0, 1.0, size=(n_episodes, episode_length))
    states = np.empty((n_episodes, episode_length, 2))
    for t in range(episode_length):
        states[:, t] = x
        x = dynamics(x, actions[:, t] * limits.u_max, dt, limits)
    states = states.reshape(-1, 2)[:n_steps]
    return (states, actions.reshape(-1)[:n_steps]) if return_actions else states
