"""pathrl.rl.objectives: Eqs. 16-17 (PPO-clip) and DDPG's target and soft update, on hand-worked values."""

import numpy as np
import pytest

from pathrl.rl.objectives import (
    ddpg_target,
    ppo_clip_loss,
    ppo_clip_objective,
    probability_ratio,
    soft_update,
)


def test_probability_ratio_is_exp_of_log_difference():
    r = probability_ratio([np.log(0.3), np.log(0.5)], [np.log(0.6), np.log(0.25)])
    np.testing.assert_allclose(r, [0.5, 2.0])


def test_clip_objective_by_hand():
    # A > 0: r = 1.5 is clipped to 1.2; r = 0.5 is not (min picks the smaller r A).
    # A < 0: r = 0.5 is clipped to 0.8 (r A = -0.5 > -0.8, min picks -0.8); r = 1.5 is not.
    r = np.array([1.5, 0.5, 0.5, 1.5, 1.1])
    a = np.array([2.0, 2.0, -1.0, -1.0, 3.0])
    np.testing.assert_allclose(ppo_clip_objective(r, a, 0.2), [2.4, 1.0, -0.8, -1.5, 3.3])


def test_clip_objective_equals_unclipped_inside_the_trust_region():
    rng = np.random.default_rng(0)
    r = rng.uniform(0.81, 1.19, size=50)
    a = rng.normal(size=50)
    np.testing.assert_allclose(ppo_clip_objective(r, a), r * a)


def test_clip_objective_is_flat_beyond_the_clip_for_positive_advantage():
    r = np.linspace(1.25, 3.0, 8)
    np.testing.assert_allclose(ppo_clip_objective(r, 1.0, 0.2), np.full(8, 1.2))


def test_loss_is_negative_mean_of_the_objective():
    logp_old = np.log([0.5, 0.5, 0.5])
    logp_new = np.log([0.75, 0.5, 0.25])  # ratios 1.5, 1.0, 0.5
    adv = np.array([1.0, -2.0, 1.0])
    # objectives: 1.2, -2.0, 0.5  -> loss = -(1.2 - 2.0 + 0.5) / 3 = 0.1
    loss = ppo_clip_loss(logp_new, logp_old, adv, 0.2)
    assert isinstance(loss, float)
    assert loss == pytest.approx(0.1)


def test_epsilon_zero_clips_everything_to_the_advantage_bound():
    # With epsilon = 0 the objective is min(r A, A).
    r, a = np.array([2.0, 0.5]), np.array([1.0, 1.0])
    np.testing.assert_allclose(ppo_clip_objective(r, a, 0.0), [1.0, 0.5])


@pytest.mark.parametrize("eps", [-0.1, 1.0, float("nan")])
def test_bad_epsilon_names_the_parameter(eps):
    with pytest.raises(ValueError, match="epsilon"):
        ppo_clip_objective([1.0], [1.0], eps)


def test_negative_ratio_is_rejected():
    with pytest.raises(ValueError, match="ratio"):
        ppo_clip_objective([-1.0], [1.0])


def test_ddpg_target_bootstraps_unless_terminated():
    y = ddpg_target([1.0, 1.0, -0.5], [10.0, 10.0, 4.0], [False, True, False], 0.9)
    np.testing.assert_allclose(y, [10.0, 1.0, 3.1])


def test_ddpg_target_rejects_bad_gamma_and_terminated():
    with pytest.raises(ValueError, match="gamma"):
        ddpg_target([1.0], [1.0], [False], 1.5)
    with pytest.raises(ValueError, match="terminated"):
        ddpg_target([1.0], [1.0], [0.5], 0.9)


def test_soft_update_on_a_dict_returns_new_arrays_and_leaves_inputs_alone():
    target = {"w": np.array([[0.0, 1.0], [2.0, 3.0]]), "b": np.array([1.0])}
    source = {"w": np.array([[4.0, 5.0], [6.0, 7.0]]), "b": np.array([-1.0])}
    before = {k: v.copy() for k, v in target.items()}
    new = soft_update(target, source, 0.25)
    np.testing.assert_allclose(new["w"], [[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_allclose(new["b"], [0.5])
    for k in target:
        np.testing.assert_array_equal(target[k], before[k])
        assert new[k] is not target[k]


def test_soft_update_on_a_list_and_the_two_ends_of_tau():
    target, source = [np.zeros(3), np.ones(2)], [np.ones(3), np.zeros(2)]
    np.testing.assert_allclose(soft_update(target, source, 0.0)[0], np.zeros(3))
    np.testing.assert_allclose(soft_update(target, source, 1.0)[1], np.zeros(2))
    out = soft_update(target, source, 0.1)
    assert isinstance(out, list) and len(out) == 2
    np.testing.assert_allclose(out[0], np.full(3, 0.1))


def test_soft_update_mismatches_are_clear():
    with pytest.raises(ValueError, match="same keys"):
        soft_update({"a": np.zeros(1)}, {"b": np.zeros(1)}, 0.5)
    with pytest.raises(ValueError, match="shape"):
        soft_update(np.zeros(2), np.zeros(3), 0.5)
    with pytest.raises(ValueError, match="tau"):
        soft_update(np.zeros(2), np.zeros(2), 2.0)
