"""Tests of the plain functions behind notebook 02's panels (pathrl.widgets.reward_panels)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl.envs.rewards import two_goal_reward
from pathrl.widgets import reward_panels as rp


def test_two_goal_map_default_is_the_pps_trap():
    res = rp.two_goal_map(n_x=81, n_v=21)
    assert res.reward_at_start == pytest.approx(float(two_goal_reward([0.0, 0.0])))
    assert res.reward_at_start == pytest.approx(1 - np.tanh(2.5))  # G1's term wins at the start
    assert (res.peak_g1, res.peak_g2) == (1.0, 2.0)
    assert res.local_goal == "G1" and res.best_goal == "G2"
    assert isinstance(res.figure, Figure)
    assert "points to G1" in res.summary()


def test_two_goal_map_moving_the_goals_changes_the_local_goal():
    res = rp.two_goal_map(g1=-8.0, g2=3.0, n_x=41, n_v=11)
    assert res.local_goal == "G2" and res.best_goal == "G2"
    res = rp.two_goal_map(w2=0.5, n_x=41, n_v=11)
    assert res.best_goal == "G1"


@pytest.mark.parametrize("kwargs, word", [(dict(g1=-11.0), "g1"), (dict(w2=0.0), "w2"), (dict(n_x=2), "n_x")])
def test_two_goal_map_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        rp.two_goal_map(**kwargs)


def test_eq9_map_numbers():
    res = rp.eq9_map(n=101)
    assert res.ahead == pytest.approx(np.pi + 1.0)  # R_direction pi, R_distance min(1, 10) cos 0
    assert res.behind == pytest.approx(-np.pi - 1.0)
    assert res.max_reward == pytest.approx(10 + np.pi, rel=1e-6)  # close targets straight ahead
    assert 0.1 < res.positive_share < 0.5  # roughly the +-45 degree sector of Fig. 1
    assert isinstance(res.figure, Figure)


def test_eq9_map_terms_switch_off():
    only_direction = rp.eq9_map(distance=False, rotation=False, n=51)
    assert only_direction.ahead == pytest.approx(np.pi)
    spinning = rp.eq9_map(omega=1.5, n=51)
    assert spinning.ahead == pytest.approx(np.pi + 1.0 - 1.5)
    assert spinning.positive_share < rp.eq9_map(n=51).positive_share
    no_rotation = rp.eq9_map(omega=1.5, rotation=False, n=51)
    assert no_rotation.ahead == pytest.approx(np.pi + 1.0)
    small_alpha = rp.eq9_map(alpha=0.5, n=51)
    assert small_alpha.ahead == pytest.approx(np.pi + 0.5)
    with pytest.raises(ValueError, match="alpha"):
        rp.eq9_map(alpha=0.0)


def test_panels_build_headless():
    assert set(rp.two_goal_panel().kwargs) == {"g1", "g2", "w2"}
    assert set(rp.eq9_panel().kwargs) == {"alpha", "omega", "direction", "distance", "rotation"}


class _Spinner:
    """A stand-in policy: full speed, full left turn."""

    def predict(self, obs, deterministic=True):
        return np.array([1.0, 1.0], dtype=np.float32), None


def test_evaluate_path_policy_measures_rotation():
    import gymnasium as gym

    env = gym.make("pathrl/UnicyclePath-v0", path="line").unwrapped
    env.max_episode_steps = 50  # the bare env has no limit of its own: give it one
    metrics, (traj, path) = rp.evaluate_path_policy(_Spinner(), env, episodes=2)
    assert metrics["mean_abs_omega"] == pytest.approx(2.0)  # omega_range (-2, 2), action 1 -> 2
    assert 0.0 <= metrics["completion"] < 0.5 and metrics["finished"] == 0.0
    assert traj.shape[1] == 3 and len(path.points) >= 2


TINY = dict(steps=64, seeds=(0,), episodes=1, progress_bar=False, env_kwargs=dict(max_episode_steps=40),
            agent_kwargs=dict(n_steps=64, batch_size=32))


def test_rotation_penalty_study_tiny_budget():
    study = rp.rotation_penalty_study(**TINY)
    assert list(study.rows) == list(rp.ROTATION_RUNS)
    for row in study.rows.values():
        assert set(row) == {"mean_abs_omega", "completion", "finished", "return"}
        assert 0.0 <= row["mean_abs_omega"] <= 2.0
    assert "mean |omega|" in study.table()
    again = rp.rotation_penalty_study(**TINY)
    assert again.rows == study.rows  # seeded == deterministic


def test_u_turn_ties_eq9s_terms_to_the_exit_trap():
    """The Eq. 9 panel's consequence: under the full reward a U-turn to a target behind earns less
    than the 0 of leaving the field; without R_rotation it pays. Every step is Eq. 9 of the pose."""
    full = rp.u_turn()
    assert full.leaving_pays and full.cost < -30 and full.negative_steps >= 8
    assert full.rewards[0] == pytest.approx(-np.pi - 1.0 - 2.0, abs=0.2)  # target behind: -pi, cos = -1, |omega| = 2
    assert full.rewards[-1] > 0 and len(full.rewards) < 100  # it reaches the target, facing it
    calm = rp.u_turn(rotation=False)
    assert not calm.leaving_pays and calm.cost > full.cost
    assert "exit trap" in full.summary() and "no exit trap" in calm.summary()
    assert full.discounted == pytest.approx(np.sum(0.99 ** np.arange(full.rewards.size) * full.rewards))
    with pytest.raises(ValueError, match="behind"):
        rp.u_turn(behind=0.0)
