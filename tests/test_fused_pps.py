"""PPS on the fused backend (pathrl.rl.fused.pps, run_pps(backend="fused")): the buffer, the offline
step, fine-tuning, seeding, SB2's SAC and what the result records."""

import dataclasses
import importlib.util

import numpy as np
import pytest

pytest.importorskip("pathrl.rl.fused.env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from pathrl.experiments import exploration  # noqa: E402
from pathrl.experiments.exploration import run_pps  # noqa: E402
from pathrl.planning.rrt import grow_lqr_rrt  # noqa: E402
from pathrl.rl.fused import pps as fused_pps  # noqa: E402
from pathrl.rl.fused.nets import TF1AdamState, buffer_sample  # noqa: E402
from pathrl.rl.fused.sac import SAC  # noqa: E402
from pathrl.rl.pps import make_pps_agent  # noqa: E402

TREE = 300


@pytest.fixture(scope="module")
def dataset():
    return grow_lqr_rrt(TREE, seed=0)


@pytest.fixture(scope="module")
def filled(dataset):
    algo, carry = fused_pps.make_pps_sac(len(dataset), seed=0, extra_buffer=700)
    return algo, fused_pps.fill_buffer(carry, dataset)


@pytest.fixture(scope="module")
def ft_run():
    """A small PPS + fine-tuning run on the fused backend (300 transitions, 200 gradient steps, 300
    env steps of fine-tuning)."""
    return run_pps(0, TREE, finetune_steps=300, method="pps_ft", backend="fused")


def test_the_filled_buffer_holds_exactly_the_trees_transitions_as_sb3s_does(dataset, filled):
    algo, carry = filled
    buf = carry.buffer
    sb3 = make_pps_agent(len(dataset), extra_buffer=700)  # the same capacity: at least the preset's 50,000
    assert buf.reward.shape[0] == algo.buffer_size == sb3.buffer_size == 50_000
    assert fused_pps.make_pps_sac(len(dataset), extra_buffer=60_000)[0].buffer_size == TREE + 60_000
    assert int(buf.size) == int(buf.pos) == TREE
    n = TREE
    np.testing.assert_array_equal(np.asarray(buf.obs[:n]), dataset.states.astype(np.float32))
    np.testing.assert_array_equal(np.asarray(buf.action[:n]), dataset.actions.reshape(n, 1).astype(np.float32))
    np.testing.assert_array_equal(np.asarray(buf.reward[:n]), dataset.rewards.astype(np.float32))
    np.testing.assert_array_equal(np.asarray(buf.next_obs[:n]), dataset.next_states.astype(np.float32))
    assert not np.asarray(buf.done).any() and not np.asarray(buf.obs[n:]).any()  # done = 0; nothing else written
    from pathrl.rl.pps import fill_replay_buffer

    fill_replay_buffer(sb3, dataset)  # SB3's buffer, filled as the SB3 and sbx runs fill it: the same rows
    rb = sb3.replay_buffer
    for fused_col, sb3_col in [(buf.obs, rb.observations), (buf.action, rb.actions), (buf.next_obs, rb.next_observations),
                               (buf.reward, rb.rewards), (buf.done, rb.dones)]:
        np.testing.assert_array_equal(np.asarray(fused_col[:n]), sb3_col[:n, 0])
    assert not rb.timeouts[:n].any()


def test_fill_refuses_what_fill_replay_buffer_refuses(dataset):
    from types import SimpleNamespace

    _, small = fused_pps.make_pps_sac(len(dataset), buffer_size=100)
    with pytest.raises(ValueError, match="^the replay buffer has room for 100 transitions, the dataset has 300$"):
        fused_pps.fill_buffer(small, dataset)
    bad = SimpleNamespace(states=dataset.states, actions=dataset.actions * 3.0, rewards=dataset.rewards,
                          next_states=dataset.next_states)
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        fused_pps.fill_buffer(fused_pps.make_pps_sac(len(dataset))[1], bad)
    with pytest.raises(ValueError, match="fill it first"):
        fused_pps.train_offline(*fused_pps.make_pps_sac(len(dataset)), 100)


@dataclasses.dataclass(frozen=True)
class _Spy(SAC):
    """SAC whose gradient step records the batch and noise it is given (their values, as it runs)."""

    seen: list = dataclasses.field(default_factory=list, hash=False, compare=False)

    def gradient_step(self, c, batch, noise):
        jax.debug.callback(lambda *arrays: self.seen.append(arrays), *batch, noise)
        return super().gradient_step(c, batch, noise)


@pytest.mark.parametrize("algorithm", ["sb3", "sb2"])
def test_an_offline_step_is_the_online_steps_gradient_step_on_a_batch_of_the_tree(dataset, filled, algorithm):
    algo, carry = filled
    algo = dataclasses.replace(algo, algorithm=algorithm)
    carry = algo.init(jax.random.PRNGKey(0))._replace(buffer=carry.buffer)
    spy = _Spy(**{f.name: getattr(algo, f.name) for f in dataclasses.fields(SAC)})
    jax.block_until_ready(jax.jit(spy.offline_step)(carry))
    (*batch, noise), = spy.seen
    _, k_batch, k_noise, *_ = jax.random.split(carry.key, 7)  # SAC.step's keys
    expect = buffer_sample(carry.buffer, k_batch, algo.batch_size)
    for got, want in zip(batch, expect):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    np.testing.assert_array_equal(np.asarray(noise), np.asarray(jax.random.normal(k_noise, (2, algo.batch_size, 1))))
    obs, action, reward, next_obs, done = (np.asarray(x) for x in batch)
    assert not done.any()  # the tree has no ends
    rows = {tuple(r) for r in np.concatenate([dataset.states, dataset.actions.reshape(-1, 1)], 1).astype(np.float32)}
    assert all(tuple(r) in rows for r in np.concatenate([obs, action], 1))  # every row is one of the tree's

    # the online step, due to train (t past learning_starts), trains exactly as the offline step does
    due = carry._replace(t=jnp.asarray(algo.learning_starts + 1, jnp.int32))
    online, _ = jax.jit(algo.step)(due)
    offline = jax.jit(algo.offline_step)(due)
    for name in ("actor", "critics", "targets", "log_alpha", "opt", "value", "value_target"):
        for a, b in zip(jax.tree.leaves(getattr(online, name)), jax.tree.leaves(getattr(offline, name))):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    assert int(offline.t) == int(due.t)  # no env step
    for a, b in zip(offline.buffer, due.buffer):  # nothing stored
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(offline.key), np.asarray(online.key))
    assert not np.array_equal(np.asarray(offline.actor.mu[0]), np.asarray(due.actor.mu[0]))  # it did train


