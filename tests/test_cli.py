"""The command line (issue 19): one-line errors with exit 2, grading non-notebooks and empty
folders, --version and ``python -m pathrl``, help for every argument, the reproduction's outputs."""

import argparse
import json
import subprocess
import sys

import pytest

import pathrl
from pathrl import cli


def run(capsys, *argv):
    """``pathrl argv``: (exit status, stdout, stderr)."""
    try:
        code = cli.main(list(argv))
    except SystemExit as e:  # argparse (usage errors, --help, --version)
        code = e.code
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line_error(err: str, command: str) -> str:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"pathrl {command}: "), err
    return lines[0]


@pytest.mark.parametrize("argv, says", [
    (["--jobs", "0"], "--jobs"),
    (["--seeds", "-1"], "--seeds"),
    (["--steps", "many"], "--steps"),
])
@pytest.mark.parametrize("experiment", ["exploration", "path-following"])
def test_bad_numbers_are_one_line_errors(capsys, tmp_path, experiment, argv, says):
    code, _, err = run(capsys, "reproduce", experiment, *argv, "--out", str(tmp_path))
    assert code == 2 and says in one_line_error(err, "reproduce")
    assert not any(tmp_path.iterdir())  # nothing ran


def test_report_only_on_an_empty_folder(capsys, tmp_path):
    code, _, err = run(capsys, "reproduce", "exploration", "--report-only", "--out", str(tmp_path))
    assert code == 2 and "no finished run" in one_line_error(err, "reproduce")


def test_options_of_the_other_experiment_are_refused(capsys):
    code, _, err = run(capsys, "reproduce", "path-following", "--report-only")
    assert code == 2 and "--report-only" in one_line_error(err, "reproduce")


@pytest.mark.parametrize("case", ["missing", "text", "not_json"])
def test_assign_of_bad_sources(capsys, tmp_path, case):
    src = tmp_path / "src"
    if case != "missing":
        src.mkdir()
        (src / ("notes.txt" if case == "text" else "01_bellman.ipynb")).write_text("not a notebook")
    code, _, err = run(capsys, "assign", str(src), str(tmp_path / "out"))
    assert code == 2
    one_line_error(err, "assign")


def test_an_os_error_of_an_argument_names_the_file(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, "autograder", "build", "--unit", "01_bellman", "--out", str(blocker / "autograder.zip"))
    assert code == 2 and str(blocker) in one_line_error(err, "autograder build")


def test_grading_a_file_that_is_not_a_notebook(capsys, tmp_path):
    sub, results = tmp_path / "answers.txt", tmp_path / "results.json"
    sub.write_text("x = 1\n")
    code, _, err = run(capsys, "grade", str(sub), "--results", str(results))
    assert code != 0 and "not an exercise notebook" in one_line_error(err, "grade")
    data = json.loads(results.read_text())  # still valid, for Gradescope to show
    assert data["score"] == 0 and data.get("output")


def test_grading_an_empty_folder_says_so(capsys, tmp_path):
    (tmp_path / "subs").mkdir()
    code, _, err = run(capsys, "grade", str(tmp_path / "subs"), "--results", str(tmp_path / "r.json"))
    assert code != 0 and "no notebook" in one_line_error(err, "grade")
    assert json.loads((tmp_path / "r.json").read_text())["score"] == 0


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and out.strip() == f"pathrl {pathrl.__version__}"


def test_python_dash_m_pathrl():
    done = subprocess.run([sys.executable, "-m", "pathrl", "--version"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == f"pathrl {pathrl.__version__}"


def _parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


def test_every_argument_has_help_and_descriptions_are_plain_text():
    for parser in _parsers(cli.build_parser()):
        assert parser.description and "``" not in parser.description and ":func:" not in parser.description
        for action in parser._actions:
            if not isinstance(action, argparse._SubParsersAction):
                assert action.help, f"{parser.prog}: {action.dest} has no help"
    for text in (cli.build_parser().format_help(),):
        assert "``" not in text and ":class:" not in text


def test_reproduce_help_gives_the_quick_default(capsys):
    code, out, _ = run(capsys, "reproduce", "--help")
    assert code == 0 and "-quick with --quick" in " ".join(out.split())


def test_reproduce_ends_with_its_tables_and_figures(capsys, tmp_path, monkeypatch):
    import pathrl.experiments.exploration as exploration

    def fake(out, **kwargs):  # what a reproduction leaves: tables, figures, and run files
        (out / "plots").mkdir(parents=True)
        for name in ("table2.md", "table2.csv", "plots/figure3.png", "ppo-s00.json", "ppo-s00.npz"):
            (out / name).write_text("")

    monkeypatch.setattr(exploration, "reproduce", fake)
    code, out, _ = run(capsys, "reproduce", "exploration", "--quick", "--results", str(tmp_path))
    folder = tmp_path / "exploration-quick"
    listed = out.strip().splitlines()
    assert code == 0 and listed[0] == f"tables and figures written under {folder}:"
    assert [line.strip() for line in listed[1:]] == [
        str(folder / "plots/figure3.png"), str(folder / "table2.csv"), str(folder / "table2.md")
    ]


def test_every_exploration_ablation_is_a_cli_choice_and_controls_are_checked(capsys, tmp_path):
    from pathrl.experiments.exploration_ablations import ABLATIONS, _command

    code, out, _ = run(capsys, "reproduce", "--help")
    assert code == 0
    for name in ABLATIONS:
        assert name in out, name
    code, _, err = run(capsys, "reproduce", "path-following", "--ablation", "exit_trap", "--controls", str(tmp_path))
    assert code == 2 and "--controls is an option of exploration --ablation" in one_line_error(err, "reproduce")
    code, _, err = run(capsys, "reproduce", "exploration", "--ablation", "sac_init", "--controls", str(tmp_path / "no"))
    assert code == 2 and "no such folder" in one_line_error(err, "reproduce")
    assert _command("sac_init", 5, 100_000, 2, False, tmp_path, "results/exploration-r2").endswith(
        "--controls results/exploration-r2")
