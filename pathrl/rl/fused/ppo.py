"""PPO for the fused loop: SB3's PPO at the PPS paper's settings (SB2 PPO2), in one ``lax.scan``.

PPO (Schulman et al., 2017, "Proximal Policy Optimization Algorithms", Eqs. 7 and 9): the clipped
surrogate ``-E[min(r A, clip(r, 1 - eps, 1 + eps) A)]`` with ``r = pi(a|s) / pi_old(a|s)``, plus
``vf_coef`` times the critic's squared error and minus ``ent_coef`` times the entropy; advantages
by GAE (Schulman et al., 2016, "High-Dimensional Continuous Control Using Generalized Advantage
Estimation", Eq. 16; :mod:`pathrl.rl.advantages` teaches it). The settings are
``PRESETS["sb2"]["ppo"]`` of :mod:`pathrl.rl.agents`, the code mirrors Stable-Baselines3:

- ``common/on_policy_algorithm.py`` ``collect_rollouts``: a Gaussian sample is the action; the env
  gets it clipped to [-1, 1] (:func:`pathrl.rl.fused.env.dynamics` clips) and the buffer keeps it
  unclipped, with ``V(s)`` and its log-probability; at a time-limit truncation
  ``reward += gamma * V(terminal_obs)`` (:meth:`PPO.stored_reward`);
- ``common/buffers.py`` ``RolloutBuffer.compute_returns_and_advantage`` (:func:`gae`) and ``get``
  (a fresh permutation each epoch, cut into ``n_steps / batch_size`` minibatches);
- ``ppo/ppo.py`` ``PPO.train`` (:meth:`PPO.loss`): advantages normalised per minibatch with
  torch's unbiased std, the value clipped around its old value, one Adam step per minibatch over
  all parameters after ``clip_grad_norm_``;
- ``common/policies.py`` ``ActorCriticPolicy``: separate pi and vf MLPs, ``ortho_init`` gains
  (sqrt 2 hidden, 0.01 action mean, 1 value), a state-independent ``log_std``, Adam with
  ``eps=1e-5``.

With ``timeout_as_terminal`` the truncation is a terminal end, no bootstrap, as SB2's PPO2 saw it
(``ppo2.py`` ``Runner``: ``nextnonterminal = 1 - done``; :class:`pathrl.rl.agents.TimeoutAsTerminal`).
In both cases the advantage sum stops at the episode end, as in SB3. Checked once by hand (not in
the tests): SB3's ``PPO.train`` given this module's weights, rollout and permutations ends one
update within 1.5e-7 of :meth:`PPO.update` (the weights moved by about 1e-3).

:class:`SpinningUpPPO` is the path-following paper's PPO (the ``"spinning_up"`` preset, which runs
:class:`pathrl.rl.spinning_up.SpinningUpPPO` on SB3): the same rollout, Spinning Up's update. The
env is the algorithm's ``env`` (default the double integrator, :class:`pathrl.rl.fused.env.DoubleIntegrator`;
:class:`pathrl.rl.fused.unicycle_env.UnicycleTask` for the path-following paper): an episode ends
at ``terminated`` or ``truncated``, and only a truncation is bootstrapped.

Step order (:mod:`pathrl.rl.fused.loop`): when the rollout holds ``n_steps`` transitions, GAE with
``V`` of the current observation and the update run first (``lax.cond``), then act, step, store.

Differences from SB3:

- Random numbers: JAX's threefry streams, not torch's and NumPy's, so a seed does not give SB3's
  run: other initial weights (orthogonal from the same distribution), action noise and minibatch
  permutations (``jax.random.permutation``, not ``np.random.permutation``).
- The env state is float32 (:mod:`pathrl.rl.fused.env`; SB3's gymnasium env keeps float64).
- Run length: SB3's ``learn`` always completes a rollout, so 100,000 steps are 782 rollouts
  (100,096 env steps, the last one trained on after the run); here the run stops at ``steps``
  (781 updates). Evaluations at episode ends see the same number of updates in both.
- ``n_steps`` must be a multiple of ``batch_size`` (SB3 makes a short last minibatch); constant
  learning rate and clip ranges only, no ``target_kl``, no gSDE, one env.

Where SB2's PPO2 differs from SB3 (kept as SB3, as the SB3 backend runs it): PPO2's value loss
is ``0.5 * mean(max(unclipped, clipped))`` and its advantage std is NumPy's (ddof 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from pathrl.rl.fused import env as fenv
from pathrl.rl.fused.nets import adam_step, mlp, mlp_init, orthogonal_init, torch_adam, torch_linear_init

_ACTIVATIONS = {"tanh": jax.nn.tanh, "relu": jax.nn.relu}
_TORCH_ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu"}  # torch.nn class name -> ours
_LOG_2PI = math.log(2.0 * math.pi)


class Rollout(NamedTuple):
    """SB3's ``RolloutBuffer`` of ``n_steps`` rows: ``obs``, ``action`` (unclipped), ``reward``
    (with the time-limit bootstrap, :meth:`PPO.stored_reward`), ``done`` (the episode ended at
    this step), ``value`` ``V(obs)`` and ``log_prob`` of the action when it was taken."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    done: jax.Array
    value: jax.Array
    log_prob: jax.Array


