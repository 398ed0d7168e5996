"""SB3 callbacks for the exploration experiments of the PPS paper.

- :class:`StateRecorder` keeps every state the agent visits during training: the exploration
  data whose coverage Table 2 of the PPS paper reports.
- :class:`EpisodeEvaluator` counts training episodes and, after chosen ones, calls an evaluation
  function: the protocol of Figure 3 ("the evaluation runs are performed towards the end of the
  training process, equally spaced 10 learning episodes apart").

Both work for on-policy (PPO) and off-policy (SAC, DDPG) SB3 algorithms, and for any number of
vectorised envs.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


def _next_states(new_obs, dones, infos) -> np.ndarray:
    """The state each env reached in this step: the terminal observation where an episode ended
    (SB3's VecEnv has already reset that env, so ``new_obs`` holds the next start state)."""
    states = np.array(new_obs, dtype=np.float64, copy=True)
    for i, done in enumerate(dones):
        if done and "terminal_observation" in infos[i]:
            states[i] = infos[i]["terminal_observation"]
    return states


class StateRecorder(BaseCallback):
    """Record the state reached at every training step (``X_{t+1}`` of each transition).

    After ``model.learn(n, callback=rec)``, ``rec.states`` is a float64 array of shape
    ``(n * n_envs, obs_dim)``: one state per env step, in the order they were visited. The start
    states of episodes are not added (each is the next state of no transition), so the count
    matches the number of env steps, as the PPS paper's "10^5 environment steps".
    """

    def __init__(self):
        super().__init__(verbose=0)
        self._chunks: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self._chunks.append(_next_states(self.locals["new_obs"], self.locals["dones"], self.locals["infos"]))
        return True

    @property
    def states(self) -> np.ndarray:
        if not self._chunks:
            return np.zeros((0, 0))
        return np.concatenate(self._chunks, axis=0)


class EpisodeEvaluator(BaseCallback):
    """Call ``evaluate(model)`` after the training episodes numbered in ``at_episodes``.

    Episodes are counted from 1 over all envs. Each result (a dict) is stored in
    ``self.results`` with ``"episode"`` and ``"timestep"`` added. The undiscounted return of every
    finished training episode is kept in ``self.episode_returns``, for learning curves.
    """

    def __init__(self, evaluate: Callable[[object], dict], at_episodes: Iterable[int]):
        super().__init__(verbose=0)
        if not callable(evaluate):
            raise ValueError(f"evaluate must be callable, got {evaluate!r}")
        self.evaluate = evaluate
        self.at_episodes = sorted({int(e) for e in at_episodes})
        if any(e < 1 for e in self.at_episodes):
            raise ValueError(f"at_episodes must be episode numbers >= 1, got {self.at_episodes}")
        self.results: list[dict] = []
        self.episode_returns: list[float] = []
        self._running: np.ndarray | None = None

    def _on_step(self) -> bool:
        rewards = np.asarray(self.locals["rewards"], dtype=np.float64)
        dones = np.asarray(self.locals["dones"], dtype=bool)
        if self._running is None:
            self._running = np.zeros_like(rewards)
        self._running += rewards
        for i in np.flatnonzero(dones):
            self.episode_returns.append(float(self._running[i]))
            self._running[i] = 0.0
            n = len(self.episode_returns)
            if n in self.at_episodes:
                result = dict(self.evaluate(self.model))
                result.update(episode=n, timestep=int(self.num_timesteps))
                self.results.append(result)
        return True
