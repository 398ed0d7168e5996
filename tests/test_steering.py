"""QP steering of the LQR-RRT (PPS paper, Section 2): DPP, both forms agree, soft state box."""

import warnings

import numpy as np
import pytest

from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits, dynamics
from pathrl.planning.steering import CondensedSteering, CvxpySteering, make_steering

LOW, HIGH = DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high
# near the walls at full speed: no control keeps these inside a hard state box
WALL_CASES = [((9.9, 2.5), (-5.0, 0.0)), ((-9.99, -2.5), (9.0, 2.5)), ((9.0, 2.5), (10.0, 2.5)),
              ((-8.5, -2.5), (-10.0, 0.0))]


def _pairs(n, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(LOW, HIGH), rng.uniform(LOW, HIGH)) for _ in range(n)] + WALL_CASES


def _rollout(x0, u):
    xs, x = [], np.asarray(x0, dtype=float)
    for uk in u:
        x = dynamics(x, uk)
        xs.append(x)
    return np.array(xs)


def test_cvxpy_form_is_dpp_and_never_warns_over_repeated_solves():
    st = CvxpySteering(horizon=10)
    assert st.is_dpp()
    programs = set()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for x0, t in _pairs(15):
            st.solve(x0, t)
            st.solve_reference(x0, t)  # problem.solve() on the Parameters: the readable form
            # cvxpy's cached parametrised program (internal): None when it recompiles, as it does
            # with quad_form(x - p, Q); one and the same object when the solves reuse it
            programs.add(id(st.problem._cache.param_prog) if st.problem._cache.param_prog is not None else None)
    assert len(programs) == 1 and None not in programs
    msgs = [str(w.message) for w in caught]
    assert not [m for m in msgs if "DPP" in m], msgs
    assert not msgs, msgs  # nor any other warning (e.g. "Solution may be inaccurate")


def test_condensed_and_cvxpy_give_the_same_controls():
    c, d = make_steering("condensed", horizon=10), make_steering("cvxpy", horizon=10)
    diffs = [np.abs(c.solve(x0, t) - d.solve(x0, t)).max() for x0, t in _pairs(40, seed=1)]
    assert max(diffs) < 1e-3, max(diffs)


@pytest.mark.parametrize("horizon,seed", [(10, 7), (4, 8), (25, 9)])
def test_direct_clarabel_path_matches_problem_solve(horizon, seed):
    # solve() hands cvxpy's canonical QP to Clarabel itself; solve_reference() is problem.solve()
    # on the same Parameters. Two objects, so each keeps its own warm-started solver.
    fast, ref = CvxpySteering(horizon=horizon), CvxpySteering(horizon=horizon)
    assert fast._canonical is not None
    for x0, t in _pairs(30, seed=seed):
        np.testing.assert_allclose(fast.solve(x0, t), ref.solve_reference(x0, t), rtol=0, atol=1e-6)
    assert fast.n_inexact == ref.n_inexact


def test_direct_path_is_the_qp_it_was_canonicalised_from():
    # the affine maps of q and b reproduce cvxpy's own data at a new parameter value, exactly
    import cvxpy as cp

    st = CvxpySteering(horizon=6)
    x0, t = np.array([3.0, -1.0]), np.array([-7.5, 2.0])
    st._x0.value, st._target.value = x0, t
    data, _, _ = st.problem.get_problem_data(solver=cp.CLARABEL)
    p = np.concatenate((x0, t))
    np.testing.assert_allclose(st._canonical.q(p), data[cp.settings.C], rtol=0, atol=1e-12)
    np.testing.assert_allclose(st._canonical.b(p), data[cp.settings.B], rtol=0, atol=1e-12)


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_other_cvxpy_solvers_go_through_problem_solve():
    st, ref = CvxpySteering(horizon=6, solver="OSQP"), CvxpySteering(horizon=6)
    assert st._canonical is None
    for x0, t in _pairs(3, seed=10):  # OSQP through cvxpy stops at its default, looser tolerance
        np.testing.assert_allclose(st.solve(x0, t), ref.solve(x0, t), atol=1e-2)


def test_rebuilt_cvxpy_problem_is_the_same_qp():
    d = CvxpySteering(horizon=6)
    for x0, t in _pairs(5, seed=2):
        np.testing.assert_allclose(d.solve_rebuilt(x0, t), d.solve(x0, t), atol=1e-6)


def test_daqp_condensed_agrees_when_installed():
    pytest.importorskip("daqp")
    a, b = CondensedSteering(solver="daqp"), CondensedSteering(solver="osqp")
    for x0, t in _pairs(30, seed=3):
        np.testing.assert_allclose(a.solve(x0, t), b.solve(x0, t), atol=1e-3)


