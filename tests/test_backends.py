"""pathrl.rl.backends: every preset means the same on SB3 (torch) and sbx (JAX), seeded on each.

The sbx tests skip, with the reason, where the optional extra is not installed
(``pip install -e ".[fast]"``). JAX compiles each new model's updates (several CPU-seconds), so
these tests keep to a few models; a persistent compilation cache makes reruns cheaper.
"""

import numpy as np
import pytest

from pathrl.envs.double_integrator import DoubleIntegratorEnv
from pathrl.rl import backends
from pathrl.rl.agents import PRESETS, make_agent
from pathrl.rl.backends import backend_of, check_backend, default_backend, describe

needs_sbx = pytest.mark.skipif(not backends.installed("sbx"), reason="sbx not installed: pip install -e '.[fast]'")
OBS = np.array([[1.0, 0.5], [-3.0, 0.0]], dtype=np.float32)
#: env steps that make a few updates at the SB2 settings (SAC from step 50; DDPG after 100; PPO one rollout)
SHORT = {"sac": 120, "ddpg": 200, "ppo": 128}


def test_unknown_backend_is_a_clear_error():
    with pytest.raises(ValueError, match="backend must be one of"):
        make_agent("sac", DoubleIntegratorEnv(), backend="tf")


def test_uninstalled_backend_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(backends, "installed", lambda b: b == "sb3")
    with pytest.raises(ValueError, match=r"backend 'sbx' is not installed: pip install"):
        make_agent("sac", DoubleIntegratorEnv(), backend="sbx")
    assert default_backend("sac") == "sb3"  # the fastest *installed*


def test_default_is_the_fastest_installed_per_algorithm(monkeypatch):
    monkeypatch.setattr(backends, "installed", lambda b: True)
    assert {a: check_backend(None, a) for a in ("sac", "ddpg", "ppo")} == {"sac": "sbx", "ddpg": "sb3", "ppo": "sb3"}
    assert check_backend("sb3", "sac") == "sb3"
    # a short run (quick mode) stays on SB3: sbx's compilation would cost more than it saves
    assert default_backend("sac", steps=2000) == "sb3" and default_backend("sac", steps=100_000) == "sbx"
    with pytest.raises(ValueError, match="algo"):
        default_backend("a2c")


def test_make_agent_keeps_sb3_unless_asked():
    m = make_agent("sac", DoubleIntegratorEnv())
    assert backend_of(m) == "sb3"


@needs_sbx
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_every_preset_has_the_same_settings_on_both_backends(preset):
    for algo in ("ppo", "sac", "ddpg"):
        if (preset, algo) == ("spinning_up", "ppo"):  # our torch update: SB3 only, said clearly
            with pytest.raises(ValueError, match="no sbx twin"):
                make_agent(algo, DoubleIntegratorEnv(), preset=preset, backend="sbx")
            continue
        sb3 = describe(make_agent(algo, DoubleIntegratorEnv(), preset=preset, backend="sb3"))
        sbx = describe(make_agent(algo, DoubleIntegratorEnv(), preset=preset, backend="sbx"))
        assert (sb3.pop("backend"), sbx.pop("backend")) == ("sb3", "sbx")
        assert sb3 == sbx, f"{preset} {algo}"
        assert len(sb3["actor"]) >= 3 and sb3["activation"] in ("relu", "tanh")


@needs_sbx
def test_sb2_settings_reach_sbx():
    d = describe(make_agent("ddpg", DoubleIntegratorEnv(), preset="sb2", backend="sbx"))
    assert (d["actor_lr"], d["critic_lr"], d["batch_size"], d["tau"]) == (1e-4, 1e-3, 128, 0.001)
    assert d["train_freq"] == (100, "step") and d["gradient_steps"] == 50 and d["action_noise_sigma"] is None
    assert (d["actor"], d["n_critics"]) == ([64, 64, 1], 1)
    d = describe(make_agent("ppo", DoubleIntegratorEnv(), preset="path_following", backend="sbx"))
    assert d["activation"] == "relu" and d["actor"] == [64, 64, 1]


@pytest.mark.parametrize("backend", ["sb3", pytest.param("sbx", marks=needs_sbx)])
@pytest.mark.parametrize("algo", ["sac", "ddpg", "ppo"])
def test_seeded_determinism_per_backend(algo, backend):
    kw = {"learning_starts": 50} if algo == "sac" else {}
    seeds = (3, 3, 4) if algo == "sac" else (3, 3)
    acts = []
    for seed in seeds:
        m = make_agent(algo, DoubleIntegratorEnv(), seed=seed, backend=backend, **kw)
        m.learn(SHORT[algo])
        assert backend_of(m) == backend
        acts.append(m.predict(OBS, deterministic=True)[0])
    np.testing.assert_array_equal(acts[0], acts[1])
    if len(acts) > 2:
        assert not np.allclose(acts[0], acts[2])


@needs_sbx
def test_sbx_refuses_what_it_cannot_express():
    with pytest.raises(ValueError, match="target_update_interval"):
        make_agent("sac", DoubleIntegratorEnv(), backend="sbx", target_update_interval=2)
    with pytest.raises(ValueError, match="activation_fn"):
        make_agent("sac", DoubleIntegratorEnv(), backend="sbx", policy_kwargs=dict(activation_fn=object))


