"""One training run of the path-following paper's PPO or DDPG on the fused backend.

:func:`train` is what :func:`pathrl.experiments.path_following.train_run` does with SB3's
``model.learn``, compiled: the unicycle env of Section II.B
(:class:`~pathrl.rl.fused.unicycle_env.UnicycleTask`, the same env as
:class:`~pathrl.envs.unicycle.UnicyclePathEnv`, from the same keyword arguments), the warm-up path
for the first ``warmup_steps`` env steps and random polylines after them (as
:class:`~pathrl.rl.curriculum.PathCurriculum`), and the algorithm at a preset of
:data:`pathrl.rl.agents.PRESETS` (:data:`pathrl.rl.fused.PRESETS`: "spinning_up", which the
committed results ran, or "path_following", SB3's defaults). It returns the trained policy's
parameters, a ``predict`` for :func:`pathrl.analysis.path_metrics.evaluate`, and each finished
training episode's return and length.

Differences from the SB3 run (beside those of the algorithms, :mod:`pathrl.rl.fused.ppo` and
:mod:`pathrl.rl.fused.ddpg`, and of the env, :mod:`pathrl.rl.fused.unicycle_env`):

- paths come from tables drawn once (``n_paths`` random polylines from
  ``numpy.random.default_rng(paths_seed)``), where the numpy env draws a new polyline at each
  reset; the start poses from JAX's keys;
- a run stops at ``steps``: SB3's PPO completes its last rollout (and trains on it), and a DDPG
  run here does not train after its last step (:mod:`pathrl.rl.fused.loop`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pathrl.rl import fused
from pathrl.rl.fused import unicycle_env as fu
from pathrl.rl.fused.loop import run


class Policy:
    """SB3's ``predict`` (deterministic) over a fused algorithm's trained carry: the action mean
    (PPO) or the actor's output (DDPG), clipped to the action space as SB3's ``predict`` clips."""

    def __init__(self, algo, carry):
        import jax

        self._act = jax.jit(lambda obs: algo.act(carry, obs))

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        import jax.numpy as jnp

        if not deterministic:
            raise ValueError("the fused policy predicts deterministic actions only")
        action = np.asarray(self._act(jnp.asarray(obs, jnp.float32)), dtype=np.float32)
        return np.clip(action, -1.0, 1.0), None


def make_task(env_kwargs: dict | None = None, warmup_steps: int = 0, warmup_path="line", n_paths: int = 1000,
              paths_seed: int = 0) -> fu.UnicycleTask:
    """The env of a run: ``UnicyclePathEnv(**env_kwargs)``'s settings
    (:func:`~pathrl.rl.fused.unicycle_env.make_params`), ``n_paths`` random polylines and, with
    ``warmup_steps`` > 0, ``warmup_path``'s paths (drawn as many times; a fixed path repeats) for
    the warm-up, both tables padded to the same vertices."""
    params = fu.make_params(**dict(env_kwargs or {}))
    table = fu.path_table("random", n_paths, seed=paths_seed)
    if warmup_steps <= 0:
        return fu.UnicycleTask(params, table)
    warm = fu.path_table(warmup_path, n_paths, seed=paths_seed)
    most = max(table.points.shape[1], warm.points.shape[1])
    if table.points.shape[1] < most:
        table = fu.path_table("random", n_paths, seed=paths_seed, max_vertices=most)
    if warm.points.shape[1] < most:
        warm = fu.path_table(warmup_path, n_paths, seed=paths_seed, max_vertices=most)
    return fu.UnicycleTask(params, table, warm, int(warmup_steps))


def train(algo: str, preset: str = "spinning_up", env_kwargs: dict | None = None, seed: int = 0,
          steps: int = 40_000, warmup_steps: int = 0, warmup_path="line", n_paths: int = 1000,
          paths_seed: int | None = None, timeout_as_terminal: bool = False, chunk_steps: int | None = None,
          on_chunk=None, progress: bool = False, **overrides) -> dict:
    """Train fused ``algo`` ("ppo" or "ddpg") at ``preset`` with ``overrides`` of its SB3
    constructor arguments (as :func:`pathrl.rl.agents.make_agent` takes them, ``policy_kwargs``
    merged into the preset's) for ``steps`` env steps from ``seed``, on the env of
    :func:`make_task` (``paths_seed`` defaults to ``seed``).

    ``chunk_steps`` and ``on_chunk(carry, steps_done)`` are :func:`pathrl.rl.fused.loop.run`'s: give
    the epoch length to evaluate after each epoch (``Policy(result["algo"], carry)`` acts as the
    policy then). Returns ``params`` (the policy's parameters as numpy arrays: PPO's ``pi`` layers
    and ``log_std``, DDPG's actor layers), ``policy`` (a :class:`Policy`), ``algo`` (the
    dataclass), ``episode_returns``, ``episode_lengths``, ``episode_ends``, ``stop_iters`` (PPO at
    "spinning_up": the policy step each update stopped at), ``compile_seconds``, ``seconds``,
    ``cpu_seconds`` and the final ``carry``. The same arguments give the same run.
    """
    import jax

    if algo not in ("ppo", "ddpg"):
        raise ValueError(f"algo must be 'ppo' or 'ddpg' on the unicycle env, got {algo!r}")
    steps = int(steps)
    task = make_task(env_kwargs, warmup_steps, warmup_path, n_paths, seed if paths_seed is None else paths_seed)
    model = fused.make(algo, preset, timeout_as_terminal=timeout_as_terminal, env=task, **overrides)
    if algo == "ddpg" and model.buffer_size > steps:  # never overwritten either way: the same run, less memory
        model = dataclasses.replace(model, buffer_size=steps)
    out = run(model, seed, steps, chunk_steps=chunk_steps, on_chunk=on_chunk, progress=progress,
              desc=f"{algo} {preset} (fused)")
    carry = out["carry"]
    out.update(params=jax.tree.map(np.asarray, model.policy_params(carry)), policy=Policy(model, carry), algo=model)
    return out
