"""A unicycle steered by a PID path controller whose gains are the actions, from the
path-following paper (Section II.B, Fig. 2, Eqs. 12-14).

### Description
A holonomic point sits ``epsilon`` ahead of the robot. ``e`` is its signed cross-track error to
the path (positive to the left of the path's direction). A PID controller ``C_K(e)`` with gains
``K = (K_p, K_i, K_d)`` mixes the path's normal ``V_p`` and its tangent ``V_f`` (Eq. 12)::

    V_final = -C_K(e) V_p + V_f,     C_K(e) = K_p e + K_i \\int e dt + K_d de/dt

The normalised ``V_final`` scaled by ``speed`` is the point's velocity ``(xdot_p, ydot_p)``, and
feedback linearisation gives the robot's velocities (Eqs. 13-14)::

    u     = xdot_p cos(theta) + ydot_p sin(theta)
    omega = (-xdot_p sin(theta) + ydot_p cos(theta)) / epsilon

The agent chooses the gains at every step. The integral and the previous error persist across
steps (they are reset only with the episode), so the gains act: unlike the authors' public
code, which reset them at every step. Before the point reaches the path, the reference is the
straight line from where it started to the beginning of the path.

### Dynamics
Eqs. 1-3 with Euler steps of ``dt``, as in ``UnicyclePath-v0``.

### Action space
``Box(-1, 1, (3,), float32)``, mapped linearly to ``K_p`` in ``kp_range`` ([0, 5]), ``K_i`` in
``ki_range`` ([0, 2]) and ``K_d`` in ``kd_range`` ([0, 1]); all ranges are non-negative.

### Observation space
``Box(-2 w, 2 w, (2 n_targets + 2,), float32)``: the targets in the robot's frame (Eq. 11),
then ``e`` and the clipped integral of ``e``.

### Reward
Eq. 9, as in ``UnicyclePath-v0``, with ``omega`` from Eq. 14; so is the optional progress term
``progress_reward`` (default 0), scaled by ``u_max = speed`` (Eqs. 13-14 give ``|u| <= speed``).

### Starting state, episode end
As in ``UnicyclePath-v0``, the exit rule ``on_leave`` included (with ``"clamp"`` the robot is
held in the field; the holonomic point may stand ``epsilon`` outside it).

### Arguments
Those of ``UnicyclePath-v0`` except the velocity ranges, plus ``epsilon=0.1``, ``speed=0.6``,
``kp_range=(0, 5)``, ``ki_range=(0, 2)``, ``kd_range=(0, 1)``, ``integral_limit=5``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from pathrl._checks import check_action, check_interval, check_positive
from pathrl.envs._path_env import PathFollowingEnv, to_range, to_ranges


def pid_velocities(e: float, e_integral: float, e_rate: float, gains, normal, tangent, speed: float,
                   epsilon: float, cs) -> tuple[float, float]:
    """Eqs. 12-14: the unicycle's ``(u, omega)`` under the PID path controller.

    Eq. 12: ``V_final = -C_K(e) V_p + V_f`` with ``C_K(e) = K_p e + K_i \\int e dt + K_d de/dt``;
    its unit direction times ``speed`` is the velocity ``(xdot_p, ydot_p)`` of the point ``epsilon``
    ahead of the robot. Eqs. 13-14 (feedback linearisation) turn it into the robot's velocities,
    ``u = xdot_p cos(theta) + ydot_p sin(theta)``, ``omega = (-xdot_p sin(theta) + ydot_p cos(theta)) / epsilon``.
    ``cs`` is ``(cos theta, sin theta)``; one function for the three equations, because the env
    calls it every step.
    """
    kp, ki, kd = gains
    c = kp * e + ki * e_integral + kd * e_rate  # C_K(e)
    vx, vy = -c * normal[0] + tangent[0], -c * normal[1] + tangent[1]  # V_final, Eq. 12
    n = math.hypot(vx, vy)
    xdot, ydot = speed * (vx / n), speed * (vy / n)
    cos_t, sin_t = cs
    return xdot * cos_t + ydot * sin_t, (-xdot * sin_t + ydot * cos_t) / epsilon  # Eqs. 13-14


class UnicyclePIDEnv(PathFollowingEnv):
    """PID-gains path following (see the module docstring)."""

    n_extra_obs = 2
    __slots__ = ("_approach_line", "_e_prev", "_e_int")  # per-step state (see PathFollowingEnv)

    def __init__(
        self,
        path="random",
        epsilon: float = 0.1,
        speed: float = 0.6,
        kp_range=(0.0, 5.0),
        ki_range=(0.0, 2.0),
        kd_range=(0.0, 1.0),
        integral_limit: float = 5.0,
        **kwargs,
    ):
        self.epsilon = check_positive("epsilon", epsilon)
        self.speed = check_positive("speed", speed)
        self.gain_ranges = tuple(
            check_interval(name, r, low=0.0)
            for name, r in (("kp_range", kp_range), ("ki_range", ki_range), ("kd_range", kd_range))
        )
        self.integral_limit = check_positive("integral_limit", integral_limit)
        super().__init__(path=path, **kwargs)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._approach_line = None  # the approach as (ox, oy, length, tangent, normal), set at reset
        self._e_prev = 0.0
        self._e_int = 0.0

    @property
    def u_max(self) -> float:
        """``speed``: the point moves at ``speed``, so Eq. 13 gives ``|u| <= speed``."""
        return self.speed

    def tracked_point(self) -> tuple[float, float]:
        """The holonomic point ``epsilon`` ahead of the robot."""
        x, y, _ = self._pose
        c, s = self._cs
        return x + self.epsilon * c, y + self.epsilon * s

    def reference(self):
        """``(e, V_p, V_f)``: the signed error of the point, and the path's normal and tangent at
        the nearest path point the tracker found for it (on the approach line before the path)."""
        pose, h = self._tracked  # kept by the last tracker update, unless the pose was set since
        if pose is not self._pose:
            h = self.tracked_point()
        hx, hy = h
        tracker = self.tracker
        if tracker.started:
            return self.path._local_frame(hx, hy, tracker.foot)
        # the approach is one segment: the foot of the point on it (``approach._project``), then
        # the error there (``approach._local_frame``), with the segment's constants kept at reset
        ox, oy, length, tangent, normal = self._approach_line
        tx, ty = tangent
        nx, ny = normal
        s = 0.0 + (hx - ox) * tx + (hy - oy) * ty
        s = 0.0 if s < 0.0 else (length if s > length else s)
        return (hx - ox - s * tx) * nx + (hy - oy - s * ty) * ny, normal, tangent

    def gains(self, action) -> np.ndarray:
        """``(K_p, K_i, K_d)`` for a policy action in [-1, 1]^3."""
        return np.array(to_ranges(check_action(action, (3,)), self.gain_ranges))

    def on_reset(self) -> None:
        (hx, hy), (px, py) = self.tracked_point(), self.path.point_at(0.0)
        far = math.hypot(hx - px, hy - py) > 1e-9
        (ox, oy), (ex, ey) = ((hx, hy), (px, py)) if far else ((hx - 1e-3, hy - 1e-3), (hx, hy))
        # the one segment of ``Path([(ox, oy), (ex, ey)])``, computed as Path computes it
        dx, dy = ex - ox, ey - oy
        length = float(np.hypot(dx, dy))
        tx, ty = dx / length, dy / length
        self._approach_line = (ox, oy, length, (tx, ty), (-ty, tx))
        self._e_prev, _, _ = self.reference()
        self._e_int = 0.0

    def extra_obs(self) -> list[float]:
        return [self._e_prev, self._e_int]

    def velocities(self, action):
        a_p, a_i, a_d = check_action(action, (3,))
        (lo_p, hi_p), (lo_i, hi_i), (lo_d, hi_d) = self.gain_ranges
        k = [to_range(a_p, lo_p, hi_p), to_range(a_i, lo_i, hi_i), to_range(a_d, lo_d, hi_d)]  # as self.gains(action)
        e, normal, tangent = self.reference()
        lim, dt = self.integral_limit, self.dt
        e_int = self._e_int + e * dt
        self._e_int = e_int = -lim if e_int < -lim else (lim if e_int > lim else e_int)
        e_rate = (e - self._e_prev) / dt
        self._e_prev = e
        u, omega = pid_velocities(e, e_int, e_rate, k, normal, tangent, self.speed, self.epsilon, self._cs)
        return u, omega, {"gains": k, "cross_track_error_point": e}
