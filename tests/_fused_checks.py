"""Checks shared by the fused path-following tests."""

import numpy as np


def assert_predict_is_the_clipped_act(result) -> None:
    """``fused.path_following.train``'s ``policy.predict`` is SB3's: the algorithm's deterministic
    action, clipped to the action box, for one observation and for a batch."""
    action, _ = result["policy"].predict(np.zeros(2, np.float32))
    assert action.shape == (2,) and np.abs(action).max() <= 1.0
    obs = np.random.default_rng(0).uniform(-3.0, 3.0, (5, 2)).astype(np.float32)
    want = np.clip(np.asarray(result["algo"].act(result["carry"], obs)), -1.0, 1.0)
    np.testing.assert_allclose(result["policy"].predict(obs)[0], want, rtol=0, atol=1e-6)
