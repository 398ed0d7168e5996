"""Reproduce and extend the path-following paper's experiments (Section IV, Figs. 3-5).

``pathrl reproduce path-following [--quick]`` calls :func:`reproduce`. Every (configuration,
seed) is one job of :mod:`pathrl.experiments.runner` (resumable, parallel processes); the
classical trackers are one job per env. It writes to ``results/path_following/``:

- ``reward_curves.png``: the average reward per step of the episodes of each epoch (Fig. 3),
  mean and min-max band over seeds, with the ``10 + pi`` peak and the end of the warm-up;
- ``trajectories_random.png``, ``trajectories_star.png``: evaluation episodes (Figs. 4, 5);
- ``metrics.md`` and ``metrics.csv``: completion rate, mean and max cross-track error, time to
  finish and reward per step on random polylines and on the star path, for every RL
  configuration (mean +- std over seeds) and the classical trackers, with the star path's RL and
  classical rows in one table;
- ``README.md``: the command, its wall time, the budget and the per-job times;
- one ``<job>.json`` / ``<job>.npz`` per job (the runner's files, which make reruns resume).

Configurations (:data:`CONFIGS`): PPO and DDPG (the ``"path_following"`` preset of
:func:`pathrl.rl.agents.make_agent`: 64x64 ReLU MLPs with a tanh output, Section IV.A) on
``UnicyclePath-v0`` and ``UnicyclePID-v0``, each with the curriculum (fixed line for 15 epochs,
then random polylines; :class:`pathrl.rl.curriculum.PathCurriculum`) and without (random
polylines throughout). Evaluation is deterministic, on the same seeds for every method: the
same random polylines and start poses, and the star path from the same start poses.
"""

from __future__ import annotations

import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import QUICK_ENV_VAR, budget
from pathrl.experiments.runner import Job, load_result, run_jobs

ENV_IDS = {"path": "pathrl/UnicyclePath-v0", "pid": "pathrl/UnicyclePID-v0"}

#: Env settings of every run (training, evaluation, classical trackers).
#: ``lookahead=0.3``: Eq. 9 pays ``min(1/d^2, alpha)`` with ``alpha = 10``, and on the path the
#: target is one lookahead ahead, so the per-step peak ``10 + pi`` of Fig. 3 can be reached while
#: following only if ``lookahead <= 1/sqrt(10) = 0.316``. The env's default 0.5 caps the on-path
#: reward at ``pi + 4 = 7.14`` (see :func:`pathrl.analysis.path_metrics.on_path_ceiling`).
ENV_KWARGS = dict(lookahead=0.3)

#: Evaluation episodes get more time than training ones (400 steps), so that the completion rate
#: measures tracking and the time to finish measures speed. Eq. 9 pays for every step near the
#: target and nothing for progress, so the learned policies drive slowly (DDPG near the 0.2 m/s
#: floor): at 0.2 m/s the star path (about 21.5 m) takes 1075 steps, plus the drive to it.
EVAL_MAX_STEPS = 2000

#: ``(algo, env key, curriculum)``: every configuration trained, in table order.
CONFIGS = [
    ("ppo", "path", True),
    ("ppo", "path", False),
    ("ddpg", "path", True),
    ("ddpg", "path", False),
    ("ppo", "pid", True),
    ("ppo", "pid", False),
    ("ddpg", "pid", True),
    ("ddpg", "pid", False),
]

WARMUP_EPOCHS = 15  # Fig. 3: "We use the first n = 15 epochs for the warm-up"
EVAL_RANDOM_SEED0 = 10_000  # evaluation seeds, disjoint from training seeds and the PID tuning
EVAL_STAR_SEED0 = 20_000
N_TRAJ_PLOTTED = 3  # evaluation episodes per method in the trajectory plots


