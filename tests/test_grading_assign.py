"""Solutions -> exercises: the markers, the stubs, and exercises/ being exactly what assign writes."""

from pathlib import Path

import nbformat
import pytest

from pathrl.grading import markers
from pathrl.grading.assign import assign, make_exercise, validate
from pathrl.grading.checks import UNITS, questions

ROOT = Path(__file__).resolve().parents[1]
SOLUTIONS = ROOT / "solutions"
EXERCISES = ROOT / "exercises"


def _read(path):
    return nbformat.read(path, as_version=4)


def test_one_solution_notebook_per_unit_and_enough_questions():
    assert sorted(p.stem for p in SOLUTIONS.glob("*.ipynb")) == sorted(UNITS)
    counts = {u: len(questions(u)) for u in UNITS}
    assert all(n >= 2 for n in counts.values()), counts
    assert sum(counts.values()) >= 10


def test_exercises_folder_is_what_assign_generates(tmp_path):
    written = assign(SOLUTIONS, tmp_path / "ex")
    assert [p.name for p in written] == sorted(p.name for p in SOLUTIONS.glob("*.ipynb"))
    assert sorted(p.name for p in EXERCISES.glob("*.ipynb")) == [p.name for p in written]
    for p in written:
        assert (EXERCISES / p.name).read_text(encoding="utf-8") == p.read_text(encoding="utf-8"), (
            f"exercises/{p.name} differs from what `pathrl assign solutions/ exercises/` generates; rerun it"
        )


@pytest.mark.parametrize("unit", sorted(UNITS))
def test_exercise_stubs_raise_not_implemented_naming_the_question(unit):
    ex = _read(EXERCISES / f"{unit}.ipynb")
    qs = {q.id: q for q in questions(unit)}
    seen = set()
    for cell in ex.cells:
        src = markers.cell_source(cell)
        assert "BEGIN SOLUTION" not in src and "END SOLUTION" not in src
        meta = markers.question_meta(cell)
        if meta is None:
            continue
        q = qs[meta["question"]]
        seen.add(q.id)
        ns = {}
        exec("import numpy as np\n" + src, ns)  # the stub cell defines the function
        with pytest.raises(NotImplementedError, match=rf"^{q.id}: write {q.function}"):
            ns[q.function](*q.cases[0].args, **q.cases[0].kwargs)
        assert not cell.outputs and cell.execution_count is None
    assert seen == set(qs)


def test_solutions_keep_their_answers_and_validate():
    for path in sorted(SOLUTIONS.glob("*.ipynb")):
        nb = _read(path)
        assert validate(nb, path.name) == path.stem
        assert any(markers.has_solution(markers.cell_source(c)) for c in nb.cells)


def test_strip_solutions_keeps_indentation_and_the_code_around():
    src = "def f(x):\n    y = 1\n    # BEGIN SOLUTION\n    return x + y\n    # END SOLUTION\n\nz = 2"
    assert markers.strip_solutions(src, "raise NotImplementedError") == (
        "def f(x):\n    y = 1\n    raise NotImplementedError\n\nz = 2"
    )


@pytest.mark.parametrize(
    "src, msg",
    [
        ("# BEGIN SOLUTION\nx = 1\n", "without an"),
        ("x = 1\n# END SOLUTION\n", "without a"),
        ("# BEGIN SOLUTION\n# BEGIN SOLUTION\n# END SOLUTION\n", "inside another"),
    ],
)
def test_unpaired_markers_are_errors(src, msg):
    with pytest.raises(markers.MarkerError, match=msg):
        markers.strip_solutions(src, "...")


def _solution(unit="01_bellman"):
    return _read(SOLUTIONS / f"{unit}.ipynb")


def test_validate_rejects_wrong_points_missing_questions_and_unknown_units():
    nb = _solution()
    answer = next(c for c in nb.cells if markers.question_meta(c))
    answer.metadata["pathrl"]["points"] = 99
    with pytest.raises(markers.MarkerError, match="points"):
        validate(nb)
    nb = _solution()
    nb.cells = [c for c in nb.cells if not (markers.question_meta(c) or {}).get("question") == "q2"]
    with pytest.raises(markers.MarkerError, match="no answer cell"):
        validate(nb)
    nb = _solution()
    nb.metadata["pathrl"]["unit"] = "99_nothing"
    with pytest.raises(markers.MarkerError, match="unit"):
        validate(nb)


def test_a_solution_block_without_question_metadata_is_an_error():
    nb = _solution()
    nb.cells.append(nbformat.v4.new_code_cell("# BEGIN SOLUTION\nx = 1\n# END SOLUTION"))
    with pytest.raises(markers.MarkerError, match="metadata"):
        make_exercise(nb)


def test_solution_only_cells_are_dropped_and_the_source_is_unchanged():
    nb = _solution()
    extra = nbformat.v4.new_code_cell("print('instructor notes')")
    extra.metadata["tags"] = [markers.SOLUTION_ONLY_TAG]
    nb.cells.append(extra)
    before = nbformat.writes(nb)
    ex = make_exercise(nb)
    assert all("instructor notes" not in markers.cell_source(c) for c in ex.cells)
    assert nbformat.writes(nb) == before


def test_feedback_cells_are_recognised():
    assert markers.is_feedback_cell('check("q1")')
    assert markers.is_feedback_cell("check()\ncheck('q2')")
    assert not markers.is_feedback_cell('x = 1\ncheck("q1")')
    assert not markers.is_feedback_cell("check(")
    assert not markers.is_feedback_cell("")
