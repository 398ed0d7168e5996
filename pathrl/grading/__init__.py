"""Grading: exercise notebooks generated from solutions, per-question checks, the autograder.

- :mod:`pathrl.grading.markers` and :mod:`pathrl.grading.assign`: ``solutions/*.ipynb`` (answers
  between ``# BEGIN SOLUTION`` and ``# END SOLUTION``) -> ``exercises/*.ipynb`` (stubs).
- :mod:`pathrl.grading.checks`: the questions of each unit, checked against the library.
- :mod:`pathrl.grading.feedback`: ``check("q1")`` inside a notebook.
- :mod:`pathrl.grading.grader`: ``pathrl grade``, a submission run in a separate kernel.
- :mod:`pathrl.grading.gradescope`: Gradescope's results.json and the autograder zip.
"""

from pathrl.grading.feedback import checker

__all__ = ["checker"]
