"""Planning for Policy Search (PPS): SAC trained on the transitions of an LQR-RRT.

PPS paper (Hollenstein et al.), Section 2 and Figure 1: an LQR-RRT creates "a tree of data
D = {(s, a, r, s'), ...} from which Soft-Actor Critic (SAC) learns a policy ... all the
environment interaction data created by RRT are used as training data for the policy rather than
using only successful trajectories as expert demonstrations."

Read top to bottom:

1. :func:`make_pps_agent`: a SAC with the paper's (Stable Baselines 2) settings
   (:mod:`pathrl.rl.agents`), whose replay buffer is large enough for the whole dataset.
2. :func:`fill_replay_buffer`: every transition of the
   :class:`~pathrl.planning.rrt.TransitionDataset` goes into the buffer. ``done`` is False for
   all of them (the double integrator never terminates, and an RRT edge is no time-limit end, so
   ``TimeLimit.truncated`` is False too and SAC bootstraps through every transition); the actions
   are already in the policy's [-1, 1] scale, which is SB3's buffer scale for a ``Box(-1, 1)``.
3. :func:`train_offline`: SAC's gradient steps on the buffer, with no env interaction, as many as
   an online SAC run of the same env-step budget makes (:func:`online_gradient_steps`), calling
   back at checkpoints (where Figure 3's evaluation episodes are taken).
4. :func:`finetune` (an extension, "PPS + fine-tuning"): continue online from the trained agent,
   with the RRT data still in the buffer.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from pathrl._checks import check_int
from pathrl.rl.agents import make_agent
from pathrl.rl.callbacks import progress_callbacks


def online_gradient_steps(
    steps: int, learning_starts: int = 100, train_freq: int = 1, gradient_steps: int = 1
) -> int:
    """Gradient steps an online SB3 off-policy run of ``steps`` env steps makes.

    SB3 trains after every ``train_freq`` steps once ``num_timesteps > learning_starts``. With the
    SB2 SAC settings (``learning_starts=100``, ``train_freq=1``, ``gradient_steps=1``) a run of
    1e5 steps makes 99 900 of them.
    """
    steps = check_int("steps", steps, low=1)
    learning_starts = check_int("learning_starts", learning_starts, low=0)
    train_freq = check_int("train_freq", train_freq, low=1)
    gradient_steps = check_int("gradient_steps", gradient_steps, low=1)
    # multiples of train_freq in (learning_starts, steps]
    rollouts = max(0, steps // train_freq - learning_starts // train_freq)
    return rollouts * gradient_steps


def pps_gradient_steps(steps: int, preset: str = "sb2") -> int:
    """The gradient steps PPS makes for an RRT of ``steps`` transitions: as many as an online SAC
    run of ``steps`` env steps with the ``preset``'s settings (:func:`online_gradient_steps`)."""
    from pathrl.rl.agents import preset_kwargs

    sac = preset_kwargs("sac", preset)
    return online_gradient_steps(
        steps, sac.get("learning_starts", 100), sac.get("train_freq", 1), sac.get("gradient_steps", 1)
    )


def make_pps_agent(
    n_transitions: int, env=None, seed: int = 0, preset: str = "sb2", extra_buffer: int = 0,
    backend: str | None = "sb3", **overrides
):
    """SAC for PPS: the ``preset``'s settings, a replay buffer of ``n_transitions + extra_buffer``
    (at least the preset's), on ``env`` (default: the double integrator from (0, 0)), on
    ``backend`` (:func:`~pathrl.rl.agents.make_agent`: "sb3", "sbx", or None for the faster
    installed). Both backends keep SB3's replay buffer, so the steps below are the same on both."""
    from pathrl.envs.double_integrator import DoubleIntegratorEnv

    overrides.setdefault("buffer_size", pps_buffer_size(n_transitions, preset, extra_buffer))
    env = DoubleIntegratorEnv() if env is None else env
    return make_agent("sac", env, preset=preset, seed=seed, backend=backend, **overrides)


