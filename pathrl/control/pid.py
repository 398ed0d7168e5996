"""Fixed PID gains: the classical baseline on ``UnicyclePID-v0`` (path-following paper, Eqs. 12-14).

``UnicyclePID-v0``'s agent chooses the gains ``K = (K_p, K_i, K_d)`` of the path controller at
every step. The classical controller keeps them constant. :class:`FixedGains` has SB3's
``predict(obs, deterministic=True) -> (action, None)`` interface and returns the env's ``[-1, 1]``
action for the chosen gains, so it runs on the same envs, paths and seeds as the RL policies.
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_real
from pathrl.control.pursuit import to_unit

#: Gains chosen on 20 random polylines (seeds 1000-1019, disjoint from the evaluation seeds)
#: from the grid K_p in {0.5, 1, 2, 3, 5}, K_i in {0, 0.2}, K_d in {0, 0.1, 0.3}: the highest
#: completion rate (all 30 triples completed every path), ties broken by the mean cross-track error. See
#: ``benchmarks/path_following.py --tune-pid`` for the search.
DEFAULT_GAINS = (5.0, 0.0, 0.3)


class FixedGains:
    """Constant PID gains as a policy for a ``UnicyclePID-v0`` env.

    ``gain_ranges`` are the env's ``(kp_range, ki_range, kd_range)``; the gains must lie inside.
    """

    def __init__(self, gain_ranges, gains=DEFAULT_GAINS):
        self.gain_ranges = tuple(tuple(map(float, r)) for r in gain_ranges)
        if len(self.gain_ranges) != 3 or len(gains) != 3:
            raise ValueError("gain_ranges and gains must each have three entries (K_p, K_i, K_d)")
        self.gains = np.array(
            [
                check_real(name, g, low=lo, high=hi)
                for name, g, (lo, hi) in zip(("kp", "ki", "kd"), gains, self.gain_ranges)
            ]
        )
        self._action = np.array([to_unit(g, lo, hi) for g, (lo, hi) in zip(self.gains, self.gain_ranges)])

    @classmethod
    def from_env(cls, env, gains=DEFAULT_GAINS) -> FixedGains:
        """Fixed gains for a ``UnicyclePID-v0`` env (wrapped or not)."""
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "gain_ranges"):
            raise ValueError(f"env must be a UnicyclePID-v0 env with gain_ranges, got {base!r}")
        return cls(base.gain_ranges, gains)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: ``(action, None)``, the same action for every observation."""
        obs = np.asarray(obs)
        shape = obs.shape[:-1] + (3,)
        return np.broadcast_to(self._action, shape).astype(np.float32), None
