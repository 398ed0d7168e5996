"""The questions of each course unit, one module per unit.

Each module defines ``QUESTIONS``, a list of :class:`pathrl.grading.questions.Question` whose
references are the library's own functions. :func:`questions` finds a unit's list by the unit's
name, which is also the name of its notebook (``solutions/01_bellman.ipynb``).
"""

from __future__ import annotations

import importlib

from pathrl.grading.questions import Question

#: Unit name -> module holding its questions.
UNITS = {
    "01_bellman": "pathrl.grading.checks.bellman",
    "02_reward_shaping": "pathrl.grading.checks.reward_shaping",
    "03_ppo_ddpg": "pathrl.grading.checks.ppo_ddpg",
    "04_curriculum": "pathrl.grading.checks.curriculum",
    "05_pps_comparison": "pathrl.grading.checks.pps_comparison",
}


def questions(unit: str) -> list[Question]:
    """The questions of ``unit`` (one of :data:`UNITS`), in notebook order."""
    if unit not in UNITS:
        raise ValueError(f"unit must be one of {sorted(UNITS)}, got {unit!r}")
    return list(importlib.import_module(UNITS[unit]).QUESTIONS)


def question(unit: str, qid: str) -> Question:
    """One question of ``unit`` by its id (``"q1"``, ...)."""
    for q in questions(unit):
        if q.id == qid:
            return q
    ids = [q.id for q in questions(unit)]
    raise ValueError(f"question must be one of {ids} for unit {unit!r}, got {qid!r}")
