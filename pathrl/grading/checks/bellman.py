"""Unit 01, the Bellman equations: the discounted return (Eq. 5) and one Bellman backup (Eq. 6)."""

from __future__ import annotations

import numpy as np

from pathrl.bellman import bellman_backup, discounted_return
from pathrl.grading.questions import Case, Question

UNIT = "01_bellman"


def _return_cases(rng: np.random.Generator) -> list[Case]:
    return [
        Case("a single reward", (np.array([2.0]), 0.9)),
        Case("three rewards, gamma = 0.5, worked by hand: 1 + 0.5*2 + 0.25*4 = 3", (np.array([1.0, 2.0, 4.0]), 0.5)),
        Case("gamma = 0 keeps only the first reward", (rng.normal(size=5), 0.0)),
        Case("gamma = 1 is the plain sum", (rng.normal(size=6), 1.0)),
        Case("a random episode of 100 rewards, gamma = 0.99", (rng.normal(size=100), 0.99)),
    ]


def _mdp(rng: np.random.Generator, n_states: int, n_actions: int):
    values = rng.normal(size=n_states)
    next_state = rng.integers(0, n_states, size=(n_states, n_actions))
    rewards = rng.normal(size=(n_states, n_actions))
    return values, next_state, rewards


def _backup_cases(rng: np.random.Generator) -> list[Case]:
    by_hand = (np.array([0.0, 10.0]), np.array([[0, 1], [1, 0]]), np.array([[0.0, 1.0], [2.0, -1.0]]), 0.9)
    return [
        Case("2 states x 2 actions, by hand: q = [[0, 10], [11, -1]]", by_hand),
        Case("gamma = 0: q is the reward table", (*_mdp(rng, 4, 3), 0.0)),
        Case("a random MDP, 5 states x 3 actions, gamma = 0.9", (*_mdp(rng, 5, 3), 0.9)),
        Case("a random MDP, 30 states x 4 actions, gamma = 0.99", (*_mdp(rng, 30, 4), 0.99)),
    ]


QUESTIONS = [
    Question(
        id="q1",
        unit=UNIT,
        title="the discounted return, Eq. 5",
        points=2,
        function="discounted_return",
        params=("rewards", "gamma"),
        reference=discounted_return,
        make_cases=_return_cases,
        seed=101,
        hint="G = R_1 + gamma R_2 + gamma^2 R_3 + ...: the first reward is not discounted (gamma^0 = 1).",
    ),
    Question(
        id="q2",
        unit=UNIT,
        title="one Bellman optimality backup",
        points=3,
        function="bellman_backup",
        params=("values", "next_state", "rewards", "gamma"),
        reference=bellman_backup,
        make_cases=_backup_cases,
        seed=102,
        forbidden=("pathrl.bellman.bellman_expectation",),
        outputs=("q of shape (S, A)", "v of shape (S,)"),
        hint="q[s, a] = rewards[s, a] + gamma * values[next_state[s, a]], and v[s] is the best q over the "
        "actions of s: return the pair (q, v).",
    ),
]
