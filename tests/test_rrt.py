"""LQR-RRT exploration (PPS paper, Section 2) and its transitions dataset."""

import gymnasium as gym
import numpy as np
import pytest

import pathrl  # noqa: F401  (registers the envs)
from pathrl.analysis.coverage import coverage
from pathrl.control.lqr import lqr, nearest_by_cost
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits, dynamics
from pathrl.envs.rewards import two_goal_reward
from pathrl.planning.random_exploration import random_action_states
from pathrl.planning.rrt import TransitionDataset, _GrowingKDTree, grow_lqr_rrt
from pathrl.planning.steering import CondensedSteering


@pytest.fixture(scope="module")
def ds():
    return grow_lqr_rrt(1234, seed=3)  # not a multiple of horizon * batch


def test_dataset_shapes_and_budget(ds):
    assert len(ds) == 1234
    assert ds.states.shape == ds.next_states.shape == (1234, 2)
    assert ds.actions.shape == (1234, 1) and ds.rewards.shape == (1234,) and ds.parents.shape == (1234,)
    for a in (ds.states, ds.actions, ds.rewards, ds.next_states):
        assert a.dtype == np.float64
    assert ds.seed == 3 and ds.horizon == 10 and ds.dt == 0.1 and ds.limits == DEFAULT_LIMITS
    assert np.all(np.abs(ds.actions) <= 1.0)
    assert np.abs(ds.actions).max() == pytest.approx(1.0)  # the steering saturates sometimes
    assert not ds.terminated.any()


def test_tree_structure(ds):
    np.testing.assert_array_equal(ds.nodes[0], [0.0, 0.0])
    np.testing.assert_array_equal(ds.nodes[ds.parents], ds.states)
    assert np.all(ds.parents <= np.arange(len(ds)))
    # trajectories of H steps: most transitions continue from the previous one
    assert np.mean(ds.parents[1:] == np.arange(1, len(ds))) > 0.85
    # and the tree branches: many nodes have several children
    assert len(np.unique(ds.parents)) < len(ds) - 50


def test_transitions_come_from_the_env_dynamics_and_reward(ds):
    u = ds.actions[:, 0] * DEFAULT_LIMITS.u_max
    np.testing.assert_array_equal(ds.next_states, dynamics(ds.states, u, 0.1, DEFAULT_LIMITS))
    np.testing.assert_array_equal(ds.rewards, two_goal_reward(ds.next_states))
    lo, hi = DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high
    assert np.all(ds.next_states >= lo) and np.all(ds.next_states <= hi)


def test_transitions_replay_in_the_registered_env(ds):
    env = gym.make("pathrl/DoubleIntegrator-v0").unwrapped
    env.reset(seed=0)
    for i in np.random.default_rng(0).choice(len(ds), 200, replace=False):
        env.state = ds.states[i]
        _, r, terminated, _, _ = env.step(ds.actions[i])
        np.testing.assert_allclose(env.state, ds.next_states[i], rtol=0, atol=1e-12)
        assert r == pytest.approx(ds.rewards[i], abs=1e-12)
        assert terminated is False


