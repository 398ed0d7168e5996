"""A unicycle robot that follows a path with velocity actions, from the path-following paper
(Section II.B, "Reinforcement Learning for Path Following").

### Description
A non-holonomic robot in a square field drives to the beginning of a path and follows it. The
path is a :class:`~pathrl.envs.paths.Path`; the robot is told the target point a lookahead
distance ahead of its progress along the path (progress never moves backwards).

### Dynamics
Eqs. 1-3, ``xdot = u cos(theta)``, ``ydot = u sin(theta)``, ``thetadot = omega``, Euler steps of
``dt`` (0.1 s), see :func:`pathrl.envs._path_env.unicycle_step`.
``info["cross_track_error"]`` is the distance to the path near the robot's progress; the
metrics take the distance to the whole path, :meth:`Path.distance` over the trajectory.

### Action space
``Box(-1, 1, (2,), float32)``, mapped linearly to the forward velocity ``u`` in ``u_range``
([0.2, 1.0]) and the rotational velocity ``omega`` in ``omega_range`` ([-2, 2]).

### Observation space
``Box(-2 w, 2 w, (2 n_targets,), float32)`` with ``w`` the field's width: the target in the
robot's frame (Eq. 11), then ``n_targets - 1`` further targets spaced by the lookahead
(the paper's future work 1).

### Reward
Eq. 9 exactly (:func:`pathrl.envs.rewards.path_following_reward`), with ``theta`` the heading
to the first target in the robot's frame, ``d_goal`` its distance, ``omega`` the commanded
rotational velocity and ``alpha = 10``. Its per-step maximum is ``10 + pi``.

Eq. 9 pays every step near the target and nothing for progress, and the path's end ends the
episode, so creeping at the slowest speed (0.2 m/s) is optimal under it. ``progress_reward``
(default 0: Eq. 9 exactly) adds ``progress_reward * (s_new - s_old) / (u_max dt)`` a step, with
``s`` the tracker's progress along the path (0 until the robot reaches ``p(0)``) and ``u_max``
the largest ``|u|`` of ``u_range``: full speed along the path pays ``progress_reward`` a step.
``info["progress_reward"]`` is the amount paid, ``info["leave_reward"]`` the exit penalty
(below), so that Eq. 9's own reward can be told apart.

### Starting state
A pose uniform in the field (0.5 inside its edges) with a uniform heading; the path is drawn
from the path sampler at every reset (``options={"path": ..., "pose": ...}`` fixes either).

### Episode end
Terminated at the end of the path; truncated after ``max_episode_steps`` steps. At the field's
edge the exit rule ``on_leave`` decides (:class:`~pathrl.envs._path_env.PathFollowingEnv`):
``"terminate"`` (default: the episode ends, with no penalty beyond losing the rest of it; kept as
the default because every committed result and notebook used it), ``"penalty"`` (it ends and the
step also pays ``leave_reward``, by default ``-(10 + pi) / (1 - gamma)``: leaving is then never
better than staying at Eq. 9's worst heading and distance terms) or ``"clamp"`` (the robot is
held inside the field and the episode goes on).
The id is registered with ``max_episode_steps=400``, so gymnasium's TimeLimit ends episodes
made with ``gymnasium.make`` (``gymnasium.make(id, max_episode_steps=N)`` gives N, shorter or
longer); the env made so has no limit of its own, as ``env.unwrapped`` of any gymnasium env. The
class constructed directly truncates at its own ``max_episode_steps``, by default the same 400
(``None``: no limit).

### Arguments
``path="random"`` (``"line"``, ``"random"``, ``"star"``, a Path or a callable ``rng -> Path``;
switch it between episodes with ``env.set_path_sampler``), ``lookahead=0.5``, ``n_targets=1``,
``alpha=10``, ``field=(-5, 5)``, ``dt=0.1``, ``u_range=(0.2, 1.0)``, ``omega_range=(-2, 2)``,
``goal_tolerance=0.3``, ``max_episode_steps=400``, ``rotation_penalty=True`` (False drops
Eq. 9's R_rotation, for the reward-shaping notebook), ``on_leave="terminate"`` (``"penalty"``,
``"clamp"``), ``gamma=0.99`` (only sets the default ``leave_reward``), ``leave_reward=None``,
``progress_reward=0`` (>= 0; the progress term above), ``render_mode=None``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pathrl._checks import check_action, check_interval
from pathrl.envs._path_env import PathFollowingEnv, to_range


class UnicyclePathEnv(PathFollowingEnv):
    """Velocity-action path following (see the module docstring)."""

    def __init__(self, path="random", u_range=(0.2, 1.0), omega_range=(-2.0, 2.0), **kwargs):
        self.u_range = check_interval("u_range", u_range)
        self.omega_range = check_interval("omega_range", omega_range)
        super().__init__(path=path, **kwargs)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    @property
    def u_max(self) -> float:
        """The largest ``|u|`` of ``u_range``."""
        return max(abs(self.u_range[0]), abs(self.u_range[1]))

    def velocities(self, action):
        a_u, a_omega = check_action(action, (2,))
        (lo_u, hi_u), (lo_w, hi_w) = self.u_range, self.omega_range
        return to_range(a_u, lo_u, hi_u), to_range(a_omega, lo_w, hi_w), {}