class Carry(NamedTuple):
    params: dict  # {"pi": mlp, "vf": mlp, "log_std": (1,)}
    opt_state: optax.OptState
    env: fenv.EnvState
    rollout: Rollout
    pos: jax.Array  # transitions in the rollout
    n_updates: jax.Array  # updates (rollouts trained on) so far
    key: jax.Array
    stop_iter: jax.Array  # SpinningUpPPO: the last update's policy stop (SB3's stop_iters); -1 here


def gae(reward, value, done, last_value, gamma: float, lam: float):
    """SB3's ``compute_returns_and_advantage``: ``(advantages, returns)`` of one rollout, with
    ``delta_t = r_t + gamma (1 - done_t) V_{t+1} - V_t`` (``V_T = last_value``) and
    ``A_t = delta_t + gamma lam (1 - done_t) A_{t+1}``; ``returns = A + V``."""
    nonterminal = 1.0 - done
    next_value = jnp.append(value[1:], last_value)
    delta = reward + gamma * next_value * nonterminal - value

    def back(acc, x):
        acc = x[0] + gamma * lam * x[1] * acc
        return acc, acc

    _, adv = jax.lax.scan(back, jnp.zeros((), value.dtype), (delta, nonterminal), reverse=True)
    return adv, adv + value


def _log_prob(mean, log_std, action):
    """Log-density of a diagonal Gaussian, summed over action dims (SB3's ``DiagGaussianDistribution``)."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * _LOG_2PI, axis=-1)


def _clip_grad_norm(grads, max_norm: float):
    """``torch.nn.utils.clip_grad_norm_``: scale by ``min(1, max_norm / (global norm + 1e-6))``."""
    coef = jnp.minimum(1.0, max_norm / (optax.tree.norm(grads) + 1e-6))
    return jax.tree.map(lambda g: g * coef, grads)


@dataclass(frozen=True)
class PPO:
    """SB3's PPO with the ``"sb2"`` preset; the defaults are ``PRESETS["sb2"]["ppo"]``."""

    exploring_starts: bool = False  # PPS paper Section 3: start uniform over the box (default (0, 0))
    timeout_as_terminal: bool = False  # exploration.py SB2_JOB_SETTINGS["ppo"]: SB2's done at a time limit
    gamma: float = 0.99  # ppo2.py: gamma=0.99
    n_steps: int = 128  # ppo2.py: n_steps=128 (one env)
    batch_size: int = 32  # ppo2.py: nminibatches=4 -> 128 / 4
    n_epochs: int = 4  # ppo2.py: noptepochs=4
    learning_rate: float = 2.5e-4  # ppo2.py: learning_rate=2.5e-4
    ent_coef: float = 0.01  # ppo2.py: ent_coef=0.01
    vf_coef: float = 0.5  # ppo2.py: vf_coef=0.5
    max_grad_norm: float = 0.5  # ppo2.py: max_grad_norm=0.5
    gae_lambda: float = 0.95  # ppo2.py: lam=0.95
    clip_range: float = 0.2  # ppo2.py: cliprange=0.2
    clip_range_vf: float | None = 0.2  # ppo2.py: cliprange_vf=None -> cliprange; None: no clipping
    normalize_advantage: bool = True  # ppo2.py: advantages normalised per minibatch
    pi_arch: tuple[int, ...] = (64, 64)  # common/policies.py FeedForwardPolicy: layers=[64, 64]
    vf_arch: tuple[int, ...] = (64, 64)  # common/policies.py: net_arch=[dict(vf=layers, pi=layers)]
    activation: str = "tanh"  # common/policies.py: act_fun=tf.tanh
    log_std_init: float = 0.0  # common/distributions.py DiagGaussian: log-std initialised at 0
    # the env (pathrl.rl.fused.env.DoubleIntegrator's interface); None: the double integrator,
    # with exploring_starts
    env: object = None

    name = "ppo"

    def __post_init__(self):
        if self.env is not None and self.exploring_starts:
            raise ValueError("exploring_starts is the double integrator's setting: give it to that env, not with env=")
        if self.activation not in _ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(_ACTIVATIONS)}, got {self.activation!r}")
        if self.batch_size < 1 or self.n_steps % self.batch_size:
            raise ValueError(f"batch_size must divide n_steps={self.n_steps}, got {self.batch_size}")

    # -- SB3 constructor kwargs ---------------------------------------------------------------

    _SCALARS = ("gamma", "n_steps", "batch_size", "n_epochs", "learning_rate", "ent_coef", "vf_coef",
                "max_grad_norm", "gae_lambda", "clip_range", "clip_range_vf", "normalize_advantage")

    @classmethod
    def from_preset(cls, kwargs: dict, exploring_starts: bool = False, timeout_as_terminal: bool = False,
                    env=None) -> PPO:
        """The dataclass of SB3 ``PPO(**kwargs)``, or with ``cls=SpinningUpPPO`` (the ``"spinning_up"``
        preset) :meth:`SpinningUpPPO.from_preset`'s; a setting left out takes SB3's default
        (:func:`~pathrl.rl.fused.presets.sb3_defaults`: ``"path_following"`` is SB3's PPO with ReLU
        networks), not the ``"sb2"`` one of the dataclass. A key or value it cannot express raises
        ``ValueError``."""
        from stable_baselines3 import PPO as SB3PPO

        from pathrl.rl import spinning_up
        from pathrl.rl.fused.presets import sb3_defaults

        kwargs = dict(kwargs)
        if kwargs.get("cls", SB3PPO) is spinning_up.SpinningUpPPO:
            return SpinningUpPPO.from_preset(kwargs, exploring_starts, timeout_as_terminal, env)
        if kwargs.pop("cls", SB3PPO) is not SB3PPO:
            raise ValueError("PPO.from_preset: cls must be SB3's PPO or pathrl.rl.spinning_up.SpinningUpPPO")
        fields = {"env": env}
        for k, v in {**sb3_defaults(SB3PPO, cls._SCALARS), **kwargs}.items():
            if k == "policy_kwargs":
                fields.update(cls._policy_fields(v or {}))
            elif k not in cls._SCALARS:
                raise ValueError(f"PPO.from_preset: unknown key {k!r}; allowed: {', '.join(cls._SCALARS)}, policy_kwargs")
            elif callable(v):
                raise ValueError(f"PPO.from_preset: {k} must be a constant (schedules are not supported)")
            else:
                fields[k] = v
        return cls(exploring_starts=exploring_starts, timeout_as_terminal=timeout_as_terminal, **fields)

    @staticmethod
    def _policy_fields(pk: dict) -> dict:
        fields = {}
        for k, v in pk.items():
            if k == "net_arch" and isinstance(v, dict) and set(v) == {"pi", "vf"}:
                fields["pi_arch"], fields["vf_arch"] = tuple(v["pi"]), tuple(v["vf"])
            elif k == "activation_fn" and getattr(v, "__name__", None) in _TORCH_ACTIVATIONS:
                fields["activation"] = _TORCH_ACTIVATIONS[v.__name__]
            elif k == "ortho_init" and v is True:
                pass
            elif k == "log_std_init":
                fields["log_std_init"] = float(v)
            else:
                raise ValueError(f"PPO.from_preset: policy_kwargs {k}={v!r} not supported; allowed: net_arch=dict(pi=[..], "
                                 "vf=[..]), activation_fn=nn.Tanh or nn.ReLU, ortho_init=True, log_std_init")
        return fields

    def to_preset(self) -> dict:
        """The SB3 ``PPO`` kwargs of these settings (inverse of :meth:`from_preset`)."""
        import torch.nn as nn

        kw = {k: getattr(self, k) for k in self._SCALARS}
        kw["policy_kwargs"] = dict(net_arch=dict(pi=list(self.pi_arch), vf=list(self.vf_arch)),
                                   activation_fn={"tanh": nn.Tanh, "relu": nn.ReLU}[self.activation],
                                   ortho_init=True, log_std_init=self.log_std_init)
        return kw

    # -- networks -----------------------------------------------------------------------------

    def mean(self, params, obs):
        """The Gaussian's mean (the deterministic action), before the env's clip."""
        return mlp(params["pi"], obs, _ACTIVATIONS[self.activation])

    def value(self, params, obs):
        return mlp(params["vf"], obs, _ACTIVATIONS[self.activation])[..., 0]

    @property
    def task(self):
        """The env the loop steps (``env``, or the double integrator)."""
        return fenv.DoubleIntegrator(self.exploring_starts) if self.env is None else self.env

    def _optimizer(self):
        return torch_adam(self.learning_rate, eps=1e-5)  # ActorCriticPolicy: Adam eps=1e-5

    def _layer_inits(self):
        """``(hidden, action mean, value)`` layer initialisations: SB3's ``ortho_init`` gains."""
        return orthogonal_init(math.sqrt(2)), orthogonal_init(0.01), orthogonal_init(1.0)

    def _init_opt_state(self, params):
        return self._optimizer().init(params)

    def init(self, key) -> Carry:
        k_pi, k_vf, k_env, key = jax.random.split(key, 4)
        task = self.task
        hidden, last_pi, last_vf = self._layer_inits()
        params = {
            "pi": mlp_init(k_pi, (task.obs_dim, *self.pi_arch, task.act_dim), hidden, last_pi),
            "vf": mlp_init(k_vf, (task.obs_dim, *self.vf_arch, 1), hidden, last_vf),
            "log_std": jnp.full((task.act_dim,), self.log_std_init, jnp.float32),
        }
        n, z = self.n_steps, jnp.zeros
        rollout = Rollout(z((n, task.obs_dim)), z((n, task.act_dim)), z(n), z(n), z(n), z(n))
        return Carry(params, self._init_opt_state(params), task.reset(k_env), rollout,
                     jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), key, jnp.full((), -1, jnp.int32))

    def policy_params(self, carry: Carry):
        """The trained policy's parameters (``pi`` layers and ``log_std``); ``act`` is their mean."""
        return {"pi": carry.params["pi"], "log_std": carry.params["log_std"]}

    def act(self, carry: Carry, obs):
        return self.mean(carry.params, obs)

    # -- the update ---------------------------------------------------------------------------

    def loss(self, params, obs, action, old_log_prob, old_value, advantage, returns):
        """SB3's ``PPO.train`` loss on one minibatch: ``(loss, (policy_loss, value_loss, entropy_loss))``."""
        log_std = params["log_std"]
        log_prob = _log_prob(self.mean(params, obs), log_std, action)
        values = self.value(params, obs)
        if self.normalize_advantage and advantage.shape[0] > 1:
            advantage = (advantage - advantage.mean()) / (advantage.std(ddof=1) + 1e-8)  # torch's std
        ratio = jnp.exp(log_prob - old_log_prob)
        clipped = jnp.clip(ratio, 1.0 - self.clip_range, 1.0 + self.clip_range)
        policy_loss = -jnp.mean(jnp.minimum(advantage * ratio, advantage * clipped))
        if self.clip_range_vf is not None:
            values = old_value + jnp.clip(values - old_value, -self.clip_range_vf, self.clip_range_vf)
        value_loss = jnp.mean((returns - values) ** 2)
        entropy_loss = -jnp.sum(0.5 + 0.5 * _LOG_2PI + log_std)  # -mean of a state-independent entropy
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
        return loss, (policy_loss, value_loss, entropy_loss)

    def update(self, params, opt_state, rollout: Rollout, last_value, key):
        """GAE, then ``n_epochs`` passes over shuffled minibatches, one Adam step each."""
        adv, ret = gae(rollout.reward, rollout.value, rollout.done, last_value, self.gamma, self.gae_lambda)
        data = (rollout.obs, rollout.action, rollout.log_prob, rollout.value, adv, ret)
        tx, grad = self._optimizer(), jax.grad(lambda p, b: self.loss(p, *b)[0])

        def minibatch(c, idx):
            params, opt_state = c
            g = _clip_grad_norm(grad(params, jax.tree.map(lambda x: x[idx], data)), self.max_grad_norm)
            return adam_step(tx, g, opt_state, params), None

        def epoch(c, k):
            perm = jax.random.permutation(k, self.n_steps).reshape(-1, self.batch_size)
            return jax.lax.scan(minibatch, c, perm)[0], None

        (params, opt_state), _ = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, self.n_epochs))
        return params, opt_state

    # -- one env step -------------------------------------------------------------------------

    def stored_reward(self, reward, truncated, next_value):
        """The reward the rollout keeps: SB3 adds ``gamma * V(terminal obs)`` at a truncation;
        with ``timeout_as_terminal`` (SB2) the truncation is terminal and nothing is added."""
        if self.timeout_as_terminal:
            return reward
        return reward + self.gamma * jnp.where(truncated, next_value, 0.0)

    def _update(self, params, opt_state, rollout: Rollout, last_value, key):
        """:meth:`update` and the policy's stop iteration (-1: SB3's update has none)."""
        return *self.update(params, opt_state, rollout, last_value, key), jnp.full((), -1, jnp.int32)

    def _due_update(self, carry: Carry, k_update):
        """``(params, opt_state, n_updates, stop_iter, pos)`` after the update due when the rollout
        is full (GAE with ``V`` of the current observation), if it is."""
        full = carry.pos >= self.n_steps

        def train(c):
            params, opt_state, stop = self._update(c.params, c.opt_state, c.rollout,
                                                   self.value(c.params, self.task.obs(c.env)), k_update)
            return params, opt_state, c.n_updates + 1, stop

        params, opt_state, n_updates, stop_iter = jax.lax.cond(
            full, train, lambda c: (c.params, c.opt_state, c.n_updates, c.stop_iter), carry)
        return params, opt_state, n_updates, stop_iter, jnp.where(full, 0, carry.pos)

    def finish(self, carry: Carry) -> Carry:
        """The update SB3's ``learn`` does after its last rollout, when the rollout is full then:
        the next :meth:`step`'s update (the same key), without the step."""
        params, opt_state, n_updates, stop_iter, pos = self._due_update(carry, jax.random.split(carry.key, 4)[1])
        return carry._replace(params=params, opt_state=opt_state, n_updates=n_updates, stop_iter=stop_iter, pos=pos)

    def step(self, carry: Carry):
        key, k_update, k_act, k_env = jax.random.split(carry.key, 4)
        task = self.task
        params, opt_state, n_updates, stop_iter, pos = self._due_update(carry, k_update)

        obs, log_std = task.obs(carry.env), params["log_std"]
        mean = self.mean(params, obs)
        action = mean + jnp.exp(log_std) * jax.random.normal(k_act, mean.shape)
        env, tr = task.step(carry.env, action, k_env)
        value, next_value = self.value(params, jnp.stack([obs, tr.next_obs]))
        # the bootstrap at a time limit only (the env's truncated excludes terminated, as SB3's
        # TimeLimit.truncated); the advantage sum stops at either end
        row = (obs, action, self.stored_reward(tr.reward, tr.truncated, next_value),
               (tr.terminated | tr.truncated).astype(jnp.float32), value, _log_prob(mean, log_std, action))
        rollout = Rollout(*(buf.at[pos].set(x) for buf, x in zip(carry.rollout, row)))
        return Carry(params, opt_state, env, rollout, pos + 1, n_updates, key, stop_iter), tr