def test_same_seed_same_dataset_other_seed_other_dataset(ds):
    again = grow_lqr_rrt(1234, seed=3)
    for name in ("states", "actions", "rewards", "next_states", "parents"):
        np.testing.assert_array_equal(getattr(again, name), getattr(ds, name))
    other = grow_lqr_rrt(1234, seed=4)
    assert not np.array_equal(other.next_states, ds.next_states)
    # a Generator works too, and draws like the seed
    gen = grow_lqr_rrt(1234, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(gen.next_states, ds.next_states)


def test_cvxpy_and_condensed_steering_grow_the_same_tree():
    # The two forms agree to ~1e-4, so the trees are the same until a near-tie in the nearest
    # node goes the other way (for seed 1, after 23 extensions); up to there the states agree.
    a = grow_lqr_rrt(300, seed=1, steering="condensed")
    b = grow_lqr_rrt(300, seed=1, steering="cvxpy")
    differ = np.flatnonzero(a.parents != b.parents)
    same = differ[0] if len(differ) else len(a)
    assert same >= 100
    np.testing.assert_allclose(a.next_states[:same], b.next_states[:same], atol=1e-3)
    assert b.steering == "cvxpy"


@pytest.mark.parametrize("batch", [1, 3])
def test_batch_sizes_give_valid_trees(batch):
    d = grow_lqr_rrt(777, seed=0, batch=batch, horizon=7)
    assert len(d) == 777 and d.horizon == 7
    np.testing.assert_array_equal(d.nodes[d.parents], d.states)


def test_a_steering_object_can_be_passed():
    st = CondensedSteering(horizon=5)
    d = grow_lqr_rrt(100, seed=0, steering=st)
    assert d.horizon == 5 and len(d) == 100
    with pytest.raises(ValueError, match="dt"):
        grow_lqr_rrt(100, steering=st, dt=0.05)


def test_nearest_index_matches_the_lqr_cost_reference():
    S = lqr().S
    C = np.linalg.cholesky(S)
    rng = np.random.default_rng(5)
    pts = rng.uniform(DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high, size=(3000, 2))
    index = _GrowingKDTree(len(pts), min_buffer=64)
    n = 0
    for k in (1, 10, 100, 500, 1389, 1000):  # uneven chunks: queries hit tree and buffer
        index.add(pts[n:n + k] @ C)
        n += k
        q = rng.uniform(DEFAULT_LIMITS.state_low, DEFAULT_LIMITS.state_high, size=(7, 2))
        got = index.query(q @ C)
        want = [nearest_by_cost(pts[:n], qi, S) for qi in q]
        np.testing.assert_array_equal(got, want)


def test_coverage_beats_random_actions_at_a_small_budget():
    # 5000 steps, 31 x 31 bins. Measured over seeds 0-10: LQR-RRT 61.9-71.7%, random actions
    # from (0, 0) 12.7-17.5%. Thresholds of their own, below the smallest measured values.
    for seed in range(3):
        rrt = coverage(grow_lqr_rrt(5000, seed=seed).next_states)
        rand = coverage(random_action_states(5000, seed=seed))
        assert rrt >= 55.0, (seed, rrt)
        assert rrt >= 2.5 * rand, (seed, rrt, rand)


def test_weights_off_the_state_ranges_cover_less():
    # DESIGN.md: the metric and the QP cost must be scaled to the state ranges. Measured at 1e5
    # steps, seed 0: scaled 85.9%, Q = I 78.7%, Q = diag(1, 0.01) (velocity nearly ignored) 25.7%.
    # At 5000 steps, seeds 0-10: scaled 61.9-71.7%, diag(1, 0.01) 48.1-55.2%.
    scaled = coverage(grow_lqr_rrt(5000, seed=0).next_states)
    skewed = coverage(grow_lqr_rrt(5000, seed=0, Q=np.diag([1.0, 0.01])).next_states)
    assert scaled > skewed + 5.0, (scaled, skewed)


def test_progress_bar_runs(capsys):
    d = grow_lqr_rrt(50, seed=0, progress=True)
    assert len(d) == 50
    assert "LQR-RRT" in capsys.readouterr().err


def test_save_load_round_trip(ds, tmp_path):
    path = tmp_path / "tree.npz"
    ds.save(path)
    back = TransitionDataset.load(path)
    for name in ("states", "actions", "rewards", "next_states", "parents"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
        assert getattr(back, name).dtype == getattr(ds, name).dtype
    assert (back.seed, back.dt, back.horizon, back.limits, back.steering) == (
        ds.seed, ds.dt, ds.horizon, ds.limits, ds.steering)
    lim = Limits(u_max=2.0, x_max=5.0, v_max=1.0)
    d2 = grow_lqr_rrt(40, seed=1, limits=lim, dt=0.05)
    d2.save(tmp_path / "other")  # NumPy adds .npz
    assert TransitionDataset.load(tmp_path / "other.npz").limits == lim


def test_load_truncated_or_corrupt_file_raises_clearly(ds, tmp_path):
    path = tmp_path / "tree.npz"
    ds.save(path)
    raw = path.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="not a valid TransitionDataset file"):
        TransitionDataset.load(cut)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip file at all")
    with pytest.raises(ValueError, match="not a valid TransitionDataset file"):
        TransitionDataset.load(junk)
    with pytest.raises(FileNotFoundError):
        TransitionDataset.load(tmp_path / "missing.npz")


def _resave(ds, path, **changes):
    arrays = dict(format_version=1, states=ds.states, actions=ds.actions, rewards=ds.rewards,
                  next_states=ds.next_states, parents=ds.parents, seed=0, dt=0.1, horizon=10,
                  limits=np.array([1.0, 10.0, 2.5]), steering=np.array("condensed"))
    arrays.update(changes)
    arrays = {k: v for k, v in arrays.items() if v is not None}
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("changes,match", [
    (dict(states=np.zeros((1234, 3))), "states"),
    (dict(actions=np.zeros(1234)), "actions"),
    (dict(rewards=np.zeros(1000)), "shape"),
    (dict(parents=None), "missing"),
    (dict(parents=np.full(1234, 5000)), "parents"),
    (dict(format_version=7), "format_version"),
    (dict(limits=np.array([1.0, 10.0])), "limits"),
])
def test_load_wrong_content_raises_clearly(ds, tmp_path, changes, match):
    path = _resave(ds, tmp_path / "bad.npz", **changes)
    with pytest.raises(ValueError, match=match):
        TransitionDataset.load(path)


@pytest.mark.parametrize("kwargs,name", [
    (dict(n_steps=0), "n_steps"), (dict(n_steps=-5), "n_steps"), (dict(n_steps=2.5), "n_steps"),
    (dict(horizon=0), "horizon"), (dict(Q=np.diag([1.0, -1.0])), "Q"), (dict(start=(20.0, 0.0)), "start"),
    (dict(steering="rrt*"), "kind"), (dict(steering=3), "steering"), (dict(seed=-1), "seed"),
    (dict(batch=0), "batch"),
])
def test_bad_arguments_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        grow_lqr_rrt(**{"n_steps": 10, **kwargs})
