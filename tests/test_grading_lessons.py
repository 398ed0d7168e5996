"""The questions where students implement algorithms (issue 18): each wrong answer that a student
is likely to write earns part of the points, and its message says what went wrong."""

import numpy as np
import pytest

from pathrl.grading import checker

pytestmark = pytest.mark.timed  # wall-clock limits: scripts/test runs these alone, after the parallel part


def _result(unit, qid, **functions):
    (r,) = checker(unit).results(qid, namespace=functions)
    return r


# ---------------------------------------------------------------- 01: value iteration, switch, prediction
def _backup(values, next_state, rewards, gamma):
    q = rewards + gamma * values[next_state]
    return q, q.max(axis=1)


def test_value_iteration_with_a_fixed_number_of_sweeps_misses_the_slow_cases():
    def value_iteration(next_state, rewards, gamma):
        v = np.zeros(len(rewards))
        for _ in range(30):  # too few sweeps for gamma close to 1
            v = _backup(v, next_state, rewards, gamma)[1]
        return v

    r = _result("01_bellman", "q2", value_iteration=value_iteration, bellman_backup=_backup)
    assert 0 < r.score < r.max_score
    assert "case 2 (the corridor of 7 cells (near goal in cell 1, far goal in cell 6), gamma = 0.4): passed" in r.output
    assert "gamma = 0.97): value_iteration(" in r.output and "returned wrong values" in r.output
    assert "a fixed number of sweeps stops too early" in r.output


def test_switch_gamma_that_confuses_steps_and_cells_gets_partial_credit():
    def switch_gamma(next_state, rewards, start, far):  # the closed form, but with the wrong near distance
        r_far = rewards[far, 1]
        near = int(np.argmax(np.where(np.arange(len(rewards)) != far, rewards[:, 1], -1)))
        d_near, d_far = abs(start - near) + 1, abs(far - start)
        return (rewards[near, 1] / r_far) ** (1 / (d_far - d_near))

    r = _result("01_bellman", "q3", switch_gamma=switch_gamma)
    assert 0 < r.score < r.max_score
    assert "returned 0.693361; expected 0.759838" in r.output and "raised ZeroDivisionError" in r.output
    assert "gamma^(d_far - d_near) = r_near / r_far" in r.output


def test_a_prediction_that_q_learning_is_optimal_loses_that_case():
    def predicted_goal(method, gamma):
        return 2 if gamma > 0.964 else 1  # as if Q-learning found the optimum too

    r = _result("01_bellman", "q4", predicted_goal=predicted_goal)
    assert r.score == pytest.approx(r.max_score * 3 / 4)
    assert "case 4 (Q-learning from (0, 0), epsilon = 0.1, 1500 episodes, gamma = 0.97): predicted_goal(" in r.output
    assert "returned 2; expected 1" in r.output


# ---------------------------------------------------------------- 03: GAE, the exit-trap prediction
def _gae_without_truncation(rewards, values, terminated, truncated, last_value, gamma, lam):
    """A common mistake: a time limit counted as a termination (no bootstrap)."""
    T = len(rewards)
    adv, running = np.zeros(T), 0.0
    for t in reversed(range(T)):
        done = terminated[t] or truncated[t]
        next_value = 0.0 if done else (np.broadcast_to(last_value, (T,))[t] if t == T - 1 else values[t + 1])
        running = rewards[t] + gamma * next_value - values[t] + (0.0 if done else gamma * lam * running)
        adv[t] = running
    return adv, adv + values


def test_gae_that_treats_truncation_as_termination_loses_the_truncation_cases():
    r = _result("03_ppo_ddpg", "q4", gae=_gae_without_truncation)
    assert r.score == pytest.approx(3 * 3 / 6)
    assert "case 3 (the last step truncated by the time limit: bootstrap from last_value): gae(" in r.output
    assert "returned wrong values[0]" in r.output and "(the values are advantages, returns)" in r.output
    assert "case 4 (an episode terminated at step 1" in r.output and "passed" in r.output


