"""The fused SAC (pathrl.rl.fused.sac): seeding, warm-up, targets, timeouts, presets, and SB3's update."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("pathrl.rl.fused.env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.rl.agents import PRESETS  # noqa: E402
from pathrl.rl.fused import loop  # noqa: E402
from pathrl.rl.fused.sac import SAC, Actor, soft_target, squashed_sample  # noqa: E402

STEPS, EVALS = 200, (1, 2)  # one chunk length (100 steps) for every run: one compilation


def run(algo=None, seed=0):
    return loop.train(algo or SAC(), seed, STEPS, eval_episodes=EVALS)


@pytest.fixture(scope="module")
def seed0():
    return run()


@dataclasses.dataclass(frozen=True)
class _Saturated(SAC):
    """SAC whose initial policy is tanh(10) = 1 with std e^-20: its actions are unmistakable."""

    def init(self, key):
        c = super().init(key)
        a = c.actor
        return c._replace(actor=Actor(a.latent, (a.mu[0], a.mu[1] + 10.0), (a.log_std[0], a.log_std[1] - 30.0)))


def _np_mlp(params, x):
    for i, (w, b) in enumerate(params):
        x = x @ np.asarray(w, np.float64) + np.asarray(b, np.float64)
        if i < len(params) - 1:
            x = np.maximum(x, 0.0)
    return x


def test_train_returns_its_documented_fields(seed0):
    assert seed0["states"].shape == (STEPS, 2) and seed0["states"].dtype == np.float32
    assert seed0["episode_returns"].shape == (STEPS // 100,) and seed0["episode_returns"].dtype == np.float64
    assert [e["episode"] for e in seed0["evaluations"]] == list(EVALS)
    for e in seed0["evaluations"]:
        assert set(e) == {"return", "final_state", "goal", "episode", "timestep"} and len(e["final_state"]) == 2
    assert seed0["compile_seconds"] > 0 and int(seed0["carry"].t) == STEPS


def test_same_seed_same_run_other_seed_other_run(seed0):
    again, other = run(), run(seed=1)
    np.testing.assert_array_equal(again["states"], seed0["states"])
    assert again["evaluations"] == seed0["evaluations"]
    for a, b in zip(jax.tree.leaves(again["carry"]), jax.tree.leaves(seed0["carry"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(other["states"], seed0["states"])
    assert other["evaluations"] != seed0["evaluations"]


def test_first_100_actions_are_uniform_not_the_policy(seed0):
    saturated = run(_Saturated())
    a, b = np.asarray(seed0["carry"].buffer.action[:, 0]), np.asarray(saturated["carry"].buffer.action[:, 0])
    np.testing.assert_array_equal(a[:100], b[:100])  # independent of the policy
    counts, _ = np.histogram(a[:100], bins=4, range=(-1, 1))
    assert counts.min() >= 12, counts  # spread over [-1, 1]
    assert b[100] == pytest.approx(1.0) and a[100] != pytest.approx(1.0)  # step 101: the policy's own


def test_truncation_is_done_only_with_timeout_as_terminal(seed0):
    buf = seed0["carry"].buffer
    assert np.all(np.asarray(buf.done[:STEPS]) == 0)
    np.testing.assert_array_equal(np.asarray(buf.next_obs[99]), seed0["states"][99])  # the terminal obs
    assert not np.allclose(np.asarray(buf.next_obs[99]), 0) and np.all(np.asarray(buf.obs[100]) == 0)
    done = np.asarray(run(SAC(timeout_as_terminal=True))["carry"].buffer.done[:STEPS])
    assert np.flatnonzero(done).tolist() == [99, 199]


def test_critic_target_and_log_prob_match_numpy():
    c = SAC().init(jax.random.PRNGKey(4))
    rng = np.random.default_rng(0)
    next_obs = rng.uniform(-5, 5, (8, 2)).astype(np.float32)
    next_action = rng.uniform(-1, 1, (8, 1)).astype(np.float32)
    logp, reward = rng.normal(size=8).astype(np.float32), rng.normal(size=8).astype(np.float32)
    done = np.array([0, 1, 0, 0, 1, 0, 0, 0], np.float32)
    got = soft_target(c.targets, next_obs, next_action, logp, reward, done, 0.3, 0.99)
    x = np.concatenate([next_obs, next_action], axis=1).astype(np.float64)
    q = [_np_mlp([(w[j], b[j]) for w, b in c.targets], x)[:, 0] for j in range(2)]
    want = reward + 0.99 * (1 - done) * (np.minimum(*q) - 0.3 * logp)
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)

    noise = rng.normal(size=(8, 1)).astype(np.float32)
    a, lp = squashed_sample(c.actor, next_obs, noise)
    h = np.maximum(_np_mlp(c.actor.latent, next_obs.astype(np.float64)), 0)
    mean = h @ np.asarray(c.actor.mu[0]) + np.asarray(c.actor.mu[1])
    log_std = np.clip(h @ np.asarray(c.actor.log_std[0]) + np.asarray(c.actor.log_std[1]), -20, 2)
    u = mean + np.exp(log_std) * noise
    want_lp = (-0.5 * noise**2 - log_std - 0.5 * np.log(2 * np.pi) - np.log(1 - np.tanh(u) ** 2 + 1e-6)).sum(1)
    np.testing.assert_allclose(np.asarray(a), np.tanh(u), atol=1e-6)
    np.testing.assert_allclose(np.asarray(lp), want_lp, rtol=1e-4, atol=1e-4)


def test_three_gradient_steps_match_sb3():
    """The same weights, batches and Gaussian draws through SB3's ``SAC.train`` and ``train_step``."""
    import gymnasium as gym
    import torch as th
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    from pathrl.rl.agents import make_agent

    algo = SAC()
    c = algo.init(jax.random.PRNGKey(7))
    model = make_agent("sac", gym.make("pathrl/DoubleIntegrator-v0"), preset="sb2", seed=0)
    model.set_logger(configure(None, []))

    def load(linears, params):
        for lin, (w, b) in zip(linears, params):
            lin.weight.data = th.tensor(np.asarray(w).T.copy())
            lin.bias.data = th.tensor(np.asarray(b).copy())

    load([model.actor.latent_pi[0], model.actor.latent_pi[2], model.actor.mu, model.actor.log_std],
         [*c.actor.latent, c.actor.mu, c.actor.log_std])
    for net, params in ((model.critic, c.critics), (model.critic_target, c.targets)):
        for j, qf in enumerate(net.q_networks):
            load([qf[0], qf[2], qf[4]], [(w[j], b[j]) for w, b in params])

    rng = np.random.default_rng(1)
    batches, noises = [], []
    for _ in range(3):
        obs, next_obs = rng.uniform(-8, 8, (2, 64, 2)).astype(np.float32)
        batches.append((obs, rng.uniform(-1, 1, (64, 1)).astype(np.float32), rng.normal(size=64).astype(np.float32),
                        next_obs, (rng.uniform(size=64) < 0.2).astype(np.float32)))
        noises.append(rng.normal(size=(2, 64, 1)).astype(np.float32))

    queue_b = [ReplayBufferSamples(*(th.tensor(v).reshape(64, -1) for v in (o, a, no, d, r)))
               for o, a, r, no, d in batches]
    queue_n = [th.tensor(n) for ns in noises for n in ns]
    model.replay_buffer.sample = lambda *args, **kw: queue_b.pop(0)
    original = DiagGaussianDistribution.sample
    DiagGaussianDistribution.sample = lambda self: self.distribution.loc + queue_n.pop(0) * self.distribution.scale
    try:
        model.train(gradient_steps=3, batch_size=64)
    finally:
        DiagGaussianDistribution.sample = original
    assert not queue_b and not queue_n

    step = jax.jit(algo.train_step)
    learner = c._replace(buffer=None, env=None, key=None)
    for batch, (n, nn) in zip(batches, noises):
        learner = step(learner, tuple(jnp.asarray(v) for v in batch), n, nn)

    def close(linears, params):
        for lin, (w, b) in zip(linears, params):
            np.testing.assert_allclose(lin.weight.detach().numpy().T, np.asarray(w), atol=2e-6)
            np.testing.assert_allclose(lin.bias.detach().numpy(), np.asarray(b), atol=2e-6)

    close([model.actor.latent_pi[0], model.actor.latent_pi[2], model.actor.mu, model.actor.log_std],
          [*learner.actor.latent, learner.actor.mu, learner.actor.log_std])
    for net, params in ((model.critic, learner.critics), (model.critic_target, learner.targets)):
        for j, qf in enumerate(net.q_networks):
            close([qf[0], qf[2], qf[4]], [(w[j], b[j]) for w, b in params])
    assert float(model.log_ent_coef.detach()) == pytest.approx(float(learner.log_alpha), abs=1e-7)


