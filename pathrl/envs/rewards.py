"""The two rewards of the course, as pure vectorised functions over NumPy arrays.

The environments call these functions, and so do the plots, the widgets and the exercises'
checks, so there is one definition of each reward.
"""

from __future__ import annotations

import numpy as np

#: Goal positions of the PPS paper's double integrator (Table 1): G1 is near and worth 1,
#: G2 is far and worth 2.
G1 = (-2.5, 0.0)
G2 = (6.0, 0.0)

#: alpha of Eq. 9 of the path-following paper.
ALPHA = 10.0


def two_goal_reward(states, g1=G1, g2=G2, w1: float = 1.0, w2: float = 2.0) -> np.ndarray:
    """Reward of Table 1 of the PPS paper: ``max(w1 (1 - tanh|X - G1|), w2 (1 - tanh|X - G2|))``.

    ``states`` has shape ``(..., 2)`` (position, velocity); the norm is Euclidean over both
    components, with ``G = (g, 0)`` goals given as pairs. The result has shape ``states.shape[:-1]``.
    With the defaults, the peak at G1 is 1 and the peak at G2 is 2.
    """
    X = np.asarray(states, dtype=np.float64)
    if X.shape[-1:] != (2,):
        raise ValueError(f"states must have shape (..., 2), got {X.shape}")
    d1 = np.linalg.norm(X - np.asarray(g1, dtype=np.float64), axis=-1)
    d2 = np.linalg.norm(X - np.asarray(g2, dtype=np.float64), axis=-1)
    return np.maximum(w1 * (1.0 - np.tanh(d1)), w2 * (1.0 - np.tanh(d2)))


def reward_terms(theta, d_goal, omega, alpha: float = ALPHA):
    """The three terms of Eq. 9 of the path-following paper, as a tuple of arrays.

    ``theta`` is the heading to the target in the robot's frame (radians, in [-pi, pi]),
    ``d_goal`` the distance to the target and ``omega`` the rotational velocity::

        theta'      = min(2 |theta|, pi)
        R_direction = pi - 2 theta'
        R_distance  = min(1 / d_goal^2, alpha) cos(theta')
        R_rotation  = -|omega|
    """
    theta = np.asarray(theta, dtype=np.float64)
    d = np.asarray(d_goal, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    theta_p = np.minimum(2.0 * np.abs(theta), np.pi)
    with np.errstate(divide="ignore"):
        inv_d2 = np.where(d > 0, 1.0 / np.square(np.where(d > 0, d, 1.0)), np.inf)
    r_direction = np.pi - 2.0 * theta_p
    r_distance = np.minimum(inv_d2, alpha) * np.cos(theta_p)
    r_rotation = -np.abs(omega)
    return r_direction, r_distance, r_rotation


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


def heading_to(target_rel) -> np.ndarray:
    """Heading of a target given in the robot's frame (Eq. 11): ``atan2(y, x)`` in [-pi, pi]."""
    t = np.asarray(target_rel, dtype=np.float64)
    return np.arctan2(t[..., 1], t[..., 0])
