"""Planning for Policy Search on the fused backend: the steps of :mod:`pathrl.rl.pps` with the fused
SAC (:mod:`pathrl.rl.fused.sac`), whose replay buffer lives in its carry, and the offline gradient
steps compiled in chunks of one ``jax.lax.scan``.

Read top to bottom, beside :mod:`pathrl.rl.pps`:

1. :func:`make_pps_sac`: the fused SAC at the preset's settings (:func:`pathrl.rl.fused.make`) with
   the buffer :func:`pathrl.rl.pps.make_pps_agent` gives (:func:`~pathrl.rl.pps.pps_buffer_size`: the
   tree's transitions plus the fine-tuning's, at least the preset's), and its initial carry.
2. :func:`fill_buffer`: every transition of the tree into the carry's buffer, as
   :func:`~pathrl.rl.pps.fill_replay_buffer` stores them in SB3's: float32 rows in the tree's
   order, ``done = 0`` (the tree has no time limit and the env no terminal state), the actions in
   the policy's [-1, 1] scale.
3. :func:`train_offline`: ``gradient_steps`` of :meth:`SAC.offline_step
   <pathrl.rl.fused.sac.SAC.offline_step>` (a batch drawn as the online step draws it, then the
   online step's own gradient step; no env step: what SB3's ``SAC.train(gradient_steps,
   batch_size)``, ``sac/sac.py`` line 205, does per step), compiled in chunks that end at the checkpoints,
   where the loop's evaluation (:func:`pathrl.rl.fused.loop.evaluator`) takes the deterministic
   episode from (0, 0).
4. :func:`finetune`: continue online from that carry with the fused loop
   (:func:`pathrl.rl.fused.loop.train_from`), as :func:`pathrl.rl.pps.finetune` does on SB3 and sbx:
   ``num_timesteps`` back to 0 and the env reset (``learn(reset_num_timesteps=True)``,
   ``common/base_class.py`` ``_setup_learn``, lines 411-423 of SB3 2.9.2), ``learning_starts = 0``
   (no random warm-up: ``_sample_action``'s uniform actions while ``num_timesteps <
   learning_starts``, ``common/off_policy_algorithm.py`` line 401, never happen, and training
   follows every step, line 360), the env from (0, 0), and SB2's ``timeout_as_terminal`` when
   asked (the :class:`~pathrl.rl.agents.TimeoutAsTerminal` wrapper's view); the tree's transitions
   stay in the buffer.

What differs from SB3 and sbx is what :mod:`pathrl.rl.fused.sac` says of its SAC: JAX's random
numbers (other initial weights and batches for a seed) and float32 XLA arithmetic. Fine-tuning's
steps are the loop's (:mod:`pathrl.rl.fused.loop`): a step trains at its start what SB3 trains at the
previous step's end, so an evaluation sees the policy SB3's callbacks see.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

import jax
import jax.numpy as jnp
import numpy as np

from pathrl._checks import check_int
from pathrl.rl.fused import env as fenv
from pathrl.rl.fused.loop import _chunk_length, evaluator, train_from
from pathrl.rl.fused.nets import Buffer
from pathrl.rl.fused.sac import SAC, Carry


def make_pps_sac(n_transitions: int, seed: int = 0, preset: str = "sb2", extra_buffer: int = 0,
                 net_init: str | None = None, algorithm: str = "sb3", **overrides) -> tuple[SAC, Carry]:
    """The fused SAC for PPS and its initial carry from ``seed``: :func:`pathrl.rl.fused.make`'s SAC
    at ``preset`` (the PPS paper's "sb2" only) with ``overrides``, a replay buffer of
    :func:`~pathrl.rl.pps.pps_buffer_size` rows unless ``overrides`` sets ``buffer_size`` (as
    :func:`~pathrl.rl.pps.make_pps_agent`), and ``net_init`` and ``algorithm`` (:class:`SAC`'s)."""
    import dataclasses

    from pathrl.rl import fused
    from pathrl.rl.pps import pps_buffer_size

    seed = check_int("seed", seed, low=0)
    overrides.setdefault("buffer_size", pps_buffer_size(n_transitions, preset, extra_buffer))
    algo = dataclasses.replace(fused.make("sac", preset, **overrides), net_init=net_init, algorithm=algorithm)
    return algo, algo.init(jax.random.PRNGKey(seed))


def fill_buffer(carry: Carry, dataset) -> Carry:
    """``carry`` with every transition of ``dataset`` (a :class:`~pathrl.planning.rrt.TransitionDataset`)
    added to its buffer after what it holds, with ``done = 0``: the rows
    :func:`~pathrl.rl.pps.fill_replay_buffer` writes into SB3's buffer (float32, in order). Its checks
    (:func:`~pathrl.rl.pps.dataset_arrays`, :func:`~pathrl.rl.pps.check_room`) raise ValueError for
    arrays of different lengths, actions outside [-1, 1], or a buffer without room; the fused SAC's
    actions are always in ``Box(-1, 1)``."""
    from pathrl.rl.pps import check_room, dataset_arrays

    states, actions, rewards, next_states = dataset_arrays(dataset)
    buf, n = carry.buffer, len(states)
    if states.shape[1:] != (fenv.OBS_DIM,) or actions.shape[1:] != (fenv.ACT_DIM,):
        raise ValueError(f"dataset states and actions must have {fenv.OBS_DIM} and {fenv.ACT_DIM} columns, "
                         f"got {states.shape[1:]} and {actions.shape[1:]}")
    capacity = buf.reward.shape[0]
    check_room(capacity - int(buf.size), n)
    rows = (buf.pos + jnp.arange(n)) % capacity  # after what the buffer holds, as n calls of buffer_add

    def put(column, values):
        return column.at[rows].set(jnp.asarray(values, jnp.float32))

    filled = Buffer(put(buf.obs, states), put(buf.action, actions), put(buf.reward, rewards),
                    put(buf.next_obs, next_states), put(buf.done, np.zeros(n)), (buf.pos + n) % capacity,
                    jnp.minimum(buf.size + n, capacity))
    return carry._replace(buffer=filled)


def train_offline(algo: SAC, carry: Carry, gradient_steps: int, checkpoints: Iterable[int] = (),
                  progress: bool = False) -> dict:
    """``gradient_steps`` of :meth:`SAC.offline_step <pathrl.rl.fused.sac.SAC.offline_step>` on the
    filled buffer, with no env interaction, as :func:`pathrl.rl.pps.train_offline`; after the step
    numbered ``c`` for each ``c`` in ``checkpoints``, the loop's evaluation episode from (0, 0)
    (:func:`pathrl.rl.fused.loop.evaluator`).

    The steps run in compiled chunks of one length, the longest that ends at every checkpoint
    (:func:`pathrl.rl.fused.loop._chunk_length`), so one compilation serves the run; the buffer is
    an input of each chunk, not part of its scanned carry, since no step writes it.

    Returns ``carry`` (its networks trained; buffer, env, ``t`` unchanged), ``evaluations`` (dicts
    with ``return``, ``final_state``, ``goal`` and ``gradient_step``, as :func:`run_pps
    <pathrl.experiments.exploration.run_pps>` records them on SB3), ``compile_seconds`` (the first
    chunk's wall time, its compilation included) and ``seconds`` (all of it, evaluations included).
    """
    from tqdm.auto import tqdm

    total = check_int("gradient_steps", gradient_steps, low=0)
    marks = sorted({check_int("checkpoint", c, low=1, high=max(total, 1)) for c in checkpoints})
    if int(carry.buffer.size) == 0:
        raise ValueError("the replay buffer is empty: fill it first (fill_buffer)")
    t0 = time.perf_counter()
    evaluations: list[dict] = []
    compile_seconds = 0.0
    if total == 0:
        return {"carry": carry, "evaluations": evaluations, "compile_seconds": compile_seconds, "seconds": 0.0}
    seg = _chunk_length(total, marks)

    @jax.jit
    def chunk(learner, buffer):
        def body(c, _):
            return algo.offline_step(c._replace(buffer=buffer))._replace(buffer=None), None

        return jax.lax.scan(body, learner, None, length=seg)[0]

    evaluate = evaluator(algo)
    buffer, learner = carry.buffer, carry._replace(buffer=None)
    with tqdm(total=total, disable=not progress, desc="PPS gradient steps (fused)", unit="step") as bar:
        for k in range(total // seg):
            learner = chunk(learner, buffer)
            if k == 0:
                jax.block_until_ready(learner)
                compile_seconds = time.perf_counter() - t0
            done = (k + 1) * seg
            if done in marks:
                evaluations.append({**evaluate(learner), "gradient_step": done})
            bar.update(seg)
    learner = jax.block_until_ready(learner)
    return {"carry": learner._replace(buffer=buffer), "evaluations": evaluations,
            "compile_seconds": compile_seconds, "seconds": time.perf_counter() - t0}


def finetune(algo: SAC, carry: Carry, steps: int, eval_episodes=(), timeout_as_terminal: bool = False,
             progress: bool = False, starts=None) -> dict:
    """PPS + fine-tuning on the fused backend: ``steps`` env steps of online SAC from ``carry``, as
    :func:`pathrl.rl.pps.finetune`: the step counter ``t`` back to 0 (``reset_num_timesteps=True``),
    ``learning_starts = 0`` (no random warm-up: the buffer is full already), the env reset to (0, 0)
    at its first step, ``timeout_as_terminal`` as the
    :class:`~pathrl.rl.agents.TimeoutAsTerminal` wrapper makes SB3 store a time-limit end, and the
    tree's transitions still in the buffer. Evaluates after the fine-tuning's episodes numbered in
    ``eval_episodes`` (counted from 1, as a fresh :class:`~pathrl.rl.callbacks.EpisodeEvaluator`).

    ``starts`` (states, shape (n, 2)) starts every fine-tuning episode at one of them instead
    (:class:`~pathrl.rl.fused.env.StartStates`; the evaluations still start at (0, 0)).

    Returns :func:`pathrl.rl.fused.loop.train_from`'s dict (``states``, ``episode_returns``,
    ``evaluations``, ``compile_seconds``, ``carry``) and ``seconds``.
    """
    import dataclasses

    steps = check_int("steps", steps, low=1)
    es = False if starts is None else fenv.StartStates(starts)
    online = dataclasses.replace(algo, learning_starts=0, timeout_as_terminal=bool(timeout_as_terminal),
                                 exploring_starts=es)
    # the env of pathrl.rl.pps.finetune's caller starts at (0, 0); the key draws nothing without
    # exploring starts
    start = carry._replace(t=jnp.zeros((), jnp.int32), env=fenv.reset(carry.key, exploring_starts=es))
    t0 = time.perf_counter()
    out = train_from(online, start, steps, eval_episodes, progress=progress, desc="PPS fine-tuning (fused)")
    jax.block_until_ready(out["carry"])
    return {**out, "seconds": time.perf_counter() - t0}
