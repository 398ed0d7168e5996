"""The velocity-action unicycle path-following env of the path-following paper, in JAX, for the
fused loops.

The same env as :class:`pathrl.envs.unicycle.UnicyclePathEnv` (Section II.B of the
path-following paper, "Reinforcement Learning for Path Following"), as pure functions on a
:class:`EnvState`, jit-able and vmap-able: the unicycle's Euler step of Eqs. 1-3
(:func:`~pathrl.envs._path_env._unicycle`), the targets in the robot's frame of Eq. 11
(:func:`~pathrl.envs._path_env._eq11`) and the reward of Eq. 9
(:func:`~pathrl.envs.rewards._eq9`) are the numpy env's own formulas, evaluated on
:func:`pathrl._backend.jax_namespace`, so there is one definition of each. The configuration is
the numpy env's too: :func:`make_params` builds a :class:`UnicyclePathEnv` with the arguments
given, which checks them, and reads its settings (the leaving penalty
:func:`~pathrl.envs._path_env.leave_penalty` ``(gamma)`` among them) into a frozen, hashable
:class:`EnvParams`, a static argument of :func:`jax.jit`.

Written here in JAX, each beside its numpy original (which stays as it is, for its speed):

- the path tracker (:class:`pathrl.envs.paths.PathTracker`): its progress, the robot's start at
  ``p(0)``, the goal tolerance and the completion (:func:`_advance`); the projection onto the
  polyline and the arclength lookups are vectorised over the segments, masked to the window
  (:func:`project`, :func:`point_at`), where :class:`~pathrl.envs.paths.Path` loops in Python over
  the window's segments only and bisects lists of floats;
- the action scaling of :func:`~pathrl.envs._path_env.to_range` (:func:`_to_range`) and the exit
  rule of :meth:`PathFollowingEnv.step <pathrl.envs._path_env.PathFollowingEnv.step>`.

A path is a row of a :class:`PathArrays` table: ``n_paths`` polylines padded to one number of
vertices, built in numpy from the samplers of :mod:`pathrl.envs.paths` by :func:`path_table`;
:func:`reset` draws a row and a start pose with its key, :func:`start` takes them given.

Episode (as the numpy env): the observation is the ``n_targets`` targets in the robot's frame,
clipped to twice the field's width; the reward of a step is Eq. 9 of the state reached, plus
``leave_reward`` on the step that leaves the field under ``on_leave="penalty"``, plus the
progress term ``progress_reward * (s_new - s_old) / (u_max dt)`` (off by default, Eq. 9 exact;
see :class:`~pathrl.envs._path_env.PathFollowingEnv`); ``terminated``
when the path is finished or the robot left the field ("terminate", "penalty"; with "clamp" it
is held inside); ``truncated`` at ``max_episode_steps`` unless terminated. :func:`step` does not
reset; :func:`step_autoreset` does, at either end, as SB3's vectorised env, returning the state
reached (the terminal observation) in its transition. :class:`UnicycleTask` is the env as the fused
algorithms take it (their ``env``), with a warm-up table before a number of steps
(:class:`~pathrl.rl.curriculum.PathCurriculum`'s switch); :mod:`pathrl.rl.fused.path_following`
trains on it.

Differences from the numpy env:

- float32 throughout (the numpy env steps in float64 and returns float32 observations), so the
  two agree to float32 round-off (``tests/test_fused_unicycle.py`` checks it step by step).
  Measured over 360 episodes (63,500 steps; every exit rule, the rotation penalty on and off, the
  two lines and random polylines, random actions and pure pursuit): observations and poses within
  3e-5, rewards within 1e-3 (Eq. 9 magnifies the state's round-off near a target: its slope in
  the heading reaches ``4 + 2 alpha`` and the heading moves by the position's error over
  ``d_goal``), every flag equal. An event at a threshold (leaving the field, reaching ``p(0)``,
  the goal) could still fall one step apart in the two when a state lands within round-off of it;
- actions are not checked: a NaN action gives NaN states where the numpy env raises ValueError;
- the start pose and the path come from a JAX key (the numpy env draws them from its
  ``np_random``), so a seed does not give the numpy env's episodes; the paths are those of the
  table, drawn from the sampler once, not at every reset;
- ``info`` is a :class:`Info` of arrays with the numpy env's keys.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pathrl._backend import jax_namespace
from pathrl.envs._path_env import _eq11, _unicycle
from pathrl.envs.paths import Path, make_sampler
from pathrl.envs.rewards import _eq9

ACT_DIM = 2
_M = jax_namespace()


# ---------------------------------------------------------------- paths as arrays
class PathArrays(NamedTuple):
    """Polylines padded to ``V`` vertices; one path, or a table of them with a leading axis.

    ``points`` (V, 2): the vertices, padded with the last one; ``tangents`` (V - 1, 2): the unit
    tangent of each segment, padded with zeros; ``s`` (V,): the arclength at each vertex, padded
    with the length; ``length`` (): the length; ``last`` (): the index of the last segment
    (vertices - 2), int32. All float32, from :class:`~pathrl.envs.paths.Path`'s float64 arrays.
    """

    points: jax.Array
    tangents: jax.Array
    s: jax.Array
    length: jax.Array
    last: jax.Array


def path_arrays(paths: Sequence[Path], max_vertices: int | None = None) -> PathArrays:
    """The table of ``paths`` (:class:`~pathrl.envs.paths.Path` objects), padded to
    ``max_vertices`` (default: the most any of them has)."""
    paths = list(paths)
    if not paths or not all(isinstance(p, Path) for p in paths):
        raise ValueError("paths must be a non-empty sequence of Path objects")
    most = max(len(p.points) for p in paths)
    V = most if max_vertices is None else int(max_vertices)
    if V < most:
        raise ValueError(f"max_vertices must be at least {most} (the most vertices of a path), got {max_vertices}")
    n = len(paths)
    points, tangents = np.empty((n, V, 2)), np.zeros((n, V - 1, 2))
    s, length, last = np.empty((n, V)), np.empty(n), np.empty(n, np.int32)
    for k, p in enumerate(paths):
        nv = len(p.points)
        points[k, :nv], points[k, nv:] = p.points, p.points[-1]
        tangents[k, :nv - 1] = p._tangents
        s[k, :nv], s[k, nv:] = p._s, p.length
        length[k], last[k] = p.length, nv - 2
    f32 = jnp.float32
    return PathArrays(jnp.asarray(points, f32), jnp.asarray(tangents, f32), jnp.asarray(s, f32),
                      jnp.asarray(length, f32), jnp.asarray(last))


def path_table(sampler="random", n: int = 1, seed: int = 0, max_vertices: int | None = None) -> PathArrays:
    """``n`` paths drawn from ``sampler`` (a name of :data:`~pathrl.envs.paths.PATH_KINDS`, a Path
    or a callable ``rng -> Path``, as the numpy env's ``path`` argument) with
    ``numpy.random.default_rng(seed)``, as a table (:func:`path_arrays`)."""
    draw, rng = make_sampler(sampler), np.random.default_rng(seed)
    return path_arrays([draw(rng) for _ in range(int(n))], max_vertices)


def path_row(table: PathArrays, i) -> PathArrays:
    """Row ``i`` of a table: one path."""
    return jax.tree.map(lambda a: a[i], table)


def _segment(path: PathArrays, s):
    """The segment holding arclength ``s``: ``bisect_right`` over the vertices' arclengths, minus
    one, clipped to the path's segments (:meth:`Path._index`)."""
    i = jnp.searchsorted(path.s, s, side="right", method="compare_all") - 1
    return jnp.clip(i, 0, path.last)


def point_at(path: PathArrays, s):
    """The point at arclength ``s``, clipped to [0, length] (:meth:`Path.point_at`)."""
    s = jnp.clip(s, 0.0, path.length)
    i = _segment(path, s)
    return path.points[i] + (s - path.s[i]) * path.tangents[i]


def project(path: PathArrays, px, py, s_lo, s_hi):
    """The arclength in ``[s_lo, s_hi]`` of the path point nearest to ``(px, py)``, and its
    distance (:meth:`Path._project`): every segment's foot point at once, the window's nearest
    taken (the first of equals, as the numpy loop's strict ``<``)."""
    s_hi = jnp.minimum(s_hi, path.length)
    s_lo = jnp.where(s_lo < 0.0, 0.0, jnp.minimum(s_lo, s_hi))
    s0, s1 = path.s[:-1], path.s[1:]
    (ox, oy), (tx, ty) = path.points[:-1].T, path.tangents.T
    a, b = jnp.maximum(s0, s_lo), jnp.minimum(s1, s_hi)
    f = s0 + (px - ox) * tx + (py - oy) * ty  # arc length of the foot point
    f = jnp.where(f < a, a, jnp.minimum(f, b))  # the numpy clip's order: a, then b, if a window is empty
    ds = f - s0
    d = jnp.hypot(ox + ds * tx - px, oy + ds * ty - py)
    j = jnp.arange(s0.shape[0])
    d = jnp.where((j >= _segment(path, s_lo)) & (j <= _segment(path, s_hi)), d, jnp.inf)
    k = jnp.argmin(d)
    return f[k], d[k]


# ---------------------------------------------------------------- configuration
@dataclass(frozen=True)
class EnvParams:
    """The settings of a :class:`~pathrl.envs.unicycle.UnicyclePathEnv`, as its attributes hold
    them (``leave_reward`` resolved from ``gamma``; ``obs_bound`` is twice the field's width;
    ``progress_per_metre`` is the progress term's ``progress_reward / (u_max dt)``).
    No defaults here: make it with :func:`make_params` or :meth:`from_env`, so the env's defaults
    and checks are the only ones. Hashable: pass it to :func:`jax.jit` as a static argument."""

    lookahead: float
    n_targets: int
    alpha: float
    field: tuple[float, float]
    dt: float
    goal_tolerance: float
    max_episode_steps: int | None
    rotation_penalty: bool
    on_leave: str
    leave_reward: float
    progress_reward: float
    progress_per_metre: float
    u_range: tuple[float, float]
    omega_range: tuple[float, float]
    obs_bound: float

    @classmethod
    def from_env(cls, env) -> EnvParams:
        """The settings of ``env`` (a :class:`~pathrl.envs.unicycle.UnicyclePathEnv`)."""
        return cls(env.lookahead, env.n_targets, env.alpha, tuple(env.field), env.dt, env.goal_tolerance,
                   env.max_episode_steps, env.rotation_penalty, env.on_leave, env.leave_reward,
                   env.progress_reward, env.progress_per_metre, tuple(env.u_range), tuple(env.omega_range), env._obs_bound)

    @property
    def obs_dim(self) -> int:
        return 2 * self.n_targets


def make_params(**kwargs) -> EnvParams:
    """The :class:`EnvParams` of ``UnicyclePathEnv(**kwargs)`` (any of its arguments but ``path``
    and ``render_mode``), checked by that env: e.g. ``make_params(on_leave="penalty", gamma=0.95)``."""
    from pathrl.envs.unicycle import UnicyclePathEnv

    for name in ("path", "render_mode"):
        if name in kwargs:
            raise ValueError(f"{name} is not a setting of the JAX env (paths come from path_table)")
    return EnvParams.from_env(UnicyclePathEnv(path="line", **kwargs))


# ---------------------------------------------------------------- state
class EnvState(NamedTuple):
    """``pose``: (x, y, theta), float32 (3,); ``path``: the episode's path (one row of a table);
    the tracker's progress ``s``, the arclength ``foot`` of the nearest path point in its window
    and its distance ``error`` (float32); ``started`` (the robot reached ``p(0)``), ``finished``
    (bool); ``t``: steps into the episode (int32)."""

    pose: jax.Array
    path: PathArrays
    s: jax.Array
    foot: jax.Array
    error: jax.Array
    started: jax.Array
    finished: jax.Array
    t: jax.Array


class Info(NamedTuple):
    """The numpy env's ``info`` of a step, as arrays."""

    u: jax.Array
    omega: jax.Array
    completion: jax.Array
    finished: jax.Array
    left_field: jax.Array
    at_wall: jax.Array
    leave_reward: jax.Array
    progress_reward: jax.Array
    cross_track_error: jax.Array


class Transition(NamedTuple):
    """One env step: ``obs`` (the observation acted on), ``action`` (as the policy gave it, before
    the env's clip), ``reward``, ``next_obs`` (the state reached, before any reset),
    ``terminated``, ``truncated`` and ``info``."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    info: Info


# ---------------------------------------------------------------- the env's parts
def _to_range(a, low: float, high: float):
    # :func:`pathrl.envs._path_env.to_range` in JAX: the numpy one is written with conditional
    # expressions, which a traced value cannot take; written on the backend's ``clip`` it would
    # cost the numpy step a call per action (about 40 ns each, measured).
    return low + 0.5 * (jnp.clip(a, -1.0, 1.0) + 1.0) * (high - low)


def _advance(path: PathArrays, s, started, finished, px, py, params: EnvParams):
    """:meth:`PathTracker.advance <pathrl.envs.paths.PathTracker.advance>` in JAX (the numpy
    tracker branches on floats): ``(s, foot, error, started, finished)`` after the tracked point
    ``(px, py)``. Until the robot is within ``lookahead`` of ``p(0)`` progress stays 0; then it
    moves to the window's nearest point when that is within ``lookahead`` and ahead."""
    lookahead, tol = params.lookahead, params.goal_tolerance
    start, end = point_at(path, 0.0), point_at(path, path.length)
    started = started | (jnp.hypot(px - start[0], py - start[1]) <= lookahead)
    foot, error = project(path, px, py, s, s + lookahead)
    s = jnp.where(started & (error <= lookahead) & (foot > s), foot, s)
    done = (s >= path.length - tol) & (jnp.hypot(px - end[0], py - end[1]) <= tol)
    return s, foot, error, started, jnp.where(started, done, finished)


def target_points(state: EnvState, params: EnvParams):
    """The ``n_targets`` targets ahead, (n, 2): ``p(0)`` until the robot has reached it, then the
    points ``lookahead``, ``2 lookahead``, ... ahead of the progress
    (:meth:`PathTracker.target_points <pathrl.envs.paths.PathTracker.target_points>`)."""
    base = jnp.where(state.started, state.s + params.lookahead, 0.0)
    arcs = jnp.minimum(base + params.lookahead * jnp.arange(params.n_targets), state.path.length)
    return jax.vmap(point_at, (None, 0))(state.path, arcs)


def _relative(state: EnvState, params: EnvParams):
    """The targets in the robot's frame (Eq. 11), (n, 2)."""
    x, y, th = state.pose
    p = target_points(state, params)
    return jnp.stack(_eq11(p[:, 0] - x, p[:, 1] - y, jnp.cos(th), jnp.sin(th)), axis=-1)


def _observation(rel, params: EnvParams):
    return jnp.clip(rel.reshape(-1), -params.obs_bound, params.obs_bound)


def observation(state: EnvState, params: EnvParams) -> jax.Array:
    """The observation of ``state``: its targets in the robot's frame, flat ``[x0, y0, x1, ...]``,
    clipped to ``obs_bound``."""
    return _observation(_relative(state, params), params)


# ---------------------------------------------------------------- reset and step
def start(path: PathArrays, pose, params: EnvParams) -> tuple[EnvState, jax.Array]:
    """The episode on ``path`` (one row) from ``pose`` (x, y, theta): the numpy env's
    ``reset(options={"path": ..., "pose": ...})``. Returns the state and its observation."""
    pose = jnp.asarray(pose, jnp.float32)
    zero, no = jnp.zeros((), jnp.float32), jnp.zeros((), bool)
    s, foot, error, started, finished = _advance(path, zero, no, no, pose[0], pose[1], params)
    state = EnvState(pose, path, s, foot, error, started, finished, jnp.zeros((), jnp.int32))
    return state, observation(state, params)


def reset(key, table: PathArrays, params: EnvParams) -> tuple[EnvState, jax.Array]:
    """A path drawn uniformly from ``table`` and a pose uniform in the field, 0.5 inside its edges,
    with a uniform heading in [-pi, pi) (as the numpy env's reset). One draw of four uniforms: on
    CPU each call of JAX's threefry costs more than a microsecond (measured: a split and three
    draws 6.6 us; this whole reset 1.7 us)."""
    lo, hi = params.field
    n = table.length.shape[0]
    u = jax.random.uniform(key, (4,), jnp.float32, jnp.array([0.0, lo + 0.5, lo + 0.5, -math.pi]),
                           jnp.array([n, hi - 0.5, hi - 0.5, math.pi]))
    return start(path_row(table, jnp.minimum(u[0].astype(jnp.int32), n - 1)), u[1:], params)


def step(state: EnvState, action, params: EnvParams) -> tuple[EnvState, Transition]:
    """One step of :meth:`PathFollowingEnv.step <pathrl.envs._path_env.PathFollowingEnv.step>` for
    a policy action in [-1, 1]^2 (clipped, onto ``u_range`` and ``omega_range``); no reset."""
    action = jnp.asarray(action, jnp.float32)
    u = _to_range(action[0], *params.u_range)
    omega = _to_range(action[1], *params.omega_range)
    x, y, th = _unicycle(state.pose[0], state.pose[1], state.pose[2], u, omega, params.dt, _M)
    lo, hi = params.field
    out = ~((lo <= x) & (x <= hi) & (lo <= y) & (y <= hi))
    no = jnp.zeros((), bool)
    at_wall = out if params.on_leave == "clamp" else no
    if params.on_leave == "clamp":  # the robot stays inside the field and the episode goes on
        x, y, out = jnp.clip(x, lo, hi), jnp.clip(y, lo, hi), no
    s, foot, error, started, finished = _advance(state.path, state.s, state.started, state.finished, x, y, params)
    new = EnvState(jnp.stack([x, y, th]), state.path, s, foot, error, started, finished, state.t + 1)
    rel = _relative(new, params)
    rx, ry = rel[0, 0], rel[0, 1]
    reward = _eq9(_M.atan2(ry, rx), _M.hypot(rx, ry), omega, params.alpha, params.rotation_penalty, _M)
    penalty = jnp.where(out, params.leave_reward, 0.0) if params.on_leave == "penalty" else jnp.zeros(())
    # the progress term, Eq. 9 exact when off (the tracker's s stays 0 until it has started)
    bonus = params.progress_per_metre * (s - state.s) if params.progress_per_metre else jnp.zeros(())
    reward = reward + penalty + bonus
    terminated = finished | out
    limit = params.max_episode_steps
    truncated = no if limit is None else ~terminated & (new.t >= limit)
    info = Info(u, omega, jnp.where(started, s / state.path.length, 0.0), finished, out, at_wall, penalty, bonus,
                error)
    tr = Transition(observation(state, params), action, reward.astype(jnp.float32), _observation(rel, params),
                    terminated, truncated, info)
    return new, tr


def step_autoreset(state: EnvState, action, key, table: PathArrays, params: EnvParams) -> tuple[EnvState, Transition]:
    """:func:`step`, then :func:`reset` with ``key`` if the episode ended (terminated or truncated);
    the transition keeps the state reached (the terminal observation), as SB3's vectorised env."""
    new, tr = step(state, action, params)
    # a cond, not a select of both: it draws and starts an episode only at an episode's end
    # (under vmap JAX makes it a select); measured on one env, 2.2 us a step against 10 us
    new = jax.lax.cond(tr.terminated | tr.truncated, lambda: reset(key, table, params)[0], lambda: new)
    return new, tr


# ---------------------------------------------------------------- the fused algorithms' env
class TaskState(NamedTuple):
    """The state :class:`UnicycleTask` steps: the env's ``state``, its observation ``obs`` (kept,
    not recomputed each step) and ``steps``, the env steps taken (for the curriculum's switch)."""

    state: EnvState
    obs: jax.Array
    steps: jax.Array


@dataclass(frozen=True, eq=False, repr=False)
class UnicycleTask:
    """This env as the fused algorithms take it (their ``env`` argument; the interface of
    :class:`pathrl.rl.fused.env.DoubleIntegrator`): ``obs_dim``, ``act_dim``, ``reset(key)``,
    ``obs(state)`` and ``step(state, action, key)``, resetting at either end of an episode as
    :func:`step_autoreset` (the transition keeps the terminal observation).

    Episodes draw their path from ``table`` (e.g. random polylines); with a ``warmup_table`` and
    ``warmup_steps`` > 0 from that one (e.g. the line) until ``warmup_steps`` env steps are done,
    as :class:`pathrl.rl.curriculum.PathCurriculum` on SB3: it switches the sampler after the
    step that reaches ``warmup_steps``, so an episode that ends at or before that step starts the
    next one on the warm-up path, and an episode runs on to its end on the path it started on.
    The two tables need the same number of vertices (:func:`path_table`'s ``max_vertices``).
    Compared by identity (the tables are arrays), so an algorithm holding it stays hashable."""

    params: EnvParams
    table: PathArrays
    warmup_table: PathArrays | None = None
    warmup_steps: int = 0

    def __post_init__(self):
        if not isinstance(self.params, EnvParams):
            raise ValueError(f"params must be an EnvParams (make_params), got {type(self.params).__name__}")
        if self.warmup_steps < 0:
            raise ValueError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.warmup_steps > 0 and self.warmup_table is None:
            raise ValueError("warmup_steps > 0 needs a warmup_table")
        if self.warmup_table is not None and self.warmup_table.points.shape[1:] != self.table.points.shape[1:]:
            raise ValueError(f"the tables must have the same vertices: warmup_table {self.warmup_table.points.shape[1]}, "
                             f"table {self.table.points.shape[1]} (path_table's max_vertices)")

    def __repr__(self) -> str:
        warm = "" if self.warmup_table is None else (f", warmup_table={self.warmup_table.points.shape[0]} paths, "
                                                      f"warmup_steps={self.warmup_steps}")
        return f"UnicycleTask({self.params}, table={self.table.points.shape[0]} paths{warm})"

    @property
    def obs_dim(self) -> int:
        return self.params.obs_dim

    act_dim = ACT_DIM

    def _reset(self, key, steps):
        """A fresh episode after ``steps`` env steps: its state and observation."""
        if self.warmup_steps == 0:
            return reset(key, self.table, self.params)
        return jax.lax.cond(steps >= self.warmup_steps, lambda: reset(key, self.table, self.params),
                            lambda: reset(key, self.warmup_table, self.params))

    def reset(self, key) -> TaskState:
        state, obs = self._reset(key, jnp.zeros((), jnp.int32))
        return TaskState(state, obs, jnp.zeros((), jnp.int32))

    def obs(self, state: TaskState) -> jax.Array:
        return state.obs

    def step(self, state: TaskState, action, key) -> tuple[TaskState, Transition]:
        new, tr = step(state.state, action, self.params)
        new, obs = jax.lax.cond(tr.terminated | tr.truncated, lambda: self._reset(key, state.steps),
                                lambda: (new, tr.next_obs))
        return TaskState(new, obs, state.steps + 1), tr
