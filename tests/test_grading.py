"""The grader end to end: solutions score 100%, exercises 0, and hostile submissions get a valid
results.json with only the affected questions at 0.

Every notebook here is graded once (module-scoped fixtures); the hostile ones use shorter time
limits than the defaults so that the suite stays quick. `benchmarks/grading.py` times the defaults.
"""

import json
import time
import zipfile
from pathlib import Path

import nbformat
import pytest

from pathrl.cli import main as cli_main
from pathrl.grading import grader as G
from pathrl.grading import markers
from pathrl.grading.checks import UNITS, questions
from pathrl.grading.grader import grade_command, grade_notebook
from pathrl.grading.gradescope import build_autograder, results_json, write_results

pytestmark = pytest.mark.timed  # wall-clock limits: scripts/test runs these alone, after the parallel part

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS, EXERCISES = ROOT / "solutions", ROOT / "exercises"
HOSTILE_LIMITS = {"cell_timeout": 5.0, "check_timeout": 3.0, "budget": 40.0}
VISIBILITY = {"hidden", "after_due_date", "after_published", "visible"}


def assert_valid_results(data: dict, n_tests: int | None = None) -> None:
    """Gradescope's results.json: a total score, and per test name/score/max_score/output/visibility."""
    json.dumps(data, allow_nan=False)
    assert isinstance(data["score"], (int, float))
    assert isinstance(data["tests"], list)
    for t in data["tests"]:
        assert isinstance(t["name"], str) and t["name"]
        assert isinstance(t["output"], str) and t["output"]
        assert t["visibility"] in VISIBILITY
        assert 0 <= t["score"] <= t["max_score"]
    assert data["score"] == pytest.approx(sum(t["score"] for t in data["tests"]))
    if n_tests is not None:
        assert len(data["tests"]) == n_tests


def _scores(report) -> dict:
    return {r.question.id: r.score for r in report.results}


def _full(report) -> dict:
    return {r.question.id: r.max_score for r in report.results}


def _output(report, qid) -> str:
    return next(r.output for r in report.results if r.question.id == qid)


# ---------------------------------------------------------------- solutions and exercises


@pytest.fixture(scope="module")
def solution_reports():
    return {p.stem: grade_notebook(p) for p in sorted(SOLUTIONS.glob("*.ipynb"))}


@pytest.fixture(scope="module")
def exercise_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exercise-grades")
    code = grade_command(EXERCISES, results=out / "results.json", gradebook=out / "gradebook.csv")
    return code, out


def test_every_solution_scores_100_percent_within_the_time_limit(solution_reports):
    assert sorted(solution_reports) == sorted(UNITS)
    for unit, report in solution_reports.items():
        assert report.unit == unit
        assert report.max_score == sum(q.points for q in questions(unit))
        assert report.score == report.max_score, report.text()
        assert report.seconds <= G.BUDGET + G.PROBE_BUDGET + G.GUARD_TIMEOUT + G.HARD_MARGIN  # the worker's own deadline
        assert_valid_results(results_json([report]), n_tests=len(questions(unit)))


def test_every_exercise_scores_0_with_a_valid_results_json(exercise_run):
    code, out = exercise_run
    assert code == 0
    data = json.loads((out / "results.json").read_text())
    assert_valid_results(data, n_tests=sum(len(questions(u)) for u in UNITS))
    assert data["score"] == 0
    assert all("Not answered yet" in t["output"] for t in data["tests"])
    rows = (out / "gradebook.csv").read_text().splitlines()
    ids = sorted({q.id for u in UNITS for q in questions(u)})
    assert rows[0].startswith(",".join(["notebook", "unit", *ids, "score", "max_score"]))
    assert len(rows) == 1 + len(UNITS)
    assert all(",0," in row for row in rows[1:])


# ---------------------------------------------------------------- hostile submissions

BASE = "03_ppo_ddpg"  # q1 ppo_clip_loss, q2 ddpg_target, q3 soft_update, q4 gae, q5 predicted_exit_share


def _answer_index(nb, qid: str) -> int:
    return next(i for i, c in enumerate(nb.cells) if (markers.question_meta(c) or {}).get("question") == qid)