def pps_buffer_size(n_transitions: int, preset: str = "sb2", extra_buffer: int = 0) -> int:
    """The replay buffer PPS's SAC gets (:func:`make_pps_agent`; the fused backend's too,
    :func:`pathrl.rl.fused.pps.make_pps_sac`): ``n_transitions + extra_buffer``, at least the
    ``preset``'s ``buffer_size`` (SB3's default, 1e6, when the preset sets none)."""
    from pathrl.rl.agents import preset_kwargs

    n_transitions = check_int("n_transitions", n_transitions, low=1)
    extra_buffer = check_int("extra_buffer", extra_buffer, low=0)
    # SB2's SAC buffer holds 50 000 transitions; PPS must keep all 1e5 of the RRT's.
    return max(preset_kwargs("sac", preset).get("buffer_size", 1_000_000), n_transitions + extra_buffer)


def fill_replay_buffer(model, dataset) -> int:
    """Add every transition of ``dataset`` to ``model.replay_buffer``; return how many.

    ``dataset`` has ``states``, ``actions`` (policy scale), ``rewards`` and ``next_states``
    (a :class:`~pathrl.planning.rrt.TransitionDataset`). Each is added with ``done=False`` and
    ``TimeLimit.truncated=False``. Raises ValueError if the buffer is too small, the model's action
    space is not ``Box(-1, 1)`` (then the buffer's scale would differ), or an action is outside
    [-1, 1].
    """
    buf = model.replay_buffer
    states, actions, rewards, next_states = dataset_arrays(dataset)
    n = len(states)
    space = model.action_space
    if not (np.all(space.low == -1.0) and np.all(space.high == 1.0)):
        raise ValueError(f"the model's action space must be Box(-1, 1), got {space}")
    check_room(buf.buffer_size - buf.size(), n)
    done = np.zeros(1, dtype=bool)
    infos = [{"TimeLimit.truncated": False}]
    for s, a, r, s2 in zip(states, actions, rewards, next_states):
        buf.add(s[None], s2[None], a[None], np.array([r]), done, infos)
    return n