@pytest.mark.parametrize("kind", ["condensed", "cvxpy"])
def test_feasible_and_bounded_near_the_walls(kind):
    st = make_steering(kind, horizon=10)
    for x0, t in WALL_CASES:
        u = st.solve(x0, t)
        assert u.shape == (10,) and np.all(np.isfinite(u))
        assert np.all(np.abs(u) <= DEFAULT_LIMITS.u_max)
    # heading into the right wall at full speed: brake
    assert st.solve((9.5, 2.5), (0.0, 0.0))[0] == pytest.approx(-1.0, abs=1e-3)


def _qp_cost(st, pred, x0, t, w):
    """The steering QP's objective for normalised controls ``w``, states by the linear model."""
    X = (pred.Phi @ x0 + pred.Gamma @ w).reshape(-1, 2)
    err = (X - t) @ st.L.T
    slack = np.maximum(0.0, np.abs(X @ st.D) - 1.0)
    return (err**2).sum() + st.rho * (w**2).sum() + st.slack_weight * (slack**2).sum()


@pytest.mark.parametrize("kind", ["condensed", "cvxpy"])
def test_steering_is_optimal_for_its_qp(kind):
    st, pred = make_steering(kind, horizon=10), CondensedSteering(horizon=10)
    rng = np.random.default_rng(4)
    for x0, t in _pairs(15, seed=4):
        x0, t = np.asarray(x0, dtype=float), np.asarray(t, dtype=float)
        best = _qp_cost(st, pred, x0, t, st.solve(x0, t) / DEFAULT_LIMITS.u_max)
        others = [np.zeros(10), np.ones(10), -np.ones(10), *rng.uniform(-1, 1, size=(20, 10))]
        assert all(best <= _qp_cost(st, pred, x0, t, w) * (1 + 1e-5) + 1e-5 for w in others)
    # through the env's dynamics: a velocity reachable within the horizon is reached, and the
    # position moves the right way (a 1 s horizon cannot cover much of the 20 m box)
    for t in ([0.5, 0.5], [-0.5, -0.5]):
        final = _rollout((0.0, 0.0), st.solve((0.0, 0.0), t))[-1]
        assert abs(final[1] - t[1]) < 0.05 and np.sign(final[0]) == np.sign(t[0])


def test_condensed_prediction_matches_the_env_dynamics_inside_the_box():
    st = CondensedSteering(horizon=8)
    x0, t = np.array([1.0, 0.5]), np.array([2.0, -0.5])
    u = st.solve(x0, t)
    pred = (st.Phi @ x0 + st.Gamma @ (u / DEFAULT_LIMITS.u_max)).reshape(8, 2)
    np.testing.assert_allclose(pred, _rollout(x0, u), atol=1e-12)


def test_controls_are_in_physical_units():
    lim = Limits(u_max=3.0)
    for kind in ("condensed", "cvxpy"):
        u = make_steering(kind, horizon=5, limits=lim).solve((0.0, 0.0), (10.0, 2.5))
        assert u.max() == pytest.approx(3.0, abs=1e-3)


@pytest.mark.parametrize("kind", ["condensed", "cvxpy"])
@pytest.mark.parametrize("kwargs,name", [
    (dict(horizon=0), "horizon"), (dict(horizon=2.5), "horizon"), (dict(Q=np.diag([1.0, 0.0])), "Q"),
    (dict(Q=-np.eye(2)), "Q"), (dict(rho=0.0), "rho"), (dict(slack_weight=-1.0), "slack_weight"),
    (dict(dt=0.0), "dt"),
])
def test_bad_arguments_raise(kind, kwargs, name):
    with pytest.raises(ValueError, match=name):
        make_steering(kind, **kwargs)


@pytest.mark.parametrize("x0,target,name", [
    ((0.0, 0.0), (10.5, 0.0), "target"), ((0.0, 0.0), (0.0, -2.6), "target"), ((0.0, 0.0), (np.nan, 0.0), "target"),
    ((11.0, 0.0), (0.0, 0.0), "x0"), ((0.0, 0.0, 0.0), (0.0, 0.0), "x0"),
])
def test_bad_states_raise(x0, target, name):
    st = make_steering("condensed", horizon=3)
    with pytest.raises(ValueError, match=name):
        st.solve(x0, target)


def test_bad_kind_and_solver_raise():
    with pytest.raises(ValueError, match="kind"):
        make_steering("lqr")
    with pytest.raises(ValueError, match="solver"):
        make_steering("condensed", solver="gurobi")
    with pytest.raises(ValueError, match="solver"):
        make_steering("cvxpy", solver="NOPE")


def test_solvers_print_nothing(capfd):
    # osqp 1.1 writes "Polishing not needed" to fd 1 when polishing is on; notebooks check outputs
    for kind in ("condensed", "cvxpy"):
        st = make_steering(kind, horizon=10)
        for x0, t in _pairs(5, seed=6):
            st.solve(x0, t)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
