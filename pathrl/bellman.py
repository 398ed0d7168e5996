"""Dynamic programming on the discretised double integrator: returns, Bellman backups, value
iteration and the optimal finite-horizon return.

The path-following paper (Section I.B) defines the return ``G_t`` (Eq. 5), the action value
``q_pi`` (Eq. 4, the Bellman expectation equation), its optimum ``q_*`` (Eq. 6, the Bellman
optimality equation) and ``V_pi`` as the policy's average of ``q_pi`` (Eq. 8); it notes that a
model of the environment lets one "solve the Bellman equations optimally using dynamic
programming". This module does that for the PPS paper's double integrator (Table 1): the
continuous state box is replaced by a grid, the force by a finite set of actions, and each next
state, computed by the env's own :func:`pathrl.envs.double_integrator.dynamics`, is mapped back
onto the grid either to its nearest node or as a barycentric combination of the three nodes of
its grid triangle (Kuhn triangulation). Rewards are
:func:`pathrl.envs.rewards.two_goal_reward` of the exact (continuous) next state, as the env
pays them.

Everything is vectorised over states and actions: a backup on a 400 x 200 grid with 5 actions
takes milliseconds.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from pathrl._checks import check_int, check_positive, check_real
from pathrl.envs.double_integrator import DEFAULT_LIMITS, DoubleIntegratorEnv, Limits, dynamics
from pathrl.envs.rewards import G1, G2, two_goal_reward

INTERPOLATIONS = ("barycentric", "nearest")


# ----------------------------------------------------------------------------- returns, Eq. 5
def discounted_return(rewards, gamma: float):
    """The return of Eq. 5 of the path-following paper, ``G_t = sum_k gamma^k R_{t+k+1}``.

    ``rewards`` holds ``R_{t+1}, R_{t+2}, ...`` along its last axis (any leading axes are kept,
    one return per row). ``gamma`` is in [0, 1]: a finite sum may be undiscounted. Returns a
    float for a 1-D sequence, else an array of shape ``rewards.shape[:-1]``.
    """
    gamma = check_real("gamma", gamma, low=0.0, high=1.0)
    r = np.asarray(rewards, dtype=np.float64)
    if r.ndim == 0:
        raise ValueError("rewards must be a sequence (at least 1-D), got a scalar")
    if not np.all(np.isfinite(r)):
        raise ValueError("rewards must be finite (no NaN or inf)")
    weights = gamma ** np.arange(r.shape[-1], dtype=np.float64)
    g = r @ weights
    return float(g) if r.ndim == 1 else g


def returns_to_go(rewards, gamma: float) -> np.ndarray:
    """``G_t`` of Eq. 5 for every ``t`` of one episode, by the recursion ``G_t = R_{t+1} + gamma G_{t+1}``."""
    gamma = check_real("gamma", gamma, low=0.0, high=1.0)
    r = np.asarray(rewards, dtype=np.float64)
    if r.ndim != 1:
        raise ValueError(f"rewards must be 1-D (one episode), got shape {r.shape}")
    g = np.zeros_like(r)
    acc = 0.0
    for t in range(len(r) - 1, -1, -1):
        acc = r[t] + gamma * acc
        g[t] = acc
    return g


# ----------------------------------------------------------------------------- backups, Eqs. 4-8
def _check_tables(values, next_state, rewards, weights):
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"values must be 1-D (one value per state), got shape {v.shape}")
    n = v.shape[0]
    idx = np.asarray(next_state)
    if idx.ndim not in (2, 3) or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"next_state must be an integer array of shape (S, A) or (S, A, K), got {idx.dtype} {idx.shape}")
    if idx.shape[0] != n:
        raise ValueError(f"next_state must have one row per state ({n}), got shape {idx.shape}")
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise ValueError(f"next_state must hold state indices in [0, {n - 1}]")
    r = np.asarray(rewards, dtype=np.float64)
    if r.shape != idx.shape[:2]:
        raise ValueError(f"rewards must have shape {idx.shape[:2]} (states, actions), got {r.shape}")
    if idx.ndim == 3:
        if weights is None:
            raise ValueError("weights are needed when next_state has shape (S, A, K)")
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != idx.shape:
            raise ValueError(f"weights must have the shape of next_state {idx.shape}, got {w.shape}")
    else:
        if weights is not None:
            raise ValueError("weights are only used with next_state of shape (S, A, K)")
        w = None
    return v, idx, r, w


def _expected_next(values, idx, w):
    return values[idx] if w is None else np.einsum("sak,sak->sa", w, values[idx])


def bellman_backup(values, next_state, rewards, gamma: float, weights=None):
    """One Bellman optimality backup (Eq. 6 of the path-following paper) on a tabular MDP.

    ``values`` is ``V`` (S,), ``next_state`` the deterministic next-state index (S, A) and
    ``rewards`` R (S, A). Returns ``(q, v)`` with ``q = R + gamma V[next_state]`` (S, A) and
    ``v = q.max(axis=1)`` (S,). For interpolated transitions, ``next_state`` is (S, A, K) with
    ``weights`` (S, A, K) summing to 1 over K, and ``V[next]`` is their weighted sum.
    ``gamma`` is in [0, 1]; 1 is the undiscounted backup of finite-horizon DP.
    """
    gamma = check_real("gamma", gamma, low=0.0, high=1.0)
    v, idx, r, w = _check_tables(values, next_state, rewards, weights)
    q = r + gamma * _expected_next(v, idx, w)
    return q, q.max(axis=1)


def _check_policy(policy, shape):
    p = np.asarray(policy)
    if p.shape == shape[:1] and np.issubdtype(p.dtype, np.integer):
        if p.min() < 0 or p.max() >= shape[1]:
            raise ValueError(f"policy must hold action indices in [0, {shape[1] - 1}]")
        return np.eye(shape[1])[p]
    p = np.asarray(policy, dtype=np.float64)
    if p.shape != shape:
        raise ValueError(f"policy must be action indices (S,) or probabilities {shape}, got shape {p.shape}")
    if np.any(p < 0) or not np.allclose(p.sum(axis=1), 1.0):
        raise ValueError("policy rows must be probabilities (non-negative, summing to 1)")
    return p


def bellman_expectation(values, next_state, rewards, gamma: float, policy, weights=None):
    """One Bellman expectation backup for ``policy`` (Eqs. 4 and 8 of the path-following paper).

    ``q_pi(s, a) = R(s, a) + gamma V_pi(s')`` and ``V_pi(s) = sum_a pi(a|s) q_pi(s, a)`` (Eq. 8).
    ``policy`` is either action indices (S,) (deterministic) or probabilities (S, A). Returns
    ``(q, v)``; the other arguments are as for :func:`bellman_backup`.
    """
    gamma = check_real("gamma", gamma, low=0.0, high=1.0)
    v, idx, r, w = _check_tables(values, next_state, rewards, weights)
    p = _check_policy(policy, r.shape)
    q = r + gamma * _expected_next(v, idx, w)
    return q, (p * q).sum(axis=1)


# ----------------------------------------------------------------------------- the discrete MDP
def _action_set(actions, u_max: float) -> np.ndarray:
    if isinstance(actions, (int, np.integer)) and not isinstance(actions, bool):
        n = check_int("actions", actions, low=2)
        return np.linspace(-u_max, u_max, n)
    a = np.asarray(actions, dtype=np.float64).ravel()
    if a.size < 1 or not np.all(np.isfinite(a)) or np.any(np.abs(a) > u_max + 1e-12):
        raise ValueError(f"actions must be a count >= 2 or forces in [-{u_max}, {u_max}], got {actions!r}")
    return a


@dataclass
class DiscreteDoubleIntegrator:
    """The PPS paper's double integrator (Table 1) as a tabular MDP on a grid.

    Nodes ``xs`` (``n_x``) x ``vs`` (``n_v``) span the state box of ``limits``; state ``i * n_v + j``
    is ``(xs[i], vs[j])``. ``actions`` are physical forces. For each node and action,
    ``next_state`` (S, A, K) and ``weights`` (S, A, K) spread the exact next state over the grid
    (K = 3 barycentric, K = 1 nearest) and ``rewards`` (S, A) is the env's reward of it.
    Build one with :func:`discretise`.
    """

    xs: np.ndarray
    vs: np.ndarray
    actions: np.ndarray
    dt: float
    limits: Limits
    interpolation: str
    next_state: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    rewards: np.ndarray = field(repr=False)

    @property
    def n_states(self) -> int:
        return self.xs.size * self.vs.size

    @property
    def n_actions(self) -> int:
        return self.actions.size

    @property
    def states(self) -> np.ndarray:
        """The grid nodes, shape (S, 2)."""
        X, V = np.meshgrid(self.xs, self.vs, indexing="ij")
        return np.stack([X.ravel(), V.ravel()], axis=-1)

    @functools.cached_property
    def transitions(self) -> sp.csr_matrix:
        """The transition matrix, action-major: row ``a * S + s`` holds the weights of the next
        nodes of ``(s, a)``. ``(P @ V).reshape(A, S)`` is ``V[next]`` for every pair, the fast form
        of the gather in :func:`bellman_backup`."""
        S, A, K = self.next_state.shape
        rows = np.repeat(np.arange(S * A), K)
        cols = self.next_state.transpose(1, 0, 2).ravel()
        return sp.csr_matrix((self.weights.transpose(1, 0, 2).ravel(), (rows, cols)), shape=(S * A, S))

    @functools.cached_property
    def rewards_by_action(self) -> np.ndarray:
        """``rewards`` transposed to (A, S), C-contiguous, to go with :attr:`transitions`."""
        return np.ascontiguousarray(self.rewards.T)

    def q_values(self, values, gamma: float) -> np.ndarray:
        """``R + gamma V[next]`` as an (A, S) array (the transpose of :func:`bellman_backup`'s q)."""
        return self.rewards_by_action + gamma * (self.transitions @ values).reshape(self.n_actions, self.n_states)

    def grid(self, values) -> np.ndarray:
        """A per-state array (S, ...) reshaped to the grid, (n_x, n_v, ...)."""
        a = np.asarray(values)
        return a.reshape(self.xs.size, self.vs.size, *a.shape[1:])

    def locate(self, points):
        """Grid nodes and weights of continuous states ``points`` (..., 2): ``(idx, w)``, (..., K)."""
        return _locate(self.xs, self.vs, np.asarray(points, dtype=np.float64), self.interpolation)

    def interpolate(self, values, points) -> np.ndarray:
        """The per-state ``values`` (S,) at continuous states ``points`` (..., 2)."""
        idx, w = self.locate(points)
        return (np.asarray(values, dtype=np.float64)[idx] * w).sum(axis=-1)

    def lookahead(self, values, state, gamma: float) -> np.ndarray:
        """``r(s, a) + gamma V(f(s, a))`` for every action at the continuous ``state``: (A,)."""
        nxt = dynamics(np.broadcast_to(np.asarray(state, np.float64), (self.n_actions, 2)), self.actions,
                       self.dt, self.limits)
        return two_goal_reward(nxt) + gamma * self.interpolate(values, nxt)

    def greedy_rollout(self, values, gamma: float, start=(0.0, 0.0), steps: int = 300):
        """Follow the one-step greedy policy of ``values`` from ``start`` through the true dynamics.

        Returns ``(states (steps + 1, 2), forces (steps,), rewards (steps,))``.
        """
        steps = check_int("steps", steps, low=1)
        s = np.asarray(start, dtype=np.float64).reshape(2)
        states, forces, rewards = [s], [], []
        for _ in range(steps):
            u = self.actions[int(np.argmax(self.lookahead(values, s, gamma)))]
            s = dynamics(s, u, self.dt, self.limits)
            states.append(s)
            forces.append(u)
            rewards.append(float(two_goal_reward(s)))
        return np.array(states), np.array(forces), np.array(rewards)


def _locate(xs, vs, P, interpolation):
    dx, dv = xs[1] - xs[0], vs[1] - vs[0]
    fx = np.clip((P[..., 0] - xs[0]) / dx, 0.0, xs.size - 1)
    fv = np.clip((P[..., 1] - vs[0]) / dv, 0.0, vs.size - 1)
    n_v = vs.size
    if interpolation == "nearest":
        idx = np.rint(fx).astype(np.int64) * n_v + np.rint(fv).astype(np.int64)
        return idx[..., None], np.ones(idx.shape + (1,))
    i = np.minimum(np.floor(fx).astype(np.int64), xs.size - 2)
    j = np.minimum(np.floor(fv).astype(np.int64), vs.size - 2)
    tx, tv = fx - i, fv - j
    upper = tx >= tv  # triangle (i,j), (i+1,j), (i+1,j+1); else (i,j), (i,j+1), (i+1,j+1)
    base = i * n_v + j
    middle = np.where(upper, base + n_v, base + 1)
    idx = np.stack([base, middle, base + n_v + 1], axis=-1)
    w = np.stack(
        [np.where(upper, 1.0 - tx, 1.0 - tv), np.where(upper, tx - tv, tv - tx), np.where(upper, tv, tx)], axis=-1
    )
    return idx, w


def discretise(
    n_x: int = 101,
    n_v: int = 51,
    actions=3,
    dt: float = 0.1,
    limits: Limits = DEFAULT_LIMITS,
    interpolation: str = "barycentric",
    reward=None,
) -> DiscreteDoubleIntegrator:
    """The double integrator of the PPS paper (Table 1) on an ``n_x`` x ``n_v`` grid.

    ``actions`` is a number of evenly spaced forces in [-u_max, u_max] or the forces themselves.
    Next states come from :func:`pathrl.envs.double_integrator.dynamics` (the env's own step) and
    go to the grid by ``interpolation``: ``"barycentric"`` (default; three nodes of the Kuhn
    triangle around the point, weights summing to 1) or ``"nearest"`` (one node; coarse grids then
    freeze slow motion, since a step of 0.1 s moves less than a cell). Rewards are the env's,
    :func:`pathrl.envs.rewards.two_goal_reward` of the exact next state, or ``reward(next_states)``
    (a function of states (..., 2), e.g. the two-goal reward with other goals or weights).
    """
    n_x = check_int("n_x", n_x, low=3)
    n_v = check_int("n_v", n_v, low=3)
    dt = check_positive("dt", dt)
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a pathrl.envs.double_integrator.Limits, got {limits!r}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    forces = _action_set(actions, limits.u_max)
    xs = np.linspace(-limits.x_max, limits.x_max, n_x)
    vs = np.linspace(-limits.v_max, limits.v_max, n_v)
    X, V = np.meshgrid(xs, vs, indexing="ij")
    nodes = np.stack([X.ravel(), V.ravel()], axis=-1)
    nxt = dynamics(nodes[:, None, :], forces[None, :], dt, limits)  # (S, A, 2)
    idx, w = _locate(xs, vs, nxt, interpolation)
    return DiscreteDoubleIntegrator(
        xs=xs, vs=vs, actions=forces, dt=dt, limits=limits, interpolation=interpolation,
        next_state=idx, weights=w, rewards=np.asarray((two_goal_reward if reward is None else reward)(nxt), dtype=np.float64),
    )


# ----------------------------------------------------------------------------- value iteration
@dataclass
class ValueIterationResult:
    """``values`` V* (S,), ``q`` (S, A), the greedy ``policy`` (S,) action indices, the number of
    ``iterations``, whether it ``converged`` and the last sup-norm change ``residual``."""

    values: np.ndarray
    q: np.ndarray
    policy: np.ndarray
    gamma: float
    iterations: int
    converged: bool
    residual: float


def _check_mdp(mdp):
    if not isinstance(mdp, DiscreteDoubleIntegrator):
        raise ValueError(f"mdp must be a DiscreteDoubleIntegrator (see discretise), got {type(mdp).__name__}")


def value_iteration(mdp, gamma: float = 0.99, tol: float = 1e-6, max_iter: int = 10_000, values=None):
    """Value iteration: repeat the Bellman optimality backup (Eq. 6) until ``V`` changes by less
    than ``tol`` (sup norm), at most ``max_iter`` times.

    ``gamma`` must be in [0, 1) (the backup contracts by ``gamma``). ``values`` (S,) is an optional
    warm start, e.g. the solution for a nearby gamma. Returns a :class:`ValueIterationResult`;
    a run that hits ``max_iter`` warns and has ``converged=False``.
    """
    _check_mdp(mdp)
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    tol = check_positive("tol", tol)
    max_iter = check_int("max_iter", max_iter, low=1)
    v = np.zeros(mdp.n_states) if values is None else np.array(values, dtype=np.float64)
    if v.shape != (mdp.n_states,):
        raise ValueError(f"values must have shape ({mdp.n_states},), got {v.shape}")
    residual, iterations = np.inf, 0
    while iterations < max_iter and residual >= tol:
        v_new = mdp.q_values(v, gamma).max(axis=0)
        residual = float(np.max(np.abs(v_new - v)))
        v = v_new
        iterations += 1
    converged = residual < tol
    if not converged:
        warnings.warn(f"value iteration stopped after max_iter={max_iter} with residual {residual:.2e}",
                      RuntimeWarning, stacklevel=2)
    q = mdp.q_values(v, gamma).T
    return ValueIterationResult(v, q, q.argmax(axis=1), gamma, iterations, converged, residual)


def policy_evaluation(mdp, policy, gamma: float = 0.99, tol: float = 1e-6, max_iter: int = 10_000):
    """``(q_pi, V_pi)`` of ``policy`` by repeating the Bellman expectation backup (Eqs. 4 and 8).

    ``policy`` is action indices (S,) or probabilities (S, A); ``gamma`` in [0, 1).
    """
    _check_mdp(mdp)
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    tol = check_positive("tol", tol)
    max_iter = check_int("max_iter", max_iter, low=1)
    p = _check_policy(policy, mdp.rewards.shape).T
    v = np.zeros(mdp.n_states)
    for _ in range(max_iter):
        v_new = (p * mdp.q_values(v, gamma)).sum(axis=0)
        done = np.max(np.abs(v_new - v)) < tol
        v = v_new
        if done:
            break
    else:
        warnings.warn(f"policy evaluation stopped after max_iter={max_iter}", RuntimeWarning, stacklevel=2)
    return mdp.q_values(v, gamma).T, v


# ----------------------------------------------------------------------------- small tabular worlds
def tabular_value_iteration(next_state, rewards, gamma: float, tol: float = 1e-10, max_iter: int = 100_000):
    """Value iteration on a deterministic tabular MDP: repeat :func:`bellman_backup` (Eq. 6)
    from ``V = 0`` until the sup-norm change is below ``tol``. ``next_state`` (S, A) holds state
    indices, ``rewards`` (S, A) the rewards, ``gamma`` is in [0, 1). Returns ``V*`` (S,)."""
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    tol = check_positive("tol", tol)
    max_iter = check_int("max_iter", max_iter, low=1)
    v, idx, r, _ = _check_tables(np.zeros(np.asarray(rewards).shape[0]), next_state, rewards, None)
    for _ in range(max_iter):
        v_new = (r + gamma * v[idx]).max(axis=1)  # bellman_backup's v, without its checks each sweep
        if np.max(np.abs(v_new - v)) < tol:
            return v_new
        v = v_new
    warnings.warn(f"value iteration stopped after max_iter={max_iter}", RuntimeWarning, stacklevel=2)
    return v


def two_goal_grid(width: int = 7, near: int = 1, far: int = 6, start: int = 3, near_reward: float = 1.0,
                  far_reward: float = 2.0):
    """A corridor of ``width`` cells with the PPS paper's trap in miniature: actions 0 (left), 1 (stay)
    and 2 (right) move one cell (walls hold); arriving in or staying at cell ``near`` pays
    ``near_reward``, at ``far`` pays ``far_reward``, elsewhere 0. Returns ``(next_state, rewards)``,
    both (width, 3), for :func:`tabular_value_iteration`; ``start`` is only checked to be a cell."""
    width = check_int("width", width, low=3)
    near = check_int("near", near, low=0, high=width - 1)
    far = check_int("far", far, low=0, high=width - 1)
    check_int("start", start, low=0, high=width - 1)
    if near == far:
        raise ValueError("near and far must be different cells")
    cells = np.arange(width)
    next_state = np.stack([np.maximum(cells - 1, 0), cells, np.minimum(cells + 1, width - 1)], axis=1)
    pay = np.zeros(width)
    pay[near], pay[far] = check_real("near_reward", near_reward), check_real("far_reward", far_reward)
    return next_state, pay[next_state]


def tabular_policy_iteration(next_state, rewards, gamma: float, max_iter: int = 1000) -> np.ndarray:
    """``V*`` of a deterministic tabular MDP, exactly, by policy iteration (Sutton & Barto, Section 4.3):
    evaluate the policy by solving ``(I - gamma P_pi) V = R_pi``, make it greedy (changing an action
    only where another is better by more than 1e-12, so it cannot cycle on ties), until it is stable.
    A few linear solves, whatever ``gamma``, where value iteration needs ``log(tol) / log(gamma)``
    sweeps (about 5000 at gamma = 0.995). Same arguments as :func:`tabular_value_iteration`."""
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    _, idx, r, _ = _check_tables(np.zeros(np.asarray(rewards).shape[0]), next_state, rewards, None)
    n = r.shape[0]
    rows, pol = np.arange(n), np.zeros(n, dtype=np.int64)
    for _ in range(check_int("max_iter", max_iter, low=1)):
        p = np.zeros((n, n))
        np.add.at(p, (rows, idx[rows, pol]), 1.0)
        v = np.linalg.solve(np.eye(n) - gamma * p, r[rows, pol])
        q = r + gamma * v[idx]
        best = q.argmax(axis=1)
        better = q[rows, best] > q[rows, pol] + 1e-12
        if not better.any():
            return v
        pol = np.where(better, best, pol)
    warnings.warn(f"policy iteration stopped after max_iter={max_iter}", RuntimeWarning, stacklevel=2)
    return v


def greedy_end(next_state, rewards, gamma: float, start: int, steps: int = 200) -> int:
    """The state where the greedy policy of ``V*`` is after ``steps`` steps from ``start`` (ties go
    to the lowest action index). ``V*`` is exact (:func:`tabular_policy_iteration`), so this costs
    the same at every ``gamma``."""
    q, _ = bellman_backup(tabular_policy_iteration(next_state, rewards, gamma), next_state, rewards, gamma)
    s = check_int("start", start, low=0, high=q.shape[0] - 1)
    for _ in range(check_int("steps", steps, low=1)):
        s = int(np.asarray(next_state)[s, int(np.argmax(q[s]))])
    return s


def tabular_switch_gamma(next_state, rewards, start: int, far: int, low: float = 0.01, high: float = 0.995,
                         xtol: float = 1e-5) -> float:
    """The discount at which the greedy policy from ``start`` switches to ending at cell ``far``,
    by bisection on :func:`greedy_end` between ``low`` (not ending at ``far``) and ``high`` (ending
    there). Raises ValueError if the bracket holds no switch."""
    low = check_real("low", low, low=0.0, high=1.0, high_open=True)
    high = check_real("high", high, low=low, high=1.0, low_open=True, high_open=True)
    xtol = check_positive("xtol", xtol)
    if greedy_end(next_state, rewards, low, start) == far or greedy_end(next_state, rewards, high, start) != far:
        raise ValueError(f"the greedy policy must miss cell {far} at gamma = low and reach it at gamma = high")
    while high - low > xtol:
        mid = 0.5 * (low + high)
        if greedy_end(next_state, rewards, mid, start) == far:
            high = mid
        else:
            low = mid
    return 0.5 * (low + high)


# ----------------------------------------------------------------------------- which goal, by gamma
GOALS = {"G1": np.asarray(G1, dtype=np.float64), "G2": np.asarray(G2, dtype=np.float64)}


def goal_of(state, radius: float = 0.5) -> str | None:
    """``"G1"`` or ``"G2"`` if ``state`` (x, xdot) is within ``radius`` of that goal (Euclidean,
    as in the reward of Table 1), else ``None``."""
    s = np.asarray(state, dtype=np.float64).reshape(2)
    for name, g in GOALS.items():
        if np.linalg.norm(s - g) <= radius:
            return name
    return None


def goal_phrase(goal: str | None) -> str:
    """Where a policy ends, in words, from :func:`goal_of`'s answer: ``"goes to G1"``, ``"goes to
    G2"`` or ``"reaches neither goal"`` (never ``"goes to None"``)."""
    if goal is None:
        return "reaches neither goal"
    if goal not in GOALS:
        raise ValueError(f"goal must be one of {', '.join(GOALS)} or None, got {goal!r}")
    return f"goes to {goal}"


@dataclass
class GammaSweep:
    """For each of ``gammas``: the ``goal`` the greedy policy from ``start`` ends at (``None`` if
    neither), ``value`` V*(start), and the final state ``end`` (n, 2) of the rollout."""

    gammas: np.ndarray
    goals: list
    values: np.ndarray
    ends: np.ndarray
    start: tuple

    def switch(self) -> tuple[float, float] | None:
        """``(last gamma going to G1, first gamma going to G2)`` at the first G1 -> G2 change."""
        for k in range(1, len(self.gammas)):
            if self.goals[k - 1] == "G1" and self.goals[k] == "G2":
                return float(self.gammas[k - 1]), float(self.gammas[k])
        return None


def _solve_goal(mdp, gamma, start, steps, tol, warm):
    vi = value_iteration(mdp, gamma, tol=tol, max_iter=100_000, values=warm)
    states, _, _ = mdp.greedy_rollout(vi.values, gamma, start, steps)
    return vi, goal_of(states[-1]), states[-1]


def gamma_sweep(mdp, gammas, start=(0.0, 0.0), steps: int = 300, tol: float = 1e-6, progress: bool = False):
    """Solve ``mdp`` by value iteration for each of ``gammas`` (ascending, each in [0, 1), warm
    started from the previous one) and record which goal the greedy policy from ``start`` reaches
    after ``steps`` steps of the true dynamics. Returns a :class:`GammaSweep`."""
    _check_mdp(mdp)
    g = np.asarray(gammas, dtype=np.float64).ravel()
    if g.size < 1 or np.any(np.diff(g) <= 0):
        raise ValueError("gammas must be a non-empty, strictly increasing sequence")
    for k, gk in enumerate(g):
        check_real(f"gammas[{k}]", gk, low=0.0, high=1.0, high_open=True)
    it = g
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(g, desc="gamma sweep")
    goals, values, ends, warm = [], [], [], None
    for gk in it:
        vi, goal, end = _solve_goal(mdp, float(gk), start, steps, tol, warm)
        warm = vi.values
        goals.append(goal)
        values.append(float(mdp.interpolate(vi.values, start)))
        ends.append(end)
    return GammaSweep(g, goals, np.array(values), np.array(ends), tuple(float(c) for c in start))


def switch_gamma(mdp, low: float, high: float, start=(0.0, 0.0), steps: int = 300, xtol: float = 1e-3,
                 tol: float = 1e-6) -> float:
    """The gamma at which the greedy policy from ``start`` switches from G1 to G2, by bisection
    between ``low`` (going to G1) and ``high`` (going to G2), to within ``xtol``. Returns the
    midpoint of the final bracket. Raises ValueError if the bracket does not hold a switch."""
    _check_mdp(mdp)
    low = check_real("low", low, low=0.0, high=1.0, high_open=True)
    high = check_real("high", high, low=low, high=1.0, low_open=True, high_open=True)
    xtol = check_positive("xtol", xtol)
    vi_lo, goal_lo, _ = _solve_goal(mdp, low, start, steps, tol, None)
    vi_hi, goal_hi, _ = _solve_goal(mdp, high, start, steps, tol, None)
    if goal_lo != "G1" or goal_hi != "G2":
        raise ValueError(f"low must lead to G1 and high to G2, got {goal_lo} at {low} and {goal_hi} at {high}")
    while high - low > xtol:
        mid = 0.5 * (low + high)
        vi, goal, _ = _solve_goal(mdp, mid, start, steps, tol, vi_lo.values)
        if goal == "G2":
            high = mid
        else:
            low, vi_lo = mid, vi
    return 0.5 * (low + high)


# ----------------------------------------------------------------------------- finite horizon
@dataclass
class FiniteHorizonResult:
    """Undiscounted finite-horizon DP: ``values[t]`` is the optimal return of the remaining
    ``horizon - t`` steps at each node (``values[horizon] = 0``), ``policy[t]`` the optimal action
    index at step ``t``."""

    mdp: DiscreteDoubleIntegrator
    values: np.ndarray
    policy: np.ndarray
    horizon: int

    def value(self, state, t: int = 0) -> float:
        """The DP's optimal return of steps ``t .. horizon - 1`` from the continuous ``state``."""
        return float(self.mdp.interpolate(self.values[t], state))

    def rollout(self, start=(0.0, 0.0)):
        """Run the DP policy through :class:`~pathrl.envs.double_integrator.DoubleIntegratorEnv`
        from ``start``: at each step the action maximising reward plus the interpolated value of
        the remaining steps, at the env's actual state. Returns ``(return, states (horizon + 1, 2))``
        with the env's own rewards."""
        mdp = self.mdp
        lim = mdp.limits
        env = DoubleIntegratorEnv(dt=mdp.dt, u_max=lim.u_max, x_max=lim.x_max, v_max=lim.v_max,
                                  max_episode_steps=self.horizon)
        env.reset(seed=0)
        env.state = np.asarray(start, dtype=np.float64).reshape(2).copy()
        total, states = 0.0, [env.state.copy()]
        for t in range(self.horizon):
            a = int(np.argmax(mdp.lookahead(self.values[t + 1], env.state, 1.0)))
            _, r, _, _, _ = env.step(np.array([mdp.actions[a] / lim.u_max]))
            total += r
            states.append(env.state.copy())
        return total, np.array(states)


def finite_horizon_dp(mdp, horizon: int = 100) -> FiniteHorizonResult:
    """Backward induction of the undiscounted Bellman optimality equation over ``horizon`` steps
    (``V_T = 0``, ``V_t = max_a R + V_{t+1}[next]``), the finite-horizon form of Eq. 6 with the
    PPS paper's 100-step episodes."""
    _check_mdp(mdp)
    horizon = check_int("horizon", horizon, low=1)
    values = np.zeros((horizon + 1, mdp.n_states))
    policy = np.zeros((horizon, mdp.n_states), dtype=np.int16)
    for t in range(horizon - 1, -1, -1):
        q = mdp.q_values(values[t + 1], 1.0)
        policy[t] = q.argmax(axis=0)
        values[t] = q.max(axis=0)
    return FiniteHorizonResult(mdp, values, policy, horizon)


@functools.lru_cache(maxsize=8)
def _optimal_return(start, horizon, n_x, n_v, actions, dt, limits):
    fh = finite_horizon_dp(discretise(n_x, n_v, actions, dt, limits), horizon)
    return fh.value(start)


def _check_start(start, limits) -> np.ndarray:
    """``start`` as a float64 pair inside ``limits``' state box, with clear errors."""
    s = np.asarray(start, dtype=np.float64).reshape(-1)
    if s.shape != (2,) or not np.all(np.isfinite(s)):
        raise ValueError(f"start must be a finite state (x, xdot), got {start!r}")
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a pathrl.envs.double_integrator.Limits, got {limits!r}")
    if np.any(np.abs(s) > limits.state_high):
        raise ValueError(f"start must lie in the state box |x| <= {limits.x_max}, |xdot| <= {limits.v_max}")
    return s


def optimal_return(start=(0.0, 0.0), horizon: int = 100, n_x: int = 1601, n_v: int = 51, actions: int = 5,
                   dt: float = 0.1, limits: Limits = DEFAULT_LIMITS) -> float:
    """The optimal undiscounted ``horizon``-step return of the double integrator from ``start``.

    Finite-horizon DP (:func:`finite_horizon_dp`) on an ``n_x`` x ``n_v`` barycentric grid with
    ``actions`` forces; the PPS reproduction draws it as the ceiling of the return box plot
    (Figure 3 of the PPS paper: 100-step evaluation episodes from (0, 0)). Cached per arguments;
    the default grid takes about 0.6 s.

    Accuracy (measured, from (0, 0)): interpolation smears the sharp reward peaks, so the DP value
    is a slight underestimate that rises as the grid is refined in x (the x step matters, the
    velocity step hardly): 106.9 on 101 x 51, 114.46 on 801 x 101, 114.77 on the default 1601 x 51,
    114.89 on 2001 x 101. The DP policy run through the env earns 115.42 on the default grid
    (0.6% above the DP value); see tests/test_bellman.py.
    """
    s = _check_start(start, limits)
    horizon = check_int("horizon", horizon, low=1)
    actions = check_int("actions", actions, low=2)
    return _optimal_return(tuple(s.tolist()), horizon, check_int("n_x", n_x, low=3), check_int("n_v", n_v, low=3),
                           actions, check_positive("dt", dt), limits)


# ----------------------------------------------------------------------------- trajectory optimisation
def _smooth_return_and_grad(u, start, eps, dt, limits):
    """The ``len(u)``-step return from ``start`` of the unclipped double integrator, with each goal
    distance smoothed to ``sqrt(d^2 + eps^2)``, and its gradient in ``u`` (physical forces)."""
    n = len(u)
    k = np.arange(n)
    v = start[1] + dt * np.cumsum(u)
    x = start[0] + start[1] * dt * (k + 1) + dt * dt * (np.cumsum(np.cumsum(u)) - 0.5 * np.cumsum(u))
    r, drx, drv = np.full(n, -np.inf), np.zeros(n), np.zeros(n)
    for g, w in ((G1, 1.0), (G2, 2.0)):
        d = np.sqrt((x - g[0]) ** 2 + (v - g[1]) ** 2 + eps * eps)
        term = w * (1.0 - np.tanh(d))
        pick = term > r
        c = -w * (1.0 - np.tanh(d) ** 2) / d
        drx, drv = np.where(pick, c * (x - g[0]), drx), np.where(pick, c * (v - g[1]), drv)
        r = np.maximum(r, term)
    # x_m = ... + dt^2 sum_{j<=m} (m - j + 1/2) u_j,  v_m = ... + dt sum_{j<=m} u_j
    sx = np.cumsum(drx[::-1])[::-1]
    smx = np.cumsum((drx * k)[::-1])[::-1]
    grad = dt * dt * (smx - k * sx + 0.5 * sx) + dt * np.cumsum(drv[::-1])[::-1]
    return float(r.sum()), grad


@functools.lru_cache(maxsize=8)
def _trajectory_optimum(start, horizon, dt, limits):
    from scipy.optimize import minimize

    env = DoubleIntegratorEnv(dt=dt, u_max=limits.u_max, x_max=limits.x_max, v_max=limits.v_max,
                              max_episode_steps=horizon)
    # start from full force towards G2 and back, and refine as the smoothing shrinks
    u = np.r_[np.linspace(1.0, -1.0, horizon // 2), np.zeros(horizon - horizon // 2)] * limits.u_max
    for eps in (0.1, 0.01, 1e-3, 1e-4):
        res = minimize(lambda z, e=eps: tuple(-a for a in _smooth_return_and_grad(z, start, e, dt, limits)), u,
                       jac=True, method="L-BFGS-B", bounds=[(-limits.u_max, limits.u_max)] * horizon,
                       options=dict(maxiter=20_000, ftol=1e-15, gtol=1e-12))
        u = res.x
    env.reset(seed=0)
    env.state = np.asarray(start, dtype=np.float64)
    total = 0.0
    for a in u / limits.u_max:
        _, r, _, _, _ = env.step(np.array([a], dtype=np.float32))
        total += r
    return total, tuple(u.tolist())


def trajectory_optimal_return(start=(0.0, 0.0), horizon: int = 100, dt: float = 0.1,
                              limits: Limits = DEFAULT_LIMITS) -> float:
    """The best ``horizon``-step return from ``start`` found by trajectory optimisation, checked
    in the env: the ``horizon`` forces optimised by L-BFGS-B on the return (goal distances smoothed
    by ``sqrt(d^2 + eps^2)``, eps shrunk from 0.1 to 1e-4, exact gradient), then played through
    :class:`~pathrl.envs.double_integrator.DoubleIntegratorEnv`, whose own return is what this
    gives. It is achievable, so a lower bound on the optimum; the ceiling of Figure 3's box plot.

    Accuracy (measured from (0, 0), 100 steps): 115.422 from three different initial guesses
    (this one, bang-bang, the DP policy's forces), and the DP policy on the 1601 x 51 grid played
    through the env earns 115.422 too (:meth:`FiniteHorizonResult.rollout`); the DP values
    themselves rise towards it as the grid is refined (114.46, 114.77, 114.89: :func:`optimal_return`).
    So the ceiling is 115.4, exact to 0.1 as far as these independent solvers tell. Cached per
    arguments; about 2-10 s.
    """
    s = _check_start(start, limits)
    horizon = check_int("horizon", horizon, low=1)
    return _trajectory_optimum(tuple(s.tolist()), horizon, check_positive("dt", dt), limits)[0]
