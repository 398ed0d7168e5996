"""``pathrl assign solutions/ exercises/``: the student notebooks, generated from the solutions.

Every answer between ``# BEGIN SOLUTION`` and ``# END SOLUTION`` becomes a stub that raises
``NotImplementedError`` naming its question; outputs and execution counts are cleared; cells
tagged ``solution_only`` are dropped. A solution notebook is checked against its unit's questions
(:mod:`pathrl.grading.checks`) first: every question answered exactly once, with the same points.
The output is deterministic, so a test can compare ``exercises/`` with a fresh run.
"""

from __future__ import annotations

import copy
from pathlib import Path

import nbformat

from pathrl.grading import markers
from pathrl.grading.checks import UNITS, questions


def stub_for(qid: str, function: str) -> str:
    return f'raise NotImplementedError("{qid}: write {function} here")'


def validate(nb, name: str = "notebook") -> str:
    """Check a solution notebook's markers against its unit; return the unit. Raises MarkerError."""
    unit = markers.notebook_unit(nb)
    if unit not in UNITS:
        raise markers.MarkerError(f"{name}: metadata pathrl.unit must be one of {sorted(UNITS)}, got {unit!r}")
    qs = {q.id: q for q in questions(unit)}
    seen: dict[str, int] = {}
    for i, cell in enumerate(nb.cells):
        src = markers.cell_source(cell)
        meta = markers.question_meta(cell)
        if markers.has_solution(src) and cell.cell_type == "code" and meta is None:
            raise markers.MarkerError(f"{name}, cell {i}: a solution block in a cell without pathrl.question metadata")
        if meta is None:
            continue
        qid = meta["question"]
        if qid not in qs:
            raise markers.MarkerError(f"{name}, cell {i}: question {qid!r} is not one of {sorted(qs)} of {unit}")
        if qid in seen:
            raise markers.MarkerError(f"{name}, cells {seen[qid]} and {i}: question {qid} is answered twice")
        seen[qid] = i
        if float(meta.get("points", -1)) != float(qs[qid].points):
            raise markers.MarkerError(
                f"{name}, cell {i}: {qid} has {meta.get('points')} points here but {qs[qid].points} in the checks"
            )
        if not markers.has_solution(src):
            raise markers.MarkerError(f"{name}, cell {i}: question {qid} has no {markers.BEGIN} block")
        if f"def {qs[qid].function}(" not in src:
            raise markers.MarkerError(f"{name}, cell {i}: question {qid} must define {qs[qid].function}")
    missing = sorted(set(qs) - set(seen))
    if missing:
        raise markers.MarkerError(f"{name}: no answer cell for {missing}")
    return unit


def make_exercise(nb, name: str = "notebook"):
    """The student's version of solution notebook ``nb`` (a new notebook; ``nb`` is unchanged)."""
    unit = validate(nb, name)
    functions = {q.id: q.function for q in questions(unit)}
    out = copy.deepcopy(nb)
    cells = []
    for i, cell in enumerate(out.cells):
        if markers.SOLUTION_ONLY_TAG in cell.get("metadata", {}).get("tags", []):
            continue
        src = markers.cell_source(cell)
        if markers.has_solution(src):
            if cell.cell_type == "code":
                qid = markers.question_meta(cell)["question"]
                stub = stub_for(qid, functions[qid])
            else:
                stub = "_Type your answer here._"
            try:
                cell.source = markers.strip_solutions(src, stub)
            except markers.MarkerError as e:
                raise markers.MarkerError(f"{name}, cell {i}: {e}") from None
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
        cells.append(cell)
    out.cells = cells
    out.metadata.setdefault("pathrl", {})["generated"] = f"by `pathrl assign` from solutions/{name}; do not edit"
    return out


def assign(source_dir, target_dir) -> list[Path]:
    """Write the exercise of every ``*.ipynb`` in ``source_dir`` to ``target_dir``; return the paths."""
    src, dst = Path(source_dir), Path(target_dir)
    if not src.is_dir():
        raise ValueError(f"source_dir must be a folder of solution notebooks, got {str(src)!r}")
    notebooks = sorted(src.glob("*.ipynb"))
    if not notebooks:
        raise ValueError(f"source_dir {str(src)!r} holds no .ipynb files")
    dst.mkdir(parents=True, exist_ok=True)
    written = []
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        ex = make_exercise(nb, path.name)
        target = dst / path.name
        target.write_text(nbformat.writes(ex) + "\n", encoding="utf-8")
        written.append(target)
        print(f"wrote {target}")
    return written
