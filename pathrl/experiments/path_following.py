"""Reproduce and extend the path-following paper's experiments (Section IV, Figs. 3-5).

``pathrl reproduce path-following [--quick]`` calls :func:`reproduce`. Every (configuration,
seed) is one job of :mod:`pathrl.experiments.runner` (resumable, parallel processes); each
classical tracker is one job. It writes to ``results/path_following/``:

- ``reward_curves.png``: the average reward per step of the episodes of each epoch (Fig. 3),
  mean and min-max band over seeds, with the ``10 + pi`` peak and the end of the warm-up; the
  top row is the training episodes (with exploration noise, as the paper's curve), the bottom
  row the deterministic policy evaluated at the end of every epoch;
- ``reward_curves_long.png``: PPO given DDPG's CPU time (5x the env steps) beside DDPG;
- ``trajectories_random.png``, ``trajectories_star.png``: evaluation episodes (Figs. 4, 5);
- ``metrics.md`` and ``metrics.csv``: completion rate, path covered, mean and max cross-track
  error, time to finish and reward per step on random polylines and on the star path, for every
  RL configuration (mean +- std over seeds) and the classical trackers; the star path's RL and
  classical rows are one table;
- ``README.md``: the command, its wall time, the budget, the per-job times and backends and the
  curves in numbers;
- one ``<job>.json`` / ``<job>.npz`` per job (the runner's files, which make reruns resume).

Configurations (:data:`CONFIGS`): PPO and DDPG (the ``"path_following"`` preset of
:func:`pathrl.rl.agents.make_agent`: 64x64 ReLU MLPs with a tanh output, Section IV.A, SB3's
other defaults) on ``UnicyclePath-v0`` and ``UnicyclePID-v0``, with the curriculum (the fixed
line for 15 epochs, then random polylines; :class:`pathrl.rl.curriculum.PathCurriculum`) and
without it (random polylines throughout). Each run is on the default backend of its algorithm,
as in the exploration experiment (:func:`job_backend`, :data:`pathrl.rl.backends.FASTEST`: SB3 for
PPO and, since sbx's zero initial biases trap its DDPG, for DDPG too), and records its ``backend``.
Evaluation is deterministic and uses the same seeds
for every method: the same random polylines and start poses, and the star path from the same
start poses.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pathrl._checks import check_int
from pathrl.config import QUICK_ENV_VAR, budget, quick_mode
from pathrl.experiments.runner import Job, run_jobs
from pathrl.resources import results_dir
from pathrl.rl.backends import FUSED, backend_of
from pathrl.rl.callbacks import progress_callbacks

ENV_IDS = {"path": "pathrl/UnicyclePath-v0", "pid": "pathrl/UnicyclePID-v0"}
ENV_NAMES = {"path": "UnicyclePath", "pid": "UnicyclePID"}

#: Env settings of every run (training, evaluation, classical trackers).
#: ``lookahead=0.3``: Eq. 9 pays ``min(1/d^2, alpha)`` with ``alpha = 10``, and on the path the
#: target is one lookahead ahead, so the per-step peak ``10 + pi`` of Fig. 3 can be reached while
#: following only if ``lookahead <= 1/sqrt(10) = 0.316``. The env's default 0.5 caps the on-path
#: reward at ``pi + 4 = 7.14`` (see :func:`pathrl.analysis.path_metrics.on_path_ceiling`).
ENV_KWARGS = dict(lookahead=0.3)

#: Evaluation episodes get more time than training ones (400 steps), so that the completion rate
#: measures tracking and the time to finish measures speed. Eq. 9 pays for every step near the
#: target and nothing for progress, so the learned policies may drive slowly: at the 0.2 m/s
#: floor the star path (about 21.5 m) takes 1075 steps, plus the drive to it.
EVAL_MAX_STEPS = 2000

WARMUP_EPOCHS = 15  # Fig. 3: "We use the first n = 15 epochs for the warm-up"
EVAL_RANDOM_SEED0 = 10_000  # evaluation seeds, disjoint from training seeds and the PID tuning
EVAL_STAR_SEED0 = 20_000
EPOCH_EVAL_SEED0 = 30_000  # the deterministic episodes at the end of every epoch
N_TRAJ_PLOTTED = 3  # evaluation episodes per method in the trajectory plots


@dataclass(frozen=True)
class Config:
    """One training configuration: ``algo`` ("ppo"/"ddpg"), ``env`` ("path"/"pid"), with or
    without the curriculum, and ``scale`` times the budget's epochs."""

    algo: str
    env: str
    curriculum: bool
    scale: int = 1

    @property
    def name(self) -> str:
        x = f"-x{self.scale}" if self.scale != 1 else ""
        return f"{self.algo}-{self.env}-{'curriculum' if self.curriculum else 'random'}{x}"

    @property
    def label(self) -> str:
        x = f", {self.scale}x steps" if self.scale != 1 else ""
        cur = "curriculum" if self.curriculum else "no curriculum"
        return f"{self.algo.upper()} {ENV_NAMES[self.env]}, {cur}{x}"

    def matches(self, r: dict) -> bool:
        """Is ``r`` (a job's result) a run of this configuration?"""
        return not r.get("tracker") and (r["algo"], r["env"], r["curriculum"], r.get("scale", 1)) == (
            self.algo,
            self.env,
            self.curriculum,
            self.scale,
        )


