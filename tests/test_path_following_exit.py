"""The exit rule of the path-following envs (``on_leave``), the warm-up line's placement and the
progress term (``progress_reward``), both reported apart from Eq. 9."""

import math

import gymnasium as gym
import numpy as np
import pytest

import pathrl  # noqa: F401
from pathrl.envs._path_env import leave_penalty
from pathrl.envs.paths import EDGE_LINE, PATH_KINDS, Path, fixed_line
from pathrl.envs.pid_path import UnicyclePIDEnv
from pathrl.envs.unicycle import UnicyclePathEnv

# Straight on at full speed from 0.15 m inside the left edge, heading out of the field.
EDGE_POSE = (-4.85, 0.0, math.pi)
FULL_SPEED = np.array([1.0, 0.0], dtype=np.float32)  # u = 1 m/s, omega = 0


def _drive_out(env, steps=5):
    env.reset(seed=0, options={"pose": EDGE_POSE})
    out = []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(FULL_SPEED)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


def _eq9_only(on_leave):
    """The leaving step's reward under ``on_leave``, and under "terminate" (Eq. 9 alone)."""
    steps = {rule: _drive_out(UnicyclePathEnv(path="line", on_leave=rule, gamma=0.95)) for rule in (on_leave, "terminate")}
    return steps[on_leave], steps["terminate"]


def test_terminate_ends_the_episode_without_penalty():
    steps = _drive_out(UnicyclePathEnv(path="line"))
    assert len(steps) == 2  # 0.15 m from the edge at 0.1 m per step
    *_, (obs, r, term, trunc, info) = steps
    assert term and not trunc and info["left_field"] and not info["at_wall"]
    assert r > -(10 + math.pi) - 2.0 - 1e-9  # an Eq. 9 reward, nothing more


def test_penalty_ends_the_episode_and_pays_the_worst_return_to_go():
    (pen, term) = _eq9_only("penalty")
    assert len(pen) == len(term) == 2
    *_, (_, r_pen, done, _, info) = pen
    assert done and info["left_field"]
    assert leave_penalty(0.95) == pytest.approx(-(10 + math.pi) / 0.05)
    assert r_pen - term[-1][1] == pytest.approx(leave_penalty(0.95))
    assert pen[0][1] == pytest.approx(term[0][1])  # only the leaving step pays it
    env = UnicyclePathEnv(path="line", on_leave="penalty", leave_reward=-7.0)
    assert env.leave_reward == -7.0
    assert UnicyclePathEnv(on_leave="penalty").leave_reward == pytest.approx(-(10 + math.pi) / 0.01)


@pytest.mark.parametrize("cls", [UnicyclePathEnv, UnicyclePIDEnv])
def test_clamp_keeps_the_robot_inside_and_the_episode_going(cls):
    env = cls(path="line", on_leave="clamp", max_episode_steps=60)
    env.reset(seed=0, options={"pose": EDGE_POSE})
    walls = 0
    rng = np.random.default_rng(0)
    for t in range(60):  # noqa: B007 (t is read after the loop)
        action = FULL_SPEED if cls is UnicyclePathEnv else rng.uniform(-1, 1, 3).astype(np.float32)
        _, r, term, trunc, info = env.step(action)
        x, y, _ = env.pose
        assert -5.0 <= x <= 5.0 and -5.0 <= y <= 5.0
        assert not info["left_field"] and math.isfinite(r)
        walls += info["at_wall"]
        if term or trunc:
            break
    assert trunc and t == 59 and not term  # it ran to the time limit
    if cls is UnicyclePathEnv:
        assert walls >= 55 and env.pose[0] == -5.0  # pressed against the left edge


def test_exit_rule_bad_arguments():
    with pytest.raises(ValueError, match="on_leave"):
        UnicyclePathEnv(on_leave="bounce")
    with pytest.raises(ValueError, match="gamma"):
        UnicyclePathEnv(on_leave="penalty", gamma=1.0)
    with pytest.raises(ValueError, match="leave_reward"):
        UnicyclePathEnv(leave_reward=float("nan"))


def test_exit_rule_through_gymnasium_make():
    env = gym.make("pathrl/UnicyclePath-v0", on_leave="clamp").unwrapped
    assert env.on_leave == "clamp"


def test_warm_up_line_starts_away_from_the_edge_and_the_old_one_is_kept():
    rng = np.random.default_rng(0)
    line, edge = PATH_KINDS["line"](rng), PATH_KINDS["line_edge"](rng)
    np.testing.assert_array_equal(line.points, fixed_line().points)
    np.testing.assert_array_equal(edge.points, np.array(EDGE_LINE))
    margin = lambda p: 5.0 - np.abs(p).max()  # noqa: E731  distance of a point to the field's edge
    assert margin(line.start) >= 2.0 and margin(edge.start) == pytest.approx(1.0)
    assert abs(line.length - edge.length) < 0.5  # about as long as before


def test_the_penalty_is_reported_apart_from_eq9():
    from pathrl.analysis.path_metrics import run_episode

    class Out:
        def predict(self, obs, deterministic=True):
            return FULL_SPEED, None

    env = UnicyclePathEnv(path="line", on_leave="penalty", gamma=0.9)
    steps = _drive_out(env)
    assert steps[-1][-1]["leave_reward"] == pytest.approx(leave_penalty(0.9))
    assert all(s[-1]["leave_reward"] == 0.0 for s in steps[:-1])
    ep = run_episode(Out(), UnicyclePathEnv(path="line", on_leave="penalty", gamma=0.9), seed=3)
    assert ep["left_field"]  # straight on at 1 m/s leaves the 10 m field within 400 steps
    assert ep["reward_per_step"] == pytest.approx(ep["eq9_reward_per_step"] + leave_penalty(0.9) / ep["length"])


