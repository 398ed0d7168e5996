"""Two backends for the same agents: Stable-Baselines3 (torch) and sbx (JAX).

sbx is Stable-Baselines3's JAX twin, by the same maintainers, with the same API (``learn``,
``predict``, SB3's replay buffer, callbacks and action noise). On the small networks of the papers
its jit-compiled updates cost a fraction of torch's per-call overhead (``benchmarks/backends.py``).
It is an optional extra, ``pip install -e ".[fast]"`` (README); without it every agent runs on SB3.

- :data:`FASTEST`: the faster backend per algorithm, as ``benchmarks/backends.py`` measured it;
  :func:`default_backend` picks it when it is installed, else SB3.
- :func:`check_backend`: a backend name, checked (ValueError for an unknown or uninstalled one).
- :func:`algo_class`: the class of an algorithm on a backend.
- :func:`sbx_kwargs`: an SB3 preset's constructor arguments in sbx's terms. Where sbx cannot
  express a setting, :data:`SBX_DIFFERENCES` says so, as :mod:`pathrl.rl.agents` does for SB2.
- :func:`jax_single_thread`: JAX (XLA) on one intra-op thread, set before JAX is first imported.
- :func:`backend_of`: which backend made a model.
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
import warnings

BACKENDS = ("sb3", "sbx")
#: The third backend, for the PPS paper's runs (:mod:`pathrl.rl.fused`): PPO, DDPG and SAC with the
#: double integrator, the buffer and the update compiled into one ``lax.scan``, and PPS's SAC trained
#: offline on the tree and fine-tuned (:mod:`pathrl.rl.fused.pps`). It is not an SB3-API agent (no
#: ``learn``/``predict``), so :func:`pathrl.rl.agents.make_agent` does not take it;
#: :func:`pathrl.experiments.exploration.run_online` and ``run_pps(backend="fused")`` do. PPS jobs
#: never take it by default (:func:`pathrl.experiments.exploration.make_jobs`).
FUSED = "fused"
ONLINE_BACKENDS = (*BACKENDS, FUSED)

#: The faster backend per algorithm at the PPS paper's (SB2) settings, from
#: ``python benchmarks/backends.py`` on the course machine (2 cores, one thread each; ms per env
#: step, SB3 / sbx): SAC 6.8 / 2.0, DDPG 2.5 / 0.4, PPO 0.8 / 1.0 (PPO's update is a small part of
#: its step; sbx's per-step policy call costs more than torch's). The report lists the rerun.
#: DDPG defaults to SB3 all the same: at the SB2 settings (no action noise) sbx's DDPG never leaves
#: the start state (0, 0) of the double integrator, because flax initialises the biases to zero, so
#: its ReLU actor outputs exactly 0 there and gets no gradient (``results/exploration/backends.md``:
#: 3 of 3 sbx runs at coverage 0.005%, against 13.6% on SB3, whose torch layers start with non-zero
#: biases). The science, not the speed, decides.
FASTEST = {"sac": "sbx", "ddpg": "sb3", "ppo": "sb3"}

#: The online algorithms that the exploration experiment runs on :data:`FUSED` by default (when JAX
#: and optax are installed; runs of 10^4 steps or more). The evidence, ``results/exploration/backends.md``:
#: each update matches SB3's to 2e-6 from the same weights and batches (``tests/test_fused_*.py``), and
#: 11 fused runs a method against the first reproduction's 11 SB3 runs differ in neither mean coverage
#: nor median score (every 95% interval includes 0), ending at the same goals; 10-100x faster per env step.
#: No run is too short for it (unlike :data:`SBX_MIN_STEPS`): it compiles one program per run (5-10
#: CPU-seconds, about 1 from JAX's persistent cache), and the quick reproduction took 73.9 s with its
#: online runs on SB3, 54.5 s fused with a cold cache and 35.9 s warm, one after the other under the
#: same load (`--quick`, `--jobs 1`).
FUSED_DEFAULT: tuple[str, ...] = ("ppo", "ddpg", "sac")

#: What sbx 0.28 cannot express of SB3's settings, per algorithm (the SB2 notes of
#: :mod:`pathrl.rl.agents` hold on both backends). Settings not listed map one to one.
SBX_DIFFERENCES = {
    "all": [
        "weight initialisation: flax's Dense layers start from LeCun-normal weights and zero biases, "
        "torch's Linear from Kaiming-uniform weights and biases (same seeds give other networks)",
    ],
    "ppo": [
        "clip_range_vf: sbx 0.28 accepts it but never clips the value function (ppo.py: the clip is "
        "commented out), so SB2's value clip of 0.2 is not applied",
        "ortho_init: sbx initialises only the policy's output layer orthogonally (scale 0.01); SB3 also "
        "the hidden layers (gain sqrt 2) and the value head (gain 1)",
        "max_grad_norm: sbx clips the policy's and the value net's gradients separately (two "
        "optimisers); SB3 clips their joint norm (one optimiser)",
    ],
    "sac": [
        "target_update_interval: sbx always updates the target critics after every gradient step; "
        "only 1 (SB2's and SB3's default) can be expressed",
    ],
    "spinning_up": [
        "PPO: Spinning Up's update (SpinningUpPPO: two optimisers, full-batch steps, a KL stop) is torch "
        "code of ours with no sbx twin, so that preset's PPO runs on SB3 only (make_agent says so); "
        "its DDPG (start_steps included) maps one to one",
    ],
    "ddpg": [
        "SB2's two learning rates map one to one: sbx's DDPG has learning_rate (actor) and "
        "qf_learning_rate (critic), so no SB2DDPG subclass is needed",
        "initial biases: flax's Dense layers start at zero bias, torch's nn.Linear at uniform non-zero "
        "ones; without action noise (the SB2 preset) sbx's actor outputs exactly 0 at the state (0, 0) "
        "and its ReLU layers pass no gradient there, so DDPG never leaves the double integrator's start "
        "(FASTEST keeps DDPG on SB3)",
    ],
}


def installed(backend: str) -> bool:
    """True when ``backend``'s package can be imported (``sbx`` needs ``sbx-rl`` and JAX; ``fused``
    JAX and optax)."""
    module = {"sb3": "stable_baselines3", "sbx": "sbx", FUSED: "optax"}.get(backend)
    return module is not None and importlib.util.find_spec(module) is not None


#: Below this many env steps (or PPS gradient steps) SB3 is the faster backend whatever the
#: algorithm: sbx compiles its updates for every new model, 3-30 CPU-seconds measured on the
#: course machine (the first model of a process most, then less with the persistent cache), plus
#: about 10 CPU-seconds to import JAX once; SAC saves about 4.8 ms per env step, so sbx pays off
#: after a few thousand steps. Quick mode's runs (2000 steps) stay on SB3.
SBX_MIN_STEPS = 10_000


def default_backend(algo: str, steps: int | None = None, online: bool = False) -> str:
    """The faster backend for ``algo`` (:data:`FASTEST`) when it is installed, else ``"sb3"``;
    SB3 too for a run of fewer than :data:`SBX_MIN_STEPS` ``steps`` (None: a long run). With
    ``online`` (an online run of the exploration experiment), :data:`FUSED` where
    :data:`FUSED_DEFAULT` has it and it is installed, whatever ``steps``."""
    if algo not in FASTEST:
        raise ValueError(f"algo must be one of {sorted(FASTEST)}, got {algo!r}")
    if online and algo in FUSED_DEFAULT and installed(FUSED):
        return FUSED
    fast = FASTEST[algo]
    if steps is not None and steps < SBX_MIN_STEPS:
        return "sb3"
    return fast if installed(fast) else "sb3"


def check_backend(backend: str | None, algo: str, steps: int | None = None, allowed=BACKENDS) -> str:
    """``backend`` checked against ``allowed`` (:data:`ONLINE_BACKENDS` for the exploration
    experiment's online runs), or :func:`default_backend` of ``algo`` (for a run of ``steps``) when
    it is None."""
    if backend is None:
        return default_backend(algo, steps, online=FUSED in allowed)
    if backend not in allowed:
        raise ValueError(f"backend must be one of {allowed} or None (the fastest installed), got {backend!r}")
    if not installed(backend):
        raise ValueError(
            f"backend {backend!r} is not installed: pip install -e '.[{'fused' if backend == FUSED else 'fast'}]' "
            "(see README), or use backend='sb3'"
        )
    return backend


#: XLA's flags for one intra-op thread on the CPU.
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def jax_single_thread() -> None:
    """Run JAX on the CPU with one intra-op thread, as torch runs (:func:`pathrl.config.single_thread`).

    XLA reads its flags once, when JAX starts, so this must run before ``jax`` is imported; a warning
    says so if JAX was imported already without them. :func:`algo_class` calls it before importing sbx.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        if "jax" in sys.modules:
            warnings.warn("jax was imported before pathrl.rl.backends.jax_single_thread(): it may use "
                          "several threads", stacklevel=2)
        os.environ["XLA_FLAGS"] = (flags + " " + XLA_ONE_THREAD).strip()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    # XLA compiles sbx's updates anew for every model (~10 CPU-s for SAC); a persistent cache on
    # disk (outside the repository) reuses them across models and processes. Results are the same.
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "pathrl", "jax"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")


def algo_class(algo: str, backend: str):
    """The class of ``algo`` ("ppo", "ddpg", "sac") on ``backend`` (checked, not None)."""
    if backend == "sbx":
        jax_single_thread()
        import sbx

        return {"ppo": sbx.PPO, "ddpg": sbx.DDPG, "sac": sbx.SAC}[algo]
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "ddpg": sb3.DDPG, "sac": sb3.SAC}[algo]


