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
