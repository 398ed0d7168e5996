"""The fused backend's JAX unicycle path-following env against ``UnicyclePathEnv``, step by step
(float32 round-off), for every exit rule, with and without the rotation penalty and the progress
term, on the warm-up line, the edge line and random polylines."""

import math
from functools import partial

import numpy as np
import pytest

fu = pytest.importorskip("pathrl.rl.fused.unicycle_env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.control.pursuit import PurePursuit  # noqa: E402
from pathrl.envs._path_env import leave_penalty  # noqa: E402
from pathrl.envs.paths import random_polyline, star  # noqa: E402
from pathrl.envs.rewards import heading_to, path_following_reward  # noqa: E402
from pathrl.envs.unicycle import UnicyclePathEnv  # noqa: E402

# float32 against float64 over up to 400 steps; measured: 4e-5 (observations), 3e-5 (poses)
ATOL = 2e-4
# Eq. 9 magnifies the state's round-off near a target: d(R)/d(theta) reaches 4 + 2 alpha and
# d(theta) = d(obs) / d_goal, so 6e-6 in the observation at d_goal = 0.17 moved the reward by 8e-4
# (measured). The rewards are held to this, and to Eq. 9 of the JAX env's own observation at ATOL.
REWARD_ATOL = 3e-3
STEPS = 400  # every rollout is padded to this many actions: one compilation per configuration
V = 6  # vertices of every table here (a random polyline's), so one compilation serves all paths
INFO_FLOATS = ("u", "omega", "completion", "leave_reward", "progress_reward", "cross_track_error")
INFO_FLAGS = ("finished", "left_field", "at_wall")


@partial(jax.jit, static_argnames="params")
def _rollout(path, pose, actions, params):
    """``start`` then ``step`` over all ``actions``: the first observation, the transitions and poses."""
    state, obs0 = fu.start(path, pose, params)

    def body(s, a):
        s, tr = fu.step(s, a, params)
        return s, (tr, s.pose)

    return obs0, jax.lax.scan(body, state, actions)[1]


def _numpy_episode(env, seed, policy):
    """One episode of the numpy env from ``reset(seed=seed)``: its path, start pose and first
    observation, and per step the action, observation, reward, flags, info and pose."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    path, pose0, obs0 = env.path, env.pose, obs
    steps = []
    for _ in range(env.max_episode_steps):
        action = policy(obs, rng)
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append((action, obs, reward, terminated, truncated, info, env.pose))
        if terminated or truncated:
            break
    return path, pose0, obs0, steps


def _random_actions(obs, rng):
    return rng.uniform(-1.3, 1.3, 2).astype(np.float32)  # beyond the box: both envs clip


def _pursuit(env):
    tracker = PurePursuit.from_env(env)
    return lambda obs, rng: tracker.predict(obs)[0].astype(np.float32)


def _compare(env, params, seed, policy):
    """Run both envs on the numpy env's actions; assert agreement at every step. Returns how the
    episode ended ("left", "finished", "truncated") and the numpy env's rewards."""
    path, pose0, obs0, steps = _numpy_episode(env, seed, policy)
    n = len(steps)
    actions = np.zeros((STEPS, 2), np.float32)
    actions[:n] = [s[0] for s in steps]
    jobs0, (tr, poses) = _rollout(fu.path_row(fu.path_arrays([path], V), 0), pose0, actions, params)
    tr, poses = jax.tree.map(lambda a: np.asarray(a)[:n], (tr, poses))
    np.testing.assert_allclose(np.asarray(jobs0), obs0, rtol=0, atol=ATOL)
    np.testing.assert_allclose(np.asarray(tr.next_obs), np.stack([s[1] for s in steps]), rtol=0, atol=ATOL)
    np.testing.assert_allclose(np.asarray(tr.obs), np.stack([obs0] + [s[1] for s in steps[:-1]]), rtol=0, atol=ATOL)
    rewards = np.array([s[2] for s in steps])
    np.testing.assert_allclose(np.asarray(tr.reward, np.float64), rewards, rtol=0, atol=REWARD_ATOL)
    rel = np.asarray(tr.next_obs, np.float64)[:, :2]
    eq9 = path_following_reward(heading_to(rel), np.hypot(rel[:, 0], rel[:, 1]), tr.info.omega, params.alpha,
                                rotation=params.rotation_penalty) + tr.info.leave_reward + tr.info.progress_reward
    np.testing.assert_allclose(np.asarray(tr.reward, np.float64), eq9, rtol=1e-6, atol=ATOL)
    np.testing.assert_array_equal(np.asarray(tr.terminated), [s[3] for s in steps])
    np.testing.assert_array_equal(np.asarray(tr.truncated), [s[4] for s in steps])
    for name in INFO_FLAGS:
        np.testing.assert_array_equal(np.asarray(getattr(tr.info, name)), [s[5][name] for s in steps], err_msg=name)
    for name in INFO_FLOATS:
        np.testing.assert_allclose(np.asarray(getattr(tr.info, name), np.float64), [s[5][name] for s in steps],
                                   rtol=1e-6, atol=ATOL, err_msg=name)
    d = np.asarray(poses, np.float64) - np.stack([s[6] for s in steps])
    d[:, 2] = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi  # a heading near +-pi may wrap apart
    assert np.abs(d).max() < ATOL
    info = steps[-1][5]
    end = "left" if info["left_field"] else ("finished" if info["finished"] else ("truncated" if steps[-1][4] else "?"))
    return end, rewards, [s[5] for s in steps]


@pytest.mark.parametrize("rotation_penalty", [True, False])
@pytest.mark.parametrize("on_leave", ["terminate", "penalty", "clamp"])
def test_steps_match_the_numpy_env(on_leave, rotation_penalty):
    """Random actions (which leave the field, or hit its wall with "clamp") and pure pursuit
    (which completes the path) on each kind of path, two seeds each."""
    params = fu.make_params(on_leave=on_leave, rotation_penalty=rotation_penalty, gamma=0.95)
    assert params.leave_reward == leave_penalty(0.95)  # gamma as the numpy env takes it
    for path in ("line", "line_edge", "random"):
        env = UnicyclePathEnv(path=path, on_leave=on_leave, rotation_penalty=rotation_penalty, gamma=0.95)
        assert fu.EnvParams.from_env(env) == params
        for seed in (0, 1):
            end, rewards, infos = _compare(env, params, seed, _random_actions)
            assert end == ("truncated" if on_leave == "clamp" else "left")
            if on_leave == "clamp":
                assert sum(i["at_wall"] for i in infos) > 0 and len(rewards) == 400
            if on_leave == "penalty":  # only the leaving step pays it, the env's leave_penalty(gamma)
                assert [i["leave_reward"] for i in infos] == [0.0] * (len(infos) - 1) + [leave_penalty(0.95)]
            if not rotation_penalty:
                assert min(rewards[:-1]) >= -(10 + math.pi) - 1e-9  # Eq. 9 without -|omega|
            end, _, infos = _compare(env, params, seed + 2, _pursuit(env))
            assert end == "finished" and infos[-1]["completion"] > 0.9


def test_other_settings_match_the_numpy_env():
    """Three targets, another lookahead, ranges, goal tolerance, leaving reward and episode limit."""
    kwargs = dict(n_targets=3, lookahead=0.7, u_range=(0.0, 1.5), omega_range=(-1.0, 0.8), goal_tolerance=0.4,
                  on_leave="penalty", leave_reward=-7.0, max_episode_steps=150, field=(-4.0, 6.0), alpha=5.0)
    env = UnicyclePathEnv(path="random", **kwargs)
    params = fu.make_params(**kwargs)
    assert params == fu.EnvParams.from_env(env) and params.obs_dim == 6 and params.leave_reward == -7.0
    ends = set()
    for seed in range(6):
        ends.add(_compare(env, params, seed, _random_actions)[0])
        ends.add(_compare(env, params, seed, _pursuit(env))[0])
    assert {"left", "truncated"} <= ends, ends


@pytest.mark.parametrize("on_leave", ["terminate", "penalty"])
def test_the_progress_term_matches_the_numpy_env(on_leave):
    """``progress_reward`` on (with the penalty exit rule too): the term, its info and the reward
    step for step; it pays on the pursued paths, and the default pays nothing."""
    params = fu.make_params(progress_reward=0.8, on_leave=on_leave, u_range=(0.1, 1.5))
    assert params.progress_reward == 0.8 and params.progress_per_metre == pytest.approx(0.8 / (1.5 * 0.1))
    assert fu.make_params().progress_per_metre == 0.0
    for path in ("line", "random"):
        env = UnicyclePathEnv(path=path, progress_reward=0.8, on_leave=on_leave, u_range=(0.1, 1.5))
        assert fu.EnvParams.from_env(env) == params
        for seed in (0, 1):
            assert _compare(env, params, seed, _random_actions)[0] == "left"
            end, _, infos = _compare(env, params, seed + 2, _pursuit(env))
            paid = sum(i["progress_reward"] for i in infos)
            assert end == "finished" and paid == pytest.approx(env.tracker.s * params.progress_per_metre, rel=1e-9)


def test_episode_records_leave_the_progress_term_and_the_penalty_out_of_eq9():
    """:func:`~pathrl.rl.fused.path_following.episode_records` of two episodes whose steps pay
    Eq. 9 plus the exit penalty and the progress term: ``eq9_reward_per_step`` is Eq. 9's mean."""
    from pathrl.rl.fused.path_following import episode_records

    eq9 = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    leave, progress = np.array([0.0, 0.0, -50.0, 0.0, 0.0]), np.array([0.5, 0.25, 0.0, 0.5, 0.5])
    n, no = len(eq9), np.zeros(len(eq9), bool)
    infos = dict(omega=np.zeros(n), u=np.ones(n), completion=np.linspace(0, 1, n), finished=no, left_field=no,
                 at_wall=no, leave_reward=leave, progress_reward=progress, cross_track_error=np.zeros(n))
    rewards = eq9 + leave + progress
    result = dict(infos=infos, episode_ends=np.array([3, 5]), episode_lengths=np.array([3, 2]),
                  episode_returns=np.array([rewards[:3].sum(), rewards[3:].sum()]))
    first, second = episode_records(result)
    assert first["eq9_reward_per_step"] == pytest.approx(2.0) and second["eq9_reward_per_step"] == pytest.approx(4.5)
    assert first["reward_per_step"] == pytest.approx((6.0 - 50.0 + 0.75) / 3) and second["reward_per_step"] == 5.0


def test_a_start_at_the_path_and_the_observation_clip():
    """A start within the lookahead of p(0) (progress at reset) and a target beyond the
    observation's bound (twice the field's width: 4 m in a field 2 m wide)."""
    line = fu.path_row(fu.path_table("line"), 0)
    for field, pose in [((-5.0, 5.0), (-2.9, -3.0, 0.3)), ((-1.0, 1.0), (0.9, 0.9, -2.0))]:
        env = UnicyclePathEnv(path="line", field=field)
        obs, _ = env.reset(seed=0, options={"pose": pose})
        state, jobs = fu.start(line, pose, fu.EnvParams.from_env(env))
        np.testing.assert_allclose(np.asarray(jobs), obs, rtol=0, atol=1e-5)
        assert bool(state.started) == env.tracker.started
        assert float(state.s) == pytest.approx(env.tracker.s, abs=1e-6)
    assert env.tracker.s == 0.0 and np.abs(obs).max() == 4.0  # clipped
    assert float(fu.start(line, (-2.9, -3.0, 0.3), fu.make_params())[0].s) == pytest.approx(0.1 / math.sqrt(2), abs=1e-6)


def test_path_table_pads_and_matches_the_paths():
    rng = np.random.default_rng(0)
    paths = [random_polyline(rng) for _ in range(5)] + [star()]
    table = fu.path_arrays(paths)
    assert table.points.shape == (6, 11, 2) and table.tangents.shape == (6, 10, 2) and table.s.shape == (6, 11)
    assert table.points.dtype == jnp.float32 and list(np.asarray(table.last)) == [4] * 5 + [9]
    np.testing.assert_allclose(np.asarray(table.points[0, 6:]), np.repeat(paths[0].points[-1:], 5, 0), atol=1e-6)
    np.testing.assert_allclose(np.asarray(table.s[0, 6:]), paths[0].length, atol=1e-5)
    same = fu.path_table("random", 5, seed=0)
    np.testing.assert_array_equal(np.asarray(same.points), np.asarray(table.points[:5, :6]))  # one rng, drawn in turn
    assert fu.path_table("line_edge", 3).points.shape == (3, 2, 2)
    with pytest.raises(ValueError, match="max_vertices"):
        fu.path_arrays(paths, max_vertices=6)
    queries = rng.uniform(-6, 6, (200, 2))
    windows = np.sort(rng.uniform(-1, 20, (200, 2)), axis=1)

    @jax.jit
    def look(path, q, w):
        at = jax.vmap(fu.point_at, (None, 0))(path, w[:, 0])
        s, d = jax.vmap(fu.project, (None, 0, 0, 0, 0))(path, q[:, 0], q[:, 1], w[:, 0], w[:, 1])
        return at, s, d

    for k, path in enumerate(paths):
        at, s, d = look(fu.path_row(table, k), jnp.asarray(queries, jnp.float32), jnp.asarray(windows, jnp.float32))
        np.testing.assert_allclose(np.asarray(at), [path.point_at(w) for w in windows[:, 0]], atol=2e-5)
        ref = np.array([path._project(x, y, lo, hi) for (x, y), (lo, hi) in zip(queries, windows)])
        np.testing.assert_allclose(np.asarray(s), ref[:, 0], atol=5e-5)
        np.testing.assert_allclose(np.asarray(d), ref[:, 1], atol=5e-5)


def test_reset_draws_paths_and_poses_from_the_key():
    params = fu.make_params()
    table = fu.path_table("random", 8, seed=1)
    states, obs = jax.jit(jax.vmap(lambda k: fu.reset(k, table, params)))(jax.random.split(jax.random.PRNGKey(0), 400))
    poses = np.asarray(states.pose)
    assert np.all(np.abs(poses[:, :2]) <= 4.5) and poses[:, :2].min() < -4.4 and poses[:, :2].max() > 4.4
    assert poses[:, 2].min() < -3.1 and poses[:, 2].max() > 3.1
    rows = {tuple(np.asarray(p).ravel()) for p in np.asarray(states.path.points)}
    assert len(rows) == 8  # every path of the table drawn
    again, _ = fu.reset(jax.random.PRNGKey(5), table, params)
    k = int(np.flatnonzero(np.all(np.asarray(table.points) == np.asarray(again.path.points), axis=(1, 2)))[0])
    state, o = fu.start(fu.path_row(table, k), again.pose, params)
    np.testing.assert_array_equal(np.asarray(fu.reset(jax.random.PRNGKey(5), table, params)[1]), np.asarray(o))
    assert int(again.t) == 0 and bool(state.started) == bool(again.started)


def test_step_autoreset_resets_at_either_end_and_keeps_the_terminal_observation():
    params = fu.make_params(max_episode_steps=50)
    table = fu.path_table("random", 4, seed=2, max_vertices=V)

    def run(key):
        k0, key = jax.random.split(key)
        state, _ = fu.reset(k0, table, params)

        def body(c, _):
            state, key = c
            key, k_act, k_reset = jax.random.split(key, 3)
            action = jax.random.uniform(k_act, (2,), jnp.float32, -1.0, 1.0)
            new, tr = fu.step_autoreset(state, action, k_reset, table, params)
            plain, tr_plain = fu.step(state, action, params)
            fresh, fresh_obs = fu.reset(k_reset, table, params)
            return (new, key), (tr, tr_plain, new.t, fresh_obs, fu.observation(new, params))

        return jax.lax.scan(body, (state, key), None, length=600)[1]

    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    # three envs side by side (the reset's cond becomes a select under vmap), and one alone
    tr, tr_plain, t, fresh_obs, new_obs = out = jax.tree.map(np.asarray, jax.jit(jax.vmap(run))(keys))
    alone = jax.jit(run)(keys[1])
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a[1], b, rtol=0, atol=1e-6), out, alone)
    done = tr.terminated | tr.truncated
    assert done.sum(axis=1).min() >= 4 and tr.truncated.any() and tr.terminated.any()
    np.testing.assert_array_equal(tr.next_obs, tr_plain.next_obs)  # the terminal observation
    np.testing.assert_array_equal(t[done], 0)
    np.testing.assert_array_equal(new_obs[done], fresh_obs[done])
    np.testing.assert_array_equal(tr.obs[:, 1:], new_obs[:, :-1])  # the next step acts on it
    assert t[~done].min() >= 1 and t.max() == 49
