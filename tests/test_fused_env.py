"""The fused backend's JAX double integrator against the gymnasium env (float32 round-off)."""

import numpy as np
import pytest

fenv = pytest.importorskip("pathrl.rl.fused.env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.envs.double_integrator import DoubleIntegratorEnv  # noqa: E402


@pytest.mark.parametrize("start", [(0.0, 0.0), (9.9, 2.4), (-9.95, -2.0), (5.5, 0.3)])
def test_steps_match_the_gymnasium_env(start):
    rng = np.random.default_rng(0)
    env = DoubleIntegratorEnv()
    env.reset(seed=0)
    env.state = start
    state = fenv.EnvState(jnp.asarray(start, jnp.float32), jnp.zeros((), jnp.int32))
    step = jax.jit(lambda s, a: fenv.step(s, a, jax.random.PRNGKey(0), False))
    for _ in range(100):
        a = rng.uniform(-1.5, 1.5, size=1).astype(np.float32)  # beyond the box: both clip
        obs, reward, terminated, truncated, _ = env.step(a)
        state, tr = step(state, jnp.asarray(a))
        np.testing.assert_allclose(np.asarray(tr.next_obs), obs, rtol=0, atol=2e-5)
        assert float(tr.reward) == pytest.approx(reward, abs=2e-5)
        assert bool(tr.truncated) == truncated and not terminated
    assert int(state.t) == 0 and np.allclose(np.asarray(state.xv), 0.0)  # reset at the limit


def test_exploring_starts_cover_the_box_and_are_seeded():
    starts = jax.vmap(lambda k: fenv.start_state(k, True))(jax.random.split(jax.random.PRNGKey(3), 2000))
    s = np.asarray(starts)
    assert s[:, 0].min() < -9.5 and s[:, 0].max() > 9.5 and np.abs(s[:, 1]).max() <= 2.5
    again = jax.vmap(lambda k: fenv.start_state(k, True))(jax.random.split(jax.random.PRNGKey(3), 2000))
    np.testing.assert_array_equal(s, np.asarray(again))


def test_episode_from_origin_matches_the_gymnasium_env():
    env = DoubleIntegratorEnv()
    env.reset(seed=0)
    total = sum(env.step(np.array([1.0], np.float32))[1] for _ in range(100))
    ret, final = jax.jit(lambda: fenv.episode_from_origin(lambda obs: jnp.ones(1)))()
    assert float(ret) == pytest.approx(total, abs=1e-3)
    np.testing.assert_allclose(np.asarray(final), env.state, atol=1e-4)


def test_exploring_starts_at_rest_draw_the_positions_of_uniform_starts_with_velocity_zero():
    keys = jax.random.split(jax.random.PRNGKey(3), 200)
    uniform = np.stack([np.asarray(fenv.start_state(k, True)) for k in keys])
    rest = np.stack([np.asarray(fenv.start_state(k, fenv.ES_AT_REST)) for k in keys])
    np.testing.assert_array_equal(rest[:, 0], uniform[:, 0])
    assert np.all(rest[:, 1] == 0.0) and np.abs(uniform[:, 1]).max() > 2.0
    assert rest[:, 0].min() < -8 and rest[:, 0].max() > 8  # the whole position range
    assert fenv.check_exploring_starts(1) is True and fenv.check_exploring_starts(fenv.ES_AT_REST) == "at_rest"
    with pytest.raises(ValueError, match=r"^exploring_starts must be a bool or 'at_rest', got 'rest'$"):
        fenv.check_exploring_starts("rest")


def test_run_online_es_at_rest_starts_every_episode_at_rest_and_says_so():
    from pathrl.experiments.exploration import run_online
    from pathrl.experiments.exploration_ablations import ablation_jobs

    r = run_online("ppo", True, 0, 300, backend="fused", es_at_rest=True)
    assert r["es_at_rest"] is True and r["exploring_starts"] is True
    first = r["states"][::100]  # the state after each episode's first step: |v| <= u_max dt
    assert np.abs(first[:, 1]).max() <= 0.1 + 1e-6
    assert "es_at_rest" not in run_online("ppo", True, 0, 300, backend="fused")
    with pytest.raises(ValueError, match=r"^es_at_rest=True needs exploring_starts=True and backend='fused'"):
        run_online("ppo", False, 0, 300, backend="fused", es_at_rest=True)
    with pytest.raises(ValueError, match=r"^es_at_rest must be True or False, got 1$"):
        run_online("ppo", True, 0, 300, backend="fused", es_at_rest=1)
    triples = ablation_jobs("es_at_rest", [0], 1000)
    assert [v.control for v, _, _ in triples] == [("ddpg", True), ("ppo", True), ("sac", True)]
    for _, job, control in triples:
        assert job.kwargs == {**control.kwargs, "es_at_rest": True} and control.kwargs["backend"] == "fused"
