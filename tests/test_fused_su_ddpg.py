"""Fused DDPG at the "spinning_up" preset against SB3's DDPG at that preset (with_start_steps,
one learning rate, 256x256 ReLU networks): the same weights and batches of unicycle transitions
give the same update; start_steps, the training schedule and the buffer's done (terminated, not
truncated); from_preset; a short training that is deterministic for a seed."""

import dataclasses
import functools

import numpy as np
import pytest

fu = pytest.importorskip("pathrl.rl.fused.unicycle_env")  # sets JAX to one thread before importing it

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _fused_checks import assert_predict_is_the_clipped_act  # noqa: E402

from pathrl.rl import fused  # noqa: E402
from pathrl.rl.fused.ddpg import DDPG  # noqa: E402
from pathrl.rl.fused.nets import buffer_sample, torch_adam  # noqa: E402

ENV = dict(lookahead=0.3, max_episode_steps=100)  # short episodes: time limits and exits in a short run
# the preset with a shorter warm-up, for a short run: uniform actions for 300 steps, updates after 100
SHORT = dict(start_steps=300, learning_starts=100)


def _task(n_paths=20):
    return fu.UnicycleTask(fu.make_params(**ENV), fu.path_table("random", n_paths, seed=0))


@functools.cache
def _scan(algo, n):
    """``n`` steps of ``algo`` (compiled once): the carry and each step's (updates, action, mu(obs),
    stored done, terminated, truncated)."""

    def body(c, _):
        mu = algo.pi(c.nets.actor, algo.task.obs(c.env))
        c, tr = algo.step(c)
        i = (c.buffer.pos - 1) % c.buffer.done.shape[0]
        return c, (c.nets.updates, tr.action, mu, c.buffer.done[i], tr.terminated, tr.truncated)

    return jax.jit(lambda c: jax.lax.scan(body, c, None, length=n))


@pytest.fixture(scope="module")
def short_run():
    algo = fused.make("ddpg", "spinning_up", env=_task(), buffer_size=2000, **SHORT)
    return algo, *_scan(algo, 600)(algo.init(jax.random.PRNGKey(0)))


def test_start_steps_are_uniform_without_noise_then_the_policy_with_noise(short_run):
    algo, _, (_, action, mu, _, _, _) = short_run
    action, mu = np.asarray(action), np.asarray(mu)
    warm, after = action[:300], action[300:]
    assert np.abs(warm).max() < 1.0 and not np.isin(warm, [-1.0, 1.0]).any()  # no clipped noise
    assert abs(warm.mean()) < 0.1 and 0.25 < warm.var() < 0.42  # uniform on [-1, 1]: variance 1/3
    noise = after - mu[300:]
    inside = np.abs(after) < 1.0
    assert 0.08 < noise[inside].std() < 0.12  # act_noise=0.1, clipped to the action space
    assert np.isin(after, [-1.0, 1.0]).any() or np.abs(mu[300:]).max() < 0.8


def test_trains_50_steps_every_50_env_steps_after_learning_starts(short_run):
    _, carry, (updates, *_) = short_run
    s = np.arange(600)  # step i first does the training due after i env steps: i > 100 and i % 50 == 0
    want = 50 * np.array([np.sum((np.arange(1, i + 1) > 100) & (np.arange(1, i + 1) % 50 == 0)) for i in s])
    np.testing.assert_array_equal(np.asarray(updates), want)
    assert int(carry.nets.updates) == 50 * 9  # after 150, 200, ..., 550 steps


@pytest.mark.parametrize("timeout_as_terminal", [False, True])
def test_the_buffers_done_is_terminated_and_its_next_obs_the_terminal_one(short_run, timeout_as_terminal):
    algo, carry, (_, _, _, done, term, trunc) = short_run
    if timeout_as_terminal:
        algo = dataclasses.replace(algo, timeout_as_terminal=True)
        carry, (_, _, _, done, term, trunc) = _scan(algo, 600)(algo.init(jax.random.PRNGKey(0)))
    done, term, trunc = np.asarray(done), np.asarray(term), np.asarray(trunc)
    assert term.sum() >= 3 and trunc.sum() >= 2
    np.testing.assert_array_equal(done, (term | trunc if timeout_as_terminal else term).astype(np.float32))
    b = carry.buffer
    for i in np.flatnonzero(term | trunc)[:4]:  # next_obs is the state reached, not the reset's observation
        assert not np.array_equal(np.asarray(b.next_obs[i]), np.asarray(b.obs[i + 1]))
    inside = np.flatnonzero(~(term | trunc))[:50]
    np.testing.assert_array_equal(np.asarray(b.next_obs[inside]), np.asarray(b.obs[inside + 1]))


