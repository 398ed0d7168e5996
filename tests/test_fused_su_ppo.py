"""Fused PPO at the "spinning_up" preset (pathrl.rl.fused.ppo.SpinningUpPPO) against SB3's
SpinningUpPPO (pathrl.rl.spinning_up), which the committed path-following results ran: the same
weights and the same 4000-step unicycle rollout give the same update; the terminated/truncated
bootstrap; from_preset; a short training that is deterministic for a seed."""

import dataclasses

import numpy as np
import pytest

fu = pytest.importorskip("pathrl.rl.fused.unicycle_env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import torch as th  # noqa: E402
from _fused_checks import assert_predict_is_the_clipped_act  # noqa: E402

from pathrl.rl import fused  # noqa: E402
from pathrl.rl.fused.ppo import PPO, Rollout, SpinningUpPPO, _log_prob  # noqa: E402

ENV = dict(lookahead=0.3, max_episode_steps=100)  # short episodes: time limits and exits in one rollout
V_ENDS = ("mlp_extractor.value_net.", "value_net.")


@pytest.fixture(scope="module")
def rollout():
    """A full rollout of the preset on the unicycle env, not yet trained on: (algo, carry, transitions)."""
    task = fu.UnicycleTask(fu.make_params(**ENV), fu.path_table("random", 20, seed=0))
    algo = fused.make("ppo", "spinning_up", env=task)

    def body(c, _):
        c, tr = algo.step(c)
        return c, (tr.reward, tr.next_obs, tr.terminated, tr.truncated)

    carry, trs = jax.jit(lambda c: jax.lax.scan(body, c, None, length=algo.n_steps))(algo.init(jax.random.PRNGKey(0)))
    return algo, carry, trs


def _layers(policy):
    lin = lambda seq: [m for m in seq if isinstance(m, th.nn.Linear)]  # noqa: E731
    return (lin(policy.mlp_extractor.policy_net) + [policy.action_net],
            lin(policy.mlp_extractor.value_net) + [policy.value_net])


def _sb3(algo, carry, params=None, dtype=th.float32, **overrides):
    """SB3's SpinningUpPPO at the preset (with ``overrides``), holding ``params`` (default: the
    carry's) and the carry's rollout, its returns and advantages computed by its own buffer, in
    ``dtype``."""
    from stable_baselines3.common.logger import Logger

    from pathrl.envs.unicycle import UnicyclePathEnv
    from pathrl.rl.agents import make_agent

    model = make_agent("ppo", UnicyclePathEnv(**ENV), preset="spinning_up", **overrides)
    model.set_logger(Logger(None, []))
    params = carry.params if params is None else params
    pi_layers, vf_layers = _layers(model.policy)
    model.policy.to(dtype)  # the same Parameter objects: the optimisers keep them
    with th.no_grad():
        for layers, ps in ((pi_layers, params["pi"]), (vf_layers, params["vf"])):
            for lin, (w, b) in zip(layers, ps, strict=True):
                lin.weight.copy_(th.tensor(np.asarray(w).T))
                lin.bias.copy_(th.tensor(np.asarray(b)))
        model.policy.log_std.copy_(th.tensor(np.asarray(params["log_std"])))
    ro, buf = carry.rollout, model.rollout_buffer
    done = np.asarray(ro.done)
    buf.reset()
    f = th.empty((), dtype=dtype).numpy().dtype
    buf.observations = np.asarray(ro.obs, f)[:, None]
    buf.actions = np.asarray(ro.action, f)[:, None]
    buf.rewards = np.asarray(ro.reward, f)[:, None]
    buf.episode_starts = np.concatenate([[1.0], done[:-1]]).astype(f)[:, None]  # SB3 marks the step after an end
    buf.values = np.asarray(ro.value, f)[:, None]
    buf.log_probs = np.asarray(ro.log_prob, f)[:, None]
    buf.advantages, buf.returns = np.zeros_like(buf.values), np.zeros_like(buf.values)
    buf.pos, buf.full = algo.n_steps, True
    last_value = float(algo.value(carry.params, algo.task.obs(carry.env)))
    buf.compute_returns_and_advantage(th.tensor([[last_value]]), np.array([done[-1]]))
    return model, last_value


def _max_error(model, params):
    pi_layers, vf_layers = _layers(model.policy)

    def err(layers, ps):
        return max(max(np.abs(np.asarray(w).T - lin.weight.detach().numpy()).max(),
                       np.abs(np.asarray(b) - lin.bias.detach().numpy()).max()) for lin, (w, b) in zip(layers, ps))

    log_std = np.abs(np.asarray(params["log_std"]) - model.policy.log_std.detach().numpy()).max()
    return max(err(pi_layers, params["pi"]), log_std), err(vf_layers, params["vf"])


def test_the_rollout_is_what_sb3_stores_and_its_targets_are_the_reward_to_go_buffers(rollout):
    algo, carry, (reward, next_obs, terminated, truncated) = rollout
    ro = carry.rollout
    term, trunc = np.asarray(terminated), np.asarray(truncated)
    assert term.sum() >= 10 and trunc.sum() >= 10 and not (term & trunc).any()  # both ends, in one rollout
    np.testing.assert_array_equal(np.asarray(ro.done), (term | trunc).astype(np.float32))
    # the stored reward: gamma V(terminal obs) added at a time limit only (SB3's collect_rollouts)
    v_next = np.asarray(algo.value(carry.params, next_obs))
    want = np.asarray(reward) + algo.gamma * np.where(trunc, v_next, 0.0)
    np.testing.assert_allclose(np.asarray(ro.reward), want, rtol=1e-6, atol=1e-4)
    # V(s) and log pi(a|s) as SB3's policy gives them from the same weights
    model, last_value = _sb3(algo, carry)
    with th.no_grad():
        v, lp, _ = model.policy.evaluate_actions(th.tensor(np.asarray(ro.obs)), th.tensor(np.asarray(ro.action)))
    np.testing.assert_allclose(np.asarray(ro.value), v.numpy()[:, 0], rtol=0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ro.log_prob), lp.numpy(), rtol=0, atol=1e-5)  # measured 1e-6
    # advantages (GAE 0.97, normalised over the epoch) and rewards-to-go: RewardToGoBuffer's
    adv, ret = algo.targets(ro, last_value)
    sb3_adv = model.rollout_buffer.advantages[:, 0]
    np.testing.assert_allclose(np.asarray(adv), (sb3_adv - sb3_adv.mean()) / sb3_adv.std(), rtol=0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), model.rollout_buffer.returns[:, 0], rtol=1e-5, atol=1e-3)


