"""SAC's critic target and temperature (pathrl.rl.sac_target) and the panel over the tuning loop."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl.rl import sac_target as st
from pathrl.widgets import pps_panels as pp


def test_soft_q_target_by_hand():
    y = st.soft_q_target([1.0, 1.0], [50.0, 50.0], [48.0, 48.0], [-1.5, 2.0], [False, False], 0.99, 0.1)
    np.testing.assert_allclose(y, [1 + 0.99 * (48 + 0.15), 1 + 0.99 * (48 - 0.2)])
    assert float(st.soft_q_target(1.0, 50.0, 48.0, -1.5, True, 0.99, 0.1)) == 1.0
    np.testing.assert_allclose(st.soft_q_target([0.0], [3.0], [1.0], [0.0], [False], 0.5, 0.0), [0.5])


def test_soft_q_target_matches_sb3s_formula_in_torch():
    import torch

    rng = np.random.default_rng(0)
    r, q1, q2, lp = (rng.normal(size=16) for _ in range(4))
    done = rng.random(16) < 0.3
    # SB3 sac.py: next_q_values = min(q1, q2) - ent_coef * next_log_prob; target = r + (1 - dones) * gamma * next_q
    t = lambda a: torch.tensor(a, dtype=torch.float64)  # noqa: E731
    next_q = torch.min(t(q1), t(q2)) - 0.2 * t(lp)
    sb3 = (t(r) + (1 - t(done.astype(float))) * 0.99 * next_q).numpy()
    np.testing.assert_allclose(st.soft_q_target(r, q1, q2, lp, done, 0.99, 0.2), sb3)


def test_temperature_moves_towards_the_target_entropy():
    assert st.temperature_gradient([-1.5], -1.0) == pytest.approx(2.5)  # entropy 1.5 > -1, too random: down
    assert st.temperature_step(0.0, [1.5], -1.0, lr=0.1) == pytest.approx(0.1 * 0.5)  # entropy -1.5 < -1: up
    assert st.gaussian_entropy(1.0) == pytest.approx(0.5 * np.log(2 * np.pi * np.e))
    tuned = pp.temperature_tuning(lr=0.05, target_entropy=-1.0, steps=300)
    assert tuned.alphas[-1] == pytest.approx(tuned.alpha_star, rel=0.15)
    assert abs(tuned.entropies[-1] - (-1.0)) < 0.1
    assert isinstance(tuned.figure, Figure) and "target entropy -1" in tuned.summary()


@pytest.mark.parametrize("call, match", [
    (lambda: st.soft_q_target(1.0, 1.0, 1.0, 0.0, 0.5, 0.9, 0.1), "terminated"),
    (lambda: st.soft_q_target(1.0, 1.0, 1.0, 0.0, False, 0.9, -0.1), "alpha"),
    (lambda: st.soft_q_target(1.0, 1.0, 1.0, 0.0, False, 1.1, 0.1), "gamma"),
    (lambda: st.temperature_gradient([], -1.0), "logp"),
    (lambda: st.temperature_step(0.0, [0.0], -1.0, lr=0.0), "lr"),
])
def test_bad_arguments_name_the_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_temperature_panel_says_what_the_target_entropy_costs_in_reward():
    """The panel's consequence: a higher target entropy keeps the policy wider and costs reward,
    E[-a^2] = -alpha / 2 for the soft-optimal Gaussian of variance alpha / 2."""
    narrow = pp.temperature_tuning(lr=0.05, target_entropy=-2.0, steps=300)
    wide = pp.temperature_tuning(lr=0.05, target_entropy=0.0, steps=300)
    assert f"E[-a^2] = {-narrow.alphas[-1] / 2:.4f}" in narrow.summary()
    assert -wide.alphas[-1] / 2 < -narrow.alphas[-1] / 2 < 0
