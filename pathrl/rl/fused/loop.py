"""The fused training loop: env, buffer and update compiled into one ``jax.lax.scan``.

SB3 and sbx step the env in Python and call the network once per step, which costs milliseconds a
step on the PPS paper's small networks (issue 15: SAC spent 5.5 ms per env step on [64, 64]
networks, about 500 times what the arithmetic needs). Here an algorithm is a frozen dataclass
with three pure functions, and XLA compiles a whole chunk of steps:

- ``init(key) -> carry``: networks, optimiser states, buffer, env state, counters and PRNG key;
- ``step(carry) -> (carry, Transition)``: one env step, in SB3's order *seen from the step's end*:
  first the training that SB3 does at the end of the previous step (when it is due), then the
  action, the env step (:func:`pathrl.rl.fused.env.step`) and the store. A chunk of n steps thus
  ends where SB3 calls its callbacks at the n-th step, before that step's training, so an
  evaluation after a chunk sees the policy that SB3's
  :class:`~pathrl.rl.callbacks.EpisodeEvaluator` sees;
- ``act(carry, obs) -> action``: the deterministic action (evaluation).

:func:`train` runs the chunks on the double integrator, evaluates after the scheduled episodes
(Figure 3's protocol, as :func:`pathrl.analysis.evaluation.evaluate_episode`: :func:`evaluator`),
and returns what :func:`pathrl.experiments.exploration.run_online` records; :func:`train_from` does
the same from a given carry (PPS's fine-tuning, :mod:`pathrl.rl.fused.pps`). :func:`run` runs the chunks on any env
of the algorithm (``algo.env``, e.g. :class:`pathrl.rl.fused.unicycle_env.UnicycleTask`), with
episodes of any length, and returns each finished episode's return, length and end. The same
seed gives the same run.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

import numpy as np


class FusedAlgorithm(Protocol):
    name: str

    def init(self, key): ...

    def step(self, carry): ...

    def act(self, carry, obs): ...


def _chunk_length(steps: int, boundaries) -> int:
    """The longest chunk that divides ``steps`` and ends at every evaluation step (gcd), so one
    compiled chunk serves the whole run."""
    return math.gcd(steps, *boundaries) if boundaries else steps


def evaluator(algo: FusedAlgorithm):
    """``evaluate(carry) -> dict``: one deterministic episode from (0, 0) of ``algo``'s policy at
    ``carry`` (Figure 3's protocol, as :func:`pathrl.analysis.evaluation.evaluate_episode`), compiled
    once: its ``return``, ``final_state`` and ``goal``
    (:func:`~pathrl.analysis.evaluation.goal_reached`). :func:`train` evaluates with it, and so does
    PPS's offline training (:func:`pathrl.rl.fused.pps.train_offline`)."""
    import jax  # one thread: importing pathrl.rl.fused (this package) set XLA's flags

    from pathrl.analysis.evaluation import goal_reached
    from pathrl.rl.fused.env import episode_from_origin

    @jax.jit
    def episode(carry):
        return episode_from_origin(lambda obs: algo.act(carry, obs))

    def evaluate(carry) -> dict:
        ret, final = episode(carry)
        final = np.asarray(final, dtype=np.float64)
        return {"return": float(ret), "final_state": final.tolist(), "goal": goal_reached(final)}

    return evaluate


def train(algo: FusedAlgorithm, seed: int, steps: int, eval_episodes=(), progress: bool = False,
          desc: str | None = None) -> dict:
    """Train ``algo`` for ``steps`` env steps from ``seed``; evaluate after each episode number in
    ``eval_episodes`` (counted from 1, 100-step episodes).

    Returns ``states`` (float32, (steps, 2): the state reached at each step, as
    :class:`~pathrl.rl.callbacks.StateRecorder`), ``episode_returns`` (float64, one per finished
    episode), ``evaluations`` (dicts with ``return``, ``final_state``, ``goal``, ``episode``,
    ``timestep``), ``compile_seconds`` (the first chunk's wall time, its compilation included) and the
    final ``carry``.
    """
    import jax  # one thread: importing pathrl.rl.fused (this package) set XLA's flags

    _eval_steps(steps, eval_episodes)  # a bad schedule fails before the networks are drawn
    return train_from(algo, algo.init(jax.random.PRNGKey(seed)), steps, eval_episodes, progress, desc)


def _eval_steps(steps: int, eval_episodes) -> list[int]:
    """The env steps that end the episodes numbered in ``eval_episodes``, checked to lie in the run."""
    from pathrl.rl.fused.env import EPISODE_STEPS

    eval_steps = sorted({int(e) * EPISODE_STEPS for e in eval_episodes})
    if any(s < EPISODE_STEPS or s > steps for s in eval_steps):
        raise ValueError(f"eval_episodes must lie in [1, {steps // EPISODE_STEPS}], got {sorted(eval_episodes)}")
    return eval_steps


def train_from(algo: FusedAlgorithm, carry, steps: int, eval_episodes=(), progress: bool = False,
               desc: str | None = None) -> dict:
    """:func:`train` from ``carry`` instead of ``algo.init``: the same chunks, evaluations and
    returns, with episodes and time steps counted from this call's first step (as SB3's
    ``learn(reset_num_timesteps=True)`` and a fresh :class:`~pathrl.rl.callbacks.EpisodeEvaluator`
    count them), whatever ``carry.t`` holds. PPS's fine-tuning continues its offline training's
    carry with it (:func:`pathrl.rl.fused.pps.finetune`)."""
    import jax  # one thread: importing pathrl.rl.fused (this package) set XLA's flags
    from tqdm.auto import tqdm

    from pathrl.rl.fused.env import EPISODE_STEPS

    eval_steps = _eval_steps(steps, eval_episodes)
    seg = _chunk_length(steps, eval_steps)

    @jax.jit
    def chunk(carry):
        def body(c, _):
            c, tr = algo.step(c)
            return c, (tr.next_obs, tr.reward)

        return jax.lax.scan(body, carry, None, length=seg)

    evaluate = evaluator(algo)
    states, rewards, evaluations = [], [], []
    t0 = time.perf_counter()
    compile_seconds = 0.0
    with tqdm(total=steps, desc=desc or f"{algo.name} (fused)", unit="step", disable=not progress,
              dynamic_ncols=True) as bar:
        for k in range(steps // seg):
            carry, (next_obs, reward) = chunk(carry)
            states.append(np.asarray(next_obs, dtype=np.float32))
            rewards.append(np.asarray(reward, dtype=np.float64))
            if k == 0:
                compile_seconds = time.perf_counter() - t0
            done = (k + 1) * seg
            if done in eval_steps:
                evaluations.append({**evaluate(carry), "episode": done // EPISODE_STEPS, "timestep": done})
            bar.update(seg)
    r = np.concatenate(rewards)
    n_episodes = len(r) // EPISODE_STEPS
    return {
        "states": np.concatenate(states),
        "episode_returns": r[: n_episodes * EPISODE_STEPS].reshape(n_episodes, EPISODE_STEPS).sum(axis=1),
        "evaluations": evaluations,
        "compile_seconds": compile_seconds,
        "carry": carry,
    }


def episodes(rewards, ends) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The finished episodes of a run's per-step ``rewards`` and ``ends`` (terminated or
    truncated): their returns (float64), lengths and the step (counted from 1)
    each ended at, as SB3's ``Monitor`` records them; an episode still running is left out."""
    rewards, ends = np.asarray(rewards, np.float64), np.asarray(ends, bool)
    stop = np.flatnonzero(ends) + 1
    start = np.concatenate([[0], stop[:-1]])
    returns = np.add.reduceat(rewards[: stop[-1]], start) if len(stop) else np.zeros(0)
    return returns, stop - start, stop


def run(algo: FusedAlgorithm, seed: int, steps: int, chunk_steps: int | None = None, on_chunk=None,
        progress: bool = False, desc: str | None = None) -> dict:
    """Train ``algo`` on its env for ``steps`` env steps from ``seed``, in compiled chunks of
    ``chunk_steps`` (default: all of them; a last, shorter chunk compiles once more).
    ``on_chunk(carry, steps_done)`` is called after each chunk, e.g. to evaluate the policy at an
    epoch's end (it sees the policy SB3's callbacks see at that step, module docstring).

    Returns ``episode_returns`` (float64), ``episode_lengths`` and ``episode_ends`` (int64; the step
    each finished episode ended at, counted from 1), ``stop_iters`` (Spinning Up's PPO: the policy
    step each update stopped at, as :attr:`pathrl.rl.spinning_up.SpinningUpPPO.stop_iters`; else
    empty), ``rewards`` (float64, every step's) and ``infos`` (the env's per-step ``info`` fields as
    arrays, if its transitions carry one; else empty), ``compile_seconds`` (the first chunk's wall time, its compilation included),
    ``seconds`` and ``cpu_seconds`` (the whole run, ``on_chunk`` left out) and the final ``carry``.
    """
    import jax  # one thread: importing pathrl.rl.fused (this package) set XLA's flags
    from tqdm.auto import tqdm

    steps = int(steps)
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    seg = steps if chunk_steps is None else max(1, min(int(chunk_steps), steps))

    def compiled(length):
        @jax.jit
        def chunk(carry):
            def body(c, _):
                c, tr = algo.step(c)
                stop = getattr(c, "stop_iter", None)
                info = getattr(tr, "info", None)  # the unicycle env's Info, per step
                return c, (tr.reward, tr.terminated | tr.truncated, getattr(c, "n_updates", None), stop, info)

            return jax.lax.scan(body, carry, None, length=length)

        return chunk

    chunks = {seg: compiled(seg)}
    carry = algo.init(jax.random.PRNGKey(seed))
    rewards, ends, updates, stops, infos = [], [], [], [], []
    t0, c0 = time.perf_counter(), time.process_time()
    compile_seconds, spent, cpu_spent, done = 0.0, 0.0, 0.0, 0
    with tqdm(total=steps, desc=desc or f"{algo.name} (fused)", unit="step", disable=not progress,
              dynamic_ncols=True) as bar:
        while done < steps:
            n = min(seg, steps - done)
            if n not in chunks:
                chunks[n] = compiled(n)
            carry, (r, e, u, st, info) = chunks[n](carry)
            rewards.append(np.asarray(r, np.float64))
            ends.append(np.asarray(e, bool))
            if info is not None:
                infos.append({k: np.asarray(v) for k, v in info._asdict().items()})
            if u is not None and st is not None:
                updates.append(np.asarray(u))
                stops.append(np.asarray(st))
            if done == 0:
                compile_seconds = time.perf_counter() - t0
            done += n
            bar.update(n)
            if on_chunk is not None:
                spent += time.perf_counter() - t0
                cpu_spent += time.process_time() - c0
                on_chunk(carry, done)
                t0, c0 = time.perf_counter(), time.process_time()
    spent += time.perf_counter() - t0
    cpu_spent += time.process_time() - c0
    returns, lengths, stop = episodes(np.concatenate(rewards), np.concatenate(ends))
    stop_iters = np.zeros(0, np.int16)
    if stops:
        u, st = np.concatenate(updates), np.concatenate(stops)
        new = np.flatnonzero(np.diff(np.concatenate([[0], u])) > 0)  # the steps that began with an update
        stop_iters = st[new].astype(np.int16) if (st[new] >= 0).all() else stop_iters
    info = {k: np.concatenate([i[k] for i in infos]) for k in infos[0]} if infos else {}
    return {"episode_returns": returns, "episode_lengths": lengths, "episode_ends": stop,
            "stop_iters": stop_iters, "rewards": np.concatenate(rewards), "infos": info, "compile_seconds": compile_seconds, "seconds": spent,
            "cpu_seconds": cpu_spent, "carry": carry}
