"""Tests of the plain functions behind notebook 05's panels (pathrl.widgets.pps_panels) and of the
reader of the exploration reproduction's runs (pathrl.experiments.exploration_runs)."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from pathrl.analysis.coverage import coverage
from pathrl.experiments import exploration_runs as er
from pathrl.experiments.exploration import method_label
from pathrl.experiments.runner import save_result
from pathrl.planning.rrt import grow_lqr_rrt
from pathrl.resources import results_dir
from pathrl.widgets import pps_panels as pp


# ----------------------------------------------------------------------------- the RRT growing
def test_grown_tree_slices_are_the_trees_of_smaller_budgets():
    pp._TREES.clear()
    big = pp.grown_tree(400, seed=5)
    assert len(big) == 400 and pp._TREES[(5, 10)] is big
    for n in (7, 95, 233):  # inside a batch, on a batch edge, and in the middle of a trajectory
        small, direct = pp.grown_tree(n, seed=5), grow_lqr_rrt(n, seed=5)
        assert len(small) == n
        np.testing.assert_array_equal(small.next_states, direct.next_states)
        np.testing.assert_array_equal(small.parents, direct.parents)
        np.testing.assert_array_equal(small.actions, direct.actions)
    assert pp._TREES[(5, 10)] is big  # no regrowing for a smaller budget
    assert len(pp.grown_tree(450, seed=5)) == 450 and len(pp._TREES[(5, 10)]) == 450
    other = pp.grown_tree(50, seed=6)
    assert not np.array_equal(other.next_states, big.next_states[:50])


def test_rrt_snapshot_coverage_and_figure():
    pp._TREES.clear()
    cov, fig = pp.rrt_snapshot(300, seed=1, max_steps=600)
    assert cov == pytest.approx(coverage(grow_lqr_rrt(300, seed=1).next_states))
    assert 0 < cov <= 100
    assert len(pp._TREES[(1, 10)]) == 600  # grown once to max_steps
    assert isinstance(fig, Figure)
    titles = [ax.get_title() for ax in fig.axes]
    assert any("300 transitions" in t for t in titles)
    cov2, fig2 = pp.rrt_snapshot(600, seed=1, curve=False)
    assert cov2 == pytest.approx(coverage(pp._TREES[(1, 10)].next_states))
    assert len(fig2.axes) < len(fig.axes)  # no coverage-curve panel


@pytest.mark.parametrize("kwargs, name", [({"n_steps": 0}, "n_steps"), ({"n_steps": 10, "seed": -1}, "seed"),
                                          ({"n_steps": 50, "max_steps": 20}, "max_steps")])
def test_rrt_snapshot_bad_arguments(kwargs, name):
    with pytest.raises(ValueError, match=name):
        pp.rrt_snapshot(**kwargs)


def test_coverage_curve_grows_and_rrt_beats_random_actions():
    steps = pp.budgets(2000, points=6)
    assert steps[0] == 100 and steps[-1] == 2000 and np.all(np.diff(steps) > 0)
    curve = pp.coverage_curve(2000, seed=0, points=6)
    np.testing.assert_array_equal(curve.steps, steps)
    assert curve.rrt[-1] > curve.random[-1]  # the tree spreads, random forces diffuse around (0, 0)
    assert curve.random_es[-1] > curve.random[-1]
    assert np.all((curve.rrt > 0) & (curve.rrt <= 100))


def test_rrt_panel_builds_headless():
    p = pp.rrt_panel(200, seed=0)
    assert p.kwargs == {"n_steps": 200, "seed": 0}
    with pytest.raises(ValueError, match="max_steps"):
        pp.rrt_panel(5)


# ----------------------------------------------------------------------------- committed runs
def _fake_run(algo, es, seed, cov, score, goals, bins=4):
    occ = np.zeros((bins, bins), dtype=np.int32)
    occ.flat[: max(1, round(cov / 100 * bins * bins))] = 3
    return {
        "algo": algo, "exploring_starts": es, "seed": seed, "steps": 1000, "coverage": cov,
        "occupancy": occ, "n_states": 1000, "bins": bins, "score": score, "returns": [score] * len(goals),
        "goals": goals, "n_g1": goals.count("G1"), "n_g2": goals.count("G2"),
        "reaches_g2": 2 * goals.count("G2") >= len(goals), "seconds_per_step": 1e-3,
        "episode_returns": np.zeros(3),
    }


@pytest.fixture
def folder(tmp_path):
    runs = {
        "pps-s00": _fake_run("pps", False, 0, 75.0, 110.0, ["G2"] * 4),
        "pps-s01": _fake_run("pps", False, 1, 81.25, 60.0, ["G2", "G1", "G1", "G1"]),
        "sac-s00": _fake_run("sac", False, 0, 18.75, 90.0, ["G1"] * 4),
        "sac-es-s00": _fake_run("sac", True, 0, 62.5, 100.0, ["G2", "G2", "none", "none"]),
    }
    for name, r in runs.items():
        save_result(tmp_path, name, r)
    (tmp_path / "sessions.json").write_text("[]")  # not a run
    (tmp_path / ".ppo-s00.json.123.tmp").write_text("{")  # a killed run's leftover
    (tmp_path / "ppo-s00.json").write_text("{ truncated")  # unreadable: skipped
    return tmp_path


def test_load_comparison_reads_finished_runs(folder):
    comp = er.load_comparison(folder, planned=77)
    assert sorted(comp.results) == ["pps-s00", "pps-s01", "sac-es-s00", "sac-s00"]
    assert comp.steps == [1000]
    pps = comp.row("pps")
    assert pps["runs"] == 2 and pps["coverage_mean"] == pytest.approx(78.125)
    assert pps["runs_reaching_g2"] == 1 and comp.row("ddpg") is None
    status = comp.status()
    assert "4 of 77 runs finished" in status and "PPS 2" in status and "SAC + ES 1" in status
    assert "4 runs finished (3 planned when its tables were last written" in er.load_comparison(folder, 3).status()


def test_comparison_names_its_folder_without_this_machines_path(folder, monkeypatch):
    assert er.load_comparison(folder).folder == str(folder)  # outside the repository: as given
    assert er.load_comparison().folder == "results/exploration"  # the committed reproduction
    monkeypatch.chdir(results_dir("exploration"))  # inside it, from any working directory
    assert er.load_comparison(".").folder == "results/exploration"


def test_the_paper_configuration_and_its_ablations_read_back(tmp_path):
    comp = er.load_paper_configuration()
    assert comp.folder == f"results/{er.PAPER_CONFIGURATION}"
    if not comp.results:
        pytest.skip("the committed paper configuration is not in this checkout")
    assert comp.planned == len(comp.results)  # every planned run is committed
    text = er.ablation_summary("timeout_terminal")
    assert text.startswith("ablation timeout_terminal, ") and "SAC + ES, time limit bootstrapped: median" in text
    assert "[" in text  # the intervals
    assert "; coverage " in text and "% against " in text  # each variant's coverage beside its control's
    assert er.ablation_summary("no_such", folder=tmp_path).startswith("no results of the ablation no_such")


def test_ablation_summary_says_why_a_difference_has_no_interval(tmp_path):
    """A difference without bounds is not shown as a bare number: it says why (fewer than 6 runs a side
    for a difference of medians, fewer than 2 for a coverage change); one with bounds carries them, and the
    leads keep their verdicts."""
    import json

    rows = [{"variant": "A", "control": "PPS", "runs": 1, "median": 103.3, "control_median": 80.9,
             "difference": 22.3, "low": None, "high": None, "coverage_box": 93.8, "control_coverage_box": 85.4,
             "coverage_difference": 8.4, "coverage_low": None, "coverage_high": None},
            {"variant": "B", "control": "SAC", "runs": 11, "median": 60.0, "control_median": 50.0,
             "difference": 10.0, "low": 2.5, "high": 17.5}]
    leads = [{"variant": "A", "over": "SAC", "other_median": 46.8, "difference": 56.5, "low": None, "high": None,
              "verdict": "not settled"}]
    (tmp_path / "summary.json").write_text(json.dumps({"seeds": 1, "rows": rows, "leads": leads}))
    text = er.ablation_summary("x", folder=tmp_path).splitlines()
    assert text[0].startswith("ablation x, 1 seed (")
    assert text[1].endswith("+22.3 (no interval: fewer than 6 runs a side); coverage 93.8% against 85.4%: "
                            "+8.4 (no interval: fewer than 2 runs a side)")  # a change of means: from 2 runs
    assert text[2].endswith("+10.0 [+2.5, +17.5]")
    assert text[3].endswith("+56.5 (no interval: fewer than 6 runs a side), not settled")


def test_load_comparison_of_a_missing_folder(tmp_path):
    comp = er.load_comparison(tmp_path / "nothing")
    assert comp.results == {} and comp.rows == [] and comp.planned is None
    assert "no finished runs" in comp.status()
    table = pp.coverage_table(comp)
    assert table.loc["Non-Ex. paper", "PPS"] == "79.3%" and table.loc["Non-Ex. ours", "PPS"] == "-"
    assert len(pp.returns_table(comp)) == 0
    for fig in (pp.occupancy_figure(comp), pp.returns_figure(comp, 114.0)):
        assert "no finished runs" in fig.axes[0].texts[0].get_text()
    assert "nothing to compare" in pp.verdict(comp)


def test_tables_figures_and_verdict(folder):
    comp = er.load_comparison(folder)
    table = pp.coverage_table(comp)
    assert list(table.columns) == ["DDPG", "PPO", "SAC", "PPS"]
    assert table.loc["Non-Ex. ours", "PPS"].startswith("78.1% ±") and table.loc["Non-Ex. ours", "PPS"].endswith("[2]")
    assert table.loc["Ex. ours", "SAC"].startswith("62.5%") and table.loc["Ex. ours", "DDPG"] == "-"
    assert table.loc["Ex. paper", "SAC"] == "61.0%"
    ret = pp.returns_table(comp, ceiling=100.0).set_index("method")
    assert ret.loc["PPS", "median"] == 85.0 and ret.loc["PPS", "runs reaching G2"] == "1/2"
    assert ret.loc["SAC", "median / optimum"] == "90%"
    occ = pp.occupancy_figure(comp)
    titles = [ax.get_title() for ax in occ.axes if ax.get_title()]
    assert any(t.startswith("PPS: 2 runs, 78.1% (paper 79.3%)") for t in titles)
    fig = pp.returns_figure(comp, ceiling=114.0)
    bars = fig.axes[1]
    # where the runs end: PPS one at G2 and one at G1, SAC at G1, SAC + ES at G2
    widths = {(c.get_label(), k): p.get_width() for c in bars.containers for k, p in enumerate(c.patches)}
    labels = [t.get_text() for t in bars.get_yticklabels()]
    pps, sac = labels.index(method_label("pps")), labels.index("SAC")
    assert widths[("G2", pps)] == 1 and widths[("G1", pps)] == 1
    assert widths[("G1", sac)] == 1 and widths[("G2", sac)] == 0
    assert any("114.0" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    text = pp.verdict(comp)
    assert "PPS 78.1%" in text and "18.8% (SAC)" in text and "62.5% (SAC + ES)" in text
    assert "runs reaching G2: PPS 1/2, SAC 0/1, SAC + ES 1/1" in text
    claims = pp.claims_table(comp).set_index("claim")
    # 1 of 2 runs against 0 of 1: the median favours PPS, but two runs cannot settle it (issue 16 verdicts)
    assert claims.loc["PPS beats SAC (no exploring starts) on runs reaching G2", "holds"] == "not settled"
    assert claims.loc["DDPG coverage over the state box within ±5 points of the paper's 15.5%", "holds"] == "not measured"
    assert claims.loc["PPS coverage >= the paper's 79.3%", "holds"] == "no"  # 78.1% on average here


@pytest.mark.slow
def test_run_live_reproduces_and_reads_back():
    comp = er.run_live(seeds=1, steps=200, methods=[("ppo", False)], progress=False)
    assert list(comp.results) == ["ppo-s00"] and comp.planned == 1
    assert comp.row("ppo")["runs"] == 1 and 0 < comp.row("ppo")["coverage_mean"] < 100
    assert comp.folder.startswith("live run (1 seed x 200 steps)")
