"""The authoring markers of a solution notebook, modelled on otter-grader's.

A solution notebook (``solutions/NN_name.ipynb``) is the one source of an exercise:

- the notebook's metadata holds ``{"pathrl": {"unit": "01_bellman"}}``;
- each answer cell's metadata holds ``{"pathrl": {"question": "q1", "points": 2}}``, and the
  answer itself sits between ``# BEGIN SOLUTION`` and ``# END SOLUTION`` lines (any indentation);
- a cell tagged ``solution_only`` is dropped from the student's version.

:func:`strip_solutions` turns an answer cell's source into the student's stub; the grader uses
:func:`question_cells` to say which cell a missing answer should have come from.
"""

from __future__ import annotations

import ast
import re

BEGIN = "# BEGIN SOLUTION"
END = "# END SOLUTION"
SOLUTION_ONLY_TAG = "solution_only"
_MARKER = re.compile(r"^(?P<indent>[ \t]*)# (?P<which>BEGIN|END) SOLUTION[ \t]*$")


class MarkerError(ValueError):
    """A solution notebook whose markers do not pair up, or lack a question."""


def cell_source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else str(src)


def has_solution(source: str) -> bool:
    return any(_MARKER.match(line) for line in source.splitlines())


def strip_solutions(source: str, stub: str) -> str:
    """``source`` with every ``BEGIN SOLUTION``..``END SOLUTION`` block (markers included)
    replaced by ``stub``, indented like the ``BEGIN`` marker. Raises MarkerError on unpaired or
    nested markers."""
    out: list[str] = []
    inside = False
    for n, line in enumerate(source.split("\n"), 1):
        m = _MARKER.match(line)
        if m and m["which"] == "BEGIN":
            if inside:
                raise MarkerError(f"line {n}: {BEGIN} inside another solution block")
            inside = True
            out.extend(m["indent"] + s for s in stub.split("\n"))
        elif m and m["which"] == "END":
            if not inside:
                raise MarkerError(f"line {n}: {END} without a {BEGIN}")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise MarkerError(f"{BEGIN} without an {END}")
    return "\n".join(out)


def is_feedback_cell(source: str) -> bool:
    """True for a cell that only calls ``check(...)``: feedback, which the grader need not run."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return False
    return bool(tree.body) and all(
        isinstance(s, ast.Expr)
        and isinstance(s.value, ast.Call)
        and isinstance(s.value.func, ast.Name)
        and s.value.func.id == "check"
        for s in tree.body
    )


def question_meta(cell) -> dict | None:
    """``{"question": id, "points": p}`` from a cell's metadata, or None."""
    meta = cell.get("metadata", {})
    meta = meta.get("pathrl") if isinstance(meta, dict) else None
    if isinstance(meta, dict) and isinstance(meta.get("question"), str):
        return meta
    return None


def notebook_unit(nb) -> str | None:
    """The unit named in a notebook's metadata, or None."""
    meta = nb.get("metadata", {}) if isinstance(nb, dict) else {}
    meta = meta.get("pathrl") if isinstance(meta, dict) else None
    unit = meta.get("unit") if isinstance(meta, dict) else None
    return unit if isinstance(unit, str) else None


def question_cells(cells, questions) -> dict[str, int]:
    """Question id -> index of the code cell that answers it.

    A cell's ``pathrl.question`` metadata decides; when a submission lost its metadata, the cell
    that defines the question's function (``def name(``) does. Questions with no cell are absent.
    """
    found: dict[str, int] = {}
    by_id = {q.id: q for q in questions}
    for i, cell in enumerate(cells):
        meta = question_meta(cell)
        if cell.get("cell_type") == "code" and meta and meta["question"] in by_id:
            found.setdefault(meta["question"], i)
    for q in questions:
        if q.id in found:
            continue
        pattern = re.compile(rf"^\s*def\s+{re.escape(q.function)}\s*\(", re.MULTILINE)
        for i, cell in enumerate(cells):
            if cell.get("cell_type") == "code" and pattern.search(cell_source(cell)):
                found[q.id] = i
                break
    return found