# Each case is the preset with one change, so that no probability ratio reaches the clip's edge
# within float32 round-off of it (see the preset case below): a slow policy (80 steps, no stop)
# and an early KL stop.
@pytest.mark.parametrize("overrides, stopped", [(dict(pi_lr=3e-5), False), (dict(target_kl=0.002), True)])
def test_one_update_matches_spinning_up_ppo_on_sb3(rollout, overrides, stopped):
    algo, carry, _ = rollout
    fused_algo = fused.make("ppo", "spinning_up", env=algo.env, **overrides)
    params, _, stop = jax.jit(fused_algo.update)(carry.params, carry.opt_state, carry.rollout,
                                                 algo.value(carry.params, algo.task.obs(carry.env)))
    model, _ = _sb3(algo, carry, **overrides)
    model.train()
    assert int(stop) == model.stop_iters[-1]
    assert (int(stop) < 79) == stopped
    pi_err, vf_err = _max_error(model, params)
    assert pi_err < 1e-6 and vf_err < 5e-6  # measured: 1.2e-7 and 6e-8 (pi), 1.1e-6 (v: 80 steps, moved 0.11)
    moved = max(np.abs(np.asarray(a) - np.asarray(b)).max() for a, b in zip(jax.tree.leaves(params),
                                                                             jax.tree.leaves(carry.params)))
    assert moved > 1e-3


def test_a_clipped_policy_step_matches(rollout):
    """The clipped surrogate's gradient where the clip is active: one policy step from a policy
    moved 20 steps away from the one that acted (13% of the ratios outside [0.8, 1.2])."""
    algo, carry, _ = rollout
    moved_algo = dataclasses.replace(algo, train_pi_iters=20, train_v_iters=0, target_kl=1e3)
    moved, _, _ = jax.jit(moved_algo.update)(carry.params, carry.opt_state, carry.rollout, 0.0)
    ro = carry.rollout
    ratio = np.exp(np.asarray(_log_prob(algo.mean(moved, ro.obs), moved["log_std"], ro.action) - ro.log_prob))
    assert 0.1 < np.mean((ratio < 0.8) | (ratio > 1.2)) < 0.9
    one = dataclasses.replace(moved_algo, train_pi_iters=1)
    fresh = one.init(jax.random.PRNGKey(0)).opt_state  # SB3's optimisers are fresh too
    params, _, _ = jax.jit(one.update)(moved, fresh, ro, algo.value(carry.params, algo.task.obs(carry.env)))
    model, _ = _sb3(algo, carry, params=moved, train_pi_iters=1, train_v_iters=0, target_kl=1e3)
    model.train()
    pi_err, vf_err = _max_error(model, params)
    assert pi_err < 1e-6 and vf_err == 0.0  # measured 5e-8 (log_std moved 3e-4)