def test_from_preset_round_trips_and_refuses_what_it_cannot_express():
    preset = PRESETS["sb2"]["sac"]
    assert SAC.from_preset(preset) == SAC()
    assert SAC.from_preset(preset, exploring_starts=True, timeout_as_terminal=True) == SAC(True, True)
    hash(SAC())
    over = SAC.from_preset({**preset, "batch_size": 256, "learning_rate": 1e-3, "buffer_size": 1000,
                            "policy_kwargs": {**preset["policy_kwargs"], "net_arch": [256, 256]}})
    assert (over.batch_size, over.learning_rate, over.buffer_size, over.net_arch) == (256, 1e-3, 1000, (256, 256))
    assert SAC.from_preset({"ent_coef": 0.2}).learn_ent_coef is False
    with pytest.raises(ValueError, match="use_sde"):
        SAC.from_preset({**preset, "use_sde": True})
    with pytest.raises(ValueError, match="train_freq"):
        SAC.from_preset({**preset, "train_freq": 4})
    with pytest.raises(ValueError, match="net_arch"):
        SAC.from_preset({"policy_kwargs": {"net_arch": {"pi": [64], "qf": [64]}}})


def _layers(c):
    """Every (W, b) of the actor (latent, mu, log-std) and of each critic, with a name."""
    out = [(f"latent{i}", w, b) for i, (w, b) in enumerate(c.actor.latent)]
    out += [("mu", *c.actor.mu), ("log_std", *c.actor.log_std)]
    for j in range(2):
        out += [(f"q{j + 1}_{i}", w[j], b[j]) for i, (w, b) in enumerate(c.critics)]
    return out


