"""Finite-horizon QP steering for the LQR-RRT of the PPS paper (Section 2).

"In contrast to [5] quadratic programming-based finite-horizon steering is used to extend the
tree" (PPS paper, Section 2). From a tree node ``x0`` toward a sampled state ``x*``, over ``H``
steps of the ZOH double integrator (Table 1), in the normalised action ``w = u / u_max``::

    minimise    sum_{k=1..H} ||L (x_k - x*)||^2 + rho ||w||^2 + mu ||s||^2
    subject to  x_{k+1} = Ad x_k + Bd u_max w_k,   x_0 = x0,
                |w_k| <= 1,
                |D x_k| <= 1 + s_k,   s_k >= 0          (soft state box, D = diag(1/x_max, 1/v_max))

``L`` is a Cholesky factor of the state weight ``Q`` (by default Bryson's scaling of
:func:`pathrl.control.lqr.scaled_weights`, so position and velocity errors count alike). The
state box is soft: near a wall at speed no control stays inside it, and hard bounds would make
the QP infeasible; the slack ``s`` is priced by ``mu`` instead.

Two forms of the same QP, with the same interface (``.solve(x0, target) -> u``, shape ``(H,)``,
physical force):

* :class:`CvxpySteering` builds the problem once with cvxpy ``Parameter``s (DPP). cvxpy
  canonicalises it once into Clarabel's conic QP, whose cost vector ``q`` and right-hand side
  ``b`` are affine in the parameters ``(x0, x*)`` (DPP guarantees it) while ``P`` and ``A`` stay
  fixed; each solve computes ``q`` and ``b`` from that affine map and hands them to one Clarabel
  solver (:class:`_CanonicalQP`), which is what ``problem.solve()`` does minus its per-solve
  bookkeeping. ``solve_reference`` is ``problem.solve()`` itself, and ``solve_rebuilt`` builds
  the problem anew each time, for the benchmark.
  The cost uses ``sum_squares(L @ (x - x*))``: ``quad_form`` also passes ``is_dpp()`` but makes
  cvxpy recompile on every solve.
* :class:`CondensedSteering` eliminates the states (``X = Phi x0 + Gamma w``) and calls OSQP
  directly, updating only the linear cost and the bounds between solves.
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_int, check_positive
from pathrl.control.lqr import check_weight, double_integrator_model, scaled_weights
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits

#: Default weight rho on ||w||^2 (w = u / u_max) relative to the scaled tracking error.
DEFAULT_RHO = 1e-3
#: Default price mu of the squared slack of the soft state box.
DEFAULT_SLACK_WEIGHT = 1e3


class _Steering:
    """What both forms share: arguments, the discrete model and the input checks."""

    def __init__(
        self,
        horizon: int = 10,
        dt: float = 0.1,
        limits: Limits = DEFAULT_LIMITS,
        Q=None,
        rho: float = DEFAULT_RHO,
        slack_weight: float = DEFAULT_SLACK_WEIGHT,
    ):
        self.horizon = check_int("horizon", horizon, low=1)
        self.dt = check_positive("dt", dt)
        if not isinstance(limits, Limits):
            raise ValueError(f"limits must be a pathrl.envs.double_integrator.Limits, got {limits!r}")
        self.limits = limits
        self.Q = scaled_weights(limits)[0] if Q is None else check_weight("Q", Q, 2)
        self.rho = check_positive("rho", rho)
        self.slack_weight = check_positive("slack_weight", slack_weight)
        model = double_integrator_model(self.dt)
        self.Ad = np.asarray(model.A, dtype=np.float64)
        self.Bd = np.asarray(model.B, dtype=np.float64)
        #: ||L d||^2 = d^T Q d
        self.L = np.linalg.cholesky(self.Q).T
        #: the state box as |D x| <= 1
        self.D = np.diag(1.0 / limits.state_high)
        #: solves that ended short of the solver's own tolerance (their controls are still used)
        self.n_inexact = 0

    def check_state(self, name: str, value) -> np.ndarray:
        """``value`` as a float64 ``(2,)`` state inside the box, else ValueError naming ``name``."""
        lo, hi = self.limits.state_low, self.limits.state_high
        try:
            a = np.asarray(value, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a state [x, xdot], got {value!r}") from None
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be a finite state [x, xdot] of shape (2,), got {value!r}")
        if np.any(a < lo - 1e-9) or np.any(a > hi + 1e-9):
            raise ValueError(
                f"{name} must be inside the state box x in [{lo[0]}, {hi[0]}], "
                f"xdot in [{lo[1]}, {hi[1]}], got {a.tolist()}"
            )
        return a

    def _check(self, x0, target) -> tuple[np.ndarray, np.ndarray]:
        return self.check_state("x0", x0), self.check_state("target", target)

    def _controls(self, w) -> np.ndarray:
        if w is None or not np.all(np.isfinite(w)):
            raise RuntimeError(f"{type(self).__name__}: the QP solver returned no solution")
        return self.limits.u_max * np.clip(np.asarray(w, dtype=np.float64).reshape(-1), -1.0, 1.0)

    def solve(self, x0, target) -> np.ndarray:
        """Controls ``u`` (physical force, shape ``(H,)``) steering ``x0`` toward ``target``.

        Both must be finite states inside the box, else ValueError.
        """
        return self.solve_unchecked(*self._check(x0, target))

    def solve_unchecked(self, x0: np.ndarray, target: np.ndarray) -> np.ndarray:
        """:meth:`solve` for float64 ``(2,)`` states already known to be in the box (the RRT's)."""
        raise NotImplementedError  # pragma: no cover - each form implements it


class _CanonicalQP:
    """A DPP cvxpy problem, canonicalised once for Clarabel and re-solved with Clarabel's own API.

    ``problem.solve()`` re-applies the parameters to cvxpy's parametrised program, rebuilds the
    solver's sparse matrices, updates the cached solver and maps the solution back, on every
    solve: over half its time for this small QP (``benchmarks/rrt.py``). Here cvxpy's
    ``get_problem_data`` is asked once per parameter entry, which gives the affine maps
    ``q = q0 + Jq p`` and ``b = b0 + Jb p`` of the parameter vector ``p`` (checked at a random
    ``p``), and the constant ``P`` and ``A`` (checked equal across the probes). Each solve then
    updates ``q`` and ``b`` in one Clarabel solver, made at the first solve with cvxpy's settings,
    as cvxpy's own warm-started solve does, and reads the variable's entries from the solution.
    """

    def __init__(self, problem, parameters, variable, rng_seed: int = 0):
        import clarabel
        import cvxpy as cp
        import scipy.sparse as sp
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL, dims_to_solver_cones

        sizes = [p.size for p in parameters]
        n_p = sum(sizes)

        def data_at(vec):
            start = 0
            for par, size in zip(parameters, sizes):
                par.value = np.reshape(vec[start:start + size], par.shape)
                start += size
            data, _, _ = problem.get_problem_data(solver=cp.CLARABEL)
            return data

        base = data_at(np.zeros(n_p))
        self.P = sp.triu(base[cp.settings.P]).tocsc()  # as cvxpy's CLARABEL.solve_via_data
        self.A = base[cp.settings.A].tocsc()
        self.q0 = np.asarray(base[cp.settings.C], dtype=np.float64).copy()
        self.b0 = np.asarray(base[cp.settings.B], dtype=np.float64).copy()
        self.Jq, self.Jb = np.zeros((self.q0.size, n_p)), np.zeros((self.b0.size, n_p))
        for j in range(n_p):
            d = data_at(np.eye(n_p)[j])
            if (abs(sp.triu(d[cp.settings.P]) - self.P).max() != 0.0
                    or abs(d[cp.settings.A] - self.A).max() != 0.0):
                raise ValueError("the problem's P or A depends on its parameters: not a fixed-matrix QP")
            self.Jq[:, j] = d[cp.settings.C] - self.q0
            self.Jb[:, j] = d[cp.settings.B] - self.b0
        probe = np.random.default_rng(rng_seed).uniform(-1.0, 1.0, n_p)
        d = data_at(probe)
        if not (np.allclose(d[cp.settings.C], self.q(probe), rtol=1e-12, atol=1e-12)
                and np.allclose(d[cp.settings.B], self.b(probe), rtol=1e-12, atol=1e-12)):
            raise ValueError("the problem's q or b is not affine in its parameters")  # pragma: no cover
        cols = base["param_prob"].var_id_to_col
        self._cols = slice(cols[variable.id], cols[variable.id] + variable.size)
        self._cones = dims_to_solver_cones(base[CLARABEL.DIMS])
        self._settings = CLARABEL.parse_solver_opts(False, {})  # cvxpy's defaults: verbose off
        self._status = CLARABEL.STATUS_MAP
        self._clarabel = clarabel
        self._solver = None

    def q(self, p: np.ndarray) -> np.ndarray:
        return self.q0 + self.Jq @ p

    def b(self, p: np.ndarray) -> np.ndarray:
        return self.b0 + self.Jb @ p

    def solve(self, p: np.ndarray) -> tuple[str, np.ndarray | None]:
        """cvxpy's status name and the variable's value (None without a solution) at parameters ``p``."""
        import cvxpy as cp

        q, b = self.q(p), self.b(p)
        if self._solver is None:
            self._solver = self._clarabel.DefaultSolver(self.P, q, self.A, b, self._cones, self._settings)
        else:
            self._solver.update(q=q, b=b)
        sol = self._solver.solve()
        status = self._status.get(str(sol.status), cp.settings.SOLVER_ERROR)
        x = np.asarray(sol.x)[self._cols] if status in cp.settings.SOLUTION_PRESENT else None
        return status, x


class CvxpySteering(_Steering):
    """The steering QP in cvxpy, built once with Parameters (DPP) and re-solved.

    ``solver`` is any installed cvxpy QP solver; the default, Clarabel, is an interior-point
    method that prints nothing and needs no tolerance tuning. With Clarabel, :meth:`solve`
    re-solves cvxpy's canonical form directly (:class:`_CanonicalQP`); :meth:`solve_reference`
    is the same QP through ``problem.solve()``. See the module docstring for the QP.
    """

    def __init__(self, horizon: int = 10, dt: float = 0.1, limits: Limits = DEFAULT_LIMITS, Q=None,
                 rho: float = DEFAULT_RHO, slack_weight: float = DEFAULT_SLACK_WEIGHT,
                 solver: str = "CLARABEL"):
        super().__init__(horizon, dt, limits, Q, rho, slack_weight)
        import cvxpy as cp

        if solver not in cp.installed_solvers():
            raise ValueError(f"solver must be one of {cp.installed_solvers()}, got {solver!r}")
        self.solver = solver
        self._x0 = cp.Parameter(2, name="x0")
        self._target = cp.Parameter(2, name="target")
        self.problem, self._w = self._build(self._x0, self._target)
        self._canonical = (_CanonicalQP(self.problem, [self._x0, self._target], self._w)
                           if solver == "CLARABEL" else None)

    def _build(self, x0, target):
        """The QP for ``x0`` and ``target`` (cvxpy Parameters, or constants for a one-off problem)."""
        import cvxpy as cp

        H = self.horizon
        X = cp.Variable((H + 1, 2), name="x")
        w = cp.Variable(H, name="w")
        s = cp.Variable((H, 2), nonneg=True, name="slack")
        ones = np.ones((H, 1))
        err = X[1:, :] - ones @ cp.reshape(target, (1, 2), order="C")
        cost = (
            cp.sum_squares(err @ self.L.T)
            + self.rho * cp.sum_squares(w)
            + self.slack_weight * cp.sum_squares(s)
        )
        constraints = [
            X[0, :] == x0,
            X[1:, :] == X[:-1, :] @ self.Ad.T + cp.reshape(w, (H, 1), order="C") @ (self.limits.u_max * self.Bd.T),
            cp.abs(w) <= 1.0,
            cp.abs(X[1:, :] @ self.D) <= 1.0 + s,
        ]
        return cp.Problem(cp.Minimize(cost), constraints), w

    def is_dpp(self) -> bool:
        return self.problem.is_dpp()

    def solve_unchecked(self, x0, target) -> np.ndarray:
        if self._canonical is None:
            return self._solve_with_cvxpy(x0, target)
        status, w = self._canonical.solve(np.concatenate((x0, target)))
        self.n_inexact += status != "optimal"
        return self._controls(w)

    def _solve_with_cvxpy(self, x0, target) -> np.ndarray:
        self._x0.value = x0
        self._target.value = target
        self.problem.solve(solver=self.solver, warm_start=True)
        self.n_inexact += self.problem.status != "optimal"
        return self._controls(self._w.value)

    def solve_reference(self, x0, target) -> np.ndarray:
        """:meth:`solve` through cvxpy's ``problem.solve()`` on the Parameters: the reference that
        the direct path is tested against, and the path of solvers other than Clarabel."""
        return self._solve_with_cvxpy(*self._check(x0, target))

    def solve_rebuilt(self, x0, target) -> np.ndarray:
        """The same QP built from scratch with constants, then solved: the slow, naive way."""
        x0, target = self._check(x0, target)
        problem, w = self._build(x0, target)
        problem.solve(solver=self.solver)
        return self._controls(w.value)


class CondensedSteering(_Steering):
    """The steering QP with the states eliminated, solved by OSQP (or DAQP) called directly.

    With ``X = Phi x0 + Gamma w`` (stacked ``x_1..x_H``) and ``G = Lbar Gamma``, the decision
    vector is ``z = [w; s]`` and the QP is ``min 0.5 z^T P z + q^T z`` s.t. ``l <= A z <= u``, where
    only ``q``, ``l`` and ``u`` depend on ``(x0, target)``, linearly. ``solver="osqp"`` (default, a
    cvxpy dependency) keeps one OSQP workspace, updates ``q, l, u`` in place and warm-starts from
    the last solution; polishing is off (it would print "Polishing not needed") and ``eps`` is
    tight enough to match :class:`CvxpySteering` to about 1e-4. ``solver="daqp"`` uses the dense
    active-set solver DAQP if it is installed (about 5x faster here, exact to round-off).
    """

    def __init__(self, horizon: int = 10, dt: float = 0.1, limits: Limits = DEFAULT_LIMITS, Q=None,
                 rho: float = DEFAULT_RHO, slack_weight: float = DEFAULT_SLACK_WEIGHT,
                 solver: str = "osqp", eps: float = 1e-6, max_iter: int = 20_000):
        super().__init__(horizon, dt, limits, Q, rho, slack_weight)
        if solver not in ("osqp", "daqp"):
            raise ValueError(f"solver must be 'osqp' or 'daqp', got {solver!r}")
        self.solver = solver
        eps = check_positive("eps", eps)
        max_iter = check_int("max_iter", max_iter, low=1)
        H, n_s = self.horizon, 2 * self.horizon
        # Phi: (2H, 2) stacked Ad^k, k = 1..H; Gamma: (2H, H) with block (k, j) = Ad^(k-j) Bd u_max.
        powers = [np.eye(2)]
        for _ in range(H):
            powers.append(self.Ad @ powers[-1])
        self.Phi = np.vstack(powers[1:])
        self.Gamma = np.zeros((2 * H, H))
        for k in range(H):
            for j in range(k + 1):
                self.Gamma[2 * k:2 * k + 2, j] = (powers[k - j] @ self.Bd)[:, 0] * self.limits.u_max
        Lbar = np.kron(np.eye(H), self.L)
        Dbar = np.kron(np.eye(H), self.D)
        G = Lbar @ self.Gamma
        # q_w = 2 G^T Lbar (Phi x0 - 1 (x) target) = Mx x0 + Mt target; D X = DPhi x0 + DG w.
        self._Mx = 2.0 * G.T @ Lbar @ self.Phi
        self._Mt = -2.0 * G.T @ Lbar @ np.tile(np.eye(2), (H, 1))
        self._DPhi = Dbar @ self.Phi
        DG = Dbar @ self.Gamma
        self._n = H + n_s
        self.P = np.zeros((self._n, self._n))
        self.P[:H, :H] = 2.0 * (G.T @ G + self.rho * np.eye(H))
        self.P[H:, H:] = 2.0 * self.slack_weight * np.eye(n_s)
        I_s = np.eye(n_s)
        self.A = np.block([
            [np.eye(H), np.zeros((H, n_s))],          # |w| <= 1
            [np.zeros((n_s, H)), I_s],                # s >= 0
            [DG, -I_s],                               # D x - s <= 1
            [DG, I_s],                                # D x + s >= -1
        ])
        big = 1e30  # "no bound" for both solvers
        self._l0 = np.concatenate([-np.ones(H), np.zeros(n_s), np.full(n_s, -big), -np.ones(n_s)])
        self._u0 = np.concatenate([np.ones(H), np.full(n_s, big), np.ones(n_s), np.full(n_s, big)])
        self._rows_hi = slice(self._n, self._n + n_s)
        self._rows_lo = slice(self._n + n_s, self._n + 2 * n_s)
        if solver == "osqp":
            import osqp
            import scipy.sparse as sp

            self._osqp = osqp.OSQP()
            self._osqp.setup(
                sp.csc_matrix(np.triu(self.P)), np.zeros(self._n), sp.csc_matrix(self.A),
                self._l0.copy(), self._u0.copy(),
                verbose=False, polishing=False, eps_abs=eps, eps_rel=eps, max_iter=max_iter,
                adaptive_rho=True, adaptive_rho_interval=25, warm_starting=True,
            )
        else:
            try:
                import daqp
            except ImportError:
                raise ValueError("solver='daqp' needs the daqp package (pip install daqp)") from None
            self._daqp = daqp
            # DAQP takes the first n bounds as simple bounds on z: the |w| <= 1 and s >= 0 rows.
            self._A_general = np.ascontiguousarray(self.A[self._n:])

    def solve_unchecked(self, x0, target) -> np.ndarray:
        H = self.horizon
        q = np.zeros(self._n)
        q[:H] = self._Mx @ x0 + self._Mt @ target
        Dfree = self._DPhi @ x0                       # the scaled states with w = 0
        lower, upper = self._l0.copy(), self._u0.copy()
        upper[self._rows_hi] = 1.0 - Dfree
        lower[self._rows_lo] = -1.0 - Dfree
        if self.solver == "osqp":
            self._osqp.update(q=q, l=lower, u=upper)
            res = self._osqp.solve(raise_error=False)
            z, solved = res.x, res.info.status_val == 1  # OSQP_SOLVED
        else:
            z, _, flag, _ = self._daqp.solve(self.P, q, self._A_general, upper, lower)
            z, solved = (z if flag > 0 else None), flag > 0
        self.n_inexact += not solved
        return self._controls(None if z is None else z[:H])


STEERING_KINDS = {"condensed": CondensedSteering, "cvxpy": CvxpySteering}


def make_steering(kind: str = "condensed", horizon: int = 10, dt: float = 0.1,
                  limits: Limits = DEFAULT_LIMITS, **kwargs) -> _Steering:
    """A steering QP of ``kind`` ``"condensed"`` (OSQP directly, fast) or ``"cvxpy"`` (DPP).

    Extra keyword arguments (``Q``, ``rho``, ``slack_weight``, ``solver`` for cvxpy, ``eps`` for
    the condensed form) go to the class.
    """
    if kind not in STEERING_KINDS:
        raise ValueError(f"kind must be one of {sorted(STEERING_KINDS)}, got {kind!r}")
    return STEERING_KINDS[kind](horizon=horizon, dt=dt, limits=limits, **kwargs)
