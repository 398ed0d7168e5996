"""SB3 agents (PPO, DDPG, SAC) with the settings of the two papers, on one torch thread.

``make_agent(algo, env, preset="sb2", seed=0, backend="sb3", **overrides)`` builds an SB3 model
on the CPU, or its sbx (JAX) twin with the same settings (``backend="sbx"``), or the faster of the
two installed for ``algo`` (``backend=None``, :func:`pathrl.rl.backends.default_backend`; what the
experiments use, e.g. :func:`pathrl.experiments.exploration.run_online`). Called directly it keeps
SB3 by default, because the notebooks and :mod:`pathrl.experiments.pps_trace` read its torch
networks to teach an update. The presets are SB3 constructor arguments, written once;
:func:`pathrl.rl.backends.sbx_kwargs` maps them to sbx and :data:`pathrl.rl.backends.SBX_DIFFERENCES`
lists what sbx cannot express.
The presets (see :data:`PRESETS`):

``"sb2"``
    The Stable Baselines (v2) defaults, which the PPS paper used ("using the implementation in
    [2]", Section 3 of Hollenstein et al.). Each value cites its line in Stable Baselines 2.10:
    ``stable_baselines/ppo2/ppo2.py`` (``PPO2.__init__``), ``stable_baselines/sac/sac.py``
    (``SAC.__init__``), ``stable_baselines/ddpg/ddpg.py`` (``DDPG.__init__``) and the policies in
    ``stable_baselines/common/policies.py``, ``sac/policies.py``, ``ddpg/policies.py``
    (``FeedForwardPolicy``: ``layers=[64, 64]`` when none are given).
``"sb3"``
    SB3's own defaults (``[64, 64]`` tanh for PPO, ``[256, 256]`` ReLU for SAC, ``[400, 300]``
    ReLU for DDPG), for the speed benchmark and for comparison.
``"path_following"``
    Section IV.A of the path-following paper: "an MLP network with 2 hidden layers of 64 units
    each, with ReLU activations in between and tanh activation in the output". SAC's and DDPG's
    SB3 actors end in tanh already (SAC: a tanh-squashed Gaussian; DDPG: ``nn.Tanh`` after the
    last layer). SB3's PPO has a Gaussian head whose samples SB3 clips to the ``Box(-1, 1)``
    action space; that clip is how the bounded output is realised for PPO (SB3 allows
    ``squash_output=True`` only together with gSDE, which would change the exploration too).
    The other hyperparameters stay at SB3's defaults.
``"spinning_up"``
    The defaults of OpenAI Spinning Up, which the path-following paper ran (Section IV.A), read
    from ``openai/spinningup`` at commit 038665d: ``spinup/algos/pytorch/ppo/ppo.py`` (``ppo()``,
    lines 88-91), ``ppo/core.py`` (``MLPActorCritic``), ``ddpg/ddpg.py`` (``ddpg()``, lines 44-48)
    and ``ddpg/core.py``. Each value cites its line; where SB3 has no such setting,
    :mod:`pathrl.rl.spinning_up` supplies it (PPO's update with two optimisers and a KL stop,
    DDPG's ``start_steps``), and what stays different is written beside the value. The networks
    are Spinning Up's defaults ((64, 64) tanh for PPO, (256, 256) ReLU for DDPG); the paper
    replaced them with (64, 64) ReLU (Section IV.A), which the experiments pass as an override.
    Spinning Up's epoch is ``steps_per_epoch=4000`` env steps (both algorithms' default): the
    experiments' epoch, and PPO's rollout.

Where SB3 cannot express SB2 exactly, the difference is written beside the value:
- SB2's SAC learned a state-value network V beside the two Q networks (SAC v1); SB3 uses target
  Q networks instead (SAC v2). Same sizes, same learning rate. The fused backend runs SB2's
  (``pathrl.rl.fused.sac.SAC(algorithm="sb2")``; ``run_online(..., sac_algorithm="sb2")``, the
  ``sac_sb2_fused`` ablation).
- SB2 stored a time-limit end as ``done=True`` (a terminal state); SB3 stores it as a truncation
  and bootstraps through it (``infos["TimeLimit.truncated"]``), which is the correct target for
  this never-terminating env. We keep SB3's handling.
- SB2's DDPG critic fed the action in after its first hidden layer; SB3's at the input.
- SB2's DDPG had separate actor and critic learning rates (1e-4, 1e-3); SB3 has one, so
  :class:`SB2DDPG` sets each optimiser's rate itself.

DDPG exploration noise: SB2's default was ``action_noise=None, param_noise=None``: no noise at
all, the agent explores only through its changing deterministic policy. DESIGN.md asks that the
choice be written down. We keep SB2's default in the ``"sb2"`` preset (and SB3's, also none, in
``"sb3"``) because it is what the paper ran, and because it is the only setting that reproduces the
paper's finding that "DDPG achieves higher rewards without exploring starts" (Section 3). Measured
with SB2 settings, seed 0, 1e5 steps, no exploring starts: without noise, coverage 22.7% and a score
of 101.6, every evaluation episode at G2; with Gaussian noise of sigma 0.1, coverage 7.4% and 74.1,
every episode at G1. ``"path_following"`` uses Gaussian
noise of :data:`DDPG_NOISE_SIGMA` = 0.1, Spinning Up's ``act_noise`` default, the implementation
that paper used. Pass ``action_noise=gaussian_noise(sigma, 1)`` to add noise to any preset.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import torch.nn as nn
from stable_baselines3 import DDPG, PPO, SAC
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from pathrl._checks import check_int, check_real
from pathrl.config import single_thread
from pathrl.rl.spinning_up import SpinningUpPPO, with_start_steps

ALGOS = {"ppo": PPO, "ddpg": DDPG, "sac": SAC}

#: Standard deviation of DDPG's Gaussian action noise, in the policy's [-1, 1] scale.
DDPG_NOISE_SIGMA = 0.1


class SB2DDPG(DDPG):
    """SB3's DDPG with separate actor and critic learning rates, as SB2's DDPG had.

    ``actor_lr`` and ``critic_lr`` are constants; SB3's single ``learning_rate`` is set to the
    critic's so its logger shows that one.
    """

    def __init__(self, *args, actor_lr: float = 1e-4, critic_lr: float = 1e-3, **kwargs):
        self.actor_lr = check_real("actor_lr", actor_lr, low=0.0, low_open=True)
        self.critic_lr = check_real("critic_lr", critic_lr, low=0.0, low_open=True)
        kwargs["learning_rate"] = self.critic_lr
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers) -> None:
        self.logger.record("train/learning_rate", self.critic_lr)
        for param_group in self.actor.optimizer.param_groups:
            param_group["lr"] = self.actor_lr
        for param_group in self.critic.optimizer.param_groups:
            param_group["lr"] = self.critic_lr


class TimeoutAsTerminal(gym.Wrapper):
    """Report a time-limit end as a termination, as Stable Baselines 2 saw it.

    SB2 (and the gym of its day) had one ``done`` flag: its replay buffers and its PPO2 advantage
    estimate treated the end of a 100-step episode as a terminal state, with no bootstrap. SB3
    bootstraps through truncations. Wrap the training env in this to get SB2's targets.
    """

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, bool(terminated or truncated), bool(truncated), info


#: Spinning Up's epoch (``steps_per_epoch=4000`` in ``ppo.py`` line 89 and ``ddpg.py`` line 45).
SPINNING_UP_EPOCH = 4000

class ClippedObservation(BaseFeaturesExtractor):
    """The observation clipped to ``[low, high]`` inside the networks, as Stable Baselines 2's DDPG
    did: ``observation_range=(-5., 5.)`` and ``normalize_observations=False`` by default
    (``stable_baselines/ddpg/ddpg.py``, ``DDPG.__init__``, lines 201-202 at commit 259f278), and
    ``tf.clip_by_value(normalize(obs, obs_rms), *observation_range)`` for the actor, the critic and
    their targets (lines 356-359), where ``normalize`` returns the observation unchanged when
    ``obs_rms`` is None (lines 24-35). So SB2's DDPG saw the raw position clipped to ±5: it could
    not tell x = 5 from G2 at x = 6. The replay buffer keeps the raw observations (line 919), as
    SB3's does. Pass it as ``policy_kwargs=dict(features_extractor_class=ClippedObservation)``."""

    def __init__(self, observation_space: gym.spaces.Box, low: float = -5.0, high: float = 5.0):
        super().__init__(observation_space, features_dim=int(np.prod(observation_space.shape)))
        self.low, self.high = check_real("low", low), check_real("high", high)
        if not self.low < self.high:
            raise ValueError(f"low must be < high, got low={low}, high={high}")

    def forward(self, observations):
        import torch as th

        return th.clamp(th.flatten(observations, start_dim=1), self.low, self.high)


