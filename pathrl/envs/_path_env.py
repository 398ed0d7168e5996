"""What the two path-following envs share: path sampling, progress, Eq. 9, Eq. 11, the exit
rule, the optional progress term, rendering.

:class:`PathFollowingEnv` is a base class. A subclass sets its action space and says how an
action becomes the unicycle's velocities ``(u, omega)``; everything else is common. The step
works on floats (see :mod:`pathrl._backend`); the vectorised forms serve plots and exercises.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from pathrl._backend import ARRAY, SCALAR
from pathrl._checks import check_int, check_interval, check_positive, check_real
from pathrl.envs._canvas import Canvas
from pathrl.envs._limits import check_limit
from pathrl.envs.paths import Path, PathTracker, make_sampler
from pathrl.envs.rewards import ALPHA, _eq9

_FLOAT32 = np.dtype(np.float32)  # the observations' dtype
PI, TWO_PI = math.pi, 2.0 * math.pi


def _unicycle(x, y, th, u, omega, dt, m, cs=None):
    """Eqs. 1-3, one Euler step; ``cs`` is ``(cos th, sin th)`` if the caller has them already."""
    c, s = (m.cos(th), m.sin(th)) if cs is None else cs
    x = x + u * c * dt
    y = y + u * s * dt
    th = (th + omega * dt + PI) % TWO_PI - PI
    return x, y, th


def unicycle_step(pose, u, omega, dt: float) -> np.ndarray:
    """Eqs. 1-3 of the path-following paper, integrated over ``dt`` with an Euler step.

    ``pose`` is ``(..., 3)`` = (x, y, theta); the new heading is wrapped to [-pi, pi).
    Vectorised over leading axes.
    """
    P = np.asarray(pose, dtype=np.float64)
    out = _unicycle(P[..., 0], P[..., 1], P[..., 2], np.asarray(u), np.asarray(omega), dt, ARRAY)
    return np.stack(np.broadcast_arrays(*out), axis=-1)


def _eq11(dx, dy, c, s):
    """Eq. 11, ``M(-theta) (dx, dy)`` with ``(c, s) = (cos theta, sin theta)``, on any backend's
    arrays or floats. The step inlines it (:meth:`PathFollowingEnv._relative`: a call per target
    would cost the step about 25 ns); :func:`to_robot_frame` and the fused JAX env call it."""
    return c * dx + s * dy, -s * dx + c * dy


def to_robot_frame(pose, points) -> np.ndarray:
    """Eq. 11: points ``(..., 2)`` in the robot's frame, ``M(-theta) (p - p_robot)``."""
    pose = np.asarray(pose, dtype=np.float64)
    d = np.asarray(points, dtype=np.float64) - pose[:2]
    return np.stack(_eq11(d[..., 0], d[..., 1], np.cos(pose[2]), np.sin(pose[2])), axis=-1)


#: What happens when the robot leaves the field (the ``on_leave`` argument); see
#: :func:`leave_penalty`.
EXIT_RULES = ("terminate", "penalty", "clamp")


def leave_penalty(gamma: float, alpha: float = ALPHA) -> float:
    """The default penalty of ``on_leave="penalty"``: ``-(alpha + pi) / (1 - gamma)``.

    Eq. 9's heading and distance terms pay at least ``-(alpha + pi)`` a step (facing away from a
    target closer than ``1/sqrt(alpha)``), so this is the discounted return to go of the worst
    such steps forever: with it, ending the episode by leaving is worth no more than staying in
    the field at the worst reward of those two terms. (The rotation term can add
    ``-max|omega|`` a step more; the penalty does not count it, as the issue that introduced it
    specified.)
    """
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    return -(float(alpha) + math.pi) / (1.0 - gamma)


#: The ``info`` keys of the reward a step pays beyond Eq. 9 (the exit penalty, the progress
#: term); :func:`extra_reward` sums them.
EXTRA_REWARD_KEYS = ("leave_reward", "progress_reward")


def extra_reward(info) -> float:
    """The part of a step's reward that is not Eq. 9, from its ``info`` (0 for keys it lacks):
    the reward minus this is Eq. 9 alone."""
    return sum(info.get(k, 0.0) for k in EXTRA_REWARD_KEYS)