def settings() -> dict:
    """The budget, through :func:`pathrl.config.budget` (quick mode shrinks it).

    Full budget: epochs of 1000 env steps, 15 warm-up epochs and 40 in all (4e4 steps per run).
    Why: the paper's Spinning Up default is 4000 steps per epoch, but SB3's DDPG with 64x64 nets
    costs about 3.5 ms per step on this machine's single thread, so 8 configurations x 3 seeds of
    1.6e5 steps would take over 5 CPU-hours. At 4e4 steps, a DDPG run takes about 2.5 minutes
    and a PPO run about 25 s, and the whole reproduction about 40 CPU-minutes. PPO's rollout is
    SB3's default ``n_steps = 2048``, so PPO updates about 7 times during the warm-up.
    Quick mode: epochs of 100 steps (2500 steps per run), one seed, a few evaluation episodes.
    """
    return dict(
        steps_per_epoch=budget(1000, 100),
        epochs=budget(40, 25),
        warmup_epochs=WARMUP_EPOCHS,
        seeds=budget(3, 1),
        n_eval_random=budget(20, 3),
        n_eval_star=budget(10, 2),
    )


def config_name(algo: str, env_key: str, curriculum: bool) -> str:
    return f"{algo}-{env_key}-{'curriculum' if curriculum else 'random'}"


def config_label(algo: str, env_key: str, curriculum: bool) -> str:
    env = "UnicyclePath" if env_key == "path" else "UnicyclePID"
    return f"{algo.upper()} {env}, {'curriculum' if curriculum else 'no curriculum'}"


def _make_env(env_key: str, path, env_kwargs: dict):
    """``gym.make`` of the env; ``max_episode_steps`` goes to the env itself, not to a TimeLimit."""
    import gymnasium as gym

    import pathrl  # noqa: F401  (registers the envs)

    kwargs = dict(env_kwargs)
    max_steps = kwargs.pop("max_episode_steps", None)
    env = gym.make(ENV_IDS[env_key], path=path, **kwargs)
    if max_steps is not None:
        env.unwrapped.max_episode_steps = check_int("max_episode_steps", max_steps, low=1)
    return env


def _eval_seeds(n_random: int, n_star: int) -> dict[str, list[int]]:
    return {
        "random": list(range(EVAL_RANDOM_SEED0, EVAL_RANDOM_SEED0 + n_random)),
        "star": list(range(EVAL_STAR_SEED0, EVAL_STAR_SEED0 + n_star)),
    }


def evaluate_policy(policy, env_key: str, env_kwargs: dict, n_eval_random: int, n_eval_star: int) -> dict:
    """Metrics (json) and per-episode arrays, trajectories included, on random and star paths."""
    from pathrl.analysis.path_metrics import evaluate, summarize

    out = {}
    for kind, seeds in _eval_seeds(n_eval_random, n_eval_star).items():
        env = _make_env(env_key, kind, dict(env_kwargs, max_episode_steps=EVAL_MAX_STEPS)).unwrapped
        eps = evaluate(policy, env, seeds)
        out[f"metrics_{kind}"] = summarize(eps)
        for k in (
            "reward_per_step",
            "completion",
            "finished",
            "mean_cte",
            "max_cte",
            "time_to_finish",
            "length",
        ):
            out[f"eval_{kind}_{k}"] = np.array([ep[k] for ep in eps], dtype=np.float64)
        for i, ep in enumerate(eps[:N_TRAJ_PLOTTED]):
            out[f"traj_{kind}_{i}"] = ep["trajectory"]
            out[f"pathpts_{kind}_{i}"] = ep["path"]
    return out


