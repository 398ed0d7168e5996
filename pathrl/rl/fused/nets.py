"""Networks, target updates and the replay buffer of the fused loops, as plain JAX pytrees.

- :func:`mlp_init` / :func:`mlp`: a multilayer perceptron as a list of ``(W, b)`` pairs. Two
  initialisations, those of the SB3 networks the presets describe: ``"torch"``, PyTorch's
  ``nn.Linear`` default (weights and biases uniform in ±1/sqrt(fan_in): ``kaiming_uniform_`` with
  a = sqrt(5), ``torch/nn/modules/linear.py`` ``reset_parameters``), used by SB3's SAC and DDPG;
  and :func:`orthogonal_init`, SB3's ``ortho_init`` for PPO (orthogonal weights of a given gain,
  zero biases: ``stable_baselines3/common/policies.py`` ``init_weights``). A third, of the SB2
  networks themselves: :func:`glorot_uniform_init`, ``tf.layers.dense``'s default (for the fused
  SAC's and DDPG's ``net_init="sb2"``, :mod:`pathrl.rl.initialisation`), and :func:`uniform_init`,
  the ``tf.random_uniform_initializer(-3e-3, 3e-3)`` of SB2's DDPG output layers.
- :func:`mlp` and, for SB2's DDPG critic, :func:`late_input_mlp_init` / :func:`late_input_mlp`: an
  MLP with a second input joined after its first hidden layer.
- :func:`polyak`: target <- (1 - tau) target + tau online (SB3's ``polyak_update``).
- :func:`torch_adam` and :func:`adam_step`: ``torch.optim.Adam`` as SB3 builds it (optax), and one
  optimiser step of gradients on parameters; :func:`tf1_adam`: TensorFlow 1's
  ``tf.train.AdamOptimizer``, SB2's (for the fused SAC's ``algorithm="sb2"``).
- :class:`Buffer`: a circular replay buffer of fixed capacity, sampled uniformly with
  replacement over what it holds (SB3's ``ReplayBuffer.sample``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax


def torch_linear_init(key, fan_in: int, fan_out: int):
    """PyTorch's default ``nn.Linear`` init: W and b uniform in ±1/sqrt(fan_in)."""
    kw, kb = jax.random.split(key)
    bound = 1.0 / jnp.sqrt(fan_in)
    w = jax.random.uniform(kw, (fan_in, fan_out), jnp.float32, -bound, bound)
    b = jax.random.uniform(kb, (fan_out,), jnp.float32, -bound, bound)
    return w, b


def glorot_uniform_init(key, fan_in: int, fan_out: int):
    """TensorFlow 1's ``tf.layers.dense`` default, which SB2 built SAC's layers with: W uniform in
    ±sqrt(6 / (fan_in + fan_out)) (``glorot_uniform_initializer``, the default of
    ``tf.get_variable``), b = 0 (``bias_initializer=zeros``); ``stable_baselines/common/tf_layers.py``
    line 57 and ``sac/policies.py`` lines 198, 201, 252 and 256 at 259f278. One draw, the kernel's."""
    return _uniform_layer(key, fan_in, fan_out, jnp.sqrt(6.0 / (fan_in + fan_out)))


def _uniform_layer(key, fan_in: int, fan_out: int, limit):
    """W uniform in ±``limit`` (one draw), b = 0."""
    w = jax.random.uniform(key, (fan_in, fan_out), jnp.float32, -limit, limit)
    return w, jnp.zeros((fan_out,), jnp.float32)


def uniform_init(limit: float):
    """One layer with W uniform in ±``limit`` and b = 0: SB2's DDPG output layers,
    ``tf.layers.dense(..., kernel_initializer=tf.random_uniform_initializer(minval=-3e-3,
    maxval=3e-3))`` with the default zero bias (``stable_baselines/ddpg/policies.py`` lines 140-142,
    the actor's, and 165-167, the critic's, at 259f278). One draw, the kernel's."""

    def init(key, fan_in: int, fan_out: int):
        return _uniform_layer(key, fan_in, fan_out, limit)

    return init


def orthogonal_init(gain: float):
    """SB3's ``ortho_init`` for one layer: orthogonal weights scaled by ``gain``, zero biases."""

    def init(key, fan_in: int, fan_out: int):
        w = jax.nn.initializers.orthogonal(scale=gain)(key, (fan_in, fan_out), jnp.float32)
        return w, jnp.zeros((fan_out,), jnp.float32)

    return init


def mlp_init(key, sizes, init=torch_linear_init, last_init=None) -> list:
    """Layers ``sizes[0] -> ... -> sizes[-1]``; ``last_init`` (default ``init``) for the output layer."""
    keys = jax.random.split(key, len(sizes) - 1)
    n = len(sizes) - 1
    return [
        (last_init if (i == n - 1 and last_init is not None) else init)(keys[i], sizes[i], sizes[i + 1])
        for i in range(n)
    ]


def mlp(params, x, activation=jax.nn.relu):
    """The network's output (no activation after the last layer)."""
    for w, b in params[:-1]:
        x = activation(x @ w + b)
    w, b = params[-1]
    return x @ w + b


def late_input_mlp_init(key, sizes, late_dim: int, init=torch_linear_init, last_init=None) -> list:
    """:func:`mlp_init`'s layers (the same keys: one per layer) for :func:`late_input_mlp`: the second
    layer, which reads the first hidden layer's activation, also reads ``late_dim`` more inputs, so
    its fan-in is ``sizes[1] + late_dim``. ``sizes`` needs a hidden layer (at least three entries)."""
    if len(sizes) < 3:
        raise ValueError(f"late_input_mlp_init needs a hidden layer (sizes of at least 3 entries), got {list(sizes)}")
    keys = jax.random.split(key, len(sizes) - 1)
    n = len(sizes) - 1
    fan_in = [sizes[i] + (late_dim if i == 1 else 0) for i in range(n)]
    return [
        (last_init if (i == n - 1 and last_init is not None) else init)(keys[i], fan_in[i], sizes[i + 1])
        for i in range(n)
    ]