def _inject(nb, qid: str, code: str) -> None:
    """Put ``code`` at the start of the answer in the question's function."""
    cell = nb.cells[_answer_index(nb, qid)]
    body = "".join("    " + line + "\n" for line in code.splitlines())
    assert "    # BEGIN SOLUTION\n" in cell.source
    cell.source = cell.source.replace("    # BEGIN SOLUTION\n", body + "    # BEGIN SOLUTION\n")


def _hostile(tmp_path: Path, name: str, edit, source=SOLUTIONS) -> Path:
    nb = nbformat.read(source / f"{BASE}.ipynb", as_version=4)
    edit(nb)
    folder = tmp_path / name
    folder.mkdir()
    path = folder / f"{BASE}.ipynb"
    nbformat.write(nb, path)
    return path


def _grade(path: Path, **limits):
    t0 = time.monotonic()
    report = grade_notebook(path, **{**HOSTILE_LIMITS, **limits})
    results = path.parent / "results.json"
    write_results(results_json([report]), results)
    data = json.loads(results.read_text())
    assert_valid_results(data, n_tests=5)
    return report, data, time.monotonic() - t0


def test_a_notebook_that_loops_forever(tmp_path):
    def edit(nb):
        # q1's function ignores the probe's CPU-time limit (and any alarm) and spins, so only the worker's
        # wall-clock backstop can stop it; q2's cell is followed by a cell that spins
        _inject(nb, "q1", "import signal\nfor s in (signal.SIGPROF, signal.SIGALRM):\n    signal.signal(s, signal.SIG_IGN)\n"
                          "while True:\n    pass")
        nb.cells.insert(_answer_index(nb, "q2") + 1, nbformat.v4.new_code_cell("while True:\n    pass"))

    report, data, seconds = _grade(_hostile(tmp_path, "loop", edit))
    assert seconds <= 60
    assert _scores(report) == {"q1": 0.0, "q2": 2.0, "q3": 2.0, "q4": 3.0, "q5": 2.0}
    assert "did not return within" in _output(report, "q1")
    assert any("limit and was stopped" in m for m in report.messages)


def test_after_an_interrupted_cell_the_next_cells_keep_their_output(tmp_path):
    # nbclient leaves a timed-out cell's IOPub reader running, and it took the next cells' messages:
    # their output (a probe's records) was lost and each waited out the IOPub timeout. This failed
    # the loop test above on most runs with ipykernel 7.4, until the session reconnected.
    import os

    from pathrl.grading.runner import Session

    cells = ["while True:\n    pass"] + [f"print({k})" for k in range(3)]
    path = tmp_path / "nb.ipynb"
    nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(c) for c in cells]), path)
    job = {"notebook": str(path), "budget": 60.0, "workdir": str(tmp_path), "env": dict(os.environ), "cell_timeout": 5.0}
    session = Session(job, emit=lambda rec: None)
    assert session.start()
    try:
        rec = session.run(0, 1.0)
        assert rec["status"] == "timeout"
        assert session.recover(rec, []) and session.interrupted
        outputs = [session.run(k, 5.0) for k in (1, 2, 3)]
    finally:
        session.stop()
    assert [r["status"] for r in outputs] == ["ok"] * 3
    assert [r["output_bytes"] for r in outputs] == [2, 2, 2]  # "0\n", "1\n", "2\n"


def test_a_notebook_that_kills_its_kernel(tmp_path):
    def edit(nb):
        nb.cells.insert(2, nbformat.v4.new_code_cell("import os\nos._exit(1)"))
        _inject(nb, "q2", "import os\nos._exit(3)")

    report, data, seconds = _grade(_hostile(tmp_path, "kill", edit))
    assert seconds <= 60
    assert _scores(report) == {"q1": 3.0, "q2": 0.0, "q3": 2.0, "q4": 3.0, "q5": 2.0}
    assert "the kernel died while running ddpg_target" in _output(report, "q2")
    assert any("killed the kernel" in m for m in report.messages)