def train_run(
    algo: str,
    env_key: str,
    curriculum: bool,
    seed: int,
    steps_per_epoch: int,
    epochs: int,
    warmup_epochs: int = WARMUP_EPOCHS,
    n_eval_random: int = 20,
    n_eval_star: int = 10,
    env_kwargs: dict | None = None,
    agent_kwargs: dict | None = None,
    progress: bool = False,
) -> dict:
    """Train one agent, record Fig. 3's curve, evaluate it; a job of the runner.

    With ``curriculum`` the env starts on the fixed line and :class:`PathCurriculum` switches it
    to random polylines after ``warmup_epochs``; without, it trains on random polylines.
    """
    from stable_baselines3.common.callbacks import CallbackList

    from pathrl.analysis.path_metrics import EpochRewardRecorder
    from pathrl.rl.agents import make_agent
    from pathrl.rl.curriculum import PathCurriculum

    env_kwargs = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    steps_per_epoch = check_int("steps_per_epoch", steps_per_epoch, low=1)
    epochs = check_int("epochs", epochs, low=1)
    env = _make_env(env_key, "line" if curriculum else "random", env_kwargs)
    model = make_agent(algo, env, preset="path_following", seed=seed, **(agent_kwargs or {}))
    recorder = EpochRewardRecorder(steps_per_epoch)
    curr = PathCurriculum(steps_per_epoch, warmup_epochs if curriculum else 0)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps_per_epoch * epochs, callback=CallbackList([curr, recorder]), progress_bar=progress)
    train_seconds, train_cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    curve = recorder.epochs(epochs)
    t1 = time.perf_counter()
    result = evaluate_policy(model, env_key, env_kwargs, n_eval_random, n_eval_star)
    result.update({f"epoch_{k}": np.asarray(v, dtype=np.float64) for k, v in curve.items()})
    result.update(
        algo=algo,
        env=env_key,
        curriculum=bool(curriculum),
        seed=int(seed),
        switch_step=curr.switch_step,
        train_steps=steps_per_epoch * epochs,
        train_seconds=train_seconds,
        train_cpu_seconds=train_cpu_seconds,
        ms_per_step=1e3 * train_cpu_seconds / (steps_per_epoch * epochs),
        eval_seconds=time.perf_counter() - t1,
    )
    return result


def classical_run(
    env_key: str, n_eval_random: int = 20, n_eval_star: int = 10, env_kwargs: dict | None = None
):
    """The classical tracker of an env on the evaluation paths: pure pursuit on ``UnicyclePath-v0``,
    fixed PID gains on ``UnicyclePID-v0``; a job of the runner."""
    from pathrl.control.pid import FixedGains
    from pathrl.control.pursuit import PurePursuit

    env_kwargs = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    env = _make_env(env_key, "random", env_kwargs)
    policy = PurePursuit.from_env(env) if env_key == "path" else FixedGains.from_env(env)
    t0 = time.perf_counter()
    result = evaluate_policy(policy, env_key, env_kwargs, n_eval_random, n_eval_star)
    result.update(env=env_key, tracker=type(policy).__name__, eval_seconds=time.perf_counter() - t0)
    return result


CLASSICAL_LABELS = {"path": "pure pursuit (UnicyclePath)", "pid": "fixed PID gains (UnicyclePID)"}


def make_jobs(seeds: int, s: dict, configs=CONFIGS) -> list[Job]:
    """The runner's jobs: every configuration x seed, and one classical job per env."""
    here = "pathrl.experiments.path_following"
    tag = f"{s['epochs']}x{s['steps_per_epoch']}"  # another budget is another job, never a stale result
    etag = f"ev{s['n_eval_random']}x{s['n_eval_star']}"
    jobs = []
    for algo, env_key, curriculum in configs:
        for seed in range(seeds):
            kwargs = dict(
                algo=algo,
                env_key=env_key,
                curriculum=curriculum,
                seed=seed,
                steps_per_epoch=s["steps_per_epoch"],
                epochs=s["epochs"],
                warmup_epochs=s["warmup_epochs"],
                n_eval_random=s["n_eval_random"],
                n_eval_star=s["n_eval_star"],
                env_kwargs=ENV_KWARGS,
            )
            name = f"{config_name(algo, env_key, curriculum)}-s{seed}-{tag}"
            jobs.append(Job(name, f"{here}:train_run", kwargs))
    for env_key in sorted({c[1] for c in configs}):
        kwargs = dict(env_key=env_key, n_eval_random=s["n_eval_random"], n_eval_star=s["n_eval_star"])
        jobs.append(
            Job(f"classical-{env_key}-{etag}", f"{here}:classical_run", dict(kwargs, env_kwargs=ENV_KWARGS))
        )
    return jobs


# ---------------------------------------------------------------- aggregation

