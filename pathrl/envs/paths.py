"""Paths for the path-following paper: ``p(k)`` for ``k`` in [0, 1] (Eq. 10), by arc length.

A :class:`Path` is a polyline. :class:`PathTracker` keeps the robot's progress along it, which
never moves backwards, and gives the target points a lookahead distance ahead (the "next point
to follow" of Section II.B). Samplers give the paper's three kinds of path: a fixed straight line
(curriculum warm-up), random polylines with sharp turns (Fig. 4) and a star with short sides
(Fig. 5). A sampler is any callable ``rng -> Path``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

PathSampler = Callable[[np.random.Generator], "Path"]


class Path:
    """A polyline through ``points`` (shape ``(N, 2)``, N >= 2), parameterised by arc length.

    ``path(k)`` is Eq. 10's ``p(k)`` for ``k`` in [0, 1]; ``path.at(s)`` takes the arc length
    ``s`` in [0, length]. Both are vectorised and clip to the ends. Repeated points are dropped.
    """

    def __init__(self, points):
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("points must be an array of shape (N, 2) with N >= 2") from None
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError(f"points must have shape (N, 2) with N >= 2, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points must be finite (no NaN or inf)")
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12])
        pts = pts[keep]
        if pts.shape[0] < 2:
            raise ValueError("points must contain at least two distinct points (the path is empty)")
        self.points = pts
        seg = np.diff(pts, axis=0)
        self._seg = seg
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._tangents = seg / self._seg_len[:, None]
        self._s = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.length = float(self._s[-1])

    def __repr__(self) -> str:
        return f"Path({len(self.points)} points, length={self.length:.3f})"

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    def _segment(self, s) -> np.ndarray:
        return np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._seg) - 1)

    def at(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (clipped to [0, length]); shape ``s.shape + (2,)``."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        i = self._segment(s)
        return self.points[i] + (s - self._s[i])[..., None] * self._tangents[i]

    def __call__(self, k) -> np.ndarray:
        """Eq. 10 of the path-following paper: ``p(k)`` with ``k`` in [0, 1]."""
        return self.at(np.asarray(k, dtype=np.float64) * self.length)

    def tangent(self, s) -> np.ndarray:
        """Unit tangents at arc lengths ``s``."""
        return self._tangents[self._segment(np.clip(np.asarray(s, dtype=np.float64), 0, self.length))]

    def normal(self, s) -> np.ndarray:
        """Unit left normals at arc lengths ``s`` (the tangent turned by +90 degrees)."""
        t = self.tangent(s)
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def project(self, point, s_lo: float = 0.0, s_hi: float | None = None) -> tuple[float, float]:
        """The arc length in ``[s_lo, s_hi]`` of the path point nearest to ``point``, and its distance."""
        p = np.asarray(point, dtype=np.float64)
        s_hi = self.length if s_hi is None else min(float(s_hi), self.length)
        s_lo = min(max(float(s_lo), 0.0), s_hi)
        a = np.clip(self._s[:-1], s_lo, s_hi)  # each segment's part inside the window
        b = np.clip(self._s[1:], s_lo, s_hi)
        start = self.at(a)
        rel = np.einsum("ij,ij->i", p - start, self._tangents)
        s_cand = a + np.clip(rel, 0.0, b - a)
        d = np.linalg.norm(self.at(s_cand) - p, axis=1)
        i = int(np.argmin(d))
        return float(s_cand[i]), float(d[i])

    def distance(self, point) -> float:
        """Distance from ``point`` to the whole path (the cross-track error used in the metrics)."""
        return self.project(point)[1]

    def signed_error(self, point, s: float) -> float:
        """Signed distance of ``point`` from the path point at ``s``, positive to the left."""
        p = np.asarray(point, dtype=np.float64)
        return float(np.dot(p - self.at(s), self.normal(s)))


class PathTracker:
    """Progress along a path and the targets ahead of it (Section II.B of the path-following paper).

    The robot first drives to the beginning of the path: until it is within ``lookahead`` of
    ``p(0)``, the target is ``p(0)``. After that, progress ``s`` is the arc length of the nearest
    path point in the window ``[s, s + lookahead]``, updated only when the robot is within
    ``lookahead`` of the path, and it never decreases. Targets are the points ``lookahead``,
    ``2 lookahead``, ... ahead of ``s``. The path is finished when ``s`` is within
    ``goal_tolerance`` of the end and the robot within ``goal_tolerance`` of ``p(1)``.
    """

    def __init__(self, path: Path, lookahead: float, goal_tolerance: float):
        self.path = path
        self.lookahead = float(lookahead)
        self.goal_tolerance = float(goal_tolerance)
        self.s = 0.0
        self.started = False
        self.finished = False

    def update(self, position) -> None:
        p = np.asarray(position, dtype=np.float64)
        if not self.started:
            self.started = bool(np.linalg.norm(p - self.path.start) <= self.lookahead)
        if self.started:
            s_new, d = self.path.project(p, self.s, self.s + self.lookahead)
            if d <= self.lookahead:
                self.s = max(self.s, s_new)
            self.finished = bool(
                self.s >= self.path.length - self.goal_tolerance
                and np.linalg.norm(p - self.path.end) <= self.goal_tolerance
            )

    def target_arclengths(self, n: int) -> np.ndarray:
        base = self.s + self.lookahead if self.started else 0.0
        return np.clip(base + self.lookahead * np.arange(n), 0.0, self.path.length)

    def targets(self, n: int = 1) -> np.ndarray:
        """The ``n`` target points ahead, shape ``(n, 2)``."""
        return self.path.at(self.target_arclengths(n))

    @property
    def completion(self) -> float:
        """Fraction of the path's length covered, in [0, 1]."""
        return self.s / self.path.length if self.started else 0.0


