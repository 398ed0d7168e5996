"""Path-following metrics, the epoch recorder (Fig. 3) and the quick reproduction."""

import json
import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from stable_baselines3 import DDPG, PPO

import pathrl  # noqa: F401
from pathrl.analysis.path_metrics import (
    PEAK_REWARD,
    EpochEvaluator,
    EpochRewardRecorder,
    on_path_ceiling,
    run_episode,
    summarize,
)
from pathrl.control.pursuit import PurePursuit
from pathrl.envs.paths import fixed_line
from pathrl.envs.unicycle import UnicyclePathEnv
from pathrl.experiments import path_following as pf


def test_peak_and_on_path_ceiling():
    assert PEAK_REWARD == pytest.approx(10 + math.pi)
    assert on_path_ceiling(0.5) == pytest.approx(math.pi + 4.0)
    assert on_path_ceiling(0.3) == pytest.approx(10 + math.pi)  # 1/0.09 > alpha = 10: capped


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_recorder_matches_the_monitor_episodes(algo):
    env = gym.make("pathrl/UnicyclePath-v0", max_episode_steps=25)
    if algo == "ppo":
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=1, device="cpu")
    else:
        model = DDPG("MlpPolicy", env, learning_starts=50, buffer_size=1000, seed=1, device="cpu")
    rec = EpochRewardRecorder(steps_per_epoch=40)
    model.learn(200, callback=rec)
    monitor = list(model.ep_info_buffer)  # SB3's Monitor wrapper: returns "r", lengths "l"
    assert len(rec.episodes) == len(monitor) >= 8
    np.testing.assert_allclose([e["ret"] for e in rec.episodes], [m["r"] for m in monitor], atol=1e-4)
    assert [e["length"] for e in rec.episodes] == [m["l"] for m in monitor]
    ep = rec.epochs()  # PPO rounds up to whole rollouts: as many epochs as needed
    assert len(ep["n_episodes"]) == -(-model.num_timesteps // 40)
    assert ep["n_episodes"].sum() == len(rec.episodes)
    # epoch 2 holds the episodes that ended at steps 81..120
    in2 = [e for e in rec.episodes if 80 < e["end_step"] <= 120]
    assert ep["n_episodes"][2] == len(in2)
    assert ep["reward_per_step"][2] == pytest.approx(np.mean([e["ret"] / e["length"] for e in in2]))


def test_recorder_leaves_nan_for_epochs_without_an_episode_end():
    env = gym.make("pathrl/UnicyclePath-v0", max_episode_steps=100)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    rec = EpochRewardRecorder(steps_per_epoch=10)
    model.learn(128, callback=rec)
    ep = rec.epochs(12)
    assert np.isnan(ep["reward_per_step"][ep["n_episodes"] == 0]).all()
    assert (ep["n_episodes"] == 0).sum() >= 3


def test_epoch_evaluator_runs_deterministic_episodes_on_the_phase_path():
    def run():
        env = gym.make("pathrl/UnicyclePath-v0", path="random", max_episode_steps=30)
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=2, device="cpu")
        eval_env = UnicyclePathEnv(path="random", max_episode_steps=30)
        ev = EpochEvaluator(50, eval_env, seeds=[5, 6], path_of=lambda: "line")
        model.learn(128, callback=ev)
        return ev, eval_env

    ev, eval_env = run()
    assert len(ev.records) == 2  # epochs ended at steps 50 and 100
    np.testing.assert_array_equal(eval_env.path.points, fixed_line().points)
    ep = ev.epochs()
    assert ep["reward_per_step"].shape == (2,) and np.isfinite(ep["reward_per_step"]).all()
    assert ev.cpu_seconds > 0
    again, _ = run()
    np.testing.assert_array_equal(again.epochs()["reward_per_step"], ep["reward_per_step"])
    with pytest.raises(ValueError, match="seeds"):
        EpochEvaluator(10, eval_env, seeds=[])


def test_the_same_seed_gives_the_same_path_and_pose_in_both_envs():
    a = gym.make("pathrl/UnicyclePath-v0", path="random").unwrapped
    b = gym.make("pathrl/UnicyclePID-v0", path="random").unwrapped
    a.reset(seed=10_003)
    b.reset(seed=10_003)
    np.testing.assert_array_equal(a.path.points, b.path.points)
    np.testing.assert_array_equal(a.pose, b.pose)


