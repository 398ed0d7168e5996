"""The two-goal double integrator of the PPS paper's Table 1, in JAX, for the fused loops.

The same step as :class:`pathrl.envs.double_integrator.DoubleIntegratorEnv`: its zero-order hold
(:func:`~pathrl.envs.double_integrator._zoh_step`) and its reward
(:func:`~pathrl.envs.rewards._two_goal`) are the env's own formulas, evaluated on
:func:`pathrl._backend.jax_namespace`, so there is one definition of each. The state is float32
here (the gymnasium env keeps float64 and returns float32 observations); ``tests/test_fused_env.py``
checks that the two agree step by step to float32 round-off.

An episode is 100 steps from (0, 0), or from a state uniform over the box with exploring starts;
it is never terminated, only truncated, and :func:`step` resets at the truncation, as SB3's
vectorised env does, returning the state reached (the terminal observation) in its transition.

:class:`DoubleIntegrator` is this env as the fused algorithms take it (their ``env`` argument):
``obs_dim``, ``act_dim``, ``reset(key)``, ``obs(state)`` and ``step(state, action, key)``, the
interface :class:`pathrl.rl.fused.unicycle_env.UnicycleTask` shares.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from pathrl._backend import jax_namespace
from pathrl.envs.double_integrator import DEFAULT_LIMITS, _zoh_step
from pathrl.envs.rewards import G1, G2, _two_goal

#: Episode length of Table 1 (the registered id's ``max_episode_steps``).
EPISODE_STEPS = 100
DT = 0.1
OBS_DIM, ACT_DIM = 2, 1

_JNP = None


def _m():
    global _JNP
    if _JNP is None:
        _JNP = jax_namespace()
    return _JNP


class EnvState(NamedTuple):
    """``xv``: the state [x, xdot] (float32, shape (2,)); ``t``: steps into the episode (int32)."""

    xv: jax.Array
    t: jax.Array


class Transition(NamedTuple):
    """One env step: ``obs`` (the state acted in), ``action`` (as the policy gave it, before the
    env's clip), ``reward``, ``next_obs`` (the state reached, before any reset) and ``truncated``
    (the time limit ended the episode here)."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    truncated: jax.Array

    @property
    def terminated(self) -> jax.Array:
        """Never: the double integrator has no terminal state."""
        return jnp.zeros_like(self.truncated)


#: ``exploring_starts`` of one other reading of the PPS paper's "the initial state of the double
#: integrator is sampled uniformly" (Section 4): the position uniform over [-x_max, x_max], the
#: robot at rest (velocity 0). ``True`` is the reading of the reproduction: the whole state uniform
#: over the box of Table 1.
ES_AT_REST = "at_rest"


class StartStates:
    """``exploring_starts`` drawn from a set of states: each episode starts at one of ``states``
    (float32, shape (n, 2)), uniformly. PPS's fine-tuning from the tree's states
    (:func:`pathrl.rl.fused.pps.finetune`): the planner steered the simulator from every one of them,
    so a simulator can be reset to them, unlike a real robot to a uniform state. Hashed and compared
    by identity, so the algorithms' frozen dataclasses that hold it stay hashable."""

    def __init__(self, states):
        states = np.asarray(states, dtype=np.float32)
        if states.ndim != 2 or states.shape[1] != OBS_DIM or len(states) == 0:
            raise ValueError(f"states must have shape (n >= 1, {OBS_DIM}), got {states.shape}")
        self.states = states

    def __repr__(self) -> str:
        return f"StartStates({len(self.states)} states)"


def check_exploring_starts(exploring_starts):
    """``exploring_starts`` as a bool, :data:`ES_AT_REST` or a :class:`StartStates`."""
    if isinstance(exploring_starts, StartStates):
        return exploring_starts
    if isinstance(exploring_starts, str):
        if exploring_starts != ES_AT_REST:
            raise ValueError(f"exploring_starts must be a bool or {ES_AT_REST!r}, got {exploring_starts!r}")
        return ES_AT_REST
    return bool(exploring_starts)


def start_state(key, exploring_starts) -> jax.Array:
    """(0, 0), or with ``exploring_starts`` a state uniform over the box of Table 1; with
    :data:`ES_AT_REST`, the same draw with the velocity set to 0 (so the positions are those of ``True``);
    with a :class:`StartStates`, one of its states, uniformly."""
    if isinstance(exploring_starts, StartStates):
        states = jnp.asarray(exploring_starts.states)
        return states[jax.random.randint(key, (), 0, states.shape[0])]
    if not exploring_starts:
        return jnp.zeros(OBS_DIM, jnp.float32)
    lo = jnp.asarray(DEFAULT_LIMITS.state_low, jnp.float32)
    hi = jnp.asarray(DEFAULT_LIMITS.state_high, jnp.float32)
    xv = jax.random.uniform(key, (OBS_DIM,), jnp.float32, lo, hi)
    return xv.at[1].set(0.0) if exploring_starts == ES_AT_REST else xv


def reset(key, exploring_starts: bool) -> EnvState:
    return EnvState(start_state(key, exploring_starts), jnp.zeros((), jnp.int32))


def dynamics(xv, action) -> tuple[jax.Array, jax.Array]:
    """The next state and its reward for a policy action in [-1, 1] (clipped, times ``u_max``,
    as :meth:`DoubleIntegratorEnv.force`)."""
    u = jnp.clip(action[0], -1.0, 1.0) * DEFAULT_LIMITS.u_max
    x, v = _zoh_step(xv[0], xv[1], u, DT, DEFAULT_LIMITS, _m())
    reward = _two_goal(x, v, G1, G2, 1.0, 2.0, _m())
    return jnp.stack([x, v]).astype(jnp.float32), reward.astype(jnp.float32)


def step(state: EnvState, action, key, exploring_starts: bool) -> tuple[EnvState, Transition]:
    """One step, with the reset at the time limit; ``key`` draws the next start state."""
    xv_next, reward = dynamics(state.xv, action)
    t = state.t + 1
    truncated = t >= EPISODE_STEPS
    fresh = start_state(key, exploring_starts)
    new = EnvState(jnp.where(truncated, fresh, xv_next), jnp.where(truncated, 0, t).astype(jnp.int32))
    return new, Transition(state.xv, jnp.asarray(action, jnp.float32), reward, xv_next, truncated)


def episode_from_origin(act, steps: int = EPISODE_STEPS) -> tuple[jax.Array, jax.Array]:
    """One deterministic episode from (0, 0) under ``act(obs) -> action`` (traced): its
    undiscounted return and its last state, as :func:`pathrl.analysis.evaluation.evaluate_episode`."""

    def body(xv, _):
        xv_next, reward = dynamics(xv, act(xv))
        return xv_next, reward

    final, rewards = jax.lax.scan(body, jnp.zeros(OBS_DIM, jnp.float32), None, length=steps)
    return rewards.sum(), final


@dataclass(frozen=True)
class DoubleIntegrator:
    """The env of the fused algorithms' ``env`` argument (their default): 100-step episodes from
    (0, 0), or with ``exploring_starts`` from a state uniform over the box (:data:`ES_AT_REST`: a
    position uniform, at rest). Hashable, so the algorithms' dataclasses stay hashable."""

    exploring_starts: bool | str = False
    obs_dim = OBS_DIM
    act_dim = ACT_DIM

    def reset(self, key) -> EnvState:
        return reset(key, self.exploring_starts)

    def obs(self, state: EnvState) -> jax.Array:
        """The observation of ``state``: the state itself."""
        return state.xv

    def step(self, state: EnvState, action, key) -> tuple[EnvState, Transition]:
        return step(state, action, key, self.exploring_starts)
