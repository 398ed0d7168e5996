"""Soft Actor-Critic in the fused loop (:mod:`pathrl.rl.fused.loop`), at the SB2 preset's settings.

SAC: Haarnoja et al. 2018, "Soft Actor-Critic: Off-Policy Maximum Entropy Deep Reinforcement
Learning with a Stochastic Actor" (ICML), with two Q networks, their Polyak-averaged targets and
the automatic temperature of Haarnoja et al. 2018, "Soft Actor-Critic Algorithms and
Applications" (arXiv:1812.05905, Section 5). The update is **SB3's** (``stable_baselines3``):

- ``sac/sac.py`` ``SAC.train``: per gradient step, one batch; the entropy-coefficient loss
  ``-(log_alpha * (log_prob + target_entropy)).mean()`` with the current actor's sample, and its
  Adam step; the critic target ``r + (1 - done) gamma (min_j Q'_j(s', a') - alpha log pi(a'|s'))``
  with alpha *before* that step; the critic loss ``0.5 * sum_j mse(Q_j, target)``; the actor loss
  ``(alpha log pi(a|s) - min_j Q_j(s, a)).mean()`` through the updated critics and the sample
  drawn first; then ``polyak_update`` of both targets (``target_update_interval=1``).
- ``sac/policies.py`` ``Actor``: a shared ReLU latent net (``create_mlp(obs, -1, net_arch)``, so an
  activation after its last layer) and separate linear ``mu`` and ``log_std`` heads, log-std
  clamped to [``LOG_STD_MIN``, ``LOG_STD_MAX``] = [-20, 2]; ``ContinuousCritic``: Q_j on
  ``concat(obs, action)``. Every layer has torch's default ``nn.Linear`` init (``net_init=None``;
  ``net_init="sb2"``: SB2's, below); the targets start as copies (``load_state_dict``).
- ``common/distributions.py`` ``SquashedDiagGaussianDistribution``: ``a = tanh(mu + std * eps)``,
  ``log_prob = Normal(mu, std).log_prob(u) - sum log(1 - a**2 + 1e-6)``; the deterministic action
  is ``tanh(mu)``.
- ``common/off_policy_algorithm.py``: ``_sample_action`` draws uniform actions while
  ``num_timesteps < learning_starts``; ``learn`` trains after each step once ``num_timesteps >
  learning_starts`` (here at the start of the next step, the loop's order); ``_store_transition``
  stores the terminal observation as ``next_obs``. ``common/buffers.py`` ``ReplayBuffer`` with
  ``handle_timeout_termination``: a time-limit end is stored as not done (bootstrapped), unless
  ``timeout_as_terminal`` (SB2's single ``done``, :class:`pathrl.rl.agents.TimeoutAsTerminal`).
- Adam as ``torch.optim.Adam`` (betas 0.9/0.999, eps 1e-8 added to sqrt(v_hat)), one optimiser for
  the actor, one for both critics, one for log(alpha).

Differences from SB3:

- Random numbers: JAX's threefry keys, not torch's and numpy's generators, so no run matches an
  SB3 run draw for draw (initial weights, warm-up actions, batches, Gaussian noise). A batch and
  its noise are drawn at every step, also before training starts, and the cond then discards them.
- Arithmetic: float32 in XLA, not torch; Adam's bias corrections are applied in optax's order,
  equal in exact arithmetic to torch's, different in the last bits. The env's state is float32
  (:mod:`pathrl.rl.fused.env`), where the gymnasium env keeps float64 and returns float32.
  ``tests/test_fused_sac.py`` checks three gradient steps against SB3's ``SAC.train`` given the
  same weights, batches and noise (to 2e-6).
- ``net_init="sb2"``: every layer of the actor (latent layers, mean and log-std heads) and of the
  critics initialised as SB2's ``tf.layers.dense``, Glorot-uniform kernels and zero biases
  (:func:`~pathrl.rl.fused.nets.glorot_uniform_init`; ``stable_baselines/sac/policies.py`` lines
  198, 201, 252 and 256, ``common/tf_layers.py`` line 57, at 259f278), as
  :func:`pathrl.rl.initialisation.sb2_dense_init` does for SB3. The keys are split as for the
  default, so a seed draws the same key per layer under both; only what is drawn from it differs.
- Fixed to one env, ``train_freq=1``, ``gradient_steps=1``, ``target_update_interval=1``, no gSDE,
  no action noise, no n-step returns (:meth:`SAC.from_preset` refuses other values).

``algorithm="sb2"``: **SB2's** SAC instead, "SAC v1" (the first of the two papers above, with the
second's automatic temperature), which the PPS paper ran. Read from
``stable_baselines/sac/sac.py`` and ``sac/policies.py`` at 259f278 (github:hill-a/stable-baselines):

- Networks (``policies.py`` ``FeedForwardPolicy.make_critics``, lines 227-261): a state-value
  network V(s), an MLP of the same ``layers`` with ReLU and a linear output (lines 238-243), beside
  Q1 and Q2 on ``concat(obs, action)`` (lines 245-256); a second call on the policy's sample gives
  ``qf1_pi, qf2_pi`` with the same weights (``sac.py`` lines 171-175). The target network holds V'
  only (``target_policy.make_critics(next_obs, create_qf=False, create_vf=True)``, lines 205-209),
  a copy of V at the start (``target_init_op``, lines 270-273 and 312); there are no target Q
  networks. V's layers take ``net_init`` as the others do.
- Losses (``sac.py`` lines 211-250), on one batch and one Gaussian draw ``policy_out, logp_pi``:
  ``q_backup = stop_gradient(r + (1 - done) gamma V'(s'))`` (216-219);
  ``qf_j_loss = 0.5 mean((q_backup - Q_j(s, a))^2)`` (223-224);
  ``ent_coef_loss = -mean(log_ent_coef * stop_gradient(logp_pi + target_entropy))`` (230-231);
  ``policy_loss = mean(ent_coef logp_pi - qf1_pi)``, through **Q1 alone**, not the min (236, 242);
  ``v_backup = stop_gradient(min(qf1_pi, qf2_pi) - ent_coef logp_pi)`` (213, 247);
  ``value_loss = 0.5 mean((V(s) - v_backup)^2)`` (248); ``values_losses = qf1_loss + qf2_loss +
  value_loss`` (250).
- Updates: three ``tf.train.AdamOptimizer`` at the one learning rate (lines 232, 254, 258; TF1's
  Adam, :func:`~pathrl.rl.fused.nets.tf1_adam`, whose eps is added to ``sqrt(v)``, not to
  ``sqrt(v_hat)``): the policy's on ``model/pi`` (255), one on Q1, Q2 and V together
  (``model/values_fn``, 259 and 278), one on ``log_ent_coef`` (289). They run in one ``sess.run``
  (line 341), ordered by ``tf.control_dependencies`` (policy, then values, then the entropy
  coefficient: lines 277-291); every loss and gradient in it reads the tensors that run computes
  once, before any update (the forward pass feeds the policy's gradient, which precedes its
  update), so all three steps use the step's starting parameters, and ``ent_coef`` is
  ``exp(log_ent_coef)`` before its update (line 198). Here: the three gradients at the starting
  parameters, then the three Adam steps.
- Target: ``V' <- (1 - tau) V' + tau V`` (lines 265-268) after each training step, with the
  updated V (``learn``, lines 463-467: ``(step + grad_step) % target_update_interval == 0``, every
  step at ``target_update_interval=1``). At 259f278 the op zips the variables of
  ``target/values_fn`` (V' alone) with those of ``model/values_fn`` (V's first, as created, then
  Q1's and Q2's: lines 238-256), so it pairs each layer of V' with V's.
- The squashed Gaussian (``policies.py``): ``u = mu + noise * std`` (216) with log-std clipped to
  [``LOG_STD_MIN``, ``LOG_STD_MAX``] = [-20, 2] (10-11, 212); ``gaussian_likelihood`` with ``EPS =
  1e-6`` in the denominator, ``-0.5 sum(((u - mu) / (std + EPS))^2 + 2 log_std + log(2 pi))``
  (8, 14-25), where SB3 divides by ``std`` itself; ``logp_pi -= sum(log(1 - tanh(u)^2 + EPS))``
  (63). The deterministic action is ``tanh(mu)`` (57), as SB3's.
- Training starts once ``num_timesteps >= learning_starts`` and the buffer holds a batch (``learn``,
  lines 455-457), one step earlier than SB3 (``> learning_starts``); the warm-up actions are uniform
  while ``num_timesteps < learning_starts`` (394-398), as SB3's.

The keys are split as for ``algorithm="sb3"``, so the actor's and the Q networks' initial weights,
the env's resets and the warm-up actions of a seed are those of ``algorithm="sb3"`` (at the same
``net_init``); V's key is folded from the seed's key. One Gaussian draw per step is used (SB2 has no
next action); the batch is drawn as for ``"sb3"``. ``tests/test_fused_sac.py`` checks the losses
against a numpy transcription of SB2's formulas and three steps against a plain-JAX one. What stays
different from SB2 is what the list above says for SB3: the random numbers (JAX's, not TF's, numpy's
and Python's ``random``) and the arithmetic (XLA's float32, a float32 env).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from pathrl.rl.fused import env as fenv
from pathrl.rl.fused.nets import (
    Buffer,
    adam_step,
    buffer_add,
    buffer_init,
    buffer_sample,
    glorot_uniform_init,
    mlp,
    mlp_init,
    polyak,
    tf1_adam,
    torch_adam,
    torch_linear_init,
)

#: ``sac/policies.py``: ``LOG_STD_MIN, LOG_STD_MAX = -20, 2``.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
#: ``SquashedDiagGaussianDistribution(epsilon=1e-6)``: inside the log of the tanh correction.
SQUASH_EPS = 1e-6
#: The layer initialisation of each ``net_init`` (the keys of :data:`pathrl.rl.initialisation.INITS`):
#: None, torch's ``nn.Linear`` default (SB3's); "sb2", ``tf.layers.dense``'s (SB2's).
LAYER_INITS = {None: torch_linear_init, "sb2": glorot_uniform_init}
#: The update of each ``algorithm``: "sb3", SB3's SAC (SAC v2: twin Q networks and their targets);
#: "sb2", SB2's (SAC v1: a state-value network V and its target beside twin Q networks).
SAC_ALGORITHMS = ("sb3", "sb2")
#: What V's initialisation key is folded from the seed's key with (``algorithm="sb2"``).
VALUE_KEY = 0x5AC1


class Actor(NamedTuple):
    latent: list  # shared ReLU trunk, activation after its last layer too
    mu: tuple  # (W, b) of the mean head
    log_std: tuple  # (W, b) of the log-std head


class Carry(NamedTuple):
    actor: Actor
    critics: list  # Q1 and Q2 as one MLP whose parameters have a leading axis of 2
    targets: list | None  # their Polyak averages ("sb3"); None for "sb2", which has no target Qs
    log_alpha: jax.Array  # log of the entropy coefficient (SB3's log_ent_coef), shape ()
    opt: tuple  # Adam states of (actor, critics, log_alpha); for "sb2" (actor, (critics, value), log_alpha)
    buffer: Buffer
    env: fenv.EnvState
    t: jax.Array  # SB3's num_timesteps: env steps taken so far (int32)
    key: jax.Array
    value: list | None = None  # "sb2": the state-value network V (an MLP, output shape (1,))
    value_target: list | None = None  # "sb2": V', V's Polyak average


def actor_params(actor: Actor, obs):
    """Mean and clamped log-std (``Actor.get_action_dist_params``)."""
    h = jax.nn.relu(mlp(actor.latent, obs))
    mean = h @ actor.mu[0] + actor.mu[1]
    log_std = jnp.clip(h @ actor.log_std[0] + actor.log_std[1], LOG_STD_MIN, LOG_STD_MAX)
    return mean, log_std


def squashed_sample(actor: Actor, obs, noise):
    """``a = tanh(mean + std * noise)`` and its log-prob with SB3's squash correction
    (``SquashedDiagGaussianDistribution.log_prob_from_params``)."""
    mean, log_std = actor_params(actor, obs)
    std = jnp.exp(log_std)
    u = mean + std * noise
    a = jnp.tanh(u)
    gauss = -((u - mean) ** 2) / (2 * std**2) - jnp.log(std) - math.log(math.sqrt(2 * math.pi))
    return a, gauss.sum(-1) - jnp.log(1 - a**2 + SQUASH_EPS).sum(-1)


def sb2_squashed_sample(actor: Actor, obs, noise):
    """SB2's ``make_actor`` sample and log-prob (``stable_baselines/sac/policies.py`` at 259f278):
    ``u = mu + noise * std`` (line 216), ``gaussian_likelihood(u, mu, log_std)`` with ``EPS`` added
    to ``std`` in the denominator (lines 14-25), then ``apply_squashing_func``'s ``tanh`` and
    ``- sum(log(1 - tanh(u)^2 + EPS))`` (lines 57-63)."""
    mean, log_std = actor_params(actor, obs)
    std = jnp.exp(log_std)
    u = mean + noise * std
    pre_sum = -0.5 * (((u - mean) / (std + SQUASH_EPS)) ** 2 + 2 * log_std + math.log(2 * math.pi))
    a = jnp.tanh(u)
    return a, pre_sum.sum(-1) - jnp.log(1 - a**2 + SQUASH_EPS).sum(-1)


def state_value(value, obs):
    """SB2's V(s) (``policies.py`` lines 240-242: ``mlp(obs, layers)`` then ``dense(1)``), shape (B,)."""
    return mlp(value, obs)[..., 0]