def test_episode_metrics_of_pure_pursuit():
    env = gym.make("pathrl/UnicyclePath-v0", path="line", lookahead=0.3).unwrapped
    ep = run_episode(PurePursuit.from_env(env), env, seed=4)
    assert ep["finished"] and ep["time_to_finish"] == pytest.approx(ep["length"] * 0.1)
    assert ep["trajectory"].shape == (ep["length"] + 1, 3)
    # the cross-track error is the distance to the path, and counts after the first metre
    d = env.path.distance(ep["trajectory"][:, :2])
    assert ep["max_cte"] <= d.max() + 1e-12 and ep["mean_cte"] < 0.05
    late = run_episode(PurePursuit.from_env(env), env, seed=4, settle=6.0)
    assert late["mean_cte"] != ep["mean_cte"]


def test_summarize():
    base = dict(reward_per_step=1.0, completion=1.0, left_field=False, mean_cte=0.1, max_cte=0.2)
    eps = [
        dict(base, finished=True, time_to_finish=10.0),
        dict(base, finished=True, time_to_finish=20.0, max_cte=0.5),
        dict(base, finished=False, time_to_finish=np.nan, completion=0.4, mean_cte=np.nan, max_cte=np.nan),
    ]
    m = summarize(eps)
    assert m["completion_rate"] == pytest.approx(2 / 3)
    assert m["completion"] == pytest.approx(0.8)
    assert m["time_to_finish"] == pytest.approx(15.0)
    assert m["max_cte"] == 0.5 and m["mean_cte"] == pytest.approx(0.1)
    with pytest.raises(ValueError, match="episodes"):
        summarize([])


def test_evaluation_env_gets_the_longer_episode_limit():
    env = pf._make_env("pid", "star", dict(pf.ENV_KWARGS, max_episode_steps=pf.EVAL_MAX_STEPS))
    assert env.unwrapped.max_episode_steps == pf.EVAL_MAX_STEPS == env.spec.max_episode_steps
    assert env.unwrapped.lookahead == pf.ENV_KWARGS["lookahead"]


def test_jobs_cover_every_configuration_and_the_classical_trackers():
    s = dict(pf.settings(), seeds=3)
    jobs = pf.make_jobs(3, s)
    assert len(jobs) == 3 * len(pf.CONFIGS) + 2
    names = {j.name for j in jobs}
    assert any(n.startswith("ddpg-path-curriculum-s2") for n in names)
    assert any(n.startswith("ddpg-path-random-s0") for n in names)
    assert any(n.startswith("classical-path") for n in names)
    # another budget makes other jobs, so a rerun never mixes budgets
    other = pf.make_jobs(3, dict(s, epochs=s["epochs"] + 1))
    assert not names & {j.name for j in other if not j.name.startswith("classical")}


def test_only_quick_mode_cuts_the_epoch_evaluations(monkeypatch):
    monkeypatch.setenv("PATHRL_QUICK", "0")
    full = pf.settings()
    assert full["epoch_eval_steps"] is None and full["ppo_n_steps"] is None and full["steps_per_epoch"] == 1000
    for j in pf.make_jobs(1, full):
        assert "epoch_eval_steps" not in j.kwargs and "ppo_n_steps" not in j.kwargs and "-ee" not in j.name, j.name
    monkeypatch.setenv("PATHRL_QUICK", "1")
    quick = [j for j in pf.make_jobs(1, pf.settings()) if j.fn.endswith(":train_run")]
    assert {j.kwargs.get("epoch_eval_steps") for j in quick} == {100}
    assert {(j.kwargs["algo"], j.kwargs.get("ppo_n_steps")) for j in quick} == {("ppo", 256), ("ddpg", None)}