#: ``PRESETS[preset][algo]`` are the keyword arguments of the SB3 constructor. The pseudo-keys
#: ``noise_sigma`` (DDPG's Gaussian action noise) and ``cls`` (a subclass to use) are consumed by
#: :func:`make_agent`; ``start_steps`` makes the class :func:`with_start_steps` of it.
PRESETS: dict[str, dict[str, dict]] = {
    "sb2": {
        "ppo": dict(
            gamma=0.99,  # ppo2.py: gamma=0.99
            n_steps=128,  # ppo2.py: n_steps=128 (one env, so 128 steps per update)
            batch_size=32,  # ppo2.py: nminibatches=4 -> 128 / 4 = 32 samples per minibatch
            n_epochs=4,  # ppo2.py: noptepochs=4
            learning_rate=2.5e-4,  # ppo2.py: learning_rate=2.5e-4
            ent_coef=0.01,  # ppo2.py: ent_coef=0.01 (SB3 default 0.0)
            vf_coef=0.5,  # ppo2.py: vf_coef=0.5
            max_grad_norm=0.5,  # ppo2.py: max_grad_norm=0.5
            gae_lambda=0.95,  # ppo2.py: lam=0.95
            clip_range=0.2,  # ppo2.py: cliprange=0.2
            # ppo2.py: cliprange_vf=None, documented as "then `cliprange` (that is used for the
            # policy) will be used": SB2 clipped the value function with 0.2 too.
            clip_range_vf=0.2,
            normalize_advantage=True,  # ppo2.py normalises advantages per minibatch
            # common/policies.py MlpPolicy -> FeedForwardPolicy: layers=[64, 64],
            # net_arch=[dict(vf=layers, pi=layers)], act_fun=tf.tanh, orthogonal init,
            # state-independent log-std initialised at 0 (DiagGaussian).
            policy_kwargs=dict(
                net_arch=dict(pi=[64, 64], vf=[64, 64]),
                activation_fn=nn.Tanh,
                ortho_init=True,
                log_std_init=0.0,
            ),
        ),
        "sac": dict(
            gamma=0.99,  # sac.py: gamma=0.99
            learning_rate=3e-4,  # sac.py: learning_rate=3e-4 (policy, Q, V and entropy alike)
            buffer_size=50_000,  # sac.py: buffer_size=50000
            learning_starts=100,  # sac.py: learning_starts=100 (uniform random actions before)
            train_freq=1,  # sac.py: train_freq=1
            gradient_steps=1,  # sac.py: gradient_steps=1
            batch_size=64,  # sac.py: batch_size=64
            tau=0.005,  # sac.py: tau=0.005
            ent_coef="auto",  # sac.py: ent_coef='auto' (initial value 1.0, as SB3's "auto")
            target_entropy="auto",  # sac.py: target_entropy='auto' (= -dim(A))
            target_update_interval=1,  # sac.py: target_update_interval=1
            # sac/policies.py FeedForwardPolicy: layers=[64, 64], act_fun=tf.nn.relu, shared by
            # the actor and the critics.
            policy_kwargs=dict(net_arch=[64, 64], activation_fn=nn.ReLU),
        ),
        "ddpg": dict(
            cls=SB2DDPG,
            gamma=0.99,  # ddpg.py: gamma=0.99
            actor_lr=1e-4,  # ddpg.py: actor_lr=1e-4
            critic_lr=1e-3,  # ddpg.py: critic_lr=1e-3
            buffer_size=50_000,  # ddpg.py: memory_limit=50000
            batch_size=128,  # ddpg.py: batch_size=128
            tau=0.001,  # ddpg.py: tau=0.001
            # ddpg.py: nb_rollout_steps=100 env steps, then nb_train_steps=50 gradient steps.
            train_freq=(100, "step"),
            gradient_steps=50,
            # SB2's DDPG acted with its policy from the first step (no random warm-up) and
            # trained once the memory could sample; SB3 samples with replacement, so 0 is closest.
            learning_starts=0,
            # ddpg/policies.py FeedForwardPolicy: layers=[64, 64], act_fun=tf.nn.relu, tanh output.
            policy_kwargs=dict(net_arch=[64, 64], activation_fn=nn.ReLU),
            # ddpg.py: action_noise=None, param_noise=None: no exploration noise (module docstring).
        ),
    },
    "spinning_up": {
        "ppo": dict(
            cls=SpinningUpPPO,
            n_steps=SPINNING_UP_EPOCH,  # ppo.py l.89 steps_per_epoch=4000: one rollout per epoch (one env)
            batch_size=SPINNING_UP_EPOCH,  # l.254-284: every step uses the whole epoch (no minibatches)
            gamma=0.99,  # l.89 gamma=0.99
            clip_range=0.2,  # l.89 clip_ratio=0.2
            pi_lr=3e-4,  # l.89 pi_lr=3e-4 (own Adam, l.251; SB3 PPO has one lr for pi and v)
            vf_lr=1e-3,  # l.90 vf_lr=1e-3 (own Adam, l.252)
            train_pi_iters=80,  # l.90 train_pi_iters=80 (full-batch steps; SB3 would do minibatch epochs)
            train_v_iters=80,  # l.90 train_v_iters=80 (not cut by the KL stop; SB3 stops pi and v together)
            gae_lambda=0.97,  # l.90 lam=0.97 (advantages, l.64; value targets are rewards-to-go, l.67)
            target_kl=0.01,  # l.91 target_kl=0.01, stop when KL > 1.5 target_kl (l.269), KL = mean(logp_old - logp) (l.237)
            normalize_advantage=True,  # l.80: over the whole epoch (SB3's per minibatch; one batch here)
            ent_coef=0.0,  # no entropy bonus in loss_pi (l.234)
            clip_range_vf=None,  # the value loss is a plain MSE (l.248)
            # max_grad_norm: no clipping in Spinning Up; SpinningUpPPO.train never clips.
            # max_ep_len=1000 (l.90) is the env's limit here (400 steps, the env's own argument).
            policy_kwargs=dict(
                net_arch=dict(pi=[64, 64], vf=[64, 64]),  # core.py l.112 hidden_sizes=(64,64), separate pi and v
                activation_fn=nn.Tanh,  # core.py l.112 activation=nn.Tanh (mlp output: identity)
                log_std_init=-0.5,  # core.py l.84 log_std = -0.5, state-independent
                ortho_init=False,  # core.py: PyTorch's default nn.Linear init, no orthogonal init
            ),
        ),
        "ddpg": dict(
            start_steps=10_000,  # ddpg.py l.46 start_steps=10000 uniform random actions (l.252-255)
            learning_starts=1000,  # l.47 update_after=1000 (SB3's first update comes after 1050 steps, at a rollout's end)
            train_freq=(50, "step"),  # l.47 update_every=50 ...
            gradient_steps=50,  # ... then 50 gradient steps (l.280-282)
            batch_size=100,  # l.46 batch_size=100
            tau=0.005,  # l.46 polyak=0.995: targ <- 0.995 targ + 0.005 p (l.223-224)
            gamma=0.99,  # l.45 gamma=0.99
            learning_rate=1e-3,  # l.46 pi_lr=1e-3 and q_lr=1e-3: one value, as SB3 has
            buffer_size=1_000_000,  # l.45 replay_size=int(1e6)
            noise_sigma=0.1,  # l.47 act_noise=0.1: a + 0.1 N(0, 1), clipped to the action limit (l.228-229)
            # time limits are not terminal (l.265); SB3's replay buffer handles truncation the same way.
            # ddpg/core.py l.47-48 hidden_sizes=(256,256), activation=nn.ReLU; actor ends in tanh (l.28),
            # critic takes [obs, act] at its input (l.42), as SB3's.
            policy_kwargs=dict(net_arch=[256, 256], activation_fn=nn.ReLU),
        ),
        "sac": dict(),  # not a preset of the paper (SAC is not one of its algorithms): SB3's defaults
    },
    "sb3": {
        "ppo": dict(),
        "sac": dict(),
        "ddpg": dict(),
    },
    "path_following": {
        "ppo": dict(policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)),
        "sac": dict(policy_kwargs=dict(net_arch=[64, 64], activation_fn=nn.ReLU)),
        "ddpg": dict(
            policy_kwargs=dict(net_arch=[64, 64], activation_fn=nn.ReLU), noise_sigma=DDPG_NOISE_SIGMA
        ),
    },
}