def test_the_presets_update_agrees_as_far_as_round_off_allows(rollout):
    """The preset itself: the same stop and value network; the policy agrees to 1e-3, not to
    round-off: by the 8th step a ratio lies within 1e-4 of the clip's edge (1.19997 in SB3, 1.20004
    here, from round-off grown through the steps), its gradient term switches on in one and off in
    the other, and the two policies part (measured: 1.2e-7 after 80 steps with clip_range 100)."""
    algo, carry, _ = rollout
    params, _, stop = jax.jit(algo.update)(carry.params, carry.opt_state, carry.rollout,
                                           algo.value(carry.params, algo.task.obs(carry.env)))
    model, _ = _sb3(algo, carry)
    model.train()
    assert int(stop) == model.stop_iters[-1]
    pi_err, vf_err = _max_error(model, params)
    assert pi_err < 5e-3 and vf_err < 5e-6  # measured 1.0e-3 (the policy moved 2.7e-2) and 1.1e-6


def test_the_presets_update_is_spinning_up_ppos_in_float64(rollout, monkeypatch):
    """The preset's update in float64 on both sides: the same algorithm (measured: the policy to
    2.8e-10, the clip's edge amplifying float64's round-off as it does float32's, the value
    network to 6e-13), the ratio at the clip's edge of the float32 case on the same side in both."""
    algo, carry, _ = rollout
    monkeypatch.setattr("stable_baselines3.common.policies.preprocess_obs", lambda obs, *a, **k: obs)  # SB3's float32 cast
    model, last_value = _sb3(algo, carry, dtype=th.float64)
    model.train()
    with jax.enable_x64(True):
        to64 = lambda t: jax.tree.map(lambda x: x.astype(jnp.float64) if x.dtype == jnp.float32 else x, t)  # noqa: E731
        params = to64(carry.params)
        opt_state = algo._init_opt_state(params)  # fresh, as SB3's
        params, _, stop = jax.jit(algo.update)(params, opt_state, to64(carry.rollout), jnp.float64(last_value))
        assert params["log_std"].dtype == jnp.float64
        assert int(stop) == model.stop_iters[-1]
        pi_err, vf_err = _max_error(model, params)
    assert pi_err < 1e-8 and vf_err < 1e-10, (pi_err, vf_err)


@pytest.mark.parametrize("timeout_as_terminal", [False, True])
def test_terminated_and_truncated_on_a_constructed_rollout(timeout_as_terminal):
    """Episodes end at step 2 (terminated: no bootstrap) and step 5 (truncated: reward + gamma
    V(terminal obs)); SB3's RewardToGoBuffer on the rewards SB3 stores, and by hand."""
    from gymnasium import spaces

    from pathrl.rl.spinning_up import RewardToGoBuffer

    algo = SpinningUpPPO(n_steps=8, batch_size=8, timeout_as_terminal=timeout_as_terminal)
    rng = np.random.default_rng(0)
    rewards, values, v_terminal = rng.normal(size=(3, 8))
    term, trunc = np.zeros(8, bool), np.zeros(8, bool)
    term[2], trunc[5] = True, True
    done = term | trunc
    last_value = 0.7
    stored = algo.stored_reward(jnp.asarray(rewards, jnp.float32), jnp.asarray(trunc), jnp.asarray(v_terminal, jnp.float32))
    sb3_reward = rewards + (0.0 if timeout_as_terminal else 0.99 * trunc * v_terminal)
    np.testing.assert_allclose(np.asarray(stored), sb3_reward, atol=1e-6)
    ro = Rollout(jnp.zeros((8, 2)), jnp.zeros((8, 2)), stored, jnp.asarray(done, jnp.float32),
                 jnp.asarray(values, jnp.float32), jnp.zeros(8))
    adv, ret = algo.targets(ro, last_value)
    buf = RewardToGoBuffer(8, spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (2,)), gamma=0.99, gae_lambda=0.97)
    buf.rewards[:, 0], buf.values[:, 0] = sb3_reward, values
    buf.episode_starts[:, 0] = np.concatenate([[1.0], done[:-1]])
    buf.compute_returns_and_advantage(th.tensor([[last_value]]), np.array([False]))
    a = buf.advantages[:, 0]
    np.testing.assert_allclose(np.asarray(adv), (a - a.mean()) / a.std(), atol=1e-5)
    np.testing.assert_allclose(np.asarray(ret), buf.returns[:, 0], atol=1e-5)
    # by hand: the reward-to-go stops at the termination, bootstraps at the truncation
    r2 = rewards[2]
    assert float(ret[2]) == pytest.approx(r2, abs=1e-6)
    bootstrap = 0.0 if timeout_as_terminal else 0.99 * v_terminal[5]
    assert float(ret[5]) == pytest.approx(rewards[5] + bootstrap, abs=1e-6)
    assert float(ret[4]) == pytest.approx(rewards[4] + 0.99 * (rewards[5] + bootstrap), abs=1e-5)
    assert float(ret[7]) == pytest.approx(rewards[7] + 0.99 * last_value, abs=1e-6)


