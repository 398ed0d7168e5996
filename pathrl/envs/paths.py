"""Paths for the path-following paper: ``p(k)`` for ``k`` in [0, 1] (Eq. 10), by arc length.

A :class:`Path` is a polyline. :class:`PathTracker` keeps the robot's progress along it, which
never moves backwards, and gives the target points a lookahead distance ahead (the "next point
to follow" of Section II.B). Samplers give the paper's three kinds of path: a fixed straight line
(curriculum warm-up), random polylines with sharp turns (Fig. 4) and a star with short sides
(Fig. 5). A sampler is any callable ``rng -> Path``.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from functools import partial

import numpy as np

PathSampler = Callable[[np.random.Generator], "Path"]


class Path:
    """A polyline through ``points`` (shape ``(N, 2)``, N >= 2), parameterised by arc length.

    ``path(k)`` is Eq. 10's ``p(k)`` for ``k`` in [0, 1]; ``path.at(s)`` takes the arc length
    ``s`` in [0, length]. Both are vectorised and clip to the ends. Repeated points are dropped.
    The per-step queries of the envs (:meth:`point_at`, :meth:`project`, :meth:`frame_at`) work
    on floats and visit only the segments in their window, so a step costs microseconds.
    """

    def __init__(self, points):
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError("points must be an array of shape (N, 2) with N >= 2") from None
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError(f"points must have shape (N, 2) with N >= 2, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise ValueError("points must be finite (no NaN or inf)")
        seg = pts[1:] - pts[:-1]
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        if (seg_len <= 1e-12).any():  # drop repeated points
            pts = pts[np.concatenate([[True], seg_len > 1e-12])]
            if pts.shape[0] < 2:
                raise ValueError("points must contain at least two distinct points (the path is empty)")
            seg = pts[1:] - pts[:-1]
            seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self.points = pts
        self._seg_len = seg_len
        self._tangents = seg / seg_len[:, None]
        self._s = np.zeros(len(pts))
        np.cumsum(seg_len, out=self._s[1:])
        self.length = float(self._s[-1])
        # plain-float copies for the per-step queries, computed once per path
        self._sl = self._s.tolist()
        self._pl = [tuple(p) for p in pts.tolist()]
        self._tl = [tuple(t) for t in self._tangents.tolist()]
        self._nl = [(-ty, tx) for tx, ty in self._tl]  # unit left normals
        self._last = len(self._tl) - 1
        # segment i as (s0, s1, ox, oy, tx, ty): its arc lengths, its origin and its unit tangent
        self._segs = [(s0, s1, ox, oy, tx, ty)
                      for s0, s1, (ox, oy), (tx, ty) in zip(self._sl, self._sl[1:], self._pl, self._tl)]

    def __repr__(self) -> str:
        return f"Path({len(self.points)} points, length={self.length:.3f})"

    @property
    def start(self) -> np.ndarray:
        return self.points[0]

    @property
    def end(self) -> np.ndarray:
        return self.points[-1]

    # ------------------------------------------------------------ vectorised
    def _segment(self, s) -> np.ndarray:
        return np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._tangents) - 1)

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

    def distance(self, points) -> np.ndarray:
        """Distance from each point (shape ``(..., 2)``) to the whole path: the cross-track error
        of the metrics. Vectorised over points and segments."""
        p = np.asarray(points, dtype=np.float64)[..., None, :]  # (..., 1, 2)
        rel = p - self.points[:-1]
        t = np.clip(np.einsum("...ij,ij->...i", rel, self._tangents), 0.0, self._seg_len)
        nearest = self.points[:-1] + t[..., None] * self._tangents
        return np.linalg.norm(nearest - p, axis=-1).min(axis=-1)

    # ------------------------------------------------------------ per step, on floats
    def _index(self, s: float) -> int:
        i = bisect_right(self._sl, s) - 1
        return 0 if i < 0 else (self._last if i > self._last else i)

    def point_at(self, s: float) -> tuple[float, float]:
        """The point at arc length ``s`` (clipped), as floats."""
        # :meth:`_index` inlined: this runs for every target of every step
        s = 0.0 if s < 0.0 else (self.length if s > self.length else s)
        i = bisect_right(self._sl, s) - 1
        i = 0 if i < 0 else (self._last if i > self._last else i)
        s0, _, px, py, tx, ty = self._segs[i]
        ds = s - s0
        return px + ds * tx, py + ds * ty

    def frame_at(self, s: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """The unit tangent and the unit left normal at arc length ``s``."""
        tx, ty = self._tl[self._index(s)]
        return (tx, ty), (-ty, tx)

    def project(self, point, s_lo: float = 0.0, s_hi: float | None = None) -> tuple[float, float]:
        """The arc length in ``[s_lo, s_hi]`` of the path point nearest to ``point``, and its distance."""
        return self._project(float(point[0]), float(point[1]), float(s_lo), None if s_hi is None else float(s_hi))

    def _project(self, px: float, py: float, s_lo: float, s_hi: float | None) -> tuple[float, float]:
        """:meth:`project` with everything given as floats (the tracker's per-step call)."""
        s_hi = self.length if s_hi is None or s_hi > self.length else s_hi
        s_lo = 0.0 if s_lo < 0.0 else (s_hi if s_lo > s_hi else s_lo)
        sl, segs, hypot, last = self._sl, self._segs, math.hypot, self._last
        i0, i1 = bisect_right(sl, s_lo) - 1, bisect_right(sl, s_hi) - 1  # :meth:`_index`, inlined
        i0, i1 = (0 if i0 < 0 else (last if i0 > last else i0)), (0 if i1 < 0 else (last if i1 > last else i1))
        best_s, best_d = s_lo, math.inf
        for s0, s1, ox, oy, tx, ty in segs[i0:i1 + 1]:
            a, b = (s0 if s0 > s_lo else s_lo), (s1 if s1 < s_hi else s_hi)
            f = s0 + (px - ox) * tx + (py - oy) * ty  # arc length of the foot point
            f = a if f < a else (b if f > b else f)
            ds = f - s0
            d = hypot(ox + ds * tx - px, oy + ds * ty - py)
            if d < best_d:
                best_s, best_d = f, d
        return best_s, best_d

    def local_frame(self, point, s: float) -> tuple[float, tuple[float, float], tuple[float, float]]:
        """``(e, normal, tangent)`` at arc length ``s``: the signed distance of ``point`` from the
        path point at ``s`` (positive to the left), the unit left normal and the unit tangent."""
        return self._local_frame(float(point[0]), float(point[1]), float(s))

    def _local_frame(self, px: float, py: float, s: float) -> tuple[float, tuple[float, float], tuple[float, float]]:
        """:meth:`local_frame` of the point ``(px, py)``, everything given as floats (the PID env's call)."""
        s = 0.0 if s < 0.0 else (self.length if s > self.length else s)
        i = bisect_right(self._sl, s) - 1  # :meth:`_index` inlined, as in :meth:`point_at`
        i = 0 if i < 0 else (self._last if i > self._last else i)
        s0, _, ox, oy, tx, ty = self._segs[i]
        normal = self._nl[i]
        nx, ny = normal
        ds = s - s0
        e = (px - ox - ds * tx) * nx + (py - oy - ds * ty) * ny
        return e, normal, self._tl[i]

    def signed_error(self, point, s: float) -> float:
        """Signed distance of ``point`` from the path point at ``s``, positive to the left."""
        return self.local_frame(point, s)[0]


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
        self.error = math.inf  # distance from the tracked point to the path in the window
        self.foot = 0.0  # arc length of the nearest path point in the window
        self.started = False
        self.finished = False
        self._start = path.point_at(0.0)
        self._end = path.point_at(path.length)

    def update(self, position) -> None:
        """Advance the progress for the tracked point ``position``; sets :attr:`foot` and
        :attr:`error`, the nearest path point in the window ``[s, s + lookahead]`` and its distance."""
        self.advance(float(position[0]), float(position[1]))

    def advance(self, px: float, py: float) -> None:
        """:meth:`update` for the tracked point given as two floats (the envs' per-step call)."""
        s, lookahead, path, started = self.s, self.lookahead, self.path, self.started
        if not started:
            sx, sy = self._start
            self.started = started = math.hypot(px - sx, py - sy) <= lookahead
        self.foot, self.error = s_new, error = path._project(px, py, s, s + lookahead)
        if started:
            if error <= lookahead and s_new > s:
                self.s = s = s_new
            ex, ey = self._end
            tolerance = self.goal_tolerance
            self.finished = s >= path.length - tolerance and math.hypot(px - ex, py - ey) <= tolerance

    def target_arclengths(self, n: int) -> list[float]:
        base = self.s + self.lookahead if self.started else 0.0
        L = self.path.length
        if n == 1:
            return [base if base < L else L]
        return [min(base + self.lookahead * i, L) for i in range(n)]

    def targets(self, n: int = 1) -> np.ndarray:
        """The ``n`` target points ahead, shape ``(n, 2)``."""
        return np.array(self.target_points(n))

    def target_points(self, n: int = 1) -> list[tuple[float, float]]:
        """The ``n`` target points ahead, as float pairs."""
        if n == 1:  # every step asks for this; the same point as target_arclengths(1)
            return [self.path.point_at(self.s + self.lookahead if self.started else 0.0)]
        return [self.path.point_at(s) for s in self.target_arclengths(n)]

    @property
    def completion(self) -> float:
        """Fraction of the path's length covered, in [0, 1]."""
        return self.s / self.path.length if self.started else 0.0


# ---------------------------------------------------------------- samplers


#: Ends of the fixed warm-up line (``"line"``): a diagonal whose beginning is 2 m from the field's
#: edges, so a robot that reaches ``p(0)`` heading outwards has room to turn onto the line.
WARMUP_LINE = ((-3.0, -3.0), (3.0, 3.0))
#: The earlier placement (``"line_edge"``), kept for the exit-trap ablation: it begins 1 m from
#: the field's left edge, where PPO learned to leave the field.
EDGE_LINE = ((-4.0, -1.0), (4.0, 1.0))


def fixed_line(start=WARMUP_LINE[0], end=WARMUP_LINE[1]) -> Path:
    """The fixed straight path of the curriculum's warm-up (Section III.C); the paper does not give
    its placement. ``fixed_line(*EDGE_LINE)`` is the earlier one, next to the field's edge."""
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
    the field (a turn that would leave it is mirrored, and failing that, redrawn).
    """
    lo, hi = field[0] + margin, field[1] - margin
    (l0, l1), (a0, a1) = segment_length, turn_angle

    def fresh_start():
        x, y, h = rng.random(3).tolist()
        return [(lo + (hi - lo) * x, lo + (hi - lo) * y)], math.pi * (2.0 * h - 1.0)

    da, dl, cos, sin = a1 - a0, l1 - l0, math.cos, math.sin
    draws = np.empty(3)
    pts, heading = fresh_start()
    tries = 0
    while len(pts) <= n_segments:
        if tries >= max_tries:  # boxed in: restart from a new point
            (pts, heading), tries = fresh_start(), 0
        r_sign, r_turn, r_len = rng.random(out=draws).tolist()  # as rng.random(3), into one buffer
        turn = 0.0 if len(pts) == 1 else (1.0 if r_sign < 0.5 else -1.0) * (a0 + da * r_turn)
        length = l0 + dl * r_len
        tries += 1
        px, py = pts[-1]
        for h in (heading + turn, heading - turn):  # if a turn leaves the field, try its mirror
            x, y = px + length * cos(h), py + length * sin(h)
            if lo <= x and x <= hi and lo <= y and y <= hi:
                pts.append((x, y))
                heading = h
                break
    return Path(np.array(pts))


def star(n_tips: int = 5, r_outer: float = 3.0, r_inner: float = 1.2, center=(0.0, 0.0), rotation=np.pi / 2) -> Path:
    """A closed star with short sides (Fig. 5 of the path-following paper)."""
    k = np.arange(2 * n_tips + 1)
    r = np.where(k % 2 == 0, r_outer, r_inner)
    ang = rotation + np.pi * k / n_tips
    return Path(np.asarray(center) + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1))


def line_sampler(rng: np.random.Generator) -> Path:
    """The sampler of ``path="line"``: always :func:`fixed_line`."""
    return fixed_line()


def line_edge_sampler(rng: np.random.Generator) -> Path:
    """The sampler of ``path="line_edge"``: always ``fixed_line(*EDGE_LINE)``."""
    return fixed_line(*EDGE_LINE)


def random_sampler(rng: np.random.Generator) -> Path:
    """The sampler of ``path="random"``: :func:`random_polyline` with its defaults."""
    return random_polyline(rng)


def star_sampler(rng: np.random.Generator) -> Path:
    """The sampler of ``path="star"``: always :func:`star`."""
    return star()


def fixed_path(path: Path, rng: np.random.Generator) -> Path:
    """The sampler of a given Path (``make_sampler(path)`` binds it with :func:`functools.partial`)."""
    return path


#: The samplers by name. All are module-level functions, so an env pickles (and crosses to a
#: spawned process) with its sampler.
PATH_KINDS: dict[str, PathSampler] = {
    "line": line_sampler,
    "line_edge": line_edge_sampler,
    "random": random_sampler,
    "star": star_sampler,
}


def make_sampler(path: str | Path | PathSampler) -> PathSampler:
    """A sampler from a name (``"line"``, ``"line_edge"``, ``"random"``, ``"star"``), a fixed Path, or a callable."""
    if isinstance(path, Path):
        return partial(fixed_path, path)
    if isinstance(path, str):
        if path not in PATH_KINDS:
            raise ValueError(f"path must be one of {sorted(PATH_KINDS)}, a Path or a callable, got {path!r}")
        return PATH_KINDS[path]
    if callable(path):
        return path
    raise ValueError(f"path must be one of {sorted(PATH_KINDS)}, a Path or a callable, got {path!r}")
