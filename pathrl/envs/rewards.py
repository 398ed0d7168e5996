"""The two rewards of the course, as pure vectorised functions over NumPy arrays.

The environments call these functions, and so do the plots, the widgets and the exercises'
checks, so there is one definition of each reward.
"""

from __future__ import annotations

import math

import numpy as np

from pathrl._backend import ARRAY, SCALAR

#: Goal positions of the PPS paper's double integrator (Table 1): G1 is near and worth 1,
#: G2 is far and worth 2.
G1 = (-2.5, 0.0)
G2 = (6.0, 0.0)

#: alpha of Eq. 9 of the path-following paper.
ALPHA = 10.0


def _two_goal(x, v, g1, g2, w1, w2, m):
    d1 = m.hypot(x - g1[0], v - g1[1])
    d2 = m.hypot(x - g2[0], v - g2[1])
    return m.maximum(w1 * (1.0 - m.tanh(d1)), w2 * (1.0 - m.tanh(d2)))


def two_goal_reward(states, g1=G1, g2=G2, w1: float = 1.0, w2: float = 2.0) -> np.ndarray:
    """Reward of Table 1 of the PPS paper: ``max(w1 (1 - tanh|X - G1|), w2 (1 - tanh|X - G2|))``.

    ``states`` has shape ``(..., 2)`` (position, velocity); the norm is Euclidean over both
    components, with ``G = (g, 0)`` goals given as pairs. The result has shape ``states.shape[:-1]``.
    With the defaults, the peak at G1 is 1 and the peak at G2 is 2.
    """
    X = np.asarray(states, dtype=np.float64)
    if X.shape[-1:] != (2,):
        raise ValueError(f"states must have shape (..., 2), got {X.shape}")
    return _two_goal(X[..., 0], X[..., 1], g1, g2, w1, w2, ARRAY)


def two_goal_reward_scalar(x: float, v: float, g1=G1, g2=G2, w1: float = 1.0, w2: float = 2.0) -> float:
    """:func:`two_goal_reward` of one state ``(x, v)``, with ``math`` (the env's fast path)."""
    return _two_goal(x, v, g1, g2, w1, w2, SCALAR)


def _eq9_terms(theta, d, omega, alpha, m):
    theta_p = m.minimum(2.0 * m.abs(theta), math.pi)
    d2 = d * d
    r_direction = math.pi - 2.0 * theta_p
    r_distance = m.where(d2 * alpha <= 1.0, alpha, 1.0 / m.maximum(d2, 1e-300)) * m.cos(theta_p)
    r_rotation = -m.abs(omega)
    return r_direction, r_distance, r_rotation


def reward_terms(theta, d_goal, omega, alpha: float = ALPHA):
    """The three terms of Eq. 9 of the path-following paper, as a tuple of arrays.

    ``theta`` is the heading to the target in the robot's frame (radians, in [-pi, pi]),
    ``d_goal`` the distance to the target and ``omega`` the rotational velocity::

        theta'      = min(2 |theta|, pi)
        R_direction = pi - 2 theta'
        R_distance  = min(1 / d_goal^2, alpha) cos(theta')
        R_rotation  = -|omega|
    """
    theta, d, omega = (np.asarray(a, dtype=np.float64) for a in (theta, d_goal, omega))
    return _eq9_terms(theta, d, omega, alpha, ARRAY)


def path_following_reward(
    theta,
    d_goal,
    omega,
    alpha: float = ALPHA,
    direction: bool = True,
    distance: bool = True,
    rotation: bool = True,
) -> np.ndarray:
    """R_total of Eq. 9 of the path-following paper: direction + distance + rotation.

    The flags switch single terms off (for the reward-shaping notebook); with all three on this
    is Eq. 9 exactly. Its maximum is ``alpha + pi``, reached when the robot faces a target
    closer than ``1/sqrt(alpha)`` and does not rotate.
    """
    r_dir, r_dist, r_rot = reward_terms(theta, d_goal, omega, alpha)
    return direction * r_dir + distance * r_dist + rotation * r_rot


def _eq9(theta, d, omega, alpha, rotation, m):
    """R_total of Eq. 9 on the namespace ``m`` of :mod:`pathrl._backend`; ``rotation`` (a Python
    bool) keeps R_rotation. The path-following envs call it on floats, the fused JAX env
    (:mod:`pathrl.rl.fused.unicycle_env`) on ``jax.numpy``."""
    r_dir, r_dist, r_rot = _eq9_terms(theta, d, omega, alpha, m)
    return r_dir + r_dist + (r_rot if rotation else 0.0)


def path_following_reward_scalar(theta: float, d_goal: float, omega: float, alpha: float = ALPHA,
                                 rotation: bool = True) -> float:
    """:func:`path_following_reward` for one step, with ``math``."""
    return _eq9(theta, d_goal, omega, alpha, rotation, SCALAR)


def heading_to(target_rel) -> np.ndarray:
    """Heading of a target given in the robot's frame (Eq. 11): ``atan2(y, x)`` in [-pi, pi]."""
    t = np.asarray(target_rel, dtype=np.float64)
    return np.arctan2(t[..., 1], t[..., 0])
