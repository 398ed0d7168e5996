"""Metrics and plots of the path-following experiments (Figs. 3-5 of the path-following paper).

- :class:`EpochRewardRecorder`, an SB3 callback: the average reward per episode over training
  epochs (Fig. 3). An *epoch* is a fixed number ``steps_per_epoch`` of env steps, as in
  Spinning Up (which the authors used). For every episode that ends during an epoch it keeps
  the episode's reward per step (its return divided by its length, whose maximum is Eq. 9's
  per-step peak ``10 + pi``) and its return; the epoch's value is the mean over those episodes.
- :func:`run_episode`, :func:`evaluate`, :func:`summarize`: completion rate, mean and maximum
  cross-track error, time to finish, for any object with SB3's ``predict`` (a trained model, or
  a classical tracker from :mod:`pathrl.control`), on the same seeds and paths.
- :func:`plot_reward_curves`, :func:`plot_trajectories`: the figures, also saved as PNG.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from pathrl._checks import check_int
from pathrl.envs._path_env import extra_reward
from pathrl.envs.rewards import ALPHA

#: Eq. 9's largest reward per step: ``alpha + pi`` (facing a target closer than 1/sqrt(alpha)).
PEAK_REWARD = ALPHA + np.pi


def on_path_ceiling(lookahead: float, alpha: float = ALPHA) -> float:
    """The largest reward per step of Eq. 9 while the robot is on a straight path.

    The target is ``lookahead`` ahead, so ``d_goal >= lookahead`` and the peak is
    ``pi + min(1 / lookahead^2, alpha)``: ``10 + pi`` only when ``lookahead <= 1/sqrt(alpha)``.
    """
    return float(np.pi + min(1.0 / lookahead**2, alpha))


EPISODE_KEYS = ("reward_per_step", "ret", "completion", "finished", "left_field", "spin_fraction", "turns",
                "wall_fraction", "eq9_reward_per_step")

#: The spinning metric (the circling that Eq. 9's rotation term is for, Section II.A): a step
#: "spins" when ``|omega| > SPIN_OMEGA`` rad/s while the robot moves less than ``SPIN_STEP`` m.
SPIN_OMEGA = 1.5
SPIN_STEP = 0.05


def spinning(omega, step_length, spin_omega: float = SPIN_OMEGA, spin_step: float = SPIN_STEP) -> dict:
    """The spinning metric of one episode, from its per-step rotational velocities ``omega``
    [rad/s] and distances moved ``step_length`` [m] (same length).

    ``spin_fraction``: the fraction of steps with ``|omega| > spin_omega`` while moving less
    than ``spin_step``; ``turns``: the net number of full turns, ``|sum omega dt| / 2 pi`` with
    ``dt`` = 0.1 s, i.e. how far the heading wound up (a closed path followed once gives 1,
    circling in place gives many). NaN for an empty episode.
    """
    w = np.asarray(omega, dtype=np.float64).ravel()
    d = np.asarray(step_length, dtype=np.float64).ravel()
    if w.shape != d.shape:
        raise ValueError(f"omega and step_length must have the same length, got {w.size} and {d.size}")
    if w.size == 0:
        return dict(spin_fraction=np.nan, turns=np.nan)
    spin = (np.abs(w) > spin_omega) & (d < spin_step)
    return dict(spin_fraction=float(spin.mean()), turns=float(abs(w.sum() * 0.1) / (2 * np.pi)))


def trajectory_spinning(trajectory, dt: float = 0.1, **kw) -> dict:
    """:func:`spinning` of a trajectory ``(T + 1, 3)`` of poses: omega from the wrapped heading
    changes over ``dt``, step lengths from the positions."""
    traj = np.asarray(trajectory, dtype=np.float64)
    dth = (np.diff(traj[:, 2]) + np.pi) % (2 * np.pi) - np.pi
    step = np.hypot(*np.diff(traj[:, :2], axis=0).T)
    out = spinning(dth / dt, step, **kw)
    if np.isfinite(out["turns"]):
        out["turns"] = float(abs(dth.sum()) / (2 * np.pi))
    return out


def upcoming_curvature(path, s, window: float = 1.0) -> np.ndarray:
    """The curvature of ``path`` just ahead of arc lengths ``s``: the total absolute turning
    angle of its vertices in ``(s, s + window]`` divided by ``window`` [rad/m]. A polyline's
    curvature sits at its vertices; this spreads each over the window before it, so a robot that
    "slows down before a sharp turn" (Section V of the path-following paper) has a negative
    speed-curvature correlation."""
    pts = np.asarray(path.points, dtype=np.float64)
    t = np.diff(pts, axis=0)
    h = np.arctan2(t[:, 1], t[:, 0])
    turn = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)  # at vertices 1..N-2
    at = np.cumsum(np.hypot(t[:, 0], t[:, 1]))[:-1]  # their arc lengths
    s = np.asarray(s, dtype=np.float64)[..., None]
    inside = (at > s) & (at <= s + window)
    return (inside * turn).sum(axis=-1) / window


def replay_speed_curvature(trajectory, path_points, lookahead: float, dt: float = 0.1,
                           goal_tolerance: float = 0.3, window: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Speeds and :func:`upcoming_curvature` at each step of a stored ``UnicyclePath-v0``
    trajectory ``(T + 1, 3)`` after it reached the path, replaying the env's progress with a
    :class:`~pathrl.envs.paths.PathTracker` (the same updates the env made), so committed
    evaluation trajectories can be measured without the policy. ``window`` defaults to
    ``lookahead``. Speeds are the distances moved per step over ``dt``."""
    from pathrl.envs.paths import Path, PathTracker

    traj = np.asarray(trajectory, dtype=np.float64)
    path = Path(path_points)
    tracker = PathTracker(path, lookahead, goal_tolerance)
    progress = []
    for x, y in traj[:, :2]:
        tracker.update((x, y))
        progress.append(tracker.s if tracker.started else -np.inf)
    prog = np.asarray(progress)[:-1]
    speed = np.hypot(*np.diff(traj[:, :2], axis=0).T) / dt
    on = prog >= 0.0
    return speed[on], upcoming_curvature(path, prog[on], lookahead if window is None else window)