def test_sb2_init_gives_glorot_kernels_and_zero_biases_on_every_layer():
    from pathrl.rl.fused.nets import glorot_uniform_init

    c = SAC(net_init="sb2").init(jax.random.PRNGKey(0))
    layers = _layers(c)
    assert len(layers) == 2 + 2 + 2 * 3  # two latent layers, two heads; three layers per critic
    for name, w, b in layers:
        w, b = np.asarray(w, np.float64), np.asarray(b)
        fan_in, fan_out = w.shape
        limit = np.sqrt(6.0 / (fan_in + fan_out))  # tf's glorot_uniform_initializer
        assert np.all(b == 0), name
        assert np.abs(w).max() <= limit and np.abs(w).max() > 0.8 * limit, name
        assert w.var() == pytest.approx(limit**2 / 3, rel=0.4), name  # >= 64 draws a layer: within 3.6 sd
    for a, b in zip(jax.tree.leaves(c.critics), jax.tree.leaves(c.targets)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # targets start as copies
    w, b = glorot_uniform_init(jax.random.PRNGKey(1), 300, 200)  # many draws: the variance closely
    assert float(jnp.var(w)) == pytest.approx(6.0 / 500 / 3, rel=0.02) and not np.any(np.asarray(b))
    with pytest.raises(ValueError, match=r"net_init must be one of \[None, 'sb2'\], got 'glorot'"):
        SAC(net_init="glorot")


def test_default_init_is_unchanged():
    """net_init=None draws what the code drew before the option existed: torch_linear_init on the
    same split keys (values recorded from that code at PRNGKey(0))."""
    from pathrl.rl.fused.nets import mlp_init, torch_linear_init

    c = SAC().init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(np.asarray(c.actor.latent[0][0]).ravel()[:3],
                               [-0.6056429743766785, -0.19442476332187653, -0.09066376835107803], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(c.critics[-1][1]).ravel(), [0.07635325193405151, 0.08576473593711853],
                               rtol=1e-6)
    k_lat, k_mu, k_std, k_q1, k_q2, _, _ = jax.random.split(jax.random.PRNGKey(0), 7)
    old = (mlp_init(k_lat, (2, 64, 64)), torch_linear_init(k_mu, 64, 1), torch_linear_init(k_std, 64, 1),
           jax.vmap(lambda k: mlp_init(k, (3, 64, 64, 1)))(jnp.stack([k_q1, k_q2])))
    new = (c.actor.latent, c.actor.mu, c.actor.log_std, c.critics)
    for a, b in zip(jax.tree.leaves(old), jax.tree.leaves(new), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert SAC() == SAC(net_init=None) and SAC().net_init is None


def test_sb2_init_run_is_deterministic_and_differs_from_the_default(seed0):
    sb2 = SAC(net_init="sb2")
    a, b = run(sb2), run(sb2)
    np.testing.assert_array_equal(a["states"], b["states"])
    assert a["evaluations"] == b["evaluations"]
    for x, y in zip(jax.tree.leaves(a["carry"]), jax.tree.leaves(b["carry"])):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(a["states"][:100], seed0["states"][:100])  # warm-up: the same uniform actions
    assert not np.array_equal(a["states"], seed0["states"])  # then the policy's, from other networks


# -- SB2's SAC v1 (algorithm="sb2"; stable_baselines/sac/sac.py and sac/policies.py at 259f278) -------------
SB2 = SAC(algorithm="sb2", net_init="sb2")


def test_default_run_is_unchanged(seed0):
    """algorithm="sb3" (the default, the committed runs') runs as the code did before the option
    existed: the seed-0 run's visited states and evaluations, recorded from that code."""
    assert SAC().algorithm == "sb3" and SAC() == SAC(algorithm="sb3")
    assert float(np.asarray(seed0["states"], np.float64).sum()) == pytest.approx(-308.33029871608596, rel=1e-6)
    assert [e["return"] for e in seed0["evaluations"]] == pytest.approx([12.710033416748047, 5.269820213317871],
                                                                        rel=1e-6)
    c = seed0["carry"]
    assert c.value is None and c.value_target is None and c.targets is not None
    assert int(c.opt[0][0].count) == STEPS - 101  # SB3 trains once num_timesteps > learning_starts


def test_bad_algorithm_is_refused():
    with pytest.raises(ValueError, match=r"^algorithm must be one of \['sb3', 'sb2'\], got 'v1'$"):
        SAC(algorithm="v1")
    with pytest.raises(ValueError, match=r"^algorithm must be one of \['sb3', 'sb2'\], got None$"):
        dataclasses.replace(SAC(), algorithm=None)


def test_sb2_has_a_value_network_whose_target_starts_as_its_copy_and_no_target_qs():
    key = jax.random.PRNGKey(0)
    c = SB2.init(key)
    assert c.targets is None  # SB2's target network holds V' only (sac.py lines 205-209)
    assert [w.shape for w, _ in c.value] == [(2, 64), (64, 64), (64, 1)]  # V(s): obs -> layers -> 1
    for w, b in c.value:  # net_init="sb2": tf.layers.dense's Glorot kernels and zero biases
        limit = np.sqrt(6.0 / sum(w.shape))
        assert not np.any(np.asarray(b)) and 0.8 * limit < np.abs(np.asarray(w)).max() <= limit
    for a, b in zip(jax.tree.leaves(c.value), jax.tree.leaves(c.value_target), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))  # target_init_op
    same_keys = SAC(net_init="sb2").init(key)  # the actor and Qs drawn as algorithm="sb3"'s
    for a, b in zip(jax.tree.leaves((same_keys.actor, same_keys.critics)), jax.tree.leaves((c.actor, c.critics)),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(np.asarray(c.value[0][0]), np.asarray(c.critics[0][0][0][:2]))  # V's own key
    assert jax.tree.structure(c.opt[1].m) == jax.tree.structure((c.critics, c.value))  # one Adam: Q1, Q2, V
    d = SAC(algorithm="sb2").init(key)  # V takes net_init: torch's default has non-zero biases
    assert np.any(np.asarray(d.value[0][1])) and SAC().init(key).value is None


def _np_actor(actor, obs, noise):
    """SB2's make_actor in float64: tanh(u) and logp_pi (policies.py lines 14-25, 57-63, 196-221)."""
    h = np.maximum(_np_mlp(actor.latent, obs), 0)
    mean = h @ np.asarray(actor.mu[0], np.float64) + np.asarray(actor.mu[1], np.float64)
    log_std = np.clip(h @ np.asarray(actor.log_std[0], np.float64) + np.asarray(actor.log_std[1], np.float64), -20, 2)
    std = np.exp(log_std)
    u = mean + noise * std
    logp = (-0.5 * (((u - mean) / (std + 1e-6)) ** 2 + 2 * log_std + np.log(2 * np.pi))).sum(1)
    return np.tanh(u), logp - np.log(1 - np.tanh(u) ** 2 + 1e-6).sum(1)


def _np_q(critics, j, obs, action):
    return _np_mlp([(w[j], b[j]) for w, b in critics], np.concatenate([obs, action], axis=1))[:, 0]


def _sb2_case(seed=0, batch_size=16):
    """An SB2 carry with V' moved away from V and ent_coef 0.5, and a fixed batch with dones."""
    c = SB2.init(jax.random.PRNGKey(5))
    c = c._replace(log_alpha=jnp.log(jnp.float32(0.5)),
                   value_target=jax.tree.map(lambda x: x + 0.05 * jnp.cos(jnp.arange(x.size).reshape(x.shape)),
                                             c.value_target))
    rng = np.random.default_rng(seed)
    obs, next_obs = rng.uniform(-6, 6, (2, batch_size, 2)).astype(np.float32)
    batch = (obs, rng.uniform(-1, 1, (batch_size, 1)).astype(np.float32), rng.normal(size=batch_size).astype(np.float32),
             next_obs, (rng.uniform(size=batch_size) < 0.3).astype(np.float32))
    return c, batch, rng.normal(size=(batch_size, 1)).astype(np.float32)


def test_sb2_losses_match_a_numpy_transcription_of_sb2():
    """sac.py lines 211-250 on a fixed batch: the Q target uses V'(s'), V's target min Q - alpha
    logp at the policy's sample, the policy loss Q1 alone."""
    from pathrl.rl.fused.sac import sb2_losses

    c, batch, noise = _sb2_case()
    got = {k: np.asarray(v) for k, v in sb2_losses(c, tuple(map(jnp.asarray, batch)), noise, 0.99, -1.0).items()}
    obs, action, reward, next_obs, done = (np.asarray(x, np.float64) for x in batch)
    alpha = 0.5
    pi, logp = _np_actor(c.actor, obs, noise.astype(np.float64))
    qf1_pi, qf2_pi = _np_q(c.critics, 0, obs, pi), _np_q(c.critics, 1, obs, pi)
    v_target_next = _np_mlp(c.value_target, next_obs)[:, 0]
    q_backup = reward + (1 - done) * 0.99 * v_target_next
    v_backup = np.minimum(qf1_pi, qf2_pi) - alpha * logp
    want = {"policy_loss": np.mean(alpha * logp - qf1_pi),
            "qf1_loss": 0.5 * np.mean((q_backup - _np_q(c.critics, 0, obs, action)) ** 2),
            "qf2_loss": 0.5 * np.mean((q_backup - _np_q(c.critics, 1, obs, action)) ** 2),
            "value_loss": 0.5 * np.mean((_np_mlp(c.value, obs)[:, 0] - v_backup) ** 2),
            "ent_coef_loss": -np.mean(np.log(alpha) * (logp - 1.0)), "q_backup": q_backup, "v_backup": v_backup,
            "logp_pi": logp}
    assert set(got) == set(want)
    for k in want:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-5, atol=1e-5, err_msg=k)
    # the alternatives differ by more than that tolerance, so the test tells them apart
    assert abs(np.mean(alpha * logp - np.minimum(qf1_pi, qf2_pi)) - want["policy_loss"]) > 1e-3  # min, not Q1
    assert np.abs(reward + (1 - done) * 0.99 * _np_mlp(c.value, next_obs)[:, 0] - q_backup).max() > 1e-2  # V, not V'
    assert np.abs(np.maximum(qf1_pi, qf2_pi) - np.minimum(qf1_pi, qf2_pi)).max() > 1e-3


def _tf1_adam_np(p, g, m, v, t, lr):
    """tensorflow/core/kernels/training_ops.cc ApplyAdamNonCuda in float32, at step t (from 1)."""
    f = np.float32
    b1p, b2p = f(0.9) ** f(t), f(0.999) ** f(t)
    alpha = f(lr) * np.sqrt(f(1) - b2p) / (f(1) - b1p)
    m = m + (g - m) * (f(1) - f(0.9))
    v = v + (g * g - v) * (f(1) - f(0.999))
    return p - m * alpha / (np.sqrt(v) + f(1e-8)), m, v


def test_tf1_adam_is_tensorflows_apply_adam_and_differs_from_torchs_eps():
    from pathrl.rl.fused.nets import adam_step, tf1_adam, torch_adam

    rng = np.random.default_rng(0)
    p = rng.normal(size=5).astype(np.float32)
    opt, state, params = tf1_adam(1e-3), None, jnp.asarray(p)
    state = opt.init(params)
    m, v = np.zeros(5, np.float32), np.zeros(5, np.float32)
    for t in range(1, 4):
        g = (rng.normal(size=5) * 1e-6).astype(np.float32)  # small gradients: where eps matters
        params, state = adam_step(opt, jnp.asarray(g), state, params)
        p, m, v = _tf1_adam_np(p, g, m, v, t, 1e-3)
        np.testing.assert_allclose(np.asarray(params), p, rtol=1e-6, atol=1e-9)
    g = jnp.full(3, 1e-7, jnp.float32)
    tf1, _ = adam_step(tf1_adam(1.0), g, tf1_adam(1.0).init(jnp.zeros(3)), jnp.zeros(3))
    torch, _ = adam_step(torch_adam(1.0), g, torch_adam(1.0).init(jnp.zeros(3)), jnp.zeros(3))
    np.testing.assert_allclose(np.asarray(tf1), -1e-7 / (1e-7 + 1e-8 / np.sqrt(1e-3)), rtol=1e-5)  # eps / sqrt(1-b2)
    np.testing.assert_allclose(np.asarray(torch), -1e-7 / (1e-7 + 1e-8), rtol=1e-5)


def _tf1_adam_tree(params, grads, moments, t, lr):
    """:func:`_tf1_adam_np` leaf by leaf: the new parameters and moments."""
    leaves, tree = jax.tree.flatten(params)
    if moments is None:
        moments = [(np.zeros_like(x), np.zeros_like(x)) for x in map(np.asarray, leaves)]
    out = [_tf1_adam_np(np.asarray(p), np.asarray(g), m, v, t, lr)
           for p, g, (m, v) in zip(leaves, jax.tree.leaves(grads), moments, strict=True)]
    return jax.tree.unflatten(tree, [o[0] for o in out]), [o[1:] for o in out]


def _ref_sb2_step(c, batch, noise, lr, t, moments, gamma=0.99, tau=0.005, target_entropy=-1.0, sequential=False):
    """One SB2 training step in plain JAX and numpy, written from sac.py apart from the module:
    every gradient at the step's starting parameters, TF1's Adam on each, then V' <- (1 - tau) V' + tau V.
    ``sequential``: the values' and the entropy coefficient's gradients after the policy's update
    instead (not SB2's), to show the test tells the two apart."""
    obs, action, reward, next_obs, done = (jnp.asarray(x) for x in batch)
    relu = jax.nn.relu

    def net(params, x):
        for w, b in params[:-1]:
            x = relu(x @ w + b)
        return x @ params[-1][0] + params[-1][1]

    def pi(actor, o):
        h = relu(net(actor.latent, o))
        mu = h @ actor.mu[0] + actor.mu[1]
        log_std = jnp.clip(h @ actor.log_std[0] + actor.log_std[1], -20.0, 2.0)
        u = mu + noise * jnp.exp(log_std)
        logp = jnp.sum(-0.5 * (((u - mu) / (jnp.exp(log_std) + 1e-6)) ** 2 + 2 * log_std + jnp.log(2 * jnp.pi)), 1)
        return jnp.tanh(u), logp - jnp.sum(jnp.log(1 - jnp.tanh(u) ** 2 + 1e-6), 1)

    def q(critics, j, o, a):
        return net([(w[j], b[j]) for w, b in critics], jnp.concatenate([o, a], 1))[:, 0]

    moments = moments or {}
    alpha = jnp.exp(c.log_alpha)
    g_actor = jax.grad(lambda a: jnp.mean(alpha * pi(a, obs)[1] - q(c.critics, 0, obs, pi(a, obs)[0])))(c.actor)
    actor, moments["actor"] = _tf1_adam_tree(c.actor, g_actor, moments.get("actor"), t, lr)
    policy_out, logp = pi(actor if sequential else c.actor, obs)
    q_backup = np.asarray(reward + (1 - done) * gamma * net(c.value_target, next_obs)[:, 0])
    v_backup = np.asarray(jnp.minimum(q(c.critics, 0, obs, policy_out), q(c.critics, 1, obs, policy_out))
                          - alpha * logp)

    def values_losses(cv):
        critics, value = cv
        return (0.5 * jnp.mean((q_backup - q(critics, 0, obs, action)) ** 2)
                + 0.5 * jnp.mean((q_backup - q(critics, 1, obs, action)) ** 2)
                + 0.5 * jnp.mean((net(value, obs)[:, 0] - v_backup) ** 2))

    g_values = jax.grad(values_losses)((c.critics, c.value))
    (critics, value), moments["values"] = _tf1_adam_tree((c.critics, c.value), g_values, moments.get("values"), t, lr)
    log_alpha, moments["alpha"] = _tf1_adam_tree(c.log_alpha, -jnp.mean(logp + target_entropy), moments.get("alpha"),
                                                 t, lr)
    value_target = jax.tree.map(lambda vt, v: (1 - tau) * np.asarray(vt) + tau * v, c.value_target, value)
    return c._replace(actor=actor, critics=critics, value=value, value_target=value_target,
                      log_alpha=log_alpha), moments


def _max_difference(a, b) -> float:
    return max(float(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64)).max())
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


