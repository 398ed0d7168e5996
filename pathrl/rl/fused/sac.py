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


class Actor(NamedTuple):
    latent: list  # shared ReLU trunk, activation after its last layer too
    mu: tuple  # (W, b) of the mean head
    log_std: tuple  # (W, b) of the log-std head


class Carry(NamedTuple):
    actor: Actor
    critics: list  # Q1 and Q2 as one MLP whose parameters have a leading axis of 2
    targets: list  # their Polyak averages
    log_alpha: jax.Array  # log of the entropy coefficient (SB3's log_ent_coef), shape ()
    opt: tuple  # Adam states of (actor, critics, log_alpha)
    buffer: Buffer
    env: fenv.EnvState
    t: jax.Array  # SB3's num_timesteps: env steps taken so far (int32)
    key: jax.Array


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
    """SB3's SAC at the SB2 preset (``PRESETS["sb2"]["sac"]`` of :mod:`pathrl.rl.agents`)."""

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
    name = "sac"

    def __post_init__(self):
        if self.net_init not in LAYER_INITS:
            raise ValueError(f"net_init must be one of {list(LAYER_INITS)}, got {self.net_init!r}")

    def _opt(self):
        return torch_adam(self.learning_rate)

    def init(self, key) -> Carry:
        k_lat, k_mu, k_std, k_q1, k_q2, k_env, key = jax.random.split(key, 7)
        hid, layer = self.net_arch[-1], LAYER_INITS[self.net_init]
        actor = Actor(mlp_init(k_lat, (fenv.OBS_DIM, *self.net_arch), layer), layer(k_mu, hid, fenv.ACT_DIM),
                      layer(k_std, hid, fenv.ACT_DIM))
        sizes = (fenv.OBS_DIM + fenv.ACT_DIM, *self.net_arch, 1)
        critics = jax.vmap(lambda k: mlp_init(k, sizes, layer))(jnp.stack([k_q1, k_q2]))  # one init each
        log_alpha = jnp.log(jnp.asarray(self.ent_coef, jnp.float32))
        opt = self._opt()
        return Carry(actor, critics, critics, log_alpha, (opt.init(actor), opt.init(critics), opt.init(log_alpha)),
                     buffer_init(self.buffer_size, fenv.OBS_DIM, fenv.ACT_DIM),
                     fenv.reset(k_env, self.exploring_starts), jnp.zeros((), jnp.int32), key)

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

    def step(self, c: Carry):
        key, k_batch, k_noise, k_next, k_rand, k_pi, k_reset = jax.random.split(c.key, 7)
        # SB3's learn(): train once num_timesteps > learning_starts, after the previous step. The
        # batch is drawn outside the cond, which then carries the networks only, not the buffer.
        batch = buffer_sample(c.buffer, k_batch, self.batch_size)
        noise = jax.random.normal(k_noise, (2, self.batch_size, fenv.ACT_DIM))
        learner = jax.lax.cond(c.t > self.learning_starts,
                               lambda n: self.train_step(n, batch, noise[0], noise[1]), lambda n: n,
                               c._replace(buffer=None, env=None, key=None))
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