#: Every configuration trained, in table order. DDPG on UnicyclePID without the curriculum is
#: left out to keep the full run near 40 CPU-minutes: on UnicyclePID the gains barely matter
#: (every fixed gain triple we tried finishes every random path), so the curriculum has nothing
#: to rescue there. PPO's runs are cheap, so PPO has all four. The ``scale=5`` PPO run has about
#: the CPU time of a DDPG run (measured: PPO 0.6 ms of CPU per step, DDPG 3.2 ms).
CONFIGS = [
    Config("ppo", "path", True),
    Config("ppo", "path", False),
    Config("ddpg", "path", True),
    Config("ddpg", "path", False),
    Config("ppo", "pid", True),
    Config("ppo", "pid", False),
    Config("ddpg", "pid", True),
    Config("ppo", "path", True, scale=5),
]


def settings() -> dict:
    """The budget, through :func:`pathrl.config.budget` (quick mode shrinks it).

    Full budget: epochs of 1000 env steps, 15 warm-up epochs and 40 in all (4e4 steps per run,
    2e5 for the ``scale=5`` PPO run), 3 seeds. Why: the paper's Spinning Up default is 4000
    steps per epoch, but SB3's DDPG with 64x64 nets costs 3.2 ms of CPU per step on this machine
    (one thread; PPO 0.6 ms), so 3 seeds of 1.6e5 steps for each DDPG configuration alone would
    take about 75 CPU-minutes. At 4e4 steps a DDPG run takes about 2.1 CPU-minutes and a PPO run
    25 s; the whole reproduction took 30 CPU-minutes of training (51 wall minutes on the shared
    machine). DDPG's curve has levelled off by then; PPO's has not, hence the longer PPO run.
    Quick mode: epochs of 50 steps (1000 steps per run), one seed, a few evaluation episodes,
    each epoch's evaluation episode cut at ``epoch_eval_steps=100`` steps (in full mode it is
    None: the env's own 400) and PPO's rollouts of ``ppo_n_steps=256`` steps (full mode: None, the
    preset's 2048). Quick mode only shows that the code runs, and its runs were mostly evaluation
    (20 epochs of one 400-step episode against 2000 training steps) and PPO rollouts past the
    budget (a 2048-step rollout for a 1000-step run).
    """
    return dict(
        steps_per_epoch=budget(1000, 50),
        epochs=budget(40, 20),
        warmup_epochs=WARMUP_EPOCHS,
        seeds=budget(3, 1),
        n_eval_random=budget(20, 3),
        n_eval_star=budget(10, 2),
        n_epoch_eval=budget(2, 1),
        epoch_eval_steps=budget(None, 100),
        ppo_n_steps=budget(None, 256),
    )


