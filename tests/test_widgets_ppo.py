"""Tests of the plain functions behind notebook 03's panels (pathrl.widgets.ppo_panels) and of
the committed-results loader they read (pathrl.experiments.saved_runs)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl.experiments.runner import save_result
from pathrl.experiments.saved_runs import find_classical, find_runs
from pathrl.widgets import ppo_panels as pp


def test_clip_objective_values_and_flat_regions():
    res = pp.clip_objective(0.2)
    # A = +1: r A below 1 + eps, then capped at 1.2; A = -1: capped at -0.8 below 1 - eps, then r A
    assert res.values[(1, 0.5)] == pytest.approx(0.5)
    assert res.values[(1, 1.5)] == pytest.approx(1.2)
    assert res.values[(-1, 0.5)] == pytest.approx(-0.8)
    assert res.values[(-1, 1.5)] == pytest.approx(-1.5)
    assert (res.flat_above, res.flat_below) == (pytest.approx(1.2), pytest.approx(0.8))
    assert "r > 1.20" in res.summary() and "r < 0.80" in res.summary()
    assert isinstance(res.figure, Figure) and len(res.figure.axes) == 2
    # the red curve drawn in each panel is Eq. 16, and flat exactly where the summary says
    for ax, sign in zip(res.figure.axes, (1, -1)):
        line = next(ln for ln in ax.get_lines() if "CLIP" in ln.get_label())
        r, y = line.get_data()
        np.testing.assert_allclose(y, np.minimum(r * sign, np.clip(r, 0.8, 1.2) * sign))
        flat = r > 1.2 if sign > 0 else r < 0.8
        assert np.ptp(y[flat]) == pytest.approx(0.0) and np.ptp(y[~flat]) > 1.0


def test_clip_objective_epsilon_and_advantage_scale():
    wide = pp.clip_objective(0.5, advantage=2.0)
    assert wide.values[(1, 1.5)] == pytest.approx(3.0)  # inside [0.5, 1.5]: r A = 1.5 * 2
    assert wide.values[(-1, 0.5)] == pytest.approx(-1.0)  # 0.5 * -2, at the edge
    none = pp.clip_objective(0.0)
    assert none.values[(1, 1.5)] == pytest.approx(1.0) and none.values[(1, 0.5)] == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs, name", [(dict(epsilon=1.0), "epsilon"), (dict(epsilon=-0.1), "epsilon"),
                                          (dict(advantage=0.0), "advantage"), (dict(r_max=1.1), "r_max")])
def test_clip_objective_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        pp.clip_objective(**kwargs)


def test_soft_update_plot_follows_the_recursion():
    tau = 0.05
    res = pp.soft_update_plot(tau, steps=400, period=200)
    on, tg = res.online, res.target
    assert on.shape == tg.shape == (400,)
    np.testing.assert_allclose(tg[1:], tau * on[1:] + (1 - tau) * tg[:-1])
    assert tg[0] == pytest.approx(on[0])
    # after the jump at step 200 (from about 1 to about -0.5) the target lags, then arrives
    assert tg[205] > -0.2 and tg[399] < -0.4
    assert res.lag_63 == pytest.approx(np.log(0.37) / np.log(0.95)) and 1 / tau * 0.9 < res.lag_63 < 1 / tau
    assert res.lag_95 > res.lag_63
    copy = pp.soft_update_plot(1.0, steps=50)
    np.testing.assert_allclose(copy.target, copy.online)
    assert copy.lag_63 == 1.0
    with pytest.raises(ValueError, match="tau"):
        pp.soft_update_plot(0.0)
    with pytest.raises(ValueError, match="steps"):
        pp.online_trace(0)


def test_online_trace_jumps_every_period():
    x = pp.online_trace(600, period=200)
    levels = [np.mean(x[a:a + 200]) for a in (0, 200, 400)]
    assert levels[0] > 0.8 and levels[1] < -0.3 and levels[2] > 0.8


def test_reward_curves_figure_one_panel_per_entry():
    curves = {"PPO": {"with curriculum": np.ones((2, 5))}, "DDPG": {"with curriculum": np.zeros((1, 5))}}
    fig = pp.reward_curves_figure(curves, warmup_epochs=3, lookahead=0.3)
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    assert [ax.get_title() for ax in fig.axes] == ["PPO", "DDPG"]
    means = [ax.get_lines()[0].get_ydata() for ax in fig.axes]
    np.testing.assert_allclose(means[0], 1.0)
    np.testing.assert_allclose(means[1], 0.0)
    with pytest.raises(ValueError, match="panels"):
        pp.reward_curves_figure({})
    grid = pp.reward_curves_figure(dict(curves, PPOx5=curves["PPO"]), ncols=2)
    assert len(grid.axes) == 4 and [ax.get_visible() for ax in grid.axes] == [True, True, True, False]


def _metrics(x):
    keys = ("completion_rate", "completion", "mean_cte", "max_cte", "time_to_finish", "reward_per_step")
    return {k: x for k in keys}


def test_metrics_markdown_two_tables_mean_over_seeds():
    from pathrl.experiments.path_following import Config

    runs = {f"s{k}": dict(algo="ppo", env="path", curriculum=True, seed=k, metrics_random=_metrics(float(k)),
                          metrics_star=_metrics(10.0)) for k in (1, 3)}
    runs["pp"] = dict(env="path", tracker="PurePursuit", metrics_random=_metrics(0.5), metrics_star=_metrics(0.5))
    text = pp.metrics_markdown(runs, [Config("ppo", "path", True)])
    random_part, star_part = text.split("**The star path**")
    assert "Random polylines" in random_part and "| PPO UnicyclePath, curriculum | 2 | 2.00 ± 1.00" in random_part
    assert "| PPO UnicyclePath, curriculum | 2 | 10.00 |" not in star_part and "10.00 ± 0.00" in star_part
    assert "pure pursuit" in random_part and "pure pursuit" in star_part
    with pytest.raises(ValueError, match="results"):
        pp.metrics_markdown({}, [Config("ppo", "path", True)])


def test_panels_build_headless():
    assert pp.clip_panel(0.3).kwargs == {"epsilon": 0.3}
    assert pp.target_network_panel(0.01).kwargs["tau"] == pytest.approx(0.01)


def _fake_run(algo, env, curriculum, seed, steps):
    return dict(algo=algo, env=env, curriculum=curriculum, seed=seed, train_steps=steps,
                epoch_reward_per_step=np.full(3, float(seed)))


def test_find_runs_picks_the_largest_budget_sorted_by_seed(tmp_path):
    for seed in (1, 0):
        save_result(tmp_path, f"ddpg-full-{seed}", _fake_run("ddpg", "path", True, seed, 40_000))
        save_result(tmp_path, f"ddpg-quick-{seed}", _fake_run("ddpg", "path", True, seed, 2_500))
    save_result(tmp_path, "ddpg-nocurr", _fake_run("ddpg", "path", False, 0, 40_000))
    save_result(tmp_path, "ppo", _fake_run("ppo", "path", True, 0, 40_000))
    save_result(tmp_path, "ppo-x5", dict(_fake_run("ppo", "path", True, 0, 200_000), scale=5))
    runs = find_runs("ddpg", "path", True, tmp_path)
    assert [r["seed"] for r in runs] == [0, 1] and all(r["train_steps"] == 40_000 for r in runs)
    np.testing.assert_array_equal(runs[1]["epoch_reward_per_step"], [1.0, 1.0, 1.0])
    assert len(find_runs("ddpg", "path", False, tmp_path)) == 1
    assert find_runs("sac", "path", True, tmp_path) == []
    assert [r["train_steps"] for r in find_runs("ppo", "path", True, tmp_path)] == [40_000]  # scale 1 only
    assert [r["train_steps"] for r in find_runs("ppo", "path", True, tmp_path, scale=5)] == [200_000]
    assert find_runs("ppo", "path", True, tmp_path / "missing") == []


def test_find_classical_picks_the_most_episodes(tmp_path):
    for name, n in (("small", 3), ("big", 20)):
        save_result(tmp_path, name, dict(env="path", tracker="PurePursuit", metrics_random={"n_episodes": n},
                                         metrics_star={"n_episodes": 2}, traj_random_0=np.zeros((2, 3))))
    save_result(tmp_path, "run", _fake_run("ppo", "path", True, 0, 10))
    got = find_classical("path", tmp_path)
    assert got["metrics_random"]["n_episodes"] == 20 and got["traj_random_0"].shape == (2, 3)
    assert find_classical("pid", tmp_path) is None


@pytest.fixture(scope="module")
def ddpg_model():
    import gymnasium as gym

    from pathrl.rl.agents import make_agent

    env = gym.make("pathrl/UnicyclePath-v0", path="line", max_episode_steps=20)
    model = make_agent("ddpg", env, preset="path_following", seed=0, learning_starts=50)
    model.learn(150)
    return model


def test_ddpg_update_on_replay_matches_sb3_and_leaves_the_model_alone(ddpg_model):
    import torch

    before = [p.detach().clone() for p in ddpg_model.critic_target.parameters()]
    u = pp.ddpg_update_on_replay(ddpg_model, np.random.default_rng(0), batch_size=100)
    assert u.q.shape == u.y.shape == u.terminated.shape == (100,)
    assert u.soft_update_gap < 1e-6 and u.tau == ddpg_model.tau
    assert u.critic_loss == pytest.approx(np.mean((u.q - u.y) ** 2)) and u.critic_loss > 0
    assert all(torch.equal(a, b) for a, b in zip(before, ddpg_model.critic_target.parameters()))
    # every episode here ended at the 20-step time limit: those keep their bootstrap
    buf = ddpg_model.replay_buffer
    assert buf.timeouts[: buf.pos].sum() > 0 and not u.terminated.any()
    again = pp.ddpg_update_on_replay(ddpg_model, np.random.default_rng(0), batch_size=100)
    np.testing.assert_array_equal(again.y, u.y)
    assert "polyak_update" in u.summary()


def test_ddpg_update_on_replay_bad_input(ddpg_model):
    with pytest.raises(ValueError, match="rng"):
        pp.ddpg_update_on_replay(ddpg_model, 0)
    with pytest.raises(ValueError, match="batch_size"):
        pp.ddpg_update_on_replay(ddpg_model, np.random.default_rng(0), batch_size=0)


def test_find_configs_keeps_what_is_there_and_results_of_adds_the_tracker(tmp_path):
    from pathrl.experiments.path_following import Config
    from pathrl.experiments.saved_runs import find_configs, results_of

    save_result(tmp_path, "a", _fake_run("ddpg", "path", True, 0, 40_000))
    save_result(tmp_path, "b", _fake_run("ddpg", "path", True, 1, 40_000))
    save_result(tmp_path, "pp", dict(env="path", tracker="PurePursuit", metrics_random={"n_episodes": 3}))
    have, missing = Config("ddpg", "path", True), Config("ppo", "path", True, scale=5)
    found = find_configs([have, missing], tmp_path)
    assert list(found) == [have] and [r["seed"] for r in found[have]] == [0, 1]
    res = results_of(found, ("path", "pid"), tmp_path)
    assert sorted(res) == ["classical-path", "ddpg-path-curriculum-s0", "ddpg-path-curriculum-s1"]
    assert results_of({}, (), tmp_path) == {}


def test_clip_learning_ties_epsilon_to_how_far_and_how_well_a_learner_moves():
    """The clip panel's consequence: the clip bounds each update (smaller KL than without it),
    epsilon = 0 barely learns, and the same arguments give the same numbers."""
    mid, none = pp.clip_learning(0.2), pp.clip_learning(0.0)
    clipped, free = "clip, epsilon = 0.20", "no clip"
    assert mid.kl[clipped] < 0.5 * mid.kl[free]
    assert none.kl["clip, epsilon = 0.00"] < mid.kl[clipped]
    assert none.curves["clip, epsilon = 0.00"][-1] < mid.curves[clipped][-1] - 0.05  # slow learning at epsilon 0
    assert mid.curves[clipped][0] == pytest.approx(0.6)  # uniform over arms worth 1, 0.8 and 0
    assert mid.wrong[clipped] <= mid.wrong[free]
    again = pp.clip_learning(0.2)
    np.testing.assert_array_equal(again.curves[clipped], mid.curves[clipped])
    assert "KL" in mid.summary() and "off the best arm" in mid.summary()
    assert isinstance(mid.figure, Figure) and len(mid.figure.axes) == 2
    with pytest.raises(ValueError, match="arm_means"):
        pp.clip_learning(0.2, arm_means=(1.0,))
    with pytest.raises(ValueError, match="epsilon"):
        pp.clip_learning(1.0)


def test_live_and_committed_runs_refuse_bad_input_and_say_when_nothing_is_committed(tmp_path):
    with pytest.raises(ValueError, match="live"):
        pp.live_runs({"epochs": 2})
    from pathrl.experiments import path_following as pf

    empty = pp.committed_runs([pf.Config("ppo", "path", True)], folder=tmp_path)
    assert empty.figure is None and empty.metrics is None
    assert "nothing yet" in empty.summary()