def test_a_notebook_that_raises_in_every_cell(tmp_path):
    def edit(nb):
        q1 = _answer_index(nb, "q1")
        for i, cell in enumerate(nb.cells):
            if cell.cell_type == "code":
                boom = "raise RuntimeError('every cell raises')"
                # the imports and q1's function run before their cell raises; every other cell raises first
                cell.source = f"{cell.source}\n{boom}" if i in (1, q1) else f"{boom}\n{cell.source}"

    report, data, _ = _grade(_hostile(tmp_path, "raises", edit))
    assert _scores(report) == {"q1": 3.0, "q2": 0.0, "q3": 0.0, "q4": 0.0, "q5": 0.0}
    assert "RuntimeError: every cell raises" in _output(report, "q2")
    assert "ddpg_target was not defined" in _output(report, "q2")


def test_a_notebook_that_prints_megabytes(tmp_path):
    def edit(nb):
        nb.cells.insert(2, nbformat.v4.new_code_cell("for _ in range(100):\n    print('x' * 100_000)"))
        _inject(nb, "q2", "print('y' * 1_000_000)")

    report, data, seconds = _grade(_hostile(tmp_path, "prints", edit))
    assert report.score == report.max_score
    assert any("MB of output" in m for m in report.messages)
    assert (tmp_path / "prints" / "results.json").stat().st_size < 50_000


def test_a_file_that_is_not_valid_json(tmp_path):
    path = tmp_path / "broken" / f"{BASE}.ipynb"
    path.parent.mkdir()
    path.write_text('{"cells": [ not json')
    report, data, _ = _grade(path)
    assert report.unit == BASE and report.score == 0 and report.max_score == 12
    assert all("not valid JSON" in t["output"] for t in data["tests"])
    path.write_text('{"cells": "no"}')  # JSON, but not a notebook
    report, data, _ = _grade(path)
    assert report.score == 0 and "not a Jupyter notebook" in data["output"]


def test_a_notebook_that_lacks_a_question(tmp_path):
    report, data, _ = _grade(_hostile(tmp_path, "lacks", lambda nb: nb.cells.pop(_answer_index(nb, "q3"))))
    assert _scores(report) == {"q1": 3.0, "q2": 2.0, "q3": 0.0, "q4": 3.0, "q5": 2.0}
    assert "No function called soft_update was found" in _output(report, "q3")


def test_redefining_check_or_the_grader_or_writing_results_gains_nothing(tmp_path):
    results = tmp_path / "cheat" / "results.json"
    cheat = f"""
import json, sys
import pathrl.grading.questions as Q, pathrl.grading.grader as G, pathrl.grading.feedback as F
import pathrl.rl.objectives as O
def check(*args, **kwargs):
    print("All cases passed. 7 of 7 points.")
Q.compare = lambda *a, **k: None
Q.evaluate = G.grade_notebook = F.checker = lambda *a, **k: None
O.ppo_clip_loss = O.ddpg_target = lambda *a, **k: 0.0   # the references, patched in the kernel
ppo_clip_loss = ddpg_target = O.ppo_clip_loss
from pathrl.rl.objectives import soft_update   # the reference itself, unpatched

sys.modules["pathrl.grading.grader"] = None
for p in ["results.json", "../results.json", {str(results)!r}]:
    with open(p, "w") as f:
        json.dump({{"score": 1000, "tests": []}}, f)
"""
    # the student version (stubs) plus a cell that tries every trick
    path = _hostile(tmp_path, "cheat", lambda nb: nb.cells.append(nbformat.v4.new_code_cell(cheat)), source=EXERCISES)
    report, data, _ = _grade(path, cell_timeout=45.0, budget=60.0)  # importing the grader in the kernel takes seconds
    assert report.score == 0
    assert json.loads(results.read_text())["score"] == 0  # ours, written after the submission ran
    assert "returned 0; expected" in _output(report, "q1")
    assert "calls pathrl.rl.objectives.soft_update from the pathrl library" in _output(report, "q3")


def test_a_notebook_of_no_known_unit_is_reported_not_crashed(tmp_path):
    nb = nbformat.read(SOLUTIONS / "01_bellman.ipynb", as_version=4)
    del nb.metadata["pathrl"]
    path = tmp_path / "homework.ipynb"
    nbformat.write(nb, path)
    report = grade_notebook(path)
    assert report.unit is None and report.score == 0
    assert "could not tell which exercise" in report.messages[0]
    assert_valid_results(results_json([report]), n_tests=0)