def _make_env(env_key: str, path, env_kwargs: dict):
    """``gym.make`` of the env; ``max_episode_steps`` (by default the registered 400) goes to
    gymnasium's TimeLimit and to the env itself, so that ``.unwrapped`` keeps the same limit."""
    import gymnasium as gym

    import pathrl  # noqa: F401  (registers the envs)

    kwargs = dict(env_kwargs)
    max_steps = kwargs.pop("max_episode_steps", None)
    max_steps = gym.spec(ENV_IDS[env_key]).max_episode_steps if max_steps is None else max_steps
    max_steps = check_int("max_episode_steps", max_steps, low=1)
    env = gym.make(ENV_IDS[env_key], path=path, max_episode_steps=max_steps, **kwargs)
    env.unwrapped.max_episode_steps = max_steps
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
        if not seeds:
            continue
        env = _make_env(env_key, kind, dict(env_kwargs, max_episode_steps=EVAL_MAX_STEPS)).unwrapped
        eps = evaluate(policy, env, seeds)
        out[f"metrics_{kind}"] = summarize(eps)
        for k in (
            "reward_per_step",
            "completion",
            "finished",
            "mean_cte",
            "max_cte",
            "mean_cte_all",
            "time_to_finish",
            "length",
            "spin_fraction",
            "turns",
            "wall_fraction",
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
    n_epoch_eval: int = 2,
    env_kwargs: dict | None = None,
    agent_kwargs: dict | None = None,
    scale: int = 1,
    progress: bool = False,
    preset: str = "path_following",
    net: str | None = None,
    warmup_path: str = "line",
    backend: str | None = None,
    epoch_eval_steps: int | None = None,
    ppo_n_steps: int | None = None,
) -> dict:
    """Train one agent, record Fig. 3's curve, evaluate it; a job of the runner.

    With ``curriculum`` the env starts on the fixed line (``warmup_path``: ``"line"``, or
    ``"line_edge"``, the earlier placement) and :class:`PathCurriculum` switches it to random
    polylines after ``warmup_epochs``; without, it trains on random polylines.
    ``preset`` is one of :data:`pathrl.rl.agents.PRESETS`; ``net="paper"`` replaces its networks
    by the paper's (:func:`paper_net`). ``agent_kwargs`` override single arguments of the preset
    (``gamma`` among them: pass the env's ``gamma`` too, for the exit penalty). ``scale`` is only
    recorded (the caller multiplies ``epochs``). ``epoch_eval_steps`` cuts each epoch's
    evaluation episodes at that many steps (None: the env's limit); ``ppo_n_steps`` sets PPO's
    rollout length (``n_steps``; None: the preset's), for short runs, and is ignored by DDPG. ``backend`` is ``"sb3"``, ``"sbx"`` or None: the
    faster one installed for ``algo`` and this run's length (:func:`job_backend`); the result
    records the one used (``"backend"``).
    """
    env_kwargs = dict(ENV_KWARGS if env_kwargs is None else env_kwargs)
    steps_per_epoch = check_int("steps_per_epoch", steps_per_epoch, low=1)
    epochs = check_int("epochs", epochs, low=1)
    warmup_epochs = check_int("warmup_epochs", warmup_epochs, low=0)
    agent_kwargs = dict(agent_kwargs or {})
    if ppo_n_steps is not None and algo == "ppo":
        agent_kwargs["n_steps"] = check_int("ppo_n_steps", ppo_n_steps, low=2)
    if net is not None:
        agent_kwargs["policy_kwargs"] = {**paper_net(algo), **agent_kwargs.get("policy_kwargs", {})}
    backend = job_backend(algo, preset, steps_per_epoch * epochs) if backend is None else backend
    eval_kwargs = env_kwargs if epoch_eval_steps is None else dict(env_kwargs, max_episode_steps=epoch_eval_steps)
    eval_env = _make_env(env_key, "random", eval_kwargs).unwrapped
    eval_seeds = range(EPOCH_EVAL_SEED0, EPOCH_EVAL_SEED0 + n_epoch_eval)
    learn = _learn_fused if backend == FUSED else _learn_sb3
    t = learn(algo=algo, env_key=env_key, curriculum=curriculum, seed=seed, steps_per_epoch=steps_per_epoch,
              epochs=epochs, warmup_epochs=warmup_epochs, env_kwargs=env_kwargs, agent_kwargs=agent_kwargs,
              preset=preset, warmup_path=warmup_path, backend=backend, eval_env=eval_env, eval_seeds=eval_seeds,
              progress=progress)
    model, curve, det = t["model"], t["curve"], {k: v[:epochs] for k, v in t["det"].items()}
    t1 = time.perf_counter()
    result = evaluate_policy(model, env_key, env_kwargs, n_eval_random, n_eval_star)
    result.update({f"epoch_{k}": np.asarray(v, dtype=np.float64) for k, v in curve.items()})
    result.update({f"epoch_det_{k}": v for k, v in det.items()})
    for k, v in result.items():  # results stay lean: float32 arrays
        if isinstance(v, np.ndarray) and v.dtype == np.float64:
            result[k] = v.astype(np.float32)
    if t["stop_iters"] is not None:  # Spinning Up's PPO: the policy step each update stopped at
        result["ppo_stop_iters"] = np.asarray(t["stop_iters"], dtype=np.int16)
    result.update(
        algo=algo,
        env=env_key,
        preset=preset,
        backend=t["backend"],
        net=net,
        warmup_path=warmup_path,
        curriculum=bool(curriculum),
        scale=int(scale),
        seed=int(seed),
        switch_step=t["switch_step"],
        train_steps=int(t["train_steps"]),
        train_seconds=t["train_seconds"],
        train_cpu_seconds=t["train_cpu_seconds"],
        epoch_eval_cpu_seconds=t["eval_cpu_seconds"],
        ms_per_step=1e3 * t["train_cpu_seconds"] / t["train_steps"],
        eval_seconds=time.perf_counter() - t1,
        **({"compile_seconds": t["compile_seconds"]} if "compile_seconds" in t else {}),
    )
    return result


def _learn_sb3(algo, env_key, curriculum, seed, steps_per_epoch, epochs, warmup_epochs, env_kwargs, agent_kwargs,
               preset, warmup_path, backend, eval_env, eval_seeds, progress) -> dict:
    """:func:`train_run`'s training on SB3 or sbx: ``model.learn`` with the curriculum, Fig. 3's
    recorder and the per-epoch evaluation as callbacks."""
    from stable_baselines3.common.callbacks import CallbackList

    from pathrl.analysis.path_metrics import EpochEvaluator, EpochRewardRecorder
    from pathrl.rl.agents import make_agent
    from pathrl.rl.curriculum import PathCurriculum

    env = _make_env(env_key, warmup_path if curriculum else "random", env_kwargs)
    model = make_agent(algo, env, preset=preset, seed=seed, backend=backend, **agent_kwargs)
    recorder = EpochRewardRecorder(steps_per_epoch)
    curr = PathCurriculum(steps_per_epoch, warmup_epochs if curriculum else 0, warmup_path=warmup_path)
    evaluator = EpochEvaluator(steps_per_epoch, eval_env, eval_seeds,
                               path_of=lambda: curr.warmup_path if curr.in_warmup else curr.path)
    callbacks = CallbackList([evaluator, curr, recorder, *progress_callbacks(progress)])  # evaluator first: see EpochEvaluator
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps_per_epoch * epochs, callback=callbacks)
    train_seconds = time.perf_counter() - t0
    return dict(model=model, curve=recorder.epochs(epochs), det=evaluator.epochs(), backend=backend_of(model),
                stop_iters=getattr(model, "stop_iters", None), switch_step=curr.switch_step,
                train_steps=int(model.num_timesteps), train_seconds=train_seconds,
                train_cpu_seconds=time.process_time() - c0 - evaluator.cpu_seconds,
                eval_cpu_seconds=evaluator.cpu_seconds)


