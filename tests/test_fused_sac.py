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
