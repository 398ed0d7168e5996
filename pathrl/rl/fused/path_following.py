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
training episode's return and length; :func:`episode_records` turns them into
:class:`~pathrl.analysis.path_metrics.EpochRewardRecorder`'s records (Fig. 3's curve), and
``chunk_steps=steps_per_epoch`` with ``on_chunk`` evaluates after each epoch, as
:class:`~pathrl.analysis.path_metrics.EpochEvaluator` does on SB3.

Measured on this machine (2026-12-22, one thread, nice 19 beside other jobs; CPU time, one run
each, the "spinning_up" preset with the paper's 64x64 ReLU networks, ``on_leave="penalty"``):
PPO 0.089 ms an env step past compilation (SB3: 0.69 ms, 7.7x) and about 2.5 s for the first
8000 steps with the compilation; DDPG 0.29 ms an env step while training every step (SB3: 2.6 ms
averaged over 4000 steps of which 1000 do not train, about 3.4 ms a training step, 12x), 7 s for
the first 4000 with the compilation. At the preset's own 256x256 DDPG networks the arithmetic
dominates: 2.5 ms a training step against SB3's 5.0 ms averaged (about 6.5 a training step).
Whole runs, through :func:`pathrl.experiments.path_following.train_run` (``python benchmarks/backends.py
--path-following --rounds 2 --epochs 4``, 2026-12-23, SB3 and fused interleaved beside two other
jobs on 2 cores; CPU seconds of training per 16,000-step run, the compilation included): PPO 28.9 and
34.4 on SB3 against 19.7 and 15.1 fused (1.8x; the 10 s of compilation is most of a short fused run),
DDPG 133.4 and 154.8 against 29.9 and 24.9 (5.3x). A 60,000-step exit-trap job: PPO about 160 CPU-s on
SB3 against 41 fused, DDPG 183 against 69 (one run each, not interleaved).

Differences from the SB3 run (beside those of the algorithms, :mod:`pathrl.rl.fused.ppo` and
:mod:`pathrl.rl.fused.ddpg`, and of the env, :mod:`pathrl.rl.fused.unicycle_env`):

- paths come from tables drawn once (``n_paths`` random polylines from
  ``numpy.random.default_rng(paths_seed)``), where the numpy env draws a new polyline at each
  reset; the start poses from JAX's keys;
- a run stops at ``steps``: SB3's PPO completes its last rollout, past ``steps`` when ``n_steps``
  does not divide it; here the last rollout is cut, and trained on only when full (``finish``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pathrl.rl import fused
from pathrl.rl.fused import unicycle_env as fu
from pathrl.rl.fused.loop import run

_ACT: dict = {}  # algo -> its deterministic action of (policy params, obs), compiled once per algo


def _act(algo):
    if algo not in _ACT:
        import jax

        from pathrl.rl.fused.ppo import PPO

        _ACT[algo] = jax.jit(algo.mean if isinstance(algo, PPO) else algo.pi)
    return _ACT[algo]


class Policy:
    """SB3's ``predict`` (deterministic) over a fused algorithm's trained carry: the action mean
    (PPO) or the actor's output (DDPG), clipped to the action space as SB3's ``predict`` clips.
    Made at each epoch's end it compiles nothing new: the action is compiled once per algorithm."""

    def __init__(self, algo, carry):
        self._fn, self.params = _act(algo), algo.policy_params(carry)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        import jax.numpy as jnp

        if not deterministic:
            raise ValueError("the fused policy predicts deterministic actions only")
        action = np.asarray(self._fn(self.params, jnp.asarray(obs, jnp.float32)), dtype=np.float32)
        return np.clip(action, -1.0, 1.0), None


def episode_records(result: dict) -> list[dict]:
    """The training episodes of a :func:`train` result as
    :class:`pathrl.analysis.path_metrics.EpochRewardRecorder` records them on SB3 (its
    ``episodes``, with the same keys and formulas: ``end_step``, ``ret``, ``length``,
    ``reward_per_step``, ``completion``, ``finished``, ``left_field``, ``spin_fraction``, ``turns``,
    ``wall_fraction``, ``eq9_reward_per_step``: Eq. 9 alone, without the exit penalty and the
    progress term), so that a recorder given them (``recorder.episodes = episode_records(result)``)
    groups them into epochs as it does SB3's."""
    from pathrl.analysis.path_metrics import SPIN_OMEGA, SPIN_STEP
    from pathrl.envs._path_env import EXTRA_REWARD_KEYS

    info = result["infos"]
    w, u = info["omega"].astype(np.float64), info["u"].astype(np.float64)
    spin = (np.abs(w) > SPIN_OMEGA) & (np.abs(u) * 0.1 < SPIN_STEP)  # EpochRewardRecorder._on_step's
    out = []
    for end, length, ret in zip(result["episode_ends"], result["episode_lengths"], result["episode_returns"]):
        a, b, last = end - length, end, end - 1
        extra = sum(float(info[k][a:b].astype(np.float64).sum()) for k in EXTRA_REWARD_KEYS)  # not Eq. 9
        out.append(dict(
            end_step=int(end), ret=float(ret), length=int(length), reward_per_step=float(ret / length),
            completion=float(info["completion"][last]), finished=bool(info["finished"][last]),
            left_field=bool(info["left_field"][last]), spin_fraction=float(spin[a:b].sum() / length),
            turns=float(abs((w[a:b] * 0.1).sum()) / (2 * np.pi)),
            wall_fraction=float(info["at_wall"][a:b].sum() / length),
            eq9_reward_per_step=float((ret - extra) / length)))
    return out


def _updates(carry) -> int:
    return int(carry.n_updates) if hasattr(carry, "n_updates") else int(carry.nets.updates)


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
          on_chunk=None, progress: bool = False, finish: bool = True, **overrides) -> dict:
    """Train fused ``algo`` ("ppo" or "ddpg") at ``preset`` with ``overrides`` of its SB3
    constructor arguments (as :func:`pathrl.rl.agents.make_agent` takes them, ``policy_kwargs``
    merged into the preset's) for ``steps`` env steps from ``seed``, on the env of
    :func:`make_task` (``paths_seed`` defaults to ``seed``).

    ``chunk_steps`` is :func:`pathrl.rl.fused.loop.run`'s; ``on_chunk(policy, steps_done)`` is
    called after each chunk with the :class:`Policy` of that moment: give the epoch length to
    evaluate after each epoch. Returns ``params`` (the policy's parameters as numpy arrays: PPO's ``pi`` layers
    and ``log_std``, DDPG's actor layers), ``policy`` (a :class:`Policy`), ``algo`` (the
    dataclass), ``episode_returns``, ``episode_lengths``, ``episode_ends``, ``stop_iters`` (PPO at
    "spinning_up": the policy step each update stopped at), ``compile_seconds``, ``seconds``,
    ``cpu_seconds`` and the final ``carry``. The same arguments give the same run. With ``finish``
    the training due after the last step is done, as SB3's ``learn`` does it (PPO's update of a full
    last rollout, DDPG's gradient steps at a multiple of ``train_freq``), so that the final policy
    is the one SB3's run ends with; ``on_chunk`` after the last chunk sees it before, as SB3's
    callbacks do.
    """
    import jax

    if algo not in ("ppo", "ddpg"):
        raise ValueError(f"algo must be 'ppo' or 'ddpg' on the unicycle env, got {algo!r}")
    steps = int(steps)
    task = make_task(env_kwargs, warmup_steps, warmup_path, n_paths, seed if paths_seed is None else paths_seed)
    model = fused.make(algo, preset, timeout_as_terminal=timeout_as_terminal, env=task, **overrides)
    if algo == "ddpg" and model.buffer_size > steps:  # never overwritten either way: the same run, less memory
        model = dataclasses.replace(model, buffer_size=steps)
    hook = None if on_chunk is None else (lambda carry, done: on_chunk(Policy(model, carry), done))
    out = run(model, seed, steps, chunk_steps=chunk_steps, on_chunk=hook, progress=progress,
              desc=f"{algo} {preset} (fused)")
    carry = out["carry"]
    if finish:  # SB3's learn trains after its last step when it is due (PPO: a full last rollout)
        before = _updates(carry)
        carry = jax.jit(model.finish)(carry)
        if algo == "ppo" and model.__class__.__name__ == "SpinningUpPPO" and _updates(carry) > before:
            out["stop_iters"] = np.append(out["stop_iters"], np.int16(carry.stop_iter))
        out["carry"] = carry
    out.update(params=jax.tree.map(np.asarray, model.policy_params(carry)), policy=Policy(model, carry), algo=model)
    return out