def test_train_offline_makes_the_steps_and_evaluates_at_the_checkpoints(filled):
    algo, carry = filled
    out = fused_pps.train_offline(algo, carry, 300, checkpoints=[100, 200, 300])
    assert [e["gradient_step"] for e in out["evaluations"]] == [100, 200, 300]
    assert set(out["evaluations"][0]) == {"return", "final_state", "goal", "gradient_step"}
    c = out["carry"]
    assert int(c.opt[0][0].count) == 300 and int(c.t) == 0 and c.buffer is carry.buffer
    from pathrl.rl.fused.loop import evaluator

    assert evaluator(algo)(c)["return"] == out["evaluations"][-1]["return"]  # the loop's evaluation
    with pytest.raises(ValueError, match="checkpoint"):
        fused_pps.train_offline(algo, carry, 300, checkpoints=[400])


@pytest.mark.parametrize("timeout_as_terminal", [False, True])
def test_finetune_resets_the_counter_skips_the_warm_up_and_starts_at_the_origin(filled, timeout_as_terminal):
    algo, carry = filled
    offline = fused_pps.train_offline(algo, carry, 100)["carry"]._replace(t=jnp.asarray(7, jnp.int32))
    out = fused_pps.finetune(algo, offline, 300, eval_episodes=(1, 3), timeout_as_terminal=timeout_as_terminal)
    c = out["carry"]
    assert int(c.t) == 300  # counted from 0 (reset_num_timesteps=True), not from 7
    # learning_starts = 0: SB3 trains once num_timesteps > 0, so from the second step on (loop order)
    assert int(c.opt[0][0].count) == 100 + 299
    assert [(e["episode"], e["timestep"]) for e in out["evaluations"]] == [(1, 100), (3, 300)]
    assert out["states"].shape == (300, 2) and out["episode_returns"].shape == (3,)
    x, v = out["states"][0]
    assert x == pytest.approx(v * 0.1 / 2, abs=1e-7) and v != 0  # one step from (0, 0): x = v dt / 2
    buf = c.buffer
    assert int(buf.size) == TREE + 300
    np.testing.assert_array_equal(np.asarray(buf.obs[:TREE]), np.asarray(carry.buffer.obs[:TREE]))  # the tree stays
    ends = np.asarray(buf.done[TREE:TREE + 300])
    assert ends.sum() == (3 if timeout_as_terminal else 0) and (not timeout_as_terminal or ends[99] == 1)