def test_from_preset_carries_the_preset_and_refuses_what_it_cannot_express():
    from pathrl.rl.agents import preset_kwargs

    su = preset_kwargs("ppo", "spinning_up")
    algo = PPO.from_preset(su)
    assert algo == SpinningUpPPO() and isinstance(algo, SpinningUpPPO)
    assert (algo.n_steps, algo.pi_lr, algo.vf_lr, algo.train_pi_iters, algo.train_v_iters, algo.target_kl,
            algo.gae_lambda, algo.log_std_init, algo.ortho_init) == (4000, 3e-4, 1e-3, 80, 80, 0.01, 0.97, -0.5, False)
    assert PPO.from_preset(algo.to_preset()) == algo
    assert PPO.from_preset({**su, "n_steps": 256}).batch_size == 256  # SB3's update takes the whole rollout
    pf = PPO.from_preset(preset_kwargs("ppo", "path_following"))  # SB3's defaults, ReLU networks
    assert type(pf) is PPO and (pf.n_steps, pf.batch_size, pf.n_epochs, pf.learning_rate, pf.activation,
                                pf.clip_range_vf, pf.ent_coef) == (2048, 64, 10, 3e-4, "relu", None, 0.0)
    with pytest.raises(ValueError, match="normalize_advantage=False cannot be expressed"):
        PPO.from_preset({**su, "normalize_advantage": False})
    with pytest.raises(ValueError, match="unknown key 'use_sde'"):
        PPO.from_preset({**su, "use_sde": True})
    with pytest.raises(ValueError, match="pi_lr must be a constant"):
        PPO.from_preset({**su, "pi_lr": lambda p: 1e-3})
    with pytest.raises(ValueError, match="the presets"):
        fused.make("ppo", "sb3")


def test_a_short_training_on_the_unicycle_env_runs_and_is_deterministic():
    from pathrl.rl.fused.path_following import train

    kw = dict(env_kwargs=dict(lookahead=0.3), steps=1500, warmup_steps=700, n_steps=500, n_paths=50)
    a, b, c = (train("ppo", "spinning_up", seed=s, **kw) for s in (0, 0, 1))
    for k in ("episode_returns", "episode_lengths", "stop_iters"):
        np.testing.assert_array_equal(a[k], b[k])
    jax.tree.map(np.testing.assert_array_equal, a["params"], b["params"])
    assert not np.array_equal(a["params"]["log_std"], c["params"]["log_std"])
    assert len(a["stop_iters"]) == 3 and int(a["carry"].n_updates) == 3  # after 500, 1000 and (finish) 1500 steps
    # finish: the update SB3's learn does after the last rollout, the one a next step would do first
    d = train("ppo", "spinning_up", seed=0, finish=False, **dict(kw, steps=1501))
    jax.tree.map(np.testing.assert_array_equal, a["params"], d["params"])
    assert len(a["episode_returns"]) >= 3 and a["episode_lengths"].sum() == a["episode_ends"][-1] <= 1500
    assert np.isfinite(a["episode_returns"]).all() and (a["episode_lengths"] <= 400).all()
    assert_predict_is_the_clipped_act(a)


def test_the_warm_up_paths_until_warmup_steps_then_the_table():
    """PathCurriculum's switch: an episode ending at or before step ``warmup_steps`` (counted from
    1) restarts on the warm-up path, a later one on the table's."""
    from pathrl.rl.fused.path_following import make_task

    task = make_task(ENV, warmup_steps=300, warmup_path="line", n_paths=5)
    line_length = float(task.warmup_table.length[0])
    assert not np.isclose(np.asarray(task.table.length), line_length).any()

    def body(c, k):
        k_act, k_env = jax.random.split(k)
        c, tr = task.step(c, jax.random.uniform(k_act, (2,), minval=-1.0, maxval=1.0), k_env)
        return c, (tr.terminated | tr.truncated, c.state.path.length)

    _, (ends, length) = jax.jit(lambda c, ks: jax.lax.scan(body, c, ks))(
        task.reset(jax.random.PRNGKey(0)), jax.random.split(jax.random.PRNGKey(1), 800))
    ends, length = np.asarray(ends), np.asarray(length)
    assert np.isclose(length[0], line_length)
    steps = np.flatnonzero(ends) + 1  # the step (from 1) each episode ended at
    assert (steps <= 300).sum() >= 2 and (steps > 300).sum() >= 2
    for n in steps[steps < 800]:
        assert np.isclose(length[n - 1], line_length) == (n <= 300), n  # the path the next episode runs on


