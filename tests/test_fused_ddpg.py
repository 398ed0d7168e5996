"""The fused DDPG: determinism, SB3's schedule and update, SB2's clip and timeouts, from_preset, and
SB2's DDPG networks (``net_init="sb2"``)."""

import functools

import numpy as np
import pytest

pytest.importorskip("pathrl.rl.fused.env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.rl.fused.ddpg import DDPG, Carry, Nets  # noqa: E402
from pathrl.rl.fused.env import dynamics  # noqa: E402
from pathrl.rl.fused.loop import train  # noqa: E402
from pathrl.rl.fused.nets import (  # noqa: E402
    buffer_add,
    buffer_init,
    buffer_sample,
    late_input_mlp_init,
    mlp,
    mlp_init,
    torch_adam,
    uniform_init,
)

SB2 = DDPG(timeout_as_terminal=True, obs_clip=5.0)


@functools.cache
def _scan(algo, n=350):
    """``n`` steps (compiled once per algo): the final carry and each step's (updates, stored done,
    truncated, state reached)."""

    def body(c, _):
        c, tr = algo.step(c)
        return c, (c.nets.updates, c.buffer.done[(c.buffer.pos - 1) % c.buffer.done.shape[0]], tr.truncated, tr.next_obs)

    return jax.jit(lambda c: jax.lax.scan(body, c, None, length=n))


def _run(algo, seed=0):
    return _scan(algo)(algo.init(jax.random.PRNGKey(seed)))


@pytest.fixture(scope="module")
def twice():
    return [train(SB2, 0, 500, eval_episodes=[3, 5]) for _ in range(2)]


def test_same_seed_same_run_other_seed_other_run(twice):
    a, b = twice
    np.testing.assert_array_equal(a["states"], b["states"])
    assert a["evaluations"] == b["evaluations"] and len(a["evaluations"]) == 2
    s0, s1 = (np.asarray(_run(SB2, seed)[1][3]) for seed in (0, 1))
    np.testing.assert_array_equal(s0, np.asarray(_run(SB2, 0)[1][3]))
    assert not np.array_equal(s0, s1)


def test_actor_leaves_the_origin_without_noise(twice):
    # torch's init gives non-zero biases, so mu(0, 0) != 0 (sbx's zero biases never leave (0, 0))
    assert np.abs(twice[0]["states"]).max() > 1e-3


def test_trains_every_100_steps_with_50_gradient_steps():
    carry, (updates, _, _, _) = _run(SB2)
    # step i (from 0) first does the training due after i env steps, when i > 0 and i % 100 == 0
    np.testing.assert_array_equal(np.asarray(updates), 50 * (np.arange(350) // 100))
    assert int(carry.steps) == 350


def test_critic_target_is_the_bellman_backup():
    algo = DDPG(gamma=0.9)
    nets = algo.init(jax.random.PRNGKey(4)).nets
    nets = nets._replace(critic_target=algo.init(jax.random.PRNGKey(5)).nets.critic)  # targets != online
    rng = np.random.default_rng(0)
    r, s2, d = rng.normal(size=7), rng.normal(size=(7, 2)) * 3, (rng.random(7) < 0.5).astype(float)

    def np_mlp(params, x, out=lambda y: y):
        for w, b in params[:-1]:
            x = np.maximum(x @ np.asarray(w) + np.asarray(b), 0.0)
        return out(x @ np.asarray(params[-1][0]) + np.asarray(params[-1][1]))

    mu = np_mlp(nets.actor_target, s2, np.tanh)
    want = r + 0.9 * (1 - d) * np_mlp(nets.critic_target, np.concatenate([s2, mu], 1))[:, 0]
    got = algo.td_target(nets, jnp.asarray(r, jnp.float32), jnp.asarray(s2, jnp.float32), jnp.asarray(d, jnp.float32))
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)


def test_obs_clip_clamps_every_network_input():
    carry = SB2.init(jax.random.PRNGKey(2))
    far, edge, a = jnp.array([8.0, 0.3]), jnp.array([5.0, 0.3]), jnp.array([0.2])
    assert float(SB2.act(carry, far)[0]) == float(SB2.act(carry, edge)[0])
    assert float(SB2.q(carry.nets.critic, far, a)) == float(SB2.q(carry.nets.critic, edge, a))
    assert float(DDPG().act(carry, far)[0]) != float(DDPG().act(carry, edge)[0])


@pytest.mark.parametrize("timeout_as_terminal", [False, True])
def test_truncation_is_terminal_only_with_timeout_as_terminal(timeout_as_terminal):
    algo = DDPG(timeout_as_terminal=timeout_as_terminal, obs_clip=5.0)  # SB2 when terminal: shares its compile
    carry, (_, done, truncated, _) = _run(algo)
    done, truncated = np.asarray(done), np.asarray(truncated)
    np.testing.assert_array_equal(np.flatnonzero(truncated), [99, 199, 299])
    np.testing.assert_array_equal(done, truncated.astype(np.float32) if timeout_as_terminal else 0.0)
    # the terminal observation is stored as next_obs, not the reset state (0, 0) acted in next
    b = carry.buffer
    np.testing.assert_array_equal(np.asarray(b.next_obs[99]), np.asarray(dynamics(b.obs[99], b.action[99])[0]))
    assert np.abs(np.asarray(b.next_obs[99])).max() > 0 and not np.asarray(b.obs[100]).any()


def test_from_preset_round_trips_and_refuses_what_it_cannot_express():
    from torch import nn

    from pathrl.rl.agents import gaussian_noise, preset_kwargs

    assert DDPG.from_preset(preset_kwargs("ddpg", "sb2")) == DDPG()
    assert DDPG.from_preset(preset_kwargs("ddpg", "sb2"), timeout_as_terminal=True, obs_clip=5.0) == SB2
    hash(SB2)
    kw = preset_kwargs("ddpg", "sb2") | dict(batch_size=64, action_noise=gaussian_noise(0.1, 1),
                                            policy_kwargs=dict(net_arch=[32, 16], activation_fn=nn.ReLU))
    assert DDPG.from_preset(kw) == DDPG(batch_size=64, noise_sigma=0.1, net_arch=(32, 16))
    with pytest.raises(ValueError, match="target_policy_noise"):
        DDPG.from_preset({"target_policy_noise": 0.2})
    with pytest.raises(ValueError, match="activation_fn"):
        DDPG.from_preset({"policy_kwargs": dict(activation_fn=nn.Tanh)})
    with pytest.raises(ValueError, match="train_freq"):
        DDPG.from_preset({"train_freq": (1, "episode")})


def test_gradient_steps_match_sb3():
    """Three of SB3's (SB2DDPG's) gradient steps on the same batches from the same weights."""
    import torch as th
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    from pathrl.envs.double_integrator import DoubleIntegratorEnv
    from pathrl.rl.agents import make_agent

    rng = np.random.default_rng(1)
    buf = buffer_init(1000, 2, 1)
    for _ in range(300):  # positions beyond the clip, both done values
        buf = buffer_add(buf, rng.uniform(-8, 8, 2), rng.uniform(-1, 1, 1), rng.normal(), rng.uniform(-8, 8, 2),
                         float(rng.random() < 0.3))
    keys = jax.random.split(jax.random.PRNGKey(9), 3)
    nets = SB2.init(jax.random.PRNGKey(3)).nets

    model = make_agent("ddpg", DoubleIntegratorEnv(), preset="sb2", obs_clip=5.0)
    model.set_logger(Logger(None, []))
    layers = lambda seq: [m for m in seq if isinstance(m, th.nn.Linear)]  # noqa: E731
    torch_nets = {"actor": model.actor.mu, "critic": model.critic.qf0, "actor_target": model.actor_target.mu,
                  "critic_target": model.critic_target.qf0}
    with th.no_grad():
        for name, seq in torch_nets.items():
            for lin, (w, b) in zip(layers(seq), getattr(nets, name), strict=True):
                lin.weight.copy_(th.tensor(np.asarray(w).T))
                lin.bias.copy_(th.tensor(np.asarray(b)))
    batches = iter([buffer_sample(buf, k, 128) for k in keys])

    def sample(batch_size, env=None):
        o, a, r, o2, d = (th.tensor(np.asarray(x)) for x in next(batches))
        return ReplayBufferSamples(o, a, o2, d[:, None], r[:, None])

    model.replay_buffer.sample = sample
    model.train(gradient_steps=3, batch_size=128)
    step = jax.jit(SB2._gradient_step)
    for k in keys:
        nets = step(nets, buf, k)
    for name, seq in torch_nets.items():
        for lin, (w, b) in zip(layers(seq), getattr(nets, name), strict=True):
            np.testing.assert_allclose(np.asarray(w).T, lin.weight.detach().numpy(), rtol=0, atol=2e-6)
            np.testing.assert_allclose(np.asarray(b), lin.bias.detach().numpy(), rtol=0, atol=2e-6)


# -- SB2's DDPG networks (net_init="sb2"; stable_baselines/ddpg/policies.py at 259f278) -----------------
SB2_NETS = DDPG(timeout_as_terminal=True, obs_clip=5.0, net_init="sb2")


def _glorot(w):
    fan_in, fan_out = w.shape
    return np.sqrt(6.0 / (fan_in + fan_out))  # tf's glorot_uniform_initializer


def test_sb2_nets_glorot_hidden_layers_small_uniform_outputs_zero_biases():
    nets = SB2_NETS.init(jax.random.PRNGKey(0)).nets
    assert [w.shape for w, _ in nets.actor] == [(2, 64), (64, 64), (64, 1)]
    assert [w.shape for w, _ in nets.critic] == [(2, 64), (65, 64), (64, 1)]  # the action joins layer 2
    for name, layers in (("actor", nets.actor), ("critic", nets.critic)):
        for i, (w, b) in enumerate(layers):
            w, b = np.asarray(w, np.float64), np.asarray(b)
            assert not b.any(), (name, i)  # tf.layers.dense's zeros_initializer
            limit = 3e-3 if i == len(layers) - 1 else _glorot(w)  # random_uniform_initializer(-3e-3, 3e-3)
            assert 0.8 * limit < np.abs(w).max() <= limit, (name, i)  # >= 64 draws fill the range
            assert w.var() == pytest.approx(limit**2 / 3, rel=0.4), (name, i)
    for online, target in (("actor", "actor_target"), ("critic", "critic_target")):  # targets start as copies
        for a, b in zip(jax.tree.leaves(getattr(nets, online)), jax.tree.leaves(getattr(nets, target)), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    w, b = uniform_init(3e-3)(jax.random.PRNGKey(1), 300, 200)  # many draws: the variance closely
    assert float(jnp.abs(w).max()) <= 3e-3 and float(jnp.var(w)) == pytest.approx(3e-6, rel=0.02)
    assert not np.asarray(b).any()
    one = DDPG(net_init="sb2", net_arch=(32,)).init(jax.random.PRNGKey(0)).nets  # one hidden layer: into the output
    assert [w.shape for w, _ in one.critic] == [(2, 32), (33, 1)]


def test_sb2_critic_reads_the_observation_then_hidden_and_action():
    """Q = W2 relu(W1 [relu(W0 clip(obs) + b0), a] + b1) + b2 (make_critic, lines 156-167), here
    with non-zero biases and targets other than the online nets, checked in numpy."""
    algo = DDPG(gamma=0.9, obs_clip=5.0, net_init="sb2")
    nets = algo.init(jax.random.PRNGKey(4)).nets
    rng = np.random.default_rng(0)
    bump = lambda layers: [(w, b + rng.normal(size=b.shape).astype(np.float32)) for w, b in layers]  # noqa: E731
    other = algo.init(jax.random.PRNGKey(5)).nets
    nets = nets._replace(critic=bump(nets.critic), critic_target=bump(other.critic), actor_target=bump(other.actor))
    obs, a = rng.normal(size=(7, 2)) * 4, rng.uniform(-1, 1, size=(7, 1))

    def np_q(critic, o, act):
        (w0, b0), (w1, b1), (w2, b2) = (tuple(map(np.asarray, layer)) for layer in critic)
        h = np.maximum(np.clip(o, -5, 5) @ w0 + b0, 0.0)  # the first layer sees the observation only
        h = np.maximum(np.concatenate([h, act], 1) @ w1 + b1, 0.0)  # hidden, then action
        return (h @ w2 + b2)[:, 0]

    got = algo.q(nets.critic, jnp.asarray(obs, jnp.float32), jnp.asarray(a, jnp.float32))
    np.testing.assert_allclose(np.asarray(got), np_q(nets.critic, obs, a), rtol=1e-5, atol=1e-5)
    (w0, b0), (w1, b1), out = nets.critic  # the action enters through the last act_dim rows of W1 only
    blind = [(w0, b0), (w1.at[64:].set(0.0), b1), out]
    q = [float(algo.q(blind, jnp.asarray(obs[:1], jnp.float32), jnp.full((1, 1), x))[0]) for x in (-1.0, 1.0)]
    assert q[0] == q[1]
    r, s2, d = rng.normal(size=7), obs, (rng.random(7) < 0.5).astype(float)
    mu = np.tanh(np.asarray(mlp(nets.actor_target, jnp.clip(jnp.asarray(s2, jnp.float32), -5, 5))))
    want = r + 0.9 * (1 - d) * np_q(nets.critic_target, s2, mu)
    got = algo.td_target(nets, jnp.asarray(r, jnp.float32), jnp.asarray(s2, jnp.float32), jnp.asarray(d, jnp.float32))
    np.testing.assert_allclose(np.asarray(got), want, rtol=1e-5, atol=1e-5)


class _PreSB2NetsDDPG(DDPG):
    """DDPG's init and critic as they were before net_init existed (copied from that code)."""

    def init(self, key) -> Carry:
        k_actor, k_critic, k_env, key = jax.random.split(key, 4)
        task, sizes = self.task, list(self.net_arch)
        actor = mlp_init(k_actor, [task.obs_dim, *sizes, task.act_dim])
        critic = mlp_init(k_critic, [task.obs_dim + task.act_dim, *sizes, 1])
        zero = jnp.zeros((), jnp.int32)
        nets = Nets(actor, critic, actor, critic, torch_adam(self.actor_lr).init(actor),
                    torch_adam(self.critic_lr).init(critic), zero)
        return Carry(nets, buffer_init(self.buffer_size, task.obs_dim, task.act_dim), task.reset(k_env), zero, key)

    def q(self, critic, obs, action):
        return mlp(critic, jnp.concatenate([self._clip(obs), action], axis=-1))[..., 0]


def test_default_nets_are_unchanged():
    """net_init=None (the default, the committed runs') draws and trains as the code before it: the
    values recorded from that code at PRNGKey(0), and 350 steps (three trainings) bit for bit."""
    assert DDPG() == DDPG(net_init=None) and DDPG().net_init is None and SB2.net_init is None
    nets = DDPG().init(jax.random.PRNGKey(0)).nets
    np.testing.assert_allclose(np.asarray(nets.actor[0][0]).ravel()[:3],
                               [-0.6056429743766785, -0.19442476332187653, -0.09066376835107803], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(nets.actor[-1][1]), [-0.08398717641830444], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(nets.critic[0][0]).ravel()[:3],
                               [0.14452531933784485, -0.1368870586156845, -0.368760347366333], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(nets.critic[-1][1]), [0.019084393978118896], rtol=1e-6)
    assert [w.shape for w, _ in nets.critic] == [(3, 64), (64, 64), (64, 1)]  # the action at the input
    old = _PreSB2NetsDDPG(timeout_as_terminal=True, obs_clip=5.0)
    for a, b in zip(jax.tree.leaves(_run(SB2)), jax.tree.leaves(_run(old)), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_sb2_nets_run_repeats_exactly_and_never_leaves_the_origin_without_noise():
    es = DDPG(timeout_as_terminal=True, obs_clip=5.0, net_init="sb2", exploring_starts=True)
    a, b = _run(es), _run(es)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not np.array_equal(np.asarray(a[1][3]), np.asarray(_run(es, 1)[1][3]))  # another seed, another run
    assert int(a[0].nets.updates) == 150
    # from (0, 0): zero biases give mu(0, 0) = tanh(0) = 0 exactly, and ReLU'(0) = 0 passes no gradient
    # to the actor (dQ/da = 0 there), so without noise it stays at the start through three trainings
    carry, (updates, _, _, reached) = _run(SB2_NETS)
    assert int(updates[-1]) == 150 and not np.asarray(reached).any()
    assert float(SB2_NETS.act(carry, jnp.zeros(2))[0]) == 0.0
    assert float(SB2.act(SB2.init(jax.random.PRNGKey(0)), jnp.zeros(2))[0]) != 0.0  # torch's biases: not 0


def test_bad_net_init_is_refused():
    with pytest.raises(ValueError, match=r"^net_init must be one of \[None, 'sb2'\], got 'glorot'$"):
        DDPG(net_init="glorot")
    with pytest.raises(ValueError, match=r"net_init='sb2' needs a hidden layer .* got net_arch=\(\)"):
        DDPG(net_init="sb2", net_arch=())
    with pytest.raises(ValueError, match="needs a hidden layer"):
        late_input_mlp_init(jax.random.PRNGKey(0), [2, 1], 1)