# ---------------------------------------------------------------- the progress term
STRAIGHT = Path([(0.0, 0.0), (4.0, 0.0)])
# full speed straight on: u = 1 m/s (UnicyclePath), the PID's point on the path moves along it at ``speed``
ALONG = {UnicyclePathEnv: FULL_SPEED, UnicyclePIDEnv: np.zeros(3, np.float32)}


def _rollout(env, actions, pose=(0.0, 0.0, 0.0)):
    """``(reward, info)`` of each of ``actions`` from ``pose`` on ``STRAIGHT`` (stops at an end)."""
    env.reset(seed=0, options={"path": STRAIGHT, "pose": pose})
    out = []
    for a in actions:
        _, r, term, trunc, info = env.step(a)
        out.append((r, info))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("cls", [UnicyclePathEnv, UnicyclePIDEnv])
def test_the_progress_term_is_off_by_default_and_leaves_eq9_as_it_is(cls):
    """Default: Eq. 9 exact (nothing paid for progress). With the term on, the reward less
    ``info["progress_reward"]`` is the default env's reward, step for step."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, cls(path="line").action_space.shape[0])).astype(np.float32)
    plain = _rollout(cls(path="line"), actions, pose=(0.2, 0.3, 0.5))
    assert cls(path="line").progress_reward == 0.0 and all(i["progress_reward"] == 0.0 for _, i in plain)
    assert [r for r, _ in _rollout(cls(path="line", progress_reward=0.0), actions, (0.2, 0.3, 0.5))] == [r for r, _ in plain]
    on = _rollout(cls(path="line", progress_reward=0.7), actions, pose=(0.2, 0.3, 0.5))
    assert len(on) == len(plain) and sum(i["progress_reward"] for _, i in on) > 0
    np.testing.assert_allclose([r - i["progress_reward"] for r, i in on], [r for r, _ in plain], rtol=0, atol=1e-12)


@pytest.mark.parametrize("cls", [UnicyclePathEnv, UnicyclePIDEnv])
def test_full_speed_along_a_straight_path_pays_progress_reward_a_step(cls):
    """Along the path at full speed (``u_max``: the top of ``u_range``, the PID's ``speed``) the
    progress is ``u_max dt`` a step, so the term pays ``progress_reward`` exactly."""
    env = cls(path="line", progress_reward=0.5)
    assert env.progress_per_metre == pytest.approx(0.5 / (env.u_max * env.dt))
    on, plain = (_rollout(e, [ALONG[cls]] * 30) for e in (env, cls(path="line")))
    assert len(on) == len(plain) == 30
    for (r_on, info), (r, _) in zip(on, plain):
        assert info["progress_reward"] == pytest.approx(0.5, rel=1e-9)
        assert r_on - r == pytest.approx(0.5, rel=1e-9)


def test_the_progress_term_counts_only_from_the_start_of_the_path():
    """Before the robot reaches p(0), progress is 0 and so is the term; the step reaching it pays
    the progress it makes (from 0)."""
    env = UnicyclePathEnv(path="line", progress_reward=1.0)
    steps = _rollout(env, [FULL_SPEED] * 20, pose=(-1.5, 0.0, 0.0))  # 1.5 m before p(0), heading to it
    paid = [i["progress_reward"] for _, i in steps]
    assert paid[:9] == [0.0] * 9 and env.tracker.started  # 1 m to go before within the 0.5 m lookahead
    assert sum(paid) == pytest.approx(env.tracker.s / (env.u_max * env.dt), rel=1e-9)


@pytest.mark.parametrize("cls", [UnicyclePathEnv, UnicyclePIDEnv])
@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), "1.0", None])
def test_the_progress_term_bad_values(cls, bad):
    with pytest.raises(ValueError, match="progress_reward"):
        cls(progress_reward=bad)


def test_the_progress_term_is_reported_apart_from_eq9():
    """:func:`run_episode` and :class:`EpochRewardRecorder` leave it out of
    ``eq9_reward_per_step``: the same as without the term."""
    from types import SimpleNamespace

    from pathrl.analysis.path_metrics import EpochRewardRecorder, run_episode
    from pathrl.control.pursuit import PurePursuit

    kw = dict(path=STRAIGHT, on_leave="penalty")
    on, plain = UnicyclePathEnv(progress_reward=0.5, **kw), UnicyclePathEnv(**kw)
    on, plain = (run_episode(PurePursuit.from_env(e), e, seed=3) for e in (on, plain))
    assert on["finished"] and on["length"] == plain["length"]
    assert on["eq9_reward_per_step"] == pytest.approx(plain["eq9_reward_per_step"], rel=1e-12)
    assert on["reward_per_step"] > plain["reward_per_step"] + 0.1
    env = UnicyclePathEnv(progress_reward=0.5, **kw)
    steps = _rollout(env, [FULL_SPEED] * 50)
    recorder = EpochRewardRecorder(100)
    recorder.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=1))
    recorder._on_training_start()
    for t, (r, info) in enumerate(steps):
        recorder.locals = dict(rewards=np.array([r]), dones=np.array([t == len(steps) - 1]), infos=[info])
        recorder.num_timesteps = t + 1
        recorder._on_step()
    (ep,) = recorder.episodes
    eq9 = sum(r - i["progress_reward"] - i["leave_reward"] for r, i in steps) / len(steps)
    assert ep["eq9_reward_per_step"] == pytest.approx(eq9, rel=1e-12) and ep["reward_per_step"] > eq9 + 0.4