def test_run_pps_fused_records_what_the_sb3_run_records(ft_run):
    sb3 = run_pps(0, TREE, finetune_steps=300, method="pps_ft", backend="sb3")
    assert set(ft_run) == set(sb3) | {"compile_seconds"}
    assert ft_run["backend"] == "fused" and "sac_algorithm" not in ft_run and "init" not in ft_run
    for r in (ft_run, sb3):
        assert r["states"].shape == (TREE + 300, 2) and r["n_states"] == TREE + 300
        assert r["episode_returns"].shape == (3,)  # one per fine-tuning episode
        assert [(e["episode"], e["timestep"]) for e in r["evaluations"]] == [(1, 100), (2, 200), (3, 300)]
        assert r["gradient_steps"] == 200 and r["states_counted"] == "tree + online"
    np.testing.assert_array_equal(ft_run["states"][:TREE], sb3["states"][:TREE])  # one tree
    assert not np.array_equal(ft_run["states"][TREE:], sb3["states"][TREE:])
    plain = run_pps(0, TREE, backend="fused")
    assert plain["states"].shape == (TREE, 2) and plain["episode_returns"].shape == (0,)
    assert [e["gradient_step"] for e in plain["evaluations"]] == [100, 200]


def test_same_seed_same_run_other_seed_other_run(ft_run):
    again = run_pps(0, TREE, finetune_steps=300, method="pps_ft", backend="fused")
    np.testing.assert_array_equal(ft_run["states"], again["states"])
    np.testing.assert_array_equal(ft_run["episode_returns"], again["episode_returns"])
    assert ft_run["returns"] == again["returns"] and ft_run["offline_score"] == again["offline_score"]
    other = run_pps(1, TREE, finetune_steps=300, method="pps_ft", backend="fused")
    assert not np.array_equal(ft_run["states"], other["states"])
    assert ft_run["returns"] != other["returns"] and ft_run["offline_score"] != other["offline_score"]