def to_range(a: float, low: float, high: float) -> float:
    """Map a policy action in [-1, 1] (clipped) linearly onto [low, high]."""
    return low + 0.5 * ((-1.0 if a < -1.0 else (1.0 if a > 1.0 else a)) + 1.0) * (high - low)


def to_ranges(actions, ranges) -> list[float]:
    """:func:`to_range` of each action onto its ``(low, high)`` range, for a whole action vector."""
    lows, highs = zip(*ranges)
    return list(map(to_range, actions, lows, highs))


class PathFollowingEnv(gym.Env):
    """Base of ``UnicyclePath-v0`` and ``UnicyclePID-v0``; see their module docstrings.

    The exit rule, ``on_leave`` (the paper does not say what happens at the field's edge):

    - ``"terminate"`` (the default): the episode ends when the robot leaves the field, with no
      reward beyond that step's. The default because it is what every committed result and
      notebook of this course was made with; but since Eq. 9 can pay about -13 a step, ending
      the episode early can beat turning around, and PPO learns to leave (the exit-trap
      ablation, ``results/path_following/ablations/exit_trap``).
    - ``"penalty"``: the episode ends as above, and the leaving step also pays ``leave_reward``,
      by default :func:`leave_penalty` ``(gamma) = -(alpha + pi) / (1 - gamma)``, so that leaving
      is never better than staying at Eq. 9's worst heading and distance terms. ``gamma`` is
      the agent's discount (it only sets this default).
    - ``"clamp"``: the robot's position is clipped back into the field (its heading is kept)
      and the episode goes on; ``info["at_wall"]`` marks such steps.

    ``info["left_field"]`` is True on a step that ended the episode by leaving (never with
    ``"clamp"``); ``info["leave_reward"]`` is the penalty paid on that step (else 0), so that
    Eq. 9's own reward can be told apart from it.

    The progress term, ``progress_reward`` (default 0: the reward is Eq. 9 exactly): each step
    also pays ``progress_reward * (s_new - s_old) / (u_max * dt)``, with ``s`` the tracker's
    progress along the path (arclength; 0 until the robot has reached ``p(0)``) and ``u_max``
    the subclass's largest forward speed (:attr:`u_max`), so driving along the path at full
    speed pays ``progress_reward`` a step. Why: Eq. 9 pays a step on the path about the same at
    any speed (the target stays ``lookahead`` ahead) and nothing for progress, and reaching the
    path's end ends the episode, so the slower the robot, the more steps it is paid: Eq. 9 makes
    creeping at the speed floor optimal (the trained policies do, see
    ``results/path_following/NOTES.md``). ``info["progress_reward"]`` is the amount paid that
    step; :func:`extra_reward` sums it with ``info["leave_reward"]``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    # The state each step reads and writes lives in slots: with the configuration and gymnasium's
    # own attributes, the instance dict outgrows CPython's compact (shared-key) layout, which
    # makes every attribute access on it slower.
    __slots__ = ("_pose", "_cs", "_tracked", "_t")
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
        max_episode_steps: int | None = 400,
        rotation_penalty: bool = True,
        on_leave: str = "terminate",
        gamma: float = 0.99,
        leave_reward: float | None = None,
        progress_reward: float = 0.0,
        render_mode: str | None = None,
    ):
        self.lookahead = check_positive("lookahead", lookahead)
        self.n_targets = check_int("n_targets", n_targets, low=1, high=32)
        self.alpha = check_positive("alpha", alpha)
        self.field = check_interval("field", field)
        self.dt = check_positive("dt", dt)
        self.goal_tolerance = check_positive("goal_tolerance", goal_tolerance)
        self.max_episode_steps = check_limit(max_episode_steps)
        self.rotation_penalty = bool(rotation_penalty)
        if on_leave not in EXIT_RULES:
            raise ValueError(f"on_leave must be one of {list(EXIT_RULES)}, got {on_leave!r}")
        self.on_leave = on_leave
        self.gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
        if leave_reward is None:
            self.leave_reward = leave_penalty(self.gamma, self.alpha)
        else:
            self.leave_reward = check_real("leave_reward", leave_reward)
        self.progress_reward = check_real("progress_reward", progress_reward, low=0.0)
        #: the progress term's reward per metre of progress, ``progress_reward / (u_max dt)``
        self.progress_per_metre = self.progress_reward / (self.u_max * self.dt)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.set_path_sampler(path)
        span = self.field[1] - self.field[0]
        self._obs_bound = 2.0 * span
        obs_high = np.full(2 * self.n_targets + self.n_extra_obs, self._obs_bound, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-obs_high, obs_high, dtype=np.float32)
        self._set_pose(0.0, 0.0, 0.0)
        self._tracked = (None, None)  # (pose, its tracked point) at the last tracker update
        self.path: Path | None = None
        self.tracker: PathTracker | None = None
        self._t = 0
        self.trajectory: list[tuple[float, float, float]] = []

    # ------------------------------------------------------------ state
    @property
    def pose(self) -> np.ndarray:
        """The robot's pose ``(x, y, theta)``, float64."""
        return np.array(self._pose)

    @pose.setter
    def pose(self, value) -> None:
        x, y, th = np.asarray(value, dtype=np.float64).reshape(3)
        self._set_pose(float(x), float(y), float(th))

    def _set_pose(self, x: float, y: float, th: float) -> None:
        """Set the pose and cache its heading's cosine and sine, which each step uses twice."""
        self._pose = (x, y, th)
        self._cs = (math.cos(th), math.sin(th))

    # ------------------------------------------------------------ path sampling
    def set_path_sampler(self, path) -> None:
        """Switch the paths of the next episodes: ``"line"``, ``"random"``, ``"star"``, a Path, or
        a callable ``rng -> Path``. The curriculum calls this between episodes."""
        self._sampler = make_sampler(path)

    # ------------------------------------------------------------ subclass hooks
    @property
    def u_max(self) -> float:
        """The largest forward speed ``|u|`` an action can command (sets the progress term's scale)."""
        raise NotImplementedError

    def velocities(self, action) -> tuple[float, float, dict]:
        """``(u, omega, info)`` for a policy action; the subclass defines the action's meaning."""
        raise NotImplementedError

    def extra_obs(self) -> list[float]:
        return []

    def on_reset(self) -> None:
        """Reset subclass state after pose, path and tracker are set."""

    def tracked_point(self) -> tuple[float, float]:
        """The point whose progress along the path is tracked: the robot's position."""
        return self._pose[0], self._pose[1]

    def _update_tracker(self) -> None:
        """Advance the tracker for the current pose; keep the tracked point for the next step."""
        self._tracked = (self._pose, self.tracked_point())
        self.tracker.update(self._tracked[1])

    # ------------------------------------------------------------ observation and reward
    def _relative(self, points) -> list[float]:
        """Eq. 11 for float pairs, ``M(-theta) (p - p_robot)``, flattened: ``[x0, y0, x1, y1, ...]``."""
        x, y, _ = self._pose
        c, s = self._cs
        flat = []
        for px, py in points:
            dx, dy = px - x, py - y
            flat += (c * dx + s * dy, -s * dx + c * dy)  # :func:`_eq11`, inlined
        return flat

    def _observation(self, rel=None) -> np.ndarray:
        """The targets in the robot's frame (flat, from :meth:`_relative`), then the subclass's extras."""
        if rel is None:
            rel = self._relative(self.tracker.target_points(self.n_targets))
        b = self._obs_bound
        flat = rel + self.extra_obs()
        obs = np.array(flat, _FLOAT32)
        nb = -b
        for v in flat:
            if v < nb or v > b:  # rare: clip only then (b is exact in float32)
                np.clip(obs, nb, b, out=obs)
                break
        return obs

    def target_in_robot_frame(self) -> np.ndarray:
        """The first target point in the robot's frame (Eq. 11)."""
        return np.array(self._relative(self.tracker.target_points(1)))

    def reward(self, target_rel, omega: float) -> float:
        """Eq. 9: heading and distance to the first target (in the robot's frame: ``target_rel``
        starts with its x and y), and ``omega``."""
        rx, ry = target_rel[0], target_rel[1]
        return _eq9(math.atan2(ry, rx), math.hypot(rx, ry), omega, self.alpha, self.rotation_penalty, SCALAR)

    # ------------------------------------------------------------ gymnasium API
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        self.path = options["path"] if "path" in options else self._sampler(self.np_random)
        if not isinstance(self.path, Path):
            raise ValueError(f"the path sampler must return a Path, got {type(self.path).__name__}")
        if "pose" in options:
            self.pose = options["pose"]
        else:
            lo, hi = self.field[0] + 0.5, self.field[1] - 0.5
            xy = self.np_random.uniform(lo, hi, size=2)
            self.pose = (xy[0], xy[1], self.np_random.uniform(-np.pi, np.pi))
        self.tracker = PathTracker(self.path, self.lookahead, self.goal_tolerance)
        self._update_tracker()
        self._t = 0
        self.trajectory = [self._pose]
        self.on_reset()
        return self._observation(), {"completion": 0.0}

    def step(self, action):
        tracker = self.tracker
        if tracker is None:
            raise RuntimeError("call reset() before step()")
        u, omega, extra = self.velocities(action)
        x, y, th = self._pose
        x, y, th = _unicycle(x, y, th, u, omega, self.dt, SCALAR, self._cs)
        lo, hi = self.field
        out = True  # unless the robot is in the field (an if, where CPython's float compares are fastest)
        if lo <= x <= hi and lo <= y <= hi:
            out = False
        at_wall = out and self.on_leave == "clamp"
        if at_wall:  # the robot stays inside the field and the episode goes on
            x = lo if x < lo else (hi if x > hi else x)
            y = lo if y < lo else (hi if y > hi else y)
            out = False
        self._pose = pose = (x, y, th)  # :meth:`_set_pose`, inlined
        self._cs = (math.cos(th), math.sin(th))
        self._t += 1
        self.trajectory.append(pose)
        h = self.tracked_point()
        self._tracked = (pose, h)  # as :meth:`_update_tracker`, inlined
        s_old = tracker.s  # 0 until the tracker has started
        tracker.advance(h[0], h[1])
        rel = self._relative(tracker.target_points(self.n_targets))
        rx, ry = rel[0], rel[1]  # :meth:`reward`, inlined
        reward = _eq9(math.atan2(ry, rx), math.hypot(rx, ry), omega, self.alpha, self.rotation_penalty, SCALAR)
        penalty = 0.0
        if out and self.on_leave == "penalty":
            penalty = self.leave_reward
            reward += penalty
        bonus = 0.0  # the progress term (0 by default: Eq. 9 exact)
        if self.progress_per_metre:
            bonus = self.progress_per_metre * (tracker.s - s_old)
            reward += bonus
        terminated = tracker.finished or out
        limit = self.max_episode_steps  # None under gymnasium.make: its TimeLimit ends the episode
        truncated = (not terminated) and limit is not None and self._t >= limit
        info = {
            "u": u,
            "omega": omega,
            "completion": tracker.s / self.path.length if tracker.started else 0.0,
            "finished": tracker.finished,
            "left_field": out,
            "at_wall": at_wall,
            "leave_reward": penalty,
            "progress_reward": bonus,
            "cross_track_error": tracker.error,
            **extra,
        }
        return self._observation(rel), reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self.path is None:
            return None
        cv = Canvas(self.field, self.field, 400, 400)
        cv.polyline(self.path.points, (120, 120, 120), 2)
        cv.polyline(np.asarray(self.trajectory)[:, :2], (90, 140, 230), 1)
        cv.disc(self.tracker.targets(1)[0], 4, (220, 50, 50))
        x, y, th = self._pose
        cv.disc((x, y), 6, (30, 60, 200))
        cv.polyline([(x, y), (x + 0.35 * math.cos(th), y + 0.35 * math.sin(th))], (0, 0, 0), 2)
        return cv.img.copy()