def test_jax_single_thread_sets_xla_flags(monkeypatch):
    import os
    import sys

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    if "jax" in sys.modules:  # as in a fresh process, before JAX starts
        monkeypatch.delitem(sys.modules, "jax")
    backends.jax_single_thread()
    assert "intra_op_parallelism_threads=1" in os.environ["XLA_FLAGS"]
    assert "--xla_cpu_multi_thread_eigen=false" in os.environ["XLA_FLAGS"]


@needs_sbx
def test_pps_offline_training_and_finetuning_on_sbx():
    from pathrl.planning.rrt import grow_lqr_rrt
    from pathrl.rl.pps import fill_replay_buffer, finetune, make_pps_agent, train_offline

    data = grow_lqr_rrt(400, seed=0)
    acts, seen = [], []
    # calls of 100 steps, or of 50: the same updates, bit for bit (each size compiles once; calls of 1
    # step, the size learn() compiles anyway, differ in the last float bit: XLA fuses a 1-step call otherwise)
    for chunk in (None, 50):
        m = make_pps_agent(len(data), seed=2, backend="sbx", extra_buffer=200)
        assert backend_of(m) == "sbx" and fill_replay_buffer(m, data) == len(data)
        train_offline(m, 200, checkpoints=[100, 200], on_checkpoint=lambda model, c: seen.append((c, model._n_updates)),
                      chunk=chunk)
        assert m._n_updates == 200 and m.num_timesteps == 0
        acts.append(m.predict(OBS, deterministic=True)[0])
    assert seen == [(100, 100), (200, 200)] * 2
    np.testing.assert_array_equal(acts[0], acts[1])
    finetune(m, DoubleIntegratorEnv(), 200)
    assert m.num_timesteps == 200 and m.replay_buffer.size() == len(data) + 200


def test_backend_check_compares_candidate_runs_with_the_reference_spread(tmp_path):
    from pathrl.experiments.backend_check import compare, markdown
    from pathrl.experiments.runner import save_result

    def run(folder, seed, score, coverage, at_g2, backend):
        goals = ["G2" if at_g2 else "G1"] * 10
        save_result(folder, f"sac-s{seed:02d}", {"algo": "sac", "exploring_starts": False, "seed": seed,
                    "score": score, "coverage": coverage, "reaches_g2": at_g2, "n_g1": 0 if at_g2 else 10,
                    "goals": goals, "seconds_per_step": 0.004, "backend": backend})

    ref, cand = tmp_path / "ref", tmp_path / "cand"
    ref.mkdir(), cand.mkdir()
    for seed, (score, cov, g2) in enumerate([(70.0, 9.0, False), (100.0, 12.0, True), (80.0, 10.0, False)]):
        run(ref, seed, score, cov, g2, "sb3")
    run(cand, 0, 75.0, 9.5, False, "sbx")
    run(cand, 1, 120.0, 20.0, True, "sbx")  # outside the reference's spread on both
    (row,) = compare(ref, cand)
    assert (row["reference_backend"], row["candidate_backend"]) == ("sb3", "sbx")
    assert row["score_reference_range"] == (70.0, 100.0) and row["score_within"] == 1 and row["coverage_within"] == 1
    assert row["ends_reference"] == {"G2": 1, "G1": 2} and row["candidate_outcomes_seen_in_reference"] == 2
    text = markdown([row], ref, cand)
    assert "| SAC | sb3 / sbx | 3 / 2 |" in text and "**no**" in text


def test_cli_backend_and_cluster_flags_are_for_exploration(capsys, tmp_path):
    from pathrl.cli import main

    assert main(["reproduce", "path-following", "--backend", "sbx", "--out", str(tmp_path)]) == 2
    assert "--backend, --dask, --scheduler and --round1-settings are for the exploration" in capsys.readouterr().err


@needs_sbx
def test_path_following_ddpg_trains_on_sbx_and_records_it():
    from pathrl.experiments.path_following import train_run

    r = train_run("ddpg", "path", True, 0, steps_per_epoch=100, epochs=2, warmup_epochs=1, n_eval_random=1,
                  n_eval_star=0, n_epoch_eval=1, backend="sbx")  # the curriculum and per-epoch evaluation run too
    assert r["backend"] == "sbx" and r["train_steps"] == 200 and r["switch_step"] == 100
    assert len(r["epoch_det_reward_per_step"]) == 2 and np.isfinite(r["epoch_det_reward_per_step"]).all()


@pytest.mark.parametrize("backend", ["sb3", pytest.param("sbx", marks=needs_sbx)])
def test_sac_critic_and_temperature_read_the_same_on_both_backends(backend):
    """``sac_q_value`` is the smaller critic head at the deterministic action; ``sac_entropy_coef``
    starts at the preset's initial temperature (SB2's "auto" starts at 1) and moves with training."""
    from pathrl.rl.backends import sac_entropy_coef, sac_q_value

    m = make_agent("sac", DoubleIntegratorEnv(), seed=0, backend=backend, learning_starts=50)
    assert sac_entropy_coef(m) == pytest.approx(1.0)
    q0 = sac_q_value(m, (1.0, 0.5))
    assert np.isfinite(q0) and sac_q_value(m, (1.0, 0.5)) == q0  # the same state: the same value
    if backend == "sb3":
        import torch as th

        obs = th.as_tensor(OBS[:1])
        with th.no_grad():
            q1, q2 = m.critic(obs, m.actor(obs, deterministic=True))
        assert q0 == pytest.approx(float(th.minimum(q1, q2)), rel=1e-6)
    m.learn(SHORT["sac"])
    assert sac_entropy_coef(m) < 1.0  # automatic tuning lowers it from its start
    assert sac_q_value(m, (1.0, 0.5)) != q0