def _sb3_update(algo, nets, batches, dtype):
    """SB3's DDPG at the preset from ``nets``' weights, trained on ``batches`` in ``dtype``: its networks."""
    import torch as th
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    from pathrl.envs.unicycle import UnicyclePathEnv
    from pathrl.rl.agents import make_agent

    model = make_agent("ddpg", UnicyclePathEnv(**ENV), preset="spinning_up")
    model.set_logger(Logger(None, []))
    assert type(model).__name__ == "SpinningUpDDPG" and model.start_steps == 10_000
    torch_nets = {"actor": model.actor, "critic": model.critic, "actor_target": model.actor_target,
                  "critic_target": model.critic_target}
    layers = {name: [m for m in (net.mu if "actor" in name else net.qf0) if isinstance(m, th.nn.Linear)]
              for name, net in torch_nets.items()}
    with th.no_grad():
        for name, net in torch_nets.items():
            net.to(dtype)  # the same Parameter objects: the optimisers keep them
            for lin, (w, b) in zip(layers[name], getattr(nets, name), strict=True):
                lin.weight.copy_(th.tensor(np.asarray(w).T))
                lin.bias.copy_(th.tensor(np.asarray(b)))
    batches = iter(batches)

    def sample(batch_size, env=None):
        o, a, r, o2, d = (th.tensor(np.asarray(x)) for x in next(batches))
        return ReplayBufferSamples(o, a, o2, d[:, None], r[:, None])

    model.replay_buffer.sample = sample
    model.train(gradient_steps=len(keys_of(algo)), batch_size=algo.batch_size)
    return {name: [(lin.weight.detach().numpy().T, lin.bias.detach().numpy()) for lin in ls] for name, ls in layers.items()}


def keys_of(algo):
    return jax.random.split(jax.random.PRNGKey(9), algo.gradient_steps)


def _max_error(nets, torch_nets):
    return {name: max(max(np.abs(np.asarray(w) - tw).max(), np.abs(np.asarray(b) - tb).max())
                      for (w, b), (tw, tb) in zip(getattr(nets, name), torch_nets[name], strict=True))
            for name in torch_nets}


def test_one_update_matches_sb3s_ddpg_at_the_preset_in_float64(short_run, monkeypatch):
    """SB3's ``train(gradient_steps=50, batch_size=100)``, one of the preset's updates, and the
    fused one (as the loop compiles it), from the same weights on the same batches of unicycle
    transitions, both in float64: they are the same algorithm."""
    import torch as th

    algo, carry, _ = short_run
    assert int(carry.buffer.done.sum()) >= 3  # terminated transitions among the batches
    # SB3 casts a Box observation to float32 (preprocess_obs): kept in float64 here
    monkeypatch.setattr("stable_baselines3.common.policies.preprocess_obs", lambda obs, *a, **k: obs)
    with jax.enable_x64(True):
        to64 = lambda t: jax.tree.map(lambda x: x.astype(jnp.float64) if x.dtype == jnp.float32 else x, t)  # noqa: E731
        nets, buf = to64(algo.init(jax.random.PRNGKey(3)).nets), to64(carry.buffer)
        nets = nets._replace(actor_opt=torch_adam(algo.actor_lr).init(nets.actor),
                             critic_opt=torch_adam(algo.critic_lr).init(nets.critic))
        batches = [buffer_sample(buf, k, algo.batch_size) for k in keys_of(algo)]
        torch_nets = _sb3_update(algo, nets, batches, th.float64)
        step = jax.jit(algo._gradient_step)
        start = nets
        for k in keys_of(algo):
            nets = step(nets, buf, k)
        assert nets.actor[0][0].dtype == jnp.float64 and int(nets.updates) == 50
        errors = _max_error(nets, torch_nets)
        assert max(errors.values()) < 1e-10, errors  # measured 2.4e-14 (actor), 1e-16 (critic)
        moved = max(np.abs(np.asarray(a) - np.asarray(b)).max() for a, b in zip(jax.tree.leaves(nets.actor),
                                                                                 jax.tree.leaves(start.actor)))
        assert moved > 1e-2


def test_gradient_steps_match_sb3s_in_float32(short_run):
    """The same in float32, as the runs train, for three gradient steps: Adam's first steps move
    every element by about its learning rate (1e-3) whatever its gradient's size, so an element
    whose gradient is 1e-9 (measured: 1.39e-9 here, 1.23e-9 in torch, from cancellation in the
    batch sums) moves by a round-off of the learning rate's size; the two part further from there
    (measured: 9e-6 after one step, 1.7e-5 after three, 7e-3 after the update's fifty)."""
    import torch as th

    algo, carry, _ = short_run
    algo = dataclasses.replace(algo, gradient_steps=3)
    nets, buf = algo.init(jax.random.PRNGKey(3)).nets, carry.buffer
    torch_nets = _sb3_update(algo, nets, [buffer_sample(buf, k, algo.batch_size) for k in keys_of(algo)], th.float32)
    trained = jax.jit(algo._train)(nets, buf, jax.random.PRNGKey(0))  # compiled as the loop runs it ...
    step = jax.jit(algo._gradient_step)
    for k in keys_of(algo):  # ... and on these batches
        nets = step(nets, buf, k)
    assert int(trained.updates) == int(nets.updates) == 3
    errors = _max_error(nets, torch_nets)
    assert errors["critic"] < 1e-6 and errors["critic_target"] < 1e-6, errors  # measured 6e-8
    assert max(errors.values()) < 5e-5, errors  # measured 1.7e-5 (actor)


