"""Unit 05, comparing PPS with deep RL: the coverage metric of the PPS paper (Section 3, Table 2)
and the LQR cost-to-go nearest neighbour of its LQR-RRT (Section 2)."""

from __future__ import annotations

import numpy as np

from pathrl.analysis.coverage import coverage
from pathrl.control.lqr import cost_to_go, nearest_by_cost
from pathrl.grading.questions import Case, Question

UNIT = "05_pps_comparison"
LOW, HIGH = np.array([-10.0, -2.5]), np.array([10.0, 2.5])


def _coverage_cases(rng: np.random.Generator) -> list[Case]:
    corners = np.array([[-10.0, -2.5], [10.0, 2.5], [-10.0, 2.5], [10.0, -2.5]])
    return [
        Case("one state in a 2 x 2 grid: 25 percent", (np.array([[1.0, 1.0]]), LOW, HIGH, 2)),
        Case("the four corners of the box (upper edges go in the last bin)", (corners, LOW, HIGH, 4)),
        Case("1000 uniform states, 10 x 10 bins", (rng.uniform(LOW, HIGH, size=(1000, 2)), LOW, HIGH, 10)),
        Case(
            "states bunched near the start, 20 x 20 bins",
            (rng.normal(0.0, [1.0, 0.3], size=(500, 2)), LOW, HIGH, 20),
        ),
        Case(
            "a smaller box [0, 1] x [0, 1], 5 x 5 bins",
            (rng.uniform(0.0, 1.0, size=(40, 2)), np.array([0.0, 0.0]), np.array([1.0, 1.0]), 5),
        ),
    ]


def _spd(rng: np.random.Generator) -> np.ndarray:
    L = rng.normal(size=(2, 2))
    return L @ L.T + 0.5 * np.eye(2)


def _cost_cases(rng: np.random.Generator) -> list[Case]:
    S = _spd(rng)
    return [
        Case("S = identity: the squared distance", (np.array([1.0, 2.0]), np.array([4.0, 6.0]), np.eye(2))),
        Case("a diagonal S weighs velocity more", (np.array([0.0, 1.0]), np.array([1.0, 0.0]), np.diag([1.0, 10.0]))),
        Case("a full S with off-diagonal terms", (rng.normal(size=2), rng.normal(size=2), S)),
        Case("many nodes (N, 2) to one query (2,): one cost per node", (rng.normal(size=(7, 2)), rng.normal(size=2), S)),
    ]


def _nearest_cases(rng: np.random.Generator) -> list[Case]:
    S = _spd(rng)
    nodes = rng.uniform(LOW, HIGH, size=(50, 2))
    return [
        Case(
            "S = identity: the Euclidean nearest node",
            (np.array([[0.0, 0.0], [3.0, 0.0], [1.0, 1.0]]), np.array([2.0, 0.2]), np.eye(2)),
        ),
        Case(
            "velocity weighted 100x: the nearest in cost is not the nearest in distance",
            (np.array([[1.0, 0.0], [0.0, 0.5]]), np.array([0.0, 0.0]), np.diag([1.0, 100.0])),
        ),
        Case("50 random nodes, a full S", (nodes, rng.uniform(LOW, HIGH), S)),
        Case("a single node", (nodes[:1], rng.uniform(LOW, HIGH), S)),
    ]


QUESTIONS = [
    Question(
        id="q1",
        unit=UNIT,
        title="the state-space coverage of Table 2",
        points=2,
        function="coverage",
        params=("states", "low", "high", "bins"),
        reference=coverage,
        make_cases=_coverage_cases,
        seed=501,
        forbidden=("pathrl.analysis.coverage.occupancy_grid",),
        hint="Bin index i = floor((x - low) / (high - low) * bins), clipped to [0, bins - 1] in each dimension; "
        "coverage is 100 * (number of non-empty bins) / bins^2, in percent.",
    ),
    Question(
        id="q2",
        unit=UNIT,
        title="the LQR cost-to-go",
        points=2,
        function="cost_to_go",
        params=("x", "y", "S"),
        reference=cost_to_go,
        make_cases=_cost_cases,
        seed=502,
        hint="With d = x - y, the cost is d^T S d; for a batch of rows use np.einsum('...i,ij,...j->...', d, S, d).",
    ),
    Question(
        id="q3",
        unit=UNIT,
        title="the nearest node by LQR cost-to-go",
        points=2,
        function="nearest_by_cost",
        params=("nodes", "query", "S"),
        reference=nearest_by_cost,
        make_cases=_nearest_cases,
        seed=503,
        forbidden=("pathrl.control.lqr.cost_to_go",),
        hint="Compute the cost-to-go from every node to the query and return the index (an int) of the smallest.",
    ),
]