def sb2_policy_loss(actor: Actor, critics, obs, noise, ent_coef):
    """``policy_kl_loss = mean(ent_coef * logp_pi - qf1_pi)`` (``sac.py`` line 236): Q1 alone.
    Returns the loss and ``(policy_out, logp_pi)``, the draw the other losses share."""
    a, logp = sb2_squashed_sample(actor, obs, noise)
    return (ent_coef * logp - q_values(critics, obs, a)[0]).mean(), (a, logp)


def sb2_backups(critics, value_target, obs, policy_out, logp_pi, reward, next_obs, done, ent_coef, gamma):
    """SB2's regression targets (``sac.py``), both under ``stop_gradient``: ``q_backup = r + (1 -
    done) gamma V'(s')`` (lines 216-219) and ``v_backup = min(qf1_pi, qf2_pi) - ent_coef logp_pi``
    (lines 213 and 247)."""
    q_backup = reward + (1 - done) * gamma * state_value(value_target, next_obs)
    v_backup = q_values(critics, obs, policy_out).min(0) - ent_coef * logp_pi
    return jax.lax.stop_gradient(q_backup), jax.lax.stop_gradient(v_backup)


def sb2_values_loss(critics_value, obs, action, q_backup, v_backup):
    """``values_losses = qf1_loss + qf2_loss + value_loss`` (``sac.py`` lines 223-224, 248, 250),
    of ``(critics, value)``; returns it and ``(qf1_loss, qf2_loss, value_loss)``."""
    critics, value = critics_value
    qf_loss = 0.5 * ((q_backup - q_values(critics, obs, action)) ** 2).mean(axis=1)
    value_loss = 0.5 * ((state_value(value, obs) - v_backup) ** 2).mean()
    return qf_loss[0] + qf_loss[1] + value_loss, (qf_loss[0], qf_loss[1], value_loss)