def speed_curvature_correlation(speed, curvature) -> float:
    """Pearson's correlation of speed with the upcoming curvature over the given steps; NaN when
    either is constant (a policy at one speed has no correlation to measure) or fewer than 3."""
    u = np.asarray(speed, dtype=np.float64).ravel()
    k = np.asarray(curvature, dtype=np.float64).ravel()
    if u.shape != k.shape:
        raise ValueError(f"speed and curvature must have the same length, got {u.size} and {k.size}")
    if u.size < 3 or np.ptp(u) < 1e-5 or np.ptp(k) < 1e-12:  # 1e-5 m/s: float32 noise on one speed
        return np.nan
    return float(np.corrcoef(u, k)[0, 1])


class EpochRewardRecorder(BaseCallback):
    """Per-episode records during training, grouped into epochs of ``steps_per_epoch`` env steps.

    ``episodes`` is a list of dicts (``end_step``, ``ret``, ``length``, ``reward_per_step``,
    ``completion``, ``finished``, ``left_field``, the spinning metric, ``wall_fraction`` and
    ``eq9_reward_per_step``, the reward per step of Eq. 9 alone: without the exit penalty and
    the progress term, :func:`~pathrl.envs._path_env.extra_reward`); :meth:`epochs` groups them.
    Works with PPO and the off-policy algorithms alike (it reads ``rewards``, ``dones`` and
    ``infos`` of every vectorised step).
    """

    def __init__(self, steps_per_epoch: int, verbose: int = 0):
        super().__init__(verbose)
        self.steps_per_epoch = check_int("steps_per_epoch", steps_per_epoch, low=1)
        self.episodes: list[dict] = []
        self._ret = self._len = None

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        if self._ret is None:
            self._ret, self._len = np.zeros(n), np.zeros(n, dtype=int)
            self._spin, self._wall, self._rot = np.zeros(n, dtype=int), np.zeros(n, dtype=int), np.zeros(n)
            self._pen = np.zeros(n)

    def _on_step(self) -> bool:
        rewards = np.asarray(self.locals["rewards"], dtype=np.float64)
        dones = np.asarray(self.locals["dones"], dtype=bool)
        infos = self.locals["infos"]
        self._ret += rewards
        self._len += 1
        for i, info in enumerate(infos):  # the spinning metric from the commanded velocities
            w, u = info.get("omega", 0.0), info.get("u", 0.0)
            self._rot[i] += w * 0.1
            self._spin[i] += abs(w) > SPIN_OMEGA and abs(u) * 0.1 < SPIN_STEP
            self._wall[i] += bool(info.get("at_wall", False))
            self._pen[i] += extra_reward(info)
        for i in np.flatnonzero(dones):
            info = infos[i]
            length = int(self._len[i])
            self.episodes.append(
                dict(
                    end_step=int(self.num_timesteps),
                    ret=float(self._ret[i]),
                    length=length,
                    reward_per_step=float(self._ret[i] / length),
                    completion=float(info.get("completion", np.nan)),
                    finished=bool(info.get("finished", False)),
                    left_field=bool(info.get("left_field", False)),
                    spin_fraction=float(self._spin[i] / length),
                    turns=float(abs(self._rot[i]) / (2 * np.pi)),
                    wall_fraction=float(self._wall[i] / length),
                    eq9_reward_per_step=float((self._ret[i] - self._pen[i]) / length),
                )
            )
            self._ret[i], self._len[i] = 0.0, 0
            self._spin[i], self._wall[i], self._rot[i], self._pen[i] = 0, 0, 0.0, 0.0
        return True

    def epochs(self, n_epochs: int | None = None) -> dict[str, np.ndarray]:
        """Per epoch: ``reward_per_step``, ``ret``, ``completion``, ``finished``, ``left_field`` (means over the
        episodes that ended in it; NaN if none did) and ``n_episodes``. ``n_epochs`` defaults to
        the epochs begun so far.

        Epoch ``e`` holds the episodes that ended at env steps ``(e spe, (e + 1) spe]``.
        """
        if n_epochs is None:  # every epoch begun so far
            n_epochs = -(-int(self.num_timesteps) // self.steps_per_epoch)
        out = {k: np.full(n_epochs, np.nan) for k in EPISODE_KEYS}
        out["n_episodes"] = np.zeros(n_epochs, dtype=int)
        idx = np.array([(ep["end_step"] - 1) // self.steps_per_epoch for ep in self.episodes], dtype=int)
        for e in range(n_epochs):
            eps = [ep for ep, i in zip(self.episodes, idx) if i == e]
            out["n_episodes"][e] = len(eps)
            for k in EPISODE_KEYS:
                if eps:
                    out[k][e] = float(np.mean([ep[k] for ep in eps]))
        return out


class EpochEvaluator(BaseCallback):
    """Deterministic episodes of the current policy at the end of every epoch.

    The training curve of :class:`EpochRewardRecorder` includes the exploration noise (PPO's
    Gaussian, DDPG's action noise); this one shows the policy itself. At the end of every epoch of
    ``steps_per_epoch`` env steps it runs :func:`run_episode` on ``env`` (a separate, unwrapped
    path-following env) for each of ``seeds``, the same seeds every epoch. ``path_of`` (a callable
    without arguments) gives the path sampler for the current phase, e.g. the fixed line during
    a curriculum's warm-up; put this callback before the curriculum in a ``CallbackList`` so the
    last warm-up epoch is evaluated on the warm-up path. ``records`` has one dict per epoch.
    """

    def __init__(self, steps_per_epoch: int, env, seeds, path_of=None, verbose: int = 0):
        super().__init__(verbose)
        self.steps_per_epoch = check_int("steps_per_epoch", steps_per_epoch, low=1)
        self.eval_env = env
        self.seeds = [int(s) for s in seeds]
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        self.path_of = path_of
        self.records: list[dict] = []
        self.cpu_seconds = 0.0  # CPU time spent evaluating, to keep it apart from training time
        self._next = self.steps_per_epoch

    def _on_step(self) -> bool:
        while self.num_timesteps >= self._next:
            self._next += self.steps_per_epoch
            if self.path_of is not None:
                self.eval_env.set_path_sampler(self.path_of())
            c0 = time.process_time()
            eps = evaluate(self.model, self.eval_env, self.seeds)
            self.cpu_seconds += time.process_time() - c0
            self.records.append({k: float(np.mean([ep[k] for ep in eps])) for k in EPISODE_KEYS})
        return True

    def epochs(self) -> dict[str, np.ndarray]:
        """Per epoch, the means over the evaluation episodes (``EPISODE_KEYS``)."""
        return {k: np.array([r[k] for r in self.records], dtype=np.float64) for k in EPISODE_KEYS}


# ---------------------------------------------------------------- evaluation


def run_episode(policy, env, seed: int, deterministic: bool = True, settle: float = 0.0,
                curvature_window: float | None = None) -> dict:
    """One episode of ``policy`` (anything with SB3's ``predict``) on a path-following env.

    ``env`` is a ``PathFollowingEnv`` (``UnicyclePath-v0`` or ``UnicyclePID-v0``, unwrapped); its
    path sampler and ``seed`` fix the path and the start pose, so every policy given the same
    seed meets the same path from the same pose. The cross-track error is the distance from the
    robot's position to the whole path (:meth:`Path.distance`): ``mean_cte_all`` over the whole
    episode, and ``mean_cte``/``max_cte`` once the robot has reached the path (progress started,
    within a lookahead of ``p(0)``) and covered ``settle`` metres of it (default 0: from
    reaching it on); NaN when it never does. ``wall_fraction`` counts the steps held at the
    field's edge (``on_leave="clamp"``), ``spin_fraction`` and ``turns`` are :func:`spinning`
    of the commanded velocities. ``speeds`` and ``curvature_ahead`` are the forward velocity and
    :func:`upcoming_curvature` (over ``curvature_window`` m, by default the env's lookahead: the
    stretch of path the robot's observation reaches) at each step after reaching the path.
    ``eq9_reward_per_step`` leaves out the reward beyond Eq. 9 (the exit penalty, the progress
    term: :func:`~pathrl.envs._path_env.extra_reward`). Measured: pure pursuit's correlation is
    -0.34 to -0.43 over 0.3 m (3 random polylines), -0.2 over 0.5 m, about 0 over 1 m: it slows
    at a turn, as far ahead as it sees.
    """
    if curvature_window is None:
        curvature_window = env.lookahead
    obs, _ = env.reset(seed=int(seed))
    rewards, progress = [], [env.tracker.s if env.tracker.started else -np.inf]
    omegas, speeds, walls, extra = [], [], 0, 0.0
    info = {"finished": False, "left_field": False, "completion": 0.0}
    while True:
        action, _ = policy.predict(obs, deterministic=deterministic)
        obs, r, terminated, truncated, info = env.step(action)
        rewards.append(r)
        omegas.append(info["omega"])
        speeds.append(info["u"])
        walls += bool(info.get("at_wall", False))
        extra += extra_reward(info)  # the reward beyond Eq. 9
        progress.append(env.tracker.s if env.tracker.started else -np.inf)
        if terminated or truncated:
            break
    n = len(rewards)
    traj = np.asarray(env.trajectory, dtype=np.float64)
    prog = np.asarray(progress)
    dist = env.path.distance(traj[:, :2])
    cte = dist[prog >= settle]
    speeds = np.asarray(speeds, dtype=np.float64)
    on = prog[:-1] >= 0.0  # steps taken after reaching the path
    spin = spinning(omegas, np.abs(speeds) * env.dt)
    return dict(
        seed=int(seed),
        ret=float(np.sum(rewards)),
        length=n,
        reward_per_step=float(np.mean(rewards)),
        eq9_reward_per_step=float((np.sum(rewards) - extra) / n),
        completion=float(info["completion"]),
        finished=bool(info["finished"]),
        left_field=bool(info["left_field"]),
        mean_cte=float(cte.mean()) if cte.size else np.nan,
        max_cte=float(cte.max()) if cte.size else np.nan,
        mean_cte_all=float(dist.mean()),
        time_to_finish=n * env.dt if info["finished"] else np.nan,
        wall_fraction=walls / n,
        **spin,
        speeds=speeds[on].astype(np.float32),
        curvature_ahead=upcoming_curvature(env.path, prog[:-1][on], curvature_window).astype(np.float32),
        trajectory=traj,
        path=env.path.points.copy(),
    )


def evaluate(policy, env, seeds, deterministic: bool = True, settle: float = 0.0) -> list[dict]:
    """:func:`run_episode` for every seed in ``seeds``."""
    return [run_episode(policy, env, s, deterministic, settle) for s in seeds]


#: A forward speed below this is at UnicyclePath's 0.2 m/s floor (float32 actions land just above it).
AT_SPEED_FLOOR = 0.21


def summarize(episodes: list[dict]) -> dict[str, float]:
    """The metrics over episodes.

    ``completion_rate``: the fraction of episodes that finished the path. ``completion``: the
    mean fraction of the path covered. ``mean_cte``: the mean over episodes of each one's mean
    cross-track error; ``max_cte``: the largest cross-track error of all episodes.
    ``time_to_finish``: the mean time in seconds of the finished episodes (NaN if none).
    ``n_cte``: the episodes whose ``mean_cte`` is defined (they reached the path); the others are
    counted there, never dropped silently. ``mean_cte_all``: over whole episodes, all of them.
    ``speed_curvature_r``: :func:`speed_curvature_correlation` over all steps after reaching the
    path; ``mean_speed`` and ``floor_fraction`` (steps below :data:`AT_SPEED_FLOOR`, i.e. at the
    0.2 m/s floor) over the same steps (NaN if no episode reached the path). ``reward_per_step``,
    ``left_field_rate``, ``spin_fraction``, ``turns`` as named.
    """
    if not episodes:
        raise ValueError("episodes must not be empty")

    def col(k):
        return np.array([ep[k] for ep in episodes], dtype=np.float64)

    def nanmean(x):
        return float(np.mean(x[~np.isnan(x)])) if np.any(~np.isnan(x)) else np.nan

    speeds = np.concatenate([ep["speeds"] for ep in episodes]) if "speeds" in episodes[0] else np.zeros(0)
    return dict(
        mean_speed=float(speeds.mean()) if speeds.size else np.nan,
        floor_fraction=float(np.mean(speeds < AT_SPEED_FLOOR)) if speeds.size else np.nan,
        n_episodes=len(episodes),
        completion_rate=float(col("finished").mean()),
        completion=float(col("completion").mean()),
        mean_cte=nanmean(col("mean_cte")),
        max_cte=float(np.nanmax(col("max_cte"))) if np.any(~np.isnan(col("max_cte"))) else np.nan,
        time_to_finish=nanmean(col("time_to_finish")),
        reward_per_step=float(col("reward_per_step").mean()),
        left_field_rate=float(col("left_field").mean()),
        n_cte=int(np.sum(~np.isnan(col("mean_cte")))),
        mean_cte_all=nanmean(col("mean_cte_all")) if "mean_cte_all" in episodes[0] else np.nan,
        spin_fraction=nanmean(col("spin_fraction")) if "spin_fraction" in episodes[0] else np.nan,
        turns=nanmean(col("turns")) if "turns" in episodes[0] else np.nan,
        speed_curvature_r=(
            speed_curvature_correlation(np.concatenate([ep["speeds"] for ep in episodes]),
                                        np.concatenate([ep["curvature_ahead"] for ep in episodes]))
            if "speeds" in episodes[0] else np.nan
        ),
    )


# ---------------------------------------------------------------- plots


def _labelled_hline(ax, y: float, text: str, color: str, ls: str) -> None:
    """A horizontal reference line at ``y`` with its label just below it at the left edge."""
    ax.axhline(y, color=color, ls=ls, lw=1)
    ax.annotate(text, (0.01, y), xycoords=("axes fraction", "data"), xytext=(2, -12),
                textcoords="offset points", fontsize=8, color=color)


def plot_reward_curves(
    curves: dict,
    warmup_epochs: int | None = None,
    lookahead: float | None = None,
    ax=None,
    path=None,
    title="Average reward per step of the episodes in each epoch",
    x_per_epoch: dict | None = None,
    xlabel: str = "epoch",
):
    """Fig. 3: mean (line) and min-max over seeds (band) of each curve, with the 10 + pi peak.

    ``curves`` maps a label to an array ``(n_seeds, n_epochs)``. ``warmup_epochs`` draws the end
    of the curriculum's warm-up; ``lookahead`` draws :func:`on_path_ceiling`. ``x_per_epoch``
    maps labels to the x-axis length of one epoch (e.g. CPU minutes, with ``xlabel``), so
    curves of different costs share one axis; the warm-up line is drawn only in epochs. Saved as
    ``path`` (PNG) if given. Returns the figure.
    """
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2)) if ax is None else (ax.figure, ax)
    for label, c in curves.items():
        c = np.atleast_2d(np.asarray(c, dtype=np.float64))
        x = np.arange(1, c.shape[1] + 1) * (1.0 if x_per_epoch is None else x_per_epoch[label])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # epochs without an episode stay NaN
            mean, lo, hi = np.nanmean(c, axis=0), np.nanmin(c, axis=0), np.nanmax(c, axis=0)
        (line,) = ax.plot(x, mean, marker=".", ms=3, label=f"{label} ({c.shape[0]} seeds)")
        if c.shape[0] > 1:
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15)
    _labelled_hline(ax, PEAK_REWARD, r"peak $10+\pi$", color="k", ls="--")
    if lookahead is not None:
        ceil = on_path_ceiling(lookahead)
        if abs(ceil - PEAK_REWARD) > 1e-9:
            _labelled_hline(ax, ceil, f"on-path ceiling, lookahead {lookahead:g}", color="gray", ls=":")
    if warmup_epochs and x_per_epoch is None:
        ax.axvline(warmup_epochs + 0.5, color="gray", lw=1)
        ax.annotate(
            "end of warm-up",
            (warmup_epochs + 0.5, ax.get_ylim()[0]),
            xytext=(3, 3),
            textcoords="offset points",
            fontsize=8,
            color="gray",
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("average reward per step of an episode")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def plot_trajectories(runs: dict, field=(-5.0, 5.0), path=None, title=None, ncols: int = 5):
    """Figs. 4-5: each label's trajectories (a list of ``(trajectory, path_points)``) in one panel,
    ``ncols`` panels a row.

    Saved as ``path`` (PNG) if given. Returns the figure.
    """
    import matplotlib.pyplot as plt

    n = len(runs)
    if n == 0:
        raise ValueError("runs must not be empty")
    ncols = min(check_int("ncols", ncols, low=1), n)
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 3.4 * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax, (label, items) in zip(axes.ravel(), runs.items()):
        for k, (traj, pts) in enumerate(items):
            traj, pts = np.asarray(traj), np.asarray(pts)
            (pl,) = ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=2.5, zorder=1)
            ax.plot(traj[:, 0], traj[:, 1], lw=1, zorder=2, color=f"C{k}")
            ax.plot(*traj[0, :2], "o", ms=3, color=f"C{k}")
            ax.plot(*pts[0], "k>", ms=4)
        ax.set_xlim(*field)
        ax.set_ylim(*field)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=8)
        ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


