"""TD(0) and Q-learning (pathrl.td) and the panel over them: updates by hand, the sampled MDP is
value iteration's, Q-learning converges to value iteration's Q*, everything is seeded."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl import bellman, td
from pathrl.widgets import bellman_panels as bp


@pytest.fixture(scope="module")
def small():
    return bellman.discretise(21, 11, 3)


def test_td_error_and_updates_by_hand():
    assert td.td_error(0.5, 1.0, 2.0, False, 0.9) == pytest.approx(1.0 + 0.9 * 2.0 - 0.5)
    assert td.td_error(0.5, 1.0, 2.0, True, 0.9) == pytest.approx(0.5)  # terminated: no bootstrap
    np.testing.assert_allclose(td.td_error([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [False, True], 0.5), [1.5, 1.0])
    v = np.array([0.0, 2.0])
    new = td.td0_update(v, 0, 1.0, 1, False, 0.5, 0.9)
    assert new[0] == pytest.approx(0.5 * (1.0 + 1.8)) and new[1] == 2.0
    assert v[0] == 0.0  # the input is left alone
    q = np.array([[0.0, 0.0], [1.0, 3.0]])
    new = td.q_learning_update(q, 0, 1, 1.0, 1, False, 0.5, 0.9)
    assert new[0, 1] == pytest.approx(0.5 * (1.0 + 0.9 * 3.0))  # the max over the next actions, off-policy
    assert new[0, 0] == 0.0 and q[0, 1] == 0.0


@pytest.mark.parametrize("call, match", [
    (lambda: td.td0_update(np.zeros(2), 2, 1.0, 0, False, 0.5, 0.9), "state"),
    (lambda: td.td0_update(np.zeros(2), 0, 1.0, 0, False, 0.0, 0.9), "alpha"),
    (lambda: td.q_learning_update(np.zeros((2, 2)), 0, 2, 1.0, 0, False, 0.5, 0.9), "action"),
    (lambda: td.td_error(0.0, 1.0, 1.0, 0.5, 0.9), "terminated"),
    (lambda: td.td_error(0.0, 1.0, 1.0, False, 1.5), "gamma"),
    (lambda: td.epsilon_greedy([1.0, 2.0], 2.0, np.random.default_rng(0)), "epsilon"),
])
def test_bad_arguments_name_the_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_epsilon_greedy_and_sampled_transitions_follow_their_probabilities(small):
    rng = np.random.default_rng(0)
    picks = [td.epsilon_greedy([0.0, 5.0, 1.0], 0.3, rng) for _ in range(3000)]
    assert np.mean(np.array(picks) == 1) == pytest.approx(0.7 + 0.3 / 3, abs=0.03)
    # the sampled next value averages to value iteration's interpolated one
    s, a = 120, 2
    values = rng.normal(size=small.n_states)
    draws = [values[td.sample_next(small, s, a, rng)] for _ in range(4000)]
    exact = small.weights[s, a] @ values[small.next_state[s, a]]
    assert np.mean(draws) == pytest.approx(exact, abs=4 * np.std(draws) / np.sqrt(4000))


def test_q_learning_converges_to_value_iterations_q_star(small):
    vi = bellman.value_iteration(small, 0.8)
    short = td.q_learning(small, 0.8, episodes=100, alpha=0.1, epsilon=1.0, exploring_starts=True, checkpoints=1)
    long = td.q_learning(small, 0.8, episodes=1000, alpha=0.1, epsilon=1.0, exploring_starts=True, checkpoints=1)
    err_short, err_long = (np.abs(r.q - vi.q).mean() for r in (short, long))
    assert err_long < 0.2 * err_short
    assert err_long < 0.15 * np.abs(vi.q).mean()  # measured: 0.062 against 0.50
    assert long.v_star == pytest.approx(vi.values[td._start_node(small, (0.0, 0.0))])


def test_q_learning_is_seeded(small):
    a = td.q_learning(small, 0.9, episodes=30, seed=3, checkpoints=2)
    b = td.q_learning(small, 0.9, episodes=30, seed=3, checkpoints=2)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.greedy_values, b.greedy_values)
    assert a.checkpoints.tolist() == [1, 30] and len(a.returns) == 30


def test_td0_error_falls_towards_the_exact_value(small):
    vi = bellman.value_iteration(small, 0.9)
    res = td.td0_prediction(small, vi.policy, 0.9, episodes=200, alpha=0.1, checkpoints=5)
    assert res.rms_error[-1] < 0.5 * res.rms_error[0]
    with pytest.raises(ValueError, match="policy"):
        td.td0_prediction(small, vi.policy[:-1], 0.9)


def test_q_learning_panel_function_shows_the_greedy_value_against_v_star(small):
    plot = bp.q_learning_plot(small, alpha=0.3, epsilon=0.1, episodes=40, gamma=0.9)
    assert isinstance(plot.figure, Figure)
    assert "V* = " in plot.summary() and plot.trajectory.shape == (301, 2)
    assert plot.result.greedy_values.max() <= plot.result.v_star + 1e-4  # no policy beats V* (to the tolerance of value iteration)
    fig = bp.td0_figure(td.td0_prediction(small, np.zeros(small.n_states, dtype=int), 0.9, episodes=5))
    assert isinstance(fig, Figure)


def test_a_policy_that_reaches_no_goal_says_so_in_words():
    """Notebook 01's quick run (200 episodes from (0, 0)): the greedy policy drives into the left wall.
    Its summary must say where it ends in words, not print Python's None."""
    coarse = bellman.discretise(n_x=41, n_v=21, actions=3)
    res = td.q_learning(coarse, 0.97, episodes=200, alpha=0.3, epsilon=0.1, seed=0)
    assert res.goal is None
    assert td.greedy_rollout(coarse, res.q)[-1, 0] == pytest.approx(-10.0)  # at the wall, not at a goal
    text = res.summary()
    assert "reaches neither goal" in text and "None" not in text
    assert bellman.goal_phrase("G2") == "goes to G2"
    with pytest.raises(ValueError, match="goal"):
        bellman.goal_phrase("G3")