def sb2_ent_coef_loss(log_alpha, logp_pi, target_entropy):
    """``-mean(log_ent_coef * stop_gradient(logp_pi + target_entropy))`` (``sac.py`` lines 230-231)."""
    return -(log_alpha * jax.lax.stop_gradient(logp_pi + target_entropy)).mean()


def sb2_losses(c: Carry, batch, noise, gamma: float, target_entropy: float) -> dict:
    """The losses of one SB2 training step at ``c``'s parameters, as ``_train_step`` reports them
    (``policy_loss, qf1_loss, qf2_loss, value_loss``, ``ent_coef_loss``; ``sac.py`` lines 282-291),
    and the backups."""
    obs, action, reward, next_obs, done = batch
    ent_coef = jnp.exp(c.log_alpha)
    policy_loss, (policy_out, logp_pi) = sb2_policy_loss(c.actor, c.critics, obs, noise, ent_coef)
    q_backup, v_backup = sb2_backups(c.critics, c.value_target, obs, policy_out, logp_pi, reward, next_obs, done,
                                     ent_coef, gamma)
    _, (qf1, qf2, vf) = sb2_values_loss((c.critics, c.value), obs, action, q_backup, v_backup)
    return {"policy_loss": policy_loss, "qf1_loss": qf1, "qf2_loss": qf2, "value_loss": vf,
            "ent_coef_loss": sb2_ent_coef_loss(c.log_alpha, logp_pi, target_entropy), "q_backup": q_backup,
            "v_backup": v_backup, "logp_pi": logp_pi}


