"""The spinning metric, the speed-curvature correlation, the interval helpers that count every
run, and the ablation grids and report of ``pathrl reproduce path-following --ablation``."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import pathrl  # noqa: F401
from pathrl.analysis.path_metrics import (
    difference_interval,
    format_interval,
    holds,
    mean_interval,
    replay_speed_curvature,
    run_episode,
    speed_curvature_correlation,
    spinning,
    summarize,
    trajectory_spinning,
    upcoming_curvature,
)
from pathrl.control.pursuit import PurePursuit
from pathrl.envs.paths import Path
from pathrl.experiments import path_following_ablations as ab


def test_spinning_metric_on_constructed_trajectories():
    # circling in place: omega 2 rad/s at the 0.2 m/s floor (0.02 m a step), 100 steps
    circle = spinning(np.full(100, 2.0), np.full(100, 0.02))
    assert circle["spin_fraction"] == 1.0
    assert circle["turns"] == pytest.approx(100 * 0.2 / (2 * math.pi))
    # driving straight, or turning fast while moving 0.08 m a step, is not spinning
    assert spinning(np.zeros(50), np.full(50, 0.1)) == dict(spin_fraction=0.0, turns=0.0)
    assert spinning(np.full(50, -2.0), np.full(50, 0.08))["spin_fraction"] == 0.0
    # half the steps spin, in opposite directions: no net turn
    mixed = spinning([2.0, -2.0, 0.5, 0.0], [0.01, 0.01, 0.01, 0.2])
    assert mixed["spin_fraction"] == 0.5 and mixed["turns"] == pytest.approx(0.05 / (2 * math.pi))
    assert math.isnan(spinning([], [])["spin_fraction"])
    with pytest.raises(ValueError, match="same length"):
        spinning([1.0], [0.1, 0.2])
    # the same from poses: three full turns in place, wrapped headings
    th = np.arange(0, 3 * 2 * math.pi + 1e-9, 0.2)
    poses = np.stack([np.zeros_like(th), np.zeros_like(th), (th + math.pi) % (2 * math.pi) - math.pi], axis=1)
    from_poses = trajectory_spinning(poses)
    assert from_poses["spin_fraction"] == 1.0 and from_poses["turns"] == pytest.approx(th[-1] / (2 * math.pi))


def test_upcoming_curvature_and_speed_correlation():
    L = Path([(0, 0), (2, 0), (2, 2)])  # a right angle at arc length 2
    k = upcoming_curvature(L, [0.5, 1.5, 2.0, 2.5], window=1.0)
    np.testing.assert_allclose(k, [0.0, math.pi / 2, 0.0, 0.0])
    s = np.linspace(0, 3.9, 40)
    kk = upcoming_curvature(L, s)
    assert speed_curvature_correlation(1.0 - 0.3 * kk, kk) == pytest.approx(-1.0)
    assert math.isnan(speed_curvature_correlation(np.full(40, 0.2), kk))  # one speed: undefined
    with pytest.raises(ValueError, match="same length"):
        speed_curvature_correlation([1, 2, 3], [1, 2])


def test_pure_pursuit_slows_before_turns_and_episode_ctes():
    env = gym.make("pathrl/UnicyclePath-v0", path="random", lookahead=0.3, max_episode_steps=1500).unwrapped
    ep = run_episode(PurePursuit.from_env(env), env, seed=10_001)
    assert ep["finished"] and ep["speeds"].shape == ep["curvature_ahead"].shape and ep["speeds"].size > 50
    m = summarize([ep])
    assert m["speed_curvature_r"] < -0.2  # it slows where the path turns
    # the same numbers replayed from the stored trajectory (as for committed results)
    u, k = replay_speed_curvature(ep["trajectory"], ep["path"], lookahead=0.3)
    np.testing.assert_allclose(u, ep["speeds"], atol=1e-5)
    np.testing.assert_allclose(k, ep["curvature_ahead"], atol=1e-5)
    assert m["n_cte"] == 1 and m["mean_cte_all"] >= m["mean_cte"] > 0
    # an episode that never gets settle metres along the path: no cross-track error after
    # reaching it, counted as such
    short = gym.make("pathrl/UnicyclePath-v0", path="line", max_episode_steps=5).unwrapped
    never = run_episode(PurePursuit.from_env(short), short, seed=0, settle=100.0)
    assert math.isnan(never["mean_cte"]) and np.isfinite(never["mean_cte_all"])
    assert summarize([ep, never])["n_cte"] == 1


def test_intervals_count_every_run():
    iv = mean_interval([1.0, 2.0, np.nan, 3.0])
    assert iv["n"] == 4 and iv["n_undefined"] == 1 and iv["mean"] == pytest.approx(2.0)
    assert 1.0 <= iv["lo"] < 2.0 < iv["hi"] <= 3.0
    assert "n=4; 1 undefined" in format_interval(iv)
    assert format_interval(mean_interval([np.nan, np.nan])) == "undefined (n=2; 2 undefined)"
    one = mean_interval([5.0])
    assert math.isnan(one["lo"]) and format_interval(one) == "5.00 (n=1)"
    d = difference_interval([10, 11, 12, 10.5], [1, 2, 1.5, 0.5])
    assert holds(d) and d["mean"] == pytest.approx(9.625)
    assert not holds(difference_interval([1, 2, 3], [1.5, 2.5, 2.0]))
    assert mean_interval([1.0, 2.0, 3.0]) == mean_interval([1.0, 2.0, 3.0])  # seeded


def test_ablation_grids():
    s = dict(steps_per_epoch=4000, seeds=5, n_eval_random=5, n_eval_star=0)
    jobs = ab.make_jobs("exit_trap", s)
    cells = ab.exit_trap_cells()
    assert len(cells) == 2 * 2 * 3 * 2 + 1 and len(jobs) == 5 * len(cells)
    assert len({j.name for j in jobs}) == len(jobs)
    assert [j.kwargs["seed"] for j in jobs[: len(cells)]] == [0] * len(cells)  # seed-major
    first = jobs[0].kwargs
    assert (first["epochs"], first["steps_per_epoch"], first["warmup_path"]) == (15, 4000, "line_edge")
    assert first["env_kwargs"]["on_leave"] == "terminate" and first["net"] == "paper"
    g95 = [j for j in jobs if j.kwargs["env_kwargs"]["gamma"] == 0.95]
    assert g95 and all(j.kwargs["agent_kwargs"]["gamma"] == 0.95 for j in g95)  # env and agent agree
    f3 = ab.make_jobs("figure3", dict(s, n_eval_star=10))
    assert {j.kwargs.get("warmup_path") for j in f3 if "warmup_path" in j.kwargs} == {"line"}
    assert any(j.name.startswith("classical-path") for j in f3)
    rot = ab.make_jobs("rotation", dict(s, n_eval_star=10))
    assert {j.kwargs["env_kwargs"]["rotation_penalty"] for j in rot if "algo" in j.kwargs} == {True, False}
    progress = [j for j in rot if "progress_reward" in j.kwargs.get("env_kwargs", {})]  # the creeping check
    assert len(progress) == 5 and {j.kwargs["env_kwargs"]["progress_reward"] for j in progress} == {ab.PROGRESS_REWARD}
    assert all("prog3" in j.name for j in progress) and not any("progress_reward" in j.kwargs["env_kwargs"] for j in jobs)
    assert {j.kwargs["env_kwargs"]["on_leave"] for j in f3 if "algo" in j.kwargs} == {ab.FIGURE3_EXIT_RULE}
    assert sum("algo" in j.kwargs for j in ab.make_jobs("curriculum", dict(s, seeds=10))) == 40
    versus = [(a, b) for t, a, b in ab.exit_trap_contrasts(cells) if t.endswith("PPO vs DDPG")]
    assert len(versus) == 12  # every exit rule x discount x preset cell, PPO against DDPG in it
    assert all((a.algo, b.algo) == ("ppo", "ddpg") and a == dataclasses.replace(b, algo="ppo") for a, b in versus)
    with pytest.raises(ValueError, match="ablation"):
        ab.settings("nope")


def _fake_run(cell, seed, rps, left):
    rng = np.random.default_rng(seed)
    e = cell.epochs
    curve = np.full(e, rps) + rng.normal(0, 0.1, e)
    metrics = dict(completion_rate=0.5, mean_cte=np.nan if seed == 0 else 0.1, mean_cte_all=0.4,
                   spin_fraction=0.01, turns=1.0, speed_curvature_r=np.nan)
    return dict(algo=cell.algo, seed=seed, train_cpu_seconds=1.0, metrics_random=metrics,
                epoch_reward_per_step=curve, epoch_det_reward_per_step=curve + 1, epoch_n_episodes=np.full(e, 10),
                epoch_left_field=np.full(e, left), epoch_finished=np.zeros(e), epoch_wall_fraction=np.zeros(e),
                epoch_spin_fraction=np.zeros(e), epoch_completion=np.full(e, 1 - left),
                job=dict(kwargs=dict(env_kwargs=dict(on_leave=cell.on_leave))))


def test_exit_trap_report_from_results(tmp_path):
    base, pen = ab.Cell("ppo", "spinning_up", "terminate", 0.99), ab.Cell("ppo", "spinning_up", "penalty", 0.99)
    results = {f"{base.name}4000-s{i}": _fake_run(base, i, -1.5, 0.95) for i in range(3)}
    results |= {f"{pen.name}4000-s{i}": _fake_run(pen, i, 6.0, 0.1) for i in range(3)}
    results["missing-s9"] = None
    text = ab.report("exit_trap", results, tmp_path, "pathrl reproduce path-following --ablation exit_trap", 1.0)
    assert "Finished jobs: 6 of 7" in text
    row = next(line for line in text.splitlines() if line.startswith("| PPO Spinning Up: penalty vs terminate"))
    assert "**holds**" in row and "3 vs 3" in row
    assert "(n=3; 1 undefined)" in text  # seed 0's cross-track error is undefined, and said so
    # a penalty run recorded without Eq. 9's own reward: undefined there, not averaged away
    assert "undefined (n=3; 3 undefined)" in text
    assert (tmp_path / "README.md").exists() and (tmp_path / "curves.png").stat().st_size > 0
    assert (tmp_path / "cells.png").stat().st_size > 0


def test_cli_ablation_bad_input(capsys, tmp_path):
    from pathrl.cli import main

    assert main(["reproduce", "path-following", "--ablation", "rotation", "--report-only", "--quick",
                 "--out", str(tmp_path)]) == 0  # runs nothing, reports the finished jobs: none
    assert "Finished jobs: 0 of 4" in (tmp_path / "README.md").read_text()
    assert not list(tmp_path.glob("*.json"))

    assert main(["reproduce", "path-following", "--ablation", "exit_trap", "--steps", "10"]) == 2
    assert "--steps" in capsys.readouterr().err
    assert main(["reproduce", "exploration", "--ablation", "exit_trap"]) == 2
    assert main(["reproduce", "path-following", "--ablation", "exit_trap", "--seeds", "0", "--quick",
                 "--out", "/nonexistent-never-written"]) == 2
    assert "seeds" in capsys.readouterr().err


def test_reproduction_tables_say_how_many_runs_have_a_value():
    from pathrl.experiments.path_following import _fmt

    row = dict(n_seeds=3, mean_cte=0.5, mean_cte_std=0.1, mean_cte_n=2, time_to_finish=np.nan, time_to_finish_n=0,
               max_cte=np.nan, max_cte_n=0, completion=0.4, completion_std=0.0, completion_n=3)
    assert _fmt(row, "mean_cte", "{:.2f}") == "0.50 ± 0.10 (2 of 3 runs)"
    assert _fmt(row, "max_cte", "{:.2f}") == "undefined (0 of 3 runs)"
    assert _fmt(row, "time_to_finish", "{:.1f}") == "-"
    assert _fmt(row, "completion", "{:.2f}") == "0.40 ± 0.00"


@pytest.mark.slow
def test_quick_ablation_through_the_library_resumes(tmp_path):
    cells = [ab.Cell("ppo", "spinning_up", "penalty", 0.95)]
    results = ab.reproduce("exit_trap", quick=True, out=tmp_path, cells=cells)
    (r,) = results.values()
    assert r["train_steps"] == 15 * 100 and len(r["epoch_spin_fraction"]) == 15
    assert r["ppo_stop_iters"].shape == (15,)
    text = (tmp_path / "README.md").read_text()
    assert "Finished jobs: 1 of 1" in text and "PPO, Spinning Up, penalty, gamma 0.95" in text
    mtimes = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.json")}
    ab.reproduce("exit_trap", quick=True, out=tmp_path, cells=cells)
    assert mtimes == {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.json")}
    # a report rewritten from the finished runs keeps the command and wall time of the run that made them
    first = (tmp_path / "README.md").read_text().splitlines()[:5]
    ab.reproduce("exit_trap", quick=True, out=tmp_path, cells=cells, report_only=True)
    assert (tmp_path / "README.md").read_text().splitlines()[:5] == first and "--report-only" not in first[2]


def test_the_committed_figure3_runs_load_at_their_full_budget_in_quick_mode(tmp_path):
    from matplotlib.figure import Figure

    cells, done = ab.committed_runs("figure3")
    assert [c.on_leave for c in cells] == [ab.FIGURE3_EXIT_RULE] * 2 and len(done) == 11  # 2 x 5 seeds + pure pursuit
    assert all(r["train_steps"] == ab.FIGURE3_EPOCHS * ab.EPOCH for r in done.values() if not r.get("tracker"))
    fig, lines = ab.committed_figure3()
    assert isinstance(fig, Figure) and any("PPO's mean curve is at or above DDPG's" in line for line in lines)
    assert ab.committed_figure3(folder=tmp_path) == (None, [])  # nothing committed there: nothing drawn


def test_the_curriculum_reads_the_runs_it_shares_and_only_those(tmp_path):
    """At its full budget the curriculum's runs with it (seeds 0-4) are figure3's and PPO's without it
    rotation's Eq. 9 cell: the same jobs, read from the committed folders. A run there with other
    arguments is not taken, and one finished in the curriculum's own folder stays its own."""
    import json
    import pathlib

    from pathrl.resources import results_dir

    a = ab.ABLATIONS["curriculum"]
    full = dict(steps_per_epoch=ab.EPOCH, seeds=a["seeds"], n_eval_random=a["n_eval_random"], n_eval_star=a["n_eval_star"])
    committed = pathlib.Path(results_dir("path-following/ablations"))
    jobs = ab.with_backends(ab.make_jobs("curriculum", full, a["cells"]()), committed / "curriculum", fused=True)
    shared = ab.shared_runs("curriculum", jobs, committed / "curriculum")
    by = {other: sorted(k for k, r in shared.items() if r["shared_from"] == other) for other in a["shares"]}
    assert len(by["figure3"]) == 10 and all("-line-" in k and int(k[-1]) < 5 for k in by["figure3"])
    assert by["rotation"] == [f"ppo-su-clamp-g99-random-50x4000-s{i}" for i in range(5)]
    job = jobs[0]
    (tmp_path / "figure3").mkdir()
    (tmp_path / "figure3" / f"{job.name}.json").write_text(json.dumps({"job": {"kwargs": {**job.kwargs, "seed": 99}}}))
    assert ab.shared_runs("curriculum", [job], tmp_path / "curriculum") == {}  # other arguments: not the same run
    (tmp_path / "figure3" / f"{job.name}.json").write_text(json.dumps({"job": {"kwargs": job.kwargs}}))
    assert list(ab.shared_runs("curriculum", [job], tmp_path / "curriculum")) == [job.name]
    (tmp_path / "curriculum").mkdir()
    (tmp_path / "curriculum" / f"{job.name}.json").write_text(json.dumps({"job": {"kwargs": job.kwargs}}))
    assert ab.shared_runs("curriculum", [job], tmp_path / "curriculum") == {}  # its own run stays its own