def test_a_short_ppo_run_trains_its_budget_in_short_rollouts():
    r = pf.train_run("ppo", "path", False, seed=0, steps_per_epoch=50, epochs=4, warmup_epochs=0, n_eval_random=1,
                     n_eval_star=0, n_epoch_eval=1, epoch_eval_steps=20, ppo_n_steps=64)
    assert r["train_steps"] == 256  # 200 steps of budget: four rollouts of 64, not one of the preset's 2048
    with pytest.raises(ValueError, match="ppo_n_steps"):
        pf.train_run("ppo", "path", False, seed=0, steps_per_epoch=50, epochs=1, ppo_n_steps=1)


def _short_run(backend, algo="ppo", env_key="path", **kw):
    agent = dict(n_steps=100, batch_size=100) if algo == "ppo" else dict(start_steps=50, learning_starts=50)
    return pf.train_run(algo, env_key, True, seed=3, steps_per_epoch=100, epochs=3, warmup_epochs=2, n_eval_random=1,
                        n_eval_star=0, n_epoch_eval=1, epoch_eval_steps=30, preset="spinning_up", net="paper",
                        agent_kwargs=agent, backend=backend, **kw)


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
def test_a_fused_run_records_what_an_sb3_run_records_and_repeats(algo):
    fused, again, sb3 = _short_run("fused", algo), _short_run("fused", algo), _short_run("sb3", algo)
    assert fused["backend"] == "fused" and sb3["backend"] == "sb3"
    assert set(sb3) - set(fused) == set() and set(fused) - set(sb3) == {"compile_seconds"}
    for k, v in sb3.items():
        if k.startswith("epoch_") and isinstance(v, np.ndarray):
            assert np.shape(fused[k]) == np.shape(v) == (3,), k
    assert fused["switch_step"] == sb3["switch_step"] == 200 and fused["train_steps"] == 300
    for k, v in fused.items():  # the same seed, the same run: curves, evaluations, trajectories
        if isinstance(v, np.ndarray) and k != "compile_seconds":
            np.testing.assert_array_equal(v, again[k], err_msg=k)
    assert (fused["epoch_n_episodes"].sum() > 0) and np.isfinite(fused["epoch_det_reward_per_step"]).all()
    if algo == "ppo":  # Spinning Up's early stop, one entry per update (3 full rollouts)
        assert fused["ppo_stop_iters"].shape == sb3["ppo_stop_iters"].shape == (3,)


def test_the_fused_backend_refuses_the_pid_env():
    with pytest.raises(ValueError, match="UnicyclePath only"):
        _short_run("fused", env_key="pid")


def test_jobs_get_the_default_backend_per_algorithm_and_sb3_jobs_keep_their_arguments(tmp_path, monkeypatch):
    from pathrl.experiments.runner import save_result
    from pathrl.rl import backends

    s = dict(pf.settings(), steps_per_epoch=1000, epochs=40, epoch_eval_steps=None,
             ppo_n_steps=None)  # the full budget: 4e4 env steps per run
    jobs = pf.make_jobs(1, s)
    monkeypatch.setattr(backends, "installed", lambda b: b == "sb3")
    assert [j.kwargs for j in pf.with_backends(jobs, tmp_path)] == [j.kwargs for j in jobs]  # no sbx: as before
    monkeypatch.setattr(backends, "installed", lambda b: True)
    assert pf.job_backend("ddpg", "path_following", 40_000) == backends.FASTEST["ddpg"]  # as in exploration
    monkeypatch.setitem(backends.FASTEST, "ddpg", "sbx")  # were sbx the default DDPG backend
    chosen = pf.with_backends(jobs, tmp_path)
    assert [j.name for j in chosen] == [j.name for j in jobs]
    for old, new in zip(jobs, chosen):
        if old.kwargs.get("algo") == "ddpg":
            assert new.kwargs == {**old.kwargs, "backend": "sbx"}, old.name
        else:  # PPO and the classical trackers: SB3, their arguments unchanged
            assert new.kwargs == old.kwargs, old.name
    # a DDPG job finished on SB3 (as the committed ones were) keeps SB3 when resumed
    ddpg = next(j for j in jobs if j.kwargs.get("algo") == "ddpg")
    save_result(tmp_path, ddpg.name, {"job": {"name": ddpg.name, "fn": ddpg.fn, "kwargs": ddpg.kwargs}})
    resumed = {j.name: j for j in pf.with_backends(jobs, tmp_path)}
    assert resumed[ddpg.name].kwargs == ddpg.kwargs and "backend" not in resumed[ddpg.name].kwargs
    # quick mode's short runs stay on SB3 (sbx's compiles cost more than they save); Spinning Up's
    # PPO is our torch update, with no sbx twin, even if sbx were the faster PPO
    assert pf.job_backend("ddpg", "path_following", 2000) == "sb3"
    assert pf.job_backend("ddpg", "spinning_up", 40_000) == "sbx"
    monkeypatch.setitem(backends.FASTEST, "ppo", "sbx")
    assert pf.job_backend("ppo", "spinning_up", 10**5) == "sb3" and pf.job_backend("ppo", "path_following", 10**5) == "sbx"
    # the ablations' choice: fused where it runs the job (UnicyclePath, its presets), else as above
    assert pf.job_backend("ppo", "spinning_up", 2000, "path", fused=True) == "fused"
    assert pf.job_backend("ddpg", "path_following", 10**5, "path", fused=True) == "fused"
    assert pf.job_backend("ppo", "spinning_up", 10**5, "pid", fused=True) == "sb3"
    assert pf.job_backend("ppo", "sb3", 10**5, "path", fused=True) != "fused"