METRIC_COLUMNS = [
    ("completion_rate", "completion rate", "{:.2f}"),
    ("completion", "path covered", "{:.2f}"),
    ("mean_cte", "mean CTE [m]", "{:.3f}"),
    ("max_cte", "max CTE [m]", "{:.3f}"),
    ("time_to_finish", "time to finish [s]", "{:.1f}"),
    ("reward_per_step", "reward/step", "{:.2f}"),
]


def metrics_rows(results: dict, configs=CONFIGS) -> list[dict]:
    """One row per (method, path kind): mean and std over seeds of each metric."""
    rows = []
    groups = [(config_label(*c), [r for r in results.values() if _is_config(r, c)]) for c in configs]
    groups += [
        (CLASSICAL_LABELS[k], [r for r in results.values() if r.get("tracker") and r["env"] == k])
        for k in sorted({c[1] for c in configs})
    ]
    for kind in ("random", "star"):
        for label, runs in groups:
            if not runs:
                continue
            row = dict(method=label, paths=kind, n_seeds=len(runs))
            for key, _, _ in METRIC_COLUMNS:
                vals = np.array([r[f"metrics_{kind}"][key] for r in runs], dtype=np.float64)
                ok = vals[~np.isnan(vals)]
                row[key] = float(ok.mean()) if ok.size else np.nan
                row[f"{key}_std"] = float(ok.std()) if ok.size > 1 else np.nan
            rows.append(row)
    return rows


def _is_config(r: dict, c) -> bool:
    return not r.get("tracker") and (r["algo"], r["env"], r["curriculum"]) == tuple(c)


def _fmt(row, key, fmt) -> str:
    v, sd = row[key], row.get(f"{key}_std", np.nan)
    if np.isnan(v):
        return "-"
    return fmt.format(v) + ("" if np.isnan(sd) else " ± " + fmt.format(sd))