def _learn_fused(algo, env_key, curriculum, seed, steps_per_epoch, epochs, warmup_epochs, env_kwargs, agent_kwargs,
                 preset, warmup_path, backend, eval_env, eval_seeds, progress) -> dict:
    """:func:`train_run`'s training on the fused backend (:func:`pathrl.rl.fused.path_following.train`,
    UnicyclePath only): the warm-up path for the first ``warmup_epochs`` epochs, then random
    polylines; after each epoch the deterministic episodes of :class:`EpochEvaluator` (the same
    seeds, on the warm-up path up to and including the last warm-up epoch, as on SB3); Fig. 3's
    curve from the training episodes (:func:`~pathrl.rl.fused.path_following.episode_records`).

    Differences from SB3 (:mod:`pathrl.rl.fused.path_following`): the random polylines come from
    a table of 1000 drawn once from the seed, the start poses from JAX's keys; the switch to them
    applies to the episodes that start after the warm-up's last step (SB3's curriculum switches
    the sampler at that step, and the episode running goes on on the line); PPO does not train on a
    last rollout cut short.
    """
    from pathrl.analysis.path_metrics import EPISODE_KEYS, EpochRewardRecorder, evaluate
    from pathrl.rl.fused import path_following as fpf

    if env_key != "path":
        raise ValueError(f"the fused backend trains on UnicyclePath only (env_key='path'), got env_key={env_key!r}")
    warmup_steps = warmup_epochs * steps_per_epoch if curriculum else 0
    records, eval_cpu = [], [0.0]

    def on_chunk(policy, done):
        c0 = time.process_time()
        eval_env.set_path_sampler(warmup_path if done <= warmup_steps else "random")
        eps = evaluate(policy, eval_env, eval_seeds)
        records.append({k: float(np.mean([ep[k] for ep in eps])) for k in EPISODE_KEYS})
        eval_cpu[0] += time.process_time() - c0

    steps = steps_per_epoch * epochs
    t0, c0 = time.perf_counter(), time.process_time()
    r = fpf.train(algo, preset, env_kwargs, seed=seed, steps=steps, warmup_steps=warmup_steps,
                  warmup_path=warmup_path, chunk_steps=steps_per_epoch, on_chunk=on_chunk, progress=progress,
                  **agent_kwargs)
    train_seconds = time.perf_counter() - t0
    recorder = EpochRewardRecorder(steps_per_epoch)
    recorder.episodes = fpf.episode_records(r)
    det = {k: np.array([rec[k] for rec in records], dtype=np.float64) for k in EPISODE_KEYS}
    return dict(model=r["policy"], curve=recorder.epochs(epochs), det=det, backend=FUSED,
                stop_iters=r["stop_iters"] if algo == "ppo" and preset == "spinning_up" else None,
                switch_step=warmup_steps if warmup_steps <= steps else None, train_steps=steps,
                train_seconds=train_seconds, train_cpu_seconds=time.process_time() - c0 - eval_cpu[0],
                eval_cpu_seconds=eval_cpu[0], compile_seconds=float(r["compile_seconds"]))


def job_backend(algo: str, preset: str, steps: int, env_key: str = "path", fused: bool = False) -> str:
    """The backend a run of ``algo`` at ``preset`` for ``steps`` env steps gets by default: the
    one :func:`pathrl.rl.backends.default_backend` gives (:data:`~pathrl.rl.backends.FASTEST` when
    installed, SB3 for short runs), except where the preset's class has no sbx twin (Spinning Up's
    PPO, our torch update), which stays on SB3. With ``fused`` (the ablations), :data:`FUSED`
    where it can run the job (UnicyclePath, a preset of :data:`pathrl.rl.fused.PRESETS`) and is
    installed."""
    from pathrl.rl.agents import has_sbx_twin
    from pathrl.rl.backends import default_backend, installed

    if fused and env_key == "path" and installed(FUSED):
        from pathrl.rl.fused import PRESETS

        if preset in PRESETS.get(algo, ()):
            return FUSED
    backend = default_backend(algo, steps)
    return "sb3" if backend == "sbx" and not has_sbx_twin(algo, preset) else backend