def preset_kwargs(algo: str, preset: str = "sb2") -> dict:
    """A deep copy of ``PRESETS[preset][algo]``, with clear errors for unknown names."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {sorted(ALGOS)}, got {algo!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    return copy.deepcopy(PRESETS[preset][algo])


def with_overrides(kwargs: dict, overrides: dict) -> dict:
    """A preset's constructor arguments with ``overrides`` replacing single ones; ``policy_kwargs``
    given there are merged into the preset's, not swapped for them."""
    out = dict(kwargs)
    overrides = dict(overrides)
    if "policy_kwargs" in overrides:
        out["policy_kwargs"] = {**out.get("policy_kwargs", {}), **(overrides.pop("policy_kwargs") or {})}
    out.update(overrides)
    return out


def gaussian_noise(sigma: float, action_dim: int) -> NormalActionNoise:
    """Zero-mean Gaussian action noise of standard deviation ``sigma`` per action dimension."""
    sigma = check_real("sigma", sigma, low=0.0, low_open=True)
    action_dim = check_int("action_dim", action_dim, low=1)
    return NormalActionNoise(mean=np.zeros(action_dim), sigma=sigma * np.ones(action_dim))


def make_agent(algo: str, env, preset: str = "sb2", seed: int = 0, backend: str | None = "sb3",
               obs_clip: float | None = None, init: str | None = None, **overrides):
    """An SB3 ``algo`` ("ppo", "ddpg" or "sac") on ``env`` with the ``preset``'s settings.

    ``overrides`` replace single constructor arguments; ``policy_kwargs`` given here are merged
    into the preset's. For DDPG, ``action_noise`` overrides the preset's Gaussian noise
    (``None`` switches it off, as in SB2). The model runs on the CPU, with ``verbose=0``, on one
    torch thread (:func:`pathrl.config.single_thread`).

    ``backend`` is ``"sb3"`` (torch, the default), ``"sbx"`` (JAX, one thread; the same settings
    through :func:`~pathrl.rl.backends.sbx_kwargs`) or None: the faster one installed for ``algo``
    (:func:`~pathrl.rl.backends.default_backend`). :func:`~pathrl.rl.backends.backend_of` tells
    which a model runs on. ``obs_clip`` clips the observation the networks see to ±``obs_clip``, as
    SB2's DDPG did: :class:`ClippedObservation` on SB3, the replay buffer's samples and ``predict``
    on sbx (:mod:`pathrl.rl.observation_clip`); the buffer keeps the raw observations. ``init="sb2"``
    initialises the torch layers as SB2's ``tf.layers.dense`` did (:mod:`pathrl.rl.initialisation`;
    SB3 only; for DDPG SB2's hidden-layer init only, not its output init or critic); None keeps the
    backend's own.
    """
    from pathrl.rl.backends import check_backend, sbx_kwargs
    from pathrl.rl.initialisation import apply_init, check_init
    from pathrl.rl.observation_clip import clip_predictions, sbx_clip_kwargs

    single_thread()
    kwargs = preset_kwargs(algo, preset)
    seed = check_int("seed", seed, low=0)
    backend = check_backend(backend, algo)
    check_init(init, backend)  # a bad init fails before the model is built
    cls = kwargs.pop("cls", ALGOS[algo])
    if backend == "sbx":
        cls = _sbx_class(algo, cls, preset)
    if "start_steps" in kwargs:
        cls = with_start_steps(cls)
    sigma = kwargs.pop("noise_sigma", None)
    if algo == "ddpg" and "action_noise" not in overrides and sigma is not None:
        action_dim = int(np.prod(_action_space(env).shape))
        kwargs["action_noise"] = gaussian_noise(sigma, action_dim)
    kwargs = with_overrides(kwargs, overrides)
    kwargs.setdefault("verbose", 0)
    if obs_clip is not None:
        bound = check_real("obs_clip", obs_clip, low=0.0, low_open=True)
        if backend == "sbx":
            if algo == "ppo":
                raise ValueError("obs_clip is SB2's DDPG setting: on backend 'sbx' it is for off-policy algos, got ppo")
            kwargs.update(sbx_clip_kwargs(-bound, bound))
        else:
            kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), "features_extractor_class": ClippedObservation,
                                       "features_extractor_kwargs": dict(low=-bound, high=bound)}
    if backend == "sbx":
        model = cls("MlpPolicy", env, seed=seed, **sbx_kwargs(algo, kwargs))
        return model if obs_clip is None else clip_predictions(model, -bound, bound)
    kwargs.setdefault("device", "cpu")
    return apply_init(cls("MlpPolicy", env, seed=seed, **kwargs), init, backend)


