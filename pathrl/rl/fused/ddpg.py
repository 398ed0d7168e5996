"""DDPG (Lillicrap et al. 2016, "Continuous control with deep reinforcement learning") in one
compiled scan, at the PPS paper's Stable Baselines 2 settings (``PRESETS["sb2"]["ddpg"]``, the
defaults) or the path-following paper's (below).

It mirrors SB3's DDPG, which is SB3's TD3 with ``policy_delay=1``, ``target_policy_noise=0`` and
one critic (``stable_baselines3/ddpg/ddpg.py``), with :class:`pathrl.rl.agents.SB2DDPG`'s two
learning rates:

- acting (``common/off_policy_algorithm.py`` ``collect_rollouts`` / ``_sample_action``): the
  actor's tanh output, plus ``noise_sigma`` Gaussian noise clipped to [-1, 1] if any, is stored
  in the buffer and sent to the env; uniform random actions while ``steps < learning_starts``;
- storing (``common/buffers.py`` ``ReplayBuffer.add`` with ``handle_timeout_termination``): the raw
  observation and the terminal observation; ``done`` is 0 at a time-limit end (SB3 bootstraps
  through it) unless ``timeout_as_terminal``, SB2's single ``done`` flag
  (:class:`~pathrl.rl.agents.TimeoutAsTerminal`);
- training (``td3/td3.py`` ``train``): after every ``train_freq`` env steps past
  ``learning_starts``, ``gradient_steps`` times: one batch, the critic's MSE step towards
  ``r + gamma (1 - done) Q'(s', mu'(s'))``, then the actor's step on ``-Q(s, mu(s))`` with the
  updated critic, then polyak of both targets;
- networks (``td3/policies.py`` ``Actor``, ``common/policies.py`` ``ContinuousCritic``): ReLU MLPs
  with torch's ``nn.Linear`` init, non-zero biases included (without them the actor outputs 0 at
  (0, 0) and never moves: :data:`pathrl.rl.backends.SBX_DIFFERENCES`); the critic reads
  ``concat(obs, action)``; ``obs_clip`` clamps the observation at every network's input, as
  :class:`~pathrl.rl.agents.ClippedObservation` (SB2's ``observation_range``). That is
  ``net_init=None``; ``net_init="sb2"`` gives SB2's DDPG networks instead (below);
- Adam as torch's (betas 0.9 / 0.999, eps 1e-8, no weight decay).

``tests/test_fused_ddpg.py`` runs three gradient steps here and in ``SB2DDPG.train`` from the same
weights on the same batches: every parameter agrees to 2e-6.

The path-following paper's presets (``from_preset``, which starts from SB3's defaults): at
``"spinning_up"`` (Spinning Up's ``ddpg.py``, as :data:`pathrl.rl.agents.PRESETS` cites it) uniform
actions without noise for ``start_steps=10000`` env steps (:func:`pathrl.rl.spinning_up.with_start_steps`),
50 gradient steps of batch 100 after every 50 env steps past ``learning_starts=1000``, one learning
rate 1e-3 for both networks, polyak 0.995 (``tau=0.005``), ``act_noise=0.1``, 256x256 ReLU networks;
``"path_following"`` is SB3's DDPG with 64x64 networks and the same noise. The env is the
algorithm's ``env`` (default the double integrator; :class:`pathrl.rl.fused.unicycle_env.UnicycleTask`
for the path-following paper), whose terminated ends are ``done``. ``tests/test_fused_su_ddpg.py``
runs one of the spinning_up preset's updates (50 gradient steps) here and in SB3 on unicycle
transitions: in float64 every parameter agrees to 2.4e-14; in float32 to 1.7e-5 after three steps,
Adam moving elements of gradient ~1e-9 by round-off of the learning rate's size.

Differences from SB3:

- random streams: JAX's threefry keys, not numpy's and torch's generators, so the same seed
  gives other initial networks, batches and noise than SB3 (the distributions are the same);
- float32 arithmetic in XLA, so sums and matrix products round differently from torch, and a
  float32 env (:mod:`pathrl.rl.fused.env`; the gymnasium env steps in float64);
- SB3 also trains after the very last rollout; a run here stops at the last env step, whose
  evaluation sees the same policy as SB3's callback does (:mod:`pathrl.rl.fused.loop`).

``net_init="sb2"``: the networks of SB2's DDPG (``stable_baselines/ddpg/policies.py``,
``FeedForwardPolicy``, github:hill-a/stable-baselines at 259f278), in place of SB3's:

- hidden layers ``tf.layers.dense(h, layer_size)`` with ``tf.layers.dense``'s defaults, a
  Glorot-uniform kernel and a zero bias, then ReLU (lines 135-139, the actor's; 156-160, the
  critic's): :func:`~pathrl.rl.fused.nets.glorot_uniform_init`;
- the output layers' kernels uniform in ±3e-3, biases zero (``tf.random_uniform_initializer(minval=-3e-3,
  maxval=3e-3)``, lines 140-142, the actor's, under its tanh; 165-167, the critic's ``qf_output``):
  :func:`~pathrl.rl.fused.nets.uniform_init` (:data:`SB2_OUTPUT_LIMIT`);
- the critic reads the observation alone in its first layer and gets the action concatenated to
  that layer's activation (lines 161-162: ``if i == 0: qf_h = tf.concat([qf_h, action], axis=-1)``),
  so its second layer has fan-in ``net_arch[0] + act_dim``
  (:func:`~pathrl.rl.fused.nets.late_input_mlp`); SB3's critic reads ``concat(obs, action)`` at its input;
- the targets start as copies of the online networks (``ddpg.py`` lines 89-98 ``get_target_updates``'
  ``init_updates``, run by ``_initialize`` at line 723), as SB3's do.

The keys are split as for ``net_init=None`` (one per network, then one per layer), so a seed draws
the same key per layer under both; what is drawn from it differs. ``net_init=None`` keeps SB3's
networks draw for draw. With zero biases the actor outputs exactly 0 at the observation (0, 0), as
sbx's does (:data:`pathrl.rl.backends.SBX_DIFFERENCES`), and ReLU passes no gradient there (the
critic's dQ/da is 0 when every hidden pre-activation is 0), so without action noise or exploring
starts a run never leaves the double integrator's start (``tests/test_fused_ddpg.py``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from pathrl.rl.fused import env as fenv
from pathrl.rl.fused.nets import (
    Buffer,
    adam_step,
    buffer_add,
    buffer_init,
    buffer_sample,
    glorot_uniform_init,
    late_input_mlp,
    late_input_mlp_init,
    mlp,
    mlp_init,
    polyak,
    torch_adam,
    uniform_init,
)

#: The networks of each ``net_init``: None, SB3's (torch's ``nn.Linear`` init, the critic on
#: ``concat(obs, action)``); "sb2", SB2's DDPG networks (the module docstring). The keys of
#: :data:`pathrl.rl.initialisation.INITS`.
NET_INITS = (None, "sb2")
#: SB2's DDPG output kernels: ``tf.random_uniform_initializer(minval=-3e-3, maxval=3e-3)``
#: (``stable_baselines/ddpg/policies.py`` lines 141-142 and 166-167 at 259f278).
SB2_OUTPUT_LIMIT = 3e-3


class Nets(NamedTuple):
    """What a gradient step changes: networks ``(W, b)`` lists, their Adam states, the count."""

    actor: list
    critic: list
    actor_target: list
    critic_target: list
    actor_opt: optax.OptState
    critic_opt: optax.OptState
    updates: jax.Array  # gradient steps taken (SB3's _n_updates)


class Carry(NamedTuple):
    nets: Nets
    buffer: Buffer
    env: fenv.EnvState  # or the state of the algorithm's env
    steps: jax.Array  # env steps taken (SB3's num_timesteps)
    key: jax.Array


@dataclasses.dataclass(frozen=True)
class DDPG:
    exploring_starts: bool = False  # env starts uniform over the box (the paper's "+ ES")
    timeout_as_terminal: bool = False  # SB2_JOB_SETTINGS["ddpg"]: SB2 stored a time-limit end as done=1
    obs_clip: float | None = None  # SB2_JOB_SETTINGS["ddpg"] 5.0: ddpg.py observation_range=(-5., 5.)
    noise_sigma: float | None = None  # ddpg.py action_noise=None; Gaussian noise is an ablation
    gamma: float = 0.99  # ddpg.py gamma=0.99
    actor_lr: float = 1e-4  # ddpg.py actor_lr=1e-4 (SB2DDPG)
    critic_lr: float = 1e-3  # ddpg.py critic_lr=1e-3 (SB2DDPG)
    buffer_size: int = 50_000  # ddpg.py memory_limit=50000
    batch_size: int = 128  # ddpg.py batch_size=128
    tau: float = 0.001  # ddpg.py tau=0.001
    train_freq: int = 100  # ddpg.py nb_rollout_steps=100 (SB3 train_freq=(100, "step"))
    gradient_steps: int = 50  # ddpg.py nb_train_steps=50
    learning_starts: int = 0  # SB2 acted with its policy from the first step (PRESETS comment)
    net_arch: tuple[int, ...] = (64, 64)  # ddpg/policies.py layers=[64, 64], act_fun=tf.nn.relu, tanh output
    # Spinning Up's start_steps (ddpg.py l.252-255, spinning_up.with_start_steps): uniform actions,
    # without noise, while steps < start_steps; 0 (SB2, SB3): none apart from learning_starts'
    start_steps: int = 0
    # the env (pathrl.rl.fused.env.DoubleIntegrator's interface); None: the double integrator,
    # with exploring_starts
    env: object = None
    # None: SB3's networks (torch's nn.Linear init, action at the critic's input); "sb2": SB2's DDPG
    # networks (ddpg/policies.py lines 135-167: Glorot hidden layers, ±3e-3 output kernels, zero
    # biases, the action joined after the critic's first layer)
    net_init: str | None = None
    name = "ddpg"

    def __post_init__(self):
        if self.net_init not in NET_INITS:
            raise ValueError(f"net_init must be one of {list(NET_INITS)}, got {self.net_init!r}")
        if self.net_init == "sb2" and not self.net_arch:
            raise ValueError("net_init='sb2' needs a hidden layer (SB2's critic joins the action after its first), "
                             f"got net_arch={self.net_arch!r}")
        if self.env is not None and self.exploring_starts:
            raise ValueError("exploring_starts is the double integrator's setting: give it to that env, not with env=")

    @property
    def task(self):
        """The env the loop steps (``env``, or the double integrator)."""
        return fenv.DoubleIntegrator(self.exploring_starts) if self.env is None else self.env

    # -- networks --------------------------------------------------------------------------------
    def _clip(self, obs):
        return obs if self.obs_clip is None else jnp.clip(obs, -self.obs_clip, self.obs_clip)

    def pi(self, actor, obs):
        """The deterministic action mu(obs) in [-1, 1] (``td3/policies.py`` Actor: tanh output)."""
        return jnp.tanh(mlp(actor, self._clip(obs)))

    def q(self, critic, obs, action):
        """Q(obs, action): the critic on concat(obs, action) (``ContinuousCritic``), or with
        ``net_init="sb2"`` on the observation with the action joined after its first hidden layer
        (SB2's ``make_critic``, ``ddpg/policies.py`` lines 161-162)."""
        if self.net_init == "sb2":
            return late_input_mlp(critic, self._clip(obs), action)[..., 0]
        return mlp(critic, jnp.concatenate([self._clip(obs), action], axis=-1))[..., 0]

    def td_target(self, nets: Nets, reward, next_obs, done):
        """``r + gamma (1 - done) Q'(s', mu'(s'))`` with the target networks (``td3.py`` train)."""
        next_q = self.q(nets.critic_target, next_obs, self.pi(nets.actor_target, next_obs))
        return reward + (1.0 - done) * self.gamma * next_q

    # -- protocol --------------------------------------------------------------------------------
    def init(self, key) -> Carry:
        k_actor, k_critic, k_env, key = jax.random.split(key, 4)
        task, sizes = self.task, list(self.net_arch)
        if self.net_init == "sb2":  # SB2's DDPG networks (module docstring), the keys as below
            out = uniform_init(SB2_OUTPUT_LIMIT)
            actor = mlp_init(k_actor, [task.obs_dim, *sizes, task.act_dim], glorot_uniform_init, out)
            critic = late_input_mlp_init(k_critic, [task.obs_dim, *sizes, 1], task.act_dim, glorot_uniform_init, out)
        else:
            actor = mlp_init(k_actor, [task.obs_dim, *sizes, task.act_dim])
            critic = mlp_init(k_critic, [task.obs_dim + task.act_dim, *sizes, 1])
        # SB3 copies the online weights into the targets (td3/policies.py make_actor / make_critic);
        # SB2 as well (ddpg.py lines 89-98 and 723).
        zero = jnp.zeros((), jnp.int32)
        nets = Nets(actor, critic, actor, critic, torch_adam(self.actor_lr).init(actor),
                    torch_adam(self.critic_lr).init(critic), zero)
        return Carry(nets, buffer_init(self.buffer_size, task.obs_dim, task.act_dim), task.reset(k_env), zero, key)

    def _due_training(self, carry: Carry, k_train) -> Nets:
        """The networks after the training due after ``carry.steps`` env steps (SB3's, at the end
        of a rollout of ``train_freq`` steps past ``learning_starts``), if any."""
        due = (carry.steps > self.learning_starts) & (carry.steps % self.train_freq == 0)
        # only the networks pass through the cond: the training reads the buffer, never writes it
        return jax.lax.cond(due, lambda n: self._train(n, carry.buffer, k_train), lambda n: n, carry.nets)

    def finish(self, carry: Carry) -> Carry:
        """The training SB3's ``learn`` does after its last env step, when one is due then: the
        next :meth:`step`'s training (the same key), without the step."""
        return carry._replace(nets=self._due_training(carry, jax.random.split(carry.key, 5)[0]))

    def step(self, carry: Carry):
        k_train, k_noise, k_warm, k_reset, key = jax.random.split(carry.key, 5)
        nets = self._due_training(carry, k_train)
        task = self.task
        action = self.pi(nets.actor, task.obs(carry.env))
        warmup = max(self.learning_starts, self.start_steps)
        if warmup > 0:  # SB3's warm-up: uniform actions (then the noise all the same, past start_steps)
            random = jax.random.uniform(k_warm, action.shape, jnp.float32, -1.0, 1.0)
            action = jnp.where(carry.steps < warmup, random, action)
        if self.noise_sigma is not None:
            noise = self.noise_sigma * jax.random.normal(k_noise, action.shape)
            noisy = jnp.clip(action + noise, -1.0, 1.0)
            action = noisy if self.start_steps == 0 else jnp.where(carry.steps < self.start_steps, action, noisy)
        state, tr = task.step(carry.env, action, k_reset)
        # SB3's ReplayBuffer (handle_timeout_termination): done is terminated; a time-limit end is
        # bootstrapped through, unless timeout_as_terminal (SB2's single done flag)
        done = (tr.terminated | tr.truncated) if self.timeout_as_terminal else tr.terminated
        buffer = buffer_add(carry.buffer, tr.obs, tr.action, tr.reward, tr.next_obs, done)
        return Carry(nets, buffer, state, carry.steps + 1, key), tr

    def act(self, carry: Carry, obs):
        return self.pi(carry.nets.actor, obs)

    def policy_params(self, carry: Carry):
        """The trained actor (its ``(W, b)`` layers): ``act`` of a carry is ``pi`` of these."""
        return carry.nets.actor

    # -- training --------------------------------------------------------------------------------
    def _train(self, nets: Nets, buffer: Buffer, key) -> Nets:
        def body(n, k):
            return self._gradient_step(n, buffer, k), None

        nets, _ = jax.lax.scan(body, nets, jax.random.split(key, self.gradient_steps))
        return nets

    def _gradient_step(self, nets: Nets, buffer: Buffer, key) -> Nets:
        """One of ``td3.py`` train's loop: critic step, actor step on the new critic, both polyaks."""
        obs, action, reward, next_obs, done = buffer_sample(buffer, key, self.batch_size)
        target = jax.lax.stop_gradient(self.td_target(nets, reward, next_obs, done))
        critic_grad = jax.grad(lambda p: jnp.mean((self.q(p, obs, action) - target) ** 2))(nets.critic)
        critic, critic_opt = adam_step(torch_adam(self.critic_lr), critic_grad, nets.critic_opt, nets.critic)
        actor_grad = jax.grad(lambda p: -jnp.mean(self.q(critic, obs, self.pi(p, obs))))(nets.actor)
        actor, actor_opt = adam_step(torch_adam(self.actor_lr), actor_grad, nets.actor_opt, nets.actor)
        return Nets(actor, critic, polyak(nets.actor_target, actor, self.tau),
                    polyak(nets.critic_target, critic, self.tau), actor_opt, critic_opt, nets.updates + 1)

    # -- SB3 constructor arguments -----------------------------------------------------------------
    #: the SB3 constructor arguments (of DDPG, SB2DDPG or with_start_steps' subclass) it carries
    _KEYS = ("gamma", "learning_rate", "actor_lr", "critic_lr", "tau", "buffer_size", "batch_size", "gradient_steps",
             "learning_starts", "start_steps", "train_freq", "action_noise", "noise_sigma", "policy_kwargs")

    @classmethod
    def from_preset(cls, kwargs: dict, exploring_starts: bool = False, timeout_as_terminal: bool = False,
                    obs_clip: float | None = None, env=None) -> DDPG:
        """The dataclass for SB3 constructor ``kwargs`` (a preset of ``PRESETS[...]["ddpg"]`` and its
        overrides, with :func:`~pathrl.rl.agents.make_agent`'s pseudo-keys ``cls`` and ``noise_sigma``);
        a setting left out takes SB3's default (:func:`~pathrl.rl.fused.presets.sb3_defaults`: the
        ``"path_following"`` preset is SB3's DDPG with 64x64 nets and noise), not the ``"sb2"`` one of
        the dataclass. A key or value it cannot express raises ValueError. ``start_steps`` is
        :func:`pathrl.rl.spinning_up.with_start_steps`'; ``learning_rate`` is SB3's single rate (actor
        and critic), ``actor_lr`` and ``critic_lr`` :class:`~pathrl.rl.agents.SB2DDPG`'s."""
        from stable_baselines3 import DDPG as SB3DDPG
        from stable_baselines3.common.noise import NormalActionNoise
        from torch import nn

        from pathrl.rl.agents import SB2DDPG
        from pathrl.rl.fused.presets import sb3_defaults

        kwargs = dict(kwargs)
        for key in kwargs:
            if key not in cls._KEYS and key != "cls":
                raise ValueError(f"fused DDPG cannot express {key}={kwargs[key]!r}: allowed keys are cls, "
                                 f"{', '.join(cls._KEYS)}")
        klass = kwargs.pop("cls", SB3DDPG)
        _require(klass in (SB3DDPG, SB2DDPG), "cls", klass, "SB3's DDPG or SB2DDPG (its actor_lr and critic_lr)")
        sb2 = klass is SB2DDPG
        noise = kwargs.pop("noise_sigma", None)  # make_agent: an action_noise given wins over the preset's
        _require(noise is None or noise > 0, "noise_sigma", noise, "None or a positive float")
        if "action_noise" in kwargs:
            value = kwargs.pop("action_noise")
            ok = value is None or (isinstance(value, NormalActionNoise) and len(set(value._sigma)) == 1
                                   and not any(value._mu))
            _require(ok, "action_noise", value, "None or gaussian_noise(sigma, action_dim)")
            noise = None if value is None else float(value._sigma[0])
        rates = ("actor_lr", "critic_lr") if sb2 else ("learning_rate",)
        for key in ("learning_rate", "actor_lr", "critic_lr"):
            _require(key in rates or key not in kwargs, key, kwargs.get(key),
                     "actor_lr and critic_lr with cls=SB2DDPG, learning_rate without")
        unused = {"learning_rate"} if sb2 else {"actor_lr", "critic_lr"}
        defaults = sb3_defaults(SB2DDPG if sb2 else SB3DDPG, set(cls._KEYS) - unused - {"action_noise"})
        # td3/policies.py TD3Policy: net_arch=None -> [400, 300] (ReLU), SB3's DDPG's networks
        kwargs = {**defaults, "policy_kwargs": {"net_arch": [400, 300], **(kwargs.pop("policy_kwargs", None) or {})},
                  **kwargs}
        out = dict(exploring_starts=exploring_starts, timeout_as_terminal=timeout_as_terminal, obs_clip=obs_clip, env=env,
                   noise_sigma=None if noise is None else float(noise))
        for key, value in kwargs.items():
            if key == "learning_rate":
                _require(not callable(value), key, value, "a constant (schedules are not supported)")
                out["actor_lr"] = out["critic_lr"] = float(value)
            elif key in ("gamma", "actor_lr", "critic_lr", "tau"):
                out[key] = float(value)
            elif key in ("buffer_size", "batch_size", "gradient_steps", "learning_starts", "start_steps"):
                _require(isinstance(value, int) and value >= (0 if key in ("learning_starts", "start_steps") else 1),
                         key, value, "a positive int")
                out[key] = value
            elif key == "train_freq":
                freq = (value, "step") if isinstance(value, int) else tuple(value)
                _require(len(freq) == 2 and freq[1] == "step" and isinstance(freq[0], int) and freq[0] >= 1, key,
                         value, 'an int n or (n, "step")')
                out[key] = freq[0]
            elif key == "policy_kwargs":
                for k, v in value.items():
                    if k == "net_arch":
                        _require(isinstance(v, (list, tuple)) and all(isinstance(n, int) and n > 0 for n in v),
                                 "policy_kwargs.net_arch", v, "a list of positive ints")
                        out["net_arch"] = tuple(v)
                    else:
                        _require(k == "activation_fn" and v is nn.ReLU, f"policy_kwargs.{k}", v,
                                 "net_arch (a list of ints) and activation_fn=nn.ReLU")
        return cls(**out)


def _require(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ValueError(f"fused DDPG cannot express {key}={value!r}: allowed is {allowed}")