def test_the_ppo_update_cells_change_one_setting_each_and_reach_the_fused_ppo():
    """Each ``ppo_update`` cell changes the settings it names and nothing else: its job is the
    exit-trap clamp cell's but for them, the preset's own cells are the exit-trap grid's (shared),
    and the overrides reach the fused algorithm (policy settings through ``policy_kwargs``)."""
    from pathrl.experiments.path_following import paper_net
    from pathrl.rl import fused

    s = ab.settings("ppo_update")
    cells = ab.ablation_cells("ppo_update")
    assert len({c.name for c in cells}) == len(cells) == 9
    su, sb3 = cells[:2]
    assert su in ab.exit_trap_cells() and sb3 in ab.exit_trap_cells()
    base = su.job(0, s["steps_per_epoch"], s["n_eval_random"], s["n_eval_star"]).kwargs
    for c in cells[2:]:
        kw = c.job(0, s["steps_per_epoch"], s["n_eval_random"], s["n_eval_star"]).kwargs
        start = base if c.preset == "spinning_up" else sb3.job(0, s["steps_per_epoch"], s["n_eval_random"],
                                                               s["n_eval_star"]).kwargs
        assert {k: v for k, v in kw.items() if k != "agent_kwargs"} == {k: v for k, v in start.items() if k != "agent_kwargs"}
        agent = dict(kw["agent_kwargs"])
        policy = agent.pop("policy_kwargs", {})
        assert {**agent, **policy} == {**start["agent_kwargs"], **dict(c.agent)}
        model = fused.make("ppo", c.preset, env=_unicycle_task(),
                           **{**agent, "policy_kwargs": {**paper_net("ppo"), **policy}})
        for k, v in c.agent:
            assert getattr(model, k) == v, (c.name, k)
    assert not any(c.agent for c in ab.exit_trap_cells())  # the grid's jobs keep their arguments
    pairs = ab.ppo_update_contrasts(cells)
    assert pairs[-1][1:] == (su, sb3) and all(b in (su, sb3) for _, _, b in pairs)


