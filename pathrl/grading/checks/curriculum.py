"""Unit 04, curriculum and observations: the lookahead targets on a path (Section II.B of the
path-following paper, Eq. 10) and the robot-frame transform of Eq. 11."""

from __future__ import annotations

import numpy as np

from pathrl.envs._path_env import to_robot_frame
from pathrl.envs.paths import Path, PathTracker, random_polyline, star
from pathrl.grading.questions import Case, Question

UNIT = "04_curriculum"


def lookahead_reference(points, s, lookahead, n):
    """The library's answer: a started :class:`PathTracker` at progress ``s``, asked for ``n`` targets."""
    tracker = PathTracker(Path(points), lookahead, goal_tolerance=lookahead)
    tracker.started, tracker.s = True, float(s)
    return np.asarray(tracker.targets(int(n)), dtype=np.float64)


def _lookahead_cases(rng: np.random.Generator) -> list[Case]:
    line = np.array([[0.0, 0.0], [4.0, 0.0]])
    corner = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    poly = random_polyline(rng).points
    st = star().points
    return [
        Case("a straight line, one target", (line, 1.0, 0.5, 1)),
        Case("the target is around a corner", (corner, 1.8, 0.5, 1)),
        Case("three targets along a line", (line, 0.0, 1.0, 3)),
        Case("targets past the end of the path stop at p(1)", (corner, 3.2, 0.5, 4)),
        Case("a random polyline with sharp turns (Fig. 4), five targets", (poly, float(rng.uniform(1.0, 5.0)), 0.7, 5)),
        Case("the star path (Fig. 5), three targets", (st, float(rng.uniform(0.0, 10.0)), 0.5, 3)),
    ]


def _frame_cases(rng: np.random.Generator) -> list[Case]:
    pts = rng.uniform(-5.0, 5.0, size=(6, 2))
    return [
        Case("robot at the origin facing +x: the points do not change", (np.array([0.0, 0.0, 0.0]), pts[:3])),
        Case("robot at the origin facing +y (theta = pi/2): (0, 1) is straight ahead", (np.array([0.0, 0.0, np.pi / 2]), np.array([[0.0, 1.0], [1.0, 0.0]]))),
        Case("a moved and turned robot, six points", (np.array([1.5, -2.0, 0.7]), pts)),
        Case("heading near -pi", (np.array([-3.0, 4.0, -3.0]), pts[2:5])),
    ]


QUESTIONS = [
    Question(
        id="q1",
        unit=UNIT,
        title="the lookahead targets on a path",
        points=3,
        function="lookahead_targets",
        params=("points", "s", "lookahead", "n"),
        reference=lookahead_reference,
        make_cases=_lookahead_cases,
        seed=401,
        forbidden=("pathrl.envs.paths.Path", "pathrl.envs.paths.PathTracker"),
        hint="Target i (i = 1..n) is the path point at arc length s + i * lookahead, clipped to [0, length]; walk "
        "the segments' cumulative lengths to find which segment holds that arc length. Return shape (n, 2).",
    ),
    Question(
        id="q2",
        unit=UNIT,
        title="points in the robot's frame, Eq. 11",
        points=2,
        function="to_robot_frame",
        params=("pose", "points"),
        reference=to_robot_frame,
        make_cases=_frame_cases,
        seed=402,
        hint="Subtract the robot's position first, then rotate by -theta: x' = cos(theta) dx + sin(theta) dy, "
        "y' = -sin(theta) dx + cos(theta) dy.",
    ),
]