def markdown_table(rows: list[dict]) -> str:
    head = ["method", "seeds"] + [c[1] for c in METRIC_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["method"], str(row["n_seeds"])] + [_fmt(row, k, f) for k, _, f in METRIC_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_tables(rows: list[dict], out: Path) -> str:
    """``metrics.csv`` (all rows) and the markdown text of the two tables (random, star)."""
    import pandas as pd

    pd.DataFrame(rows).to_csv(out / "metrics.csv", index=False, float_format="%.4f")
    parts = []
    for kind, title in (
        ("random", "Random polylines (Fig. 4)"),
        ("star", "Star path (Fig. 5), RL and classical"),
    ):
        parts.append(f"### {title}\n\n" + markdown_table([r for r in rows if r["paths"] == kind]))
    text = "\n\n".join(parts) + "\n"
    (out / "metrics.md").write_text(text)
    return text


def plot_results(results: dict, out: Path, s: dict, configs=CONFIGS) -> None:
    """``reward_curves.png``, ``trajectories_random.png``, ``trajectories_star.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pathrl.analysis.path_metrics import plot_reward_curves, plot_trajectories

    env_keys = sorted({c[1] for c in configs}, reverse=True)  # "path" first
    fig, axes = plt.subplots(1, len(env_keys), figsize=(7 * len(env_keys), 4.4), squeeze=False)
    for ax, env_key in zip(axes[0], env_keys):
        curves = {}
        for c in configs:
            runs = [r for r in results.values() if c[1] == env_key and _is_config(r, c)]
            if runs:
                curves[config_label(*c)] = np.stack([r["epoch_reward_per_step"] for r in runs])
        env = "UnicyclePath-v0" if env_key == "path" else "UnicyclePID-v0"
        plot_reward_curves(
            curves, s["warmup_epochs"], ENV_KWARGS.get("lookahead"), ax=ax, title=f"{env} (Fig. 3)"
        )
    fig.tight_layout()
    fig.savefig(out / "reward_curves.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    for kind in ("random", "star"):
        runs = {}
        groups = [(config_label(*c), [r for r in results.values() if _is_config(r, c)]) for c in configs]
        groups += [(CLASSICAL_LABELS[r["env"]], [r]) for r in results.values() if r.get("tracker")]
        for label, rs in groups:
            rs = [r for r in rs if f"traj_{kind}_0" in r]
            if rs:
                r = min(rs, key=lambda r: r.get("seed", 0))
                items = [
                    (r[f"traj_{kind}_{i}"], r[f"pathpts_{kind}_{i}"])
                    for i in range(N_TRAJ_PLOTTED)
                    if f"traj_{kind}_{i}" in r
                ]
                runs[label + ("" if r.get("tracker") else f", seed {r['seed']}")] = items
        what = "random polylines" if kind == "random" else "the star path"
        fig = plot_trajectories(
            runs, title=f"Evaluation episodes on {what} (start: dot; path start: triangle)"
        )
        fig.savefig(out / f"trajectories_{kind}.png", dpi=110, bbox_inches="tight")
        plt.close(fig)


def write_readme(results: dict, out: Path, s: dict, command: str, wall: float, tables: str) -> None:
    times = [r for r in results.values() if not r.get("tracker")]
    lines = [
        "# Path following: reproduction of the path-following paper (Figs. 3-5)",
        "",
        f"Command: `{command}`",
        f"Wall time of this invocation: {wall:.0f} s (finished jobs are skipped on a rerun).",
        "",
        f"Budget: {s['epochs']} epochs of {s['steps_per_epoch']} env steps per run, the first "
        f"{s['warmup_epochs']} on the fixed line with the curriculum; {s['seeds']} seeds per configuration; "
        f"evaluation on {s['n_eval_random']} random polylines and {s['n_eval_star']} star-path episodes "
        f"(deterministic policies, the same seeds for every method). Env settings: `{ENV_KWARGS}`.",
        "",
        "Per-job training time (CPU seconds, one thread):",
        "",
        "| configuration | seeds | train s (mean) | ms/step |",
        "|---|---|---|---|",
    ]
    for c in CONFIGS:
        rs = [r for r in times if _is_config(r, c)]
        if rs:
            lines.append(
                f"| {config_label(*c)} | {len(rs)} | {np.mean([r['train_seconds'] for r in rs]):.0f} | "
                f"{np.mean([r['ms_per_step'] for r in rs]):.2f} |"
            )
    lines += [
        "",
        tables,
        "",
        "Figures: `reward_curves.png`, `trajectories_random.png`, `trajectories_star.png`.",
    ]
    (out / "README.md").write_text("\n".join(lines) + "\n")


def reproduce(seeds=None, steps=None, jobs=1, quick=None, out=None, configs=CONFIGS) -> dict:
    """Run (or resume) every job and write the tables, figures and README.

    ``seeds``: runs per configuration (default 3, 1 in quick mode). ``steps``: env steps per run
    (rounded down to whole epochs; default 40 epochs). ``quick=True`` sets quick mode
    (``PATHRL_QUICK=1``) for this process. ``out``: default ``results/path_following``.
    """
    t0 = time.perf_counter()
    previous = os.environ.get(QUICK_ENV_VAR)
    if quick:
        os.environ[QUICK_ENV_VAR] = "1"
    try:
        s = settings()
    finally:
        if previous is None:
            os.environ.pop(QUICK_ENV_VAR, None)
        else:
            os.environ[QUICK_ENV_VAR] = previous
    if seeds is not None:
        s["seeds"] = check_int("seeds", seeds, low=1)
    if steps is not None:
        s["epochs"] = check_int("steps", steps, low=s["steps_per_epoch"]) // s["steps_per_epoch"]
    out = Path("results/path_following" if out is None else out)
    job_list = make_jobs(s["seeds"], s, configs)
    results = run_jobs(job_list, out, n_jobs=jobs or 1, desc="path-following jobs")
    rows = metrics_rows(results, configs)
    tables = write_tables(rows, out)
    plot_results(results, out, s, configs)
    if os.path.basename(sys.argv[0]) == "pathrl":
        command = "pathrl " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    else:
        command = f"pathrl.experiments.path_following.reproduce(seeds={seeds}, steps={steps}, jobs={jobs}, quick={quick}, out={str(out)!r})"
    write_readme(results, out, s, command, time.perf_counter() - t0, tables)
    print(tables)
    return results


__all__ = ["reproduce", "train_run", "classical_run", "settings", "CONFIGS", "ENV_KWARGS", "load_result"]