def test_gae_whose_sum_runs_across_episode_ends_gets_partial_credit():
    def gae(rewards, values, terminated, truncated, last_value, gamma, lam):
        T = len(rewards)
        boot = np.broadcast_to(last_value, (T,))
        adv, running = np.zeros(T), 0.0
        for t in reversed(range(T)):
            nxt = 0.0 if terminated[t] else (boot[t] if truncated[t] or t == T - 1 else values[t + 1])
            running = rewards[t] + gamma * nxt - values[t] + gamma * lam * running  # never reset
            adv[t] = running
        return adv, adv + values

    r = _result("03_ppo_ddpg", "q4", gae=gae)
    assert 0 < r.score < r.max_score
    assert "without the A_{t+1} term after ANY episode end" in r.output


def test_predicting_that_ppo_rarely_left_the_field_fails_that_case():
    r = _result("03_ppo_ddpg", "q5", predicted_exit_share=lambda algo: 0.2)
    assert r.score == pytest.approx(1.0)
    assert "case 1 (PPO, the committed curriculum runs (3 seeds)): predicted_exit_share(algo=0) returned 0.2; expected 0.969697" in r.output


# ---------------------------------------------------------------- 05: SAC's target, the PPS buffer, the prediction
def test_a_sac_target_without_the_entropy_term_passes_only_alpha_zero_cases():
    def soft_q_target(reward, next_q1, next_q2, next_logp, terminated, gamma, alpha):
        return reward + gamma * (1 - np.asarray(terminated, float)) * np.minimum(next_q1, next_q2)

    r = _result("05_pps_comparison", "q3", soft_q_target=soft_q_target)
    assert r.score == pytest.approx(3 * 2 / 5)  # only the min case (log pi = 0) and alpha = 0
    assert "returned wrong values" in r.output and "minus alpha times the log-probability" in r.output


def _buffer(nodes, parents, actions, node_rewards, terminated=None, reward_index=None):
    nodes = np.asarray(nodes, float)
    n = len(parents)
    return {"obs": nodes[parents], "next_obs": nodes[1:], "actions": np.asarray(actions, float).reshape(n, 1),
            "rewards": np.asarray(node_rewards, float)[reward_index if reward_index is not None else slice(1, None)],
            "terminated": np.zeros(n) if terminated is None else terminated}


def test_a_buffer_that_marks_branch_ends_as_terminal_is_caught():
    def fill_replay_buffer(nodes, parents, actions, node_rewards):
        leaf = ~np.isin(np.arange(1, len(nodes)), parents)  # "the branch ends here": done = True
        return _buffer(nodes, parents, actions, node_rewards, terminated=leaf.astype(float))

    r = _result("05_pps_comparison", "q4", fill_replay_buffer=fill_replay_buffer)
    assert r.score == 0  # every tree and the chain has a leaf
    assert "returned wrong values['terminated']" in r.output
    assert "a leaf or a time limit is no termination" in r.output


def test_a_buffer_with_the_parents_reward_is_caught():
    def fill_replay_buffer(nodes, parents, actions, node_rewards):
        return _buffer(nodes, parents, actions, node_rewards, reward_index=parents)  # the reward of the state left

    r = _result("05_pps_comparison", "q4", fill_replay_buffer=fill_replay_buffer)
    assert r.score == 0
    assert "returned wrong values['rewards']" in r.output and "node_rewards[i + 1]" in r.output


def test_a_buffer_that_is_right_but_for_the_chain_end_gets_partial_credit():
    def fill_replay_buffer(nodes, parents, actions, node_rewards):
        chain = np.array_equal(parents, np.arange(len(parents)))
        done = np.zeros(len(parents))
        if chain:
            done[-1] = 1.0  # the time limit counted as a termination
        return _buffer(nodes, parents, actions, node_rewards, terminated=done)

    r = _result("05_pps_comparison", "q4", fill_replay_buffer=fill_replay_buffer)
    assert r.score == pytest.approx(3 * 3 / 4)
    assert "case 3 (a chain of 100 transitions, like one episode cut by a 100-step time limit): fill_replay_buffer(" in r.output


def test_predicting_that_sac_finds_the_far_goal_fails_that_case():
    r = _result("05_pps_comparison", "q5", predicted_runs_at_g2=lambda method: 11)
    assert r.score == pytest.approx(2 * 2 / 3)  # 11 is within 2 of PPS's 9 and equals SAC with exploring starts
    assert "predicted_runs_at_g2(method=0) returned 11; expected 0" in r.output
