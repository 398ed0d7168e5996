"""The fused PPO (pathrl.rl.fused.ppo): seeding, the update schedule, GAE and the loss against NumPy."""

import numpy as np
import pytest

pytest.importorskip("pathrl.rl.fused.env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.rl.advantages import gae as course_gae  # noqa: E402
from pathrl.rl.fused.loop import train  # noqa: E402
from pathrl.rl.fused.ppo import PPO, gae  # noqa: E402


def test_same_seed_same_run_and_seeds_differ():
    algo = PPO()
    a, b, c = (train(algo, s, 600, eval_episodes=[3, 6]) for s in (0, 0, 1))
    np.testing.assert_array_equal(a["states"], b["states"])
    assert a["evaluations"] == b["evaluations"]
    assert not np.array_equal(a["states"], c["states"])
    assert a["evaluations"] != c["evaluations"]
    assert int(a["carry"].n_updates) == (600 - 1) // 128  # the 4 full rollouts before step 600


def _np_mlp(layers, x):
    for w, b in layers[:-1]:
        x = np.tanh(x @ np.asarray(w, np.float64) + np.asarray(b, np.float64))
    w, b = layers[-1]
    return x @ np.asarray(w, np.float64) + np.asarray(b, np.float64)


def test_updates_every_n_steps_and_the_rollout_sb3_stores():
    algo = PPO()  # SB3's time-limit bootstrap
    n = algo.n_steps

    @jax.jit
    def chunk(c):
        def body(c, _):
            c, tr = algo.step(c)
            return c, (tr, c.n_updates, c.params["log_std"][0])

        return jax.lax.scan(body, c, None, length=n)

    c1, (tr, upd1, std1) = chunk(algo.init(jax.random.PRNGKey(3)))
    c2, (_, upd2, std2) = chunk(c1)
    c3, (_, upd3, std3) = chunk(c2)
    updates = np.concatenate([upd1, upd2, upd3])
    np.testing.assert_array_equal(updates, np.arange(3 * n) // n)  # after step k: (k - 1) // 128
    log_std = np.concatenate([std1, std2, std3])
    changed = np.flatnonzero(np.diff(log_std) != 0) + 1  # 0-based indices of the steps that trained
    np.testing.assert_array_equal(changed, [n, 2 * n])

    # The first rollout, full and not yet trained on: SB3's buffer, then GAE as the update sees it.
    ro, p = c1.rollout, c1.params
    np.testing.assert_array_equal(ro.obs, tr.obs)
    np.testing.assert_array_equal(ro.action, tr.action)  # unclipped
    assert np.abs(np.asarray(ro.action)).max() > 1.0  # some samples beyond the action space
    trunc = np.asarray(tr.truncated)
    assert np.flatnonzero(trunc).tolist() == [99]  # the 100-step time limit, inside the rollout
    np.testing.assert_array_equal(ro.done, trunc.astype(np.float32))
    values = _np_mlp(p["vf"], np.asarray(tr.obs, np.float64))[:, 0]
    next_values = _np_mlp(p["vf"], np.asarray(tr.next_obs, np.float64))[:, 0]
    np.testing.assert_allclose(ro.value, values, atol=1e-5)
    rewards = np.asarray(tr.reward, np.float64)
    np.testing.assert_allclose(ro.reward, rewards + algo.gamma * trunc * next_values, atol=1e-5)
    last_value = float(_np_mlp(p["vf"], np.asarray(c1.env.xv, np.float64)[None])[0, 0])
    next_values[-1] = last_value
    want_adv, want_ret = course_gae(rewards, values, np.zeros(n), trunc, next_values, algo.gamma, algo.gae_lambda)
    adv, ret = gae(ro.reward, ro.value, ro.done, algo.value(p, c1.env.xv), algo.gamma, algo.gae_lambda)
    np.testing.assert_allclose(adv, want_adv, atol=1e-4)
    np.testing.assert_allclose(ret, want_ret, atol=1e-4)


@pytest.mark.parametrize("timeout_as_terminal", [False, True])
def test_gae_on_a_hand_made_rollout_with_a_truncation(timeout_as_terminal):
    algo = PPO(timeout_as_terminal=timeout_as_terminal)
    rng = np.random.default_rng(0)
    rewards, values, next_values = rng.normal(size=(3, 8))
    trunc = np.zeros(8, bool)
    trunc[3] = True  # the episode is cut after step 3; step 4 starts the next one
    last_value = 0.7  # V of the state after the rollout's last step
    stored = algo.stored_reward(jnp.asarray(rewards, jnp.float32), jnp.asarray(trunc), jnp.asarray(next_values, jnp.float32))
    adv, ret = gae(stored, jnp.asarray(values, jnp.float32), jnp.asarray(trunc, jnp.float32), last_value, 0.99, 0.95)
    # NumPy (pathrl.rl.advantages.gae): SB2 sees a terminal end, SB3 a truncation bootstrapped from V(s'_3)
    bootstrap = np.append(next_values[:-1], last_value)
    none = np.zeros(8, bool)
    term, cut = (trunc, none) if timeout_as_terminal else (none, trunc)
    want_adv, want_ret = course_gae(rewards, values, term, cut, bootstrap, 0.99, 0.95)
    np.testing.assert_allclose(adv, want_adv, atol=1e-5)
    np.testing.assert_allclose(ret, want_ret, atol=1e-5)
    if timeout_as_terminal:  # by hand: no bootstrap, and nothing from the next episode
        assert float(adv[3]) == pytest.approx(rewards[3] - values[3], abs=1e-6)
    else:
        assert float(adv[3]) == pytest.approx(rewards[3] + 0.99 * next_values[3] - values[3], abs=1e-6)


def test_clipped_loss_equals_a_hand_computation():
    algo = PPO()
    params = algo.init(jax.random.PRNGKey(1)).params
    params = dict(params, log_std=jnp.asarray([0.3], jnp.float32))
    rng = np.random.default_rng(2)
    obs = rng.uniform(-5, 5, size=(4, 2))
    action = rng.normal(size=(4, 1))
    mean = _np_mlp(params["pi"], obs)
    value = _np_mlp(params["vf"], obs)[:, 0]
    std = np.exp(0.3)
    log_prob = (-0.5 * ((action - mean) / std) ** 2 - 0.3 - 0.5 * np.log(2 * np.pi)).sum(axis=1)
    old_log_prob = log_prob - np.array([0.5, -0.5, 0.05, 0.3])  # ratios e^0.5 and e^-0.5 are clipped
    old_value = value - np.array([0.5, -0.1, 0.3, -0.4])  # three of four value changes are clipped
    advantage = np.array([1.0, -2.0, 0.5, 3.0])
    returns = rng.normal(size=4)

    a = (advantage - advantage.mean()) / (advantage.std(ddof=1) + 1e-8)
    ratio = np.exp(log_prob - old_log_prob)
    policy_loss = -np.mean(np.minimum(a * ratio, a * np.clip(ratio, 0.8, 1.2)))
    v_clipped = old_value + np.clip(value - old_value, -0.2, 0.2)
    value_loss = np.mean((returns - v_clipped) ** 2)
    entropy_loss = -(0.5 + 0.5 * np.log(2 * np.pi) + 0.3)
    want = policy_loss + 0.01 * entropy_loss + 0.5 * value_loss

    f32 = [jnp.asarray(x, jnp.float32) for x in (obs, action, old_log_prob, old_value, advantage, returns)]
    loss, (pl, vl, el) = algo.loss(params, *f32)
    assert float(pl) == pytest.approx(policy_loss, abs=1e-5)
    assert float(vl) == pytest.approx(value_loss, abs=1e-5)
    assert float(el) == pytest.approx(entropy_loss, abs=1e-6)
    assert float(loss) == pytest.approx(want, abs=1e-5)


def test_from_preset_round_trips_the_preset_and_rejects_the_rest():
    import torch.nn as nn

    from pathrl.rl.agents import PRESETS

    preset = PRESETS["sb2"]["ppo"]
    algo = PPO.from_preset(preset, timeout_as_terminal=True)
    assert algo == PPO(timeout_as_terminal=True) and hash(algo) == hash(PPO(timeout_as_terminal=True))
    assert algo.to_preset() == preset
    assert PPO.from_preset(PPO(activation="relu", pi_arch=(32,)).to_preset()) == PPO(activation="relu", pi_arch=(32,))
    with pytest.raises(ValueError, match="unknown key 'target_kl'"):
        PPO.from_preset({**preset, "target_kl": 0.01})
    with pytest.raises(ValueError, match="activation_fn"):
        PPO.from_preset({**preset, "policy_kwargs": {**preset["policy_kwargs"], "activation_fn": nn.ELU}})
    with pytest.raises(ValueError, match="ortho_init"):
        PPO.from_preset({**preset, "policy_kwargs": {**preset["policy_kwargs"], "ortho_init": False}})
    with pytest.raises(ValueError, match="batch_size"):
        PPO.from_preset({**preset, "batch_size": 48})