def with_backends(jobs: list[Job], out, fused: bool = False) -> list[Job]:
    """The ``train_run`` jobs with the backend each runs on (:func:`job_backend`), named in its
    kwargs only when it is not SB3, so that the SB3 jobs keep the arguments of the results made
    before backends; a job already finished in ``out`` keeps the backend that made it (a result
    without the record was made by SB3), so that resuming never mixes backends within a job.
    As :func:`pathrl.experiments.exploration.make_jobs` and ``reproduce`` do."""
    from pathrl.experiments.exploration import _keep_finished_backends, _with_backend

    chosen = []
    for job in jobs:
        if job.fn.endswith(":train_run") and "backend" in job.kwargs:  # chosen by the caller; SB3 unnamed
            job = Job(job.name, job.fn, _with_backend(job.kwargs, job.kwargs["backend"]))
        elif job.fn.endswith(":train_run"):
            kw = job.kwargs
            steps = kw["steps_per_epoch"] * kw["epochs"]
            backend = job_backend(kw["algo"], kw.get("preset", "path_following"), steps, kw["env_key"], fused)
            job = Job(job.name, job.fn, _with_backend(kw, backend))
        chosen.append(job)
    return _keep_finished_backends(chosen, Path(out))


def paper_net(algo: str) -> dict:
    """The paper's networks as SB3 ``policy_kwargs``: "an MLP network with 2 hidden layers of 64
    units each, with ReLU activations" (Section IV.A), for the policy and, as nothing else is
    said, the value function or critic too. The tanh output is DDPG's actor's; PPO's Gaussian
    samples are clipped to the action space."""
    import torch.nn as nn

    if algo == "ppo":
        return dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)
    return dict(net_arch=[64, 64], activation_fn=nn.ReLU)


CLASSICAL_LABELS = {"path": "pure pursuit (UnicyclePath)", "pid": "fixed PID gains (UnicyclePID)"}


def classical_run(
    env_key: str, n_eval_random: int = 20, n_eval_star: int = 10, env_kwargs: dict | None = None
) -> dict:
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


#: The settings only quick mode gives (None in full mode), each with its tag in a job's name and
#: the algorithms it applies to (:func:`settings`).
QUICK_ONLY = {"epoch_eval_steps": ("ee", ("ppo", "ddpg")), "ppo_n_steps": ("r", ("ppo",))}