#: SB3's defaults where sbx's differ, so that a preset means the same on both backends.
_SB3_DEFAULTS = {
    "ddpg": dict(learning_rate=1e-3, policy_kwargs=dict(net_arch=[400, 300])),  # SB3 ddpg.py, td3/policies.py
    "ppo": dict(policy_kwargs=dict(ortho_init=True)),  # SB3 common/policies.py ActorCriticPolicy
    "sac": dict(),
}


def _flax_activation(fn):
    import flax.linen as fnn
    import torch.nn as nn

    table = {nn.ReLU: fnn.relu, nn.Tanh: fnn.tanh, nn.ELU: fnn.elu, nn.LeakyReLU: fnn.leaky_relu}
    if fn in table:
        return table[fn]
    if callable(fn) and getattr(fn, "__module__", "").startswith(("jax", "flax")):
        return fn
    raise ValueError(f"activation_fn {fn!r} has no flax counterpart; use one of {sorted(c.__name__ for c in table)}")


def sbx_kwargs(algo: str, kwargs: dict) -> dict:
    """SB3 constructor arguments (a preset's, with :func:`~pathrl.rl.agents.make_agent`'s
    pseudo-keys already consumed) turned into sbx's: SB3's defaults where sbx's differ, torch
    activations as flax functions, SB2 DDPG's ``actor_lr``/``critic_lr`` as ``learning_rate`` /
    ``qf_learning_rate``, and the settings sbx cannot express (:data:`SBX_DIFFERENCES`) dropped
    or refused."""
    out = dict(_SB3_DEFAULTS[algo])
    out["policy_kwargs"] = dict(out.get("policy_kwargs", {}))
    for key, value in kwargs.items():
        if key == "policy_kwargs":
            out["policy_kwargs"].update(value or {})
        else:
            out[key] = value
    pk = out["policy_kwargs"]
    if "activation_fn" in pk:
        pk["activation_fn"] = _flax_activation(pk["activation_fn"])
    if algo == "ddpg":
        if "actor_lr" in out or "critic_lr" in out:
            out["learning_rate"] = out.pop("actor_lr", 1e-4)
            out["qf_learning_rate"] = out.pop("critic_lr", 1e-3)
        else:  # SB3's DDPG has one rate for both
            out.setdefault("qf_learning_rate", out["learning_rate"])
    if algo == "ppo":
        out.pop("clip_range_vf", None)  # not applied by sbx 0.28 (SBX_DIFFERENCES)
    if algo == "sac":
        interval = out.pop("target_update_interval", 1)
        if interval != 1:
            raise ValueError(f"target_update_interval must be 1 on backend 'sbx' (sbx updates every step), got {interval}")
    out.pop("device", None)  # sbx runs on the CPU (JAX_PLATFORMS=cpu)
    if not pk:
        del out["policy_kwargs"]
    return out


