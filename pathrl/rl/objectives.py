"""The PPO-clip objective and the DDPG target and soft update, as small NumPy functions.

These are teaching versions: the agents themselves come from Stable-Baselines3 (whose PyTorch code
computes the same quantities), while these functions let a notebook plot the clipped objective and
let the exercises check a student's answer against one reference. Everything is float64 and
vectorised over a batch.

- PPO: Eqs. 16-17 of the path-following paper (Schulman et al., 2017, "Proximal Policy
  Optimization Algorithms", Eq. 7).
- DDPG: Lillicrap et al., 2016, "Continuous control with deep reinforcement learning", Algorithm 1
  (the critic's target ``y = r + gamma Q'(s', mu'(s'))`` and the soft target update
  ``theta' <- tau theta + (1 - tau) theta'``); Section III.A of the path-following paper.
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_real

__all__ = ["probability_ratio", "ppo_clip_objective", "ppo_clip_loss", "ddpg_target", "soft_update"]


def _floats(name: str, value) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers, got {value!r}") from None
    return a


def probability_ratio(logp_new, logp_old) -> np.ndarray:
    """Eq. 17 of the path-following paper: ``r_t = pi_new(a_t|s_t) / pi_old(a_t|s_t)``.

    Takes log-probabilities (what a policy network gives) and returns ``exp(logp_new - logp_old)``,
    which is the ratio without forming the two small probabilities.
    """
    return np.exp(_floats("logp_new", logp_new) - _floats("logp_old", logp_old))


def ppo_clip_objective(ratio, advantage, epsilon: float = 0.2) -> np.ndarray:
    """Eq. 16 of the path-following paper, per sample (before the mean over t):

    ``min(r_t A_t, clip(r_t, 1 - epsilon, 1 + epsilon) A_t)``

    ``ratio`` is Eq. 17's ``r_t`` (see :func:`probability_ratio`); ``ratio`` and ``advantage``
    broadcast together. For ``A_t > 0`` the objective stops growing once ``r_t > 1 + epsilon``;
    for ``A_t < 0`` once ``r_t < 1 - epsilon``. ``epsilon`` is in [0, 1); the paper uses 0.2.
    """
    eps = check_real("epsilon", epsilon, low=0.0, high=1.0, high_open=True)
    r = _floats("ratio", ratio)
    if np.any(r < 0):
        raise ValueError("ratio must be >= 0 (it is a ratio of probabilities)")
    a = _floats("advantage", advantage)
    return np.minimum(r * a, np.clip(r, 1.0 - eps, 1.0 + eps) * a)


def ppo_clip_loss(logp_new, logp_old, advantage, epsilon: float = 0.2) -> float:
    """The loss a PPO-clip step minimises: minus the mean of Eq. 16, with Eq. 17's ratio.

    ``-mean_t min(r_t A_t, clip(r_t, 1 - epsilon, 1 + epsilon) A_t)``,
    ``r_t = exp(logp_new - logp_old)``. Returns a Python float.
    """
    obj = ppo_clip_objective(probability_ratio(logp_new, logp_old), advantage, epsilon)
    if obj.size == 0:
        raise ValueError("advantage must contain at least one sample")
    return float(-np.mean(obj))


def ddpg_target(reward, next_q, terminated, gamma: float) -> np.ndarray:
    """The critic's regression target of DDPG (Lillicrap et al., 2016, Algorithm 1):

    ``y = r + gamma (1 - terminated) Q'(s', mu'(s'))``

    ``next_q`` is the target critic's value of the next state under the target actor. A
    terminated transition has no future, so it keeps only its reward; a time-limit truncation is
    *not* terminated and keeps its bootstrap (see DESIGN.md's pitfalls). ``gamma`` is in [0, 1].
    """
    g = check_real("gamma", gamma, low=0.0, high=1.0)
    r = _floats("reward", reward)
    q = _floats("next_q", next_q)
    done = _floats("terminated", terminated)
    if np.any((done != 0) & (done != 1)):
        raise ValueError("terminated must hold booleans (or 0/1)")
    return r + g * (1.0 - done) * q


def soft_update(target, source, tau: float):
    """The soft target-network update of DDPG (Lillicrap et al., 2016, Algorithm 1):

    ``theta_target <- tau theta_source + (1 - tau) theta_target``

    ``target`` and ``source`` are arrays, or dicts (same keys) or lists/tuples (same length) of
    arrays, e.g. a network's parameters by name. Returns *new* arrays in the same structure and
    leaves both inputs unchanged. ``tau`` is in [0, 1]: 0 keeps the target, 1 copies the source.
    """
    t = check_real("tau", tau, low=0.0, high=1.0)

    def mix(tgt, src, where: str):
        if isinstance(tgt, dict):
            if not isinstance(src, dict) or set(src) != set(tgt):
                raise ValueError(f"source{where} must be a dict with the same keys as target{where}")
            return {k: mix(tgt[k], src[k], f"{where}[{k!r}]") for k in tgt}
        if isinstance(tgt, (list, tuple)):
            if not isinstance(src, (list, tuple)) or len(src) != len(tgt):
                raise ValueError(f"source{where} must be a sequence as long as target{where}")
            return type(tgt)(mix(a, b, f"{where}[{i}]") for i, (a, b) in enumerate(zip(tgt, src)))
        a, b = _floats(f"target{where}", tgt), _floats(f"source{where}", src)
        if a.shape != b.shape:
            raise ValueError(f"source{where} has shape {b.shape}, target{where} has shape {a.shape}")
        return t * b + (1.0 - t) * a

    return mix(target, source, "")
