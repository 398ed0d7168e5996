"""In-notebook feedback: ``check("q1")`` runs a question's cases on the notebook's own function.

    from pathrl.grading import checker
    check = checker("01_bellman")
    ...
    check("q1")      # one question
    check()          # every question of the unit

It prints what passed and what did not, on which input, and never raises: a broken answer, a
typo in the question id or an infinite loop (each case has a time limit) all become a printed
message. The grade itself does not come from here: ``pathrl grade`` runs the same checks in a
separate process (see :mod:`pathrl.grading.grader`).
"""

from __future__ import annotations

import copy
import sys

from pathrl.grading import questions as qmod
from pathrl.grading.checks import UNITS, questions
from pathrl.grading.probe import call_case, library_uses


def outcomes_in_process(q: qmod.Question, namespace: dict, case_seconds: float) -> tuple[list, str]:
    """Run every case of ``q`` on ``namespace[q.function]`` here; ``(outcomes, problem)``.

    ``problem`` is a sentence when the function is missing or not callable (outcomes is then
    empty). After a case times out, the later cases are not run, so a loop costs one time limit.
    """
    fn = namespace.get(q.function)
    if fn is None:
        return [], f"There is no function called {q.function} yet: run the cell that defines it."
    if not callable(fn):
        return [], f"{q.function} is a {type(fn).__name__}, not a function."
    uses = library_uses(fn, q.forbidden_names)
    if uses:
        return [], qmod.uses_library_message(q, uses)
    outcomes = []
    for k, case in enumerate(q.cases):
        args, kwargs = copy.deepcopy(case.args), copy.deepcopy(case.kwargs)  # the student may modify them
        status, value, error, mutated, seconds = call_case(fn, args, kwargs, case_seconds)
        outcomes.append(qmod.CaseOutcome(status, value, error, mutated, seconds))
        if status == "timeout":
            rest = len(q.cases) - k - 1
            outcomes += [qmod.CaseOutcome("not_run", error="not run: an earlier case timed out")] * rest
            break
    return outcomes, ""


class Checker:
    """``check(question_id=None)`` for one unit; see the module docstring."""

    def __init__(self, unit: str, case_seconds: float = qmod.FEEDBACK_CASE_SECONDS):
        if unit not in UNITS:
            raise ValueError(f"unit must be one of {sorted(UNITS)}, got {unit!r}")
        self.unit = unit
        self.case_seconds = float(case_seconds)

    def __repr__(self) -> str:
        return f"checker({self.unit!r})"

    def results(self, question: str | None = None, namespace: dict | None = None) -> list[qmod.QuestionResult]:
        """The results as objects (no printing); ``namespace`` defaults to the caller's globals."""
        ns = sys._getframe(1).f_globals if namespace is None else namespace
        qs = questions(self.unit)
        if question is not None:
            ids = [q.id for q in qs]
            if question not in ids:
                raise ValueError(f"question must be one of {ids}, got {question!r}")
            qs = [q for q in qs if q.id == question]
        out = []
        for q in qs:
            outcomes, problem = outcomes_in_process(q, ns, self.case_seconds)
            out.append(qmod.all_failed(q, problem) if problem else qmod.evaluate(q, outcomes))
        return out

    def __call__(self, question: str | None = None, namespace: dict | None = None) -> None:
        ns = sys._getframe(1).f_globals if namespace is None else namespace
        try:
            results = self.results(question, ns)
        except ValueError as e:
            print(f"check: {e}")
            return
        except Exception as e:  # never raise into the student's notebook
            print(f"check could not run ({type(e).__name__}: {e}). Your answer may still be graded; ask for help.")
            return
        for r in results:
            print(r.output)
        if len(results) > 1:
            got, top = sum(r.score for r in results), sum(r.max_score for r in results)
            print(f"Total for {self.unit}: {got:.3g} of {top:g} points.")


def checker(unit: str) -> Checker:
    """The ``check`` function of a unit's notebook."""
    return Checker(unit)