def test_sb2s_sac_runs_on_fused_and_is_refused_elsewhere(monkeypatch):
    seen = []
    train_offline = fused_pps.train_offline

    def spy(algo, carry, *args, **kwargs):
        out = train_offline(algo, carry, *args, **kwargs)
        seen.append((algo, out["carry"]))
        return out

    monkeypatch.setattr(fused_pps, "train_offline", spy)
    r = run_pps(0, TREE, backend="fused", sac_algorithm="sb2", init="sb2")
    (algo, carry), = seen
    assert algo.algorithm == "sb2" and algo.net_init == "sb2"
    assert carry.value is not None and carry.value_target is not None and carry.targets is None  # SAC v1: V and V'
    assert isinstance(carry.opt[0], TF1AdamState)  # TF1's Adam (SB2's)
    assert r["sac_algorithm"] == "sb2" and r["init"] == "sb2" and r["backend"] == "fused"

    assert run_pps(0, TREE, backend="sb3", init="sb2")["init"] == "sb2"  # SB3 takes SB2's init too (make_agent)

    def no_tree(*args, **kwargs):
        raise AssertionError("the tree must not grow for a refused run")

    monkeypatch.setattr("pathrl.planning.rrt.grow_lqr_rrt", no_tree)
    with pytest.raises(ValueError, match=r"^sac_algorithm='sb2' \(SB2's SAC v1\) runs on backend='fused' only, "
                                         r"got backend='sb3'[^\n]*$"):
        run_pps(0, TREE, backend="sb3", sac_algorithm="sb2")
    with pytest.raises(ValueError, match=r"^sac_algorithm must be one of \[None, 'sb2'\], got 'v1'$"):
        run_pps(0, TREE, backend="fused", sac_algorithm="v1")
    if importlib.util.find_spec("sbx") is not None:  # the test install has no sbx; the course's has
        with pytest.raises(ValueError, match=r"^init='sb2' needs backend='sb3'"):
            run_pps(0, TREE, backend="sbx", init="sb2")
    with pytest.raises(ValueError, match="preset 'sb2' only"):
        run_pps(0, TREE, backend="fused", preset="sb3")
    with pytest.raises(ValueError, match="^backend must be one of"):
        run_pps(0, TREE, backend="jax")


def test_pps_jobs_keep_their_kwargs_and_default_backend():
    """run_pps's new arguments are optional and recorded only when given: the PPS jobs (and so the
    committed results they resume against) are unchanged, and still default to sbx, not fused."""
    from pathrl.rl.backends import check_backend

    jobs = {j.name: j.kwargs for j in exploration.make_jobs([0], 100_000, methods=exploration.METHODS + exploration.EXTENSIONS)}
    for name in ("pps-s00", "pps_ft-s00", "pps_sb3-s00"):
        assert "init" not in jobs[name] and "sac_algorithm" not in jobs[name]
        assert jobs[name].get("backend", "sb3") != "fused"
    assert check_backend(None, "sac", 100_000) != "fused"  # run_pps's default (backend=None)


def test_fine_tuning_from_start_states_starts_each_episode_at_one_of_them():
    from pathrl.rl.fused import env as fenv

    starts = np.array([[-8.0, 0.0], [0.0, 2.0], [8.0, -2.0]], np.float32)
    keys = jax.random.split(jax.random.PRNGKey(0), 60)
    drawn = np.stack([np.asarray(fenv.start_state(k, fenv.StartStates(starts))) for k in keys])
    assert {tuple(x) for x in drawn} == {tuple(x) for x in starts}  # every one, and only them
    with pytest.raises(ValueError, match=r"^states must have shape \(n >= 1, 2\), got \(3,\)$"):
        fenv.StartStates(np.zeros(3))
    algo, carry = fused_pps.make_pps_sac(10, seed=0)
    out = fused_pps.finetune(algo, carry, 600, starts=starts)
    first = out["states"][::100]  # each episode's first state: one step from its start
    gap = np.abs(first[:, None, :] - starts[None]).max(-1).min(1)
    assert first.shape == (6, 2) and np.all(gap <= 0.26), gap  # |dx| <= 2.5 dt + dt^2 / 2, |dv| <= dt
    plain = fused_pps.finetune(algo, carry, 200)
    assert np.abs(plain["states"][0]).max() <= 0.01  # without starts: from (0, 0)


def test_run_pps_finetune_starts_tree_is_recorded_and_refused_where_it_cannot_run():
    kw = dict(finetune_steps=300, gradient_steps=200, backend="fused", method="pps_ft", timeout_as_terminal=False)
    r = run_pps(0, 300, finetune_starts="tree", **kw)
    assert r["finetune_starts"] == "tree" and r["states_counted"] == "tree + online"
    assert "finetune_starts" not in run_pps(0, 300, **kw)
    with pytest.raises(ValueError, match=r"^finetune_starts must be None or 'tree', got 'box'$"):
        run_pps(0, 300, finetune_starts="box", **kw)
    with pytest.raises(ValueError, match=r"needs backend='fused' and finetune_steps > 0, got backend='sb3'"):
        run_pps(0, 300, finetune_starts="tree", **{**kw, "backend": "sb3"})
