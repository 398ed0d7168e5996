"""Unit 02, reward shaping: the two-goal reward of the PPS paper (Table 1) and the path-following
reward of Eq. 9 of the path-following paper."""

from __future__ import annotations

import numpy as np

from pathrl.envs.rewards import G1, G2, path_following_reward, two_goal_reward
from pathrl.grading.questions import Case, Question

UNIT = "02_reward_shaping"


def _two_goal_cases(rng: np.random.Generator) -> list[Case]:
    box = rng.uniform([-10.0, -2.5], [10.0, 2.5], size=(4, 5, 2))
    return [
        Case("at G1, the near goal: reward 1", (np.array(G1, dtype=float),)),
        Case("at G2, the far goal: reward 2", (np.array(G2, dtype=float),)),
        Case("at the start state (0, 0)", (np.array([0.0, 0.0]),)),
        Case("a batch of 8 random states, shape (8, 2)", (rng.uniform([-10.0, -2.5], [10.0, 2.5], size=(8, 2)),)),
        Case("a grid of states, shape (4, 5, 2): one reward per state, shape (4, 5)", (box,)),
    ]


def _eq9_cases(rng: np.random.Generator) -> list[Case]:
    n = 12
    return [
        Case("facing a close target without turning: the maximum, alpha + pi", (0.0, 0.1, 0.0, 10.0)),
        Case("target behind the robot: theta' saturates at pi", (3.0, 2.0, 0.5, 10.0)),
        Case("a negative heading and a negative rotation", (-0.3, 1.5, -0.8, 10.0)),
        Case(
            "a batch of random headings, distances and rotations",
            (rng.uniform(-np.pi, np.pi, n), rng.uniform(0.05, 5.0, n), rng.uniform(-2.0, 2.0, n), 10.0),
        ),
        Case(
            "alpha = 3 caps the distance term for close targets",
            (rng.uniform(-0.5, 0.5, 6), rng.uniform(0.05, 0.5, 6), np.zeros(6), 3.0),
        ),
    ]


QUESTIONS = [
    Question(
        id="q1",
        unit=UNIT,
        title="the two-goal reward of the PPS paper, Table 1",
        points=2,
        function="two_goal_reward",
        params=("states",),
        reference=two_goal_reward,
        make_cases=_two_goal_cases,
        seed=201,
        hint="|X - G| is the Euclidean norm over position and velocity, with G = (g, 0); take it over the last "
        "axis so that a batch of states gives one reward per state.",
    ),
    Question(
        id="q2",
        unit=UNIT,
        title="the path-following reward, Eq. 9",
        points=3,
        function="path_following_reward",
        params=("theta", "d_goal", "omega", "alpha"),
        reference=path_following_reward,
        make_cases=_eq9_cases,
        seed=202,
        forbidden=("pathrl.envs.rewards.reward_terms",),
        hint="theta' = min(2|theta|, pi) is used in both the direction and the distance terms; the distance "
        "term is min(1/d^2, alpha) cos(theta'), and the rotation term is -|omega|. Use np.minimum, np.abs and "
        "np.cos so that arrays work.",
    ),
]
