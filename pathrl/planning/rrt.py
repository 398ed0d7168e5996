"""LQR-RRT exploration of the double integrator: the planner half of Planning for Policy Search.

PPS paper, Section 2: an LQR-RRT (Perez et al., reference [5]) "create[s] a tree of data
D = {(s, a, r, s'), ...} from which [SAC] learns a policy", with "quadratic programming-based
finite-horizon steering" to extend the tree, and "all the environment interaction data created
by RRT are used as training data". One iteration, read top to bottom in :func:`grow_lqr_rrt`:

1. sample a state ``x_rand`` uniformly in the state box (Table 1);
2. pick the nearest node by the LQR cost-to-go ``(x_rand - x)^T S (x_rand - x)``
   (:mod:`pathrl.control.lqr`). With ``S = C C^T`` this is the Euclidean distance between
   ``C^T x`` and ``C^T x_rand``, so a KD-tree on the transformed coordinates answers it;
3. steer from that node toward ``x_rand`` with the H-step QP (:mod:`pathrl.planning.steering`);
4. execute the QP's controls through the env's own
   :func:`~pathrl.envs.double_integrator.dynamics`; every step is a transition carrying the env's
   reward (:func:`~pathrl.envs.rewards.two_goal_reward` of the next state), and every state
   reached becomes a node, whose parent is the state it was reached from.

The tree stops at a budget of env steps (1e5 in the paper's Section 3). ``batch`` samples
(default 8) are drawn at once and extended from the same tree, and their trajectories are
simulated together, one vectorised dynamics call per step: a batched RRT whose extensions within a
batch do not see each other's new nodes. ``batch=1`` is the plain sequential RRT; it reaches the
same coverage (86.3% against 85.9% at 1e5 steps, seed 0) but spends about 1.5 s more in 1e5
single-state NumPy calls.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pathrl._checks import check_int, check_positive
from pathrl.control.lqr import lqr
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits, dynamics
from pathrl.envs.rewards import G1, G2, two_goal_reward
from pathrl.planning.steering import _Steering, make_steering

#: Version of the .npz layout written by :meth:`TransitionDataset.save`.
FORMAT_VERSION = 1

_ARRAYS = ("states", "actions", "rewards", "next_states", "parents")


@dataclass
class TransitionDataset:
    """Transitions ``(s, a, r, s')`` of an exploration run, with the tree that produced them.

    Arrays (float64 unless noted), ``N`` transitions:

    * ``states (N, 2)``, ``next_states (N, 2)``: ``[x, xdot]`` before and after the step;
    * ``actions (N, 1)``: in the policy scale [-1, 1], i.e. ``u / u_max``, as SB3 stores them;
    * ``rewards (N,)``: the env's reward of ``next_states``;
    * ``parents (N,)`` int64: the tree. Node 0 is the root (the start state) and node ``i + 1``
      is ``next_states[i]``; ``parents[i]`` is the node ``states[i]`` is, so
      ``nodes[parents] == states`` and ``parents[i] <= i``.

    Metadata: ``seed`` (-1 when the run got a Generator), ``dt``, ``horizon``, ``limits`` and
    ``steering``. The env never terminates, so every transition has ``terminated == False``.
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_states: np.ndarray
    parents: np.ndarray
    seed: int = -1
    dt: float = 0.1
    horizon: int = 10
    limits: Limits = field(default_factory=lambda: DEFAULT_LIMITS)
    steering: str = "condensed"

    def __post_init__(self):
        self.states = np.asarray(self.states, dtype=np.float64)
        self.actions = np.asarray(self.actions, dtype=np.float64)
        self.rewards = np.asarray(self.rewards, dtype=np.float64)
        self.next_states = np.asarray(self.next_states, dtype=np.float64)
        self.parents = np.asarray(self.parents)
        n = len(self.rewards) if self.rewards.ndim == 1 else -1
        expected = {"states": (n, 2), "actions": (n, 1), "rewards": (n,), "next_states": (n, 2),
                    "parents": (n,)}
        for name, shape in expected.items():
            arr = getattr(self, name)
            if arr.shape != shape or n < 0:
                raise ValueError(f"{name} must have shape {shape} (N = len(rewards)), got {arr.shape}")
        if not np.issubdtype(self.parents.dtype, np.integer):
            raise ValueError(f"parents must be integers, got dtype {self.parents.dtype}")
        self.parents = self.parents.astype(np.int64)
        if n and (self.parents.min() < 0 or np.any(self.parents > np.arange(n))):
            raise ValueError("parents[i] must be in [0, i] (node i + 1 is next_states[i])")
        if n and not np.array_equal(self.nodes[self.parents], self.states):
            raise ValueError("states must equal nodes[parents]: the tree and the transitions disagree")
        if n and np.any(np.abs(self.actions) > 1.0 + 1e-12):
            raise ValueError("actions must be in the policy scale [-1, 1]")
        self.seed = int(self.seed)
        self.dt = check_positive("dt", self.dt)
        self.horizon = check_int("horizon", self.horizon, low=1)
        if not isinstance(self.limits, Limits):
            raise ValueError(f"limits must be a Limits, got {self.limits!r}")
        self.steering = str(self.steering)

    def __len__(self) -> int:
        return len(self.rewards)

    @property
    def nodes(self) -> np.ndarray:
        """All tree nodes, ``(N + 1, 2)``: the root, then ``next_states``."""
        root = self.states[:1] if len(self) else np.zeros((1, 2))
        return np.concatenate([root, self.next_states])

    @property
    def terminated(self) -> np.ndarray:
        """``(N,)`` all False: the double integrator never terminates (Table 1 of the PPS paper)."""
        return np.zeros(len(self), dtype=bool)

    def save(self, path) -> None:
        """Write the dataset to one compressed ``.npz`` file (NumPy adds ``.npz`` if missing)."""
        np.savez_compressed(
            path,
            format_version=np.int64(FORMAT_VERSION),
            **{name: getattr(self, name) for name in _ARRAYS},
            seed=np.int64(self.seed),
            dt=np.float64(self.dt),
            horizon=np.int64(self.horizon),
            limits=np.array([self.limits.u_max, self.limits.x_max, self.limits.v_max]),
            steering=np.array(self.steering),
        )

    @classmethod
    def load(cls, path) -> TransitionDataset:
        """Read a file written by :meth:`save`.

        A truncated or corrupt file, one with missing keys or arrays of the wrong shape raises
        ValueError naming the file and the problem; a missing file raises FileNotFoundError.
        """
        try:
            with np.load(path, allow_pickle=False) as f:
                missing = [k for k in ("format_version", *_ARRAYS, "seed", "dt", "horizon", "limits",
                                       "steering") if k not in f.files]
                if missing:
                    raise ValueError(f"missing entries {missing}")
                version = int(f["format_version"])
                if version != FORMAT_VERSION:
                    raise ValueError(f"format_version is {version}, this pathrl reads {FORMAT_VERSION}")
                data = {k: f[k] for k in _ARRAYS}
                lim = f["limits"]
                if lim.shape != (3,):
                    raise ValueError(f"limits must have shape (3,), got {lim.shape}")
                meta = dict(seed=int(f["seed"]), dt=float(f["dt"]), horizon=int(f["horizon"]),
                            limits=Limits(u_max=float(lim[0]), x_max=float(lim[1]), v_max=float(lim[2])),
                            steering=str(f["steering"]))
            return cls(**data, **meta)
        except FileNotFoundError:
            raise
        except (ValueError, OSError, EOFError, KeyError, TypeError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path} is not a valid TransitionDataset file: {e}") from None


class _GrowingKDTree:
    """Nearest neighbours among points that keep arriving: a KD-tree over most of them plus a
    brute-force buffer of the newest, rebuilt when the buffer outgrows ``rebuild_fraction`` of
    the tree (so the total rebuild cost stays a small multiple of one build)."""

    def __init__(self, capacity: int, min_buffer: int = 512, rebuild_fraction: float = 0.125):
        self.points = np.empty((capacity, 2))
        self.sq_norms = np.empty(capacity)
        self.n = 0
        self._tree = None
        self._n_tree = 0
        self.min_buffer = min_buffer
        self.rebuild_fraction = rebuild_fraction

    def add(self, pts: np.ndarray) -> None:
        k = len(pts)
        self.points[self.n:self.n + k] = pts
        self.sq_norms[self.n:self.n + k] = np.einsum("ij,ij->i", pts, pts)
        self.n += k
        if self.n - self._n_tree > max(self.min_buffer, self.rebuild_fraction * self._n_tree):
            self._tree = cKDTree(self.points[:self.n])
            self._n_tree = self.n

    def query(self, q: np.ndarray) -> np.ndarray:
        """Index of the nearest point for each row of ``q`` (``(B, 2) -> (B,)``)."""
        rows = np.arange(len(q))
        if self._tree is not None:
            best_d, best_i = self._tree.query(q)
            best_d = best_d**2
        else:
            best_d, best_i = np.full(len(q), np.inf), np.zeros(len(q), dtype=np.int64)
        if self.n > self._n_tree:
            lo, hi = self._n_tree, self.n
            # |q - b|^2 = |b|^2 - 2 q.b + |q|^2; the |q|^2 term is added back for the winner only.
            d2 = self.sq_norms[lo:hi][None, :] - 2.0 * (q @ self.points[lo:hi].T)
            j = np.argmin(d2, axis=1)
            dj = d2[rows, j] + np.einsum("ij,ij->i", q, q)
            best_i = np.where(dj < best_d, lo + j, best_i)
        return np.asarray(best_i, dtype=np.int64)


def grow_lqr_rrt(
    n_steps: int = 100_000,
    seed: int | np.random.Generator = 0,
    horizon: int = 10,
    steering: str | _Steering = "condensed",
    dt: float = 0.1,
    limits: Limits = DEFAULT_LIMITS,
    progress: bool = False,
    start=(0.0, 0.0),
    batch: int = 8,
    Q=None,
    **steering_kwargs,
) -> TransitionDataset:
    """Grow an LQR-RRT for ``n_steps`` env steps and return its transitions (PPS paper, Sec. 2).

    ``steering`` is ``"condensed"`` or ``"cvxpy"`` (see :func:`~pathrl.planning.steering.make_steering`;
    extra keyword arguments such as ``rho`` go to it) or a steering object built with the same
    ``dt`` and ``limits``. ``Q`` weighs the state error in both the LQR metric and the QP (default:
    scaled to the state box). The run is deterministic for a given ``seed`` (an int, or a
    Generator to draw from). ``progress=True`` shows a tqdm bar over env steps. See the module
    docstring for the algorithm and ``batch``.
    """
    n_steps = check_int("n_steps", n_steps, low=1)
    batch = check_int("batch", batch, low=1)
    if isinstance(seed, np.random.Generator):
        rng, seed_meta = seed, -1
    else:
        seed_meta = check_int("seed", seed, low=0)
        rng = np.random.default_rng(seed_meta)
    if isinstance(steering, str):
        steer = make_steering(steering, horizon=horizon, dt=dt, limits=limits, Q=Q, **steering_kwargs)
        kind = steering
    elif isinstance(steering, _Steering):
        if steering.dt != dt or steering.limits != limits:
            raise ValueError("a steering object must have the same dt and limits as the RRT")
        steer, kind = steering, type(steering).__name__
    else:
        raise ValueError(f"steering must be 'condensed', 'cvxpy' or a steering object, got {steering!r}")
    H = steer.horizon
    x_start = steer.check_state("start", start)
    low, high = limits.state_low, limits.state_high

    # LQR metric: (x - y)^T S (x - y) = ||(x - y) @ C||^2 with S = C C^T.
    C = lqr(dt=dt, limits=limits, Q=steer.Q).cholesky

    nodes = np.empty((n_steps + 1, 2))
    parents = np.empty(n_steps, dtype=np.int64)
    actions = np.empty(n_steps)
    nodes[0] = x_start
    index = _GrowingKDTree(n_steps + 1)
    index.add(nodes[:1] @ C)
    n = 0  # transitions so far; nodes[: n + 1] are filled

    from tqdm.auto import tqdm

    with tqdm(total=n_steps, disable=not progress, unit="step", desc="LQR-RRT") as bar:
        while n < n_steps:
            # 1. sample, 2. nearest by cost-to-go, 3. steer
            n_traj = min(batch, math.ceil((n_steps - n) / H))
            targets = rng.uniform(low, high, size=(n_traj, 2))
            near = index.query(targets @ C)
            U = np.stack([steer.solve_unchecked(nodes[i], t) for i, t in zip(near, targets)])  # (n_traj, H)
            # 4. execute through the env's dynamics, all trajectories of the batch at once
            X = np.empty((n_traj, H, 2))
            x = nodes[near]
            for k in range(H):
                x = dynamics(x, U[:, k], dt, limits)
                X[:, k] = x
            m = min(n_traj * H, n_steps - n)  # keep whole trajectories, the last one maybe cut
            idx = n + 1 + np.arange(n_traj * H).reshape(n_traj, H)  # node index of each new state
            par = np.concatenate([near[:, None], idx[:, :-1]], axis=1)
            nodes[n + 1:n + 1 + m] = X.reshape(-1, 2)[:m]
            parents[n:n + m] = par.reshape(-1)[:m]
            actions[n:n + m] = U.reshape(-1)[:m] / limits.u_max
            index.add(nodes[n + 1:n + 1 + m] @ C)
            n += m
            bar.update(m)

    next_states = nodes[1:]
    return TransitionDataset(
        states=nodes[parents],
        actions=actions[:, None],
        rewards=two_goal_reward(next_states, G1, G2),
        next_states=next_states,
        parents=parents,
        seed=seed_meta,
        dt=dt,
        horizon=H,
        limits=limits,
        steering=kind,
    )