# ---------------------------------------------------------------- samplers


def fixed_line(start=(-4.0, -1.0), end=(4.0, 1.0)) -> Path:
    """The fixed straight path of the curriculum's warm-up (Section III.C)."""
    return Path([start, end])


def random_polyline(
    rng: np.random.Generator,
    n_segments: int = 5,
    segment_length=(1.5, 3.0),
    turn_angle=(np.pi / 3, 5 * np.pi / 6),
    field=(-5.0, 5.0),
    margin: float = 1.0,
    max_tries: int = 200,
) -> Path:
    """Random connected lines with sharp turns (Fig. 4 of the path-following paper).

    Each segment has a length in ``segment_length`` and turns left or right by an angle in
    ``turn_angle`` (sharp: 60 to 150 degrees by default); every vertex stays ``margin`` inside
    the field.
    """
    lo, hi = field[0] + margin, field[1] - margin
    pts = [rng.uniform(lo, hi, size=2)]
    heading = rng.uniform(-np.pi, np.pi)
    tries = 0
    while len(pts) <= n_segments:
        if tries >= max_tries:  # boxed in: restart from a new point
            pts, heading, tries = [rng.uniform(lo, hi, size=2)], rng.uniform(-np.pi, np.pi), 0
        turn = 0.0 if len(pts) == 1 else rng.choice([-1.0, 1.0]) * rng.uniform(*turn_angle)
        h = heading + turn
        nxt = pts[-1] + rng.uniform(*segment_length) * np.array([np.cos(h), np.sin(h)])
        tries += 1
        if np.all(nxt >= lo) and np.all(nxt <= hi):
            pts.append(nxt)
            heading = h
    return Path(np.array(pts))


def star(n_tips: int = 5, r_outer: float = 3.0, r_inner: float = 1.2, center=(0.0, 0.0), rotation=np.pi / 2) -> Path:
    """A closed star with short sides (Fig. 5 of the path-following paper)."""
    k = np.arange(2 * n_tips + 1)
    r = np.where(k % 2 == 0, r_outer, r_inner)
    ang = rotation + np.pi * k / n_tips
    return Path(np.asarray(center) + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1))


PATH_KINDS: dict[str, PathSampler] = {
    "line": lambda rng: fixed_line(),
    "random": lambda rng: random_polyline(rng),
    "star": lambda rng: star(),
}


def make_sampler(path: str | Path | PathSampler) -> PathSampler:
    """A sampler from a name (``"line"``, ``"random"``, ``"star"``), a fixed Path, or a callable."""
    if isinstance(path, Path):
        return lambda rng: path
    if isinstance(path, str):
        if path not in PATH_KINDS:
            raise ValueError(f"path must be one of {sorted(PATH_KINDS)}, a Path or a callable, got {path!r}")
        return PATH_KINDS[path]
    if callable(path):
        return path
    raise ValueError(f"path must be one of {sorted(PATH_KINDS)}, a Path or a callable, got {path!r}")

