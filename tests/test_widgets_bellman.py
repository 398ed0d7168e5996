"""Tests of the plain functions behind notebook 01's panels (pathrl.widgets.bellman_panels)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl import bellman
from pathrl.widgets import bellman_panels as bp


@pytest.fixture(scope="module")
def mdp():
    return bellman.discretise(61, 31, 3)


def test_discount_plot_numbers_and_best_stream():
    streams = {"soon": [1.0, 0.0, 0.0, 0.0], "late": [0.0, 0.0, 0.0, 2.0]}
    low = bp.discount_plot(0.5, streams)
    assert low.returns == {"soon": 1.0, "late": pytest.approx(2 * 0.5**3)}
    assert low.best == "soon" and low.effective_horizon == pytest.approx(2.0)
    high = bp.discount_plot(0.9, streams)
    assert high.best == "late"  # 2 * 0.9^3 = 1.458 > 1
    assert isinstance(high.figure, Figure) and len(high.figure.axes) == 3
    assert "best: late" in high.summary()


@pytest.mark.parametrize("gamma", [1.0, -0.1])
def test_discount_plot_bad_gamma(gamma):
    with pytest.raises(ValueError, match="gamma"):
        bp.discount_plot(gamma, {"a": [1.0]})
    with pytest.raises(ValueError, match="streams"):
        bp.discount_plot(0.5, {})


def test_gamma_policy_goal_depends_on_gamma(mdp):
    near = bp.gamma_policy(mdp, 0.9, steps=300)
    far = bp.gamma_policy(mdp, 0.99, steps=300)
    assert near.goal == "G1" and far.goal == "G2"
    assert far.value > near.value > 0
    assert near.trajectory.shape == (301, 2)
    np.testing.assert_array_equal(near.trajectory[0], [0.0, 0.0])
    assert near.trajectory[-1, 0] < 0 < far.trajectory[-1, 0]
    assert "goes to G2" in far.summary()
    assert len(far.figure.axes) == 4  # two maps and their colour bars


def test_gamma_policy_reuses_a_given_solution(mdp):
    vi = bellman.value_iteration(mdp, 0.95)
    res = bp.gamma_policy(mdp, 0.95, solution=vi)
    assert res.iterations == vi.iterations
    assert res.value == pytest.approx(mdp.interpolate(vi.values, (0.0, 0.0)))
    with pytest.raises(ValueError, match="steps"):
        bp.gamma_policy(mdp, 0.95, steps=0, solution=vi)


def test_sweep_and_finite_horizon_figures(mdp):
    sweep = bellman.gamma_sweep(mdp, [0.8, 0.99])
    fig = bp.sweep_figure(sweep, switch=0.96)
    assert isinstance(fig, Figure)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any("G1" in s for s in labels) and any("G2" in s for s in labels)
    fh = bellman.finite_horizon_dp(mdp, 30)
    value, ret, fig2 = bp.finite_horizon_figure(fh)
    assert value == pytest.approx(fh.value((0.0, 0.0)))
    assert ret == pytest.approx(fh.rollout()[0])


def test_panels_build_headless(mdp):
    p = bp.gamma_panel(mdp, gamma=0.9)
    assert p.kwargs == {"gamma": 0.9}
    d = bp.discount_panel({"a": [1.0, 1.0]}, gamma=0.5)
    assert d.kwargs == {"gamma": 0.5}


def test_goal_streams_are_named_by_where_the_greedy_policy_ends(mdp):
    streams = bp.goal_streams(mdp, gammas=(0.9, 0.99))
    assert list(streams) == ["gamma 0.9, to G1", "gamma 0.99, to G2"]
    assert all(len(r) == 300 for r in streams.values())
    # the far goal's stream is worth more only with the long horizon (the point of the discount plot)
    assert bp.discount_plot(0.9, streams).best == "gamma 0.9, to G1"
    assert bp.discount_plot(0.99, streams).best == "gamma 0.99, to G2"
    with pytest.raises(ValueError, match="gamma"):
        bp.goal_streams(mdp, gammas=(1.0,))


def test_switch_study_brackets_and_bisects_the_switch(mdp):
    study = bp.switch_study(mdp, [0.8, 0.9, 0.97, 0.99], xtol=1e-2)
    low, high = study.bracket
    assert study.sweep.goals[0] == "G1" and study.sweep.goals[-1] == "G2"
    assert low < study.switch < high and high - low <= 0.07
    assert "bisection: the switch is at gamma" in study.summary()
    none = bp.switch_study(mdp, [0.8, 0.85])  # both below the switch
    assert none.bracket is None and none.switch is None
    assert "no switch" in none.summary() and "goes to G1" in none.summary() and "None" not in none.summary()
