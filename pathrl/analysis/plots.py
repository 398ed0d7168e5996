"""State-space plots of the double integrator: the reward landscape of the PPS paper's Figure 2,
the LQR-RRT tree over it, and the occupancy heatmap behind the coverage of Table 2.

Every function takes an optional matplotlib ``ax`` (a new figure is made without one), writes a
PNG to ``save`` if given, and returns the ``Figure``. Position ``x`` is the horizontal axis and
velocity ``xdot`` the vertical one, as in Figure 2.
"""

from __future__ import annotations

import numpy as np

from pathrl._checks import check_int
from pathrl.analysis.coverage import coverage, occupancy_grid
from pathrl.envs.double_integrator import DEFAULT_LIMITS, Limits
from pathrl.envs.rewards import G1, G2, two_goal_reward


def _axes(ax, figsize):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    return ax.figure, ax


def _finish(fig, save):
    if save is not None:
        fig.savefig(save, dpi=120, bbox_inches="tight")
    return fig


def _extent(limits: Limits):
    return (-limits.x_max, limits.x_max, -limits.v_max, limits.v_max)


def reward_grid(limits: Limits = DEFAULT_LIMITS, resolution: int = 201):
    """``(xs, vs, R)``: the reward of Table 1 on a ``resolution``-point grid per axis, ``R[iv, ix]``."""
    resolution = check_int("resolution", resolution, low=2)
    xs = np.linspace(-limits.x_max, limits.x_max, resolution)
    vs = np.linspace(-limits.v_max, limits.v_max, resolution)
    X, V = np.meshgrid(xs, vs)
    return xs, vs, two_goal_reward(np.stack([X, V], axis=-1), G1, G2)


def _draw_reward(ax, limits: Limits, marginals: bool, resolution: int, cmap: str):
    """Draw the reward heatmap (and marginals) on ``ax``; return the axes to put a title on."""
    from matplotlib.ticker import MaxNLocator

    fig = ax.figure
    xs, vs, R = reward_grid(limits, resolution)
    im = ax.imshow(R, origin="lower", extent=_extent(limits), aspect="auto", cmap=cmap, vmin=0.0, vmax=2.0)
    ax.plot(*G1, marker="o", ms=7, mfc="none", mec="w", ls="none", label="G1 (1)")
    ax.plot(*G2, marker="o", ms=9, mfc="none", mec="w", mew=1.5, ls="none", label="G2 (2)")
    ax.plot(0.0, 0.0, marker="x", color="w", ls="none", label="start")
    ax.set_xlabel("position x")
    ax.set_ylabel("velocity xdot")
    ax.set_xlim(-limits.x_max, limits.x_max)
    ax.set_ylim(-limits.v_max, limits.v_max)
    if not marginals:
        fig.colorbar(im, ax=ax, label="reward")
        return ax
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    div = make_axes_locatable(ax)
    top = div.append_axes("top", size="22%", pad=0.08, sharex=ax)
    right = div.append_axes("right", size="12%", pad=0.08, sharey=ax)
    top.plot(xs, R.mean(axis=0), color="k", lw=1)
    top.set_ylabel("mean r", fontsize=8)
    top.tick_params(labelbottom=False, labelsize=7)
    right.plot(R.mean(axis=1), vs, color="k", lw=1)
    right.set_xlabel("mean r", fontsize=8)
    right.xaxis.set_major_locator(MaxNLocator(2))
    right.tick_params(labelleft=False, labelsize=7)
    cax = div.append_axes("right", size="3%", pad=0.35)
    fig.colorbar(im, cax=cax, label="reward")
    return top


def plot_reward(ax=None, limits: Limits = DEFAULT_LIMITS, marginals: bool = True, resolution: int = 201,
                save=None, cmap: str = "viridis"):
    """The reward of Table 1 as a heatmap over the state box, as in Figure 2 of the PPS paper.

    With ``marginals``, the mean reward over velocity is drawn above the heatmap (as a function of
    ``x``) and the mean over position on its right (as a function of ``xdot``). The goals G1
    (worth 1) and G2 (worth 2) and the start (0, 0) are marked.
    """
    fig, ax = _axes(ax, (9, 4.2))
    _draw_reward(ax, limits, marginals, resolution, cmap).set_title(
        "reward of the double integrator (PPS paper, Table 1 and Figure 2)", fontsize=10)
    return _finish(fig, save)


def plot_tree(dataset, ax=None, reward: bool = True, marginals: bool = False, max_edges: int | None = None,
              save=None, color: str = "w", linewidth: float = 0.3, alpha: float = 0.5):
    """The LQR-RRT tree of ``dataset`` (a :class:`~pathrl.planning.rrt.TransitionDataset`) drawn
    over the reward heatmap (Figure 2 of the PPS paper): one segment per transition ``s -> s'``.

    ``max_edges`` draws only the first that many transitions (the tree as it was then).
    """
    from matplotlib.collections import LineCollection

    lim = dataset.limits
    fig, ax = _axes(ax, (9, 4.2))
    title_ax = _draw_reward(ax, lim, marginals, 201, "viridis") if reward else ax
    n = len(dataset) if max_edges is None else min(len(dataset), check_int("max_edges", max_edges, low=1))
    segments = np.stack([dataset.states[:n], dataset.next_states[:n]], axis=1)
    ax.add_collection(LineCollection(segments, colors=color if reward else "k", linewidths=linewidth,
                                     alpha=alpha))
    ax.set_xlim(-lim.x_max, lim.x_max)
    ax.set_ylim(-lim.v_max, lim.v_max)
    ax.set_xlabel("position x")
    ax.set_ylabel("velocity xdot")
    title_ax.set_title(f"LQR-RRT tree, {n} transitions, coverage {coverage(dataset.next_states[:n]):.1f}%",
                       fontsize=10)
    return _finish(fig, save)


def plot_occupancy(states, ax=None, limits: Limits = DEFAULT_LIMITS, bins: int | None = None, save=None,
                   title: str | None = None, cmap: str = "magma"):
    """Heatmap of the occupancy grid of ``states`` (:func:`~pathrl.analysis.coverage.occupancy_grid`,
    ``floor(sqrt(N/5))`` bins per axis by default) on a log colour scale; empty bins are white.

    The title gives the coverage, the percent of non-empty bins (Table 2 of the PPS paper).
    """
    from matplotlib.colors import LogNorm

    fig, ax = _axes(ax, (7, 4))
    grid = occupancy_grid(states, limits.state_low, limits.state_high, bins)
    shown = np.ma.masked_equal(grid.T, 0)  # rows = velocity bins
    im = ax.imshow(shown, origin="lower", extent=_extent(limits), aspect="auto", cmap=cmap,
                   norm=LogNorm(vmin=1, vmax=max(2, int(grid.max()))), interpolation="nearest")
    fig.colorbar(im, ax=ax, label="samples per bin")
    cov = 100.0 * np.count_nonzero(grid) / grid.size
    ax.set_title(title or f"occupancy, {grid.shape[0]}x{grid.shape[1]} bins, coverage {cov:.1f}%", fontsize=10)
    ax.set_xlabel("position x")
    ax.set_ylabel("velocity xdot")
    return _finish(fig, save)
