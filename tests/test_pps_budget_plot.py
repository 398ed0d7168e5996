"""PPS's critic against its gradient budget (notebook 05): the plot and summary of the ablation
``pps_budget``, on runs made here in quick mode by the ablation itself."""

import json

import pytest
from matplotlib.figure import Figure

from pathrl.analysis import pps_budget


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from pathrl.experiments.exploration_ablations import reproduce_ablation

    out = tmp_path_factory.mktemp("pps_budget")
    reproduce_ablation("pps_budget", quick=True, out=out, steps=300, progress=False)
    return out


def test_reads_the_ablations_runs_and_only_those(folder):
    runs = pps_budget.load_budget_runs(folder)
    assert [r["seed"] for r in runs] == [0]  # one seed in quick mode; the control's file beside it is not a run
    assert any(p.name.startswith("pps-") for p in folder.iterdir())
    study = pps_budget.budget_study(folder, ceiling=115.4)
    assert study.budgets == [30, 60, 120]
    r = runs[0]
    assert study.score_at(120) == [pytest.approx(r["scores"]["120"]["score"])]
    text = study.summary()
    assert text.count("score median") == 4  # three budgets and the rule's stop
    assert f"the budget rule's stop ({r['rule_step']:,})" in text and "Q(s0) median" in text


def test_the_figure_draws_score_critic_and_monte_carlo_return_against_gradient_steps(folder):
    study = pps_budget.budget_study(folder, ceiling=115.4)
    fig = study.figure
    assert isinstance(fig, Figure) and len(fig.axes) == 2
    top, bottom = fig.axes
    assert top.get_xscale() == "log"
    trace = study.runs[0]["trace"]
    q_line = next(ln for ln in bottom.get_lines() if ln.get_label() == "seed 0: Q(s0, pi(s0))")
    assert list(q_line.get_ydata()) == pytest.approx([t["q_s0"] for t in trace])
    mc = next(ln for ln in bottom.get_lines() if ln.get_label() == "seed 0: Monte-Carlo return")
    assert list(mc.get_ydata()) == pytest.approx([t["mc_return"] for t in trace if "mc_return" in t])
    scores = next(ln for ln in top.get_lines() if ln.get_label() == "seed 0: score at each budget")
    assert list(scores.get_xdata()) == [30, 60, 120]
    assert any("optimal 100-step return 115.4" == ln.get_label() for ln in top.get_lines())


def test_without_runs_it_says_so_plainly_and_draws_nothing(tmp_path):
    study = pps_budget.budget_study(tmp_path / "absent")
    assert study.runs == [] and study.figure is None
    assert "no runs of the ablation pps_budget" in study.summary()
    assert "pathrl reproduce exploration --ablation pps_budget" in study.summary()
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "pps_budget-s00.json").write_text("{not json")
    (tmp_path / "broken" / "pps_budget-s01.json").write_text(json.dumps({"seed": 1, "trace": []}))
    assert pps_budget.load_budget_runs(tmp_path / "broken") == []
    with pytest.raises(ValueError, match="runs"):
        pps_budget.budget_figure([])


def test_the_missing_message_names_the_folder_inside_the_checkout_relatively():
    from pathrl.resources import checkout

    repo = checkout()
    if repo is None:
        pytest.skip("not a checkout")
    study = pps_budget.budget_study(repo / "results" / "no-such-ablation")
    assert "in results/no-such-ablation:" in study.summary() and str(repo) not in study.summary()


def test_default_folder_is_the_paper_configurations_else_the_main_results_else_the_reruns(folder, tmp_path, monkeypatch):
    import shutil

    monkeypatch.setenv("PATHRL_RESULTS", str(tmp_path))
    main, rerun = tmp_path / pps_budget.SUBDIR, tmp_path / pps_budget.RERUN_SUBDIR
    assert pps_budget.budget_folder() == main  # neither has runs: the main folder, named in the message
    shutil.copytree(folder, rerun)
    assert pps_budget.budget_folder() == rerun and [r["seed"] for r in pps_budget.budget_study().runs] == [0]
    main.mkdir(parents=True)
    shutil.copy(folder / "pps_budget-s00.json", main)
    assert pps_budget.budget_folder() == main  # once the rerun has replaced results/exploration
    paper = tmp_path / pps_budget.PAPER_SUBDIR
    paper.mkdir(parents=True)
    assert pps_budget.budget_folder() == main  # an empty folder of the paper configuration does not count
    shutil.copy(folder / "pps_budget-s00.json", paper)
    assert pps_budget.budget_folder() == paper  # the paper configuration's runs come first


def test_the_summary_keeps_held_out_seeds_apart(folder, tmp_path):
    import shutil

    from pathrl.experiments.exploration_ablations import BUDGET_CHOSEN_ON

    seed = max(BUDGET_CHOSEN_ON) + 1  # a seed the budget was not chosen on
    for p in folder.glob("pps_budget-s00.*"):  # the json (and an npz, if the run stored arrays)
        shutil.copy(p, tmp_path)
        shutil.copy(p, tmp_path / f"pps_budget-s{seed:02d}{p.suffix}")
    data = json.loads((folder / "pps_budget-s00.json").read_text())
    data["seed"] = seed
    (tmp_path / f"pps_budget-s{seed:02d}.json").write_text(json.dumps(data))
    text = pps_budget.budget_study(tmp_path).summary()
    assert f"seeds 0, {seed}" in text
    assert "seeds 0, where the budget of 300,000 was chosen:" in text
    assert f"held-out seeds {seed}, the test of that choice:" in text
    assert text.count("score median") == 4 + 3 + 3  # all seeds with the rule, then each group's three budgets
    assert pps_budget.budget_study(folder).summary().count("held-out") == 0  # only chosen seeds: no split


def test_the_ablation_runs_the_sac_it_is_scored_against_where_no_reproduction_has_it(folder):
    """Held-out seeds beyond the reproduction's need their SAC runs too (``also_runs``): quick mode
    has no reproduction, so SAC runs into the ablation's folder and every budget is scored against it."""
    from pathrl.experiments.runner import load_result

    sac = load_result(folder, "sac-s00")
    assert sac is not None and sac["steps"] == 300
    summary = json.loads((folder / "summary.json").read_text())
    for row in summary["rows"]:
        assert row["vs_sac"] == pytest.approx(row["median"] - sac["score"])
    assert "(1 committed runs" in (folder / "README.md").read_text()
