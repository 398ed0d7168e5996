"""Stable Baselines 2's DDPG observation clip on the sbx (JAX) backend.

SB2's DDPG fed its networks ``tf.clip_by_value(normalize(obs, obs_rms), *observation_range)``
with ``observation_range=(-5., 5.)`` and no normalisation by default
(``stable_baselines/ddpg/ddpg.py`` lines 201-202 and 356-359 at commit 259f278), while its replay
buffer kept the raw observations (line 919). On SB3 the clip is a features extractor,
:class:`pathrl.rl.agents.ClippedObservation`. sbx's flax policies take no features extractor, so
here the clip sits at the two places observations enter the networks: the replay buffer's samples
(every actor, critic and target update) and :meth:`predict` (acting, in training and evaluation).
The buffer still stores the raw observations, and the callbacks (coverage) still see them.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

from pathrl._checks import check_real


class ClippingReplayBuffer(ReplayBuffer):
    """SB3's replay buffer whose samples have their observations clipped to ``[low, high]``
    (pass ``replay_buffer_kwargs=dict(low=..., high=...)``); what it stores stays raw."""

    def __init__(self, *args, low: float = -5.0, high: float = 5.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.low, self.high = _bounds(low, high)

    def sample(self, batch_size, env=None):
        data = super().sample(batch_size, env)
        return data._replace(observations=data.observations.clamp(self.low, self.high),
                             next_observations=data.next_observations.clamp(self.low, self.high))


class _ClippedPredict:
    """``model.predict`` with the observation clipped first (picklable, unlike a closure)."""

    def __init__(self, predict, low: float, high: float):
        self.predict, self.low, self.high = predict, low, high

    def __call__(self, observation, *args, **kwargs):
        return self.predict(np.clip(observation, self.low, self.high), *args, **kwargs)


def _bounds(low, high) -> tuple[float, float]:
    low, high = check_real("low", low), check_real("high", high)
    if not low < high:
        raise ValueError(f"low must be < high, got low={low}, high={high}")
    return low, high


def sbx_clip_kwargs(low: float, high: float) -> dict:
    """The constructor arguments that clip the observations an off-policy sbx agent learns from."""
    low, high = _bounds(low, high)
    return {"replay_buffer_class": ClippingReplayBuffer, "replay_buffer_kwargs": {"low": low, "high": high}}


def clip_predictions(model, low: float, high: float):
    """Make ``model`` act on observations clipped to ``[low, high]`` (its ``predict``, which SB3's
    and sbx's rollout collection call too). Returns ``model``."""
    low, high = _bounds(low, high)
    model.predict = _ClippedPredict(model.predict, low, high)
    return model