def test_from_preset_carries_the_presets_and_refuses_what_it_cannot_express():
    from pathrl.rl.agents import preset_kwargs

    su = DDPG.from_preset(preset_kwargs("ddpg", "spinning_up"))
    assert (su.start_steps, su.learning_starts, su.train_freq, su.gradient_steps, su.batch_size, su.tau, su.gamma,
            su.actor_lr, su.critic_lr, su.buffer_size, su.noise_sigma, su.net_arch) == (
        10_000, 1000, 50, 50, 100, 0.005, 0.99, 1e-3, 1e-3, 1_000_000, 0.1, (256, 256))
    pf = DDPG.from_preset(preset_kwargs("ddpg", "path_following"))  # SB3's defaults, 64x64, noise 0.1
    assert (pf.learning_starts, pf.train_freq, pf.gradient_steps, pf.batch_size, pf.buffer_size, pf.noise_sigma,
            pf.net_arch, pf.start_steps) == (100, 1, 1, 256, 1_000_000, 0.1, (64, 64), 0)
    assert DDPG.from_preset({**preset_kwargs("ddpg", "spinning_up"), "action_noise": None}).noise_sigma is None
    with pytest.raises(ValueError, match="actor_lr"):
        DDPG.from_preset({**preset_kwargs("ddpg", "spinning_up"), "actor_lr": 1e-4})  # SB3's DDPG has one rate
    with pytest.raises(ValueError, match="learning_rate"):
        DDPG.from_preset({**preset_kwargs("ddpg", "sb2"), "learning_rate": 1e-4})  # SB2DDPG has two
    with pytest.raises(ValueError, match="optimize_memory_usage"):
        DDPG.from_preset({"optimize_memory_usage": True})
    with pytest.raises(ValueError, match="exploring_starts is the double integrator's"):
        fused.make("ddpg", "spinning_up", exploring_starts=True, env=_task())


def test_a_short_training_on_the_unicycle_env_runs_and_is_deterministic():
    from pathrl.rl.fused.path_following import train

    kw = dict(env_kwargs=dict(lookahead=0.3), steps=800, warmup_steps=400, n_paths=50, **SHORT)
    a, b, c = (train("ddpg", "spinning_up", seed=s, **kw) for s in (0, 0, 1))
    for k in ("episode_returns", "episode_lengths"):
        np.testing.assert_array_equal(a[k], b[k])
    jax.tree.map(np.testing.assert_array_equal, a["params"], b["params"])
    assert not np.array_equal(a["params"][0][0], c["params"][0][0])
    assert a["algo"].buffer_size == 800 and int(a["carry"].nets.updates) == 50 * 14  # after 150, ..., 800 (finish)
    d = train("ddpg", "spinning_up", seed=0, finish=False, **dict(kw, steps=801))  # the training step 801 does first
    jax.tree.map(np.testing.assert_array_equal, a["params"], d["params"])
    assert len(a["episode_returns"]) >= 3 and a["episode_lengths"].sum() == a["episode_ends"][-1] <= 800
    assert_predict_is_the_clipped_act(a)


def test_episode_records_are_the_epoch_reward_recorders():
    """:func:`episode_records` of a fused run, against SB3's EpochRewardRecorder fed the same
    steps (rewards, ends and infos) through its ``_on_step``; on the penalty exit rule, so that
    ``eq9_reward_per_step`` differs from ``reward_per_step``."""
    from types import SimpleNamespace

    from pathrl.analysis.path_metrics import EpochRewardRecorder
    from pathrl.rl.fused.path_following import episode_records, train

    r = train("ddpg", "spinning_up", dict(lookahead=0.3, on_leave="penalty", gamma=0.99, max_episode_steps=100),
              seed=2, steps=600, n_paths=20, **SHORT)
    recorder = EpochRewardRecorder(200)
    recorder.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=1))  # one env, as train_run's
    recorder._on_training_start()
    ends = np.zeros(600, bool)
    ends[r["episode_ends"] - 1] = True
    for t in range(600):
        info = {k: v[t].item() for k, v in r["infos"].items()}
        recorder.locals = dict(rewards=np.array([r["rewards"][t]]), dones=np.array([ends[t]]), infos=[info])
        recorder.num_timesteps = t + 1
        recorder._on_step()
    ours = episode_records(r)
    assert len(ours) == len(recorder.episodes) >= 5 and any(e["left_field"] for e in ours)
    for mine, theirs in zip(ours, recorder.episodes, strict=True):
        assert mine.keys() == theirs.keys()
        for k in mine:
            assert mine[k] == pytest.approx(theirs[k], rel=1e-9, abs=1e-9), k
    assert any(e["eq9_reward_per_step"] != e["reward_per_step"] for e in ours)
