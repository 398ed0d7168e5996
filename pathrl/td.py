"""Temporal-difference learning on the discretised double integrator: TD(0) and Q-learning.

Value iteration (:mod:`pathrl.bellman`) needs the model: every backup reads the whole transition
table. TD methods learn the same values from sampled transitions ``(s, a, r, s')`` alone, one at a
time, as an agent meets them. References are to Sutton & Barto, *Reinforcement Learning: An
Introduction* (2nd ed., 2018):

- the TD error ``delta = R + gamma V(S') - V(S)`` (Eq. 6.5);
- TD(0) prediction ``V(S) <- V(S) + alpha delta`` (Eq. 6.2, the box "Tabular TD(0)");
- Q-learning ``Q(S, A) <- Q(S, A) + alpha [R + gamma max_a Q(S', a) - Q(S, A)]`` (Eq. 6.8), with an
  epsilon-greedy behaviour policy (Section 2.2, 5.4).

A terminated transition has no future (``V(S') = 0`` in the target); a transition cut by a time
limit is not terminated and keeps its bootstrap (Section 3.4 on episodic tasks, and the
termination/truncation pitfall in DESIGN.md). The double integrator never terminates, so its
100-step episodes end by truncation only.

The environment for the learners is the MDP that value iteration solves: from grid node ``s``
under force ``a`` the next node is drawn among the (up to three) barycentric nodes around the exact
next state with their interpolation weights as probabilities (:func:`sample_next`). Its expected
backup is exactly :func:`pathrl.bellman.value_iteration`'s, so Q-learning's fixed point is the same
``Q*`` and the two can be compared number for number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pathrl import bellman
from pathrl._checks import check_int, check_real

__all__ = [
    "td_error",
    "td0_update",
    "q_learning_update",
    "epsilon_greedy",
    "sample_next",
    "td0_prediction",
    "q_learning",
    "greedy_value",
    "greedy_rollout",
    "exact_value",
    "TD0Result",
    "QLearningResult",
]


# ----------------------------------------------------------------------------- one-step updates
def td_error(value, reward, next_value, terminated, gamma: float):
    """The TD error of Sutton & Barto's Eq. 6.5, ``delta = R + gamma (1 - terminated) V(S') - V(S)``.

    Broadcasts over arrays; ``terminated`` is a bool (or 0/1) per transition. ``gamma`` in [0, 1].
    """
    g = check_real("gamma", gamma, low=0.0, high=1.0)
    done = np.asarray(terminated, dtype=np.float64)
    if np.any((done != 0) & (done != 1)):
        raise ValueError("terminated must hold booleans (or 0/1)")
    delta = np.asarray(reward, np.float64) + g * (1.0 - done) * np.asarray(next_value, np.float64) - np.asarray(
        value, np.float64)
    return float(delta) if delta.ndim == 0 else delta


def _check_index(name: str, value, n: int) -> int:
    return check_int(name, value, low=0, high=n - 1)


def td0_update(values, state, reward, next_state, terminated, alpha: float, gamma: float) -> np.ndarray:
    """One tabular TD(0) update (Sutton & Barto, Eq. 6.2) on a copy of ``values`` (S,):

    ``V(S) <- V(S) + alpha [R + gamma (1 - terminated) V(S') - V(S)]``.

    ``state`` and ``next_state`` are indices, ``alpha`` in (0, 1], ``gamma`` in [0, 1]. Returns the
    new table; ``values`` is left unchanged.
    """
    v = np.array(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"values must be 1-D (one value per state), got shape {v.shape}")
    s, s2 = _check_index("state", state, v.size), _check_index("next_state", next_state, v.size)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
    v[s] += alpha * td_error(v[s], reward, v[s2], terminated, gamma)
    return v


def q_learning_update(q, state, action, reward, next_state, terminated, alpha: float, gamma: float) -> np.ndarray:
    """One Q-learning update (Sutton & Barto, Eq. 6.8) on a copy of ``q`` (S, A):

    ``Q(S, A) <- Q(S, A) + alpha [R + gamma (1 - terminated) max_a Q(S', a) - Q(S, A)]``.

    The target uses the *greedy* next action whatever the behaviour policy does next: Q-learning is
    off-policy. Returns the new table; ``q`` is left unchanged.
    """
    table = np.array(q, dtype=np.float64)
    if table.ndim != 2:
        raise ValueError(f"q must be 2-D (states, actions), got shape {table.shape}")
    n_s, n_a = table.shape
    s, s2 = _check_index("state", state, n_s), _check_index("next_state", next_state, n_s)
    a = _check_index("action", action, n_a)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
    table[s, a] += alpha * td_error(table[s, a], reward, table[s2].max(), terminated, gamma)
    return table


def epsilon_greedy(q_row, epsilon: float, rng: np.random.Generator) -> int:
    """An epsilon-greedy action (Sutton & Barto, Section 2.2): a uniformly random action with
    probability ``epsilon``, else the greedy one (ties to the lowest index)."""
    eps = check_real("epsilon", epsilon, low=0.0, high=1.0)
    row = np.asarray(q_row, dtype=np.float64).ravel()
    if row.size < 1:
        raise ValueError("q_row must hold at least one action value")
    if rng.random() < eps:
        return int(rng.integers(row.size))
    return int(np.argmax(row))


def sample_next(mdp, state: int, action: int, rng: np.random.Generator) -> int:
    """A next grid node of ``(state, action)`` in ``mdp`` (a :class:`pathrl.bellman.DiscreteDoubleIntegrator`),
    drawn with the interpolation weights as probabilities: the stochastic MDP whose expected backup is
    value iteration's."""
    w = mdp.weights[state, action]
    k = int(np.searchsorted(np.cumsum(w), rng.random() * w.sum(), side="right"))
    return int(mdp.next_state[state, action, min(k, w.size - 1)])


# ----------------------------------------------------------------------------- learners
def _check_learning(mdp, gamma, episodes, steps, alpha):
    bellman._check_mdp(mdp)
    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    episodes = check_int("episodes", episodes, low=1)
    steps = check_int("steps", steps, low=1)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
    return gamma, episodes, steps, alpha


def _start_node(mdp, start) -> int:
    idx, w = mdp.locate(np.asarray(start, dtype=np.float64).reshape(2))
    return int(idx[int(np.argmax(w))])


class _Sampler:
    """Fast draws from ``mdp``'s transition weights, on plain Python lists (the learners' inner
    loops run per transition, where NumPy's per-call overhead would dominate)."""

    def __init__(self, mdp):
        cum = np.cumsum(mdp.weights, axis=-1)
        self.cum = (cum / cum[..., -1:]).tolist()
        self.next_state = mdp.next_state.tolist()
        self.rewards = mdp.rewards.tolist()

    def step(self, s: int, a: int, u: float):
        cum, k = self.cum[s][a], 0
        while k < len(cum) - 1 and u >= cum[k]:
            k += 1
        return self.next_state[s][a][k], self.rewards[s][a]


@dataclass
class TD0Result:
    """TD(0) estimates ``values`` (S,) of a fixed policy after each of ``checkpoints`` episodes, the
    exact ``true_values`` (by :func:`pathrl.bellman.policy_evaluation`) and the RMS error over the
    states the learner visited, ``rms_error`` (one per checkpoint)."""

    values: np.ndarray
    true_values: np.ndarray
    checkpoints: np.ndarray
    rms_error: np.ndarray
    visited: np.ndarray


def td0_prediction(mdp, policy, gamma: float = 0.9, episodes: int = 200, steps: int = 100, alpha: float = 0.1,
                   seed: int = 0, exploring_starts: bool = True, checkpoints: int = 10) -> TD0Result:
    """Tabular TD(0) (Sutton & Barto, Eq. 6.2) of a fixed ``policy`` (action index per state) on
    ``mdp``, from ``episodes`` truncated episodes of ``steps`` steps (bootstrapped at the cut), each
    from a uniformly random node (``exploring_starts``) or from (0, 0). Compared at ``checkpoints``
    evenly spaced episodes with the exact ``V_pi``."""
    gamma, episodes, steps, alpha = _check_learning(mdp, gamma, episodes, steps, alpha)
    pol = np.asarray(policy)
    if pol.shape != (mdp.n_states,) or not np.issubdtype(pol.dtype, np.integer):
        raise ValueError(f"policy must be an integer action index per state, shape ({mdp.n_states},)")
    if pol.min() < 0 or pol.max() >= mdp.n_actions:
        raise ValueError(f"policy must hold action indices in [0, {mdp.n_actions - 1}]")
    checkpoints = check_int("checkpoints", checkpoints, low=1)
    _, v_true = bellman.policy_evaluation(mdp, pol, gamma)
    rng = np.random.default_rng(seed)
    sampler, v = _Sampler(mdp), [0.0] * mdp.n_states
    visited = np.zeros(mdp.n_states, dtype=bool)
    pol_list = pol.tolist()
    marks = set(np.linspace(1, episodes, min(checkpoints, episodes)).round().astype(int).tolist())
    origin = _start_node(mdp, (0.0, 0.0))
    out_marks, errors = [], []
    for ep in range(1, episodes + 1):
        s = int(rng.integers(mdp.n_states)) if exploring_starts else origin
        for u in rng.random(steps).tolist():
            s2, r = sampler.step(s, pol_list[s], u)
            visited[s] = True
            v[s] += alpha * (r + gamma * v[s2] - v[s])  # never terminated: bootstrap (Eq. 6.2)
            s = s2
        if ep in marks:
            out_marks.append(ep)
            err = np.asarray(v)[visited] - v_true[visited]
            errors.append(float(np.sqrt(np.mean(err**2))))
    return TD0Result(np.asarray(v), v_true, np.array(out_marks), np.array(errors), visited)


def greedy_value(mdp, q, gamma: float, start=(0.0, 0.0)) -> tuple[float, str | None]:
    """The exact discounted value at ``start`` of the greedy policy of ``q`` (S, A) on ``mdp``
    (:func:`exact_value`, on the tabular MDP), and the goal reached by that policy's rollout from
    ``start`` through the true dynamics (:func:`greedy_rollout`; ``None`` if neither)."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(f"q must have shape ({mdp.n_states}, {mdp.n_actions}), got {q.shape}")
    return exact_value(mdp, q.argmax(axis=1), gamma, start), bellman.goal_of(greedy_rollout(mdp, q, start)[-1])


def exact_value(mdp, policy, gamma: float, start=(0.0, 0.0)) -> float:
    """``V_pi(start)`` of a deterministic ``policy`` (action index per node) on ``mdp``, by solving
    the Bellman expectation equation ``(I - gamma P_pi) V = R_pi`` exactly (a sparse solve)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    gamma = check_real("gamma", gamma, low=0.0, high=1.0, high_open=True)
    pol = np.asarray(policy)
    if pol.shape != (mdp.n_states,) or not np.issubdtype(pol.dtype, np.integer):
        raise ValueError(f"policy must be an integer action index per state, shape ({mdp.n_states},)")
    nodes = np.arange(mdp.n_states)
    p_pi = mdp.transitions[pol * mdp.n_states + nodes]
    v = spsolve(sp.identity(mdp.n_states, format="csc") - gamma * p_pi.tocsc(), mdp.rewards[nodes, pol])
    return float(v[_start_node(mdp, start)])


def greedy_rollout(mdp, q, start=(0.0, 0.0), steps: int = 300) -> np.ndarray:
    """The states (steps + 1, 2) of the greedy policy of ``q`` run from ``start`` through the true
    (continuous) dynamics, acting on ``q`` interpolated between the grid nodes."""
    from pathrl.envs.double_integrator import dynamics

    q = np.asarray(q, dtype=np.float64)
    s = np.asarray(start, dtype=np.float64).reshape(2)
    states = [s]
    for _ in range(check_int("steps", steps, low=1)):
        idx, w = mdp.locate(s)
        a = int(np.argmax(w @ q[idx]))
        s = dynamics(s, mdp.actions[a], mdp.dt, mdp.limits)
        states.append(s)
    return np.array(states)


@dataclass
class QLearningResult:
    """Q-learning's table ``q`` (S, A) and, after each of ``checkpoints`` episodes, the exact value at
    (0, 0) of its greedy policy (``greedy_values``) and that policy's goal (``goals``); ``v_star`` is
    value iteration's V*(0, 0) on the same MDP, ``returns`` each training episode's undiscounted
    return, ``visits`` the (S,) visit counts."""

    q: np.ndarray
    gamma: float
    alpha: float
    epsilon: float
    exploring_starts: bool
    checkpoints: np.ndarray
    greedy_values: np.ndarray
    goals: list
    v_star: float
    returns: np.ndarray
    visits: np.ndarray

    @property
    def goal(self) -> str | None:
        return self.goals[-1]

    @property
    def gap(self) -> float:
        """``V*(0, 0)`` minus the final greedy policy's value there (0 when it is optimal)."""
        return float(self.v_star - self.greedy_values[-1])

    def summary(self) -> str:
        starts = "exploring starts" if self.exploring_starts else "every episode from (0, 0)"
        return (f"Q-learning, alpha = {self.alpha:g}, epsilon = {self.epsilon:g}, {starts}: after "
                f"{self.checkpoints[-1]} episodes the greedy policy is worth {self.greedy_values[-1]:.3f} at (0, 0) "
                f"(V* = {self.v_star:.3f}) and {bellman.goal_phrase(self.goal)}; it visited "
                f"{100 * np.mean(self.visits > 0):.0f}% of the states")


def q_learning(mdp, gamma: float = 0.97, episodes: int = 500, steps: int = 100, alpha: float = 0.5,
               epsilon: float = 0.1, seed: int = 0, exploring_starts: bool = False, checkpoints: int = 12,
               start=(0.0, 0.0)) -> QLearningResult:
    """Tabular Q-learning (Sutton & Barto, Eq. 6.8, the box "Q-learning (off-policy TD control)")
    on ``mdp`` with an epsilon-greedy behaviour policy, ``episodes`` episodes of ``steps`` steps
    truncated by the time limit (so every update bootstraps), starting at ``start`` or, with
    ``exploring_starts``, at a uniformly random node. Q starts at 0. At ``checkpoints`` evenly spaced
    episodes the greedy policy is evaluated exactly (:func:`greedy_value`). Seeded: the same
    arguments give the same table."""
    gamma, episodes, steps, alpha = _check_learning(mdp, gamma, episodes, steps, alpha)
    epsilon = check_real("epsilon", epsilon, low=0.0, high=1.0)
    checkpoints = check_int("checkpoints", checkpoints, low=1)
    v_star = float(bellman.value_iteration(mdp, gamma).values[_start_node(mdp, start)])
    rng = np.random.default_rng(seed)
    sampler = _Sampler(mdp)
    q = [[0.0] * mdp.n_actions for _ in range(mdp.n_states)]
    visits = [0] * mdp.n_states
    marks = set(np.linspace(1, episodes, min(checkpoints, episodes)).round().astype(int).tolist())
    origin, n_a = _start_node(mdp, start), mdp.n_actions
    out_marks, values, goals, returns = [], [], [], np.zeros(episodes)
    for ep in range(episodes):
        s = int(rng.integers(mdp.n_states)) if exploring_starts else origin
        draws = zip(rng.random(steps).tolist(), rng.integers(n_a, size=steps).tolist(), rng.random(steps).tolist())
        total = 0.0
        for explore, random_a, u in draws:
            row = q[s]
            a = random_a if explore < epsilon else row.index(max(row))  # epsilon-greedy, ties to the lowest
            s2, r = sampler.step(s, a, u)
            visits[s] += 1
            row[a] += alpha * (r + gamma * max(q[s2]) - row[a])  # Eq. 6.8; truncated episodes bootstrap
            total += r
            s = s2
        returns[ep] = total
        if ep + 1 in marks:
            value, goal = greedy_value(mdp, np.array(q), gamma, start)
            out_marks.append(ep + 1)
            values.append(value)
            goals.append(goal)
    return QLearningResult(np.array(q), gamma, alpha, epsilon, bool(exploring_starts), np.array(out_marks),
                           np.array(values), goals, v_star, returns, np.array(visits))
