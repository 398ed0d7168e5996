"""LQR for the double integrator of the PPS paper (Table 1), with python-control.

The LQR-RRT of Perez et al. (reference [5] of the PPS paper, Section 2) measures the distance
from a tree node ``x`` to a sampled state ``y`` by the infinite-horizon LQR cost-to-go
``(x - y)^T S (x - y)``, where ``S`` solves the discrete algebraic Riccati equation of the
linearised system. Here the system is already linear: the zero-order-hold discretisation of
``Xdot = A X + B u`` with ``A = [[0, 1], [0, 0]]`` and ``B = [0, 1]^T``.

The weights must be scaled to the ranges of the state and the action (Bryson's rule,
``Q_ii = 1 / x_i,max^2``, ``R = 1 / u_max^2``): with unscaled weights position dominates the
metric and the RRT covers about 22% of the state box instead of more than 80%.

Set ``OMP_NUM_THREADS=1`` before NumPy loads (``import pathrl`` does): ``dlqr`` on this 2x2
system is then about 35x faster.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from pathrl._checks import check_positive
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits

#: Continuous-time matrices of Table 1 of the PPS paper.
A_CONT = np.array([[0.0, 1.0], [0.0, 0.0]])
B_CONT = np.array([[0.0], [1.0]])


def check_weight(name: str, M, n: int) -> np.ndarray:
    """Return ``M`` as a float64 ``(n, n)`` symmetric positive definite matrix, else ValueError.

    A scalar is accepted for ``n == 1``. The error names the argument and what is allowed.
    """
    try:
        W = np.array(M, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a symmetric positive definite {n}x{n} matrix, got {M!r}") from None
    if W.ndim == 0 and n == 1:
        W = W.reshape(1, 1)
    if W.shape != (n, n):
        raise ValueError(f"{name} must be a symmetric positive definite {n}x{n} matrix, got shape {W.shape}")
    if not np.all(np.isfinite(W)):
        raise ValueError(f"{name} must be finite, got {W.tolist()}")
    if not np.allclose(W, W.T, rtol=1e-10, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {W.tolist()}")
    W = 0.5 * (W + W.T)
    if np.linalg.eigvalsh(W).min() <= 0.0:
        raise ValueError(
            f"{name} must be positive definite (all eigenvalues > 0), got eigenvalues "
            f"{np.linalg.eigvalsh(W).tolist()}"
        )
    return W


def double_integrator_model(dt: float = 0.1) -> control.StateSpace:
    """The double integrator of Table 1 (PPS paper) as a discrete python-control ``StateSpace``.

    Zero-order hold of ``Xdot = A X + B u`` at step ``dt`` (``control.sample_system``), which
    gives ``Ad = [[1, dt], [0, 1]]`` and ``Bd = [dt^2 / 2, dt]^T``, the same update as
    :func:`pathrl.envs.double_integrator.dynamics` away from the limits. The output is the state.
    """
    dt = check_positive("dt", dt)
    sys_c = control.ss(A_CONT, B_CONT, np.eye(2), np.zeros((2, 1)))
    return control.sample_system(sys_c, dt, method="zoh")


def scaled_weights(limits: Limits = DEFAULT_LIMITS) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, R)`` scaled to the state and action ranges (Bryson's rule).

    ``Q = diag(1 / x_max^2, 1 / v_max^2)`` and ``R = [[1 / u_max^2]]``, so a full-range error in
    position, in velocity and a full-range force all cost 1.
    """
    if not isinstance(limits, Limits):
        raise ValueError(f"limits must be a pathrl.envs.double_integrator.Limits, got {limits!r}")
    Q = np.diag([1.0 / limits.x_max**2, 1.0 / limits.v_max**2])
    R = np.array([[1.0 / limits.u_max**2]])
    return Q, R


@dataclass(frozen=True)
class LQRResult:
    """The discrete LQR of the double integrator: gain ``K`` (u = -K x), Riccati matrix ``S``,
    closed-loop eigenvalues ``E``, the weights used and the discrete model."""

    K: np.ndarray
    S: np.ndarray
    E: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    dt: float
    model: control.StateSpace

    @property
    def cholesky(self) -> np.ndarray:
        """Lower-triangular ``C`` with ``S = C C^T``, so ``(x-y)^T S (x-y) = ||C^T (x-y)||^2``."""
        return np.linalg.cholesky(self.S)


def lqr(dt: float = 0.1, limits: Limits = DEFAULT_LIMITS, Q=None, R=None) -> LQRResult:
    """Discrete LQR (``control.dlqr``) of the ZOH double integrator (PPS paper, Table 1).

    ``Q`` and ``R`` default to :func:`scaled_weights` of ``limits``; given ones must be symmetric
    positive definite (2x2 and 1x1), or ValueError is raised. ``S`` is the solution of the
    discrete algebraic Riccati equation, used as the LQR-RRT distance (Perez et al., [5]).
    """
    model = double_integrator_model(dt)
    Q0, R0 = scaled_weights(limits)
    Q = Q0 if Q is None else check_weight("Q", Q, 2)
    R = R0 if R is None else check_weight("R", R, 1)
    K, S, E = control.dlqr(model, Q, R)
    S = np.asarray(S, dtype=np.float64)
    return LQRResult(
        K=np.asarray(K, dtype=np.float64),
        S=0.5 * (S + S.T),
        E=np.asarray(E),
        Q=Q,
        R=R,
        dt=float(dt),
        model=model,
    )


def cost_to_go(x, y, S) -> np.ndarray:
    """The LQR distance ``(x - y)^T S (x - y)``, vectorised: ``(..., 2), (..., 2) -> (...)``.

    Broadcasts like NumPy, e.g. ``cost_to_go(nodes, query, S)`` for nodes ``(N, 2)`` and one
    query ``(2,)``.
    """
    d = np.asarray(x, dtype=np.float64) - np.asarray(y, dtype=np.float64)
    S = np.asarray(S, dtype=np.float64)
    if d.shape[-1:] != (S.shape[0],) or S.shape != (S.shape[0], S.shape[0]):
        raise ValueError(f"x and y must have shape (..., {S.shape[0]}) matching S {S.shape}, got {d.shape}")
    return np.einsum("...i,ij,...j->...", d, S, d)


def nearest_by_cost(nodes, query, S) -> int:
    """Index of the node with the least LQR cost-to-go to ``query``: ``argmin (n - q)^T S (n - q)``.

    A plain vectorised reference (for tests and exercises); the RRT itself queries a KD-tree on
    coordinates transformed by the Cholesky factor of ``S``.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    if nodes.ndim != 2 or len(nodes) == 0:
        raise ValueError(f"nodes must be a non-empty (N, 2) array, got shape {nodes.shape}")
    return int(np.argmin(cost_to_go(nodes, query, S)))
