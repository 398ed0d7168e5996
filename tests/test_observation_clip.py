"""SB2's DDPG observation clip on the sbx backend (pathrl.rl.observation_clip)."""

import numpy as np
import pytest

from pathrl.envs.double_integrator import DoubleIntegratorEnv


def test_sbx_ddpg_sees_clipped_observations_and_stores_raw_ones():
    pytest.importorskip("sbx")
    from pathrl.experiments.exploration import run_online
    from pathrl.rl.agents import make_agent
    from pathrl.rl.observation_clip import clip_predictions, sbx_clip_kwargs

    model = make_agent("ddpg", DoubleIntegratorEnv(), seed=0, backend="sbx", **sbx_clip_kwargs(-5.0, 5.0))
    clip_predictions(model, -5.0, 5.0)
    at5, _ = model.predict(np.array([5.0, 0.3], dtype=np.float32), deterministic=True)
    at6, _ = model.predict(np.array([6.0, 0.3], dtype=np.float32), deterministic=True)
    assert np.array_equal(at5, at6)  # G2 at x = 6 looks like x = 5, as in SB2
    buf = model.replay_buffer
    obs = np.array([[6.0, -7.0]], dtype=np.float32)
    for _ in range(4):
        buf.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.zeros(1), [{}])
    assert buf.observations[0, 0].tolist() == [6.0, -7.0]  # stored raw
    sample = buf.sample(2)
    assert sample.observations.numpy().tolist() == [[5.0, -5.0]] * 2
    assert sample.next_observations.numpy().tolist() == [[5.0, -5.0]] * 2
    r = run_online("ddpg", False, 0, 200, obs_clip=5.0, backend="sbx")
    assert r["obs_clip"] == 5.0 and r["backend"] == "sbx"
    with pytest.raises(ValueError, match="low must be < high"):
        sbx_clip_kwargs(1.0, 1.0)
    with pytest.raises(ValueError, match="obs_clip"):
        run_online("ppo", False, 0, 200, obs_clip=5.0, backend="sbx")


def test_sbx_ddpg_without_noise_cannot_leave_the_origin_so_ddpg_defaults_to_sb3():
    """Why FASTEST keeps DDPG on SB3: flax's zero biases make sbx's noiseless ReLU actor output
    exactly 0 at (0, 0), where the double integrator starts, and learn nothing there."""
    pytest.importorskip("sbx")
    from pathrl.rl.agents import make_agent
    from pathrl.rl.backends import check_backend

    assert check_backend(None, "ddpg") == "sb3"
    sbx_model = make_agent("ddpg", DoubleIntegratorEnv(), seed=0, backend="sbx")
    sbx_model.learn(300)
    assert sbx_model.predict(np.zeros(2, dtype=np.float32), deterministic=True)[0].tolist() == [0.0]
    assert float(np.abs(sbx_model.replay_buffer.observations[:300]).max()) == 0.0  # it never moved
    sb3_model = make_agent("ddpg", DoubleIntegratorEnv(), seed=0, backend="sb3")
    assert sb3_model.predict(np.zeros(2, dtype=np.float32), deterministic=True)[0].tolist() != [0.0]