def q_values(critics, obs, action):
    """``ContinuousCritic.forward``: each Q on ``concat(obs, action)``, stacked, shape (n_critics, B)."""
    x = jnp.concatenate([obs, action], axis=-1)
    return jax.vmap(lambda q: mlp(q, x)[..., 0])(critics)


def soft_target(targets, next_obs, next_action, next_log_prob, reward, done, ent_coef, gamma):
    """``r + (1 - done) gamma (min_j Q'_j(s', a') - alpha log pi(a'|s'))`` (``SAC.train``)."""
    next_q = q_values(targets, next_obs, next_action).min(0) - ent_coef * next_log_prob
    return reward + (1 - done) * gamma * next_q


@dataclass(frozen=True)
class SAC:
    """SB3's SAC at the SB2 preset (``PRESETS["sb2"]["sac"]`` of :mod:`pathrl.rl.agents`); with
    ``algorithm="sb2"``, SB2's SAC v1 at the same settings (module docstring)."""

    exploring_starts: bool = False  # Table 1's exploring starts (a start state uniform over the box)
    timeout_as_terminal: bool = False  # SB2's done=1 at the time limit (agents.TimeoutAsTerminal)
    gamma: float = 0.99  # preset: gamma=0.99 (SB2 sac.py: gamma=0.99)
    learning_rate: float = 3e-4  # preset: learning_rate=3e-4 for actor, critics and alpha (SB2 sac.py)
    buffer_size: int = 50_000  # preset: buffer_size=50_000 (SB2 sac.py: buffer_size=50000)
    learning_starts: int = 100  # preset: learning_starts=100 (SB2 sac.py; uniform actions before)
    batch_size: int = 64  # preset: batch_size=64 (SB2 sac.py: batch_size=64)
    tau: float = 0.005  # preset: tau=0.005 (SB2 sac.py: tau=0.005)
    ent_coef: float = 1.0  # preset: ent_coef="auto", SB3's initial value 1.0 (SB2 sac.py: 'auto')
    learn_ent_coef: bool = True  # preset: ent_coef="auto" (learned); False keeps ent_coef fixed
    target_entropy: float = -float(fenv.ACT_DIM)  # preset: target_entropy="auto" = -dim(A) (SB2 sac.py)
    net_arch: tuple = (64, 64)  # preset: policy_kwargs net_arch=[64, 64], ReLU (SB2 sac/policies.py)
    net_init: str | None = None  # None: torch's nn.Linear init (SB3's); "sb2": tf.layers.dense's (SB2's)
    algorithm: str = "sb3"  # "sb3": SB3's SAC (v2, target Qs); "sb2": SB2's (v1, V and V'; module docstring)
    name = "sac"

    def __post_init__(self):
        if self.net_init not in LAYER_INITS:
            raise ValueError(f"net_init must be one of {list(LAYER_INITS)}, got {self.net_init!r}")
        if self.algorithm not in SAC_ALGORITHMS:
            raise ValueError(f"algorithm must be one of {list(SAC_ALGORITHMS)}, got {self.algorithm!r}")

    def _opt(self):
        """SB3's ``torch.optim.Adam``; for "sb2" TF1's ``tf.train.AdamOptimizer`` (SB2's)."""
        return tf1_adam(self.learning_rate) if self.algorithm == "sb2" else torch_adam(self.learning_rate)

    def init(self, key) -> Carry:
        seed_key = key
        k_lat, k_mu, k_std, k_q1, k_q2, k_env, key = jax.random.split(key, 7)
        hid, layer = self.net_arch[-1], LAYER_INITS[self.net_init]
        actor = Actor(mlp_init(k_lat, (fenv.OBS_DIM, *self.net_arch), layer), layer(k_mu, hid, fenv.ACT_DIM),
                      layer(k_std, hid, fenv.ACT_DIM))
        sizes = (fenv.OBS_DIM + fenv.ACT_DIM, *self.net_arch, 1)
        critics = jax.vmap(lambda k: mlp_init(k, sizes, layer))(jnp.stack([k_q1, k_q2]))  # one init each
        log_alpha = jnp.log(jnp.asarray(self.ent_coef, jnp.float32))
        opt = self._opt()
        rest = (buffer_init(self.buffer_size, fenv.OBS_DIM, fenv.ACT_DIM), fenv.reset(k_env, self.exploring_starts),
                jnp.zeros((), jnp.int32), key)
        if self.algorithm == "sb2":  # V and its target V' = V (target_init_op); no target Qs
            value = mlp_init(jax.random.fold_in(seed_key, VALUE_KEY), (fenv.OBS_DIM, *self.net_arch, 1), layer)
            return Carry(actor, critics, None, log_alpha,
                         (opt.init(actor), opt.init((critics, value)), opt.init(log_alpha)), *rest,
                         value=value, value_target=value)
        return Carry(actor, critics, critics, log_alpha, (opt.init(actor), opt.init(critics), opt.init(log_alpha)),
                     *rest)

    def sb2_train_step(self, c: Carry, batch, noise) -> Carry:
        """One training step of SB2's SAC (``_train_step`` then the target update; module
        docstring): the policy's, the values' and the entropy coefficient's gradients at ``c``'s
        parameters, their three Adam steps, then V' towards the updated V."""
        obs, action, reward, next_obs, done = batch
        opt = self._opt()
        opt_actor, opt_values, opt_alpha = c.opt
        ent_coef = jnp.exp(c.log_alpha)  # sac.py line 198, read before this step's updates
        grad_actor, (policy_out, logp_pi) = jax.grad(sb2_policy_loss, has_aux=True)(c.actor, c.critics, obs, noise,
                                                                                    ent_coef)
        q_backup, v_backup = sb2_backups(c.critics, c.value_target, obs, policy_out, logp_pi, reward, next_obs, done,
                                         ent_coef, self.gamma)
        grad_values, _ = jax.grad(sb2_values_loss, has_aux=True)((c.critics, c.value), obs, action, q_backup, v_backup)
        actor, opt_actor = adam_step(opt, grad_actor, opt_actor, c.actor)
        (critics, value), opt_values = adam_step(opt, grad_values, opt_values, (c.critics, c.value))
        log_alpha = c.log_alpha
        if self.learn_ent_coef:
            grad = jax.grad(sb2_ent_coef_loss)(log_alpha, logp_pi, self.target_entropy)
            log_alpha, opt_alpha = adam_step(opt, grad, opt_alpha, log_alpha)
        value_target = polyak(c.value_target, value, self.tau)  # sac.py lines 265-268, learn line 467
        return c._replace(actor=actor, critics=critics, value=value, value_target=value_target, log_alpha=log_alpha,
                          opt=(opt_actor, opt_values, opt_alpha))

    def train_step(self, c: Carry, batch, noise, next_noise) -> Carry:
        """One gradient step of ``SAC.train``, in its order, on ``batch`` (``buffer_sample``) with
        the Gaussian draws of the current and the next actions."""
        obs, action, reward, next_obs, done = batch
        opt = self._opt()
        opt_actor, opt_critic, opt_alpha = c.opt
        _, log_prob = squashed_sample(c.actor, obs, noise)
        ent_coef = jnp.exp(c.log_alpha)  # detached, before its own update
        log_alpha = c.log_alpha
        if self.learn_ent_coef:
            grad = jax.grad(lambda la: -(la * jax.lax.stop_gradient(log_prob + self.target_entropy)).mean())(log_alpha)
            log_alpha, opt_alpha = adam_step(opt, grad, opt_alpha, log_alpha)

        next_action, next_log_prob = squashed_sample(c.actor, next_obs, next_noise)
        target = soft_target(c.targets, next_obs, next_action, next_log_prob, reward, done, ent_coef, self.gamma)
        target = jax.lax.stop_gradient(target)

        def critic_loss(critics):
            return 0.5 * ((q_values(critics, obs, action) - target) ** 2).mean(axis=1).sum()

        critics, opt_critic = adam_step(opt, jax.grad(critic_loss)(c.critics), opt_critic, c.critics)

        def actor_loss(actor):
            a, lp = squashed_sample(actor, obs, noise)
            return (ent_coef * lp - q_values(critics, obs, a).min(0)).mean()

        actor, opt_actor = adam_step(opt, jax.grad(actor_loss)(c.actor), opt_actor, c.actor)
        targets = polyak(c.targets, critics, self.tau)
        return c._replace(actor=actor, critics=critics, targets=targets, log_alpha=log_alpha,
                          opt=(opt_actor, opt_critic, opt_alpha))

    def draw(self, buffer: Buffer, k_batch, k_noise):
        """One gradient step's batch (:func:`~pathrl.rl.fused.nets.buffer_sample`: ``batch_size``
        rows uniform with replacement, SB3's ``ReplayBuffer.sample``) and its Gaussian draws, shape
        (2, batch, act): the current actions' and the next actions' (SB2's step uses the first)."""
        batch = buffer_sample(buffer, k_batch, self.batch_size)
        return batch, jax.random.normal(k_noise, (2, self.batch_size, fenv.ACT_DIM))

    def gradient_step(self, c: Carry, batch, noise) -> Carry:
        """One gradient step of this ``algorithm`` on ``batch`` with :meth:`draw`'s ``noise``:
        :meth:`train_step` (SB3's), or :meth:`sb2_train_step` (SB2's) on the first draw."""
        if self.algorithm == "sb2":
            return self.sb2_train_step(c, batch, noise[0])
        return self.train_step(c, batch, noise[0], noise[1])

    def _keys(self, key):
        """A step's keys, split from the carry's: ``(key, k_batch, k_noise, k_next, k_rand, k_pi,
        k_reset)``, the first the carry's next key."""
        return jax.random.split(key, 7)

    def offline_step(self, c: Carry) -> Carry:
        """One gradient step with no env step: PPS's offline training (SB3's ``model.train(1,
        batch_size)``, :func:`pathrl.rl.pps.train_offline`). The batch and noise are drawn from the
        keys :meth:`step` splits, as it draws them, and trained on by the same :meth:`gradient_step`;
        the env, the buffer and ``t`` (SB3's ``num_timesteps``, which ``train`` leaves) stay."""
        key, k_batch, k_noise, *_ = self._keys(c.key)
        batch, noise = self.draw(c.buffer, k_batch, k_noise)
        learner = self.gradient_step(c._replace(buffer=None, env=None, key=None), batch, noise)
        return learner._replace(buffer=c.buffer, env=c.env, key=key)

    def step(self, c: Carry):
        key, k_batch, k_noise, k_next, k_rand, k_pi, k_reset = self._keys(c.key)
        # SB3's learn(): train once num_timesteps > learning_starts, after the previous step. The
        # batch is drawn outside the cond, which then carries the networks only, not the buffer.
        batch, noise = self.draw(c.buffer, k_batch, k_noise)
        if self.algorithm == "sb2":
            # SB2's learn() (sac.py lines 455-457): once num_timesteps >= learning_starts and the
            # buffer holds a batch; one Gaussian draw (no next action)
            due = (c.t >= self.learning_starts) & (c.buffer.size >= self.batch_size)
        else:
            due = c.t > self.learning_starts

        def train(n):
            return self.gradient_step(n, batch, noise)

        learner = jax.lax.cond(due, train, lambda n: n, c._replace(buffer=None, env=None, key=None))
        c = learner._replace(buffer=c.buffer, env=c.env, key=key)
        obs = c.env.xv
        uniform = jax.random.uniform(k_rand, (fenv.ACT_DIM,), jnp.float32, -1.0, 1.0)  # action_space.sample()
        policy, _ = squashed_sample(c.actor, obs, jax.random.normal(k_pi, (fenv.ACT_DIM,)))
        action = jnp.where(c.t < self.learning_starts, uniform, policy)
        env, tr = fenv.step(c.env, action, k_reset, self.exploring_starts)
        done = tr.truncated & self.timeout_as_terminal  # the env itself never terminates
        buf = buffer_add(c.buffer, tr.obs, tr.action, tr.reward, tr.next_obs, done)
        return c._replace(buffer=buf, env=env, t=c.t + 1), tr

    def act(self, c: Carry, obs):
        """The deterministic action ``tanh(mean)`` (``SquashedDiagGaussianDistribution.mode``)."""
        return jnp.tanh(actor_params(c.actor, jnp.asarray(obs, jnp.float32))[0])

    @classmethod
    def from_preset(cls, kwargs: dict, exploring_starts: bool = False, timeout_as_terminal: bool = False) -> SAC:
        """The SAC of SB3 constructor arguments (``PRESETS["sb2"]["sac"]`` and the ablations'
        overrides); ``ValueError`` for an argument or value this SAC cannot express."""
        out = dict(exploring_starts=exploring_starts, timeout_as_terminal=timeout_as_terminal)
        for key, value in kwargs.items():
            if key in ("gamma", "learning_rate", "tau"):
                _check(key, value, _is_real(value), "a real number")
                out[key] = float(value)
            elif key in ("buffer_size", "learning_starts", "batch_size"):
                _check(key, value, _is_int(value) and value >= (1 if key != "learning_starts" else 0), "a positive int")
                out[key] = int(value)
            elif key in ("train_freq", "gradient_steps", "target_update_interval"):
                _check(key, value, value in (1, (1, "step")), "1")
            elif key == "ent_coef":
                if isinstance(value, str) and value.startswith("auto"):
                    init = value.split("_", 1)[1] if "_" in value else "1.0"
                    _check(key, value, _is_real(_float(init)) and _float(init) > 0, '"auto" or "auto_<positive float>"')
                    out.update(ent_coef=float(init), learn_ent_coef=True)
                else:
                    _check(key, value, _is_real(value) and value > 0, '"auto", "auto_<float>" or a positive float')
                    out.update(ent_coef=float(value), learn_ent_coef=False)
            elif key == "target_entropy":
                _check(key, value, value == "auto" or _is_real(value), '"auto" or a real number')
                out[key] = -float(fenv.ACT_DIM) if value == "auto" else float(value)
            elif key == "policy_kwargs":
                for k, v in value.items():
                    if k == "net_arch":
                        ok = isinstance(v, (list, tuple)) and len(v) > 0 and all(_is_int(n) and n > 0 for n in v)
                        _check("policy_kwargs.net_arch", v, ok, "a list of positive ints (actor and critics alike)")
                        out["net_arch"] = tuple(int(n) for n in v)
                    elif k == "activation_fn":
                        _check("policy_kwargs.activation_fn", v, getattr(v, "__name__", None) == "ReLU", "torch.nn.ReLU")
                    else:
                        _check(f"policy_kwargs.{k}", v, False, "net_arch, activation_fn")
            else:
                _check(key, value, False, "gamma, learning_rate, buffer_size, learning_starts, batch_size, tau, "
                       "train_freq, gradient_steps, target_update_interval, ent_coef, target_entropy, policy_kwargs")
        return cls(**out)


def _is_real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _float(s):
    try:
        return float(s)
    except ValueError:
        return None


def _check(key, value, ok: bool, allowed: str) -> None:
    if not ok:
        raise ValueError(f"fused SAC cannot express {key}={value!r}; allowed: {allowed}")
