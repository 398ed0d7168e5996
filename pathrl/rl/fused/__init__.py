"""The fused backend: PPO, DDPG and SAC with the env, buffer and update in one compiled
``jax.lax.scan`` (:mod:`pathrl.rl.fused.loop`), for the PPS paper's double integrator.

The third backend beside SB3 and sbx (:mod:`pathrl.rl.backends`), for the reproduction's online
runs, where per-step Python overhead, not arithmetic, costs the time. Each algorithm is a module
named after it (:mod:`~pathrl.rl.fused.sac`, :mod:`~pathrl.rl.fused.ddpg`,
:mod:`~pathrl.rl.fused.ppo`) whose frozen dataclass carries the SB2 preset's settings of
:data:`pathrl.rl.agents.PRESETS`, each with its source, and says beside it what differs; PPO and
DDPG also carry the path-following paper's presets (:data:`PRESETS`) and train on its unicycle env
(:class:`pathrl.rl.fused.unicycle_env.UnicycleTask`; :func:`pathrl.rl.fused.path_following.train`).
PPS runs on it too (:mod:`~pathrl.rl.fused.pps`: the fused SAC trained offline on the LQR-RRT's
transitions, then fine-tuned by the loop; ``run_pps(..., backend="fused")``).
JAX runs on one intra-op thread (:func:`pathrl.rl.backends.jax_single_thread`), set before it is
first imported here.
"""

import importlib

from pathrl.rl.backends import jax_single_thread

jax_single_thread()

#: Where each algorithm's dataclass lives.
ALGORITHMS = {"sac": ("pathrl.rl.fused.sac", "SAC"), "ddpg": ("pathrl.rl.fused.ddpg", "DDPG"),
              "ppo": ("pathrl.rl.fused.ppo", "PPO")}


#: The presets of :data:`pathrl.rl.agents.PRESETS` each algorithm carries: the PPS paper's "sb2"
#: (the dataclasses' defaults); for PPO and DDPG also the path-following paper's "spinning_up"
#: (:class:`~pathrl.rl.fused.ppo.SpinningUpPPO`, DDPG's ``start_steps``) and "path_following"
#: (SB3's defaults with the paper's networks).
PRESETS = {"sac": ("sb2",), "ddpg": ("sb2", "spinning_up", "path_following"),
           "ppo": ("sb2", "spinning_up", "path_following")}


def make(algo: str, preset: str = "sb2", exploring_starts: bool = False, timeout_as_terminal: bool = False,
         obs_clip: float | None = None, env=None, **overrides):
    """The fused ``algo`` at ``preset``'s settings, with ``overrides`` of constructor arguments merged
    as :func:`pathrl.rl.agents.make_agent` merges them (``policy_kwargs`` into the preset's).

    The presets carried are :data:`PRESETS`; each ``from_preset`` refuses, with a ValueError naming
    it, any setting it cannot express. ``env`` is the env the algorithm trains on (default: the
    double integrator, with ``exploring_starts``, a bool or :data:`pathrl.rl.fused.env.ES_AT_REST`; e.g. a
    :class:`~pathrl.rl.fused.unicycle_env.UnicycleTask`). ``obs_clip`` is SB2's DDPG observation
    clip (DDPG only)."""
    from pathrl.rl.agents import preset_kwargs, with_overrides
    from pathrl.rl.fused import env as fenv

    if algo not in ALGORITHMS:
        raise ValueError(f"algo must be one of {sorted(ALGORITHMS)} on the fused backend, got {algo!r}")
    if preset not in PRESETS[algo]:
        only = "the PPS paper's preset 'sb2' only" if PRESETS[algo] == ("sb2",) else f"the presets {PRESETS[algo]}"
        raise ValueError(f"the fused backend runs {algo} at {only}, got preset={preset!r}: use backend 'sb3' or 'sbx'")
    if env is not None:
        if algo == "sac":
            raise ValueError("fused SAC runs on the double integrator only (env=None)")
        extra_env = {"env": env}
    else:
        extra_env = {}
    module, name = ALGORITHMS[algo]
    cls = getattr(importlib.import_module(module), name)
    extra = {}
    if obs_clip is not None:
        if algo != "ddpg":
            raise ValueError(f"obs_clip is SB2's DDPG setting, got algo={algo!r}")
        extra["obs_clip"] = float(obs_clip)
    kwargs = with_overrides(preset_kwargs(algo, preset), overrides)
    return cls.from_preset(kwargs, exploring_starts=fenv.check_exploring_starts(exploring_starts),
                           timeout_as_terminal=bool(timeout_as_terminal), **extra, **extra_env)