def test_sb2_steps_match_plain_jax_from_the_starting_parameters_and_move_only_v_target():
    """Three training steps at the preset's learning rate against :func:`_ref_sb2_step` (to 1e-6; the
    two agree to 6e-8), which the variant taking gradients after the policy's update misses by
    more than 1e-4; the target update moves V' alone (there are no target Qs)."""
    c, _, _ = _sb2_case()
    step = jax.jit(SB2.sb2_train_step)
    learner, ref, seq, moments, seq_moments = c._replace(buffer=None, env=None, key=None), c, c, None, None
    names = ("actor", "critics", "value", "value_target", "log_alpha")
    for t in range(1, 4):
        _, batch, noise = _sb2_case(seed=t)
        before = learner
        learner = step(learner, tuple(map(jnp.asarray, batch)), jnp.asarray(noise))
        ref, moments = _ref_sb2_step(ref, batch, noise, SB2.learning_rate, t, moments)
        seq, seq_moments = _ref_sb2_step(seq, batch, noise, SB2.learning_rate, t, seq_moments, sequential=True)
        for name in names:
            assert _max_difference(getattr(learner, name), getattr(ref, name)) < 1e-6, (name, t)
        assert learner.targets is None
        for vt0, v1, vt1 in zip(*(jax.tree.leaves(x) for x in (before.value_target, learner.value, learner.value_target))):
            np.testing.assert_allclose(np.asarray(vt1), 0.995 * np.asarray(vt0) + 0.005 * np.asarray(v1), atol=1e-7)
    assert _max_difference(learner.value, seq.value) > 1e-4  # the order of the updates shows
    assert _max_difference(learner.value, learner.value_target) > 1e-3


def test_sb2_run_repeats_trains_from_learning_starts_and_differs_from_sb3(seed0):
    a, b, other = run(SB2), run(SB2), run(SB2, seed=1)
    np.testing.assert_array_equal(a["states"], b["states"])
    assert a["evaluations"] == b["evaluations"]
    for x, y in zip(jax.tree.leaves(a["carry"]), jax.tree.leaves(b["carry"]), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(other["states"], a["states"])
    sb3 = run(SAC(net_init="sb2"))  # the same keys: the same warm-up, then SB2's update
    np.testing.assert_array_equal(a["states"][:100], sb3["states"][:100])
    assert not np.array_equal(a["states"][100:], sb3["states"][100:])
    # sac.py lines 455-457: trains from num_timesteps >= learning_starts, 100 updates in 200 steps
    power = np.float32(0.9)
    for _ in range(STEPS - 100):
        power = power * np.float32(0.9)
    assert np.asarray(a["carry"].opt[0].beta1_power) == power
    assert np.isfinite(np.asarray(a["states"])).all() and a["carry"].targets is None