def make_jobs(seeds: int, s: dict, configs=CONFIGS) -> list[Job]:
    """The runner's jobs: every configuration x seed, and one classical job per env.

    A job's name carries its budget, so a rerun with another budget runs new jobs instead of
    reading stale results.
    """
    here = "pathrl.experiments.path_following"
    ev = dict(n_eval_random=s["n_eval_random"], n_eval_star=s["n_eval_star"])
    etag = f"ev{s['n_eval_random']}x{s['n_eval_star']}"
    jobs = []
    for c in configs:
        epochs = s["epochs"] * c.scale
        for seed in range(seeds):
            kwargs = dict(
                algo=c.algo,
                env_key=c.env,
                curriculum=c.curriculum,
                seed=seed,
                steps_per_epoch=s["steps_per_epoch"],
                epochs=epochs,
                warmup_epochs=s["warmup_epochs"],
                n_epoch_eval=s["n_epoch_eval"],
                env_kwargs=ENV_KWARGS,
                scale=c.scale,
                **ev,
            )
            name = f"{c.name}-s{seed}-{epochs}x{s['steps_per_epoch']}-{etag}"
            for key, (tag, algos) in QUICK_ONLY.items():  # full-mode jobs keep their arguments and names
                if s.get(key) is not None and c.algo in algos:
                    kwargs[key] = s[key]
                    name += f"-{tag}{s[key]}"
            jobs.append(Job(name, f"{here}:train_run", kwargs))
    for env_key in sorted({c.env for c in configs}):
        jobs.append(
            Job(
                f"classical-{env_key}-{etag}",
                f"{here}:classical_run",
                dict(env_key=env_key, env_kwargs=ENV_KWARGS, **ev),
            )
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


def _groups(results: dict, configs) -> list[tuple[str, list[dict]]]:
    """``(label, runs)`` for every configuration, then every classical tracker, in table order."""
    groups = [(c.label, [r for r in results.values() if c.matches(r)]) for c in configs]
    for env_key in sorted({c.env for c in configs}):
        groups.append(
            (
                CLASSICAL_LABELS[env_key],
                [r for r in results.values() if r.get("tracker") and r["env"] == env_key],
            )
        )
    return [(label, runs) for label, runs in groups if runs]


def metrics_rows(results: dict, configs=CONFIGS) -> list[dict]:
    """One row per (method, path kind): mean and std over seeds of each metric."""
    rows = []
    for kind in ("random", "star"):
        for label, runs in _groups(results, configs):
            row = dict(method=label, paths=kind, n_seeds=len(runs))
            for key, _, _ in METRIC_COLUMNS:
                vals = np.array([r[f"metrics_{kind}"][key] for r in runs], dtype=np.float64)
                ok = vals[~np.isnan(vals)]
                row[key] = float(ok.mean()) if ok.size else np.nan
                row[f"{key}_std"] = float(ok.std()) if ok.size > 1 else np.nan
                row[f"{key}_n"] = int(ok.size)  # runs with a value: the others are said, not dropped
            rows.append(row)
    return rows


def _fmt(row, key, fmt) -> str:
    """``mean ± std`` over the runs with a value; ``(k of n runs)`` when some had none (e.g. no
    cross-track error: the robot never reached the path), ``-`` when none had one."""
    v, sd = row[key], row.get(f"{key}_std", np.nan)
    k, n = row.get(f"{key}_n", row["n_seeds"]), row["n_seeds"]
    if np.isnan(v):
        return "-" if k == 0 and key == "time_to_finish" else f"undefined (0 of {n} runs)"
    text = fmt.format(v) + ("" if np.isnan(sd) else " ± " + fmt.format(sd))
    return text + ("" if k == n else f" ({k} of {n} runs)")


def markdown_table(rows: list[dict]) -> str:
    """Rows of :func:`metrics_rows` as a markdown table (mean ± std over seeds)."""
    head = ["method", "seeds"] + [c[1] for c in METRIC_COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["method"], str(row["n_seeds"])] + [_fmt(row, k, f) for k, _, f in METRIC_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_tables(rows: list[dict], out: Path) -> str:
    """``metrics.csv`` (all rows) and ``metrics.md`` (two tables: random polylines, star)."""
    import pandas as pd

    pd.DataFrame(rows).to_csv(out / "metrics.csv", index=False, float_format="%.4f")
    parts = []
    titles = (("random", "Random polylines (Fig. 4)"), ("star", "Star path (Fig. 5): RL and classical"))
    for kind, title in titles:
        parts.append(f"### {title}\n\n" + markdown_table([r for r in rows if r["paths"] == kind]))
    text = "\n\n".join(parts) + "\n"
    (out / "metrics.md").write_text(text)
    return text


def speed_curvature_rows(results: dict, configs=CONFIGS, kind: str = "random") -> list[dict]:
    """Does the robot "slow down before a sharp turn" (Section V)? Per UnicyclePath method, from
    its stored evaluation trajectories (:func:`pathrl.analysis.path_metrics.replay_speed_curvature`):
    per run, the correlation of speed with the curvature ahead over all its stored episodes'
    steps after reaching the path, its mean speed and the fraction of steps at the speed floor
    (below 0.21 m/s; the floor is 0.2); then the mean over runs with a bootstrap interval and n,
    where a run at one constant speed has an undefined correlation and is counted as such."""
    from pathrl.analysis.path_metrics import (
        AT_SPEED_FLOOR,
        mean_interval,
        replay_speed_curvature,
        speed_curvature_correlation,
    )

    lookahead = ENV_KWARGS["lookahead"]
    rows = []
    for label, runs in _groups(results, [c for c in configs if c.env == "path"]):
        per_run = []
        for r in runs:
            pairs = [replay_speed_curvature(r[f"traj_{kind}_{i}"], r[f"pathpts_{kind}_{i}"], lookahead)
                     for i in range(N_TRAJ_PLOTTED) if f"traj_{kind}_{i}" in r]
            if not pairs:
                continue
            u = np.concatenate([p[0] for p in pairs])
            k = np.concatenate([p[1] for p in pairs])
            per_run.append((speed_curvature_correlation(u, k), float(u.mean()), float(np.mean(u < AT_SPEED_FLOOR)), len(pairs)))
        if per_run:
            r_, speed, floor, n_eps = zip(*per_run)
            rows.append(dict(method=label, episodes=int(sum(n_eps)), r=mean_interval(r_), speed=mean_interval(speed),
                             floor=mean_interval(floor)))
    return rows


def write_speed_curvature(results: dict, out: Path, configs=CONFIGS) -> str:
    """``speed_curvature.md``: :func:`speed_curvature_rows` on random polylines and the star."""
    from pathrl.analysis.path_metrics import format_interval

    parts = ["# Speed against the curvature ahead (Section V: \"slowing down before a sharp turn\")", "",
             f"From the stored evaluation trajectories ({N_TRAJ_PLOTTED} per run and path kind); curvature ahead: the "
             f"turning angle of the path's vertices within the lookahead ({ENV_KWARGS['lookahead']} m, what the robot "
             "sees) ahead of its progress, per metre. A negative correlation means slowing where the path turns. "
             "Mean over runs [95% bootstrap interval] (n = runs; undefined = a run at one constant speed).", ""]
    for kind in ("random", "star"):
        parts += [f"## {kind} paths", "", "| method | episodes | corr(speed, curvature ahead) | mean speed [m/s] | "
                  "steps at the 0.2 m/s floor |", "|---|---|---|---|---|"]
        for row in speed_curvature_rows(results, configs, kind):
            parts.append(f"| {row['method']} | {row['episodes']} | {format_interval(row['r'])} | "
                         f"{format_interval(row['speed'])} | {format_interval(row['floor'])} |")
        parts.append("")
    text = "\n".join(parts)
    (out / "speed_curvature.md").write_text(text)
    return text


CURVE_ROWS = (
    ("epoch_reward_per_step", "training episodes (with exploration noise), Fig. 3"),
    ("epoch_det_reward_per_step", "deterministic policy at each epoch's end"),
)


def _curve_panels(results, configs, s, panels, path, cpu_axis: bool = False) -> None:
    """One column per ``(title, configs)`` panel, one row per entry of :data:`CURVE_ROWS`; with
    ``cpu_axis`` the x-axis is training CPU minutes (each configuration's mean ms per step)."""
    import matplotlib.pyplot as plt

    from pathrl.analysis.path_metrics import plot_reward_curves

    fig, axes = plt.subplots(2, len(panels), figsize=(7 * len(panels), 8.4), squeeze=False)
    for (key, what), ax_row in zip(CURVE_ROWS, axes):
        for ax, (title, cs) in zip(ax_row, panels):
            curves, x_per_epoch = {}, {}
            for c in cs:
                runs = [r for r in results.values() if c.matches(r)]
                if runs:
                    curves[c.label] = np.stack([r[key] for r in runs])
                    ms = np.mean([r["ms_per_step"] for r in runs])
                    x_per_epoch[c.label] = ms * s["steps_per_epoch"] / 1e3 / 60
            plot_reward_curves(
                curves,
                s["warmup_epochs"],
                ENV_KWARGS.get("lookahead"),
                ax=ax,
                title=f"{title}: {what}",
                x_per_epoch=x_per_epoch if cpu_axis else None,
                xlabel="training CPU minutes (one thread)" if cpu_axis else "epoch",
            )
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_results(results: dict, out: Path, s: dict, configs=CONFIGS) -> None:
    """``reward_curves.png``, ``reward_curves_long.png``, ``trajectories_{random,star}.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pathrl.analysis.path_metrics import plot_trajectories

    base = [c for c in configs if c.scale == 1]
    panels = [(f"{ENV_NAMES[e]}-v0", [c for c in base if c.env == e]) for e in ("path", "pid")]
    _curve_panels(results, configs, s, [p for p in panels if p[1]], out / "reward_curves.png")
    long = [c for c in configs if c.scale != 1]
    if long:
        peers = [c for c in base if c.env in {x.env for x in long} and c.curriculum and c.algo != "ppo"]
        panel = [("PPO with 5x the steps vs DDPG, against CPU time", long + peers)]
        _curve_panels(results, configs, s, panel, out / "reward_curves_long.png", cpu_axis=True)
    for kind in ("random", "star"):
        runs = {}
        for label, rs in _groups(results, configs):
            r = min(rs, key=lambda r: r.get("seed", 0))
            items = [
                (r[f"traj_{kind}_{i}"], r[f"pathpts_{kind}_{i}"])
                for i in range(N_TRAJ_PLOTTED)
                if f"traj_{kind}_{i}" in r
            ]
            if items:
                runs[label + ("" if r.get("tracker") else f", seed {r['seed']}")] = items
        what = "random polylines" if kind == "random" else "the star path"
        fig = plot_trajectories(
            runs, title=f"Evaluation episodes on {what} (dot: start; triangle: path start)"
        )
        fig.savefig(out / f"trajectories_{kind}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)


def curve_summary(results: dict, s: dict, configs=CONFIGS) -> list[dict]:
    """Fig. 3 in numbers, per configuration (means over seeds of the per-epoch curves): the best
    and the last warm-up epoch, and the mean of the last 5 epochs, for the training curve and
    the deterministic one."""
    w = s["warmup_epochs"]
    rows = []
    for c in configs:
        runs = [r for r in results.values() if c.matches(r)]
        if not runs:
            continue
        row = dict(method=c.label, n_seeds=len(runs))
        for key, short in (("epoch_reward_per_step", "train"), ("epoch_det_reward_per_step", "det")):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN epochs stay NaN
                m = np.nanmean(np.stack([r[key] for r in runs]), axis=0)
                if c.curriculum:
                    row[f"{short}_warmup_best"] = float(np.nanmax(m[:w]))
                    row[f"{short}_warmup_last"] = float(m[w - 1])
                row[f"{short}_last5"] = float(np.nanmean(m[-5:]))
        rows.append(row)
    return rows


def write_readme(
    results: dict, out: Path, s: dict, command: str, wall: float, tables: str, configs=CONFIGS
) -> None:
    """``README.md``: command, wall time, budget, per-job times, the curves in numbers, tables."""
    lines = [
        "# Path following: reproduction of the path-following paper (Figs. 3-5)",
        "",
        f"Command: `{command}`",
        "",
        f"Wall time of this invocation: {wall:.0f} s (finished jobs are skipped on a rerun, so a resumed "
        "run reports only its own part; the per-job times below are the full cost).",
        "",
        f"Budget: {s['epochs']} epochs of {s['steps_per_epoch']} env steps per run (times the scale), the "
        f"first {s['warmup_epochs']} on the fixed line with the curriculum; {s['seeds']} seeds per "
        f"configuration; evaluation on {s['n_eval_random']} random polylines and {s['n_eval_star']} "
        f"star-path episodes of at most {EVAL_MAX_STEPS} steps (deterministic policies, the same seeds "
        f"for every method), and {s['n_epoch_eval']} deterministic episodes at every epoch's end. "
        f"Env settings: `{ENV_KWARGS}`.",
        "",
        f"All {len(results)} jobs together: {sum(r.get('wall_seconds', 0) for r in results.values()) / 60:.0f} "
        f"wall minutes, {sum(r.get('train_cpu_seconds', 0) for r in results.values()) / 60:.0f} CPU minutes of "
        "training.",
        "",
        "Per-job cost (one thread; CPU seconds exclude the per-epoch evaluation):",
        "",
        "| configuration | seeds | backend | env steps | train CPU s (mean) | train wall s (mean) | CPU ms/step |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in configs:
        rs = [r for r in results.values() if c.matches(r)]
        if rs:
            backends = ", ".join(sorted({r.get("backend") or "sb3" for r in rs}))  # no record: made by SB3
            lines.append(
                f"| {c.label} | {len(rs)} | {backends} | {rs[0]['train_steps']} | "
                f"{np.mean([r['train_cpu_seconds'] for r in rs]):.0f} | "
                f"{np.mean([r['train_seconds'] for r in rs]):.0f} | {np.mean([r['ms_per_step'] for r in rs]):.2f} |"
            )
    lines += [
        "",
        "Fig. 3 in numbers: average reward per step of an episode (peak 10 + pi = 13.14), mean over seeds;",
        "`train` = training episodes, `det` = deterministic policy; warm-up columns only with the curriculum.",
        "",
    ]
    summ = curve_summary(results, s, configs)
    cols = [
        "train_warmup_best",
        "train_warmup_last",
        "train_last5",
        "det_warmup_best",
        "det_warmup_last",
        "det_last5",
    ]
    lines += ["| configuration | seeds | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for row in summ:
        cells = ["-" if k not in row or np.isnan(row[k]) else f"{row[k]:.2f}" for k in cols]
        lines.append(f"| {row['method']} | {row['n_seeds']} | " + " | ".join(cells) + " |")
    lines += [
        "",
        tables,
        "Figures: `reward_curves.png`, `reward_curves_long.png`, `trajectories_random.png`, "
        "`trajectories_star.png`. Interpretation: `NOTES.md` (written by hand, not by this command).",
    ]
    (out / "README.md").write_text("\n".join(lines) + "\n")


def cli_command(seeds=None, steps=None, jobs=1, quick=None, out=None) -> str:
    """The ``pathrl`` command line equivalent to these arguments of :func:`reproduce`."""
    args = ["pathrl", "reproduce", "path-following"]
    for flag, value in (("--seeds", seeds), ("--steps", steps), ("--jobs", jobs if jobs != 1 else None)):
        if value is not None:
            args += [flag, str(value)]
    if quick:
        args.append("--quick")
    if out is not None:
        args += ["--out", str(out)]
    return " ".join(shlex.quote(a) for a in args)


@contextlib.contextmanager
def quick_env(quick):
    """Within the block, quick mode is on if ``quick`` is true (as ``PATHRL_QUICK=1``), and as the
    environment says otherwise; the variable is restored afterwards."""
    previous = os.environ.get(QUICK_ENV_VAR)
    if quick:
        os.environ[QUICK_ENV_VAR] = "1"
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(QUICK_ENV_VAR, None)
        else:
            os.environ[QUICK_ENV_VAR] = previous


def reproduce(seeds=None, steps=None, jobs=1, quick=None, out=None, configs=CONFIGS) -> dict:
    """Run (or resume) every job and write the tables, figures and README; return the results.

    ``seeds``: runs per configuration (default 3, 1 in quick mode). ``steps``: env steps per run
    (rounded down to whole epochs; default 40 epochs). ``quick=True`` uses quick mode's budget
    (as ``PATHRL_QUICK=1``). ``jobs``: parallel processes. ``out``: default
    ``results/path_following``, or ``results/path_following-quick`` in quick mode, so that a
    smoke run never overwrites the committed tables.
    """
    t0 = time.perf_counter()
    with quick_env(quick):
        s = settings()
    if seeds is not None:
        s["seeds"] = check_int("seeds", seeds, low=1)
    if steps is not None:
        s["epochs"] = check_int("steps", steps, low=s["steps_per_epoch"]) // s["steps_per_epoch"]
    default_out = results_dir("path-following", quick=bool(quick or quick_mode()))  # where the loaders read
    out_arg, out = out, Path(default_out if out is None else out)
    results = run_jobs(with_backends(make_jobs(s["seeds"], s, configs), out), out, n_jobs=jobs or 1,
                       desc="path-following jobs")
    tables = write_tables(metrics_rows(results, configs), out)
    write_speed_curvature(results, out, configs)
    plot_results(results, out, s, configs)
    command = cli_command(seeds, steps, jobs, quick, out_arg)
    write_readme(results, out, s, command, time.perf_counter() - t0, tables, configs)
    print(tables)
    return results


__all__ = ["reproduce", "train_run", "classical_run", "settings", "Config", "CONFIGS", "ENV_KWARGS"]
