"""Tests of pathrl.bellman: returns (Eq. 5), Bellman backups (Eqs. 4-8), the discretised double
integrator, value iteration, the gamma switch and the finite-horizon optimal return."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathrl import bellman as b
from pathrl.envs.double_integrator import DoubleIntegratorEnv, Limits, dynamics
from pathrl.envs.rewards import two_goal_reward


@pytest.fixture(scope="module")
def mdp():
    return b.discretise(101, 51, 3)


# ----------------------------------------------------------------------------- Eq. 5
def test_discounted_return_by_hand():
    assert b.discounted_return([1.0, 1.0, 1.0, 1.0], 0.9) == pytest.approx(1 + 0.9 + 0.81 + 0.729)
    assert b.discounted_return([3.0, 5.0, 7.0], 0.0) == 3.0
    assert b.discounted_return([1.0, 2.0], 1.0) == 3.0


def test_discounted_return_rows_and_returns_to_go_agree():
    r = np.random.default_rng(0).normal(size=(4, 30))
    rows = b.discounted_return(r, 0.95)
    assert rows.shape == (4,)
    for k in range(4):
        g = b.returns_to_go(r[k], 0.95)
        assert g[0] == pytest.approx(rows[k])
        assert g[5] == pytest.approx(b.discounted_return(r[k, 5:], 0.95))


@pytest.mark.parametrize("gamma", [-0.1, 1.5, float("nan"), "0.9"])
def test_discounted_return_bad_gamma(gamma):
    with pytest.raises(ValueError, match="gamma"):
        b.discounted_return([1.0], gamma)


def test_discounted_return_bad_rewards():
    with pytest.raises(ValueError, match="rewards"):
        b.discounted_return([1.0, np.nan], 0.9)
    with pytest.raises(ValueError, match="rewards"):
        b.discounted_return(1.0, 0.9)


# ----------------------------------------------------------------------------- Eqs. 4-8
# A 3-state chain: action 0 stays, action 1 moves right (the last state stays); reward 1 for
# arriving in state 2.
NEXT = np.array([[0, 1], [1, 2], [2, 2]])
REW = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]])


def test_bellman_backup_by_hand():
    q, v = b.bellman_backup(np.array([0.0, 1.0, 10.0]), NEXT, REW, 0.5)
    np.testing.assert_allclose(q, [[0.0, 0.5], [0.5, 6.0], [6.0, 6.0]])
    np.testing.assert_allclose(v, [0.5, 6.0, 6.0])


def test_bellman_backup_weighted_equals_deterministic_with_unit_weights():
    v = np.array([0.3, -1.0, 2.0])
    q1, v1 = b.bellman_backup(v, NEXT, REW, 0.9)
    q2, v2 = b.bellman_backup(v, NEXT[..., None], REW, 0.9, weights=np.ones(NEXT.shape + (1,)))
    np.testing.assert_allclose(q1, q2)
    np.testing.assert_allclose(v1, v2)
    # a 50/50 split between two next states averages their values
    idx = np.stack([NEXT, np.zeros_like(NEXT)], axis=-1)
    q3, _ = b.bellman_backup(v, idx, REW, 1.0, weights=np.full(idx.shape, 0.5))
    np.testing.assert_allclose(q3, REW + 0.5 * (v[NEXT] + v[0]))


def test_bellman_expectation_eq8():
    v = np.array([0.0, 1.0, 10.0])
    q, v_uniform = b.bellman_expectation(v, NEXT, REW, 0.5, np.full((3, 2), 0.5))
    np.testing.assert_allclose(v_uniform, q.mean(axis=1))
    _, v_stay = b.bellman_expectation(v, NEXT, REW, 0.5, np.array([0, 0, 0]))
    np.testing.assert_allclose(v_stay, q[:, 0])
    with pytest.raises(ValueError, match="policy"):
        b.bellman_expectation(v, NEXT, REW, 0.5, np.full((3, 2), 0.7))


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(gamma=1.01), "gamma"),
        (dict(values=np.zeros(4)), "next_state"),
        (dict(next_state=NEXT.astype(float)), "next_state"),
        (dict(next_state=NEXT + 1), "next_state"),
        (dict(rewards=REW[:, :1]), "rewards"),
        (dict(next_state=NEXT[..., None]), "weights"),
        (dict(values=np.zeros((3, 1))), "values"),
    ],
)
def test_bellman_backup_bad_input(kwargs, word):
    args = dict(values=np.zeros(3), next_state=NEXT, rewards=REW, gamma=0.9) | kwargs
    with pytest.raises(ValueError, match=word):
        b.bellman_backup(**args)


# ----------------------------------------------------------------------------- the grid MDP
def test_discretise_uses_the_env_dynamics_and_reward(mdp):
    S = mdp.n_states
    assert mdp.next_state.shape == (S, 3, 3) and mdp.rewards.shape == (S, 3)
    nodes = mdp.states
    nxt = dynamics(nodes[:, None, :], mdp.actions[None, :], mdp.dt, mdp.limits)
    np.testing.assert_allclose(mdp.rewards, two_goal_reward(nxt))
    # barycentric weights are a convex combination that reproduces the exact next state
    assert np.all(mdp.weights >= -1e-12)
    np.testing.assert_allclose(mdp.weights.sum(axis=-1), 1.0)
    rebuilt = (mdp.weights[..., None] * nodes[mdp.next_state]).sum(axis=-2)
    np.testing.assert_allclose(rebuilt, nxt, atol=1e-12)


def test_env_step_matches_grid_rewards(mdp):
    env = DoubleIntegratorEnv()
    env.reset(seed=0)
    s = 1000  # any node
    env.state = mdp.states[s].copy()
    _, r, _, _, _ = env.step(np.array([mdp.actions[2] / env.limits.u_max]))
    assert r == pytest.approx(mdp.rewards[s, 2])


def test_nearest_interpolation_is_one_node():
    m = b.discretise(21, 11, 3, interpolation="nearest")
    assert m.next_state.shape[-1] == 1
    np.testing.assert_array_equal(m.weights, 1.0)
    # on a coarse grid a slow state does not move: the reason for barycentric interpolation
    s = 10 * 11 + 5  # node (0, 0)
    assert m.next_state[s, 1, 0] == s


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-10, 10), v=st.floats(-2.5, 2.5))
def test_interpolation_is_exact_for_linear_functions(x, v):
    m = b.discretise(11, 7, 3)
    f = 2.0 * m.states[:, 0] - 3.0 * m.states[:, 1] + 1.0
    assert m.interpolate(f, (x, v)) == pytest.approx(2.0 * x - 3.0 * v + 1.0, abs=1e-9)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(n_x=2), "n_x"),
        (dict(n_v=1.5), "n_v"),
        (dict(actions=1), "actions"),
        (dict(actions=[-2.0, 2.0]), "actions"),
        (dict(dt=0.0), "dt"),
        (dict(interpolation="cubic"), "interpolation"),
        (dict(limits=(1, 10, 2.5)), "limits"),
    ],
)
def test_discretise_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        b.discretise(**kwargs)


# ----------------------------------------------------------------------------- value iteration
def test_value_iteration_solves_the_optimality_equation(mdp):
    vi = b.value_iteration(mdp, 0.95, tol=1e-9)
    assert vi.converged and vi.iterations > 10
    q, v = b.bellman_backup(vi.values, mdp.next_state, mdp.rewards, 0.95, weights=mdp.weights)
    np.testing.assert_allclose(v, vi.values, atol=1e-7)
    np.testing.assert_allclose(q, vi.q, atol=1e-7)
    np.testing.assert_array_equal(vi.policy, vi.q.argmax(axis=1))


def test_policy_evaluation_greedy_equals_optimal_and_beats_random(mdp):
    vi = b.value_iteration(mdp, 0.9, tol=1e-9)
    _, v_greedy = b.policy_evaluation(mdp, vi.policy, 0.9, tol=1e-9)
    np.testing.assert_allclose(v_greedy, vi.values, atol=1e-6)
    _, v_random = b.policy_evaluation(mdp, np.full((mdp.n_states, 3), 1 / 3), 0.9, tol=1e-9)
    assert np.all(v_random <= vi.values + 1e-9)
    assert np.mean(v_random) < np.mean(vi.values) - 0.1


def test_value_iteration_warns_without_convergence(mdp):
    with pytest.warns(RuntimeWarning, match="max_iter"):
        vi = b.value_iteration(mdp, 0.99, max_iter=3)
    assert not vi.converged and vi.iterations == 3


@pytest.mark.parametrize(
    "kwargs, word",
    [(dict(gamma=1.0), "gamma"), (dict(gamma=-0.5), "gamma"), (dict(tol=0.0), "tol"), (dict(max_iter=0), "max_iter")],
)
def test_value_iteration_bad_input(mdp, kwargs, word):
    with pytest.raises(ValueError, match=word):
        b.value_iteration(mdp, **kwargs)
    with pytest.raises(ValueError, match="mdp"):
        b.value_iteration("grid")


# ----------------------------------------------------------------------------- the goal switch
def test_low_gamma_goes_to_g1_high_gamma_to_g2(mdp):
    sweep = b.gamma_sweep(mdp, [0.5, 0.9, 0.99])
    assert sweep.goals == ["G1", "G1", "G2"]
    assert sweep.switch() == (0.9, 0.99)
    assert np.all(np.diff(sweep.values) > 0)


def test_switch_gamma_is_found_and_stable_across_grids(mdp):
    g_coarse = b.switch_gamma(mdp, 0.9, 0.99, xtol=2e-3)
    g_fine = b.switch_gamma(b.discretise(201, 101, 3), 0.9, 0.99, xtol=2e-3)
    assert 0.93 < g_coarse < 0.98
    assert abs(g_coarse - g_fine) < 0.01
    with pytest.raises(ValueError, match="low"):
        b.switch_gamma(mdp, 0.99, 0.995)


def test_gamma_sweep_bad_input(mdp):
    with pytest.raises(ValueError, match="increasing"):
        b.gamma_sweep(mdp, [0.9, 0.5])
    with pytest.raises(ValueError, match="gammas"):
        b.gamma_sweep(mdp, [0.5, 1.0])


# ----------------------------------------------------------------------------- finite horizon
def test_finite_horizon_values_grow_with_steps_left():
    fh = b.finite_horizon_dp(b.discretise(101, 51, 3), 20)
    assert fh.values.shape == (21, 101 * 51)
    np.testing.assert_array_equal(fh.values[20], 0.0)
    assert np.all(np.diff(fh.values, axis=0) <= 1e-12)  # rewards >= 0: more steps, more return
    # one step left: the best immediate reward
    np.testing.assert_allclose(fh.values[19], fh.mdp.rewards.max(axis=1))


def test_optimal_return_matches_a_rollout_through_the_env():
    """The DP ceiling against the DP policy run through DoubleIntegratorEnv from (0, 0).

    The grid error: the DP value rises toward the rollout as x is refined (measured 114.46 on
    801 x 101, 114.77 on 1601 x 51; rollout 115.42), so allow the rollout within 1% above it and
    2% below it."""
    value = b.optimal_return()
    fh = b.finite_horizon_dp(b.discretise(1601, 51, 5), 100)
    assert fh.value((0.0, 0.0)) == pytest.approx(value)
    ret, states = fh.rollout((0.0, 0.0))
    assert 0.98 * value <= ret <= 1.01 * value
    assert b.goal_of(states[-1]) == "G2"
    coarser = b.optimal_return(n_x=801, n_v=51)
    assert coarser < value <= ret + 0.01 * value
    # far above G1's best: sitting at G1 for the whole episode would pay at most 100
    assert value > 110


@pytest.mark.parametrize(
    "kwargs, word",
    [(dict(start=(20.0, 0.0)), "start"), (dict(start=(0.0,)), "start"), (dict(horizon=0), "horizon"),
     (dict(n_x=2), "n_x"), (dict(limits=Limits(), actions=1), "actions")],
)
def test_optimal_return_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        b.optimal_return(**kwargs)


def test_policy_iteration_is_value_iterations_fixed_point_at_any_gamma():
    """The q3 reference solves each gamma exactly (policy iteration), not by thousands of sweeps."""
    rng = np.random.default_rng(7)
    for gamma in (0.0, 0.5, 0.9, 0.995):
        ns, r = rng.integers(0, 15, size=(15, 3)), rng.normal(size=(15, 3))
        np.testing.assert_allclose(b.tabular_policy_iteration(ns, r, gamma),
                                   b.tabular_value_iteration(ns, r, gamma), atol=1e-7)
    # the corridor's switch agrees with the pen-and-paper one, gamma^(d_far - d_near) = r_near / r_far
    ns, r = b.two_goal_grid(12, 3, 11, 5, 1.0, 3.0)
    assert b.tabular_switch_gamma(ns, r, 5, 11) == pytest.approx((1 / 3) ** (1 / 4), abs=1e-4)
    with pytest.raises(ValueError, match="gamma"):
        b.tabular_policy_iteration(ns, r, 1.0)
