"""The curriculum callback: a fixed path for n epochs, then random polylines (Section III.C)."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import pathrl  # noqa: F401
from pathrl.envs.paths import fixed_line
from pathrl.rl.curriculum import PAPER_WARMUP_EPOCHS, PathCurriculum

LINE = fixed_line().points


class PathLog(BaseCallback):
    """Records (step, is-the-fixed-line) for every new episode of env 0."""

    def __init__(self):
        super().__init__()
        self.log = []
        self._last = None

    def _on_step(self):
        path = self.training_env.get_attr("path")[0]
        if path is not self._last:
            self._last = path
            line = path.points.shape == LINE.shape and np.allclose(path.points, LINE)
            self.log.append((self.num_timesteps, line))
        return True


def _train(path, warmup_epochs, steps_per_epoch=60, total=600, seed=0):
    env = gym.make("pathrl/UnicyclePath-v0", path=path, max_episode_steps=40)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=seed, device="cpu")
    curr, log = PathCurriculum(steps_per_epoch, warmup_epochs), PathLog()
    model.learn(total, callback=CallbackList([curr, log]))
    return curr, log.log


def test_fixed_path_during_warmup_then_random_polylines():
    curr, log = _train("line", warmup_epochs=3)
    assert curr.switch_step == 3 * 60  # the first step at or past 3 epochs of 60 steps
    assert not curr.in_warmup
    before = [line for step, line in log if step <= curr.switch_step]
    after = [line for step, line in log if step > curr.switch_step + 40]  # the running episode ends
    assert len(before) >= 3 and all(before)
    assert len(after) >= 5 and not any(after)


def test_no_warmup_means_random_polylines_from_the_start():
    curr, log = _train("random", warmup_epochs=0)
    assert curr.switch_step == 0
    assert not any(line for _, line in log)


def test_a_later_learn_call_keeps_the_switch():
    env = gym.make("pathrl/UnicyclePath-v0", path="line", max_episode_steps=40)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    curr = PathCurriculum(50, 2)
    model.learn(128, callback=curr)
    assert curr.switch_step == 100
    model.learn(64, callback=curr, reset_num_timesteps=False)
    assert curr.switch_step == 100


def test_defaults_and_bad_arguments():
    assert PathCurriculum(1000).warmup_epochs == PAPER_WARMUP_EPOCHS == 15
    with pytest.raises(ValueError, match="steps_per_epoch"):
        PathCurriculum(0)
    with pytest.raises(ValueError, match="warmup_epochs"):
        PathCurriculum(100, -1)