# ---------------------------------------------------------------- intervals over runs


def _finite_split(values) -> tuple[np.ndarray, int]:
    v = np.asarray(values, dtype=np.float64).ravel()
    ok = np.isfinite(v)
    return v[ok], int((~ok).sum())


#: The fewest runs a side for which :func:`mean_interval` and :func:`difference_interval` give an
#: interval of a mean: a bootstrap of one run has no spread.
MIN_RUNS_FOR_MEAN_INTERVAL = 2


def mean_interval(values, level: float = 0.95, n_resamples: int = 10_000, seed: int = 0) -> dict:
    """The mean over runs with a percentile bootstrap interval, counting every run.

    Returns ``mean``, ``lo``, ``hi``, ``n`` (all runs) and ``n_undefined`` (runs whose value is
    NaN, e.g. no cross-track error because the robot never reached the path). The mean and the
    interval are over the defined runs, and :func:`format_interval` always says how many were
    not; with one defined run there is no interval (NaN bounds), with none the mean is NaN.
    """
    v, n_bad = _finite_split(values)
    out = dict(mean=np.nan, lo=np.nan, hi=np.nan, n=int(v.size + n_bad), n_undefined=n_bad)
    if v.size:
        out["mean"] = float(v.mean())
    if v.size >= MIN_RUNS_FOR_MEAN_INTERVAL:
        rng = np.random.default_rng(seed)
        boot = v[rng.integers(0, v.size, (n_resamples, v.size))].mean(axis=1)
        out["lo"], out["hi"] = (float(q) for q in np.quantile(boot, [(1 - level) / 2, (1 + level) / 2]))
    return out


