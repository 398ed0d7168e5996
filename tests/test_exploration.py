"""The PPS reproduction: Figure 3's protocol, the callbacks, the jobs, the quick CLI run, and a
runner killed mid-way and resumed."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from pathrl.analysis.evaluation import (
    distance_short_of_goal,
    evaluate_episode,
    evaluation_schedule,
    goal_reached,
    return_boxplot,
    settling_episode,
    summarize_run,
)
from pathrl.envs.double_integrator import DoubleIntegratorEnv
from pathrl.envs.rewards import G1, G2
from pathrl.experiments.exploration import (
    EXTENSIONS,
    PAPER_COVERAGE,
    _check_resumable,
    make_jobs,
    method_label,
)
from pathrl.experiments.exploration_report import _grid_points, busy_seconds, check_claims
from pathrl.experiments.runner import Job, load_result
from pathrl.rl.agents import make_agent
from pathrl.rl.callbacks import EpisodeEvaluator, StateRecorder

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


class ConstantPolicy:
    def __init__(self, a):
        self.a = np.array([a], dtype=np.float32)

    def predict(self, obs, deterministic=True):
        return self.a, None


# ------------------------------------------------------------------------------ Figure 3 protocol
def test_schedule_is_last_ten_episodes_ten_apart():
    assert evaluation_schedule(1000) == list(range(910, 1001, 10))
    assert evaluation_schedule(30) == list(range(3, 31, 3))  # quick mode: spacing shrinks
    assert evaluation_schedule(4) == [1, 2, 3, 4]
    with pytest.raises(ValueError, match="total_episodes"):
        evaluation_schedule(0)


def test_goal_reached():
    assert goal_reached(G2) == "G2" and goal_reached(G1) == "G1"
    assert goal_reached((6.3, 0.2)) == "G2"
    assert goal_reached((0.0, 0.0)) == "none" and goal_reached((6.0, 1.0)) == "none"
    with pytest.raises(ValueError, match="radius"):
        goal_reached(G2, radius=0.0)


def test_evaluate_episode_is_the_env_rollout_from_the_origin():
    env = DoubleIntegratorEnv()
    env.reset()
    expected = sum(env.step(np.array([0.3]))[1] for _ in range(100))
    result = evaluate_episode(ConstantPolicy(0.3))
    assert result["return"] == pytest.approx(expected)
    assert result["final_state"] == pytest.approx(env.state.tolist())
    assert result["goal"] == "none"  # full throttle ends against the wall, past G2
    with pytest.raises(ValueError, match="exploring starts"):
        evaluate_episode(ConstantPolicy(0.0), DoubleIntegratorEnv(exploring_starts=True))


def test_summarize_run_scores_and_counts_goals():
    evals = [{"return": r, "goal": g} for r, g in [(100, "G2"), (110, "G2"), (60, "G1"), (2, "none")]]
    s = summarize_run(evals)
    assert s["score"] == pytest.approx(68.0)
    assert (s["n_g1"], s["n_g2"], s["reaches_g2"]) == (1, 2, True)
    assert summarize_run(evals[2:])["reaches_g2"] is False
    with pytest.raises(ValueError):
        summarize_run([])


def test_boxplot_draws_the_ceiling(tmp_path):
    fig = return_boxplot({"SAC": [10, 20, 30], "PPS": [90, 100, 110]}, ceiling=114.0, path=tmp_path / "b.png")
    ax = fig.axes[0]
    assert any(np.allclose(line.get_ydata(), 114.0) for line in ax.lines)
    assert (tmp_path / "b.png").stat().st_size > 1000
    with pytest.raises(ValueError):
        return_boxplot({})


# ------------------------------------------------------------------------------------- callbacks
@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_state_recorder_keeps_every_next_state(algo):
    rec = StateRecorder()
    model = make_agent(algo, DoubleIntegratorEnv(), seed=0)
    model.learn(256, callback=rec)
    X = rec.states
    assert X.shape == (256, 2)
    # the 100th state ends episode 1; it is the terminal state, not the next episode's (0, 0)
    assert not np.allclose(X[99], 0.0)
    # consecutive states within an episode follow the dynamics' bound on velocity change
    assert np.all(np.abs(np.diff(X[:99, 1])) <= 0.1 + 1e-5)


def test_episode_evaluator_calls_at_scheduled_episodes():
    calls = []
    ev = EpisodeEvaluator(lambda m: calls.append(m.num_timesteps) or {"return": 1.0}, at_episodes=[1, 3])
    make_agent("ppo", DoubleIntegratorEnv(), seed=0).learn(384, callback=ev)
    assert [r["episode"] for r in ev.results] == [1, 3]
    assert calls == [100, 300]
    assert len(ev.episode_returns) == 3
    with pytest.raises(ValueError, match="at_episodes"):
        EpisodeEvaluator(lambda m: {}, [0])


# ------------------------------------------------------------------------------------------- jobs
def test_jobs_one_per_method_and_seed():
    jobs = make_jobs(range(3), 1000)
    assert len(jobs) == 21 and len({j.name for j in jobs}) == 21
    assert {j.name for j in jobs if j.name.endswith("s00")} == {
        "ppo-s00", "ppo-es-s00", "ddpg-s00", "ddpg-es-s00", "sac-s00", "sac-es-s00", "pps-s00"}
    assert make_jobs([0], 500, methods=[("pps_ft", False)])[0].kwargs["finetune_steps"] == 500
    assert make_jobs([0], 500, methods=[("pps_sb3", False)])[0].kwargs["preset"] == "sb3"
    control = make_jobs([0], 500, methods=[("sac_sb3", False)], backend="sb3")[0]  # the control of pps_sb3: online SAC, SB3 nets
    assert (control.name, control.fn) == ("sac_sb3-s00", "pathrl.experiments.exploration:run_online")
    assert control.kwargs == dict(algo="sac", exploring_starts=False, seed=0, steps=500, preset="sb3", method="sac_sb3")
    longer = make_jobs([0], 500, methods=[("sac_2x", False)], backend="sb3")[0]  # the control of pps_ft: SAC for twice the steps
    assert longer.kwargs == dict(algo="sac", exploring_starts=False, seed=0, steps=1000, preset="sb2", method="sac_2x",
                                 timeout_as_terminal=True)
    # within a seed the slowest jobs come first
    assert [j.name for j in make_jobs([0], 500, methods=EXTENSIONS)] == [
        "pps_sb3-s00", "sac_sb3-s00", "sac_2x-s00", "pps_ft-s00"]
    # the paper configuration carries SB2's settings that no SB3 constructor argument holds
    assert make_jobs([0], 500, methods=[("sac", True)], backend="sb3")[0].kwargs == dict(
        algo="sac", exploring_starts=True, seed=0, steps=500, preset="sb2", timeout_as_terminal=True)
    assert make_jobs([0], 500, methods=[("ddpg", False)], backend="sb3")[0].kwargs == dict(
        algo="ddpg", exploring_starts=False, seed=0, steps=500, preset="sb2", timeout_as_terminal=True, obs_clip=5.0)
    assert make_jobs([0], 500, methods=[("pps_ft", False)], backend="sb3")[0].kwargs["timeout_as_terminal"] is True
    assert "timeout_as_terminal" not in control.kwargs  # SB3's settings bootstrap through time limits
    # the first reproduction's arguments (results on disk) do not change, or resuming refuses them
    assert make_jobs([0], 500, methods=[("pps", False)], backend="sb3", sb2_settings=False)[0].kwargs == dict(
        seed=0, steps=500, preset="sb2", finetune_steps=0)
    assert make_jobs([0], 500, methods=[("sac", True)], backend="sb3", sb2_settings=False)[0].kwargs == dict(
        algo="sac", exploring_starts=True, seed=0, steps=500, preset="sb2")
    with pytest.raises(ValueError, match="method"):
        make_jobs([0], 500, methods=[("pps", True)])
    with pytest.raises(ValueError, match="method"):
        make_jobs([0], 500, methods=[("sac_sb3", True)])
    assert method_label("sac", True) == "SAC + ES"


def test_resume_refuses_results_made_with_other_settings(tmp_path):
    (tmp_path / "ppo-s00.json").write_text(json.dumps({"job": {"kwargs": {"steps": 99}}}))
    with pytest.raises(ValueError, match="another --out"):
        _check_resumable([Job("ppo-s00", "m:f", {"steps": 100})], tmp_path)
    _check_resumable([Job("ppo-s00", "m:f", {"steps": 99})], tmp_path)


def test_busy_seconds_is_the_union_of_job_intervals():
    runs = {"a": {"started_at": 0.0, "finished_at": 10.0}, "b": {"started_at": 5.0, "finished_at": 12.0},
            "c": {"started_at": 100.0, "finished_at": 101.0}, "d": None}
    assert busy_seconds(runs) == pytest.approx(13.0)
    assert busy_seconds({}) == 0.0


def test_grid_points_rebuild_the_occupancy_grid():
    from pathrl.analysis.coverage import occupancy_grid

    rng = np.random.default_rng(0)
    X = rng.uniform([-10, -2.5], [10, 2.5], size=(500, 2))
    grid = occupancy_grid(X, bins=20)
    np.testing.assert_array_equal(occupancy_grid(_grid_points(grid), bins=20), grid)


# -------------------------------------------------------------------------------- whole pipeline
def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1", MPLBACKEND="Agg")
    env.pop("PATHRL_QUICK", None)
    return env


def test_quick_cli_reproduction_under_five_minutes(tmp_path):
    out = tmp_path / "quick"
    t0 = time.perf_counter()
    # quick mode's 2 seeds of every method (14 jobs) at its QUICK_STEPS: every code path, the tables,
    # claims and plots (benchmarks time it against the 60 s target; this only guards against a hang)
    subprocess.run([PYTHON, "-m", "pathrl.cli", "reproduce", "exploration", "--quick", "--out",
                    str(out)], check=True, env=_env(), cwd=tmp_path, capture_output=True, timeout=600)
    assert time.perf_counter() - t0 < 300
    for name in ("README.md", "coverage.md", "coverage.csv", "returns.csv", "returns_boxplot.png",
                 "occupancy_pps.png", "occupancy_sac_es.png"):
        assert (out / name).exists(), name
    csv_text = (out / "coverage.csv").read_text()
    assert "paper_coverage" in csv_text and "79.3" in csv_text
    assert "--quick" in (out / "README.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished_jobs"] == summary["total_jobs"] == 14 and summary["steps"] == 500
    assert {r["method"] for r in summary["rows"]} >= {"PPS", "SAC", "SAC + ES"}
    assert (out / "claims.md").exists() and len(summary["claims"]) >= 10


KILLABLE = textwrap.dedent(
    """
    import sys
    from pathrl.experiments.exploration import reproduce
    reproduce(seeds=3, steps=300, out=sys.argv[1], methods=[("ppo", False), ("ddpg", False)], progress=False)
    """
)


def test_killed_runner_loses_no_finished_job_and_leaves_no_half_file(tmp_path):
    out = tmp_path / "runs"
    script = tmp_path / "run.py"
    script.write_text(KILLABLE)
    proc = subprocess.Popen([PYTHON, str(script), str(out)], env=_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and len(list(out.glob("*-s0?.json"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p.stem: p.stat().st_mtime_ns for p in out.glob("*-s0?.json")}
    assert 2 <= len(finished) < 6, "the kill should land mid-way"
    for name in finished:  # every result the killed run left is whole
        assert load_result(out, name) is not None

    subprocess.run([PYTHON, str(script), str(out)], env=_env(), check=True, capture_output=True, timeout=300)
    after = {p.stem: p.stat().st_mtime_ns for p in out.glob("*-s0?.json")}
    assert len(after) == 6
    for name, mtime in finished.items():
        assert after[name] == mtime, f"{name} was redone"
    assert not list(out.glob(".*.tmp"))
    sessions = json.loads((out / "sessions.json").read_text())
    assert sessions[-1]["jobs_run"] == 6 - len(finished)


def test_run_online_ablations():
    from pathrl.experiments.exploration import run_online

    r = run_online("ddpg", False, 0, 200, noise_sigma=0.2, timeout_as_terminal=True)
    assert r["noise_sigma"] == 0.2 and r["timeout_as_terminal"] is True
    assert r["n_states"] == 200 and len(r["episode_returns"]) == 2
    with pytest.raises(ValueError, match="noise_sigma"):
        run_online("sac", False, 0, 200, noise_sigma=0.2)
    control = run_online("sac", False, 0, 200, preset="sb3", method="sac_sb3")
    assert (control["algo"], control["preset"]) == ("sac_sb3", "sb3")
    longer = run_online("sac", False, 0, 400, method="sac_2x")
    assert (longer["algo"], longer["steps"], longer["n_states"], len(longer["episode_returns"])) == ("sac_2x", 400, 400, 4)
    for kw in (dict(preset="sb2"), dict(algo="ddpg")):  # the variant must name its own algo and preset
        with pytest.raises(ValueError, match="method must be None or a variant"):
            run_online(**{"algo": "sac", "preset": "sb3", **kw}, exploring_starts=False, seed=0, steps=200,
                       method="sac_sb3")


def test_run_pps_and_its_extensions_small():
    from pathrl.experiments.exploration import run_pps

    r = run_pps(0, 300)
    assert r["algo"] == "pps" and r["n_states"] == 300 and r["gradient_steps"] == 200
    assert [e["gradient_step"] for e in r["evaluations"]] == [100, 200]  # 100 gradient steps apart
    ft = run_pps(0, 300, finetune_steps=200, method="pps_ft")
    assert ft["algo"] == "pps_ft" and "offline_score" in ft and len(ft["episode_returns"]) == 2
    assert ft["offline_score"] == pytest.approx(r["score"])  # same seed, same offline phase
    with pytest.raises(ValueError, match="method"):
        run_pps(0, 300, method="sac")


def test_settling_episode_finds_when_learning_returns_level_off():
    r = np.r_[np.zeros(50), np.full(150, 10.0)]
    # the 10-episode mean first reaches 80% of the final level (8) at episode 58
    assert settling_episode(r) == 58
    assert settling_episode(np.zeros(200)) is None  # no positive final level
    assert settling_episode(np.ones(5)) is None  # shorter than the window
    with pytest.raises(ValueError, match="one-dimensional"):
        settling_episode(np.ones((10, 10)))


def _row(algo, es, coverage, median, g2, runs=11, spread=None):
    row = {"algo": algo, "exploring_starts": es, "runs": runs, "coverage_mean": coverage,
           "coverage_min": coverage - 1, "coverage_max": coverage + 1, "return_median": median,
           "runs_reaching_g2": g2}
    if spread is not None:  # per-run values: the claims then carry bootstrap intervals
        offsets = np.linspace(-spread, spread, runs)
        row.update(scores=(median + offsets).tolist(), coverage_box_values=(coverage + offsets / 10).tolist(),
                   coverage_box_mean=coverage, g2_flags=[i < g2 for i in range(runs)])
    return row


def test_claims_follow_the_numbers():
    rows = [_row(a, es, PAPER_COVERAGE[(a, es)] + 1.0, 70.0, 0, spread=2.0) for (a, es) in PAPER_COVERAGE]
    claims = {c["claim"]: c for c in check_claims(rows)}
    by_claim = {k: c["verdict"] for k, c in claims.items()}
    assert all(v == "holds" for k, v in by_claim.items() if "within" in k)  # every cell 1 point off, tight
    assert by_claim["PPS beats SAC (no exploring starts) on median return"] == "does not hold"  # a tie is no win
    assert by_claim["PPS about equal to SAC + ES (difference of medians within ±10)"] == "holds"
    assert claims["PPS beats SAC (no exploring starts) on median return"]["holds"] is False

    rows = [r if r["algo"] != "pps" else _row("pps", False, 90.0, 95.0, 11, spread=2.0) for r in rows]
    rows[0]["coverage_box_mean"] += 10  # DDPG 11 points off the paper
    rows[0]["coverage_box_values"] = [v + 10 for v in rows[0]["coverage_box_values"]]
    by_claim = {c["claim"]: c["verdict"] for c in check_claims(rows)}
    assert by_claim["DDPG coverage over the state box within ±5 points of the paper's 15.5%"] == "does not hold"
    assert by_claim["PPS coverage over the state box within ±5 points of the paper's 79.3%"] == "does not hold"  # 10.7 above
    assert by_claim["PPS coverage >= the paper's 79.3%"] == "holds"
    assert by_claim["PPS beats SAC (no exploring starts) on median return"] == "holds"
    assert by_claim["PPS beats SAC (no exploring starts) on runs reaching G2"] == "holds"
    assert by_claim["PPS about equal to SAC + ES (difference of medians within ±10)"] == "does not hold"  # 25 apart
    assert not any(k.startswith("PPS + fine-tuning") for k in by_claim)  # extensions only when run

    no_sac = [r for r in rows if (r["algo"], r["exploring_starts"]) != ("sac", False)]
    assert {c["verdict"] for c in check_claims(no_sac) if "beats SAC" in c["claim"]} == {"not measured"}

    # "PPS, SB3 nets" against SAC and, once it has runs, against its control "SAC, SB3 nets"
    rows.append(_row("pps_sb3", False, 90.0, 90.0, 11, spread=2.0))
    by_claim = {c["claim"]: c["verdict"] for c in check_claims(rows)}
    assert by_claim["PPS, SB3 nets beats SAC (no exploring starts) on median return"] == "holds"
    assert not any("beats SAC, SB3 nets" in k for k in by_claim)  # no control runs yet
    rows.append(_row("sac_sb3", False, 12.0, 99.0, 11, spread=2.0))
    claims = {c["claim"]: c for c in check_claims(rows)}
    assert claims["PPS, SB3 nets beats SAC, SB3 nets (no exploring starts) on median return"]["verdict"] == "does not hold"
    assert claims["PPS, SB3 nets beats SAC, SB3 nets (no exploring starts) on runs reaching G2"]["verdict"] == "does not hold"
    # a median win whose interval includes 0 is not settled: overlapping wide spreads
    rows += [_row("pps_ft", False, 86.0, 91.0, 11, spread=30.0), _row("sac_2x", False, 14.0, 89.0, 0, spread=30.0)]
    by_claim = {c["claim"]: c["verdict"] for c in check_claims(rows)}
    assert by_claim["PPS + fine-tuning beats SAC, twice the steps (no exploring starts) on median return"] == "not settled"
    # the visited-range reading gets its own cells once runs store it
    assert not any("visited range" in k for k in by_claim)
    rows[1].update(coverage_visited_values=[30.0 + v / 100 for v in range(11)], coverage_visited_mean=30.05)
    by_claim = {c["claim"]: c["verdict"] for c in check_claims(rows)}
    assert by_claim["PPO coverage over the visited range within ±5 points of the paper's 20.8%"] == "does not hold"
    assert by_claim["DDPG coverage over the visited range within ±5 points of the paper's 15.5%"] == "not measured"
    # rows without per-run values: a median win cannot be settled
    bare = [_row(a, es, PAPER_COVERAGE[(a, es)], 90.0 if a == "pps" else 70.0, 0) for (a, es) in PAPER_COVERAGE]
    by_claim = {c["claim"]: c["verdict"] for c in check_claims(bare)}
    assert by_claim["PPS beats SAC (no exploring starts) on median return"] == "not settled"
    assert by_claim["DDPG coverage over the state box within ±5 points of the paper's 15.5%"] == "not settled"


@pytest.mark.parametrize("estimate, low, high, verdict", [
    (5.0, 1.0, 9.0, "holds"),
    (5.0, 0.0, 9.0, "not settled"),  # an interval reaching 0 does not exclude it
    (5.0, -1.0, 9.0, "not settled"),
    (0.0, -1.0, 1.0, "does not hold"),  # a tie is no win
    (-5.0, -9.0, -1.0, "does not hold"),
    (5.0, None, None, "not settled"),  # one run: no interval
    (None, None, None, "not measured"),
])
def test_claim_verdict_edge_cases(estimate, low, high, verdict):
    from pathrl.experiments.exploration_report import claim_verdict

    assert claim_verdict(estimate, low, high) == verdict


def test_an_ablation_gives_no_interval_and_no_win_below_six_runs_a_side():
    """Two runs far above their control's once read "holds": a bootstrap over 2 runs is only their
    spread. Below MIN_RUNS_FOR_INTERVAL a side the difference stands alone and is "not settled"."""
    from pathrl.experiments.exploration_ablation_report import (
        MIN_RUNS_FOR_INTERVAL,
        _interval,
        format_difference,
    )
    from pathrl.experiments.exploration_report import claim_verdict

    assert MIN_RUNS_FOR_INTERVAL == 6  # 1 - 2**(1 - n) >= 0.95 first at n = 6
    for n in (2, 5):
        d, lo, hi = _interval([111.0 + i for i in range(n)], [74.0 + i for i in range(12)])
        assert d == pytest.approx(np.median([111.0 + i for i in range(n)]) - 79.5) and lo is hi is None
        assert claim_verdict(d, lo, hi) == "not settled"
        assert "no interval: fewer than 6 runs a side" in format_difference(d, lo, hi)
    d, lo, hi = _interval([111.0 + i for i in range(6)], [74.0 + i for i in range(6)])
    assert lo is not None and lo > 0 and claim_verdict(d, lo, hi) == "holds"
    assert _interval([], [1.0] * 6) == (None, None, None)


def test_within_verdict_and_bootstrap_interval():
    from pathrl.experiments.exploration_report import bootstrap_interval, claim_verdict, within_verdict

    assert within_verdict(0.0, -4.0, 4.0, -5.0, 5.0) == "holds"
    assert within_verdict(0.0, -5.0, 5.0, -5.0, 5.0) == "holds"  # the margin's edge counts as within
    assert within_verdict(3.0, -1.0, 7.0, -5.0, 5.0) == "not settled"
    assert within_verdict(6.0, 4.0, 8.0, -5.0, 5.0) == "does not hold"
    assert claim_verdict(80.0, 79.5, 81.0, threshold=79.3) == "holds"
    with pytest.raises(ValueError, match="low <= high"):
        claim_verdict(1.0, 2.0, 0.0)
    mean, low, high = bootstrap_interval([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5 and 1.0 <= low < 2.5 < high <= 4.0
    assert bootstrap_interval([1.0, 2.0, 3.0, 4.0]) == (mean, low, high)  # seeded
    with pytest.raises(ValueError, match="values"):
        bootstrap_interval([])


def test_table2_coverage_readings_of_committed_and_new_runs():
    from pathrl.experiments.exploration_report import table2_coverage

    old_sac_2x = {"algo": "sac_2x", "steps": 200_000, "coverage": 13.0, "bins": 200}
    t = table2_coverage(old_sac_2x)
    assert (t["box"], t["visited"], t["own_grid"], t["own_bins"], t["bins"]) == (None, None, 13.0, 200, 141)
    old_ft = {"algo": "pps_ft", "steps": 100_000, "coverage": 85.9, "bins": 141}
    assert table2_coverage(old_ft)["box"] is None  # counted its tree only
    new = {"algo": "pps_ft", "steps": 100_000, "coverage": 86.0, "bins": 141, "coverage_visited": 90.0,
           "coverage_own_grid": 80.0, "bins_own_grid": 200, "states_counted": "tree + online"}
    t = table2_coverage(new)
    assert (t["box"], t["visited"], t["own_grid"], t["counted"]) == (86.0, 90.0, 80.0, "tree + online")


def test_each_result_records_the_code_that_made_it(tmp_path):
    from pathrl.experiments.runner import run_jobs

    job = Job("one", "pathrl.experiments.exploration:method_label", {"algo": "sac"})
    (tmp_path / "out").mkdir()
    with pytest.raises(TypeError, match="'one': .*method_label must return a dict, got str"):
        run_jobs([job], tmp_path / "out", progress=False)
    job = Job("one", "pathrl.analysis.evaluation:summarize_run", {"evaluations": [{"return": 1.0, "goal": "G1"}]})
    result = run_jobs([job], tmp_path / "out", progress=False)["one"]
    code = result["code"]
    assert code["pathrl"] == __import__("pathrl").__version__
    if code["commit"] is not None:  # a git checkout: the commit is a full sha
        assert len(code["commit"]) == 40 and isinstance(code["dirty"], bool)


def test_run_jobs_uses_the_results_its_caller_already_loaded(tmp_path):
    from pathrl.experiments.runner import run_jobs

    out = tmp_path / "out"
    jobs = [Job(name, "pathrl.analysis.evaluation:summarize_run",
                {"evaluations": [{"return": r, "goal": "G1"}]}) for name, r in (("a", 1.0), ("b", 2.0))]
    done = run_jobs(jobs[:1], out, progress=False)
    finished = {"a": done["a"], "b": None}
    (out / "a.json").unlink()  # were "a" read again, it would now be missing and rerun
    results = run_jobs(jobs, out, progress=False, finished=finished)
    assert results["a"] is done["a"] and not (out / "a.json").exists()
    assert results["b"] == load_result(out, "b") and results["b"]["score"] == 2.0
    with pytest.raises(ValueError, match="finished must hold every job's result or None; missing: b"):
        run_jobs(jobs, out, progress=False, finished={"a": None})


def test_code_provenance_counts_runs_per_commit_and_compares_pathrl_with_now():
    from pathrl.experiments.runner import _git, code_provenance

    head = _git("rev-parse", "HEAD")
    if head is None:
        pytest.skip("not a git checkout")
    clean = _git("status", "--porcelain", "--untracked-files=no", "--", "pathrl") == ""
    here = _git("rev-parse", "HEAD:pathrl")
    # an older commit whose pathrl/ differs from HEAD's, if the history holds one
    older = next(
        (c for c in (_git("rev-list", "--max-count=200", "HEAD") or "").split()[1:]
         if _git("rev-parse", f"{c}:pathrl") not in (None, here)),
        None,
    )
    results = {
        "a": {"code": {"commit": head, "dirty": False}},
        "b": {"code": {"commit": head, "dirty": False}},
        "c": {"code": {"commit": head, "dirty": True}},
        "d": {"algo": "sac"},  # made before results recorded their code
        "e": None,  # not finished: not counted
    }
    if older:
        results["f"] = {"code": {"commit": older, "dirty": False}}
    rows = code_provenance(results)
    by_key = {(r["commit"], r["dirty"]): r for r in rows}
    assert rows[0] == {"commit": head, "dirty": False, "jobs": 2, "same_as_now": True if clean else None, "changed": []}
    assert by_key[(head, True)]["same_as_now"] is None  # uncommitted changes: cannot tell
    assert by_key[(None, None)] == {"commit": None, "dirty": None, "jobs": 1, "same_as_now": None, "changed": []}
    if older:
        assert by_key[(older, False)]["same_as_now"] is (False if clean else None)
        if clean:  # the files that differ, named
            changed = by_key[(older, False)]["changed"]
            assert changed and all(f.startswith("pathrl/") for f in changed)
    assert sum(r["jobs"] for r in rows) == 4 + bool(older)

    from pathrl.experiments.exploration import warn_other_code

    if older and clean:
        with pytest.warns(UserWarning, match=r"1 finished run\(s\) in out were made by a commit whose pathrl/ differs"):
            assert warn_other_code(results, "out") == 1
    results.pop("f", None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_other_code(results, "out") == 0  # same code, unknown code or no record: no warning


def test_report_only_writes_the_finished_runs_and_runs_nothing(tmp_path):
    from pathrl.experiments.exploration import reproduce

    out = tmp_path / "rep"
    with pytest.raises(ValueError, match="no finished run"):
        reproduce(seeds=2, steps=200, out=out, report_only=True)
    # one finished job, made by the runner; the report must not run the 13 others
    reproduce(seeds=1, steps=200, out=out, methods=[("ppo", False)], progress=False)
    summary = reproduce(seeds=2, steps=200, out=out, report_only=True)
    assert summary["finished_jobs"] == 1 and summary["total_jobs"] == 14
    assert sorted(p.name for p in out.glob("*-s*.json")) == ["ppo-s00.json"]
    assert "Jobs finished: 1 of 14" in (out / "README.md").read_text()
    assert "not measured" in (out / "claims.md").read_text()
    runs_md = (out / "runs.md").read_text()
    assert "| seed | PPO |" in runs_md and "| 0 | " in runs_md and "| 1 | " not in runs_md


def test_summary_gives_the_spread_of_a_runs_evaluations():
    from pathrl.experiments.exploration_report import summarize

    def run(seed, returns):
        return {"algo": "pps", "exploring_starts": False, "seed": seed, "score": float(np.mean(returns)),
                "returns": returns, "goals": ["G2"] * len(returns), "n_g1": 0, "n_g2": len(returns),
                "reaches_g2": True, "coverage": 86.0, "seconds_per_step": 0.005, "steps": 1000}

    rows = summarize({"a": run(0, [50.0, 70.0]), "b": run(1, [60.0, 60.0]), "c": run(2, [40.0, 80.0])})
    assert rows[0]["evaluation_sd_median"] == pytest.approx(10.0)  # sds 10, 0 and 20
    assert rows[0]["env_steps"] == 1000
    tuned = dict(run(0, [50.0]), algo="pps_ft", finetune_steps=1000)  # fine-tuning interacts as much again
    assert summarize({"t": tuned})[0]["env_steps"] == 2000
    assert summarize({"a": run(0, [50.0])})[0]["evaluation_sd_median"] is None


def test_report_names_the_backend_of_each_method_and_its_packages(monkeypatch):
    from pathrl.experiments import exploration_report as er

    def run(algo, seed, backend=None):
        r = {"algo": algo, "exploring_starts": False, "seed": seed, "score": 50.0, "returns": [50.0],
             "goals": ["G1"], "n_g1": 1, "n_g2": 0, "reaches_g2": False, "coverage": 10.0,
             "seconds_per_step": 0.002, "steps": 1000, "wall_seconds": 60.0}
        return r if backend is None else dict(r, backend=backend)  # no record: made by SB3, before backends

    rows = er.summarize({"a": run("sac", 0, "sbx"), "b": run("sac", 1, "sbx"), "c": run("ppo", 0),
                         "d": run("ddpg", 0, "sb3"), "e": run("ddpg", 1, "sbx")})
    assert {r["algo"]: r["backends"] for r in rows} == {"sac": ["sbx"], "ppo": ["sb3"], "ddpg": ["sb3", "sbx"]}
    versions = {"torch": "2.13.0+cpu", "stable-baselines3": "2.9.2", "jax": "0.10.2", "jaxlib": "0.10.1",
                "flax": "0.12.8", "sbx-rl": "0.28.0"}
    monkeypatch.setattr(er, "_version", versions.__getitem__)
    machine = er._machine(["sbx", "sb3"])
    assert "torch 2.13.0+cpu, stable-baselines3 2.9.2" in machine
    assert "jax 0.10.2, jaxlib 0.10.1, flax 0.12.8, sbx-rl 0.28.0" in machine
    assert "jax" not in er._machine(["sb3"])  # no sbx run: JAX is not named
    summary = {"rows": rows, "sessions": [], "steps": 1000, "seeds": 2, "finished_jobs": 5, "total_jobs": 5,
               "busy_wall_seconds": 0.0, "job_seconds": 300.0, "session_wall_seconds": 0.0, "ceiling": 100.0}
    readme = er._readme(summary, [])
    assert "| method | runs | backend | ms per env step |" in readme
    assert "| SAC | 2 | sbx | 2.00 |" in readme and "| DDPG | 2 | sb3, sbx |" in readme and "| PPO | 1 | sb3 |" in readme
    assert "jax 0.10.2" in readme


def test_per_run_table_says_where_each_seed_ends():
    from pathrl.experiments.exploration_report import _per_seed_markdown, per_run

    def run(algo, seed, score, goals, es=False):
        return {"algo": algo, "exploring_starts": es, "seed": seed, "score": score, "goals": goals,
                "n_g1": goals.count("G1"), "n_g2": goals.count("G2"), "reaches_g2": goals.count("G2") >= 5,
                "coverage": 10.0 + seed, "evaluations": [], "wall_seconds": 120.0,
                "code": {"commit": "a" * 40, "dirty": False}}

    results = {"pps-s01": run("pps", 1, 60.0, ["G2"] * 6 + ["none"] * 4),
               "sac-s00": run("sac", 0, 74.5, ["G1"] * 10),
               "pps-s00": run("pps", 0, 3.7, ["none"] * 6 + ["G1"] * 4),
               "sac-s01": None}
    rows = per_run(results)
    assert [(r["method"], r["seed"], r["ends_at"]) for r in rows] == [
        ("SAC", 0, "G1"), ("PPS", 0, "neither"), ("PPS", 1, "G2")]
    assert rows[0]["wall_minutes"] == 2.0 and rows[0]["commit"] == "a" * 10 and rows[0]["short_of_goal"] is None
    table = _per_seed_markdown(rows)
    assert "| seed | SAC | PPS |" in table
    assert "| 0 | 74.5 (G1) | 3.7 (neither) |" in table and "| 1 |  | 60.0 (G2) |" in table


def test_cli_exploration_only_flags_refused_for_path_following(capsys):
    from pathrl.cli import main as cli_main

    for flag in ("--extensions", "--report-only"):
        assert cli_main(["reproduce", "path-following", flag]) == 2  # one line, exit 2 (issue 19)
        assert "for the exploration experiment" in capsys.readouterr().err


def test_median_difference_interval_is_seeded_and_tells_a_clear_win_from_a_draw():
    from pathrl.analysis.evaluation import median_difference_interval

    sac = [74.0, 74.2, 74.4, 74.5, 74.5, 74.5, 74.6, 74.6, 74.7, 74.7, 74.7]
    win = [90.0, 91.0, 92.0, 93.0, 95.0]
    diff, low, high = median_difference_interval(win, sac)
    assert diff == pytest.approx(92.0 - 74.5) and 0 < low <= diff <= high
    assert median_difference_interval(win, sac) == (diff, low, high)  # same seed, same interval
    mixed = [3.7, 72.0, 75.7, 85.8, 89.4]  # a higher median, but two runs below every SAC run
    diff, low, high = median_difference_interval(mixed, sac)
    assert diff > 0 and low < 0 < high
    for bad, match in (({"level": 1.0}, "level must be in"), ({"n_resamples": 5}, "n_resamples must be an integer in"),
                       ({"scores": []}, "scores must be a non-empty"), ({"baseline": [1.0, float("nan")]}, "baseline must be")):
        kwargs = {"scores": win, "baseline": sac, **bad}
        with pytest.raises(ValueError, match=match):
            median_difference_interval(**kwargs)


def test_median_claims_give_the_bootstrap_interval_when_rows_carry_scores():
    rows = [_row("sac", False, 12.0, 74.5, 0), _row("pps", False, 86.0, 92.0, 3, runs=3)]
    rows[0]["scores"], rows[1]["scores"] = [74.4, 74.5, 74.6], [90.0, 92.0, 95.0]
    claim = {c["claim"]: c for c in check_claims(rows)}["PPS beats SAC (no exploring starts) on median return"]
    assert claim["holds"] is True
    assert claim["evidence"].startswith("PPS 92.0 (median of 3 runs) against SAC 74.5 (of 11); difference +17.5, "
                                        "95% bootstrap interval [+")


def test_distance_short_of_goal_counts_only_episodes_at_a_goal():
    evals = [{"final_state": [5.9, 0.0], "goal": "G2"}, {"final_state": [-2.5, 0.03], "goal": "G1"},
             {"final_state": [0.0, 0.0], "goal": "none"}]
    assert distance_short_of_goal(evals) == pytest.approx((0.1 + 0.03) / 2)
    assert distance_short_of_goal(evals[2:]) is None


# ------------------------------------------------------------------------------ issue 16
def test_coverage_over_the_box_and_over_the_visited_range():
    from pathrl.analysis.coverage import coverage, visited_range_coverage

    rng = np.random.default_rng(0)
    states = np.c_[rng.uniform(0.0, 1.0, 5000), rng.uniform(0.0, 0.5, 5000)]  # a corner of the box
    assert coverage(states, bins=20) < 2.0  # 1/20 x 1/10 of the box
    assert visited_range_coverage(states, bins=20) == 100.0  # the grid spans the visited states only
    grid, _, _ = np.histogram2d(states[:, 0], states[:, 1], bins=20)
    assert visited_range_coverage(states, bins=20) == 100.0 * np.count_nonzero(grid) / 400
    assert visited_range_coverage(np.zeros((10, 2)), bins=3) == pytest.approx(100 / 9)  # a point: one bin
    with pytest.raises(ValueError, match="states"):
        visited_range_coverage(np.zeros((0, 2)))


def test_clipped_observation_is_what_sb2_ddpg_saw():
    import torch as th

    from pathrl.rl.agents import ClippedObservation

    env = DoubleIntegratorEnv()
    clip = ClippedObservation(env.observation_space)
    x = th.tensor([[6.0, 2.0], [-9.0, -0.5], [4.0, 0.0]])
    assert clip(x).tolist() == [[5.0, 2.0], [-5.0, -0.5], [4.0, 0.0]]  # x = 6 (G2) looks like x = 5
    with pytest.raises(ValueError, match="low"):
        ClippedObservation(env.observation_space, low=1.0, high=1.0)


def test_ablation_command_quick(tmp_path):
    """The ablation command end to end in quick mode: jobs, controls run beside them (quick mode
    never reads committed runs), a table, a figure, and a resume that reruns nothing."""
    from pathrl.experiments.exploration_ablations import reproduce_ablation

    out = tmp_path / "clip"
    summary = reproduce_ablation("timeout_terminal", seeds=1, steps=200, quick=True, out=out, progress=False)
    names = sorted(p.stem for p in out.glob("*-s00.json"))
    assert names == sorted([f"{m}_bootstrap-s00" for m in ("ppo", "ppo_es", "ddpg", "ddpg_es", "sac", "sac_es")]
                           + ["ppo-s00", "ppo-es-s00", "ddpg-s00", "ddpg-es-s00", "sac-s00", "sac-es-s00"])
    assert (out / "README.md").exists() and (out / "returns.png").exists() and (out / "table.csv").exists()
    row = summary["rows"][0]
    assert row["runs"] == row["control_runs"] == 1 and row["low"] is None  # one run a side: no interval
    assert row["coverage_difference"] == pytest.approx(row["coverage_box"] - row["control_coverage_box"])
    assert row["coverage_low"] is None and "coverage change [95% interval]" in (out / "README.md").read_text()
    assert load_result(out, "ppo_bootstrap-s00")["timeout_as_terminal"] is False
    assert load_result(out, "ppo-s00")["timeout_as_terminal"] is True  # the control: the paper configuration
    assert load_result(out, "ppo_bootstrap-s00")["states"].dtype == np.float32
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*.json") if p.stem != "summary"}
    reproduce_ablation("timeout_terminal", seeds=1, steps=200, quick=True, out=out, progress=False, report_only=True)
    assert all(p.stat().st_mtime_ns == t for p, t in mtimes.items())
    with pytest.raises(ValueError, match="ablation must be one of"):
        reproduce_ablation("nope", quick=True, out=out)
    r = subprocess.run([PYTHON, "-m", "pathrl.cli", "reproduce", "exploration", "--ablation", "pps_budget",
                        "--seeds", "0", "--quick"], env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "seeds" in r.stderr and "Traceback" not in r.stderr


def test_the_paper_configuration_trains_pps_for_the_stated_budget_and_pps_budget_keeps_the_old_one():
    """PPS of the paper configuration takes PPS_GRADIENT_STEPS_PER_TRANSITION gradient steps per tree
    transition (3e5 at the paper's 1e5); the first reproduction keeps SAC's count (no argument), and
    ``pps_budget``, the ablation the budget came from, is compared with PPS at that old count."""
    from pathrl.experiments.exploration import PPS_GRADIENT_STEPS_PER_TRANSITION
    from pathrl.experiments.exploration_ablations import ablation_jobs

    assert PPS_GRADIENT_STEPS_PER_TRANSITION == 3
    for method in ("pps", "pps_ft"):
        (job,) = make_jobs([0], 1000, methods=[(method, False)], backend="sb3")
        assert job.kwargs["gradient_steps"] == 3000, method
        (old,) = make_jobs([0], 1000, methods=[(method, False)], backend="sb3", sb2_settings=False)
        assert "gradient_steps" not in old.kwargs, method
    (sb3_nets,) = make_jobs([0], 1000, methods=[("pps_sb3", False)], backend="sb3")
    assert "gradient_steps" not in sb3_nets.kwargs  # an extension at SB3's settings, not the paper's
    ((_, budget, control),) = ablation_jobs("pps_budget", [0], 100_000)
    assert "gradient_steps" not in control.kwargs and "gradient_steps" not in budget.kwargs
    ((_, ft, ft_control), _) = ablation_jobs("pps_ft_long", [11], 100_000)
    assert ft_control.kwargs["gradient_steps"] == ft.kwargs["gradient_steps"] == 300_000
    # the committed reproduction ran its PPS at that budget, and pps_budget holds the old runs as its controls
    committed = ROOT / "results/exploration-fused"
    for seed in (0, 21):
        assert load_result(committed, f"pps-s{seed:02d}")["gradient_steps"] == 300_000
        assert load_result(committed / "ablations/pps_budget", f"pps-s{seed:02d}")["gradient_steps"] == 99_900


def test_fine_tuned_pps_ablations_budgets_and_their_committed_jobs():
    """``pps_ft_long`` triples ``pps_ft_bootstrap``'s fine-tuning and its SAC control takes the same
    env interaction (tree plus online steps); ``pps_ft_bootstrap``'s committed runs keep their job
    arguments, so a rerun resumes them instead of training them again."""
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    jobs = {j.name: j.kwargs for _, j, _ in ablation_jobs("pps_ft_long", [11], 1000)}
    assert jobs["pps_ft_long-s11"]["finetune_steps"] == 3000 and jobs["pps_ft_long-s11"]["gradient_steps"] == 3000
    assert jobs["pps_ft_long-s11"]["timeout_as_terminal"] is False and jobs["pps_ft_long-s11"]["method"] == "pps_ft"
    assert jobs["sac_4x_boot-s11"]["steps"] == 1000 + 3000 and jobs["sac_4x_boot-s11"]["timeout_as_terminal"] is False
    assert ABLATIONS["pps_ft_long"].extra["leads"][0] == ("pps_ft_long", "sac_4x_boot")
    committed = ROOT / "results/exploration-fused"
    folder = committed / "ablations/pps_ft_bootstrap"
    triples = ablation_jobs("pps_ft_bootstrap", range(11, 22), 100_000, [folder, committed])
    assert len(triples) == 22
    for _, job, _ in triples:
        assert load_result(folder, job.name)["job"]["kwargs"] == job.kwargs, job.name


def test_pps_ft_b256_is_pps_ft_long_with_batch_256_and_its_controls_take_the_same_batch():
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    long = {j.name.split("-")[0]: j.kwargs for _, j, _ in ablation_jobs("pps_ft_long", [11], 100_000)}
    b256 = {j.name.split("-")[0]: (j.kwargs, c.name) for _, j, c in ablation_jobs("pps_ft_b256", [11], 100_000)}
    assert sorted(b256) == ["pps_ft_b256", "sac_4x_boot_b256", "sac_es_4x_boot_b256"]
    assert b256["pps_ft_b256"][0] == {**long["pps_ft_long"], "overrides": {"batch_size": 256}}
    assert b256["sac_4x_boot_b256"][0] == {**long["sac_4x_boot"], "overrides": {"batch_size": 256}}
    es, control = b256["sac_es_4x_boot_b256"]
    assert control == "sac-es-s11" and es["exploring_starts"] is True and es["steps"] == 400_000
    assert es["timeout_as_terminal"] is False and es["overrides"] == {"batch_size": 256}
    a = ABLATIONS["pps_ft_b256"]
    assert ("pps_ft_b256", "sac_4x_boot_b256") in a.extra["leads"] and ("pps_ft_b256", "sac_es_4x_boot_b256") in a.extra["leads"]
    pilot = ROOT / "results/exploration-fused/ablations/pps_ft_b256/pilot/pilot.jsonl"
    runs = [json.loads(line) for line in pilot.read_text().splitlines()]
    for run in runs:  # the scores the ablation's text quotes are the pilot's, to the digit
        assert f"{run['score']:.2f}" in a.changes, run


def test_pps_sb2_sac_is_pps_on_sb2s_sac_and_its_leads_read_sac_sb2_fuseds_runs(tmp_path):
    from pathrl.experiments.exploration_ablation_report import _leads
    from pathrl.experiments.exploration_ablations import ABLATIONS, Variant, ablation_jobs

    ((v, job, control),) = ablation_jobs("pps_sb2_sac", [0], 100_000)
    assert job.kwargs == {**control.kwargs, "backend": "fused", "init": "sb2", "sac_algorithm": "sb2"}
    assert control.kwargs["gradient_steps"] == 300_000 and job.fn.endswith("run_pps")
    # a lead over another ablation's variant reads that ablation's folder beside this one's
    (tmp_path / "sac_sb2_fused").mkdir()
    for seed, score in ((0, 40.0), (1, 50.0)):
        (tmp_path / "sac_sb2_fused" / f"sac_sb2-s{seed:02d}.json").write_text(json.dumps({"seed": seed, "score": score}))
    mine = Variant("pps_sb2", "PPS, SB2's SAC (fused)", ("pps", False), {})
    pairs = [(mine, s, {"seed": s, "score": x, "steps": 100}, None) for s, x in ((0, 70.0), (1, 90.0))]
    ablation = ABLATIONS["pps_sb2_sac"]
    (lead, *_) = _leads(ablation, pairs, [tmp_path / "pps_sb2_sac"])
    assert lead["over"] == "SAC, SB2's SAC v1 and init (fused) (`sac_sb2_fused`)"
    assert (lead["runs"], lead["other_runs"], lead["median"], lead["other_median"]) == (2, 2, 80.0, 45.0)
    assert lead["difference"] == 35.0


def test_pps_ft_tree_is_pps_ft_long_on_fused_from_the_trees_states_beside_its_twin_from_the_origin():
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    long = {j.name.split("-")[0]: j.kwargs for _, j, _ in ablation_jobs("pps_ft_long", [11], 100_000)}
    tree = {j.name.split("-")[0]: j.kwargs for _, j, _ in ablation_jobs("pps_ft_tree", [11], 100_000)}
    assert tree["pps_ft_fused"] == {**long["pps_ft_long"], "backend": "fused"}
    assert tree["pps_ft_tree"] == {**tree["pps_ft_fused"], "finetune_starts": "tree"}
    assert tree["sac_es_4x_boot"] == {**long["sac_4x_boot"], "exploring_starts": True}
    leads = ABLATIONS["pps_ft_tree"].extra["leads"]
    assert ("pps_ft_tree", "pps_ft_fused") in leads and ("pps_ft_tree", "pps_ft_long:sac_4x_boot") in leads
    ((_, b256, _),) = ablation_jobs("pps_ft_tree_b256", [11], 100_000)
    assert b256.kwargs == {**tree["pps_ft_tree"], "overrides": {"batch_size": 256}}
    for _, other in ABLATIONS["pps_ft_tree_b256"].extra["leads"]:  # every sibling it reads is a real variant
        if isinstance(other, str):
            name, variant = other.split(":")
            assert variant in {v.key for v in ABLATIONS[name].variants}, other


def test_pps_ft_net256_is_pps_ft_long_with_256_unit_networks_and_every_sibling_lead_names_a_real_variant():
    from pathrl.experiments.exploration_ablations import ABLATIONS, ablation_jobs

    long = {j.name.split("-")[0]: j.kwargs for _, j, _ in ablation_jobs("pps_ft_long", [11], 100_000)}
    ((_, net, control),) = ablation_jobs("pps_ft_net256", [11], 100_000)
    assert net.kwargs == {**long["pps_ft_long"], "overrides": {"policy_kwargs": {"net_arch": [256, 256]}}}
    assert control.name == "pps-s11"
    for ablation in ABLATIONS.values():
        for _, other in ablation.extra.get("leads", ()):
            if isinstance(other, str) and ":" in other:
                name, variant = other.split(":")
                assert variant in {v.key for v in ABLATIONS[name].variants}, (ablation.name, other)


def test_an_ablation_row_on_another_grid_than_its_controls_gets_no_coverage_change_and_no_table2_cell():
    from pathrl.experiments.exploration_ablation_report import _variant_row
    from pathrl.experiments.exploration_ablations import Variant

    def run(seed, cov, bins, steps):
        return {"seed": seed, "score": 70.0 + seed, "reaches_g2": False, "coverage": cov, "coverage_visited": cov,
                "bins": bins, "steps": steps, "algo": "sac", "states_counted": "training"}

    v = Variant("sac_4x", "SAC, 4e5 steps", ("sac", False), {})
    other = _variant_row(v, [(v, s, run(s, 7.0, 282, 400_000), run(s, 12.0, 141, 100_000)) for s in range(3)])
    assert other["coverage_difference"] is None and other["cell"].startswith("not comparable: its coverage is on a "
                                                                              "grid of 282 bins a dimension, its control's on 141")
    same = _variant_row(v, [(v, s, run(s, 7.0 + s, 141, 100_000), run(s, 12.0, 141, 100_000)) for s in range(3)])
    assert same["coverage_difference"] == pytest.approx(-4.0) and "paper 20.4%" in same["cell"]


def test_pps_budget_run_scores_each_budget_and_the_rule():
    from pathrl.experiments.exploration_ablations import run_pps_budget

    r = run_pps_budget(0, 300, budgets=(100, 200, 400), every=10, mc_every=50)
    assert [t["step"] for t in r["trace"]] == list(range(10, 401, 10))
    assert sorted(r["scores"]) == ["100", "200", "400"]
    mc = [t for t in r["trace"] if "mc_return" in t]
    assert [t["step"] for t in mc] == list(range(50, 401, 50))
    s = r["scores"]["400"]
    assert s["score"] == pytest.approx(np.mean([t["return"] for t in r["trace"][-10:]]))
    assert 100 <= r["rule_step"] <= 400 and "score" in r["rule_score"]
    with pytest.raises(ValueError, match="multiples"):
        run_pps_budget(0, 300, budgets=(105,), every=10)


def test_the_budget_report_keeps_held_out_seeds_apart_from_those_the_budget_was_chosen_on():
    from pathrl.experiments.exploration_ablation_report import _budget_groups, _budget_rows

    def run(seed, score):
        sc = {"score": score, "n_g2": 0, "reaches_g2": score > 90, "q_s0": 1.0, "mc_return": 2.0}
        return {"seed": seed, "scores": {"300000": sc}, "rule_score": sc, "rule_step": 1000}

    runs = [run(s, 100.0 + s) for s in range(4)]
    sac = [{"seed": s, "score": 50.0} for s in range(4)]
    (title, g_runs, g_sac), = _budget_groups(runs[:2], sac[:2], range(2))  # every seed chose: one table
    assert title == "All seeds" and len(g_runs) == 2
    groups = _budget_groups(runs, sac, range(2))
    assert [[r["seed"] for r in g] for _, g, _ in groups] == [[0, 1, 2, 3], [0, 1], [2, 3]]
    assert [[c["seed"] for c in g] for _, _, g in groups] == [[0, 1, 2, 3], [0, 1], [2, 3]]
    assert "Held-out seeds (2: 2-3)" in groups[2][0]
    held = _budget_rows(groups[2][1], groups[2][2])
    assert held[0]["budget"] == 300000 and held[0]["median"] == pytest.approx(102.5) and held[0]["g2"] == 2
    assert held[0]["vs_sac"] == pytest.approx(52.5)


def test_trajectory_optimal_return_is_achievable_and_beats_the_dp_policy():
    """The ceiling's solver on a shorter episode: its return is the env's for its forces, and at
    least what the DP policy earns through the env (the full 100-step value, 115.42 from three
    initial guesses and from the DP policy, is in its docstring)."""
    import pathrl.bellman as b

    value = b.trajectory_optimal_return(horizon=40)
    dp_policy, _ = b.finite_horizon_dp(b.discretise(801, 51, 5), 40).rollout((0.0, 0.0))
    assert dp_policy - 0.05 <= value < 2 * 40
    assert b.trajectory_optimal_return(horizon=40) == value  # deterministic (and cached)
    with pytest.raises(ValueError, match="start"):
        b.trajectory_optimal_return(start=(11.0, 0.0))


def test_a_lead_over_a_sibling_with_fewer_seeds_compares_the_same_seeds_only(tmp_path):
    """``pps_ft_net256``'s lead over ``pps_ft_tree:sac_es_4x_boot``: the sibling has seeds 11-17 only,
    so the lead is over the seeds both have, not this variant's every run against the sibling's few."""
    import json

    from pathrl.experiments.exploration_ablation_report import _leads
    from pathrl.experiments.exploration_ablations import ABLATIONS

    ablation = ABLATIONS["pps_ft_net256"]
    variant = ablation.variants[0]
    mine = {s: {"seed": s, "score": 100.0 + s, "steps": 100_000} for s in range(11, 22)}
    (tmp_path / "pps_ft_tree").mkdir()
    for s in range(11, 18):
        (tmp_path / "pps_ft_tree" / f"sac_es_4x_boot-s{s}.json").write_text(json.dumps({"seed": s, "score": 90.0}))
    pairs = [(variant, s, r, None) for s, r in mine.items()]
    row = next(r for r in _leads(ablation, pairs, [tmp_path / "pps_ft_net256"]) if "`pps_ft_tree`" in r["over"])
    assert row["runs"] == row["other_runs"] == 7
    assert row["median"] == 114.0 and row["difference"] == pytest.approx(24.0)  # median of seeds 11-17 only
