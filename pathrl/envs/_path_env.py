"""What the two path-following envs share: path sampling, progress, Eq. 9, Eq. 11, rendering.

:class:`PathFollowingEnv` is a base class. A subclass sets its action space and says how an
action becomes the unicycle's velocities ``(u, omega)``; everything else is common.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from pathrl._checks import check_int, check_interval, check_positive
from pathrl.envs._canvas import Canvas
from pathrl.envs.paths import Path, PathTracker, make_sampler
from pathrl.envs.rewards import ALPHA, heading_to, path_following_reward


def unicycle_step(pose, u, omega, dt: float) -> np.ndarray:
    """Eqs. 1-3 of the path-following paper, integrated over ``dt`` with an Euler step.

    ``pose`` is ``(..., 3)`` = (x, y, theta); the new heading is wrapped to [-pi, pi).
    Vectorised over leading axes.
    """
    P = np.asarray(pose, dtype=np.float64)
    x, y, th = P[..., 0], P[..., 1], P[..., 2]
    x = x + np.asarray(u) * np.cos(th) * dt
    y = y + np.asarray(u) * np.sin(th) * dt
    th = np.mod(th + np.asarray(omega) * dt + np.pi, 2 * np.pi) - np.pi
    return np.stack(np.broadcast_arrays(x, y, th), axis=-1)


def to_robot_frame(pose, points) -> np.ndarray:
    """Eq. 11: points ``(n, 2)`` in the robot's frame, ``M(-theta) (p - p_robot)``."""
    pose = np.asarray(pose, dtype=np.float64)
    d = np.asarray(points, dtype=np.float64) - pose[:2]
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def to_range(a, low: float, high: float):
    """Map a policy action in [-1, 1] (clipped) linearly onto [low, high]."""
    a = np.clip(a, -1.0, 1.0)
    return low + 0.5 * (a + 1.0) * (high - low)


class PathFollowingEnv(gym.Env):
    """Base of ``UnicyclePath-v0`` and ``UnicyclePID-v0``; see their module docstrings."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    n_extra_obs = 0  # observations a subclass appends after the targets

    def __init__(
        self,
        path="random",
        lookahead: float = 0.5,
        n_targets: int = 1,
        alpha: float = ALPHA,
        field=(-5.0, 5.0),
        dt: float = 0.1,
        goal_tolerance: float = 0.3,
        max_episode_steps: int = 400,
        rotation_penalty: bool = True,
        render_mode: str | None = None,
    ):
        self.lookahead = check_positive("lookahead", lookahead)
        self.n_targets = check_int("n_targets", n_targets, low=1, high=32)
        self.alpha = check_positive("alpha", alpha)
        self.field = check_interval("field", field)
        self.dt = check_positive("dt", dt)
        self.goal_tolerance = check_positive("goal_tolerance", goal_tolerance)
        self.max_episode_steps = check_int("max_episode_steps", max_episode_steps, low=1)
        self.rotation_penalty = bool(rotation_penalty)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.set_path_sampler(path)
        span = self.field[1] - self.field[0]
        obs_high = np.full(2 * self.n_targets + self.n_extra_obs, 2.0 * span, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-obs_high, obs_high, dtype=np.float32)
        self.pose = np.zeros(3)
        self.path: Path | None = None
        self.tracker: PathTracker | None = None
        self._t = 0
        self.trajectory: list[np.ndarray] = []

    # ------------------------------------------------------------ path sampling
    def set_path_sampler(self, path) -> None:
        """Switch the paths of the next episodes: ``"line"``, ``"random"``, ``"star"``, a Path, or
        a callable ``rng -> Path``. The curriculum calls this between episodes."""
        self._sampler = make_sampler(path)

    # ------------------------------------------------------------ subclass hooks
    def velocities(self, action) -> tuple[float, float, dict]:
        """``(u, omega, info)`` for a policy action; the subclass defines the action's meaning."""
        raise NotImplementedError

    def extra_obs(self) -> np.ndarray:
        return np.zeros(0)

    def on_reset(self) -> None:
        """Reset subclass state after pose, path and tracker are set."""

    def tracked_point(self) -> np.ndarray:
        """The point whose progress along the path is tracked: the robot's position."""
        return self.pose[:2]

    # ------------------------------------------------------------ gymnasium API
    def _observation(self) -> np.ndarray:
        rel = to_robot_frame(self.pose, self.tracker.targets(self.n_targets)).ravel()
        obs = np.concatenate([rel, self.extra_obs()])
        high = self.observation_space.high
        return np.clip(obs, -high, high).astype(np.float32)

    def target_in_robot_frame(self) -> np.ndarray:
        """The first target point in the robot's frame (Eq. 11)."""
        return to_robot_frame(self.pose, self.tracker.targets(1)[0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.path = options["path"] if "path" in options else self._sampler(self.np_random)
        if not isinstance(self.path, Path):
            raise ValueError(f"the path sampler must return a Path, got {type(self.path).__name__}")
        if "pose" in options:
            self.pose = np.asarray(options["pose"], dtype=np.float64).reshape(3)
        else:
            lo, hi = self.field[0] + 0.5, self.field[1] - 0.5
            xy = self.np_random.uniform(lo, hi, size=2)
            self.pose = np.array([xy[0], xy[1], self.np_random.uniform(-np.pi, np.pi)])
        self.tracker = PathTracker(self.path, self.lookahead, self.goal_tolerance)
        self.tracker.update(self.tracked_point())
        self._t = 0
        self.trajectory = [self.pose.copy()]
        self.on_reset()
        return self._observation(), {"completion": 0.0}

    def step(self, action):
        if self.tracker is None:
            raise RuntimeError("call reset() before step()")
        u, omega, info = self.velocities(action)
        self.pose = unicycle_step(self.pose, u, omega, self.dt)
        self._t += 1
        self.trajectory.append(self.pose.copy())
        self.tracker.update(self.tracked_point())
        rel = self.target_in_robot_frame()
        reward = float(
            path_following_reward(
                heading_to(rel), np.hypot(*rel), omega, self.alpha, rotation=self.rotation_penalty
            )
        )
        out = bool(np.any(self.pose[:2] < self.field[0]) or np.any(self.pose[:2] > self.field[1]))
        terminated = self.tracker.finished or out
        truncated = (not terminated) and self._t >= self.max_episode_steps
        info.update(
            u=float(u),
            omega=float(omega),
            completion=self.tracker.completion,
            finished=self.tracker.finished,
            left_field=out,
            cross_track_error=self.path.distance(self.pose[:2]),
        )
        return self._observation(), reward, bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array" or self.path is None:
            return None
        cv = Canvas(self.field, self.field, 400, 400)
        cv.polyline(self.path.points, (120, 120, 120), 2)
        cv.polyline(np.asarray(self.trajectory)[:, :2], (90, 140, 230), 1)
        cv.disc(self.tracker.targets(1)[0], 4, (220, 50, 50))
        cv.disc(self.pose[:2], 6, (30, 60, 200))
        nose = self.pose[:2] + 0.35 * np.array([np.cos(self.pose[2]), np.sin(self.pose[2])])
        cv.polyline([self.pose[:2], nose], (0, 0, 0), 2)
        return cv.img.copy()

