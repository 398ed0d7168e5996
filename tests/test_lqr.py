"""LQR of the double integrator (PPS paper, Table 1) with python-control."""

import numpy as np
import pytest
import scipy.linalg

from pathrl.control.lqr import (
    cost_to_go,
    double_integrator_model,
    lqr,
    nearest_by_cost,
    scaled_weights,
)
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits, dynamics


def test_model_is_zoh_of_table1_and_matches_env_dynamics():
    m = double_integrator_model(0.1)
    assert m.dt == 0.1
    np.testing.assert_allclose(m.A, [[1.0, 0.1], [0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(m.B, [[0.005], [0.1]], atol=1e-12)
    # away from the limits the env's dynamics is the same linear map
    rng = np.random.default_rng(0)
    X = rng.uniform([-5, -1], [5, 1], size=(50, 2))
    u = rng.uniform(-1, 1, size=50)
    np.testing.assert_allclose(dynamics(X, u), X @ np.asarray(m.A).T + u[:, None] * np.asarray(m.B).T,
                               atol=1e-12)


def test_scaled_weights_follow_the_ranges():
    Q, R = scaled_weights(Limits(u_max=2.0, x_max=4.0, v_max=0.5))
    np.testing.assert_allclose(Q, np.diag([1 / 16, 4.0]))
    np.testing.assert_allclose(R, [[0.25]])


def test_lqr_solves_the_riccati_equation_and_stabilises():
    res = lqr()
    A, B = np.asarray(res.model.A), np.asarray(res.model.B)
    S_ref = scipy.linalg.solve_discrete_are(A, B, res.Q, res.R)
    np.testing.assert_allclose(res.S, S_ref, rtol=1e-8)
    K_ref = np.linalg.solve(B.T @ S_ref @ B + res.R, B.T @ S_ref @ A)
    np.testing.assert_allclose(res.K, K_ref, rtol=1e-8)
    assert np.all(np.abs(np.linalg.eigvals(A - B @ res.K)) < 1.0)
    C = res.cholesky
    np.testing.assert_allclose(C @ C.T, res.S, rtol=1e-12)


def test_cost_to_go_is_vectorised_quadratic_form():
    S = lqr().S
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(4, 3, 2)), rng.normal(size=(4, 3, 2))
    c = cost_to_go(x, y, S)
    assert c.shape == (4, 3)
    d = x[2, 1] - y[2, 1]
    assert c[2, 1] == pytest.approx(d @ S @ d)
    assert np.all(cost_to_go(x, x, S) == 0.0)
    assert np.all(c > 0)


def test_nearest_by_cost_uses_the_metric_not_euclid():
    S = np.diag([1.0, 100.0])
    nodes = np.array([[0.0, 0.5], [2.0, 0.0]])
    q = np.zeros(2)
    assert nearest_by_cost(nodes, q, np.eye(2)) == 0      # Euclid: 0.5 < 2
    assert nearest_by_cost(nodes, q, S) == 1              # LQR metric: 4 < 25


def test_scaling_changes_the_metric():
    # unscaled weights make position dominate; scaled ones weigh velocity error of the box alike
    S_scaled = lqr().S
    S_unit = lqr(Q=np.eye(2), R=np.eye(1)).S
    ratio = lambda S: S[1, 1] / S[0, 0]  # noqa: E731
    assert ratio(S_scaled) > ratio(S_unit)


@pytest.mark.parametrize("Q", [np.diag([1.0, 0.0]), np.diag([1.0, -1.0]), [[1.0, 2.0], [0.0, 1.0]], np.eye(3),
                               [[np.nan, 0], [0, 1]]])
def test_bad_Q_raises(Q):
    with pytest.raises(ValueError, match="Q"):
        lqr(Q=Q)


@pytest.mark.parametrize("R", [0.0, -1.0, [[0.0]], np.eye(2)])
def test_bad_R_raises(R):
    with pytest.raises(ValueError, match="R"):
        lqr(R=R)


@pytest.mark.parametrize("dt", [0.0, -0.1, float("nan")])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt"):
        double_integrator_model(dt)


def test_bad_limits_raises():
    with pytest.raises(ValueError, match="limits"):
        scaled_weights((1.0, 10.0, 2.5))
    assert scaled_weights(DEFAULT_LIMITS)[0][0, 0] == pytest.approx(0.01)
