"""Pure pursuit: the classical baseline of the path-following experiments.

Pure pursuit (Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm", CMU-RI-TR-92-01,
1992) steers a unicycle on the circular arc through a lookahead point on the path. With the point
at ``(x, y)`` in the robot's frame (Eq. 11 of the path-following paper), ``L^2 = x^2 + y^2`` and
``alpha = atan2(y, x)`` the heading to it, the arc's curvature is::

    kappa = 2 y / L^2 = 2 sin(alpha) / L,      omega = u kappa

A far point (while the robot drives to the beginning of the path) would give a wide arc that
can leave the field, so ``L`` is capped at ``max_lookahead``: the robot turns as if the point
were ``max_lookahead`` away in the same direction.

The forward velocity is reduced when the point is off to the side, so sharp turns are taken
slowly (a common adaptive-speed rule)::

    u = u_min + (u_max - u_min) max(0, cos alpha)^speed_power

When the point is behind the robot (``|alpha| > pi/2``) the robot turns towards it at the
largest rotational velocity. The tracker sees exactly what the RL agent sees on
``UnicyclePath-v0``: the first target of the observation, the point a lookahead ahead of the
robot's progress along the path. So it runs on the same envs, paths and seeds as the policies.

:class:`PurePursuit` has SB3's ``predict(obs, deterministic=True) -> (action, None)`` interface
and returns actions in the env's ``[-1, 1]`` scale; :meth:`PurePursuit.velocities` gives
``(u, omega)`` in physical units.
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_interval, check_positive


def pure_pursuit(
    target_rel,
    u_range=(0.2, 1.0),
    omega_range=(-2.0, 2.0),
    speed_power: float = 2.0,
    max_lookahead: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """``(u, omega)`` that steer towards ``target_rel`` (shape ``(..., 2)``, robot frame), vectorised.

    ``omega`` is clipped to ``omega_range``; see the module docstring for the law.
    """
    t = np.asarray(target_rel, dtype=np.float64)
    x, y = t[..., 0], t[..., 1]
    dist = np.clip(np.hypot(x, y), 1e-9, max_lookahead)
    alpha = np.arctan2(y, x)
    u_min, u_max = u_range
    u = u_min + (u_max - u_min) * np.maximum(0.0, np.cos(alpha)) ** speed_power
    omega = u * 2.0 * np.sin(alpha) / dist
    behind = np.abs(alpha) > np.pi / 2
    omega = np.where(behind, np.where(y >= 0, np.inf, -np.inf), omega)  # turn towards it at full rate
    return u, np.clip(omega, *omega_range)


def to_unit(value, low: float, high: float):
    """The inverse of :func:`pathrl.envs._path_env.to_range`: [low, high] onto [-1, 1]."""
    return np.clip(2.0 * (np.asarray(value, dtype=np.float64) - low) / (high - low) - 1.0, -1.0, 1.0)


class PurePursuit:
    """A pure-pursuit tracker with a policy's interface, for ``UnicyclePath-v0``.

    ``u_range`` and ``omega_range`` must be the env's (see :meth:`from_env`), so that actions
    in ``[-1, 1]`` map back onto the velocities chosen here.
    """

    def __init__(
        self,
        u_range=(0.2, 1.0),
        omega_range=(-2.0, 2.0),
        speed_power: float = 2.0,
        max_lookahead: float = 1.0,
    ):
        self.u_range = check_interval("u_range", u_range)
        self.omega_range = check_interval("omega_range", omega_range)
        self.speed_power = check_positive("speed_power", speed_power)
        self.max_lookahead = check_positive("max_lookahead", max_lookahead)

    @classmethod
    def from_env(cls, env, **kwargs) -> PurePursuit:
        """A tracker with the velocity ranges of a ``UnicyclePath-v0`` env (wrapped or not)."""
        base = getattr(env, "unwrapped", env)
        if not hasattr(base, "u_range"):
            raise ValueError(f"env must be a UnicyclePath-v0 env with u_range/omega_range, got {base!r}")
        return cls(base.u_range, base.omega_range, **kwargs)

    def velocities(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """``(u, omega)`` for observations ``(..., 2 n_targets)``; only the first target is used."""
        obs = np.asarray(obs, dtype=np.float64)
        return pure_pursuit(
            obs[..., :2], self.u_range, self.omega_range, self.speed_power, self.max_lookahead
        )

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: ``(action, None)`` with the action in the env's [-1, 1] scale."""
        u, omega = self.velocities(obs)
        action = np.stack([to_unit(u, *self.u_range), to_unit(omega, *self.omega_range)], axis=-1)
        return action.astype(np.float32), None
