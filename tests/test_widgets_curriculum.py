"""Tests of the plain functions behind notebook 04's panels (pathrl.widgets.curriculum_panels) and
of the episode animation (pathrl.analysis.path_animation)."""

import numpy as np
import pytest
from matplotlib.animation import FuncAnimation
from matplotlib.figure import Figure

from pathrl.analysis.path_animation import animate_episodes, frame_indices
from pathrl.control.pid import DEFAULT_GAINS
from pathrl.experiments.path_following import ENV_KWARGS, EVAL_MAX_STEPS
from pathrl.widgets import curriculum_panels as cp


def test_eval_env_has_the_experiment_settings():
    env = cp.eval_env("pid", "star")
    assert env.max_episode_steps == EVAL_MAX_STEPS and env.lookahead == ENV_KWARGS["lookahead"]
    assert type(cp.eval_env("path", "line")).__name__ == "UnicyclePathEnv"
    with pytest.raises(ValueError, match="env_key"):
        cp.eval_env("car", "star")


def test_pid_rollout_sends_the_gains_and_is_deterministic():
    m, fig = cp.pid_rollout(1.0, 0.5, 0.2, path="star", seed=0)
    np.testing.assert_allclose(m["gains"], (1.0, 0.5, 0.2), atol=1e-6)  # the env reads back the gains
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    again, _ = cp.pid_rollout(1.0, 0.5, 0.2, path="star", seed=0)
    assert again == m
    other, _ = cp.pid_rollout(1.0, 0.5, 0.2, path="star", seed=1)
    assert other["length"] != m["length"] or other["mean_cte"] != m["mean_cte"]  # another start pose


def test_pid_rollout_proportional_gain_pulls_back_to_the_path():
    tight, _ = cp.pid_rollout(*DEFAULT_GAINS, path="star", seed=0)
    loose, _ = cp.pid_rollout(0.0, 0.0, 0.0, path="star", seed=0)
    assert tight["finished"] and tight["completion"] > 0.95
    assert tight["mean_cte"] < 0.01 < 0.03 < loose["mean_cte"]
    assert tight["time_to_finish"] == pytest.approx(0.1 * tight["length"])


@pytest.mark.parametrize("gains, name", [((6.0, 0.0, 0.0), "kp"), ((1.0, -0.1, 0.0), "ki"), ((1.0, 0.0, 2.0), "kd")])
def test_pid_rollout_rejects_gains_outside_the_env_ranges(gains, name):
    with pytest.raises(ValueError, match=name):
        cp.pid_rollout(*gains)
    with pytest.raises(ValueError, match="seed"):
        cp.pid_rollout(1.0, 0.0, 0.0, seed=-1)


def test_paths_figure_draws_the_three_kinds():
    fig = cp.paths_figure(np.random.default_rng(0), n_random=2)
    counts = [sum(1 for ln in ax.get_lines() if ln.get_linestyle() == "-") for ax in fig.axes]
    assert counts == [1, 2, 1]
    same = cp.paths_figure(np.random.default_rng(0), n_random=2)
    np.testing.assert_array_equal(fig.axes[1].get_lines()[0].get_xydata(), same.axes[1].get_lines()[0].get_xydata())
    with pytest.raises(ValueError, match="rng"):
        cp.paths_figure(0)


def _result(kinds=("random", "star"), length=5):
    out = {}
    for kind in kinds:
        out[f"traj_{kind}_0"] = np.zeros((length, 3))
        out[f"pathpts_{kind}_0"] = np.array([[0.0, 0.0], [1.0, 0.0]])
    return out


def test_comparison_episodes_pairs_rl_and_classical():
    eps = cp.comparison_episodes(_result(), _result(length=7), "DDPG", "pure pursuit")
    assert list(eps) == ["DDPG, random", "pure pursuit, random", "DDPG, star", "pure pursuit, star"]
    assert eps["pure pursuit, star"][0].shape == (7, 3)
    with pytest.raises(ValueError, match="traj_star_0"):
        cp.comparison_episodes(_result(kinds=("random",)), _result(), "DDPG", "pure pursuit")


def test_pid_panel_builds_headless():
    p = cp.pid_panel(path="random", seed=3)
    assert p.kwargs == dict(kp=DEFAULT_GAINS[0], ki=DEFAULT_GAINS[1], kd=DEFAULT_GAINS[2], path="random", seed=3)


# ----------------------------------------------------------------------------- the animation
def test_frame_indices_share_one_clock_and_stop_at_each_end():
    idx = frame_indices([11, 6], frames=6)
    assert idx.shape == (6, 2)
    np.testing.assert_array_equal(idx[:, 0], [0, 2, 4, 6, 8, 10])
    np.testing.assert_array_equal(idx[:, 1], [0, 2, 4, 5, 5, 5])
    with pytest.raises(ValueError, match="lengths"):
        frame_indices([], 5)
    with pytest.raises(ValueError, match="frames"):
        frame_indices([3], 1)


def test_animate_episodes_moves_each_robot_along_its_trajectory():
    t = np.linspace(0, 1, 20)
    line = np.stack([t, t, np.full_like(t, np.pi / 4)], axis=1)
    short = line[:8].copy()
    pts = np.array([[0.0, 0.0], [1.0, 1.0]])
    anim = animate_episodes({"a": (line, pts), "b": (short, pts), "c": (line, pts)}, frames=4, ncols=2)
    assert isinstance(anim.animation, FuncAnimation) and anim.indices.shape == (4, 3)
    fig = anim.figure
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 3 and len(fig.axes) == 4  # 2 x 2 grid, the last panel hidden
    anim.draw_frame(3)  # the last frame: both trails complete
    trails = [ax.get_lines()[2] for ax in visible]
    np.testing.assert_allclose(trails[0].get_xydata(), line[:, :2])
    np.testing.assert_allclose(trails[1].get_xydata(), short[:, :2])
    assert "ended" in visible[1].texts[0].get_text()
    html = anim.to_jshtml()
    assert html.count("data:image/png;base64") == 4
    with pytest.raises(ValueError, match="k"):
        anim.draw_frame(4)
    with pytest.raises(ValueError, match="trajectory"):
        animate_episodes({"a": (line[:, :2], pts)})
    with pytest.raises(ValueError, match="episodes"):
        animate_episodes({})