def _unicycle_task():
    from pathrl.rl.fused.path_following import make_task

    return make_task({"on_leave": "clamp"}, n_paths=2)


def test_the_rotation_report_counts_pure_pursuit_without_training_episodes(tmp_path):
    eq9, norot, progress = ab.ablation_cells("rotation")
    results = {f"{c.name}4000-s{i}": _fake_run(c, i, 5.0, 0.0) for c in (eq9, norot, progress) for i in range(2)}
    results["classical-path-clamp-ev20x10"] = dict(tracker="pure pursuit", metrics_random=dict(completion_rate=1.0))
    text = ab.report("rotation", results, tmp_path, "pathrl reproduce path-following --ablation rotation", 1.0)
    row = next(line for line in text.splitlines() if line.startswith("| pure pursuit"))
    assert "undefined (n=1; 1 undefined)" in row and "| 1.00 (n=1) |" in row  # no training episodes, said so
    assert "progress term 3 vs Eq. 9" in text


def test_the_ppo_update_report_contrasts_each_change_with_its_preset(tmp_path):
    cells = ab.ablation_cells("ppo_update")
    results = {f"{c.name}4000-s{i}": _fake_run(c, i, 1.0 + (c.preset == "path_following") + 3 * bool(c.agent), 0.0)
               for c in cells for i in range(3)}
    text = ab.report("ppo_update", results, tmp_path, "pathrl reproduce path-following --ablation ppo_update", 1.0)
    row = next(line for line in text.splitlines() if line.startswith("| Spinning Up + lambda 0.95 vs Spinning Up"))
    assert "3 vs 3" in row and "**holds**" in row  # each change against the preset it starts from
    assert "Spinning Up's update alone" in text and (tmp_path / "cells.png").exists()


def test_the_committed_curriculum_loads_its_own_and_its_shared_runs_in_quick_mode(tmp_path):
    from matplotlib.figure import Figure

    cells, done = ab.committed_runs("curriculum")
    assert len(done) == 40 and all(r["train_steps"] == ab.FIGURE3_EPOCHS * ab.EPOCH for r in done.values())
    assert {r.get("shared_from") for r in done.values()} >= {"figure3", "rotation"}
    fig, lines = ab.committed_curriculum()
    assert isinstance(fig, Figure) and "## With minus without the curriculum" in lines
    assert any("completion rate (star)" in line and "epochs 16-50" in line for line in lines)
    assert ab.committed_curriculum(folder=tmp_path / "curriculum") == (None, [])