def dataset_arrays(dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``dataset``'s ``states``, ``actions`` (n, act_dim), ``rewards`` (n,) and ``next_states`` as
    float64 arrays, checked as :func:`fill_replay_buffer` needs them: one length, and actions in
    the policy scale [-1, 1] (ValueError otherwise)."""
    states = np.asarray(dataset.states, dtype=np.float64)
    actions = np.asarray(dataset.actions, dtype=np.float64).reshape(len(states), -1)
    rewards = np.asarray(dataset.rewards, dtype=np.float64).reshape(-1)
    next_states = np.asarray(dataset.next_states, dtype=np.float64)
    if not (len(actions) == len(rewards) == len(next_states) == len(states)):
        raise ValueError("dataset arrays must have the same length")
    if np.any(np.abs(actions) > 1.0 + 1e-9):
        raise ValueError("dataset actions must be in the policy scale [-1, 1]")
    return states, actions, rewards, next_states


def check_room(free: int, n: int) -> None:
    """ValueError unless a replay buffer with ``free`` rows left has room for ``n`` transitions."""
    if n > free:
        raise ValueError(f"the replay buffer has room for {free} transitions, the dataset has {n}")


#: Gradient steps per ``train`` call on sbx (:func:`train_offline`).
SBX_CHUNK = 10_000


def _silent_logger(model) -> None:
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))


def train_offline(
    model,
    gradient_steps: int,
    checkpoints: Iterable[int] = (),
    on_checkpoint: Callable[[object, int], None] | None = None,
    chunk: int | None = None,
    progress: bool = False,
):
    """Run ``gradient_steps`` SAC updates on the filled buffer, with no env interaction.

    After the update numbered ``c`` for each ``c`` in ``checkpoints``, calls
    ``on_checkpoint(model, c)``. Updates run in chunks of at most ``chunk`` between checkpoints,
    with a tqdm bar if ``progress``. Returns ``model``.

    ``model.train(n, batch_size)`` is the same call on both backends: SB3 loops over ``n``
    minibatches in torch; sbx samples all ``n`` at once and runs them in one jit-compiled loop
    (compiled once per distinct ``n``), which is faster the longer the call. ``chunk`` defaults to
    1000 on SB3 and 10 000 on sbx (:data:`SBX_CHUNK`); the updates are the same either way.
    """
    from tqdm.auto import tqdm

    from pathrl.rl.backends import backend_of

    total = check_int("gradient_steps", gradient_steps, low=0)
    if chunk is None:
        chunk = SBX_CHUNK if backend_of(model) == "sbx" else 1000
    chunk = check_int("chunk", chunk, low=1)
    marks = sorted({check_int("checkpoint", c, low=1, high=max(total, 1)) for c in checkpoints})
    if marks and on_checkpoint is None:
        raise ValueError("checkpoints need an on_checkpoint callback")
    if model.replay_buffer.size() == 0:
        raise ValueError("the replay buffer is empty: fill it first (fill_replay_buffer)")
    _silent_logger(model)
    done = 0
    with tqdm(total=total, disable=not progress, desc="PPS gradient steps", unit="step") as bar:
        while done < total:
            stop = min([m for m in marks if m > done] + [total])
            n = min(chunk, stop - done)
            model.train(gradient_steps=n, batch_size=model.batch_size)
            done += n
            bar.update(n)
            if done in marks:
                on_checkpoint(model, done)
    return model


def finetune(model, env, steps: int, callback=None, progress: bool = False):
    """PPS + fine-tuning: continue SAC online for ``steps`` env steps on ``env``.

    The RRT transitions stay in the buffer (size it with ``extra_buffer`` in
    :func:`make_pps_agent`). The agent acts with its trained policy from the first step: the
    random warm-up (``learning_starts``) is skipped, since the buffer is full already.
    """
    steps = check_int("steps", steps, low=1)
    model.set_env(env)
    model.learning_starts = 0
    if callback is None:
        callback = []
    elif not isinstance(callback, list):
        callback = [callback]
    callbacks = [*callback, *progress_callbacks(progress)]
    return model.learn(steps, callback=callbacks, reset_num_timesteps=True)


#: The stated budget rule of PPS's offline training (issue 16): train until the critic's value at
#: the start, Q(s0, pi(s0)), changes by less than :data:`SETTLE_TOL` (relative) over
#: :data:`SETTLE_WINDOW` gradient steps, and at most :data:`SETTLE_CAP` steps.
SETTLE_WINDOW, SETTLE_TOL, SETTLE_CAP = 10_000, 0.01, 1_000_000


def critic_settled_step(steps, q_values, window: int = SETTLE_WINDOW, tol: float = SETTLE_TOL,
                        cap: int = SETTLE_CAP) -> int:
    """The gradient step at which the budget rule stops PPS's offline training: the first traced
    step ``s >= 2 * window`` (so the critic has left its initial values) at which
    ``|Q(s) - Q(s - window)| <= tol * |Q(s - window)|``, where ``q_values[i]`` is the critic's
    Q(s0, pi(s0)) after ``steps[i]`` gradient steps; ``cap`` if no traced step up to ``cap``
    qualifies. ``steps`` must be increasing and hold ``s - window`` for every candidate ``s``
    (a trace every ``window`` steps or finer, aligned to it).

    A rule, not a tuned number: PPS learns from a fixed dataset (PPS paper, Section 2), so the
    only sign that more gradient steps will not change the policy's value is the critic itself.
    """
    s = np.asarray(steps, dtype=np.int64).ravel()
    q = np.asarray(q_values, dtype=np.float64).ravel()
    if s.shape != q.shape or s.size == 0:
        raise ValueError(f"steps and q_values must be non-empty and of one length, got {s.size} and {q.size}")
    if np.any(np.diff(s) <= 0):
        raise ValueError("steps must be strictly increasing")
    if not np.all(np.isfinite(q)):
        raise ValueError("q_values must be finite")
    window = check_int("window", window, low=1)
    cap = check_int("cap", cap, low=1)
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise ValueError(f"tol must be in (0, 1), got {tol!r}")
    at = {int(k): float(v) for k, v in zip(s, q)}
    for step in s:
        step = int(step)
        if step > cap:
            break
        if step < 2 * window or step - window not in at:
            continue
        before = at[step - window]
        if abs(at[step] - before) <= tol * abs(before):
            return step
    return cap