def backend_of(model) -> str:
    """``"sbx"`` or ``"sb3"``: which backend ``model`` runs on."""
    # the class or one it derives from (e.g. spinning_up's start_steps subclass) is sbx's
    return "sbx" if any(c.__module__.split(".")[0] == "sbx" for c in type(model).__mro__) else "sb3"


#: The hyperparameters :func:`describe` reads off a model, where the algorithm has them.
_HYPERPARAMETERS = ("gamma", "batch_size", "buffer_size", "learning_starts", "tau", "gradient_steps", "n_steps",
                    "n_epochs", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm", "normalize_advantage",
                    "target_entropy", "start_steps", "target_kl")


def _flax_layer_sizes(params) -> tuple[list[int], int]:
    """Output sizes of a flax net's Dense layers in layer order (``Dense_0``, ``Dense_1``, ...), and
    how many copies of the net it holds (sbx's critics are vmapped: a leading axis of ``n_critics``)."""
    import jax

    sizes = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        if getattr(path[-1], "key", None) == "kernel":
            sizes.append((jax.tree_util.keystr(path), int(leaf.shape[-1]), leaf.shape[:-2]))
    sizes.sort(key=lambda t: [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", t[0])])
    return [s for _, s, _ in sizes], (int(sizes[0][2][0]) if sizes and sizes[0][2] else 1)


def describe(model) -> dict:
    """A model's settings in backend-neutral terms, to check that a preset means the same on
    both: its hyperparameters, learning rates, the output sizes of its actor's and one critic's
    layers, the number of critics, and the hidden activation's name."""
    import numpy as np

    out = {"backend": backend_of(model)}
    for key in _HYPERPARAMETERS:
        if hasattr(model, key):
            value = getattr(model, key)
            out[key] = value.item() if isinstance(value, np.generic) else value
    if out["backend"] == "sbx" and hasattr(model, "ent_coef_init"):
        out["ent_coef"] = model.ent_coef_init
    noise = getattr(model, "action_noise", None)
    if noise is not None or hasattr(model, "replay_buffer"):
        out["action_noise_sigma"] = None if noise is None else np.asarray(noise._sigma).tolist()
    if hasattr(model, "train_freq"):
        out["train_freq"] = (model.train_freq.frequency, model.train_freq.unit.value)
    if hasattr(model, "clip_range"):
        clip = model.clip_range
        out["clip_range"] = float(clip(1.0) if callable(clip) else clip)
    lr = model.lr_schedule(1.0)
    if out["backend"] == "sbx":
        policy = model.policy
        out["actor_lr"] = lr
        out["critic_lr"] = getattr(model, "initial_qf_learning_rate", None) or lr
        out["actor"], _ = _flax_layer_sizes(policy.actor_state.params)
        critic = policy.qf_state.params if hasattr(policy, "qf_state") else policy.vf_state.params
        out["critic"], out["n_critics"] = _flax_layer_sizes(critic)
        out["activation"] = policy.activation_fn.__name__
    else:
        import torch.nn as nn

        def sizes(module):
            return [m.out_features for m in module.modules() if isinstance(m, nn.Linear)]

        policy = model.policy
        out["actor_lr"] = getattr(model, "actor_lr", lr)
        out["critic_lr"] = getattr(model, "critic_lr", lr)
        if hasattr(model, "critic"):  # SAC, DDPG
            out["actor"] = sizes(model.actor)
            out["n_critics"] = model.critic.n_critics
            out["critic"] = sizes(model.critic.q_networks[0])
            # hidden activations, read off a critic (the actor may end in tanh)
            acts = {type(m) for m in model.critic.modules() if isinstance(m, (nn.ReLU, nn.Tanh, nn.ELU))}
        else:  # PPO
            out["actor"] = sizes(policy.mlp_extractor.policy_net) + sizes(policy.action_net)
            out["critic"] = sizes(policy.mlp_extractor.value_net) + sizes(policy.value_net)
            out["n_critics"] = 1
            acts = {type(m) for m in policy.mlp_extractor.modules() if isinstance(m, (nn.ReLU, nn.Tanh, nn.ELU))}
        out["activation"] = "/".join(sorted(a.__name__.lower() for a in acts))
    return out


def sac_q_value(model, state=(0.0, 0.0)) -> float:
    """The critic's Q(s, pi(s)) of a SAC ``model`` on either backend: the smallest of its Q heads
    (the value SAC's targets use) at the deterministic action, at ``state``."""
    import numpy as np

    obs = np.asarray([state], dtype=np.float32)
    action, _ = model.predict(obs, deterministic=True)
    a = np.asarray(action, dtype=np.float32).reshape(1, -1)
    if backend_of(model) == "sbx":  # the flax critic: Q values of shape (n_critics, batch, 1)
        qf_state = model.policy.qf_state
        return float(np.min(np.asarray(qf_state.apply_fn(qf_state.params, obs, a))))
    import torch as th

    with th.no_grad():
        q1, q2 = model.critic(th.as_tensor(obs), th.as_tensor(a))
    return float(th.minimum(q1, q2).item())


def sac_entropy_coef(model) -> float:
    """SAC's entropy coefficient alpha (the temperature) on either backend."""
    import numpy as np

    if backend_of(model) == "sbx":
        state = model.ent_coef_state
        return float(np.asarray(state.apply_fn({"params": state.params})))
    return float(np.exp(model.log_ent_coef.detach().numpy()).item())
