"""Animations of path-following episodes (the robots of Figs. 4-5 of the path-following paper, moving).

:func:`animate_episodes` draws several recorded episodes side by side, each a robot pose
trajectory ``(T, 3)`` with its path's points, and moves every robot along its trajectory in the
same clock. It returns an :class:`EpisodeAnimation`: a ``matplotlib.animation.FuncAnimation``
on a plain ``Figure`` (no pyplot, so nothing else is shown) and that figure; in a notebook
``anim.to_jshtml()`` gives a self-contained player. Long episodes are shown at ``frames`` evenly spaced times, which keeps that HTML small
(about 10-20 kB per frame at the default size). The episodes come from
:func:`pathrl.analysis.path_metrics.run_episode` (``trajectory``, ``path``) or from the
committed results of :mod:`pathrl.experiments.path_following` (``traj_*``, ``pathpts_*``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.figure import Figure

from pathrl._checks import check_int, check_positive


@dataclass
class EpisodeAnimation:
    """The ``animation`` (a ``FuncAnimation``), its ``figure`` and the ``(frames, n)`` time ``indices``."""

    animation: FuncAnimation
    figure: Figure
    indices: np.ndarray

    def to_jshtml(self) -> str:
        """A self-contained HTML player (``FuncAnimation.to_jshtml``); the figure is left at the last frame."""
        return self.animation.to_jshtml()

    def draw_frame(self, k: int) -> None:
        """Draw frame ``k`` on :attr:`figure` (e.g. the last one before saving it as a PNG)."""
        self.animation._func(check_int("k", k, low=0, high=len(self.indices) - 1))


def frame_indices(lengths, frames: int) -> np.ndarray:
    """``(frames, n)`` time indices into ``n`` trajectories of the given ``lengths``: one common
    clock from step 0 to the longest episode's last step; a finished episode stays at its end."""
    lengths = np.asarray(lengths, dtype=int)
    if lengths.ndim != 1 or lengths.size == 0 or np.any(lengths < 1):
        raise ValueError(f"lengths must be a non-empty list of positive integers, got {lengths!r}")
    frames = check_int("frames", frames, low=2)
    clock = np.rint(np.linspace(0, lengths.max() - 1, frames)).astype(int)
    return np.minimum(clock[:, None], lengths[None, :] - 1)


def animate_episodes(episodes: dict, frames: int = 50, ncols: int | None = None, field=(-5.0, 5.0),
                     dt: float = 0.1, interval: int = 120, panel_size: float = 2.6, dpi: int = 55):
    """An :class:`EpisodeAnimation` of ``episodes`` (``{title: (trajectory (T, 3), path_points (N, 2))}``),
    one panel each in ``ncols`` columns (default: all in one row).

    Each panel shows the path (grey), the trail driven so far, the robot (an arrow along its
    heading) and the elapsed time in seconds (``dt`` per step). ``frames`` evenly spaced times
    cover the longest episode.
    """
    if not isinstance(episodes, dict) or not episodes:
        raise ValueError("episodes must be a non-empty dict {title: (trajectory, path_points)}")
    trajs, paths = [], []
    for title, (traj, pts) in episodes.items():
        traj, pts = np.asarray(traj, dtype=np.float64), np.asarray(pts, dtype=np.float64)
        if traj.ndim != 2 or traj.shape[1] != 3 or pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"episode {title!r}: trajectory must be (T, 3) and path points (N, 2), "
                             f"got {traj.shape} and {pts.shape}")
        trajs.append(traj)
        paths.append(pts)
    n = len(trajs)
    ncols = n if ncols is None else check_int("ncols", ncols, low=1)
    nrows = -(-n // ncols)
    dt = check_positive("dt", dt)
    idx = frame_indices([len(t) for t in trajs], frames)
    fig = Figure(figsize=(panel_size * ncols, panel_size * nrows + 0.2), dpi=dpi, layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False).ravel())
    trails, robots, clocks = [], [], []
    arrow = 0.45
    for ax, title, traj, pts in zip(axes, episodes, trajs, paths):
        ax.plot(pts[:, 0], pts[:, 1], color="0.65", lw=3, zorder=1)
        ax.plot(*pts[0], "k>", ms=5, zorder=2)
        (trail,) = ax.plot([], [], color="tab:blue", lw=1.2, zorder=3)
        robot = ax.quiver([traj[0, 0]], [traj[0, 1]], [np.cos(traj[0, 2])], [np.sin(traj[0, 2])],
                          color="tab:red", angles="xy", scale_units="xy", scale=1 / arrow, width=0.02,
                          zorder=4)
        clock = ax.text(0.03, 0.95, "", transform=ax.transAxes, fontsize=7, va="top")
        ax.set(xlim=field, ylim=field, aspect="equal", xticks=[], yticks=[])
        ax.set_title(title, fontsize=8)
        trails.append(trail)
        robots.append(robot)
        clocks.append(clock)
    for ax in axes[n:]:
        ax.set_visible(False)

    def draw(k):
        for j, traj in enumerate(trajs):
            i = idx[k, j]
            trails[j].set_data(traj[: i + 1, 0], traj[: i + 1, 1])
            robots[j].set_offsets([traj[i, :2]])
            robots[j].set_UVC([np.cos(traj[i, 2])], [np.sin(traj[i, 2])])
            done = " (ended)" if i == len(traj) - 1 and k > 0 else ""
            clocks[j].set_text(f"t = {i * dt:.1f} s{done}")
        return trails + robots + clocks

    draw(0)
    return EpisodeAnimation(FuncAnimation(fig, draw, frames=len(idx), interval=interval, blit=False), fig, idx)