def test_committed_path_following_jobs_resume_unchanged_with_sbx_installed(monkeypatch):
    from pathlib import Path

    from pathrl.experiments import path_following_ablations as ab
    from pathrl.rl import backends

    monkeypatch.setattr(backends, "installed", lambda b: True)
    root = Path(__file__).resolve().parents[1] / "results" / "path_following"
    full = dict(pf.settings(), steps_per_epoch=1000, epochs=40, n_eval_random=20, n_eval_star=10, n_epoch_eval=2,
                epoch_eval_steps=None, ppo_n_steps=None)
    grids = [(root, pf.make_jobs(3, full))]
    grids += [(root / "ablations" / name, ab.make_jobs(name, dict(steps_per_epoch=ab.EPOCH, seeds=5, n_eval_random=5,
                                                                  n_eval_star=0), cells=ab.ABLATIONS[name]["cells"]()))
              for name in ("exit_trap", "backend_check")]
    checked = 0
    for out, jobs in grids:
        for job in pf.with_backends(jobs, out, fused=out != root):  # as the ablations choose their backends
            path = out / f"{job.name}.json"
            if path.exists():  # a finished job: the runner skips it only if these are its arguments
                assert json.loads(path.read_text())["job"]["kwargs"] == job.kwargs, job.name
                checked += 1
    assert checked >= 26


@pytest.mark.slow
def test_quick_reproduction_through_the_cli(tmp_path):
    from pathrl.cli import main

    out = tmp_path / "pf"
    assert main(["reproduce", "path-following", "--quick", "--out", str(out)]) == 0
    for f in (
        "reward_curves.png",
        "trajectories_random.png",
        "trajectories_star.png",
        "metrics.md",
        "README.md",
    ):
        assert (out / f).stat().st_size > 0, f
    df = pd.read_csv(out / "metrics.csv")
    star = df[df.paths == "star"]
    assert len(star) == len(pf.CONFIGS) + 2
    assert "pure pursuit (UnicyclePath)" in set(star.method)
    assert star.loc[star.method == "pure pursuit (UnicyclePath)", "completion_rate"].item() == 1.0
    readme = (out / "README.md").read_text()
    assert "Wall time" in readme and "pathrl reproduce path-following --quick" in readme
    assert "| configuration | seeds | backend |" in readme and "| DDPG UnicyclePath, curriculum | 1 | sb3 |" in readme
    job = json.loads(next(out.glob("ddpg-path-curriculum-*.json")).read_text())
    assert job["switch_step"] == 15 * pf.settings()["steps_per_epoch"]
    assert job["job"]["kwargs"]["epoch_eval_steps"] == 100 and job["job"]["name"].endswith("-ee100")
    assert len(job["arrays"]) > 0
    assert job["backend"] == "sb3" and "backend" not in job["job"]["kwargs"]  # quick mode's short runs: SB3
    # a rerun resumes: no job is run again
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
    main(["reproduce", "path-following", "--quick", "--out", str(out)])
    assert mtimes == {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}