def difference_interval(a, b, level: float = 0.95, n_resamples: int = 10_000, seed: int = 0) -> dict:
    """``mean(a) - mean(b)`` over runs with a percentile bootstrap interval (each group resampled
    independently, seeded), in the form of :func:`mean_interval`; ``n`` is ``len(a) + len(b)``.
    The difference "holds" when the interval excludes 0 (:func:`holds`)."""
    va, bad_a = _finite_split(a)
    vb, bad_b = _finite_split(b)
    out = dict(mean=np.nan, lo=np.nan, hi=np.nan, n=int(va.size + vb.size + bad_a + bad_b),
               n_undefined=bad_a + bad_b)
    if va.size and vb.size:
        out["mean"] = float(va.mean() - vb.mean())
    if min(va.size, vb.size) >= MIN_RUNS_FOR_MEAN_INTERVAL:
        rng = np.random.default_rng(seed)
        boot = (va[rng.integers(0, va.size, (n_resamples, va.size))].mean(axis=1)
                - vb[rng.integers(0, vb.size, (n_resamples, vb.size))].mean(axis=1))
        out["lo"], out["hi"] = (float(q) for q in np.quantile(boot, [(1 - level) / 2, (1 + level) / 2]))
    return out


def holds(interval: dict) -> bool:
    """True when the interval is defined and excludes 0."""
    return bool(np.isfinite(interval["lo"]) and (interval["lo"] > 0 or interval["hi"] < 0))


def format_interval(iv: dict, fmt: str = "{:.2f}") -> str:
    """``"m [lo, hi] (n=N)"``, with ``"; k undefined"`` when some runs had no value, and ``"-"``
    for the mean when none had one."""
    if not np.isfinite(iv["mean"]):
        body = "undefined"
    elif np.isfinite(iv["lo"]):
        body = f"{fmt.format(iv['mean'])} [{fmt.format(iv['lo'])}, {fmt.format(iv['hi'])}]"
    else:
        body = fmt.format(iv["mean"])
    extra = f"; {iv['n_undefined']} undefined" if iv["n_undefined"] else ""
    return f"{body} (n={iv['n']}{extra})"