def late_input_mlp(params, x, late, activation=jax.nn.relu):
    """:func:`mlp` with ``late`` joined to the first hidden layer's activation,
    ``concat([activation(x W_0 + b_0), late])``, before the remaining layers: SB2's DDPG critic, which
    concatenates the action after its first hidden layer (``stable_baselines/ddpg/policies.py``
    lines 156-162 at 259f278: ``if i == 0: qf_h = tf.concat([qf_h, action], axis=-1)``)."""
    w, b = params[0]
    h = activation(x @ w + b)
    return mlp(params[1:], jnp.concatenate([h, late], axis=-1), activation)


def polyak(target, online, tau: float):
    """SB3's ``polyak_update``: ``target <- (1 - tau) target + tau online``, leaf by leaf."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def torch_adam(lr: float, eps: float = 1e-8):
    """``torch.optim.Adam(lr, betas=(0.9, 0.999), eps)`` in optax: SB3's off-policy optimiser (torch's
    defaults); SB3's ``ActorCriticPolicy`` (PPO) passes ``eps=1e-5``."""
    return optax.adam(lr, b1=0.9, b2=0.999, eps=eps)


class TF1AdamState(NamedTuple):
    """:func:`tf1_adam`'s state: the moments ``m`` and ``v`` (pytrees like the parameters) and the
    float32 accumulators ``beta1_power``, ``beta2_power`` (``beta^t`` of the step being taken)."""

    m: object
    v: object
    beta1_power: jax.Array
    beta2_power: jax.Array


def tf1_adam(lr: float, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8) -> optax.GradientTransformation:
    """TensorFlow 1's ``tf.train.AdamOptimizer(lr)`` (defaults ``beta1=0.9, beta2=0.999,
    epsilon=1e-8``), which SB2's SAC builds its three optimisers with (``stable_baselines/sac/sac.py``
    lines 232, 254 and 258 at 259f278), as an optax transformation for :func:`adam_step`. Its dense
    update is ``ApplyAdamNonCuda`` (``tensorflow/core/kernels/training_ops.cc``), in float32::

        alpha = lr * sqrt(1 - beta2_power) / (1 - beta1_power)
        m += (g - m) * (1 - beta1);  v += (g * g - v) * (1 - beta2)
        var -= m * alpha / (sqrt(v) + eps)

    with ``beta1_power``, ``beta2_power`` starting at ``beta1``, ``beta2`` and multiplied by them
    after each step (``AdamOptimizer._finish``). Equal to :func:`torch_adam` in exact arithmetic
    but for where ``eps`` enters: here it is added to ``sqrt(v)``, not to ``sqrt(v_hat)`` =
    ``sqrt(v / (1 - beta2^t))``, so torch's eps is this one times ``sqrt(1 - beta2^t)`` (at the first
    step, 1e-8 here acts as torch's 3.2e-7)."""
    f32 = jnp.float32
    one = f32(1.0)
    b1, b2, e = f32(beta1), f32(beta2), f32(eps)

    def init(params):
        zeros = jax.tree.map(jnp.zeros_like, params)
        return TF1AdamState(zeros, jax.tree.map(jnp.zeros_like, params), b1, b2)

    def update(grads, state, params=None):
        alpha = f32(lr) * jnp.sqrt(one - state.beta2_power) / (one - state.beta1_power)
        m = jax.tree.map(lambda m, g: m + (g - m) * (one - b1), state.m, grads)
        v = jax.tree.map(lambda v, g: v + (g * g - v) * (one - b2), state.v, grads)
        updates = jax.tree.map(lambda m, v: -((m * alpha) / (jnp.sqrt(v) + e)), m, v)
        return updates, TF1AdamState(m, v, state.beta1_power * b1, state.beta2_power * b2)

    return optax.GradientTransformation(init, update)


def adam_step(opt, grads, state, params):
    """One step of optimiser ``opt``: ``(new params, new state)``."""
    updates, state = opt.update(grads, state, params)
    return optax.apply_updates(params, updates), state


class Buffer(NamedTuple):
    """Transitions ``(obs, action, reward, next_obs, done)`` in arrays of ``capacity`` rows; ``pos``
    is the next row to write and ``size`` how many rows hold data."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    done: jax.Array
    pos: jax.Array
    size: jax.Array


def buffer_init(capacity: int, obs_dim: int, act_dim: int) -> Buffer:
    z = jnp.zeros
    return Buffer(z((capacity, obs_dim)), z((capacity, act_dim)), z((capacity,)), z((capacity, obs_dim)),
                  z((capacity,)), jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def buffer_add(buf: Buffer, obs, action, reward, next_obs, done) -> Buffer:
    """Write one transition at ``pos`` (overwriting the oldest once full)."""
    i = buf.pos
    capacity = buf.reward.shape[0]
    return Buffer(
        buf.obs.at[i].set(obs),
        buf.action.at[i].set(action),
        buf.reward.at[i].set(reward),
        buf.next_obs.at[i].set(next_obs),
        buf.done.at[i].set(jnp.asarray(done, jnp.float32)),
        (i + 1) % capacity,
        jnp.minimum(buf.size + 1, capacity),
    )


def buffer_sample(buf: Buffer, key, batch_size: int):
    """``batch_size`` rows drawn uniformly with replacement from the ``size`` filled ones:
    ``(obs, action, reward, next_obs, done)``."""
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
    return buf.obs[idx], buf.action[idx], buf.reward[idx], buf.next_obs[idx], buf.done[idx]