@dataclass(frozen=True)
class SpinningUpPPO(PPO):
    """:class:`pathrl.rl.spinning_up.SpinningUpPPO` (Spinning Up's PPO update on SB3, which the
    committed path-following results ran), with the ``"spinning_up"`` preset's settings as its
    defaults; each cites ``openai/spinningup`` at commit 038665d, ``spinup/algos/pytorch/ppo/ppo.py``
    (``core.py`` for the networks), as :data:`pathrl.rl.agents.PRESETS` does.

    The update (:meth:`update`, SpinningUpPPO.train, ``ppo.py`` lines 254-292): advantages by
    GAE-lambda normalised over the whole epoch with the population std (line 80), value targets the
    rewards-to-go (GAE with lambda 1, :class:`~pathrl.rl.spinning_up.RewardToGoBuffer`: SB3's
    bootstrap at a time limit and at the rollout's end); then up to ``train_pi_iters`` full-batch
    Adam steps of the clipped surrogate on the policy (mean layers and log-std) at ``pi_lr``,
    stopping before the step whose approximate KL ``mean(logp_old - logp)`` exceeds
    ``1.5 target_kl`` (line 269); then ``train_v_iters`` full-batch Adam steps of the value MSE at
    ``vf_lr``, whatever the policy did. Two Adam optimisers with torch's defaults (eps 1e-8,
    lines 251-252), kept across updates; no entropy bonus, no value clipping, no gradient clipping.
    ``n_epochs``, ``learning_rate``, ``ent_coef``, ``vf_coef``, ``max_grad_norm`` and
    ``clip_range_vf`` are unused, as on SB3. The rollout is SB3's (:meth:`PPO.step`): the action
    sampled unclipped, ``gamma V(terminal obs)`` added at a truncation.

    ``carry.stop_iter`` is the last update's stop as SpinningUpPPO's ``stop_iters`` records it:
    the index of the step the KL stopped, or ``train_pi_iters - 1`` when none did.
    """

    n_steps: int = 4000  # ppo.py l.89 steps_per_epoch=4000: one rollout per epoch (one env)
    batch_size: int = 4000  # l.254-284: every step takes the whole epoch (equals n_steps; from_preset sets it)
    gamma: float = 0.99  # l.89 gamma=0.99
    clip_range: float = 0.2  # l.89 clip_ratio=0.2
    gae_lambda: float = 0.97  # l.90 lam=0.97 (advantages, l.64; value targets are rewards-to-go, l.67)
    ent_coef: float = 0.0  # unused: no entropy bonus in loss_pi (l.234)
    clip_range_vf: float | None = None  # unused: the value loss is a plain MSE (l.248)
    log_std_init: float = -0.5  # core.py l.84 log_std = -0.5, state-independent
    pi_arch: tuple[int, ...] = (64, 64)  # core.py l.112 hidden_sizes=(64, 64), separate pi and v
    vf_arch: tuple[int, ...] = (64, 64)
    activation: str = "tanh"  # core.py l.112 activation=nn.Tanh (mlp output: identity)
    pi_lr: float = 3e-4  # l.89 pi_lr=3e-4 (own Adam, l.251)
    vf_lr: float = 1e-3  # l.90 vf_lr=1e-3 (own Adam, l.252)
    train_pi_iters: int = 80  # l.90 train_pi_iters=80 full-batch steps
    train_v_iters: int = 80  # l.90 train_v_iters=80, not cut by the KL stop
    target_kl: float = 0.01  # l.91 target_kl=0.01, stop when KL > 1.5 target_kl (l.269)
    ortho_init: bool = False  # core.py: PyTorch's default nn.Linear init (SB3's ortho_init=False)

    def __post_init__(self):
        super().__post_init__()
        if self.batch_size != self.n_steps:
            raise ValueError(f"SpinningUpPPO steps on the whole epoch: batch_size must equal n_steps={self.n_steps}, "
                             f"got {self.batch_size}")
        if not self.normalize_advantage:
            raise ValueError("SpinningUpPPO always normalises the advantages (ppo.py l.80): normalize_advantage=False "
                             "cannot be expressed")
        if self.train_pi_iters < 1 or self.train_v_iters < 0:
            raise ValueError(f"train_pi_iters must be >= 1 and train_v_iters >= 0, got {self.train_pi_iters}, "
                             f"{self.train_v_iters}")

    _SU_SCALARS = ("pi_lr", "vf_lr", "train_pi_iters", "train_v_iters", "target_kl")

    @classmethod
    def from_preset(cls, kwargs: dict, exploring_starts: bool = False, timeout_as_terminal: bool = False,
                    env=None) -> SpinningUpPPO:
        """The dataclass of ``SpinningUpPPO(**kwargs)`` on SB3 (``PRESETS["spinning_up"]["ppo"]`` and
        its overrides; ``cls`` may name it); a setting left out takes that class's default, as on
        SB3; a key or value it cannot express raises ``ValueError``."""
        from pathrl.rl import spinning_up
        from pathrl.rl.fused.presets import sb3_defaults

        kwargs = dict(kwargs)
        klass = kwargs.pop("cls", spinning_up.SpinningUpPPO)
        if klass is not spinning_up.SpinningUpPPO:
            raise ValueError(f"SpinningUpPPO.from_preset: cls must be pathrl.rl.spinning_up.SpinningUpPPO, got {klass!r}")
        # unused by SpinningUpPPO.train (batch_size too: it takes the whole rollout, whatever is given)
        ignored = ("n_epochs", "learning_rate", "vf_coef", "max_grad_norm", "batch_size")
        fields, su = {}, {k: kwargs.pop(k) for k in cls._SU_SCALARS if k in kwargs}
        for k in ignored:
            kwargs.pop(k, None)
        for k in ("ent_coef", "clip_range_vf"):
            if k in kwargs:  # unused by SpinningUpPPO.train: kept as given, read nowhere
                fields[k] = kwargs.pop(k)
        policy = {"ortho_init": True, **(kwargs.pop("policy_kwargs", None) or {})}  # SB3's default: ortho_init=True
        fields["ortho_init"] = policy.pop("ortho_init")
        if not isinstance(fields["ortho_init"], bool):
            raise ValueError(f"SpinningUpPPO.from_preset: ortho_init must be a bool, got {fields['ortho_init']!r}")
        defaults = {k: v for k, v in sb3_defaults(spinning_up.SpinningUpPPO, (*cls._SCALARS, *cls._SU_SCALARS)).items()
                    if k not in ignored and k not in ("ent_coef", "clip_range_vf")}
        for k, v in {**defaults, **kwargs, **su}.items():
            if k in cls._SU_SCALARS:
                if callable(v):
                    raise ValueError(f"SpinningUpPPO.from_preset: {k} must be a constant")
                fields[k] = v
            elif k not in cls._SCALARS:
                raise ValueError(f"SpinningUpPPO.from_preset: unknown key {k!r}; allowed: "
                                 f"{', '.join((*cls._SCALARS, *cls._SU_SCALARS))}, policy_kwargs, cls")
            elif callable(v):
                raise ValueError(f"SpinningUpPPO.from_preset: {k} must be a constant (schedules are not supported)")
            else:
                fields[k] = v
        fields.update(cls._policy_fields(policy))
        fields["batch_size"] = fields.get("n_steps", cls.n_steps)
        return cls(exploring_starts=exploring_starts, timeout_as_terminal=timeout_as_terminal, env=env, **fields)

    def to_preset(self) -> dict:
        """The SB3 ``SpinningUpPPO`` kwargs of these settings (inverse of :meth:`from_preset`)."""
        from pathrl.rl.spinning_up import SpinningUpPPO as TorchSpinningUpPPO

        kw = super().to_preset()
        for k in ("n_epochs", "learning_rate", "vf_coef", "max_grad_norm"):
            del kw[k]
        kw["policy_kwargs"]["ortho_init"] = self.ortho_init
        return {"cls": TorchSpinningUpPPO, **kw, **{k: getattr(self, k) for k in self._SU_SCALARS}}

    # -- networks and optimisers ------------------------------------------------------------------

    def _layer_inits(self):
        if self.ortho_init:
            return super()._layer_inits()
        return torch_linear_init, torch_linear_init, torch_linear_init  # nn.Linear's default (core.py)

    def _optimizers(self):
        """The policy's and the value network's Adam (torch's defaults, ``ppo.py`` lines 251-252)."""
        return torch_adam(self.pi_lr), torch_adam(self.vf_lr)

    @staticmethod
    def _split(params):
        return {"pi": params["pi"], "log_std": params["log_std"]}, {"vf": params["vf"]}

    def _init_opt_state(self, params):
        (pi_opt, vf_opt), (pi, vf) = self._optimizers(), self._split(params)
        return {"pi": pi_opt.init(pi), "vf": vf_opt.init(vf)}

    # -- the update -------------------------------------------------------------------------------

    def targets(self, rollout: Rollout, last_value):
        """``(advantages, returns)``: GAE-lambda's advantages normalised over the epoch with the
        population std (``ppo.py`` l.64 and 80), and the rewards-to-go (GAE with lambda 1, l.67)."""
        adv, _ = gae(rollout.reward, rollout.value, rollout.done, last_value, self.gamma, self.gae_lambda)
        _, ret = gae(rollout.reward, rollout.value, rollout.done, last_value, self.gamma, 1.0)
        return (adv - adv.mean()) / adv.std(), ret

    def loss_pi(self, pi_params, obs, action, old_log_prob, advantage):
        """The clipped surrogate (l.229-234) and the approximate KL ``mean(logp_old - logp)`` (l.237)."""
        log_prob = _log_prob(self.mean(pi_params, obs), pi_params["log_std"], action)
        ratio = jnp.exp(log_prob - old_log_prob)
        clipped = jnp.clip(ratio, 1.0 - self.clip_range, 1.0 + self.clip_range)
        return -jnp.mean(jnp.minimum(ratio * advantage, clipped * advantage)), jnp.mean(old_log_prob - log_prob)

    def update(self, params, opt_state, rollout: Rollout, last_value, key=None):
        """One of SpinningUpPPO's updates: ``(params, opt_state, stop_iter)`` (``key`` is unused:
        full batches, no permutation)."""
        adv, ret = self.targets(rollout, last_value)
        (pi_opt, vf_opt), (pi, vf) = self._optimizers(), self._split(params)
        pi_grad = jax.value_and_grad(lambda p: self.loss_pi(p, rollout.obs, rollout.action, rollout.log_prob, adv),
                                     has_aux=True)
        limit = 1.5 * self.target_kl

        def pi_cond(c):
            return (c[2] < self.train_pi_iters) & ~c[3]

        def pi_step(c):  # l.265-275: the KL of the current policy decides before its step
            p, s, i, _ = c
            (_, kl), g = pi_grad(p)
            stop = kl > limit
            p2, s2 = adam_step(pi_opt, g, s, p)
            keep = lambda a, b: jnp.where(stop, a, b)  # noqa: E731
            return jax.tree.map(keep, p, p2), jax.tree.map(keep, s, s2), jnp.where(stop, i, i + 1), stop

        zero = jnp.zeros((), jnp.int32)
        pi, pi_state, i, _ = jax.lax.while_loop(pi_cond, pi_step, (pi, opt_state["pi"], zero, jnp.zeros((), bool)))
        stop_iter = jnp.minimum(i, self.train_pi_iters - 1)  # SB3's loop index at the break, or the last

        v_grad = jax.grad(lambda p: jnp.mean((self.value(p, rollout.obs) - ret) ** 2))  # l.248

        def v_step(c, _):  # l.279-284
            p, s = c
            return adam_step(vf_opt, v_grad(p), s, p), None

        (vf, vf_state), _ = jax.lax.scan(v_step, (vf, opt_state["vf"]), None, length=self.train_v_iters)
        return {**pi, **vf}, {"pi": pi_state, "vf": vf_state}, stop_iter.astype(jnp.int32)

    def _update(self, params, opt_state, rollout: Rollout, last_value, key):
        return self.update(params, opt_state, rollout, last_value, key)