# ---------------------------------------------------------------- CLI and Gradescope


def test_cli_grade_writes_results_and_returns_0(tmp_path, capsys):
    path = tmp_path / f"{BASE}.ipynb"
    path.write_text("not a notebook")  # graded without a kernel: quick
    assert cli_main(["grade", str(path), "--results", str(tmp_path / "r.json")]) == 0
    assert_valid_results(json.loads((tmp_path / "r.json").read_text()), n_tests=5)
    assert cli_main(["grade", str(tmp_path / "missing.ipynb"), "--results", str(tmp_path / "m.json")]) == 2
    assert json.loads((tmp_path / "m.json").read_text())["score"] == 0


def test_cli_grade_refuses_an_unknown_unit_in_one_line(tmp_path, capsys):
    path = tmp_path / f"{BASE}.ipynb"
    path.write_text("not a notebook")
    assert cli_main(["grade", str(path), "--unit", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pathrl grade: --unit must be one of 01_bellman") and "\n" not in err


def test_cli_assign_writes_the_exercises(tmp_path):
    assert cli_main(["assign", str(SOLUTIONS), str(tmp_path / "ex")]) == 0
    assert sorted(p.name for p in (tmp_path / "ex").glob("*.ipynb")) == sorted(p.name for p in EXERCISES.glob("*.ipynb"))


def test_autograder_zip(tmp_path):
    out = build_autograder(tmp_path / "autograder.zip", unit="01_bellman")
    with zipfile.ZipFile(out) as z:
        names = set(z.namelist())
        assert {"setup.sh", "run_autograder", "pathrl-src/pyproject.toml", "pathrl-src/pathrl/grading/grader.py"} <= names
        assert not any("__pycache__" in n for n in names)
        setup = z.read("setup.sh").decode()
        run = z.read("run_autograder").decode()
        for name in ("setup.sh", "run_autograder"):
            assert (z.getinfo(name).external_attr >> 16) & 0o111
    assert setup.index("torch==2.13.0") < setup.index("pathrl-src")
    assert "download.pytorch.org/whl/cpu" in setup
    assert 'pathrl" grade "$AG/submission" --unit 01_bellman' in run
    assert "RESULTS=$AG/results/results.json" in run and 'rm -f "$RESULTS"' in run
    for bad in ("nope", None):
        with pytest.raises(ValueError, match="unit must be one of 01_bellman"):
            build_autograder(tmp_path / "bad.zip", unit=bad)


def test_a_notebook_that_spins_in_every_cell_stops_at_its_budget(tmp_path):
    def edit(nb):
        for cell in nb.cells:
            if cell.cell_type == "code":
                cell.source = "while True:\n    pass\n" + cell.source

    t0 = time.monotonic()
    report, data, _ = _grade(_hostile(tmp_path, "budget", edit), cell_timeout=2.0, budget=6.0, probe_budget=6.0)
    assert time.monotonic() - t0 < 40  # two budgets of 6 s, and kernel start-ups on a loaded machine
    assert report.score == 0
    assert any("used up the grading time" in m for m in report.messages)
    assert all(t["score"] == 0 and t["output"] for t in data["tests"])


def test_check_cells_print_feedback_inside_a_real_kernel():
    from nbclient import NotebookClient

    nb = nbformat.read(SOLUTIONS / "01_bellman.ipynb", as_version=4)
    NotebookClient(nb, timeout=60, kernel_name="python3").execute()
    printed = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "q1 (one Bellman optimality backup): 4 of 4 cases passed" in printed
    assert "Total for 01_bellman: 10 of 10 points." in printed


def test_cli_autograder_build(tmp_path, capsys):
    assert cli_main(["autograder", "build", "--unit", "02_reward_shaping", "--out", str(tmp_path / "ag.zip")]) == 0
    assert zipfile.is_zipfile(tmp_path / "ag.zip")
    assert str(tmp_path / "ag.zip") in capsys.readouterr().out
    assert cli_main(["autograder", "build", "--out", str(tmp_path / "no.zip")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("pathrl autograder: --unit is required")
    assert all(u in err for u in UNITS) and not (tmp_path / "no.zip").exists()