def test_the_path_following_presets_update_is_sb3s_ppo_in_float64(monkeypatch):
    """"path_following" (SB3's PPO defaults, ReLU networks): one update (10 epochs of 32
    minibatches of 64, gradient clipping, one Adam) on a 2048-step unicycle rollout, here and in
    SB3's ``PPO.train`` with the same permutations, both in float64."""
    from stable_baselines3.common.logger import Logger

    from pathrl.envs.unicycle import UnicyclePathEnv
    from pathrl.rl.agents import make_agent

    task = fu.UnicycleTask(fu.make_params(**ENV), fu.path_table("random", 20, seed=0))
    algo = fused.make("ppo", "path_following", env=task)
    assert type(algo) is PPO and (algo.n_steps, algo.batch_size, algo.n_epochs, algo.activation) == (2048, 64, 10, "relu")

    def body(c, _):
        return algo.step(c)[0], None

    carry, _ = jax.jit(lambda c: jax.lax.scan(body, c, None, length=algo.n_steps))(algo.init(jax.random.PRNGKey(1)))
    last_value = float(algo.value(carry.params, task.obs(carry.env)))
    key = jax.random.PRNGKey(5)
    perms = [np.asarray(jax.random.permutation(k, algo.n_steps)) for k in jax.random.split(key, algo.n_epochs)]

    model = make_agent("ppo", UnicyclePathEnv(**ENV), preset="path_following")
    model.set_logger(Logger(None, []))
    monkeypatch.setattr("stable_baselines3.common.policies.preprocess_obs", lambda obs, *a, **k: obs)  # SB3's float32 cast
    model.policy.to(th.float64)
    pi_layers, vf_layers = _layers(model.policy)
    with th.no_grad():
        for layers, ps in ((pi_layers, carry.params["pi"]), (vf_layers, carry.params["vf"])):
            for lin, (w, b) in zip(layers, ps, strict=True):
                lin.weight.copy_(th.tensor(np.asarray(w, np.float64).T))
                lin.bias.copy_(th.tensor(np.asarray(b, np.float64)))
        model.policy.log_std.copy_(th.tensor(np.asarray(carry.params["log_std"], np.float64)))
    ro, buf = carry.rollout, model.rollout_buffer
    done = np.asarray(ro.done)
    buf.reset()
    buf.observations, buf.actions = np.asarray(ro.obs, np.float64)[:, None], np.asarray(ro.action, np.float64)[:, None]
    buf.rewards, buf.values = np.asarray(ro.reward, np.float64)[:, None], np.asarray(ro.value, np.float64)[:, None]
    buf.log_probs = np.asarray(ro.log_prob, np.float64)[:, None]
    buf.episode_starts = np.concatenate([[1.0], done[:-1]])[:, None]
    buf.advantages, buf.returns = np.zeros_like(buf.values), np.zeros_like(buf.values)
    buf.pos, buf.full = algo.n_steps, True
    buf.compute_returns_and_advantage(th.tensor([[last_value]], dtype=th.float64), np.array([done[-1]]))
    it = iter(perms)
    monkeypatch.setattr(np.random, "permutation", lambda n: next(it))  # RolloutBuffer.get's, one per epoch
    model.train()
    monkeypatch.undo()

    with jax.enable_x64(True):
        to64 = lambda t: jax.tree.map(lambda x: x.astype(jnp.float64) if x.dtype == jnp.float32 else x, t)  # noqa: E731
        params = to64(carry.params)
        params, _ = jax.jit(algo.update)(params, algo._init_opt_state(params), to64(ro), jnp.float64(last_value), key)
        assert params["log_std"].dtype == jnp.float64
        pi_err, vf_err = _max_error(model, params)
        moved = max(np.abs(np.asarray(a) - np.asarray(b)).max()
                    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(to64(carry.params))))
    assert pi_err < 1e-8 and vf_err < 1e-8 and moved > 1e-2, (pi_err, vf_err, moved)  # measured 6e-17, 2e-16 (moved 0.15)