def _sbx_class(algo: str, cls: type, preset: str) -> type:
    """sbx's twin of a preset's SB3 class: the plain algorithm, or for :class:`SB2DDPG` sbx's DDPG
    (which has an actor and a critic learning rate of its own). A torch subclass with its own
    update (``SpinningUpPPO``) has no twin: a ValueError says to use SB3."""
    from pathrl.rl.backends import algo_class

    if not _has_sbx_twin(algo, cls):
        raise ValueError(f"preset {preset!r} runs {algo} as {cls.__name__}, a torch update with no sbx twin: "
                         "use backend='sb3'")
    return algo_class(algo, "sbx")


def _has_sbx_twin(algo: str, cls: type) -> bool:
    return cls in (ALGOS[algo], SB2DDPG)


def has_sbx_twin(algo: str, preset: str) -> bool:
    """Can ``preset``'s ``algo`` run on sbx? Not where the preset's class is a torch update of
    ours (``SpinningUpPPO``); :func:`make_agent` refuses ``backend="sbx"`` there."""
    return _has_sbx_twin(algo, preset_kwargs(algo, preset).get("cls", ALGOS[algo]))


def _action_space(env):
    if isinstance(env, str):
        import gymnasium as gym

        import pathrl  # noqa: F401  (registers the pathrl envs)

        return gym.make(env).action_space
    return env.action_space
